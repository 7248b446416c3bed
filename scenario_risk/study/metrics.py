"""The study's metrics: Pareto fronts of a test set, mean log-likelihoods, the Mann-Whitney U comparison.

Pure functions on arrays; no files, no printing.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

__all__ = ["maximal", "pareto_front", "mean_log_likelihood", "mann_whitney", "with_truth", "holds_truth"]

_CHUNK = 512  # query rows per broadcast block: memory O(_CHUNK n d) booleans


def maximal(X: np.ndarray) -> np.ndarray:
    """Rows of X (n, d) that no other row exceeds strictly in every coordinate; (n,) bool.

    >>> maximal(np.array([[0., 0.], [1., 1.], [2., 0.], [1., 2.]])).tolist()
    [False, False, True, True]
    """
    X = np.asarray(X, dtype=float)
    n = X.shape[0]
    out = np.empty(n, dtype=bool)
    for start in range(0, n, _CHUNK):
        block = X[start : start + _CHUNK]
        # dominated[i] = any j with X[j] > block[i] in all coordinates (j = i never qualifies: not strict)
        dominated = (X[None, :, :] > block[:, None, :]).all(axis=2).any(axis=1)
        out[start : start + _CHUNK] = ~dominated
    return out


def pareto_front(X: np.ndarray) -> np.ndarray:
    """The study's two Pareto fronts of a test set X (n, d): (n,) bool.

    A row belongs when no other row is strictly larger in all coordinates, or no other row is strictly smaller in
    all coordinates (the union of the upper and the lower front).
    """
    X = np.asarray(X, dtype=float)
    return maximal(X) | maximal(-X)


def mean_log_likelihood(log_p: np.ndarray) -> float:
    """Mean of per-point log-densities [nats]; NaN for an empty set."""
    log_p = np.asarray(log_p, dtype=float)
    return float(log_p.mean()) if log_p.size else float("nan")


def mann_whitney(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided Mann-Whitney U p-value between samples a and b (NaN values dropped); NaN if either is empty
    or all values are equal."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size == 0 or b.size == 0:
        return float("nan")
    if np.ptp(np.concatenate([a, b])) == 0:
        return 1.0
    return float(stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)


def with_truth(table):
    """The rows of a study table whose true P is known (a finite `true_probability`)."""
    return table[np.isfinite(table["true_probability"].to_numpy(dtype=float))]


def holds_truth(rows):
    """Per row, whether its 95 % interval [ci_low, ci_high] holds the true P (a boolean Series)."""
    return (rows["ci_low"] <= rows["true_probability"]) & (rows["true_probability"] <= rows["ci_high"])
