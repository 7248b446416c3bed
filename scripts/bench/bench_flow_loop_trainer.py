"""The loop-based compiled flow trainer (flow_loop_trainer, #25) beside the generated one (flow_numba_trainer) and
torch's (flow_training._train_torch): compile time from a fresh numba cache, and fit time per d and n.

Compile: a fresh process with an empty NUMBA_CACHE_DIR compiles the loop trainer's entry points
(flow_loop_trainer._warm_up); a second process loads them from that cache. The generated trainer's compile times
are flow_training.COMPILED_MAX_D's (minutes to hours; not rerun here).

Fit: the study's protocol (FlowSettings() defaults: 4 initialisations, <= 5000 iterations, patience 100) on --n draws
of the Gaussian corner's failure set in d dimensions (bench_flow_dims.corner_draws, what a flow proposal is fitted
on); the three trainers fit the same data and seed in turn, after one untimed warm-up fit each (numba's cache loaded,
torch's allocator warm). "generated" runs only where its kernels are already in numba's cache (never compiled
here). Iterations: summed over the 4 initialisations (they differ between trainers: the dropout streams differ
from torch's); ms / iteration = fit time / that sum. Held-out: mean log-likelihood on 10^4 fresh draws [nats].

    python scripts/bench/bench_flow_loop_trainer.py --dims 4 8 12 20 --n 1000 3000
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from scenario_risk.density import fit_flows

_COMPILE = """
import time
t = time.perf_counter()
from scenario_risk.density import flow_loop_trainer
t_import = time.perf_counter() - t
flow_loop_trainer._warm_up()
print(f"{t_import:.2f} {time.perf_counter() - t - t_import:.2f}")
"""


def _bench_flow_dims():
    spec = importlib.util.spec_from_file_location("bench_flow_dims", Path(__file__).with_name("bench_flow_dims.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def generated_is_cached(d: int) -> bool:
    """Whether the generated trainer's kernels for (d, 2d, 2, 4) are in numba's cache (flow_kernels.loader)."""
    from scenario_risk.density import flow_kernels
    from scenario_risk.density.flow_kernels import loader

    src = flow_kernels.generate_source(d, 2 * d, 2, 4)
    digest = hashlib.sha1(src.encode() + b"".join(f.read_bytes() for f in flow_kernels.HELPER_SOURCES)).hexdigest()
    name = f"flowgen_d{d}_h{2 * d}_b2_l4_{digest[:12]}"
    path = loader._gen_dir() / f"{name}.py"
    return path.exists() and loader._cache_is_warm(path, name, ("train_all", "loss_grad", "eval_mean",
                                                                 "workspace_layout"))


def compile_times() -> tuple[str, str]:
    """(cold, warm) 'import s, compile-or-load s' of the loop trainer in fresh processes on an empty cache."""
    root = str(Path(__file__).resolve().parents[2])
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=root)
        out = [subprocess.run([sys.executable, "-c", _COMPILE], env=env, capture_output=True, text=True,
                              check=True).stdout.split() for _ in range(2)]
    return tuple(f"import {a} s, entry points {b} s" for a, b in out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n".join(__doc__.splitlines()[1:]))
    ap.add_argument("--dims", type=int, nargs="+", default=[4, 8, 12, 20])
    ap.add_argument("--n", type=int, nargs="+", default=[1000, 3000], help="training points")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-compile", action="store_true")
    ap.add_argument("--torch-threads", type=int, default=None, help="torch's intra-op threads (default: torch's)")
    args = ap.parse_args(argv)
    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)
    print(f"python scripts/bench/bench_flow_loop_trainer.py {' '.join(argv if argv is not None else sys.argv[1:])}")
    print(f"{os.cpu_count()} cores; torch threads {torch.get_num_threads()}; numba threads "
          f"{__import__('numba').get_num_threads()}; load average {os.getloadavg()[0]:.2f} at the start")
    if not args.skip_compile:
        cold, warm = compile_times()
        print(f"loop trainer, fresh numba cache: {cold}; from that cache in a new process: {warm}", flush=True)
    corner_draws = _bench_flow_dims().corner_draws
    head = "| d | n | trainer | fit [s] | iterations (4 inits) | ms / iteration | held-out [nats] | torch / this |"
    lines = [head, "|" + "---|" * 8]
    for d in args.dims:
        trainers = ["loops"] + (["numba"] if generated_is_cached(d) else []) + ["torch"]
        test = corner_draws(d, 10_000, np.random.default_rng([d, 99]))
        for tr in trainers:  # warm-up: caches loaded
            fit_flows([corner_draws(d, 50, np.random.default_rng(0))], [0], trainer=tr)
        for n in args.n:
            X = corner_draws(d, n, np.random.default_rng([d, n, args.seed]))
            rows = {}
            for tr in trainers:
                t = time.perf_counter()
                (f,) = fit_flows([X], [args.seed], trainer=tr)
                rows[tr] = (time.perf_counter() - t, int(np.sum(f.init_n_iter_)), float(f.log_prob(test).mean()))
            for tr in trainers:
                t, it, ll = rows[tr]
                label = {"loops": "loops (flow_loop_trainer)", "numba": "generated (flow_numba_trainer)",
                         "torch": "torch"}[tr]
                print(f"{d} {n} {tr} {t:.2f} s, {it} iterations", file=sys.stderr, flush=True)
                lines.append(f"| {d} | {n} | {label} | {t:.2f} | {it} | {1e3 * t / it:.3f} | {ll:.3f} | "
                             f"{rows['torch'][0] / t:.2f} |")
            if "numba" in rows:
                lines.append(f"| {d} | {n} | loops / generated fit time | {rows['loops'][0] / rows['numba'][0]:.2f} "
                             f"| | {(rows['loops'][0] / rows['loops'][1]) / (rows['numba'][0] / rows['numba'][1]):.2f}"
                             " (per iteration) | | |")
            print(f"d = {d}, n = {n} done", file=sys.stderr, flush=True)
    print()
    print("\n".join(lines))
    print(f"\nload average {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
