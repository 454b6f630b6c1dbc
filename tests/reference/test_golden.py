"""The thesis arms in robots/ reproduce the golden inverse-dynamics values in tests/data/golden/.

The golden values were computed from the thesis's parameter tables (Bendali 2012, tables 4.1-4.8) by an
independent Newton-Euler model (see tests/data/golden/README.md). Each URDF is checked twice: through trajplan's
loader and dynamics, and through Pinocchio as a second opinion on the file itself.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from trajplan.robot.chain import InertiaWarning
from trajplan.robot.dynamics import gravity_torques, inverse_dynamics
from trajplan.robot.model import RobotModel, attach_payload
from trajplan.robot.urdf import load_robot

# The golden values agree with Pinocchio to 2e-14 N·m, so 1e-9 relative is loose for a correct model and still
# catches any slip in a table reading: the thesis's two PUMA misprints (link 2 Iyy = 0.542, link 4 p_y = 0.19) move
# the torques by up to 11 % and 520 % relative. The absolute 1e-12 N·m only serves the exact zeros (no gravity torque
# on a horizontal arm or on a vertical joint 1).
RTOL = 1e-9
ATOL = 1e-12  # N·m

# Example 1's payload (Bendali 2012, §4.2): 6 kg with I_z = 0.01 kg·m² about its own centre, at the tip of link 2,
# which is the origin of the IBM's tip link "tool". Its x and y moments never enter the torques of this horizontal
# arm (the angular velocity stays along z); they are set equal to I_z so the tensor is physically realisable.
PAYLOAD_MASS = 6.0  # kg
PAYLOAD_INERTIA = np.diag([0.01, 0.01, 0.01])  # kg·m²

ARMS = [
    ("ibm7535", "ibm7535", False),
    ("ibm7535", "ibm7535_payload", True),
    ("planar3r", "planar3r", False),
    ("puma560_4dof", "puma560_4dof", False),
    ("puma560", "puma560", False),
]
ARM_IDS = [golden for _, golden, _ in ARMS]


def _golden(data_dir: Path, name: str) -> dict[str, np.ndarray]:
    """Return the golden states of one arm as arrays of shape (25, n_dof), plus the gravity vector (3,)."""
    raw = json.loads((data_dir / "golden" / f"{name}.json").read_text(encoding="utf-8"))
    states = raw["states"]
    golden = {key: np.array([state[key] for state in states]) for key in ("q", "qd", "qdd", "tau", "gravity_tau")}
    golden["gravity"] = np.array(raw["gravity"])
    return golden


# Links whose inertia, as the thesis gives it, is not physically realisable: the loader must warn, not refuse.
# PUMA 4R: its tables' inertias, shifted to the centre of mass, break the triangle inequality for links 3 and 4 and
# give link 4 a negative moment. PUMA 6: Corke's link 3 (Ixx + Izz = 0.0785 < Iyy = 0.086 kg·m²) breaks it too.
UNREALISABLE = {"puma560_4dof": ("link3", "link4"), "puma560": ("link3",)}


def _load(robots_dir: Path, urdf: str, payload: bool) -> RobotModel:
    """Load one thesis arm with trajplan's loader, checking that it warns about exactly the unrealisable links."""
    path = robots_dir / f"{urdf}.urdf"
    if urdf in UNREALISABLE:
        with pytest.warns(InertiaWarning) as record:
            robot = load_robot(path)
        messages = " ".join(str(warning.message) for warning in record if warning.category is InertiaWarning)
        for link in robot.link_names:
            assert (link in messages) == (link in UNREALISABLE[urdf]), link
    else:
        # pytest turns any warning into an error here, so these arms load without an inertia warning.
        robot = load_robot(path)
    if payload:
        robot = attach_payload(robot, mass=PAYLOAD_MASS, com=np.zeros(3), inertia=PAYLOAD_INERTIA)
    return robot


@pytest.mark.parametrize(("urdf", "golden_name", "payload"), ARMS, ids=ARM_IDS)
def test_inverse_dynamics_matches_golden(
    robots_dir: Path, data_dir: Path, urdf: str, golden_name: str, payload: bool
) -> None:
    golden = _golden(data_dir, golden_name)
    robot = _load(robots_dir, urdf, payload)
    assert robot.n_dof == golden["q"].shape[1]
    tau = inverse_dynamics(robot, golden["q"], golden["qd"], golden["qdd"], gravity=golden["gravity"])
    np.testing.assert_allclose(tau, golden["tau"], rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize(("urdf", "golden_name", "payload"), ARMS, ids=ARM_IDS)
def test_gravity_torques_match_golden(
    robots_dir: Path, data_dir: Path, urdf: str, golden_name: str, payload: bool
) -> None:
    golden = _golden(data_dir, golden_name)
    robot = _load(robots_dir, urdf, payload)
    np.testing.assert_allclose(
        gravity_torques(robot, golden["q"], golden["gravity"]), golden["gravity_tau"], rtol=RTOL, atol=ATOL
    )


def _pinocchio_model(path: Path, payload: bool) -> pin.Model:
    """Build Pinocchio's model of a URDF on revolute joints (a continuous joint would take two q entries)."""
    xml = path.read_text(encoding="utf-8").replace('type="continuous"', 'type="revolute"')
    model = pin.buildModelFromXML(xml)
    if payload:
        tool = model.frames[model.getFrameId("tool")]
        payload_inertia = pin.Inertia(PAYLOAD_MASS, np.zeros(3), PAYLOAD_INERTIA)
        model.appendBodyToJoint(tool.parentJoint, payload_inertia, tool.placement)
    return model


@pytest.mark.parametrize(("urdf", "golden_name", "payload"), ARMS, ids=ARM_IDS)
def test_pinocchio_reads_the_urdfs_as_the_golden(
    robots_dir: Path, data_dir: Path, urdf: str, golden_name: str, payload: bool
) -> None:
    golden = _golden(data_dir, golden_name)
    model = _pinocchio_model(robots_dir / f"{urdf}.urdf", payload)
    model.gravity.linear = golden["gravity"]
    data = model.createData()
    states = zip(golden["q"], golden["qd"], golden["qdd"], strict=True)
    tau = np.array([pin.rnea(model, data, q, qd, qdd).copy() for q, qd, qdd in states])
    gravity_tau = np.array([pin.computeGeneralizedGravity(model, data, q).copy() for q in golden["q"]])
    np.testing.assert_allclose(tau, golden["tau"], rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(gravity_tau, golden["gravity_tau"], rtol=RTOL, atol=ATOL)


# Limits of Bendali 2012, tables 4.1, 4.3, 4.5 and 4.7 (rad, rad/s, N·m); None where the thesis gives none.
_PI = np.pi
LIMITS = {
    "ibm7535": (None, None, [25.0, 9.0]),
    "planar3r": ([_PI, 3 * _PI / 4, 3 * _PI / 4], [3.0, 3.0, 3.0], [30.0, 25.0, 25.0]),
    "puma560_4dof": (None, None, [97.6, 186.4, 89.4, 20.1]),
    "puma560": (
        [_PI, 3 * _PI / 4, 3 * _PI / 4, _PI, 3 * _PI / 4, 3 * _PI / 4],
        [8.0, 10.0, 10.0, 5.0, 5.0, 5.0],
        [97.6, 186.4, 89.4, 24.2, 20.1, 21.3],
    ),
}


@pytest.mark.parametrize("urdf", sorted(LIMITS))
def test_urdf_limits_are_the_thesis_tables(robots_dir: Path, urdf: str) -> None:
    position, velocity, effort = LIMITS[urdf]
    robot = _load(robots_dir, urdf, payload=False)
    # Decimal strings in the files: exact equality with the tables (π multiples written to 16 digits round-trip).
    np.testing.assert_array_equal(robot.effort, effort)
    if position is None:
        assert robot.joint_types == ("continuous",) * robot.n_dof
        np.testing.assert_array_equal(robot.upper, np.inf)
        np.testing.assert_array_equal(robot.lower, -np.inf)
    else:
        assert robot.joint_types == ("revolute",) * robot.n_dof
        np.testing.assert_array_equal(robot.upper, position)
        np.testing.assert_array_equal(robot.lower, -np.array(position))
    if velocity is None:
        # velocity="0" is the URDF placeholder for "not given by the thesis": no limit, and reported as unset.
        np.testing.assert_array_equal(robot.velocity, np.inf)
        for name in robot.joint_names:
            assert any(f"'{name}'" in entry and "velocity" in entry for entry in robot.unset_limits)
    else:
        np.testing.assert_array_equal(robot.velocity, velocity)
