"""Time one population evaluation: profile, admissible set of T, criterion and exact best T.

Run: ``python benchmarks/bench_fitness.py``. 100 individuals x 101 samples x 6 joints, the dynamics
replaced by synthetic h, G arrays of the right shape (and, when trajplan.dynamics and
robots/puma560.urdf are available, timed for comparison on the same 10,100 states).
"""

from __future__ import annotations

import timeit
from pathlib import Path

import numpy as np

from trajplan.admissible import admissible_durations, torque_band
from trajplan.criterion import best_duration, criterion_coefficients
from trajplan.profile import profile_derivatives, quadrature_weights, xi_grid

N_POP, N_XI, N_DOF, N_KNOTS, N_MOTION = 100, 101, 6, 5, 5
REPEAT, NUMBER = 7, 20
ROOT = Path(__file__).resolve().parent.parent


def population(rng: np.random.Generator):
    start, goal = np.zeros(N_DOF), np.linspace(0.5, 2.0, N_DOF)  # rad
    path = np.linspace(start, goal, N_KNOTS) + rng.normal(0.0, 0.2, (N_POP, N_KNOTS, N_DOF))
    path[:, 0], path[:, -1] = start, goal
    inner = np.sort(np.linspace(0.25, 0.75, N_MOTION - 2) + rng.uniform(-0.1, 0.1, (N_POP, N_MOTION - 2)), axis=1)
    motion = np.concatenate([np.zeros((N_POP, 1)), inner, np.ones((N_POP, 1))], axis=1)
    return path, motion


def best_ms(function) -> float:
    return min(timeit.repeat(function, number=NUMBER, repeat=REPEAT)) / NUMBER * 1e3


def main() -> None:
    rng = np.random.default_rng(2012)
    path, motion = population(rng)
    xi, weights = xi_grid(N_XI), quadrature_weights(N_XI)
    limits = dict(
        lower=np.full(N_DOF, -np.pi),
        upper=np.full(N_DOF, np.pi),
        velocity=np.full(N_DOF, 8.0),
        acceleration=np.full(N_DOF, 10.0),
        jerk=np.full(N_DOF, 30.0),
        effort=np.full(N_DOF, 100.0),
        coulomb=np.full(N_DOF, 2.0),
        viscous=np.full(N_DOF, 1.0),
    )
    Q, lam = profile_derivatives(path, motion, xi)
    h = 5.0 * Q.second + rng.normal(0.0, 1.0, Q.second.shape)  # N·m at T = 1 s: inertia-like
    G = 30.0 * np.cos(Q.value)  # N·m: gravity-like

    def stage_profile():
        return profile_derivatives(path, motion, xi)

    def stage_admissible():
        return admissible_durations(Q.value, Q.first, Q.second, Q.third, lam.first, h, G, **limits)

    A = stage_admissible()

    def stage_criterion():
        band = torque_band(Q.first, h, G, effort=limits["effort"], coulomb=limits["coulomb"], viscous=limits["viscous"])
        coefficients = criterion_coefficients(band.h_bar, band.k_bar, band.g_bar, Q.first / limits["velocity"], weights)
        return best_duration(coefficients, A, 0.5, 0.5)

    def everything():
        stage_profile()
        stage_admissible()
        stage_criterion()

    print(f"population {N_POP} x {N_XI} samples x {N_DOF} joints; feasible {np.count_nonzero(A.feasible)}/{N_POP}")
    times = {
        "profile (splines, chain rule)": best_ms(stage_profile),
        "admissible set of T": best_ms(stage_admissible),
        "criterion + exact best T": best_ms(stage_criterion),
        "all three": best_ms(everything),
    }
    for name, ms in times.items():
        print(f"  {name:32s} {ms:7.2f} ms per evaluation")
    try:
        from trajplan.dynamics import gravity_torques, rigid_body_torques
        from trajplan.robot import load_robot

        robot = load_robot(ROOT / "robots" / "puma560.urdf")
        states = [x.reshape(-1, N_DOF) for x in (Q.value, Q.first, Q.second)]
        ms = best_ms(lambda: (rigid_body_torques(robot, *states), gravity_torques(robot, states[0])))
        print(f"  {'inverse dynamics (h and G)':32s} {ms:7.2f} ms on the same {N_POP * N_XI} states")
    except (ImportError, FileNotFoundError, TypeError, AttributeError) as err:
        print(f"  dynamics not available ({type(err).__name__}: {err})")


if __name__ == "__main__":
    main()
