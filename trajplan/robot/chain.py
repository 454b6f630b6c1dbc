"""The URDF's tree → the actuated chain's bodies: fixed joints and locked branches merged, inertias combined,
collision primitives placed in body frames (README §6)."""

from __future__ import annotations

import logging
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from trajplan.errors import RobotError
from trajplan.robot.model import CollisionGeometry, MeshCollision, combine_rigid

ACTUATED = ("revolute", "continuous", "prismatic")
# Relative tolerance on principal moments for the realisability check: CAD exports and decimal tables
# round to ~1e-6 relative, so only a clear violation, not rounding at 1e-12, is worth a warning.
_INERTIA_RTOL = 1e-9
# An axis shorter than this is zero: URDF axes are unit vectors written with a few decimals.
_AXIS_MIN_NORM = 1e-9


_LOGGER = logging.getLogger(__name__)

if TYPE_CHECKING:
    pass


def link_tree(path: Path, links: dict, joints: dict) -> tuple[str, dict, dict]:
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
        actuated = actuated or any(joint.type in ACTUATED for joint in children[current])
        if not children[current]:
            leaves.append(current)
        stack.extend(joint.child for joint in children[current])
    return leaves, actuated


def default_tip(path: Path, root: str, links: dict, children: dict) -> str:
    """Walk the unique actuated chain from the root (module docstring: "The default tip link")."""
    current, last_joint_child = root, None
    while True:
        group = _rigid_group(current, children)
        leaving = [joint for link in group for joint in children[link] if joint.type in ACTUATED]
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


def path_joints(tip: str, parent_joint: dict) -> list:
    """The joints from the root down to ``tip``, root first."""
    chain, link = [], tip
    while link in parent_joint:
        joint = parent_joint[link]
        chain.append(joint)
        link = joint.parent
    return chain[::-1]


def origin_matrix(matrix: np.ndarray | None) -> np.ndarray:
    return np.eye(4) if matrix is None else np.asarray(matrix, dtype=float)


def chain_bodies(
    root: str, children: dict, chain_index: dict[str, int]
) -> tuple[dict[str, int], dict[str, np.ndarray]]:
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
                owner[joint.child], pose[joint.child] = owner[link], pose[link] @ origin_matrix(joint.origin)
            stack.append(joint.child)
    return owner, pose


def body_inertias(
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
        frame = pose[name] @ origin_matrix(link.inertial.origin)  # body ← link ← inertial frame
        rotation = frame[:3, :3]
        inertia = np.asarray(link.inertial.inertia, dtype=float)
        _warn_unrealisable(path, name, inertia)
        parts[body].append((float(link.inertial.mass), frame[:3, 3], rotation @ inertia @ rotation.T))
    masses, coms, inertias = np.zeros(n_dof), np.zeros((n_dof, 3)), np.zeros((n_dof, 3, 3))
    for i in range(n_dof):
        if parts[i + 1]:
            masses[i], coms[i], inertias[i] = combine_rigid(*zip(*parts[i + 1], strict=True))
    return masses, coms, inertias, tuple(massless)


def collision_geometry(links: dict, owner: dict[str, int], pose: dict[str, np.ndarray]) -> CollisionGeometry:
    """Collect every link's collision primitives in its body's frame; cylinders become capsules that contain them.

    The sizes were checked on the raw XML (`_check_collisions`): one finite number > 0 each.
    """
    body, kind, poses, size, link_of, meshes, uncovered, frames = [], [], [], [], [], [], [], []
    mesh_collisions = []
    for name, link in links.items():
        n_found = 0
        for collision in link.collisions:
            geometry = collision.geometry
            if geometry.mesh is not None:
                meshes.append(name)
                scale = geometry.mesh.scale
                mesh_collisions.append(
                    MeshCollision(
                        link=name,
                        filename=str(geometry.mesh.filename),
                        scale=None if scale is None else tuple(float(x) for x in np.atleast_1d(scale)),
                        origin=origin_matrix(collision.origin),
                    )
                )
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
            poses.append(pose[name] @ origin_matrix(collision.origin))  # body ← link ← collision frame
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
        meshes=tuple(mesh_collisions),
    )


def joint_axis(path: Path, joint: object) -> np.ndarray:
    axis = np.asarray(joint.axis, dtype=float)
    norm = float(np.linalg.norm(axis))
    if not (np.all(np.isfinite(axis)) and norm > _AXIS_MIN_NORM):
        raise RobotError(path, f"joint '{joint.name}' <axis>", "a non-zero axis xyz", " ".join(map(str, axis)))
    return axis / norm


def joint_data(path: Path, chain: list) -> tuple[np.ndarray, ...]:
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


class InertiaWarning(UserWarning):
    """A link's inertia is not physically realisable (not positive semi-definite, or triangle inequality broken)."""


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
