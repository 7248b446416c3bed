"""The cut-in parameter vector x = (ego_speed, cutin_speed, lateral_speed, distance) and its valid set."""

from __future__ import annotations

import numpy as np

PARAM_NAMES: tuple[str, ...] = ("ego_speed", "cutin_speed", "lateral_speed", "distance")
"""Column order of every parameter array (n, 4), SI units: [m/s], [m/s], [m/s], [m]."""

PARAM_UNITS: dict[str, str] = {"ego_speed": "m/s", "cutin_speed": "m/s", "lateral_speed": "m/s", "distance": "m"}

# Valid set (scenario.md): ego_speed > 0, cutin_speed >= 0, lateral_speed > 0, distance > 0, all finite.
_STRICTLY_POSITIVE = np.array([True, False, True, True])


def is_valid(X: np.ndarray) -> np.ndarray:
    """Row-wise membership of the valid parameter set. X: (n, 4) -> (n,) bool; never raises on values."""
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != len(PARAM_NAMES):
        raise ValueError(f"parameters must have shape (n, {len(PARAM_NAMES)}) {PARAM_NAMES}, got {X.shape}")
    return valid_rows(X, _STRICTLY_POSITIVE)


def validate(X, copy: bool = True) -> np.ndarray:
    """Check parameter vectors and return them as C-contiguous float64 (n, 4); accepts one vector (4,) too.

    Raises ValueError naming the first offending parameter (and row) instead of clipping. copy=False returns
    X itself where it already is such an array.
    """
    return check_parameters(X, PARAM_NAMES, tuple(PARAM_UNITS[n] for n in PARAM_NAMES), tuple(_STRICTLY_POSITIVE),
                            copy=copy)


def valid_rows(X: np.ndarray, strict) -> np.ndarray:
    """Row-wise: finite, > 0 where strict, >= 0 elsewhere. X (n, d) -> (n,) bool."""
    with np.errstate(invalid="ignore"):
        positive = np.where(np.asarray(strict, dtype=bool), X > 0, X >= 0)
    return np.all(np.isfinite(X) & positive, axis=1)


def check_parameters(X, names: tuple[str, ...], units: tuple[str, ...], strictly_positive: tuple[bool, ...],
                     label: str = "", copy: bool = True) -> np.ndarray:
    """Parameter vectors as C-contiguous float64 (n, d) (one vector (d,) too), or a ValueError naming the first
    offending parameter and its row (after `label`, e.g. the scenario's name). Finite, and > 0 where
    strictly_positive, >= 0 elsewhere: the valid set of every scenario of the family."""
    prefix = f"{label} " if label else ""
    d = len(names)
    try:
        arr = np.array(X, dtype=np.float64, order="C", copy=True if copy else None)
    except (TypeError, ValueError):
        raise ValueError(f"{prefix}parameters must be numeric {names}, got {X!r}") from None
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != d:
        raise ValueError(f"{prefix}parameters must be {d} values {names} per scenario, got shape {np.shape(X)}")
    strict = np.array(strictly_positive, dtype=bool)
    ok = valid_rows(arr, strict)
    if not ok.all():
        row = int(np.flatnonzero(~ok)[0])
        for k, name in enumerate(names):
            value = arr[row, k]
            if not np.isfinite(value):
                problem = "must be finite"
            elif strict[k] and value <= 0:
                problem = "must be > 0"
            elif value < 0:
                problem = "must be >= 0"
            else:
                continue
            where = f" (row {row})" if arr.shape[0] > 1 else ""
            raise ValueError(f"{prefix}{name}{where} {problem} [{units[k]}], got {float(value)!r}")
    return arr
