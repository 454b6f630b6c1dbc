"""Time the exact distances of robot spheres and capsules to cylinder obstacles against capsule obstacles of the same
size (trajplan/robot/collision.py, `primitive_distances`): ms per 100 000 (primitive, obstacle, sample) triples.

    PYTHONPATH=. python benchmarks/bench_cylinder.py
"""

from __future__ import annotations

import time

import numpy as np

from trajplan.robot.collision import Capsules, Cylinders, Obstacles, Spheres, primitive_distances

N_SAMPLES, N_PRIMITIVES, N_OBSTACLES = 1000, 10, 10  # 100 000 triples per kind of robot primitive
REPEATS = 5


def main() -> None:
    rng = np.random.default_rng(0)
    a = rng.uniform(-0.3, 0.3, (N_OBSTACLES, 3))
    b, radius = a + rng.normal(size=(N_OBSTACLES, 3)) * 0.3, rng.uniform(0.05, 0.3, N_OBSTACLES)
    centers = rng.uniform(-1.0, 1.0, (N_SAMPLES, N_PRIMITIVES, 3))
    ends = rng.uniform(-1.0, 1.0, (N_SAMPLES, N_PRIMITIVES, 3))
    robot = {
        "spheres": (
            Spheres(centers, np.full(N_PRIMITIVES, 0.05)),
            Capsules(np.zeros((N_SAMPLES, 0, 3)), np.zeros((N_SAMPLES, 0, 3)), np.zeros(0)),
        ),  # fmt: skip
        "capsules": (
            Spheres(np.zeros((N_SAMPLES, 0, 3)), np.zeros(0)),
            Capsules(ends, ends + rng.normal(size=ends.shape) * 0.3, np.full(N_PRIMITIVES, 0.05)),
        ),  # fmt: skip
    }
    for kind, obstacles in (("capsule", Obstacles(capsules=Capsules(a, b, radius))),
                            ("cylinder", Obstacles(cylinders=Cylinders(a, b, radius)))):  # fmt: skip
        for name, (spheres, capsules) in robot.items():
            primitive_distances(spheres, capsules, obstacles)  # warm
            best = np.inf
            for _ in range(REPEATS):
                start = time.perf_counter()
                d = primitive_distances(spheres, capsules, obstacles).distance
                best = min(best, time.perf_counter() - start)
            inside = float(np.mean(d < 0))
            print(f"robot {name:8s} vs {kind:8s}: {best * 1e3:7.1f} ms per 100k triples ({inside:.0%} overlapping)")


if __name__ == "__main__":
    main()
