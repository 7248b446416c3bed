"""The cut-out exposure world: a known density over (ego_speed, gap, lateral_speed, obstacle_distance).

Generative model: four latent coordinates drawn in a chain of two-piece Student-t laws
(scenario_risk.data.chain), each mode linear in the earlier ones, with v_ref = 27 m/s and u_ref = 0.9 m/s:

    z = log(ego_speed)                         mode log 27 m/s                 slow tail (dense traffic)
    s = log(gap / ego_speed)     time headway  mode log 1.4 s - 0.3 (z - log v_ref)
    u = log(lateral_speed)                     mode log u_ref
    q = log(obstacle_distance / ego_speed)     mode log 6 s - 0.8 (u - log u_ref)   short tail (late lane changes)

so ego_speed = e^z, gap = e^(z + s), lateral_speed = e^u, obstacle_distance = e^(z + q): every draw is
positive and finite, inside the valid set (all > 0), nothing truncated. The map is triangular in this order;
log|det dZ/dx| = -log(ego_speed gap lateral_speed obstacle_distance).

Sources and assumptions (docs/scenarios.md, "Exposure worlds of the R157 scenarios"):
- Ego speed and time headway: as the lead-braking world (scenario_risk.data.scenarios.lead_braking.world; motorway car
  following, lognormal-like headways, Vogel 2003 and highD fits).
- Lateral speed: lane changes on motorways move at about 0.2-1.8 m/s, median 0.6-0.7 m/s (data.md; the cut-in
  world uses median 0.68 m/s). A lead that leaves the lane because of a stationary vehicle is assumed to move a
  little faster: median 0.9 m/s, p5-p95 about 0.4-2 m/s (the R157/JRC test range is 0.1-2.9 m/s, docs/r157.md).
- Obstacle distance: no naturalistic distribution was available to us. Assumed: the lead starts leaving the lane
  when it would reach the stationary vehicle in e^q seconds, median 6 s at 0.9 m/s, earlier when it moves aside
  more slowly (a driver who needs longer to clear starts sooner: the slope -0.8 on u), with a heavier tail towards
  late lane changes: e^q has median 6.1 s, p5 2.05 s, and is under 3 s in 13 % of the draws. The obstacle
  distance has median 148 m (p5 47 m); the JRC sweep (2-147 m) covers the closer half, where the risk is: the
  collision probabilities hang mostly on the late tail (docs/scenarios.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenario_risk.data.chain import Chain, Link
from scenario_risk.data.exposure_world import ExposureWorld
from scenario_risk.data.two_piece import TwoPiece

Z_REF = math.log(27.0)
"""Reference log ego speed [log m/s]."""
U_REF = math.log(0.9)
"""Reference log lateral speed [log m/s]."""


@dataclass(frozen=True)
class CutOutCoordinates:
    """x = (ego_speed, gap, lateral_speed, obstacle_distance) <-> Z = (z, s, u, q) of the module docstring."""

    def in_support(self, X: np.ndarray) -> np.ndarray:
        return np.all(X > 0, axis=1)

    def to_latent(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        L = np.log(X)
        v, gap, lat, obstacle = L.T
        return np.column_stack([v, gap - v, lat, obstacle - v]), -L.sum(axis=1)

    def from_latent(self, Z: np.ndarray) -> np.ndarray:
        z, s, u, q = Z.T
        with np.errstate(over="ignore"):  # an overflow is redrawn (exposure_world)
            return np.column_stack([np.exp(z), np.exp(z + s), np.exp(u), np.exp(z + q)])


CHAIN = Chain((
    Link(TwoPiece(0.22, 0.12, df_left=5.0), Z_REF),
    Link(TwoPiece(0.45, 0.50, df_left=5.0), math.log(1.4), ((0, -0.3, Z_REF),)),
    Link(TwoPiece(0.50, 0.50), U_REF),
    Link(TwoPiece(0.40, 0.45, df_left=4.0), math.log(6.0), ((2, -0.8, U_REF),)),
))  # fmt: skip

WORLD = ExposureWorld(
    "cut-out", CHAIN, CutOutCoordinates(),
    "scenario_risk.data.world('cut-out') (scenario_risk/data/scenarios/cut_out/world.py): a chain of two-piece Student-t "
    "laws on log ego speed, log time headway, log lateral speed, log time of the lead to the stationary vehicle",
)  # fmt: skip
