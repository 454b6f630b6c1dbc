"""The memory budget (issue 12): sizes as a user writes them, the default bound, and the solver's constants that the
estimate mirrors without importing the solver. The estimate against measured peaks: feature/test_faults_input.py."""

from __future__ import annotations

import pytest

from trajplan.plan import budget
from trajplan.plan.budget import parse_size


@pytest.mark.parametrize(
    ("text", "size"),
    [
        ("2G", 2 * 2**30),
        ("500M", 500 * 2**20),
        ("500m", 500 * 2**20),
        ("1.5GiB", 3 * 2**29),
        ("1.5 GB", 3 * 2**29),
        ("64K", 65536),
        ("4096", 4096),
        ("4096B", 4096),
        ("1T", 2**40),
    ],
)
def test_parse_size(text: str, size: int) -> None:
    assert parse_size(text) == size


@pytest.mark.parametrize("text", ["", "G", "2X", "-1G", "0", "0.1B", "1e3", "2 G B", "inf"])
def test_parse_size_refuses(text: str) -> None:
    with pytest.raises(ValueError, match="expected a size"):
        parse_size(text)


def test_the_default_bound_is_half_the_physical_memory() -> None:
    import os

    total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    assert budget.default_memory_bound() == total // 2


def test_a_pairs_cost_follows_its_kinds() -> None:
    from types import SimpleNamespace

    import numpy as np

    from trajplan.plan.budget import CLEARANCE_PER_PAIR, PAIR_COST, pair_cost
    from trajplan.robot.collision import Boxes, Obstacles, Spheres

    # two robot spheres then one capsule; obstacles: one sphere, then one box (the distance matrix's column order)
    obstacles = Obstacles(
        spheres=Spheres(center=np.zeros((1, 3)), radius=np.array([0.1])),
        boxes=Boxes(center=np.zeros((1, 3)), half_size=np.full((1, 3), 0.1), rotation=np.eye(3)[None]),
    )
    problem = SimpleNamespace(scene=SimpleNamespace(obstacles=obstacles, sphere_body=np.array([1, 2])))
    assert pair_cost(problem, np.array([[0, 1], [1, 0]])) == PAIR_COST["sphere"]  # a sphere, whatever it faces
    assert pair_cost(problem, np.array([[2, 1]])) == PAIR_COST["capsule-box"] == 340
    assert pair_cost(problem, np.array([[2, 0]])) == PAIR_COST["capsule"]
    assert pair_cost(problem, np.array([[0, 1], [2, 1]])) == (PAIR_COST["sphere"] + 340) / 2
    assert pair_cost(problem, np.zeros((0, 2), dtype=int)) == CLEARANCE_PER_PAIR  # none listed: the costliest
