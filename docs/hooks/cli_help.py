"""MkDocs hook: the command-line page shows each sub-command's `--help` as the installed tool prints it.

A line `<!-- help: assess -->` (or `<!-- help: data synthetic -->`) in a page becomes a code block with that
command's help, built from `scenario_risk.cli.build_parser()` at build time, so the page cannot go stale.
"""

from __future__ import annotations

import os
import re

_MARK = re.compile(r"^<!-- help: ([a-z_\- ]+) -->$", re.M)


def _help(words: list[str]) -> str:
    os.environ["COLUMNS"] = "110"  # argparse wraps to the terminal's width; a fixed one for the page
    from scenario_risk.cli import build_parser

    parser = build_parser()
    for word in words:
        subparsers = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
        if word not in subparsers.choices:
            raise ValueError(f"docs: no command 'scenario-risk {' '.join(words)}' (at {word!r})")
        parser = subparsers.choices[word]
    return parser.format_help()


def on_page_markdown(markdown: str, page, config, files) -> str:
    return _MARK.sub(lambda m: "```text\n" + _help(m.group(1).split()).rstrip() + "\n```", markdown)
