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
    with np.errstate(invalid="ignore"):
        positive = np.where(_STRICTLY_POSITIVE, X > 0, X >= 0)
    return np.all(np.isfinite(X) & positive, axis=1)


def validate(X, copy: bool = True) -> np.ndarray:
    """Check parameter vectors and return them as C-contiguous float64 (n, 4); accepts one vector (4,) too.

    Raises ValueError naming the first offending parameter (and row) instead of clipping. copy=False returns
    X itself where it already is such an array.
    """
    try:
        arr = np.array(X, dtype=np.float64, order="C", copy=True if copy else None)
    except (TypeError, ValueError):
        raise ValueError(f"parameters must be numeric {PARAM_NAMES}, got {X!r}") from None
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != len(PARAM_NAMES):
        raise ValueError(
            f"parameters must be {len(PARAM_NAMES)} values {PARAM_NAMES} per scenario, got shape {np.shape(X)}"
        )
    bad = ~is_valid(arr)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        for k, name in enumerate(PARAM_NAMES):
            value = arr[row, k]
            if not np.isfinite(value):
                problem = "must be finite"
            elif _STRICTLY_POSITIVE[k] and value <= 0:
                problem = "must be > 0"
            elif value < 0:
                problem = "must be >= 0"
            else:
                continue
            where = f" (row {row})" if arr.shape[0] > 1 else ""
            raise ValueError(f"{name}{where} {problem} [{PARAM_UNITS[name]}], got {float(value)!r}")
    return arr
