"""An exposure world of an R157 scenario: a known density with exact `log_prob` and exact `sample`.

A world is a chain of conditionals on latent coordinates (scenario_risk.data.chain) and a triangular bijection
from the scenario's parameters to those coordinates (log or logit coordinates, defined with each world:
scenario_risk.data.scenarios.lead_braking.world, scenario_risk.data.scenarios.cut_out.world). With Z = T(x),

    log p(x) = log p_chain(T(x)) + log |det dT/dx|

exactly, and x = T^-1(Z) of exact chain draws are exact draws. T^-1 maps the whole latent space into the
scenario's valid set (spec.is_valid); the support is exactly T^-1 of R^d (for a logit coordinate an open
interval inside the valid set, e.g. 0 < deceleration < its maximum), and `log_prob` is -inf outside it.

Floating point: a latent draw so far out that exp() under- or overflows (a parameter of 0 or inf, outside the
valid set) has probability below 1e-12 per draw with the tails used here; `sample` redraws such rows, which
changes the density by that relative amount at most and keeps every returned row inside the valid set.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from envs.scenarios import get_scenario
from scenario_risk.data.chain import Chain
from scenario_risk.data.world_facts import StoredFacts


class Coordinates(Protocol):
    """The bijection between a scenario's parameters x (n, d) and the latent rows Z (n, d)."""

    def in_support(self, X: np.ndarray) -> np.ndarray:
        """(n,) bool: rows of finite X inside the support (the image of the latent space)."""

    def to_latent(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Z (n, d) and log |det dZ/dx| (n,) of rows inside the support."""

    def from_latent(self, Z: np.ndarray) -> np.ndarray:
        """x (n, d) in the scenario's parameter order."""


@dataclass(frozen=True)
class ExposureWorld(StoredFacts):
    """Exact density over the parameters of `scenario` (its param_names order, SI units).

    The stored facts (entropy, true P per driver: scenario_risk.data.world_facts) belong to the default world of
    the scenario, `scenario_risk.data.world(scenario)`.
    """

    scenario: str
    chain: Chain
    coordinates: Coordinates
    model: str = ""

    def __post_init__(self) -> None:
        spec = get_scenario(self.scenario)
        if self.chain.dim != len(spec.param_names):
            raise ValueError(f"the {self.scenario} world needs {len(spec.param_names)} links, got {self.chain.dim}")

    @property
    def names(self) -> tuple[str, ...]:
        return get_scenario(self.scenario).param_names

    def log_prob(self, X: np.ndarray) -> np.ndarray:
        """Exact log-density [nats] at X (n, d); -inf outside the support; NaN rows give NaN."""
        X = np.asarray(X, dtype=np.float64)
        d = len(self.names)
        if X.ndim != 2 or X.shape[1] != d:
            raise ValueError(f"X must have shape (n, {d}) {self.names} for the {self.scenario} world, got {X.shape}")
        out = np.full(len(X), -np.inf)
        nan = np.isnan(X).any(axis=1)
        out[nan] = np.nan
        finite = np.isfinite(X).all(axis=1)
        inside = np.zeros(len(X), dtype=bool)
        inside[finite] = self.coordinates.in_support(X[finite])
        if inside.any():
            Z, log_det = self.coordinates.to_latent(X[inside])
            out[inside] = self.chain.log_prob(Z) + log_det
        return out

    def sample(self, n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """n exact draws (n, d), every row inside the scenario's valid set; rng: a numpy Generator or a seed."""
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        rng = np.random.default_rng(rng)
        spec = get_scenario(self.scenario)
        X = self.coordinates.from_latent(self.chain.sample(n, rng))
        bad = ~(spec.is_valid(X) & self.coordinates.in_support(X))
        while bad.any():  # probability < 1e-12 per row (module docstring)
            X[bad] = self.coordinates.from_latent(self.chain.sample(int(bad.sum()), rng))
            bad = ~(spec.is_valid(X) & self.coordinates.in_support(X))
        return X

    def entropy_estimate(self, n: int = 1_000_000, rng: np.random.Generator | int | None = 0) -> tuple[float, float]:
        """Monte Carlo entropy H = -E[log p(X)] [nats] from n exact draws; returns (estimate, standard error)."""
        lp = self.log_prob(self.sample(n, rng))
        return float(-lp.mean()), float(lp.std(ddof=1) / np.sqrt(n))

    @property
    def metadata(self) -> dict:
        """The stored facts about this world (its bundled JSON): data file, entropy, true P per driver."""
        import json

        from scenario_risk.data.bundle_files import bundle_files
        from scenario_risk.data.worlds import world

        if self != world(self.scenario):
            raise ValueError(f"stored entropy and true risk belong to the default world('{self.scenario}'); recompute "
                             "with scenario_risk.data.true_risk.crude_monte_carlo for another one")
        return json.loads(bundle_files(self.scenario).meta.read_text())
