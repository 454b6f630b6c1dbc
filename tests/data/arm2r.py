"""A closed-form two-link planar arm, independent of trajplan's dynamics (Lagrange's equations, written out).

Point links with inertia about their centres of mass, gravity in the arm's plane (q = 0 is horizontal). Shared by
tests/unit/method/test_admissible.py and tests/unit/method/test_criterion.py as their oracle.
"""

from __future__ import annotations

import numpy as np

# Masses kg, lengths m, centre-of-mass distances m, inertias about the centre of mass kg·m².
M1, M2, L1, LC1, LC2, I1, I2 = 3.0, 2.0, 0.5, 0.25, 0.2, 0.08, 0.04
GRAVITY = 9.81  # m/s², in the plane of the arm
START, GOAL = np.array([0.0, 0.5]), np.array([1.2, -0.6])  # rad: the motion both test files plan


def mass_matrix(q: np.ndarray) -> np.ndarray:
    """M(q), shape (..., 2, 2), kg·m²."""
    c2 = np.cos(q[..., 1])
    m11 = I1 + I2 + M1 * LC1**2 + M2 * (L1**2 + LC2**2 + 2.0 * L1 * LC2 * c2)
    m12 = I2 + M2 * (LC2**2 + L1 * LC2 * c2)
    m22 = np.full_like(c2, I2 + M2 * LC2**2)
    return np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)


def coriolis(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """C(q, q̇), shape (..., 2), N·m."""
    s = M2 * L1 * LC2 * np.sin(q[..., 1])
    return np.stack([-s * (2.0 * qd[..., 0] * qd[..., 1] + qd[..., 1] ** 2), s * qd[..., 0] ** 2], -1)


def gravity(q: np.ndarray, g: float) -> np.ndarray:
    """G(q), shape (..., 2), N·m, for gravity g (m/s²) in the arm's plane."""
    c12 = np.cos(q[..., 0] + q[..., 1])
    return np.stack([(M1 * LC1 + M2 * L1) * g * np.cos(q[..., 0]) + M2 * LC2 * g * c12, M2 * LC2 * g * c12], -1)
