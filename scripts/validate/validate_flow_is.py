"""The flow as importance density against the KDE (#25): adaptive importance sampling to +-R on the Gaussian corner
z_1 > t, z_2 > t in d dimensions (scenario_risk.validation.analytic, exact P), Adaptive(proposal="kde") against
Adaptive(proposal="flow"), the same seeds for both.

Per (d, proposal): coverage of the exact P by the 95 % interval, mean / truth and its z-score, the spread (standard
deviation of the estimates over their median reported standard error, asked to be <= 1.25; and the ratio of the 90th
to the 10th percentile of P_hat / P), flagged share, median simulations, median final-stage runs, and crude MC's runs
for the same target, (1 - P) / (P (R / 1.96)^2), over the median simulations. Every run is appended to --csv as it
ends (a rerun with the same --csv skips the runs already there), seed-major, so that an interrupted run leaves every
row with about the same seeds.

    python scripts/validate/validate_flow_is.py --seeds 50 --first-seed 20000 --csv runs.csv   # the docs' table
    python scripts/validate/validate_flow_is.py --seeds 2 --first-seed 0 --dims 4 20          # cost of one run
    python scripts/validate/validate_flow_is.py --summarise runs.csv                           # the table again
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import warnings

import numpy as np
import pandas as pd

from scenario_risk.assessor import Adaptive, Assessor, RiskWarning
from scenario_risk.options import PROPOSALS
from scenario_risk.sampling import Z95
from scenario_risk.validation.analytic import Problem, crude_runs_for, gaussian_exposure

KEY = ["d", "proposal", "P", "seed"]


def run_one(d: int, proposal: str, p: float, seed: int, rel_error: float, max_simulations: int | None = None) -> dict:
    """One estimate of the corner's P in d dimensions with the given proposal (at most max_simulations): its row."""
    problem = Problem("corner", p, gaussian_exposure(d))
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RiskWarning)
        est = Assessor(simulator=problem).estimate(problem.density, seed=seed, rel_error=rel_error,
                                                   options=Adaptive(proposal=proposal),
                                                   max_simulations=max_simulations)
    lo, hi = est.ci
    return {"d": d, "proposal": proposal, "P": p, "seed": seed, "estimate": est.probability,
            "std_error": est.std_error, "ci_low": lo, "ci_high": hi, "covered": bool(lo <= p <= hi),
            "reliable": est.reliable, "pareto_k": est.pareto_k, "collisions_is": est.collisions_is,
            "n_simulations": est.n_simulations, "n_final": est.n_final, "rel_half_width": est.rel_half_width,
            "target_met": est.target_met, "target": rel_error, "max_simulations": max_simulations or 10**7,
            "seconds": time.perf_counter() - t0}


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (d, proposal, P): see the module docstring."""
    rows = []
    for (d, proposal, p), g in runs.groupby(["d", "proposal", "P"], sort=True):
        ratio = g["estimate"] / p
        sem = g["estimate"].std(ddof=1) / math.sqrt(len(g))
        sims = g["n_simulations"].median()
        target = g["target"].iloc[0]
        rows.append({
            "d": d, "proposal": proposal, "P": p, "seeds": len(g), "cap": g["max_simulations"].iloc[0],
            "coverage %": 100 * g["covered"].mean(),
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
    one = {"coverage %", "flagged %", "target met %", "median half-width %", "median s / run"}
    lines = ["| " + " | ".join(table.columns) + " |", "|" + "---|" * len(table.columns)]
    for _, r in table.iterrows():
        cells = []
        for c in table.columns:
            v = r[c]
            if c == "P":
                cells.append(f"{v:.0e}")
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
        runs = pd.concat([pd.read_csv(f) for f in args.summarise], ignore_index=True).drop_duplicates(KEY)
        print(markdown(summarise(runs)))
        return 0
    done = set()
    if args.csv and os.path.exists(args.csv):
        done = {tuple(k) for k in pd.read_csv(args.csv)[KEY].itertuples(index=False)}
    rows = []
    t0 = time.perf_counter()
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        if args.max_minutes is not None and time.perf_counter() - t0 > 60 * args.max_minutes:
            print(f"stopped before seed {seed}: --max-minutes {args.max_minutes}", file=sys.stderr)
            break
        for d in args.dims:
            for proposal in args.proposal:
                if (d, proposal, args.p, seed) in done:
                    continue
                row = run_one(d, proposal, args.p, seed, args.rel_error, args.max_simulations)
                rows.append(row)
                print(f"seed {seed} d={d} {proposal}: P/truth {row['estimate'] / args.p:.3f}, covered "
                      f"{row['covered']}, {row['n_simulations']} simulations ({row['n_final']} final), "
                      f"{row['seconds']:.1f} s ({time.perf_counter() - t0:.0f} s in all)", file=sys.stderr,
                      flush=True)
                if args.csv:
                    pd.DataFrame([row]).to_csv(args.csv, mode="a", header=not os.path.exists(args.csv), index=False)
    runs = pd.DataFrame(rows)
    if args.csv:
        runs = pd.read_csv(args.csv)
        runs = runs[runs["seed"].between(args.first_seed, args.first_seed + args.seeds - 1)
                    & runs["d"].isin(args.dims) & runs["proposal"].isin(args.proposal) & (runs["P"] == args.p)]
    if len(runs):
        print(markdown(summarise(runs)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
