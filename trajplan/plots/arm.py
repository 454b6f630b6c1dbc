"""The arm view: the robot's poses along the motion, the tip's path, and the task's obstacles, via points and
collision bodies, in the motion's plane or in 3-D."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from trajplan.plan.solution import Solution
from trajplan.plots.style import COLORS, FONT_SIZE, figure_title, page_figure, panel_width, with_style
from trajplan.robot.collision import (
    closest_approach,
    closest_points,
    closest_self_approach,
    scene_primitives,
    self_closest_points,
)
from trajplan.robot.dynamics import link_poses

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from trajplan.robot.collision import Capsules, ClosestPoints, Obstacles, Spheres
    from trajplan.robot.model import RobotModel


PLANAR_TOLERANCE = 1e-9  # m (and rad, for the axes' directions): a motion this close to one plane is drawn in it


ARM_WIDTH = 6.0  # in, of the arm figure


ARM_HEIGHTS = (2.4, 5.0)  # in, the smallest and largest height of a planar arm's panel


SPATIAL_HEIGHT = 4.6  # in, of a 3-D panel


SPATIAL_ZOOM = 0.9  # of the 3-D box within its panel (matplotlib's default: 1)


_AXIS_NAMES = ("x", "y", "z")


@dataclass(frozen=True, eq=False)
class ArmView:
    """How `figure_arm` maps points of the root link's frame onto its axes.

    ``basis`` has shape (2, 3) for a planar motion (orthonormal rows spanning the plane of the motion, whose normal
    is ``normal``) or (3, 3) (the identity: a 3-D axes). Axes coordinates are ``points @ basis.T`` (`project`).
    """

    basis: np.ndarray
    normal: np.ndarray | None  # (3,), unit; None for a spatial motion
    labels: tuple[str, ...]  # one per axis, e.g. "x [m]"
    offset: float = 0.0  # m: the plane of the motion is {p : p · normal = offset}; 0 for a spatial motion

    @property
    def planar(self) -> bool:
        return self.normal is not None


def project(view: ArmView, points: np.ndarray) -> np.ndarray:
    """Map points of the root link's frame, shape (..., 3) in m, to the view's axes coordinates, (..., 2 or 3)."""
    return np.asarray(points, dtype=float) @ view.basis.T


@dataclass(frozen=True, eq=False)
class ArmLayer:
    """Something more to draw on `figure_arm`'s axes after the arm (obstacles, via points, a workpiece).

    ``draw(ax, view)`` draws in the view's coordinates (`project` maps root-frame points there); ``label`` and
    ``legend`` (keywords of the legend's sample: a `Line2D`'s, or a `Patch`'s when ``patch``) give its legend
    entry; an empty label gives none. ``extent(view)``, when given, returns points in view coordinates, shape
    (m, 2 or 3), that the axes must show besides the arm (e.g. the obstacles' outlines).
    """

    draw: Callable[[Axes, ArmView], None]
    label: str = ""
    legend: dict[str, object] = field(default_factory=dict)
    patch: bool = False
    extent: Callable[[ArmView], np.ndarray] | None = None


def arm_points(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """The arm as a polyline: the root, every joint frame's origin, the tip, in the root link's frame.

    q: shape (..., n_dof), rad or m. Returns shape (..., n_dof + 2, 3), m (`trajplan.dynamics.link_poses`, with the
    tip link's frame at ``robot.tip_offset`` from the last body's).
    """
    poses = link_poses(robot, q)
    tip = poses[..., -1, :, :] @ robot.tip_offset
    root = np.zeros((*poses.shape[:-3], 1, 3))
    return np.concatenate([root, poses[..., :3, 3], tip[..., None, :3, 3]], axis=-2)


def _axis_label(direction: np.ndarray) -> str:
    """``x``, ``-z``, … when ``direction`` (unit, (3,)) is one of the root frame's axes, else its components."""
    k = int(np.argmax(np.abs(direction)))
    if abs(abs(direction[k]) - 1.0) <= PLANAR_TOLERANCE:
        return ("-" if direction[k] < 0 else "") + _AXIS_NAMES[k]
    return "(" + ", ".join(f"{c:.2f}" for c in direction) + ")"


def arm_view(robot: RobotModel, q: np.ndarray) -> ArmView:
    """The view of a motion: the plane of the motion when there is one, else 3-D.

    The motion is planar when, at every sample, every revolute joint's axis is parallel to one direction n, every
    prismatic joint's axis is perpendicular to it, and every joint frame's origin and the tip lie in one plane
    normal to n, all within PLANAR_TOLERANCE. The plane's 2-D coordinates are two of the root frame's axes when n
    is the third (x–y for n = ±z, x–z for n = ±y, y–z for n = ±x), else the root's z (or y) projected on the plane
    and its perpendicular.

    q: shape (n_t, n_dof), rad or m, the samples checked.
    """
    poses = link_poses(robot, q)  # (n_t, n_dof, 4, 4)
    axes = np.einsum("tiab,ib->tia", poses[..., :3, :3], robot.axes)  # each joint's axis in the root frame
    revolute = np.array([kind != "prismatic" for kind in robot.joint_types])
    points = arm_points(robot, q)[:, 1:].reshape(-1, 3)  # the root need not lie in the plane: it does not move
    if revolute.any():
        normal = axes[0, int(np.argmax(revolute))]
    else:  # the plane through the points: the direction in which they spread least
        normal = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)[2][-1]
    parallel = np.linalg.norm(np.cross(axes[:, revolute], normal), axis=-1)
    across = np.abs(axes[:, ~revolute] @ normal)
    off = (parallel.max(initial=0.0), across.max(initial=0.0), np.ptp(points @ normal))
    if max(off) > PLANAR_TOLERANCE:
        return ArmView(basis=np.eye(3), normal=None, labels=tuple(f"{a} [m]" for a in _AXIS_NAMES))
    k = int(np.argmax(np.abs(normal)))
    if abs(abs(normal[k]) - 1.0) <= PLANAR_TOLERANCE:  # the plane of two of the root's axes, in their order
        basis = np.delete(np.eye(3), k, axis=0)
    else:
        up = np.eye(3)[2] if abs(normal[2]) < 1.0 - 1e-6 else np.eye(3)[1]
        second = up - (up @ normal) * normal
        second /= np.linalg.norm(second)
        first = np.cross(second, normal)
        basis = np.array([first, second])
    labels = tuple(f"{_axis_label(row)} [m]" for row in basis)
    return ArmView(basis=basis, normal=normal, labels=labels, offset=float(np.mean(points @ normal)))


def _frame_samples(t: np.ndarray, n_frames: int) -> np.ndarray:
    """Indices of the stored samples nearest to ``n_frames`` evenly spaced times from t[0] to t[-1], both ends in."""
    times = np.linspace(t[0], t[-1], n_frames)
    return np.abs(t[:, None] - times[None, :]).argmin(axis=0)


OBSTACLE_EDGE = "0.35"  # the obstacles' outlines


OBSTACLE_ALPHA = 0.45  # of an obstacle's fill where it meets the plane; beside it a third of that, in 3-D a half


SECTION_POINTS = 48  # vertices of each circle of a capsule's outline: within 0.2 % of its radius (1 - cos(π/48))


SECTION_DISCS = 33  # discs along a capsule's axis whose union (hull) is its cross-section with a plane


# a via point's label keeps a light ground: the arm's lines behind it do not run through its text
VIA_LABEL_BOX = {"boxstyle": "round,pad=0.15", "facecolor": "white", "edgecolor": "none", "alpha": 0.75}


MESH = (13, 9)  # points around and from pole to pole of a sphere's (or a capsule's) coarse 3-D surface


# A box's corners are center + rotation @ (signs · half_size); edges join corners one sign apart, faces share one.
_BOX_SIGNS = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-1.0, 1.0) for z in (-1.0, 1.0)])  # (8, 3)


_BOX_EDGES = np.array(
    [(i, j) for i in range(8) for j in range(i + 1, 8) if np.sum(_BOX_SIGNS[i] != _BOX_SIGNS[j]) == 1]
)


# (6, 4): each face's corners in turn (corner index 4x + 2y + z, a bit per axis: 1 for +), faces x∓, y∓, z∓
_BOX_FACES = np.array([[0, 2, 3, 1], [4, 6, 7, 5], [0, 4, 5, 1], [2, 6, 7, 3], [0, 4, 6, 2], [1, 5, 7, 3]])


def _hull(points: np.ndarray) -> np.ndarray | None:
    """The convex hull of 2-D points (m, 2), its vertices counter-clockwise (k, 2); None when it has no area."""
    from scipy.spatial import ConvexHull

    if len(points) < 3 or np.linalg.matrix_rank(points - points.mean(axis=0)) < 2:
        return None
    return points[ConvexHull(points).vertices]


def _height(view: ArmView, points: np.ndarray) -> np.ndarray:
    """Signed distance of root-frame points (..., 3) from the plane of a planar view, m: shape (...)."""
    assert view.normal is not None
    return np.asarray(points, dtype=float) @ view.normal - view.offset


def box_corners(center: np.ndarray, half_size: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """The 8 corners of boxes (`trajplan.collision.Boxes`' fields, (n, 3), (n, 3), (n, 3, 3)): shape (n, 8, 3), m."""
    return center[:, None, :] + np.einsum("nab,ncb->nca", rotation, _BOX_SIGNS * half_size[:, None, :])


def sphere_section(view: ArmView, center: np.ndarray, radius: float) -> tuple[np.ndarray, float, bool]:
    """A sphere (center (3,), radius, m) in a planar view: its circle's centre (2,) and radius, and whether it is cut.

    Cut by the plane (|d| < r, d the centre's distance from it) the circle is the section, of radius √(r² − d²);
    beside the plane it is the sphere's outline, of radius r.
    """
    d = float(_height(view, center))
    cut = abs(d) < radius
    return project(view, center), float(np.sqrt(radius**2 - d**2)) if cut else float(radius), cut


def box_section(view: ArmView, corners: np.ndarray) -> tuple[np.ndarray, bool]:
    """A box (its corners (8, 3), `box_corners`) in a planar view: a polygon (k, 2) and whether it is the section.

    The section is the hull of the points where the plane crosses the box's edges (and of the corners in it); a
    plane that misses the box, or only touches an edge or a corner, gives the box's outline: the hull of its
    projected corners.
    """
    return _polyhedron_section(view, corners, _BOX_EDGES)


def _polyhedron_section(view: ArmView, corners: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, bool]:
    """A convex polyhedron (corners (m, 3), edges (e, 2) indices) in a planar view, as `box_section` describes."""
    d = _height(view, corners)
    i, j = edges.T
    crossing = d[i] * d[j] < 0.0
    w = (d[i] / np.where(crossing, d[i] - d[j], 1.0))[crossing, None]
    points = np.vstack([corners[i[crossing]] + w * (corners[j[crossing]] - corners[i[crossing]]),
                        corners[np.abs(d) <= PLANAR_TOLERANCE]])  # fmt: skip
    section = _hull(project(view, points))
    if section is not None:
        return section, True
    outline = _hull(project(view, corners))
    assert outline is not None  # a solid of positive size always has a shadow of positive area
    return outline, False


def capsule_section(view: ArmView, a: np.ndarray, b: np.ndarray, radius: float) -> tuple[np.ndarray, bool]:
    """A capsule (axis a–b (3,) each, radius, m) in a planar view: a polygon (k, 2) and whether it is the section.

    The capsule is the union of the spheres of radius r centred on its axis, so its section is the union of those
    spheres' sections: discs centred on the projected axis with radii √(r² − d(s)²), d linear along the axis. It is
    convex, so it is the hull of SECTION_DISCS of those discs (an inner approximation: each disc a SECTION_POINTS-
    gon). A plane parallel to the axis gives a stadium. Beside the plane, the outline: the hull of the projected
    end spheres.
    """
    da, db = float(_height(view, a)), float(_height(view, b))
    if abs(db - da) <= PLANAR_TOLERANCE:
        low, high = (0.0, 1.0) if abs(da) < radius else (1.0, 0.0)
    else:  # where |d(s)| < r, s ∈ [0, 1]
        ends = sorted(((-radius - da) / (db - da), (radius - da) / (db - da)))
        low, high = max(ends[0], 0.0), min(ends[1], 1.0)
    angle = np.linspace(0.0, 2 * np.pi, SECTION_POINTS, endpoint=False)
    circle = np.column_stack([np.cos(angle), np.sin(angle)])
    if low < high:
        s = np.linspace(low, high, SECTION_DISCS)
        radii = np.sqrt(np.maximum(radius**2 - (da + s * (db - da)) ** 2, 0.0))
        centres = project(view, a + s[:, None] * (b - a))
        section = _hull((centres[:, None, :] + radii[:, None, None] * circle).reshape(-1, 2))
        if section is not None:
            return section, True
    outline = _hull((project(view, np.stack([a, b]))[:, None, :] + radius * circle).reshape(-1, 2))
    assert outline is not None
    return outline, False


def _rims(a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    """A cylinder's two rims as SECTION_POINTS-gons inscribed in them: shape (2, SECTION_POINTS, 3), m."""
    axis = b - a
    e = axis / np.linalg.norm(axis)
    p1 = np.cross(e, np.eye(3)[int(np.argmin(np.abs(e)))])  # the root axis least parallel to e
    p1 /= np.linalg.norm(p1)
    angle = np.linspace(0.0, 2 * np.pi, SECTION_POINTS, endpoint=False)
    ring = radius * (np.cos(angle)[:, None] * p1 + np.sin(angle)[:, None] * np.cross(e, p1))
    return np.stack([a + ring, b + ring])


def cylinder_section(view: ArmView, a: np.ndarray, b: np.ndarray, radius: float) -> tuple[np.ndarray, bool]:
    """A cylinder (axis a–b (3,) each, radius, m) in a planar view: a polygon (k, 2) and whether it is the section.

    The cylinder is carried as the prism on its rims' inscribed SECTION_POINTS-gons (`_rims`), and cut as a box is
    (`box_section`): the hull of the points where the plane crosses the prism's edges (the rims' sides and the
    lines joining them) and of its corners in the plane; an ellipse, clipped by the end planes, or a rectangle when
    the plane holds the axis. Beside the plane, the outline: the hull of the projected rims.
    """
    corners = _rims(a, b, radius).reshape(-1, 3)
    n = SECTION_POINTS
    k = np.arange(n)
    edges = np.concatenate([np.column_stack([k, (k + 1) % n]), np.column_stack([n + k, n + (k + 1) % n]),
                            np.column_stack([k, n + k])])  # fmt: skip
    return _polyhedron_section(view, corners, edges)


def _cylinder_mesh(a: np.ndarray, b: np.ndarray, radius: float | np.ndarray) -> np.ndarray:
    """A coarse cylinder's closed surface: the disc at a, the side, the disc at b; shape (3, 4, SECTION_POINTS + 1)."""
    rims = _rims(a, b, float(radius))
    rims = np.concatenate([rims, rims[:, :1]], axis=1)  # closed round
    centres = np.broadcast_to(np.stack([a, b])[:, None, :], rims.shape)
    return np.moveaxis(np.stack([centres[0], rims[0], rims[1], centres[1]]), -1, 0)


def _sphere_mesh(center: np.ndarray, radius: float | np.ndarray) -> np.ndarray:
    """A coarse sphere's surface: x, y, z of shape (3, MESH[1], MESH[0]), m."""
    around = np.linspace(0.0, 2 * np.pi, MESH[0])
    polar = np.linspace(0.0, np.pi, MESH[1])[:, None]
    unit = np.stack([np.sin(polar) * np.cos(around), np.sin(polar) * np.sin(around), np.cos(polar) + 0 * around])
    return center[:, None, None] + radius * unit


def _capsule_mesh(a: np.ndarray, b: np.ndarray, radius: float | np.ndarray) -> np.ndarray:
    """A coarse capsule's surface: a hemisphere at a, the cylinder, a hemisphere at b; (3, 2·⌈MESH[1]/2⌉, MESH[0])."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    if length == 0.0:
        return _sphere_mesh(a, radius)
    e = axis / length
    side = np.eye(3)[int(np.argmin(np.abs(e)))]  # the root axis least parallel to e
    p1 = np.cross(e, side)
    p1 /= np.linalg.norm(p1)
    p2 = np.cross(e, p1)
    half = -(-MESH[1] // 2)
    polar = np.concatenate([np.linspace(0.0, np.pi / 2, half), np.linspace(np.pi / 2, np.pi, half)])  # from a's pole
    around = np.linspace(0.0, 2 * np.pi, MESH[0])
    ring = np.cos(around)[:, None] * p1 + np.sin(around)[:, None] * p2  # (MESH[0], 3)
    centre = np.where((np.arange(2 * half) < half)[:, None], a, b)  # (2·half, 3): the hemisphere's centre
    points = centre[:, None, :] + radius * (-np.cos(polar)[:, None, None] * e + np.sin(polar)[:, None, None] * ring)
    return np.moveaxis(points, -1, 0)


@dataclass(frozen=True, eq=False)
class _ShapeStyle:
    """How `_draw_shapes` draws: the colours and line of the planar patches, the 3-D surfaces' alpha."""

    face: str
    edge: str
    alpha: float  # of a section's fill; an outline's is a third of it, a 3-D surface's a half
    linewidth: float
    zorder: float
    gid: str  # prefix: each shape's gid is f"{gid}-{k}", k in `Obstacles` order (spheres, boxes, capsules, cylinders)


def _each_shape(shapes: Obstacles) -> list[tuple[str, tuple[np.ndarray, ...]]]:
    """The shapes one by one in `Obstacles` order: ("sphere", (center, radius)), ("box", (corners,)) (8, 3),
    ("capsule", (a, b, radius)) or ("cylinder", (a, b, radius))."""
    each: list[tuple[str, tuple[np.ndarray, ...]]] = []
    if shapes.spheres is not None:
        s = shapes.spheres
        each += [("sphere", pair) for pair in zip(s.center, np.broadcast_to(s.radius, len(s.center)))]
    if shapes.boxes is not None:
        corners = box_corners(shapes.boxes.center, shapes.boxes.half_size, shapes.boxes.rotation)
        each += [("box", (box,)) for box in corners]
    if shapes.capsules is not None:
        c = shapes.capsules
        each += [("capsule", triple) for triple in zip(c.a, c.b, np.broadcast_to(c.radius, len(c.a)))]
    if shapes.cylinders is not None:
        y = shapes.cylinders
        each += [("cylinder", triple) for triple in zip(y.a, y.b, np.broadcast_to(y.radius, len(y.a)))]
    return each


def _draw_shapes(ax: Axes, view: ArmView, shapes: Obstacles, style: _ShapeStyle, names: Sequence[str] = ()) -> None:
    """Draw spheres, boxes, capsules and cylinders: in a planar view their sections (solid) or outlines (dashed),
    else meshes.

    Each artist's gid is f"{style.gid}-{k}" and its label the k-th of ``names`` when there is one. An outline style
    (``face`` "none") draws 3-D spheres, capsules and cylinders as coarse wireframes, a filled one as translucent
    surfaces.
    """
    from matplotlib.colors import to_rgba
    from matplotlib.patches import Circle, Polygon
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    filled = style.face != "none"
    color = style.face if filled else style.edge
    for k, (kind, shape) in enumerate(_each_shape(shapes)):
        gid = f"{style.gid}-{k}"
        if view.planar:
            if kind == "sphere":
                middle, radius, cut = sphere_section(view, shape[0], float(shape[1]))
            else:
                section = {"box": box_section, "capsule": capsule_section, "cylinder": cylinder_section}[kind]
                polygon, cut = section(view, *shape)
            alpha = style.alpha if cut else style.alpha / 3  # beside the plane: fainter, dashed
            keywords = dict(facecolor=to_rgba(style.face, alpha) if filled else "none", edgecolor=style.edge,
                            linewidth=style.linewidth, linestyle="-" if cut else "--", zorder=style.zorder, gid=gid,
                            label=names[k] if k < len(names) else "")  # fmt: skip
            patch = Circle(tuple(middle), radius, **keywords) if kind == "sphere" else Polygon(polygon, **keywords)
            ax.add_patch(patch)
        elif kind == "box":
            faces = Poly3DCollection(shape[0][_BOX_FACES], facecolor=to_rgba(color, style.alpha / 2),
                                     edgecolor=style.edge, linewidth=0.5 * style.linewidth, zorder=style.zorder,
                                     gid=gid)  # fmt: skip
            ax.add_collection3d(faces, autolim=False)  # the limits are figure_arm's, set before the layers draw
        else:
            mesh = {"sphere": _sphere_mesh, "capsule": _capsule_mesh, "cylinder": _cylinder_mesh}[kind]
            points = mesh(*shape)
            if filled:
                ax.plot_surface(*points, color=color, alpha=style.alpha / 2, linewidth=0.0, shade=True,
                                zorder=style.zorder, gid=gid)  # fmt: skip
            else:
                ax.plot_wireframe(*points, color=color, linewidth=0.4, alpha=style.alpha, zorder=style.zorder, gid=gid)


def shapes_extent(view: ArmView, shapes: Obstacles) -> np.ndarray:
    """Points in view coordinates, shape (m, 2 or 3), whose bounding box is that of the shapes' outlines in the view.

    A sphere's outline is a disc (ball) of radius r about its projected centre in any view, a capsule's the hull of
    two, a box's the hull of its projected corners, a cylinder's the hull of its two rims (a disc of normal u spans
    ±r √(1 − (e·u)²) along a view axis e): exact bounding boxes, which contain the planar sections too.
    """
    dim = view.basis.shape[0]
    offsets = np.concatenate([np.eye(dim), -np.eye(dim)])  # (2·dim, dim): ± r along each view axis
    parts = [np.zeros((0, dim))]
    if shapes.spheres is not None:
        s = shapes.spheres
        radius = np.broadcast_to(s.radius, len(s.center))
        parts.append((project(view, s.center)[:, None] + radius[:, None, None] * offsets).reshape(-1, dim))
    if shapes.boxes is not None:
        parts.append(
            project(view, box_corners(shapes.boxes.center, shapes.boxes.half_size, shapes.boxes.rotation)).reshape(
                -1, dim
            )
        )
    if shapes.capsules is not None:
        c = shapes.capsules
        radius = np.broadcast_to(c.radius, len(c.a))[:, None, None] * offsets
        parts += [(project(view, end)[:, None] + radius).reshape(-1, dim) for end in (c.a, c.b)]
    if shapes.cylinders is not None:
        y = shapes.cylinders
        u = (y.b - y.a) / np.linalg.norm(y.b - y.a, axis=-1, keepdims=True)
        spread = np.broadcast_to(y.radius, len(y.a))[:, None] * np.sqrt(np.maximum(1.0 - (u @ view.basis.T) ** 2, 0.0))
        reach = np.concatenate([spread, spread], axis=-1)[:, :, None] * offsets  # (n, 2·dim, dim)
        parts += [(project(view, end)[:, None] + reach).reshape(-1, dim) for end in (y.a, y.b)]
    return np.concatenate(parts)


def obstacle_layer(obstacles: Obstacles, names: Sequence[str] = ()) -> ArmLayer:
    """The obstacles (root frame), for `figure_arm`: grey, one legend entry "obstacles".

    In the plane of a planar motion each obstacle is drawn where the plane cuts it, filled with a solid outline:
    a sphere as its circle (`sphere_section`), a box as its polygon (`box_section`), a capsule as its oval, a stadium
    when the plane is parallel to its axis (`capsule_section`), a cylinder as its clipped ellipse or rectangle
    (`cylinder_section`); an obstacle beside the plane is drawn as its outline
    seen along the plane's normal, dashed and fainter (the arm's links have thickness: it may still be near). In
    3-D every obstacle is a translucent surface: a coarse sphere, the box's six faces, a coarse capsule or cylinder.
    Artists have gid ``obstacle-k`` (k in `Obstacles` order: spheres, boxes, capsules, cylinders) and ``names[k]``
    as their label.
    """
    from matplotlib.colors import to_rgba

    style = _ShapeStyle(COLORS["obstacle"], OBSTACLE_EDGE, OBSTACLE_ALPHA, 0.8, 1.0, "obstacle")
    return ArmLayer(
        draw=lambda ax, view: _draw_shapes(ax, view, obstacles, style, names),
        label="obstacles",
        legend=dict(facecolor=to_rgba(COLORS["obstacle"], OBSTACLE_ALPHA), edgecolor=OBSTACLE_EDGE, linewidth=0.8),
        patch=True,
        extent=lambda view: shapes_extent(view, obstacles),
    )


def body_layer(bodies: Sequence[tuple[Spheres, Capsules]], colors: Sequence[str], label: str) -> ArmLayer:
    """The robot's own collision primitives at a few poses (each posed in the root frame, `scene_primitives`).

    Outlines only (no fill), thin, in each pose's colour: the clearance to the obstacles shows without hiding the
    arm. Drawn like the obstacles (`obstacle_layer`), gids ``body-<pose>-<k>``.
    """
    from trajplan.robot.collision import Obstacles

    shapes = [Obstacles(spheres=spheres, capsules=capsules) for spheres, capsules in bodies]

    def draw(ax: Axes, view: ArmView) -> None:
        for n, (shape, color) in enumerate(zip(shapes, colors)):
            _draw_shapes(
                ax, view, shape, _ShapeStyle("none", color, 0.5 if view.planar else 0.25, 0.6, 1.5, f"body-{n}")
            )

    return ArmLayer(
        draw=draw,
        label=label,
        legend=dict(facecolor="none", edgecolor=colors[0], linewidth=0.6),
        patch=True,
        extent=lambda view: np.concatenate([shapes_extent(view, shape) for shape in shapes]),
    )


def via_layer(points: np.ndarray, times: np.ndarray, poses: np.ndarray | None = None) -> ArmLayer:
    """The via points, for `figure_arm`: the tip where the motion passes each, labelled "via k (t = … s)".

    points: shape (n_via, 3), m, root frame. times: shape (n_via,), s. poses: the arm at those times, shape
    (n_via, n_dof + 2, 3) (`arm_points`), drawn emphasised in the via colour; None draws the markers only. Gids:
    ``via-points`` (the markers), ``via-pose-k``, ``via-label-k``; one legend entry "via points".
    """
    points, times = np.asarray(points, dtype=float), np.asarray(times, dtype=float)
    color = COLORS["via"]

    def draw(ax: Axes, view: ArmView) -> None:
        if poses is not None:
            for k, pose in enumerate(poses):
                ax.plot(*project(view, pose).T, color=color, linewidth=1.8, marker="o", markersize=3.0,
                        gid=f"via-pose-{k}", zorder=4.5)  # fmt: skip
        shown = project(view, points)
        ax.plot(*shown.T, linestyle="none", marker="D", markersize=5.5, color=color, markeredgecolor="white",
                markeredgewidth=0.6, gid="via-points", zorder=6)  # fmt: skip
        middle = np.array([np.mean(ax.get_xlim()), np.mean(ax.get_ylim())])
        for k, (where, t) in enumerate(zip(shown, times)):
            text = f"via[{k}] (t = {t:.3g} s)"  # numbered as the task file and the terminal number them
            if view.planar:  # towards the panel's middle, so that the label stays inside it
                right, up = where[0] <= middle[0], where[1] <= middle[1]
                ax.annotate(text, tuple(where), xytext=(6 if right else -6, 4 if up else -4),
                            textcoords="offset points", ha="left" if right else "right",
                            va="bottom" if up else "top", fontsize=FONT_SIZE - 1, color=color,
                            bbox=VIA_LABEL_BOX, gid=f"via-label-{k}", zorder=6)  # fmt: skip
            else:
                ax.text(*where, f"  {text}", fontsize=FONT_SIZE - 1, color=color, gid=f"via-label-{k}", zorder=6)

    legend = dict(color=color, linewidth=1.8, marker="D", markersize=5.0, markeredgecolor="white")
    return ArmLayer(draw=draw, label="via points", legend=legend, extent=lambda view: project(view, points))


def clearance_layer(closest: ClosestPoints, t: float, own: bool = False) -> ArmLayer:
    """The closest approach to the obstacles, for `figure_arm`: the segment between the robot's and the obstacle's
    closest points at that instant (`closest_points`), labelled with its signed distance in mm; the legend entry
    gives the time, the link and the obstacle too. With ``own``, the closest approach between two of the robot's
    own bodies (`self_closest_points`), in its own colour.

    Gids ``clearance`` (the segment) and ``clearance-label``; with ``own``, ``self-clearance`` and
    ``self-clearance-label``.
    """
    ends = np.stack([closest.robot, closest.obstacle])  # (2, 3), m, root frame
    gid = "self-clearance" if own else "clearance"
    color = COLORS[gid]
    text = f"{1e3 * closest.distance:.1f} mm"  # short beside the segment: the legend says where and when

    def draw(ax: Axes, view: ArmView) -> None:
        shown = project(view, ends)
        ax.plot(*shown.T, color=color, linewidth=1.4, marker="o", markersize=3.0, gid=gid, zorder=7)
        middle = shown.mean(axis=0)
        if view.planar:
            ax.annotate(text, tuple(middle), xytext=(5, 5), textcoords="offset points", fontsize=FONT_SIZE - 1,
                        color=color, bbox=VIA_LABEL_BOX, gid=f"{gid}-label", zorder=7)  # fmt: skip
        else:  # towards the box's middle on the page, so that the label stays clear of the tick labels beside it
            from mpl_toolkits.mplot3d.proj3d import proj_transform

            centre = [np.mean(limits) for limits in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
            right = proj_transform(*middle, ax.get_proj())[0] <= proj_transform(*centre, ax.get_proj())[0]
            ax.text(*middle, f"  {text}  ", ha="left" if right else "right", fontsize=FONT_SIZE - 1, color=color,
                    gid=f"{gid}-label", zorder=7)  # fmt: skip

    what = "closest self approach" if own else "closest approach"
    label = f"{what}, {text} at t = {t:.3g} s: link '{closest.link}' to {closest.obstacle_name}"
    legend = dict(color=color, linewidth=1.4, marker="o", markersize=3.0)
    return ArmLayer(draw=draw, label=label, legend=legend, extent=lambda view: project(view, ends))


def _task_layers(solution: Solution, problem: object, robot: RobotModel) -> list[ArmLayer]:
    """The layers a task asks for: its obstacles, the robot's bodies at start and goal and the closest approach, its
    via points.

    ``problem``: the solve's `Problem` (or a stand-in with ``scene`` and ``via``), or None.

    Read through ``getattr``: a problem without a scene or via points, a solution without via times, draw none.
    """
    layers: list[ArmLayer] = []
    scene = getattr(problem, "scene", None)
    q = solution.trajectory.q
    if scene is not None and scene.obstacles.n_obstacles > 0:
        layers.append(obstacle_layer(scene.obstacles, scene.obstacle_names))
        if scene.n_primitives > 0:
            ends = [scene_primitives(robot, scene, q[k]) for k in (0, -1)]
            layers.append(body_layer(ends, (COLORS["start"], COLORS["motion"]), "collision bodies at start and goal"))
            # the stored closest approach's sample, if any (a result read back has it); else found on the samples
            stored = getattr(solution, "clearance", None)
            sample = (stored if stored is not None else closest_approach(robot, scene, q)).sample
            t = float(solution.trajectory.t[sample])
            layers.append(clearance_layer(closest_points(robot, scene, q[sample]), t))
    own = getattr(problem, "self_collision", None)
    if own is not None and own.n_pairs > 0:
        stored = getattr(solution, "self_clearance", None)
        sample = (stored if stored is not None else closest_self_approach(robot, own, q)).sample
        t = float(solution.trajectory.t[sample])
        layers.append(clearance_layer(self_closest_points(robot, own, q[sample]), t, own=True))
    via, via_xi = getattr(problem, "via", None), getattr(solution, "via_xi", None)
    if via is not None and via_xi is not None and np.size(via_xi) > 0:
        times = np.asarray(via_xi, dtype=float) * solution.T
        t = solution.trajectory.t
        # the stored dense grid, linearly: off the spline by at most h²/8 · max|q̈| (h the grid's step)
        at = np.column_stack([np.interp(times, t, q[:, i]) for i in range(q.shape[-1])])
        poses = arm_points(robot, at)
        layers.append(via_layer(poses[:, -1], times, poses))
    return layers


@with_style
def figure_arm(
    solution: Solution,
    robot: RobotModel | None = None,
    n_frames: int = 12,
    layers: Sequence[ArmLayer] = (),
) -> Figure:
    """A stroboscopic view of the arm along its motion (as Bendali 2012, figures 4.11, 4.22 and 4.26).

    The arm is drawn as a polyline, root → joint frames → tip (`arm_points`), at ``n_frames`` stored samples
    evenly spaced in time, earlier ones lighter, the first and last emphasised; the tip's path is drawn through
    every stored sample. A planar motion is drawn in its plane, otherwise in a 3-D projection (`arm_view`); the
    scale is the same on every axis, and the axes show the arm and every layer's extent.

    The task's own layers come first, by themselves: when the problem has a scene with obstacles, the robot's
    collision bodies at the start and the goal (`body_layer`), the obstacles (`obstacle_layer`) and the closest
    approach between them along the motion (`clearance_layer`); when it checks self-collision, the closest approach
    between the robot's own bodies; when it has via points and the solution their passing times (``via_xi``), the via
    points and the arm there (`via_layer`).

    Parameters
    ----------
    solution : Solution
    robot : RobotModel, optional
        The arm; by default the one the solution's problem carries.
    n_frames : int
        Poses drawn, at least 2 (the start and the goal).
    layers : sequence of ArmLayer
        Drawn after the arm and the task's layers.

    Raises
    ------
    ValueError
        ``n_frames`` below 2, or a robot with another number of joints than the solution.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if n_frames < 2:
        raise ValueError(f"figure_arm: n_frames: expected at least 2, got {n_frames}")
    problem = solution.problem
    if robot is None:
        robot = problem.robot
    q = solution.trajectory.q
    if robot.n_dof != q.shape[-1]:
        raise ValueError(f"figure_arm: expected a robot with {q.shape[-1]} joints, got {robot.n_dof}")
    layers = [*_task_layers(solution, problem, robot), *layers]
    view = arm_view(robot, q)
    shown = project(view, arm_points(robot, q))  # (n_t, n_dof + 2, 2 or 3)
    frames = _frame_samples(solution.trajectory.t, n_frames)
    step = solution.T / (n_frames - 1)
    start_style = {"color": COLORS["start"], "linewidth": 2.0, "marker": "o", "markersize": 3.5}
    goal_style = {"color": COLORS["motion"], "linewidth": 2.2, "marker": "o", "markersize": 3.5}
    middle_style = {"color": COLORS["motion"], "linewidth": 1.0, "marker": "o", "markersize": 2.0}
    tip_style = {"color": COLORS["tip"], "linewidth": 1.2}
    handles = [Line2D([], [], **start_style), Line2D([], [], **goal_style)]
    labels = ["start (t = 0)", f"goal (t = T = {solution.T:.4g} s)"]
    if n_frames > 2:
        handles.append(Line2D([], [], **middle_style, alpha=0.5))
        labels.append(f"every {step:.3g} s (later: darker)")
    handles.append(Line2D([], [], **tip_style))
    labels.append("tip path")
    for layer in layers:
        if layer.label:
            handles.append(Patch(**layer.legend) if layer.patch else Line2D([], [], **layer.legend))
            labels.append(layer.label)
    extents = [layer.extent(view) for layer in layers if layer.extent is not None]
    span = np.concatenate([shown.reshape(-1, shown.shape[-1]), *extents])
    low, high = span.min(axis=0), span.max(axis=0)
    pad = 0.05 * max(float(np.max(high - low)), 1e-3)  # m: the arm clear of the frame
    low, high = low - pad, high + pad
    if view.planar:
        panel = panel_width(ARM_WIDTH, 1)
        height = float(np.clip(panel * (high[1] - low[1]) / (high[0] - low[0]), *ARM_HEIGHTS))
    else:
        height = SPATIAL_HEIGHT
    fig, axes = page_figure(
        ARM_WIDTH, [height], 1, figure_title(solution, "arm motion"), (handles, labels),
        xlabel=view.labels[0] if view.planar else "", panel_titles=False, sharex=False,
        projection=None if view.planar else "3d",
    )  # fmt: skip
    ax = axes[0, 0]
    for n, k in enumerate(frames):
        style = start_style if n == 0 else goal_style if n == n_frames - 1 else middle_style
        # later poses darker: from 0.15 to 0.6 of the colour between the two emphasised ends
        alpha = 1.0 if n in (0, n_frames - 1) else 0.15 + 0.45 * n / (n_frames - 1)
        ax.plot(*shown[k].T, **style, alpha=alpha, gid=f"arm-pose-{n}", zorder=2 + n / n_frames)
    ax.plot(*shown[:, -1].T, **tip_style, gid="tip-path", zorder=4)
    ax.plot(*shown[0, :1].T, "s", color="black", markersize=5, gid="root", zorder=5)
    if view.planar:
        # The padded extent as data limits, autoscaled: fixed limits with an equal aspect on "datalim" make
        # matplotlib log "Ignoring fixed y limits…" to stderr, in the middle of a command's output.
        ax.update_datalim(np.array([low[:2], high[:2]]))
        ax.margins(0.0)
        ax.autoscale_view()
        ax.set_aspect("equal", adjustable="datalim")  # the panel keeps its box; the longer axis takes the slack
        ax.set_ylabel(view.labels[1])  # the x label is the page's, below the panel
    else:
        ax.set_xlim(low[0], high[0])
        ax.set_ylim(low[1], high[1])
        ax.set_zlim(low[2], high[2])
        # equal scale: the box is as long as the data on each axis; zoomed out so that the z label, drawn beyond
        # the box's right, stays on the page
        ax.set_box_aspect(tuple(high - low), zoom=SPATIAL_ZOOM)
        for name, label in zip("xyz", view.labels):
            getattr(ax, f"set_{name}label")(label)
    for layer in layers:
        layer.draw(ax, view)
    return fig
