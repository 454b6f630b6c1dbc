"""Resource budgets: the memory a solve will need, estimated from its sizes before any work is done.

A task within the validation's upper bounds (`trajplan.io.toml_task`: knots, population, samples) can still need more
memory than the machine has: a generation holds every individual's samples at once (README, Performance), and the
dense re-check holds ten times the samples. `estimate_memory` gives the peak from the sizes alone, and
`check_memory` refuses a task whose estimate exceeds a bound, naming the keys to lower, so that the command fails
in a second with a clear line instead of after minutes with a MemoryError.

The estimate is a model of the current code, calibrated by measurement (the factors below); it errs upwards.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass

import numpy as np

from trajplan.errors import TaskError
from trajplan.plan.evaluate import DENSE_FACTOR
from trajplan.plan.limits import CLEARANCE, CLEARANCE_BLOCK
from trajplan.plan.solve import RECHECK_CANDIDATES
from trajplan.plan.stage import CLEARANCE_REFINE, SAMPLES_PER_PIECE
from trajplan.problem.bind import Problem, build_problem, ends_notes
from trajplan.problem.spec import OptimizerSettings, Task
from trajplan.robot.collision import EXACT_CHUNK, obstacle_kinds
from trajplan.robot.model import RobotModel

FLOAT_BYTES = 8  # bytes of a float64
# Float64 values that `trajplan.plan.evaluate.evaluate_profiles` holds at its peak per individual and sample: per joint
# and independent of the joints (the motion λ and its derivatives, masks, the admissible set). Calibrated with
# tracemalloc's peak over one call, on the IBM 7535 (2 joints) and the PUMA 560 (6 joints, every limit finite),
# population 100-2000, 101-5001 samples, 5-64 knots: 40 values per joint and sample at 2 joints and 30 at 6
# (within 3 %), i.e. 25 per joint + 30.
SEARCH_PER_JOINT = 25  # float64 per individual, sample and joint
SEARCH_PER_SAMPLE = 30  # float64 per individual and sample
# One call of the refinement's stage model (`trajplan.plan.refine.stage_model`): a least-squares fit (tracemalloc
# peaks, 15 stages of 2 and 6 joints, 9-257 knots, 105-5001 samples, 0.5-905 MB; the fit is within 0.7-1.4× of
# each) of three terms: the torque Jacobian (samples × joints × variables), the RNEA over the 1 + 5 n perturbed
# copies of every sample, and the exact rows at the knots and stationary points (knots × joints² × variables).
# Each factor is rounded up by about a third: SLSQP's subset of the rows and its own workspace come on top.
REFINE_JACOBIAN = 2.6  # float64 per sample, joint and variable
REFINE_PERTURBED = 30  # float64 per sample, joint and perturbed copy
REFINE_ROWS = 6.5  # float64 per knot, joint², variable
# The clamped spline bases (`trajplan.method.profile._clamped_basis`, 4 derivatives × samples × knots) stay cached
# for the whole solve, one per grid; building one holds its 4 rows twice.
BASIS_VALUES = 8  # float64 per sample and knot while a basis is built
# The obstacles: float64 per (robot primitive, obstacle) pair and sample while the distances are computed, measured
# with tracemalloc: 322 for a capsule against a box (the UR5 over its box), 19-59 for spheres. The search and the
# re-check compute them by blocks of CLEARANCE_BLOCK pair-samples; the refinement's distance rows, on a grid
# CLEARANCE_REFINE times denser, at once, with their Jacobian per variable.
CLEARANCE_PER_PAIR = 330
# By kind, measured again with tracemalloc on the refinement's distances (`pair_distances_at`, 500-5000 samples):
# a capsule against a box 340, against a cylinder 57, against a sphere or a capsule 30-34; a sphere against any
# obstacle 23-33 (a spherized Panda at a table and a shelf, 116-580 pairs). A spherized robot's pairs cost a tenth of
# what CLEARANCE_PER_PAIR prices: the estimate of a Panda cell was 4 GiB for a measured refinement peak of 53-70 MiB.
# The clearance rows' Jacobian is made only for the rows screening passes (`trajplan.method.local.RowsOnDemand`), and
# SLSQP copies them: at most this many rows a round, the most seen (7,985, a Panda at a table at 63 knots, a round
# restarted with every row broken at a trial point of SLSQP's, before rounds were judged at accepted iterates),
# rounded up.
MOST_ROWS = 10_000
PAIR_COST = {"capsule-box": 340, "capsule-cylinder": 60, "capsule": 60, "sphere": 60}  # float64 per pair-sample
# The broad phase (`near_distances`) before them: ~5.4 float64 per pair-sample measured with tracemalloc on the Panda
# at a table (58 × 12 pairs, 14 individuals × 101 samples; 8.7 before a box's slabs were bounded only for the pairs
# its sphere leaves near), rounded up by a third. Only the near pairs' exact distances cost CLEARANCE_PER_PAIR, by
# chunks of at most EXACT_CHUNK.
BROAD_PER_PAIR = 7
# What the process holds besides the solve's arrays: the interpreter, numpy, scipy, the robot loader (yourdfpy,
# trimesh), h5py and matplotlib. Measured: the peak resident size of `trajplan solve` of example 1 at its default
# settings (arrays of ~5 MB) is 200 MB (`/usr/bin/time -v`).
PROCESS_BASELINE = 256 * 2**20  # bytes
PHYSICAL_SHARE = 0.5  # the default bound: this share of the machine's physical memory

_UNITS = {"": 1, "B": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}
_SIZE = re.compile(r"\s*([0-9]+(?:\.[0-9]*)?|\.[0-9]+)\s*([KMGT]?)(?:I?B)?\s*", re.IGNORECASE)


@dataclass(frozen=True, eq=False)
class MemoryEstimate:
    """The estimated peak memory of a solve's stages, in bytes; ``peak`` is what the process will need."""

    generation: int  # one generation of the search (the population on the search's grid)
    recheck: int  # the best individuals on the dense grid
    refinement: int  # one stage of the refinement at its finest knots (0 without the refinement)
    bases: int  # the spline bases cached over the whole solve

    @property
    def peak(self) -> int:
        """Bytes of arrays at the worst moment: the cached bases and the largest stage."""
        return self.bases + max(self.generation, self.recheck, self.refinement)

    @property
    def needed(self) -> int:
        """Bytes the solving process will need: ``peak`` and what it holds besides (PROCESS_BASELINE)."""
        return self.peak + PROCESS_BASELINE


def estimate_memory(
    settings: OptimizerSettings,
    n_dof: int,
    n_pairs: int = 0,
    n_near_pairs: int | None = None,
    pair_cost: float = CLEARANCE_PER_PAIR,
) -> MemoryEstimate:
    """Estimate the peak memory of a solve from its sizes alone (no array is made).

    Parameters
    ----------
    settings : OptimizerSettings
        The validated optimizer settings (population, samples, knots, refinement).
    n_dof : int
        Actuated joints of the robot.
    n_pairs : int
        Robot collision primitives × obstacles (0 without obstacles).
    n_near_pairs : int, optional
        The pairs expected near the margin (`Clearance.likely_pairs`): the search's exact distances and the rows a
        refinement stage keeps (`Clearance.stage_pairs`) are for them alone; by default every pair.
    pair_cost : float
        Float64 temporaries per near pair and sample while its exact distance is computed (`pair_cost`, by the
        pairs' kinds); by default the costliest kind's, a capsule against a box.

    Returns
    -------
    MemoryEstimate
        Bytes per stage; see the calibration of the factors above.
    """
    n_xi, n_pop = settings.samples, settings.population
    n_dense = DENSE_FACTOR * (n_xi - 1) + 1
    # Besides the grid, the limits are checked where λ crosses a path knot and on both sides of every knot (jerk).
    extra = 3 * settings.path_knots + 2 * settings.motion_knots
    per_sample = FLOAT_BYTES * (SEARCH_PER_JOINT * n_dof + SEARCH_PER_SAMPLE)
    near = 1.0 if n_near_pairs is None or n_pairs == 0 else n_near_pairs / n_pairs
    generation = n_pop * (n_xi + extra) * per_sample + _distances(n_pop, n_xi + extra, n_pairs, near, pair_cost)
    n_recheck = min(RECHECK_CANDIDATES, n_pop)
    recheck = n_recheck * (n_dense + extra) * per_sample + _distances(
        n_recheck, n_dense + extra, n_pairs, near, pair_cost
    )
    bases = 4 * FLOAT_BYTES * (n_xi + n_dense) * settings.motion_knots
    refinement = 0
    if settings.refine:
        n_knots = settings.refine_knots
        pieces = n_knots - 1
        n_stage = pieces * max(SAMPLES_PER_PIECE, math.ceil((n_dense - 1) / pieces)) + 1  # the tightening re-run
        n_var = (n_knots - 2) * n_dof + 1
        clearance_rows = CLEARANCE_REFINE * n_stage * (n_pairs if n_near_pairs is None else n_near_pairs)
        refinement = FLOAT_BYTES * int(
            REFINE_JACOBIAN * n_stage * n_dof * n_var
            + REFINE_PERTURBED * n_stage * n_dof * (1 + 5 * n_dof)
            + REFINE_ROWS * n_knots * n_dof * n_dof * n_var
            + clearance_rows * pair_cost
            + 2 * min(clearance_rows, MOST_ROWS) * n_var
        )
        # The refined profile's basis on the stage grids and the dense grid, and the one being built.
        bases += 4 * FLOAT_BYTES * (n_stage + n_dense) * n_knots
        refinement = max(refinement, BASIS_VALUES * FLOAT_BYTES * n_dense * n_knots)
    return MemoryEstimate(generation=generation, recheck=recheck, refinement=refinement, bases=bases)


def _distances(n_pop: int, n_samples: int, n_pairs: int, near: float = 1.0, cost: float = CLEARANCE_PER_PAIR) -> int:
    """Bytes of the distances' temporaries of a population, computed by blocks of individuals (at least one): the
    broad phase over every pair of a block, the exact distances of at most EXACT_CHUNK near pairs at once (``near``:
    the share of the pairs expected near, 1 for the worst case)."""
    per_individual = n_samples * n_pairs
    if per_individual == 0:
        return 0
    block = min(n_pop * per_individual, max(1, CLEARANCE_BLOCK // per_individual) * per_individual)
    return FLOAT_BYTES * int(BROAD_PER_PAIR * block + cost * min(near * block, EXACT_CHUNK))


def physical_memory() -> int | None:
    """The machine's physical memory in bytes, or None where the system does not tell."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # not POSIX, or the names are unknown
        return None


def default_memory_bound() -> int | None:
    """The bound `check_memory` uses by default: half the physical memory (None where it is unknown)."""
    total = physical_memory()
    return None if total is None else int(PHYSICAL_SHARE * total)


def parse_size(text: str) -> int:
    """Read a size such as ``"2G"``, ``"500M"``, ``"1.5GiB"`` or ``"4096"`` (bytes; K M G T are powers of 1024).

    Raises
    ------
    ValueError
        Anything else, or a size of 0.
    """
    match = _SIZE.fullmatch(text)
    if not match:
        raise ValueError(f"expected a size such as 2G, 500M or 4096 (bytes), got {text!r}")
    size = int(float(match.group(1)) * _UNITS[match.group(2).upper()])
    if size <= 0:
        raise ValueError(f"expected a size above 0, got {text!r}")
    return size


def format_size(size: float) -> str:
    """``size`` bytes in the largest binary unit below it, e.g. ``"2.3 GiB"``."""
    for unit in ("TiB", "GiB", "MiB", "KiB"):
        scale = _UNITS[unit[0]]
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{int(size)} B"


def pair_cost(problem: Problem, pairs: np.ndarray) -> float:
    """The mean float64 temporaries per pair and sample of the listed (primitive, obstacle) pairs (m, 2), by their
    kinds (PAIR_COST); CLEARANCE_PER_PAIR where none is listed."""
    if len(pairs) == 0:
        return float(CLEARANCE_PER_PAIR)
    capsule = np.array(
        [PAIR_COST.get(f"capsule-{kind}", PAIR_COST["capsule"]) for kind in obstacle_kinds(problem.scene.obstacles)]
    )
    sphere = pairs[:, 0] < problem.scene.sphere_body.size
    return float(np.mean(np.where(sphere, PAIR_COST["sphere"], capsule[pairs[:, 1]])))


def check_memory(
    task: Task,
    n_dof: int,
    bound: int | None = None,
    n_pairs: int = 0,
    n_near_pairs: int | None = None,
    pair_cost: float = CLEARANCE_PER_PAIR,
) -> MemoryEstimate:
    """Refuse a task whose estimated peak memory exceeds ``bound``; return the estimate otherwise.

    Parameters
    ----------
    task : Task
        The task with its final optimizer settings (command-line overrides applied).
    n_dof : int
        Actuated joints of its robot.
    bound : int, optional
        Bytes; by default `default_memory_bound` (no check where the machine's memory is unknown).
    n_pairs : int
        Robot collision primitives × obstacles (0 without obstacles).
    n_near_pairs, pair_cost
        As `estimate_memory`'s.

    Raises
    ------
    TaskError
        On field ``optimizer``: the estimate, the bound and the keys that lower it.
    """
    estimate = estimate_memory(task.optimizer, n_dof, n_pairs, n_near_pairs, pair_cost)
    bound = default_memory_bound() if bound is None else bound
    if bound is not None and estimate.needed > bound:
        opt = task.optimizer
        raise TaskError(
            task.path,
            "optimizer",
            f"settings whose solve fits in {format_size(bound)} of memory (the bound; --max-memory sets it)",
            _Estimate(
                f"an estimated {format_size(estimate.needed)} for population {opt.population} × samples "
                f"{opt.samples} × {n_dof} joints, knots {opt.path_knots}/{opt.motion_knots}"
                + (f", refine_knots {opt.refine_knots}" if opt.refine else "")
                + (f", {n_pairs} body-obstacle pairs" if n_pairs else "")
                + ": lower optimizer.population, optimizer.samples or optimizer.knots"
                + (" (or optimizer.refine_knots)" if opt.refine else "")
            ),
        )
    return estimate


@dataclass(frozen=True)
class _Estimate:
    """The estimate as the error line shows it (its repr: no quotes)."""

    text: str

    def __repr__(self) -> str:
        return self.text


@dataclass(frozen=True, eq=False)
class TaskCheck:
    """What ``trajplan check`` reports about a task, as data: the bound problem and the memory its solve needs."""

    problem: Problem  # the task bound to its robot: limits and where each came from, start, goal, scene
    memory: MemoryEstimate
    notes: tuple[str, ...]  # warnings: the end conditions (`ends_notes`), self-collision pairs left out

    @property
    def robot(self) -> RobotModel:
        return self.problem.robot


def check_task(task: Task, robot: RobotModel, bound: int | None = None) -> TaskCheck:
    """Bind ``task`` to ``robot`` and apply the memory check every solve applies (``bound``: bytes, default half
    the machine's memory).

    Raises
    ------
    TaskError, RobotError
        The task does not fit its robot, or its solve would exceed the memory bound (field ``optimizer``).
    InfeasibleTaskError
        The task cannot even be held at its ends (`build_problem`'s checks).
    """
    problem = build_problem(task, robot)
    n_pairs = problem.scene.n_pairs if problem.scene is not None else 0
    near = CLEARANCE.likely_pairs(problem) if CLEARANCE.active(problem) else np.zeros((0, 2), dtype=int)
    memory = check_memory(task, problem.robot.n_dof, bound, n_pairs, len(near), pair_cost(problem, near))
    return TaskCheck(problem=problem, memory=memory, notes=ends_notes(problem) + problem.notes)
