"""The URDF's tree → the chain's bodies: joint data (axes, limits, friction), inertias, merging of fixed and locked
joints, the tip-link rule, and the collision primitives placed in their bodies."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from data.urdfs import (
    COLLISION_ARM,
    LIMIT,
    PANDA,
    PANDA_PRIMITIVES,
    UR5,
    assert_robot_error,
    joint_xml,
    link_xml,
    load_quietly,
    two_link_arm,
    vector_text,
    write_arm,
)
from scipy.spatial.transform import Rotation

from trajplan.robot.chain import InertiaWarning
from trajplan.robot.dynamics import inverse_dynamics
from trajplan.robot.urdf import load_robot

# --- joint data refused ---------------------------------------------------------------------------


def test_zero_axis_is_an_error(tmp_path: Path) -> None:
    assert_robot_error(write_arm(tmp_path, two_link_arm(axis="0 0 0")), "joint 'j2' <axis>")


def test_negative_effort_is_an_error(tmp_path: Path) -> None:
    limit = '<limit lower="-2" upper="2" effort="-1" velocity="3"/>'
    assert_robot_error(write_arm(tmp_path, two_link_arm(limit=limit)), "joint 'j2' <limit effort>")


# --- what is read ----------------------------------------------------------------------------------


def test_continuous_joint_has_infinite_position_limits(tmp_path: Path) -> None:
    robot = load_robot(write_arm(tmp_path, two_link_arm(type="continuous", limit='<limit effort="5" velocity="2"/>')))
    assert robot.joint_types == ("revolute", "continuous")
    np.testing.assert_array_equal(robot.lower, [-2.0, -np.inf])
    np.testing.assert_array_equal(robot.upper, [2.0, np.inf])
    np.testing.assert_array_equal(robot.effort, [10.0, 5.0])


def test_placeholder_limits_are_reported_not_used(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    limit = '<limit lower="-1" upper="1" effort="0" velocity="0"/>'
    with caplog.at_level(logging.INFO, logger="trajplan.robot"):
        robot = load_robot(write_arm(tmp_path, two_link_arm(limit=limit)))
    np.testing.assert_array_equal(robot.velocity, [3.0, np.inf])
    np.testing.assert_array_equal(robot.effort, [10.0, np.inf])
    assert robot.unset_limits == ("joint 'j2' <limit velocity=\"0\">", "joint 'j2' <limit effort=\"0\">")
    assert "joint 'j2' <limit velocity=\"0\">" in caplog.text


def test_friction_and_armature(tmp_path: Path) -> None:
    robot = load_robot(write_arm(tmp_path, two_link_arm(limit=LIMIT + '<dynamics friction="0.5" damping="0.25"/>')))
    np.testing.assert_array_equal(robot.coulomb, [0.0, 0.5])
    np.testing.assert_array_equal(robot.viscous, [0.0, 0.25])
    np.testing.assert_array_equal(robot.armature, [0.0, 0.0])  # the task sets it, never the URDF


def test_unrealisable_inertia_warns_and_loads(tmp_path: Path) -> None:
    body = joint_xml("j1", "base", "l1") + link_xml("l1", inertia=np.diag([0.01, 0.01, 0.05]))  # 0.01 + 0.01 < 0.05
    with pytest.warns(InertiaWarning, match="link 'l1'.*triangle inequality"):
        robot = load_robot(write_arm(tmp_path, body))
    np.testing.assert_array_equal(robot.inertias[0], np.diag([0.01, 0.01, 0.05]))


def test_missing_meshes_still_load(tmp_path: Path) -> None:
    mesh = '<visual><geometry><mesh filename="package://nowhere/meshes/arm.stl"/></geometry></visual>'
    body = joint_xml("j1", "base", "l1") + f'<link name="l1">{mesh}<collision><geometry><mesh filename="gone.dae"/>'
    body += "</geometry></collision></link>"
    robot = load_robot(write_arm(tmp_path, body))
    assert robot.massless_links == ("l1",)
    assert robot.masses[0] == 0.0


# --- merging ----------------------------------------------------------------------------------------


def _merged_about_origin(parts: list[tuple[float, np.ndarray, np.ndarray]]) -> tuple[float, np.ndarray, np.ndarray]:
    """Independent merge: sum inertias about the common frame origin, then shift to the centre of mass."""
    mass = sum(m for m, _, _ in parts)
    com = sum(m * c for m, c, _ in parts) / mass
    about_origin = sum(inertia + m * (c @ c * np.eye(3) - np.outer(c, c)) for m, c, inertia in parts)
    return mass, com, about_origin - mass * (com @ com * np.eye(3) - np.outer(com, com))


def _rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx  # URDF: fixed-axis roll, pitch, yaw


def test_link_split_by_a_fixed_joint_equals_the_single_link(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    inertia_a = np.diag([0.02, 0.03, 0.04])
    inertia_b = np.array([[0.01, 0.002, 0.0], [0.002, 0.012, -0.001], [0.0, -0.001, 0.015]])
    fixed_xyz, fixed_rpy = np.array([0.3, 0.05, -0.02]), np.array([0.4, -0.2, 0.9])
    com_b = np.array([0.05, 0.02, 0.01])
    # part b in link 2's frame: its inertial frame is the fixed joint's frame
    rotation = _rpy(*fixed_rpy)
    mass, com, inertia = _merged_about_origin(
        [
            (2.0, np.array([0.2, 0.01, 0.0]), inertia_a),
            (0.7, fixed_xyz + rotation @ com_b, rotation @ inertia_b @ rotation.T),
        ]
    )
    single = joint_xml("j1", "base", "l1", axis="0 1 0") + link_xml("l1")
    single += joint_xml("j2", "l1", "l2", xyz="0.4 0 0", axis="0 1 0")
    single += link_xml("l2", mass=mass, xyz=vector_text(com), inertia=inertia)
    split = two_link_arm() + joint_xml(
        "fix", "l2", "l2b", type="fixed", xyz=vector_text(fixed_xyz), rpy=vector_text(fixed_rpy), limit=""
    )
    split += link_xml("l2b", mass=0.7, xyz=vector_text(com_b), inertia=inertia_b)
    single, split = write_arm(tmp_path, single, "single.urdf"), write_arm(tmp_path, split, "split.urdf")
    a, b = load_robot(single), load_robot(split, tip_link="l2")
    # Exact arithmetic up to rounding of ~10 operations on O(1) numbers: 1e-14 is ~100 ulp.
    np.testing.assert_allclose(b.masses, a.masses, rtol=0, atol=1e-14)
    np.testing.assert_allclose(b.coms, a.coms, rtol=0, atol=1e-14)
    np.testing.assert_allclose(b.inertias, a.inertias, rtol=0, atol=1e-14)
    q, qd, qdd = rng.uniform(-2, 2, size=(3, 20, 2))
    np.testing.assert_allclose(inverse_dynamics(b, q, qd, qdd), inverse_dynamics(a, q, qd, qdd), rtol=0, atol=1e-12)


def test_fixed_joint_between_actuated_joints_is_folded_into_the_origin(tmp_path: Path) -> None:
    rng = np.random.default_rng(12)
    direct = write_arm(tmp_path, two_link_arm(xyz="0.4 0.1 0", rpy="0.3 0 0"), "direct.urdf")
    body = joint_xml("j1", "base", "l1", axis="0 1 0") + link_xml("l1")
    body += joint_xml("fix", "l1", "mid", type="fixed", xyz="0.4 0 0", limit="") + '<link name="mid"/>'
    body += joint_xml("j2", "mid", "l2", xyz="0 0.1 0", rpy="0.3 0 0", axis="0 1 0")
    folded = write_arm(tmp_path, body + link_xml("l2", mass=2.0, xyz="0.2 0.01 0"), "folded.urdf")
    a, b = load_robot(direct), load_robot(folded)
    np.testing.assert_allclose(b.origins, a.origins, rtol=0, atol=1e-15)  # one rotation and one sum: rounding only
    q, qd, qdd = rng.uniform(-2, 2, size=(3, 20, 2))
    np.testing.assert_allclose(inverse_dynamics(b, q, qd, qdd), inverse_dynamics(a, q, qd, qdd), rtol=0, atol=1e-12)


# --- the tip link -----------------------------------------------------------------------------------


def test_several_chain_ends_is_an_error_listing_them(tmp_path: Path) -> None:
    body = two_link_arm() + joint_xml("j3", "l1", "side", axis="1 0 0") + link_xml("side")
    body += joint_xml("j4", "side", "side2") + link_xml("side2")
    error = assert_robot_error(write_arm(tmp_path, body), "tip_link")
    assert "l2" in str(error) and "side2" in str(error)
    # naming the tip resolves it; the other branch is locked at 0 and merged into body l1
    robot = load_robot(write_arm(tmp_path, body), tip_link="l2")
    assert robot.joint_names == ("j1", "j2")
    assert robot.masses[0] == 3.0


def test_explicit_tip_locks_what_follows(tmp_path: Path) -> None:
    robot = load_robot(write_arm(tmp_path, two_link_arm()), tip_link="l1")
    assert robot.joint_names == ("j1",)
    assert robot.masses[0] == 3.0  # l2 locked at q = 0 and merged
    np.testing.assert_allclose(robot.coms[0], [(0.1 + 2.0 * 0.6) / 3.0, 0.02 / 3.0, 0.0], rtol=0, atol=1e-15)


def test_default_tip_is_the_single_leaf_behind_fixed_joints(tmp_path: Path) -> None:
    tool = joint_xml("tool_joint", "l2", "tool", type="fixed", xyz="0.25 0 0", limit="") + '<link name="tool"/>'
    robot = load_robot(write_arm(tmp_path, two_link_arm() + tool))
    assert (robot.tip_link, robot.link_names) == ("tool", ("l1", "l2"))
    np.testing.assert_array_equal(robot.tip_offset[:3, 3], [0.25, 0.0, 0.0])
    # two leaves in the last body: the tip is the body's own link
    tool2 = joint_xml("flange_joint", "l2", "flange", type="fixed", limit="") + '<link name="flange"/>'
    assert load_robot(write_arm(tmp_path, two_link_arm() + tool + tool2)).tip_link == "l2"


def test_panda_loads_with_its_fingers_locked() -> None:
    robot = load_robot(PANDA)
    assert robot.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert robot.tip_link == "panda_hand_tcp"
    # hand 0.73 kg and two 0.015 kg fingers merged into body 7 (link 7: 0.735522 kg)
    np.testing.assert_allclose(robot.masses[-1], 0.735522 + 0.73 + 2 * 0.015, rtol=0, atol=1e-12)


# --- collision primitives, placed in their bodies --------------------------------------------------


def _pose(xyz: tuple[float, float, float], rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """A URDF <origin>: R = Rz(yaw) Ry(pitch) Rx(roll), i.e. extrinsic x-y-z, as scipy's "xyz"."""
    out = np.eye(4)
    out[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    out[:3, 3] = xyz
    return out


def test_the_hand_written_arm_is_read_primitive_by_primitive() -> None:
    geometry = load_quietly(COLLISION_ARM).collision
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
    geometry = load_quietly(COLLISION_ARM).collision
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
    ur5 = load_quietly(UR5).collision
    # every UR5 link collides as a mesh; the one primitive is ee_link's 1 cm box, on the last body
    assert ur5.kind == ("box",) and ur5.link == ("ee_link",) and ur5.body.tolist() == [6]
    assert set(ur5.mesh_links) == {f"{name}_link" for name in ("base", "shoulder", "upper_arm", "forearm")} | {
        f"wrist_{i}_link" for i in (1, 2, 3)
    }
    panda = load_quietly(PANDA).collision
    # the Panda's links and hand are meshes; each locked finger has four boxes, on body 7
    assert panda.kind == ("box",) * 8 and panda.body.tolist() == [7] * 8
    assert panda.link == ("panda_leftfinger",) * 4 + ("panda_rightfinger",) * 4
    assert len(panda.mesh_links) == 9
    primitives = load_quietly(PANDA_PRIMITIVES).collision
    assert primitives.n_primitives == 39 and primitives.mesh_links == ()
    assert primitives.kind.count("capsule") == 13 and primitives.kind.count("sphere") == 26
