"""What the data alone say: the n data points simulated themselves, "k of n collide", with its exact interval.

The data are n draws of the world; simulating each once (the built-in drivers are deterministic) gives k collisions,
and k / n is an unbiased estimate of the world's P whose Clopper-Pearson interval is exact, whatever the density
estimator would have made of the data. It costs n simulations and assumes nothing about the density, so it is the
check every density-based answer is shown beside (`disagreement`).

    emp = Empirical.from_outcomes(collided)      # collided: (n,) bool
    emp.collisions, emp.n, emp.probability, emp.ci
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenario_risk import sampling


@dataclass(frozen=True)
class Empirical:
    """k collisions among the n data points simulated themselves; probability k / n, ci the exact 95 % interval."""

    collisions: int
    n: int
    excluded: int = 0  # data points outside the valid set, which cannot be simulated (left out of n)

    def __post_init__(self) -> None:
        if not (0 <= self.collisions <= self.n) or self.n < 1:
            raise ValueError(f"an empirical estimate needs 0 <= collisions <= n and n >= 1, got {self.collisions} "
                             f"of {self.n}")

    @classmethod
    def from_outcomes(cls, collided: np.ndarray, excluded: int = 0) -> "Empirical":
        """From the (n,) collision flags of the data points' own runs (and the count of those left out)."""
        r = np.asarray(collided, dtype=bool).ravel()
        return cls(int(r.sum()), int(r.size), int(excluded))

    @property
    def probability(self) -> float:
        return self.collisions / self.n

    @property
    def ci(self) -> tuple[float, float]:
        """Clopper-Pearson 95 % interval (0 collisions: [0, 1 - 0.025^(1/n)], the two-sided exact bound)."""
        return sampling.clopper_pearson(self.collisions, self.n, 0.95)

    def to_dict(self) -> dict:
        lo, hi = self.ci
        return {"collisions": self.collisions, "n": self.n, "probability": self.probability,
                "ci_low": lo, "ci_high": hi, "excluded": self.excluded}

    def line(self, events: str = "data points") -> str:
        """One readable line: "empirical (the data points simulated themselves): k of n collide, ..."."""
        lo, hi = self.ci
        left = (f"; {self.excluded} outside the valid set, which cannot be simulated, left out" if self.excluded
                else "")
        return (f"empirical (each of the {self.n} {events} in the data simulated as it is{left}): "
                f"{self.collisions} of {self.n} collide, P = {self.probability:.3g}, exact 95 % interval "
                f"[{lo:.3g}, {hi:.3g}]")


def disagreement(ci: tuple[float, float], empirical: Empirical, what: str = "the estimate's") -> str | None:
    """A one-line warning where the interval `ci` and the empirical interval do not overlap, else None."""
    lo, hi = ci
    e_lo, e_hi = empirical.ci
    if hi < e_lo or lo > e_hi:
        side = "above" if lo > e_hi else "below"
        return (f"{what} interval [{lo:.3g}, {hi:.3g}] lies {side} the empirical interval [{e_lo:.3g}, {e_hi:.3g}] "
                f"({empirical.collisions} of {empirical.n} data points collide): the density-based answer and "
                "the data disagree")
    return None
