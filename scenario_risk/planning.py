"""How many runs: the precision target, and the run counts planned to reach it (pure; no simulation).

A precision target rel_error asks for a 95 % half-width of rel_error * P. The crude-MC plans here serve both the
Assessor (one system under test) and `scenario_risk.compare` (several on shared draws): a pilot sizes a fresh
crude sample, grown first where its collisions are too few to plan from, and extended while some system misses
the target. The importance-sampling plans size the Assessor's final stage from a pilot of the final density.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from scenario_risk import sampling
from scenario_risk.sampling import Estimate

# method="auto": the precision it aims for when none is given (95 % half-width / P), and its default cap on runs.
AUTO_REL_ERROR = 0.05
DEFAULT_MAX_SIMULATIONS = 10_000_000
# Crude Monte Carlo runs method="auto" may spend when the default simulator (the fused FSM rollout, about a
# million runs a second) is used; a user's simulator or policy is taken to be expensive (0) unless told otherwise.
FAST_CRUDE_LIMIT = 20_000_000
# Where the crude plan from the first stage exceeds the crude limit, the first stage grows by this factor while it
# stays within this share of that limit (a plan from few collisions is far too pessimistic).
PILOT_GROWTH = 10
PILOT_SHARE = 0.05
# A crude sample, or a final importance-sampling stage, that misses the target is extended at most this many times
# less one (no extension of a crude sample smaller than MIN_EXTENSION runs).
MAX_EXTENSIONS = 12
MIN_EXTENSION = 1000
# With a precision target, a pilot of this many runs (or n_is / 5) from the final importance density sizes a fresh
# final stage, planned with PLAN_MARGIN on the pilot's variance; the final stage grows only if it misses the target.
FIRST_FINAL_RUNS = 2_000
PLAN_MARGIN = 1.2
# Fewer collisions than this in an importance-sampling stage: its standard error is itself too noisy to plan from
# (or to trust: scenario_risk.reliability).
MIN_COLLISIONS = 20


def check_rel_error(rel_error: Any) -> float | None:
    """rel_error as a float in (0, 1), or None for none; ValueError otherwise."""
    if rel_error is None:
        return None
    if isinstance(rel_error, bool) or not isinstance(rel_error, (int, float, np.floating)) or not (
        math.isfinite(rel_error) and 0 < rel_error < 1
    ):
        raise ValueError(f"rel_error must be a number between 0 and 1 (exclusive), got {rel_error!r}")
    return float(rel_error)


def meets_target(hits: int, ci: tuple[float, float], probability: float, rel_error: float) -> bool:
    """Whether an estimate with hits collisions reached its target: 95 % half-width <= rel_error * P."""
    return bool(hits and (ci[1] - ci[0]) / 2 <= rel_error * probability)


# ---------------------------------------------------------------------------------------------------------------
# Crude Monte Carlo


def crude_runs_needed(hits: int, n: int, rel_error: float, plan_level: float | None = 0.8) -> int:
    """Crude-MC runs whose 95 % half-width is rel_error * P, planned from hits in n earlier runs.

    plan_level: plan with the lower end of that two-sided exact interval (0.8: a one-sided 90 % lower bound of P),
    so that the planned sample reaches the target in most runs; None: with the point estimate (plus 5 %).
    A huge number when there is no hit (P unknown, possibly tiny).
    """
    if hits <= 0:
        return 2**62
    p = sampling.clopper_pearson(hits, n, plan_level)[0] if plan_level is not None else hits / n / 1.05
    return int(math.ceil(sampling.Z95**2 * (1 - p) / (rel_error**2 * p)))


def pilot_growth(plans: Sequence[int], limits: Sequence[int], n: int, ceiling: float) -> int:
    """Fresh crude runs to add to a pilot of n runs before its plans decide (0: they decide now).

    plans: each system's crude_runs_needed from the pilot; limits: the crude runs each may spend. Where some plan
    exceeds its limit, a pilot PILOT_GROWTH times larger decides (a plan from few pilot collisions is pessimistic:
    its lower bound of P lies far below P), unless that pilot would pass `ceiling` runs. The ceiling is the
    caller's: the Assessor's and compare's differ (the comment at the top of scenario_risk/compare.py).
    """
    more = (PILOT_GROWTH - 1) * n
    if all(p <= lim for p, lim in zip(plans, limits)) or n + more > ceiling:
        return 0
    return more


def crude_extension(hits: Sequence[int], n: int, rel_error: float, left: int) -> int:
    """Further crude runs for every system's exact interval to reach the target (0: done, or no runs left).

    hits: each system's collisions in the same n runs; left: the runs still allowed. Planned from the point
    estimate, at least MIN_EXTENSION runs (doubling the sample where a system has no collision yet).
    """
    need = 0
    for k in hits:
        lo, hi = crude_interval(k, n)
        if not (k and (hi - lo) / 2 <= rel_error * k / n):
            need = max(need, (crude_runs_needed(k, n, rel_error, plan_level=None) - n) if k else n)
    more = min(max(need, MIN_EXTENSION), left)
    return 0 if need == 0 or more <= 0 else more


def run_crude(draw: Callable[[int], Sequence[int]], n_plan: int, rel_error: float, left: int) -> int:
    """A fresh crude MC of n_plan runs (its size fixed before its draws), extended by `crude_extension` while a
    system misses the target. draw(m): simulate m fresh runs, return each system's collisions among them;
    left: the runs allowed. Returns the runs drawn.

    The Clopper-Pearson interval would be exact for a fixed size; after a data-dependent extension it is nominal:
    its coverage is measured (scripts/validate/strict_coverage.py: 94.5-96 % strictly on the cut-in's 4 exposures
    x 200 seeds).
    """
    hits: list[int] = []
    n, m = 0, min(n_plan, left)
    for _ in range(MAX_EXTENSIONS):
        new = draw(m)
        hits = [a + b for a, b in zip(hits, new)] if hits else [int(k) for k in new]
        n += m
        m = crude_extension(hits, n, rel_error, left - n)
        if m == 0:
            break
    return n


def crude_interval(hits: int, n: int) -> tuple[float, float]:
    """The crude answer's 95 % interval: Clopper-Pearson, or (0, exact one-sided upper bound) for no hit."""
    return sampling.clopper_pearson(hits, n) if hits else (0.0, sampling.zero_hits_upper(n))


# ---------------------------------------------------------------------------------------------------------------
# Importance sampling


def planned_final_runs(pilot: Estimate, n_pilot: int, rel_error: float, n_budget: int, left: int) -> int:
    """Size of a fresh final importance-sampling stage from a pilot of n_pilot runs from the same density: the
    runs whose 95 % half-width is rel_error * P at the pilot's relative variance, plus PLAN_MARGIN; the stage
    budget n_budget where the pilot has too few collisions to plan from. Never above the runs left, at least 1."""
    if pilot.n_hits < MIN_COLLISIONS:
        n = n_budget
    else:
        half = (pilot.ci[1] - pilot.ci[0]) / 2
        n = int(math.ceil(n_pilot * (half / (rel_error * pilot.probability)) ** 2 * PLAN_MARGIN))
    return max(min(n, left), 1)


def more_runs_needed(est: Estimate, n: int, rel_error: float | None, left: int) -> int:
    """Further final-stage runs for the half-width to reach rel_error * P (0: done, or no plan, or no runs left)."""
    if rel_error is None or est.n_hits == 0 or left <= 0:
        return 0
    half = (est.ci[1] - est.ci[0]) / 2
    if half <= rel_error * est.probability:
        return 0
    need = int(math.ceil(n * ((half / (rel_error * est.probability)) ** 2 * 1.1 - 1)))
    return max(min(need, left), 1)
