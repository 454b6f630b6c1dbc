"""MoveIt's SRDF and the planning scene's allowed collision matrix (README §Self-collision): the shipped Panda SRDF
(tests/data/moveit/panda.srdf, from KavrakiLab/vamp) read against its own XML by another route (the standard
library's parser), and each malformed file refused in one line naming the file and the element."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml
from data import DATA

from trajplan.errors import TaskError
from trajplan.io.moveit import read_scene_file, read_srdf_file
from trajplan.problem.spec import DEFAULT_DISABLED

MOVEIT = DATA / "moveit"
SRDF = MOVEIT / "panda.srdf"
BOX_SCENE = MOVEIT / "box-scene0001.yaml"
TASK = Path("task.toml")


def _srdf(file: Path):
    return read_srdf_file({"srdf": str(file)}, file.parent, TASK)


def test_the_panda_srdf_gives_its_disabled_pairs_in_file_order() -> None:
    srdf = _srdf(SRDF)
    expected = [
        (e.get("link1"), e.get("link2"), e.get("reason")) for e in ET.parse(SRDF).getroot().iter("disable_collisions")
    ]
    assert list(srdf.disabled) == expected
    assert len(srdf.disabled) == 34  # grep -c disable_collisions panda.srdf
    assert srdf.groups == ("panda_arm", "hand", "panda_arm_hand")
    assert srdf.data == SRDF.read_bytes()  # a result stores the bytes


def test_no_srdf_key_reads_as_none() -> None:
    assert read_srdf_file({}, MOVEIT, TASK) is None


def test_enable_and_default_disable_are_kept(tmp_path: Path) -> None:
    text = (
        "<robot name='r'><disable_default_collisions link='a'/><enable_collisions link1='a' link2='b'/>"
        "<disable_collisions link1='b' link2='c' reason='Never'/></robot>"
    )
    srdf = _write_and_read(tmp_path, text)
    assert srdf.disabled == (("b", "c", "Never"), ("a", DEFAULT_DISABLED, "disable_default_collisions"))
    assert srdf.enabled == (("a", "b"),)


def _write_and_read(folder: Path, text: str):
    file = folder / "robot.srdf"
    file.write_text(text)
    return _srdf(file)


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("<robot><disable_collisions link1='a' link2='b'", "line 1"),  # not well-formed
        ("<urdf/>", "line 1"),  # not an SRDF root
        ("<robot>\n<disable_collisions link1='a'/></robot>", "disable_collisions[0] @link2 (line 2)"),
        ("<robot><disable_collisions link1='' link2='b'/></robot>", "disable_collisions[0] @link1 (line 1)"),
        ("<robot><disable_default_collisions/></robot>", "disable_default_collisions[0] @link (line 1)"),
        (
            "<!DOCTYPE r [<!ENTITY e SYSTEM 'file:///etc/passwd'>]><robot><disable_collisions link1='&e;' link2='b'/>"
            "</robot>",
            "line 1",
        ),  # fmt: skip  an external entity is refused, never read
    ],
)
def test_a_malformed_srdf_is_one_line_naming_the_file_and_the_element(tmp_path: Path, text: str, field: str) -> None:
    with pytest.raises(TaskError) as caught:
        _write_and_read(tmp_path, text)
    message = str(caught.value)
    assert message.startswith(f"{caught.value.path}: {field}: expected ")
    assert caught.value.path.name == "robot.srdf"
    assert "\n" not in message


def test_a_missing_srdf_names_the_task_key(tmp_path: Path) -> None:
    with pytest.raises(TaskError, match=r"task\.toml: srdf: expected an existing MoveIt SRDF file"):
        read_srdf_file({"srdf": "gone.srdf"}, tmp_path, TASK)


def test_the_allowed_collision_matrix_gives_its_true_pairs_once() -> None:
    matrix = yaml.safe_load(BOX_SCENE.read_text())["allowed_collision_matrix"]
    names, values = matrix["entry_names"], matrix["entry_values"]
    expected = {frozenset((names[i], names[j])) for i in range(len(names)) for j in range(len(names)) if values[i][j]}
    allowed = read_scene_file({"scene": str(BOX_SCENE)}, BOX_SCENE.parent, TASK).allowed
    assert {frozenset(pair) for pair in allowed} == expected
    assert len(allowed) == len(expected)  # each pair once


@pytest.mark.parametrize(
    ("matrix", "field"),
    [
        ("{entry_names: [a, b], entry_values: [[false, true]]}", "allowed_collision_matrix.entry_values"),
        ("{entry_names: [a, b], entry_values: [[false, true], [false]]}", "allowed_collision_matrix.entry_values[1]"),
        (
            "{entry_names: [a, b], entry_values: [[false, 1], [1, false]]}",
            "allowed_collision_matrix.entry_values[0][1]",
        ),  # fmt: skip
        (
            "{entry_names: [a, b], entry_values: [[false, true], [false, false]]}",
            "allowed_collision_matrix.entry_values[1][0]",
        ),  # fmt: skip  not symmetric
        ("{entry_names: [a, a], entry_values: [[false, true], [true, false]]}", "allowed_collision_matrix.entry_names"),
    ],
)
def test_a_malformed_matrix_names_the_scene_file_and_the_yaml_path(tmp_path: Path, matrix: str, field: str) -> None:
    scene = tmp_path / "scene.yaml"
    scene.write_text(f"world: {{collision_objects: []}}\nallowed_collision_matrix: {matrix}\n")
    with pytest.raises(TaskError) as caught:
        read_scene_file({"scene": str(scene)}, tmp_path, TASK)
    assert str(caught.value).startswith(f"{scene}: {field}: expected ")
