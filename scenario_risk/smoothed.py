"""P of the world from the data: each data point's kernel neighbourhood simulated, extrapolated to zero bandwidth.

The plain KDE answer is P under p_hat = p_world * K_h (in expectation over data sets): the smoothing carries the
exposure's mass into the failure set, and at the leave-one-out bandwidth the answer is 1.6-5 x the world's P on the
bundled worlds, a bias that no bootstrap interval holds. Here the smoothing is kept and then removed:

- In coordinates u = log x (a column with a value <= 0 stays as it is), each scaled by s_k = min(std, IQR / 1.349)
  as in the KDE, data point i is simulated at m draws x_ij(h) = exp(u_i + h s z_ij), z_ij ~ N(0, I), at the two
  bandwidths h1 < h2 with the same z_ij (common random numbers). r_i(h), the share of those runs that collide,
  estimates the smoothed risk at x_i, and mean_i r_i(h) estimates P(h) = integral of R times (p_world * K_h): P
  of the KDE of bandwidth h, whose expansion P(h) = P + b h^2 + O(h^4) is even in h for a smooth world density.
- The linear extrapolation in h^2 to h = 0 (Richardson) cancels the h^2 term point by point:
  c_i = (h2^2 r_i(h1) - h1^2 r_i(h2)) / (h2^2 - h1^2), and P_hat = mean_i c_i.
- The c_i are independent over the data points (the data are independent draws of the world, the simulation noise
  is independent per point), so var(c) / n is the estimate's whole variance, data and simulation together, with
  no bootstrap. The 95 % interval is Clopper-Pearson at the effective sample size n_eff = P(1 - P) / se^2 and
  k_eff = n_eff P (Korn & Graubard 1998), which for a rare event is as asymmetric as the binomial's.
- The simulation's own share of that variance, sum_i var_j(c_ij) / m / n^2, is held small: m doubles until its 95 %
  half-width is at most rel_error x P, or it is at most sim_share (5 %) of the whole variance (the simulation then
  widens the interval by at most 2.5 %), or the cap on simulations is reached.

With h -> 0 every x_ij is x_i and c_i = R(x_i): the empirical estimate "k of n collide", which the same call
computes from the data points' own runs (`empirical`). The bandwidths (0.15, 0.30 in scaled log units; the KDE's
leave-one-out bandwidth is about 0.38 in scaled units of x) were chosen on data-set seeds 0-9 and 1000-1039 of the
bundled worlds (scripts/validate/validate_world.py; the docs say which seeds report the validation).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import special

from scenario_risk import sampling
from scenario_risk.empirical import Empirical

DEFAULT_BANDWIDTHS = (0.15, 0.30)
DEFAULT_DRAWS = 32
DEFAULT_REL_ERROR = 0.05
# ... or until the simulation's share of the estimate's variance is at most this (it then widens the interval by at
# most 2.5 %): where the data's error dominates, more draws per point would not narrow the interval.
DEFAULT_SIM_SHARE = 0.05
DEFAULT_MAX_SIMULATIONS = 10_000_000
# Redraws of a neighbour outside the valid set before the data point itself stands in for it.
VALID_REDRAWS = 20


@dataclass(frozen=True)
class SmoothedEstimate:
    """P of the world from the data (the module docstring): probability, std_error and ci (95 %) hold the data and
    the simulation together; sim_std_error the simulation's part alone. plain: P at each bandwidth before the
    extrapolation (the KDE of that bandwidth's answer); empirical: the data points simulated themselves."""

    probability: float
    std_error: float
    ci: tuple[float, float]
    sim_std_error: float
    bandwidths: tuple[float, float]
    plain: tuple[float, float]
    empirical: Empirical | None
    n_data: int
    draws: int
    n_simulations: int
    rel_error: float | None
    target_met: bool
    sim_share: float | None
    log_columns: tuple[bool, ...]
    seed: int | None
    per_point: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    @property
    def sim_rel_half_width(self) -> float:
        return sampling.Z95 * self.sim_std_error / self.probability if self.probability > 0 else math.inf

    def to_dict(self) -> dict:
        lo, hi = self.ci
        return {
            "estimator": "smoothed data, extrapolated to zero bandwidth",
            "probability": self.probability, "std_error": self.std_error, "ci_low": lo, "ci_high": hi,
            "interval": "data and simulation together (Clopper-Pearson at the effective sample size)",
            "sim_std_error": self.sim_std_error,
            "sim_rel_half_width": None if math.isinf(self.sim_rel_half_width) else self.sim_rel_half_width,
            "rel_error_target": self.rel_error, "sim_share_target": self.sim_share, "target_met": self.target_met,
            "sim_share": None if not self.std_error > 0 else (self.sim_std_error / self.std_error) ** 2,
            "bandwidths": list(self.bandwidths), "plain": list(self.plain), "n_data": self.n_data,
            "draws_per_point_and_bandwidth": self.draws, "n_simulations": self.n_simulations,
            "log_columns": list(self.log_columns), "seed": self.seed,
            "empirical": None if self.empirical is None else self.empirical.to_dict(),
        }


def effective_count(p: float, se: float, n: int) -> tuple[float, float]:
    """(k_eff, n_eff): the binomial count and size whose proportion is p with standard error se, n_eff = p (1 - p) /
    se^2, k_eff = n_eff p (Korn & Graubard 1998, without their cap n_eff <= n: the smoothed estimate's variance is
    below the binomial one, which is its point). n stands where se is 0 or p is 0 or 1."""
    if not p > 0:
        return 0.0, float(n)
    n_eff = float(n) if not se > 0 or p >= 1 else max(1.0, p * (1 - p) / se**2)
    return n_eff * min(p, 1.0), n_eff


def effective_binomial_interval(p: float, se: float, n: int, level: float = 0.95) -> tuple[float, float]:
    """Clopper-Pearson at the effective count (`effective_count`) of a mean of n independent values with standard
    error se; with se equal to the binomial one it is the exact interval of k = n p hits in n. p = 0: the zero-hits
    bound of n."""
    a = 1.0 - level
    if not p > 0:
        return 0.0, sampling.zero_hits_upper(n, 1 - a / 2)
    k, n_eff = effective_count(p, se, n)
    low = float(special.betaincinv(k, n_eff - k + 1, a / 2)) if k > 0 else 0.0
    high = float(special.betaincinv(k + 1, n_eff - k, 1 - a / 2)) if k < n_eff else 1.0
    return low, high


def extrapolation_weights(bandwidths: tuple[float, float]) -> tuple[float, float]:
    """(a, b) with a + b = 1 and a h1^2 + b h2^2 = 0: the linear extrapolation in h^2 to h = 0."""
    h1, h2 = bandwidths
    if not (0 < h1 < h2 and math.isfinite(h2)):
        raise ValueError(f"bandwidths must be two numbers 0 < h1 < h2, got {bandwidths!r}")
    return h2**2 / (h2**2 - h1**2), -(h1**2) / (h2**2 - h1**2)


def smoothing_coordinates(X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(U, scale, log_columns): U = log X on the columns whose values are all > 0 (X itself elsewhere), and the
    per-column scale min(std, IQR / 1.349) of U (0 for a constant column, which is then not smoothed)."""
    log_cols = np.all(X > 0, axis=0)
    U = np.array(X, dtype=float, copy=True)
    U[:, log_cols] = np.log(X[:, log_cols])
    std = U.std(axis=0)
    q75, q25 = np.percentile(U, [75.0, 25.0], axis=0)
    scale = np.minimum(std, (q75 - q25) / 1.349)
    scale = np.where(scale > 0, scale, std)  # a column with a zero IQR but some spread keeps its std
    scale = np.where(scale > 1e-12 * (1 + np.abs(U).max(axis=0)), scale, 0.0)  # rounding of a constant column
    return U, scale, log_cols


def _from_coordinates(U: np.ndarray, log_cols: np.ndarray) -> np.ndarray:
    X = np.array(U, copy=True)
    X[..., log_cols] = np.exp(U[..., log_cols])
    return X


def _neighbours(X, U, scale, log_cols, Z, h, valid, rng) -> np.ndarray:
    """x_ij = exp(u_i + h s z_ij) for every (i, j); a draw outside the valid set is redrawn, then left at x_i."""
    n, m, d = Z.shape
    Y = _from_coordinates(U[:, None, :] + h * scale * Z, log_cols).reshape(n * m, d)
    owner = np.repeat(np.arange(n), m)
    fixed = scale == 0
    if fixed.any():  # exp(log x) need not be x to the last bit: an unsmoothed column keeps its values
        Y[:, fixed] = X[owner][:, fixed]
    bad = ~np.asarray(valid(Y), dtype=bool)
    for _ in range(VALID_REDRAWS):
        if not bad.any():
            break
        idx = np.flatnonzero(bad)
        z = rng.standard_normal((idx.size, d))
        Y[idx] = _from_coordinates(U[owner[idx]] + h * scale * z, log_cols)
        if fixed.any():
            Y[np.ix_(idx, np.flatnonzero(fixed))] = X[owner[idx]][:, fixed]
        bad[idx] = ~np.asarray(valid(Y[idx]), dtype=bool)
    if bad.any():
        Y[bad] = X[owner[bad]]
    return Y


def smoothed_estimate(
    simulate: Callable[[np.ndarray], pd.DataFrame],
    X: np.ndarray,
    *,
    valid: Callable[[np.ndarray], np.ndarray] | None = None,
    bandwidths: tuple[float, float] = DEFAULT_BANDWIDTHS,
    draws: int = DEFAULT_DRAWS,
    rel_error: float | None = DEFAULT_REL_ERROR,
    sim_share: float | None = DEFAULT_SIM_SHARE,
    max_simulations: int = DEFAULT_MAX_SIMULATIONS,
    seed: int | np.random.Generator | None = 0,
    empirical: bool = True,
    value: Callable[[pd.DataFrame], np.ndarray] | None = None,
) -> SmoothedEstimate:
    """P of the world behind the data X (n, d) (the module docstring).

    simulate: X (k, d) -> DataFrame with a bool `collision` column (e.g. `Assessor.simulate`). valid: X -> (k,)
    bool, the set every run must lie in (default all). bandwidths: (h1, h2) in scaled log units. draws: runs per
    data point and bandwidth to start with. rel_error: the simulation share's 95 % half-width aimed for, as a
    fraction of P; sim_share: or the simulation's share of the whole variance (either stops the doubling of the
    draws; both None: one pass of `draws`). max_simulations: cap on all runs. empirical: also simulate the data
    points themselves (n runs; False: `empirical` is None). Data points outside the valid set are left out (the
    empirical estimate counts them as `excluded`). value: each run's value in [0, 1] from its outcomes (default the
    collision flag; e.g. collision x P(injury | impact speed) for P(injury collision)); the empirical estimate stays
    the collisions'."""
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or len(X) < 2 or not np.all(np.isfinite(X)):
        raise ValueError(f"data must be a finite (n, d) array with n >= 2, got shape {X.shape}")
    a, b = extrapolation_weights(tuple(bandwidths))
    if isinstance(draws, bool) or not isinstance(draws, (int, np.integer)) or draws < 2:
        raise ValueError(f"draws must be a whole number >= 2, got {draws!r}")
    if rel_error is not None and not (0 < rel_error < 1):
        raise ValueError(f"rel_error must lie in (0, 1) or be None, got {rel_error!r}")
    if sim_share is not None and not (0 < sim_share < 1):
        raise ValueError(f"sim_share must lie in (0, 1) or be None, got {sim_share!r}")
    valid = valid or (lambda Y: np.ones(len(Y), dtype=bool))
    inside = np.asarray(valid(X), dtype=bool)
    excluded = int((~inside).sum())
    X = X[inside]  # a data point outside the valid set cannot be simulated, nor can its neighbourhood
    if len(X) < 2:
        raise ValueError(f"fewer than 2 of the data points lie in the valid set ({excluded} do not)")
    seed_value = int(seed) if isinstance(seed, (int, np.integer)) else None
    rng = sampling.as_rng(seed)
    n, d = X.shape

    emp, n_sim = None, 0
    if empirical:
        emp, n_sim = Empirical.from_outcomes(simulate(X)["collision"].to_numpy(), excluded), n
    U, scale, log_cols = smoothing_coordinates(X)

    sums = np.zeros((n, 2))       # per point: collisions at h1, h2
    comb = np.zeros(n)            # per point: sum_j c_ij and sum_j c_ij^2, c_ij = a R_ij(h1) + b R_ij(h2)
    comb2 = np.zeros(n)
    m_total, m_next = 0, int(draws)
    while True:
        Z = rng.standard_normal((n, m_next, d))
        hits = []
        for h in bandwidths:
            Y = _neighbours(X, U, scale, log_cols, Z, h, valid, rng)
            out = simulate(Y)
            v = out["collision"].to_numpy() if value is None else np.asarray(value(out), dtype=float)
            hits.append(np.asarray(v, dtype=float).reshape(n, m_next))
        c = a * hits[0] + b * hits[1]
        sums += np.stack([hits[0].sum(1), hits[1].sum(1)], axis=1)
        comb += c.sum(1)
        comb2 += (c**2).sum(1)
        m_total += m_next
        n_sim += 2 * n * m_next
        per_point = comb / m_total
        p = float(per_point.mean())
        var_within = np.maximum(comb2 / m_total - per_point**2, 0.0) * m_total / (m_total - 1)
        sim_se = float(math.sqrt(var_within.sum() / m_total) / n)
        se = float(per_point.std(ddof=1) / math.sqrt(n))
        met = ((rel_error is None and sim_share is None)
               or (rel_error is not None and p > 0 and sampling.Z95 * sim_se <= rel_error * p)
               or (sim_share is not None and sim_se**2 <= sim_share * se**2))
        if met or n_sim + 2 * n * m_total > max_simulations:
            break
        m_next = m_total  # double the draws per point

    probability = max(p, 0.0)
    ci = effective_binomial_interval(probability, se, n)
    plain = tuple(float(v) for v in sums.mean(0) / m_total)
    return SmoothedEstimate(
        probability=probability, std_error=se, ci=ci, sim_std_error=sim_se, bandwidths=tuple(map(float, bandwidths)),
        plain=plain, empirical=emp, n_data=n, draws=m_total, n_simulations=n_sim, rel_error=rel_error,
        target_met=bool(met), sim_share=sim_share, log_columns=tuple(bool(v) for v in log_cols), seed=seed_value,
        per_point=per_point,
    )
