"""The data uncertainty of an estimate: P under refits of the exposure density on bootstrap resamples of its data,
re-weighting the same final runs (no new simulation).

How a refit is made follows scikit-learn's convention (`refitter`): an unfitted clone of an estimator, built from its
hyper-parameters (`scenario_risk.density.clone`), fitted on each resample; a user's own refit function is still taken.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy import special

from scenario_risk import sampling
from scenario_risk.density.base import clone
from scenario_risk.progress import progress_bar
from scenario_risk.sampling import Density

# Draws (no simulation) that measure each refitted density's acceptance rate on the valid set.
ACCEPTANCE_DRAWS = 10_000

Refit = Callable[[np.ndarray], Density]


def _is_estimator(obj: Any) -> bool:
    return hasattr(obj, "get_params") and hasattr(obj, "fit") and not isinstance(obj, type)


def assess_refit(density: Any, seed: int = 0) -> Refit | Any:
    """The refit `scenario-risk assess` gives the bootstrap (Assessor.estimate's refit=) for its fitted density:
    for a KDE an unfitted KDE with the full-data (leave-one-out) bandwidth kept (cheap; a clone of it is fitted on
    each resample); for a flow, a clone of it with a new seed for each refit (seed + 1, seed + 2, ...), which one
    estimator's hyper-parameters cannot say, so a function.

    >>> import numpy as np
    >>> from scenario_risk.density import KDE
    >>> kde = KDE().fit(np.random.default_rng(0).standard_normal((50, 2)))
    >>> assess_refit(kde).bandwidth == kde.loo_bandwidth_
    True
    """
    from scenario_risk.density import KDE

    if isinstance(density, KDE):
        return clone(density).set_params(bandwidth=density.loo_bandwidth_)
    seeds = iter(range(seed + 1, seed + 1_000_000))
    return lambda X: clone(density).set_params(seed=next(seeds)).fit(X)


def refitter(refit: Refit | Any | None, density: Any) -> Refit:
    """How the bootstrap refits the density on a resample (m, d): a function resample -> fitted density.

    refit None: scikit-learn's convention, an unfitted clone of `density` (its hyper-parameters, through
    `scenario_risk.density.clone`) fitted on the resample; a KDE fitted with bandwidth=None thus searches its
    bandwidth anew on every resample, a flow fits with its own seed every time. refit an estimator (get_params and
    fit, fitted or not): a clone of it fitted on the resample, e.g. ``KDE(bandwidth=kde.loo_bandwidth_)`` keeps the
    full-data bandwidth. Any other callable: refit(resample) itself, a user's own refit. A given refit wins over the
    density's clone. ValueError where refit is None and the density has no get_params (then give refit=).

    >>> import numpy as np
    >>> from scenario_risk.density import KDE
    >>> X = np.random.default_rng(0).standard_normal((50, 2))
    >>> refitter(KDE(bandwidth=0.4), KDE().fit(X))(X[:40]).bandwidth_
    0.4
    """
    if refit is None:
        if not _is_estimator(density):
            raise ValueError(f"bootstrap refits: the density ({type(density).__name__}) has no get_params to clone "
                             "it from; give refit= (an unfitted estimator, or a function resample -> fitted density)")
        template = density
    elif _is_estimator(refit):
        template = refit
    elif callable(refit):
        return refit
    else:
        raise ValueError(f"refit must be an estimator or a function resample -> fitted density, got "
                         f"{type(refit).__name__}")
    return lambda X: clone(template).fit(X)


def bootstrap_probabilities(data: np.ndarray, refit: Refit, B: int,
                            rng: np.random.Generator, valid: Callable[[np.ndarray], np.ndarray], X_hit: np.ndarray,
                            log_q_hit: np.ndarray, log_zq: float, n_final: int, progress: bool = False) -> np.ndarray:
    """P under B refits of the density on bootstrap resamples of the data (m, d), re-weighting the same final runs.

    refit: resample (m, d) -> fitted density (`refitter` makes it from an estimator).
    X_hit, log_q_hit: the final stage's collisions (k, d) and the log-density [nats] of what they were drawn from
    (the exposure density itself for crude MC); log_zq: its valid share; n_final: the stage's runs. Only the
    collisions carry weight, so only they are re-evaluated. Returns (B,).
    """
    data = np.asarray(data, dtype=float)
    m = data.shape[0]
    values = np.empty(B)
    bar = progress_bar(B, "bootstrap refits", progress, unit="refit")
    try:
        for b in range(B):
            p_b = refit(data[rng.integers(0, m, size=m)])
            # the refitted density's own acceptance rate on the valid set (draws only, no simulation)
            n_z = ACCEPTANCE_DRAWS
            _, tries = sampling.sample_valid(p_b, n_z, rng, valid)
            if len(X_hit):
                lw = np.asarray(p_b.log_prob(X_hit), dtype=float) - log_q_hit + log_zq - math.log(n_z / tries)
                values[b] = float(np.exp(special.logsumexp(lw)) / n_final)
            else:
                values[b] = 0.0
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return values
