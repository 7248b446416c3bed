"""Coverage of `scenario_risk.compare`: each driver's P interval and the ratio interval, over many seeds, against
a brute-force truth under the scenario's exact world density.

    nice -n 10 python scripts/validate/validate_compare.py --scenario cut-in --seeds 200 --rel-error 0.1
    nice -n 10 python scripts/validate/validate_compare.py --scenario cut-out --seeds 200 --rel-error 0.1

The truth: every driver simulated on the same --truth-runs exact draws of the world (seed --truth-seed, apart from
the seeds of the comparisons); true P = collisions / runs, true ratio = collisions of the driver / collisions of
the reference on those paired runs (its own standard error from the paired delta method, printed). Then
`compare(world, scenario, drivers, seed=s, rel_error=R)` for s = 0..seeds-1, both with the default pairing (shared
draws, paired ratio interval) and with pairing="independent" (each driver its own estimate; independent delta
method): coverage of the 95 % intervals of P and of the ratio, the mean z, the spread (sd over seeds of log r_hat
over the median reported standard error of log r_hat), and the median relative half-widths. For the shared draws
the script also shows the ratio half-width that independent samples of the same size would give,
(1 - p_d)/a + (1 - p_r)/b in place of the paired d / (a b), on the very same counts.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
import pandas as pd


def truth(scenario: str, drivers, reference: str, n: int, seed: int, chunk: int = 1_000_000) -> pd.DataFrame:
    """Brute force: true P of each driver and its paired ratio to the reference on n shared exact draws."""
    import envs
    from scenario_risk.data import world

    w = world(scenario)
    rng = np.random.default_rng(seed)
    k = {d: 0 for d in drivers}
    both = {d: 0 for d in drivers}
    discordant = {d: 0 for d in drivers}
    done = 0
    while done < n:
        m = min(chunk, n - done)
        X = w.sample(m, rng)
        y = {d: envs.rollout(X, scenario=scenario, controller=d)["collision"] for d in drivers}
        for d in drivers:
            k[d] += int(y[d].sum())
            both[d] += int((y[d] & y[reference]).sum())
            discordant[d] += int((y[d] ^ y[reference]).sum())
        done += m
    rows = []
    for d in drivers:
        p = k[d] / n
        r = k[d] / k[reference] if k[reference] else math.nan
        se_log = math.sqrt(discordant[d] / (k[d] * k[reference])) if k[d] and k[reference] else math.nan
        rows.append(dict(driver=d, collisions=k[d], runs=n, p=p, se=math.sqrt(p * (1 - p) / n), ratio=r,
                         ratio_se_log=se_log))
    return pd.DataFrame(rows)


def run_seeds(scenario, drivers, reference, seeds, rel_error, pairing) -> pd.DataFrame:
    from scenario_risk.compare import compare
    from scenario_risk.data import world

    w = world(scenario)
    rows = []
    for s in seeds:
        t0 = time.process_time()
        c = compare(w, scenario, drivers, reference, seed=s, rel_error=rel_error, pairing=pairing)
        cpu = time.process_time() - t0
        for r in c.table.to_dict(orient="records"):
            r.update(seed=s, pairing=pairing, n_simulations=c.n_simulations, cpu_s=cpu)
            conc = c.concordance.get(r["driver"])
            if conc:  # what independent samples of the same size would give on these very counts
                a, b, n = conc["both"] + conc["only_driver"], conc["both"] + conc["only_reference"], conc["n"]
                r["se_log_if_independent"] = math.sqrt((1 - a / n) / a + (1 - b / n) / b) if a and b else math.nan
            rows.append(r)
    return pd.DataFrame(rows)


def summarise(runs: pd.DataFrame, true: pd.DataFrame, reference: str) -> pd.DataFrame:
    true = true.set_index("driver")
    out = []
    for (pairing, d), g in runs.groupby(["pairing", "driver"], sort=False):
        p0 = true.loc[d, "p"]
        row = dict(pairing=pairing, driver=d, true_p=p0, seeds=len(g),
                   p_coverage=float(((g["ci_low"] <= p0) & (p0 <= g["ci_high"])).mean()),
                   p_mean_over_truth=float(g["probability"].mean() / p0),
                   p_spread=float(g["probability"].std(ddof=1) / g["std_error"].median()),
                   p_median_half_width=float(((g["ci_high"] - g["ci_low"]) / 2 / g["probability"]).median()))
        if d != reference:
            r0 = true.loc[d, "ratio"]
            se_log = (np.log(g["ratio_high"]) - np.log(g["ratio_low"])) / (2 * 1.959963984540054)
            z = (np.log(g["ratio"]) - math.log(r0)) / se_log
            row.update(true_ratio=r0,
                       ratio_coverage=float(((g["ratio_low"] <= r0) & (r0 <= g["ratio_high"])).mean()),
                       ratio_mean_z=float(z.mean()),
                       ratio_spread=float(np.log(g["ratio"]).std(ddof=1) / se_log.median()),
                       ratio_median_half_width_log=float(1.959963984540054 * se_log.median()))
            if "se_log_if_independent" in g and g["se_log_if_independent"].notna().any():
                row["half_width_log_if_independent_same_n"] = float(1.959963984540054
                                                                    * g["se_log_if_independent"].median())
        row.update(median_runs=float(g["n_runs"].median()), median_simulations_all_drivers=float(
            g["n_simulations"].median()), cpu_s_per_seed=float(g["cpu_s"].median()))
        out.append(row)
    return pd.DataFrame(out)


def main(argv=None) -> int:
    from envs.drivers import DRIVERS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="cut-in")
    ap.add_argument("--drivers", default=",".join(DRIVERS))
    ap.add_argument("--reference", default="cc_human")
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--seed-start", type=int, default=0, help="first seed (seeds seed-start .. seed-start + seeds - 1)")
    ap.add_argument("--rel-error", type=float, default=0.1)
    ap.add_argument("--truth-runs", type=int, default=10_000_000,
                    help="shared draws of the brute-force truth; 0: none (rows only, for --rows; score them with "
                    "scripts/validate/compare_coverage_stored_truth.py --truth-csv)")
    ap.add_argument("--truth-seed", type=int, default=123_456)
    ap.add_argument("--pairings", default="auto,independent")
    ap.add_argument("--rows", default=None, help="write every seed's rows to this CSV")
    args = ap.parse_args(argv)
    drivers = tuple(args.drivers.split(","))
    t0 = time.perf_counter()
    print(f"# {' '.join(sys.argv)}")
    print(f"# scenario {args.scenario}, drivers {','.join(drivers)}, reference {args.reference}, {args.seeds} seeds, "
          f"rel_error {args.rel_error}; density: the exact world of the scenario")
    if args.truth_runs <= 0 and not args.rows:
        ap.error("--truth-runs 0 needs --rows (the rows are then the only output)")
    true = None
    if args.truth_runs > 0:
        true = truth(args.scenario, drivers, args.reference, args.truth_runs, args.truth_seed)
        print(f"## brute-force truth on {args.truth_runs} shared exact draws ({time.perf_counter() - t0:.0f} s)")
        print(true.to_string(index=False))
    seeds = range(args.seed_start, args.seed_start + args.seeds)
    runs = pd.concat([run_seeds(args.scenario, drivers, args.reference, seeds, args.rel_error, p)
                      for p in args.pairings.split(",")], ignore_index=True)
    if args.rows:
        runs.to_csv(args.rows, index=False)
    if true is None:
        print(f"# rows in {args.rows}; wall {time.perf_counter() - t0:.0f} s")
        return 0
    summary = summarise(runs, true, args.reference)
    with pd.option_context("display.width", 250, "display.max_columns", 40, "display.float_format", "{:.4g}".format):
        print("## coverage of the 95 % intervals (auto: shared draws, paired ratio; independent: each on its own)")
        print(summary.to_string(index=False))
    print(f"# wall {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
