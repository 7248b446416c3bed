"""An interval for a total sum_s lambda_s P_s by propagating each factor's own distribution (Monte Carlo).

The log-normal interval of scenario_risk.rate.total matches the total's mean and variance; where P rests on a
handful of collisions its interval is skewed, and the moment match misses the skew (measured:
scripts/validate/validate_rate_smoothed.py). Here each factor is drawn from a law that carries its skew:

- the rate: the Jeffreys Gamma posterior Gamma(k + 1/2, rate E) of k events in E units (as ExposureRate.posterior);
- P: a Beta(k_eff + 1/2, n_eff - k_eff + 1/2) at the effective sample size n_eff = P (1 - P) / se^2 and
  k_eff = n_eff P of the estimate (the Jeffreys posterior of that effective binomial; P = 0: n_eff = n),

and the interval is the equal-tailed quantiles of sum_s lambda_s P_s over the draws, the factors independent.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from scenario_risk.rate.exposure import ExposureRate


def effective_beta(p: float, se: float, n: int) -> tuple[float, float]:
    """(a, b) of the Beta law of P at the effective sample size of (p, se); n where se is 0."""
    if not 0 <= p <= 1:
        raise ValueError(f"P must lie in [0, 1], got {p!r}")
    n_eff = float(n) if not (se > 0 and 0 < p < 1) else max(1.0, p * (1 - p) / se**2)
    k = n_eff * p
    return k + 0.5, n_eff - k + 0.5


def propagated_interval(terms: Sequence[tuple[ExposureRate, float, float, int]], level: float = 0.95,
                        draws: int = 200_000, seed: int = 0) -> tuple[float, float]:
    """Equal-tailed interval of sum over terms (rate, p, se, n) of lambda P, by `draws` Monte Carlo draws."""
    rng = np.random.default_rng(seed)
    total = np.zeros(draws)
    for rate, p, se, n in terms:
        lam = rng.gamma(rate.events + 0.5, 1.0 / rate.exposure, draws)
        a, b = effective_beta(p, se, n)
        total += lam * rng.beta(a, b, draws)
    q = (1 - level) / 2
    lo, hi = np.quantile(total, [q, 1 - q])
    return float(lo), float(hi) if math.isfinite(hi) else math.inf
