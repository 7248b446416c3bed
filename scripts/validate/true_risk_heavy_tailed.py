"""The true P of every built-in driver under a scenario's heavy-tailed exposures: crude Monte Carlo of exact draws,
truncated to the scenario's valid set, written into bundled/heavy_tailed.json (the other scenarios' records kept).

    python scripts/validate/true_risk_heavy_tailed.py --runs 10000000 --seed 1        # cut-in: t-mixture, log-t2
    python scripts/validate/true_risk_heavy_tailed.py --scenario lead-braking --runs 32000000 --seed 1
    python scripts/validate/true_risk_heavy_tailed.py --scenario cut-out --runs 10000000 --seed 1

Cut-in: scenario_risk.data.heavy_tailed; lead braking and cut-out: scenario_risk.data.heavy_tailed_worlds. Preset k
of (t-mixture, log-t2, heavy-lead-braking, heavy-cut-out) draws from numpy's default_rng([seed, k]); every driver
of a preset runs the same draws.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

DRIVERS = ("fsm", "rss", "cc_human", "reg157")


def presets_of(scenario: str) -> tuple[str, ...]:
    from scenario_risk.data.heavy_tailed import PRESETS
    from scenario_risk.data.heavy_tailed_worlds import HEAVY_WORLDS

    # the cut-in's heavy-tailed exposures are the presets; the others' one heavy world each
    exposures = {"cut-in": PRESETS} | {n.removeprefix("heavy-"): (n,) for n in HEAVY_WORLDS}
    if scenario not in exposures:
        raise SystemExit(f"no heavy-tailed exposure of the {scenario} scenario ({', '.join(exposures)})")
    return exposures[scenario]


def exposure(name: str):
    from scenario_risk.data.heavy_tailed import PRESETS, LogStudentMixture
    from scenario_risk.data.heavy_tailed_worlds import heavy_world

    return LogStudentMixture.preset(name) if name in PRESETS else heavy_world(name)


def main(argv: list[str] | None = None) -> int:
    import envs
    from envs.scenarios import get_scenario
    from scenario_risk import sampling
    from scenario_risk.data.heavy_tailed import PRESETS, TRUTH_FILE
    from scenario_risk.data.heavy_tailed_worlds import HEAVY_WORLDS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="cut-in", choices=["cut-in", "lead-braking", "cut-out"])
    ap.add_argument("--runs", type=int, default=10_000_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--chunk", type=int, default=1_000_000)
    ap.add_argument("--entropy-draws", type=int, default=1_000_000,
                    help="exact draws for the Monte Carlo entropy stored beside the lead-braking and cut-out P")
    ap.add_argument("--out", default=str(TRUTH_FILE))
    args = ap.parse_args(argv)
    given = argv if argv is not None else sys.argv[1:]
    command = f"python scripts/validate/true_risk_heavy_tailed.py {' '.join(given)}"
    print(command, flush=True)
    spec = get_scenario(args.scenario)
    with open(args.out, encoding="utf-8") as f:
        record = json.load(f)
    order = PRESETS + HEAVY_WORLDS
    for name in presets_of(args.scenario):
        world = exposure(name)
        rng = np.random.default_rng([args.seed, order.index(name)])
        hits = dict.fromkeys(DRIVERS, 0)
        tries, done, t0 = 0, 0, time.perf_counter()
        while done < args.runs:
            m = min(args.chunk, args.runs - done)
            X, t = sampling.sample_valid(world, m, rng, spec.is_valid)
            tries += t
            for d in DRIVERS:
                hits[d] += int(envs.rollout(X, controller=d, scenario=args.scenario)["collision"].sum())
            done += m
        meta = {"scenario": args.scenario, "runs": done, "seed": args.seed, "command": command}
        if hasattr(world, "entropy_estimate"):
            h, h_se = world.entropy_estimate(args.entropy_draws, np.random.default_rng([args.seed, 100]))
            meta["entropy"] = {"value": h, "std_error": h_se, "draws": args.entropy_draws}
            print(f"{name:18s} entropy {h:.4f} +- {h_se:.4f} nats ({args.entropy_draws} draws)")
        record.setdefault("presets", {})[name] = meta
        record["true_risk"][name] = {}
        for d in DRIVERS:
            p_hat = hits[d] / done
            se = math.sqrt(p_hat * (1 - p_hat) / done)
            record["true_risk"][name][d] = {"probability": p_hat, "std_error": se, "collisions": hits[d],
                                            "runs": done, "valid_share": done / tries}
            print(f"{name:18s} {d:9s} P = {p_hat:.5g} (std. error {se:.2g}, {100 * se / p_hat:.2f} %), "
                  f"{hits[d]} collisions in {done} runs, valid share {done / tries:.7f} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(record, f, indent=2)
        f.write("\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
