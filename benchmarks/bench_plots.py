"""Time of the figure set of a 7-joint arm: every figure `trajplan solve` writes, drawn and rendered to PNG.

Run: ``python benchmarks/bench_plots.py [--repeat N]``. Solves a Franka Panda task (example-robot-data's
``panda_collision.urdf``, fingers locked, one box obstacle: so the arm view has its 3-D bodies and the closest
approach) with a small budget, then renders the set N times (default 3) as `trajplan.io.result.render_plots` does
(PNG at 200 dpi) and prints, for the fastest run, the wall and CPU time of each figure and of the set, and the set's
CPU time as a ratio of the 3 s target. No assertions: tests check the figures, this measures speed (on a shared
machine the CPU time is the steadier number).
"""

from __future__ import annotations

import argparse
import io
import tempfile
import time
from importlib.metadata import distribution
from pathlib import Path

import trajplan
from trajplan.plots.figures import figures, save_figure

TARGET = 3.0  # s, of the 7-joint set (issue 22)

ROBOTS = Path(str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")))

TASK = f"""
name = "panda"
robot = "{(ROBOTS / "panda_description" / "urdf" / "panda_collision.urdf").as_posix()}"
[motion]
start = [0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.5]
goal = [1.0, 0.3, 0.4, -1.2, 0.5, 2.2, -0.5]
[limits]  # Franka's published acceleration and jerk limits
acceleration = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
jerk = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]
[[obstacle]]
shape = "box"
center = [0.5, 0.3, 0.3]
size = [0.1, 0.1, 0.1]
"""


def render_once(solution: trajplan.Solution) -> dict[str, tuple[float, float]]:
    """Draw and render every figure once: stem → (wall, CPU) s; "(set)" the whole set, drawing included."""
    times = {}
    wall, cpu = time.perf_counter(), time.process_time()
    for stem, fig in figures(solution).items():
        w, c = time.perf_counter(), time.process_time()
        save_figure(fig, io.BytesIO())
        times[stem] = (time.perf_counter() - w, time.process_time() - c)
    times["(set)"] = (time.perf_counter() - wall, time.process_time() - cpu)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "panda.toml"
        path.write_text(TASK)
        solution = trajplan.solve(path, population=20, generations=10, seed=1)
    render_once(solution)  # imports and font caches: not the figures' own time
    runs = [render_once(solution) for _ in range(args.repeat)]
    best = min(runs, key=lambda run: run["(set)"][1])
    print(f"Panda, {len(solution.joint_names)} joints, {solution.trajectory.t.size} samples; fastest of {args.repeat}:")
    print(f"{'figure':<14}{'wall [s]':>10}{'CPU [s]':>10}  (rendering to PNG; the set includes drawing)")
    for stem, (wall, cpu) in best.items():
        print(f"{stem:<14}{wall:>10.2f}{cpu:>10.2f}")
    print(f"set CPU / target ({TARGET:g} s): {best['(set)'][1] / TARGET:.2f}")


if __name__ == "__main__":
    main()
