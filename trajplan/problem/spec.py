"""The task as pure data (README, Task files): every dataclass a task file or a mapping becomes, and the defaults;
constructible in code."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from dataclasses import field as dataclass_field
from pathlib import Path
from typing import Literal

import numpy as np

from trajplan.errors import TaskError, shorten
from trajplan.robot.meshes import DEFAULT_MESH_SPHERES
from trajplan.terms import Ends, PlotFormat, Survival

if sys.version_info >= (3, 11):
    pass
else:  # pragma: no cover - exercised only on Python 3.10
    pass


DEFAULT_ALPHA = 1.0  # weight of time in the criterion, 1 = minimum time (eq. 3.14)


DEFAULT_BETA = 1.0  # share of quadratic effort vs quadratic power (eq. 3.14)


DEFAULT_KNOTS = 5  # control points per spline, ends included


# The search's budget, alone (refine = false, the thesis's method) and before the refinement (the default), where
# it only has to find the basin: see the README's convergence study.
DEFAULT_POPULATION = 200  # individuals (the thesis: 100)


DEFAULT_GENERATIONS = 400  # generations, at most


DEFAULT_STALL_GENERATIONS = 100  # generations without improvement of the best before stopping


REFINED_POPULATION = 40  # individuals, when the refinement follows


REFINED_GENERATIONS = 60  # generations at most, when the refinement follows


REFINED_STALL_GENERATIONS = 20  # generations without improvement, when the refinement follows


DEFAULT_REFINE = True  # the local refinement after the search (README §Refinement)


DEFAULT_REFINE_TOLERANCE = 1e-3  # relative gain in J below which the knots stop doubling


DEFAULT_REFINE_KNOTS = 17  # the finest refinement spline, knots per joint (9, 17, 33: 2^k + 1)


DEFAULT_CROSSOVER = 0.65  # probability per mating


DEFAULT_MUTATION = 0.04  # probability per gene


DEFAULT_ELITISM = 2  # best individuals copied unchanged into the next generation (generational survival)


# "plus": the best distinct individuals of parents and children survive (the best is never lost);
# "generational": children replace the parents but for the `elitism` best.
DEFAULT_SURVIVAL: Survival = "plus"


DEFAULT_SAMPLES = 101  # ξ samples (odd, for composite Simpson)


DEFAULT_SEED = 0  # seed of np.random.default_rng


DEFAULT_OUTPUT_ROOT = Path("outputs")  # relative to the working directory; the task's name is appended


DEFAULT_FORMAT: PlotFormat = "png"


@dataclass(frozen=True, eq=False)
class JointValues:
    """A per-joint vector as the task file writes it: a list in chain order (``names`` None) or a table by joint name.

    Values are in SI units (rad or m, rad/s …); ``inf`` where the file removes a limit with ``"inf"``.
    """

    field: str  # dotted TOML path, e.g. "limits.velocity"
    names: tuple[str, ...] | None  # joint names of a table, None for a list
    values: tuple[float, ...]
    every_joint: bool = False  # a single value written for all joints (``acceleration = 10``)

    def resolve(
        self,
        joint_names: Sequence[str],
        path: Path,
        default: np.ndarray | None = None,
        partial: bool = False,
    ) -> np.ndarray:
        """Return the values in chain order, shape (n_dof,), once the robot's joint names are known.

        Parameters
        ----------
        joint_names : sequence of str
            The robot's actuated joints, base to tip.
        path : Path
            The task file, for error messages (``Task.path``).
        default : array, shape (n_dof,), optional
            Values of the joints a partial table does not name (the robot's own limits, say).
        partial : bool
            Whether a table may name a subset of the joints; a list must always give them all.

        Returns
        -------
        array, shape (n_dof,)
            A new float array.

        Raises
        ------
        TaskError
            A list of the wrong length, a table naming an unknown joint, or (unless ``partial``) missing one.
        """
        n_dof = len(joint_names)
        listing = ", ".join(joint_names)
        if self.every_joint:
            return np.full(n_dof, self.values[0])
        if self.names is None:
            if len(self.values) != n_dof:
                raise TaskError(
                    path, self.field, f"{n_dof} values (one per joint: {listing})", shorten(list(self.values))
                )
            return np.array(self.values, dtype=float)
        unknown = [name for name in self.names if name not in joint_names]
        if unknown:
            raise TaskError(path, self.field, f"only joints of the robot ({listing})", shorten(unknown[0]))
        missing = [name for name in joint_names if name not in self.names]
        if missing and not partial:
            raise TaskError(path, self.field, f"a value for every joint ({listing}); missing {', '.join(missing)}")
        if missing and default is None:
            raise ValueError(f"{self.field}: a partial table needs a default")
        out = np.array(default, dtype=float) if missing else np.empty(n_dof)
        given = dict(zip(self.names, self.values, strict=True))
        for i, name in enumerate(joint_names):  # loop over joints, not samples
            if name in given:
                out[i] = given[name]
        return out


@dataclass(frozen=True, eq=False)
class LimitOverrides:
    """Per-joint limits that override the robot's (method §1): None where the file leaves the robot's value.

    Units: velocity rad/s or m/s, acceleration rad/s² or m/s², jerk rad/s³ or m/s³, effort N·m or N, lower and
    upper rad or m. ``inf`` removes a velocity, acceleration or jerk limit (``-inf``/``inf`` a position limit).
    """

    velocity: JointValues | None = None
    acceleration: JointValues | None = None
    jerk: JointValues | None = None
    effort: JointValues | None = None
    lower: JointValues | None = None
    upper: JointValues | None = None

    def resolve_position(
        self, joint_names: Sequence[str], path: Path, lower: np.ndarray, upper: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return the position bounds (lower, upper), shape (n_dof,) each, after the task's overrides.

        ``lower`` and ``upper`` are the robot's bounds; a partial table overrides only the joints it names. The
        check lower < upper is repeated here because an override may cross a bound the file does not show.

        Raises
        ------
        TaskError
            On ``limits.lower`` when a joint's lower bound is not below its upper bound.
        """
        low = lower if self.lower is None else self.lower.resolve(joint_names, path, lower, partial=True)
        high = upper if self.upper is None else self.upper.resolve(joint_names, path, upper, partial=True)
        crossed = np.flatnonzero(~(low < high))
        if crossed.size:
            i = int(crossed[0])
            raise TaskError(
                path,
                "limits.lower",
                f"lower < upper for joint {joint_names[i]!r} (upper is {high[i]!r})",
                float(low[i]),
            )
        return np.asarray(low, dtype=float), np.asarray(high, dtype=float)


@dataclass(frozen=True, eq=False)
class LimitsFile:
    """Limits read from a MoveIt ``joint_limits.yaml`` (``limits_file``): tables keyed by joint name.

    The file may name joints the robot's chain does not hold (fingers, other arms): `trajplan.problem` uses the
    ones it has and reports the others.
    """

    path: Path  # absolute
    limits: LimitOverrides  # every entry a table by joint name (None where no joint has that limit)
    data: bytes = b""  # the file's bytes as read: a result stores them, so that it travels without the file


@dataclass(frozen=True, eq=False)
class DynamicsOverrides:
    """Per-joint terms added to the robot's dynamics (method §1): None where the file leaves the robot's value.

    Units: armature kg·m² or kg (reflected rotor inertia), coulomb N·m or N, viscous N·m·s/rad or N·s/m.
    """

    armature: JointValues | None = None
    coulomb: JointValues | None = None
    viscous: JointValues | None = None


@dataclass(frozen=True, eq=False)
class Payload:
    """A rigid body fixed to the tip link (method §6), in the tip link's frame. Arrays are read-only."""

    mass: float  # kg
    com: np.ndarray  # (3,) m, centre of mass in the tip link's frame
    inertia: np.ndarray  # (3, 3) kg·m², about the centre of mass, in the tip link's axes


@dataclass(frozen=True, eq=False)
class Objective:
    """Weights of the criterion J (Bendali 2012, eq. 3.14): α for time, β for effort vs power."""

    alpha: float = DEFAULT_ALPHA
    beta: float = DEFAULT_BETA


@dataclass(frozen=True, eq=False)
class OptimizerSettings:
    """Settings of the genetic search (Bendali 2012, §3.3.3) and of the ξ grid.

    ``path_knots`` and ``motion_knots`` count every control point of the path and motion splines, ends included
    (so ``path_knots - 2`` free ordinates per joint, ``motion_knots - 2`` free motion ordinates; §3.3.2).
    Use `with_overrides` rather than `dataclasses.replace` to change them: it validates the new values.
    """

    knots: int = DEFAULT_KNOTS
    path_knots: int = DEFAULT_KNOTS
    motion_knots: int = DEFAULT_KNOTS
    population: int = REFINED_POPULATION
    generations: int = REFINED_GENERATIONS
    stall_generations: int = REFINED_STALL_GENERATIONS
    crossover: float = DEFAULT_CROSSOVER
    mutation: float = DEFAULT_MUTATION
    elitism: int = DEFAULT_ELITISM
    survival: Survival = DEFAULT_SURVIVAL
    samples: int = DEFAULT_SAMPLES
    seed: int = DEFAULT_SEED
    refine: bool = DEFAULT_REFINE
    refine_tolerance: float = DEFAULT_REFINE_TOLERANCE
    refine_knots: int = DEFAULT_REFINE_KNOTS
    # Keys set explicitly (in the file, or by an earlier override): path_knots and motion_knots follow an
    # overridden ``knots`` only if they are not in this set.
    explicit: frozenset[str] = dataclass_field(default_factory=frozenset)


@dataclass(frozen=True, eq=False)
class OutputSettings:
    """Where results go and in which plot format."""

    directory: Path  # relative to the working directory when defaulted, absolute when the file gives it
    format: PlotFormat = DEFAULT_FORMAT


@dataclass(frozen=True, eq=False)
class Reference:
    """A published result for this task, to compare against (e.g. the thesis's tables)."""

    source: str
    T: float | None = None  # s, transfer time
    J: float | None = None  # criterion value (eq. 3.14)


ObstacleShape = Literal["sphere", "box", "capsule", "cylinder"]


DEFAULT_MARGIN = 0.01  # m: the clearance every robot body keeps from every obstacle ([collision] margin)


MAX_OBSTACLES = 1000  # obstacles per task (the distance matrix is primitives × obstacles at every sample)


# m: an obstacle's sizes (radius, edge) and coordinates, from a task or a MoveIt scene. Below a micrometre a size is a
# typo (mm for m); beyond a kilometre no arm reaches, and 1e300 overflows the distance computations after the solve.
MIN_OBSTACLE_SIZE, MAX_OBSTACLE_SIZE = 1e-6, 1e3


def obstacle_size(value: float) -> bool:
    """Whether ``value`` (m) is a plausible size of an obstacle (a radius, an edge, a height)."""
    return MIN_OBSTACLE_SIZE <= value <= MAX_OBSTACLE_SIZE


@dataclass(frozen=True, eq=False)
class ViaPoint:
    """A configuration the path passes through, in motion, at a time the optimiser chooses (``[[motion.via]]``)."""

    field: str  # "motion.via[k]", k from 0 in file order
    q: JointValues  # rad or m
    tolerance: JointValues | None  # rad or m per joint, ≥ 0; None: exact


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A fixed obstacle in the robot's base frame (``[[obstacle]]``); the keys its shape does not use are None."""

    field: str  # "obstacle[k]"
    shape: ObstacleShape
    center: np.ndarray | None = None  # (3,) m: sphere, box
    radius: float | None = None  # m: sphere, capsule, cylinder
    size: np.ndarray | None = None  # (3,) m, edge lengths: box
    rpy: np.ndarray | None = None  # (3,) rad, roll-pitch-yaw of the box's axes (URDF's convention): box
    a: np.ndarray | None = None  # (3,) m, the axis's ends: capsule, cylinder (its end discs' centres)
    b: np.ndarray | None = None
    # (3, 3), the box's axes as columns, given instead of rpy: a MoveIt scene's quaternion, kept exact (rpy is
    # singular at pitch ±π/2, where a quaternion is not)
    rotation: np.ndarray | None = None
    stands_for: str = ""  # what the file gave when the shape is not it ("cone"): `trajplan check` names it


@dataclass(frozen=True, eq=False)
class SceneFile:
    """Obstacles read from a MoveIt planning scene (``scene``): its collision objects' primitives, in file order."""

    path: Path  # absolute
    obstacles: tuple[Obstacle, ...]
    data: bytes = b""  # the file's bytes as read: a result stores them, so that it travels without the file
    # ``allowed_collision_matrix``: the pairs of names whose entry is true (allowed to touch), each pair once, in file
    # order. Robot link pairs leave the self-collision pairs; pairs naming a world object are not honoured (docs).
    allowed: tuple[tuple[str, str], ...] = ()


DEFAULT_DISABLED = "*"  # `SrdfFile.disabled`'s second link for a <disable_default_collisions>: every other link


@dataclass(frozen=True, eq=False)
class SrdfFile:
    """A MoveIt SRDF (``srdf``): the robot's link pairs that are never checked against each other (self-collision)."""

    path: Path  # absolute
    # (link1, link2, reason) of every <disable_collisions>, in file order; link2 DEFAULT_DISABLED for a
    # <disable_default_collisions link1>: every pair of link1 but those enabled
    disabled: tuple[tuple[str, str, str], ...]
    enabled: tuple[tuple[str, str], ...] = ()  # <enable_collisions> pairs: checked whatever is disabled
    groups: tuple[str, ...] = ()  # the <group> names, for `trajplan check`: trajplan plans the URDF's chain
    data: bytes = b""  # the file's bytes as read: a result stores them


@dataclass(frozen=True, eq=False)
class MotionRequest:
    """The start and goal of a MoveIt motion-plan request (``request``): tables by joint name, in file order.

    They may name joints the chain does not hold (the fingers): `trajplan.problem` ignores those the URDF has.
    """

    path: Path  # absolute
    start: JointValues  # start_state.joint_state
    goal: JointValues  # goal_constraints[0].joint_constraints
    # the YAML path of each joint's name, for messages: start_state.joint_state.name[8], ...
    start_places: tuple[str, ...] = ()
    goal_places: tuple[str, ...] = ()
    data: bytes = b""


@dataclass(frozen=True, eq=False)
class LinkSpheres:
    """Spheres that stand for one link's geometry (``[[collision.link]]``), replacing its URDF primitives."""

    field: str  # "collision.link[k]"
    name: str
    spheres: np.ndarray  # (n, 4): x, y, z in the link's frame (m) and the radius (m, > 0)


@dataclass(frozen=True, eq=False)
class CollisionSettings:
    """``[collision]``: the clearance kept from the obstacles and the links' geometry given in the task."""

    margin: float = DEFAULT_MARGIN  # m, ≥ 0
    links: tuple[LinkSpheres, ...] = ()
    # ``self``: whether the robot's bodies keep the margin from each other; None (not given): when an SRDF is given
    self_collision: bool | None = None
    # ``mesh_spheres``: the most spheres fitted to a link that collides by meshes only (`trajplan.robot.meshes`)
    mesh_spheres: int = DEFAULT_MESH_SPHERES


@dataclass(frozen=True, eq=False)
class Task:
    """One point-to-point planning problem, validated (method §1). Arrays are read-only."""

    path: Path  # the task file, as given (error messages name it)
    text: str  # the TOML text as read, for hashing and for batch workers
    name: str  # a safe folder name: letters, digits, - _ .
    description: str
    robot_path: Path  # absolute path of the URDF
    tip_link: str | None  # None: the robot's last actuated link (decided by the robot loader)
    gravity: np.ndarray  # (3,) m/s², in the base frame
    start: JointValues  # rad or m
    goal: JointValues  # rad or m
    ends: Ends  # end conditions of the motion (``motion.ends``)
    limits_file: LimitsFile | None  # MoveIt limits, between the robot's and the task's own [limits]
    limits: LimitOverrides
    dynamics: DynamicsOverrides
    payload: Payload | None
    objective: Objective
    optimizer: OptimizerSettings
    output: OutputSettings
    reference: Reference | None
    via: tuple[ViaPoint, ...] = ()  # in the order they are passed
    obstacles: tuple[Obstacle, ...] = ()  # the task's own [[obstacle]]s
    collision: CollisionSettings = CollisionSettings()
    scene: SceneFile | None = None  # a MoveIt planning scene's obstacles, beside the task's own
    request: MotionRequest | None = None  # a MoveIt request: start and goal where [motion] gives none
    srdf: SrdfFile | None = None  # a MoveIt SRDF: the link pairs self-collision leaves out

    @property
    def all_obstacles(self) -> tuple[Obstacle, ...]:
        """The task's own obstacles, then the scene's."""
        return self.obstacles + (self.scene.obstacles if self.scene is not None else ())
