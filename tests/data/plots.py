"""Figures made for the tests: a hand-built solution, and the checks that a drawn figure's texts are readable.

`synthetic_solution` is a 7-joint rest-to-rest quintic motion with the limits, names and history a test sets;
the plotting modules read no profile, settings or ξ grid, which are left None. `text_boxes`, `overlapping` and
`cut_off` measure a figure's texts as drawn (Agg), shared by the figure tests of tests/unit/plots/ and
tests/feature/test_arm_figure.py.
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.text import Text

from trajplan.method.admissible import JointLimits, limit_usage
from trajplan.plan.solution import History, RefinementStage, Solution, Trajectory
from trajplan.problem.spec import Reference

PANDA_NAMES = tuple(f"panda_joint{i}" for i in range(1, 8))


def quintic(start: np.ndarray, goal: np.ndarray, T: float, n_t: int = 401) -> Trajectory:
    """The rest-to-rest quintic q = q0 + Δ (10s³ - 15s⁴ + 6s⁵), s = t/T, and its exact derivatives; τ = q̈ + 2."""
    t = np.linspace(0.0, T, n_t)
    s = (t / T)[:, None]
    delta = goal - start
    q = start + delta * (10 * s**3 - 15 * s**4 + 6 * s**5)
    qd = delta * (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    qdd = delta * (60 * s - 180 * s**2 + 120 * s**3) / T**2
    qddd = delta * (60 - 360 * s + 360 * s**2) / T**3
    return Trajectory(t=t, q=q, qd=qd, qdd=qdd, qddd=qddd, tau=qdd + 2.0)


def synthetic_solution(
    names: tuple[str, ...] = PANDA_NAMES,
    position_limit: float = 2 * np.pi,
    reference: Reference | None = None,
    history: History | None = None,
) -> Solution:
    """A 7-joint-like solution: each joint moves by up to 1.57 rad in T = 0.8 s; limits ±``position_limit``;
    joint 0's velocity limit equals its peak (binding), the others have twice theirs; jerk limits on even joints."""
    n_dof = len(names)
    start = np.zeros(n_dof)
    goal = np.linspace(1.57, -0.4, n_dof)
    T = 0.8
    traj = quintic(start, goal, T)
    peak_qd = np.max(np.abs(traj.qd), axis=0)
    peak_qddd = np.max(np.abs(traj.qddd), axis=0)
    limits = JointLimits(
        lower=np.full(n_dof, -position_limit),
        upper=np.full(n_dof, position_limit),
        velocity=np.where(np.arange(n_dof) == 0, peak_qd, 2 * peak_qd),
        acceleration=np.full(n_dof, np.inf),
        jerk=np.where(np.arange(n_dof) % 2 == 0, 1.5 * peak_qddd, np.inf),
        effort=np.full(n_dof, 50.0),
    )
    usage = limit_usage(traj.q, traj.qd, traj.qdd, traj.qddd, traj.tau, limits)
    if history is None:
        best = np.array([np.inf, 0.9, 0.7, 0.62, 0.61, 0.61])
        history = History(
            best=best,
            mean=np.array([np.nan, 3.1, 1.5, 0.9, 0.7, 0.65]),
            feasible=np.array([0.0, 0.2, 0.5, 0.8, 0.9, 1.0]),
            evaluations=120,
            generations=5,
            wall_time=1.0,
            stages=(
                RefinementStage(knots=9, samples=101, T=T, J=0.6051, iterations=8, status="converged", seconds=0.1),
                RefinementStage(knots=17, samples=201, T=T, J=0.60327, iterations=5, status="converged", seconds=0.2),
            ),
        )
    return Solution(
        problem=None,  # a stand-in: the series figures read the solution alone
        task_name="synthetic",
        task_text="",
        task_path="synthetic.toml",
        robot_path="robot.urdf",
        robot_sha256="",
        joint_names=names,
        joint_units=("rad",) * n_dof,
        trajectory=traj,
        limits=limits,
        profile=None,  # type: ignore[arg-type]  # not read by the plots
        xi=None,  # type: ignore[arg-type]
        T=T,
        J=0.603271,
        alpha=0.5,
        beta=1.0,
        interval=(T, np.inf),
        binding=f"velocity of joint '{names[0]}'",
        usage=usage,
        history=history,
        settings=None,  # type: ignore[arg-type]
        reference=reference,
    )


def agg_renderer(fig: Figure):  # noqa: ANN202 (an Agg renderer)
    """Lay ``fig`` out as a draw would, without rasterising it, and return an Agg renderer for text extents.

    The figure gets an Agg canvas of its own (no pyplot); `draw_without_rendering` places every tick label.
    """
    canvas = FigureCanvasAgg(fig)
    fig.draw_without_rendering()
    return canvas.get_renderer()


def visible_texts(fig: Figure) -> list[Text]:
    """Every visible, non-empty text of a drawn figure: titles, labels, tick labels, legends, captions."""
    found = [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]
    hidden = _hidden_tick_labels(fig)
    return [t for t in found if t not in hidden]


def _hidden_tick_labels(fig: Figure) -> set[Text]:
    """Tick labels that matplotlib keeps but does not draw: their tick lies outside the axis."""
    hidden = set()
    for ax in fig.axes:
        for labels, (low, high), coordinate in (
            (ax.get_xticklabels(), sorted(ax.get_xlim()), 0),
            (ax.get_yticklabels(), sorted(ax.get_ylim()), 1),
        ):
            hidden |= {t for t in labels if not low - 1e-12 <= t.get_position()[coordinate] <= high + 1e-12}
    return hidden


def text_boxes(fig: Figure) -> tuple[list[str], np.ndarray]:
    """The texts of a figure drawn once, and their rendered boxes, shape (n, 4): x0, y0, x1, y1 in pixels."""
    renderer = agg_renderer(fig)
    texts = visible_texts(fig)
    return [t.get_text() for t in texts], np.array([t.get_window_extent(renderer).extents for t in texts])


def overlapping(names: list[str], boxes: np.ndarray) -> list[tuple[str, str]]:
    """Pairs of texts whose rendered boxes (see `text_boxes`) overlap by more than half a pixel."""
    x0, y0, x1, y1 = boxes.T
    apart = (x0[:, None] >= x1[None, :] - 0.5) | (x1[:, None] <= x0[None, :] + 0.5)
    apart |= (y0[:, None] >= y1[None, :] - 0.5) | (y1[:, None] <= y0[None, :] + 0.5)
    i, j = np.nonzero(np.triu(~apart, k=1))
    return [(names[a], names[b]) for a, b in zip(i, j)]


def cut_off(fig: Figure, names: list[str], boxes: np.ndarray) -> list[str]:
    """Texts that stick out of the figure by more than half a pixel (they would be cut off)."""
    width, height = fig.bbox.width, fig.bbox.height
    out = (boxes[:, 0] < -0.5) | (boxes[:, 1] < -0.5) | (boxes[:, 2] > width + 0.5) | (boxes[:, 3] > height + 0.5)
    return [name for name, o in zip(names, out) if o]
