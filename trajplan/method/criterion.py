"""The criterion J(T) of one profile and its exact minimiser over the admissible set (method §1, §4).

With u = 1/T and the normalised torque τ̄ = h̄u² + k̄u + ḡ (Bendali 2012, eq. 3.21),

    J(T) = T [ α + (1-α) ( β S(u) + (1-β) W(u) ) ],                       (eqs. 3.14, 3.22)
    S(u) = ∫₀¹ Σᵢ τ̄ᵢ² dξ = Σₖ sₖ uᵏ  (degree 4),
    W(u) = u² ∫₀¹ Σᵢ τ̄ᵢ² Q̄'ᵢ² dξ = Σₖ wₖ uᵏ  (degree 6),  Q̄' = Q'/v.

So J = Σₖ aₖ u^(k-1), k = 0…6, a Laurent polynomial in u, and dJ/du = u⁻² Σₖ (k-1) aₖ uᵏ: its
stationary points are the positive real roots of a polynomial of degree ≤ 6. The best T of a profile
is the best of those roots inside the admissible intervals and of the intervals' ends (eq. 3.18) —
exact for the sampled profile, no sampling of T and no iterative search.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trajplan.method.admissible import AdmissibleSet

_N_POWERS = 7  # u⁰ … u⁶: the degree of W(u)
# A computed root is kept as real when its imaginary part is below this fraction of its modulus. A
# double root of dJ/du splits into a complex pair ~√eps apart; being generous is safe, because a
# spurious candidate is only evaluated, never trusted: the best J over admissible candidates wins.
_REAL_TOLERANCE = 1e-6
_NEWTON_STEPS = 2  # polishing of the eigenvalue roots, each step roughly doubles their correct digits


@dataclass(frozen=True, eq=False)
class CriterionCoefficients:
    """The polynomial coefficients of S(u) and W(u) for a population of profiles (eqs. 3.14, 3.23).

    ``s[:, k]`` multiplies uᵏ in S (k = 0…4) and ``w[:, k]`` multiplies uᵏ in W (k = 0…6; w₀ = w₁ = 0).
    ``w`` is nan when some joint has no velocity limit (the power term is then undefined).
    """

    s: np.ndarray  # shape (n_pop, 5)
    w: np.ndarray  # shape (n_pop, 7)


@dataclass(frozen=True, eq=False)
class BestDuration:
    """The best transfer time T_Q of each profile and the criterion there, J(T_Q) (eq. 3.18)."""

    duration: np.ndarray  # s, shape (n_pop,); nan when infeasible, +inf when J decreases for ever
    value: np.ndarray  # J(T_Q), shape (n_pop,); +inf when infeasible


def criterion_coefficients(
    h_bar: np.ndarray,
    k_bar: np.ndarray,
    g_bar: np.ndarray,
    Q1_bar: np.ndarray | None,
    weights: np.ndarray,
) -> CriterionCoefficients:
    """Integrate the coefficients of S(u) and W(u) over ξ (Bendali 2012, eqs. 3.14 and 3.23).

    τ̄² = h̄²u⁴ + 2h̄k̄u³ + (k̄² + 2h̄ḡ)u² + 2k̄ḡu + ḡ², summed over joints and integrated with the
    quadrature weights; W's coefficients are the same integrals weighted by Q̄'², shifted by u².

    Parameters
    ----------
    h_bar, k_bar, g_bar : array, shape (n_pop, n_xi, n_dof)
        The normalised torque band (see ``admissible.torque_band``).
    Q1_bar : array, shape (n_pop, n_xi, n_dof), or None
        Q'/v. None when some joint has no velocity limit: W is then nan, and a criterion with β < 1
        raises.
    weights : array, shape (n_xi,)
        Quadrature weights on the samples (``profile.quadrature_weights``).

    Returns
    -------
    CriterionCoefficients
    """
    h, k, g = h_bar, k_bar, g_bar
    w = np.full((h.shape[0], _N_POWERS), np.nan)
    s = _tau_squared_integrals(h, k, g, weights[:, np.newaxis])
    if Q1_bar is not None:
        w[:, :2] = 0.0
        w[:, 2:] = _tau_squared_integrals(h, k, g, (Q1_bar * Q1_bar) * weights[:, np.newaxis])
    return CriterionCoefficients(s=s, w=w)


def criterion_value(coefficients: CriterionCoefficients, duration: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """Evaluate J(T) = T [α + (1-α)(β S(1/T) + (1-β) W(1/T))] (Bendali 2012, eqs. 3.14, 3.22).

    Parameters
    ----------
    coefficients : CriterionCoefficients
        Of n_pop profiles.
    duration : array, shape (n_pop,) or (n_pop, m)
        T in s. T = +inf gives the limit of J (finite only when J has no term linear in T).
    alpha, beta : float
        Criterion weights in [0, 1].

    Returns
    -------
    array, same shape as ``duration``

    Raises
    ------
    ValueError
        If β < 1 and some joint has no velocity limit.
    """
    a = _laurent_coefficients(coefficients, alpha, beta)
    T = np.asarray(duration, dtype=float)
    column = (slice(None),) + (np.newaxis,) * (T.ndim - 1)
    with np.errstate(divide="ignore"):
        u = 1.0 / T
    tail = a[column + (_N_POWERS - 1,)] * np.ones_like(u)  # Horner on Σ_{k≥1} aₖ u^(k-1)
    for k in range(_N_POWERS - 2, 0, -1):
        tail = tail * u + a[column + (k,)]
    a0 = a[column + (0,)]
    with np.errstate(invalid="ignore"):
        linear = np.where(a0 == 0.0, 0.0, a0 * T)  # a₀ = 0 (no T-linear term): J stays finite at T = ∞
    return linear + tail


def best_duration(
    coefficients: CriterionCoefficients, admissible: AdmissibleSet, alpha: float, beta: float
) -> BestDuration:
    """Return the exact minimiser T_Q of J(T) over the admissible intervals of each profile (eq. 3.18).

    Candidates are the positive real roots u of dJ/du = 0 (found as the eigenvalues of batched
    companion matrices, grouped by the polynomial's degree, then polished by Newton steps) whose T =
    1/u lies in an admissible interval, and the intervals' ends; the candidate of least J wins. α = 1
    gives the smallest admissible T exactly (J = T). When an interval is unbounded and J keeps
    decreasing as T → ∞ (α = 0 and no gravity or Coulomb torque, so S has no constant term), the
    result is T_Q = +inf with J(T_Q) the limit of J.

    Parameters
    ----------
    coefficients : CriterionCoefficients
        Of n_pop profiles.
    admissible : AdmissibleSet
        Their admissible durations.
    alpha, beta : float
        Criterion weights in [0, 1].

    Returns
    -------
    BestDuration
        nan duration and +inf value for infeasible profiles.

    Raises
    ------
    ValueError
        If β < 1 and some joint has no velocity limit.
    """
    a = _laurent_coefficients(coefficients, alpha, beta)
    u = _stationary_points(a)  # (n_pop, 6), nan where none
    with np.errstate(divide="ignore", invalid="ignore"):
        T_roots = 1.0 / u
    lower, upper = admissible.lower, admissible.upper
    inside = np.any(
        (T_roots[:, :, np.newaxis] >= lower[:, np.newaxis]) & (T_roots[:, :, np.newaxis] <= upper[:, np.newaxis]),
        axis=2,
    )
    candidates = np.concatenate([np.where(inside, T_roots, np.nan), lower, upper], axis=1)
    value = criterion_value(coefficients, candidates, alpha, beta)
    value = np.where(np.isnan(candidates) | np.isnan(value), np.inf, value)
    best = np.argmin(value, axis=1)
    rows = np.arange(len(best))
    duration = candidates[rows, best]
    J = value[rows, best]
    return BestDuration(duration=np.where(np.isinf(J), np.nan, duration), value=J)


def unconstrained_minimiser_eq317(coefficients: CriterionCoefficients, alpha: float) -> np.ndarray:
    """Return the unconstrained minimiser T_m of J for β = 1 without friction (Bendali 2012, eq. 3.17).

    J = (1-α) (c T + E₁/T + E₂/T³) with c = E₀ + α/(1-α), E₀ = s₀, E₁ = s₂, E₂ = s₄; dJ/dT = 0 gives
    T_m² = (E₁ + √(E₁² + 12 c E₂)) / (2c) = 6E₂ / (√(E₁² + 12 c E₂) - E₁), the first form used for
    E₁ ≥ 0 and the second for E₁ < 0 so that neither subtracts nearly equal numbers.
    An independent check of :func:`best_duration`; valid for 0 ≤ α < 1 with s₁ = s₃ = 0.

    Parameters
    ----------
    coefficients : CriterionCoefficients
        Of n_pop profiles without viscous friction.
    alpha : float
        Criterion weight in [0, 1).

    Returns
    -------
    array, shape (n_pop,)
        T_m in s.
    """
    E0, E1, E2 = coefficients.s[:, 0], coefficients.s[:, 2], coefficients.s[:, 4]
    c = E0 + alpha / (1.0 - alpha)
    root = np.sqrt(E1 * E1 + 12.0 * c * E2)
    with np.errstate(divide="ignore", invalid="ignore"):
        T_sq = np.where(E1 >= 0.0, (E1 + root) / (2.0 * c), 6.0 * E2 / (root - E1))
    return np.sqrt(T_sq)


def _tau_squared_integrals(h: np.ndarray, k: np.ndarray, g: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """∫ Σᵢ weight · [coefficient of uᵐ in τ̄²] for m = 0…4, shape (n_pop, 5).

    τ̄² = h²u⁴ + 2hk u³ + (k² + 2hg)u² + 2kg u + g². Each term is one fused multiply-and-sum
    (einsum) with the weight folded into one factor, instead of building five product arrays.
    """
    hw, gw = h * weight, g * weight

    def dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.einsum("pxi,pxi->p", x, y)

    s0, s4 = dot(gw, g), dot(hw, h)
    if not np.any(k):  # no viscous friction: the odd powers vanish, and three of the five integrals with them
        zero = np.zeros_like(s0)
        return np.stack([s0, zero, 2.0 * dot(hw, g), zero, s4], axis=1)
    kw = k * weight
    return np.stack([s0, 2.0 * dot(kw, g), dot(kw, k) + 2.0 * dot(hw, g), 2.0 * dot(hw, k), s4], axis=1)


def _laurent_coefficients(coefficients: CriterionCoefficients, alpha: float, beta: float) -> np.ndarray:
    """aₖ of J = Σₖ aₖ u^(k-1), shape (n_pop, 7): a = α e₀ + (1-α)(β s + (1-β) w)."""
    n_pop = coefficients.s.shape[0]
    a = np.zeros((n_pop, _N_POWERS))
    a[:, : coefficients.s.shape[1]] = beta * coefficients.s
    if beta < 1.0:  # with β = 1 the power term is absent, even where W is undefined
        if np.any(np.isnan(coefficients.w)):
            raise ValueError(
                "beta: expected 1 when some joint has no velocity limit (the power term needs v), got " + repr(beta)
            )
        a += (1.0 - beta) * coefficients.w
    a *= 1.0 - alpha
    a[:, 0] += alpha
    return a


def _stationary_points(a: np.ndarray) -> np.ndarray:
    """Positive real roots u of N(u) = Σₖ (k-1) aₖ uᵏ = u² dJ/du, shape (n_pop, 6), nan-padded.

    Each individual's polynomial has its own degree (structural zeros: no friction, β = 1, α = 1),
    so individuals are grouped by degree and each group's companion matrices go to one batched
    ``np.linalg.eigvals`` call: a loop over at most six degrees, never over individuals. Without
    viscous friction N has only even powers (τ̄ is then even in u), so it is a polynomial of half the
    degree in v = u², and u = √v: for β = 1 (degree 4) a quadratic in v, solved in closed form.
    """
    n_pop = a.shape[0]
    n = a * (np.arange(_N_POWERS) - 1.0)
    nonzero = n != 0.0
    degree = np.where(nonzero.any(axis=1), _N_POWERS - 1 - np.argmax(nonzero[:, ::-1], axis=1), 0)
    even = ~nonzero[:, 1::2].any(axis=1) & (degree % 2 == 0)
    roots = np.full((n_pop, _N_POWERS - 1), np.nan, dtype=complex)
    for d in range(1, _N_POWERS):
        for halved in (False, True):
            group = np.flatnonzero((degree == d) & (even == halved))
            if group.size == 0:
                continue
            if halved:  # N(u) = M(u²), M of degree d/2 with coefficients n₀, n₂, n₄, …
                with np.errstate(invalid="ignore"):  # unused (nan) root slots stay nan
                    roots[group, : d // 2] = np.sqrt(_polynomial_roots(n[group, 0 : d + 1 : 2]))
            else:
                roots[group, :d] = _polynomial_roots(n[group, : d + 1])
    real = np.abs(roots.imag) <= _REAL_TOLERANCE * np.abs(roots)
    u = np.where(real & (roots.real > 0.0), roots.real, np.nan)
    return _polish(n, u)


def _polynomial_roots(c: np.ndarray) -> np.ndarray:
    """All complex roots of Σₖ cₖ xᵏ, k = 0…d, for coefficients (g, d + 1) with c_d ≠ 0: shape (g, d).

    A quadratic in closed form (stable formula: q = -(c₁ + sign(c₁)√Δ)/2, roots q/c₂ and c₀/q);
    higher degrees as the eigenvalues of the companion matrices, in one batched call.
    """
    group, d = c.shape[0], c.shape[1] - 1
    if d == 1:
        return -c[:, :1] / c[:, 1:]
    if d == 2:
        c0, c1, c2 = c[:, 0], c[:, 1], c[:, 2]
        root = np.sqrt((c1 * c1 - 4.0 * c2 * c0).astype(complex))
        q = -0.5 * (c1 + np.where(c1 >= 0.0, root, -root))
        with np.errstate(divide="ignore", invalid="ignore"):  # q = 0: a double root at 0, never positive
            return np.stack([q / c2, c0 / q], axis=1)
    monic = c[:, :d] / c[:, d:]
    companion = np.zeros((group, d, d))
    companion[:, np.arange(1, d), np.arange(d - 1)] = 1.0
    companion[:, :, -1] = -monic
    return np.linalg.eigvals(companion)


def _polish(n: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Newton steps on N(u) = Σₖ nₖ uᵏ from the eigenvalue roots, kept where they reduce |N|."""
    dn = n[:, 1:] * np.arange(1.0, _N_POWERS)
    for _ in range(_NEWTON_STEPS):
        value = _horner(n, u)
        slope = _horner(dn, u)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = u - value / slope
        better = np.isfinite(step) & (step > 0.0) & (np.abs(_horner(n, step)) <= np.abs(value))
        u = np.where(better, step, u)
    return u


def _horner(coefficients: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Σₖ cₖ uᵏ for coefficients of shape (n_pop, m) at u of shape (n_pop, r)."""
    result = np.broadcast_to(coefficients[:, -1:], u.shape).copy()
    for k in range(coefficients.shape[1] - 2, -1, -1):
        result = result * u + coefficients[:, k : k + 1]
    return result
