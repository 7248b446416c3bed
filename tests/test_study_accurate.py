"""The study's accurate P (sequential crude MC to a relative half-width) against known probabilities."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from scenario_risk.study.accurate import accurate_probability, runs_needed


class _Gauss:
    """Standard normal in d dimensions."""

    def __init__(self, d: int) -> None:
        self.d = d

    def log_prob(self, X):
        return -0.5 * (X**2).sum(1) - 0.5 * self.d * math.log(2 * math.pi)

    def sample(self, n, rng):
        return np.random.default_rng(rng).standard_normal((n, self.d))


def _region(t: float):
    return lambda X: {"collision": X[:, 0] > t}


@pytest.mark.parametrize("p", [1e-2, 2e-3])
def test_known_probability_within_its_exact_interval_and_target(p):
    t = stats.norm.isf(p)
    est = accurate_probability(_Gauss(2), np.random.default_rng(1), simulate=_region(t),
                               valid=lambda X: np.ones(len(X), bool), rel_half_width=0.03)
    assert est.target_met and est.relative_half_width <= 0.03
    assert abs(est.probability - p) < 4 * est.std_error
    assert est.ci[0] < p < est.ci[1]
    # sequential chunks land near the fewest runs the target needs, not far above
    assert runs_needed(p, 0.03) * 0.9 < est.runs < runs_needed(p, 0.03) * 1.3
    assert est.tries == est.runs


def test_the_density_is_truncated_to_the_valid_set():
    # valid: x1 > 0 (half the mass); collision x0 > t is independent of x1, so P(collision | valid) = sf(t)
    p = 5e-3
    est = accurate_probability(_Gauss(2), np.random.default_rng(2), simulate=_region(stats.norm.isf(p)),
                               valid=lambda X: X[:, 1] > 0, rel_half_width=0.05)
    assert abs(est.probability - p) < 4 * est.std_error
    assert est.tries / est.runs == pytest.approx(2.0, rel=0.01)


def test_no_collision_stops_at_max_runs_with_the_exact_upper_bound():
    est = accurate_probability(_Gauss(1), np.random.default_rng(3), simulate=_region(50.0),
                               valid=lambda X: np.ones(len(X), bool), first_runs=1000, max_runs=20_000)
    assert not est.target_met and est.collisions == 0 and est.runs == 20_000 and est.probability == 0.0
    assert est.ci[1] == pytest.approx(1 - 0.025 ** (1 / 20_000))  # Clopper-Pearson upper bound with k = 0
    with pytest.raises(ValueError, match="rel_half_width"):
        accurate_probability(_Gauss(1), np.random.default_rng(0), rel_half_width=0.0)


def test_the_synthetic_world_through_the_fsm_matches_its_stored_true_probability():
    """Defaults (envs.rollout, the cut-in valid set) under the exact world density: the stored truth
    1.9104e-3 +- 1.4e-5 (10^7 runs, another seed) within 4 combined standard errors."""
    from scenario_risk.data import SyntheticWorld

    world = SyntheticWorld()
    est = accurate_probability(world, np.random.default_rng(4))
    assert est.target_met and est.relative_half_width <= 0.03
    z = (est.probability - world.true_probability) / math.hypot(est.std_error, world.true_std_error)
    assert abs(z) < 4
