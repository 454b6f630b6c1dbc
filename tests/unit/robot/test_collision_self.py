"""The robot against itself (README §Self-collision): the batched distances of its own primitive pairs against the
scalar pair functions called one pair and one sample at a time, their Jacobians against central differences in q,
and which pairs are kept (adjacent bodies, the SRDF, the allowed collision matrix)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from data import DATA

from trajplan.errors import TaskError
from trajplan.io.toml_task import parse_task
from trajplan.problem.bind import build_problem, load_task_robot
from trajplan.robot.collision import (
    capsule_capsule_distance,
    closest_self_approach,
    scene_primitives,
    self_distance_jacobians,
    self_distances,
    sphere_capsule_distance,
    sphere_sphere_distance,
)

ARM = DATA / "collision_arm.urdf"  # spheres, boxes and cylinders (as capsules) on bodies 0-3, fingers merged into 3
TASK = f"""name = "self"
robot = "{ARM}"
[motion]
start = [0.3, 0.4, 0.05]
goal = [-0.3, -0.6, 0.15]
[collision]
self = true
margin = 0.0
[[collision.link]]
name = "l3"
spheres = [[0.02, 0.0, 0.0, 0.03]]
"""


@pytest.fixture(scope="module")
def problem():
    task = parse_task(TASK, Path("self.toml"))
    return build_problem(task, load_task_robot(task))


def test_the_pairs_are_the_non_adjacent_bodies_of_every_kind(problem) -> None:
    own = problem.self_collision
    scene = own.scene
    body = np.concatenate([scene.sphere_body, scene.capsule_body])
    n_s = scene.sphere_body.size
    first, second = own.pairs.T
    assert np.all(first < second)
    assert np.all(np.abs(body[first] - body[second]) >= 2)  # never one body, never parent and child
    # every non-adjacent pair of primitives is kept (no SRDF, no allowed collision matrix)
    n_p = body.size
    expected = sum(1 for i in range(n_p) for j in range(i + 1, n_p) if abs(body[i] - body[j]) >= 2)
    assert own.n_pairs == expected
    kinds = {(i < n_s, j < n_s) for i, j in own.pairs}
    assert kinds == {(True, True), (True, False), (False, False)}  # sphere–sphere, sphere–capsule, capsule–capsule
    assert 0 in body[own.pairs]  # the base's primitives are checked against the bodies two joints away


def test_self_distances_match_the_pair_functions_one_by_one(problem) -> None:
    own = problem.self_collision
    scene = own.scene
    n_s = scene.sphere_body.size
    q = np.random.default_rng(21).uniform(problem.robot.lower, problem.robot.upper, size=(4, problem.robot.n_dof))
    spheres, capsules = scene_primitives(problem.robot, scene, q)
    got = self_distances(spheres, capsules, own.pairs)  # (4, m)
    expected = np.empty_like(got)
    for t in range(q.shape[0]):
        for m, (i, j) in enumerate(own.pairs):
            if j < n_s:
                expected[t, m] = sphere_sphere_distance(
                    spheres.center[t, i], spheres.radius[i], spheres.center[t, j], spheres.radius[j]
                )
            elif i < n_s:
                k = j - n_s
                expected[t, m] = sphere_capsule_distance(
                    spheres.center[t, i], spheres.radius[i], capsules.a[t, k], capsules.b[t, k], capsules.radius[k]
                )
            else:
                k, n = i - n_s, j - n_s
                expected[t, m] = capsule_capsule_distance(
                    capsules.a[t, k], capsules.b[t, k], capsules.radius[k],
                    capsules.a[t, n], capsules.b[t, n], capsules.radius[n],
                )  # fmt: skip
    # the same routines on the same numbers, gathered differently: equal to rounding
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-14)
    closest = closest_self_approach(problem.robot, own, q)
    t, m = np.unravel_index(np.argmin(expected), expected.shape)
    assert (closest.distance, closest.sample) == (expected[t, m], t)
    assert (closest.link, closest.obstacle) == own.pair_links[m]


def test_self_jacobians_match_central_differences(problem) -> None:
    own, model = problem.self_collision, problem.robot
    q = np.random.default_rng(22).uniform(model.lower, model.upper, size=(3, model.n_dof))
    d, dd = self_distance_jacobians(model, own, q)
    np.testing.assert_allclose(d, self_distances(*scene_primitives(model, own.scene, q), own.pairs), rtol=0, atol=0)
    step = 1e-6  # rad or m: truncation ~ step² · d''' (< 1e-10) and rounding ~ 1e-16 / step, both far below 1e-7
    for i in range(model.n_dof):
        shift = np.zeros(model.n_dof)
        shift[i] = step
        numeric = (
            self_distances(*scene_primitives(model, own.scene, q + shift), own.pairs)
            - self_distances(*scene_primitives(model, own.scene, q - shift), own.pairs)
        ) / (2 * step)
        np.testing.assert_allclose(dd[..., i], numeric, rtol=0, atol=1e-7)
    # a listed subset gives the same rows
    subset = own.pairs[::3]
    d_sub, dd_sub = self_distance_jacobians(model, own, q, subset)
    np.testing.assert_array_equal(d_sub, d[:, ::3])
    np.testing.assert_array_equal(dd_sub, dd[:, ::3])


def _with_srdf(folder: Path, text: str):
    srdf = folder / "arm.srdf"
    srdf.write_text(text)
    task = parse_task(TASK.replace("[motion]", f'srdf = "{srdf}"\n[motion]'), folder / "self.toml")
    return build_problem(task, load_task_robot(task))


def test_a_disabled_pair_of_links_leaves_the_checked_pairs(tmp_path: Path) -> None:
    problem = _with_srdf(tmp_path, "<robot><disable_collisions link1='l1' link2='l3' reason='Never'/></robot>")
    links = {frozenset(pair) for pair in problem.self_collision.pair_links}
    assert frozenset(("l1", "l3")) not in links
    assert frozenset(("l1", "finger_a")) in links  # a merged link keeps its own name: only l1–l3 is disabled
    everything = _with_srdf(tmp_path, "<robot><disable_default_collisions link='l1'/></robot>")
    assert not any("l1" in pair for pair in everything.self_collision.pair_links)


def test_an_srdf_link_the_urdf_lacks_names_the_srdf(tmp_path: Path) -> None:
    with pytest.raises(TaskError, match=r"arm\.srdf: disable_collisions @link2 \(l1, elbow\): expected a link of"):
        _with_srdf(tmp_path, "<robot><disable_collisions link1='l1' link2='elbow'/></robot>")
