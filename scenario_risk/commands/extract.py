"""`scenario-risk extract DIR --dataset highd|exid --out FILE [--scenario S]`: events of highD or exiD recordings
as a parameter table (`extract-highd DIR ...` is `extract --dataset highd DIR ...`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from scenario_risk.errors import InputError

DATASETS = ("highd", "exid")
"""As scenario_risk.data.levelx.DATASETS (not imported here: building the parser stays light)."""


def _speed(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a speed [m/s], got {text!r}") from None
    if not (value >= 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0 [m/s], got {text!r}")
    return value


def add_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    """The options every extraction command takes; `what` names the recordings in the help."""
    parser.add_argument("dir", type=Path, help=f"{what} data folder with XX_recordingMeta/tracksMeta/tracks.csv "
                        "(or the data set's folder, whose data/ holds them)")  # fmt: skip
    parser.add_argument("--out", type=Path, required=True, help="output table, .csv or .parquet")
    parser.add_argument("--scenario", default="cut-in",
                        help="cut-in (default), cut-out, lead-braking or lead-braking-k4|k8|k16 (the same "
                             "events with their braking profile's 4, 8, 16 coefficients fitted): the rule and the "
                             "table's columns (the scenario's parameters, then ids and frames)")  # fmt: skip
    parser.add_argument("--max-revealed-speed", type=_speed, default=None, metavar="V",
                        help="cut-out only: keep the cut-outs whose revealed vehicle drives at most V m/s at the "
                             "start of the lane change (the scenario's obstacle stands still; default: keep "
                             "all)")  # fmt: skip
    parser.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    parser.set_defaults(func=run)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "extract", help="extract cut-ins, cut-outs or lead-braking events (docs/data.md's rules) from highD or exiD "
        "recordings into a parameter table"
    )  # fmt: skip
    parser.add_argument("--dataset", required=True, choices=DATASETS,
                        help="highd: highD's motorway recordings; exid: exiD's motorway entries and exits (more "
                             "cut-ins and lane changes)")  # fmt: skip
    add_arguments(parser, "highD or exiD")


def run(args: argparse.Namespace) -> int:
    from scenario_risk.data.extraction import check_dataset, check_max_revealed_speed, check_scenario, extract
    from scenario_risk.data.writing import check_output_file, write_table

    check_dataset(args.dataset)
    data = check_scenario(args.scenario)  # an unknown name: one ValueError line, before anything is read or written
    check_max_revealed_speed(data, args.max_revealed_speed)
    if args.out.suffix.lower() not in (".csv", ".parquet", ".pq"):
        raise InputError(f"{args.out}: unknown table format {args.out.suffix!r} (use .csv or .parquet)")
    check_output_file(args.out, "table")
    # reads and checks everything before anything is written
    table = extract(args.dir, dataset=args.dataset, scenario=data,
                    max_revealed_speed=args.max_revealed_speed, progress=not args.quiet)  # fmt: skip
    one, many = data.scenario.event, data.scenario.events
    if table.empty:
        raise InputError(f"{args.dir}: no {one} found (nothing written)")
    write_table(table, args.out)
    n_rec = table["recording_id"].nunique()
    print(f"wrote {len(table)} {many} from {n_rec} recording(s) to {args.out}", file=sys.stderr)
    return 0
