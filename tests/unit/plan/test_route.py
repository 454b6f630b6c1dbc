"""The way around the obstacles (`trajplan.plan.route`), checked by brute force: every route found keeps the
clearance on a grid far finer than the planner's own checks, the levers bound the bodies' true displacement, and the
same seed plans the same routes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from trajplan.io.toml_task import load_task, moveit_task, with_task_overrides
from trajplan.plan.route import COARSE, ROUTE_PAD, _Checker, _joint_box, _levers, routes_around
from trajplan.plan.solve import ROUTE_STREAM
from trajplan.problem.bind import Problem, build_problem, load_task_robot
from trajplan.robot.collision import scene_distances, scene_primitives
from trajplan.robot.urdf import load_robot

ROOT = Path(__file__).resolve().parents[3]
PICK_PLACE = ROOT / "tasks" / "examples" / "planar3r-pick-place.toml"
MOVEIT = ROOT / "tests" / "data" / "moveit"
FINE = 2000  # samples per route edge for the independent check


def _problem(path: Path = PICK_PLACE) -> Problem:
    task = load_task(path)
    return build_problem(task, load_robot(task.robot_path))


def _fine_distance(problem: Problem, polyline: np.ndarray) -> float:
    s = np.linspace(0.0, 1.0, FINE)[:, None, None]
    q = (polyline[:-1] + s * (polyline[1:] - polyline[:-1])).reshape(-1, polyline.shape[1])
    return float(scene_distances(problem.robot, problem.scene, q).min())


@pytest.fixture(scope="module")
def pick_place() -> Problem:
    return _problem()


def test_the_straight_line_of_the_pick_and_place_goes_through_the_post(pick_place: Problem) -> None:
    # the premise of the example: without a way around, the search starts inside the post
    polyline = np.array([pick_place.start, *pick_place.via.q, pick_place.goal])
    assert _fine_distance(pick_place, polyline) < 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_route_passes_the_via_points_and_keeps_the_margin_between_its_waypoints(
    pick_place: Problem, seed: int
) -> None:
    routes = routes_around(pick_place, np.random.default_rng(seed))
    assert len(routes) == 3
    passed = [pick_place.start, *pick_place.via.q, pick_place.goal]
    for route in routes:
        assert len(route.segments) == len(passed) - 1
        for k, segment in enumerate(route.segments):
            np.testing.assert_array_equal(segment[0], passed[k])
            np.testing.assert_array_equal(segment[-1], passed[k + 1])
            # every edge keeps margin + pad on a grid 2000 samples an edge, up to the FINE interval the checker
            # takes as free (1 mm of body motion)
            assert _fine_distance(pick_place, segment) >= pick_place.scene.margin + ROUTE_PAD - 1e-3


def test_the_same_seed_plans_the_same_routes(pick_place: Problem) -> None:
    first = routes_around(pick_place, np.random.default_rng(7))
    again = routes_around(pick_place, np.random.default_rng(7))
    for a, b in zip(first, again, strict=True):
        for x, y in zip(a.segments, b.segments, strict=True):
            np.testing.assert_array_equal(x, y)


def test_no_route_without_an_obstacle_on_the_way(pick_place: Problem) -> None:
    assert routes_around(dataclasses.replace(pick_place, scene=None), np.random.default_rng(0)) is None
    # the obstacle moved far away: the straight line is clear, so the search's own seed is enough
    scene = pick_place.scene
    far = dataclasses.replace(
        scene.obstacles,
        spheres=dataclasses.replace(scene.obstacles.spheres, center=scene.obstacles.spheres.center + 50),
    )
    moved = dataclasses.replace(pick_place, scene=dataclasses.replace(scene, obstacles=far))
    assert routes_around(moved, np.random.default_rng(0)) is None


def test_the_levers_bound_how_far_any_body_moves(pick_place: Problem) -> None:
    # brute force: random straight edges within the joint box, the primitives' path length on a fine grid
    problem = pick_place
    lower, upper = _joint_box(problem, np.array([problem.start, problem.goal]))
    levers = _levers(problem, lower, upper)
    rng = np.random.default_rng(0)
    for _ in range(50):
        a, b = rng.uniform(lower, upper), rng.uniform(lower, upper)
        q = a + np.linspace(0.0, 1.0, 4001)[:, None] * (b - a)
        spheres, capsules = scene_primitives(problem.robot, problem.scene, q)
        # the farthest point of each sphere moves at most by its centre's path plus its turn, which the bound
        # carries through the sphere's radius: compare the centres' path lengths, the tightest honest quantity
        travelled = np.linalg.norm(np.diff(spheres.center, axis=0), axis=-1).sum(axis=0).max()
        assert travelled <= levers @ np.abs(b - a) + 1e-9


def _checked_edges(problem: Problem, seed: int, count: int = 60) -> tuple[_Checker, list[tuple[np.ndarray, ...]]]:
    """The checker at the margin, and of ``count`` random straight edges within the joint box those whose first end
    keeps the margin (as a tree's node does)."""
    lower, upper = _joint_box(problem, np.array([problem.start, problem.goal]))
    check = _Checker(problem, problem.scene.margin, _levers(problem, lower, upper))
    rng = np.random.default_rng(seed)
    edges = [(rng.uniform(lower, upper), rng.uniform(lower, upper)) for _ in range(count)]
    return check, [(a, b) for a, b in edges if check.slack(a[None])[0] >= 0]


def test_an_edge_called_free_is_free_on_a_fine_grid(pick_place: Problem) -> None:
    problem = pick_place
    check, edges = _checked_edges(problem, seed=1)
    free = blocked = 0
    for a, b in edges:
        if check.edge(a, b):
            free += 1
            assert _fine_distance(problem, np.array([a, b])) >= problem.scene.margin - 1e-3
        else:
            blocked += 1
    assert free > 5 and blocked > 5  # both answers met, so the test can fail either way


def test_an_edge_is_free_as_far_as_it_reaches_and_blocked_just_beyond(pick_place: Problem) -> None:
    # `reach`: a tree's step stops at the first blocked state instead of being dropped; the part it keeps must be free
    # on a fine grid, and where it stops short, the way must really close within the next coarse step
    problem = pick_place
    check, edges = _checked_edges(problem, seed=3)
    whole = stopped = 0
    for a, b in edges:
        share = check.reach(a, b)
        assert 0.0 <= share <= 1.0
        assert (share == 1.0) == check.edge(a, b)
        if share > 0:
            assert _fine_distance(problem, np.array([a, a + share * (b - a)])) >= problem.scene.margin - 1e-3
        if 0 < share < 1:
            stopped += 1
            coarse = 1.0 / max(int(np.ceil(check.levers @ np.abs(b - a) / COARSE)), 1)
            beyond = np.array([a + share * (b - a), a + min(share + coarse, 1.0) * (b - a)])
            assert _fine_distance(problem, beyond) < problem.scene.margin
        whole += share == 1.0
    assert whole > 5 and stopped > 5  # both kinds of step met


@pytest.mark.slow
def test_a_way_out_of_the_cage_is_found_and_keeps_the_margin() -> None:
    # MotionBenchMaker's cage 0001: the Panda's goal is inside a cage, where nearly every whole step towards a random
    # state is blocked. With steps dropped there, the goal's tree stayed at 8 nodes while the start's reached
    # MAX_NODES = 2000, and no way was found; with steps stopped at the first blocked state, three are.
    task = moveit_task(
        MOVEIT / "cage-request0001.yaml", MOVEIT / "panda_spherized.urdf", MOVEIT / "cage-scene0001.yaml"
    )
    task = with_task_overrides(task, collision={"margin": 0.0})
    problem = build_problem(task, load_task_robot(task))
    routes = routes_around(problem, np.random.default_rng([task.optimizer.seed, ROUTE_STREAM]))
    assert routes is not None and len(routes) >= 1
    for route in routes:
        (segment,) = route.segments
        np.testing.assert_array_equal(segment[[0, -1]], [problem.start, problem.goal])
        assert _fine_distance(problem, segment) >= -1e-3  # FINE of body motion, as the checker takes it
