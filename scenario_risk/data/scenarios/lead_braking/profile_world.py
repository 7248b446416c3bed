"""The exposure world of lead braking with a braking profile: an exact density over the 4 + K parameters
(ego_speed, gap, deceleration, speed_drop, profile_1, ..., profile_K), K = 4, 8, 16, whose 4-D marginal is
world("lead-braking") exactly.

    p(x, c) = p_lead_braking(x) * N(c; location(x), scale(x)^2 Sigma_K)

x = the base parameters, drawn from scenario_risk.data.scenarios.lead_braking.world.WORLD (the same draws for the same
seed: `sample` draws x first from the generator, then the coefficients); c = the K cosine coefficients of the
lead's braking profile (envs.scenarios.lead_braking.profile: deceleration(t) = deceleration * h(u)^2 / mean h^2,
h(u) = 1 + sum_k c_k cos(k pi u), u = t / T). Every real c is a valid braking (never speeding up, the mean
deceleration and the speed drop kept), so the Gaussian needs no truncation and the density is exact:
log p = log p_lead_braking(x) + log N(c; ...), and integrating c out gives p_lead_braking.

Conditional law of the coefficients (values are assumptions, not a fit; sources in docs/r157.md, "Lead braking
with a braking profile"): with q = deceleration / A_MAX (A_MAX = 10 m/s^2, the base world's largest deceleration)
and a = logit q, the base world's latent deceleration coordinate,

    c | x ~ N((1 - q) mu(a), (1 - q)^2 Sigma_K),   mu_1 = 0.05 + 0.10 (a - a_ref),  mu_2 = -0.40,  mu_k = 0 (k >= 3)

- the shape scales with 1 - q: a harsh braking is friction-limited, a plateau near the tyres' limit (c -> 0, the
  constant deceleration of today's scenario), so its peak stays below A_MAX; a comfortable braking has the full
  shape: a bell (mu_2 < 0: low at the start and the end, as recorded braking is), front-loaded the more the harder
  it brakes (mu_1 grows with a around a_ref = logit 0.15, 1.5 m/s^2);
- Sigma_K: standard deviations SIGMA_1 / k (variances falling as k^-2: the speed profile's own coefficients,
  ~ c_k / k, as k^-4, a speed with a continuous, jerk-limited acceleration), correlations RHO^|j - k| (what a
  fixed cosine basis leaves correlated where recorded profiles' own SVD basis would not);
- Sigma_K is the leading K x K block of Sigma_16 and the normals are drawn coefficient by coefficient, so the
  first K coefficients of the K = 16 world are the K world, draw for draw, for the same seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import solve_triangular

from scenario_risk.data.exposure_world import ExposureWorld
from scenario_risk.data.scenarios.lead_braking.world import A_MAX, A_REF
from scenario_risk.data.scenarios.lead_braking.world import WORLD as LEAD_BRAKING_WORLD
from scenario_risk.data.world_facts import StoredFacts

K_MAX = 16
SIGMA_1 = 0.20
"""Standard deviation of profile_1 (dimensionless); profile_k has SIGMA_1 / k."""
RHO = 0.3
"""Correlation of neighbouring coefficients; RHO^|j - k| between profile_j and profile_k."""
MEAN_1 = (0.05, 0.10)
"""mu_1 = MEAN_1[0] + MEAN_1[1] (a - a_ref): front-loading grows with the deceleration."""
MEAN_2 = -0.40
"""mu_2: a bell."""


def covariance(K: int) -> np.ndarray:
    """Sigma_K (K, K): standard deviations SIGMA_1 / k, correlations RHO^|j - k|."""
    k = np.arange(1, K + 1)
    sd = SIGMA_1 / k
    return np.outer(sd, sd) * RHO ** np.abs(k[:, None] - k[None, :])


@dataclass(frozen=True)
class ProfileWorld(StoredFacts):
    """Exact density over the lead-braking-k{K} parameters (SI units, profile coefficients dimensionless).

    >>> w = ProfileWorld(4)
    >>> X = w.sample(3, 0)
    >>> X.shape, bool(np.allclose(X[:, :4], w.base.sample(3, 0)))
    ((3, 8), True)
    """

    K: int
    base: ExposureWorld = LEAD_BRAKING_WORLD
    _chol: np.ndarray = field(init=False, repr=False, compare=False)
    _chol_inv: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.K, (int, np.integer)) and 1 <= self.K <= K_MAX):
            raise ValueError(f"K must be a whole number in 1..{K_MAX}, got {self.K!r}")
        chol = np.linalg.cholesky(covariance(int(self.K)))
        object.__setattr__(self, "_chol", chol)
        object.__setattr__(self, "_chol_inv", solve_triangular(chol, np.eye(int(self.K)), lower=True))

    @property
    def scenario(self) -> str:
        return f"lead-braking-k{self.K}"

    @property
    def names(self) -> tuple[str, ...]:
        return self.base.names + tuple(f"profile_{k}" for k in range(1, self.K + 1))

    @property
    def model(self) -> str:
        return (f"scenario_risk.data.world('{self.scenario}') (scenario_risk/data/scenarios/lead_braking/profile_world.py): "
                f"world('lead-braking') x a Gaussian of the {self.K} braking-profile coefficients given the deceleration "
                "q = deceleration / 10 m/s^2: mean (1 - q) mu(logit q), covariance (1 - q)^2 Sigma (standard "
                "deviations 0.2 / k, correlations 0.3^|j-k|)")

    @property
    def covariance(self) -> np.ndarray:
        return covariance(int(self.K))

    def location_scale(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((1 - q) mu(a) (n, K), 1 - q (n,)) of the coefficients given base parameters X (n, >= 4) inside the base
        support: c = location + scale * (L eps), L L^T = Sigma_K."""
        mu, scale = self._mean_and_scale(X)
        location = np.zeros((len(scale), self.K))
        location[:, : mu.shape[1]] = scale[:, None] * mu
        return location, scale

    def _mean_and_scale(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(mu (n, min(K, 2)): the coefficients' means before scaling, the others are 0; 1 - q (n,))."""
        decel = np.asarray(X, dtype=np.float64)[:, 2]
        a = np.log(decel) - np.log(A_MAX - decel)  # logit q: the base world's latent deceleration coordinate
        mu = np.empty((len(decel), min(self.K, 2)))
        mu[:, 0] = MEAN_1[0] + MEAN_1[1] * (a - A_REF)
        if self.K >= 2:
            mu[:, 1] = MEAN_2
        return mu, 1.0 - decel / A_MAX

    def conditional_log_prob(self, X: np.ndarray) -> np.ndarray:
        """log N(c; (1 - q) mu, (1 - q)^2 Sigma_K) [nats] of rows X (n, 4 + K) with base parameters inside the base
        support."""
        mu, scale = self._mean_and_scale(X)
        R = X[:, 4:] / scale[:, None]
        R[:, : mu.shape[1]] -= mu
        Y = R @ self._chol_inv.T  # rows L^-1 (c / scale - mu)
        log_det = float(np.sum(np.log(np.diag(self._chol))))
        return (-0.5 * np.einsum("nk,nk->n", Y, Y) - log_det - self.K * np.log(scale)
                - 0.5 * self.K * math.log(2 * math.pi))

    def log_prob(self, X: np.ndarray) -> np.ndarray:
        """Exact log-density [nats] at X (n, 4 + K); -inf outside the support; NaN rows give NaN."""
        X = np.asarray(X, dtype=np.float64)
        d = 4 + self.K
        if X.ndim != 2 or X.shape[1] != d:
            raise ValueError(f"X must have shape (n, {d}) {self.names} for the {self.scenario} world, got {X.shape}")
        out = self.base.log_prob(X[:, :4])
        coeffs = X[:, 4:]
        out[np.isnan(coeffs).any(axis=1)] = np.nan
        out[~np.isnan(out) & ~np.isfinite(coeffs).all(axis=1)] = -np.inf
        inside = np.isfinite(out)
        if inside.any():
            out[inside] += self.conditional_log_prob(X[inside])
        return out

    def sample(self, n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """n exact draws (n, 4 + K); the base columns are world("lead-braking").sample(n, rng)'s draws."""
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        rng = np.random.default_rng(rng)
        X = self.base.sample(n, rng)
        eps = np.empty((self.K, n))
        for k in range(self.K):  # one coefficient at a time: the first K of any larger world are these
            eps[k] = rng.standard_normal(n)
        mu, scale = self._mean_and_scale(X)
        out = np.empty((n, 4 + self.K))
        out[:, :4] = X
        out[:, 4:] = (self._chol @ eps).T
        out[:, 4 : 4 + mu.shape[1]] += mu
        out[:, 4:] *= scale[:, None]
        return out

    def entropy_estimate(self, n: int = 1_000_000, rng: np.random.Generator | int | None = 0) -> tuple[float, float]:
        """Monte Carlo entropy H = -E[log p(X)] [nats] from n exact draws; returns (estimate, standard error)."""
        lp = self.log_prob(self.sample(n, rng))
        return float(-lp.mean()), float(lp.std(ddof=1) / np.sqrt(n))

    @property
    def metadata(self) -> dict:
        """The stored facts about this world (its bundled JSON): data file, entropy, true P per driver."""
        import json

        from scenario_risk.data.bundle_files import bundle_files

        if self != WORLDS[self.scenario]:
            raise ValueError(f"stored entropy and true risk belong to the default world('{self.scenario}'); recompute "
                             "with scenario_risk.data.true_risk.crude_monte_carlo for another one")
        return json.loads(bundle_files(self.scenario).meta.read_text())


WORLDS: dict[str, ProfileWorld] = {f"lead-braking-k{K}": ProfileWorld(K) for K in (4, 8, 16)}
"""The default world of each braking-profile scenario (scenario_risk.data.world(name))."""
