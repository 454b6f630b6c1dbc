"""Sweep the weight of time α on the thesis's example 1 and plot T and J against it (Bendali 2012, figure 4.6).

    python examples/sweep_alpha.py [OUTPUT_DIR] [--quick]

For each α, one solve of tasks/thesis/ex1-ibm7535-alpha0.5.toml with that α (the task is otherwise unchanged);
prints a table and writes ``sweep_alpha.png`` into OUTPUT_DIR (default: outputs/sweep-alpha). ``--quick`` uses a
small search (30 individuals, 20 generations) that runs in a few seconds; the full default search is what the
README's results table used.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import trajplan

TASK = Path(__file__).resolve().parent.parent / "tasks" / "thesis" / "ex1-ibm7535-alpha0.5.toml"
ALPHAS = (0.25, 0.5, 0.75, 1.0)


def sweep(alphas: tuple[float, ...], **overrides: int) -> list[trajplan.Solution]:
    """One solve per α; the robot is read once and shared by every solve."""
    task = trajplan.load_task(TASK)
    robot = trajplan.load_robot(task.robot_path, task.tip_link)
    return [
        trajplan.solve(
            dataclasses.replace(task, objective=dataclasses.replace(task.objective, alpha=a)), robot, **overrides
        )
        for a in alphas
    ]


def plot(alphas: tuple[float, ...], solutions: list[trajplan.Solution], path: Path) -> Path:
    """T and J against α, and each solution's peak torque use, on one page."""
    fig = Figure(figsize=(9.0, 3.5))
    ax_t, ax_u = fig.subplots(1, 2)
    ax_t.plot(alphas, [s.T for s in solutions], "o-", label="T [s]")
    ax_t.plot(alphas, [s.J for s in solutions], "s--", label="J")
    ax_t.set_xlabel("α (weight of time)")
    ax_t.legend()
    ax_t.grid(True, alpha=0.3)
    usage = np.array([s.usage.effort for s in solutions])  # (n_alpha, n_dof)
    for i, name in enumerate(solutions[0].joint_names):
        ax_u.plot(alphas, usage[:, i], "o-", label=f"joint {name}")
    ax_u.set_xlabel("α")
    ax_u.set_ylabel("max |τ| / τmax")
    ax_u.legend()
    ax_u.grid(True, alpha=0.3)
    fig.suptitle("Bendali 2012, example 1: time against effort")
    fig.savefig(path, dpi=120)
    return path


def main(argv: list[str]) -> None:
    quick = "--quick" in argv
    args = [a for a in argv if a != "--quick"]
    output = Path(args[0]) if args else Path("outputs") / "sweep-alpha"
    output.mkdir(parents=True, exist_ok=True)
    solutions = sweep(ALPHAS, **({"population": 30, "generations": 20} if quick else {}))
    print(f"{'alpha':>6} {'T [s]':>8} {'J':>8}  binding")
    for a, s in zip(ALPHAS, solutions):
        print(f"{a:6.2f} {s.T:8.4f} {s.J:8.4f}  {s.binding}")
    print(plot(ALPHAS, solutions, output / "sweep_alpha.png"))


if __name__ == "__main__":
    main(sys.argv[1:])
