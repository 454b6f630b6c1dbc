"""What a solve returns: the sampled trajectory, the profile that rebuilds it, and how it was found."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

LIMIT_KINDS = ("position", "velocity", "acceleration", "jerk", "effort")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A trajectory sampled in time, time-major.

    ``t`` has shape (n_t,) in s; ``q, qd, qdd, qddd, tau`` have shape (n_t, n_dof) in rad (m), rad/s, rad/s²,
    rad/s³ and N·m (N for prismatic joints).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray
    tau: np.ndarray


@dataclass(frozen=True, eq=False)
class Limits:
    """Per-joint limits, each shape (n_dof,); ±inf where a joint has none."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True, eq=False)
class History:
    """The search, generation by generation (index 0 is the initial population)."""

    best: np.ndarray  # best fitness J per generation (inf while nothing is feasible)
    mean: np.ndarray  # mean J of the feasible individuals (nan when none)
    feasible: np.ndarray  # fraction of feasible individuals
    evaluations: int  # profiles evaluated
    generations: int  # generations run
    wall_time: float  # s, the whole solve


@dataclass(frozen=True, eq=False)
class Solution:
    """The optimal trajectory of one task and everything needed to rebuild and check it."""

    task_name: str
    task_text: str  # the task's TOML text, as read
    task_path: str
    robot_path: str
    robot_sha256: str
    joint_names: tuple[str, ...]
    joint_units: tuple[str, ...]  # "rad" or "m" per joint
    trajectory: Trajectory  # on the dense grid
    limits: Limits
    path_ordinates: np.ndarray  # (path_knots, n_dof): natural spline P(λ) control points, ends included
    motion_ordinates: np.ndarray  # (motion_knots,): clamped spline λ(ξ) control points, ends included
    xi: np.ndarray  # (n_t,): the dense ξ grid of ``trajectory``
    duration: float  # T_Q, s
    value: float  # J(T_Q)
    alpha: float
    beta: float
    interval: tuple[float, float]  # the admissible interval of T that holds T_Q, s (upper may be inf)
    binding: str  # the limit that fixes T_Q, or "none" for an interior optimum
    usage: Mapping[str, np.ndarray]  # LIMIT_KINDS → (n_dof,) largest normalised use on the dense grid
    history: History
    settings: Mapping[str, float | int | str] = field(default_factory=dict)  # optimizer settings, seed included
    reference: Mapping[str, float | str] = field(default_factory=dict)  # a published result: source, T, J
