"""URDF → RobotModel: errors, merging of fixed and locked joints, limits, payloads, the tip-link rule."""

from __future__ import annotations

import dataclasses
import logging
from importlib.metadata import distribution
from pathlib import Path

import numpy as np
import pytest

from trajplan.errors import RobotError
from trajplan.robot.chain import InertiaWarning
from trajplan.robot.dynamics import inverse_dynamics
from trajplan.robot.model import attach_payload, replace_joint_data
from trajplan.robot.urdf import load_robot

# example-robot-data (a test dependency) installs its URDFs as package data, without a Python module.
EXAMPLE_ROBOTS = Path(
    str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots"))
)
PANDA = EXAMPLE_ROBOTS / "panda_description" / "urdf" / "panda.urdf"

LINK = """
  <link name="{name}">
    <inertial>
      <origin xyz="{xyz}" rpy="{rpy}"/>
      <mass value="{mass}"/>
      <inertia ixx="{i[0][0]!r}" ixy="{i[0][1]!r}" ixz="{i[0][2]!r}"
               iyy="{i[1][1]!r}" iyz="{i[1][2]!r}" izz="{i[2][2]!r}"/>
    </inertial>
  </link>"""
JOINT = """
  <joint name="{name}" type="{type}">
    <parent link="{parent}"/>
    <child link="{child}"/>
    <origin xyz="{xyz}" rpy="{rpy}"/>
    <axis xyz="{axis}"/>
    {limit}
  </joint>"""
LIMIT = '<limit lower="-2" upper="2" effort="10" velocity="3"/>'


def _link(name: str, mass: float = 1.0, xyz: str = "0.1 0 0", rpy: str = "0 0 0", inertia=None) -> str:
    inertia = np.diag([0.02, 0.03, 0.04]) if inertia is None else np.asarray(inertia)
    return LINK.format(name=name, xyz=xyz, rpy=rpy, mass=repr(float(mass)), i=inertia.tolist())


def _joint(
    name: str,
    parent: str,
    child: str,
    type: str = "revolute",
    xyz: str = "0 0 0",
    rpy: str = "0 0 0",
    axis: str = "0 0 1",
    limit: str = LIMIT,
) -> str:
    return JOINT.format(name=name, type=type, parent=parent, child=child, xyz=xyz, rpy=rpy, axis=axis, limit=limit)


def _text(vector: np.ndarray) -> str:
    """A vector as URDF text, every digit kept (repr of floats round-trips exactly)."""
    return " ".join(map(repr, np.asarray(vector, dtype=float).tolist()))


def _write(tmp_path: Path, body: str, name: str = "robot.urdf") -> Path:
    path = tmp_path / name
    path.write_text(f'<?xml version="1.0"?>\n<robot name="test">\n  <link name="base"/>{body}\n</robot>\n')
    return path


def _two_link(**joint2) -> str:
    return (
        _joint("j1", "base", "l1", axis="0 1 0")
        + _link("l1")
        + _joint("j2", "l1", "l2", **({"xyz": "0.4 0 0", "axis": "0 1 0"} | joint2))
        + _link("l2", mass=2.0, xyz="0.2 0.01 0")
    )


def _assert_error(path: Path, place: str, tip_link: str | None = None) -> RobotError:
    with pytest.raises(RobotError) as info:
        load_robot(path, tip_link=tip_link)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    assert place in message, message
    return info.value


# --- bad files -------------------------------------------------------------------------------------


def test_missing_file_is_an_error(tmp_path: Path) -> None:
    _assert_error(tmp_path / "nowhere.urdf", "file")


def test_malformed_xml_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text('<?xml version="1.0"?>\n<robot name="x">\n  <link name="a">\n</robot>\n')
    error = _assert_error(path, "line 4")
    assert isinstance(error.__cause__, Exception)  # the lxml error is chained


def test_yourdfpy_validation_failure_names_the_joint(tmp_path: Path) -> None:
    _assert_error(_write(tmp_path, _two_link(limit="")), "joint 'j2' <limit>")


def test_yourdfpy_parse_failure_is_wrapped(tmp_path: Path) -> None:
    body = '<joint name="j1" type="revolute"><child link="l1"/></joint>' + _link("l1")
    error = _assert_error(_write(tmp_path, body), "<robot>")
    assert isinstance(error.__cause__, AttributeError)


@pytest.mark.parametrize(
    ("inertial", "detail"),
    [
        ('<mass value="1"/><inertia ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>', "without ixx"),
        ('<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>', "no <mass value>"),
        ('<mass value="1"/>', "no <inertia>"),
        ('<mass value="-1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>', "mass"),
    ],
)
def test_partial_inertial_is_an_error(tmp_path: Path, inertial: str, detail: str) -> None:
    body = _joint("j1", "base", "l1") + f'<link name="l1"><inertial>{inertial}</inertial></link>'
    error = _assert_error(_write(tmp_path, body), "link 'l1' <inertial>")
    assert detail in str(error)


def test_unknown_tip_link_is_an_error(tmp_path: Path) -> None:
    _assert_error(_write(tmp_path, _two_link()), "tip_link", tip_link="l9")


def test_zero_axis_is_an_error(tmp_path: Path) -> None:
    _assert_error(_write(tmp_path, _two_link(axis="0 0 0")), "joint 'j2' <axis>")


@pytest.mark.parametrize("joint_type", ["floating", "planar"])
def test_floating_and_planar_joints_are_not_supported(tmp_path: Path, joint_type: str) -> None:
    error = _assert_error(_write(tmp_path, _two_link(type=joint_type)), "joint 'j2' type")
    assert "not supported" in str(error)


def test_mimic_joint_on_the_chain_is_an_error(tmp_path: Path) -> None:
    body = _two_link(limit=LIMIT + '<mimic joint="j1"/>')
    _assert_error(_write(tmp_path, body), "joint 'j2' <mimic>")


def test_negative_effort_is_an_error(tmp_path: Path) -> None:
    limit = '<limit lower="-2" upper="2" effort="-1" velocity="3"/>'
    _assert_error(_write(tmp_path, _two_link(limit=limit)), "joint 'j2' <limit effort>")


# --- what is read ----------------------------------------------------------------------------------


def test_continuous_joint_has_infinite_position_limits(tmp_path: Path) -> None:
    robot = load_robot(_write(tmp_path, _two_link(type="continuous", limit='<limit effort="5" velocity="2"/>')))
    assert robot.joint_types == ("revolute", "continuous")
    np.testing.assert_array_equal(robot.lower, [-2.0, -np.inf])
    np.testing.assert_array_equal(robot.upper, [2.0, np.inf])
    np.testing.assert_array_equal(robot.effort, [10.0, 5.0])


def test_placeholder_limits_are_reported_not_used(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    limit = '<limit lower="-1" upper="1" effort="0" velocity="0"/>'
    with caplog.at_level(logging.INFO, logger="trajplan.robot"):
        robot = load_robot(_write(tmp_path, _two_link(limit=limit)))
    np.testing.assert_array_equal(robot.velocity, [3.0, np.inf])
    np.testing.assert_array_equal(robot.effort, [10.0, np.inf])
    assert robot.unset_limits == ("joint 'j2' <limit velocity=\"0\">", "joint 'j2' <limit effort=\"0\">")
    assert "joint 'j2' <limit velocity=\"0\">" in caplog.text


def test_friction_and_armature(tmp_path: Path) -> None:
    robot = load_robot(_write(tmp_path, _two_link(limit=LIMIT + '<dynamics friction="0.5" damping="0.25"/>')))
    np.testing.assert_array_equal(robot.coulomb, [0.0, 0.5])
    np.testing.assert_array_equal(robot.viscous, [0.0, 0.25])
    np.testing.assert_array_equal(robot.armature, [0.0, 0.0])  # the task sets it, never the URDF


def test_unrealisable_inertia_warns_and_loads(tmp_path: Path) -> None:
    body = _joint("j1", "base", "l1") + _link("l1", inertia=np.diag([0.01, 0.01, 0.05]))  # 0.01 + 0.01 < 0.05
    with pytest.warns(InertiaWarning, match="link 'l1'.*triangle inequality"):
        robot = load_robot(_write(tmp_path, body))
    np.testing.assert_array_equal(robot.inertias[0], np.diag([0.01, 0.01, 0.05]))


def test_missing_meshes_still_load(tmp_path: Path) -> None:
    mesh = '<visual><geometry><mesh filename="package://nowhere/meshes/arm.stl"/></geometry></visual>'
    body = _joint("j1", "base", "l1") + f'<link name="l1">{mesh}<collision><geometry><mesh filename="gone.dae"/>'
    body += "</geometry></collision></link>"
    robot = load_robot(_write(tmp_path, body))
    assert robot.massless_links == ("l1",)
    assert robot.masses[0] == 0.0


def test_arrays_are_read_only_even_after_replace(tmp_path: Path) -> None:
    robot = load_robot(_write(tmp_path, _two_link()))
    replaced = replace_joint_data(robot, effort=[1.0, 2.0], armature=np.array([0.1, 0.2]))
    again = dataclasses.replace(robot, coulomb=np.ones(2))
    for model in (robot, replaced, again):
        for field in dataclasses.fields(model):
            value = getattr(model, field.name)
            if isinstance(value, np.ndarray):
                assert not value.flags.writeable, field.name
    np.testing.assert_array_equal(replaced.effort, [1.0, 2.0])
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        replace_joint_data(robot, effort=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="mass"):
        replace_joint_data(robot, mass=[1.0, 2.0])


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
    single = _joint("j1", "base", "l1", axis="0 1 0") + _link("l1")
    single += _joint("j2", "l1", "l2", xyz="0.4 0 0", axis="0 1 0")
    single += _link("l2", mass=mass, xyz=_text(com), inertia=inertia)
    split = _two_link() + _joint("fix", "l2", "l2b", type="fixed", xyz=_text(fixed_xyz), rpy=_text(fixed_rpy), limit="")
    split += _link("l2b", mass=0.7, xyz=_text(com_b), inertia=inertia_b)
    single, split = _write(tmp_path, single, "single.urdf"), _write(tmp_path, split, "split.urdf")
    a, b = load_robot(single), load_robot(split, tip_link="l2")
    # Exact arithmetic up to rounding of ~10 operations on O(1) numbers: 1e-14 is ~100 ulp.
    np.testing.assert_allclose(b.masses, a.masses, rtol=0, atol=1e-14)
    np.testing.assert_allclose(b.coms, a.coms, rtol=0, atol=1e-14)
    np.testing.assert_allclose(b.inertias, a.inertias, rtol=0, atol=1e-14)
    q, qd, qdd = rng.uniform(-2, 2, size=(3, 20, 2))
    np.testing.assert_allclose(inverse_dynamics(b, q, qd, qdd), inverse_dynamics(a, q, qd, qdd), rtol=0, atol=1e-12)


def test_fixed_joint_between_actuated_joints_is_folded_into_the_origin(tmp_path: Path) -> None:
    rng = np.random.default_rng(12)
    direct = _write(tmp_path, _two_link(xyz="0.4 0.1 0", rpy="0.3 0 0"), "direct.urdf")
    body = _joint("j1", "base", "l1", axis="0 1 0") + _link("l1")
    body += _joint("fix", "l1", "mid", type="fixed", xyz="0.4 0 0", limit="") + '<link name="mid"/>'
    body += _joint("j2", "mid", "l2", xyz="0 0.1 0", rpy="0.3 0 0", axis="0 1 0")
    folded = _write(tmp_path, body + _link("l2", mass=2.0, xyz="0.2 0.01 0"), "folded.urdf")
    a, b = load_robot(direct), load_robot(folded)
    np.testing.assert_allclose(b.origins, a.origins, rtol=0, atol=1e-15)  # one rotation and one sum: rounding only
    q, qd, qdd = rng.uniform(-2, 2, size=(3, 20, 2))
    np.testing.assert_allclose(inverse_dynamics(b, q, qd, qdd), inverse_dynamics(a, q, qd, qdd), rtol=0, atol=1e-12)


def test_attach_payload_equals_payload_written_into_the_urdf(tmp_path: Path) -> None:
    rng = np.random.default_rng(13)
    tool = _joint("tool_joint", "l2", "tool", type="fixed", xyz="0.25 0 0.02", rpy="0.1 0.5 -0.3", limit="")
    bare = load_robot(_write(tmp_path, _two_link() + tool + '<link name="tool"/>', "bare.urdf"))
    assert bare.tip_link == "tool"
    payload_inertia = np.array([[0.01, 0.001, 0.0], [0.001, 0.02, 0.0], [0.0, 0.0, 0.015]])
    payload_com = np.array([0.0, 0.03, 0.05])
    written = load_robot(
        _write(
            tmp_path, _two_link() + tool + _link("tool", mass=6.0, xyz="0 0.03 0.05", inertia=payload_inertia), "w.urdf"
        )
    )
    loaded = attach_payload(bare, 6.0, payload_com, payload_inertia)
    np.testing.assert_allclose(loaded.masses, written.masses, rtol=0, atol=1e-14)  # same sums, other order
    np.testing.assert_allclose(loaded.coms, written.coms, rtol=0, atol=1e-14)
    np.testing.assert_allclose(loaded.inertias, written.inertias, rtol=0, atol=1e-14)
    q, qd, qdd = rng.uniform(-2, 2, size=(3, 20, 2))
    np.testing.assert_allclose(
        inverse_dynamics(loaded, q, qd, qdd), inverse_dynamics(written, q, qd, qdd), atol=1e-12, rtol=0
    )
    assert bare.masses[-1] == 2.0  # the original model is untouched


# --- the tip link -----------------------------------------------------------------------------------


def test_several_chain_ends_is_an_error_listing_them(tmp_path: Path) -> None:
    body = _two_link() + _joint("j3", "l1", "side", axis="1 0 0") + _link("side")
    body += _joint("j4", "side", "side2") + _link("side2")
    error = _assert_error(_write(tmp_path, body), "tip_link")
    assert "l2" in str(error) and "side2" in str(error)
    # naming the tip resolves it; the other branch is locked at 0 and merged into body l1
    robot = load_robot(_write(tmp_path, body), tip_link="l2")
    assert robot.joint_names == ("j1", "j2")
    assert robot.masses[0] == 3.0


def test_explicit_tip_locks_what_follows(tmp_path: Path) -> None:
    robot = load_robot(_write(tmp_path, _two_link()), tip_link="l1")
    assert robot.joint_names == ("j1",)
    assert robot.masses[0] == 3.0  # l2 locked at q = 0 and merged
    np.testing.assert_allclose(robot.coms[0], [(0.1 + 2.0 * 0.6) / 3.0, 0.02 / 3.0, 0.0], rtol=0, atol=1e-15)


def test_default_tip_is_the_single_leaf_behind_fixed_joints(tmp_path: Path) -> None:
    tool = _joint("tool_joint", "l2", "tool", type="fixed", xyz="0.25 0 0", limit="") + '<link name="tool"/>'
    robot = load_robot(_write(tmp_path, _two_link() + tool))
    assert (robot.tip_link, robot.link_names) == ("tool", ("l1", "l2"))
    np.testing.assert_array_equal(robot.tip_offset[:3, 3], [0.25, 0.0, 0.0])
    # two leaves in the last body: the tip is the body's own link
    tool2 = _joint("flange_joint", "l2", "flange", type="fixed", limit="") + '<link name="flange"/>'
    assert load_robot(_write(tmp_path, _two_link() + tool + tool2)).tip_link == "l2"


def test_panda_loads_with_its_fingers_locked() -> None:
    robot = load_robot(PANDA)
    assert robot.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert robot.tip_link == "panda_hand_tcp"
    # hand 0.73 kg and two 0.015 kg fingers merged into body 7 (link 7: 0.735522 kg)
    np.testing.assert_allclose(robot.masses[-1], 0.735522 + 0.73 + 2 * 0.015, rtol=0, atol=1e-12)
