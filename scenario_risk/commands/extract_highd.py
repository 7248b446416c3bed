"""`scenario-risk extract-highd DIR --out FILE`: cut-ins of highD recordings as a parameter table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from scenario_risk.errors import InputError


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "extract-highd", help="extract cut-ins (data.md's rule) from a highD data folder into a parameter table"
    )
    parser.add_argument("dir", type=Path, help="highD data folder with XX_recordingMeta/tracksMeta/tracks.csv")
    parser.add_argument("--out", type=Path, required=True, help="output table, .csv or .parquet")
    parser.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from scenario_risk.data.highd import extract_highd
    from scenario_risk.data.writing import check_output_file, write_table

    if args.out.suffix.lower() not in (".csv", ".parquet", ".pq"):
        raise InputError(f"{args.out}: unknown table format {args.out.suffix!r} (use .csv or .parquet)")
    check_output_file(args.out, "table")
    table = extract_highd(args.dir, progress=not args.quiet)  # reads and checks everything before anything is written
    if table.empty:
        raise InputError(f"{args.dir}: no cut-in found (nothing written)")
    write_table(table, args.out)
    n_rec = table["recording_id"].nunique()
    print(f"wrote {len(table)} cut-ins from {n_rec} recording(s) to {args.out}", file=sys.stderr)
    return 0
