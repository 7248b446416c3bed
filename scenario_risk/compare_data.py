"""Drivers compared on what the data say: the smoothed estimate of each (the default of `scenario-risk compare`) and
the empirical paired counts (the data points simulated themselves, the same points for every driver).

    cmp = smoothed_comparison(X, "cut-in", ("fsm", "cc_human"), "cc_human", seed=0)   # a compare.Comparison
    emp = empirical_comparison(X, "cut-in", ("fsm", "cc_human"), "cc_human")          # driver -> EmpiricalRow

The smoothed estimate of every driver (scenario_risk.smoothed) runs on the same data points and, from the same seed,
the same neighbour draws. Its per-point values c_i are independent over the points, so the ratio
r = mean(c^d) / mean(c^ref) has the delta-method variance of log r from their per-point (co)variances:
Var(log r) = [var(c^d) / P_d^2 + var(c^ref) / P_ref^2 - 2 cov(c^d, c^ref) / (P_d P_ref)] / n, data and simulation
together. The empirical ratio k_d / k_ref on the same points takes the paired interval of `compare`
(paired_ratio_interval: the paired delta method, or exact bounds where counts are few).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from scenario_risk import sampling
from scenario_risk.compare import (DEFAULT_REFERENCE, DEFAULT_REL_ERROR, TABLE_COLUMNS, Comparison, RatioInterval,
                                   check_drivers, paired_ratio_interval, verdict)
from scenario_risk.empirical import Empirical


@dataclass(frozen=True)
class EmpiricalRow:
    """One driver on the data points: its Empirical, the paired counts with the reference, the ratio interval."""

    empirical: Empirical
    both: int
    only_driver: int
    only_reference: int
    ratio: RatioInterval | None  # None on the reference's own row

    def to_dict(self) -> dict:
        d = self.empirical.to_dict()
        d.update({"both": self.both, "only_driver": self.only_driver, "only_reference": self.only_reference})
        if self.ratio is not None:
            d.update({"ratio": _finite(self.ratio.ratio), "ratio_low": _finite(self.ratio.low),
                      "ratio_high": _finite(self.ratio.high), "ratio_method": self.ratio.method,
                      "verdict": verdict(self.ratio.low, self.ratio.high)})
        return d


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _assessors(scenario: str, drivers: Sequence[str], policies: Mapping[str, Any] | None, progress: bool = False):
    from scenario_risk.assessor import Assessor

    policies = dict(policies or {})
    return {d: Assessor(scenario=scenario, policy=policies[d], progress=progress) if d in policies
            else Assessor(scenario=scenario, driver=d, progress=progress) for d in drivers}


def empirical_comparison(X: np.ndarray, scenario: str, drivers: Sequence[str], reference: str = DEFAULT_REFERENCE,
                         policies: Mapping[str, Any] | None = None) -> dict[str, EmpiricalRow]:
    """Every driver on the data points X (n, d) of the scenario (those in its valid set), paired with the
    reference's outcomes on the same points."""
    assessors = _assessors(scenario, drivers, policies)
    X = np.asarray(X, dtype=float)
    inside = np.asarray(next(iter(assessors.values())).valid(X), dtype=bool)
    excluded = int((~inside).sum())
    hits = {d: a.simulate(X[inside])["collision"].to_numpy(dtype=bool) for d, a in assessors.items()}
    ref = hits[reference]
    out = {}
    for d, h in hits.items():
        both, only_d, only_r = int(np.sum(h & ref)), int(np.sum(h & ~ref)), int(np.sum(~h & ref))
        ratio = None if d == reference else paired_ratio_interval(both, only_d, only_r, len(h))
        out[d] = EmpiricalRow(Empirical.from_outcomes(h, excluded), both, only_d, only_r, ratio)
    return out


def per_point_ratio_interval(c: np.ndarray, c_ref: np.ndarray, z: float = sampling.Z95) -> RatioInterval:
    """mean(c) / mean(c_ref) of per-point values on the same n points, with the delta-method interval on log r."""
    n = len(c)
    p, p_ref = float(c.mean()), float(c_ref.mean())
    if not (p > 0 and p_ref > 0):
        return RatioInterval(0.0 if p_ref > 0 else math.nan, 0.0, math.inf, math.nan,
                             "no interval: an estimate of 0")
    cov = np.cov(np.stack([c, c_ref]), ddof=1)
    var_log = (cov[0, 0] / p**2 + cov[1, 1] / p_ref**2 - 2 * cov[0, 1] / (p * p_ref)) / n
    se = math.sqrt(max(var_log, 0.0))
    r = p / p_ref
    return RatioInterval(r, r * math.exp(-z * se), r * math.exp(z * se), se,
                         "paired delta method on log r (per-point values on the same data points)")


def smoothed_comparison(X: np.ndarray, scenario: str = "cut-in",
                        drivers: Sequence[str] = ("fsm", "rss", "cc_human", "reg157"),
                        reference: str = DEFAULT_REFERENCE, *, seed: int = 0,
                        rel_error: float = DEFAULT_REL_ERROR, max_simulations: int | None = None,
                        policies: Mapping[str, Any] | None = None, progress: bool = False) -> Comparison:
    """Each driver's smoothed estimate of the world's P on the data X (n, d), and its ratio to the reference's.

    The same seed for every driver: the same neighbour draws (paired). rel_error: the simulation share's target
    (scenario_risk.smoothed); max_simulations: cap per driver (default 1e7)."""
    from envs.drivers import DRIVERS
    from scenario_risk.smoothed import DEFAULT_MAX_SIMULATIONS, smoothed_estimate

    policies = dict(policies or {})
    drivers = check_drivers(drivers, reference, DRIVERS + tuple(policies))
    cap = DEFAULT_MAX_SIMULATIONS if max_simulations is None else int(max_simulations)
    assessors = _assessors(scenario, drivers, policies, progress)
    est = {d: smoothed_estimate(a.simulate, X, valid=a.valid, seed=seed, rel_error=rel_error, max_simulations=cap,
                                empirical=False) for d, a in assessors.items()}
    rows = []
    for d in drivers:
        e = est[d]
        ratio = None if d == reference else per_point_ratio_interval(e.per_point, est[reference].per_point)
        rows.append({
            "driver": d, "probability": e.probability, "std_error": e.std_error, "ci_low": e.ci[0],
            "ci_high": e.ci[1], "collisions": int(round((e.plain[0] + e.plain[1]) * e.n_data * e.draws)),
            "n_runs": e.n_simulations, "estimator": "smoothed data", "shared_draws": True,
            "target_met": e.target_met,
            "ratio": 1.0 if ratio is None else ratio.ratio, "ratio_low": math.nan if ratio is None else ratio.low,
            "ratio_high": math.nan if ratio is None else ratio.high,
            "ratio_method": "reference" if ratio is None else ratio.method,
            "verdict": "reference" if ratio is None else verdict(ratio.low, ratio.high),
        })
    table = pd.DataFrame(rows, columns=list(TABLE_COLUMNS))
    return Comparison(scenario=scenario, reference=reference, drivers=drivers, table=table,
                      n_shared=int(est[reference].n_data),
                      n_simulations=int(sum(e.n_simulations for e in est.values())),
                      seed=seed, rel_error=rel_error, estimates={},
                      how=(f"{', '.join(drivers)} each on the same {est[reference].n_data} data points and, from seed "
                           f"{seed}, the same neighbour draws (smoothed data, extrapolated to zero bandwidth; "
                           "intervals hold the data and the simulation)"))
