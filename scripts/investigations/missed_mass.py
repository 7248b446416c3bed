"""Where does the importance density of the adaptive path miss the cut-in's failure set, and what does it cost?

For each seed, the Assessor's IS path (crude_limit=0, as for a user's policy) estimates P under the synthetic
world to +-10 %; its final importance density q is then scored on reference collisions drawn from p itself:
their weights w = c p / q give the run's true relative standard error sqrt((E_p[w | F] / P - 1) / n_final)
(the second moment of the final stage's per-run contribution, E_q[v^2] = P E_p[w | F]), to set beside the one the
run reported, and the share of P carried by collisions whose weight exceeds 50 P (the part of the failure set
that q reaches 50 times less often than the estimate needs).

    python scripts/investigations/missed_mass.py --seeds 8            # x units with 0.05 or 0.15 defensive share vs SCENARIO_ADAPTIVE
"""

from __future__ import annotations

import argparse
import math
import warnings

import numpy as np
import pandas as pd

from envs.params import PARAM_NAMES
from scenario_risk import Assessor
from scenario_risk.assessor import SCENARIO_ADAPTIVE, Adaptive
from scenario_risk.data import SyntheticWorld
from scenario_risk.validation.cutin import crude_collisions

VARIANTS = {
    "x units, p share 0.05 (Adaptive() before)": Adaptive(kde_share=0.8, p_share=0.05),
    "x units, p share 0.15": Adaptive(kde_share=0.7, p_share=0.15),
    "edge units, p share 0.15 (SCENARIO_ADAPTIVE)": SCENARIO_ADAPTIVE,
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--reference-runs", type=int, default=4_000_000)
    args = ap.parse_args(argv)
    world = SyntheticWorld()
    P = world.true_probability
    Xc, log_zp = crude_collisions(world, args.reference_runs, seed=123)
    print(f"{len(Xc)} reference collisions from {args.reference_runs} crude runs of the world (P = {P:.4e})")
    rows = []
    for name, options in VARIANTS.items():
        for seed in range(args.seeds):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                est = Assessor(crude_limit=0).estimate(world, seed=seed, rel_error=0.1, options=options)
            log_c = math.log(est.n_final / est.tries_is) - log_zp
            w = np.exp(world.log_prob(Xc) - est.importance_density.log_prob(Xc) + log_c)
            rel = w / P
            rows.append({"variant": name, "seed": seed, "estimate / P": est.probability / P,
                         "reported rel. SE": est.std_error / est.probability,
                         "true rel. SE": math.sqrt(max(w.mean() / P - 1, 0) / est.n_final),
                         "n_final": est.n_final, "share of P with w > 50 P": float((rel > 50).mean()),
                         "max w / P": float(rel.max())})
            if seed == 0:
                big = Xc[rel > 50]
                if len(big):
                    print(f"{name}, seed 0: medians of the collisions with w > 50 P:",
                          ", ".join(f"{n} {v:.2f}" for n, v in zip(PARAM_NAMES, np.median(big, 0))),
                          "| of all collisions:", ", ".join(f"{n} {v:.2f}" for n, v in zip(PARAM_NAMES, np.median(Xc, 0))))
    df = pd.DataFrame(rows)
    df["true / reported"] = df["true rel. SE"] / df["reported rel. SE"]
    pd.set_option("display.width", 200)
    print(df.round(4).to_string(index=False))
    summary = df.groupby("variant", sort=False).agg(
        **{"median true / reported": ("true / reported", "median"), "mean true / reported": ("true / reported", "mean"),
           "median n_final": ("n_final", "median"), "median share w > 50 P": ("share of P with w > 50 P", "median")})
    print(summary.round(3).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
