"""Regenerate the figures of docs/figures/ that the README shows: a 2-, a 6- and a 7-joint arm.

    python docs/figures/make_figures.py            # from the repository's root; ~1 min on 2 cores

- ``planar3r-summary.png``, ``planar3r-qdd.png``, ``planar3r-arm.png``: tasks/examples/planar3r.toml (3 joints, the
  README's task), with its own settings: at rest with zero acceleration at both ends;
- ``ex1-summary.png``, ``ex1-convergence.png``: thesis example 1 (IBM 7535, 2 joints),
  tasks/thesis/ex1-ibm7535-alpha0.5.toml, with the task's own settings (the thesis's ends: q̈ steps at t = 0, T);
- ``ur5-q.png``, ``ur5-usage.png``: a UR5 (6 joints, position limits ±2π: off scale), the task below;
- ``panda-summary.png``, ``panda-usage.png``: a Franka Panda (7 joints), the task below;
- ``planar3r-pick-place-arm.png``, ``ur5-over-box-arm.png``: tasks/examples/planar3r-pick-place.toml and
  tasks/examples/ur5-over-box.toml (via points and obstacles), with their own settings (~40 s and ~30 s).

The UR5 and the Panda are those of example-robot-data (a test dependency, installed with ``pip install -e .[test]``),
whose URDFs live in site-packages: their tasks are written here with the path filled in. The quick budget (20
individuals, 10 generations, then the refinement) is enough for a figure, not for a published J. The PNGs are drawn
at trajplan's 200 dpi and reduced to 64 colours (lossless for these flat-coloured plots to the eye) to keep each
under ~150 kB.
"""

from __future__ import annotations

import io
from importlib.metadata import distribution
from pathlib import Path

from PIL import Image

import trajplan
from trajplan.io.toml_task import parse_task
from trajplan.plots.arm import figure_arm
from trajplan.plots.figures import save_figure
from trajplan.plots.series import figure_convergence, figure_series, figure_summary, figure_usage
from trajplan.terms import DEFAULT_DPI

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
ROBOTS = Path(str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")))
QUICK = {"population": 20, "generations": 10, "seed": 1}  # a figure's budget, ~5-20 s per arm
COLOURS = 64  # palette of the stored PNGs

UR5_TASK = f"""
name = "ur5"
description = "UR5, a quarter turn of the base with the elbow folding"
robot = "{ROBOTS / "ur_description" / "urdf" / "ur5_robot.urdf"}"

[motion]
start = [0.0, "-pi/2", "pi/2", 0.0, "pi/2", 0.0]
goal = ["pi/2", "-pi/3", "pi/3", "-pi/4", "pi/2", "pi/4"]

[limits]  # the URDF gives position, velocity and effort limits; acceleration and jerk are set here
acceleration = [8.0, 8.0, 8.0, 10.0, 10.0, 10.0]
jerk = [40.0, 40.0, 40.0, 60.0, 60.0, 60.0]

[objective]
alpha = 0.5
"""

PANDA_TASK = f"""
name = "panda"
description = "Franka Panda, from its ready pose, fingers locked"
robot = "{ROBOTS / "panda_description" / "urdf" / "panda.urdf"}"

[motion]
start = [0.0, "-pi/4", 0.0, "-3*pi/4", 0.0, "pi/2", "pi/4"]
goal = ["pi/3", 0.0, "pi/6", "-pi/2", "pi/4", "pi/3", 0.0]

[limits]  # Franka's published acceleration and jerk limits
acceleration = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
jerk = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]

[objective]
alpha = 0.5
"""


def write_png(fig: object, path: Path) -> int:
    """Save a figure at trajplan's default resolution, reduced to a palette; return the file's size in bytes."""
    buffer = io.BytesIO()
    save_figure(fig, buffer)  # type: ignore[arg-type]
    with Image.open(buffer) as image:
        small = image.convert("RGB").quantize(colors=COLOURS, method=Image.Quantize.MEDIANCUT)
        small.save(path, optimize=True, dpi=(DEFAULT_DPI, DEFAULT_DPI))
    return path.stat().st_size


def main() -> None:
    planar3r = trajplan.solve(ROOT / "tasks" / "examples" / "planar3r.toml")
    ex1 = trajplan.solve(ROOT / "tasks" / "thesis" / "ex1-ibm7535-alpha0.5.toml")
    ur5 = trajplan.solve(parse_task(UR5_TASK, HERE / "ur5.toml"), **QUICK)
    panda = trajplan.solve(parse_task(PANDA_TASK, HERE / "panda.toml"), **QUICK)
    pick_place = trajplan.solve(ROOT / "tasks" / "examples" / "planar3r-pick-place.toml")
    ur5_box = trajplan.solve(ROOT / "tasks" / "examples" / "ur5-over-box.toml")
    drawn = {
        "planar3r-summary": figure_summary(planar3r),
        "planar3r-qdd": figure_series(planar3r, "qdd"),
        "planar3r-arm": figure_arm(planar3r),
        "ex1-summary": figure_summary(ex1),
        "ex1-convergence": figure_convergence(ex1),
        "ur5-q": figure_series(ur5, "q"),
        "ur5-usage": figure_usage(ur5),
        "panda-summary": figure_summary(panda),
        "panda-usage": figure_usage(panda),
        "planar3r-pick-place-arm": figure_arm(pick_place),
        "ur5-over-box-arm": figure_arm(ur5_box),
    }
    for stem, fig in drawn.items():
        size = write_png(fig, HERE / f"{stem}.png")
        print(f"{HERE.relative_to(ROOT) / stem}.png: {size / 1000:.0f} kB")


if __name__ == "__main__":
    main()
