"""Batched inverse dynamics of a `RobotModel`: recursive Newton–Euler and friction terms (method §6 of the README).

``tau = M(q) qdd + C(q, qd) + G(q) + A∘qdd + Fs∘sign(qd) + Fv∘qd`` (Bendali 2012, eq. 3.19),
for any leading batch shape ``(..., n_dof)``.

How the recursion is made fast
------------------------------
Python loops run over joints only; each step is a handful of numpy calls over all states at once.
States are laid out as rows of ``(n_rows, B)`` arrays (``B`` states, each row contiguous), and:

- every body frame is re-expressed in an *aligned* frame whose z axis is the joint axis, so each
  joint's motion is ``Rot_z(q)`` or ``Trans_z(q)`` (six multiply-adds for a rotation, no 3×3 product);
- everything that is linear in the state is one constant matrix per joint, applied by a single BLAS
  product to the stack ``X = [ω, α, a, ω⊗ω]`` (15 rows: angular velocity, angular and linear
  acceleration of the frame origin, and the six quadratic monomials of ω, which make the centripetal
  terms ω×(ω×p) and the gyroscopic term ω×(Iω) linear too). One product gives both body i's
  Newton–Euler wrench and the parent-side kinematics of joint i+1;
- the backward pass is one constant 6×6 product per joint after the ``Rot_z(q)`` rotation;
- the products run by blocks of states, each below OpenBLAS's threading threshold (its threads
  made these thin products up to 30x slower on a loaded machine); that block loop is the one loop
  over states, a few iterations of one BLAS call each;
- `torque_terms` gives h and G of the torque bands from one recursion: shared cosines and sines, and
  one backward pass for both wrench sets.

Arrays of shape (..., n_dof) that are views of joint-major memory (as `trajplan.profile` returns)
are read without a copy, and results are returned the same way.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from trajplan.robot.model import RobotModel
from trajplan.terms import GRAVITY

# Largest m·n·k of one constant-matrix product (m×k matrix, n states). OpenBLAS runs a product on
# several threads above 4·65536 (its GEMM_MULTITHREAD_THRESHOLD times SMP_THRESHOLD_MIN); for these
# thin products (k ≤ 15) the threads cost far more than they save: on a loaded 2-core machine one
# threaded 15×15 product of 10,100 states took 11 ms, against 0.3 ms on one thread. Blocks this size
# also keep the operands in cache.
_SERIAL_PRODUCT = 4 * 65536

# Row layout of the forward stack X (and of its first 9 rows, Y, the parent-side kinematics):
# x components of (ω, α, a), then y, then z, so that Rot_z(q) acts on two contiguous blocks;
# then the monomials ωx², ωy², ωz², ωxωy, ωxωz, ωyωz.
_X_ORDER = [0, 3, 6, 1, 4, 7, 2, 5, 8, 9, 10, 11, 12, 13, 14]  # layout row -> natural index [ω, α, a, mono]
_W_ORDER = [0, 3, 1, 4, 2, 5]  # wrench layout rows fx, nx, fy, ny, fz, nz -> natural index [f, n]
_MONOMIALS = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]


@dataclass(frozen=True, eq=False)
class _Recursion:
    """Constants of the fast recursion derived once per model (aligned frames, layout matrices)."""

    prismatic: tuple[bool, ...]
    first: np.ndarray  # (9, 15): base stack -> parent-side kinematics of joint 0
    step: tuple[np.ndarray, ...]  # per body i: (15, 15), rows = wrench of body i (6) and Y of joint i+1 (9)
    back: tuple[np.ndarray, ...]  # per joint i >= 1: (6, 6), wrench in joint i's pre-joint frame -> body i-1
    first_gravity: np.ndarray  # (3, 3): base acceleration -> joint 0 pre-joint frame
    step_gravity: tuple[np.ndarray, ...]  # per body i: (9, 3) or (6, 3) for the last


# Derived constants of a model, keyed by the (immutable) model itself: a cache, not state, since a
# RobotModel never changes and a replaced copy is a new key. Weak keys let models be collected.
_RECURSIONS: weakref.WeakKeyDictionary[RobotModel, _Recursion] = weakref.WeakKeyDictionary()


def inverse_dynamics(
    model: RobotModel,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    gravity: tuple[float, float, float] = GRAVITY,
) -> np.ndarray:
    """Return joint torques of the full model: RNEA + armature∘qdd + coulomb∘sign(qd) + viscous∘qd.

    Parameters
    ----------
    model : RobotModel
    q, qd, qdd : array_like, shape (..., n_dof)
        Joint positions (rad or m), velocities and accelerations; broadcast together.
    gravity : (3,) float
        m/s², in the root link's frame.

    Returns
    -------
    tau : ndarray, shape (..., n_dof)
        N·m (revolute) or N (prismatic). Bendali 2012, eq. 3.19; method §1 of the README.
    """
    q, qd, qdd = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (q, qd, qdd)))
    return rigid_body_torques(model, q, qd, qdd, gravity) + friction_torques(model, qd)


def rigid_body_torques(
    model: RobotModel,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    gravity: tuple[float, float, float] = GRAVITY,
) -> np.ndarray:
    """Return ``M(q) qdd + C(q, qd) + G(q) + A∘qdd`` by recursive Newton–Euler (no friction).

    With ``gravity=(0, 0, 0)`` this is ``h = M(Q) Q'' + C(Q, Q') + A∘Q''`` of the torque bands
    (Bendali 2012, eqs. 3.9 and 3.21).

    Parameters
    ----------
    model : RobotModel
    q, qd, qdd : array_like, shape (..., n_dof)
    gravity : (3,) float, m/s² in the root frame.

    Returns
    -------
    ndarray, shape (..., n_dof), N·m or N.
    """
    shape, (q_rows, qd_rows, qdd_rows) = _rows(model, q, qd, qdd)
    rec = _recursion(model)
    cos, sin = np.cos(q_rows), np.sin(q_rows)
    wrench = np.empty((model.n_dof, 6, 1, q_rows.shape[1]))
    _forward(rec, q_rows, cos, sin, qd_rows, qdd_rows, np.asarray(gravity, dtype=float), wrench[:, :, 0])
    tau = _backward(rec, q_rows, cos, sin, wrench)[:, 0]
    tau += model.armature[:, None] * qdd_rows
    return tau.T.reshape(shape)


def friction_torques(model: RobotModel, qd: np.ndarray) -> np.ndarray:
    """Return ``coulomb∘sign(qd) + viscous∘qd``, shape (..., n_dof) (Bendali 2012, eq. 3.19)."""
    qd = np.asarray(qd, dtype=float)
    return model.coulomb * np.sign(qd) + model.viscous * qd


def gravity_torques(model: RobotModel, q: np.ndarray, gravity: tuple[float, float, float] = GRAVITY) -> np.ndarray:
    """Return ``G(q)``, the torques that hold the arm still, shape (..., n_dof).

    Same recursion as `rigid_body_torques` with ``qd = qdd = 0``, specialised: with no angular
    velocity or acceleration only the linear acceleration ``-g`` propagates.
    """
    shape, (q_rows,) = _rows(model, q)
    rec = _recursion(model)
    cos, sin = np.cos(q_rows), np.sin(q_rows)
    wrench = np.empty((model.n_dof, 6, 1, q_rows.shape[1]))
    _forward_gravity(rec, cos, sin, np.asarray(gravity, dtype=float), wrench[:, :, 0])
    return _backward(rec, q_rows, cos, sin, wrench)[:, 0].T.reshape(shape)


@dataclass(frozen=True, eq=False)
class TorqueTerms:
    """The two parts of the rigid-body torque that scale differently with the duration T (eq. 3.21)."""

    h: np.ndarray  # M(q) qdd + C(q, qd) + A∘qdd, no gravity; shape (..., n_dof), N·m or N
    G: np.ndarray  # G(q), gravity alone; shape (..., n_dof), N·m or N


def torque_terms(
    model: RobotModel,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    gravity: tuple[float, float, float] = GRAVITY,
) -> TorqueTerms:
    """Return ``h = M(q) qdd + C(q, qd) + A∘qdd`` and ``G(q)`` together (Bendali 2012, eqs. 3.9 and 3.21).

    The same numbers as ``rigid_body_torques(model, q, qd, qdd, gravity=(0, 0, 0))`` and
    ``gravity_torques(model, q, gravity)``, from one recursion: the joint cosines and sines are
    computed once, and both wrench sets go through one backward pass.

    Parameters
    ----------
    model : RobotModel
    q, qd, qdd : array_like, shape (..., n_dof)
        For the torque bands, the profile Q, Q', Q'' (h is then the torque at T = 1 s).
    gravity : (3,) float
        m/s², in the root link's frame.

    Returns
    -------
    TorqueTerms
    """
    shape, (q_rows, qd_rows, qdd_rows) = _rows(model, q, qd, qdd)
    rec = _recursion(model)
    cos, sin = np.cos(q_rows), np.sin(q_rows)
    wrench = np.empty((model.n_dof, 6, 2, q_rows.shape[1]))
    _forward(rec, q_rows, cos, sin, qd_rows, qdd_rows, np.zeros(3), wrench[:, :, 0])
    _forward_gravity(rec, cos, sin, np.asarray(gravity, dtype=float), wrench[:, :, 1])
    tau = _backward(rec, q_rows, cos, sin, wrench)
    h = tau[:, 0]
    h += model.armature[:, None] * qdd_rows
    return TorqueTerms(h=h.T.reshape(shape), G=tau[:, 1].T.reshape(shape))


def link_poses(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Return the pose of every body frame in the root link's frame.

    Parameters
    ----------
    model : RobotModel
    q : array_like, shape (..., n_dof)

    Returns
    -------
    ndarray, shape (..., n_dof, 4, 4)
        ``T_0i = Π_k origins_k · motion_k(q_k)``, with a revolute motion Rot(axis, q) written by
        Rodrigues' formula ``1 + sin q K + (1 − cos q) K²`` and a prismatic one Trans(axis q).
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (model.n_dof,):
        raise ValueError(f"link_poses: expected shape (..., {model.n_dof}), got {q.shape}")
    flat = q.reshape(-1, model.n_dof)
    poses = np.empty((flat.shape[0], model.n_dof, 4, 4))
    pose = np.broadcast_to(np.eye(4), (flat.shape[0], 4, 4))
    for i, joint_type in enumerate(model.joint_types):
        axis = model.axes[i]
        motion = np.broadcast_to(np.eye(4), (flat.shape[0], 4, 4)).copy()
        if joint_type == "prismatic":
            motion[:, :3, 3] = flat[:, i, None] * axis
        else:
            k = _skew(axis)
            s, c = np.sin(flat[:, i])[:, None, None], np.cos(flat[:, i])[:, None, None]
            motion[:, :3, :3] += s * k + (1.0 - c) * (k @ k)
        pose = pose @ model.origins[i] @ motion
        poses[:, i] = pose
    return poses.reshape(*q.shape[:-1], model.n_dof, 4, 4)


def tip_pose(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Return the pose of the tip link's frame in the root link's frame, shape (..., 4, 4)."""
    return link_poses(model, q)[..., -1, :, :] @ model.tip_offset


def collision_poses(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Return the pose of every collision primitive in the root link's frame.

    Parameters
    ----------
    model : RobotModel
    q : array_like, shape (..., n_dof)
        Joint positions, rad or m.

    Returns
    -------
    ndarray, shape (..., n_primitives, 4, 4)
        ``T_0k = T_0b(q) · pose_k`` for primitive ``k`` on body ``b = model.collision.body[k]``, with ``T_00`` the
        identity (the fixed root) and ``T_0i`` from `link_poses`; primitive order, kinds and sizes as in
        `RobotModel.collision`.
    """
    geometry = model.collision
    poses = link_poses(model, q)
    bodies = np.concatenate([np.broadcast_to(np.eye(4), (*poses.shape[:-3], 1, 4, 4)), poses], axis=-3)
    return bodies[..., geometry.body, :, :] @ geometry.pose


def _rows(model: RobotModel, *arrays: np.ndarray) -> tuple[tuple[int, ...], list[np.ndarray]]:
    """Broadcast ``(..., n_dof)`` arrays and lay each out as contiguous ``(n_dof, B)`` rows."""
    arrays = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in arrays))
    shape = arrays[0].shape
    if shape[-1:] != (model.n_dof,):
        raise ValueError(f"expected arrays of shape (..., {model.n_dof}), got {shape}")
    return shape, [np.ascontiguousarray(x.reshape(-1, model.n_dof).T) for x in arrays]


def _product(matrix: np.ndarray, rows: np.ndarray, out: np.ndarray) -> None:
    """``out = matrix @ rows`` for (m, k) @ (k, B), by blocks of states small enough for one BLAS thread."""
    m, k = matrix.shape
    block = max(64, _SERIAL_PRODUCT // (m * k))
    for start in range(0, rows.shape[1], block):
        states = slice(start, start + block)
        np.matmul(matrix, rows[:, states], out=out[:, states])


def _skew(v: np.ndarray) -> np.ndarray:
    """``[v]×``, so that ``[v]× w = v × w``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _monomial_map(bilinear) -> np.ndarray:
    """The (3, 6) matrix of the quadratic map ω ↦ b(ω, ω) on the monomials (ωx², ωy², ωz², ωxωy, ωxωz, ωyωz)."""
    e = np.eye(3)
    return np.column_stack(
        [bilinear(e[k], e[k]) if k == j else bilinear(e[k], e[j]) + bilinear(e[j], e[k]) for k, j in _MONOMIALS]
    )


def _aligning_rotation(axis: np.ndarray) -> np.ndarray:
    """A rotation whose third column is ``axis`` (exact, a signed permutation, for ±x, ±y, ±z axes)."""
    k = int(np.argmin(np.abs(axis)))
    x = np.eye(3)[k] - axis * axis[k]
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(axis, x), axis])


def _kinematics_map(rotation: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """(9, 15) natural map: parent [ω, α, a, mono] -> the same quantities at a frame (rotation, offset).

    ``ω̃ = Rᵀω``, ``α̃ = Rᵀα``, ``ã = Rᵀ(a + α×p + ω×(ω×p))`` (Newton–Euler forward recursion,
    Bendali 2012, §1.7.3.2, eqs. 1.22–1.34; Luh, Walker and Paul 1980).
    """
    rt = rotation.T
    out = np.zeros((9, 15))
    out[0:3, 0:3] = rt
    out[3:6, 3:6] = rt
    out[6:9, 3:6] = -rt @ _skew(offset)
    out[6:9, 6:9] = rt
    out[6:9, 9:15] = rt @ _monomial_map(lambda u, v: np.cross(u, np.cross(v, offset)))
    return out


def _wrench_map(mass: float, com: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """(6, 15) natural map: body [ω, α, a, mono] -> [F, N] at the frame origin (Newton–Euler equations).

    ``F = m (a + α×c + ω×(ω×c))``, ``N = I_c α + ω×(I_c ω) + c×F``.
    """
    force = np.zeros((3, 15))
    force[:, 3:6] = -mass * _skew(com)
    force[:, 6:9] = mass * np.eye(3)
    force[:, 9:15] = mass * _monomial_map(lambda u, v: np.cross(u, np.cross(v, com)))
    moment = _skew(com) @ force
    moment[:, 3:6] += inertia
    moment[:, 9:15] += _monomial_map(lambda u, v: np.cross(u, inertia @ v))
    return np.vstack([force, moment])


def _recursion(model: RobotModel) -> _Recursion:
    """Derive (once per model) the constant matrices of the fast recursion in aligned frames."""
    cached = _RECURSIONS.get(model)
    if cached is not None:
        return cached
    n_dof = model.n_dof
    align = [_aligning_rotation(axis) for axis in model.axes]
    # Joint i's constant part in aligned frames: A_{i-1}ᵀ · origin_i · A_i (A_{-1} = 1, the root).
    rotations, offsets = [], []
    for i in range(n_dof):
        parent = align[i - 1] if i > 0 else np.eye(3)
        rotations.append(parent.T @ model.origins[i, :3, :3] @ align[i])
        offsets.append(parent.T @ model.origins[i, :3, 3])
    wrenches = [
        _wrench_map(model.masses[i], align[i].T @ model.coms[i], align[i].T @ model.inertias[i] @ align[i])[_W_ORDER][
            :, _X_ORDER
        ]
        for i in range(n_dof)
    ]
    kinematics = [_kinematics_map(rotations[i], offsets[i])[_X_ORDER[:9]][:, _X_ORDER] for i in range(n_dof)]
    step = tuple(np.vstack([wrenches[i], kinematics[i + 1]]) if i + 1 < n_dof else wrenches[i] for i in range(n_dof))
    back = [np.zeros((6, 6))]
    for i in range(1, n_dof):
        natural = np.zeros((6, 6))
        natural[0:3, 0:3] = rotations[i]
        natural[3:6, 3:6] = rotations[i]
        natural[3:6, 0:3] = _skew(offsets[i]) @ rotations[i]
        back.append(natural[_W_ORDER][:, _W_ORDER])
    # Gravity only: the stack is just a = (ax, ay, az); F = m a, N = m c×a.
    step_gravity = []
    for i in range(n_dof):
        com = align[i].T @ model.coms[i]
        wrench = np.vstack([model.masses[i] * np.eye(3), model.masses[i] * _skew(com)])[_W_ORDER]
        step_gravity.append(np.vstack([wrench, rotations[i + 1].T]) if i + 1 < n_dof else wrench)
    recursion = _Recursion(
        prismatic=tuple(joint_type == "prismatic" for joint_type in model.joint_types),
        first=kinematics[0],
        step=step,
        back=tuple(back),
        first_gravity=rotations[0].T,
        step_gravity=tuple(step_gravity),
    )
    _RECURSIONS[model] = recursion
    return recursion


def _forward(
    rec: _Recursion,
    q: np.ndarray,
    cos: np.ndarray,
    sin: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    gravity: np.ndarray,
    wrench: np.ndarray,
) -> None:
    """Forward pass of recursive Newton–Euler over ``(n_dof, B)`` rows: body wrenches into ``wrench`` (n_dof, 6, B).

    Velocities and accelerations from the base to the tip, then each body's Newton–Euler wrench
    (Bendali 2012, §1.7.3.2, eqs. 1.22–1.34; Luh, Walker and Paul 1980), with the base accelerating
    at ``-g`` so that gravity needs no separate term. No friction, no armature.
    """
    n_dof, n_states = q.shape
    base = np.zeros(15)
    base[[2, 5, 8]] = -gravity
    parent = np.broadcast_to((rec.first @ base)[:, None], (9, n_states))
    X = np.empty((15, n_states))
    Y = np.empty((9, n_states))
    tmp = np.empty((3, n_states))
    for i in range(n_dof):
        if rec.prismatic[i]:
            _prismatic_forward(parent, q[i], qd[i], qdd[i], X, tmp)
        else:
            _revolute_forward(parent, cos[i], sin[i], qd[i], qdd[i], X, tmp)
        # monomials of the body's angular velocity, for its own wrench and joint i+1's centripetal term
        np.multiply(X[0:9:3], X[0:9:3], out=X[9:12])
        np.multiply(X[0], X[3:9:3], out=X[12:14])
        np.multiply(X[3], X[6], out=X[14])
        _product(rec.step[i][:6], X, wrench[i])
        if i + 1 < n_dof:
            _product(rec.step[i][6:], X, Y)
            parent = Y


def _revolute_forward(
    parent: np.ndarray, c: np.ndarray, s: np.ndarray, qd: np.ndarray, qdd: np.ndarray, X: np.ndarray, tmp: np.ndarray
) -> None:
    """Body kinematics behind a revolute joint: rotate by Rot_z(q)ᵀ, then ω += qd z, α += ω×(qd z) + qdd z."""
    np.multiply(parent[0:3], c, out=X[0:3])
    np.multiply(parent[3:6], s, out=tmp)
    X[0:3] += tmp
    np.multiply(parent[3:6], c, out=X[3:6])
    np.multiply(parent[0:3], s, out=tmp)
    X[3:6] -= tmp
    X[6:9] = parent[6:9]
    np.multiply(X[3], qd, out=tmp[0])
    X[1] += tmp[0]
    np.multiply(X[0], qd, out=tmp[0])
    X[4] -= tmp[0]
    X[6] += qd
    X[7] += qdd


def _prismatic_forward(
    parent: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, X: np.ndarray, tmp: np.ndarray
) -> None:
    """Body kinematics behind a prismatic joint (Bendali 2012, eq. 1.26).

    The origin moves by q z, so ``a += α×(q z) + ω×(ω×q z) + 2ω×(qd z) + qdd z``; ω and α are unchanged.
    """
    X[0:9] = parent
    wx, wy, wz, ax, ay = parent[0], parent[3], parent[6], parent[1], parent[4]
    X[2] += q * (ay + wx * wz) + 2.0 * qd * wy
    X[5] += q * (wy * wz - ax) - 2.0 * qd * wx
    X[8] += qdd - q * (wx * wx + wy * wy)


def _backward(rec: _Recursion, q: np.ndarray, cos: np.ndarray, sin: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """Accumulate wrenches from the tip to the base and project them on the joint axes (z of aligned frames).

    ``wrench`` has shape (n_dof, 6, n_sets, B): ``n_sets`` wrench sets of the same B states (h and G
    share one pass); q, cos and sin are (n_dof, B). Returns the joint torques, (n_dof, n_sets, B).
    """
    n_dof, _, n_sets, n_states = wrench.shape
    rotated = np.empty((6, n_sets, n_states))
    moved = np.empty((6, n_sets, n_states))
    tmp = np.empty((2, n_sets, n_states))
    for i in range(n_dof - 1, 0, -1):
        w = wrench[i]
        if rec.prismatic[i]:
            # moment about the joint's unmoved origin: n + (q z)×f
            rotated[:] = w
            rotated[1] -= q[i] * w[2]
            rotated[3] += q[i] * w[0]
        else:
            # Rot_z(q): x = c x' − s y', y = s x' + c y' for f and n together
            np.multiply(w[0:2], cos[i], out=rotated[0:2])
            np.multiply(w[2:4], sin[i], out=tmp)
            rotated[0:2] -= tmp
            np.multiply(w[2:4], cos[i], out=rotated[2:4])
            np.multiply(w[0:2], sin[i], out=tmp)
            rotated[2:4] += tmp
            rotated[4:6] = w[4:6]
        _product(rec.back[i], rotated.reshape(6, -1), moved.reshape(6, -1))
        wrench[i - 1] += moved
    rows = [4 if prismatic else 5 for prismatic in rec.prismatic]  # fz or nz of each body's wrench
    return wrench[np.arange(n_dof), rows]


def _forward_gravity(
    rec: _Recursion, cos: np.ndarray, sin: np.ndarray, gravity: np.ndarray, wrench: np.ndarray
) -> None:
    """Forward pass with ω = α = 0: only the base acceleration −g propagates; wrenches into (n_dof, 6, B)."""
    n_dof, n_states = cos.shape
    parent = np.broadcast_to((rec.first_gravity @ -gravity)[:, None], (3, n_states))
    a = np.empty((3, n_states))
    Y = np.empty((3, n_states))
    tmp = np.empty(n_states)
    for i in range(n_dof):
        if rec.prismatic[i]:
            a[:] = parent
        else:
            np.multiply(parent[0], cos[i], out=a[0])
            np.multiply(parent[1], sin[i], out=tmp)
            a[0] += tmp
            np.multiply(parent[1], cos[i], out=a[1])
            np.multiply(parent[0], sin[i], out=tmp)
            a[1] -= tmp
            a[2] = parent[2]
        _product(rec.step_gravity[i][:6], a, wrench[i])
        if i + 1 < n_dof:
            _product(rec.step_gravity[i][6:], a, Y)
            parent = Y
