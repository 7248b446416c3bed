"""Cost of drawing from a fitted flow above d = COMPILED_MAX_D, per draw: the generic compiled inverse
(flow_inverse_loops) against the torch fixed-point inverse, and the loops' first-call compile time.

Flows are the study's architecture fitted briefly (torch trainer, a few iterations: the cost of the inverse does
not depend on the weights) on a skewed, correlated sample at every --dims. Every contender is timed the same way
on the same base draws: --repeat rounds, each contender once per round (interleaved), the best round counted, in
wall time, each at 1 and 2 threads (numba's and torch's; the study's workers run one thread each).

    python scripts/bench/bench_flow_inverse.py --dims 12 20 --n 100000
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numba
import numpy as np
import torch

from scenario_risk.density import FlowSettings, fit_flows
from scenario_risk.density import flow_inverse_loops



def _data(d: int, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    Z = rng.normal(size=(n, d))
    Z[:, 0] = np.exp(0.7 * Z[:, 0])
    return Z @ rng.normal(size=(d, d)) + np.arange(d) * 3.0


def first_call_seconds() -> float:
    """Wall time [s] of the loops' first call in this process (a tiny d = 2 flow): the compile, or the load from
    numba's cache."""
    layer = {"w_in": np.zeros((2, 4)), "b_in": np.zeros((1, 4)), "w0a": np.zeros((4, 4)), "b0a": np.zeros((1, 4)),
             "w0b": np.zeros((4, 4)), "b0b": np.zeros((1, 4)), "w_out": np.zeros((4, 4)), "b_out": np.zeros((1, 4)),
             "bn_b": np.zeros((1, 2))}
    state = flow_inverse_loops.inverse_state([layer], np.ones((1, 2)), np.ones((1, 2)), np.zeros((1, 2)),
                                             np.array([[1, 2]]))
    t0 = time.perf_counter()
    flow_inverse_loops.sample_from_base(state, np.zeros((1, 2)))
    return time.perf_counter() - t0


def compile_seconds() -> tuple[float, float]:
    """(compile, load from numba's cache) [s]: the first call in a new process, once with an empty cache
    directory, once with the default one (filled by then)."""
    out = []
    with tempfile.TemporaryDirectory() as empty:
        for cache_dir in (empty, None):
            env = dict(os.environ)
            if cache_dir is not None:
                env["NUMBA_CACHE_DIR"] = cache_dir
            run = subprocess.run([sys.executable, __file__, "--probe"], check=True, capture_output=True, text=True,
                                 env=env)
            out.append(float(run.stdout.split()[-1]))
    return out[0], out[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dims", type=int, nargs="+", default=[12, 20])
    ap.add_argument("--n", type=int, default=100_000, help="draws per timed call")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved rounds; the best counts")
    ap.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)  # compile_seconds' child process
    args = ap.parse_args(argv)
    if args.probe:
        print(first_call_seconds())
        return 0
    print(f"command: python scripts/bench/bench_flow_inverse.py {' '.join(argv if argv is not None else sys.argv[1:])}")
    print(f"load average before: {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs); {args.n} draws, best of "
          f"{args.repeat} interleaved rounds")
    settings = FlowSettings(n_init=1, max_iter=20, patience=5)
    print(f"first call in this process (compile or cache load): {first_call_seconds():.2f} s")
    fresh, cached = compile_seconds()
    print(f"first call in a new process: {fresh:.1f} s with an empty numba cache (the compile), {cached:.2f} s "
          "from the cache")
    names = ["loops 1 thr", "loops 2 thr", "torch 1 thr", "torch 2 thr"]
    print(f"{'d':>3} " + " ".join(f"{n + ' [us]':>16}" for n in names) + f" {'speed-up 1 thr':>15} {'2 thr':>6}"
          f" {'max|diff|/max|x|':>17}")
    for d in args.dims:
        (flow,) = fit_flows([_data(d, 400, d)], [d], settings=settings, trainer="torch")
        state = flow._loops_state()
        z = np.random.default_rng(d).standard_normal((args.n, d))
        calls = {"loops": lambda state=state, z=z: flow_inverse_loops.sample_from_base(state, z),
                 "torch": lambda flow=flow, z=z: flow._sample_torch(z)}
        best = dict.fromkeys(names, float("inf"))
        results = {}
        for _ in range(args.repeat):
            for name in names:
                kind, threads = name.split()[0], int(name.split()[1])
                numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
                torch.set_num_threads(threads)
                t = time.perf_counter()
                results[kind] = calls[kind]()
                best[name] = min(best[name], time.perf_counter() - t)
        rel = np.abs(results["loops"] - results["torch"]).max() / np.abs(results["torch"]).max()
        us = [1e6 * best[n] / args.n for n in names]
        print(f"{d:>3} " + " ".join(f"{u:>16.2f}" for u in us) + f" {us[2] / us[0]:>14.0f}x {us[3] / us[1]:>5.0f}x"
              f" {rel:>17.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
