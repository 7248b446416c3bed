"""`scenario-risk rate`: expected collisions and injury collisions per hour and per 10^6 km for built-in drivers,
per scenario type and summed, with an interval holding the exposure-rate, simulation and density errors. The
default total is the smoothed one (from `assess`'s default estimate of P, the world behind the data; its
propagated interval is the validated one); beside it the plain KDE's sum and the total corrected for the KDE's
smoothing bias (scenario_risk.rate.bias; --no-bias-aware skips it)."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from scenario_risk.commands.common import check_out, load_parameters, output_folder, whole_number
from scenario_risk.errors import InputError

SUMMARY_FILE, RATES_PLOT, SPEEDS_PLOT = "rates.json", "rates.png", "impact_speeds.png"
UNITS = ("hour", "km")
SCALE = {"hour": 1.0, "km": 1e6}
UNIT_TEXT = {"hour": "per vehicle-hour", "km": "per 10^6 vehicle-km"}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "rate",
        help="expected collisions and injury collisions per hour and per 10^6 km for a driver, with all uncertainties",
        description="Fit the exposure density of each scenario type, estimate P(collision) and P(injury collision) "
        "per event for the driver(s), and multiply by the scenario's exposure rate: expected collisions and "
        "injury collisions per vehicle-hour and per 10^6 vehicle-km, per scenario type and summed, with a 95 % "
        "interval holding the exposure-rate, simulation and density (bootstrap) errors and a table of which "
        "dominates; beside a published human crash rate. The default total is the smoothed one (the data points' "
        "kernel neighbourhoods simulated, as `assess` does by default), printed first; beside it the plain KDE's "
        "sum and the total corrected for the KDE's smoothing bias (--no-bias-aware skips it).",
    )
    p.add_argument("--driver", default="fsm", metavar="NAME",
                   help="built-in driver(s): fsm, rss, cc_human, reg157, a comma-separated list, or all (default fsm)")
    p.add_argument("--scenarios", default="cut-in", metavar="S[,S...]",
                   help="scenario types with a stated exposure rate, or any one with --data and --highd "
                        "(default cut-in)")
    p.add_argument("--data", type=Path, default=None,
                   help="parameter table of the (one) scenario, .csv or .parquet (default: the bundled data)")
    p.add_argument("--highd", type=Path, default=None, metavar="DIR",
                   help="a highD data folder: the exposure (vehicle-hours and vehicle-km of its recordings) over which "
                        "the events in --data (cut-ins extracted from it) were counted, instead of the stated rate")
    p.add_argument("--injury", choices=("MAIS2+", "MAIS3+", "fatal"), default="MAIS2+",
                   help="injury level of an injury collision (default MAIS2+; Malliaris et al. 1997 curves)")
    p.add_argument("--bootstrap", type=whole_number(2), default=20, metavar="B",
                   help="bootstrap refits of the density (the data uncertainty; default 20)")
    p.add_argument("--bias-aware", action=argparse.BooleanOptionalAction, default=True,
                   help="by default, also the totals corrected for the KDE's smoothing bias (smoothed bootstrap, "
                        "second order, its variance bootstrapped through a third smoothing: 3 x --smoothed more KDE "
                        "fits); --no-bias-aware skips them and leaves the plain KDE's interval, which misses its "
                        "smoothing bias, beside the smoothed total (docs/rate.md)")
    p.add_argument("--smoothed", type=whole_number(2), default=6, metavar="B",
                   help="smoothed-bootstrap refits for the bias-aware total (default 6)")
    p.add_argument("--smoothed-total", action=argparse.BooleanOptionalAction, default=True,
                   help="by default, also the totals from the smoothed estimate of P (the data points' kernel "
                        "neighbourhoods simulated and extrapolated to zero bandwidth, as `assess` does by default) "
                        "and each driver's empirical count (k of n data points collide); --no-smoothed-total skips "
                        "both")
    p.add_argument("--seed", type=whole_number(0), default=0, help="seed of every draw (default 0)")
    p.add_argument("--out", type=Path, default=None,
                   help=f"folder for {SUMMARY_FILE}, {RATES_PLOT} (rates by scenario and driver) and {SPEEDS_PLOT}")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


def _drivers(text: str) -> list[str]:
    from envs.drivers import DRIVERS

    names = list(DRIVERS) if text.strip() == "all" else [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in DRIVERS]
    if bad or not names:
        raise InputError(f"--driver: unknown driver {', '.join(bad) or repr(text)}; use {', '.join(DRIVERS)} or all")
    return list(dict.fromkeys(names))


def _scenarios(text: str, own_exposure: bool = False) -> list[str]:
    """The scenario types; each needs a stated exposure rate (rates.json) unless own_exposure (--highd with --data:
    the rate is counted in the user's recordings)."""
    from envs.scenarios import SCENARIOS

    from scenario_risk.rate.rates import scenarios_with_rates, why_no_rate

    names = [t.strip() for t in text.split(",") if t.strip()]
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown or not names:
        raise InputError(f"--scenarios: unknown scenario {', '.join(unknown) or repr(text)}; use "
                         f"{', '.join(SCENARIOS)}")
    no_rate = [n for n in names if n not in scenarios_with_rates()]
    if no_rate and not own_exposure:
        why = "; ".join(f"{n}: {why_no_rate(n)}" for n in dict.fromkeys(no_rate))
        raise InputError(f"--scenarios: no stated exposure rate for {', '.join(dict.fromkeys(no_rate))} ({why}); "
                         f"--data FILE --highd DIR counts one in your own highD recordings; scenarios with a "
                         f"stated rate: {', '.join(scenarios_with_rates())}")
    return list(dict.fromkeys(names))


def run(args: argparse.Namespace) -> int:
    t_start = time.perf_counter()
    drivers = _drivers(args.driver)
    scenarios = _scenarios(args.scenarios, own_exposure=args.highd is not None and args.data is not None)
    if args.data is not None and len(scenarios) > 1:
        raise InputError("--data holds one scenario's parameters: give one scenario with it")
    if args.highd is not None and args.data is None:
        raise InputError("--highd DIR needs --data FILE: the events extracted from those recordings")
    check_out(args.out)
    say = (lambda msg: print(msg, file=sys.stderr)) if not args.quiet else (lambda msg: None)

    from scenario_risk.density import KDE
    from scenario_risk.rate.assessment import bootstrap_refits, estimate_driver, smoothed_driver, totals
    from scenario_risk.rate.rates import human_rate, stated_rate
    from scenario_risk.rate.severity import InjuryCurve, Masses

    curve, masses = InjuryCurve(args.injury), Masses()
    if args.highd is not None:
        from scenario_risk.data.highd_exposure import exposure_rates, highd_exposure

        n_events = _count_rows(args.data)
        per_hour, per_km = exposure_rates(n_events, highd_exposure(args.highd), source=f"highD {args.highd}")
        rates = {(scenarios[0], "hour"): per_hour, (scenarios[0], "km"): per_km}
        if n_events == 0:
            return _zero_events(args, drivers, scenarios[0], rates)
    else:
        rates = {(s, u): stated_rate(s, u) for s in scenarios for u in UNITS}
    results, data_info, world_results = [], {}, []
    for s in scenarios:
        X = load_parameters(args.data, "rate", s)
        say(f"{s}: fitting a KDE on {len(X)} events and {args.bootstrap} bootstrap refits ...")
        density = KDE().fit(X)
        refits = bootstrap_refits(X, density, args.bootstrap, args.seed)
        smoothed = twice = thrice = None
        if args.bias_aware:
            import numpy as np

            from scenario_risk.rate.bias import smoothed_refits, twice_smoothed_refits

            say(f"{s}: {3 * args.smoothed} smoothed-bootstrap KDE fits for the bias-aware total "
                "(--no-bias-aware skips them) ...")
            rng = np.random.default_rng([args.seed, 17])
            smoothed = smoothed_refits(density, len(X), args.smoothed, rng)
            twice = twice_smoothed_refits(smoothed, len(X), rng)
            thrice = twice_smoothed_refits(twice, len(X), rng)
        data_info[s] = {"data": "bundled" if args.data is None else str(args.data), "n": int(len(X)),
                        "density": "kde", "bandwidth": float(density.loo_bandwidth_)}
        for d in drivers:
            say(f"{s}: simulating {d} ...")
            results.append(estimate_driver(density, refits, s, d, args.seed, curve, masses,
                                           smoothed=smoothed, twice=twice, thrice=thrice))
            if args.smoothed_total:
                say(f"{s}: simulating {d} on the data points and their neighbourhoods (the smoothed total) ...")
                world_results.append(smoothed_driver(X, s, d, args.seed, curve, masses))
    tot = totals(results, rates)
    tot_world = totals(world_results, rates) if world_results else None
    tot_bias = totals(results, rates, bias_aware=True) if args.bias_aware else None
    human = human_rate("km")
    summary = _summary(results, tot, rates, human, data_info, curve, masses, args)
    if tot_bias is not None:
        summary["totals_bias_aware"] = {f"{d}/{k}/{u}": t.to_dict() for (d, k, u), t in tot_bias.items()}
    if tot_world is not None:
        summary["totals_smoothed"] = {f"{d}/{k}/{u}": _propagated(t.to_dict(), world_results, rates, d, k, u)
                                      for (d, k, u), t in tot_world.items()}
        summary["per_event_smoothed"] = [r.to_dict() for r in world_results]
    if args.out is not None:
        summary["files"] = {k: str(args.out / f) for k, f in
                            (("summary", SUMMARY_FILE), ("rates_plot", RATES_PLOT), ("speeds_plot", SPEEDS_PLOT))}
        smoothed_points = {tuple(key.split("/")): t for key, t in summary.get("totals_smoothed", {}).items()}
        _write(args.out, results, tot, human, summary, tot_bias, smoothed_points or None)
    summary["seconds"] = round(time.perf_counter() - t_start, 2)
    if args.json:
        print(json.dumps(summary, allow_nan=False, default=_json_default))
    else:
        print(_text(summary))
    return 0


def _propagated(t: dict, world_results, rates, driver: str, kind: str, unit: str) -> dict:
    """A smoothed total's interval from its factors' own laws (scenario_risk.rate.propagated: the log-normal of
    the mean and variance misses a P interval's skew; validated in scripts/validate/validate_rate_smoothed.py); the
    log-normal one is kept beside it."""
    from scenario_risk.rate.propagated import propagated_interval

    terms = [(rates[(r.scenario, unit)], r.estimates[kind].probability, r.estimates[kind].std_error,
              r.estimates[kind].n_data) for r in world_results if r.driver == driver]
    lo, hi = propagated_interval(terms)
    return {**t, "lognormal_ci_low": t["ci_low"], "lognormal_ci_high": t["ci_high"], "ci_low": lo, "ci_high": hi,
            "interval": "propagated: Gamma (rate) x Beta at the effective sample size (P), Monte Carlo quantiles"}


def _count_rows(path: Path) -> int:
    """Rows of a parameter table, 0 for a header-only table (which `load` refuses: nothing to fit)."""
    import pandas as pd

    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        df = pd.read_parquet(path) if path.suffix.lower() == ".parquet" else pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{path}: cannot read: {str(exc).splitlines()[0]}") from None
    return len(df)


def _zero_events(args, drivers, scenario, rates) -> int:
    """No event of the scenario in the recordings: the rate is 0 with its exact upper bound, and so is every
    driver's expected number; the bound takes P <= 1 (nothing to fit or simulate)."""
    from scenario_risk.rate.total import Term, total

    summary = {"drivers": drivers, "scenarios": [scenario], "events": 0,
               "exposure": {f"{scenario}/{u}": r.to_dict() for (_, u), r in rates.items()}, "totals": {}}
    lines = [f"{scenario}: no event in the recordings of {args.highd} ({rates[(scenario, 'hour')].exposure:.4g} "
             f"vehicle-hours, {rates[(scenario, 'km')].exposure:.4g} vehicle-km): rate 0"]
    for d in drivers:
        for u in UNITS:
            t = total([Term(scenario, rates[(scenario, u)], 0.0, 0.0, p_upper=1.0)])
            lo, hi = t.ci()
            summary["totals"][f"{d}/collision/{u}"] = {"expected": 0.0, "ci_low": lo, "ci_high": hi,
                                                       "bound": "zero events: rate's 97.5 % upper bound x P <= 1"}
        hi = summary["totals"][f"{d}/collision/km"]["ci_high"] * SCALE["km"]
        lines.append(f"  {d}: 0 collisions {UNIT_TEXT['km']}, 95 % upper bound {hi:.3g} (zero events, P <= 1)")
    if args.out is not None:
        _write_json_only(args.out, summary)
    print(json.dumps(summary, allow_nan=False) if args.json else "\n".join(lines))
    return 0


def _write_json_only(out: Path, summary: dict) -> None:
    out = out.absolute()
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / f".{SUMMARY_FILE}.tmp"
    tmp.write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, out / SUMMARY_FILE)


def _summary(results, tot, rates, human, data_info, curve, masses, args) -> dict:
    return {
        "drivers": list(dict.fromkeys(r.driver for r in results)),
        "scenarios": list(data_info),
        "data": data_info,
        "injury": {"level": curve.level, "curve": "Malliaris, Digges & DeBlois (1997), SAE 970393, 'One' model; "
                   "ego hit in front, the other vehicle from behind; at least one occupant of either vehicle",
                   "masses_kg": {"ego": masses.ego_kg, "other": masses.other_kg},
                   "impact": "perfectly plastic, collinear"},
        "exposure": {f"{s}/{u}": r.to_dict() for (s, u), r in rates.items()},
        "per_event": [r.to_dict() for r in results],
        "totals": {f"{d}/{k}/{u}": t.to_dict() for (d, k, u), t in tot.items()},
        "human": {"unit": "per vehicle-km", **human.to_dict()},
        "n_bootstrap": args.bootstrap,
        "seed": args.seed,
        "combination": "Goodman's exact variance of a product of independent factors (rate, simulation, density), "
                       "log-normal 95 % interval of that mean and variance; scenario types added as independent",
    }


def _json_default(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if hasattr(x, "item"):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def _fmt(t: dict, unit: str) -> str:
    k = SCALE[unit]
    return f"{t['expected'] * k:.3g} [{t['ci_low'] * k:.3g}, {t['ci_high'] * k:.3g}]"


def _text(s: dict) -> str:
    lines = []
    for sc, info in s["data"].items():
        lines.append(f"{sc}: data {info['data']} ({info['n']} events), KDE (bandwidth {info['bandwidth']:.3g}), "
                     f"{s['n_bootstrap']} bootstrap refits")
        for u in UNITS:
            e = s["exposure"][f"{sc}/{u}"]
            lines.append(f"  exposure: {e['rate']:.4g} {sc} {UNIT_TEXT[u].replace('10^6 ', '')} (Garwood 95 % "
                         f"[{e['garwood_low']:.4g}, {e['garwood_high']:.4g}]; {e['events']} in {e['exposure']:.4g} "
                         f"{e['unit']}; {e['source'].split(':')[0]})")
    inj = s["injury"]
    lines.append(f"injury collision: at least one {inj['level']} occupant ({inj['curve'].split(';')[0]}), both "
                 f"vehicles {inj['masses_kg']['ego']:g} kg, {inj['impact']} impact")
    lines.append("")
    lines.append(f"{'driver':<9} {'scenario':<13} {'P(collision)':>13} {'P(injury)':>11}   "
                 f"{'collisions /10^6 km [95 %]':<30} {'injury coll. /10^6 km [95 %]':<30} "
                 f"{'collisions /h [95 %]':<30} dominant")
    for r in s["per_event"]:
        lines.append(f"{r['driver']:<9} {r['scenario']:<13} {r['collision']['probability']:>13.4g} "
                     f"{r['injury']['probability']:>11.3g}   (per event; simulation s.e. "
                     f"{r['collision']['std_error']:.2g}, density s.e. {r['collision']['density_std_error']:.2g})")
    for d in s["drivers"] if "totals_smoothed" in s else []:
        t = s["totals_smoothed"]
        lines.append(f"{d:<9} {'smoothed':<13} {'':>13} {'':>11}   {_fmt(t[f'{d}/collision/km'], 'km'):<30} "
                     f"{_fmt(t[f'{d}/injury/km'], 'km'):<30} {_fmt(t[f'{d}/collision/hour'], 'hour'):<30} "
                     f"{t[f'{d}/collision/km']['dominant']}")
    for d in s["drivers"]:
        t = s["totals"]
        lines.append(f"{d:<9} {'sum':<13} {'':>13} {'':>11}   {_fmt(t[f'{d}/collision/km'], 'km'):<30} "
                     f"{_fmt(t[f'{d}/injury/km'], 'km'):<30} {_fmt(t[f'{d}/collision/hour'], 'hour'):<30} "
                     f"{t[f'{d}/collision/km']['dominant']}")
    for d in s["drivers"] if "totals_bias_aware" in s else []:
        t = s["totals_bias_aware"]
        lines.append(f"{d:<9} {'bias-aware':<13} {'':>13} {'':>11}   {_fmt(t[f'{d}/collision/km'], 'km'):<30} "
                     f"{_fmt(t[f'{d}/injury/km'], 'km'):<30} {_fmt(t[f'{d}/collision/hour'], 'hour'):<30} "
                     f"{t[f'{d}/collision/km']['dominant']}")
    h = s["human"]
    lines.append(f"{'human':<9} {'(published)':<13} {'':>13} {'':>11}   {'':<30} "
                 f"{h['rate'] * 1e6:.3g} [{h['garwood_low'] * 1e6:.3g}, {h['garwood_high'] * 1e6:.3g}]")
    lines.append(f"  human: {h['source'].split('; ')[0]}")
    lines.append("")
    lines.append("variance of collisions per 10^6 km by source (share; parts add up to the total):")
    for d in s["drivers"]:
        sh = s["totals"][f"{d}/collision/km"]["shares"]
        lines.append(f"  {d:<9} " + ", ".join(f"{k} {100 * v:.1f} %" for k, v in sh.items()))
    dfs = [t["degrees_of_freedom"] for key in ("totals", "totals_bias_aware") for t in s.get(key, {}).values()
           if t.get("degrees_of_freedom") is not None]
    if dfs:
        lines.append(f"intervals: log-normal, Student's t at the Welch-Satterthwaite degrees of freedom of the "
                     f"variance (the density part from its refits): {min(dfs):.1f} to {max(dfs):.1f}")
    for r in s.get("per_event_smoothed", []):
        e = r["empirical"]
        c = r["collision"]
        lines.append(f"  {r['driver']} in the {r['scenario']}: smoothed P(collision) {c['probability']:.3g} "
                     f"[{c['ci_low']:.3g}, {c['ci_high']:.3g}] (the world behind the data); empirical "
                     + ("skipped" if e is None else f"{e['collisions']} of {e['n']} data points collide "
                        f"[{e['ci_low']:.3g}, {e['ci_high']:.3g}]"))
    if "totals_smoothed" in s:
        lines.append("smoothed: the default total, from the smoothed estimates of P that `assess` gives (the world "
                     "behind the data: data and simulation in one per-point variance, no smoothing bias to first "
                     "order), its interval propagated from each factor's own law (scenario_risk.rate.propagated); "
                     "sum: the plain KDE's (the paper's); --no-smoothed-total skips the smoothed rows")
    lines.append("the interval holds the exposure count, the simulation and the density refits; not the choice of "
                 "density estimator" + ("" if "totals_bias_aware" in s else " nor its smoothing bias (no bias-aware "
                                        "total: --no-bias-aware skipped it)")
                 + ", nor the injury curve's own error")
    if "files" in s:
        lines.append("wrote " + ", ".join(s["files"].values()))
    return "\n".join(lines)


def _write(out: Path, results, tot, human, summary: dict, tot_bias=None, tot_smoothed=None) -> None:
    """Build every file in a temporary folder next to out, then move them in: nothing half-written is left."""
    from scenario_risk.rate.figures import plot_impact_speeds, plot_rates

    with output_folder(out, (RATES_PLOT, SPEEDS_PLOT, SUMMARY_FILE)) as tmp:  # summary last
        plot_rates(tot, human, tot_bias, tot_smoothed).savefig(tmp / RATES_PLOT, dpi=110)
        plot_impact_speeds(results).savefig(tmp / SPEEDS_PLOT, dpi=110)
        (tmp / SUMMARY_FILE).write_text(json.dumps(summary, indent=2, allow_nan=False, default=_json_default) + "\n",
                                        encoding="utf-8")
