"""`verify_result`'s check of the meshes behind a result's stored spheres: a mesh whose bytes changed since the solve
is named, one that is gone is not (a result travels without its meshes)."""

from __future__ import annotations

import hashlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from trajplan.io.result import _mesh_problems
from trajplan.robot.meshes import FittedLink


def _solution(files: list[Path], sha256: list[str]) -> SimpleNamespace:
    fit = FittedLink("link1", tuple(str(f) for f in files), tuple(sha256), np.array([[0.0, 0.0, 0.0, 0.1]]), 0.01)
    return SimpleNamespace(problem=SimpleNamespace(fits=(fit,)))


def test_a_mesh_changed_since_the_solve_is_named_and_a_missing_one_is_not(tmp_path: Path) -> None:
    same, changed, gone = (tmp_path / name for name in ("same.stl", "changed.stl", "gone.stl"))
    for path in (same, changed):
        path.write_bytes(b"solid link\nendsolid link\n")
    digest = hashlib.sha256(b"solid link\nendsolid link\n").hexdigest()
    assert _mesh_problems(_solution([same, gone], [digest, digest])) == ()
    changed.write_bytes(b"solid link\n  facet\nendsolid link\n")
    (problem,) = _mesh_problems(_solution([same, changed, gone], [digest] * 3))
    assert problem == (
        f"/files/mesh_spheres: link 'link1': the mesh {changed} changed since the solve (its SHA-256 differs): the "
        "stored spheres were fitted to the one before"
    )
    assert _mesh_problems(SimpleNamespace(problem=None)) == ()  # a result read without binding
