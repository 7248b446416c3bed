"""Cost of drawing from a fitted normalizing flow, per draw: the compiled inverse against the torch one.

The study's accurate P draws millions of points from each flow; this times, on the bundled data's flow and
--n points, `NormalizingFlow.sample` (the compiled inverse, flow_eval) and the torch fixed-point inverse on the
same base draws (1 and 2 torch threads; the study's workers use 1), torch `log_prob`, and the fused cut-in
rollout on the same draws (numba, both cores). Every contender is timed the same way: --repeat rounds, each
contender once per round (interleaved, so that a change in the machine's load hits all alike), the best round
counted, in wall time and in CPU time of this process (all its threads; less sensitive to other jobs' load).

    python scripts/bench/bench_flow_sampling.py
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

import envs
from scenario_risk.data import bundled, parameters
from scenario_risk.density import NormalizingFlow


def best_of_rounds(repeat: int, contenders: dict) -> dict[str, tuple[float, float]]:
    """Best wall time and best CPU time (this process, all threads) [s] of each contender over `repeat`
    interleaved rounds; a contender is (torch threads, call)."""
    best = {name: (float("inf"), float("inf")) for name in contenders}
    for _ in range(repeat):
        for name, (threads, call) in contenders.items():
            torch.set_num_threads(threads)
            t0, c0 = time.perf_counter(), time.process_time()
            call()
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
    torch.set_num_threads(1)
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=262_144)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()[0]:.1f} ({os.cpu_count()} CPUs); {args.n} points, best of "
          f"{args.repeat} interleaved rounds")
    torch.set_num_threads(1)
    flow = NormalizingFlow(seed=0).fit(parameters(bundled()))
    n, d = args.n, flow.d_
    compiled = flow.sample(n, 1)  # also compiles (or loads) the kernel
    torch_draws = flow._sample_torch(np.random.default_rng(1).standard_normal((n, d)))  # the same base draws
    rel = np.abs(compiled - torch_draws).max() / np.abs(torch_draws).max()
    print(f"compiled against torch on the same {n} base draws: max |diff| / max |x| = {rel:.1e}")
    valid = envs.is_valid(compiled)
    Xv = compiled[valid]
    envs.rollout(Xv[:1000])  # warm-up (compiled kernel loaded)
    print(f"valid share of the draws: {valid.mean():.3f}")

    def torch_sample() -> None:  # what sample did before: the same rng call, then the torch inverse
        flow._sample_torch(np.random.default_rng(1).standard_normal((n, d)))

    contenders = {
        "sample, compiled (flow_eval), 1 thread": (1, lambda: flow.sample(n, 1)),
        "sample, torch _flow_sample, 1 thread": (1, torch_sample),
        "sample, torch _flow_sample, 2 threads": (2, torch_sample),
        "log_prob, torch, 1 thread": (1, lambda: flow.log_prob(compiled)),
        "envs.rollout (FSM, cut-in) on the valid draws": (1, lambda: envs.rollout(Xv)),
    }
    best = best_of_rounds(args.repeat, contenders)
    per = {name: np.array(best[name]) / (len(Xv) if name.startswith("envs") else n) * 1e6 for name in contenders}
    print(f"{'contender':<48} {'wall us/point':>13} {'CPU us/point':>13}")
    for name in contenders:
        print(f"{name:<48} {per[name][0]:>13.3f} {per[name][1]:>13.3f}")
    c, t1 = per["sample, compiled (flow_eval), 1 thread"], per["sample, torch _flow_sample, 1 thread"]
    roll = per["envs.rollout (FSM, cut-in) on the valid draws"]
    print(f"ratio torch / compiled sampling (1 thread): {t1[0] / c[0]:.1f} wall, {t1[1] / c[1]:.1f} CPU")
    print(f"ratio compiled sampling / rollout: {c[0] / roll[0]:.2f} wall, {c[1] / roll[1]:.2f} CPU")
    print(f"load average after: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
