"""`scenario-risk assess`: fit an exposure density on a scenario's data and estimate a driver's collision probability."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

from scenario_risk.commands.common import (add_traceback_option, check_out, load_parameters, load_reduced,
                                            output_folder, positive_speed, whole_number)
from scenario_risk.errors import InputError
from scenario_risk.options import PROPOSALS

DENSITIES = ("smoothed", "kde", "nf")
# smoothed (the default): P of the world from the data, each data point's kernel neighbourhood simulated and
# extrapolated to zero bandwidth (scenario_risk.smoothed); kde and nf: the paper's plain estimators, P under the
# fitted density (the study needs them).
# Bootstrap refits by default: the KDE keeps the full-data bandwidth (20 refits cost about a second;
# scripts/bench/bench_bootstrap.py compares the spread with bandwidths searched anew); a flow refit costs seconds.
DEFAULT_BOOTSTRAP = {"kde": 20, "nf": 5}


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number between 0 and 1, got {text!r}") from None
    if not (0 < value < 1):
        raise argparse.ArgumentTypeError(f"expected a number between 0 and 1 (exclusive), got {text!r}")
    return value
RUNS_FILE, SUMMARY_FILE, PLOT_FILE = "runs.parquet", "summary.json", "assessment.png"


def register(subparsers) -> None:
    from envs.drivers import DRIVERS
    from envs.scenarios import DEFAULT_SCENARIO, SCENARIOS

    p = subparsers.add_parser(
        "assess",
        help="estimate P(collision) per event of a driver in the world a scenario's data came from (the smoothed "
             "estimate; --density kde|nf: the paper's fitted densities); the cut-in and the FSM by default",
        description="Estimate the collision probability per event of a driver (the FSM by default, another built-in "
        "driver, or your own policy) in one scenario (the cut-in, cut-out or lead-vehicle braking), from a parameter "
        "table of that scenario (its bundled synthetic set by default). By default (--density smoothed) the answer "
        "is about the world the data came from: each data point's kernel neighbourhood simulated at two bandwidths "
        "and extrapolated to zero, one interval for the data and the simulation together. --density kde|nf fits "
        "the paper's exposure density and estimates P under it by crude Monte Carlo and importance sampling. "
        "Beside either, the data points simulated themselves (k of n collide).",
    )
    p.add_argument("--scenario", choices=tuple(SCENARIOS), default=DEFAULT_SCENARIO,
                   help=f"the scenario: its parameters, simulation and bundled data (default {DEFAULT_SCENARIO})")
    p.add_argument("--data", type=Path, default=None,
                   help="parameter table of that scenario, .csv or .parquet (default: the scenario's bundled set)")
    p.add_argument("--lateral-speed", type=positive_speed, default=None, metavar="V",
                   help="cut-in only; for a table without lateral speeds (the shipped TNO cut-ins): every cut-in at "
                        "this lateral speed [m/s]; the density is then fitted on ego_speed, cutin_speed, distance and P is "
                        "P(collision | lateral speed V)")
    p.add_argument("--density", choices=DENSITIES, default="smoothed",
                   help="smoothed (default): P of the world behind the data: each data point's kernel neighbourhood "
                        "simulated at two bandwidths and extrapolated to zero, with one interval for data and "
                        "simulation together; kde, nf: the paper's plain estimators, P under the fitted density "
                        "(KDE or normalizing flow), whose smoothing bias no interval holds")
    p.add_argument("--no-empirical", dest="empirical", action="store_false",
                   help="skip the empirical estimate (the data points simulated themselves: n more runs, printed "
                        "beside the answer by default)")
    p.add_argument("--method", choices=("auto", "adaptive", "paper"), default=None,
                   help="kde and nf only; auto (default): crude Monte Carlo where it affords the precision target "
                        "(exact interval), else adaptive; adaptive: staged, defensive importance sampling; paper: "
                        "the study's one-stage procedure")
    p.add_argument("--rel-error", type=_fraction, default=None, metavar="R",
                   help="keep simulating until the 95 %% half-width is at most R x P (kde and nf: default 0.05 for "
                        "auto; adaptive and paper: their fixed budget unless given; smoothed: the simulation's share "
                        "of the interval, by default +-5 %% or 5 %% of the variance, whichever comes first)")
    p.add_argument("--max-simulations", type=whole_number(1), default=None, metavar="N",
                   help="cap on all simulations (default 1e7); the output says when it stopped the run first")
    p.add_argument("--wide-kernel", choices=("gaussian", "student"), default=None,
                   help="kde and nf only; adaptive: kernels of the wide defensive component (default gaussian); "
                        "student (t, 3 degrees of freedom) suits exposure densities with power-law tails, not a KDE's")
    p.add_argument("--proposal", choices=PROPOSALS, default=None,
                   help="kde and nf only; adaptive: the importance density's main component, a KDE (default), a "
                        "normalizing flow fitted on the same collisions (final stage), or a Gaussian with its "
                        "covariance shrunk toward the exposure's (every stage; for many parameters), inside the same "
                        "defensive mixture")
    p.add_argument("--n-mc", type=whole_number(1), default=None,
                   help="kde and nf only: crude Monte Carlo runs (default 10000)")
    p.add_argument("--n-critical", type=whole_number(1), default=None,
                   help="kde and nf only: critical runs for the IS density (default 200)")
    p.add_argument("--n-is", type=whole_number(1), default=None,
                   help="kde and nf only: importance-sampling runs (default 10000)")
    p.add_argument("--bootstrap", type=whole_number(0), default=None, metavar="B",
                   help="kde and nf only: refit the density on B bootstrap resamples of the data and re-weight the "
                        "same runs: the "
                        f"data uncertainty, shown beside the simulation's with a combined interval (default "
                        f"{DEFAULT_BOOTSTRAP['kde']} for kde, with its bandwidth kept, {DEFAULT_BOOTSTRAP['nf']} for "
                        "nf; 0: off)")
    system = p.add_mutually_exclusive_group()
    system.add_argument("--driver", choices=DRIVERS, default=None,
                        help="built-in driver under test (default fsm): fsm, rss, cc_human (the careful and "
                             "competent human of R157), reg157")
    system.add_argument("--policy", metavar="MODULE:ATTRIBUTE", default=None,
                        help="your own ego controller instead of a built-in driver: a batched policy (an object, or "
                             "a class or zero-argument factory making one) with act(obs (n, 7) in the cut-in, (n, 8) "
                             "in the other scenarios) -> (n, 1) accelerations [m/s^2] and optionally reset(n), e.g. "
                             "mypolicy:IDM for a file mypolicy.py in the current folder")
    add_traceback_option(p)
    p.add_argument("--seed", type=whole_number(0), default=0, help="seed of every draw (default 0)")
    p.add_argument("--out", type=Path, default=None,
                   help=f"folder for {RUNS_FILE} (every run), {SUMMARY_FILE} and {PLOT_FILE}")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bars on stderr")
    p.set_defaults(func=run)


def _policy(spec: str | None, scenario: str = "cut-in"):
    """The system under test: None for a built-in driver (fused, fastest), else the loaded batched policy."""
    if spec is None:
        return None
    from scenario_risk.policy import guarded_policy

    return guarded_policy(spec, scenario=scenario)


def _fitter(kind: str, seed: int, progress: bool = False):
    if kind == "kde":
        from scenario_risk.density import KDE

        return lambda X: KDE().fit(X)
    from scenario_risk.density import NormalizingFlow

    return lambda X: NormalizingFlow(seed=seed).fit(X, progress=progress)


# Options of the density-based answer (--density kde | nf) and their defaults; the smoothed estimator has none.
DENSITY_OPTIONS = {"method": "auto", "wide_kernel": "gaussian", "proposal": "kde", "n_mc": 10_000,
                   "n_critical": 200, "n_is": 10_000, "bootstrap": None}


def _density_options(args: argparse.Namespace) -> None:
    """Refuse a density-based option with the smoothed estimator (it would be silently unused); fill the defaults."""
    if args.density == "smoothed":
        given = [k for k in DENSITY_OPTIONS if getattr(args, k) is not None]
        if given:
            flag = "--" + given[0].replace("_", "-")
            raise InputError(f"{flag} is an option of the density-based answer: add --density kde (or nf); the "
                             "default smoothed estimator simulates the data points' neighbourhoods and has no such "
                             "stage")
    for k, v in DENSITY_OPTIONS.items():
        if getattr(args, k) is None:
            setattr(args, k, v)


def run(args: argparse.Namespace) -> int:
    from scenario_risk.assessor import ImportanceSampling, RiskWarning
    from scenario_risk.bootstrap import assess_refit

    t_start = time.perf_counter()
    _density_options(args)
    try:
        ImportanceSampling(args.n_mc, args.n_critical, args.n_is)
    except ValueError as exc:
        raise InputError(str(exc).replace("n_critical", "--n-critical").replace("n_mc", "--n-mc")) from None
    if args.density != "smoothed" and args.max_simulations is not None and args.max_simulations < args.n_mc:
        raise InputError(f"--max-simulations {args.max_simulations} is below the crude Monte Carlo stage "
                         f"(--n-mc {args.n_mc})")
    if (args.max_simulations is not None and args.method != "auto"
            and args.max_simulations < args.n_mc + args.n_is):
        raise InputError(f"--max-simulations {args.max_simulations} is below the budget --n-mc + --n-is = "
                         f"{args.n_mc + args.n_is}")
    n_boot = DEFAULT_BOOTSTRAP.get(args.density, 0) if args.bootstrap is None else args.bootstrap
    check_out(args.out)
    policy = _policy(args.policy, args.scenario)
    fixed = None
    if args.lateral_speed is not None and not _data_spec(args.scenario).fixed_lateral_speed:
        raise InputError(f"--lateral-speed is for the cut-in only, not the {args.scenario} scenario")
    if args.lateral_speed is not None:
        from scenario_risk.fixed_lateral_speed import FixedLateralSpeed

        if args.data is None:
            raise InputError("--lateral-speed needs --data: a table without lateral speeds (the bundled data have "
                             "their own)")
        if policy is not None:
            raise InputError("--lateral-speed works with the built-in FSM only, not with --policy")
        if args.driver not in (None, "fsm"):
            raise InputError(f"--lateral-speed works with the built-in FSM only, not with --driver {args.driver}")
        fixed = FixedLateralSpeed(args.lateral_speed)
        X = load_reduced(args.data, args.lateral_speed)
    else:
        X = load_parameters(args.data, "assess", args.scenario)
    if args.n_critical < X.shape[1] + 2:
        raise InputError(f"--n-critical {args.n_critical}: the importance density is a KDE on the critical runs, "
                         f"which needs at least d + 2 = {X.shape[1] + 2} of them in d = {X.shape[1]} dimensions")
    progress = not args.quiet
    say = (lambda msg: print(msg, file=sys.stderr)) if progress else (lambda msg: None)
    if args.density == "smoothed":
        return _run_smoothed(args, X, policy, fixed, progress, say, t_start)

    fit = _fitter(args.density, args.seed, progress)
    say(f"fitting {args.density} on {len(X)} {_events(args.scenario)} ...")
    t0 = time.perf_counter()
    density = fit(X)
    t_fit = time.perf_counter() - t0

    assessor = _assessor(args, policy, fixed, progress)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RiskWarning)  # they are in the summary
        est = assessor.estimate(
            density, method=args.method, n_mc=args.n_mc, n_critical=args.n_critical, n_is=args.n_is,
            seed=args.seed, options=replace(assessor.default_options, wide_kernel=args.wide_kernel,
                                            proposal=args.proposal),
            rel_error=args.rel_error,
            max_simulations=args.max_simulations, n_bootstrap=n_boot, data=X if n_boot or args.empirical else None,
            refit=assess_refit(density, args.seed) if n_boot else None, empirical=args.empirical,
        )
    t_est = time.perf_counter() - t0

    summary = est.to_dict()
    summary.update({
        "density": args.density,
        "data": "bundled" if args.data is None else str(args.data),
        "n_data": int(len(X)),
        "fit_seconds": round(t_fit, 3),
        "estimate_seconds": round(t_est, 3),
        "wide_kernel": args.wide_kernel,
        "proposal": args.proposal,
        "lateral_speed": args.lateral_speed,
    })
    if fixed is not None:  # the FSM in the cut-in, through its own simulator at the fixed lateral speed
        summary["scenario"], summary["driver"] = args.scenario, "fsm"
    _name_the_system_and_its_truth(summary, args, policy)
    if args.out is not None:
        summary["files"] = {k: str(args.out / f) for k, f in
                            (("runs", RUNS_FILE), ("summary", SUMMARY_FILE), ("plot", PLOT_FILE))}
        _write(args.out, est, summary, args)
    summary["seconds"] = round(time.perf_counter() - t_start, 3)

    if args.json:
        print(json.dumps(summary, allow_nan=False, default=_json_default))
    else:
        print(_text(est, summary, args))
    return 0


def _assessor(args, policy, fixed, progress: bool):
    from scenario_risk.assessor import Assessor

    if fixed is not None:  # the fused rollout at the fixed lateral speed: as fast as the default simulator
        from scenario_risk.assessor import FAST_CRUDE_LIMIT
        from scenario_risk.fixed_lateral_speed import REDUCED_NAMES

        return Assessor(simulator=fixed.simulate, valid=fixed.valid, param_names=REDUCED_NAMES, progress=progress,
                        crude_limit=FAST_CRUDE_LIMIT)
    return Assessor(scenario=args.scenario, driver=None if policy is not None else (args.driver or "fsm"),
                    progress=progress, policy=policy)


def _run_smoothed(args, X, policy, fixed, progress, say, t_start) -> int:
    """The default answer: P of the world from the data (scenario_risk.smoothed)."""
    from scenario_risk.empirical import disagreement
    from scenario_risk.smoothed import (DEFAULT_DRAWS, DEFAULT_MAX_SIMULATIONS, DEFAULT_REL_ERROR, DEFAULT_SIM_SHARE,
                                        smoothed_estimate)

    one_pass = len(X) * (1 + 2 * DEFAULT_DRAWS)
    if args.max_simulations is not None and args.max_simulations < one_pass:
        raise InputError(f"--max-simulations {args.max_simulations} is below one pass of the smoothed estimator: "
                         f"{one_pass} runs for {len(X)} data points ({DEFAULT_DRAWS} neighbours at each of two "
                         "bandwidths, and the point itself)")
    assessor = _assessor(args, policy, fixed, progress)
    say(f"simulating the {len(X)} {_events(args.scenario)} of the data and their kernel neighbourhoods ...")
    t0 = time.perf_counter()
    # --rel-error R asks for that simulation precision alone; by default the draws also stop once the simulation's
    # share of the variance is small (DEFAULT_SIM_SHARE), where the data's error dominates
    est = smoothed_estimate(assessor.simulate, X, valid=assessor.valid, seed=args.seed,
                            rel_error=args.rel_error or DEFAULT_REL_ERROR,
                            sim_share=DEFAULT_SIM_SHARE if args.rel_error is None else None,
                            max_simulations=args.max_simulations or DEFAULT_MAX_SIMULATIONS,
                            empirical=args.empirical)
    t_est = time.perf_counter() - t0
    summary = est.to_dict()
    warn = []
    if est.empirical is not None:
        message = disagreement(est.ci, est.empirical, "the answer's")
        warn = [message] if message else []
    summary.update({
        "density": "smoothed", "scenario": args.scenario,
        "driver": "fsm" if fixed is not None else (None if policy is not None else (args.driver or "fsm")),
        "data": "bundled" if args.data is None else str(args.data), "n_data": int(len(X)),
        "n_mc": est.n_simulations, "n_is": 0, "n_simulations": est.n_simulations,
        "estimate_seconds": round(t_est, 3), "lateral_speed": args.lateral_speed, "warnings": warn,
        "per": f"scenario (one {args.scenario} event of the world behind the data)",
    })
    _name_the_system_and_its_truth(summary, args, policy)
    if args.out is not None:
        summary["files"] = {"summary": str(args.out / SUMMARY_FILE), "plot": str(args.out / PLOT_FILE)}
        _write_smoothed(args.out, est, summary)
    summary["seconds"] = round(time.perf_counter() - t_start, 3)
    if args.json:
        print(json.dumps(summary, allow_nan=False, default=_json_default))
    else:
        print(_smoothed_text(est, summary, args))
    return 0


def _smoothed_text(est, summary: dict, args) -> str:
    per = _per_event(args)
    lo, hi = est.ci
    h1, h2 = est.bandwidths
    sim_hw = "" if not est.probability > 0 else f" (+-{100 * est.sim_rel_half_width:.1f} %)"
    share = summary.get("sim_share")
    sim_hw += "" if share is None else f", {100 * share:.1f} % of the variance"
    lines = [
        f"data: {summary['data']} ({summary['n_data']} {_events(args.scenario)}); estimator: smoothed data, "
        f"extrapolated to zero bandwidth; estimated in {summary['estimate_seconds']:.1f} s",
        f"scenario: {args.scenario}; system under test: {summary['policy']}",
        f"P(collision) per {per} = {est.probability:.4g}",
        f"  95 % interval [{lo:.3g}, {hi:.3g}]: data and simulation together, for the world the data were drawn "
        "from (std. error {:.2g})".format(est.std_error),
        f"  how: every data point simulated at {est.draws} draws of its kernel neighbourhood at bandwidths {h1:g} "
        f"and {h2:g} (scaled log units, the same draws at both), extrapolated linearly in h^2 to h = 0; "
        f"{est.n_simulations} simulations in all",
        f"  simulation's share: std. error {est.sim_std_error:.2g}{sim_hw}"
        + ("" if est.target_met else "; precision target (" + (f"+-{100 * est.rel_error:g} %" if est.rel_error
                                     else "") + (" or " if est.rel_error and est.sim_share else "")
                                     + (f"{100 * est.sim_share:g} % of the variance" if est.sim_share else "")
                                     + ") not reached: the cap on simulations stopped it"),
        f"  before the extrapolation (the log-space KDE of each bandwidth): P = {est.plain[0]:.3g} at h = {h1:g}, "
        f"{est.plain[1]:.3g} at h = {h2:g}",
    ]
    if est.empirical is not None:
        lines.append(f"  {est.empirical.line(_events(args.scenario))}")
    if "true_probability" in summary:
        lines.append(f"  true P of the synthetic world behind the bundled data ({summary['policy']}): "
                     f"{summary['true_probability']:.4g} (std. error {summary['true_std_error']:.2g})")
    lines += [f"  warning: {w}" for w in summary["warnings"]]
    if "files" in summary:
        lines.append(f"  wrote {summary['files']['summary']}; plot of P against the bandwidth: "
                     f"{summary['files']['plot']}")
    return "\n".join(lines)


def _write_smoothed(out: Path, est, summary: dict) -> None:
    from scenario_risk.plots import plot_smoothing

    with output_folder(out, (PLOT_FILE, SUMMARY_FILE)) as tmp:  # summary last
        fig = plot_smoothing(est, title=f"P(collision) of {summary['policy']} in the {summary['scenario']} "
                                        "scenario against the smoothing bandwidth",
                             truth=summary.get("true_probability"))
        fig.savefig(tmp / PLOT_FILE, dpi=110)
        (tmp / SUMMARY_FILE).write_text(json.dumps(summary, indent=2, allow_nan=False, default=_json_default) + "\n",
                                        encoding="utf-8")


def _name_the_system_and_its_truth(summary: dict, args, policy) -> None:
    """summary["policy"]: the system under test; on the bundled data of a built-in driver, the true P of the world
    behind it (true_probability, true_std_error), where it is stored."""
    summary["policy"] = args.policy or summary["driver"]
    if args.data is None and policy is None:
        true = _true_probability(args.scenario, summary["driver"])
        if true is not None:
            summary["true_probability"], summary["true_std_error"] = true


def _true_probability(scenario: str, driver: str) -> tuple[float, float] | None:
    """(P, std. error) of the driver under the world behind the scenario's bundled data, where it is stored."""
    from scenario_risk.data import world

    w = world(scenario)
    try:
        return float(w.true_probability_of(driver)), float(w.true_std_error_of(driver))
    except (ValueError, OSError):  # not stored for that driver
        return None


def _events(scenario: str) -> str:
    """What one row of a scenario's table is, in the plural (the scenario's spec)."""
    from envs.scenarios import get_scenario

    return get_scenario(scenario).events


def _event(scenario: str) -> str:
    """One event of the scenario in words, as in 'P(collision) per cut-in' (the scenario's spec)."""
    from envs.scenarios import get_scenario

    return get_scenario(scenario).event


def _per_event(args: argparse.Namespace) -> str:
    """What P is per, in words: one event of the scenario, at the fixed lateral speed where one is given."""
    event = _event(args.scenario)
    if args.lateral_speed is None:
        return event
    return f"{event} at the fixed lateral speed {args.lateral_speed:g} m/s"


def _data_spec(scenario: str):
    """The data side of the scenario (scenario_risk.data.spec.ScenarioData)."""
    from scenario_risk.data.spec import scenario_data

    return scenario_data(scenario)


def _json_default(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if hasattr(x, "item"):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def _text(est, summary: dict, args) -> str:
    scenario = args.scenario
    per = _per_event(args)
    lines = [f"data: {summary['data']} ({summary['n_data']} {_events(scenario)}); density: {args.density} "
             f"(fitted in {summary['fit_seconds']:.1f} s); estimated in {summary['estimate_seconds']:.1f} s",
             f"scenario: {scenario}; system under test: {summary['policy']}",
             est.summary(per=per),
             f"  no interval here holds the choice of density estimator ({args.density}): another estimator fitted "
             "on the same data can differ by more (docs/study.md)"]
    if "true_probability" in summary:
        lines.append(f"  true P of the synthetic world behind the bundled data ({summary['policy']}): "
                     f"{summary['true_probability']:.4g} (std. error {summary['true_std_error']:.2g}); the estimate "
                     "is under the fitted density")
    if "files" in summary:
        f = summary["files"]
        lines.append(f"  wrote {f['runs']}, {f['summary']}; plot of the runs and weights: {f['plot']}")
    return "\n".join(lines)


def _write(out: Path, est, summary: dict, args) -> None:
    """Build every file in a temporary folder next to out, then move them in: nothing half-written is left."""
    from scenario_risk.plots import assessment_title, plot_assessment, weight_cap

    with output_folder(out, (RUNS_FILE, PLOT_FILE, SUMMARY_FILE)) as tmp:  # summary last
        runs = est.runs.copy()
        runs.to_parquet(tmp / RUNS_FILE, index=False)
        title = assessment_title(est, args.density.upper() if args.density == "kde" else "normalizing flow",
                                 summary.get("true_probability"),
                                 None if summary.get("policy") == "fsm" else summary.get("policy"))
        title = title.replace("per cut-in", f"per {_event(args.scenario)}", 1)  # the cut-in's own: unchanged
        fig = plot_assessment(runs, title=title, weight_cap=weight_cap(est))
        fig.savefig(tmp / PLOT_FILE, dpi=110)
        (tmp / SUMMARY_FILE).write_text(json.dumps(summary, indent=2, allow_nan=False, default=_json_default) + "\n",
                                        encoding="utf-8")
