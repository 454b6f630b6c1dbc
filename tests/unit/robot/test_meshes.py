"""A link's meshes read and fitted (`trajplan.robot.meshes`): the collision <origin> and <mesh scale> applied, a
missing or oversized mesh one line naming the URDF, the link and the path, the cache refitting a corrupt entry, and
the fits a result stores read back.

Meshes: trimesh's box written as STL beside a test URDF, and example-robot-data's Panda (a test dependency).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from data.urdfs import PANDA, load_quietly

from trajplan.errors import RobotError
from trajplan.robot.meshes import fit_link, fits_from_json, fits_to_json
from trajplan.robot.urdf import load_robot

ARM = """<robot name="boxarm">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  <link name="l1">
    <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <collision><origin xyz="0.1 0.2 0.3" rpy="0.4 -0.5 0.6"/>
      <geometry><mesh filename="{filename}"{scale}/></geometry></collision>
  </link>
</robot>
"""


def _arm(tmp_path: Path, filename: str = "meshes/box.stl", scale: str = ' scale="2 1 0.5"') -> Path:
    (tmp_path / "meshes").mkdir(exist_ok=True)
    trimesh.creation.box(extents=(0.2, 0.1, 0.4)).export(tmp_path / "meshes" / "box.stl")
    path = tmp_path / "arm.urdf"
    path.write_text(ARM.format(filename=filename, scale=scale))
    return path


def test_the_collision_origin_and_the_mesh_scale_apply(tmp_path: Path) -> None:
    model = load_robot(_arm(tmp_path))
    fit = fit_link(model, "l1", 6, cache=tmp_path / "cache")
    assert fit.files == (str(tmp_path / "meshes" / "box.stl"),) and len(fit.spheres) <= 6
    # the box's corners scaled, then placed by the <origin> in the link's frame (`mesh.origin`, read by yourdfpy)
    corners = trimesh.creation.box(extents=(0.2, 0.1, 0.4)).vertices * (2.0, 1.0, 0.5)
    origin = model.collision.meshes[0].origin
    placed = corners @ origin[:3, :3].T + origin[:3, 3]
    gaps = np.linalg.norm(placed[:, None] - fit.spheres[None, :, :3], axis=-1) - fit.spheres[None, :, 3]
    assert np.all(gaps.min(axis=1) <= 0)
    # and tight: the scaled box is 0.4 × 0.1 × 0.2, so no sphere needs a radius beyond its half diagonal
    assert fit.spheres[:, 3].max() <= 0.5 * np.linalg.norm((0.4, 0.1, 0.2)) + 1e-9


def test_a_missing_mesh_is_one_line_naming_the_urdf_the_link_and_the_resolved_path(tmp_path: Path) -> None:
    urdf = _arm(tmp_path, filename="package://arm/meshes/gone.stl")
    with pytest.raises(RobotError) as caught:
        fit_link(load_robot(urdf), "l1", 6, cache=tmp_path / "cache")
    message = str(caught.value)
    assert "\n" not in message and message.startswith(f"{urdf}: link 'l1' <collision> <mesh filename=")
    assert "package://arm/meshes/gone.stl" in message and "an existing mesh file" in message
    # where no candidate exists, the first one yourdfpy tries: beside the URDF, without the package's name
    assert f"resolved to {tmp_path / 'meshes' / 'gone.stl'}, got No such file or directory (ENOENT)" in message


def test_a_mesh_above_the_size_bound_is_refused_before_it_is_read(tmp_path: Path) -> None:
    urdf = _arm(tmp_path, filename="meshes/huge.stl")
    with open(tmp_path / "meshes" / "huge.stl", "wb") as stream:
        stream.truncate(10_000_001)  # sparse: refused by its size alone
    with pytest.raises(RobotError, match=r"link 'l1' .*a mesh file of at most 10000000 bytes.*10000001 bytes"):
        fit_link(load_robot(urdf), "l1", 6, cache=tmp_path / "cache")


def test_a_bad_scale_is_refused_when_the_mesh_is_needed(tmp_path: Path) -> None:
    model = load_robot(_arm(tmp_path, scale=' scale="1 -1 1"'))  # the URDF loads: nothing needs the mesh yet
    with pytest.raises(RobotError, match=r"arm\.urdf: link 'l1' <mesh scale>: expected 1 or 3 finite numbers > 0"):
        fit_link(model, "l1", 6, cache=tmp_path / "cache")


def test_a_corrupt_cache_entry_is_refitted_never_trusted(tmp_path: Path) -> None:
    model = load_quietly(PANDA)
    cache = tmp_path / "cache"
    first = fit_link(model, "panda_link7", 8, cache=cache)
    (entry,) = (cache / "mesh-spheres").iterdir()
    good = json.loads(entry.read_text())
    shrunk = good | {"spheres": [[x, y, z, 0.5 * r] for x, y, z, r in good["spheres"]]}  # valid JSON, wrong cover
    for corrupt in ("{not json", json.dumps(shrunk), json.dumps(good | {"spheres": [[0, 0, 0]]})):
        entry.write_text(corrupt)
        again = fit_link(model, "panda_link7", 8, cache=cache)
        assert np.array_equal(again.spheres, first.spheres)
        assert json.loads(entry.read_text()) == good  # replaced by the refit
    # a good entry is used: the fit then comes from the cache, identical
    assert np.array_equal(fit_link(model, "panda_link7", 8, cache=cache).spheres, first.spheres)


def test_stored_fits_read_back_and_refuse_what_they_are_not(tmp_path: Path) -> None:
    fit = fit_link(load_robot(_arm(tmp_path)), "l1", 4, cache=tmp_path / "cache")
    (back,) = fits_from_json(fits_to_json((fit,))).values()
    assert back.link == "l1" and back.files == fit.files and back.sha256 == fit.sha256
    assert np.array_equal(back.spheres, fit.spheres) and back.overshoot == fit.overshoot
    for bad in (b"[]", b'{"links": [{"link": "l1"}]}', b'{"links": [{"link": "l1", "spheres": [[0, 0, 0, -1]]}]}'):
        with pytest.raises(ValueError):
            fits_from_json(bad)
