"""trajplan against Ruckig on kinematic-only rest-to-rest motions of the UR5 and the Panda: T / T_Ruckig.

Run: ``python benchmarks/bench_ruckig.py [--tasks N] [--seed S] [--knots K] [--robots panda,ur5]`` (needs the test
extra: ruckig and example-robot-data).

With α = 1 (minimum time), ``ends = "acceleration"`` (q̇ = q̈ = 0 at both ends, as Ruckig's target state) and only
velocity, acceleration and jerk limits binding, Ruckig's synchronised time-optimal trajectory is the true minimum T
(each joint's own minimum time, the largest of them, outside Ruckig's blocked intervals): T / T_Ruckig ≥ 1, and the
closer to 1 the better. The effort limits stay the URDF's; a task where trajplan finds an effort limit binding is
reported as such (its T may then rightly exceed Ruckig's, which knows no torques). Start and goal are drawn
uniformly in the middle 80 % of each joint's position range (seeded). Both planners run in this process, one after
the other, on the same limits. No assertions: tests check the numbers, this measures.

Limits:
- Panda: Franka Emika's published joint limits (Franka Control Interface documentation, "Robot and interface
  specifications"): q̇max = 2.175 (joints 1-4) and 2.61 rad/s (5-7), q̈max = 15, 7.5, 10, 12.5, 15, 20, 20 rad/s²,
  q⃛max = 7500, 3750, 5000, 6250, 7500, 10000, 10000 rad/s³.
- UR5 (CB3): q̇max = π rad/s on every joint (UR5 user manual: 180 °/s); q̈max = 10 rad/s², the value of
  ur_moveit_config's joint_limits.yaml (Universal Robots publish no acceleration limit: the controller limits
  torque); q⃛max = 100 rad/s³, chosen here (Universal Robots publish no jerk limit).
"""

from __future__ import annotations

import argparse
import time
from importlib.metadata import distribution
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory

from trajplan.io.toml_task import load_task
from trajplan.plan.solve import reuse_freed_memory, solve_problem
from trajplan.problem.bind import build_problem
from trajplan.robot.urdf import load_robot

ROBOTS = Path(str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")))
PANDA_VELOCITY = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
CASES = {
    "panda": (
        ROBOTS / "panda_description" / "urdf" / "panda.urdf",
        PANDA_VELOCITY,
        [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0],
        [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0],
    ),
    "ur5": (ROBOTS / "ur_description" / "urdf" / "ur5_robot.urdf", [np.pi] * 6, [10.0] * 6, [100.0] * 6),
}


def ruckig_duration(start: np.ndarray, goal: np.ndarray, v: list, a: list, j: list) -> float:
    """Ruckig's time-optimal rest-to-rest duration (q̇ = q̈ = 0 at both ends), s."""
    n = start.size
    inp = InputParameter(n)
    inp.current_position, inp.target_position = list(start), list(goal)
    inp.current_velocity = inp.current_acceleration = inp.target_velocity = inp.target_acceleration = [0.0] * n
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = v, a, j
    trajectory = Trajectory(n)
    if Ruckig(n).calculate(inp, trajectory) != Result.Working:
        raise RuntimeError("Ruckig failed")
    return trajectory.duration


def task_text(urdf: Path, start: np.ndarray, goal: np.ndarray, v: list, a: list, j: list, knots: int) -> str:
    def vector(x) -> str:
        return "[" + ", ".join(repr(float(value)) for value in x) + "]"

    return (
        f'name = "bench"\nrobot = "{urdf.as_posix()}"\n[motion]\nends = "acceleration"\n'
        f"start = {vector(start)}\ngoal = {vector(goal)}\n"
        f"[limits]\nvelocity = {vector(v)}\nacceleration = {vector(a)}\njerk = {vector(j)}\n"
        f"[optimizer]\nrefine_knots = {knots}\n"
    )


def main(n_tasks: int, seed: int, knots: int, robots: list[str]) -> None:
    reuse_freed_memory()  # as `trajplan solve` does: this process is the benchmark's own
    rng = np.random.default_rng(seed)
    header = ("robot", "task", "T_Ruckig [s]", "T [s]", "T/T_Ruckig", "binding", "solve [s]")
    print("{:6} {:>4} {:>12} {:>9} {:>10} {:>22} {:>9}".format(*header))
    ratios: dict[str, list[float]] = {}
    with TemporaryDirectory() as folder:
        for name, (urdf, v, a, j) in CASES.items():
            robot = load_robot(urdf)
            low, high = robot.lower, robot.upper
            for k in range(n_tasks):
                # drawn whether or not the robot is run, so that a task is the same one in every selection
                start, goal = (low + (high - low) * rng.uniform(0.1, 0.9, robot.n_dof) for _ in range(2))
                if name not in robots:
                    continue
                path = Path(folder) / f"{name}-{k}.toml"
                path.write_text(task_text(urdf, start, goal, v, a, j, knots))
                task = load_task(path)
                problem = build_problem(task, robot)
                reference = ruckig_duration(problem.start, problem.goal, v, a, j)
                started = time.perf_counter()
                solution = solve_problem(problem)
                seconds = time.perf_counter() - started
                ratio = solution.T / reference
                ratios.setdefault(name, []).append(ratio)
                print(
                    f"{name:6} {k:4d} {reference:12.6f} {solution.T:9.6f} {ratio:10.5f} {solution.binding:>22} "
                    f"{seconds:9.1f}",
                    flush=True,
                )
    for name, values in ratios.items():
        print(f"{name}: T/T_Ruckig median {np.median(values):.5f}, worst {max(values):.5f} over {len(values)} tasks")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=5, help="random tasks per robot (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the start and goal draws (default 0)")
    parser.add_argument("--knots", type=int, default=17, help="optimizer.refine_knots (default 17, the task default)")
    parser.add_argument("--robots", default="panda,ur5", help="comma-separated robots to run (default panda,ur5)")
    args = parser.parse_args()
    main(args.tasks, args.seed, args.knots, args.robots.split(","))
