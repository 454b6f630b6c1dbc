"""The shared words of trajplan: the choices and names every layer speaks of, each spelled once (standard library only).

A task file, the command line's ``--help``, the solver, the result file and the plots all use these; nothing else
defines them again.
"""

from __future__ import annotations

from typing import Literal

VERSION = "0.2.0"  # the package's version, written into every result file

# The end conditions of a profile (README §2): at rest only (the thesis's profile), or at rest with zero acceleration.
Ends = Literal["velocity", "acceleration"]
ENDS: tuple[Ends, ...] = ("velocity", "acceleration")
DEFAULT_ENDS: Ends = "acceleration"

# The survival rules of the genetic search (`trajplan.method.genetic`): parents and children compete, or children
# replace their parents but for the elite.
Survival = Literal["plus", "generational"]
SURVIVALS: tuple[Survival, ...] = ("plus", "generational")

PlotFormat = Literal["png", "svg", "pdf"]
PLOT_FORMATS: tuple[PlotFormat, ...] = ("png", "svg", "pdf")
DEFAULT_DPI = 200  # px per inch of a PNG: sharp in print at a column's width, ~100 kB per figure
# px per inch: below MIN_DPI nothing is legible; at MAX_DPI a figure is already ~36 MB of pixels (100000 asks for 10^5
# times that, a MemoryError after the solve)
MIN_DPI, MAX_DPI = 10, 1200

ExportFormat = Literal["csv", "json", "npz"]
EXPORT_FORMATS: tuple[ExportFormat, ...] = ("csv", "json", "npz")

# The limit families, in the order of `LimitUsage`'s fields, and the time series of a trajectory.
LIMIT_KINDS = ("position", "velocity", "acceleration", "jerk", "effort")
Series = Literal["q", "qd", "qdd", "qddd", "tau"]
SERIES: tuple[Series, ...] = ("q", "qd", "qdd", "qddd", "tau")

GRAVITY = (0.0, 0.0, -9.81)  # m/s², the base frame's gravity unless a task gives its own
