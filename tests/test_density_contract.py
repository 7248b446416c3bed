"""One contract for every density estimator: shapes, tails, self-consistency of sample and log_prob,
normalisation, seeded determinism, and clear errors on bad input."""

from __future__ import annotations

import numpy as np
import pytest

from scenario_risk.density import KDE, DensityEstimator, NormalizingFlow

ESTIMATORS = {
    "kde": lambda: KDE(),
    "flow": lambda: NormalizingFlow(seed=0, max_iter=600, patience=30, n_init=2),
}


def _data(n: int = 400, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.gamma(3.0, 2.0, n)
    return np.column_stack([a * 3 + 10, 0.5 * a + rng.normal(0, 1, n) + 20])


@pytest.fixture(scope="module", params=sorted(ESTIMATORS))
def fitted(request):
    X = _data()
    return request.param, X, ESTIMATORS[request.param]().fit(X)


def test_protocol_and_shapes(fitted) -> None:
    _, X, est = fitted
    assert isinstance(est, DensityEstimator)
    assert est.log_prob(X[:7]).shape == (7,) and est.log_prob(X[:0]).shape == (0,)
    assert est.sample(11, rng=0).shape == (11, 2)


def test_log_prob_is_finite_far_in_the_tails(fitted) -> None:
    _, X, est = fitted
    far = X.mean(0) + np.array([[1e3, 0], [0, -1e3], [1e4, 1e4]]) * X.std(0)
    lp = est.log_prob(far)
    assert np.isfinite(lp).all() and (lp < est.log_prob(X[:3]).min()).all()


def test_integrates_to_one_by_monte_carlo(fitted) -> None:
    _, X, est = fitted
    lo, hi = X.min(0) - 4 * X.std(0), X.max(0) + 4 * X.std(0)
    U = np.random.default_rng(1).uniform(lo, hi, size=(300_000, 2))
    p = np.exp(est.log_prob(U))
    integral = p.mean() * np.prod(hi - lo)
    se = p.std() * np.prod(hi - lo) / np.sqrt(len(p))
    assert abs(integral - 1.0) < max(4 * se, 0.02)


def test_sampled_points_have_the_models_own_density(fitted) -> None:
    # the share of draws in a box equals the integral of exp(log_prob) over the box (midpoint rule)
    _, X, est = fitted
    lo, hi = np.percentile(X, 20, axis=0), np.percentile(X, 70, axis=0)
    S = est.sample(100_000, rng=np.random.default_rng(2))
    share = np.all((S > lo) & (S < hi), axis=1).mean()
    g = 200
    axes = [lo[k] + (np.arange(g) + 0.5) * (hi[k] - lo[k]) / g for k in range(2)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
    mass = np.exp(est.log_prob(grid)).sum() * np.prod((hi - lo) / g)
    assert share == pytest.approx(mass, abs=0.01)


def test_seeded_determinism(fitted) -> None:
    name, X, est = fitted
    again = ESTIMATORS[name]().fit(X)
    np.testing.assert_array_equal(est.log_prob(X[:50]), again.log_prob(X[:50]))
    np.testing.assert_array_equal(est.sample(20, rng=5), est.sample(20, rng=np.random.default_rng(5)))


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
@pytest.mark.parametrize(
    "bad, message",
    [
        (lambda X: np.where(np.arange(len(X))[:, None] == 3, np.nan, X), "NaN"),
        (lambda X: np.where(np.arange(len(X))[:, None] == 3, np.inf, X), "inf"),
        (lambda X: X[:, 0], "2-D"),
        (lambda X: X[:3], "at least d \\+ 2"),
        (lambda X: np.column_stack([X, np.full(len(X), 7.0)]), "constant"),
    ],
)
def test_bad_fit_input_raises_a_clear_value_error(name, bad, message) -> None:
    with pytest.raises(ValueError, match=message):
        ESTIMATORS[name]().fit(bad(_data(60)))


def test_bad_query_raises_a_clear_value_error(fitted) -> None:
    _, X, est = fitted
    with pytest.raises(ValueError, match="d = 2"):
        est.log_prob(X[:, :1])
    with pytest.raises(ValueError, match="2-D"):
        est.log_prob(X[0])
    with pytest.raises(ValueError, match="NaN"):
        est.log_prob(np.array([[np.nan, 1.0]]))
    with pytest.raises(ValueError, match="call fit"):
        type(est)().log_prob(X)
