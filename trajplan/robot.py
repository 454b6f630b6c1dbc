"""URDF → `RobotModel`: the actuated chain from the root link to the tip link (method §6 of the README).

The chain and its bodies
------------------------
The URDF's kinematic tree is cut into rigid *bodies*: body 0 is the root link, body ``i`` is the child
link of the ``i``-th actuated joint (revolute, continuous or prismatic) on the way from the root to the
tip link, and every other link belongs to the body it hangs from, rigidly. That covers links behind
fixed joints and links behind *locked* joints: movable joints that are not on the root → tip path
(gripper fingers, mimic joints, side branches, anything after the tip link) are held at ``q = 0``.
Masses, centres of mass and inertias are combined exactly (parallel-axis theorem) and fixed transforms
are folded into the next actuated joint's origin.

The default tip link
--------------------
Without ``tip_link``, the chain is walked from the root: from the current body, the next joint is the
single actuated joint leaving it. The walk stops at a body that no actuated joint leaves, or that two
or more actuated joints leave which each end the tree (no actuated joint further down: the fingers of
a gripper, which are then locked). Any other branching is ambiguous and is an error that lists the
leaf links to choose from. The tip link is then the single leaf of the URDF tree inside the last body
(e.g. a tool or TCP frame behind fixed joints); when the last body holds several leaves, or none, it is
the child link of the last actuated joint.

What is checked, in order
-------------------------
The size (at most `MAX_URDF_BYTES`), a strict XML parse (no recovery), then on the raw XML what yourdfpy
would silently misread: every ``<link>`` and ``<joint>`` named, and no name used twice (yourdfpy keeps the
last); no repeated single element (a second ``<origin>``, ``<limit>`` or ``<inertial>`` is dropped by
yourdfpy); every ``xyz``/``rpy`` of an ``<origin>`` or ``<axis>`` exactly 3 finite numbers (yourdfpy
repeats a single one), every ``<limit>``, ``<dynamics>``, ``<mass>`` and ``<inertia>`` attribute one
finite number. Then yourdfpy reads and validates the same bytes, and the model's own checks follow
(a complete ``<inertial>``, the joint types, a tree, a non-zero axis, the limits).

Collision geometry
------------------
Each link's ``<collision>`` primitives become `RobotModel.collision`, posed in the frame of the body that
carries the link (the same poses as the merged inertias). A ``<box>`` stays a box and a ``<sphere>`` a sphere;
a ``<cylinder>`` becomes the capsule with the same axis segment and radius, which contains it (the capsule is
the cylinder plus two half-balls at its ends), so a distance kept from the capsule is kept from the cylinder.
A ``<mesh>`` is never loaded: it is skipped and its link recorded in `CollisionGeometry.mesh_links`. On the raw
XML, every ``<collision>`` has one ``<geometry>`` holding one of ``<box>``, ``<sphere>``, ``<cylinder>`` or
``<mesh>`` (yourdfpy reads the first and drops the rest), and every size is finite and > 0.

Limits beyond URDF: Drake's ``<limit drake:acceleration="…">`` (namespace ``http://drake.mit.edu``) and,
read the same way, ``drake:jerk`` give `RobotModel.acceleration` and `RobotModel.jerk`.
"""

from __future__ import annotations

import dataclasses
import io
import logging
import math
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from trajplan.errors import RobotError

if TYPE_CHECKING:
    import yourdfpy
    from lxml import etree

JointType = Literal["revolute", "continuous", "prismatic"]
PrimitiveKind = Literal["sphere", "capsule", "box"]

_LOGGER = logging.getLogger(__name__)
_ACTUATED = ("revolute", "continuous", "prismatic")
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
# Relative tolerance on principal moments for the realisability check: CAD exports and decimal tables
# round to ~1e-6 relative, so only a clear violation, not rounding at 1e-12, is worth a warning.
_INERTIA_RTOL = 1e-9
# An axis shorter than this is zero: URDF axes are unit vectors written with a few decimals.
_AXIS_MIN_NORM = 1e-9
# bytes (10 MB): the largest published robot URDFs are ~0.2 MB (example-robot-data's tiago_dual, pr2), while reading
# costs ~2 s and ~55 MB of memory per MB of URDF (measured: 9.9 MB of 35 730 links, 19 s and 0.55 GB), so a bigger
# file is a mistake (inlined data, a generator gone wrong) and is refused before it is parsed.
MAX_URDF_BYTES = 10_000_000
# Drake's URDF extensions (https://drake.mit.edu/doxygen_cxx/group__multibody__parsing.html):
# <limit drake:acceleration="…"> with xmlns:drake="http://drake.mit.edu"; drake:jerk is read the same way.
DRAKE_NAMESPACE = "http://drake.mit.edu"
# Attributes read as numbers: how many numbers each holds. Checked on the raw XML, since yourdfpy repeats a
# single number of a vector (xyz="0.4" becomes (0.4, 0.4, 0.4)) and passes on any count or nan.
_VECTOR_ATTRIBUTES = {"origin": ("xyz", "rpy"), "axis": ("xyz",)}
_SCALAR_ATTRIBUTES = {
    "limit": (
        "lower",
        "upper",
        "velocity",
        "effort",
        *(f"{{{DRAKE_NAMESPACE}}}{key}" for key in ("acceleration", "jerk")),
    ),
    "dynamics": ("friction", "damping"),
    "mass": ("value",),
    "inertia": _INERTIA_KEYS,
}
# Children that URDF allows once; yourdfpy reads the first and silently drops the others.
_SINGLE_CHILDREN = {
    "joint": ("parent", "child", "origin", "axis", "limit", "dynamics", "mimic", "calibration", "safety_controller"),
    "link": ("inertial",),
    "inertial": ("origin", "mass", "inertia"),
    "visual": ("origin",),
    "collision": ("origin", "geometry"),
}
# Size attributes of URDF's collision primitives, and how many numbers each holds (all finite and > 0).
_PRIMITIVE_SIZES = {"box": (("size", 3),), "sphere": (("radius", 1),), "cylinder": (("radius", 1), ("length", 1))}
# Characters of a bad value shown in an error message: enough to recognise it, never a whole file.
_SHOWN_CHARS = 80


class InertiaWarning(UserWarning):
    """A link's inertia is not physically realisable (not positive semi-definite, or triangle inequality broken)."""


@dataclass(frozen=True, eq=False)
class CollisionGeometry:
    """The collision primitives of a robot, each fixed in the frame of the body that carries it.

    Primitive ``k`` is of ``kind[k]``, placed at ``pose[k]`` in body ``body[k]``'s frame (0: the root link;
    ``i`` ≥ 1: body ``i``, the child of actuated joint ``i``, whose pose is ``dynamics.link_poses(...)[..., i - 1]``),
    with ``size[k]``:

    - ``"box"``: (x, y, z) edge lengths in m, centred on the pose's origin, edges along its axes;
    - ``"sphere"``: (r, 0, 0), centred on the pose's origin;
    - ``"capsule"``: (r, length, 0), the points within r of the segment from −length/2 to +length/2 along the
      pose's z axis. URDF cylinders are read as these capsules, which contain them (module docstring).

    Per link of the URDF (file order) it also records the link's body and its frame's pose in that body, so
    that geometry given in a link's frame can be placed on its body. Arrays are read-only.
    """

    body: np.ndarray  # (n_primitives,) int, 0 = root, i = body i
    kind: tuple[PrimitiveKind, ...]  # (n_primitives,)
    pose: np.ndarray  # (n_primitives, 4, 4): primitive frame in its body's frame, m
    size: np.ndarray  # (n_primitives, 3) m, see above
    link: tuple[str, ...]  # (n_primitives,): the URDF link it was read from
    link_names: tuple[str, ...]  # every link of the URDF, file order
    link_bodies: np.ndarray  # (n_links,) int: the body that carries each link
    link_frames: np.ndarray  # (n_links, 4, 4): each link's frame in its body's frame
    mesh_links: tuple[str, ...]  # links with a <collision> <mesh> (skipped, never loaded)
    uncovered_links: tuple[str, ...]  # links with no primitive: only meshes, or no <collision> at all
    # uncovered links with no <visual> and no mass either: frames (a tool flange, a TCP), not bodies
    frame_links: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name, dtype in (
            ("body", int),
            ("pose", float),
            ("size", float),
            ("link_bodies", int),
            ("link_frames", float),
        ):
            frozen = np.array(getattr(self, name), dtype=dtype)  # a copy: the caller's array stays the caller's
            frozen.setflags(write=False)
            object.__setattr__(self, name, frozen)

    @property
    def n_primitives(self) -> int:
        return len(self.kind)


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A constant model of a serial chain, like Pinocchio's Model: functions take it as first argument.

    Body ``i`` is the child link of actuated joint ``i`` with every link rigidly attached to it
    (fixed joints, locked side branches) merged in; its frame is that link's frame. Body 0 of the
    recursion is the root link (fixed base). Arrays are read-only: the constructor stores read-only
    float copies, so ``dataclasses.replace`` keeps that guarantee.
    """

    name: str  # the URDF's <robot name>
    path: Path  # the URDF file it was read from
    root_link: str
    tip_link: str
    joint_names: tuple[str, ...]  # actuated joints, base to tip
    joint_types: tuple[JointType, ...]
    link_names: tuple[str, ...]  # child link of each actuated joint
    origins: np.ndarray  # (n_dof, 4, 4): pose of joint i's frame in body i-1's frame (fixed joints folded in)
    axes: np.ndarray  # (n_dof, 3): unit joint axis in joint i's frame
    masses: np.ndarray  # (n_dof,) kg, body i
    coms: np.ndarray  # (n_dof, 3) m, centre of mass of body i in its frame
    inertias: np.ndarray  # (n_dof, 3, 3) kg·m², body i about its centre of mass, in its frame's axes
    lower: np.ndarray  # (n_dof,) rad or m; -inf when the joint has no lower limit
    upper: np.ndarray  # (n_dof,) rad or m; +inf when none
    velocity: np.ndarray  # (n_dof,) rad/s or m/s; +inf when none (or a placeholder 0)
    acceleration: np.ndarray  # (n_dof,) rad/s² or m/s², <limit drake:acceleration>; +inf when absent
    jerk: np.ndarray  # (n_dof,) rad/s³ or m/s³, <limit drake:jerk>; +inf when absent
    effort: np.ndarray  # (n_dof,) N·m or N; +inf when none (or a placeholder 0)
    coulomb: np.ndarray  # (n_dof,) N·m or N, <dynamics friction>
    viscous: np.ndarray  # (n_dof,) N·m·s/rad or N·s/m, <dynamics damping>
    armature: np.ndarray  # (n_dof,) kg·m² or kg, reflected rotor inertia (0 from a URDF)
    tip_offset: np.ndarray  # (4, 4): pose of the tip link's frame in the last body's frame
    massless_links: tuple[str, ...]  # links of bodies 1..n without <inertial> (massless, as URDF defines)
    unset_limits: tuple[str, ...]  # placeholder or absent limits, e.g. "joint 'j1' <limit velocity=\"0\">"
    collision: CollisionGeometry  # the <collision> primitives, in body frames

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, np.ndarray):
                frozen = np.array(value, dtype=float)  # a copy: the caller's array stays the caller's
                frozen.setflags(write=False)
                object.__setattr__(self, field.name, frozen)

    @property
    def n_dof(self) -> int:
        return len(self.joint_names)


_JOINT_FIELDS = ("lower", "upper", "velocity", "acceleration", "jerk", "effort", "coulomb", "viscous", "armature")


def replace_joint_data(model: RobotModel, **fields: np.ndarray) -> RobotModel:
    """Return a copy of ``model`` with per-joint arrays replaced (limits, friction, armature).

    Parameters
    ----------
    model : RobotModel
    **fields : array_like, shape (n_dof,)
        Any of ``lower, upper, velocity, acceleration, jerk, effort, coulomb, viscous, armature`` in SI units.

    Raises
    ------
    ValueError
        On an unknown field or a wrong shape: a programming error, since the task layer validates
        user input before calling this.
    """
    arrays = {}
    for key, value in fields.items():
        if key not in _JOINT_FIELDS:
            raise ValueError(f"replace_joint_data: expected one of {_JOINT_FIELDS}, got {key!r}")
        array = np.asarray(value, dtype=float)
        if array.shape != (model.n_dof,):
            raise ValueError(f"replace_joint_data: {key}: expected shape ({model.n_dof},), got {array.shape}")
        arrays[key] = array
    return dataclasses.replace(model, **arrays)


def attach_payload(model: RobotModel, mass: float, com: np.ndarray, inertia: np.ndarray) -> RobotModel:
    """Return a copy of ``model`` with a rigid payload merged exactly into the last body.

    Parameters
    ----------
    model : RobotModel
    mass : float
        kg, ≥ 0.
    com : array_like, shape (3,)
        m, the payload's centre of mass in the tip link's frame.
    inertia : array_like, shape (3, 3)
        kg·m², about the payload's centre of mass, in the tip link's axes.

    Notes
    -----
    Masses add; the centre of mass is the mass-weighted mean; inertias are shifted to the common
    centre of mass by the parallel-axis theorem (method §6 of the README).
    """
    rotation, offset = model.tip_offset[:3, :3], model.tip_offset[:3, 3]
    payload_com = rotation @ np.asarray(com, dtype=float).reshape(3) + offset
    payload_inertia = rotation @ np.asarray(inertia, dtype=float).reshape(3, 3) @ rotation.T
    m, c, inertia_c = _combine(
        [model.masses[-1], float(mass)], [model.coms[-1], payload_com], [model.inertias[-1], payload_inertia]
    )
    masses, coms, inertias = model.masses.copy(), model.coms.copy(), model.inertias.copy()
    masses[-1], coms[-1], inertias[-1] = m, c, inertia_c
    return dataclasses.replace(model, masses=masses, coms=coms, inertias=inertias)


def load_robot(urdf_path: Path | str, tip_link: str | None = None) -> RobotModel:
    """Read a URDF into the `RobotModel` of its actuated chain from the root link to ``tip_link``.

    Meshes are never loaded: a URDF whose meshes are missing loads. See the module docstring for how
    bodies are merged, how the default tip link is chosen and what is checked.

    Parameters
    ----------
    urdf_path : Path or str
    tip_link : str, optional
        The chain's last link; everything beyond it is locked at q = 0 and merged into the last body.

    Returns
    -------
    RobotModel

    Raises
    ------
    RobotError
        A missing file or one above `MAX_URDF_BYTES`, malformed XML, two links or two joints of one name, a
        repeated single element (two ``<origin>`` in a joint), a vector that is not 3 finite numbers or a
        number that is not one finite number (origins, axes, limits, dynamics, masses, inertias), a
        ``<collision>`` without exactly one ``<geometry>`` shape or with a size that is not finite and > 0, a
        URDF that yourdfpy rejects, an incomplete ``<inertial>``, an unsupported joint type, a bad tree, an
        unknown or ambiguous tip link, a zero axis, or bad limits or friction. The message names the file,
        the element and the attribute.

    Warns
    -----
    InertiaWarning
        For each link whose inertia is not physically realisable (never an error: CAD exports have
        them, and so do published parameter tables).
    """
    path = Path(urdf_path)
    urdf, raw_links, raw_joints = _read(path)
    joints = {joint.name: joint for joint in urdf.robot.joints}
    links = {link.name: link for link in urdf.robot.links}
    _check_inertials(path, raw_links)
    for joint in joints.values():
        if joint.type not in (*_ACTUATED, "fixed"):
            raise RobotError(
                path,
                f"joint '{joint.name}' type",
                "revolute, continuous, prismatic or fixed (not supported)",
                joint.type,
            )
        if joint.type in _ACTUATED:
            _axis(path, joint)
    root, parent_joint, children = _tree(path, links, joints)
    if tip_link is None:
        tip_link = _default_tip(path, root, links, children)
    elif tip_link not in links:
        raise RobotError(path, "tip_link", f"a link of the URDF ({', '.join(sorted(links))})", tip_link)

    chain = _path_joints(tip_link, parent_joint)
    chain = [joint for joint in chain if joint.type in _ACTUATED]
    if not chain:
        raise RobotError(path, "tip_link", "a link reached from the root through an actuated joint", tip_link)
    for joint in chain:
        if joint.mimic is not None:
            raise RobotError(
                path, f"joint '{joint.name}' <mimic>", "no mimic joint on the root → tip chain", joint.mimic.joint
            )

    owner, pose = _bodies(root, children, {joint.name: i for i, joint in enumerate(chain)})
    n_dof = len(chain)
    origins = np.empty((n_dof, 4, 4))
    for i, joint in enumerate(chain):
        # body i-1 → joint parent link (fixed or locked joints) → joint frame
        origins[i] = pose[joint.parent] @ _origin(joint.origin)
    masses, coms, inertias, massless = _body_inertias(path, n_dof, links, owner, pose)
    lower, upper, velocity, effort, coulomb, viscous, unset = _joint_data(path, chain)
    acceleration, jerk = _drake_limits(path, [raw_joints[joint.name] for joint in chain])
    return RobotModel(
        name=urdf.robot.name,
        path=path,
        root_link=root,
        tip_link=tip_link,
        joint_names=tuple(joint.name for joint in chain),
        joint_types=tuple(joint.type for joint in chain),
        link_names=tuple(joint.child for joint in chain),
        origins=origins,
        axes=np.array([_axis(path, joint) for joint in chain]),
        masses=masses,
        coms=coms,
        inertias=inertias,
        lower=lower,
        upper=upper,
        velocity=velocity,
        acceleration=acceleration,
        jerk=jerk,
        effort=effort,
        coulomb=coulomb,
        viscous=viscous,
        armature=np.zeros(n_dof),
        tip_offset=pose[tip_link],
        massless_links=massless,
        unset_limits=unset,
        collision=_collision_geometry(links, owner, pose),
    )


def _read(path: Path) -> tuple[yourdfpy.URDF, list[etree._Element], dict[str, etree._Element]]:
    """Read a bounded file, parse it strictly (no recovery), check what yourdfpy would misread, then let it read
    and validate the same bytes; return it, the raw <link>s and the raw <joint>s by name.
    """
    # Imported here, not at the top: yourdfpy brings trimesh and scipy.spatial (~1 s), which modules that only
    # use a RobotModel (dynamics, the solver, the plots of a stored result) never need.
    import yourdfpy
    from lxml import etree

    if not path.is_file():
        raise RobotError(path, "file", "an existing URDF file", str(path))
    too_big = f"a URDF of at most {MAX_URDF_BYTES} bytes (10 MB)"
    size = path.stat().st_size
    if size > MAX_URDF_BYTES:
        raise RobotError(path, "file", too_big, f"{size} bytes")
    with path.open("rb") as file:
        data = file.read(MAX_URDF_BYTES + 1)  # bounded even if the file has grown since stat()
    if len(data) > MAX_URDF_BYTES:
        raise RobotError(path, "file", too_big, f"more than {MAX_URDF_BYTES} bytes")
    try:
        root = etree.fromstring(data, etree.XMLParser(recover=False, remove_comments=True), base_url=str(path))
    except etree.XMLSyntaxError as err:
        raise RobotError(path, f"line {err.lineno}", "well-formed XML", err.msg) from err
    if root.tag != "robot":
        raise RobotError(path, f"line {root.sourceline}", "a <robot> root element", f"<{root.tag}>")
    raw_links, raw_joints = root.findall("link"), root.findall("joint")
    for tag, elements in (("link", raw_links), ("joint", raw_joints)):
        _check_names(path, tag, elements)
    for element in (*raw_links, *raw_joints):
        _check_numbers(path, _place(element), element)
    for element in raw_links:
        _check_collisions(path, element)
    try:
        # The bytes already checked, not the file again: what yourdfpy reads is what was validated.
        urdf = yourdfpy.URDF.load(
            io.BytesIO(data),
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except (AttributeError, KeyError, ValueError, TypeError) as err:
        # yourdfpy reads attributes without checking them: a <joint> without <parent> is an
        # AttributeError, a non-number a ValueError.
        raise RobotError(path, "<robot>", "a URDF that yourdfpy can read", f"{type(err).__name__}: {err}") from err
    if not urdf.validate():
        messages = "; ".join(error.msg for error in urdf.errors)
        raise RobotError(path, _invalid_place(urdf), "a valid URDF", messages)
    return urdf, raw_links, {element.get("name"): element for element in raw_joints}


def _shown(text: str) -> str:
    """``text`` cut to `_SHOWN_CHARS` characters for an error message."""
    return text if len(text) <= _SHOWN_CHARS else f"{text[:_SHOWN_CHARS]}… ({len(text)} characters)"


def _place(element: etree._Element) -> str:
    """``joint 'j1'`` or ``link 'l1'``: how messages name a <joint> or <link>."""
    return f"{element.tag} '{element.get('name')}'"


def _check_names(path: Path, tag: str, elements: Iterable[etree._Element]) -> None:
    """Require every <link> (or <joint>) to have a name used by no other.

    yourdfpy keys its links and joints by name, so a second ``link2`` silently replaces the first.
    """
    first_line: dict[str, int] = {}
    for element in elements:
        name = element.get("name")
        if name is None:
            raise RobotError(path, f"line {element.sourceline} <{tag}>", "a name attribute", "none")
        if name in first_line:
            raise RobotError(
                path,
                f"line {element.sourceline} <{tag} name>",
                f"a {tag} name used once (also on line {first_line[name]})",
                _shown(name),
            )
        first_line[name] = element.sourceline


def _check_numbers(path: Path, place: str, element: etree._Element) -> None:
    """Require single children to be single and numeric attributes to be finite numbers of the right count.

    Walks ``element`` (a <link> or <joint>) and its descendants: every ``xyz``/``rpy`` of an <origin> or <axis>
    is 3 numbers, every attribute of `_SCALAR_ATTRIBUTES` 1; none is nan or ±inf (Python's float also reads
    "inf", "nan" and "1e999", which would become a limit removed or a model made of nan).
    """
    for child_tag in _SINGLE_CHILDREN.get(element.tag, ()):
        found = element.findall(child_tag)
        if len(found) > 1:
            raise RobotError(
                path, f"{place} <{child_tag}>", f"at most one <{child_tag}> (line {found[1].sourceline})", len(found)
            )
    for child in element:
        if not isinstance(child.tag, str):  # processing instructions
            continue
        tag = child.tag
        for key in _VECTOR_ATTRIBUTES.get(tag, ()):
            _check_count(path, f"{place} <{tag} {key}>", child.get(key), 3)
        for key in _SCALAR_ATTRIBUTES.get(tag, ()):
            _check_count(path, f"{place} <{tag} {_attribute_name(key)}>", child.get(key), 1)
        if tag in ("inertial", "visual", "collision"):
            _check_numbers(path, f"{place} <{tag}>", child)


def _check_collisions(path: Path, element: etree._Element) -> None:
    """Require each <collision> of a <link> to hold one <geometry> with one known shape of valid sizes.

    yourdfpy reads only the first child of <geometry> (a second shape is dropped), repeats a single box size
    ("0.1" becomes a cube), and takes nan, inf or a negative radius; an empty <geometry> is an IndexError.
    """
    place = f"{_place(element)} <collision>"
    for collision in element.findall("collision"):
        line = f"(line {collision.sourceline})"
        geometry = collision.find("geometry")
        if geometry is None:
            raise RobotError(path, place, f"a <geometry> {line}", "none")
        shapes = [child for child in geometry if isinstance(child.tag, str)]
        expected = f"one of <box>, <sphere>, <cylinder>, <mesh> {line}"
        if len(shapes) != 1:
            raise RobotError(path, f"{place} <geometry>", expected, " ".join(f"<{s.tag}>" for s in shapes) or "none")
        shape = shapes[0]
        if shape.tag == "mesh":
            continue  # never loaded: its sizes do not matter
        if shape.tag not in _PRIMITIVE_SIZES:
            raise RobotError(path, f"{place} <geometry>", expected, f"<{shape.tag}>")
        for key, count in _PRIMITIVE_SIZES[shape.tag]:
            text = shape.get(key)
            numbers = [] if text is None else text.split()
            try:
                values = [float(token) for token in numbers]
            except ValueError:
                values = []
            if len(values) != count or not all(math.isfinite(x) and x > 0 for x in values):
                what = "a finite number > 0" if count == 1 else f"{count} finite numbers > 0"
                raise RobotError(
                    path, f"{place} <{shape.tag} {key}>", f"{what} {line}", "none" if text is None else _shown(text)
                )


def _attribute_name(key: str) -> str:
    """``{http://drake.mit.edu}acceleration`` → ``drake:acceleration``: as the URDF writes it."""
    return key.replace(f"{{{DRAKE_NAMESPACE}}}", "drake:")


def _check_count(path: Path, place: str, text: str | None, count: int) -> None:
    """Require ``text`` (when present) to be ``count`` finite numbers separated by white space."""
    if text is None:
        return
    try:
        numbers = [float(token) for token in text.split()]
    except ValueError:
        numbers = []
    if len(numbers) != count or not all(math.isfinite(x) for x in numbers):
        expected = "a finite number" if count == 1 else f"{count} finite numbers"
        raise RobotError(path, place, expected, _shown(text))


def _invalid_place(urdf: yourdfpy.URDF) -> str:
    """Name the first element that yourdfpy's validation rejected (its messages do not)."""
    for joint in urdf.robot.joints:
        limit = joint.limit
        if joint.type in ("revolute", "prismatic") and limit is None:
            return f"joint '{joint.name}' <limit>"
        if limit is not None:
            for key in ("lower", "upper", "effort", "velocity"):
                if getattr(limit, key) is None and (key in ("effort", "velocity") or joint.type != "continuous"):
                    return f"joint '{joint.name}' <limit {key}>"
        if not joint.parent or not joint.child or not joint.type:
            return f"joint '{joint.name}'"
    return "<robot>"


def _check_inertials(path: Path, raw_links: Iterable[etree._Element]) -> None:
    """Require every <inertial> present to be complete, reading the raw XML.

    yourdfpy silently turns a missing ``ixx`` into 1.0 and a missing mass into 0: never default a
    physical quantity.
    """
    for element in raw_links:
        inertial = element.find("inertial")
        if inertial is None:
            continue
        place = f"link '{element.get('name')}' <inertial>"
        expected = "<mass value> ≥ 0 and <inertia> with finite ixx, ixy, ixz, iyy, iyz, izz"
        mass = inertial.find("mass")
        inertia = inertial.find("inertia")
        if mass is None or mass.get("value") is None:
            raise RobotError(path, place, expected, "no <mass value>")
        if inertia is None:
            raise RobotError(path, place, expected, "no <inertia>")
        missing = [key for key in _INERTIA_KEYS if inertia.get(key) is None]
        if missing:
            raise RobotError(path, place, expected, f"<inertia> without {', '.join(missing)}")
        if float(mass.get("value")) < 0:  # a finite number: _check_numbers has read it
            raise RobotError(path, f"{place} mass", expected, mass.get("value"))


def _tree(path: Path, links: dict, joints: dict) -> tuple[str, dict, dict]:
    """Return the root link, each link's parent joint, and each link's child joints; check it is a tree."""
    parent_joint: dict[str, object] = {}
    children: dict[str, list] = {name: [] for name in links}
    for joint in joints.values():
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in links:
                raise RobotError(path, f"joint '{joint.name}' <{role} link>", "a link of the URDF", link)
        if joint.child in parent_joint:
            raise RobotError(
                path, f"joint '{joint.name}' <child link>", "a link with a single parent joint", joint.child
            )
        parent_joint[joint.child] = joint
        children[joint.parent].append(joint)
    roots = [name for name in links if name not in parent_joint]
    if len(roots) != 1:
        raise RobotError(path, "<robot>", "a tree with a single root link", roots)
    reached, stack = set(), [roots[0]]
    while stack:
        link = stack.pop()
        reached.add(link)
        stack.extend(joint.child for joint in children[link])
    if len(reached) != len(links):
        raise RobotError(path, "<robot>", "a tree without cycles", sorted(set(links) - reached))
    return roots[0], parent_joint, children


def _rigid_group(link: str, children: dict) -> list[str]:
    """The links reached from ``link`` through fixed joints only (``link`` first)."""
    group, stack = [], [link]
    while stack:
        current = stack.pop()
        group.append(current)
        stack.extend(joint.child for joint in children[current] if joint.type == "fixed")
    return group


def _subtree(link: str, children: dict) -> tuple[list[str], bool]:
    """The leaf links below ``link`` (itself included), and whether any actuated joint lies below it."""
    leaves, actuated, stack = [], False, [link]
    while stack:
        current = stack.pop()
        actuated = actuated or any(joint.type in _ACTUATED for joint in children[current])
        if not children[current]:
            leaves.append(current)
        stack.extend(joint.child for joint in children[current])
    return leaves, actuated


def _default_tip(path: Path, root: str, links: dict, children: dict) -> str:
    """Walk the unique actuated chain from the root (module docstring: "The default tip link")."""
    current, last_joint_child = root, None
    while True:
        group = _rigid_group(current, children)
        leaving = [joint for link in group for joint in children[link] if joint.type in _ACTUATED]
        if len(leaving) == 1:
            current = last_joint_child = leaving[0].child
            continue
        below = [_subtree(joint.child, children) for joint in leaving]
        if len(leaving) > 1 and any(actuated for _, actuated in below):
            candidates = sorted(leaf for leaves, _ in below for leaf in leaves)
            raise RobotError(
                path,
                "tip_link",
                f"a single chain end from link '{current}' (set tip_link to one of {', '.join(candidates)})",
                candidates,
            )
        break
    if last_joint_child is None:
        raise RobotError(path, "<robot>", "at least one revolute, continuous or prismatic joint", "none")
    group_leaves = [link for link in group if not children[link]]
    return group_leaves[0] if len(group_leaves) == 1 else last_joint_child


def _path_joints(tip: str, parent_joint: dict) -> list:
    """The joints from the root down to ``tip``, root first."""
    chain, link = [], tip
    while link in parent_joint:
        joint = parent_joint[link]
        chain.append(joint)
        link = joint.parent
    return chain[::-1]


def _origin(matrix: np.ndarray | None) -> np.ndarray:
    return np.eye(4) if matrix is None else np.asarray(matrix, dtype=float)


def _bodies(root: str, children: dict, chain_index: dict[str, int]) -> tuple[dict[str, int], dict[str, np.ndarray]]:
    """Assign every link to its body (0 = root, i + 1 = child of chain joint i) and give its pose in that body.

    Joints off the chain are locked at q = 0, where a joint's motion is the identity, so a link's
    pose in its body is the product of the joint origins on the way.
    """
    owner, pose, stack = {root: 0}, {root: np.eye(4)}, [root]
    while stack:
        link = stack.pop()
        for joint in children[link]:
            if joint.name in chain_index:
                owner[joint.child], pose[joint.child] = chain_index[joint.name] + 1, np.eye(4)
            else:
                owner[joint.child], pose[joint.child] = owner[link], pose[link] @ _origin(joint.origin)
            stack.append(joint.child)
    return owner, pose


def _combine(masses: list, coms: list, inertias: list) -> tuple[float, np.ndarray, np.ndarray]:
    """Merge rigid parts given in one frame: total mass, common centre of mass, inertia about it.

    Parallel-axis theorem: ``I = Σ I_k + m_k (|d_k|² 1 − d_k d_kᵀ)``, ``d_k = c_k − c``.
    """
    m = np.asarray(masses, dtype=float)
    c_k = np.asarray(coms, dtype=float).reshape(-1, 3)
    total = float(m.sum())
    # A massless body has no centre of mass; the origin keeps every later formula finite.
    com = (m @ c_k) / total if total > 0 else np.zeros(3)
    d = c_k - com
    shift = m[:, None, None] * (np.einsum("kj,kj->k", d, d)[:, None, None] * np.eye(3) - d[:, :, None] * d[:, None, :])
    return total, com, np.asarray(inertias, dtype=float).reshape(-1, 3, 3).sum(axis=0) + shift.sum(axis=0)


def _body_inertias(
    path: Path, n_dof: int, links: dict, owner: dict[str, int], pose: dict[str, np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]:
    """Mass, centre of mass and inertia about it of bodies 1..n, in body frames; warn on unrealisable links."""
    parts: list[list[tuple[float, np.ndarray, np.ndarray]]] = [[] for _ in range(n_dof + 1)]
    massless = []
    for name, link in links.items():
        body = owner[name]
        if link.inertial is None:
            if body > 0:
                massless.append(name)
            continue
        frame = pose[name] @ _origin(link.inertial.origin)  # body ← link ← inertial frame
        rotation = frame[:3, :3]
        inertia = np.asarray(link.inertial.inertia, dtype=float)
        _warn_unrealisable(path, name, inertia)
        parts[body].append((float(link.inertial.mass), frame[:3, 3], rotation @ inertia @ rotation.T))
    masses, coms, inertias = np.zeros(n_dof), np.zeros((n_dof, 3)), np.zeros((n_dof, 3, 3))
    for i in range(n_dof):
        if parts[i + 1]:
            masses[i], coms[i], inertias[i] = _combine(*zip(*parts[i + 1], strict=True))
    return masses, coms, inertias, tuple(massless)


def _collision_geometry(links: dict, owner: dict[str, int], pose: dict[str, np.ndarray]) -> CollisionGeometry:
    """Collect every link's collision primitives in its body's frame; cylinders become capsules that contain them.

    The sizes were checked on the raw XML (`_check_collisions`): one finite number > 0 each.
    """
    body, kind, poses, size, link_of, meshes, uncovered, frames = [], [], [], [], [], [], [], []
    for name, link in links.items():
        n_found = 0
        for collision in link.collisions:
            geometry = collision.geometry
            if geometry.mesh is not None:
                meshes.append(name)
                continue
            if geometry.box is not None:
                kind.append("box")
                size.append(np.asarray(geometry.box.size, dtype=float))
            elif geometry.sphere is not None:
                kind.append("sphere")
                size.append([geometry.sphere.radius, 0.0, 0.0])
            else:
                # URDF's cylinder is centred on its origin with its axis along z: the capsule of the same
                # segment and radius contains it.
                kind.append("capsule")
                size.append([geometry.cylinder.radius, geometry.cylinder.length, 0.0])
            body.append(owner[name])
            poses.append(pose[name] @ _origin(collision.origin))  # body ← link ← collision frame
            link_of.append(name)
            n_found += 1
        if n_found == 0:
            uncovered.append(name)
            massless = link.inertial is None or link.inertial.mass is None or float(link.inertial.mass) == 0.0
            if (
                not link.collisions and not link.visuals and massless
            ):  # a flange, a TCP: vendors give some a 0 kg inertial
                frames.append(name)
    return CollisionGeometry(
        body=np.array(body, dtype=int),
        kind=tuple(kind),
        pose=np.array(poses, dtype=float).reshape(-1, 4, 4),
        size=np.array(size, dtype=float).reshape(-1, 3),
        link=tuple(link_of),
        link_names=tuple(links),
        link_bodies=np.array([owner[name] for name in links], dtype=int),
        link_frames=np.array([pose[name] for name in links], dtype=float).reshape(-1, 4, 4),
        mesh_links=tuple(dict.fromkeys(meshes)),
        uncovered_links=tuple(uncovered),
        frame_links=tuple(frames),
    )


def _warn_unrealisable(path: Path, link: str, inertia: np.ndarray) -> None:
    """Warn when principal moments are negative or break the triangle inequality λ1 + λ2 ≥ λ3."""
    moments = np.linalg.eigvalsh(inertia)  # ascending
    tol = _INERTIA_RTOL * float(np.abs(moments).max())
    problems = []
    if moments[0] < -tol:
        problems.append("not positive semi-definite")
    if moments[0] + moments[1] < moments[2] - tol:
        problems.append("triangle inequality broken")
    if problems:
        warnings.warn(
            f"{path}: link '{link}' <inertial>: inertia not physically realisable "
            f"({' and '.join(problems)}; principal moments {np.array2string(moments, precision=6)} kg·m²)",
            InertiaWarning,
            stacklevel=4,
        )


def _axis(path: Path, joint: object) -> np.ndarray:
    axis = np.asarray(joint.axis, dtype=float)
    norm = float(np.linalg.norm(axis))
    if not (np.all(np.isfinite(axis)) and norm > _AXIS_MIN_NORM):
        raise RobotError(path, f"joint '{joint.name}' <axis>", "a non-zero axis xyz", " ".join(map(str, axis)))
    return axis / norm


def _joint_data(path: Path, chain: list) -> tuple[np.ndarray, ...]:
    """Limits and friction of the chain joints, +inf where a limit is absent or URDF's placeholder 0."""
    n_dof = len(chain)
    lower, upper = np.full(n_dof, -np.inf), np.full(n_dof, np.inf)
    velocity, effort = np.full(n_dof, np.inf), np.full(n_dof, np.inf)
    coulomb, viscous = np.zeros(n_dof), np.zeros(n_dof)
    unset = []
    for i, joint in enumerate(chain):
        limit = joint.limit
        if joint.type != "continuous":  # a continuous joint has no position limits, whatever is written
            lower[i], upper[i] = limit.lower, limit.upper
            if not lower[i] <= upper[i]:
                raise RobotError(
                    path, f"joint '{joint.name}' <limit lower upper>", "lower ≤ upper", (limit.lower, limit.upper)
                )
        for key, out in (("velocity", velocity), ("effort", effort)):
            value = None if limit is None else getattr(limit, key)
            if value is None:
                unset.append(f"joint '{joint.name}' <limit {key}> absent")
            elif value == 0:
                unset.append(f"joint '{joint.name}' <limit {key}=\"0\">")
            elif value > 0:
                out[i] = value
            else:
                raise RobotError(path, f"joint '{joint.name}' <limit {key}>", "a number ≥ 0 (0: not set)", value)
        dynamics = joint.dynamics
        for key, out in (("friction", coulomb), ("damping", viscous)):
            text = None if dynamics is None else getattr(dynamics, key)
            if text is None:
                continue
            out[i] = float(text)  # a finite number: _check_numbers has read it
            if not out[i] >= 0:
                raise RobotError(path, f"joint '{joint.name}' <dynamics {key}>", "a number ≥ 0", text)
    # Reported, not warned: `trajplan check` lists them, and the thesis arms write velocity="0" on purpose.
    for entry in unset:
        _LOGGER.info("%s: %s: not a limit, stored as +inf", path, entry)
    return lower, upper, velocity, effort, coulomb, viscous, tuple(unset)


def _drake_limits(path: Path, raw_chain: list[etree._Element]) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration and jerk limits of the chain joints from ``<limit drake:acceleration drake:jerk>``, +inf if absent.

    Drake reads ``drake:acceleration`` as a bound ±value in rad/s² (m/s² for prismatic joints); ``drake:jerk``
    is read alike, in rad/s³ or m/s³. URDF itself has neither. Unlike URDF's ``velocity="0"``, no convention makes
    0 a placeholder, and a zero bound forbids all motion: it is an error.
    """
    acceleration, jerk = np.full(len(raw_chain), np.inf), np.full(len(raw_chain), np.inf)
    for i, element in enumerate(raw_chain):
        limit = element.find("limit")
        if limit is None:
            continue
        for key, out in (("acceleration", acceleration), ("jerk", jerk)):
            text = limit.get(f"{{{DRAKE_NAMESPACE}}}{key}")
            if text is None:
                continue
            out[i] = float(text)  # a finite number: _check_numbers has read it
            if not out[i] > 0:
                raise RobotError(path, f"{_place(element)} <limit drake:{key}>", "a number > 0", text)
    return acceleration, jerk
