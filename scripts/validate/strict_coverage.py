"""Coverage of the cut-in validations scored strictly: the interval as printed must hold the reference P, without
the reference's own error added (what `validate_cutin.py` reports as "coverage %" widens each interval by it).

    python scripts/validate/strict_coverage.py docs/benchmarks/validate_cutin_*_rows.csv
"""

from __future__ import annotations

import pandas as pd


def main(paths: list[str]) -> int:
    print(f"python scripts/validate/strict_coverage.py {' '.join(paths)}")
    for path in paths:
        runs = pd.read_csv(path)
        if "truth" not in runs:
            print(f"{path}: no reference column, skipped")
            continue
        runs["strict"] = (runs["ci_low"] <= runs["truth"]) & (runs["truth"] <= runs["ci_high"])
        table = runs.groupby(["exposure", "method"], sort=False).agg(
            seeds=("seed", "size"), first_seed=("seed", "min"), coverage=("covered", "mean"),
            strict=("strict", "mean"))
        table[["coverage", "strict"]] *= 100
        table = table.rename(columns={"coverage": "coverage % (widened)", "strict": "strict coverage %"})
        print(f"\n{path}\n{table.round(1).to_string()}")
    return 0


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rows", nargs="+", metavar="ROWS.csv", help="validate_cutin.py --rows files")
    raise SystemExit(main(ap.parse_args().rows))
