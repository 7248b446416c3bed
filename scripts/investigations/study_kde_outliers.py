"""How much of a study's KDE held-out log-likelihood gap to the truth comes from its worst few test points, and
what the data's most extreme draw does to the KDE when it is fitted on.

Refits each unit's KDE (deterministic: the unit's split of the study's data, `KDE().fit`), scores its test set
under the KDE and under the world's exact density and prints, per unit, the mean and median of
log p_KDE - log p_true, the part of the mean that the worst test point alone contributes, whether the data's most
extreme draw (the row of least true density) is in the fitting part, and the unit's LOO bandwidth and accurate P
(from the study's table); then the worst points of the units. The refit reproduces the study's `loglik_test`
exactly (checked).

    python scripts/investigations/study_kde_outliers.py docs/study-quick-lead-braking
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from envs.scenarios import get_scenario
from scenario_risk.data import bundled, world
from scenario_risk.density.kde import KDE
from scenario_risk.study.units import split


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", type=Path, help="a finished study folder on a scenario's bundled data")
    ap.add_argument("--worst", type=int, default=5, help="worst test points to list (default 5)")
    args = ap.parse_args()
    ident = json.loads((args.study / "study.json").read_text())
    scenario = ident["preset"].get("scenario", "cut-in")
    X = bundled(scenario).to_numpy()[: ident["data"]["rows"]]
    w = world(scenario)
    t = pd.read_parquet(args.study / "results.parquet")
    kde_rows = t[t["estimator"] == "kde"]
    names = get_scenario(scenario).param_names
    lt_all = np.asarray(w.log_prob(X))
    extreme = int(np.argmin(lt_all))
    print(f"study {args.study} ({scenario}, {len(X)} rows): {len(kde_rows)} KDE units; the most extreme draw is row "
          f"{extreme} ({', '.join(f'{n} {v:.2f}' for n, v in zip(names, X[extreme]))}; log p_true "
          f"{lt_all[extreme]:.1f}); true P {float(t['true_probability'].iloc[0]):.4g}")
    print("fraction rep  mean(lp_kde)  mean(lp_true)  mean gap  median gap  worst point's share  extreme in fit  "
          "bandwidth  accurate P")
    worst = []
    for _, row in kde_rows.iterrows():
        fit, test = split(len(X), row["fraction"], int(row["split_seed"]), X.shape[1])
        cells = "      n/a           n/a        n/a         n/a     n/a (no test set)"
        if test.size:
            lp = np.asarray(KDE().fit(X[fit]).log_prob(X[test]))
            assert float(lp.mean()) == row["loglik_test"], "the refit does not reproduce the study's loglik_test"
            lt = lt_all[test]
            d = lp - lt
            i = int(np.argmin(d))
            cells = (f"{lp.mean():12.3f}  {lt.mean():13.3f}  {d.mean():8.3f}  {np.median(d):10.3f}  "
                     f"{d[i] / len(d) / d.mean():18.1%}")
            worst.append((d[i], X[test][i]))
        print(f"{row['fraction']:8.3f} {int(row['repetition']):3d}  {cells}  {str(extreme in set(fit)):>14}  "
              f"{row['kde_bandwidth']:9.3f}  {row['accurate_probability']:10.4f}")
    print(f"the worst point of each unit, log p_KDE - log p_true [nats], parameters {', '.join(names)}:")
    seen = set()
    for gap, x in sorted(worst, key=lambda g: g[0]):
        key = tuple(np.round(x, 6))
        if key in seen:
            continue
        seen.add(key)
        print(f"  {gap:12.1f}  " + ", ".join(f"{v:.2f}" for v in x))
        if len(seen) >= args.worst:
            break


if __name__ == "__main__":
    main()
