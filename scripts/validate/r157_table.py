"""The R157 table: P(collision) of the four built-in drivers in each of the three scenarios, and the ratio of each
to the careful and competent human driver (cc_human), with 95 % intervals, on the bundled worlds.

    nice -n 10 python scripts/validate/r157_table.py > docs/benchmarks/r157_table.txt

Two densities per scenario:
- world: the exact density of the scenario's synthetic world. Its true P per driver is stored (crude Monte Carlo,
  `scenario-risk data true-risk`), so the table says whether each interval covers it;
- kde: a KDE fitted on the scenario's bundled sample of that world, which is what a user of
  `scenario-risk compare --scenario S` gets; its intervals are simulation intervals under the fitted density and
  need not cover the world's P (the density's own error is not in them).
Each row comes from `scenario_risk.compare.compare` (every driver on shared draws where crude MC is affordable).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import pandas as pd


def _fmt_ci(p, lo, hi) -> str:
    return f"{p:.3g} [{lo:.3g}, {hi:.3g}]"


def rows_for(scenario: str, density_name: str, density, drivers, reference, seed, rel_error) -> list[dict]:
    from scenario_risk.compare import compare
    from scenario_risk.data import world

    t0 = time.perf_counter()
    c = compare(density, scenario, drivers, reference, seed=seed, rel_error=rel_error)
    seconds = time.perf_counter() - t0
    w = world(scenario)
    out = []
    try:
        true_ref = w.true_probability_of(reference)
    except (ValueError, OSError):
        true_ref = math.nan
    for r in c.table.to_dict(orient="records"):
        try:
            true, true_se = w.true_probability_of(r["driver"]), w.true_std_error_of(r["driver"])
        except (ValueError, OSError):
            true = true_se = math.nan
        out.append(dict(scenario=scenario, density=density_name, **r, true_probability=true, true_std_error=true_se,
                        covers_true=bool(r["ci_low"] <= true <= r["ci_high"]) if math.isfinite(true) else None,
                        true_ratio=true / true_ref if true_ref > 0 else math.nan,
                        n_shared=c.n_shared, n_simulations=c.n_simulations, seconds=round(seconds, 1)))
    return out


def _covers(v) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else ("yes" if v else "NO")


def markdown(df: pd.DataFrame, reference: str) -> str:
    lines = ["| scenario | driver | true P (world) | P under the world [95 %] | covers | ratio to "
             f"{reference} [95 %] | at least as safe | P under the KDE [95 %] | ratio (KDE) [95 %] | at least as safe "
             "(KDE) |", "|---|---|---:|---:|:-:|---:|:-:|---:|---:|:-:|"]
    for (scenario, driver), g in df.groupby(["scenario", "driver"], sort=False):
        w = g[g["density"] == "world"].iloc[0]
        k = g[g["density"] == "kde"].iloc[0]

        def ratio(r, truth=False):
            if r["driver"] == reference:
                return "1 (reference)"
            text = _fmt_ci(r["ratio"], r["ratio_low"], r["ratio_high"])
            if truth and math.isfinite(r["true_ratio"]):
                covers = r["ratio_low"] <= r["true_ratio"] <= r["ratio_high"]
                text += f" (true {r['true_ratio']:.3g}{'' if covers else ', NOT covered'})"
            return text

        def ans(r):
            return "" if r["driver"] == reference else r["verdict"]

        lines.append(f"| {scenario} | {driver} | {w['true_probability']:.3g} | "
                     f"{_fmt_ci(w['probability'], w['ci_low'], w['ci_high'])} | "
                     f"{_covers(w['covers_true'])} | {ratio(w, truth=True)} | {ans(w)} | "
                     f"{_fmt_ci(k['probability'], k['ci_low'], k['ci_high'])} | {ratio(k)} | {ans(k)} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    from envs.drivers import DRIVERS
    from envs.scenarios import SCENARIOS, get_scenario
    from scenario_risk.data import bundled, world
    from scenario_risk.data.worlds import WORLD_MODULES
    from scenario_risk.density import KDE

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default=",".join(s for s in SCENARIOS if s in WORLD_MODULES))  # with a world
    ap.add_argument("--reference", default="cc_human")
    ap.add_argument("--rel-error", type=float, default=0.05)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    print(f"# {' '.join(sys.argv)}")
    print(f"# rel_error {args.rel_error} (95 % half-width of each P as a share of P), seed {args.seed}, reference "
          f"{args.reference}")
    rows = []
    for s in args.scenarios.split(","):
        rows += rows_for(s, "world", world(s), DRIVERS, args.reference, args.seed, args.rel_error)
        df = bundled(scenario=s)
        X = df[list(get_scenario(s).param_names)].to_numpy(dtype=float)
        rows += rows_for(s, "kde", KDE().fit(X), DRIVERS, args.reference, args.seed, args.rel_error)
        for r in rows[-2 * len(DRIVERS):]:
            r["n_data"] = len(X)
        print(f"# {s}: done ({time.perf_counter() - t0:.0f} s so far; bundled sample of {len(X)} events)",
              flush=True)
    table = pd.DataFrame(rows)
    with pd.option_context("display.width", 250, "display.max_columns", 40, "display.float_format", "{:.4g}".format):
        print("## every row")
        print(table.drop(columns=["ratio_method"]).to_string(index=False))
    print("## ratio intervals:", "; ".join(sorted(set(table["ratio_method"]) - {"reference"})))
    print("## markdown")
    print(markdown(table, args.reference))
    world_rows = table[(table["density"] == "world") & table["covers_true"].notna()]
    print(f"## world density: {int(world_rows['covers_true'].astype(bool).sum())} of {len(world_rows)} intervals of P "
          "cover the stored true P (drivers with a stored true P)")
    ratios = world_rows[world_rows["driver"] != args.reference].dropna(subset=["true_ratio"])
    covered = ((ratios["ratio_low"] <= ratios["true_ratio"]) & (ratios["true_ratio"] <= ratios["ratio_high"])).sum()
    print(f"## world density: {int(covered)} of {len(ratios)} ratio intervals cover the ratio of the stored true P "
          "(the stored values carry their own standard errors)")
    print(f"# wall {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
