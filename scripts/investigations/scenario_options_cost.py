"""Which part of a built-in scenario's adaptive options costs runs: 0.15 of the mixture to p, or edge coordinates?

SCENARIO_ADAPTIVE (scenario_risk.options) is Adaptive(kde_share=0.7, p_share=0.15, edge_coordinates="all"). On
lead-braking-k4 (d = 8) with the KDE proposal it needed a median 55 786 simulations against 35 130 with Adaptive()
(docs/flow-importance.md, seeds 40000+), and Adaptive() under-covered there (91.5 %). This runs the four
combinations on the same seeds, at the validation's precision target (rel_error 0.1), scored against the world's
stored true P: median simulations, coverage of the truth, and the true relative error (RMSE / P) over the median
reported one. Design seeds (0-99 by default), never a validation table's.

    python scripts/investigations/scenario_options_cost.py [--scenario lead-braking-k4] [--seeds 100]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings

import numpy as np
import pandas as pd

VARIANTS = {
    "Adaptive()": {},
    "0.15 to p": {"kde_share": 0.7, "p_share": 0.15},
    "edge coordinates": {"edge_coordinates": "all"},
    "SCENARIO_ADAPTIVE (both)": {"kde_share": 0.7, "p_share": 0.15, "edge_coordinates": "all"},
}


def main(argv: list[str] | None = None) -> int:
    from scenario_risk.assessor import Adaptive, Assessor, RiskWarning
    from scenario_risk.data import world
    from scenario_risk.options import SCENARIO_ADAPTIVE

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="lead-braking-k4")
    ap.add_argument("--driver", default="cc_human")
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--rel-error", type=float, default=0.1)
    args = ap.parse_args(argv)
    print(f"python scripts/investigations/scenario_options_cost.py {' '.join(argv if argv is not None else sys.argv[1:])}",
          flush=True)
    assert Adaptive(**VARIANTS["SCENARIO_ADAPTIVE (both)"]) == SCENARIO_ADAPTIVE  # the variant is the default
    if args.seeds < 1 or not 0 < args.rel_error < 1:
        ap.error(f"--seeds must be >= 1 and --rel-error in (0, 1), got {args.seeds} and {args.rel_error}")
    try:
        w = world(args.scenario)
        truth = float(w.true_probability_of(args.driver))
        assessor = Assessor(scenario=args.scenario, driver=args.driver, crude_limit=0)
    except ValueError as err:
        ap.error(str(err))
    rows = []
    t0 = time.perf_counter()
    for name, kw in VARIANTS.items():
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RiskWarning)
                est = assessor.estimate(w, seed=seed, rel_error=args.rel_error, options=Adaptive(**kw))
            lo, hi = est.ci
            rows.append({"options": name, "seed": seed, "p": est.probability, "se": est.std_error,
                         "covered": lo <= truth <= hi, "below": hi < truth, "sims": est.n_simulations,
                         "reliable": est.reliable})
        g = pd.DataFrame([r for r in rows if r["options"] == name])
        rmse = math.sqrt(float(((g["p"] - truth) ** 2).mean()))
        print(f"{name:26s} seeds {len(g)}  median simulations {g['sims'].median():8.0f}  coverage "
              f"{100 * g['covered'].mean():5.1f} % (truth above the interval {100 * g['below'].mean():4.1f} %)  "
              f"true / reported rel. error {rmse / float(np.median(g['se'])):.2f}  reliable "
              f"{100 * g['reliable'].mean():5.1f} %  ({time.perf_counter() - t0:.0f} s)", flush=True)
    print(f"{args.scenario}, {args.driver}: true P {truth:.4e}; KDE proposal, rel_error {args.rel_error}, seeds "
          f"{args.first_seed}-{args.first_seed + args.seeds - 1}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
