"""The flow as importance density against the KDE (#25): adaptive importance sampling to +-R on the Gaussian corner
z_1 > t, z_2 > t in d dimensions (scenario_risk.validation.analytic, exact P), and on a built-in scenario
(--scenario, e.g. lead-braking-k16) under its world's exact density (scenario_risk.data.world) against the world's
stored true P for --driver, proposal "kde" against "flow" and "gaussian", the same seeds for each. The adaptive
options are the Assessor's defaults for the problem with the proposal replaced, as `scenario-risk assess --proposal`
runs them: Adaptive() for the corner (a user's simulator), SCENARIO_ADAPTIVE for a built-in scenario (edge
coordinates, 0.15 to p); --user-options runs a scenario with Adaptive() instead (the rows of sessions 10-11, which
did so by mistake, have options "Adaptive()" in the CSV).

Per (problem, d, P, proposal, options): coverage of the true P by the 95 % interval (and the share of runs whose
interval lies below the truth, and above it), mean / truth and its z-score, the spread (standard
deviation of the estimates over their median reported standard error, asked to be <= 1.25; and the ratio of the 90th
to the 10th percentile of P_hat / P), flagged share, median simulations, median final-stage runs, and crude MC's runs
for the same target, (1 - P) / (P (R / 1.96)^2), over the median simulations. Every run is appended to --csv as it
ends (a rerun with the same --csv skips the runs already there), seed-major, so that an interrupted run leaves every
row with about the same seeds.

    python scripts/validate/validate_flow_is.py --seeds 50 --first-seed 20000 --csv runs.csv   # corner, P = 1e-4
    python scripts/validate/validate_flow_is.py --corners 4:1e-3 20:1e-4 --scenario lead-braking-k16 --csv runs.csv
    python scripts/validate/validate_flow_is.py --seeds 2 --first-seed 0 --dims 4 20          # cost of one run
    python scripts/validate/validate_flow_is.py --summarise docs/benchmarks/validate_flow_is_runs.csv
        # docs/flow-importance.md's table (its commands: docs/benchmarks/validate_flow_is.txt)
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings

from dataclasses import replace

import numpy as np
import pandas as pd

from scenario_risk.assessor import Adaptive, Assessor, RiskWarning
from scenario_risk.data import world
from scenario_risk.options import PROPOSALS
from scenario_risk.sampling import Z95
from scenario_risk.validation.analytic import Problem, crude_runs_for, gaussian_exposure

KEY = ["problem", "d", "proposal", "options", "P", "seed"]
SCENARIOS = ("lead-braking", "lead-braking-k4", "lead-braking-k8", "lead-braking-k16")


def corner_task(spec: str) -> tuple[str, int, float]:
    """'D:P' (e.g. '20:1e-4') -> ('corner', D, P)."""
    d, _, p = spec.partition(":")
    try:
        return "corner", int(d), float(p)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a corner is D:P (e.g. 20:1e-4), got {spec!r}") from None


def scenario_task(name: str, driver: str) -> tuple[str, int, float]:
    """(scenario, d, its world's stored true P for the driver)."""
    w = world(name)
    return name, len(w.names), float(w.true_probability_of(driver))


def options_label(problem: str, user_options: bool) -> str:
    """The CSV's name of the adaptive options a run starts from: the Assessor's defaults for the problem
    (Adaptive() for the corner, SCENARIO_ADAPTIVE for a built-in scenario), or Adaptive() with user_options."""
    return "Adaptive()" if problem == "corner" or user_options else "SCENARIO_ADAPTIVE"


def run_one(problem: str, d: int, proposal: str, p: float, seed: int, rel_error: float,
            max_simulations: int | None = None, driver: str | None = None, user_options: bool = False) -> dict:
    """One estimate with the given proposal (at most max_simulations): its row. problem 'corner': the Gaussian
    corner's P in d dimensions; otherwise a scenario, under its world for the driver, whose true P is p. The
    Assessor's default adaptive options with the proposal replaced (user_options: Adaptive()'s)."""
    t0 = time.perf_counter()
    if problem == "corner":
        corner = Problem("corner", p, gaussian_exposure(d))
        assessor, density, truth_se = Assessor(simulator=corner), corner.density, 0.0
    else:
        # crude_limit=0: importance sampling always (auto would answer the built-in scenario by crude MC)
        assessor, density = Assessor(scenario=problem, driver=driver, crude_limit=0), world(problem)
        truth_se = float(density.true_std_error_of(driver))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RiskWarning)
        options = options_label(problem, user_options)
        base = Adaptive() if options == "Adaptive()" else assessor.default_options
        est = assessor.estimate(density, seed=seed, rel_error=rel_error, options=replace(base, proposal=proposal),
                                max_simulations=max_simulations)
    lo, hi = est.ci
    return {"problem": problem, "driver": driver or "", "d": d, "proposal": proposal, "options": options, "P": p,
            "P_std_error": truth_se,
            "seed": seed, "estimate": est.probability,
            "std_error": est.std_error, "ci_low": lo, "ci_high": hi, "covered": bool(lo <= p <= hi),
            "reliable": est.reliable, "pareto_k": est.pareto_k, "collisions_is": est.collisions_is,
            "n_simulations": est.n_simulations, "n_final": est.n_final, "rel_half_width": est.rel_half_width,
            "target_met": est.target_met, "target": rel_error, "max_simulations": max_simulations or 10**7,
            "seconds": time.perf_counter() - t0}


def read_runs(path: str) -> pd.DataFrame:
    """A --csv file's runs; rows written before the scenario mode (no 'problem' column) are the corner's, rows
    written before the 'options' column ran Adaptive()."""
    runs = pd.read_csv(path)
    if "problem" not in runs:
        runs.insert(0, "problem", "corner")
    if "options" not in runs:
        runs.insert(runs.columns.get_loc("proposal") + 1, "options", "Adaptive()")
    runs["options"] = runs["options"].fillna("Adaptive()")
    return runs


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (problem, d, proposal, options, P): see the module docstring."""
    rows = []
    # the corner's rows first, then the scenarios', each by d, the larger P first
    runs = runs.assign(order=runs["problem"].ne("corner"), minus_p=-runs["P"])
    groups = runs.groupby(["order", "d", "problem", "minus_p", "options", "proposal"], sort=True)
    for (_, d, problem, _, options, proposal), g in groups:
        p = g["P"].iloc[0]
        ratio = g["estimate"] / p
        sem = g["estimate"].std(ddof=1) / math.sqrt(len(g))
        sims = g["n_simulations"].median()
        target = g["target"].iloc[0]
        rows.append({
            "problem": problem if problem == "corner" else f"{problem} ({g['driver'].iloc[0]})",
            "d": d, "proposal": proposal, "options": options, "P": p, "seeds": len(g),
            "cap": g["max_simulations"].iloc[0],
            "coverage %": 100 * g["covered"].mean(),
            "truth above %": 100 * (g["ci_high"] < p).mean() if "ci_high" in g else math.nan,  # interval too low
            "truth below %": 100 * (g["ci_low"] > p).mean() if "ci_low" in g else math.nan,
            "mean/truth": ratio.mean(),
            "z of mean": (g["estimate"].mean() - p) / sem if sem > 0 else float("nan"),
            "sd / median SE": g["estimate"].std(ddof=1) / g["std_error"].median(),
            "P90/P10": ratio.quantile(0.9) / ratio.quantile(0.1),
            "flagged %": 100 * (1 - g["reliable"].mean()),
            "target met %": 100 * g["target_met"].astype(bool).mean(),
            "median half-width %": 100 * g["rel_half_width"].median(),
            "median simulations": sims,
            "median final runs": g["n_final"].median(),
            "crude MC / ours": crude_runs_for(p, target / Z95) / sims,
            "median s / run": g["seconds"].median(),
        })
    return pd.DataFrame(rows)


def markdown(table: pd.DataFrame) -> str:
    """The summary as a markdown table."""
    two = {"mean/truth", "z of mean", "sd / median SE", "P90/P10"}
    one = {"coverage %", "truth above %", "truth below %", "flagged %", "target met %", "median half-width %",
           "median s / run"}
    lines = ["| " + " | ".join(table.columns) + " |", "|" + "---|" * len(table.columns)]
    for _, r in table.iterrows():
        cells = []
        for c in table.columns:
            v = r[c]
            if c == "P":
                cells.append(f"{v:.0e}" if v == float(f"{v:.0e}") else f"{v:.3e}")
            elif c == "crude MC / ours" and v < 10:
                cells.append(f"{v:.2f}")  # below 1: crude MC would have needed fewer
            elif isinstance(v, (float, np.floating)):
                cells.append(f"{v:.2f}" if c in two else f"{v:.1f}" if c in one else f"{v:,.0f}")
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n".join(__doc__.splitlines()[1:]))
    ap.add_argument("--dims", type=int, nargs="+", default=[4, 8, 12, 20], help="dimensions d (default 4 8 12 20)")
    ap.add_argument("--proposal", nargs="+", default=list(PROPOSALS), choices=PROPOSALS)
    ap.add_argument("--p", type=float, default=1e-4, help="the corner's exact P (default 1e-4)")
    ap.add_argument("--corners", type=corner_task, nargs="*", metavar="D:P",
                    help="the corners to run, each D:P (e.g. 4:1e-3 20:1e-4), in place of --dims x --p; "
                         "none (--corners alone): only the scenarios")
    ap.add_argument("--scenario", nargs="+", default=[], choices=SCENARIOS,
                    help="built-in scenarios too, each under its world's exact density against its stored true P")
    ap.add_argument("--driver", default="cc_human", help="the scenarios' driver (default cc_human)")
    ap.add_argument("--user-options", action="store_true",
                    help="run the scenarios with Adaptive() (a user's simulator's options), not SCENARIO_ADAPTIVE")
    ap.add_argument("--rel-error", type=float, default=0.1, help="precision target R (default 0.1)")
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--first-seed", type=int, default=20_000, help="seeds first-seed .. first-seed + seeds - 1")
    ap.add_argument("--max-simulations", type=int, default=None,
                    help="cap on one run's simulations (default the Assessor's, 1e7); a run it stops misses the "
                         "target (the 'target met' column)")
    ap.add_argument("--csv", help="append every run to this CSV file; runs already in it are skipped")
    ap.add_argument("--max-minutes", type=float, default=None,
                    help="start no run after this many minutes (the table then has the seeds that fit)")
    ap.add_argument("--summarise", nargs="+", metavar="CSV", help="no runs: the table of the rows in these files")
    args = ap.parse_args(argv)
    print(f"python scripts/validate/validate_flow_is.py {' '.join(argv if argv is not None else sys.argv[1:])}")
    if args.summarise:
        runs = pd.concat([read_runs(f) for f in args.summarise], ignore_index=True).drop_duplicates(KEY)
        print(markdown(summarise(runs)))
        return 0
    tasks = args.corners if args.corners is not None else [("corner", d, args.p) for d in args.dims]
    tasks = tasks + [scenario_task(name, args.driver) for name in args.scenario]
    done = set()
    if args.csv and os.path.exists(args.csv):
        done = {tuple(k) for k in read_runs(args.csv)[KEY].itertuples(index=False)}
    rows = []
    t0 = time.perf_counter()
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        if args.max_minutes is not None and time.perf_counter() - t0 > 60 * args.max_minutes:
            print(f"stopped before seed {seed}: --max-minutes {args.max_minutes}", file=sys.stderr)
            break
        for problem, d, p in tasks:
            for proposal in args.proposal:
                options = options_label(problem, args.user_options)
                if (problem, d, proposal, options, p, seed) in done:
                    continue
                row = run_one(problem, d, proposal, p, seed, args.rel_error, args.max_simulations,
                              driver=None if problem == "corner" else args.driver, user_options=args.user_options)
                rows.append(row)
                print(f"seed {seed} {problem} d={d} {proposal}: P/truth {row['estimate'] / p:.3f}, covered "
                      f"{row['covered']}, {row['n_simulations']} simulations ({row['n_final']} final), "
                      f"{row['seconds']:.1f} s ({time.perf_counter() - t0:.0f} s in all)", file=sys.stderr,
                      flush=True)
                if args.csv:
                    pd.DataFrame([row]).to_csv(args.csv, mode="a", header=not os.path.exists(args.csv), index=False)
    runs = pd.DataFrame(rows)
    if args.csv:
        runs = read_runs(args.csv)
        wanted = pd.MultiIndex.from_tuples([(t[0], t[1], t[2]) for t in tasks], names=["problem", "d", "P"])
        runs = runs[runs["seed"].between(args.first_seed, args.first_seed + args.seeds - 1)
                    & runs["proposal"].isin(args.proposal)
                    & pd.MultiIndex.from_frame(runs[["problem", "d", "P"]]).isin(wanted)]
    if len(runs):
        print(markdown(summarise(runs)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
