"""The density-estimator protocol and the input checks every estimator shares.

All estimators work on samples of shape (n, d), d >= 1, and return log-densities in nats of shape (n,).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from scenario_risk.errors import InputError

__all__ = ["DensityEstimator", "check_fit_data", "check_query", "as_generator"]


@runtime_checkable
class DensityEstimator(Protocol):
    """What the risk estimators need from a density: fit on (n, d) samples, evaluate, draw."""

    def fit(self, X: np.ndarray) -> "DensityEstimator":
        """Fit on samples X (n, d); returns self."""
        ...

    def log_prob(self, X: np.ndarray) -> np.ndarray:
        """Log-density [nats] at X (m, d); shape (m,)."""
        ...

    def sample(self, n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """Draw n samples; shape (n, d)."""
        ...


def _as_2d_float(X: object, what: str) -> np.ndarray:
    try:
        A = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what}: cannot convert to a float array ({exc})") from None
    if A.ndim != 2:
        hint = " (for d = 1 pass X.reshape(-1, 1))" if A.ndim == 1 else ""
        raise InputError(f"{what}: expected a 2-D array of shape (n, d), got shape {A.shape}{hint}")
    if A.shape[1] < 1:
        raise InputError(f"{what}: expected at least one column, got shape {A.shape}")
    bad = ~np.isfinite(A)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        kind = "NaN" if np.isnan(A[row, col]) else "inf"
        raise InputError(
            f"{what}: {int(bad.sum())} non-finite value(s) (first: {kind} at row {row}, column {col})"
        )
    return A


def check_fit_data(X: object) -> np.ndarray:
    """Validate training samples: finite, 2-D (n, d), n >= d + 2, no constant column.

    Returns a float64 copy-free view where possible. Raises `InputError` (a `ValueError`) naming the problem.
    """
    A = _as_2d_float(X, "fit data")
    n, d = A.shape
    if n < d + 2:
        raise InputError(f"fit data: need at least d + 2 = {d + 2} points for d = {d} dimensions, got {n}")
    const = np.flatnonzero(np.ptp(A, axis=0) == 0.0)
    if const.size:
        raise InputError(
            f"fit data: column(s) {const.tolist()} are constant (value {A[0, const[0]]!r}); "
            "a density needs spread in every dimension"
        )
    return A


def check_query(X: object, d: int) -> np.ndarray:
    """Validate query points for `log_prob`: finite, 2-D (m, d) with the fitted d (m may be 0)."""
    A = _as_2d_float(X, "log_prob input")
    if A.shape[1] != d:
        raise InputError(f"log_prob input: the model was fitted in d = {d} dimensions, got {A.shape[1]} columns")
    return A


def check_count(n: object, what: str = "sample size") -> int:
    """A non-negative integer count."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise InputError(f"{what}: expected a non-negative integer, got {n!r}")
    return int(n)


def as_generator(rng: np.random.Generator | int | None) -> np.random.Generator:
    """A numpy Generator from a Generator (used as is), an int seed, or None (fresh entropy)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(rng)
    raise InputError(f"rng: expected a numpy Generator, an int seed or None, got {type(rng).__name__}")
