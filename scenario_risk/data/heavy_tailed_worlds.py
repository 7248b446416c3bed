"""Heavy-tailed exposures of lead braking and the cut-out: each world's own law with a Student-t (2 dof) outlier side.

Real data have outlying events (a very long gap, a speed drop of 600 m/s) that the exposure worlds
(scenario_risk.data.scenarios.lead_braking.world, scenario_risk.data.scenarios.cut_out.world) almost never draw: their latent links are two-piece laws
with normal or 4-5 dof halves. Here two links of each world keep their mode, their slopes on the earlier coordinates
and their two scales, and the right half (large values) becomes Student-t with 2 degrees of freedom (infinite
variance: a power-law tail in the log, heavier than any power in the original units):

- lead braking: the time headway (very long gaps) and the speed drop / speed (large speed drops),
- cut-out: the time headway (very long gaps) and the lead's time to the stationary vehicle (far obstacles).

Every other half keeps the world's law: the short headways and late lane changes that hold the risk, the speed,
the lateral speed, and the logit deceleration (0 < deceleration < 10 m/s^2 is a tyre limit, not a measurement).
Why these sides (measured on data-set seeds 0-2: scripts/investigations/heavy_tailed_worlds_design.py, raw
output docs/benchmarks/heavy_tailed_worlds_design.txt): with t2 on both halves of every log coordinate (the cut-in
log-t2's analogue) the fattened danger side raised the true P 1.9-15 x (lead braking) and 2.2-3.1 x (cut-out), and
the plain KDE was then 0.96-2.3 x it; the cut-in's presets already test tail mass in the failure set. With the
outlying side heavy the true P stays 0.87-1.04 x the world's (the stored values: 0.87-0.97 x) while the plain
KDE's leave-one-out bandwidth sits at the top of its search bracket (1.753 in scaled units, against 0.38-1.39 on
the worlds' own data) and its P is 2.4-26 x the truth: the failure mode of issue 22, outliers that set the
bandwidth.

Valid set, by construction: link k's deviation from its conditional mode is truncated to |Z_k - mode_k| <= B_k
(`BoundedTwoPiece`), with B_k chosen so that every point of the truncated latent box maps to a finite, positive
parameter row and a deceleration strictly below 10 m/s^2 in float64 (`BOUNDS_DOC`). The deviation of each link is
independent of the earlier coordinates, so its normalising constant is a constant (two Student-t tail areas), and

    log p(x) = sum_k [log p_k(Z_k | mode_k) - log mass_k] + log |det dZ/dx|,   Z = T(x),

exactly, -inf outside the box; `sample` draws each link by redrawing the rare deviation beyond B_k (exact).
Nothing falls outside the valid set and nothing is redrawn afterwards. The truncated mass is at most 8.5e-5 per
link (a t2 half beyond 80-100 scales), so the laws are the untruncated ones to that relative amount.

    w = heavy_world("heavy-lead-braking")    # or "heavy-cut-out"
    w.log_prob(X), w.sample(n, rng)          # X (n, 4) in the scenario's param_names order, SI units
    w.true_probability_of("rss"), w.true_std_error_of("rss")   # stored in bundled/heavy_tailed.json
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from scenario_risk.data.scenarios.lead_braking import world as lead_braking_world
from scenario_risk.data.scenarios.cut_out import world as cut_out_world
from scenario_risk.data.chain import Chain, Link
from scenario_risk.data.exposure_world import ExposureWorld
from scenario_risk.data.two_piece import TwoPiece

HEAVY_DF = 2.0
"""Degrees of freedom of both halves of every log-coordinate link."""
HEAVY_WORLDS = ("heavy-lead-braking", "heavy-cut-out")
"""The preset names; each is a data source of scripts/validate/validate_world.py."""
BOUNDS_DOC = """Bounds |Z_k - mode_k| <= B_k [latent units] and why they keep every draw valid in float64.

lead braking, B = (20, 40, 10, 40) on (z, s, a, r): |z - log 27| <= 20; z + s = log 37.8 + 0.7 (z - log 27) + ds
within +-54; a within logit 0.15 +- (0.8 * 20 + 10 = 26), so 10 expit(a) lies in [9e-12, 10 - 2e-10]; z + r =
log 8.1 + 0.5 (z - log 27) + 0.5 (a - logit 0.15) + dr within +-63. Every exponent is far inside (-745, 709).
cut-out, B = (20, 40, 40, 40) on (z, s, u, q): z + s within log 37.8 +- 54; u within log 0.9 +- 40; z + q =
log 162 + (z - log 27) - 0.8 (u - log 0.9) + dq within +-92."""


@dataclass(frozen=True)
class BoundedTwoPiece:
    """A two-piece law (scenario_risk.data.two_piece) truncated to |x - mode| <= bound, renormalised.

    The deviation x - mode has the same law whatever the mode, so the kept mass is one constant.

    >>> d = BoundedTwoPiece(TwoPiece(1.0, 1.0), 1.959963984540054)   # the standard normal within +-1.96
    >>> round(math.exp(d.log_mass), 6)
    0.95
    """

    law: TwoPiece
    bound: float

    def __post_init__(self) -> None:
        if not self.bound > 0:
            raise ValueError(f"BoundedTwoPiece.bound must be > 0, got {self.bound!r}")

    @staticmethod
    def _sf(z: np.ndarray | float, df: float) -> np.ndarray:
        """Upper tail P(T > z) of the standard Student-t (df = inf: the normal)."""
        return stats.norm.sf(z) if math.isinf(df) else stats.t.sf(z, df)

    @property
    def log_mass(self) -> float:
        """log P(|x - mode| <= bound) under the untruncated law."""
        w = self.law.weight_left
        out = (w * self._sf(self.bound / self.law.scale_left, self.law.df_left)
               + (1 - w) * self._sf(self.bound / self.law.scale_right, self.law.df_right))
        return float(np.log1p(-2.0 * out))

    def cdf(self, deviation: np.ndarray) -> np.ndarray:
        """P(x - mode <= deviation) [shape of deviation]: the oracle of the sampler's tests."""
        t = np.clip(np.asarray(deviation, dtype=float), -self.bound, self.bound)
        w, law = self.law.weight_left, self.law
        lo_l = self._sf(self.bound / law.scale_left, law.df_left)
        left = np.where(t < 0, 2 * w * (self._sf(-t / law.scale_left, law.df_left) - lo_l), 2 * w * (0.5 - lo_l))
        right = np.where(t > 0, 2 * (1 - w) * (0.5 - self._sf(t / law.scale_right, law.df_right)), 0.0)
        return (left + right) / math.exp(self.log_mass)

    def log_prob(self, x: np.ndarray, mode: np.ndarray | float) -> np.ndarray:
        """Log-density [nats] at x given the mode (broadcasts); -inf beyond the bound."""
        out = self.law.log_prob(x, mode) - self.log_mass
        return np.where(np.abs(x - mode) <= self.bound, out, -np.inf)

    def sample(self, mode: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One exact draw per entry of `mode` (n,): the law's draw, redrawn where it lies beyond the bound."""
        mode = np.asarray(mode, dtype=float)
        x = self.law.sample(mode, rng)
        out = np.abs(x - mode) > self.bound
        while out.any():  # at most 8.5e-5 of the draws for the bounds used here
            x[out] = self.law.sample(mode[out], rng)
            out[out] = np.abs(x[out] - mode[out]) > self.bound
        return x


def heavier_right(law: TwoPiece, bound: float, df: float = HEAVY_DF) -> BoundedTwoPiece:
    """The law with its right half Student-t of df degrees of freedom (scales and left half kept), within +-bound."""
    return BoundedTwoPiece(TwoPiece(law.scale_left, law.scale_right, df_left=law.df_left, df_right=df), bound)


def _heavy_chain(chain: Chain, bounds: tuple[float, ...], heavy: tuple[bool, ...]) -> Chain:
    links = []
    for link, bound, h in zip(chain.links, bounds, heavy, strict=True):
        law = heavier_right(link.law, bound) if h else BoundedTwoPiece(link.law, bound)
        links.append(Link(law, link.mode, link.given))  # type: ignore[arg-type]  # a law with log_prob and sample
    return Chain(tuple(links))


@dataclass(frozen=True)
class HeavyTailedWorld(ExposureWorld):
    """An ExposureWorld whose stored facts (true P per driver) live in bundled/heavy_tailed.json under `preset`."""

    preset: str = ""

    @property
    def metadata(self) -> dict:
        from scenario_risk.data.heavy_tailed import TRUTH_FILE

        stored = json.loads(TRUTH_FILE.read_text(encoding="utf-8"))
        meta = dict(stored.get("presets", {}).get(self.preset, {}))
        meta["true_risk_by_driver"] = stored["true_risk"].get(self.preset, {})
        return meta

    def true_risk(self, driver: str = "fsm") -> dict:
        records = self.metadata["true_risk_by_driver"]
        if driver not in records:
            raise ValueError(f"no true P stored for driver {driver!r} under {self.preset} (stored: "
                             f"{', '.join(records) or 'none'}; scripts/validate/true_risk_heavy_tailed.py "
                             f"--scenario {self.scenario})")
        return dict(records[driver])


@dataclass(frozen=True)
class HeavyPreset:
    """A heavy-tailed variant of a scenario's exposure world: its latent bounds B_k (BOUNDS_DOC), which links get
    the t2 right half, and the variant in words."""

    base: ExposureWorld
    bounds: tuple[float, ...]
    heavy: tuple[bool, ...]
    described: str

    def build(self, name: str) -> HeavyTailedWorld:
        return HeavyTailedWorld(self.base.scenario, _heavy_chain(self.base.chain, self.bounds, self.heavy),
                                self.base.coordinates,
                                f"heavy_world('{name}') (scenario_risk/data/heavy_tailed_worlds.py): {self.described}",
                                preset=name)


PRESETS: dict[str, HeavyPreset] = {
    "heavy-lead-braking": HeavyPreset(lead_braking_world.WORLD, (20.0, 40.0, 10.0, 40.0), (False, True, False, True),
                                      "the lead-braking world with a t2 right half on the log time headway and the "
                                      "log speed drop / speed"),
    "heavy-cut-out": HeavyPreset(cut_out_world.WORLD, (20.0, 40.0, 40.0, 40.0), (False, True, False, True),
                                 "the cut-out world with a t2 right half on the log time headway and the log time "
                                 "to the stationary vehicle"),
}
"""The heavy-tailed worlds by preset name, one line each (HEAVY_WORLDS)."""


def _build(name: str) -> HeavyTailedWorld:
    if name not in PRESETS:
        raise ValueError(f"unknown heavy-tailed world {name!r}; choose one of {', '.join(HEAVY_WORLDS)}")
    return PRESETS[name].build(name)


def heavy_world(name: str) -> HeavyTailedWorld:
    """The heavy-tailed world of that name (HEAVY_WORLDS)."""
    return _build(name)


def latent_deviations(w: ExposureWorld, X: np.ndarray) -> np.ndarray:
    """(n, d) deviations Z_k - mode_k(Z_<k) of rows X in the support: independent, link k's law each."""
    Z, _ = w.coordinates.to_latent(np.asarray(X, dtype=float))
    return np.column_stack([Z[:, k] - link.mode_given(Z) for k, link in enumerate(w.chain.links)])
