"""`RobotModel`: the constant model of a serial chain (Pinocchio's Model), and the two ways a task changes it
(joint data, a payload on the tip)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

if TYPE_CHECKING:
    pass


JointType = Literal["revolute", "continuous", "prismatic"]


PrimitiveKind = Literal["sphere", "capsule", "box"]


@dataclass(frozen=True, eq=False)
class MeshCollision:
    """A ``<collision>`` ``<mesh>`` as the URDF writes it: read only when a task needs the link's geometry
    (`trajplan.robot.meshes`)."""

    link: str
    filename: str  # as written: package://…, relative to the URDF, or absolute
    scale: tuple[float, ...] | None  # <mesh scale>, as yourdfpy read it (None: absent); checked when the mesh is read
    origin: np.ndarray  # (4, 4): the collision frame in the link's frame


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
    mesh_links: tuple[str, ...]  # links with a <collision> <mesh> (not primitives: `meshes` records them)
    uncovered_links: tuple[str, ...]  # links with no primitive: only meshes, or no <collision> at all
    # uncovered links with no <visual> and no mass either: frames (a tool flange, a TCP), not bodies
    frame_links: tuple[str, ...] = ()
    meshes: tuple[MeshCollision, ...] = ()  # every <collision> <mesh>, file order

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
    urdf_joints: tuple[str, ...] = ()  # every <joint> of the URDF, the chain's and the others (fingers, fixed ones)
    urdf_bytes: bytes = dataclasses.field(default=b"", repr=False)  # the URDF as read: a result stores it
    sha256: str = ""  # of the URDF's bytes as read: a result names the exact robot file it was computed with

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
    m, c, inertia_c = combine_rigid(
        [model.masses[-1], float(mass)], [model.coms[-1], payload_com], [model.inertias[-1], payload_inertia]
    )
    masses, coms, inertias = model.masses.copy(), model.coms.copy(), model.inertias.copy()
    masses[-1], coms[-1], inertias[-1] = m, c, inertia_c
    return dataclasses.replace(model, masses=masses, coms=coms, inertias=inertias)


def combine_rigid(masses: list, coms: list, inertias: list) -> tuple[float, np.ndarray, np.ndarray]:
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
