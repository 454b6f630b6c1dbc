"""The task's values before a robot is known: joint values by list or by name, position limits against the robot's,
and the optimizer settings, the one source of the genetic search's."""

from __future__ import annotations

from dataclasses import MISSING, fields
from pathlib import Path

import numpy as np
import pytest

from trajplan.errors import TaskError
from trajplan.method import genetic
from trajplan.problem import spec as task_module
from trajplan.problem.spec import JointValues, LimitOverrides

JOINTS = ("j1", "j2", "j3")


def test_resolve_list_full_table_and_partial_table() -> None:
    path = Path("t.toml")
    as_list = JointValues(field="limits.velocity", names=None, values=(1.0, 2.0, 3.0))
    np.testing.assert_array_equal(as_list.resolve(JOINTS, path), [1.0, 2.0, 3.0])
    # A table may list joints in any order: values land by name.
    table = JointValues(field="limits.velocity", names=("j3", "j1", "j2"), values=(3.0, 1.0, 2.0))
    np.testing.assert_array_equal(table.resolve(JOINTS, path), [1.0, 2.0, 3.0])
    partial = JointValues(field="limits.velocity", names=("j2",), values=(9.0,))
    default = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(partial.resolve(JOINTS, path, default=default, partial=True), [1.0, 9.0, 3.0])
    np.testing.assert_array_equal(default, [1.0, 2.0, 3.0])  # the default is copied, not written into
    with pytest.raises(
        TaskError, match=r"^t\.toml: limits\.velocity: expected a value for every joint .*missing j1, j3"
    ):
        partial.resolve(JOINTS, path)


def test_limits_resolve_position_checks_overrides_against_the_robot() -> None:
    limits = LimitOverrides(lower=JointValues(field="limits.lower", names=("j2",), values=(2.0,)))
    with pytest.raises(TaskError, match=r"^t\.toml: limits\.lower: expected lower < upper for joint 'j2'"):
        limits.resolve_position(JOINTS, Path("t.toml"), np.full(3, -1.0), np.full(3, 1.0))


def test_the_task_is_the_one_source_of_the_genetic_settings_it_gives() -> None:
    # Every setting of the GA without a default of its own is a task setting of the same name (the solver
    # passes them all), and the GA gives no default for any task setting: one default, the task's.
    task_names = {f.name for f in fields(task_module.OptimizerSettings)}
    ga_fields = {f.name: f for f in fields(genetic.GeneticSettings)}
    required = {name for name, f in ga_fields.items() if f.default is MISSING and f.default_factory is MISSING}
    assert required <= task_names
    assert not {name for name in ga_fields.keys() & task_names if name not in required}
