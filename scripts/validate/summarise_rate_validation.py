"""Coverage tables of `scripts/validate/validate_rate.py` runs, several files joined (e.g. seed ranges run apart).

    python scripts/validate/summarise_rate_validation.py docs/benchmarks/rate_validation_t_*h_*.txt

Per amount of data (hours): the seeds, the median cut-in count, the median P_hat / P_true, and for each
construction (plain; bias-aware 1st order; 2nd order with the smoothed spread; 2nd order with the variance
bootstrapped through a third smoothing, where the files have it) the share of seeds whose 95 % interval holds the
truth, with its binomial standard error, and the median relative half-width (half the interval over its estimate).
A seed given twice for the same hours is refused.
"""

from __future__ import annotations

import argparse
import math
import re

import pandas as pd

CONSTRUCTIONS = (("plain", "total_plain", "lo_plain", "hi_plain", "cover_plain"),
                 ("bias-aware 1st", "total_aware", "lo_aware", "hi_aware", "cover_aware"),
                 ("2nd, smoothed spread", None, "lo_aware2", "hi_aware2", "cover_aware2"),
                 ("2nd, bootstrapped (--bias-aware)", None, "lo_aware3", "hi_aware3", "cover_aware3"))


def read(path: str) -> tuple[pd.DataFrame, float, float]:
    """The rows of one output file, its truth (collisions per vehicle-hour) and true P."""
    lines = open(path).read().splitlines()
    head = next(line for line in lines if line.startswith("# world:"))
    truth = float(re.search(r"truth lambda_0 P = ([0-9.eE+-]+)", head).group(1))
    p_true = float(re.search(r"true P ([0-9.eE+-]+)", head).group(1))
    header = next(line for line in lines if line.startswith("hours seed")).split()
    rows = [line.split() for line in lines if line and line[0].isdigit() and len(line.split()) == len(header)]
    return pd.DataFrame(rows, columns=header).astype(float), truth, p_true


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+")
    args = ap.parse_args(argv)
    parts = [read(p) for p in args.files]
    truths = {round(t, 12) for _, t, _ in parts}
    if len(truths) != 1:
        ap.error(f"the files have different truths: {sorted(truths)}")
    df = pd.concat([d for d, _, _ in parts], ignore_index=True)
    if df.duplicated(["hours", "seed"]).any():
        ap.error("a seed appears twice for the same hours: give each seed range once")
    truth, p_true = parts[0][1], parts[0][2]
    print(f"# {len(args.files)} files: {' '.join(args.files)}")
    print(f"# truth {truth:.6g} collisions per vehicle-hour; coverage +- binomial s.e.; medians over seeds")
    for hours, g in df.groupby("hours"):
        n = len(g)
        print(f"{hours:g} h: {n} seeds ({int(g.seed.min())}-{int(g.seed.max())}), median cut-ins {g.k.median():.0f}, "
              f"median P_hat / P_true {g.P_hat.median() / p_true:.3f}")
        for name, total, lo, hi, cover in CONSTRUCTIONS:
            if cover not in g:
                continue
            c = g[cover].mean()
            est = g[total] if total is not None else g.k / g.hours * g.P_biascorr2
            hw = ((g[hi] - g[lo]) / 2 / est).median()
            print(f"  {name:34s} cover {100 * c:5.1f} +- {100 * math.sqrt(c * (1 - c) / n):.1f} %, "
                  f"median relative half-width {hw:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
