"""The lead-braking exposure world: a known density over (ego_speed, gap, deceleration, speed_drop).

Generative model: four latent coordinates drawn in a chain of two-piece Student-t laws
(scenario_risk.data.chain), each mode linear in the earlier ones, with the reference speed v_ref = 27 m/s:

    z = log(ego_speed)                      mode log 27 m/s (97 km/h)        slow tail (dense traffic)
    s = log(gap / ego_speed)  time headway  mode log 1.4 s - 0.3 (z - log v_ref)
    a = logit(deceleration / A_MAX)         mode logit(0.15) - 0.8 (z - log v_ref)   (1.5 m/s^2 at 27 m/s)
    r = log(speed_drop / ego_speed)         mode log 0.3 + 0.5 (a - logit 0.15) - 0.5 (z - log v_ref)

so ego_speed = e^z, gap = e^(z + s), deceleration = A_MAX / (1 + e^-a), speed_drop = e^(z + r). The map is
triangular; log|det dZ/dx| = -log(ego_speed gap speed_drop) + log A_MAX - log(deceleration (A_MAX - deceleration)).
The support is ego_speed, gap, speed_drop > 0 and 0 < deceleration < A_MAX = 10 m/s^2 (about 1 g, what tyres
on a dry road allow), inside the valid set (all > 0) with nothing truncated. speed_drop >= ego_speed is a braking
to standstill.

Sources and assumptions (docs/scenarios.md, "Exposure worlds of the R157 scenarios", has the resulting statistics):
- Parametrisation after de Gelder et al., "Risk quantification for automated driving systems in driving
  scenarios", IEEE Access 9 (2021), github ErwindeGelder/ScenarioRiskQuantification: its "leading vehicle
  decelerating" scenarios are described by the initial speed, the mean deceleration and the speed drop (at most
  the initial speed); that repository does not ship those data (its notebook reads a file it does not contain),
  so the values below are assumptions, not a fit.
- Ego speed: like the cut-in world's speeds (fitted to the TNO cut-ins, data.md: mean 26.2 m/s), mode 27 m/s
  for car following on motorways, with a heavier slow tail (congestion): median 25 m/s, p5 16.5, p95 32 m/s.
- Time headway (bumper to bumper / ego speed): motorway car-following headways are right-skewed and close to
  lognormal (e.g. Vogel, Accid. Anal. Prev. 35 (2003) 427-433, on Dutch roads; lognormal fits to highD
  car-following headways, Sustainability 18 (2026) 4003); here mode 1.4 s at 27 m/s, longer in time at low
  speed (the standstill distance): median 1.47 s, p5 0.58 s, p95 3.3 s. Cut-ins take shorter gaps (TNO median
  1.03 s, data.md).
- Deceleration: mostly comfortable braking (at 27 m/s: median 1.6 m/s^2, p5 0.5, p95 4.0), harder at low
  speed; harsh braking (> 6 m/s^2) in 0.7 % of the draws. The R157/JRC test range is 0.05-0.95 g (docs/r157.md).
- Speed drop: median 27 % of the speed (p5 7 %), larger when the braking is harder and at low speed; 4.6 % of
  the draws brake to standstill.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import expit

from scenario_risk.data.chain import Chain, Link
from scenario_risk.data.exposure_world import ExposureWorld
from scenario_risk.data.two_piece import TwoPiece

A_MAX = 10.0
"""Largest deceleration [m/s^2] of the world (support 0 < deceleration < A_MAX)."""
Z_REF = math.log(27.0)
"""Reference log ego speed [log m/s] around which the conditional modes are linear."""
A_REF = math.log(0.15 / 0.85)
"""Reference logit of the deceleration (1.5 m/s^2)."""


@dataclass(frozen=True)
class LeadBrakingCoordinates:
    """x = (ego_speed, gap, deceleration, speed_drop) <-> Z = (z, s, a, r) of the module docstring."""

    a_max: float = A_MAX

    def in_support(self, X: np.ndarray) -> np.ndarray:
        return np.all(X > 0, axis=1) & (X[:, 2] < self.a_max)

    def to_latent(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v, gap, decel, drop = np.log(X).T
        room = np.log(self.a_max - X[:, 2])
        Z = np.column_stack([v, gap - v, decel - room, drop - v])
        return Z, -(v + gap + drop) + math.log(self.a_max) - decel - room

    def from_latent(self, Z: np.ndarray) -> np.ndarray:
        z, s, a, r = Z.T
        with np.errstate(over="ignore"):  # an overflow is redrawn (exposure_world)
            return np.column_stack([np.exp(z), np.exp(z + s), self.a_max * expit(a), np.exp(z + r)])


CHAIN = Chain((
    Link(TwoPiece(0.22, 0.12, df_left=5.0), Z_REF),
    Link(TwoPiece(0.45, 0.50, df_left=5.0), math.log(1.4), ((0, -0.3, Z_REF),)),
    Link(TwoPiece(0.70, 0.80), A_REF, ((0, -0.8, Z_REF),)),
    Link(TwoPiece(0.80, 0.45, df_right=5.0), math.log(0.3), ((2, 0.5, A_REF), (0, -0.5, Z_REF))),
))  # fmt: skip

WORLD = ExposureWorld(
    "lead-braking", CHAIN, LeadBrakingCoordinates(),
    "scenario_risk.data.world('lead-braking') (scenario_risk/data/scenarios/lead_braking/world.py): a chain of two-piece "
    "Student-t laws on log ego speed, log time headway, logit deceleration / 10 m/s^2, log speed drop / speed",
)  # fmt: skip
