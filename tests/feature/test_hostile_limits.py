"""A hostile or careless MoveIt joint_limits.yaml (README, limits): every case is one error naming the YAML file and
the place, refused before anything is built from it; nothing is solved."""

from __future__ import annotations

from pathlib import Path

import pytest
from data import DATA, panda_task

import trajplan


def _with_limits(tmp_path: Path, yaml_text: str) -> Path:
    (tmp_path / "limits.yaml").write_text(yaml_text)
    path = panda_task(tmp_path, "")
    path.write_text('limits_file = "limits.yaml"\n' + path.read_text())
    return path


BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{chr(98 + k)}: &{chr(98 + k)} [{', '.join(['*' + chr(97 + k)] * 9)}]\n" for k in range(8)
)


@pytest.mark.parametrize(
    ("text", "place", "expected"),
    [
        (BOMB + "joint_limits: {}\n", "line", "at most 8 aliases"),
        ("joint_limits:\n  panda_joint1:\n    max_velocity: 1.0\n    max_velocity: 2.0\n", "line", "duplicate key"),
        ("joint_limits: !!python/object:os.system {}\n", "line", "no YAML tags"),
        ("joint_limits:\n  x: " + "[" * 2000 + "]" * 2000 + "\n", "line", "nested at most 32 deep"),
        ("joint_limits:\n  panda_joint1:\n    max_velocity: " + "9" * 5000 + "\n", "line", "at most 30 digits"),
        (
            "joint_limits:\n  panda_joint1:\n    has_velocity_limits: true\n    max_velocity: 1e-300\n",
            "joint_limits.panda_joint1.max_velocity",
            "a number from 1e-06 to 1e+09",
        ),
        (
            "joint_limits:\n  panda_joint1:\n    has_deceleration_limits: true\n    max_deceleration: .nan\n",
            "joint_limits.panda_joint1.max_deceleration",
            "whose size is from 1e-06",
        ),
    ],
    ids=["alias-bomb", "duplicate-key", "tag", "deep", "long-integer", "tiny-velocity", "nan-deceleration"],
)
def test_a_hostile_limits_file_is_one_error_naming_it(tmp_path: Path, text: str, place: str, expected: str) -> None:
    path = _with_limits(tmp_path, text)
    with pytest.raises(trajplan.TaskError) as caught:
        trajplan.load_task(path)
    message = str(caught.value)
    assert message.startswith(f"{tmp_path / 'limits.yaml'}: {place}") and expected in message, message
    assert len(message) < 400 and "\n" not in message


def test_a_misspelled_joint_is_an_error_with_a_suggestion(tmp_path: Path) -> None:
    text = (DATA / "panda_joint_limits.yaml").read_text().replace("panda_joint1:", "panda_jiont1:", 1)
    path = _with_limits(tmp_path, text)
    with pytest.raises(trajplan.TaskError, match=r"joint_limits\.panda_jiont1: expected a joint of panda\.urdf"):
        trajplan.check(path)
    with pytest.raises(trajplan.TaskError, match=r"did you mean 'panda_joint1'"):
        trajplan.solve(path)
    # a joint of the URDF off the arm's chain (a finger) is read and left, as before
    assert "panda_finger_joint1" in (DATA / "panda_joint_limits.yaml").read_text()
    assert trajplan.check(_with_limits(tmp_path, (DATA / "panda_joint_limits.yaml").read_text())).problem


def test_a_joint_name_with_escape_sequences_is_echoed_escaped(tmp_path: Path) -> None:
    text = 'joint_limits:\n  "j\\e[31mred":\n    has_velocity_limits: true\n    max_velocity: 0\n'
    with pytest.raises(trajplan.TaskError) as caught:
        trajplan.load_task(_with_limits(tmp_path, text))
    assert "\x1b" not in str(caught.value) and "\\x1b[31mred" in str(caught.value)
