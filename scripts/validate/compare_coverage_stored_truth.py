"""Coverage of the rows of `scripts/validate/validate_compare.py --rows CSV` against the world's stored true P per driver
(scenario_risk.data.world(S).true_probability_of: 10^7 to 10^8 crude runs of their own), beside the script's own
brute-force truth, which it prints: both truths carry an error, and a 200-seed coverage moves with it.

    python scripts/validate/compare_coverage_stored_truth.py --scenario lead-braking --rows rows.csv
    python scripts/validate/compare_coverage_stored_truth.py --scenario lead-braking --rows rows.csv --truth-csv truth.csv
    python scripts/validate/compare_coverage_stored_truth.py --scenario lead-braking --rows rows.csv --truth-csv truth.csv --pool

--pool: the two truths are independent estimates (their own seeds), so their inverse-variance mean is a better
truth than either: P pooled on its standard errors (the table's se, the world's true_std_error_of), the ratio on
the log scale (the table's paired ratio_se_log; the stored ratio's from the two stored P's as independent).
"""

from __future__ import annotations

import argparse
import math

import pandas as pd


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--rows", required=True, nargs="+",
                    help="the --rows CSV of scripts/validate/validate_compare.py (several: their seeds joined, none twice)")
    ap.add_argument("--reference", default="cc_human")
    ap.add_argument("--truth-csv", help="a truth table (columns driver, p, ratio: validate_compare.truth's) in place "
                                        "of the stored true P; the ratio then is its paired ratio")
    ap.add_argument("--pool", action="store_true",
                    help="with --truth-csv: the inverse-variance mean of that truth and the stored one")
    args = ap.parse_args(argv)
    if args.pool and not args.truth_csv:
        ap.error("--pool needs --truth-csv")
    from scenario_risk.data import world

    rows = pd.concat([pd.read_csv(p) for p in args.rows], ignore_index=True)
    if rows.duplicated(["seed", "driver", "pairing"]).any():
        ap.error("the --rows files share seeds: give each seed once")
    ratios = None
    if args.truth_csv:
        table = pd.read_csv(args.truth_csv).set_index("driver")
        truth, ratios = table["p"].to_dict(), table["ratio"].to_dict()
        what = f"the truth in {args.truth_csv}"
        if args.pool:
            w = world(args.scenario)
            ref_p, ref_se = w.true_probability_of(args.reference), w.true_std_error_of(args.reference)
            for d in truth:
                p1, s1 = table.loc[d, "p"], table.loc[d, "se"]
                p2, s2 = w.true_probability_of(d), w.true_std_error_of(d)
                truth[d] = (p1 / s1**2 + p2 / s2**2) / (1 / s1**2 + 1 / s2**2)
                if d != args.reference:
                    l1, v1 = math.log(table.loc[d, "ratio"]), table.loc[d, "ratio_se_log"] ** 2
                    l2, v2 = math.log(p2 / ref_p), (s2 / p2) ** 2 + (ref_se / ref_p) ** 2
                    ratios[d] = math.exp((l1 / v1 + l2 / v2) / (1 / v1 + 1 / v2))
                    print(f"# {d}: ratio {table.loc[d, 'ratio']:.5f} (se_log {math.sqrt(v1):.4f}) and stored "
                          f"{p2 / ref_p:.5f} (se_log {math.sqrt(v2):.4f}) pooled to {ratios[d]:.5f} (se_log "
                          f"{1 / math.sqrt(1 / v1 + 1 / v2):.4f})")
            what += " pooled with the stored true P (inverse-variance)"
    else:
        w = world(args.scenario)
        truth = {d: w.true_probability_of(d) for d in rows["driver"].unique()}
        what = "the stored true P"
    print(f"# {args.scenario}: coverage against {what} ({len(rows['seed'].unique())} seeds)")
    print("driver     true_P      P_coverage  mean/truth  true_ratio  ratio_coverage")
    for driver, g in rows.groupby("driver", sort=False):
        t = truth[driver]
        covered = ((g.ci_low <= t) & (t <= g.ci_high)).mean()
        line = f"{driver:9s} {t:.4e}  {covered:10.3f}  {g.probability.mean() / t:10.4f}"
        if driver != args.reference:
            r = ratios[driver] if ratios is not None else t / truth[args.reference]
            line += f"  {r:10.4f}  {((g.ratio_low <= r) & (r <= g.ratio_high)).mean():14.3f}"
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
