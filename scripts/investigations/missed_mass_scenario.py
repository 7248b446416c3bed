"""Where the adaptive importance sampling misses a scenario's failure set under its world, and what it costs (#25:
the lead-braking rows of docs/flow-importance.md covered 86-93 %, their misses nearly all on the low side; this
found the cause, those runs' options: Adaptive() against the Assessor's SCENARIO_ADAPTIVE).

For each seed, the Assessor's IS path (crude_limit=0, as for a user's simulator) estimates P under the scenario's
exact world to +-10 % with the given proposal; its final importance density q is then scored on reference
collisions drawn from the world itself (crude MC): their weights w = c p / q give the run's true relative standard
error sqrt((E_p[w | F] / P - 1) / n_final) to set beside the one it reported, and the share of P carried by
collisions whose weight exceeds 50 P (the part of the failure set q reaches 50 x less often than the estimate
needs). For those collisions it prints where they lie: each parameter's median, and its quantile in the world's
own collisions.

    python scripts/investigations/missed_mass_scenario.py --scenario lead-braking --driver cc_human --seeds 0-7
"""

from __future__ import annotations

import argparse
import math
import warnings
from dataclasses import replace

import numpy as np
import pandas as pd

from envs.scenarios import get_scenario
from scenario_risk import Assessor
from scenario_risk.assessor import Adaptive, RiskWarning
from scenario_risk.data import world as world_of
from scenario_risk.validation.cutin import crude_collisions

OPTIONS = {  # the adaptive options a run starts from; proposal replaced
    "scenario": "the Assessor's for a built-in scenario (SCENARIO_ADAPTIVE: edge coordinates, 0.15 to p)",
    "user": "Adaptive(), the Assessor's for a user's simulator (x units, 0.05 to p)",
}


def seeds_of(text: str) -> list[int]:
    a, _, b = text.partition("-")
    return list(range(int(a), int(b or a) + 1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="lead-braking")
    ap.add_argument("--driver", default="cc_human")
    ap.add_argument("--proposal", nargs="+", default=["kde"])
    ap.add_argument("--options", nargs="+", choices=OPTIONS, default=["scenario"],
                    help="; ".join(f"{k}: {v}" for k, v in OPTIONS.items()))
    ap.add_argument("--seeds", default="0-7", help="design seeds, e.g. 0-7")
    ap.add_argument("--reference-runs", type=int, default=4_000_000)
    args = ap.parse_args(argv)
    world = world_of(args.scenario)
    names = get_scenario(args.scenario).param_names
    Xc, log_zp = crude_collisions(world, args.reference_runs, seed=123, scenario=args.scenario, driver=args.driver)
    P = world.true_probability_of(args.driver)  # the stored truth (crude MC, relative SE 0.3-0.6 %)
    print(f"{args.scenario}, {args.driver}: {len(Xc)} reference collisions from {args.reference_runs} crude runs of "
          f"the world (P = {len(Xc) / args.reference_runs:.4e}; stored {P:.4e}, used below)")
    rows, big_rows = [], []
    variants = [(o, q) for o in args.options for q in args.proposal]
    for which, proposal in variants:
        assessor = Assessor(scenario=args.scenario, driver=args.driver, crude_limit=0)
        base = assessor.default_options if which == "scenario" else Adaptive()
        name = f"{which}, {proposal}"
        for seed in seeds_of(args.seeds):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RiskWarning)
                est = assessor.estimate(world, seed=seed, rel_error=0.1, options=replace(base, proposal=proposal))
            log_c = math.log(est.n_final / est.tries_is) - log_zp
            rel = np.exp(world.log_prob(Xc) - est.importance_density.log_prob(Xc) + log_c) / P
            big = rel > 50
            rows.append({"options, proposal": name, "seed": seed, "estimate / P": est.probability / P,
                         "covered": est.ci[0] <= P <= est.ci[1],
                         "reported rel. SE": est.std_error / est.probability,
                         "true rel. SE": math.sqrt(max(rel.mean() - 1, 0) / est.n_final), "n_final": est.n_final,
                         "simulations": est.n_simulations,
                         "share of P with w > 50 P": float(big.mean()), "max w / P": float(rel.max())})
            for k in range(4):
                col = Xc[:, k]
                big_rows.append({"options, proposal": name, "seed": seed, "parameter": names[k],
                                 "median (w > 50 P)": float(np.median(col[big])) if big.any() else math.nan,
                                 "median (all)": float(np.median(col)),
                                 "quantile in all": float((col < np.median(col[big])).mean()) if big.any()
                                 else math.nan})
    df = pd.DataFrame(rows)
    df["true / reported"] = df["true rel. SE"] / df["reported rel. SE"]
    pd.set_option("display.width", 200)
    print(df.round(4).to_string(index=False))
    print(df.groupby("options, proposal", sort=False).agg(
        **{"median true / reported": ("true / reported", "median"), "covered": ("covered", "mean"),
           "median share w > 50 P": ("share of P with w > 50 P", "median"),
           "median simulations": ("simulations", "median")}).round(3).to_string())
    where = pd.DataFrame(big_rows).groupby(["options, proposal", "parameter"], sort=False).median(numeric_only=True)
    print("\nwhere the collisions with w > 50 P lie (medians over seeds):")
    print(where.drop(columns="seed").round(3).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
