"""Throughput of `trajplan.dynamics.inverse_dynamics` against Pinocchio's C++ RNEA, on one thread.

Run: ``python benchmarks/bench_dynamics.py``. Prints states/s for the PUMA 560 of ``robots/`` (when
present) and the Franka Panda of example-robot-data (fingers locked), for batches of 100 to 100,000
states: trajplan, ``pin.rnea`` called in a Python loop, and ``pin.rneaInParallel`` with one thread.
No assertions: tests check the numbers, this measures speed.
"""

from __future__ import annotations

import os

# One BLAS thread, so that trajplan's constant-matrix products run on one core like Pinocchio's
# one-thread run; set before numpy is imported. Override by exporting the variable yourself.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable  # noqa: E402
from importlib.metadata import distribution  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from trajplan.plan.solve import reuse_freed_memory
from trajplan.robot.chain import InertiaWarning
from trajplan.robot.dynamics import inverse_dynamics
from trajplan.robot.urdf import load_robot

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE_ROBOTS = Path(
    str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots"))
)
BATCHES = (100, 1_000, 10_000, 100_000)
LOOP_LIMIT = 10_000  # states: pin.rnea from Python is ~µs per call, beyond this it only costs time
MIN_SECONDS = 0.3  # s of repeats per measurement, best time kept (less noise on a shared machine)


def _best(run: Callable[[], object]) -> float:
    """Best wall time of repeated calls, repeating for at least MIN_SECONDS (and at least 3 times)."""
    times: list[float] = []
    while len(times) < 3 or sum(times) < MIN_SECONDS:
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return min(times)


def _pin_q(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration (columns): a continuous joint is (cos q, sin q)."""
    out = np.empty((model.nq, q.shape[0]))
    for j in range(1, model.njoints):
        idx = model.idx_qs[j]
        if model.nqs[j] == 2:
            out[idx], out[idx + 1] = np.cos(q[:, j - 1]), np.sin(q[:, j - 1])
        else:
            out[idx] = q[:, j - 1]
    return out


def bench(urdf: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InertiaWarning)  # the thesis's PUMA inertias are not realisable
        robot = load_robot(urdf)
    model = pin.buildModelFromUrdf(str(urdf))
    locked = [j for j in range(1, model.njoints) if model.names[j] not in robot.joint_names]
    if locked:
        model = pin.buildReducedModel(model, locked, pin.neutral(model))
    data, pool = model.createData(), pin.ModelPool(model, 1)
    print(f"\n{robot.name} ({robot.n_dof} joints, {urdf.name})")
    print(
        f"{'states':>8} {'trajplan':>12} {'pin.rnea loop':>14} {'pin parallel(1)':>16} {'vs loop':>8} {'vs par(1)':>9}"
    )
    rng = np.random.default_rng(0)
    for n_states in BATCHES:
        q, qd, qdd = rng.uniform(-2.0, 2.0, size=(3, n_states, robot.n_dof))
        ours = _best(lambda q=q, qd=qd, qdd=qdd: inverse_dynamics(robot, q, qd, qdd))
        cols = [np.asfortranarray(x) for x in (_pin_q(model, q), qd.T, qdd.T)]
        parallel = _best(lambda cols=cols: pin.rneaInParallel(1, pool, *cols))
        if n_states <= LOOP_LIMIT:
            states = list(zip(np.ascontiguousarray(cols[0].T), qd, qdd, strict=True))
            loop = _best(lambda states=states: [pin.rnea(model, data, *s) for s in states])
            loop_text, ratio_text = f"{n_states / loop:14.3g}", f"{loop / ours:8.2f}"
        else:
            loop_text, ratio_text = f"{'-':>14}", f"{'-':>8}"
        print(
            f"{n_states:8d} {n_states / ours:12.3g} {loop_text} {n_states / parallel:16.3g} "
            f"{ratio_text} {parallel / ours:9.2f}"
        )


def main() -> None:
    reuse_freed_memory()  # the allocator setting every solve runs with
    print("states/s (higher is better); ratios > 1 mean trajplan is faster")
    print(f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}")
    puma = ROOT / "robots" / "puma560.urdf"
    if puma.is_file():
        bench(puma)
    else:
        print(f"\n{puma} not found: PUMA 560 skipped")
    bench(EXAMPLE_ROBOTS / "panda_description" / "urdf" / "panda.urdf")


if __name__ == "__main__":
    main()
