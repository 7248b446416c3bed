"""What the sub-commands share: argument types and reading the cut-in table they work on."""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from scenario_risk.errors import InputError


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


def load_parameters(path: Path | None, job: str) -> np.ndarray:
    """The four cut-in parameters (n, 4) of a validated table, or of the bundled data when path is None.

    job names the command in the error for a table that lacks a column (3-column tables suit densities only), and
    in the one line on stderr for each plausibility warning (values valid but unlikely in SI units, such as km/h).
    """
    from envs.params import PARAM_NAMES
    from scenario_risk.assessor import RiskWarning
    from scenario_risk.data import bundled, load

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        df = bundled() if path is None else load(path)
    for w in caught:  # plausibility findings: one line each on stderr; the rest (partial-table notes) stay quiet
        if issubclass(w.category, RiskWarning):
            print(f"scenario-risk {job}: warning: {w.message}", file=sys.stderr)
    missing = [c for c in PARAM_NAMES if c not in df.columns]
    if missing == ["lateral_speed"]:  # such as the 297 TNO cut-ins: say what to do
        raise InputError(f"{path}: no lateral_speed column: {job} simulates cut-ins and needs one; "
                         f"`scenario-risk {job} --lateral-speed V` fixes one [m/s] for every cut-in (study "
                         "--preset real-quick: the shipped TNO cut-ins at 1.0 m/s)")
    if missing:
        raise InputError(f"{path}: missing column {', '.join(missing)}: {job} needs all of {', '.join(PARAM_NAMES)}")
    return df[list(PARAM_NAMES)].to_numpy(dtype=float)


def positive_speed(text: str) -> float:
    """An argparse type for a speed [m/s] > 0 (finite)."""
    import math

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a speed in m/s, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive speed in m/s, got {text!r}")
    return value


def load_reduced(path: Path, lateral_speed: float) -> np.ndarray:
    """(n, 3) ego_speed, cutin_speed, distance of a table that has no lateral speed, for a problem where the
    lateral speed is fixed (scenario_risk.fixed_lateral_speed); a table with its own lateral_speed is refused."""
    from scenario_risk.data import load
    from scenario_risk.fixed_lateral_speed import REDUCED_NAMES

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        df = load(path)
    if "lateral_speed" in df.columns:
        raise InputError(f"{path}: has its own lateral_speed column; --lateral-speed {lateral_speed:g} would "
                         "override it: leave the option out to use the recorded speeds")
    missing = [c for c in REDUCED_NAMES if c not in df.columns]
    if missing:
        raise InputError(f"{path}: missing column {', '.join(missing)}: needs {', '.join(REDUCED_NAMES)}")
    return df[list(REDUCED_NAMES)].to_numpy(dtype=float)
