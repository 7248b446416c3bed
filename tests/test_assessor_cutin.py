"""The Assessor on the cut-in with the FSM: against the synthetic world's true risk and a 10^7-run crude MC."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from scenario_risk import Assessor
from scenario_risk.assessor import RiskWarning
from scenario_risk.sampling import sample_valid


from scenario_risk.validation import cutin as validate_cutin


def estimate(density, method, seed=0):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RiskWarning)
        return Assessor().estimate(density, method=method, seed=seed)


def z_score(a: float, se_a: float, b: float, se_b: float) -> float:
    return (a - b) / math.sqrt(se_a**2 + se_b**2)


@pytest.mark.parametrize("method", ["adaptive", "paper"])
def test_true_density_gives_the_true_probability(method):
    from scenario_risk.data import SyntheticWorld

    world = SyntheticWorld()
    e = estimate(world, method)
    z = z_score(e.probability, e.std_error, world.true_probability, world.true_std_error)
    print(f"{method}: {e.probability:.4e} +- {e.std_error:.1e} vs true {world.true_probability:.4e}: z = {z:+.2f}")
    assert abs(z) < 3 and e.reliable


def crude_monte_carlo(density, n: int, seed: int) -> tuple[float, float]:
    hits, _ = validate_cutin.crude_collisions(density, n, seed=seed)
    p = len(hits) / n
    return p, math.sqrt(p * (1 - p) / n)


@pytest.mark.slow
def test_kde_on_bundled_data_agrees_with_ten_million_crude_runs():
    from scenario_risk.data import bundled, parameters
    from scenario_risk.density.kde import KDE

    kde = KDE().fit(parameters(bundled()))
    p_mc, se_mc = crude_monte_carlo(kde, 10_000_000, seed=123)
    for method in ("adaptive", "paper"):
        e = estimate(kde, method)
        z = z_score(e.probability, e.std_error, p_mc, se_mc)
        print(f"{method}: {e.probability:.4e} +- {e.std_error:.1e} vs crude 1e7 {p_mc:.4e} +- {se_mc:.1e}: z = {z:+.2f}")
        assert abs(z) < 3


def test_true_error_of_validate_cutin_matches_draws_from_q():
    # validate_cutin's true standard error, E_p[R w] from crude-MC collisions, against E_q[(R w)^2] from fresh
    # draws of the same importance density (two independent estimates of one second moment; the adaptive
    # density's weights are bounded, so both are finite)
    import envs
    from scenario_risk.data import SyntheticWorld

    vc = validate_cutin
    world = SyntheticWorld()
    row = vc.run_one(world, "adaptive", seed=2, reference=vc.crude_collisions(world, 1_000_000))
    est = estimate(world, "adaptive", seed=2)
    Y, tries = sample_valid(est.importance_density, 200_000, np.random.default_rng(5), envs.is_valid)
    _, tries_p = sample_valid(world, 200_000, np.random.default_rng(6), envs.is_valid)
    log_c = math.log(len(Y) / tries) - math.log(200_000 / tries_p)
    v = np.where(envs.rollout(Y, controller="fsm")["collision"],
                 np.exp(world.log_prob(Y) - est.importance_density.log_prob(Y) + log_c), 0.0)
    rel_se_q = math.sqrt(v.var() / est.n_is) / world.true_probability
    assert 0.5 < row["true_rel_se"] / rel_se_q < 2.0
