"""Does the combined interval (simulation + data) of `scenario-risk assess` cover the world's true P?

Many data sets of the bundled size are drawn from the synthetic world (whose true P is known); on each, the density
is fitted (KDE or the normalizing flow), P estimated with the default method and the default bootstrap (KDE: 20
refits with the bandwidth kept; NF: 5 refits with new seeds), and the combined 95 % interval checked against the
truth. A density estimator's own bias is what no interval here can hold: the table shows it as the median
estimate over the truth.

    python scripts/validate/validate_data_uncertainty.py --density kde --datasets 50
    python scripts/validate/validate_data_uncertainty.py --density nf --datasets 10
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import numpy as np

from scenario_risk import Assessor
from scenario_risk.data import SyntheticWorld


def one(world, density: str, seed: int, n_data: int, refits: int) -> dict:
    from scenario_risk.bootstrap import assess_refit
    from scenario_risk.density import KDE, NormalizingFlow

    X = world.sample(n_data, np.random.default_rng([seed, 1]))
    fitted = KDE().fit(X) if density == "kde" else NormalizingFlow(seed=seed).fit(X)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = Assessor().estimate(fitted, seed=seed, n_bootstrap=refits, data=X,
                                  refit=assess_refit(fitted, seed))
    truth = world.true_probability
    lo, hi = est.total_ci
    return {"estimate": est.probability, "sim_covered": est.ci[0] <= truth <= est.ci[1],
            "total_covered": lo <= truth <= hi, "rel_sim_se": est.std_error / est.probability,
            "rel_boot_sd": est.bootstrap_std / est.probability}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--density", choices=("kde", "nf"), default="kde")
    ap.add_argument("--datasets", type=int, default=50)
    ap.add_argument("--n-data", type=int, default=2916)
    ap.add_argument("--refits", type=int, default=None, help="bootstrap refits (default: assess's, 20 kde / 5 nf)")
    args = ap.parse_args(argv)
    from scenario_risk.commands.assess import DEFAULT_BOOTSTRAP

    refits = args.refits or DEFAULT_BOOTSTRAP[args.density]
    world = SyntheticWorld()
    print(f"python scripts/validate/validate_data_uncertainty.py {' '.join(argv if argv is not None else sys.argv[1:])}")
    t0 = time.perf_counter()
    rows = [one(world, args.density, s, args.n_data, refits) for s in range(args.datasets)]
    est = np.array([r["estimate"] for r in rows])
    truth = world.true_probability
    print(f"{args.density}: {args.datasets} data sets of {args.n_data} cut-ins from the world (true P {truth:.4g}), "
          f"{refits} bootstrap refits each ({time.perf_counter() - t0:.0f} s)")
    print(f"  median estimate / truth {np.median(est) / truth:.2f} (spread over data sets: sd {est.std(ddof=1) / truth:.2f} "
          f"of the truth)")
    print(f"  simulation interval covers the true P: {100 * np.mean([r['sim_covered'] for r in rows]):.0f} %")
    print(f"  combined interval covers the true P:   {100 * np.mean([r['total_covered'] for r in rows]):.0f} %")
    print(f"  median relative simulation s.e. {np.median([r['rel_sim_se'] for r in rows]):.3f}, median relative "
          f"bootstrap sd {np.median([r['rel_boot_sd'] for r in rows]):.3f}")
    print(f"  ideal for the data part: the bootstrap sd against the spread of the estimates over data sets: "
          f"{np.median([r['rel_boot_sd'] * r['estimate'] for r in rows]) / est.std(ddof=1):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
