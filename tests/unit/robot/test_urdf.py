"""URDF → RobotModel: what the reader cannot represent exactly is refused with file, element and attribute.

Each case edits one attribute or element of a small valid two-joint arm (BASE, after robots/planar3r.urdf)
and checks the whole message, `<file>: <place>: expected <what>, got <value>`, from `load_robot` and from
`trajplan check` (exit 1, one line on stderr, no traceback). Then Drake's limits, read into the model.
"""

from __future__ import annotations

import contextlib
import dataclasses
import subprocess
import sys
from importlib.metadata import distribution
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from trajplan.cli.app import app
from trajplan.errors import RobotError
from trajplan.robot.chain import InertiaWarning
from trajplan.robot.model import replace_joint_data
from trajplan.robot.urdf import MAX_URDF_BYTES, load_robot

ROOT = Path(__file__).resolve().parents[3]
EXAMPLE_ROBOTS = Path(
    str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots"))
)

# Two revolute joints about z and a fixed tool frame; every element the checks visit appears once.
BASE = """<?xml version="1.0"?>
<robot name="faults" xmlns:drake="http://drake.mit.edu">
  <link name="base_link"/>
  <joint name="j1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="30" velocity="3"/>
    <dynamics friction="0.1" damping="0.2"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.35 0 0" rpy="0 0 0"/>
      <mass value="7"/>
      <inertia ixx="0.8" ixy="0" ixz="0" iyy="0.8" iyz="0" izz="0.8"/>
    </inertial>
    <visual>
      <origin xyz="0.35 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.7"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.35 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.7"/></geometry>
    </collision>
  </link>
  <joint name="j2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.7 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="25" velocity="3"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.5" ixy="0" ixz="0" iyy="0.5" iyz="0" izz="0.5"/>
    </inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
"""
TASK = """name = "faults"
robot = "robot.urdf"

[motion]
start = [0.0, 0.0]
goal = [0.5, 0.5]
"""
LINK2_OPEN = '<link name="link2">'
J2_OPEN = '<joint name="j2"'
TOOL_LINK = '<link name="tool"/>'
J1_LIMIT = '<limit lower="-3" upper="3" effort="30" velocity="3"/>'
J2_LIMIT = '<limit lower="-2" upper="2" effort="25" velocity="3"/>'
J2_ORIGIN = '<origin xyz="0.7 0 0" rpy="0 0 0"/>'
LINK2_MASS = '<mass value="5"/>'
LINK2_INERTIA = '<inertia ixx="0.5" ixy="0" ixz="0" iyy="0.5" iyz="0" izz="0.5"/>'
VISUAL_ORIGIN = '<visual>\n      <origin xyz="0.35 0 0" rpy="0 1.5707963267948966 0"/>'
COLLISION_ORIGIN = '<collision>\n      <origin xyz="0.35 0 0" rpy="0 1.5707963267948966 0"/>'
J2_AXIS = '<axis xyz="0 0 1"/>\n    <limit lower="-2"'
DUPLICATE_LINK2 = (
    '<link name="link2">\n    <inertial>\n      <mass value="99"/>\n'
    '      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>\n    </inertial>\n  </link>\n'
)


def _line(text: str, snippet: str, occurrence: int = 1) -> int:
    """The 1-based line of the ``occurrence``-th ``snippet`` in ``text``."""
    at = -1
    for _ in range(occurrence):
        at = text.index(snippet, at + 1)
    return text.count("\n", 0, at) + 1


def _edit(old: str, new: str) -> str:
    assert BASE.count(old) == 1, old  # each edit touches exactly the element it names
    return BASE.replace(old, new)


def _duplicate_link() -> str:
    return _edit('  <joint name="tool_joint"', DUPLICATE_LINK2 + '  <joint name="tool_joint"')


def _duplicate_joint() -> str:
    extra = '  <joint name="j2" type="fixed">\n    <parent link="tool"/>\n    <child link="flange"/>\n  </joint>\n'
    return _edit("</robot>", extra + '  <link name="flange"/>\n</robot>')


# (id, urdf text, place, expected, got): the message must be exactly "<file>: <place>: expected <expected>, got <got!r>"
CASES = [
    (
        "duplicate-link",
        _duplicate_link(),
        f"line {_line(_duplicate_link(), LINK2_OPEN, 2)} <link name>",
        f"a link name used once (also on line {_line(BASE, LINK2_OPEN)})",
        "link2",
    ),
    (
        "duplicate-joint",
        _duplicate_joint(),
        f"line {_line(_duplicate_joint(), J2_OPEN, 2)} <joint name>",
        f"a joint name used once (also on line {_line(BASE, J2_OPEN)})",
        "j2",
    ),
    (
        "unnamed-link",
        _edit(TOOL_LINK, "<link/>"),
        f"line {_line(BASE, TOOL_LINK)} <link>",
        "a name attribute",
        "none",
    ),
    (
        "origin-one-number",
        _edit(J2_ORIGIN, '<origin xyz="0.4"/>'),
        "joint 'j2' <origin xyz>",
        "3 finite numbers",
        "0.4",
    ),
    (
        "origin-four-numbers",
        _edit(J2_ORIGIN, '<origin xyz="0.7 0 0 0"/>'),
        "joint 'j2' <origin xyz>",
        "3 finite numbers",
        "0.7 0 0 0",
    ),
    ("origin-empty", _edit(J2_ORIGIN, '<origin xyz=""/>'), "joint 'j2' <origin xyz>", "3 finite numbers", ""),
    (
        "origin-nan",
        _edit(J2_ORIGIN, '<origin xyz="0.7 nan 0"/>'),
        "joint 'j2' <origin xyz>",
        "3 finite numbers",
        "0.7 nan 0",
    ),
    (
        "origin-inf",
        _edit(J2_ORIGIN, '<origin xyz="inf 0 0"/>'),
        "joint 'j2' <origin xyz>",
        "3 finite numbers",
        "inf 0 0",
    ),
    (
        "origin-overflow",  # Python's float reads 1e999 as inf
        _edit(J2_ORIGIN, '<origin xyz="1e999 0 0"/>'),
        "joint 'j2' <origin xyz>",
        "3 finite numbers",
        "1e999 0 0",
    ),
    ("rpy-two-numbers", _edit(J2_ORIGIN, '<origin rpy="0 0"/>'), "joint 'j2' <origin rpy>", "3 finite numbers", "0 0"),
    (
        "rpy-minus-inf",
        _edit(J2_ORIGIN, '<origin rpy="0 -inf 0"/>'),
        "joint 'j2' <origin rpy>",
        "3 finite numbers",
        "0 -inf 0",
    ),
    (
        "axis-two-numbers",
        _edit(J2_AXIS, '<axis xyz="0 1"/>\n    <limit lower="-2"'),
        "joint 'j2' <axis xyz>",
        "3 finite numbers",
        "0 1",
    ),
    (
        "axis-nan",
        _edit(J2_AXIS, '<axis xyz="0 NaN 1"/>\n    <limit lower="-2"'),
        "joint 'j2' <axis xyz>",
        "3 finite numbers",
        "0 NaN 1",
    ),
    (
        "axis-not-numbers",
        _edit(J2_AXIS, '<axis xyz="0,0,1"/>\n    <limit lower="-2"'),
        "joint 'j2' <axis xyz>",
        "3 finite numbers",
        "0,0,1",
    ),
    (
        "inertial-origin",
        _edit('<origin xyz="0.35 0 0" rpy="0 0 0"/>', '<origin xyz="0.35 0" rpy="0 0 0"/>'),
        "link 'link1' <inertial> <origin xyz>",
        "3 finite numbers",
        "0.35 0",
    ),
    (
        "visual-origin",
        _edit(VISUAL_ORIGIN, '<visual>\n      <origin xyz="0.35 0 0" rpy="nan 0 0"/>'),
        "link 'link1' <visual> <origin rpy>",
        "3 finite numbers",
        "nan 0 0",
    ),
    (
        "collision-origin",
        _edit(COLLISION_ORIGIN, '<collision>\n      <origin xyz="0.35 0 0 1" rpy="0 0 0"/>'),
        "link 'link1' <collision> <origin xyz>",
        "3 finite numbers",
        "0.35 0 0 1",
    ),
    *(
        (
            f"limit-{key}-{value}",
            _edit(J2_LIMIT, J2_LIMIT.replace(f'{key}="{old}"', f'{key}="{value}"')),
            f"joint 'j2' <limit {key}>",
            "a finite number",
            value,
        )
        for key, old, value in (
            ("lower", "-2", "-inf"),
            ("upper", "2", "nan"),
            ("velocity", "3", "inf"),
            ("velocity", "3", "3 3"),
            ("effort", "25", "Infinity"),
            ("effort", "25", "25 30"),
            ("effort", "25", "strong"),
        )
    ),
    (
        "limit-on-a-fixed-joint",  # checked everywhere, not only on the chain
        _edit('<origin xyz="0.5 0 0" rpy="0 0 0"/>\n  </joint>', '<limit effort="nan" velocity="1"/>\n  </joint>'),
        "joint 'tool_joint' <limit effort>",
        "a finite number",
        "nan",
    ),
    (
        "dynamics-friction",
        _edit('friction="0.1"', 'friction="nan"'),
        "joint 'j1' <dynamics friction>",
        "a finite number",
        "nan",
    ),
    (
        "dynamics-damping",
        _edit('damping="0.2"', 'damping="inf"'),
        "joint 'j1' <dynamics damping>",
        "a finite number",
        "inf",
    ),
    (
        "mass-nan",
        _edit(LINK2_MASS, '<mass value="nan"/>'),
        "link 'link2' <inertial> <mass value>",
        "a finite number",
        "nan",
    ),
    (
        "mass-two",
        _edit(LINK2_MASS, '<mass value="5 1"/>'),
        "link 'link2' <inertial> <mass value>",
        "a finite number",
        "5 1",
    ),
    (
        "inertia-inf",
        _edit(LINK2_INERTIA, LINK2_INERTIA.replace('ixx="0.5"', 'ixx="inf"')),
        "link 'link2' <inertial> <inertia ixx>",
        "a finite number",
        "inf",
    ),
    (
        "inertia-two",
        _edit(LINK2_INERTIA, LINK2_INERTIA.replace('iyz="0"', 'iyz="0 0"')),
        "link 'link2' <inertial> <inertia iyz>",
        "a finite number",
        "0 0",
    ),
    (
        "drake-acceleration-nan",
        _edit(J1_LIMIT, J1_LIMIT.replace("/>", ' drake:acceleration="nan"/>')),
        "joint 'j1' <limit drake:acceleration>",
        "a finite number",
        "nan",
    ),
    (
        "drake-jerk-two",
        _edit(J1_LIMIT, J1_LIMIT.replace("/>", ' drake:jerk="10 20"/>')),
        "joint 'j1' <limit drake:jerk>",
        "a finite number",
        "10 20",
    ),
    (
        "drake-acceleration-zero",  # 0 forbids any motion, and no convention makes it a placeholder
        _edit(J1_LIMIT, J1_LIMIT.replace("/>", ' drake:acceleration="0"/>')),
        "joint 'j1' <limit drake:acceleration>",
        "a number > 0",
        "0",
    ),
    (
        "drake-jerk-negative",
        _edit(J2_LIMIT, J2_LIMIT.replace("/>", ' drake:jerk="-5"/>')),
        "joint 'j2' <limit drake:jerk>",
        "a number > 0",
        "-5",
    ),
    (
        "two-origins",
        _edit(J2_ORIGIN, J2_ORIGIN + '\n    <origin xyz="0.9 0 0"/>'),
        "joint 'j2' <origin>",
        f"at most one <origin> (line {_line(BASE, J2_ORIGIN) + 1})",
        2,
    ),
    (
        "two-inertials",
        _edit(
            '    </inertial>\n  </link>\n  <joint name="tool_joint"',
            '    </inertial>\n    <inertial><mass value="1"/></inertial>\n  </link>\n  <joint name="tool_joint"',
        ),
        "link 'link2' <inertial>",
        f"at most one <inertial> (line {_line(BASE, '</inertial>', 2) + 1})",
        2,
    ),
    (
        "long-value-cut",  # the value is shown, cut to 80 characters, never a whole file
        _edit(J2_ORIGIN, f'<origin xyz="{"1 " * 5000}"/>'),
        "joint 'j2' <origin xyz>",
        "3 finite numbers",
        f"{('1 ' * 40)}… (10000 characters)",
    ),
]


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.urdf"
    path.write_text(text, encoding="utf-8")
    return path


def test_the_base_arm_loads(tmp_path: Path) -> None:
    robot = load_robot(_write(tmp_path, BASE))
    assert robot.joint_names == ("j1", "j2") and robot.tip_link == "tool"
    np.testing.assert_array_equal(robot.masses, [7.0, 5.0])
    np.testing.assert_array_equal(robot.acceleration, [np.inf, np.inf])  # no drake:acceleration
    np.testing.assert_array_equal(robot.jerk, [np.inf, np.inf])


@pytest.mark.parametrize(("text", "place", "expected", "got"), [case[1:] for case in CASES], ids=[c[0] for c in CASES])
def test_unrepresentable_urdf_is_refused(tmp_path: Path, text: str, place: str, expected: str, got: object) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(RobotError) as info:
        load_robot(path)
    assert str(info.value) == f"{path}: {place}: expected {expected}, got {got!r}"
    assert (info.value.field, info.value.got) == (place, got)


@pytest.mark.parametrize(("text", "place", "expected", "got"), [case[1:] for case in CASES], ids=[c[0] for c in CASES])
def test_check_reports_it_in_one_line(tmp_path: Path, text: str, place: str, expected: str, got: object) -> None:
    path = _write(tmp_path, text)
    task = tmp_path / "task.toml"
    task.write_text(TASK)
    result = CliRunner().invoke(app, ["check", str(task)])
    assert result.exit_code == 1, result.output
    assert isinstance(result.exception, SystemExit)  # typer's exit, not an escaped exception
    assert result.stderr == f"error: {path}: {place}: expected {expected}, got {got!r}\n"
    assert result.stdout == ""


def test_installed_check_prints_one_line_and_no_traceback(tmp_path: Path) -> None:
    path = _write(tmp_path, _edit(J2_AXIS, '<axis xyz="0 1"/>\n    <limit lower="-2"'))
    task = tmp_path / "task.toml"
    task.write_text(TASK)
    run = subprocess.run([sys.executable, "-m", "trajplan", "check", str(task)], capture_output=True, text=True)
    assert run.returncode == 1
    assert run.stderr == f"error: {path}: joint 'j2' <axis xyz>: expected 3 finite numbers, got '0 1'\n"
    assert run.stdout == ""


def test_duplicate_link_is_not_silently_replaced(tmp_path: Path) -> None:
    # Before: yourdfpy kept the second link2 and body 2 weighed 99 kg.
    with pytest.raises(RobotError, match=r"<link name>: expected a link name used once"):
        load_robot(_write(tmp_path, _duplicate_link()))


def test_an_oversized_file_is_refused_before_it_is_read(tmp_path: Path) -> None:
    path = tmp_path / "huge.urdf"
    with path.open("wb") as file:  # sparse: one byte over the bound costs no disk and no writing
        file.truncate(MAX_URDF_BYTES + 1)
    with pytest.raises(RobotError) as info:
        load_robot(path)
    assert str(info.value) == (
        f"{path}: file: expected a URDF of at most {MAX_URDF_BYTES} bytes (10 MB), got '{MAX_URDF_BYTES + 1} bytes'"
    )
    assert info.value.__cause__ is None  # refused on its size: no parser was involved


def test_a_file_at_the_bound_is_parsed(tmp_path: Path) -> None:
    path = _write(tmp_path, BASE)
    with path.open("ab") as file:  # pad with white space to exactly the bound: still a valid URDF
        file.write(b" " * (MAX_URDF_BYTES - path.stat().st_size))
    assert path.stat().st_size == MAX_URDF_BYTES
    assert load_robot(path).joint_names == ("j1", "j2")


def test_drake_prefix_without_its_namespace_is_malformed(tmp_path: Path) -> None:
    text = _edit(' xmlns:drake="http://drake.mit.edu"', "").replace(
        J1_LIMIT, J1_LIMIT.replace("/>", ' drake:acceleration="5"/>')
    )
    path = _write(tmp_path, text)
    with pytest.raises(RobotError) as info:
        load_robot(path)
    assert str(info.value).startswith(f"{path}: line {_line(text, J1_LIMIT[:20])}: expected well-formed XML, got ")
    assert "Namespace prefix drake" in str(info.value)


# --- Drake's limits ---------------------------------------------------------------------------------


def test_drake_acceleration_and_jerk_are_read(tmp_path: Path) -> None:
    text = _edit(J1_LIMIT, J1_LIMIT.replace("/>", ' drake:acceleration="8.57" drake:jerk="1000"/>'))
    text = text.replace(J2_LIMIT, J2_LIMIT.replace("/>", ' drake:acceleration="12.5"/>'))
    # on a joint off the chain (the fixed tool joint) they are checked but belong to no actuated joint
    text = text.replace(
        '<origin xyz="0.5 0 0" rpy="0 0 0"/>\n  </joint>',
        '<origin xyz="0.5 0 0" rpy="0 0 0"/>\n    <limit effort="1" velocity="1" drake:jerk="7"/>\n  </joint>',
    )
    robot = load_robot(_write(tmp_path, text))
    np.testing.assert_array_equal(robot.acceleration, [8.57, 12.5])  # exactly the decimal read by float()
    np.testing.assert_array_equal(robot.jerk, [1000.0, np.inf])
    np.testing.assert_array_equal(robot.velocity, [3.0, 3.0])  # URDF's own limits unchanged
    np.testing.assert_array_equal(robot.effort, [30.0, 25.0])
    assert not robot.acceleration.flags.writeable and not robot.jerk.flags.writeable


def test_drake_limits_on_a_continuous_joint_and_a_foreign_namespace(tmp_path: Path) -> None:
    continuous = '<limit effort="30" velocity="3" drake:acceleration="4" other:acceleration="99" other:jerk="98"/>'
    text = _edit(J1_LIMIT, continuous).replace(
        '<joint name="j1" type="revolute">', '<joint name="j1" type="continuous">'
    )
    text = text.replace('xmlns:drake="http://drake.mit.edu"', 'xmlns:drake="http://drake.mit.edu" xmlns:other="urn:x"')
    robot = load_robot(_write(tmp_path, text))
    assert robot.joint_types == ("continuous", "revolute")
    np.testing.assert_array_equal(robot.acceleration, [4.0, np.inf])  # only Drake's namespace is read
    np.testing.assert_array_equal(robot.jerk, [np.inf, np.inf])


def test_drake_iiwa_style_urdf_reads_like_its_published_table(tmp_path: Path) -> None:
    # Drake's iiwa14 URDFs write <limit drake:acceleration="8.57" effort="320" …/> (attribute first) for joint 1.
    limit = (
        '<limit drake:acceleration="8.57" effort="320" lower="-2.96705972839" upper="2.96705972839"'
        ' velocity="1.4835298641951802"/>'
    )
    robot = load_robot(_write(tmp_path, _edit(J1_LIMIT, limit)))
    assert robot.acceleration[0] == 8.57 and robot.effort[0] == 320.0 and robot.upper[0] == 2.96705972839


def test_replace_joint_data_takes_acceleration_and_jerk(tmp_path: Path) -> None:
    robot = load_robot(_write(tmp_path, BASE))
    replaced = replace_joint_data(robot, acceleration=[1.0, 2.0], jerk=np.array([3.0, 4.0]))
    np.testing.assert_array_equal(replaced.acceleration, [1.0, 2.0])
    np.testing.assert_array_equal(replaced.jerk, [3.0, 4.0])
    np.testing.assert_array_equal(robot.acceleration, [np.inf, np.inf])  # the original is untouched
    for field in dataclasses.fields(replaced):
        value = getattr(replaced, field.name)
        if isinstance(value, np.ndarray):
            assert not value.flags.writeable, field.name
    with pytest.raises(ValueError, match=r"jerk: expected shape \(2,\)"):
        replace_joint_data(robot, jerk=[1.0])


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
