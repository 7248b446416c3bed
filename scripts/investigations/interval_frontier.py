"""Coverage against width of other 95 % intervals for the smoothed estimate, from the saved runs of validate_world.

The smoothed answer's interval is Clopper-Pearson at the effective sample size (scenario_risk.smoothed). Where
n P < 1 it covers the world's P on 99-100 % of data sets, above the 93-98 % that issue 22 asks of every row. This
script re-scores the same runs (each CSV row keeps P, its standard error and n) under other intervals at the same
effective count k_eff = n_eff P, n_eff = P (1 - P) / se^2:

- cp: Clopper-Pearson, Beta(k, n_eff - k + 1) and Beta(k + 1, n_eff - k) quantiles (the default; the script checks
  that it reproduces the saved bounds),
- w=0.9, w=0.75, midp: the bounds where P(K > k) + w P(K = k) (lower) and P(K < k) + w P(K = k) (upper) are
  2.5 %, the tails continued to real k by the incomplete beta; w = 1 is Clopper-Pearson, w = 1/2 Lancaster's mid-p,
- jeffreys: Beta(k + 1/2, n_eff - k + 1/2) quantiles (lower bound 0 where P = 0),

and the empirical count k of n under cp, midp and jeffreys (exact coverage over k's binomial law as well). Design
data only: run it on validate_world CSVs of data-set seeds below 1000.

    python scripts/investigations/interval_frontier.py FILE.csv [FILE.csv ...]
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np
import pandas as pd
from scipy import optimize, special, stats

from scenario_risk.smoothed import effective_count

A = 0.05


def _tails(p: float, k: float, n: float) -> tuple[float, float]:
    """(P(K >= k), P(K >= k + 1)) of a binomial of n at p, continued to real k by the incomplete beta."""
    ge_k = 1.0 if k <= 0 else float(special.betainc(k, n - k + 1, p))
    ge_k1 = 0.0 if k + 1 > n else float(special.betainc(k + 1, n - k, p))
    return ge_k, ge_k1


def cp(k: float, n: float) -> tuple[float, float]:
    low = float(special.betaincinv(k, n - k + 1, A / 2)) if k > 0 else 0.0
    high = float(special.betaincinv(k + 1, n - k, 1 - A / 2)) if k < n else 1.0
    return low, high


def weighted_p(w: float):
    """The interval whose bounds put the tail P(K > k) + w P(K = k) (lower) and P(K < k) + w P(K = k) (upper) at
    2.5 %: w = 1 is Clopper-Pearson, w = 1/2 Lancaster's mid-p."""

    def rule(k: float, n: float) -> tuple[float, float]:
        def lower_tail(p: float) -> float:
            ge_k, ge_k1 = _tails(p, k, n)
            return w * ge_k + (1 - w) * ge_k1

        def upper_tail(p: float) -> float:  # 1 - (P(K < k) + w P(K = k))
            ge_k, ge_k1 = _tails(p, k, n)
            return (1 - w) * ge_k + w * ge_k1

        lo_cp, hi_cp = cp(k, n)
        if w == 1:
            return lo_cp, hi_cp
        low, high = 0.0, 1.0
        # the roots lie inside the Clopper-Pearson bounds, found in log p (they span many decades); where k is so
        # small that the beta law's mass sits below the smallest double, the lower one is 0 to the last bit
        a, b = math.log(max(lo_cp, 1e-300)), math.log(hi_cp)
        if k > 0 and lower_tail(lo_cp) < A / 2:
            low = math.exp(optimize.brentq(lambda t: lower_tail(math.exp(t)) - A / 2, a, b, xtol=1e-12))
        if k < n:
            high = math.exp(optimize.brentq(lambda t: upper_tail(math.exp(t)) - (1 - A / 2), a, b, xtol=1e-12))
        return low, high

    return rule


def jeffreys(k: float, n: float) -> tuple[float, float]:
    low = float(special.betaincinv(k + 0.5, n - k + 0.5, A / 2)) if k > 0 else 0.0
    high = float(special.betaincinv(k + 0.5, n - k + 0.5, 1 - A / 2)) if k < n else 1.0
    return low, high


RULES = {"cp": cp, "w=0.9": weighted_p(0.9), "w=0.75": weighted_p(0.75), "midp": weighted_p(0.5), "jeffreys": jeffreys}
EMPIRICAL_RULES = ("cp", "midp", "jeffreys")
NEEDED = {"scenario", "driver", "n_data", "truth", "estimator", "p", "lo", "hi", "se"}  # validate_world's columns


def exact_count_coverage(rule, n: int, p: float) -> float:
    ks = np.arange(0, n + 1)
    mass = stats.binom.pmf(ks, n, p)
    keep = mass > 1e-12
    return float(sum(w * (lo <= p <= hi) for k, w in zip(ks[keep], mass[keep]) for lo, hi in [rule(float(k), n)]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="+")
    args = ap.parse_args(argv)
    print(f"python scripts/investigations/interval_frontier.py {' '.join(argv if argv is not None else sys.argv[1:])}")
    frames = []
    for f in args.csv:
        try:
            frames.append(pd.read_csv(f))
        except (OSError, ValueError) as err:
            ap.error(f"cannot read {f}: {err}")
        missing = NEEDED - set(frames[-1].columns)
        if missing:
            ap.error(f"{f} is not a validate_world CSV: no column {', '.join(sorted(missing))}")
    df = pd.concat(frames, ignore_index=True)
    worst = 0.0
    smoothed, empirical = [], []
    for (src, drv, n), g in df.groupby(["scenario", "driver", "n_data"], sort=False):
        truth = float(g["truth"].iloc[0])
        sm = g[g["estimator"] == "smoothed"]
        row = {"source": src, "driver": drv, "n": n, "n P": n * truth, "sets": len(sm)}
        erow = dict(row)
        for name, rule in RULES.items():
            bounds = np.array([rule(*effective_count(p, se, n)) for p, se in zip(sm["p"], sm["se"].fillna(0.0))])
            lo, hi = bounds[:, 0], bounds[:, 1]
            if name == "cp":
                worst = max(worst, float(np.max(np.abs(lo - sm["lo"]) / sm["hi"])),
                            float(np.max(np.abs(hi - sm["hi"]) / sm["hi"])))
            with np.errstate(divide="ignore"):
                width = float(np.median(np.log(hi / lo)))
            row[f"{name} %"] = 100 * float(np.mean((lo <= truth) & (truth <= hi)))
            row[f"{name} width"] = width
        k = np.rint(g.loc[g["estimator"] == "empirical", "p"].to_numpy() * n)
        for name in EMPIRICAL_RULES:
            rule = RULES[name]
            erow[f"{name} %"] = 100 * float(np.mean([lo <= truth <= hi for lo, hi in (rule(float(kk), n) for kk in k)]))
            erow[f"{name} exact %"] = 100 * exact_count_coverage(rule, int(n), truth)
        smoothed.append(row)
        empirical.append(erow)
    sm_table, emp_table = pd.DataFrame(smoothed), pd.DataFrame(empirical)
    fmt = {"float_format": lambda v: f"{v:.3g}", "index": False}
    print("The smoothed estimate under each rule at its effective count: coverage of the true P (%) and the median")
    print("log-width ln(high / low) of its interval")
    print(sm_table.to_string(**fmt))
    print()
    print("Per rule, over the rows: how many lie outside 93-98 %, the lowest and highest coverage, and the median")
    print("log-width relative to Clopper-Pearson's (median over the rows with finite widths)")
    finite = np.isfinite(sm_table["cp width"])
    for name in RULES:
        cov = sm_table[f"{name} %"]
        rel = (sm_table.loc[finite, f"{name} width"] / sm_table.loc[finite, "cp width"]).median()
        print(f"  {name:9s} outside 93-98 %: {int(((cov < 93) | (cov > 98)).sum()):2d} of {len(cov)}   "
              f"min {cov.min():5.1f} %   max {cov.max():5.1f} %   width / cp {rel:.3f}")
    print()
    print("The empirical count k of n under each rule: coverage on these sets, and exact over k's binomial law")
    print(emp_table.to_string(**fmt))
    print(f"cp reproduces the saved smoothed bounds to a relative {worst:.1e}")
    print()
    print("An interval whose coverage is exactly c on every row lands inside 93-98 % on a row of N data sets with the")
    print("binomial probability below, and on all R rows at once with its R-th power:")
    for c in (0.95, 0.955, 0.96):
        for sets in (100, 200):
            inside = float(stats.binom.cdf(math.floor(0.98 * sets), sets, c) - stats.binom.cdf(math.ceil(0.93 * sets) - 1, sets, c))
            print(f"  c {100 * c:4.1f} %, N {sets}: one row {inside:.3f}; all of R = 20 rows {inside**20:.3f}, "
                  f"R = 36 rows {inside**36:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
