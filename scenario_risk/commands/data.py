"""`scenario-risk data synthetic|true-risk`: draw from the synthetic world; recompute its true collision risk."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from scenario_risk.commands.common import whole_number
from scenario_risk.errors import InputError


def register(subparsers) -> None:
    parser = subparsers.add_parser("data", help="the synthetic cut-in world: draw a data set, recompute its true risk")
    sub = parser.add_subparsers(dest="data_command", required=True, parser_class=type(parser))

    syn = sub.add_parser("synthetic", help="write n exact draws of the synthetic world as a parameter table")
    syn.add_argument("--n", type=whole_number(1), required=True, help="number of cut-ins")
    syn.add_argument("--seed", type=whole_number(0), required=True, help="seed of the draws (the bundled set: 2916)")
    syn.add_argument("--out", type=Path, required=True, help="output table, .csv or .parquet")
    syn.set_defaults(func=run_synthetic)

    risk = sub.add_parser(
        "true-risk", help="crude Monte Carlo of the world's true FSM collision probability (and its entropy)"
    )
    risk.add_argument("--n-runs", type=whole_number(1), default=10_000_000, help="simulated runs (default 1e7)")
    risk.add_argument("--seed", type=whole_number(0), default=1, help="seed of the draws (default 1)")
    risk.add_argument("--chunk", type=whole_number(1), default=1_000_000, help="runs per batch (memory bound)")
    risk.add_argument("--out", type=Path, default=None, help="write the metadata JSON there (the bundled one: "
                      "scenario_risk/data/bundled/cutins.json); default: print it")  # fmt: skip
    risk.set_defaults(func=run_true_risk)


def _check_table_name(path: Path) -> None:
    if path.suffix.lower() not in (".csv", ".parquet", ".pq"):
        raise InputError(f"{path}: unknown table format {path.suffix!r} (use .csv or .parquet)")


def run_synthetic(args: argparse.Namespace) -> int:
    from scenario_risk.data.bundled_set import synthetic_table
    from scenario_risk.data.writing import check_output_file, write_table

    _check_table_name(args.out)
    check_output_file(args.out, "table")
    write_table(synthetic_table(args.n, args.seed), args.out)
    print(f"wrote {args.n} synthetic cut-ins (seed {args.seed}) to {args.out}", file=sys.stderr)
    return 0


def run_true_risk(args: argparse.Namespace) -> int:
    from scenario_risk.data.bundled_set import metadata
    from scenario_risk.data.synthetic import SyntheticWorld
    from scenario_risk.data.true_risk import crude_monte_carlo
    from scenario_risk.data.writing import check_output_file, write_text

    if args.out is not None:
        check_output_file(args.out, "metadata file")
    risk = crude_monte_carlo(SyntheticWorld(), args.n_runs, args.seed, chunk=args.chunk)
    command = f"scenario-risk data true-risk --n-runs {args.n_runs} --seed {args.seed}"
    text = json.dumps(metadata(risk, args.seed, command), indent=2) + "\n"
    if args.out is None:
        sys.stdout.write(text)
    else:
        write_text(text, args.out)
    print(
        f"P(collision) = {risk.probability:.4e} +- {risk.std_error:.2e} ({risk.collisions} of {risk.n_runs} runs,"
        f" {risk.seconds:.0f} s); entropy {risk.entropy:.4f} +- {risk.entropy_std_error:.4f} nats"
        + (f"; wrote {shlex.quote(str(args.out))}" if args.out else ""),
        file=sys.stderr,
    )
    return 0
