"""Solve every thesis task twice in one run: the search alone (the thesis's method) and the default (search, then
the local refinement); report J, wall time, their ratios and the refinement's share of the time.

Run: ``python benchmarks/bench_solve.py [--seed N] [TASK_NAME_OR_SUBSTRING ...]`` (default: every task in
tasks/thesis, at its own settings; the search alone with ``refine = false``, i.e. its own budget of 200 individuals
and up to 400 generations).

J* is an independent optimum of the same models, measured outside this project (direct transcription with
piecewise-constant jerk on 200 intervals, an interior-point NLP solver, multi-start; every limit of the task; J by
eq. 3.14): trajplan issue 10's table. Wall times are of ``solve_task`` on one core, the robot loaded beforehand,
no plots; both solves of a task run back to back, so their ratio holds on a shared machine even when the absolute
times do not. No assertions: tests check the numbers, this measures.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

from trajplan.io.toml_task import load_task, with_overrides
from trajplan.plan.solve import reuse_freed_memory, solve_task
from trajplan.robot.chain import InertiaWarning
from trajplan.robot.urdf import load_robot

TASKS = Path(__file__).resolve().parents[1] / "tasks" / "thesis"
# J* of each task (tests/data/j_star.json: its source is trajplan issue 10)
J_STAR = json.loads((Path(__file__).resolve().parents[1] / "tests" / "data" / "j_star.json").read_text())["J_star"]


def _timed(task, robot):
    started = time.perf_counter()
    solution = solve_task(task, robot)
    return solution, time.perf_counter() - started


def main(selection: list[str], seed: int | None) -> None:
    reuse_freed_memory()  # as `trajplan solve` does: this process is the benchmark's own
    paths = sorted(TASKS.glob("*.toml"))
    if selection:
        paths = [p for p in paths if any(s in p.stem for s in selection)]
    header = (
        f"{'task':32s} {'J search':>9s} {'wall':>6s} {'J refined':>9s} {'wall':>6s} {'J ratio':>7s} "
        f"{'t ratio':>7s} {'local':>6s} {'knots':>5s} {'J*':>7s} {'J/J*':>6s} {'thesis J':>8s} {'J/thesis':>8s}"
    )
    print(header)
    for path in paths:
        task = with_overrides(load_task(path), seed=seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", InertiaWarning)  # the thesis's PUMA data; reported by `trajplan check`
            robot = load_robot(task.robot_path, task.tip_link)
        search, search_wall = _timed(with_overrides(task, refine=False), robot)
        refined, refined_wall = _timed(with_overrides(task, refine=True), robot)
        local = sum(stage.seconds for stage in refined.history.stages)
        ref = task.reference
        thesis = (
            None if ref is None else (ref.J if ref.J is not None else (ref.T if task.objective.alpha == 1 else None))
        )
        star = J_STAR.get(path.stem)
        knots = refined.history.stages[-1].knots if refined.history.stages else 0
        print(
            f"{path.stem:32s} {search.J:9.4f} {search_wall:6.2f} {refined.J:9.4f} {refined_wall:6.2f} "
            f"{refined.J / search.J:7.3f} {refined_wall / search_wall:7.3f} {local / refined_wall:6.0%} {knots:5d} "
            + (f"{star:7.4f} {refined.J / star:6.3f} " if star else f"{'':7s} {'':6s} ")
            + (f"{thesis:8.4g} {refined.J / thesis:8.3f}" if thesis else ""),
            flush=True,
        )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tasks", nargs="*", help="task names or parts of names")
    parser.add_argument("--seed", type=int, help="seed of both solves (default: each task's own)")
    args = parser.parse_args()
    main(args.tasks, args.seed)
