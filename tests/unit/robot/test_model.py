"""`RobotModel`: read-only arrays, through `replace_joint_data` and `attach_payload` too, and a payload attached in code
equal to the payload written into the URDF."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from data.urdfs import BASE, COLLISION_ARM, joint_xml, link_xml, load_quietly, two_link_arm, write_arm, write_urdf

from trajplan.robot.dynamics import inverse_dynamics
from trajplan.robot.model import attach_payload, replace_joint_data
from trajplan.robot.urdf import load_robot


def test_arrays_are_read_only_even_after_replace(tmp_path: Path) -> None:
    robot = load_robot(write_arm(tmp_path, two_link_arm()))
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


def test_attach_payload_equals_payload_written_into_the_urdf(tmp_path: Path) -> None:
    rng = np.random.default_rng(13)
    tool = joint_xml("tool_joint", "l2", "tool", type="fixed", xyz="0.25 0 0.02", rpy="0.1 0.5 -0.3", limit="")
    bare = load_robot(write_arm(tmp_path, two_link_arm() + tool + '<link name="tool"/>', "bare.urdf"))
    assert bare.tip_link == "tool"
    payload_inertia = np.array([[0.01, 0.001, 0.0], [0.001, 0.02, 0.0], [0.0, 0.0, 0.015]])
    payload_com = np.array([0.0, 0.03, 0.05])
    written = load_robot(
        write_arm(
            tmp_path,
            two_link_arm() + tool + link_xml("tool", mass=6.0, xyz="0 0.03 0.05", inertia=payload_inertia),
            "w.urdf",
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


def test_replace_joint_data_takes_acceleration_and_jerk(tmp_path: Path) -> None:
    robot = load_robot(write_urdf(tmp_path, BASE))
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


def test_a_model_keeps_its_geometry_read_only_through_replace_and_payload() -> None:
    robot = load_quietly(COLLISION_ARM)
    replaced = replace_joint_data(robot, effort=[1.0, 2.0, 3.0])
    loaded = attach_payload(robot, 0.5, np.zeros(3), 1e-3 * np.eye(3))
    assert replaced.collision is robot.collision and loaded.collision is robot.collision
    geometry = robot.collision
    for field in dataclasses.fields(geometry):
        value = getattr(geometry, field.name)
        if isinstance(value, np.ndarray):
            assert not value.flags.writeable, field.name
    assert geometry.body.dtype.kind == "i" and geometry.link_bodies.dtype.kind == "i"
