"""Is the answer right about the world? Coverage of the world's true P by each estimator, over fresh data sets.

For each (source, driver) row: data sets of n events drawn from the source (a scenario's synthetic world, one of
the cut-in's heavy-tailed exposures, or the heavy-tailed world of lead braking or the cut-out), each answered by

- smoothed: `scenario-risk assess`'s default (scenario_risk.smoothed: the data points' kernel neighbourhoods
  simulated at two bandwidths, extrapolated to zero; interval from the per-point values, data and simulation),
- empirical: the data points simulated themselves, k / n with its Clopper-Pearson interval,
- kde (the first --kde-sets data sets of a row): `assess --density kde`, P under the KDE with its combined
  (simulation + 20 bootstrap refits) interval, at --kde-rel-error simulation precision; nf the same with the
  normalizing flow (--nf-sets, 5 refits),

scored against the source's true P: coverage of the truth by the estimator's widest interval, median P / true P,
relative RMSE, median log-width of the interval (natural log of high / low). Data set s of a row is drawn with
seed [s, 1]; the settings of the smoothed estimator were chosen on seeds 0-59 and 1000-1039; seeds 2000-2099 and
3000-3099 reported earlier versions (docs/benchmarks); the current table is on seeds 4000-4099, and the rows of
the heavy-tailed worlds of lead braking and the cut-out (`--rows heavy-r157`) on seeds 6000-6099.

    python scripts/validate/validate_world.py --sets 100 --seed-start 4000 --kde-sets 10 \
        --out docs/benchmarks/validate_world_2916.csv
    python scripts/validate/validate_world.py --rows cut-in:fsm,lead-braking:reg157 --n-data 300 --sets 100 ...
    python scripts/validate/validate_world.py --rows heavy-r157 --sets 100 --seed-start 6000 --kde-sets 5 \
        --out docs/benchmarks/validate_world_heavy_r157_2916.csv
    python scripts/validate/validate_world.py --summarise FILE.csv [FILE.csv ...]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings

import numpy as np
import pandas as pd

DRIVERS = ("fsm", "rss", "cc_human", "reg157")
WORLD_ROWS = tuple(f"{s}:{d}" for s in ("cut-in", "lead-braking", "cut-out") for d in DRIVERS)
HEAVY_ROWS = tuple(f"{s}:{d}" for s in ("t-mixture", "log-t2") for d in DRIVERS)
HEAVY_R157_ROWS = tuple(f"{s}:{d}" for s in ("heavy-lead-braking", "heavy-cut-out") for d in DRIVERS)
ROW_SETS = {"heavy": HEAVY_ROWS, "heavy-r157": HEAVY_R157_ROWS}


def _source(name: str):
    """(scenario, exposure with sample(n, rng), true P of each driver) for a row's source."""
    from scenario_risk.data import world

    if name in ("cut-in", "lead-braking", "cut-out"):
        w = world(name)
        return name, w, lambda d: float(w.true_probability_of(d))
    from scenario_risk.data.heavy_tailed import PRESETS, LogStudentMixture

    if name in PRESETS:
        w = LogStudentMixture.preset(name)
        return "cut-in", w, w.true_probability_of
    from scenario_risk.data.heavy_tailed_worlds import HEAVY_WORLDS, heavy_world

    if name in HEAVY_WORLDS:
        w = heavy_world(name)
        return w.scenario, w, w.true_probability_of
    raise ValueError(f"unknown source {name!r}")


def one_set(source, scenario, exposure, driver, truth, seed, n_data, kde, nf=None) -> list[dict]:
    from scenario_risk import sampling
    from scenario_risk.assessor import Assessor
    from scenario_risk.smoothed import smoothed_estimate

    assessor = Assessor(scenario=scenario, driver=driver)
    # the source truncated to the valid set (the worlds lie inside it: the same draws as exposure.sample)
    X, _ = sampling.sample_valid(exposure, n_data, np.random.default_rng([seed, 1]), assessor.valid)
    t0 = time.perf_counter()
    sm = smoothed_estimate(assessor.simulate, X, valid=assessor.valid, seed=seed)
    t_sm = time.perf_counter() - t0
    base = {"scenario": source, "driver": driver, "n_data": n_data, "seed": seed, "truth": truth}
    rows = [dict(base, estimator="smoothed", p=sm.probability, lo=sm.ci[0], hi=sm.ci[1], seconds=t_sm,
                 simulations=sm.n_simulations, se=sm.std_error, sim_se=sm.sim_std_error),
            dict(base, estimator="empirical", p=sm.empirical.probability, lo=sm.empirical.ci[0],
                 hi=sm.empirical.ci[1], seconds=0.0, simulations=n_data)]
    if kde is not None:
        from scenario_risk.bootstrap import assess_refit
        from scenario_risk.density import KDE

        t0 = time.perf_counter()
        fitted = KDE().fit(X)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est = assessor.estimate(fitted, seed=seed, rel_error=kde, n_bootstrap=20, data=X,
                                    refit=assess_refit(fitted, seed))
        lo, hi = est.widest_ci
        rows.append(dict(base, estimator="kde", p=est.probability, lo=lo, hi=hi,
                         seconds=time.perf_counter() - t0, simulations=est.n_simulations))
    if nf is not None:
        from scenario_risk.bootstrap import assess_refit
        from scenario_risk.commands.assess import DEFAULT_BOOTSTRAP
        from scenario_risk.density import NormalizingFlow

        t0 = time.perf_counter()
        fitted = NormalizingFlow(seed=seed).fit(X)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est = assessor.estimate(fitted, seed=seed, rel_error=nf, n_bootstrap=DEFAULT_BOOTSTRAP["nf"], data=X,
                                    refit=assess_refit(fitted, seed))
        lo, hi = est.widest_ci
        rows.append(dict(base, estimator="nf", p=est.probability, lo=lo, hi=hi,
                         seconds=time.perf_counter() - t0, simulations=est.n_simulations))
    return rows


def summarise(df: pd.DataFrame) -> pd.DataFrame:
    out = []
    for (scenario, driver, n_data, estimator), g in df.groupby(["scenario", "driver", "n_data", "estimator"],
                                                                sort=False):
        r = g["p"] / g["truth"]
        with np.errstate(divide="ignore"):  # a lower bound of 0: infinite log-width
            width = np.log(g["hi"] / g["lo"])
        covered = (g["lo"] <= g["truth"]) & (g["truth"] <= g["hi"])
        out.append({"scenario": scenario, "driver": driver, "n": n_data, "estimator": estimator, "sets": len(g),
                    "seeds": f"{g['seed'].min()}-{g['seed'].max()}", "n x true P": g["truth"].iloc[0] * n_data,
                    "coverage %": 100 * covered.mean(), "median P/true": r.median(),
                    "rel. RMSE": math.sqrt(((r - 1) ** 2).mean()), "median log-width": width.median(),
                    "median s": g["seconds"].median()})
    return pd.DataFrame(out)


def markdown(table: pd.DataFrame) -> str:
    """Per (source, driver, n): coverage, median P / true P, relative RMSE and median log-width of the smoothed
    answer beside the empirical one's (and the plain KDE's where it ran), and the RMSE ratio empirical / smoothed."""
    head = ("| source | driver | n | n x P | sets | smoothed: coverage, P/true, rel. RMSE, log-width | empirical: "
            "coverage, P/true, rel. RMSE, log-width | RMSE empirical / smoothed | "
            "plain KDE, NF: sets, coverage, P/true |")
    lines = [head, "|---|---|---:|---:|---:|---|---|---:|---|"]
    for (src, drv, n), g in table.groupby(["scenario", "driver", "n"], sort=False):
        r = g.set_index("estimator")

        def cells(e: str, r=r) -> str:
            x = r.loc[e]
            return (f"{x['coverage %']:.0f} %, {x['median P/true']:.2f}, {x['rel. RMSE']:.3f}, "
                    f"{x['median log-width']:.2f}")

        sm, emp = r.loc["smoothed"], r.loc["empirical"]
        plain = "; ".join(f"{e.upper()} {r.loc[e, 'sets']}, {r.loc[e, 'coverage %']:.0f} %, "
                          f"{r.loc[e, 'median P/true']:.2f}" for e in ("kde", "nf") if e in r.index)
        lines.append(f"| {src} | {drv} | {n} | {sm['n x true P']:.3g} | {sm['sets']} | {cells('smoothed')} | "
                     f"{cells('empirical')} | {emp['rel. RMSE'] / sm['rel. RMSE']:.2f} | {plain} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", default=",".join(WORLD_ROWS),
                    help="source:driver,...; a source is a scenario (its world), a heavy-tailed cut-in exposure "
                         "(t-mixture, log-t2) or a heavy-tailed world (heavy-lead-braking, heavy-cut-out); 'heavy' "
                         "names the cut-in's 8 heavy-tailed rows, 'heavy-r157' the other 8 (default: the 12 world "
                         "rows)")
    ap.add_argument("--n-data", type=int, default=2916)
    ap.add_argument("--sets", type=int, default=100)
    ap.add_argument("--seed-start", type=int, default=4000)
    ap.add_argument("--kde-sets", type=int, default=0, help="data sets per row also answered by the plain KDE")
    ap.add_argument("--kde-rel-error", type=float, default=0.1)
    ap.add_argument("--nf-sets", type=int, default=0, help="data sets per row also answered by the plain NF "
                    "(`assess --density nf`: its combined interval, 5 refits)")
    ap.add_argument("--nf-rel-error", type=float, default=0.1)
    ap.add_argument("--out", default=None, help="CSV of every data set's answers")
    ap.add_argument("--summarise", nargs="+", default=None, metavar="CSV", help="only print the table of CSVs")
    ap.add_argument("--markdown", action="store_true", help="with --summarise: one Markdown row per source and "
                    "driver, the estimators side by side")
    args = ap.parse_args(argv)
    print(f"python scripts/validate/validate_world.py {' '.join(argv if argv is not None else sys.argv[1:])}", flush=True)
    if args.summarise:
        df = pd.concat([pd.read_csv(f) for f in args.summarise], ignore_index=True)
        table = summarise(df)
        print(markdown(table) if args.markdown else table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
        return 0
    rows = []
    t0 = time.perf_counter()
    for row in ROW_SETS.get(args.rows, args.rows.split(",")):
        source, driver = row.split(":")
        scenario, exposure, true_of = _source(source)
        truth = true_of(driver)
        for k in range(args.sets):
            seed = args.seed_start + k
            kde = args.kde_rel_error if k < args.kde_sets else None
            nf = args.nf_rel_error if k < args.nf_sets else None
            rows += one_set(source, scenario, exposure, driver, truth, seed, args.n_data, kde, nf)
        df = pd.DataFrame(rows)
        if args.out:
            df.to_csv(args.out, index=False)
        mine = (df["scenario"] == source) & (df["driver"] == driver)
        part = summarise(df[mine])
        print(part.to_string(index=False, header=len(rows) == int(mine.sum()),
                             float_format=lambda v: f"{v:.3g}"), f"({time.perf_counter() - t0:.0f} s)", flush=True)
    print()
    print(summarise(pd.DataFrame(rows)).to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
