"""The strict URDF reader: bounded bytes, XML without recovery, the checks yourdfpy would misread, then the chain
(`load_robot`)."""

from __future__ import annotations

import io
import logging
import math
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from trajplan.errors import RobotError
from trajplan.files import read_bounded
from trajplan.robot.chain import (
    ACTUATED,
    body_inertias,
    chain_bodies,
    collision_geometry,
    default_tip,
    joint_axis,
    joint_data,
    link_tree,
    origin_matrix,
    path_joints,
)

if TYPE_CHECKING:
    import yourdfpy
    from lxml import etree
import hashlib

from trajplan.robot.model import RobotModel

_LOGGER = logging.getLogger(__name__)


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


# bytes (10 MB): the largest published robot URDFs are ~0.2 MB (example-robot-data's tiago_dual, pr2), while reading
# costs ~2 s and ~55 MB of memory per MB of URDF (measured: 9.9 MB of 35 730 links, 19 s and 0.55 GB), so a bigger
# file is a mistake (inlined data, a generator gone wrong) and is refused before it is parsed.
MAX_URDF_BYTES = 10_000_000


# kg and kg·m²: a link beyond them (a 1e308 typo) is no arm's, and its torques overflow to inf and nan in the solve.
MAX_MASS = 1e6
MAX_INERTIA = 1e6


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
    urdf, raw_links, raw_joints, data = _read(path)
    joints = {joint.name: joint for joint in urdf.robot.joints}
    links = {link.name: link for link in urdf.robot.links}
    _check_inertials(path, raw_links)
    for joint in joints.values():
        if joint.type not in (*ACTUATED, "fixed"):
            raise RobotError(
                path,
                f"joint '{joint.name}' type",
                "revolute, continuous, prismatic or fixed (not supported)",
                joint.type,
            )
        if joint.type in ACTUATED:
            joint_axis(path, joint)
    root, parent_joint, children = link_tree(path, links, joints)
    if tip_link is None:
        tip_link = default_tip(path, root, links, children)
    elif tip_link not in links:
        raise RobotError(path, "tip_link", f"a link of the URDF ({', '.join(sorted(links))})", tip_link)

    chain = path_joints(tip_link, parent_joint)
    chain = [joint for joint in chain if joint.type in ACTUATED]
    if not chain:
        raise RobotError(path, "tip_link", "a link reached from the root through an actuated joint", tip_link)
    for joint in chain:
        if joint.mimic is not None:
            raise RobotError(
                path, f"joint '{joint.name}' <mimic>", "no mimic joint on the root → tip chain", joint.mimic.joint
            )

    owner, pose = chain_bodies(root, children, {joint.name: i for i, joint in enumerate(chain)})
    n_dof = len(chain)
    origins = np.empty((n_dof, 4, 4))
    for i, joint in enumerate(chain):
        # body i-1 → joint parent link (fixed or locked joints) → joint frame
        origins[i] = pose[joint.parent] @ origin_matrix(joint.origin)
    masses, coms, inertias, massless = body_inertias(path, n_dof, links, owner, pose)
    lower, upper, velocity, effort, coulomb, viscous, unset = joint_data(path, chain)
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
        axes=np.array([joint_axis(path, joint) for joint in chain]),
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
        collision=collision_geometry(links, owner, pose),
        urdf_joints=tuple(joints),
        urdf_bytes=data,
        sha256=hashlib.sha256(data).hexdigest(),
    )


def _read(path: Path) -> tuple[yourdfpy.URDF, list[etree._Element], dict[str, etree._Element], bytes]:
    """Read a bounded file, parse it strictly (no recovery), check what yourdfpy would misread, then let it read
    and validate the same bytes; return it, the raw <link>s and the raw <joint>s by name.
    """
    # Imported here, not at the top: yourdfpy brings trimesh and scipy.spatial (~1 s), which modules that only
    # use a RobotModel (dynamics, the solver, the plots of a stored result) never need.
    import yourdfpy
    from lxml import etree

    data = read_bounded(path, "URDF file", RobotError, MAX_URDF_BYTES)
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
    return urdf, raw_links, {element.get("name"): element for element in raw_joints}, data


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
        if not 0 <= float(mass.get("value")) <= MAX_MASS:  # a finite number: _check_numbers has read it
            raise RobotError(path, f"{place} <mass value>", f"a mass from 0 to {MAX_MASS:g} kg", mass.get("value"))
        for key in _INERTIA_KEYS:
            # A negative moment stays a warning (`trajplan.robot.chain`): the thesis's own PUMA data has one.
            if not abs(float(inertia.get(key))) <= MAX_INERTIA:
                bound = f"within ±{MAX_INERTIA:g} kg·m²"
                raise RobotError(path, f"{place} <inertia {key}>", f"an inertia {bound}", inertia.get(key))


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
