"""`python -m trajplan` runs the same command line as `trajplan`."""

from trajplan.cli.app import app

app(prog_name="trajplan")
