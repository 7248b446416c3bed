"""The `scenario-risk` command: one way in to every job of the tool.

Each sub-command lives in its own module under `scenario_risk.commands` and provides
`register(subparsers)`, which adds its parser and sets `func(args) -> int`.
Bad input (any `ValueError`, argparse errors included) ends with exit status 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Sub-command modules, in the order `--help` lists them.
COMMAND_MODULES = ("assess", "study", "simulate", "data", "extract_highd")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, like every other bad input
        print(f"scenario-risk: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="scenario-risk", description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"scenario_risk.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"scenario_risk.commands.{name}":
                raise
            continue  # that job is not part of this build yet
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:
        print(f"scenario-risk {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("scenario-risk: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
