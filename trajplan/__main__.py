"""`python -m trajplan` runs the same command line as `trajplan`."""

from trajplan.cli import app

app(prog_name="trajplan")
