"""`scenario-risk compare`: several drivers in one scenario, each P(collision) and its ratio to a reference driver."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time
import warnings
from pathlib import Path

from scenario_risk.commands.common import (add_traceback_option, check_out, driver_list, load_parameters,
                                            output_folder, whole_number)
from scenario_risk.errors import InputError

TABLE_FILE, SUMMARY_FILE, PLOT_FILE = "comparison.csv", "comparison.json", "comparison.png"
DENSITIES = ("smoothed", "kde", "nf", "world")


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number between 0 and 1, got {text!r}") from None
    if not (0 < value < 1):
        raise argparse.ArgumentTypeError(f"expected a number between 0 and 1 (exclusive), got {text!r}")
    return value


def register(subparsers) -> None:
    from envs.drivers import DRIVERS
    from envs.scenarios import SCENARIOS
    from scenario_risk.compare import DEFAULT_REFERENCE, DEFAULT_REL_ERROR

    p = subparsers.add_parser(
        "compare",
        help="compare drivers in one scenario: each P(collision), and its ratio to the careful and competent human "
             "(R157)",
        description="Fit an exposure density on a scenario's data (the bundled synthetic set by default), estimate "
        "P(collision) of each driver under it (every driver on the same parameter draws where crude Monte Carlo is "
        "affordable) and the ratio of each to the reference driver, with 95 % intervals; answer the R157 question "
        "'at least as safe as the careful and competent human driver' per driver (yes: the ratio's upper bound <= "
        "1; no: its lower bound > 1; else undecided).",
    )
    p.add_argument("--scenario", choices=tuple(SCENARIOS), default="cut-in", help="the scenario (default cut-in)")
    p.add_argument("--drivers", type=driver_list, default=DRIVERS, metavar="D1,D2,...",
                   help=f"comma-separated built-in drivers, each once (default {','.join(DRIVERS)})")
    p.add_argument("--reference", choices=DRIVERS, default=DEFAULT_REFERENCE,
                   help=f"the driver the others are compared with, one of --drivers (default {DEFAULT_REFERENCE}: the "
                        "careful and competent human of R157)")
    p.add_argument("--policy", action="append", default=[], metavar="MODULE:ATTRIBUTE",
                   help="also compare your own ego controller, a batched policy with act(obs) -> (n, 1) "
                        "accelerations [m/s^2] (e.g. mypolicy:IDM for a file mypolicy.py here), named by this spec "
                        "in the table; repeat for several; estimated on its own (importance sampling: a policy "
                        "called from Python is taken to be expensive)")
    add_traceback_option(p)
    p.add_argument("--data", type=Path, default=None,
                   help="parameter table of that scenario, .csv or .parquet (default: the scenario's bundled set)")
    p.add_argument("--density", choices=DENSITIES, default="smoothed",
                   help="smoothed (default): each driver's P of the world behind the data (the data points' kernel "
                        "neighbourhoods simulated and extrapolated to zero bandwidth; intervals hold data and "
                        "simulation); kde or nf: P under that density fitted on the data (the paper's plain "
                        "estimators); world: the exact density of the synthetic world behind the bundled set (no "
                        "fit; not with --data)")
    p.add_argument("--no-empirical", dest="empirical", action="store_false",
                   help="skip the empirical counts (the data points simulated themselves for every driver, paired: "
                        "n more runs a driver, shown beside the answer by default)")
    p.add_argument("--rel-error", type=_fraction, default=DEFAULT_REL_ERROR, metavar="R",
                   help=f"95 %% half-width each driver's P aims for, as a share of P (default {DEFAULT_REL_ERROR})")
    p.add_argument("--max-simulations", type=whole_number(1), default=None, metavar="N",
                   help="cap on the simulations of one driver (default 1e7); the output says when it stopped a run")
    p.add_argument("--seed", type=whole_number(0), default=0, help="seed of every draw (default 0)")
    p.add_argument("--out", type=Path, default=None,
                   help=f"folder for {TABLE_FILE} (the table), {SUMMARY_FILE} and {PLOT_FILE} (the figure)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


def _density(kind: str, scenario: str, X, seed: int, say):
    """(density, n_data or None): the exact world, or a KDE / flow fitted on the scenario's table X."""
    if kind == "world":
        from scenario_risk.data import world

        return world(scenario), None
    say(f"fitting {kind} on {len(X)} {scenario} events ...")
    if kind == "kde":
        from scenario_risk.density import KDE

        return KDE().fit(X), len(X)
    from scenario_risk.density import NormalizingFlow

    return NormalizingFlow(seed=seed).fit(X), len(X)


def _true_probabilities(scenario: str, drivers) -> dict[str, float]:
    """The stored true P of each driver under the scenario's world (those stored)."""
    from scenario_risk.data import world

    w = world(scenario)
    out = {}
    for d in drivers:
        with contextlib.suppress(ValueError, OSError):
            out[d] = float(w.true_probability_of(d))
    return out


def run(args: argparse.Namespace) -> int:
    from scenario_risk.compare import compare

    t_start = time.perf_counter()
    if args.density == "world" and args.data is not None:
        raise InputError("--density world is the exact density behind the bundled data: leave out --data, or "
                         "fit kde or nf on your table")
    if args.reference not in args.drivers:
        raise InputError(f"--reference {args.reference} is not among --drivers {','.join(args.drivers)}")
    if args.max_simulations is not None and args.max_simulations < 10_000:
        raise InputError(f"--max-simulations {args.max_simulations} is below the shared first stage (10000 runs)")
    check_out(args.out)
    if len(set(args.policy)) != len(args.policy):
        raise InputError("--policy: the same policy is named twice")
    from scenario_risk.policy import guarded_policy

    policies = {spec: guarded_policy(spec, scenario=args.scenario) for spec in args.policy}
    drivers = tuple(args.drivers) + tuple(policies)
    say = (lambda msg: print(msg, file=sys.stderr)) if not args.quiet else (lambda msg: None)
    X = None if args.density == "world" else load_parameters(args.data, "compare", args.scenario)
    if args.density == "smoothed":
        from scenario_risk.compare_data import smoothed_comparison

        n_data = len(X)
        say(f"simulating {', '.join(drivers)} on the {n_data} {args.scenario} events of the data and their "
            "neighbourhoods ...")
        cmp = smoothed_comparison(X, args.scenario, drivers, args.reference, seed=args.seed,
                                  rel_error=args.rel_error, max_simulations=args.max_simulations, policies=policies,
                                  progress=not args.quiet)
    else:
        density, n_data = _density(args.density, args.scenario, X, args.seed, say)
        say(f"simulating {', '.join(drivers)} in the {args.scenario} scenario ...")
        cmp = compare(density, args.scenario, drivers, args.reference, seed=args.seed, rel_error=args.rel_error,
                      max_simulations=args.max_simulations, progress=not args.quiet, policies=policies)
    table = cmp.table.copy()
    empirical = None
    if X is not None and args.empirical:
        from scenario_risk.compare_data import empirical_comparison

        empirical = empirical_comparison(X, args.scenario, drivers, args.reference, policies)
        table["empirical_collisions"] = [empirical[d].empirical.collisions for d in table["driver"]]
        table["empirical_ratio"] = [math.nan if empirical[d].ratio is None else empirical[d].ratio.ratio
                                    for d in table["driver"]]
        table["empirical_ratio_low"] = [math.nan if empirical[d].ratio is None else empirical[d].ratio.low
                                        for d in table["driver"]]
        table["empirical_ratio_high"] = [math.nan if empirical[d].ratio is None else empirical[d].ratio.high
                                         for d in table["driver"]]
    if args.data is None:
        true = _true_probabilities(args.scenario, args.drivers)
        table["true_probability"] = [true.get(d, math.nan) for d in table["driver"]]
    summary = cmp.to_dict()
    summary.update({
        "density": args.density,
        "data": "bundled" if args.data is None else str(args.data),
        "n_data": n_data,
        "rows": [{k: _clean(v) for k, v in r.items()} for r in table.to_dict(orient="records")],
    })
    summary["empirical"] = None if empirical is None else {d: e.to_dict() for d, e in empirical.items()}
    summary["warnings"] = [] if empirical is None else _disagreements(cmp, empirical)
    if "true_probability" in table:
        summary["true_probability_note"] = (
            "the stored true P of each driver under the synthetic world behind the bundled data; "
            + ("the density here is that world, so the intervals should cover it" if args.density == "world"
               else "the smoothed estimates are of that world, from its sample" if args.density == "smoothed"
               else "the estimates are under the density fitted on its sample, which differs from the world"))
    if args.out is not None:
        summary["files"] = {k: str(args.out / f) for k, f in
                            (("table", TABLE_FILE), ("summary", SUMMARY_FILE), ("plot", PLOT_FILE))}
        _write(args.out, table, summary, cmp, args)
    summary["seconds"] = round(time.perf_counter() - t_start, 3)
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print(_text(cmp, table, summary, args))
    return 0


def _clean(v):
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _disagreements(cmp, empirical) -> list[str]:
    """One line per driver whose interval and empirical interval do not overlap."""
    from scenario_risk.empirical import disagreement

    out = []
    for r in cmp.table.itertuples(index=False):
        m = disagreement((r.ci_low, r.ci_high), empirical[r.driver].empirical, f"{r.driver}'s")
        if m:
            out.append(m)
    return out


def _empirical_lines(summary: dict, args) -> list[str]:
    emp = summary["empirical"]
    first = next(iter(emp.values()))
    left = f"; {first['excluded']} outside the valid set left out" if first["excluded"] else ""
    lines = [f"  empirical (each of the {first['n']} {args.scenario} events in the data simulated as it is, the same "
             f"points for every driver{left}):"]
    for d, e in emp.items():
        text = (f"    {d}: {e['collisions']} of {e['n']} collide, P = {e['probability']:.3g} "
                f"[{e['ci_low']:.3g}, {e['ci_high']:.3g}]")
        if "ratio" in e:
            lo, hi = e["ratio_low"], e["ratio_high"]
            text += (f", ratio to {args.reference} " + ("undefined (it never collides)" if e["ratio"] is None else
                     f"{e['ratio']:.3g} [{lo:.3g}, {'inf' if hi is None else f'{hi:.3g}'}] ({e['both']} both, "
                     f"{e['only_driver']} only {d}, {e['only_reference']} only {args.reference})"))
        lines.append(text)
    return lines


def _text(cmp, table, summary: dict, args) -> str:
    data = summary["data"] + (f" ({summary['n_data']} events)" if summary["n_data"] else "")
    head = {"world": "density: world (exact)", "smoothed": f"estimator: smoothed data ({data})"}.get(
        args.density, f"density: {args.density} fitted on {data}")
    lines = [f"scenario: {args.scenario}; {head}", cmp.summary()]
    if "true_probability" in table:
        known = [f"{d} {p:.4g}" for d, p in zip(table["driver"], table["true_probability"]) if math.isfinite(p)]
        if known:
            lines.append(f"  true P under the synthetic world behind the bundled data: {', '.join(known)}"
                         + {"world": "", "smoothed": " (the estimates are of the world behind the data)"}.get(
                             args.density, " (the estimates are under the fitted density)"))
    if args.density in ("kde", "nf"):
        lines.append(f"  no interval here holds the choice of density estimator ({args.density}) or the data's "
                     "own uncertainty: they are simulation intervals under the fitted density")
    if summary.get("empirical"):
        lines += _empirical_lines(summary, args)
    lines += [f"  warning: {w}" for w in summary.get("warnings", [])]
    if "files" in summary:
        f = summary["files"]
        lines.append(f"  wrote {f['table']}, {f['summary']}; figure: {f['plot']}")
    return "\n".join(lines)


def _write(out: Path, table, summary: dict, cmp, args) -> None:
    """Build every file in a temporary folder next to out, then move them in: nothing half-written is left."""
    from scenario_risk.plots import plot_comparison

    with output_folder(out, (TABLE_FILE, PLOT_FILE, SUMMARY_FILE)) as tmp:  # summary last
        table.to_csv(tmp / TABLE_FILE, index=False)
        title = (f"{args.scenario}: P(collision) per event and the ratio to {cmp.reference} "
                 f"(density {args.density}, seed {args.seed})")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fig = plot_comparison(table, cmp.reference, title=title)
            fig.savefig(tmp / PLOT_FILE, dpi=110)
        (tmp / SUMMARY_FILE).write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n", encoding="utf-8")
