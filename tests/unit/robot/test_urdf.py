"""The strict URDF reader: what it cannot represent exactly is refused with file, element and attribute.

Each case edits one attribute or element of a small valid two-joint arm (`data.urdfs.BASE`, after
robots/planar3r.urdf) and checks the whole message, `<file>: <place>: expected <what>, got <value>`, from
`load_robot` (through `trajplan check`: tests/feature/test_faults_robot.py). Then Drake's limits, read into the
model; the published and shipped arms, which must still load; the reader's other rules (files, XML, yourdfpy's
failures, inertials, joint types, the tip link) and its checks of <collision> elements.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np
import pytest
from data.urdfs import (
    BASE,
    EXAMPLE_ROBOTS,
    J1_LIMIT,
    J2_LIMIT,
    LIMIT,
    UNREPRESENTABLE,
    assert_robot_error,
    duplicate_link,
    edited,
    joint_xml,
    line_of,
    link_xml,
    two_link_arm,
    write_arm,
    write_urdf,
)

from trajplan.errors import RobotError
from trajplan.robot.chain import InertiaWarning
from trajplan.robot.dynamics import collision_poses
from trajplan.robot.urdf import MAX_URDF_BYTES, load_robot

ROOT = Path(__file__).resolve().parents[3]


def test_the_base_arm_loads(tmp_path: Path) -> None:
    robot = load_robot(write_urdf(tmp_path, BASE))
    assert robot.joint_names == ("j1", "j2") and robot.tip_link == "tool"
    np.testing.assert_array_equal(robot.masses, [7.0, 5.0])
    np.testing.assert_array_equal(robot.acceleration, [np.inf, np.inf])  # no drake:acceleration
    np.testing.assert_array_equal(robot.jerk, [np.inf, np.inf])


@pytest.mark.parametrize(
    ("text", "place", "expected", "got"),
    [case[1:] for case in UNREPRESENTABLE],
    ids=[case[0] for case in UNREPRESENTABLE],
)
def test_unrepresentable_urdf_is_refused(tmp_path: Path, text: str, place: str, expected: str, got: object) -> None:
    path = write_urdf(tmp_path, text)
    with pytest.raises(RobotError) as info:
        load_robot(path)
    assert str(info.value) == f"{path}: {place}: expected {expected}, got {got!r}"
    assert (info.value.field, info.value.got) == (place, got)


def test_duplicate_link_is_not_silently_replaced(tmp_path: Path) -> None:
    # Before: yourdfpy kept the second link2 and body 2 weighed 99 kg.
    with pytest.raises(RobotError, match=r"<link name>: expected a link name used once"):
        load_robot(write_urdf(tmp_path, duplicate_link()))


def test_an_oversized_file_is_refused_before_it_is_read(tmp_path: Path) -> None:
    path = tmp_path / "huge.urdf"
    with path.open("wb") as file:  # sparse: one byte over the bound costs no disk and no writing
        file.truncate(MAX_URDF_BYTES + 1)
    with pytest.raises(RobotError) as info:
        load_robot(path)
    assert str(info.value) == (
        f"{path}: file: expected a URDF file of at most {MAX_URDF_BYTES} bytes, got {MAX_URDF_BYTES + 1} bytes"
    )
    assert info.value.__cause__ is None  # refused on its size: no parser was involved


def test_a_file_at_the_bound_is_parsed(tmp_path: Path) -> None:
    path = write_urdf(tmp_path, BASE)
    with path.open("ab") as file:  # pad with white space to exactly the bound: still a valid URDF
        file.write(b" " * (MAX_URDF_BYTES - path.stat().st_size))
    assert path.stat().st_size == MAX_URDF_BYTES
    assert load_robot(path).joint_names == ("j1", "j2")


def test_drake_prefix_without_its_namespace_is_malformed(tmp_path: Path) -> None:
    text = edited(' xmlns:drake="http://drake.mit.edu"', "").replace(
        J1_LIMIT, J1_LIMIT.replace("/>", ' drake:acceleration="5"/>')
    )
    path = write_urdf(tmp_path, text)
    with pytest.raises(RobotError) as info:
        load_robot(path)
    assert str(info.value).startswith(f"{path}: line {line_of(text, J1_LIMIT[:20])}: expected well-formed XML, got ")
    assert "Namespace prefix drake" in str(info.value)


# --- Drake's limits ---------------------------------------------------------------------------------


def test_drake_acceleration_and_jerk_are_read(tmp_path: Path) -> None:
    text = edited(J1_LIMIT, J1_LIMIT.replace("/>", ' drake:acceleration="8.57" drake:jerk="1000"/>'))
    text = text.replace(J2_LIMIT, J2_LIMIT.replace("/>", ' drake:acceleration="12.5"/>'))
    # on a joint off the chain (the fixed tool joint) they are checked but belong to no actuated joint
    text = text.replace(
        '<origin xyz="0.5 0 0" rpy="0 0 0"/>\n  </joint>',
        '<origin xyz="0.5 0 0" rpy="0 0 0"/>\n    <limit effort="1" velocity="1" drake:jerk="7"/>\n  </joint>',
    )
    robot = load_robot(write_urdf(tmp_path, text))
    np.testing.assert_array_equal(robot.acceleration, [8.57, 12.5])  # exactly the decimal read by float()
    np.testing.assert_array_equal(robot.jerk, [1000.0, np.inf])
    np.testing.assert_array_equal(robot.velocity, [3.0, 3.0])  # URDF's own limits unchanged
    np.testing.assert_array_equal(robot.effort, [30.0, 25.0])
    assert not robot.acceleration.flags.writeable and not robot.jerk.flags.writeable


def test_drake_limits_on_a_continuous_joint_and_a_foreign_namespace(tmp_path: Path) -> None:
    continuous = '<limit effort="30" velocity="3" drake:acceleration="4" other:acceleration="99" other:jerk="98"/>'
    text = edited(J1_LIMIT, continuous).replace(
        '<joint name="j1" type="revolute">', '<joint name="j1" type="continuous">'
    )
    text = text.replace('xmlns:drake="http://drake.mit.edu"', 'xmlns:drake="http://drake.mit.edu" xmlns:other="urn:x"')
    robot = load_robot(write_urdf(tmp_path, text))
    assert robot.joint_types == ("continuous", "revolute")
    np.testing.assert_array_equal(robot.acceleration, [4.0, np.inf])  # only Drake's namespace is read
    np.testing.assert_array_equal(robot.jerk, [np.inf, np.inf])


def test_drake_iiwa_style_urdf_reads_like_its_published_table(tmp_path: Path) -> None:
    # Drake's iiwa14 URDFs write <limit drake:acceleration="8.57" effort="320" …/> (attribute first) for joint 1.
    limit = (
        '<limit drake:acceleration="8.57" effort="320" lower="-2.96705972839" upper="2.96705972839"'
        ' velocity="1.4835298641951802"/>'
    )
    robot = load_robot(write_urdf(tmp_path, edited(J1_LIMIT, limit)))
    assert robot.acceleration[0] == 8.57 and robot.effort[0] == 320.0 and robot.upper[0] == 2.96705972839


# --- what must still load -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "urdf",
    [
        *sorted((ROOT / "robots").glob("*.urdf")),
        *sorted((ROOT / "tests" / "data").glob("*.urdf")),
        EXAMPLE_ROBOTS / "ur_description" / "urdf" / "ur5_robot.urdf",
        EXAMPLE_ROBOTS / "panda_description" / "urdf" / "panda.urdf",
    ],
    ids=lambda path: path.name,
)
def test_published_and_shipped_urdfs_still_load(urdf: Path) -> None:
    # The PUMA tables have unrealisable link inertias, a warning by design (README, "Robots"); any other
    # warning fails the test (filterwarnings = error).
    with pytest.warns(InertiaWarning) if urdf.name.startswith("puma560") else contextlib.nullcontext():
        robot = load_robot(urdf)
    assert robot.n_dof >= 1
    assert np.all(np.isfinite(robot.origins)) and np.all(np.isfinite(robot.inertias))
    np.testing.assert_array_equal(robot.acceleration, np.full(robot.n_dof, np.inf))  # none of them has Drake's


# --- the reader's rules ----------------------------------------------------------------------------


def test_missing_file_is_an_error(tmp_path: Path) -> None:
    assert_robot_error(tmp_path / "nowhere.urdf", "file")


def test_malformed_xml_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text('<?xml version="1.0"?>\n<robot name="x">\n  <link name="a">\n</robot>\n')
    error = assert_robot_error(path, "line 4")
    assert isinstance(error.__cause__, Exception)  # the lxml error is chained


def test_yourdfpy_validation_failure_names_the_joint(tmp_path: Path) -> None:
    assert_robot_error(write_arm(tmp_path, two_link_arm(limit="")), "joint 'j2' <limit>")


def test_yourdfpy_parse_failure_is_wrapped(tmp_path: Path) -> None:
    body = '<joint name="j1" type="revolute"><child link="l1"/></joint>' + link_xml("l1")
    error = assert_robot_error(write_arm(tmp_path, body), "<robot>")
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
    body = joint_xml("j1", "base", "l1") + f'<link name="l1"><inertial>{inertial}</inertial></link>'
    error = assert_robot_error(write_arm(tmp_path, body), "link 'l1' <inertial>")
    assert detail in str(error)


def test_unknown_tip_link_is_an_error(tmp_path: Path) -> None:
    assert_robot_error(write_arm(tmp_path, two_link_arm()), "tip_link", tip_link="l9")


@pytest.mark.parametrize("joint_type", ["floating", "planar"])
def test_floating_and_planar_joints_are_not_supported(tmp_path: Path, joint_type: str) -> None:
    error = assert_robot_error(write_arm(tmp_path, two_link_arm(type=joint_type)), "joint 'j2' type")
    assert "not supported" in str(error)


def test_mimic_joint_on_the_chain_is_an_error(tmp_path: Path) -> None:
    body = two_link_arm(limit=LIMIT + '<mimic joint="j1"/>')
    assert_robot_error(write_arm(tmp_path, body), "joint 'j2' <mimic>")


# --- collision elements ----------------------------------------------------------------------------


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
