"""URDF texts and files made for the robot tests (tests/unit/robot/, feature/test_faults_robot.py).

* A two-link arm assembled from link and joint elements (`two_link_arm`, `write_arm`): the reader's rules, merging
  and tip links, each test changing the element it checks.
* `BASE`, a small valid two-joint arm (after robots/planar3r.urdf) whose every element the reader checks appears
  once, and `UNREPRESENTABLE`: edits of it the reader must refuse, each with the whole message it must give.
* example-robot-data's published arms and `COLLISION_ARM` (tests/data/collision_arm.urdf), read without the
  inertia warnings some of them give.
"""

from __future__ import annotations

import warnings
from importlib.metadata import distribution
from pathlib import Path

import numpy as np
import pytest

from trajplan.errors import RobotError
from trajplan.robot.chain import InertiaWarning
from trajplan.robot.model import RobotModel
from trajplan.robot.urdf import load_robot

DATA = Path(__file__).resolve().parent


# --- a two-link arm --------------------------------------------------------------------------------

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


def link_xml(name: str, mass: float = 1.0, xyz: str = "0.1 0 0", rpy: str = "0 0 0", inertia=None) -> str:
    inertia = np.diag([0.02, 0.03, 0.04]) if inertia is None else np.asarray(inertia)
    return LINK.format(name=name, xyz=xyz, rpy=rpy, mass=repr(float(mass)), i=inertia.tolist())


def joint_xml(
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


def vector_text(vector: np.ndarray) -> str:
    """A vector as URDF text, every digit kept (repr of floats round-trips exactly)."""
    return " ".join(map(repr, np.asarray(vector, dtype=float).tolist()))


def write_arm(tmp_path: Path, body: str, name: str = "robot.urdf") -> Path:
    path = tmp_path / name
    path.write_text(f'<?xml version="1.0"?>\n<robot name="test">\n  <link name="base"/>{body}\n</robot>\n')
    return path


def two_link_arm(**joint2) -> str:
    return (
        joint_xml("j1", "base", "l1", axis="0 1 0")
        + link_xml("l1")
        + joint_xml("j2", "l1", "l2", **({"xyz": "0.4 0 0", "axis": "0 1 0"} | joint2))
        + link_xml("l2", mass=2.0, xyz="0.2 0.01 0")
    )


def assert_robot_error(path: Path, place: str, tip_link: str | None = None) -> RobotError:
    with pytest.raises(RobotError) as info:
        load_robot(path, tip_link=tip_link)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    assert place in message, message
    return info.value


# --- the base arm and its faults -------------------------------------------------------------------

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
BASE_TASK = """name = "faults"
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


def line_of(text: str, snippet: str, occurrence: int = 1) -> int:
    """The 1-based line of the ``occurrence``-th ``snippet`` in ``text``."""
    at = -1
    for _ in range(occurrence):
        at = text.index(snippet, at + 1)
    return text.count("\n", 0, at) + 1


def edited(old: str, new: str) -> str:
    assert BASE.count(old) == 1, old  # each edit touches exactly the element it names
    return BASE.replace(old, new)


def duplicate_link() -> str:
    return edited('  <joint name="tool_joint"', DUPLICATE_LINK2 + '  <joint name="tool_joint"')


def duplicate_joint() -> str:
    extra = '  <joint name="j2" type="fixed">\n    <parent link="tool"/>\n    <child link="flange"/>\n  </joint>\n'
    return edited("</robot>", extra + '  <link name="flange"/>\n</robot>')


# (id, urdf text, place, expected, got): the message must be exactly "<file>: <place>: expected <expected>, got <got!r>"
UNREPRESENTABLE = [
    (
        "duplicate-link",
        duplicate_link(),
        f"line {line_of(duplicate_link(), LINK2_OPEN, 2)} <link name>",
        f"a link name used once (also on line {line_of(BASE, LINK2_OPEN)})",
        "link2",
    ),
    (
        "duplicate-joint",
        duplicate_joint(),
        f"line {line_of(duplicate_joint(), J2_OPEN, 2)} <joint name>",
        f"a joint name used once (also on line {line_of(BASE, J2_OPEN)})",
        "j2",
    ),
    (
        "unnamed-link",
        edited(TOOL_LINK, "<link/>"),
        f"line {line_of(BASE, TOOL_LINK)} <link>",
        "a name attribute",
        "none",
    ),
    (
        "origin-one-number",
        edited(J2_ORIGIN, '<origin xyz="0.4"/>'),
        "joint 'j2' <origin xyz>",
        "3 finite numbers",
        "0.4",
    ),
    (
        "origin-four-numbers",
        edited(J2_ORIGIN, '<origin xyz="0.7 0 0 0"/>'),
        "joint 'j2' <origin xyz>",
        "3 finite numbers",
        "0.7 0 0 0",
    ),
    ("origin-empty", edited(J2_ORIGIN, '<origin xyz=""/>'), "joint 'j2' <origin xyz>", "3 finite numbers", ""),
    (
        "origin-nan",
        edited(J2_ORIGIN, '<origin xyz="0.7 nan 0"/>'),
        "joint 'j2' <origin xyz>",
        "3 finite numbers",
        "0.7 nan 0",
    ),
    (
        "origin-inf",
        edited(J2_ORIGIN, '<origin xyz="inf 0 0"/>'),
        "joint 'j2' <origin xyz>",
        "3 finite numbers",
        "inf 0 0",
    ),
    (
        "origin-overflow",  # Python's float reads 1e999 as inf
        edited(J2_ORIGIN, '<origin xyz="1e999 0 0"/>'),
        "joint 'j2' <origin xyz>",
        "3 finite numbers",
        "1e999 0 0",
    ),
    ("rpy-two-numbers", edited(J2_ORIGIN, '<origin rpy="0 0"/>'), "joint 'j2' <origin rpy>", "3 finite numbers", "0 0"),
    (
        "rpy-minus-inf",
        edited(J2_ORIGIN, '<origin rpy="0 -inf 0"/>'),
        "joint 'j2' <origin rpy>",
        "3 finite numbers",
        "0 -inf 0",
    ),
    (
        "axis-two-numbers",
        edited(J2_AXIS, '<axis xyz="0 1"/>\n    <limit lower="-2"'),
        "joint 'j2' <axis xyz>",
        "3 finite numbers",
        "0 1",
    ),
    (
        "axis-nan",
        edited(J2_AXIS, '<axis xyz="0 NaN 1"/>\n    <limit lower="-2"'),
        "joint 'j2' <axis xyz>",
        "3 finite numbers",
        "0 NaN 1",
    ),
    (
        "axis-not-numbers",
        edited(J2_AXIS, '<axis xyz="0,0,1"/>\n    <limit lower="-2"'),
        "joint 'j2' <axis xyz>",
        "3 finite numbers",
        "0,0,1",
    ),
    (
        "inertial-origin",
        edited('<origin xyz="0.35 0 0" rpy="0 0 0"/>', '<origin xyz="0.35 0" rpy="0 0 0"/>'),
        "link 'link1' <inertial> <origin xyz>",
        "3 finite numbers",
        "0.35 0",
    ),
    (
        "visual-origin",
        edited(VISUAL_ORIGIN, '<visual>\n      <origin xyz="0.35 0 0" rpy="nan 0 0"/>'),
        "link 'link1' <visual> <origin rpy>",
        "3 finite numbers",
        "nan 0 0",
    ),
    (
        "collision-origin",
        edited(COLLISION_ORIGIN, '<collision>\n      <origin xyz="0.35 0 0 1" rpy="0 0 0"/>'),
        "link 'link1' <collision> <origin xyz>",
        "3 finite numbers",
        "0.35 0 0 1",
    ),
    *(
        (
            f"limit-{key}-{value}",
            edited(J2_LIMIT, J2_LIMIT.replace(f'{key}="{old}"', f'{key}="{value}"')),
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
        edited('<origin xyz="0.5 0 0" rpy="0 0 0"/>\n  </joint>', '<limit effort="nan" velocity="1"/>\n  </joint>'),
        "joint 'tool_joint' <limit effort>",
        "a finite number",
        "nan",
    ),
    (
        "dynamics-friction",
        edited('friction="0.1"', 'friction="nan"'),
        "joint 'j1' <dynamics friction>",
        "a finite number",
        "nan",
    ),
    (
        "dynamics-damping",
        edited('damping="0.2"', 'damping="inf"'),
        "joint 'j1' <dynamics damping>",
        "a finite number",
        "inf",
    ),
    (
        "mass-nan",
        edited(LINK2_MASS, '<mass value="nan"/>'),
        "link 'link2' <inertial> <mass value>",
        "a finite number",
        "nan",
    ),
    (
        "mass-two",
        edited(LINK2_MASS, '<mass value="5 1"/>'),
        "link 'link2' <inertial> <mass value>",
        "a finite number",
        "5 1",
    ),
    (
        "inertia-inf",
        edited(LINK2_INERTIA, LINK2_INERTIA.replace('ixx="0.5"', 'ixx="inf"')),
        "link 'link2' <inertial> <inertia ixx>",
        "a finite number",
        "inf",
    ),
    (
        "inertia-two",
        edited(LINK2_INERTIA, LINK2_INERTIA.replace('iyz="0"', 'iyz="0 0"')),
        "link 'link2' <inertial> <inertia iyz>",
        "a finite number",
        "0 0",
    ),
    (
        "drake-acceleration-nan",
        edited(J1_LIMIT, J1_LIMIT.replace("/>", ' drake:acceleration="nan"/>')),
        "joint 'j1' <limit drake:acceleration>",
        "a finite number",
        "nan",
    ),
    (
        "drake-jerk-two",
        edited(J1_LIMIT, J1_LIMIT.replace("/>", ' drake:jerk="10 20"/>')),
        "joint 'j1' <limit drake:jerk>",
        "a finite number",
        "10 20",
    ),
    (
        "drake-acceleration-zero",  # 0 forbids any motion, and no convention makes it a placeholder
        edited(J1_LIMIT, J1_LIMIT.replace("/>", ' drake:acceleration="0"/>')),
        "joint 'j1' <limit drake:acceleration>",
        "a number > 0",
        "0",
    ),
    (
        "drake-jerk-negative",
        edited(J2_LIMIT, J2_LIMIT.replace("/>", ' drake:jerk="-5"/>')),
        "joint 'j2' <limit drake:jerk>",
        "a number > 0",
        "-5",
    ),
    (
        "two-origins",
        edited(J2_ORIGIN, J2_ORIGIN + '\n    <origin xyz="0.9 0 0"/>'),
        "joint 'j2' <origin>",
        f"at most one <origin> (line {line_of(BASE, J2_ORIGIN) + 1})",
        2,
    ),
    (
        "two-inertials",
        edited(
            '    </inertial>\n  </link>\n  <joint name="tool_joint"',
            '    </inertial>\n    <inertial><mass value="1"/></inertial>\n  </link>\n  <joint name="tool_joint"',
        ),
        "link 'link2' <inertial>",
        f"at most one <inertial> (line {line_of(BASE, '</inertial>', 2) + 1})",
        2,
    ),
    (
        "long-value-cut",  # the value is shown, cut to 80 characters, never a whole file
        edited(J2_ORIGIN, f'<origin xyz="{"1 " * 5000}"/>'),
        "joint 'j2' <origin xyz>",
        "3 finite numbers",
        f"{('1 ' * 40)}… (10000 characters)",
    ),
]


def write_urdf(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.urdf"
    path.write_text(text, encoding="utf-8")
    return path


# --- published arms, and one with primitives -------------------------------------------------------

COLLISION_ARM = DATA / "collision_arm.urdf"
# example-robot-data (a test dependency) installs its URDFs as package data, without a Python module;
# its meshes are found through package://example-robot-data/..., relative to the `share` folder.
EXAMPLE_SHARE = Path(str(distribution("example-robot-data").locate_file("cmeel.prefix/share")))
EXAMPLE_ROBOTS = EXAMPLE_SHARE / "example-robot-data" / "robots"
UR5 = EXAMPLE_ROBOTS / "ur_description" / "urdf" / "ur5_robot.urdf"
PANDA = EXAMPLE_ROBOTS / "panda_description" / "urdf" / "panda.urdf"
# The same Panda with each link's mesh replaced by a cylinder between two spheres (MoveIt's style).
PANDA_PRIMITIVES = EXAMPLE_ROBOTS / "panda_description" / "urdf" / "panda_collision.urdf"


def load_quietly(urdf: Path) -> RobotModel:
    with warnings.catch_warnings():
        # published inertias may be unrealisable: the loader warns, and that is tested elsewhere
        warnings.simplefilter("ignore", InertiaWarning)
        return load_robot(urdf)
