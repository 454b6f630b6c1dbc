"""The refinement at α < 1 on 6- and 7-joint arms: a Panda with and without a payload, a UR10 whose wrists stay.

Run: ``python benchmarks/bench_alpha.py [--alpha A] [--seed S]`` (needs the test extra: example-robot-data).

The tasks are those a newcomer tried (trajplan issue 22, item 8), with the URDFs' own limits: the Panda from
(0, -0.5, 0, -2, 0, 1.5, 0.5) to (1, 0.3, 0.4, -1.2, 0.5, 2.2, -0.5) rad, alone and with 3 kg at its tip; the UR10 from
(0, -1.2, 1, 0, 1.57, 0) to (1.5, -1, 1.4, 0, 1.57, 0) rad, q̈ ≤ 10 rad/s², q⃛ ≤ 100 rad/s³. Each is solved with the
defaults; the refinement's time (its stages') is set beside the search's, measured in the same solve. No assertions:
tests check the numbers, this measures.
"""

from __future__ import annotations

import argparse
import time
from importlib.metadata import distribution
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np

from trajplan.io.toml_task import load_task
from trajplan.plan.solve import reuse_freed_memory, solve_problem
from trajplan.problem.bind import build_problem
from trajplan.robot.urdf import load_robot

ROBOTS = Path(str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")))
PANDA = ROBOTS / "panda_description" / "urdf" / "panda.urdf"
UR10 = ROBOTS / "ur_description" / "urdf" / "ur10_robot.urdf"
CASES = {
    "panda": (PANDA, [0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.5], [1.0, 0.3, 0.4, -1.2, 0.5, 2.2, -0.5], ""),
    "panda 3 kg": (
        PANDA,
        [0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.5],
        [1.0, 0.3, 0.4, -1.2, 0.5, 2.2, -0.5],
        "[payload]\nmass = 3.0\n",
    ),
    "ur10": (
        UR10,
        [0.0, -1.2, 1.0, 0.0, 1.57, 0.0],
        [1.5, -1.0, 1.4, 0.0, 1.57, 0.0],
        "[limits]\nacceleration = 10\njerk = 100\n",
    ),
}


def main(alpha: float, seed: int) -> None:
    reuse_freed_memory()  # as `trajplan solve` does: this process is the benchmark's own
    print(f"α = {alpha}, seed {seed}")
    print("| task | J | T [s] | search [s] | refinement [s] | stages (knots: iterations) | idle joints moved [rad] |")
    print("|---|---|---|---|---|---|---|")
    with TemporaryDirectory() as folder:
        for name, (urdf, start, goal, extra) in CASES.items():
            path = Path(folder) / "task.toml"
            path.write_text(
                f'name = "t"\nrobot = "{urdf.as_posix()}"\n[motion]\nstart = {start}\ngoal = {goal}\n{extra}'
                f"[objective]\nalpha = {alpha}\n[optimizer]\nseed = {seed}\n"
            )
            task = load_task(path)
            problem = build_problem(task, load_robot(task.robot_path, task.tip_link))
            started = time.perf_counter()
            solution = solve_problem(problem)
            wall = time.perf_counter() - started
            history = solution.history
            refinement = sum(stage.seconds for stage in history.stages)
            stages = ", ".join(f"{stage.knots}: {stage.iterations}" for stage in history.stages)
            idle = np.abs(problem.goal - problem.start) <= 1e-12
            q = solution.sample(np.linspace(0.0, solution.T, 2001)).q
            moved = np.max(np.abs(q[:, idle] - problem.start[idle]), initial=0.0)
            print(
                f"| {name} | {solution.J:.5f} | {solution.T:.4f} | {history.search_time:.2f} | {refinement:.2f} "
                f"(solve {wall:.2f}) | {stages} | {moved:.1e} |",
                flush=True,
            )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--alpha", type=float, default=0.5)
    parser.add_argument("--seed", type=int, default=0)
    arguments = parser.parse_args()
    main(arguments.alpha, arguments.seed)
