"""`scenario-risk export`: the most critical runs of an assessment as OpenSCENARIO files for other simulators."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from scenario_risk.commands.common import whole_number


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "export",
        help="write the most critical runs of an assessment as OpenSCENARIO 1.x files (with an OpenDRIVE road)",
        description="Take the runs table of `scenario-risk assess --out DIR` (DIR/runs.parquet), order its runs by "
        "criticality (collisions by impact speed, then smallest min TTC) and write the top N (or every collision) "
        "as one OpenSCENARIO .xosc file each, on a shared OpenDRIVE road, with an index table index.csv. Scenarios: "
        "the cut-in (the other vehicle changes from the lane on the ego's right into the ego lane), the lead-braking "
        "(the lead brakes at a constant deceleration) and the cut-out (the lead leaves for the right lane and "
        "reveals a stationary vehicle), told by the table's columns; not the cut-in-jrc, whose lateral speed ramp "
        "no lane change holds. The ego is the system under test: the files hold no controller for it.",
    )
    p.add_argument("--from", dest="runs", type=Path, required=True, metavar="RUNS.parquet",
                   help="runs table written by scenario-risk assess --out")
    p.add_argument("--top", type=whole_number(1), default=None, metavar="N",
                   help="export the N most critical runs (default 10; with --collisions: at most N collisions)")
    p.add_argument("--collisions", action="store_true", help="export every collision (most critical first)")
    p.add_argument("--format", choices=("openscenario",), default="openscenario",
                   help="file format (default openscenario: .xosc 1.3 with an .xodr road)")
    p.add_argument("--out", type=Path, required=True, help="folder for the files (created; must hold no cases yet)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from scenario_risk.export import check_output_folder, export_openscenario, read_assessment

    check_output_folder(args.out)  # before reading anything
    runs, scenario, system = read_assessment(args.runs)
    index = export_openscenario(runs, args.out, top=args.top, collisions=args.collisions, scenario=scenario,
                                system=system)
    n_coll = int(index["collision"].sum()) if "collision" in index else 0
    print(f"wrote {len(index)} case(s) ({n_coll} collisions) of {len(runs)} {scenario} runs to {args.out}: "
          f"{index['file'].iloc[0]} ... {index['file'].iloc[-1]}, road.xodr, index.csv", file=sys.stderr)
    return 0
