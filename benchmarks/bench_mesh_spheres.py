"""Fit spheres to example-robot-data's Panda collision meshes: count, largest overshoot and time per link.

PYTHONPATH=. python benchmarks/bench_mesh_spheres.py
"""

from __future__ import annotations

import time
from importlib.metadata import distribution
from pathlib import Path

import trimesh

from trajplan.robot.meshes import DEFAULT_MESH_SPHERES
from trajplan.robot.spheres import fit_spheres, overshoot

ROBOTS = Path(str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")))
COLLISION = ROBOTS / "panda_description" / "meshes" / "collision"

total = 0.0
for name in ("link0", "link1", "link2", "link3", "link4", "link5", "link6", "link7", "hand"):
    mesh = trimesh.load(COLLISION / f"{name}.stl", force="mesh")
    start = time.perf_counter()
    spheres = fit_spheres(mesh.vertices, mesh.faces, DEFAULT_MESH_SPHERES)
    seconds = time.perf_counter() - start
    total += seconds
    reach = 1e3 * overshoot(spheres, mesh.vertices)
    print(f"{name}: {len(mesh.faces)} triangles, {len(spheres)} spheres, overshoot {reach:.1f} mm, {seconds:.2f} s")
print(f"Panda: {total:.2f} s")
