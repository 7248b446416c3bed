"""Benchmark: wall time of `scenario-risk assess` end to end (a fresh process: start-up, data, fit, simulation to the
default +-5 % target, the default bootstrap refits, the output files).

    python scripts/bench/bench_assess.py                 # the default (smoothed), kde and nf, 3 repetitions each
    python scripts/bench/bench_assess.py --density smoothed kde --repeat 5

Targets (a 2-core machine): the default (smoothed) and kde < 10 s with a simulation interval of at most +-5 % and
the data uncertainty included; nf < 60 s; start-up included. The machine's load matters: run it
on an otherwise idle machine for figures to report.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time


def time_assess(density: str, extra: list[str], out: bool = False) -> tuple[float, dict]:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "scenario_risk", "assess", "--density", density, "--json", "--quiet",
               *(["--out", os.path.join(tmp, "out")] if out else []), *extra]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"assess failed ({proc.returncode}): {proc.stderr.strip()}")
    return wall, json.loads(proc.stdout)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--density", nargs="+", default=["smoothed", "kde", "nf"], choices=["smoothed", "kde", "nf"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", action="store_true", help="also write the output files (--out DIR: runs, plot)")
    ap.add_argument("--method", default="auto", choices=["auto", "adaptive", "paper"])
    ap.add_argument("--rel-error", default=None, help="passed on to assess (smoothed: the +-R simulation precision "
                    "alone, in place of the default's rule)")
    args = ap.parse_args(argv)
    print(f"cpus: {os.cpu_count()}, load average: {os.getloadavg()[0]:.1f}")
    for density in args.density:
        walls, last = [], {}
        for _ in range(args.repeat):
            extra = [] if density == "smoothed" else ["--method", args.method]
            extra += [] if args.rel_error is None else ["--rel-error", args.rel_error]
            wall, last = time_assess(density, extra, args.out)
            walls.append(wall)
        if density == "smoothed":
            emp = last["empirical"]
            tag = ("" if args.rel_error is None else f" --rel-error {args.rel_error}") + (" --out" if args.out else "")
            print(f"smoothed{tag}: wall {statistics.median(walls):.1f} s median of "
                  f"{args.repeat} (min {min(walls):.1f}, max {max(walls):.1f}); estimate "
                  f"{last['estimate_seconds']:.1f} s, {last['n_simulations']} simulations; P = "
                  f"{last['probability']:.3e}, 95 % interval (data and simulation) [{last['ci_low']:.3e}, "
                  f"{last['ci_high']:.3e}], simulation's share 95 % half-width {100 * last['sim_rel_half_width']:.1f} "
                  f"%; empirical {emp['collisions']} of {emp['n']}")
            continue
        print(f"{density}{' --out' if args.out else ''}: wall {statistics.median(walls):.1f} s median of {args.repeat} "
              f"(min {min(walls):.1f}, max {max(walls):.1f}); fit {last['fit_seconds']:.1f} s, "
              f"estimate {last['estimate_seconds']:.1f} s; P = {last['probability']:.3e} +- {last['std_error']:.1e}, "
              f"95 % half-width {100 * last['rel_half_width']:.1f} % ({last['estimator']}), data uncertainty "
              f"{last.get('bootstrap', {}).get('std', float('nan')):.1e} over {last.get('bootstrap', {}).get('n', 0)} "
              f"refits, combined interval [{last.get('total_ci_low', float('nan')):.3e}, "
              f"{last.get('total_ci_high', float('nan')):.3e}]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
