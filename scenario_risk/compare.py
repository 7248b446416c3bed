"""Comparing drivers in one scenario: P(collision) of each, and its ratio to a reference driver with an interval.

    from scenario_risk.compare import compare
    cmp = compare(density, scenario="cut-in", drivers=("fsm", "rss", "cc_human", "reg157"), seed=0)
    cmp.table          # driver, probability, ci_low, ci_high, ratio, ratio_low, ratio_high, verdict, ...
    print(cmp.summary())

The R157 question is whether a system is at least as safe as the careful and competent human driver (the
`cc_human` reference): with r = P(driver) / P(reference), "yes" at 95 % when the interval's upper bound is <= 1,
"no" when its lower bound is > 1, "undecided" otherwise.

How the draws are shared (`pairing="auto"`, the default). The fused rollouts of the built-in drivers run about a
million scenarios a second, so a crude Monte Carlo is affordable wherever P is not tiny. Then every driver is
simulated on the **same** parameter draws (common random numbers): a first stage of n_mc shared draws plans the
runs that the precision target needs for every driver of the group (`planning.crude_runs_needed`; where a plan
from few pilot collisions exceeds the crude limit, the pilot grows tenfold, up to 5 % of that limit), and a fresh
shared sample of that size (the largest of the plans) gives each driver's P with its exact Clopper-Pearson
interval. Drivers whose plan exceeds the crude limit (P too small for crude MC) get their own estimate from
`Assessor.estimate` (adaptive importance sampling), from seeds derived from `seed`.

The ratio's interval (95 %):

- paired (both drivers on the shared draws): with n shared runs, a = collisions of the driver, b = of the
  reference, and d = the discordant runs (one of the two collides, the other not), the delta method on log r with
  the paired covariance gives Var(log r_hat) = (1 - p_d)/(n p_d) + (1 - p_r)/(n p_r) - 2 (p_11 - p_d p_r)/(n p_d p_r)
  = d / (a b), and the interval exp(log r_hat +- 1.96 sqrt(d / (a b))). Positively correlated outcomes (the same
  hard scenarios defeat both drivers) make d small and the interval narrow, narrower than independent estimates of
  the same sizes give ((1 - p_d)/a + (1 - p_r)/b). Where it rests on few counts (a, b or d below
  MIN_RATIO_COUNTS) the interval is the conservative one from the two exact intervals at 97.5 % each,
  [lo_d / hi_r, hi_d / lo_r] (Bonferroni: >= 95 % whatever the dependence);
- independent (a driver estimated on its own): the delta method on log r with independent estimates,
  Var(log r_hat) = (se_d / p_d)^2 + (se_r / p_r)^2; an estimate of 0 gives the bounds of the two 95 % intervals
  ([lo_d / hi_r, hi_d / lo_r], joint coverage >= 90 %, flagged).

The coverage of both constructions is measured against brute-force truths in scripts/validate/validate_compare.py
(docs/benchmarks/compare_coverage*.txt) and on an analytic problem in tests/test_compare.py.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from scenario_risk import sampling
from scenario_risk.planning import (DEFAULT_MAX_SIMULATIONS, PILOT_SHARE, check_rel_error, crude_interval,
                                    crude_runs_needed, meets_target, pilot_growth, run_crude)
from scenario_risk.sampling import Density

PAIRINGS = ("auto", "independent")
DEFAULT_REFERENCE = "cc_human"
DEFAULT_REL_ERROR = 0.05
# Below this many collisions of either driver, or discordant runs, the paired delta method is not trusted: the
# conservative interval from the two exact intervals takes its place.
MIN_RATIO_COUNTS = 10
# The run counts (the shared pilot's growth, the shared sample's size and extensions) follow scenario_risk.planning,
# as the Assessor's do, but for one rule: when the pilot stops growing (`pilot_growth`'s ceiling). With n pilot runs
# and cap = max_simulations, a pilot grows tenfold while some plan exceeds its limit min(crude_limit, cap - n) and
#   here (_shared_pilot):         10 n <= PILOT_SHARE * min over the drivers of min(crude_limit, cap - n)
#   Assessor (_crude_phase):      10 n <= min(PILOT_SHARE * crude_limit, cap)
# They differ where cap - n < crude_limit, as with the defaults (cap 1e7, crude_limit 2e7, n_mc 1e4): the pilot here
# stops at 1e5 runs (ceiling 4.95e5), the Assessor's at 1e6 (ceiling 1e6). Merging (the Assessor's rule here) changes
# seeded comparisons wherever that step is taken: a driver whose plan from 1e5 runs exceeds its limit, P below about
# 2e-4 at rel_error 0.05 (or a tighter target under a smaller cap). Measured for issue #23 (two analytic drivers,
# P_ref 1e-2, seeds 0-2): at P = 5e-5 and 1e-4 every seed changed: 9e5 more pilot runs per driver (n_simulations
# 1.36e6 -> 3.16e6), the reference's shared sample redrawn (P_ref 1.0306e-2 -> 0.9742e-2 at seed 0) and so every
# ratio; the small driver's own estimate unchanged. At 1.6e-4 and 1.8e-4, one seed of three changed, once moving the
# small driver from its own estimate onto the shared draws (paired ratio 1.737e-2 [1.654e-2, 1.825e-2] instead of the
# independent 1.648e-2 [1.539e-2, 1.764e-2]); at 2e-4 and 1e-3 nothing. Built-in lead braking on its bundled data (the
# paper's KDE, seed 0): unchanged at the defaults (no driver below 5e-3); at rel_error 0.02 and max_simulations 2e6
# the pilot grows to 1e6 instead of staying at 1e4: n_simulations 3.19e6 -> 7.17e6, every shared driver's P and ratio
# new. The other way round (compare's rule in the Assessor) changes assess: at P = 1e-4 its pilot stays at 1e5
# (n_simulations 1.0e6 -> 1.1e5, P 9.965e-5 -> 9.499e-5 at seed 0). So the rules stay as they are until the seeded
# numbers may move.


# ---------------------------------------------------------------------------------------------------------------
# Ratio intervals (pure)


@dataclass(frozen=True)
class RatioInterval:
    """r = P(driver) / P(reference) with its 95 % interval; method: how the interval was built."""

    ratio: float
    low: float
    high: float
    std_error_log: float  # standard error of log r_hat (nan for the conservative interval)
    method: str


def _safe_div(a: float, b: float) -> float:
    if b > 0:
        return a / b
    return math.inf if a > 0 else math.nan


def _bounds_interval(p: float, ci: tuple[float, float], p_ref: float, ci_ref: tuple[float, float], method: str):
    return RatioInterval(_safe_div(p, p_ref), _safe_div(ci[0], ci_ref[1]) if ci_ref[1] > 0 else 0.0,
                         _safe_div(ci[1], ci_ref[0]) if ci_ref[0] > 0 else math.inf, math.nan, method)


def paired_ratio_interval(both: int, only_driver: int, only_reference: int, n: int,
                          z: float = sampling.Z95) -> RatioInterval:
    """Ratio of two collision probabilities estimated on the same n runs (paired outcomes), with its interval.

    both: runs where both collide; only_driver / only_reference: runs where only one does (the discordant runs).
    Delta method on log r with the paired covariance: Var(log r_hat) = (only_driver + only_reference) / (a b),
    a = both + only_driver, b = both + only_reference. With fewer than MIN_RATIO_COUNTS in a, b or the discordant
    runs: the conservative [lo_a / hi_b, hi_a / lo_b] from exact intervals at 97.5 % each (Bonferroni).
    """
    for name, v in (("both", both), ("only_driver", only_driver), ("only_reference", only_reference), ("n", n)):
        if isinstance(v, bool) or int(v) != v or v < 0:
            raise ValueError(f"{name} must be a whole number >= 0, got {v!r}")
    a, b, d = both + only_driver, both + only_reference, only_driver + only_reference
    if a + b - both > n or n <= 0:
        raise ValueError(f"counts ({both}, {only_driver}, {only_reference}) do not fit in n = {n} runs")
    if min(a, b, d) < MIN_RATIO_COUNTS:
        level = 1 - (1 - 0.95) / 2
        return _bounds_interval(a / n, sampling.clopper_pearson(a, n, level), b / n,
                                sampling.clopper_pearson(b, n, level),
                                "exact intervals at 97.5 % each (few counts)")
    se = math.sqrt(d / (a * b))
    r = a / b
    return RatioInterval(r, r * math.exp(-z * se), r * math.exp(z * se), se,
                         "paired delta method on log r (shared draws)")


def independent_ratio_interval(p: float, se: float, ci: tuple[float, float], p_ref: float, se_ref: float,
                               ci_ref: tuple[float, float], z: float = sampling.Z95) -> RatioInterval:
    """Ratio of two independent estimates (p, se, 95 % ci each): the delta method on log r; an estimate of 0 gives
    the bounds of the two intervals (joint coverage >= 0.95^2)."""
    if p > 0 and p_ref > 0 and se >= 0 and se_ref >= 0:
        s = math.hypot(se / p, se_ref / p_ref)
        r = p / p_ref
        return RatioInterval(r, r * math.exp(-z * s), r * math.exp(z * s), s,
                             "delta method on log r (independent estimates)")
    return _bounds_interval(p, ci, p_ref, ci_ref, "bounds of the two 95 % intervals (an estimate of 0)")


def verdict(low: float, high: float) -> str:
    """The R157 answer from the ratio's 95 % interval: "yes" (at least as safe), "no", or "undecided"."""
    if high <= 1:
        return "yes"
    if low > 1:
        return "no"
    return "undecided"


# ---------------------------------------------------------------------------------------------------------------
# Result


TABLE_COLUMNS = ("driver", "probability", "std_error", "ci_low", "ci_high", "collisions", "n_runs", "estimator",
                 "shared_draws", "target_met", "ratio", "ratio_low", "ratio_high", "ratio_method", "verdict")


@dataclass(frozen=True, eq=False)
class Comparison:
    """Drivers compared in one scenario under one exposure density.

    table: one row per driver (TABLE_COLUMNS): its P with the 95 % simulation interval (exact Clopper-Pearson for
    crude MC, normal for importance sampling), collisions and runs of the estimate, whether it ran on the shared
    draws, whether the precision target was met, and the ratio to the reference with its 95 % interval, how that
    was built and the R157 verdict ("reference" on the reference's own row). concordance: per driver on the shared
    draws, runs where both it and the reference collide, only it, only the reference (None off the shared draws).
    """

    scenario: str | None
    reference: str
    drivers: tuple[str, ...]
    table: pd.DataFrame
    n_shared: int  # runs of the shared sample (0 if no driver ran on it)
    n_simulations: int  # every simulation, all drivers and stages
    seed: int | None
    rel_error: float
    concordance: dict = field(default_factory=dict)
    estimates: dict = field(default_factory=dict, repr=False)  # RiskEstimate of the drivers estimated on their own
    how: str | None = None  # how the draws were made, where not compare()'s shared crude MC (compare_data)

    def row(self, driver: str) -> pd.Series:
        return self.table.set_index("driver").loc[driver]

    def to_dict(self) -> dict:
        """JSON-ready summary (inf and NaN as None)."""

        def clean(v):
            if isinstance(v, (float, np.floating)):
                return float(v) if math.isfinite(v) else None
            if isinstance(v, (np.integer,)):
                return int(v)
            if isinstance(v, np.bool_):
                return bool(v)
            return v

        return {
            "scenario": self.scenario,
            "reference": self.reference,
            "drivers": list(self.drivers),
            "per": f"P(collision) per {self.scenario or 'scenario'} event drawn from the exposure density",
            "question": f"at least as safe as {self.reference}: yes where the ratio's 95 % upper bound is <= 1, "
                        "no where its lower bound is > 1, else undecided",
            "rel_error_target": self.rel_error,
            "n_shared": self.n_shared,
            "n_simulations": self.n_simulations,
            "seed": self.seed,
            "rows": [{k: clean(v) for k, v in r.items()} for r in self.table.to_dict(orient="records")],
            "concordance": {k: dict(v) for k, v in self.concordance.items()},
        }

    def summary(self) -> str:
        """Readable lines: the table, and the R157 answer in words."""
        per = self.scenario or "scenario"
        lines = [f"P(collision) per {per} event, and the ratio to {self.reference} (95 % intervals):"]
        width = max(len(d) for d in self.drivers)
        for r in self.table.itertuples(index=False):
            ratio = ("reference" if r.driver == self.reference
                     else f"ratio {_fmt(r.ratio)} [{_fmt(r.ratio_low)}, {_fmt(r.ratio_high)}]")
            lines.append(f"  {r.driver:<{width}}  P = {r.probability:.4g} [{r.ci_low:.3g}, {r.ci_high:.3g}]  "
                         f"({r.collisions} collisions in {r.n_runs} runs, {r.estimator})  {ratio}")
        lines.append(f"At least as safe as the careful and competent human ({self.reference})?")
        for r in self.table.itertuples(index=False):
            if r.driver == self.reference:
                continue
            lines.append(f"  {r.driver}: {_answer(r.verdict, r.ratio_low, r.ratio_high)}")
        how = [self.how] if self.how else []
        if self.n_shared and not self.how:
            shared = [d for d, s in zip(self.table["driver"], self.table["shared_draws"]) if s]
            how.append(f"{', '.join(shared)} on the same {self.n_shared} parameter draws (crude Monte Carlo, common "
                       "random numbers: paired outcomes)")
        own = [d for d, s in zip(self.table["driver"], self.table["shared_draws"]) if not s]
        if own and not self.how:
            how.append(f"{', '.join(own)} estimated on its own (draws of its own)")
        lines.append(f"  {'; '.join(how)}; {self.n_simulations} simulations in all")
        if not self.table["target_met"].all():
            missed = self.table.loc[~self.table["target_met"], "driver"].tolist()
            lines.append(f"  precision target +-{100 * self.rel_error:g} % not reached for {', '.join(missed)}: "
                         "the cap on simulations stopped it first")
        return "\n".join(lines)


def _fmt(x: float) -> str:
    return "inf" if math.isinf(x) else ("nan" if math.isnan(x) else f"{x:.3g}")


def _answer(v: str, low: float, high: float) -> str:
    if v == "yes":
        return f"yes at 95 %: the ratio's upper bound {_fmt(high)} <= 1"
    if v == "no":
        return f"no at 95 %: the ratio's lower bound {_fmt(low)} > 1"
    return f"undecided: the ratio's interval [{_fmt(low)}, {_fmt(high)}] holds 1"


# ---------------------------------------------------------------------------------------------------------------
# The comparison


def check_drivers(drivers: Sequence[str], reference: str, known: Sequence[str] | None) -> tuple[str, ...]:
    """The drivers of a comparison as a tuple: at least two, none twice, each in `known` (None: any name), the
    reference among them; ValueError naming the first problem. Shared by `compare` and `compare_data`."""
    if isinstance(drivers, str):
        raise ValueError("drivers must be a sequence of names, e.g. ('fsm', 'cc_human'), not one string")
    drivers = tuple(drivers)
    if len(drivers) < 2:
        raise ValueError(f"compare needs at least two drivers, got {len(drivers)}")
    seen = set()
    for d in drivers:
        if d in seen:
            raise ValueError(f"driver {d!r} is named twice in drivers")
        seen.add(d)
    if known is not None:
        for d in drivers:
            if d not in known:
                raise ValueError(f"unknown driver {d!r}: use one of {', '.join(known)}")
    if reference not in drivers:
        raise ValueError(f"reference {reference!r} is not among the drivers ({', '.join(drivers)})")
    return drivers


def compare(
    density: Density,
    scenario: str | None = "cut-in",
    drivers: Sequence[str] = ("fsm", "rss", "cc_human", "reg157"),
    reference: str = DEFAULT_REFERENCE,
    *,
    seed: int | np.random.Generator | None = 0,
    rel_error: float = DEFAULT_REL_ERROR,
    max_simulations: int | None = None,
    n_mc: int = 10_000,
    pairing: str = "auto",
    simulators: Mapping[str, Callable[[np.ndarray], Any]] | None = None,
    valid: Callable[[np.ndarray], np.ndarray] | None = None,
    crude_limit: int | None = None,
    progress: bool = False,
    policies: Mapping[str, Any] | None = None,
) -> Comparison:
    """Each driver's P(collision) under the density in one scenario, and its ratio to the reference's.

    density: the exposure density (log_prob, sample), over the scenario's parameters. scenario: a built-in
    scenario ("cut-in", "cut-out", "lead-braking"); None with `simulators`. drivers: built-in driver names
    (envs.drivers.DRIVERS), or the keys of `simulators` (name -> X (n, d) -> outcomes with collision, min_ttc: a
    user's systems under test, over the parameter set `valid`). reference: the driver the others are compared with
    (default the careful and competent human, cc_human). rel_error: 95 % half-width each driver's P aims for, as a
    share of P. max_simulations: cap on the runs of one driver (default 1e7). n_mc: shared first-stage draws that
    plan the rest (grown tenfold, up to 5 % of the crude limit, while a driver's plan exceeds that limit).
    pairing: "auto" (shared draws, crude MC, where the crude limit affords every plan; the others on their own),
    "independent" (every driver its own `Assessor.estimate`, for comparison). crude_limit: most crude runs one
    driver may spend (default: the Assessor's, 2e7 for a built-in driver, 0 for a user simulator).
    policies: name -> a batched policy (reset(n), act(obs)) driving in the scenario's vector env, compared beside
    the built-in drivers under that name (its estimate on its own: a policy is taken to be expensive).
    seed: the same seed gives the same comparison.
    """
    from scenario_risk.assessor import Assessor

    simulators, policies = dict(simulators or {}), dict(policies or {})
    drivers, target, cap = _check_request(drivers, reference, pairing, scenario, simulators, policies, rel_error,
                                          max_simulations, n_mc)
    seed_value = seed if isinstance(seed, (int, np.integer)) else None
    rng = sampling.as_rng(seed)

    def assessor(name: str) -> Assessor:
        if simulators:
            return Assessor(simulator=simulators[name], valid=valid, crude_limit=crude_limit, progress=progress)
        if name in policies:
            return Assessor(scenario=scenario, policy=policies[name], crude_limit=crude_limit, progress=progress)
        return Assessor(scenario=scenario, driver=name, crude_limit=crude_limit, progress=progress)

    assessors = {d: assessor(d) for d in drivers}
    valid_fn = assessors[drivers[0]].valid
    # one child seed per driver for the estimates made on their own: independent of the shared draws' stream
    child = dict(zip(drivers, rng.integers(0, 2**63 - 1, size=len(drivers))))

    shared: tuple[str, ...] = ()
    n_sims, n_shared, outcomes = 0, 0, {}
    if pairing == "auto":
        n_pilot, plans, limits = _shared_pilot(density, assessors, n_mc, target, cap, rng, valid_fn)
        n_sims += n_pilot * len(drivers)
        shared = tuple(d for d in drivers if plans[d] <= limits[d])
        if shared:
            n_shared, outcomes = _shared_crude(density, {d: assessors[d] for d in shared},
                                               max(plans[d] for d in shared), target, cap - n_pilot, rng, valid_fn)
            n_sims += n_shared * len(shared)

    rows = {d: _crude_row(d, outcomes[d], target) for d in shared}
    estimates = {}
    for d in drivers:
        if d in rows:
            continue
        estimates[d] = est = _own_estimate(assessors[d], density, int(child[d]), target, cap, n_mc)
        n_sims += est.n_simulations
        rows[d] = dict(driver=d, probability=est.probability, std_error=est.std_error, ci_low=est.ci[0],
                       ci_high=est.ci[1], collisions=est.collisions_final, n_runs=est.n_final,
                       estimator=est.estimator, shared_draws=False, target_met=bool(est.target_met))
    concordance = _add_ratios(rows, drivers, reference, outcomes, n_shared)
    table = pd.DataFrame([rows[d] for d in drivers], columns=list(TABLE_COLUMNS))
    return Comparison(scenario=assessors[drivers[0]].scenario, reference=reference, drivers=drivers, table=table,
                      n_shared=n_shared, n_simulations=n_sims, seed=seed_value, rel_error=target,
                      concordance=concordance, estimates=estimates)


def _check_request(drivers, reference, pairing, scenario, simulators, policies, rel_error, max_simulations,
                   n_mc) -> tuple[tuple[str, ...], float, int]:
    """compare's arguments validated: the drivers, the precision target and the cap on one driver's runs."""
    from envs.drivers import DRIVERS

    if pairing not in PAIRINGS:
        raise ValueError(f"unknown pairing {pairing!r}: use one of {', '.join(PAIRINGS)}")
    if simulators and scenario is not None:
        raise ValueError("simulators= define their own scenario: pass scenario=None with them")
    if simulators and policies:
        raise ValueError("give simulators= or policies=, not both")
    clash = sorted(set(policies) & set(DRIVERS))
    if clash:
        raise ValueError(f"a policy may not take a built-in driver's name: {', '.join(clash)}")
    drivers = check_drivers(drivers, reference, tuple(simulators) if simulators else DRIVERS + tuple(policies))
    target = check_rel_error(rel_error)
    if target is None:
        raise ValueError("rel_error must be a number between 0 and 1 (exclusive), got None")
    cap = DEFAULT_MAX_SIMULATIONS if max_simulations is None else max_simulations
    if isinstance(cap, bool) or int(cap) != cap or cap < n_mc or n_mc <= 0:
        raise ValueError(f"max_simulations ({cap}) must be a whole number >= n_mc ({n_mc})")
    return drivers, target, int(cap)


def _shared_pilot(density, assessors: dict, n_mc: int, target: float, cap: int, rng, valid_fn):
    """The shared first stage: n_mc draws every driver is simulated on, grown (`planning.pilot_growth`, with a
    ceiling of PILOT_SHARE of the smallest limit, runs left included: not the Assessor's ceiling, see the comment
    at the top of this module) while some driver's crude plan exceeds its limit.
    Returns (pilot runs, {driver: crude plan}, {driver: crude runs it may spend})."""
    hits = {d: 0 for d in assessors}
    n_pilot, n_next = 0, n_mc
    while True:
        X, _ = sampling.sample_valid(density, n_next, rng, valid_fn)
        for d, a in assessors.items():
            hits[d] += int(a.simulate(X)["collision"].sum())
        n_pilot += n_next
        plans = {d: crude_runs_needed(hits[d], n_pilot, target) for d in assessors}
        limits = {d: min(a.crude_limit, cap - n_pilot) for d, a in assessors.items()}
        n_next = pilot_growth(list(plans.values()), list(limits.values()), n_pilot,
                              PILOT_SHARE * min(limits.values()))
        if not n_next:
            return n_pilot, plans, limits


def _shared_crude(density, assessors: dict, n_plan: int, target: float, left: int, rng, valid_fn):
    """A fresh crude MC on shared draws: every driver simulated on the same parameters, the sample size n_plan fixed
    before its draws; extended (`planning.run_crude`, as the Assessor's crude answer) while a driver misses the
    target and runs are left. Returns (n, {driver: collided (n,) bool})."""
    parts: dict[str, list[np.ndarray]] = {d: [] for d in assessors}

    def draw(m: int) -> list[int]:
        X, _ = sampling.sample_valid(density, m, rng, valid_fn)
        for d, a in assessors.items():
            parts[d].append(a.simulate(X)["collision"].to_numpy())
        return [int(parts[d][-1].sum()) for d in assessors]

    n = run_crude(draw, n_plan, target, left)
    return n, {d: np.concatenate(parts[d]) for d in assessors}


def _crude_row(driver: str, collided: np.ndarray, target: float) -> dict:
    """A driver's row from its outcomes on the shared draws: crude MC with the exact interval."""
    n, k = len(collided), int(collided.sum())
    lo, hi = crude_interval(k, n)
    p = k / n
    return dict(driver=driver, probability=p, std_error=math.sqrt(p * (1 - p) / n), ci_low=lo, ci_high=hi,
                collisions=k, n_runs=n, estimator="crude MC", shared_draws=True,
                target_met=meets_target(k, (lo, hi), p, target))


def _own_estimate(assessor, density, seed: int, target: float, cap: int, n_mc: int):
    """A driver's estimate on its own (`Assessor.estimate`), its warnings kept in the estimate, not raised."""
    from scenario_risk.result import RiskWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RiskWarning)  # the table says what matters; the estimate keeps them
        return assessor.estimate(density, seed=seed, rel_error=target, max_simulations=cap, n_mc=n_mc,
                                 n_critical=min(200, n_mc))


def _add_ratios(rows: dict[str, dict], drivers: Sequence[str], reference: str, outcomes: dict[str, np.ndarray],
                n_shared: int) -> dict[str, dict]:
    """Every row with its ratio to the reference's P, the ratio's 95 % interval (paired where both ran on the
    shared draws) and the verdict. Returns the concordance counts of the paired drivers."""
    concordance = {}
    ref = rows[reference]
    for d in drivers:
        r = rows[d]
        if d == reference:
            r.update(ratio=1.0, ratio_low=1.0, ratio_high=1.0, ratio_method="reference", verdict="reference")
            continue
        if d in outcomes and reference in outcomes:
            y, y_ref = outcomes[d], outcomes[reference]
            counts = {"both": int((y & y_ref).sum()), "only_driver": int((y & ~y_ref).sum()),
                      "only_reference": int((~y & y_ref).sum()), "n": n_shared}
            concordance[d] = counts
            ri = paired_ratio_interval(counts["both"], counts["only_driver"], counts["only_reference"], n_shared)
        else:
            ri = independent_ratio_interval(r["probability"], r["std_error"], (r["ci_low"], r["ci_high"]),
                                            ref["probability"], ref["std_error"], (ref["ci_low"], ref["ci_high"]))
        r.update(ratio=ri.ratio, ratio_low=ri.low, ratio_high=ri.high, ratio_method=ri.method,
                 verdict=verdict(ri.low, ri.high))
    return concordance
