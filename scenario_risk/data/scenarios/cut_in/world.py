"""The synthetic cut-in world: a known density over (ego_speed, cutin_speed, lateral_speed, distance).

Generative model. A cut-in is a car (probability 1 - truck_weight) or a truck (the small second mode); given the
class, four latent variables are drawn in a chain, each from a two-piece Student-t law (skewed, heavy-tailed where
real traffic is) whose mode may depend on the earlier ones:

    z = log(ego_speed)                              ~ TwoPiece(mode m_z)                     slow tail (jams)
    w = log(cutin_speed / ego_speed)                ~ TwoPiece(mode m_w + b_wz (z - z_ref))  slow cut-in tail
    u = log(lateral_speed)                          ~ TwoPiece(mode m_u)
    s = log(distance / ego_speed)   (time headway)  ~ TwoPiece(mode m_s + b_sz (z - z_ref) + b_sw w)
                                                                                               short-gap tail

so that ego_speed = e^z, cutin_speed = e^(z + w), lateral_speed = e^u, distance = e^(z + s): every draw is
positive and finite, inside the valid set of scenario.md. The map x -> (z, w, u, s) is triangular with Jacobian
determinant 1 / (ego_speed cutin_speed lateral_speed distance), so

    log p(x) = logsumexp_k [log pi_k + log p_k(z, w, u, s)] - log(ego_speed cutin_speed lateral_speed distance)

exactly. Parameters of the car class are fitted by maximum likelihood to the 297 TNO cut-ins (three parameters;
lateral speed from the literature on motorway lane changes, data.md); the truck class is set by hand: slower
cut-ins at lower lateral speed.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from scipy.special import logsumexp

from envs.params import PARAM_NAMES
from scenario_risk.data.bundle_files import bundle_files
from scenario_risk.data.two_piece import TwoPiece
from scenario_risk.data.world_facts import StoredFacts

Z_REF = math.log(26.0)
"""Reference log ego speed [log m/s] around which the conditional modes are linear."""

INF = math.inf


@dataclass(frozen=True)
class CutInClass:
    """One mixture component: the chain of conditionals of the module docstring. Modes in log units."""

    m_z: float
    z: TwoPiece
    m_w: float
    b_wz: float
    w: TwoPiece
    m_u: float
    u: TwoPiece
    m_s: float
    b_sz: float
    b_sw: float
    s: TwoPiece

    def latent_log_prob(self, Z: np.ndarray) -> np.ndarray:
        """log p(z, w, u, s) [nats]; Z: (n, 4) latent rows -> (n,)."""
        z, w, u, s = Z.T
        return (
            self.z.log_prob(z, self.m_z)
            + self.w.log_prob(w, self.m_w + self.b_wz * (z - Z_REF))
            + self.u.log_prob(u, self.m_u)
            + self.s.log_prob(s, self.m_s + self.b_sz * (z - Z_REF) + self.b_sw * w)
        )

    def sample_latent(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n exact draws of (z, w, u, s) -> (n, 4)."""
        z = self.z.sample(np.full(n, self.m_z), rng)
        w = self.w.sample(self.m_w + self.b_wz * (z - Z_REF), rng)
        u = self.u.sample(np.full(n, self.m_u), rng)
        s = self.s.sample(self.m_s + self.b_sz * (z - Z_REF) + self.b_sw * w, rng)
        return np.column_stack([z, w, u, s])


# Car class: maximum-likelihood fit to the TNO cut-ins (scripts/data/fit_data_synthetic.py), rounded; lateral speed:
# median 0.68 m/s, about 0.2-2 m/s (data.md). Spreads widened a little beyond the fit (ego speed, lateral speed,
# truck share) towards the wider highD traffic of the study.
CAR = CutInClass(
    m_z=3.328, z=TwoPiece(0.16, 0.11, df_left=3.0),
    m_w=0.105, b_wz=0.145, w=TwoPiece(0.102, 0.075, df_left=4.0, df_right=8.0),
    m_u=math.log(0.68), u=TwoPiece(0.80, 0.75),
    m_s=0.449, b_sz=-0.25, b_sw=0.0, s=TwoPiece(0.668, 0.160, df_left=4.0),
)  # fmt: skip

# Truck class: a truck pulls out in front of a faster car (cut-in about 15 % slower), slowly (0.45 m/s).
TRUCK = CutInClass(
    m_z=math.log(24.0), z=TwoPiece(0.10, 0.08),
    m_w=-0.13, b_wz=-0.5, w=TwoPiece(0.07, 0.06, df_left=6.0),
    m_u=math.log(0.45), u=TwoPiece(0.35, 0.35),
    m_s=0.25, b_sz=0.0, b_sw=0.0, s=TwoPiece(0.35, 0.30),
)  # fmt: skip

TRUCK_WEIGHT = 0.15


def to_latent(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x (n, 4) [m/s, m/s, m/s, m] -> latent (z, w, u, s) (n, 4) and log|det dlatent/dx| (n,)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        logs = np.log(X)
    z, lc, u, ld = logs.T
    Z = np.column_stack([z, lc - z, u, ld - z])
    return Z, -logs.sum(axis=1)


def from_latent(Z: np.ndarray) -> np.ndarray:
    """latent (z, w, u, s) (n, 4) -> x (n, 4) in PARAM_NAMES order."""
    z, w, u, s = Z.T
    return np.column_stack([np.exp(z), np.exp(z + w), np.exp(u), np.exp(z + s)])


@dataclass(frozen=True)
class SyntheticWorld(StoredFacts):
    """The known density behind the bundled data set, with exact `log_prob` and exact `sample`.

    Rows are (n, 4) in envs.params.PARAM_NAMES order. The entropy and the true collision probability of each
    built-in driver are read from the bundled metadata (computed by `scenario-risk data true-risk`);
    `true_probability` is the FSM's, a float that also takes a driver name (scenario_risk.data.world_facts).

    >>> world = SyntheticWorld()
    >>> X = world.sample(3, rng=0)
    >>> X.shape, world.log_prob(X).shape
    ((3, 4), (3,))
    """

    car: CutInClass = CAR
    truck: CutInClass = TRUCK
    truck_weight: float = TRUCK_WEIGHT
    names: tuple[str, ...] = field(default=PARAM_NAMES)
    scenario: ClassVar[str] = "cut-in"

    def __post_init__(self) -> None:
        if not 0.0 <= self.truck_weight < 1.0:
            raise ValueError(f"truck_weight must be in [0, 1), got {self.truck_weight!r}")

    @property
    def _classes(self) -> tuple[tuple[float, CutInClass], ...]:
        return ((1.0 - self.truck_weight, self.car), (self.truck_weight, self.truck))

    def log_prob(self, X: np.ndarray) -> np.ndarray:
        """Exact log-density [nats] at X (n, 4); -inf outside the support (any parameter <= 0); NaN rows give NaN."""
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != 4:
            raise ValueError(f"X must have shape (n, 4) {PARAM_NAMES}, got {X.shape}")
        inside = np.all(X > 0, axis=1) & np.all(np.isfinite(X), axis=1)
        out = np.full(len(X), -np.inf)
        out[np.isnan(X).any(axis=1)] = np.nan
        if inside.any():
            Z, log_det = to_latent(X[inside])
            parts = [math.log(p) + c.latent_log_prob(Z) for p, c in self._classes if p > 0]
            out[inside] = logsumexp(np.stack(parts), axis=0) + log_det
        return out

    def sample(self, n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """n exact draws (n, 4) in PARAM_NAMES order; rng: a numpy Generator or a seed."""
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        rng = np.random.default_rng(rng)
        is_truck = rng.random(n) < self.truck_weight
        Z = np.empty((n, 4))
        for mask, cls in ((~is_truck, self.car), (is_truck, self.truck)):
            Z[mask] = cls.sample_latent(int(mask.sum()), rng)
        return from_latent(Z)

    def entropy_estimate(self, n: int = 1_000_000, rng: np.random.Generator | int | None = 0) -> tuple[float, float]:
        """Monte Carlo entropy H = -E log p(X) [nats] from n exact draws; returns (estimate, standard error)."""
        lp = self.log_prob(self.sample(n, rng))
        return float(-lp.mean()), float(lp.std(ddof=1) / math.sqrt(n))

    @property
    def metadata(self) -> dict:
        """The stored facts about this world (bundled/cutins.json): entropy, true collision probabilities, ..."""
        if self != SyntheticWorld():
            raise ValueError("stored entropy and true risk belong to the default SyntheticWorld(); recompute with "
                             "scenario_risk.data.true_risk.crude_monte_carlo for another one")
        return json.loads(bundle_files("cut-in").meta.read_text())
