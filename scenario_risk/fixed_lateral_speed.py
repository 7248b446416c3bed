"""Cut-ins without a recorded lateral speed (such as the 297 TNO cut-ins): one lateral speed, fixed by the user.

The TNO table has ego_speed, cutin_speed and distance only. Rather than invent a model of the lateral speed
given the other three (the data hold nothing to fit or check one against), the user fixes one value v [m/s]
for every cut-in: the exposure density is then 3-D, over (ego_speed, cutin_speed, distance), and the risk is the
collision probability of cut-ins at lateral speed v, P(collision | lateral_speed = v). Sweeping v answers how
the risk depends on it. scenario.md's FSM reference shows that it matters: at 0.5 m/s or less the FSM avoids
every cut-in of its check table, from 0.7 m/s on it does not.

    fixed = FixedLateralSpeed(1.0)
    X3 = fixed.reduce(X4)                      # (n, 4) -> (n, 3): drop the lateral speed column
    Assessor(simulator=fixed.simulate, valid=fixed.valid).estimate(density_3d, ...)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from envs.params import PARAM_NAMES

__all__ = ["FixedLateralSpeed", "REDUCED_NAMES"]

_LATERAL = PARAM_NAMES.index("lateral_speed")
REDUCED_NAMES: tuple[str, ...] = tuple(n for n in PARAM_NAMES if n != "lateral_speed")
"""The columns of the reduced (3-D) problem: ego_speed, cutin_speed, distance."""


@dataclass(frozen=True)
class FixedLateralSpeed:
    """The cut-in with lateral_speed fixed at `value` [m/s] for every run; the parameters are REDUCED_NAMES."""

    value: float

    def __post_init__(self) -> None:
        v = self.value
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not (
            math.isfinite(v) and v > 0
        ):
            raise ValueError(f"lateral speed: expected a positive number of m/s, got {v!r}")

    def expand(self, X3: np.ndarray) -> np.ndarray:
        """(n, 3) in REDUCED_NAMES order -> (n, 4) in PARAM_NAMES order, the lateral speed inserted."""
        X3 = np.asarray(X3, dtype=float)
        if X3.ndim != 2 or X3.shape[1] != len(REDUCED_NAMES):
            raise ValueError(f"expected (n, {len(REDUCED_NAMES)}) parameters {REDUCED_NAMES}, got {X3.shape}")
        return np.insert(X3, _LATERAL, float(self.value), axis=1)

    @staticmethod
    def reduce(X4: np.ndarray) -> np.ndarray:
        """(n, 4) in PARAM_NAMES order -> (n, 3): the lateral speed column dropped."""
        return np.delete(np.asarray(X4, dtype=float), _LATERAL, axis=1)

    def simulate(self, X3: np.ndarray) -> dict:
        """The FSM cut-in (envs.rollout) at the fixed lateral speed: dict of (n,) arrays."""
        import envs

        return envs.rollout(self.expand(X3), controller="fsm")

    def valid(self, X3: np.ndarray) -> np.ndarray:
        """The cut-in's valid set on the reduced parameters: (n,) bool."""
        from envs.params import is_valid

        return is_valid(self.expand(X3))

    def describe(self) -> str:
        return (f"lateral speed fixed at {self.value:g} m/s for every cut-in (the data have none); "
                f"P is the collision probability at that lateral speed")
