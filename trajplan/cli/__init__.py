"""The command line: one module per command group, each command a thin call of the functions a notebook uses."""

# ruff: noqa: I001 (the import order is the commands' order in --help)

# Importing the command modules registers their commands with the app, in this order (the order of --help).
from trajplan.cli import solve, results
from trajplan.cli.batch import batch
from trajplan.cli.app import app

__all__ = ["app", "batch", "results", "solve"]
