"""`scenario-risk study`: the KDE-versus-flow comparison over a sweep of data fractions; resumable, distributed."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from scenario_risk.commands.common import (add_traceback_option, check_out, load_parameters, load_reduced,
                                            positive_speed, whole_number)
from scenario_risk.cli import elapsed_s
from scenario_risk.errors import InputError
from scenario_risk.study.scenario import event_name


def register(subparsers) -> None:
    from envs.drivers import DRIVERS
    from envs.scenarios import SCENARIOS
    from scenario_risk.study.dims import DIMS_PRESETS
    from scenario_risk.study.presets import PRESETS

    p = subparsers.add_parser(
        "study",
        help="compare KDE and the normalizing flow over a sweep of data fractions (resumable, Dask-ready)",
        description="For every data fraction and repetition: a random split, KDE and NF fitted on the fitting "
        "part, scored on the rest (held-out log-likelihood, Pareto-front log-likelihood, collision probability by "
        "MC + IS), the truth where the density is known; then the tidy and summary tables, three figures and a "
        "Markdown report. Every finished unit is written at once: rerun with the same --out to resume. Any R157 "
        "scenario (--scenario) with any built-in driver (--driver) or your own policy (--policy).",
    )
    p.add_argument("--preset", choices=list(PRESETS) + list(DIMS_PRESETS), required=True,
                   help="quick: minutes; paper: the study's 30 x 50 design; real-quick: quick on the 297 shipped "
                   "real TNO cut-ins at a fixed lateral speed; smoke: seconds (tests; the first 300 rows); dims: "
                   "the study across dimensions (lead braking, d = 4, 8, 12, 20 x n = 300 ... 10 000, fresh data "
                   "from each d's world); dims-smoke: seconds (tests)")
    p.add_argument("--scenario", choices=tuple(SCENARIOS), default=None,
                   help="the scenario: its parameters, simulation, bundled data and world (default cut-in; "
                   "the dims presets: lead-braking, the d = 4 member of the family)")
    p.add_argument("--dims", type=_int_list, default=None, metavar="D,D,...",
                   help="dims presets: the parameter counts to run (of 4, 8, 12, 20; default the preset's)")
    p.add_argument("--sizes", type=_int_list, default=None, metavar="N,N,...",
                   help="dims presets: the data-set sizes to run (default the preset's)")
    p.add_argument("--data", type=Path, default=None,
                   help="parameter table of that scenario, .csv or .parquet (default: the scenario's bundled "
                   "synthetic set; real-quick: the shipped TNO cut-ins)")
    p.add_argument("--lateral-speed", type=positive_speed, default=None, metavar="V",
                   help="fix the lateral speed of every cut-in at V m/s, for tables without one (the densities are "
                   "then 3-D; P is the collision probability at that lateral speed); real-quick: 1.0")
    system = p.add_mutually_exclusive_group()
    system.add_argument("--driver", choices=DRIVERS, default=None,
                        help="built-in driver under test (default fsm): fsm, rss, cc_human (the careful and "
                             "competent human of R157), reg157")
    system.add_argument("--policy", default=None, metavar="MODULE:ATTR",
                        help="the system under test: a batched policy (act(obs) -> accelerations), stepped through "
                             "the scenario's vector env (default: the built-in FSM); e.g. mypolicy:IDM")
    add_traceback_option(p)
    p.add_argument("--out", type=Path, default=None, help="study folder (default: study-PRESET)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the units on this dask.distributed scheduler (e.g. tcp://host:8786)")
    p.add_argument("--workers", type=whole_number(1), default=min(2, os.cpu_count() or 1),
                   help="local worker processes without --scheduler (default: 2)")
    p.add_argument("--seed", type=int, default=None, help="study seed (default: the preset's, 0)")
    p.add_argument("--flow-group", type=whole_number(1), default=None,
                   help="repetitions whose flows train in one batched run (default: the preset's)")
    p.add_argument("--truth", choices=("auto", "synthetic", "none"), default="auto",
                   help="known density of the data: synthetic = the scenario's synthetic world "
                   "(scenario_risk.data.world; the cut-in's is SyntheticWorld()), whose stored true P of the driver "
                   "is the truth of the risk; auto: synthetic for the bundled set, none for --data or --policy")
    p.add_argument("--max-units", type=whole_number(1), default=None, help="stop after this many units (resume later)")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: tables, figures and report of the units finished so far in --out, of the study "
                   "that folder holds (its study.json), whatever the other options say")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _int_list(text: str) -> tuple[int, ...]:
    """An argparse type for '4,8,12': whole numbers, comma-separated."""
    try:
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected whole numbers separated by commas, got {text!r}") from None


def _system(policy: str | None, driver: str | None) -> str:
    """The system under test in words: 'driver fsm' or 'policy mypolicy:IDM'."""
    return f"policy {policy}" if policy is not None else f"driver {driver}"


def _write_outputs(summary, table, identity: dict, out: Path, done: int, total: int, call: str,
                   wall_s: float | None = None) -> Path:
    """Figures and report of a study folder, titled from its manifest (study.json); returns the report's path."""
    from scenario_risk.study.figures import write_figures, write_world_figure
    from scenario_risk.study.report import write_report

    p = identity["preset"]
    partial = "" if done == total else f" (partial: {done} of {total} units)"
    write_figures(summary, out, title=f"{p['scenario']}, {_system(p.get('policy'), p['driver'])}; preset "
                  f"{p['name']}{partial}, {identity['data']['name']}", event=event_name(p["scenario"]))
    write_world_figure(table, out, title=f"{p['scenario']}, {_system(p.get('policy'), p['driver'])}: every answer "
                       f"against the world's true P; preset {p['name']}{partial}")
    return write_report(summary, table, identity, out, wall_s=wall_s, call=call)


def _configure(args: argparse.Namespace):
    """The preset of this call with its scenario and system under test; every conflict an InputError naming both
    sides, before anything is read or written."""
    from scenario_risk.study import get_preset

    preset = get_preset(args.preset)
    if args.seed is not None:
        preset = preset.with_(seed=args.seed)
    if args.flow_group is not None:
        preset = preset.with_(flow_group=args.flow_group)
    from scenario_risk.data.spec import scenario_data

    scenario = args.scenario or "cut-in"
    data = scenario_data(scenario)
    if preset.data == "tno" and "tno" not in data.real_data:
        raise InputError(f"--preset {preset.name} studies the shipped TNO cut-ins, not the {scenario} scenario "
                         f"(--preset quick --scenario {scenario} studies its bundled synthetic events)")
    if args.lateral_speed is not None and not data.fixed_lateral_speed:
        raise InputError(f"--lateral-speed is for the cut-in only, not the {scenario} scenario")
    if args.lateral_speed is not None:
        preset = preset.with_(lateral_speed=args.lateral_speed)
    if preset.lateral_speed is not None and args.driver not in (None, "fsm"):
        raise InputError(f"--driver {args.driver}: a study at a fixed lateral speed runs the built-in FSM only"
                         + ("" if args.lateral_speed is not None else f" (--preset {preset.name} fixes it)"))
    preset = preset.with_(scenario=scenario, driver=args.driver or "fsm")
    if args.policy is not None:
        from scenario_risk.policy import load_policy

        if preset.lateral_speed is not None:
            raise InputError("--policy: a study at a fixed lateral speed runs the built-in FSM only")
        if args.truth == "synthetic":
            whose = "is the FSM's" if data.is_default else "is stored for the built-in drivers only"
            raise InputError(f"--policy: the synthetic {scenario} world's true P {whose}, no truth for another policy "
                             "(leave out --truth synthetic)")
        load_policy(args.policy, scenario=scenario)  # one clear line for a bad spec, before anything is written
        preset = preset.with_(policy=args.policy)  # the preset drops its driver
    return preset


def _truth(args: argparse.Namespace, preset, default_data: bool):
    """(world or None, true P, its standard error): the scenario's world and its stored P of the driver."""
    if not (args.truth == "synthetic" or (args.truth == "auto" and default_data and preset.policy is None)):
        return None, float("nan"), float("nan")
    if preset.lateral_speed is not None:
        raise InputError("--truth synthetic: the synthetic world has its own lateral speeds; it is no truth for "
                         "a study at a fixed lateral speed")
    from scenario_risk.data import world as world_of

    world = world_of(preset.scenario)  # the cut-in's: SyntheticWorld()
    return world, world.true_probability_of(preset.driver), world.true_std_error_of(preset.driver)


def _data_name(args: argparse.Namespace, preset, data_path) -> str:
    if args.data is None and preset.data == "tno":
        return "the 297 real TNO cut-ins, shipped: MIT licence, (c) 2021 E. de Gelder"
    if data_path is not None:
        return str(data_path)
    from envs.scenarios import get_scenario

    return f"bundled synthetic {get_scenario(preset.scenario).events}"


def _report_only(out: Path, preset) -> int:
    """Tables, figures and report of the units in `out`, under the study the folder holds (its study.json), whatever
    preset this call names: an older folder is reported as it was run."""
    import json

    from scenario_risk.study.results import StudyFolder, summarize, upgrade_identity

    folder = StudyFolder(out)
    if not folder.manifest.is_file():
        raise InputError(f"--report-only: {out} holds no study (no study.json); run the study into it first")
    identity = upgrade_identity(json.loads(folder.manifest.read_text()))
    there = identity["preset"]
    total = len(there["fractions"]) * there["repetitions"]
    done = len(folder.done())
    table = folder.assemble()  # an InputError where no unit has finished
    summary = summarize(table)
    summary.to_parquet(folder.summary, index=False)
    if there["name"] != preset.name:
        print(f"study --report-only: {out} holds a study of preset {there['name']}; reporting it as it was run",
              file=sys.stderr)
    system = _system(there.get("policy"), there["driver"])
    report = _write_outputs(summary, table, identity, out, done, total,
                            call=f"report only: {done} of {total} units on disk")
    print(f"study {there['name']} ({there['scenario']}, {system}): {done} of {total} units reported; table "
          f"{folder.table}, report {report}")
    return 0


def run(args: argparse.Namespace) -> int:
    import json

    from scenario_risk.study import run_study
    from scenario_risk.study.results import StudyFolder, upgrade_identity

    from scenario_risk.study.dims import DIMS_PRESETS

    if args.preset in DIMS_PRESETS:
        return _run_dims(args)
    if args.dims is not None or args.sizes is not None:
        raise InputError(f"--dims and --sizes are for the study across dimensions (--preset "
                         f"{' or '.join(DIMS_PRESETS)}), not --preset {args.preset}")
    preset = _configure(args)
    out = args.out if args.out is not None else Path(f"study-{preset.name}")
    check_out(out)
    if args.report_only:
        return _report_only(out, preset)
    # before anything is written: a bad file leaves no folder behind
    data_path = args.data
    if data_path is None and preset.data == "tno":
        from scenario_risk.data.bundled_set import TNO_CSV

        data_path = TNO_CSV
    if preset.lateral_speed is not None:
        if data_path is None:
            raise InputError("--lateral-speed: the bundled synthetic set has its own lateral speeds; give --data "
                             "with a 3-column table (or use --preset real-quick)")
        X = load_reduced(data_path, preset.lateral_speed)
    else:
        X = load_parameters(data_path, "the study", preset.scenario)
    world, true_p, true_se = _truth(args, preset, default_data=data_path is None)
    name = _data_name(args, preset, data_path)
    scheduler = args.scheduler
    if scheduler is not None:
        from scenario_risk.study.runner import connect

        scheduler = connect(scheduler)  # before work starts: an unreachable address fails in seconds

    def notes() -> None:  # once the folder is accepted: a refused one gets its one error line only
        if preset.max_rows is not None and X.shape[0] > preset.max_rows:
            print(f"study {preset.name}: using the first {preset.max_rows} of the {X.shape[0]} rows (the preset's "
                  "max_rows; --preset quick uses them all)", file=sys.stderr)
        if preset.lateral_speed is not None:
            print(f"study {preset.name}: lateral speed fixed at {preset.lateral_speed:g} m/s for every cut-in (the "
                  "data have none); the densities are over ego_speed, cutin_speed, distance", file=sys.stderr)

    try:
        result = run_study(preset, X, out, world=world, true_probability=true_p, true_std_error=true_se,
                           data_name=name, workers=args.workers, scheduler=scheduler,
                           progress=not args.quiet, max_units=args.max_units,
                           opened=notes)
    except KeyboardInterrupt:
        saved = len(StudyFolder(out).done()) if (out / "units").is_dir() else 0
        print(f"study {preset.name}: interrupted; {saved} of {preset.n_units} units are saved in {out}; rerun the "
              f"same command (same --out {out}) to resume from there", file=sys.stderr)
        return 130
    finally:
        if scheduler is not None and not isinstance(scheduler, str):
            scheduler.close()
    done = result.skipped + result.ran
    if result.table is None:
        print(f"study {preset.name}: no unit finished; rerun with --out {out} to resume", file=sys.stderr)
        return 0
    identity = upgrade_identity(json.loads((out / "study.json").read_text()))
    wall_s = elapsed_s()  # one wall time, from the command's start to its tables, in the report and on stdout
    report = _write_outputs(result.summary, result.table, identity, out, done, result.total,
                            call=f"{result.ran} units run, {result.skipped} resumed from earlier calls; from the "
                            "command's start to its tables, before figures and report", wall_s=wall_s)
    system = _system(preset.policy, preset.driver)
    print(f"study {preset.name} ({preset.scenario}, {system}): {done} of {result.total} units "
          f"({result.ran} run now, {result.skipped} resumed) in {wall_s:.0f} s (as the report says); table "
          f"{out / 'results.parquet'}, report {report}")
    if not result.complete:
        print(f"study {preset.name}: {result.total - done} units left; rerun with --out {out} to resume",
              file=sys.stderr)
    return 0


def _dims_preset(args: argparse.Namespace):
    """The dims preset of this call: --dims, --sizes, --seed, --scenario, --driver applied; every option that the
    study across dimensions does not take refused in one line."""
    from scenario_risk.study.dims import get_dims_preset

    for flag, value in (("--data", args.data), ("--policy", args.policy), ("--lateral-speed", args.lateral_speed),
                        ("--scheduler", args.scheduler), ("--flow-group", args.flow_group)):
        if value is not None:
            raise InputError(f"{flag}: the study across dimensions draws fresh data from each d's world and runs "
                             f"locally; it takes no {flag}")
    if args.truth == "none":
        raise InputError("--truth none: the study across dimensions is scored against its worlds")
    preset = get_dims_preset(args.preset)
    changes = {"dims": args.dims, "sizes": args.sizes, "seed": args.seed, "scenario": args.scenario,
               "driver": args.driver}
    changes = {k: v for k, v in changes.items() if v is not None}
    if changes.keys() & {"dims", "sizes"}:  # a grid given is run whole: the preset's cuts are for its own grid
        changes["skip"], changes["fewer"] = (), ()
    return preset.with_(**changes) if changes else preset


def _run_dims(args: argparse.Namespace) -> int:
    """`study --preset dims`: run (or resume) the study across dimensions, then its tables, figures and report."""
    import json

    from scenario_risk.study.dims import DimsFolder, run_dims
    from scenario_risk.study.dims_figures import write_dims_figures
    from scenario_risk.study.dims_report import summarize_dims, write_report

    preset = _dims_preset(args)
    out = args.out if args.out is not None else Path(f"study-{preset.name}")
    check_out(out)
    folder = DimsFolder(out)
    if args.report_only:
        if not folder.manifest.is_file():
            raise InputError(f"--report-only: {out} holds no study (no study.json); run the study into it first")
        identity = json.loads(folder.manifest.read_text())
        table, ran, skipped, wall_s = folder.assemble(), 0, len(folder.done()), None
        call = f"report only: {skipped} units on disk"
        total = None
    else:
        if args.max_units is not None and args.max_units < 1:
            raise InputError("--max-units must be >= 1")
        try:
            run = run_dims(preset, out, workers=args.workers, progress=not args.quiet, max_units=args.max_units)
        except KeyboardInterrupt:
            saved = len(folder.done()) if folder.units_dir.is_dir() else 0
            print(f"study {preset.name}: interrupted; {saved} of {preset.n_units} units are saved in {out}; rerun "
                  f"the same command (same --out {out}) to resume from there", file=sys.stderr)
            return 130
        identity, table, ran, skipped = preset.identity(), run.table, run.ran, run.skipped
        if table is None:
            print(f"study {preset.name}: no unit finished; rerun with --out {out} to resume", file=sys.stderr)
            return 0
        wall_s, total = elapsed_s(), preset.n_units
        call = (f"{ran} units run, {skipped} resumed from earlier calls; wall time from the command's start to its "
                "tables.")
    summary = summarize_dims(table)
    tmp = folder.summary.with_name(f".{folder.summary.name}.tmp")
    summary.to_parquet(tmp, index=False)
    tmp.replace(folder.summary)
    p = identity["preset"]
    write_dims_figures(table, summary, out, title=f"{p['scenario']} family, driver {p['driver']}; preset {p['name']}")
    report = write_report(summary, table, identity, out, call=call, wall_s=wall_s, total=total)
    done = skipped + ran
    print(f"study {p['name']} ({p['scenario']} family, driver {p['driver']}): {done} units ({ran} run now, "
          f"{skipped} resumed)" + (f" in {wall_s:.0f} s" if wall_s is not None else "")
          + f"; table {folder.table}, report {report}")
    if total is not None and done < total:
        print(f"study {p['name']}: {total - done} units left; rerun with --out {out} to resume", file=sys.stderr)
    return 0
