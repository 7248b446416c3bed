"""The data-amount study of the total rate on the synthetic world, where the truth is known.

Per seed and per amount of data (hours of driving at the world's stated rate lambda_0 = 297 / 63 cut-ins per
vehicle-hour): a Poisson count k of cut-ins, their parameters drawn from SyntheticWorld, a KDE fitted on them
(as the tool does), P(collision) of the FSM estimated with the Assessor (auto: crude MC, --rel-error), B bootstrap
refits re-weighting the same runs (the data uncertainty), the rate k / T; then the total lambda P per hour with
its interval (scenario_risk.rate.total). Does the interval cover the truth lambda_0 x P_true (P_true: the world's
crude MC over 10^7 runs), and how does it shrink with the data? Two constructions side by side:

  plain:  the tool's: P_hat, simulation s.e., density s.e. from the refits;
  bias-aware: P corrected for the KDE's smoothing bias by the smoothed bootstrap (scenario_risk.rate.bias), its
          density error the smoothed bootstrap's spread (bandwidth selection included) plus the bias estimate's noise;
  bias-aware 2nd order: the same with a second smoothing and a quadratic extrapolation to no smoothing.

    nice -n 10 python scripts/validate/validate_rate.py --seeds 100 --hours 63 250 620 --out docs/benchmarks/rate_validation.txt

Rows are written as they finish (one line per seed and amount), and the summary at the end.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings

import numpy as np


def one(seed: int, hours: float, lam0: float, n_boot: int, n_smooth: int, rel_error: float,
        third: bool = False) -> dict:
    from scenario_risk.assessor import Assessor, RiskWarning, ScenarioValid
    from scenario_risk.data import SyntheticWorld
    from scenario_risk.density import KDE
    from scenario_risk.rate.assessment import bootstrap_refits
    from scenario_risk.rate.bias import bias_corrected, smoothed_refits, twice_smoothed_refits
    from scenario_risk.rate.exposure import ExposureRate
    from scenario_risk.rate.total import Term, total
    from scenario_risk.rate.weighted import final_runs, reweighted, weighted_estimate

    rng = np.random.default_rng([seed, int(hours * 10)])
    k = int(rng.poisson(lam0 * hours))
    X = SyntheticWorld().sample(k, rng)
    density = KDE().fit(X)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RiskWarning)
        est = Assessor().estimate(density, seed=int(rng.integers(2**31)), rel_error=rel_error)
    runs = final_runs(est, density)
    w = weighted_estimate(runs)
    valid = ScenarioValid()
    refits = bootstrap_refits(X, density, n_boot, int(rng.integers(2**31)))
    pb = np.array([reweighted(runs, r, valid, rng)[0] for r in refits])
    smooth = smoothed_refits(density, k, n_smooth, rng)
    ps = np.array([reweighted(runs, r, valid, rng)[0] for r in smooth])
    rate = ExposureRate(k, float(hours), "hour")
    plain = total([Term("cut-in", rate, w.probability, w.std_error, float(np.std(pb, ddof=1)), n_boot)])
    bc = bias_corrected(w.probability, ps)
    rel_sim = w.std_error / w.probability
    aware = total([Term("cut-in", rate, bc.probability, rel_sim * bc.probability,
                        bc.rel_density_se * bc.probability, n_smooth)])
    # second order: drawn after everything above, so that the first two constructions are those of a run without it
    twice = twice_smoothed_refits(smooth, k, rng)
    pt = np.array([reweighted(runs, r, valid, rng)[0] for r in twice])
    bc2 = bias_corrected(w.probability, ps, pt)
    aware2 = total([Term("cut-in", rate, bc2.probability, rel_sim * bc2.probability,
                         bc2.rel_density_se * bc2.probability, n_smooth)])
    out = {"seed": seed, "hours": hours, "k": k, "p": w.probability, "p_se": w.std_error,
           "p_dens": float(np.std(pb, ddof=1)), "p_bc": bc.probability, "log_bias": bc.log_bias,
           "p_bc2": bc2.probability, "plain": plain, "aware": aware, "aware2": aware2}
    if third:  # drawn last again: the constructions above are unchanged by it
        pu = np.array([reweighted(runs, r, valid, rng)[0] for r in twice_smoothed_refits(twice, k, rng)])
        bc3 = bias_corrected(w.probability, ps, pt, pu)
        out["aware3"] = total([Term("cut-in", rate, bc3.probability, rel_sim * bc3.probability,
                                    bc3.rel_density_se * bc3.probability, n_smooth)])
    return out


def driver_truth(n: int, out_path: str | None) -> int:
    """True P(collision) of each built-in driver under SyntheticWorld (crude MC, exact draws) and the true
    expected collisions per vehicle-hour and per 10^6 vehicle-km at the stated rates."""
    import envs
    from envs.drivers import DRIVERS
    from scenario_risk.data import SyntheticWorld
    from scenario_risk.rate.rates import stated_rate

    out = open(out_path, "w") if out_path else sys.stdout
    print(f"# python scripts/validate/validate_rate.py --driver-truth {n}", file=out)
    rng = np.random.default_rng(20260)
    X = SyntheticWorld().sample(n, rng)
    hour, km = stated_rate("cut-in", "hour").rate, stated_rate("cut-in", "km").rate
    print("driver P_true se collisions_per_vehicle_hour collisions_per_1e6_vehicle_km", file=out)
    for d in DRIVERS:
        c = np.asarray(envs.rollout(X, scenario="cut-in", controller=d)["collision"], dtype=bool)
        p = c.mean()
        print(f"{d} {p:.5g} {math.sqrt(p * (1 - p) / n):.2g} {hour * p:.4g} {km * p * 1e6:.4g}", file=out)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--seed-start", type=int, default=0, help="first seed (seeds seed-start .. seed-start + seeds - 1)")
    ap.add_argument("--hours", type=float, nargs="+", default=[63.0, 250.0, 620.0])
    ap.add_argument("--bootstrap", type=int, default=10)
    ap.add_argument("--smoothed", type=int, default=6)
    ap.add_argument("--rel-error", type=float, default=0.1)
    ap.add_argument("--out", default=None)
    ap.add_argument("--third", action="store_true",
                    help="also the second-order correction with its variance bootstrapped through a third smoothing")
    ap.add_argument("--driver-truth", type=int, default=0, metavar="N",
                    help="instead: the world's true P and rates of each built-in driver by crude MC over N exact draws")
    args = ap.parse_args(argv)
    if args.driver_truth:
        return driver_truth(args.driver_truth, args.out)

    from scenario_risk.data import SyntheticWorld
    from scenario_risk.rate.rates import stated_rate

    lam0 = stated_rate("cut-in", "hour").rate
    world = SyntheticWorld()
    p_true, p_true_se = world.true_probability, world.true_std_error
    truth = lam0 * p_true
    out = open(args.out, "w") if args.out else sys.stdout

    def say(line: str) -> None:
        print(line, file=out, flush=True)

    say(f"# {' '.join(['python scripts/validate/validate_rate.py'] + (argv if argv is not None else sys.argv[1:]))}")
    say(f"# world: SyntheticWorld, FSM, true P {p_true:.6g} (s.e. {p_true_se:.2g}); stated rate lambda_0 "
        f"{lam0:.6g} cut-ins per vehicle-hour; truth lambda_0 P = {truth:.6g} collisions per vehicle-hour")
    say(f"# per seed: Poisson count, KDE fit, Assessor auto (rel_error {args.rel_error}), {args.bootstrap} bootstrap "
        f"refits (bandwidth kept), {args.smoothed} smoothed-bootstrap refits (own LOO bandwidth)")
    say("hours seed k P_hat P_se P_dens_se P_biascorr log_bias total_plain lo_plain hi_plain cover_plain "
        "total_aware lo_aware hi_aware cover_aware P_biascorr2 lo_aware2 hi_aware2 cover_aware2 "
        + ("lo_aware3 hi_aware3 cover_aware3 " if args.third else "") + "seconds")
    rows = []
    t_all = time.perf_counter()
    for hours in args.hours:
        for seed in range(args.seed_start, args.seed_start + args.seeds):
            t0 = time.perf_counter()
            r = one(seed, hours, lam0, args.bootstrap, args.smoothed, args.rel_error, args.third)
            lo, hi = r["plain"].ci()
            alo, ahi = r["aware"].ci()
            blo, bhi = r["aware2"].ci()
            clo, chi = r["aware3"].ci() if args.third else (math.nan, math.nan)
            r.update(lo=lo, hi=hi, alo=alo, ahi=ahi, cover=lo <= truth <= hi, acover=alo <= truth <= ahi,
                     blo=blo, bhi=bhi, bcover=blo <= truth <= bhi, clo=clo, chi=chi, ccover=clo <= truth <= chi,
                     shares=r["plain"].shares(), seconds=time.perf_counter() - t0)
            rows.append(r)
            say(f"{hours:g} {seed} {r['k']} {r['p']:.5g} {r['p_se']:.3g} {r['p_dens']:.3g} {r['p_bc']:.5g} "
                f"{r['log_bias']:.3f} {r['plain'].expected:.5g} {lo:.5g} {hi:.5g} {int(r['cover'])} "
                f"{r['aware'].expected:.5g} {alo:.5g} {ahi:.5g} {int(r['acover'])} "
                f"{r['p_bc2']:.5g} {blo:.5g} {bhi:.5g} {int(r['bcover'])} "
                + (f"{clo:.5g} {chi:.5g} {int(r['ccover'])} " if args.third else "") + f"{r['seconds']:.1f}")
    say("")
    say(f"# summary (truth {truth:.5g} per vehicle-hour; coverage with its binomial s.e.; medians over seeds)")
    say("hours seeds median_k median_P/P_true cover_plain median_rel_halfwidth_plain cover_bias_aware "
        "median_rel_halfwidth_aware median_Pbc/P_true cover_bias_aware2 median_rel_halfwidth_aware2 "
        "median_Pbc2/P_true shares_plain(rate/sim/density/interaction)")
    for hours in args.hours:
        rs = [r for r in rows if r["hours"] == hours]
        n = len(rs)
        cp = np.mean([r["cover"] for r in rs])
        ca = np.mean([r["acover"] for r in rs])
        hw = np.median([(r["hi"] - r["lo"]) / 2 / r["plain"].expected for r in rs])
        hwa = np.median([(r["ahi"] - r["alo"]) / 2 / r["aware"].expected for r in rs])
        cb = np.mean([r["bcover"] for r in rs])
        hwb = np.median([(r["bhi"] - r["blo"]) / 2 / r["aware2"].expected for r in rs])
        sh = {s: np.median([r["shares"][s] for r in rs]) for s in ("rate", "simulation", "density", "interaction")}
        say(f"{hours:g} {n} {np.median([r['k'] for r in rs]):.0f} {np.median([r['p'] for r in rs]) / p_true:.3f} "
            f"{cp:.3f}+-{math.sqrt(cp * (1 - cp) / n):.3f} {hw:.3f} {ca:.3f}+-{math.sqrt(ca * (1 - ca) / n):.3f} "
            f"{hwa:.3f} {np.median([r['p_bc'] for r in rs]) / p_true:.3f} "
            f"{cb:.3f}+-{math.sqrt(cb * (1 - cb) / n):.3f} {hwb:.3f} "
            f"{np.median([r['p_bc2'] for r in rs]) / p_true:.3f} "
            + "/".join(f"{sh[s]:.2f}" for s in sh))
        if args.third:
            c3 = np.mean([r["ccover"] for r in rs])
            hw3 = np.median([(r["chi"] - r["clo"]) / 2 / r["aware3"].expected for r in rs])
            say(f"{hours:g} bias-aware 2nd order, variance bootstrapped through a third smoothing: cover "
                f"{c3:.3f}+-{math.sqrt(c3 * (1 - c3) / n):.3f}, median relative half-width {hw3:.3f}")
    say(f"# {len(rows)} rows in {time.perf_counter() - t_all:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
