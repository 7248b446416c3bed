"""The collision probability under a given density to a stated relative error: sequential crude Monte Carlo.

The study puts this "accurate P" beside every paper-procedure estimate, under the same fitted density, so that
two errors separate: density error = accurate P against the true P (what the density gets wrong), estimator
error = paper P against accurate P (what the one-stage importance sampling adds). Crude MC needs no importance
density, so its error is exactly binomial and its interval exact (Clopper-Pearson).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import stats

from scenario_risk.sampling import Density, clopper_pearson, sample_valid

__all__ = ["AccurateP", "accurate_probability", "runs_needed"]

_MAX_CHUNK = 2_000_000  # draws per sampling call: memory O(chunk d) floats


@dataclass(frozen=True)
class AccurateP:
    """Crude-MC collision probability: probability = collisions / runs, std_error = sqrt(P (1 - P) / runs),
    ci (exact Clopper-Pearson), target_met (False: stopped at max_runs before the relative half-width was
    reached), and where the time went [s]: sample_s (drawing valid parameters), simulate_s (the simulator)."""

    probability: float
    std_error: float
    ci: tuple[float, float]
    collisions: int
    runs: int
    tries: int
    target_met: bool
    sample_s: float
    simulate_s: float

    @property
    def relative_half_width(self) -> float:
        """Half the interval's width over P (inf without a collision)."""
        if self.collisions == 0:
            return math.inf
        return 0.5 * (self.ci[1] - self.ci[0]) / self.probability


def runs_needed(p: float, rel_half_width: float, level: float = 0.95) -> int:
    """Crude-MC runs whose normal-approximation half-width is rel_half_width x p: (z / r)^2 (1 - p) / p."""
    z = stats.norm.ppf(0.5 + level / 2)
    return int(math.ceil((z / rel_half_width) ** 2 * (1.0 - p) / p))


def accurate_probability(
    density: Density,
    rng: np.random.Generator,
    *,
    simulate: Callable[[np.ndarray], dict] | None = None,
    valid: Callable[[np.ndarray], np.ndarray] | None = None,
    rel_half_width: float = 0.03,
    level: float = 0.95,
    first_runs: int = 100_000,
    max_runs: int = 50_000_000,
) -> AccurateP:
    """P(collision) under `density` truncated to the valid set, by crude MC in chunks until the exact
    (Clopper-Pearson) `level` interval's half-width is at most rel_half_width x P, or max_runs runs.

    density: log_prob / sample; simulate: X (n, d) -> dict or frame with a boolean `collision` (default: the
    cut-in FSM, envs.rollout); valid: X -> (n,) bool (default: the cut-in's valid set). Each chunk is sized
    from the estimate so far (the runs the target needs, plus 5 %), at most 4 x the runs so far, so the number of
    runs lands close to the minimum without a fixed guess of P.
    """
    if not 0.0 < rel_half_width < 1.0:
        raise ValueError(f"rel_half_width: expected a value in (0, 1), got {rel_half_width!r}")
    if first_runs < 1 or max_runs < first_runs:
        raise ValueError(f"first_runs ({first_runs}) must be >= 1 and <= max_runs ({max_runs})")
    if simulate is None or valid is None:
        import envs
        from envs.params import is_valid

        simulate = simulate or envs.rollout
        valid = valid or is_valid
    k = n = tries = 0
    sample_s = simulate_s = 0.0
    step = first_runs
    while True:
        left = step
        while left > 0:
            m = min(left, _MAX_CHUNK)
            t = time.perf_counter()
            X, used = sample_valid(density, m, rng, valid)
            sample_s += time.perf_counter() - t
            t = time.perf_counter()
            k += int(np.count_nonzero(np.asarray(simulate(X)["collision"], dtype=bool)))
            simulate_s += time.perf_counter() - t
            n, tries, left = n + m, tries + used, left - m
        lo, hi = clopper_pearson(k, n, level)
        p = k / n
        met = k > 0 and 0.5 * (hi - lo) <= rel_half_width * p
        if met or n >= max_runs:
            break
        need = runs_needed(max(p, 1.0 / n), rel_half_width, level)  # no collision yet: grow geometrically
        step = int(min(max(1.05 * need - n, 0.05 * n, 1000), 4 * n, max_runs - n))
    se = math.sqrt(p * (1.0 - p) / n)
    return AccurateP(probability=p, std_error=se, ci=(float(lo), float(hi)), collisions=k, runs=n, tries=tries,
                     target_met=bool(met), sample_s=sample_s, simulate_s=simulate_s)
