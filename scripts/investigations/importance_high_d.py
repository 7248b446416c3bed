"""Why the KDE and the flow need so many runs as importance densities at d = 20 (#25), and what the Gaussian
proposal changes: on the Gaussian corner z_1 > t, z_2 > t (scenario_risk.validation.analytic), per design seed and
proposal, the adaptation stages' pools (collisions, and the effective sample size of their weights p / q_mix) and
the final importance density's relative variance per run, E_{p|F}[p / q] / P - 1, from 100 000 exact draws of p
restricted to the failure set (truncated normals in z_1, z_2), for the mixture q and each of its components alone;
384 x that variance is the final stage's runs for a 95 % half-width of 10 %.

    python scripts/investigations/importance_high_d.py --seeds 0 1 2 > docs/benchmarks/importance_high_d.txt
"""

from __future__ import annotations

import argparse
import math
import warnings

import numpy as np
from scipy import special, stats

import scenario_risk.assessor as assessor_module
import scenario_risk.importance as importance
from scenario_risk.assessor import Adaptive, Assessor, RiskWarning
from scenario_risk.validation.analytic import Problem, gaussian_exposure


class _Stop(Exception):
    pass


def adapted(problem: Problem, seed: int, proposal: str) -> tuple[object, list[tuple[int, int, float]]]:
    """The final importance density the adaptive IS builds (its final stage not run) and per stage (pool runs,
    collisions, effective size of the collisions' weights)."""
    pools: list[tuple[int, int, float]] = []
    captured: dict = {}
    original_runs, original_phase = assessor_module._critical_runs, assessor_module.Assessor._is_phase

    def critical_runs(collided, min_ttc, X_all, log_p_all, proposals, *args):
        idx = np.flatnonzero(collided)
        log_w = log_p_all[idx] - importance.log_deterministic_mixture(proposals, X_all[idx])
        pools.append((len(collided), len(idx), importance.effective_size(log_w)))
        return original_runs(collided, min_ttc, X_all, log_p_all, proposals, *args)

    def stop(self, req, q, *args):
        captured["q"] = q
        raise _Stop

    assessor_module._critical_runs, assessor_module.Assessor._is_phase = critical_runs, stop
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RiskWarning)
            Assessor(simulator=problem).estimate(problem.density, seed=seed, rel_error=0.1,
                                                 options=Adaptive(proposal=proposal))
    except _Stop:
        pass
    finally:
        assessor_module._critical_runs, assessor_module.Assessor._is_phase = original_runs, original_phase
    return captured["q"], pools


def failure_draws(problem: Problem, m: int, rng: np.random.Generator) -> np.ndarray:
    """m exact draws of the corner's exposure restricted to its failure set."""
    d = len(problem.density.mean)
    Z = rng.standard_normal((m, d))
    a = stats.norm.cdf(problem.t)
    for j in (0, 1):
        Z[:, j] = stats.norm.ppf(a + (1 - a) * rng.random(m))
    return problem.density.mean + problem.density.scale * Z


def relative_variance(q, XF: np.ndarray, log_pF: np.ndarray, p: float) -> float:
    log_w = log_pF - np.asarray(q.log_prob(XF), dtype=float)
    return float(np.exp(special.logsumexp(log_w) - math.log(len(log_w))) / p - 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--d", type=int, default=20)
    ap.add_argument("--p", type=float, default=1e-3)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--shrink", type=float, nargs="+", default=[0.0, 0.3, 0.5],
                    help="GAUSSIAN_SHRINK values for the gaussian proposal")
    args = ap.parse_args()
    problem = Problem("corner", args.p, gaussian_exposure(args.d))
    XF = failure_draws(problem, 100_000, np.random.default_rng(123))
    log_pF = problem.density.log_prob(XF)
    print(f"corner d = {args.d}, P = {args.p:g}; design seeds {args.seeds}; relative variance per final run "
          "(x 384: runs for +-10 %)")
    default_shrink = importance.GAUSSIAN_SHRINK
    contenders = [("kde", None), ("flow", None)] + [("gaussian", s) for s in args.shrink]
    for seed in args.seeds:
        for proposal, shrink in contenders:
            if shrink is not None:  # the shrinkage the stages' gaussian_proposal uses
                importance.gaussian_proposal.__defaults__ = (shrink,)
            q, pools = adapted(problem, seed, proposal)
            importance.gaussian_proposal.__defaults__ = (default_shrink,)
            label = proposal if shrink is None else f"gaussian shrink {shrink:g}"
            stages = "; ".join(f"{n} runs {c} collisions ESS {e:.0f}" for n, c, e in pools)
            print(f"seed {seed} {label}: {stages}")
            print(f"    mixture q: relative variance {relative_variance(q, XF, log_pF, args.p):.3g}")
            for c, w in zip(q.components, q.weights):
                print(f"    {type(c).__name__} (share {w:.2f}) alone: {relative_variance(c, XF, log_pF, args.p):.3g}")


if __name__ == "__main__":
    main()
