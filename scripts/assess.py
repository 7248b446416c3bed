"""Recipe: estimate the FSM's cut-in collision probability over a KDE fitted on the bundled data.

The same steps as `scenario-risk assess --density kde`, through the public API:

    python scripts/assess.py [--method adaptive|paper] [--seed S] [--plot assessment.png]
"""

from __future__ import annotations

import argparse

from scenario_risk import KDE, Assessor
from scenario_risk.data import SyntheticWorld, bundled, parameters


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="adaptive", choices=["adaptive", "paper"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--plot", help="save the figure of the runs and weights here")
    args = ap.parse_args(argv)

    X = parameters(bundled())                       # (2916, 4) synthetic cut-ins
    density = KDE().fit(X)                          # exposure density p
    est = Assessor().estimate(density, method=args.method, n_mc=10_000, n_critical=200, n_is=10_000,
                              seed=args.seed)
    print(est.summary())
    print(f"true P of the synthetic world: {SyntheticWorld().true_probability:.4g}")
    if args.plot:
        from scenario_risk.plots import plot_assessment

        plot_assessment(est.runs, title=f"P = {est.probability:.3g}").savefig(args.plot, dpi=110)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
