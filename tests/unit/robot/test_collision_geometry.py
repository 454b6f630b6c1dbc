"""The robot's own collision geometry: URDF <collision> primitives in body frames, and their poses at q.

Parsed primitives are checked against the file and against Pinocchio's geometry model (sizes), and
`collision_poses` against Pinocchio's `updateGeometryPlacements` at random configurations, on a small
hand-written arm (tests/data/collision_arm.urdf) and example-robot-data's UR5 and Panda.
"""

from __future__ import annotations

import dataclasses
import warnings
from importlib.metadata import distribution
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from trajplan.errors import RobotError
from trajplan.robot.chain import InertiaWarning
from trajplan.robot.dynamics import collision_poses, link_poses
from trajplan.robot.model import RobotModel, attach_payload, replace_joint_data
from trajplan.robot.urdf import load_robot

DATA = Path(__file__).resolve().parents[2] / "data"
ARM = DATA / "collision_arm.urdf"
# example-robot-data (a test dependency) installs its URDFs as package data, without a Python module;
# its meshes are found through package://example-robot-data/..., relative to the `share` folder.
SHARE = Path(str(distribution("example-robot-data").locate_file("cmeel.prefix/share")))
EXAMPLE_ROBOTS = SHARE / "example-robot-data" / "robots"
UR5 = EXAMPLE_ROBOTS / "ur_description" / "urdf" / "ur5_robot.urdf"
PANDA = EXAMPLE_ROBOTS / "panda_description" / "urdf" / "panda.urdf"
# The same Panda with each link's mesh replaced by a cylinder between two spheres (MoveIt's style).
PANDA_PRIMITIVES = EXAMPLE_ROBOTS / "panda_description" / "urdf" / "panda_collision.urdf"
# Same products of 4x4 transforms in double precision (measured gaps ~1e-16 m); 1e-9 m still catches any
# wrong frame, since a slip of origin or order moves a primitive by centimetres.
ATOL = 1e-9
PIN_SHAPES = {"Box": "box", "Sphere": "sphere", "Cylinder": "capsule"}


def _load(urdf: Path) -> RobotModel:
    with warnings.catch_warnings():
        # published inertias may be unrealisable: the loader warns, and that is tested elsewhere
        warnings.simplefilter("ignore", InertiaWarning)
        return load_robot(urdf)


def _pose(xyz: tuple[float, float, float], rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """A URDF <origin>: R = Rz(yaw) Ry(pitch) Rx(roll), i.e. extrinsic x-y-z, as scipy's "xyz"."""
    out = np.eye(4)
    out[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    out[:3, 3] = xyz
    return out


# --- parsing --------------------------------------------------------------------------------------


def test_the_hand_written_arm_is_read_primitive_by_primitive() -> None:
    geometry = _load(ARM).collision
    assert geometry.link == ("base", "pedestal", "l1", "l1", "l2", "cover", "finger_a", "finger_b")
    assert geometry.kind == ("box", "capsule", "capsule", "sphere", "box", "sphere", "box", "capsule")
    # base and pedestal (fixed) are the root; cover (fixed) rides on l2; the locked fingers on l3
    np.testing.assert_array_equal(geometry.body, [0, 0, 1, 1, 2, 2, 3, 3])
    expected_sizes = [
        [0.3, 0.2, 0.05],
        [0.06, 0.1, 0.0],
        [0.04, 0.3, 0.0],
        [0.05, 0.0, 0.0],
        [0.24, 0.05, 0.04],
        [0.03, 0.0, 0.0],
        [0.04, 0.01, 0.01],
        [0.005, 0.04, 0.0],
    ]
    np.testing.assert_array_equal(geometry.size, expected_sizes)  # the file's decimals, read exactly
    assert geometry.n_primitives == 8
    assert geometry.mesh_links == ("l3",)
    assert geometry.uncovered_links == ("l3", "tool")  # only a mesh; no <collision> at all


def test_primitives_of_merged_links_are_placed_in_their_body() -> None:
    """Poses composed by hand from the file's <origin>s (scipy for rpy), for links behind fixed and locked joints."""
    geometry = _load(ARM).collision
    expected = {
        "pedestal": _pose((0.01, -0.02, 0.05), (0, 0, 0.3)) @ _pose((0, 0, 0.05)),
        "cover": _pose((0.2, 0, 0.03), (0.5, -0.2, 0.7)) @ _pose((0.01, 0.02, 0.03)),
        "finger_b": _pose((0.05, -0.02, 0), (0, 0, -0.1)) @ _pose((0.02, 0, 0), (0.1, 0.2, -0.3)),
        "l1": _pose((0.15, 0, 0), (0, np.pi / 2, 0)),  # a link's own primitive: its <origin> alone
    }
    for link, pose in expected.items():
        k = geometry.link.index(link)
        np.testing.assert_allclose(geometry.pose[k], pose, rtol=0, atol=1e-15, err_msg=link)
    # every link knows its body and its frame there: l3's mesh-only link is body 3's own frame
    frames = dict(zip(geometry.link_names, geometry.link_frames, strict=True))
    bodies = dict(zip(geometry.link_names, geometry.link_bodies.tolist(), strict=True))
    assert bodies == {
        "base": 0, "pedestal": 0, "l1": 1, "l2": 2, "cover": 2, "l3": 3, "tool": 3, "finger_a": 3, "finger_b": 3
    }  # fmt: skip
    np.testing.assert_allclose(frames["cover"], _pose((0.2, 0, 0.03), (0.5, -0.2, 0.7)), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(frames["l3"], np.eye(4))


def test_example_robot_data_arms_are_meshes_but_for_the_small_parts() -> None:
    ur5 = _load(UR5).collision
    # every UR5 link collides as a mesh; the one primitive is ee_link's 1 cm box, on the last body
    assert ur5.kind == ("box",) and ur5.link == ("ee_link",) and ur5.body.tolist() == [6]
    assert set(ur5.mesh_links) == {f"{name}_link" for name in ("base", "shoulder", "upper_arm", "forearm")} | {
        f"wrist_{i}_link" for i in (1, 2, 3)
    }
    panda = _load(PANDA).collision
    # the Panda's links and hand are meshes; each locked finger has four boxes, on body 7
    assert panda.kind == ("box",) * 8 and panda.body.tolist() == [7] * 8
    assert panda.link == ("panda_leftfinger",) * 4 + ("panda_rightfinger",) * 4
    assert len(panda.mesh_links) == 9
    primitives = _load(PANDA_PRIMITIVES).collision
    assert primitives.n_primitives == 39 and primitives.mesh_links == ()
    assert primitives.kind.count("capsule") == 13 and primitives.kind.count("sphere") == 26


def test_a_model_keeps_its_geometry_read_only_through_replace_and_payload() -> None:
    robot = _load(ARM)
    replaced = replace_joint_data(robot, effort=[1.0, 2.0, 3.0])
    loaded = attach_payload(robot, 0.5, np.zeros(3), 1e-3 * np.eye(3))
    assert replaced.collision is robot.collision and loaded.collision is robot.collision
    geometry = robot.collision
    for field in dataclasses.fields(geometry):
        value = getattr(geometry, field.name)
        if isinstance(value, np.ndarray):
            assert not value.flags.writeable, field.name
    assert geometry.body.dtype.kind == "i" and geometry.link_bodies.dtype.kind == "i"


# --- against Pinocchio ----------------------------------------------------------------------------


def _pinocchio(urdf: Path, robot: RobotModel) -> tuple[pin.Model, pin.GeometryModel]:
    """Pinocchio's model and collision geometry, with the joints we lock (off the chain) locked at 0."""
    model = pin.buildModelFromUrdf(str(urdf))
    geometry = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION, package_dirs=[str(SHARE)])
    locked = [j for j in range(1, model.njoints) if model.names[j] not in robot.joint_names]
    if locked:
        model, geometry = pin.buildReducedModel(model, geometry, locked, pin.neutral(model))
    assert tuple(model.names[1:]) == robot.joint_names and model.nq == robot.n_dof  # no continuous joints
    return model, geometry


def _pin_primitives(model: pin.Model, geometry: pin.GeometryModel) -> list[tuple[int, str, str, np.ndarray]]:
    """(index, link, kind, size) of Pinocchio's primitives in file order, sizes in our convention."""
    out = []
    for g, obj in enumerate(geometry.geometryObjects):
        shape = type(obj.geometry).__name__
        if shape not in PIN_SHAPES:  # a mesh (BVHModel…), which we skip
            continue
        if shape == "Box":
            size = 2.0 * np.asarray(obj.geometry.halfSide)
        elif shape == "Sphere":
            size = np.array([obj.geometry.radius, 0.0, 0.0])
        else:
            size = np.array([obj.geometry.radius, 2.0 * obj.geometry.halfLength, 0.0])
        out.append((g, model.frames[obj.parentFrame].name, PIN_SHAPES[shape], size))
    return out


@pytest.mark.parametrize("urdf", [ARM, UR5, PANDA, PANDA_PRIMITIVES], ids=lambda p: p.stem)
def test_collision_poses_match_pinocchio(urdf: Path) -> None:
    robot = _load(urdf)
    model, geometry = _pinocchio(urdf, robot)
    primitives = _pin_primitives(model, geometry)
    ours = robot.collision
    assert [(link, kind) for _, link, kind, _ in primitives] == list(zip(ours.link, ours.kind, strict=True))
    # 1e-12 m: both read the same decimal text (hpp-fcl stores half sizes, exact in binary)
    np.testing.assert_allclose(ours.size, [size for *_, size in primitives], rtol=0, atol=1e-12)

    rng = np.random.default_rng(13)
    low, high = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    q = rng.uniform(low, high, size=(16, robot.n_dof))
    q[0] = 0.0  # the configuration at which locked joints are held
    data, geometry_data = model.createData(), geometry.createData()
    expected = np.empty((len(q), len(primitives), 4, 4))
    for s, state in enumerate(q):
        pin.updateGeometryPlacements(model, data, geometry, geometry_data, state)
        for k, (g, *_) in enumerate(primitives):
            expected[s, k] = geometry_data.oMg[g].homogeneous
    np.testing.assert_allclose(collision_poses(robot, q), expected, rtol=0, atol=ATOL)


def test_each_capsule_is_its_cylinder_with_caps() -> None:
    """The capsule's segment ends are Pinocchio's cylinder end centres, and its radius the cylinder's:
    so every point of the cylinder lies within the radius of the segment, and no more is added than the caps."""
    robot = _load(PANDA_PRIMITIVES)
    model, geometry = _pinocchio(PANDA_PRIMITIVES, robot)
    q = np.random.default_rng(2).uniform(robot.lower, robot.upper, size=robot.n_dof)
    data, geometry_data = model.createData(), geometry.createData()
    pin.updateGeometryPlacements(model, data, geometry, geometry_data, q)
    cylinders = [
        (g, obj) for g, obj in enumerate(geometry.geometryObjects) if type(obj.geometry).__name__ == "Cylinder"
    ]
    poses = collision_poses(robot, q)
    capsules = [k for k, kind in enumerate(robot.collision.kind) if kind == "capsule"]
    assert len(capsules) == len(cylinders) == 13
    for k, (g, obj) in zip(capsules, cylinders, strict=True):
        radius, length = robot.collision.size[k, :2]
        ours = poses[k] @ np.array([[0, 0, -length / 2, 1], [0, 0, length / 2, 1]]).T
        half = obj.geometry.halfLength
        theirs = geometry_data.oMg[g].homogeneous @ np.array([[0, 0, -half, 1], [0, 0, half, 1]]).T
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=ATOL)
        assert radius == obj.geometry.radius


def test_collision_poses_are_batched_with_batch_axes_first() -> None:
    robot = _load(ARM)
    q = np.random.default_rng(5).uniform(robot.lower, robot.upper, size=(3, 4, robot.n_dof))
    poses = collision_poses(robot, q)
    assert poses.shape == (3, 4, robot.collision.n_primitives, 4, 4)
    bodies = link_poses(robot, q)
    for k, b in enumerate(robot.collision.body):
        carrier = np.broadcast_to(np.eye(4), (3, 4, 4, 4)) if b == 0 else bodies[..., b - 1, :, :]
        # the same product, one primitive at a time: equal but for the summation order of a 4x4 product
        np.testing.assert_allclose(poses[..., k, :, :], carrier @ robot.collision.pose[k], rtol=0, atol=1e-15)
    np.testing.assert_allclose(collision_poses(robot, q[1, 2]), poses[1, 2], rtol=0, atol=1e-15)


# --- bad input --------------------------------------------------------------------------------------

ONE_LINK = """<?xml version="1.0"?>
<robot name="bad">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="l1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
  <link name="l1">
    <collision>
      <origin xyz="0.1 0 0"/>
      {collision}
    </collision>
  </link>
</robot>
"""


@pytest.mark.parametrize(
    ("collision", "place", "expected", "got"),
    [
        ('<geometry><box size="0.1 0.2"/></geometry>', "<box size>", "3 finite numbers > 0", "'0.1 0.2'"),
        ('<geometry><box size="0.1"/></geometry>', "<box size>", "3 finite numbers > 0", "'0.1'"),
        ('<geometry><box size="0.1 nan 0.1"/></geometry>', "<box size>", "3 finite numbers > 0", "'0.1 nan 0.1'"),
        ('<geometry><box size="0.1 0 0.1"/></geometry>', "<box size>", "3 finite numbers > 0", "'0.1 0 0.1'"),
        ("<geometry><box/></geometry>", "<box size>", "3 finite numbers > 0", "'none'"),
        ('<geometry><sphere radius="-0.1"/></geometry>', "<sphere radius>", "a finite number > 0", "'-0.1'"),
        ('<geometry><sphere radius="inf"/></geometry>', "<sphere radius>", "a finite number > 0", "'inf'"),
        ('<geometry><cylinder radius="0.1"/></geometry>', "<cylinder length>", "a finite number > 0", "'none'"),
        (
            '<geometry><cylinder radius="0.1" length="0"/></geometry>',
            "<cylinder length>",
            "a finite number > 0",
            "'0'",
        ),
        ('<geometry><cylinder radius="x" length="1"/></geometry>', "<cylinder radius>", "a finite number > 0", "'x'"),
        ("<geometry></geometry>", "<geometry>", "one of <box>, <sphere>, <cylinder>, <mesh>", "'none'"),
        (
            '<geometry><sphere radius="0.1"/><box size="1 1 1"/></geometry>',
            "<geometry>",
            "one of <box>, <sphere>, <cylinder>, <mesh>",
            "'<sphere> <box>'",
        ),
        (
            '<geometry><capsule radius="0.1" length="1"/></geometry>',
            "<geometry>",
            "one of <box>, <sphere>, <cylinder>, <mesh>",
            "'<capsule>'",
        ),
        ("", "", "a <geometry>", "'none'"),
    ],
)
def test_a_bad_primitive_is_refused_naming_file_link_and_attribute(
    tmp_path: Path, collision: str, place: str, expected: str, got: str
) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text(ONE_LINK.format(collision=collision))
    with pytest.raises(RobotError) as caught:
        load_robot(path)
    field = f"link 'l1' <collision>{' ' + place if place else ''}"
    assert str(caught.value) == f"{path}: {field}: expected {expected} (line 11), got {got}"


def test_two_geometries_in_one_collision_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "bad.urdf"
    twice = '<geometry><sphere radius="0.1"/></geometry><geometry><box size="1 1 1"/></geometry>'
    path.write_text(ONE_LINK.format(collision=twice))
    with pytest.raises(RobotError, match=r"link 'l1' <collision> <geometry>: expected at most one <geometry>"):
        load_robot(path)


def test_a_mesh_is_never_read(tmp_path: Path) -> None:
    path = tmp_path / "mesh.urdf"
    path.write_text(ONE_LINK.format(collision='<geometry><mesh filename="gone.stl" scale="nan"/></geometry>'))
    geometry = load_robot(path).collision
    assert geometry.n_primitives == 0 and geometry.pose.shape == (0, 4, 4) and geometry.size.shape == (0, 3)
    assert geometry.mesh_links == ("l1",) and geometry.uncovered_links == ("base", "l1")
    assert collision_poses(load_robot(path), np.zeros((5, 1))).shape == (5, 0, 4, 4)
