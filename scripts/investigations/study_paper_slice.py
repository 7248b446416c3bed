"""Measure a slice of the `paper` study preset on this machine and extrapolate to the full 30 x 50 run.

Runs the paper preset's own units (exact flow protocol, N_MC = N_IS = 10 000, N_C = 200) for a few fractions,
one repetition each, on `--workers` local processes, times every part (NF fit, KDE fit, log-likelihoods, risk),
interpolates the per-unit cost over the 30 fractions (linear in the fraction) and scales by 50 repetitions and
the number of workers. The result is an extrapolation from the slice, printed as such.

    python scripts/investigations/study_paper_slice.py --fractions 0 10 20 29 --workers 2 --out slice.parquet
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import os
import time

import numpy as np
import pandas as pd

from scenario_risk.data import SyntheticWorld, bundled
from scenario_risk.study import get_preset
from scenario_risk.study.units import Context, Task, run_task


def _one(args):
    context, fi, group = args
    t, c = time.perf_counter(), time.process_time()
    results = run_task(Task(fi, tuple(range(group))), context)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    rows = pd.concat([r for _, r in results], ignore_index=True)
    rows["task_wall_s"] = wall
    rows["task_cpu_s"] = cpu
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fractions", type=int, nargs="+", default=[0, 10, 20, 29], help="fraction indices (0-29)")
    ap.add_argument("--group", type=int, default=get_preset("paper").flow_group,
                    help="repetitions per batched flow fit (default: the preset's)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="")
    args = ap.parse_args()
    preset = get_preset("paper").with_(flow_group=args.group)
    world = SyntheticWorld()
    context = Context(X=bundled().to_numpy(), preset=preset, world=world,
                      true_probability=world.true_probability, true_std_error=world.true_std_error)
    load0 = os.getloadavg()
    start = time.perf_counter()
    with cf.ProcessPoolExecutor(args.workers) as pool:
        parts = list(pool.map(_one, [(context, fi, args.group) for fi in args.fractions]))
    wall = time.perf_counter() - start
    df = pd.concat(parts, ignore_index=True)
    if args.out:
        df.to_parquet(args.out, index=False)
    per_unit = df.groupby(["fraction_index", "fraction", "repetition"]).agg(
        task_wall_s=("task_wall_s", "first"), task_cpu_s=("task_cpu_s", "first"),
        nf_fit_s=("fit_s", lambda s: s[df.loc[s.index, "estimator"] == "nf"].sum()),
        kde_fit_s=("fit_s", lambda s: s[df.loc[s.index, "estimator"] == "kde"].sum()),
        risk_s=("risk_s", "sum"), loglik_s=("loglik_s", "sum"),
        kde_acc_s=("accurate_s", lambda s: s[df.loc[s.index, "estimator"] == "kde"].sum()),
        nf_acc_s=("accurate_s", lambda s: s[df.loc[s.index, "estimator"] == "nf"].sum()),
        nf_acc_draw_s=("accurate_sample_s", lambda s: s[df.loc[s.index, "estimator"] == "nf"].sum()),
        nf_acc_runs=("accurate_runs", lambda s: s[df.loc[s.index, "estimator"] == "nf"].sum()),
        nf_iterations=("nf_iterations", "max")).reset_index()
    unit_s = per_unit.groupby("fraction")["task_wall_s"].first() / args.group
    unit_cpu = per_unit.groupby("fraction")["task_cpu_s"].first() / args.group
    pd.set_option("display.width", 200)
    print(per_unit.to_string(index=False))
    fr = np.asarray(preset.fractions)
    est = np.interp(fr, unit_s.index.to_numpy(), unit_s.to_numpy())
    total = est.sum() * preset.repetitions / args.workers
    cpu = np.interp(fr, unit_cpu.index.to_numpy(), unit_cpu.to_numpy()).sum() * preset.repetitions / args.workers
    print(f"slice: {len(df) // 2} units in {wall:.0f} s wall on {args.workers} workers "
          f"(load average before {load0[0]:.1f}, after {os.getloadavg()[0]:.1f}, {os.cpu_count()} cores)")
    print(f"EXTRAPOLATION (not a full run): {preset.n_units} units x mean {est.mean():.1f} s per unit "
          f"/ {args.workers} workers = {total:.0f} s = {total / 3600:.2f} h of wall time at this load")
    print(f"EXTRAPOLATION from CPU time (what {args.workers} otherwise idle cores would take): "
          f"{cpu:.0f} s = {cpu / 3600:.2f} h")


if __name__ == "__main__":
    main()
