"""trajplan's Newton–Euler and forward kinematics against Pinocchio on every arm we have."""

from __future__ import annotations

import warnings
from importlib.metadata import distribution
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from trajplan.robot.chain import InertiaWarning
from trajplan.robot.dynamics import gravity_torques, inverse_dynamics, link_poses, rigid_body_torques, tip_pose
from trajplan.robot.model import RobotModel, attach_payload, replace_joint_data
from trajplan.robot.urdf import load_robot

ROOT = Path(__file__).resolve().parents[2]
# example-robot-data (a test dependency) installs its URDFs as package data, without a Python module.
EXAMPLE_ROBOTS = Path(
    str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots"))
)
ARMS = [
    *sorted((ROOT / "robots").glob("*.urdf")),
    ROOT / "tests" / "data" / "urdf_rpr.urdf",  # prismatic joint, skewed axes, full inertias
    EXAMPLE_ROBOTS / "ur_description" / "urdf" / "ur5_robot.urdf",
    EXAMPLE_ROBOTS / "panda_description" / "urdf" / "panda.urdf",
]
# Same recursion in double precision: measured gaps are ≤ 3e-14 N·m on torques up to ~1e2 N·m.
# 1e-9 N·m allows another summation order and still catches any modelling slip.
ATOL = 1e-9


def _load(urdf: Path) -> tuple[RobotModel, pin.Model]:
    """Our model and Pinocchio's, with the joints we lock (off the chain) locked at 0 in Pinocchio too."""
    with warnings.catch_warnings():
        # the thesis's PUMA data are not physically realisable: the loader warns, and that is checked elsewhere
        warnings.simplefilter("ignore", InertiaWarning)
        robot = load_robot(urdf)
    model = pin.buildModelFromUrdf(str(urdf))
    locked = [j for j in range(1, model.njoints) if model.names[j] not in robot.joint_names]
    if locked:
        model = pin.buildReducedModel(model, locked, pin.neutral(model))
    assert tuple(model.names[1:]) == robot.joint_names
    return robot, model


def _pin_q(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration: a continuous joint is (cos q, sin q), the others q itself."""
    out = np.empty((q.shape[0], model.nq))
    for j in range(1, model.njoints):
        i, idx, nq = j - 1, model.idx_qs[j], model.nqs[j]
        if nq == 2:
            out[:, idx], out[:, idx + 1] = np.cos(q[:, i]), np.sin(q[:, i])
        else:
            out[:, idx] = q[:, i]
    return out


@pytest.mark.parametrize("urdf", ARMS, ids=lambda p: p.stem)
def test_rnea_matches_pinocchio(urdf: Path) -> None:
    robot, model = _load(urdf)
    data = model.createData()
    rng = np.random.default_rng(2012)
    q, qd, qdd = rng.uniform(-2.0, 2.0, size=(3, 64, robot.n_dof))
    pin_q = _pin_q(model, q)
    expected = np.array([pin.rnea(model, data, *state) for state in zip(pin_q, qd, qdd, strict=True)])
    np.testing.assert_allclose(rigid_body_torques(robot, q, qd, qdd), expected, rtol=0, atol=ATOL)
    gravity = np.array([pin.computeGeneralizedGravity(model, data, x) for x in pin_q])
    np.testing.assert_allclose(gravity_torques(robot, q), gravity, rtol=0, atol=ATOL)


@pytest.mark.parametrize("urdf", ARMS, ids=lambda p: p.stem)
def test_forward_kinematics_matches_pinocchio(urdf: Path) -> None:
    robot, model = _load(urdf)
    data = model.createData()
    rng = np.random.default_rng(1980)
    q = rng.uniform(-2.0, 2.0, size=(16, robot.n_dof))
    poses, tips = link_poses(robot, q), tip_pose(robot, q)
    bodies = [model.getFrameId(name) for name in robot.link_names]
    tip = model.getFrameId(robot.tip_link)
    for k, x in enumerate(_pin_q(model, q)):
        pin.framesForwardKinematics(model, data, x)
        expected = np.array([data.oMf[f].homogeneous for f in bodies])
        # products of ≤ 10 rotations of O(1) entries: rounding ~1e-15
        np.testing.assert_allclose(poses[k], expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(tips[k], data.oMf[tip].homogeneous, rtol=0, atol=1e-12)


def test_payload_and_armature_match_pinocchio(data_dir: Path) -> None:
    robot, model = _load(data_dir / "urdf_rpr.urdf")
    rng = np.random.default_rng(2004)
    mass, com = 1.7, np.array([0.02, -0.05, 0.1])
    inertia = np.array([[0.02, 0.003, -0.001], [0.003, 0.015, 0.002], [-0.001, 0.002, 0.01]])
    armature = np.array([0.4, 2.0, 0.05])
    loaded = replace_joint_data(attach_payload(robot, mass, com, inertia), armature=armature)
    # Pinocchio: the payload as an inertia placed at the tip frame, appended to the last joint
    tip = model.frames[model.getFrameId(robot.tip_link)]
    model.appendBodyToJoint(tip.parentJoint, pin.Inertia(mass, com, inertia), tip.placement)
    model.armature = armature
    data = model.createData()
    q, qd, qdd = rng.uniform(-2.0, 2.0, size=(3, 32, robot.n_dof))
    expected = np.array([pin.rnea(model, data, *state) for state in zip(q, qd, qdd, strict=True)])
    with_friction = expected + loaded.coulomb * np.sign(qd) + loaded.viscous * qd
    np.testing.assert_allclose(inverse_dynamics(loaded, q, qd, qdd), with_friction, rtol=0, atol=ATOL)
