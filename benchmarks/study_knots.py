"""How the best J falls as the knots, the population and the generations grow (the README's convergence tables).

    python benchmarks/study_knots.py [--jobs 2] [--seeds 3] [--budgets 100x200,200x400] [--knots 5,7,9,13]
        [--refine] [--out study.csv] TASK.toml ...

Solves every task at each number of knots and each (population, generations) budget, for several seeds, on a pool
of processes, and prints one line per (task, knots, budget): best, median and worst J over the seeds, and the
median wall time. Without ``--refine`` it studies the genetic search alone (the thesis's method); with it, the
search's budget before the local refinement (the default pipeline), whose result is J. No assertions: this measures.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

KNOTS = (5, 7, 9, 13)
BUDGETS = ((100, 200), (200, 400))  # (population, generations)


def _solve(args: tuple[str, int, int, int, int, bool]) -> tuple[str, int, int, int, int, float, float, float]:
    from trajplan.io.toml_task import load_task, with_overrides
    from trajplan.plan.solve import reuse_freed_memory, solve_task
    from trajplan.robot.urdf import load_robot

    reuse_freed_memory()  # a pool worker owns its process, as the command's workers do
    path, knots, population, generations, seed, refine = args
    warnings.simplefilter("ignore")  # the thesis's PUMA inertias warn on every load
    task = with_overrides(
        load_task(path),
        knots=knots,
        population=population,
        generations=generations,
        stall_generations=generations if not refine else max(1, generations // 3),
        seed=seed,
        refine=refine,
    )
    started = time.perf_counter()
    solution = solve_task(task, load_robot(task.robot_path, task.tip_link))
    return path, knots, population, generations, seed, solution.J, solution.T, time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tasks", nargs="+")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--budgets", default=",".join(f"{p}x{g}" for p, g in BUDGETS), help="POPxGENS,...")
    parser.add_argument("--knots", default=",".join(map(str, KNOTS)))
    parser.add_argument("--refine", action="store_true", help="the search's budget before the refinement")
    parser.add_argument("--out", default="study_knots.csv")
    args = parser.parse_args()
    budgets = [tuple(int(x) for x in b.split("x")) for b in args.budgets.split(",")]
    knots_studied = [int(k) for k in args.knots.split(",")]
    jobs = [
        (t, k, p, g, s, args.refine)
        for t in args.tasks
        for k in knots_studied
        for p, g in budgets
        for s in range(args.seeds)
    ]
    # the longest solves first, so that the pool's last minutes are not one long solve on one core
    jobs.sort(key=lambda job: -job[1] * job[2] * job[3])
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(_solve, jobs))
    with open(args.out, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["task", "knots", "population", "generations", "seed", "J", "T", "wall_time"])
        writer.writerows(rows)
    print(f"{'task':34s} knots  pop  gens   best J  median J  worst J  wall [s]")
    for task in args.tasks:
        for knots in knots_studied:
            for population, generations in budgets:
                runs = [r for r in rows if r[:4] == (task, knots, population, generations)]
                values = sorted(r[5] for r in runs)
                print(
                    f"{Path(task).stem:34s} {knots:5d} {population:4d} {generations:5d} {values[0]:8.4f} "
                    f"{statistics.median(values):9.4f} {values[-1]:8.4f} {statistics.median(r[7] for r in runs):9.1f}"
                )


if __name__ == "__main__":
    main()
