"""Argument types shared by the sub-commands."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def whole_number(minimum: int = 1) -> Callable[[str], int]:
    """An argparse type for a count >= minimum; accepts 10000, 1e4 and 1_000_000, refuses 2.5 and 1e-3."""

    def parse(text: str) -> int:
        try:
            value = float(text.replace("_", "")) if any(c in text.lower() for c in "e.") else int(text)
            whole = value == int(value)
        except (ValueError, OverflowError):
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if not whole or value < minimum:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {minimum}, got {text!r}")
        return int(value)

    return parse
