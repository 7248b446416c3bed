"""Coverage of the risk estimators on the cut-in itself: the FSM under a known exposure density.

--exposure world (default): the synthetic world behind the bundled data, whose density is known exactly and whose
true collision probability per cut-in was measured once with 10^7 crude Monte Carlo runs (P = 1.9e-3, relative
standard error 0.7 %). --exposure kde: the KDE fitted on the bundled data (what `scenario-risk assess` estimates
under by default); t-mixture, log-t2: heavy-tailed exposures with exact densities
(scenario_risk.data.heavy_tailed); for these three the reference probability comes from a crude MC of
--reference-runs runs made here. Every seed's 95 % interval either covers that probability or not; the
reference's own small uncertainty is added to each interval.

    python scripts/validate/validate_cutin.py --seeds 200                       # the default method (auto), the world
    python scripts/validate/validate_cutin.py --exposure world kde t-mixture log-t2 --seeds 200
    python scripts/validate/validate_cutin.py --seeds 200 --method adaptive paper
    python scripts/validate/validate_cutin.py --seeds 200 --rel-error 0.02
    python scripts/validate/validate_cutin.py --seeds 40 --true-error 3000000
        # also each run's true relative standard error: the variance of its weights over the collisions of a
        # 3e6-run crude MC from the world (E_q[(R p/q)^2] = E_p[R p/q])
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

from scenario_risk import Assessor
from scenario_risk.assessor import SCENARIO_ADAPTIVE, Adaptive, RiskWarning
from scenario_risk.data import SyntheticWorld


def crude_collisions(density, n: int, seed: int = 99, chunk: int = 1_000_000, scenario: str = "cut-in",
                     driver: str = "fsm") -> tuple[np.ndarray, float]:
    """The colliding parameter vectors among n valid draws from the density (rows of `scenario`, the built-in
    `driver`), and log Z_p (its acceptance rate)."""
    import envs
    from envs.scenarios import get_scenario
    from scenario_risk.sampling import sample_valid

    spec = get_scenario(scenario)
    rng, hits, tries = np.random.default_rng(seed), [], 0
    for start in range(0, n, chunk):
        X, t = sample_valid(density, min(chunk, n - start), rng, spec.is_valid)
        hits.append(X[envs.rollout(X, controller=driver, scenario=scenario)["collision"]])
        tries += t
    return np.concatenate(hits), math.log(n / tries)


def run_one(density, method: str, seed: int, reference=None, n_is: int = 10_000, options: Adaptive | None = None,
            truth: tuple[float, float] | None = None, rel_error: float | None = None, policy: bool = False,
            crude_limit: int | None = None) -> dict:
    """One estimate under density, scored against truth = (P, its standard error) (default: the density's own
    true_probability and true_std_error, as the synthetic world has them). The interval covers when it holds the
    truth once the truth's own error is added to each side in quadrature: P - hypot(P - lo, 1.96 se_truth) <=
    truth <= P + hypot(hi - P, 1.96 se_truth) (the reference's 0.3-0.7 % widens a 5 % half-width by a few
    hundredths of a per cent)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RiskWarning)
        if policy:  # the FSM called from Python through the vector env: an expensive simulator, no crude answer
            from envs.fsm import FSM

            assessor = Assessor(policy=FSM())
        else:
            assessor = Assessor(crude_limit=crude_limit)
        est = assessor.estimate(density, method=method, seed=seed, n_is=n_is, options=options, rel_error=rel_error)
    truth, se_truth = truth or (density.true_probability, density.true_std_error)
    lo, hi = est.ci
    row = {"method": method, "seed": seed, "estimate": est.probability, "std_error": est.std_error,
           "ci_low": lo, "ci_high": hi,
           "covered": (est.probability - math.hypot(est.probability - lo, 1.96 * se_truth) <= truth
                       <= est.probability + math.hypot(hi - est.probability, 1.96 * se_truth)),
           "covered_strict": lo <= truth <= hi,  # the interval as printed, the reference's own error not added
           "reliable": est.reliable,
           "pareto_k": est.pareto_k, "rel_half_width": est.rel_half_width, "n_simulations": est.n_simulations,
           "estimator": est.estimator}
    if reference is not None and est.importance_density is not None:
        # weights p_V / q_V of draws from p_V that collide; their mean is E_q[v^2] / P (truncation: c = Z_q / Z_p)
        Xc, log_zp = reference
        log_c = math.log(est.n_final / est.tries_is) - log_zp
        w = np.exp(density.log_prob(Xc) - est.importance_density.log_prob(Xc) + log_c)
        row["true_rel_se"] = math.sqrt(max(w.mean() / truth - 1.0, 0.0) / est.n_final)
    return row


def summarise(runs: pd.DataFrame, truth: float, se_truth: float = 0.0) -> pd.DataFrame:
    """One row per method: coverage (of the interval widened by the reference's own error; strict: the interval as
    printed), the mean against the truth (z: in standard errors of the mean and of the
    truth together), the spread of the estimates against the median reported standard error (should be <= 1.25),
    the median relative half-width and simulations, the flags."""
    rows = []
    for method, g in runs.groupby("method", sort=False):
        sd = g["estimate"].std(ddof=1)
        rel = g["reliable"].astype(bool)
        rows.append({"method": method, "seeds": len(g), "coverage %": round(100 * g["covered"].mean(), 1),
                     "strict coverage %": round(100 * g["covered_strict"].mean(), 1),
                     "mean / truth": round(g["estimate"].mean() / truth, 4),
                     "z of mean": round((g["estimate"].mean() - truth) / math.hypot(sd / math.sqrt(len(g)), se_truth),
                                        2),
                     "sd / median SE": round(sd / g["std_error"].median(), 2),
                     "median half-width %": round(100 * g["rel_half_width"].median(), 1),
                     "median simulations": int(g["n_simulations"].median()),
                     "flagged %": round(100 * (1 - rel.mean()), 1),
                     "coverage if reliable %": round(100 * g.loc[rel, "covered"].mean(), 1) if rel.any() else None,
                     "crude-MC answers %": round(100 * (g["estimator"] == "crude MC").mean())})
        if "true_rel_se" in g:
            rows[-1]["median true rel. SE"] = g["true_rel_se"].median()
    return pd.DataFrame(rows)


def exposure(name: str, reference_runs: int):
    """The density and its (P, standard error): stored for the world, a crude MC of reference_runs runs otherwise."""
    if name == "world":
        density = SyntheticWorld()
        return density, (density.true_probability, density.true_std_error)
    if name == "kde":
        from scenario_risk.data import bundled, parameters
        from scenario_risk.density import KDE

        density = KDE().fit(parameters(bundled()))
    else:
        from scenario_risk.data.heavy_tailed import LogStudentMixture

        density = LogStudentMixture.preset(name)
    Xc, _ = crude_collisions(density, reference_runs, seed=123)
    p = len(Xc) / reference_runs
    return density, (p, math.sqrt(p * (1 - p) / reference_runs))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=0, help="seeds first-seed .. first-seed + seeds - 1")
    ap.add_argument("--method", nargs="+", default=["auto"], choices=["auto", "adaptive", "paper"])
    ap.add_argument("--exposure", nargs="+", default=["world"], choices=["world", "kde", "t-mixture", "log-t2"],
                    help="world: the synthetic world's true density; kde: the KDE of the bundled data; t-mixture, "
                         "log-t2: heavy-tailed exposures (scenario_risk.data.heavy_tailed)")
    ap.add_argument("--reference-runs", type=int, default=30_000_000,
                    help="crude MC runs for the reference probability of kde, t-mixture, log-t2 (default 3e7)")
    ap.add_argument("--rel-error", type=float, default=None,
                    help="precision target of every estimate (default: the method's own, 0.05 for auto)")
    ap.add_argument("--wide-kernel", default=None, choices=["gaussian", "student"],
                    help="kernels of the adaptive method's wide component (Adaptive.wide_kernel; default: the "
                         "Assessor's default options)")
    ap.add_argument("--options", choices=["default", "plain"], default="default",
                    help="adaptive options: the Assessor's default (SCENARIO_ADAPTIVE: edge-coordinate kernels, "
                         "0.15 defensive share) or plain x-unit kernels with 0.05 to p (the default before)")
    ap.add_argument("--crude-limit", type=int, default=None,
                    help="the Assessor's crude_limit (0: always importance sampling, as for a user's policy)")
    ap.add_argument("--n-is", type=int, default=10_000, help="importance-sampling runs per estimate")
    ap.add_argument("--policy", action="store_true",
                    help="simulate through the vector env with the FSM policy called from Python (an expensive "
                         "simulator: the default method answers with importance sampling)")
    ap.add_argument("--rows", default=None, metavar="FILE.csv",
                    help="also write every seed's row (exposure, method, estimate, interval, flags) to this file")
    ap.add_argument("--true-error", type=int, default=0, metavar="N",
                    help="also each run's true relative standard error, from the collisions of N crude runs")
    args = ap.parse_args(argv)
    if args.seeds < 2:
        ap.error("--seeds: expected at least 2")
    print(f"python scripts/validate/validate_cutin.py {' '.join(argv if argv is not None else sys.argv[1:])}")
    for name in args.exposure:
        t0 = time.perf_counter()
        density, truth = exposure(name, args.reference_runs)
        reference = crude_collisions(density, args.true_error) if args.true_error > 0 else None
        rows = []
        for method in args.method:
            base = SCENARIO_ADAPTIVE if args.options == "default" else Adaptive(kde_share=0.8, p_share=0.05)
            options = (None if args.options == "default" else base) if args.wide_kernel is None else replace(
                base, wide_kernel=args.wide_kernel)
            rows += [run_one(density, method, seed, reference, args.n_is, options, truth, args.rel_error,
                             args.policy, args.crude_limit) for seed in range(args.first_seed, args.first_seed + args.seeds)]
        print(f"\n{name}: reference P = {truth[0]:.4e} +- {truth[1]:.1e} ({time.perf_counter() - t0:.0f} s)",
              flush=True)
        table = pd.DataFrame(rows)
        print(summarise(table, *truth).to_string(index=False, float_format=lambda v: f"{v:.4g}"), flush=True)
        if args.rows:
            table.insert(0, "exposure", name)
            table["truth"], table["truth_se"] = truth
            table.to_csv(args.rows, mode="a", header=not os.path.exists(args.rows), index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
