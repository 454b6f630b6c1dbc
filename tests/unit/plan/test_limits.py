"""The limit objects (trajplan/plan/limits.py): each family's three faces agree with each other and with a
brute-force computation on one random spline profile of a planar 2R arm among obstacles."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

import trajplan
from trajplan.method.profile import SplineProfile, sample_profile, spline_profile_derivatives, spline_range, xi_grid
from trajplan.plan.limits import (
    ACCELERATION,
    CLEARANCE,
    EFFORT,
    JERK,
    JOINT_LIMITS,
    LIMITS,
    POSITION,
    RATE_LIMITS,
    VELOCITY,
    VERIFY_TOLERANCE,
    VIA,
    VIA_SPARE,
    SearchSamples,
    clearance_deficit,
)
from trajplan.plan.solution import Trajectory
from trajplan.plan.stage import stage_grid, stage_state
from trajplan.robot.collision import Boxes, Capsules, Obstacles, Spheres, scene_distances, scene_primitives
from trajplan.robot.dynamics import inverse_dynamics, torque_terms

ROOT = Path(__file__).resolve().parents[3]
N_KNOTS, N_XI = 9, 2001


@pytest.fixture(scope="module")
def problem():  # a planar 2R arm with every kind of limit, one sphere and one via point
    task = {
        "name": "limits",
        "robot": str(ROOT / "tests" / "data" / "planar2r.urdf"),
        "motion": {"start": [0.0, 0.3], "goal": [2.0, 0.3], "via": [{"q": [1.0, 0.6], "tolerance": [0.05, 0.02]}]},
        "limits": {"velocity": [2.0, 3.0], "acceleration": [6.0, 9.0], "jerk": [40.0, 60.0], "lower": [-1.0, -2.0]},
        "obstacle": [{"shape": "sphere", "center": [0.45, 0.55, 0.0], "radius": 0.1}],
    }
    return trajplan.check(task).problem


@pytest.fixture(scope="module")
def profile(problem) -> SplineProfile:
    rng = np.random.default_rng(2026)
    straight = np.linspace(problem.start, problem.goal, N_KNOTS)
    ordinates = straight + np.vstack([np.zeros(2), rng.normal(0.0, 0.3, (N_KNOTS - 2, 2)), np.zeros(2)])
    return SplineProfile(ordinates=ordinates, ends="acceleration")


def _trajectory(problem, profile: SplineProfile, T: float) -> Trajectory:
    xi = xi_grid(N_XI)
    Q = sample_profile(profile, xi)
    q, qd, qdd, qddd = Q.value, Q.first / T, Q.second / T**2, Q.third / T**3
    tau = inverse_dynamics(problem.robot, q, qd, qdd, gravity=problem.gravity)
    return Trajectory(t=xi * T, q=q, qd=qd, qdd=qdd, qddd=qddd, tau=tau)


def _samples(problem, profile: SplineProfile, search: bool = False) -> SearchSamples:
    Q = spline_profile_derivatives(profile.ordinates[None], xi_grid(N_XI), profile.ends)
    return SearchSamples(
        Q1=Q.first,
        Q2=Q.second,
        Q3=Q.third,
        path_range=spline_range(profile.ordinates[None], profile.ends),
        q=Q.value,
        n_grid=N_XI,
        search=search,
    )


def test_the_registry_holds_every_family_once() -> None:
    assert [limit.kind for limit in LIMITS] == [
        "position", "velocity", "acceleration", "jerk", "effort", "clearance", "self_clearance", "via"
    ]  # fmt: skip
    assert [limit.kind for limit in JOINT_LIMITS] == list(trajplan.terms.LIMIT_KINDS)


@pytest.mark.parametrize("limit", RATE_LIMITS, ids=lambda limit: limit.kind)
def test_a_rate_limits_least_duration_is_where_its_use_reaches_one(problem, profile, limit) -> None:
    # Search face: T*; verification face at T*: the largest use is 1 (on the same samples: exact up to rounding),
    # and slightly faster breaks it. Refinement face: its rows at T* (exact extremes) are ≥ 0 up to the gap
    # between the grid's samples and the true extremes.
    T = float(limit.least_duration(problem, _samples(problem, profile))[0])
    use = limit.usage(problem, _trajectory(problem, profile, T))
    assert use.max() == pytest.approx(1.0, rel=0, abs=1e-12)
    assert limit.usage(problem, _trajectory(problem, profile, 0.99 * T)).max() > 1.0
    state = stage_state(problem, stage_grid(N_KNOTS, 201, profile.ends), profile.ordinates, T)
    g, dg, block = limit.rows(state)
    assert sp.issparse(dg)  # a row touches one joint's ordinates and T: kept sparse
    dg = dg.toarray()
    assert g.min() == pytest.approx(0.0, abs=1e-3) and g.min() > -1e-3 and dg.shape == (g.size, 7 * 2 + 1)
    # ... and the rows' Jacobian is their derivative (central differences in the ordinates and T)
    x = np.concatenate([profile.ordinates[1:-1].ravel(), [T]])
    step, numeric = 1e-6, np.empty_like(dg)
    for k in range(x.size):
        rows = []
        for sign in (1.0, -1.0):
            y = x.copy()
            y[k] += sign * step
            C = np.vstack([problem.start, y[:-1].reshape(-1, 2), problem.goal])
            rows.append(limit.rows(stage_state(problem, state.grid, C, y[-1]))[0])
        numeric[:, k] = (rows[0] - rows[1]) / (2 * step)
    np.testing.assert_allclose(dg, numeric, rtol=0, atol=1e-6)


def test_the_effort_band_holds_exactly_where_the_torques_keep_their_limits(problem, profile) -> None:
    samples = _samples(problem, profile)
    terms = torque_terms(problem.robot, samples.q, samples.Q1, samples.Q2, gravity=problem.gravity)
    band = EFFORT.band(problem, samples.Q1, terms)
    for T in (0.5, 1.0, 2.0):
        u = 1.0 / T
        predicted = band.h_bar * u**2 + band.k_bar * u + band.g_bar  # τ/τmax by the band's polynomial in u
        use = EFFORT.usage(problem, _trajectory(problem, profile, T))  # by inverse dynamics
        np.testing.assert_allclose(np.abs(predicted[0]).max(axis=0), use, rtol=1e-12, atol=1e-12)


def test_position_violation_is_zero_exactly_when_the_use_is_within_one(problem, profile) -> None:
    violation = POSITION.violation(problem, _samples(problem, profile))[0]
    use = POSITION.usage(problem, _trajectory(problem, profile, 1.0))
    # joint 1's lower limit -1 rad: the random path dips below 0, not below -1
    assert (violation == 0) == bool(np.all(use <= 1.0))
    low = POSITION.violation(problem, _samples(problem, SplineProfile(profile.ordinates - [1.5, 0.0], "acceleration")))
    assert low[0] > 0


def test_clearance_faces_agree_with_brute_force_distances(problem, profile) -> None:
    trajectory = _trajectory(problem, profile, 1.0)
    d = scene_distances(problem.robot, problem.scene, trajectory.q).min()  # every pair, every sample
    assert CLEARANCE.active(problem)
    closest = CLEARANCE.usage(problem, trajectory)
    assert closest.distance == pytest.approx(d, rel=0, abs=1e-12)
    violation = CLEARANCE.violation(problem, _samples(problem, profile))[0]
    assert violation == pytest.approx(max(0.0, problem.scene.margin - d), rel=0, abs=1e-12)
    assert bool(CLEARANCE.broken(problem, closest, trajectory)) == (d < problem.scene.margin - VERIFY_TOLERANCE)
    # The search's bound between samples is never above the samples' own minimum: it is conservative.
    coarse = _samples(problem, profile, search=True)
    assert CLEARANCE.violation(problem, coarse)[0] >= clearance_deficit(problem, coarse.q)[0]


def test_via_usage_is_the_distance_beyond_the_tolerance(problem, profile) -> None:
    xi = np.array([0.37])
    excess = VIA.usage(problem, profile, xi)
    at = sample_profile(profile, xi).value
    np.testing.assert_allclose(excess, np.abs(at - [1.0, 0.6]) - [0.05, 0.02], rtol=0, atol=1e-15)
    state = stage_state(problem, stage_grid(N_KNOTS, 201, profile.ends), profile.ordinates, 1.0, xi)
    (g, _, _), (equality, _) = VIA.rows_and_equalities(state)
    # both joints have a tolerance: two rows each, no equality; the rows are the tolerance the refinement aims at
    # (VIA_SPARE inside) minus |residual|
    np.testing.assert_allclose(np.minimum(g[:2], g[2:4]), -excess[0] - VIA_SPARE, rtol=0, atol=1e-12)
    assert equality.size == 0


def test_every_family_that_applies_gives_rows_for_the_refinement(problem, profile) -> None:
    state = stage_state(problem, stage_grid(N_KNOTS, 201, profile.ends), profile.ordinates, 1.5, np.array([0.5]))
    for limit in LIMITS:
        g, dg, block = limit.rows(state)
        assert g.ndim == 1 and dg.shape[0] == g.size and block >= 1, limit.kind
    for limit in (VELOCITY, ACCELERATION, JERK):
        assert limit.rows(state)[0].size > 0


@pytest.mark.parametrize("center", [[0.45, 0.55, 0.0], [0.45, 0.85, 0.0]], ids=["crossed", "cleared"])
def test_between_samples_the_clearance_is_the_true_minimum(center: list[float]) -> None:
    # A straight joint path of a planar 2R arm through (or past) a 2 cm sphere. On 3 samples the arm is far from the
    # sphere at every one of them; between them it goes through. Checked against 100,001 exact samples of the
    # profile (33,000 times finer): the bound is never above the true minimum; where the margin is broken it is
    # refined down to the true minimum (within 1e-6 m); where it is kept, it is refined only until that is proven.
    task = {
        "name": "between",
        "robot": str(ROOT / "tests" / "data" / "planar2r.urdf"),
        "motion": {"start": [0.0, 0.3], "goal": [2.0, 0.3]},
        "obstacle": [{"shape": "sphere", "center": center, "radius": 0.02}],
        "collision": {"margin": 0.0},
    }
    problem = trajplan.check(task).problem
    profile = SplineProfile(ordinates=np.linspace(problem.start, problem.goal, 5), ends="acceleration")
    fine = xi_grid(100_001)
    truth = scene_distances(problem.robot, problem.scene, sample_profile(profile, fine).value).min()
    coarse = xi_grid(3)
    at_samples = scene_distances(problem.robot, problem.scene, sample_profile(profile, coarse).value).min()
    between = CLEARANCE.between(problem, profile, coarse)
    assert between.distance <= truth + 1e-12
    if center[1] == 0.55:
        assert at_samples > 0.07 and truth < -0.05  # the samples alone would pass it
        assert between.distance >= truth - 1e-6 and between.xi * 1e4 == pytest.approx(3654, abs=1)
    else:
        assert truth > 0.0 and between.distance > 0.0


@pytest.mark.parametrize("between", [False, True], ids=["samples", "between"])
def test_the_search_deficit_with_its_broad_phase_is_the_all_pairs_one(problem, between: bool) -> None:
    # Random paths of the planar 2R among a sphere and more obstacles: the deficit that the search computes with
    # its broad phase equals the one computed from every pair's exact distance (`scene_distances`), to rounding.
    scene = dataclasses.replace(
        problem.scene,
        obstacles=Obstacles(
            spheres=Spheres(np.array([[0.45, 0.55, 0.0], [-0.6, 0.2, 0.0]]), np.array([0.1, 0.05])),
            boxes=Boxes(np.array([[0.0, -0.7, 0.0]]), np.array([[0.3, 0.05, 0.2]]), np.eye(3)[None]),
            capsules=Capsules(np.array([[0.8, -0.2, -0.1]]), np.array([[0.8, -0.2, 0.1]]), np.array([0.04])),
        ),
        obstacle_names=("s0", "s1", "b0", "c0"),
    )
    crowded = dataclasses.replace(problem, scene=scene)
    rng = np.random.default_rng(7)
    q = np.linspace(problem.start, problem.goal, 41)[None] + rng.normal(0.0, 0.6, (25, 41, 2))
    pad = 1e-4
    got = clearance_deficit(crowded, q, pad, between=between)
    d = scene_distances(crowded.robot, scene, q)  # (pop, samples, primitives, obstacles): every pair
    low = d.min(axis=(1, 2, 3))
    if between:
        spheres, capsules = scene_primitives(crowded.robot, scene, q)
        step = np.concatenate(
            [
                np.linalg.norm(np.diff(spheres.center, axis=1), axis=-1),
                np.maximum(
                    np.linalg.norm(np.diff(capsules.a, axis=1), axis=-1),
                    np.linalg.norm(np.diff(capsules.b, axis=1), axis=-1),
                ),
            ],
            axis=-1,
        )
        bound = 0.5 * (d[:, 1:] + d[:, :-1] - step[..., None])
        low = np.minimum(low, bound.min(axis=(1, 2, 3)))
    expected = np.maximum(scene.margin + pad - low, 0.0)
    assert np.count_nonzero(expected) > 5  # many of the random paths hit something
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


def test_the_clearance_rows_are_their_derivative_row_by_row() -> None:
    # A planar 2R arm by a sphere, a box, a capsule and a cylinder. The rows' Jacobian, made only for the rows asked for
    # (`RowsOnDemand`), is the rows' derivative (central differences, 1e-6); any set of rows asked for alone is the
    # same as in the whole; and the rows of the pairs kept for a stage (`StageGrid.pairs`) are those pairs' rows of
    # the every-pair rows, values and derivatives (1e-12).
    task = {
        "name": "clearance-rows",
        "robot": str(ROOT / "tests" / "data" / "planar2r.urdf"),
        "motion": {"start": [0.0, 0.3], "goal": [2.0, 0.3]},
        "obstacle": [
            {"shape": "sphere", "center": [0.45, 0.55, 0.0], "radius": 0.1},
            {"shape": "box", "center": [-0.3, 0.9, 0.0], "size": [0.2, 0.1, 0.3], "rpy": [0.0, 0.0, 0.4]},
            {"shape": "capsule", "a": [0.2, -0.5, -0.1], "b": [0.6, -0.4, 0.1], "radius": 0.05},
            {"shape": "cylinder", "a": [0.9, 0.6, -0.2], "b": [0.9, 0.7, 0.2], "radius": 0.06},
        ],
    }
    problem = trajplan.check(task).problem
    rng = np.random.default_rng(5)
    C = np.linspace(problem.start, problem.goal, 7)
    C[1:-1] += rng.normal(0.0, 0.3, (5, 2))
    grid = stage_grid(7, 41, "acceleration")
    every = CLEARANCE.rows(stage_state(problem, grid, C, 1.2))
    pairs = np.array([[0, 2], [1, 0], [1, 1], [1, 3]])  # rows of the distance matrix (primitive, obstacle)
    kept = dataclasses.replace(grid, pairs=pairs)
    some = CLEARANCE.rows(stage_state(problem, kept, C, 1.2))
    n_samples = every[2]
    for (g, dg, _), this in ((every, grid), (some, kept)):
        numeric = np.empty((g.size, C[1:-1].size))
        for k in range(C[1:-1].size):
            rows = []
            for sign in (1.0, -1.0):
                moved = C.copy()
                moved[1:-1].flat[k] += sign * 1e-6
                rows.append(CLEARANCE.rows(stage_state(problem, this, moved, 1.2))[0])
            numeric[:, k] = (rows[0] - rows[1]) / 2e-6
        whole = dg.toarray()
        assert np.all(np.abs(whole).reshape(-1, n_samples, whole.shape[1]).max(axis=(1, 2)) > 0.05)  # every pair moves
        np.testing.assert_allclose(whole, numeric, rtol=0, atol=1e-6)
        asked = np.sort(rng.choice(g.size, 9, replace=False))
        np.testing.assert_array_equal(dg[asked], whole[asked])
    n_obstacles = len(task["obstacle"])
    for m, (p, o) in enumerate(pairs):
        block = slice((p * n_obstacles + o) * n_samples, (p * n_obstacles + o + 1) * n_samples)
        mine = slice(m * n_samples, (m + 1) * n_samples)
        np.testing.assert_allclose(some[0][mine], every[0][block], rtol=0, atol=1e-12)
        np.testing.assert_allclose(some[1].toarray()[mine], every[1].toarray()[block], rtol=0, atol=1e-12)
