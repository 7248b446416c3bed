"""A bias-aware density error for a KDE's P: the smoothed bootstrap's estimate of the smoothing bias.

The bootstrap refits of the density (resamples of the data, bandwidth kept) say how much P moves with the data; they
cannot see that the KDE itself smooths: P under the KDE of the data is biased (on the bundled cut-ins about 2 x
the world's), and every refit shares that bias. The smoothed bootstrap (Efron 1982; Silverman & Young 1987) treats
the fitted KDE p_hat as the world: it draws m points from p_hat, fits a KDE to them by the same procedure (its own
leave-one-out bandwidth), and takes P under that p_hat* by re-weighting the same runs. What p_hat* does to p_hat
estimates what p_hat did to the world. The bias of a tail probability under Gaussian smoothing grows about
geometrically with each smoothing (P(p * K_h) ~ P(p) exp(c h^2) for light tails), so the correction is made on the
log scale:

    log P_c = log P_hat - (mean_b log P*_b - log P_hat),

and, as in the basic bootstrap interval, the spread of log P* in that world stands for the spread of log P_hat
over data sets, bandwidth selection included: the density error of log P_c is var_b(log P*_b) (1 + 1 / B*), the
spread itself plus the noise of the mean bias estimated from B* refits. (The ordinary refits keep the bandwidth
and resample with ties: on the synthetic world their spread is well below the spread of P_hat over data sets.)
This is a first-order correction under a model of the bias; its coverage is measured in scripts/validate/validate_rate.py,
not assumed.

Second order. The first-order step assumes the bias per smoothing is the same at the world and at p_hat; it grows
with the smoothing, so the first-order step under-corrects (tests/test_rate_bias.py: on Gaussian tails it leaves
about a third of the log-bias). With P** under KDEs fitted on draws of each p_hat* (a second smoothing), log P
after k = 0, 1, 2, 3 smoothings is extrapolated to k = 0 by the quadratic through k = 1, 2, 3 (Richardson):

    log P_c2 = 3 log P_hat - 3 mean_b log P*_b + mean_b log P**_b,

its density error var_b(log P*_b) (1 + 9 / B*) + var_b(log P**_b) / B* (the spread, plus the noise of the two
means it is extrapolated from).

That error treats the correction as a constant shift; but the bias itself varies with the data, and the
extrapolation amplifies that variation. Bootstrapping the whole procedure sees it: with a third smoothing (P***
under a KDE fitted on draws of each p_hat**), each smoothed world b has its own corrected estimate
c_b = 3 log P*_b - 3 log P**_b + log P***_b, and var_b(c_b) (1 + 1 / B*) is the density error of log P_c2
(`thrice_values`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BiasCorrected:
    """P corrected for the KDE's smoothing bias, its relative density error, and the parts it came from."""

    probability: float
    rel_density_se: float
    log_bias: float
    smoothed: np.ndarray


def smoothed_refits(density, m: int, n_refits: int, rng: np.random.Generator) -> list:
    """KDEs fitted (leave-one-out bandwidth) on m draws from the fitted KDE `density`: the smoothed bootstrap."""
    from scenario_risk.density import KDE

    return [KDE().fit(np.asarray(density.sample(m, rng), dtype=float)) for _ in range(n_refits)]


def twice_smoothed_refits(smoothed: list, m: int, rng: np.random.Generator) -> list:
    """One KDE (leave-one-out bandwidth) on m draws from each smoothed refit: the second smoothing."""
    from scenario_risk.density import KDE

    return [KDE().fit(np.asarray(d.sample(m, rng), dtype=float)) for d in smoothed]


def bias_corrected(p_hat: float, smoothed_values: np.ndarray,
                   twice_smoothed_values: np.ndarray | None = None,
                   thrice_values: np.ndarray | None = None) -> BiasCorrected:
    """The log-scale bias correction of the module docstring: first order from P under the smoothed refits
    (at least two, all > 0), second order when P under the twice-smoothed refits is given too. p_hat > 0."""
    s = np.asarray(smoothed_values, dtype=float)
    if not p_hat > 0 or len(s) < 2 or np.any(s <= 0):
        raise ValueError("a bias correction needs P > 0 and positive P under at least two smoothed refits")
    log_s, log_p = np.log(s), math.log(p_hat)
    var_s = float(np.var(log_s, ddof=1))
    if twice_smoothed_values is None:
        log_bias = float(log_s.mean() - log_p)
        var = var_s * (1 + 1 / len(s))
    else:
        t = np.asarray(twice_smoothed_values, dtype=float)
        if len(t) < 2 or np.any(t <= 0):
            raise ValueError("a second-order bias correction needs positive P under at least two twice-smoothed "
                             "refits")
        log_t = np.log(t)
        log_bias = float(log_p - (3 * log_p - 3 * log_s.mean() + log_t.mean()))
        var = var_s * (1 + 9 / len(s)) + float(np.var(log_t, ddof=1)) / len(t)
        if thrice_values is not None:
            u = np.asarray(thrice_values, dtype=float)
            if u.shape != s.shape or t.shape != s.shape or np.any(u <= 0):
                raise ValueError("the bootstrapped variance needs one positive P per smoothed world at every level")
            c = 3 * log_s - 3 * log_t + np.log(u)
            var = float(np.var(c, ddof=1)) * (1 + 1 / len(c))
    return BiasCorrected(float(p_hat * math.exp(-log_bias)), math.sqrt(var), log_bias, s)
