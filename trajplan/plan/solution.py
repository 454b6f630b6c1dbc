"""What a solve returns: the sampled trajectory, the profile that rebuilds it, and how it was found."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from trajplan.method.admissible import JointLimits, LimitUsage
from trajplan.method.profile import Profile, sample_profile, time_scale
from trajplan.robot.dynamics import inverse_dynamics
from trajplan.terms import LIMIT_KINDS

if TYPE_CHECKING:
    from trajplan.problem.bind import Problem
    from trajplan.problem.spec import Reference
    from trajplan.robot.collision import ClosestApproach

__all__ = ["LIMIT_KINDS", "History", "RefinementStage", "SolveSettings", "Solution", "Trajectory", "series_unit"]


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A trajectory sampled in time.

    ``t`` has shape (...) in s (``(n_t,)`` for a solve's dense grid); ``q, qd, qdd, qddd, tau`` have shape
    (..., n_dof) in rad (m), rad/s, rad/s², rad/s³ and N·m (N for prismatic joints).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray
    tau: np.ndarray


def series_unit(joint_unit: str, kind: str) -> str:
    """The SI unit of the time series ``kind`` (q, qd, qdd, qddd or tau) of a joint measured in ``joint_unit``.

    ``joint_unit`` is a `Solution.joint_units` entry: "rad" (revolute, continuous) or "m" (prismatic), whose
    torque is then a force in N.
    """
    force = "N·m" if joint_unit == "rad" else "N"
    return {
        "q": joint_unit,
        "qd": f"{joint_unit}/s",
        "qdd": f"{joint_unit}/s²",
        "qddd": f"{joint_unit}/s³",
        "tau": force,
    }[kind]


@dataclass(frozen=True, eq=False)
class RefinementStage:
    """One stage of the local refinement (README §Refinement): its spline, where it ended, and why."""

    knots: int  # control points per joint spline, ends included
    samples: int  # ξ samples of the stage's grid
    T: float  # s, at the stage's optimum
    J: float  # at the stage's optimum, on the stage's grid
    iterations: int  # SQP iterations
    status: str  # "converged", "iteration limit", "stalled" or "infeasible" (`trajplan.local.Status`)
    seconds: float  # wall time of the stage


@dataclass(frozen=True, eq=False)
class History:
    """How the result was found: the search by generation (index 0: the initial population), then the refinement."""

    best: np.ndarray  # best fitness J per generation (inf while nothing is feasible)
    mean: np.ndarray  # mean J of the feasible individuals (nan when none)
    feasible: np.ndarray  # fraction of feasible individuals
    evaluations: int  # profiles evaluated
    generations: int  # generations run
    wall_time: float  # s, the whole solve
    search_T: float = float("nan")  # s: the genetic search's best alone, on the dense grid (the thesis's method)
    search_J: float = float("nan")
    search_time: float = float("nan")  # s: the search and its dense re-check
    stages: tuple[RefinementStage, ...] = ()  # the refinement's, in order; none when it is off
    routes: int = 0  # ways around the obstacles planned (`trajplan.plan.route`), seeds of the search
    route_time: float = 0.0  # s: planning them, part of search_time
    basins: int = 0  # distinct starts refined (README §Refinement); 0 without a refinement


@dataclass(frozen=True, eq=False)
class SolveSettings:
    """The settings a solution was computed with: the task's ``[optimizer]`` after overrides, and the dense grid."""

    path_knots: int
    motion_knots: int
    population: int
    generations: int  # the largest number allowed (``History.generations`` is the number run)
    stall_generations: int
    crossover: float
    mutation: float
    elitism: int
    survival: str  # "plus" or "generational"
    samples: int  # ξ samples of the search
    dense_samples: int  # ξ samples of the final re-check and of the stored trajectory
    seed: int
    refine: bool = False  # the local refinement ran after the search
    refine_tolerance: float = 0.0  # relative gain in J below which the refinement stops doubling the knots
    refine_knots: int = 0  # the finest spline it may use, knots per joint


@dataclass(frozen=True, eq=False)
class Solution:
    """The optimal trajectory of one task and everything needed to rebuild and check it.

    ``T`` and ``J`` are the transfer time T_Q (s) and the criterion J(T_Q) (Bendali 2012, eq. 3.14) in the notation
    of the README's method section. `sample` evaluates the profile's splines at any time; saving, plotting and
    verifying are the facade's functions (`trajplan.save`, `trajplan.figures`, `trajplan.verify`).
    """

    task_name: str
    task_text: str  # the task's TOML text, as read
    task_path: str
    robot_path: str
    robot_sha256: str
    joint_names: tuple[str, ...]
    joint_units: tuple[str, ...]  # "rad" or "m" per joint
    trajectory: Trajectory  # on the dense grid
    limits: JointLimits
    profile: Profile  # the thesis's P(λ(ξ)) (search alone), or the refinement's spline Q(ξ)
    xi: np.ndarray  # (n_t,): the dense ξ grid of ``trajectory``
    T: float  # T_Q, s
    J: float  # J(T_Q), s (the criterion is a time: α = 1 gives J = T)
    alpha: float
    beta: float
    interval: tuple[float, float]  # the admissible interval of T that holds T_Q, s (upper may be inf)
    binding: str  # the limits met with equality, or "none" for an interior optimum
    usage: LimitUsage  # largest normalised use of each limit, (n_dof,) each, on the dense grid
    history: History
    settings: SolveSettings
    # The task bound to the robot the solve used (payload and dynamics overrides applied): `sample`'s torques, the
    # figures and `verify` need no file. A result read from a file is bound once, by `trajplan.io.result`.
    problem: Problem = field(repr=False)
    reference: Reference | None = None  # a published result for the same task
    via_xi: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (n_via,): ξ at which each via point is passed
    clearance: ClosestApproach | None = None  # the closest approach to the obstacles on the dense grid; None: none
    # the closest approach of two of the robot's own bodies on the dense grid (the other link in ``obstacle``);
    # None: self-collision not checked (and in results written before it was)
    self_clearance: ClosestApproach | None = None

    @property
    def success(self) -> bool:
        """Always True: a solve that finds no feasible profile returns a `trajplan.plan.solve.Failure` instead."""
        return True

    @property
    def via_times(self) -> np.ndarray:
        """The times at which the via points are passed, s, shape (n_via,)."""
        return self.via_xi * self.T

    def sample(self, t: np.ndarray | float) -> Trajectory:
        """Evaluate q, q̇, q̈, q⃛ and τ at times ``t`` from the profile's splines and inverse dynamics.

        Parameters
        ----------
        t : float or array, shape (...)
            Times in s, within [0, T].

        Returns
        -------
        Trajectory
            ``t`` of shape (...) and ``q, qd, qdd, qddd, tau`` of shape (..., n_dof): exact spline values
            (q(t) = Q(t/T), q̇ = Q'/T, … ; Bendali 2012, eq. 3.4), not an interpolation of the stored samples.

        Raises
        ------
        ValueError
            A time outside [0, T].
        """
        t = np.asarray(t, dtype=float)
        if not np.all((t >= 0.0) & (t <= self.T)):
            raise ValueError(f"expected times in [0, T] = [0, {self.T:.6g}] s, got values from {t.min()} to {t.max()}")
        problem = self.problem
        xi = (t / self.T).ravel()
        run = time_scale(sample_profile(self.profile, xi), self.T, xi)
        tau = inverse_dynamics(problem.robot, run.q, run.qd, run.qdd, gravity=problem.gravity)
        shape = (*t.shape, len(self.joint_names))
        return Trajectory(
            t=t,
            q=run.q.reshape(shape),
            qd=run.qd.reshape(shape),
            qdd=run.qdd.reshape(shape),
            qddd=run.qddd.reshape(shape),
            tau=tau.reshape(shape),
        )
