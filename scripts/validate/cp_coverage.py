"""The exact coverage of the Clopper-Pearson interval of k of n, summed over the binomial law of k, at every
world row's true P: how far above 95 % an exact interval must sit at small expected counts n P.

    python scripts/validate/cp_coverage.py [--n 300 1000 2916]
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy import stats

from scenario_risk.data import world
from scenario_risk.sampling import clopper_pearson

DRIVERS = ("fsm", "rss", "cc_human", "reg157")


def exact_coverage(n: int, p: float) -> float:
    """P(p in CP(k, n)) for k ~ Binomial(n, p), summed over every k with mass above 1e-15."""
    ks = np.arange(0, n + 1)
    mass = stats.binom.pmf(ks, n, p)
    keep = mass > 1e-15
    covered = 0.0
    for k, w in zip(ks[keep], mass[keep]):
        lo, hi = clopper_pearson(int(k), n) if k else (0.0, 1.0 - 0.025 ** (1.0 / n))
        covered += w * (lo <= p <= hi)
    return float(covered)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[300, 1000, 2916])
    args = ap.parse_args()
    print(f"python scripts/validate/cp_coverage.py --n {' '.join(map(str, args.n))}")
    print("scenario, driver, true P, then per n: n P and the exact coverage of Clopper-Pearson's 95 % interval")
    for scenario in ("cut-in", "lead-braking", "cut-out"):
        w = world(scenario)
        for d in DRIVERS:
            p = w.true_probability_of(d)
            cells = "  ".join(f"n={n}: nP {n * p:6.2f}, {100 * exact_coverage(n, p):5.1f} %" for n in args.n)
            print(f"{scenario:13s} {d:9s} {p:.4e}  {cells}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
