"""Batched Newton–Euler against analytic models, its own per-state loop, and the power identity; the collision
primitives' poses at q against Pinocchio's geometry placements (tests/data/collision_arm.urdf, example-robot-data's
UR5 and Panda)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from data.urdfs import COLLISION_ARM, EXAMPLE_SHARE, PANDA, PANDA_PRIMITIVES, UR5, load_quietly

from trajplan.robot.dynamics import (
    collision_poses,
    friction_torques,
    gravity_torques,
    inverse_dynamics,
    link_poses,
    rigid_body_torques,
    tip_pose,
    torque_terms,
)
from trajplan.robot.model import RobotModel, replace_joint_data
from trajplan.robot.urdf import load_robot

G = 9.81  # m/s²


def _write(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "arm.urdf"
    path.write_text(f'<?xml version="1.0"?>\n<robot name="arm">\n  <link name="base"/>\n{body}\n</robot>\n')
    return path


def _link(name: str, mass: float, com: str, izz: float) -> str:
    return (
        f'<link name="{name}"><inertial><origin xyz="{com}"/><mass value="{mass!r}"/>'
        f'<inertia ixx="{izz!r}" ixy="0" ixz="0" iyy="{izz!r}" iyz="0" izz="{izz!r}"/></inertial></link>'
    )


def _joint(name: str, parent: str, child: str, xyz: str, axis: str) -> str:
    return (
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}"/><axis xyz="{axis}"/><limit lower="-4" upper="4" effort="50" velocity="5"/></joint>'
    )


@pytest.fixture
def rpr(data_dir: Path) -> RobotModel:
    """A revolute-prismatic-revolute arm with skewed axes and full inertias (tests/data/urdf_rpr.urdf)."""
    return load_robot(data_dir / "urdf_rpr.urdf")


def test_one_link_pendulum_matches_its_equation(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    m, length, i_c = 2.5, 0.4, 0.03
    robot = load_robot(
        _write(tmp_path, _joint("j", "base", "l", "0 0 0", "0 1 0") + _link("l", m, f"{length} 0 0", i_c))
    )
    q, qd, qdd = rng.uniform(-3, 3, size=(3, 50, 1))
    # Rot_y(q) takes the centre of mass (l, 0, 0) to (l cos q, 0, −l sin q): V = −m g l sin q,
    # so τ = (I + m l²) q̈ − m g l cos q; a fixed-axis rotation has no velocity term.
    expected = (i_c + m * length**2) * qdd - m * G * length * np.cos(q)
    # O(10) N·m torques through ~100 flops: rounding is ~1e-14; 1e-12 leaves room, catches any slip
    np.testing.assert_allclose(inverse_dynamics(robot, q, qd, qdd), expected, rtol=0, atol=1e-12)


def test_planar_2r_matches_textbook_m_c_g(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    m1, m2, l1, lc1, lc2, i1, i2 = 3.0, 2.0, 0.7, 0.3, 0.25, 0.08, 0.05
    body = _joint("j1", "base", "l1", "0 0 0", "0 0 1") + _link("l1", m1, f"{lc1} 0 0", i1)
    body += _joint("j2", "l1", "l2", f"{l1} 0 0", "0 0 1") + _link("l2", m2, f"{lc2} 0 0", i2)
    robot = load_robot(_write(tmp_path, body))
    q, qd, qdd = rng.uniform(-3, 3, size=(3, 40, 2))
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    # Spong, Hutchinson & Vidyasagar, Robot Modeling and Control, §7.4.1 (arm in the x-y plane, g along −y)
    m11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + i1 + i2
    m12 = m2 * (lc2**2 + l1 * lc2 * c2) + i2
    m22 = m2 * lc2**2 + i2
    h = -m2 * l1 * lc2 * s2
    g1 = (m1 * lc1 + m2 * l1) * G * np.cos(q[:, 0]) + m2 * lc2 * G * np.cos(q[:, 0] + q[:, 1])
    g2 = m2 * lc2 * G * np.cos(q[:, 0] + q[:, 1])
    tau1 = m11 * qdd[:, 0] + m12 * qdd[:, 1] + h * (2 * qd[:, 0] * qd[:, 1] + qd[:, 1] ** 2) + g1
    tau2 = m12 * qdd[:, 0] + m22 * qdd[:, 1] - h * qd[:, 0] ** 2 + g2
    gravity = (0.0, -G, 0.0)
    np.testing.assert_allclose(
        rigid_body_torques(robot, q, qd, qdd, gravity=gravity), np.stack([tau1, tau2], axis=-1), rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        gravity_torques(robot, q, gravity=gravity), np.stack([g1, g2], axis=-1), rtol=0, atol=1e-12
    )


def test_batched_equals_a_loop_over_states(rpr: RobotModel) -> None:
    rng = np.random.default_rng(3)
    q, qd, qdd = rng.uniform(-2, 2, size=(3, 4, 5, rpr.n_dof))
    batched = inverse_dynamics(rpr, q, qd, qdd)
    assert batched.shape == (4, 5, rpr.n_dof)
    looped = np.array([[inverse_dynamics(rpr, q[a, b], qd[a, b], qdd[a, b]) for b in range(5)] for a in range(4)])
    # Same operations in the same order; only BLAS blocking may differ: a few ulp of ~100 N·m
    np.testing.assert_allclose(batched, looped, rtol=0, atol=1e-12)
    poses = link_poses(rpr, q)
    assert poses.shape == (4, 5, rpr.n_dof, 4, 4)
    np.testing.assert_allclose(poses[2, 3], link_poses(rpr, q[2, 3]), rtol=0, atol=1e-15)


def test_gravity_torques_equal_the_full_recursion_at_rest(rpr: RobotModel) -> None:
    rng = np.random.default_rng(4)
    q = rng.uniform(-2, 2, size=(30, rpr.n_dof))
    zero = np.zeros_like(q)
    np.testing.assert_allclose(gravity_torques(rpr, q), rigid_body_torques(rpr, q, zero, zero), rtol=0, atol=1e-12)
    # no gravity, no motion: no torque, exactly
    np.testing.assert_array_equal(rigid_body_torques(rpr, q, zero, zero, gravity=(0.0, 0.0, 0.0)), 0.0)


def test_torque_terms_are_the_two_separate_recursions(rpr: RobotModel) -> None:
    rng = np.random.default_rng(12)
    q, qd, qdd = rng.uniform(-2, 2, size=(3, 4, 25, rpr.n_dof))
    rpr = replace_joint_data(rpr, armature=np.array([0.3, 0.2, 0.1]))
    gravity = (0.5, -2.0, -9.81)
    terms = torque_terms(rpr, q, qd, qdd, gravity=gravity)
    # The same arithmetic as the separate calls, shared cosines and one backward pass: identical bits.
    np.testing.assert_array_equal(terms.h, rigid_body_torques(rpr, q, qd, qdd, gravity=(0.0, 0.0, 0.0)))
    np.testing.assert_array_equal(terms.G, gravity_torques(rpr, q, gravity=gravity))
    # and h + G is the whole rigid-body torque (a different summation order: rounding only)
    np.testing.assert_allclose(
        terms.h + terms.G, rigid_body_torques(rpr, q, qd, qdd, gravity=gravity), rtol=0, atol=1e-11
    )


def test_friction_and_armature_terms(rpr: RobotModel) -> None:
    rng = np.random.default_rng(5)
    armature = np.array([0.2, 1.5, 0.05])
    robot = replace_joint_data(rpr, armature=armature)
    q, qd, qdd = rng.uniform(-2, 2, size=(3, 30, robot.n_dof))
    qd[0] = [0.0, -1.0, 2.0]  # sign(0) = 0: no Coulomb torque at rest
    friction = np.array([1.5, 4.0, 0.0]) * np.sign(qd) + np.array([0.7, 12.0, 0.0]) * qd  # the URDF's <dynamics>
    np.testing.assert_array_equal(friction_torques(robot, qd), friction)
    expected = rigid_body_torques(rpr, q, qd, qdd) + armature * qdd + friction
    np.testing.assert_allclose(inverse_dynamics(robot, q, qd, qdd), expected, rtol=0, atol=1e-12)


def _energy(robot: RobotModel, q: np.ndarray, qd_of, t: np.ndarray, h: float) -> np.ndarray:
    """Kinetic + potential energy from link poses alone (velocities by 4th-order central differences in t)."""

    def poses(times: np.ndarray) -> np.ndarray:
        return link_poses(robot, q(times))

    stencil = [(-2, 1 / 12), (-1, -8 / 12), (1, 8 / 12), (2, -1 / 12)]
    now = poses(t)
    rate = sum(w * poses(t + k * h) for k, w in stencil) / h  # dT/dt, shape (n_t, n_dof, 4, 4)
    rotation, rotation_rate = now[..., :3, :3], rate[..., :3, :3]
    com_rate = rotation_rate @ robot.coms[..., None] + rate[..., :3, 3:4]  # d/dt (R c + p)
    omega_hat = np.swapaxes(rotation, -1, -2) @ rotation_rate  # body-frame [ω]× = Rᵀ Ṙ
    omega = np.stack([omega_hat[..., 2, 1], omega_hat[..., 0, 2], omega_hat[..., 1, 0]], axis=-1)
    kinetic = 0.5 * robot.masses * np.sum(com_rate[..., 0] ** 2, axis=-1)
    kinetic += 0.5 * np.einsum("...i,...ij,...j->...", omega, robot.inertias, omega)
    com = (rotation @ robot.coms[..., None])[..., 0] + now[..., :3, 3]
    potential = robot.masses * G * com[..., 2]  # −m g·c with g = (0, 0, −G)
    motor = 0.5 * robot.armature * qd_of(t) ** 2
    return kinetic.sum(-1) + potential.sum(-1) + motor.sum(-1)


def test_power_equals_the_rate_of_energy(rpr: RobotModel) -> None:
    rng = np.random.default_rng(6)
    robot = replace_joint_data(rpr, armature=np.array([0.3, 0.8, 0.1]))
    amplitude, frequency, phase = rng.uniform(0.3, 1.0, (3, robot.n_dof)) * [[1.0], [3.0], [6.0]]
    amplitude[1] *= 0.3  # the prismatic joint's stroke is small (m)

    def q(t: np.ndarray) -> np.ndarray:
        return amplitude * np.sin(frequency * t[:, None] + phase)

    def qd(t: np.ndarray) -> np.ndarray:
        return amplitude * frequency * np.cos(frequency * t[:, None] + phase)

    def qdd(t: np.ndarray) -> np.ndarray:
        return -amplitude * frequency**2 * np.sin(frequency * t[:, None] + phase)

    t = np.linspace(0.0, 2.0, 41)
    h = 1e-3  # s: 4th-order stencils, truncation ~h⁴·|E⁽⁵⁾| ≈ 1e-10, rounding ~1e-16·E/h² ≈ 1e-12
    tau = inverse_dynamics(robot, q(t), qd(t), qdd(t)) - friction_torques(robot, qd(t))
    power = np.sum(qd(t) * tau, axis=-1)
    stencil = [(-2, 1 / 12), (-1, -8 / 12), (1, 8 / 12), (2, -1 / 12)]
    energy_rate = sum(w * _energy(robot, q, qd, t + k * h, h) for k, w in stencil) / h
    assert np.abs(power).max() > 1.0  # the trajectory does work, so the check has teeth
    # Powers of ~10 W; nested finite differences are good to ~1e-8 W (see h): 1e-6 catches any missing term.
    np.testing.assert_allclose(power, energy_rate, rtol=0, atol=1e-6)


def test_tip_pose_is_the_last_body_pose_times_the_offset(rpr: RobotModel) -> None:
    rng = np.random.default_rng(7)
    q = rng.uniform(-2, 2, size=(6, rpr.n_dof))
    expected = link_poses(rpr, q)[:, -1] @ rpr.tip_offset
    np.testing.assert_allclose(tip_pose(rpr, q), expected, rtol=0, atol=1e-15)
    assert rpr.tip_link == "tool"
    np.testing.assert_allclose(rpr.tip_offset[:3, 3], [0.0, 0.2, 0.0], rtol=0, atol=1e-15)


def test_wrong_shape_is_rejected(rpr: RobotModel) -> None:
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        inverse_dynamics(rpr, np.zeros(2), np.zeros(2), np.zeros(2))


# --- collision poses, against Pinocchio ------------------------------------------------------------


# Same products of 4x4 transforms in double precision (measured gaps ~1e-16 m); 1e-9 m still catches any
# wrong frame, since a slip of origin or order moves a primitive by centimetres.
ATOL = 1e-9
PIN_SHAPES = {"Box": "box", "Sphere": "sphere", "Cylinder": "capsule"}


def _pinocchio(urdf: Path, robot: RobotModel) -> tuple[pin.Model, pin.GeometryModel]:
    """Pinocchio's model and collision geometry, with the joints we lock (off the chain) locked at 0."""
    model = pin.buildModelFromUrdf(str(urdf))
    geometry = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION, package_dirs=[str(EXAMPLE_SHARE)])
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


@pytest.mark.parametrize("urdf", [COLLISION_ARM, UR5, PANDA, PANDA_PRIMITIVES], ids=lambda p: p.stem)
def test_collision_poses_match_pinocchio(urdf: Path) -> None:
    robot = load_quietly(urdf)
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
    robot = load_quietly(PANDA_PRIMITIVES)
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
    robot = load_quietly(COLLISION_ARM)
    q = np.random.default_rng(5).uniform(robot.lower, robot.upper, size=(3, 4, robot.n_dof))
    poses = collision_poses(robot, q)
    assert poses.shape == (3, 4, robot.collision.n_primitives, 4, 4)
    bodies = link_poses(robot, q)
    for k, b in enumerate(robot.collision.body):
        carrier = np.broadcast_to(np.eye(4), (3, 4, 4, 4)) if b == 0 else bodies[..., b - 1, :, :]
        # the same product, one primitive at a time: equal but for the summation order of a 4x4 product
        np.testing.assert_allclose(poses[..., k, :, :], carrier @ robot.collision.pose[k], rtol=0, atol=1e-15)
    np.testing.assert_allclose(collision_poses(robot, q[1, 2]), poses[1, 2], rtol=0, atol=1e-15)
