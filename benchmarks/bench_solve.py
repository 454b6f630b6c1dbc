"""Time one default solve of each thesis task, as `trajplan solve` runs it (dense re-check included, no plots).

Run: ``python benchmarks/bench_solve.py [--population N] [--generations N] [TASK_NAME_OR_SUBSTRING ...]``
(default: every task in tasks/thesis, at its own settings).
For each task: wall time of ``solve_task`` (the robot loaded once beforehand), evaluations, evaluations per
second, the J found and the published J (J = T for α = 1 when only T is published). One run per task with its
own seed: the machine is shared, so compare runs taken minutes apart with care. No assertions: tests check the
numbers, this measures speed.
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

from trajplan.robot import InertiaWarning, load_robot
from trajplan.solver import solve_task
from trajplan.task import load_task, with_overrides

TASKS = Path(__file__).resolve().parents[1] / "tasks" / "thesis"


def main(selection: list[str], population: int | None, generations: int | None) -> None:
    paths = sorted(TASKS.glob("*.toml"))
    if selection:
        paths = [p for p in paths if any(s in p.stem for s in selection)]
    print(f"{'task':32s} {'wall [s]':>9s} {'evals':>7s} {'evals/s':>9s} {'J':>9s} {'J ref':>7s} {'ratio':>6s}")
    for path in paths:
        task = with_overrides(load_task(path), population=population, generations=generations)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", InertiaWarning)  # the thesis's PUMA data; reported by `trajplan check`
            robot = load_robot(task.robot_path, task.tip_link)
        started = time.perf_counter()
        solution = solve_task(task, robot)
        wall = time.perf_counter() - started
        ref = task.reference
        ref_J = None
        if ref is not None:
            ref_J = ref.J if ref.J is not None else (ref.T if task.objective.alpha == 1.0 else None)
        evaluations = solution.history.evaluations
        shown_ref = f"{ref_J:7.4g}" if ref_J else f"{'':7s}"
        ratio = f"{solution.value / ref_J:6.3f}" if ref_J else ""
        print(
            f"{path.stem:32s} {wall:9.2f} {evaluations:7d} {evaluations / wall:9.0f} {solution.value:9.4g} "
            f"{shown_ref} {ratio}",
            flush=True,
        )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tasks", nargs="*", help="task names or parts of names")
    parser.add_argument("--population", type=int)
    parser.add_argument("--generations", type=int)
    args = parser.parse_args()
    main(args.tasks, args.population, args.generations)
