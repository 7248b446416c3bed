"""Coverage against width of other 95 % intervals for the smoothed estimate, from the saved runs of validate_world.

The smoothed answer's interval is Clopper-Pearson at the effective sample size (scenario_risk.smoothed). Where
n P < 1 it covers the world's P on 99-100 % of data sets, above the 93-98 % that issue 22 asks of every row. This
script re-scores the same runs (each CSV row keeps P, its standard error and n) under other intervals at the same
effective count k_eff = n_eff P, n_eff = P (1 - P) / se^2:

- cp: Clopper-Pearson, Beta(k, n_eff - k + 1) and Beta(k + 1, n_eff - k) quantiles (the default; the script checks
  that it reproduces the saved bounds),
- midp: Lancaster's mid-p, the bounds where the mean of the two Clopper-Pearson tail functions is 2.5 % / 97.5 %,
- jeffreys: Beta(k + 1/2, n_eff - k + 1/2) quantiles (lower bound 0 where P = 0),

and the empirical count k of n under the same three rules (exact coverage over k's binomial law as well). Design
data only: run it on validate_world CSVs of data-set seeds below 1000.

    python scripts/investigations/interval_frontier.py FILE.csv [FILE.csv ...]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import pandas as pd
from scipy import optimize, special, stats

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


def midp(k: float, n: float) -> tuple[float, float]:
    def mid(p: float) -> float:
        a, b = _tails(p, k, n)
        return 0.5 * (a + b)

    lo_cp, hi_cp = cp(k, n)
    low = 0.0 if k <= 0 else optimize.brentq(lambda p: mid(p) - A / 2, lo_cp, min(hi_cp, 1.0), xtol=1e-300,
                                              rtol=1e-12)
    high = 1.0 if k >= n else optimize.brentq(lambda p: mid(p) - (1 - A / 2), max(lo_cp, 1e-300), hi_cp,
                                              xtol=1e-300, rtol=1e-12)
    return low, high


def jeffreys(k: float, n: float) -> tuple[float, float]:
    low = float(special.betaincinv(k + 0.5, n - k + 0.5, A / 2)) if k > 0 else 0.0
    high = float(special.betaincinv(k + 0.5, n - k + 0.5, 1 - A / 2)) if k < n else 1.0
    return low, high


RULES = {"cp": cp, "midp": midp, "jeffreys": jeffreys}


def effective(p: float, se: float, n: int) -> tuple[float, float]:
    """(k_eff, n_eff) as scenario_risk.smoothed.effective_binomial_interval takes them."""
    if not p > 0:
        return 0.0, float(n)
    n_eff = float(n) if not se > 0 or p >= 1 else max(1.0, p * (1 - p) / se**2)
    return n_eff * min(p, 1.0), n_eff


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
    df = pd.concat([pd.read_csv(f) for f in args.csv], ignore_index=True)
    worst = 0.0
    lines = []
    for (src, drv, n), g in df.groupby(["scenario", "driver", "n_data"], sort=False):
        truth = float(g["truth"].iloc[0])
        sm = g[g["estimator"] == "smoothed"]
        emp = g[g["estimator"] == "empirical"]
        cells = [f"{src:18s} {drv:9s} {n:5d} nP {n * truth:7.3g} sets {len(sm):4d}"]
        for name, rule in RULES.items():
            bounds = [rule(*effective(p, se, n)) for p, se in zip(sm["p"], sm["se"].fillna(0.0))]
            lo = np.array([b[0] for b in bounds])
            hi = np.array([b[1] for b in bounds])
            if name == "cp":
                worst = max(worst, float(np.max(np.abs(lo - sm["lo"]) / np.maximum(sm["hi"], 1e-300))),
                            float(np.max(np.abs(hi - sm["hi"]) / sm["hi"])))
            cov = 100 * np.mean((lo <= truth) & (truth <= hi))
            with np.errstate(divide="ignore"):
                width = np.median(np.log(hi / lo))
            cells.append(f"{name} {cov:5.1f} % w {width:5.2f}")
        k = np.rint(emp["p"].to_numpy() * n)
        for name, rule in RULES.items():
            bounds = [rule(float(kk), n) for kk in k]
            cov = 100 * np.mean([lo <= truth <= hi for lo, hi in bounds])
            cells.append(f"| emp {name} {cov:5.1f} % (exact {100 * exact_count_coverage(rule, int(n), truth):5.1f})")
        lines.append("  ".join(cells))
    print("smoothed estimate under each rule at its effective count: coverage of the true P, median log-width;")
    print("then the empirical count k of n under each rule: coverage on these sets and exact over k's law")
    print("\n".join(lines))
    print(f"cp reproduces the saved smoothed bounds to a relative {worst:.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
