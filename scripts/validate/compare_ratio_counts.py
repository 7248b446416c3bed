"""Is the paired ratio interval itself calibrated at the counts a coverage run saw? Multinomial replicates of the
paired outcome counts (both collide, only the driver, only the reference, neither) at each seed's own number of
shared runs, with the cell probabilities of the truth, scored by `scenario_risk.compare.paired_ratio_interval`.
No simulation: this isolates the interval's small-count error from the sampling plan and from the noise of a
200-seed coverage.

    python scripts/validate/compare_ratio_counts.py --rows docs/benchmarks/compare_coverage_lead_braking_rows.csv \
        --truth-csv docs/benchmarks/compare_coverage_lead_braking_truth_1e8.csv --driver reg157

The cell probabilities: P of the driver and of the reference from --truth-csv; the discordant share D from the
rows (each seed's discordant count d = se_log^2 a b, pooled: D = sum d / sum n); then p10 - p01 = P_driver -
P_reference and p10 + p01 = D give p10 (clipped to [max(0, P_driver - P_reference), P_driver]), p11 = P_driver -
p10, p01 = P_reference - p11.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import pandas as pd


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", required=True, help="the --rows CSV of scripts/validate/validate_compare.py")
    ap.add_argument("--truth-csv", required=True, help="columns driver, p, ratio (validate_compare.truth's)")
    ap.add_argument("--driver", required=True)
    ap.add_argument("--reference", default="cc_human")
    ap.add_argument("--replicates", type=int, default=20_000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    from scenario_risk.compare import paired_ratio_interval

    rows = pd.read_csv(args.rows)
    truth = pd.read_csv(args.truth_csv).set_index("driver")
    g = rows[(rows.driver == args.driver) & (rows.pairing == "auto")].set_index("seed")
    ref = rows[(rows.driver == args.reference) & (rows.pairing == "auto")].set_index("seed").loc[g.index]
    se = (np.log(g.ratio_high) - np.log(g.ratio_low)) / (2 * 1.959963984540054)
    d = se**2 * g.collisions * ref.collisions
    p_d, p_r = float(truth.p[args.driver]), float(truth.p[args.reference])
    discordant = float(d.sum() / g.n_runs.sum())
    p10 = min(max((discordant + p_d - p_r) / 2, p_d - p_r, 0.0), p_d)
    p11 = p_d - p10
    p01 = p_r - p11
    ratio = p_d / p_r
    rng = np.random.default_rng(args.seed)
    ns = rng.choice(g.n_runs.to_numpy(), args.replicates)
    hits = 0
    for n in ns:
        k = rng.multinomial(int(n), [p11, p10, p01, 1 - p11 - p10 - p01])
        ri = paired_ratio_interval(int(k[0]), int(k[1]), int(k[2]), int(n))
        hits += ri.low <= ratio <= ri.high
    cov = hits / args.replicates
    print(f"# {args.driver} / {args.reference}: cells p11 {p11:.4e}, p10 {p10:.3e}, p01 {p01:.4e}; true ratio "
          f"{ratio:.4f}; n from the {len(g)} seeds (median {int(g.n_runs.median())})")
    print(f"replicates {args.replicates}: coverage of the paired interval {100 * cov:.2f} % "
          f"(binomial SE {100 * math.sqrt(cov * (1 - cov) / args.replicates):.2f} points)")
    obs = ((g.ratio_low <= ratio) & (ratio <= g.ratio_high)).mean()
    print(f"the coverage run's own seeds: {100 * obs:.1f} % of {len(g)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
