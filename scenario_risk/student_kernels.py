"""Compiled sums behind the product Student-t kernel density (scenario_risk.sampling.ProductStudentKernelDensity).

log sum_i exp( -(df + 1)/2 sum_k log1p(((u_k - c_ik) / h)^2 / df) ) for every query u, with an online log-sum-exp
over the centres, parallel over the queries; the plain numpy form in ProductStudentKernelDensity.log_prob_numpy is
its test oracle.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(parallel=True, cache=True, fastmath=False)
def log_sum_product_t(U: np.ndarray, C: np.ndarray, h: float, df: float) -> np.ndarray:
    """U (m, d) queries, C (n, d) centres, both in scaled units; returns (m,) log sums (constants left out)."""
    m, d = U.shape
    n = C.shape[0]
    out = np.empty(m)
    a = -0.5 * (df + 1.0)
    inv = 1.0 / (h * h * df)
    for j in numba.prange(m):
        best = -np.inf
        acc = 0.0
        for i in range(n):
            prod = 1.0
            for k in range(d):
                r = U[j, k] - C[i, k]
                prod *= 1.0 + r * r * inv
            if prod < 1e300:  # one logarithm per centre; the sum of log1p only where the product would overflow
                v = a * math.log(prod)
            else:
                s = 0.0
                for k in range(d):
                    r = U[j, k] - C[i, k]
                    s += math.log1p(r * r * inv)
                v = a * s
            if v > best:
                acc = acc * math.exp(best - v) + 1.0
                best = v
            else:
                acc += math.exp(v - best)
        out[j] = best + math.log(acc)
    return out
