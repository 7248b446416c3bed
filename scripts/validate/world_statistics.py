"""Recipe: the synthetic world's calibration statistics beside the 297 real TNO cut-ins (the README's Data table).

    python scripts/validate/world_statistics.py [--n 1000000] [--seed 5]

The world's column comes from n exact draws of SyntheticWorld(); the real column from the shipped TNO table
(three parameters: its lateral speed line quotes the literature range of docs/data.md instead).
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from scenario_risk.data import SyntheticWorld, tno


def statistics(ego: np.ndarray, cut: np.ndarray, dist: np.ndarray) -> list[tuple[str, str]]:
    diff = np.percentile(ego - cut, [5, 25, 50, 75, 95])
    thw = np.percentile(dist / ego, [5, 50, 95])
    return [
        ("distance mean / sd [m]", f"{dist.mean():.1f} / {dist.std():.1f}"),
        ("cutin_speed mean / sd [m/s]", f"{cut.mean():.1f} / {cut.std():.1f}"),
        ("ego_speed mean / sd [m/s]", f"{ego.mean():.1f} / {ego.std():.2f}"),
        ("corr(cutin, ego) / corr(distance, ego)",
         f"{np.corrcoef(cut, ego)[0, 1]:.2f} / {np.corrcoef(dist, ego)[0, 1]:.2f}"),
        ("ego - cutin p5/25/50/75/95 [m/s]", "/".join(f"{v:.1f}" for v in diff)),
        ("time headway p5/50/95 [s]", "/".join(f"{v:.2f}" for v in thw)),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1_000_000)
    parser.add_argument("--seed", type=int, default=5)
    args = parser.parse_args()
    X = SyntheticWorld().sample(args.n, args.seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        real = tno()
    world = statistics(X[:, 0], X[:, 1], X[:, 3])
    tno_rows = statistics(real["ego_speed"].to_numpy(), real["cutin_speed"].to_numpy(), real["distance"].to_numpy())
    lat = np.percentile(X[:, 2], [5, 50, 95])
    print(f"world: {args.n} exact draws of SyntheticWorld() (seed {args.seed}); real: the {len(real)} TNO cut-ins")
    print()
    print("| statistic | world | real (TNO) |")
    print("|---|---|---|")
    for (name, w), (_, r) in zip(world, tno_rows):
        print(f"| {name} | {w} | {r} |")
    print(f"| lateral speed median, p5-p95 [m/s] | {lat[1]:.2f}, {lat[0]:.2f}-{lat[2]:.1f} | not recorded; literature "
          "0.6-0.7, 0.2-1.8 (docs/data.md) |")


if __name__ == "__main__":
    main()
