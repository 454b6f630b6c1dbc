"""Solve every task of a folder of cells (an arm among obstacles: MotionBenchMaker problems as trajplan tasks) and
report, per task: the outcome, T, whether `verify` passes (the margin kept at every instant, not only at the samples),
the wall time of the solve and the peak memory of its process.

Run: ``python benchmarks/bench_cells.py DIR [--timeout S] [NAME_SUBSTRING ...]``. Each task runs in a fresh process
(``python -c``), so its peak resident size is its own; the machine's load is printed before and after, since the
times depend on it. No assertions: the tests check the numbers, this measures.

Beside trajplan's T stands TOPP-RA's (a test extra): the time-optimal timing of the planner's own path, as MoveIt
would time it. The path is the first way around the obstacles that trajplan's planner finds for the solve
(`trajplan.plan.route`, RRT-Connect then shortcuts, the solve's own random stream), or the straight line where that is
clear, interpolated through its waypoints by a cubic spline (`toppra.SplineInterpolator` over the joint-space arc
length) and timed under the same velocity, acceleration and effort limits (effort through trajplan's own inverse
dynamics, Coulomb friction as TOPP-RA's own term; viscous friction, which TOPP-RA's torque form cannot hold, left
out). TOPP-RA has no jerk limit, so its T is optimistic against trajplan's, which keeps the jerk limits too; and
its spline between the waypoints is not re-checked for collisions. trajplan's T is below it where optimising the
path pays.

With ``--robot URDF``, DIR is a folder of MoveIt problems instead (MotionBenchMaker's layout: ``<scene>/requestNNNN
.yaml`` beside ``<scene>/sceneNNNN.yaml``, searched recursively), each solved as ``trajplan solve --request --scene
--robot --margin M`` would (``--margin``, default 0: a grasp's goal nearly touches its object), with ``--limits
joint_limits.yaml`` as the task's ``limits_file`` where given (the spherized URDFs carry no acceleration or jerk
limits: without them a Panda's optimum is set by its torques).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

# One solve in a fresh interpreter: the result as one JSON line on stdout.
_ONE = r"""
import json, resource, sys, time, warnings
warnings.simplefilter("ignore")
import trajplan
from trajplan.plan.solve import reuse_freed_memory
reuse_freed_memory()


def toppra_duration(problem, seed):
    import numpy as np
    import toppra
    from toppra import algorithm, constraint
    from trajplan.plan.route import routes_around
    from trajplan.plan.solve import ROUTE_STREAM
    from trajplan.robot.dynamics import inverse_dynamics

    routes = routes_around(problem, np.random.default_rng([seed, ROUTE_STREAM]))
    if routes is None:
        waypoints = np.array([problem.start, problem.goal])
    elif not routes:
        return None
    else:
        segments = routes[0].segments
        waypoints = np.concatenate([segments[0], *(segment[1:] for segment in segments[1:])])
    length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1))])
    keep = np.concatenate([[True], np.diff(length) > 1e-9])
    path = toppra.SplineInterpolator(length[keep] / length[-1], waypoints[keep])
    limits, model = problem.limits, problem.robot
    both = lambda x: np.column_stack([-x, x]).clip(-1e12, 1e12)  # TOPP-RA takes no infinite bound
    coulomb = np.asarray(model.coulomb, dtype=float)

    def rigid(q, qd, qdd):  # the torque TOPP-RA expects: without Coulomb's term (its own) and viscous friction
        return inverse_dynamics(model, q, qd, qdd, problem.gravity) - coulomb * np.sign(qd) - model.viscous * qd

    constraints = [
        constraint.JointVelocityConstraint(both(limits.velocity)),
        constraint.JointAccelerationConstraint(both(limits.acceleration)),
        constraint.JointTorqueConstraint(rigid, both(limits.effort), coulomb),
    ]
    trajectory = algorithm.TOPPRA(constraints, path, parametrizer="ParametrizeConstAccel").compute_trajectory()
    return None if trajectory is None else float(trajectory.duration)


if len(sys.argv) > 2:  # a MoveIt problem: request, scene, robot, margin[, joint_limits.yaml]
    from trajplan.io.toml_task import moveit_task, with_task_overrides
    task = moveit_task(sys.argv[1], sys.argv[3], sys.argv[2])
    task = with_task_overrides(task, collision={"margin": float(sys.argv[4])}, limits_file=(sys.argv[5:] or [None])[0])
else:
    task = trajplan.load_task(sys.argv[1])
started = time.perf_counter()
result = trajplan.solve(task, raise_on_failure=False)
wall = time.perf_counter() - started
out = {"wall": wall, "success": result.success, "rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}
if result.success:
    check = trajplan.verify(result)
    out |= {"T": result.T, "ok": check.ok, "problems": list(check.problems[:2]),
            "clearance": None if result.clearance is None else result.clearance.distance,
            "search": result.history.search_time, "stages": len(result.history.stages),
            "route": result.history.route_time, "toppra": toppra_duration(result.problem, result.settings.seed)}
else:
    out |= {"reason": result.reason[:120]}
print(json.dumps(out))
"""


def _problems(
    folder: Path, robot: Path | None, margin: float, limits: Path | None = None
) -> list[tuple[str, list[str]]]:
    """(name, arguments of the one-solve script) of every task file, or with ``robot`` every MoveIt problem."""
    if robot is None:
        return [(p.stem, [str(p)]) for p in sorted(folder.glob("*.toml"))]
    problems = []
    for request in sorted(folder.rglob("request*.yaml")):
        scene = request.with_name(request.name.replace("request", "scene"))
        name = f"{request.parent.name}-{request.stem.removeprefix('request')}"
        extra = [] if limits is None else [str(limits.resolve())]
        problems.append((name, [str(request), str(scene), str(robot.resolve()), str(margin), *extra]))
    return problems


def main(
    folder: Path,
    selection: list[str],
    timeout: float,
    robot: Path | None = None,
    margin: float = 0.0,
    limits: Path | None = None,
) -> None:
    problems = _problems(folder, robot, margin, limits)
    tasks = [(n, a) for n, a in problems if not selection or any(s in n for s in selection)]
    print(f"load before: {os.getloadavg()[0]:.2f} (1 min)")
    header = ("T [s]", "TOPP-RA", "verify", "clear [m]", "wall [s]", "search", "route", "RSS")
    widths = (8, 8, 7, 10, 9, 7, 6, 8)
    print(f"{'task':34} {'outcome':10} " + " ".join(f"{h:>{w}}" for h, w in zip(header, widths)))
    solved, ratios = 0, []
    for name, arguments in tasks:
        started = time.perf_counter()
        try:
            done = subprocess.run(
                [sys.executable, "-c", _ONE, *arguments], capture_output=True, text=True, timeout=timeout, check=False
            )
        except subprocess.TimeoutExpired:
            print(f"{name:34} {'timeout':10} {'':>8} {'':>7} {'':>10} {time.perf_counter() - started:9.1f}")
            continue
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["?"])[-1]
            print(f"{name:34} {'error':10} {last[:60]}")
            continue
        r = json.loads(done.stdout.strip().splitlines()[-1])
        rss = f"{r['rss'] / 2**20:.0f} MB"
        if r["success"]:
            solved += r["ok"]
            clearance = "-" if r["clearance"] is None else f"{r['clearance']:.4f}"
            topp = "-" if r["toppra"] is None else f"{r['toppra']:.4f}"
            if r["toppra"] is not None:
                ratios.append(r["T"] / r["toppra"])
            print(
                f"{name:34} {'solved':10} {r['T']:8.4f} {topp:>8} {str(r['ok']):>7} {clearance:>10} {r['wall']:9.1f} "
                f"{r['search']:7.1f} {r['route']:6.1f} {rss:>8}"
            )
        else:
            blank = f"{'':>8} {'':>8} {'':>7} {'':>10}"
            print(f"{name:34} {'infeasible':10} {blank} {r['wall']:9.1f} {'':>7} {'':>6} {rss:>8}")
            print(f"    {r['reason']}")
    print(f"solved and verified: {solved} of {len(tasks)}")
    if ratios:
        print(f"T / T_TOPP-RA: median {statistics.median(ratios):.4f} over {len(ratios)} solved")
    print(f"load after: {os.getloadavg()[0]:.2f} (1 min)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a folder of task files (TOML)")
    parser.add_argument("names", nargs="*", help="only the tasks whose name contains one of these")
    parser.add_argument("--timeout", type=float, default=900.0, help="s per task (default 900)")
    parser.add_argument("--robot", type=Path, help="the robot's URDF: DIR holds MoveIt problems, not task files")
    parser.add_argument("--margin", type=float, default=0.0, help="m, with --robot (default 0)")
    parser.add_argument(
        "--limits", type=Path, help="with --robot: a MoveIt joint_limits.yaml (the robot's published limits)"
    )
    args = parser.parse_args()
    main(args.folder, args.names, args.timeout, args.robot, args.margin, args.limits)
