"""The exact evaluation of profiles on a ξ grid (README §3, §4): admissible set of T, best T, the obstacles'
deficit, the sampled trajectory and its limit usage."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from trajplan.method.admissible import (
    AdmissibleSet,
    LimitUsage,
    TorqueBand,
    admissible_durations,
)
from trajplan.method.criterion import best_duration, criterion_coefficients
from trajplan.method.profile import (
    Derivatives,
    Profile,
    SplineProfile,
    breakpoint_jerk,
    knot_crossing_samples,
    motion_slope_minimum,
    path_range,
    profile_derivatives,
    quadrature_weights,
    rest_spline,
    spline_breakpoint_jerk,
    spline_profile_derivatives,
    spline_range,
    time_scale,
    xi_grid,
)
from trajplan.plan.limits import (
    CLEARANCES,
    EFFORT,
    JOINT_LIMITS,
    POSITION,
    RATE_LIMITS,
    SearchSamples,
    with_violation,
)
from trajplan.plan.solution import Trajectory
from trajplan.problem.bind import Problem
from trajplan.robot.dynamics import inverse_dynamics, torque_terms
from trajplan.terms import LIMIT_KINDS

DENSE_FACTOR = 10  # the final re-check grid is this many times denser than the optimizer's (README §4)


BINDING_TOLERANCE = 1e-6  # a limit whose normalised use is within this of 1 is reported as binding


@dataclass(frozen=True, eq=False)
class Evaluation:
    """The profiles of a population on one ξ grid, with their admissible sets and best T."""

    Q: Derivatives  # (n_pop, n_xi, n_dof)
    admissible: AdmissibleSet
    duration: np.ndarray  # (n_pop,) T_Q, s (nan when infeasible)
    value: np.ndarray  # (n_pop,) J(T_Q) (inf when infeasible)


def evaluate_profiles(
    problem: Problem, path_ordinates: np.ndarray, motion_ordinates: np.ndarray, n_xi: int, search: bool = False
) -> Evaluation:
    """Evaluate thesis profiles P(λ(ξ)) on an ``n_xi``-sample grid: admissible set of T, exact best T (README §3, §4).

    path_ordinates: shape (n_pop, path_knots, n_dof); motion_ordinates: shape (n_pop, motion_knots). ``search``: the
    search's coarse grid, where the obstacles' margin is kept between samples too, by a bound, with SEARCH_PAD more
    (`clearance_deficit`); elsewhere (the dense re-check) at the samples.
    """
    ends = problem.ends
    Q, lam = profile_derivatives(path_ordinates, motion_ordinates, xi_grid(n_xi), ends)
    # The limits are checked at the grid and where λ crosses a path knot: Q'' has a kink there, and a
    # torque peak between two samples would otherwise go unseen by the search (README §3).
    X = _with_samples(Q, knot_crossing_samples(path_ordinates, motion_ordinates, ends))
    if ends == "acceleration":  # the motion's extra breakpoints (`rest_spline`) are kinks too, and off the grid
        extra = rest_spline(motion_ordinates.shape[1], ends).breaks
        extra = extra[~np.isin(extra, np.linspace(0.0, 1.0, motion_ordinates.shape[1]))]
        X = _with_samples(X, profile_derivatives(path_ordinates, motion_ordinates, extra, ends)[0])
    jerk_samples = X.third
    if np.any(np.isfinite(problem.limits.jerk)):  # the jerk jumps at the splines' knots: check both sides of each
        jerk_samples = np.concatenate([X.third, breakpoint_jerk(path_ordinates, motion_ordinates, ends)], axis=1)
    # Position and λ' ≥ 0 do not depend on T: checked exactly on the splines, not only at the samples.
    return _evaluate_samples(
        problem,
        Q,
        X,
        jerk_samples,
        lam.first,
        path_range(path_ordinates),
        motion_slope_minimum(motion_ordinates, ends),
        search,
    )


def evaluate_splines(
    problem: Problem, ordinates: np.ndarray, n_xi: int, knots: tuple[float, ...] | None = None
) -> Evaluation:
    """Evaluate spline profiles Q(ξ) on an ``n_xi``-sample grid: admissible set of T, exact best T (README §Refinement).

    The same exact machinery as for the thesis's profiles (README §3, §4), with the spline's own extra samples:
    Q'' is piecewise linear, so its extremes are at the breakpoints, which are added to the grid; Q''' is constant on
    each piece, and those constants are every one-sided jerk; the position range is exact per cubic piece. λ(ξ) = ξ:
    the motion is monotone by construction.

    ordinates: shape (n_pop, n_knots, n_dof), ends included; knots: their ξ, uniform by default.
    """
    n_pop, n_knots, _ = ordinates.shape
    ends = problem.ends
    breaks = rest_spline(n_knots if knots is None else knots, ends).breaks
    Q = spline_profile_derivatives(ordinates, xi_grid(n_xi), ends, knots)
    X = _with_samples(Q, spline_profile_derivatives(ordinates, breaks, ends, knots))
    ones = np.ones((n_pop, n_xi))
    jerk_samples = spline_breakpoint_jerk(ordinates, ends, knots)
    span = spline_range(ordinates, ends, knots)
    return _evaluate_samples(problem, Q, X, jerk_samples, ones, span, ones[:, 0])


def _evaluate_samples(
    problem: Problem,
    Q: Derivatives,
    X: Derivatives,
    jerk_samples: np.ndarray,
    lam1: np.ndarray,
    position_range: tuple[np.ndarray, np.ndarray],
    lam1_min: np.ndarray,
    search: bool = False,
) -> Evaluation:
    """The admissible set and exact best T of profiles from their samples (README §3, §4).

    Q holds the grid's samples (n_pop, n_xi, n_dof), which J integrates; X the samples at which the limits are
    checked (the grid's first, then extra ones); ``jerk_samples`` every Q''' to check, (n_pop, m, n_dof).
    """
    model, limits = problem.robot, problem.limits
    n_xi = Q.value.shape[1]
    samples = SearchSamples(
        Q1=X.first,
        Q2=X.second,
        Q3=jerk_samples,
        path_range=position_range,
        q=X.value,
        n_grid=n_xi,
        search=search,
    )
    # τ(T) = h/T² + Fv∘Q'/T + G + Fs∘sign(Q'): h is the RNEA without gravity (quadratic in Q', linear
    # in Q''), G the RNEA of gravity alone; one recursion gives both (README §3).
    terms = torque_terms(model, X.value, X.first, X.second, gravity=problem.gravity)
    band = EFFORT.band(problem, X.first, terms)
    # Each limit's search face (`trajplan.plan.limits`): the kinematic limits bound T from below, the torque bands
    # cut the admissible set, and the limits no T mends make a profile infeasible by their violation.
    t_star = functools.reduce(np.maximum, (limit.least_duration(problem, samples) for limit in RATE_LIMITS))
    admissible = admissible_durations(
        X.value,
        X.first,
        X.second,
        jerk_samples,
        lam1,
        terms.h,
        terms.G,
        limits=limits,
        coulomb=model.coulomb,
        viscous=model.viscous,
        band=band,
        lam1_min=lam1_min,
        t_star=t_star,
        position_violation=POSITION.violation(problem, samples),
    )
    for clearance in CLEARANCES:  # the obstacles, the robot's own pairs
        if clearance.active(problem):
            admissible = with_violation(admissible, clearance.violation(problem, samples))
    band = TorqueBand(*(x[:, :n_xi] for x in (band.h_bar, band.k_bar, band.g_bar)))  # J integrates the grid only
    # Power is normalised by the velocity limits; without them W is undefined (and β < 1 was refused).
    Q1_bar = Q.first / limits.velocity if np.all(np.isfinite(limits.velocity)) else None
    coefficients = criterion_coefficients(band.h_bar, band.k_bar, band.g_bar, Q1_bar, quadrature_weights(n_xi))
    best = best_duration(coefficients, admissible, problem.alpha, problem.beta)
    return Evaluation(Q=Q, admissible=admissible, duration=best.duration, value=best.value)


def _with_samples(Q: Derivatives, extra: Derivatives) -> Derivatives:
    """The grid's samples (n_pop, n_xi, n_dof) followed by ``extra`` ones, kept joint-major in memory.

    The dynamics and the bands run along each joint's contiguous row of samples (see profile.py).
    """
    return Derivatives(
        *(
            np.moveaxis(np.concatenate([np.moveaxis(a, -1, 0), np.moveaxis(b, -1, 0)], axis=-1), 0, -1)
            for a, b in zip(
                (Q.value, Q.first, Q.second, Q.third), (extra.value, extra.first, extra.second, extra.third)
            )
        )
    )


def sample_trajectory(problem: Problem, Q: Derivatives, xi: np.ndarray, duration: float) -> Trajectory:
    """Scale one profile (n_xi, n_dof) to ``duration`` and compute its torques by inverse dynamics."""
    t, q, qd, qdd, qddd = time_scale(Q, duration, xi)
    tau = inverse_dynamics(problem.robot, q, qd, qdd, gravity=problem.gravity)
    return Trajectory(t=t, q=q, qd=qd, qdd=qdd, qddd=qddd, tau=tau)


def trajectory_usage(problem: Problem, trajectory: Trajectory) -> LimitUsage:
    """The largest normalised use of every joint limit on the trajectory's samples (1 = on the limit): each limit's
    verification face (`trajplan.plan.limits`)."""
    return LimitUsage(**{limit.kind: limit.usage(problem, trajectory) for limit in JOINT_LIMITS})


def binding_limit(usage: LimitUsage, joint_names: tuple[str, ...]) -> str:
    """Name the limits used to within BINDING_TOLERANCE of 1, or "none" for an interior optimum of J.

    Parameters
    ----------
    usage : LimitUsage
        Largest normalised use of each limit, shape (n_dof,) each.
    joint_names : tuple of str
        One per joint, in chain order.

    Returns
    -------
    str
        E.g. ``"effort of joint 'j2', velocity of joint 'j1'"``, in the order of LIMIT_KINDS then joints.
    """
    bound = [
        f"{kind} of joint '{name}'"
        for kind in LIMIT_KINDS
        for name, use in zip(joint_names, getattr(usage, kind))
        if use >= 1.0 - BINDING_TOLERANCE
    ]
    return ", ".join(bound) if bound else "none"


def dense_samples(samples: int) -> int:
    """The ξ samples of the final re-check: DENSE_FACTOR times denser than the search's grid (README §4)."""
    return DENSE_FACTOR * (samples - 1) + 1


def evaluate_profile(problem: Problem, profile: Profile, n_xi: int) -> Evaluation:
    """Evaluate one profile of either kind on an ``n_xi``-sample grid (`evaluate_profiles`, `evaluate_splines`)."""
    if isinstance(profile, SplineProfile):
        return evaluate_splines(problem, profile.ordinates[None], n_xi, profile.knots)
    return evaluate_profiles(problem, profile.path_ordinates[None], profile.motion_ordinates[None], n_xi)


def admissible_interval(evaluation: Evaluation) -> tuple[float, float]:
    """The interval of the admissible set (s; its upper end may be inf) that holds row 0's best T (README §3, §4)."""
    duration = float(evaluation.duration[0])
    lower, upper = evaluation.admissible.lower[0], evaluation.admissible.upper[0]
    k = int(np.nanargmax(np.where(lower <= duration * (1 + 1e-12), lower, np.nan)))
    return float(lower[k]), float(upper[k])


def trajectory_criterion(problem: Problem, trajectory: Trajectory) -> float:
    """J of a time-domain trajectory, straight from its torques and velocities (Bendali 2012, eq. 2.5 / 3.14).

    Independent of the polynomial coefficients of S and W: the quadrature is applied to the integrand itself,
    with the same rule as the optimizer's (composite Simpson on the uniform grid), scaled by T.
    """
    alpha, beta, limits = problem.alpha, problem.beta, problem.limits
    tau_bar = trajectory.tau / limits.effort
    integrand = np.full(trajectory.t.shape, alpha)
    if alpha < 1:
        effort_term = np.sum(tau_bar**2, axis=-1) if beta > 0 else 0.0
        power_term = np.sum((tau_bar * trajectory.qd / limits.velocity) ** 2, axis=-1) if beta < 1 else 0.0
        integrand = integrand + (1 - alpha) * (beta * effort_term + (1 - beta) * power_term)
    duration = float(trajectory.t[-1])
    return float(duration * quadrature_weights(trajectory.t.size) @ integrand)
