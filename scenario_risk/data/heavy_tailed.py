"""Heavy-tailed cut-in exposures with exact densities: checks for estimators under power-law tails.

The logarithms of the four cut-in parameters follow a mixture of multivariate Student-t laws, so every draw is
positive (inside the valid set) and the parameters' tails are heavier than any power in the original units. Both
presets take their location and shape from the bundled data's logarithms (mean, covariance), so they look like
cut-ins. The true collision probability of each built-in driver under each preset (truncated to the cut-in's valid
set, as the Assessor truncates every density; a far-tail draw can overflow to inf) is stored in
bundled/heavy_tailed.json, from a crude Monte Carlo of exact draws (scripts/validate/true_risk_heavy_tailed.py).

    world = LogStudentMixture.preset("t-mixture")   # 80 % t3 like the data, 20 % t2 shifted towards danger
    world.log_prob(X), world.sample(n, rng)
    world.true_probability_of("rss"), world.true_std_error_of("rss")
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from scipy import special

PRESETS = ("t-mixture", "log-t2")
TRUTH_FILE = Path(__file__).parent / "bundled" / "heavy_tailed.json"


class LogStudentMixture:
    """x with log x ~ sum_j w_j t_{df_j}(mu_j, Sigma_j) (multivariate Student-t components). Shapes: mu (k, d),
    Sigma (k, d, d) positive definite, df (k,) > 0, weights (k,) summing to 1."""

    def __init__(self, means, covs, dfs, weights):
        self.means = np.atleast_2d(np.asarray(means, dtype=float))
        self.covs = np.asarray(covs, dtype=float).reshape(len(self.means), self.means.shape[1], -1)
        self.dfs = np.asarray(dfs, dtype=float).reshape(-1)
        w = np.asarray(weights, dtype=float).reshape(-1)
        k, d = self.means.shape
        if self.covs.shape != (k, d, d) or self.dfs.shape != (k,) or w.shape != (k,):
            raise ValueError("means (k, d), covs (k, d, d), dfs (k,) and weights (k,) must agree")
        if np.any(self.dfs <= 0) or np.any(w < 0) or not math.isclose(w.sum(), 1.0):
            raise ValueError("dfs must be positive, weights non-negative and summing to 1")
        self.weights = w
        self.chol = np.linalg.cholesky(self.covs)  # raises for a covariance that is not positive definite
        self.d = d
        self.name: str | None = None  # the preset's name, where made by preset()

    @classmethod
    def preset(cls, name: str) -> "LogStudentMixture":
        from scenario_risk.data import bundled, parameters

        if name not in PRESETS:
            raise ValueError(f"unknown heavy-tailed exposure {name!r}; choose one of {', '.join(PRESETS)}")
        L = np.log(parameters(bundled()))
        mu, cov = L.mean(axis=0), np.cov(L, rowvar=False)
        if name == "t-mixture":
            # the bulk like the data (t3 with the data's covariance, which a t3 has 3 times of its shape);
            # a fifth heavier (t2) and shifted towards faster lateral moves and shorter gaps
            danger = mu + np.array([0.0, 0.0, 0.3, -0.3])
            world = cls([mu, danger], [cov / 3.0, cov / 3.0], [3.0, 2.0], [0.8, 0.2])
        else:
            world = cls([mu], [cov / 2.0], [2.0], [1.0])
        world.name = name
        return world

    def true_risk(self, driver: str) -> dict:
        """The stored record of the driver's true P under this preset (bundled/heavy_tailed.json)."""
        if self.name is None:
            raise ValueError("a true P is stored for the presets only (LogStudentMixture.preset(name))")
        record = json.loads(TRUTH_FILE.read_text(encoding="utf-8"))["true_risk"].get(self.name, {})
        if driver not in record:
            raise ValueError(f"no true P stored for driver {driver!r} under {self.name} "
                             f"(stored: {', '.join(record) or 'none'})")
        return record[driver]

    def true_probability_of(self, driver: str) -> float:
        return float(self.true_risk(driver)["probability"])

    def true_std_error_of(self, driver: str) -> float:
        return float(self.true_risk(driver)["std_error"])

    def _component_log_pdf(self, L: np.ndarray, j: int) -> np.ndarray:
        nu, d = self.dfs[j], self.d
        z = np.linalg.solve(self.chol[j], (L - self.means[j]).T)  # (d, n)
        m = np.sum(z * z, axis=0)
        log_det = float(np.sum(np.log(np.diag(self.chol[j]))))
        return (special.gammaln(0.5 * (nu + d)) - special.gammaln(0.5 * nu) - 0.5 * d * math.log(nu * math.pi)
                - log_det - 0.5 * (nu + d) * np.log1p(m / nu))

    def log_prob(self, X: np.ndarray) -> np.ndarray:
        """Exact log-density [nats] of X (n, 4) in the original units; -inf outside x > 0."""
        X = np.asarray(X, dtype=float)
        out = np.full(X.shape[0], -np.inf)
        inside = np.all(np.isfinite(X) & (X > 0), axis=1)
        if inside.any():
            L = np.log(X[inside])
            parts = [math.log(w) + self._component_log_pdf(L, j) for j, w in enumerate(self.weights) if w > 0]
            out[inside] = special.logsumexp(np.stack(parts), axis=0) - L.sum(axis=1)
        return out

    def sample(self, n: int, rng=None) -> np.ndarray:
        """n exact draws (n, 4); rng: a numpy Generator or a seed."""
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        j = rng.choice(len(self.weights), size=n, p=self.weights)
        g = rng.standard_normal((n, self.d))
        chi = np.sqrt(rng.chisquare(self.dfs[j]) / self.dfs[j])
        L = self.means[j] + np.einsum("nij,nj->ni", self.chol[j], g) / chi[:, None]
        with np.errstate(over="ignore"):
            return np.exp(L)
