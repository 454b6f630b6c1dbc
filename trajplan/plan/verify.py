"""`verify_solution`: a solution re-checked from its profile alone, pure: every limit on the dense grid, T, J and
every item it stores (README, Output)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from trajplan.method.admissible import JointLimits, LimitUsage
from trajplan.method.profile import sample_profile, time_scale, xi_grid
from trajplan.plan.evaluate import (
    admissible_interval,
    binding_limit,
    dense_samples,
    evaluate_profile,
    sample_trajectory,
    trajectory_criterion,
    trajectory_usage,
)
from trajplan.plan.limits import CLEARANCE, SELF_CLEARANCE, VERIFY_TOLERANCE, VIA, Clearance
from trajplan.plan.solution import Solution, Trajectory
from trajplan.problem.bind import Problem
from trajplan.robot.collision import ClosestApproach
from trajplan.terms import LIMIT_KINDS

# Stored floats against their recomputation, relative to the item's largest magnitude (at least 1): the same
# arithmetic on the same inputs, so only rounding (measured: 0 on this machine; another BLAS may sum differently).
VERIFY_RELATIVE = 1e-9


END_TOLERANCE = 1e-9  # rad, rad/s, rad/s² (or m…): the end conditions hold by construction, up to rounding


_TIME_SERIES = ("t", "q", "qd", "qdd", "qddd", "tau")


_LIMIT_NAMES = tuple(f.name for f in dataclasses.fields(JointLimits))


@dataclass(frozen=True, eq=False)
class Verification:
    """A result re-checked from its profile alone: the limits on the rebuilt trajectory, J, every stored item."""

    trajectory: Trajectory  # rebuilt from the stored profile and T on the dense ξ grid, τ by inverse dynamics
    usage: LimitUsage  # largest normalised use of each limit, (n_dof,) each
    T: float  # s, as stored (the profile is run in this time)
    J: float  # recomputed from the trajectory (`trajectory_criterion`)
    stored_J: float  # as stored in the result
    broken: tuple[str, ...]  # limits exceeded, e.g. "effort of joint 'j2' (1.02)"
    problems: tuple[str, ...]  # everything that fails: the broken limits, then each item that disagrees, by name
    manifest: bool = False  # the result folder's files were checked against its manifest.json
    clearance: ClosestApproach | None = None  # the closest approach to the obstacles on the dense grid, recomputed
    margin: float = 0.0  # m, the task's [collision] margin
    # the closest approach of two of the robot's own bodies on the dense grid, recomputed; None: not checked
    self_clearance: ClosestApproach | None = None
    via_miss: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))  # (n_via,) beyond tolerance, ≤ 0

    @property
    def ok(self) -> bool:
        """Whether every limit holds and every stored item agrees with its recomputation or its SHA-256."""
        return not self.problems


def _close(name: str, stored: object, recomputed: object) -> list[str]:
    """A problem line unless ``stored`` equals ``recomputed`` to VERIFY_RELATIVE of the largest finite magnitude."""
    a, b = np.asarray(stored, dtype=float), np.asarray(recomputed, dtype=float)
    if a.shape != b.shape:
        return [f"{name}: shape {a.shape}, but the recomputed one is {b.shape}"]
    gap = np.zeros(a.shape)
    differ = a != b  # equal infinities (no limit) agree, and inf - inf is never formed
    gap[differ] = np.abs(a[differ] - b[differ])
    finite = np.abs(b[np.isfinite(b)])
    tolerance = VERIFY_RELATIVE * max(1.0, float(finite.max()) if finite.size else 1.0)
    if np.all(gap <= tolerance):  # a NaN fails
        return []
    largest = float(np.max(np.where(np.isnan(gap), np.inf, gap)))  # a NaN counts as an infinite gap
    return [f"{name}: differs from its recomputed value by up to {largest:.3g} (tolerance {tolerance:.3g})"]


def _equal(name: str, stored: object, recomputed: object) -> list[str]:
    """A problem line unless ``stored`` equals ``recomputed`` exactly: values copied from the task or the robot."""
    a, b = np.asarray(stored), np.asarray(recomputed)
    if a.shape == b.shape and np.array_equal(a, b):
        return []
    return [f"{name}: {_shown(stored)} but the stored task and robot give {_shown(recomputed)}"]


def _shown(value: object) -> str:
    text = repr(value.tolist() if isinstance(value, np.ndarray) else value)
    return text if len(text) <= 80 else f"{text[:77]}..."


def _reference_problems(solution: Solution, problem: Problem) -> list[str]:
    stored, expected = solution.reference, problem.task.reference
    problems = []
    for key in ("source", "T", "J"):
        a = getattr(stored, key) if stored is not None else None
        b = getattr(expected, key) if expected is not None else None
        if a != b:
            problems.append(f"/reference/@{key}: {_shown(a)} but the stored task gives {_shown(b)}")
    return problems


def verify_solution(solution: Solution, problem: Problem | None = None) -> Verification:
    """Recompute every recomputable item of a result from its profile and task, and check every limit.

    The trajectory is rebuilt from the stored control points and T on the dense ξ grid, the torques recomputed by
    inverse dynamics with the problem's robot (``problem``, by default the one the solution carries), J integrated
    straight from them (`trajectory_criterion`, independent of the coefficients the optimizer used), and T, J and
    the admissible interval re-derived by the solver's exact evaluation of the profile (README §3, §4). Stored
    floats must agree to VERIFY_RELATIVE, copied values exactly. Pure: it reads no file. Items that only a file
    holds (its digests, its manifest) are checked by `trajplan.io.result.verify_result`.

    Returns
    -------
    Verification
        ``ok`` when every limit holds (to VERIFY_TOLERANCE), the robot file is the one the solve used, and every
        recomputed item agrees; ``problems`` names each item (``/solution/@T``, ``/qdd``, …) that does not.
    """
    problem = solution.problem if problem is None else problem
    model, names = problem.robot, problem.robot.joint_names
    n_dense = dense_samples(solution.settings.samples)
    xi = xi_grid(n_dense)
    trajectory = sample_trajectory(problem, sample_profile(solution.profile, xi), xi, solution.T)
    usage = trajectory_usage(problem, trajectory)
    broken = tuple(
        f"{kind} of joint '{name}' ({use:.6g})"
        for kind in LIMIT_KINDS
        for name, use in zip(names, getattr(usage, kind))
        if use > 1.0 + VERIFY_TOLERANCE
    )
    J = trajectory_criterion(problem, trajectory)
    evaluation = evaluate_profile(problem, solution.profile, n_dense)
    problems = list(broken)
    if solution.robot_sha256 != model.sha256:
        problems.append(f"/@robot_sha256: the robot file {model.path} changed since the solve (its SHA-256 differs)")
    problems += _equal("/@joint_names", solution.joint_names, names)
    problems += _equal(
        "/@units", solution.joint_units, ["m" if kind == "prismatic" else "rad" for kind in model.joint_types]
    )
    problems += _equal("/@task_name", solution.task_name, problem.task.name)
    for kind in _TIME_SERIES:
        problems += _close(f"/{kind}", getattr(solution.trajectory, kind), getattr(trajectory, kind))
    problems += _close("/profile/xi", solution.xi, xi)
    for name in _LIMIT_NAMES:
        problems += _equal(f"/limits/{name}", getattr(solution.limits, name), getattr(problem.limits, name))
    if evaluation.admissible.violation[0] > 0:
        problems.append("/profile: breaks a limit on the dense grid whatever its T: no admissible T")
    else:
        problems += _close("/solution/@T", solution.T, evaluation.duration[0])
        problems += _close("/solution/@J", solution.J, evaluation.value[0])
        problems += _close("/solution/@interval", solution.interval, admissible_interval(evaluation))
    if not abs(J - solution.J) <= VERIFY_RELATIVE * max(1.0, abs(solution.J)):
        problems.append(f"/solution/@J: stored J = {solution.J:.12g} but the trajectory's torques give {J:.12g}")
    problems += _equal("/solution/@alpha", solution.alpha, problem.alpha)
    problems += _equal("/solution/@beta", solution.beta, problem.beta)
    problems += _equal("/solution/@binding", solution.binding, binding_limit(usage, names))
    for kind in LIMIT_KINDS:
        problems += _close(f"/solution/usage/{kind}", getattr(solution.usage, kind), getattr(usage, kind))
    problems += _reference_problems(solution, problem)
    problems += _end_problems(solution, problem)
    clearance, clearance_problems = _clearance_problems(solution, problem, trajectory, xi, CLEARANCE)
    self_clearance, self_problems = _clearance_problems(solution, problem, trajectory, xi, SELF_CLEARANCE)
    via_miss, via_problems = _via_problems(solution, problem)
    problems += clearance_problems + self_problems + via_problems
    return Verification(
        trajectory=trajectory,
        usage=usage,
        T=solution.T,
        J=J,
        stored_J=solution.J,
        broken=broken,
        problems=tuple(dict.fromkeys(problems)),
        clearance=clearance,
        margin=problem.task.collision.margin if clearance is not None or self_clearance is not None else 0.0,
        self_clearance=self_clearance,
        via_miss=via_miss,
    )


# per distance family: the stored item, what the task has when it applies, and what comes near between two samples
_CLEARANCE_ITEMS = {
    "clearance": ("/clearance", "obstacles", "a body comes within {d} m of an obstacle"),
    "self_clearance": ("/self_clearance", "self-collision checked", "two of the robot's bodies come within {d} m"),
}


def _clearance_problems(
    solution: Solution, problem: Problem, trajectory: Trajectory, xi: np.ndarray, limit: Clearance
) -> tuple[ClosestApproach | None, list[str]]:
    """The obstacles (README §Via points and obstacles) or the robot's own pairs (§Self-collision), by the limit's
    own verification faces (`trajplan.plan.limits.Clearance`, `SelfClearance`): the margin at the rebuilt dense
    grid's samples and between them; the stored closest approach is the recomputed one."""
    item, has, near = _CLEARANCE_ITEMS[limit.kind]
    stored = getattr(solution, limit.kind)
    if not limit.active(problem):
        return None, ([] if stored is None else [f"{item}: stored, but the task has no {has.split()[0]}"])
    closest = limit.usage(problem, trajectory)
    problems = limit.broken(problem, closest, trajectory)
    margin = limit.margin(problem)
    if not problems:
        between = limit.between(problem, solution.profile, xi)
        if between.distance < margin - VERIFY_TOLERANCE:
            problems.append(
                f"{has.split()[0]}: {near.format(d=f'{between.distance:.6g}')} between two samples, near "
                f"t = {between.xi * solution.T:.6g} s (margin {margin:.6g} m)"
            )
    if stored is None:
        problems.append(f"{item}: missing, but the task has {has}")
    else:
        problems += _close(f"{item}/@distance", stored.distance, closest.distance)
        problems += _equal(f"{item}/@link", stored.link, closest.link)
        problems += _equal(f"{item}/@obstacle", stored.obstacle, closest.obstacle)
        problems += _equal(f"{item}/@sample", stored.sample, closest.sample)
    return closest, problems


def _via_problems(solution: Solution, problem: Problem) -> tuple[np.ndarray, list[str]]:
    """The via points (README §Via points and obstacles): passed in order, each within its tolerance (to
    END_TOLERANCE) at the stored ξ, on the profile itself. Returns how far each is passed beyond it (≤ 0: kept)."""
    if problem.via is None:
        extra = ["/via: stored, but the task has no via point"] if solution.via_xi.size else []
        return np.zeros(0), extra
    xi = np.asarray(solution.via_xi, dtype=float)
    if xi.shape != (problem.via.n_via,) or not np.all(np.isfinite(xi)) or np.any((xi < 0) | (xi > 1)):
        return np.zeros(0), [f"/via/xi: expected {problem.via.n_via} values in [0, 1], got {_shown(xi)}"]
    problems = []
    if np.any(np.diff(xi) <= 0):
        problems.append(f"/via/xi: the via points are not passed in order ({_shown(xi)})")
    excess = VIA.usage(problem, solution.profile, xi)  # (n_via, n_dof)
    worst = excess.max(axis=1)
    for k in np.flatnonzero(worst > END_TOLERANCE):
        i = int(np.argmax(excess[k]))
        tolerance = problem.via.tolerance[k, i]
        problems.append(
            f"motion.via[{k}]: joint '{problem.robot.joint_names[i]}' passes {excess[k, i] + tolerance:.6g} "
            f"from it at t = {xi[k] * solution.T:.6g} s (tolerance {tolerance:.6g})"
        )
    return worst, problems


def _end_problems(solution: Solution, problem: Problem) -> list[str]:
    """The end conditions, on the profile itself (README, ends): q = start and goal, q̇ = 0, and q̈ = 0 for
    "acceleration" ends, at t = 0 and t = T, to END_TOLERANCE; and the task's ends are the profile's."""
    problems = _equal("/profile/@ends", solution.profile.ends, problem.ends)
    ends = np.array([0.0, 1.0])
    at = time_scale(sample_profile(solution.profile, ends), solution.T, ends)
    scale = np.maximum(1.0, np.abs(np.stack([problem.start, problem.goal])))
    if np.max(np.abs(at.q - np.stack([problem.start, problem.goal])) / scale) > END_TOLERANCE:
        problems.append("/profile: does not start at motion.start and end at motion.goal")
    checked = [("velocity", at.qd)] + ([("acceleration", at.qdd)] if problem.ends == "acceleration" else [])
    for kind, values in checked:
        if np.max(np.abs(values)) > END_TOLERANCE:
            problems.append(f"/profile: the {kind} at t = 0 or t = T is {np.max(np.abs(values)):.3g}, not 0")
    return problems
