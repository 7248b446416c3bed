"""The braking-profile coefficients of a recorded braking event: the lead-braking-k{K} parameters profile_1..K.

The scenario (envs/scenarios/lead_braking/profile.py, docs/r157.md) brakes at deceleration * m(u) over the
normalised event time u = t / T in [0, 1], m(u) = h(u)^2 / (1 + sum_k c_k^2 / 2), h(u) = 1 + sum_k c_k cos(k pi u):
m is the share of the speed drop lost per unit of u, so the share lost by u is

    S_c(u) = int_0^u m(w) dw,   S_c(0) = 0,   S_c(1) = 1,

in closed form: h^2 = sum_{j,k} g_j g_k (cos((j - k) pi w) + cos((j + k) pi w)) / 2 with g = (1, c_1, ..., c_K),
and int_0^u cos(p pi w) dw = sin(p pi u) / (p pi) (u for p = 0).

What is fitted, and why: the recorded normalised speed profile s_j = (v_0 - v_j) / (v_0 - v_end) at the event's
frames, u_j = j / (n - 1), against a + b S_c(u_j), by nonlinear least squares in (c, a, b) (Levenberg-Marquardt,
analytic Jacobian). The offset a and scale b (0 and 1 on an exact profile) free the shape from the noise of the
two end samples, which would otherwise pin every coefficient (a 0.02 m/s error at either end moves them all);
the base parameters stay the rule's. Not the deceleration itself nor its square root h = sqrt(m), because
- the rule's base parameters are speeds (deceleration = speed lost / duration): the scenario's profile loses
  exactly the recorded speed drop over the recorded duration whatever c, and s is on that scale; a recorded
  acceleration (a derivative: highD's from smoothed positions, central differences in the planted test tracks)
  does not integrate to the recorded speed drop, and would need its own normalisation;
- a brief acceleration within a braking (m < 0, which the scenario cannot brake) is a speed that rises for a
  moment: a residual like any other, nothing to clip; sqrt(m) would need m >= 0;
- h may change sign (a lead that lets up completely for an instant): sqrt(m) = |h| then has a kink no K cosines
  hold, while m = h^2 / mean(h^2) determines c uniquely (h is a polynomial in cos(pi u) with constant
  Chebyshev term 1, and h1^2 = mu h2^2 forces h1 = h2), so a fit of m, or of its integral S, finds it;
- integrating averages the noise: white noise on the acceleration enters s divided by k pi for cos(k pi u)
  (measured on the speeds instead: 0.02 m/s of white noise on a 3 s braking of 7.5 m/s spreads each of 8
  coefficients by 0.004-0.006; tests/test_profile_extraction.py).
The fit starts from the linearised solution (small c: S_c(u) ~ u + sum_k 2 c_k sin(k pi u) / (k pi), a sine
projection of s - u), from c = 0 and from h ~ +-sqrt(ds/du) with its sign changed at every subset of the
recorded deceleration's deepest dips (at most MAX_SIGN_CHANGES), and keeps the best: least squares in c are not
convex, and a strongly shaped profile whose h changes sign has local minima near |h|.

Resolution: the coefficient k is fitted only where the event has at least four samples per period of cos(k pi u)
(2 / k in u), i.e. k <= (n - 1) / 2 for n frames (K = 16 needs 33 frames, 1.28 s at 25 Hz); the coefficients
beyond are set to 0 (no detail finer than the recording resolves; c = 0 is the scenario's constant deceleration)
and `resolved` says how many were fitted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

SAMPLES_PER_PERIOD = 4
"""Frames per period of cos(k pi u) that a fitted coefficient k needs (its period is 2 / k in u)."""
MAX_SIGN_CHANGES = 3
"""The deepest dips of the recorded deceleration tried as sign changes of h (2^3 starts of the fit)."""


@dataclass(frozen=True)
class ProfileFit:
    """The fitted coefficients c (K,) [1], how many of them the event resolved (the first `resolved`; the rest
    are 0) and the root-mean-square residual of the normalised speed profile [1] (a share of the speed drop;
    without a fit, that of the constant deceleration)."""

    coefficients: np.ndarray
    resolved: int
    rms: float


def resolvable(n_frames: int, K: int) -> int:
    """How many of the K coefficients an event of n_frames equally spaced samples resolves:
    min(K, (n_frames - 1) // 2), at least SAMPLES_PER_PERIOD frames per period of cos(k pi u).

    >>> resolvable(33, 16), resolvable(10, 16), resolvable(2, 4)
    (16, 4, 0)
    """
    return max(0, min(K, 2 * (n_frames - 1) // SAMPLES_PER_PERIOD))


def _integrals(u: np.ndarray, K: int) -> np.ndarray:
    """I (n, 2K + 1): I[:, p] = int_0^u cos(p pi w) dw."""
    p = np.arange(1, 2 * K + 1)
    out = np.empty((len(u), 2 * K + 1))
    out[:, 0] = u
    out[:, 1:] = np.sin(np.pi * np.outer(u, p)) / (np.pi * p)
    return out


def _pair_integrals(u: np.ndarray, K: int) -> np.ndarray:
    """A (n, K + 1, K + 1): A[:, j, k] = int_0^u cos(j pi w) cos(k pi w) dw, so S_c(u) = g^T A g / N."""
    integral = _integrals(u, K)
    j = np.arange(K + 1)
    return 0.5 * (integral[:, np.abs(j[:, None] - j[None, :])] + integral[:, j[:, None] + j[None, :]])


def speed_profile(c: np.ndarray, u: np.ndarray) -> np.ndarray:
    """S_c(u) (n,): the share of the speed drop [1] the scenario's lead has lost by normalised time u (n,) in
    [0, 1], for coefficients c (K,) (continuous time; the simulator's midpoint steps approximate it).

    >>> speed_profile(np.zeros(3), np.array([0.0, 0.25, 1.0])).tolist()
    [0.0, 0.25, 1.0]
    """
    c = np.asarray(c, dtype=np.float64)
    g = np.r_[1.0, c]
    A = _pair_integrals(np.asarray(u, dtype=np.float64), len(c))
    return np.einsum("j,njk,k->n", g, A, g) / (1.0 + 0.5 * float(c @ c))


def _residual_and_jacobian(A: np.ndarray, s: np.ndarray):
    """Residual a + b S_c(u) - s and its Jacobian in theta = (c_1..c_K, a, b)."""

    def residual(theta: np.ndarray) -> np.ndarray:
        c, a, b = theta[:-2], theta[-2], theta[-1]
        g = np.r_[1.0, c]
        return a + b * np.einsum("j,njk,k->n", g, A, g) / (1.0 + 0.5 * float(c @ c)) - s

    def jacobian(theta: np.ndarray) -> np.ndarray:
        c, b = theta[:-2], theta[-1]
        g = np.r_[1.0, c]
        norm = 1.0 + 0.5 * float(c @ c)
        Ag = np.einsum("njk,k->nj", A, g)
        S = Ag @ g / norm
        return np.column_stack([b * (2.0 * Ag[:, 1:] - np.outer(S, c)) / norm, np.ones(len(S)), S])

    return residual, jacobian


def _root_starts(u: np.ndarray, s: np.ndarray, K: int, max_zeros: int = MAX_SIGN_CHANGES) -> list[np.ndarray]:
    """Starts for the fit from h ~ +-sqrt(m): m ~ ds/du on the grid, its square root with the sign flipped at
    every subset of its deepest dips (candidate zeros of h), each projected onto 1, cos(pi u), ..., cos(K pi u)
    and scaled to a constant term of 1 (m fixes h up to a factor)."""
    root = np.sqrt(np.clip(np.gradient(s, u), 0.0, None))
    inner = np.flatnonzero((root[1:-1] <= root[:-2]) & (root[1:-1] < root[2:]) & (root[1:-1] < 0.5 * root.max()))
    dips = 1 + inner[np.argsort(root[1 + inner])][:max_zeros]
    basis = np.cos(np.pi * np.outer(u, np.arange(K + 1)))
    starts = []
    for subset in range(1 << len(dips)):
        flips = np.sort(dips[[b for b in range(len(dips)) if subset >> b & 1]])
        sign = (-1.0) ** np.searchsorted(flips, np.arange(len(u)), side="right")
        a = np.linalg.lstsq(basis, sign * root, rcond=None)[0]
        if abs(a[0]) > 1e-3 * np.abs(a).max():
            starts.append(a[1:] / a[0])
    return starts


def fit_profile(speed: np.ndarray, K: int) -> ProfileFit:
    """The K braking-profile coefficients of one braking event from the lead's speed [m/s] at its frames t_s..t_e
    (n,), equally spaced, both ends included (as lead_braking_rule defines the event: from the speed maximum
    before the braking to the minimum after it; any frame rate: time is normalised).

    Least squares of the scenario's normalised speed profile S_c(u_j) against (v_0 - v_j) / (v_0 - v_end),
    u_j = j / (n - 1), with a free offset and scale (the module's docstring says why); the first
    resolvable(n, K) coefficients are fitted, the rest are 0 (all of them where n < resolvable + 3). K = 0: no coefficients. ValueError unless the speeds are finite and fall over the event
    (v_0 > v_end: the rule's deceleration > 0).

    >>> t = np.linspace(0.0, 1.0, 51)
    >>> fit = fit_profile(20.0 - 5.0 * speed_profile(np.array([0.3, -0.4]), t), 2)
    >>> np.round(fit.coefficients, 6).tolist(), fit.resolved
    ([0.3, -0.4], 2)
    """
    v = np.asarray(speed, dtype=np.float64)
    if not (isinstance(K, (int, np.integer)) and K >= 0):
        raise ValueError(f"K must be a whole number >= 0, got {K!r}")
    if v.ndim != 1 or len(v) < 2 or not np.isfinite(v).all():
        raise ValueError(f"speed must be finite samples (n,) with n >= 2 [m/s], got shape {v.shape}")
    drop = v[0] - v[-1]
    if not drop > 0:
        raise ValueError(f"the speed must fall over a braking event: v_0 - v_end = {drop!r} m/s")
    coefficients = np.zeros(int(K))
    u = np.linspace(0.0, 1.0, len(v))
    s = (v[0] - v) / drop
    n_fit = resolvable(len(v), int(K))
    if n_fit == 0 or len(v) < n_fit + 3:
        return ProfileFit(coefficients, 0, float(np.sqrt(np.mean((u - s) ** 2))))
    residual, jacobian = _residual_and_jacobian(_pair_integrals(u, n_fit), s)
    k = np.arange(1, n_fit + 1)
    # small c: s - u ~ sum_k (2 c_k / (k pi)) sin(k pi u); the sine coefficients by least squares on the grid
    basis = 2.0 * np.sin(np.pi * np.outer(u, k)) / (np.pi * k)
    linear = np.linalg.lstsq(basis, s - u, rcond=None)[0]
    best = None
    for start in (linear, np.zeros(n_fit), *_root_starts(u, s, n_fit)):
        result = least_squares(residual, np.r_[start, 0.0, 1.0], jac=jacobian, method="lm", xtol=1e-12,
                               ftol=1e-12, gtol=1e-12)  # fmt: skip
        if best is None or result.cost < best.cost:
            best = result
    coefficients[:n_fit] = best.x[:-2]
    return ProfileFit(coefficients, n_fit, float(np.sqrt(2.0 * best.cost / len(v))))


__all__ = ["ProfileFit", "SAMPLES_PER_PERIOD", "fit_profile", "resolvable", "speed_profile"]
