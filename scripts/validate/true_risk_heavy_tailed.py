"""The true P of every built-in driver under the cut-in's heavy-tailed exposures (scenario_risk.data.heavy_tailed):
crude Monte Carlo of exact draws, truncated to the cut-in's valid set, written to bundled/heavy_tailed.json.

    python scripts/validate/true_risk_heavy_tailed.py --runs 10000000 --seed 1
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np


def main(argv: list[str] | None = None) -> int:
    import envs
    from envs.scenarios import get_scenario
    from scenario_risk import sampling
    from scenario_risk.data.heavy_tailed import PRESETS, TRUTH_FILE, LogStudentMixture

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10_000_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--chunk", type=int, default=1_000_000)
    ap.add_argument("--out", default=str(TRUTH_FILE))
    args = ap.parse_args(argv)
    print(f"python scripts/validate/true_risk_heavy_tailed.py {' '.join(argv if argv is not None else sys.argv[1:])}")
    spec = get_scenario("cut-in")
    drivers = ("fsm", "rss", "cc_human", "reg157")
    record = {"scenario": "cut-in", "method": "crude Monte Carlo of exact draws truncated to the cut-in's valid set "
              "(the same draws for every driver of a preset)", "runs": args.runs, "seed": args.seed,
              "command": f"python scripts/validate/true_risk_heavy_tailed.py --runs {args.runs} --seed {args.seed}",
              "true_risk": {}}
    for p, name in enumerate(PRESETS):
        world = LogStudentMixture.preset(name)
        rng = np.random.default_rng([args.seed, p])
        hits = dict.fromkeys(drivers, 0)
        tries, done, t0 = 0, 0, time.perf_counter()
        while done < args.runs:
            m = min(args.chunk, args.runs - done)
            X, t = sampling.sample_valid(world, m, rng, spec.is_valid)
            tries += t
            for d in drivers:
                hits[d] += int(envs.rollout(X, controller=d)["collision"].sum())
            done += m
        record["true_risk"][name] = {}
        for d in drivers:
            p_hat = hits[d] / done
            se = math.sqrt(p_hat * (1 - p_hat) / done)
            record["true_risk"][name][d] = {"probability": p_hat, "std_error": se, "collisions": hits[d],
                                            "runs": done, "valid_share": done / tries}
            print(f"{name:10s} {d:9s} P = {p_hat:.5g} (std. error {se:.2g}, {100 * se / p_hat:.2f} %), "
                  f"{hits[d]} collisions in {done} runs ({time.perf_counter() - t0:.0f} s)", flush=True)
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(record, f, indent=2)
        f.write("\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
