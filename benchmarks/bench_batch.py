"""Time a batch of 16 short tasks on 1 and 2 local processes and on a 2-worker Dask LocalCluster.

Run: ``python benchmarks/bench_batch.py [--tasks 16] [--generations 50]``. The tasks are example 1 (IBM 7535,
α = 0.5) with seeds 0 … 15, 100 individuals and a fixed number of generations, written to a temporary folder and
solved without plots (the figures cost ~1.7 s per solve and would hide the scheduling). Printed for each way of
running: wall time, speed-up over ``--jobs 1``, and the overhead per task: (wall × workers − Σ solve times) / tasks,
the time a worker spends not solving (start-up, transfer, writing, waiting). The pools and the cluster are started
before the clock starts, as a user's long-lived cluster would be; process start-up is included for the local pools
because `trajplan batch` starts them per batch. No assertions: tests check the results, this measures speed.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from trajplan.batch.jobs import plan_jobs
from trajplan.batch.schedule import run_batch
from trajplan.batch.workers import cluster_workers, local_workers

ROBOT = Path(__file__).resolve().parents[1] / "robots" / "ibm7535.urdf"
TASK = """
name = "t{k}"
robot = "{robot}"

[motion]
start = [0.0, 0.689]
goal = [0.433, -0.689]

[payload]
mass = 6.0
inertia = [0.01, 0.01, 0.01, 0.0, 0.0, 0.0]

[objective]
alpha = 0.5

[optimizer]
population = 100
generations = {generations}
stall_generations = {generations}
seed = {k}
"""


def _report(label: str, wall: float, workers: int, solve_times: list[float], baseline: float | None) -> float:
    overhead = (wall * workers - sum(solve_times)) / len(solve_times)
    speedup = f"{baseline / wall:8.2f}" if baseline else f"{1.0:8.2f}"
    print(f"{label:28s} {wall:9.2f} {speedup} {1e3 * overhead:14.1f}", flush=True)
    return wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=16)
    parser.add_argument("--generations", type=int, default=50)
    args = parser.parse_args()
    from distributed import LocalCluster  # the Dask extra: only this benchmark needs it

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "tasks"
        folder.mkdir()
        for k in range(args.tasks):
            text = TASK.format(k=k, robot=ROBOT, generations=args.generations)
            (folder / f"t{k:02d}.toml").write_text(text)
        print(f"{args.tasks} tasks, 100 individuals x {args.generations} generations, no plots")
        print(f"{'run':28s} {'wall [s]':>9s} {'speed-up':>8s} {'overhead/task [ms]':>14s}")
        baseline = None
        for n in (1, 2):
            jobs = plan_jobs(folder, Path(tmp) / f"local{n}", plots=False)
            started = time.perf_counter()
            with local_workers(n) as workers:
                report = run_batch(jobs, workers)
            wall = time.perf_counter() - started
            assert not report.failed, report.failed
            result = _report(f"--jobs {n}", wall, n, [r.wall_time for r in report.results], baseline)
            baseline = baseline or result
        cluster = LocalCluster(
            n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1", dashboard_address=None
        )
        try:
            with cluster_workers(cluster.scheduler_address) as workers:
                # one warm-up batch: the workers import trajplan (~2 s) on their first job
                run_batch(plan_jobs(folder, Path(tmp) / "warm-up", plots=False)[:2], workers)
                jobs = plan_jobs(folder, Path(tmp) / "cluster", plots=False)
                started = time.perf_counter()
                report = run_batch(jobs, workers)
                wall = time.perf_counter() - started
            assert not report.failed, report.failed
            _report("Dask LocalCluster, 2 workers", wall, 2, [r.wall_time for r in report.results], baseline)
        finally:
            cluster.close()


if __name__ == "__main__":
    main()
