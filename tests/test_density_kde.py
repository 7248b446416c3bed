"""KDE against oracles: a brute-force loop, scipy's gaussian_kde, a golden-section reference, the check value."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg
from scipy.special import logsumexp
from scipy.stats import gaussian_kde

from scenario_risk.density.kde import KDE, kde_scales, loo_bandwidth, loo_bracket, loo_log_likelihood



def _sample(n: int, d: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(d, d)) / math.sqrt(d) + np.eye(d)
    X = rng.normal(size=(n, d)) @ A
    X[:, 0] = np.exp(X[:, 0] / 2) * 10  # a skewed column, as distances are
    return X


def _brute_log_prob(X: np.ndarray, Y: np.ndarray, h: float, s: np.ndarray) -> np.ndarray:
    """Direct sum of Gaussian kernel densities with covariance diag((h s)^2), one query at a time."""
    n, d = X.shape
    sd = h * s
    out = []
    for y in Y:
        terms = [float(np.sum(-0.5 * ((y - x) / sd) ** 2 - np.log(sd) - 0.5 * math.log(2 * math.pi))) for x in X]
        out.append(logsumexp(terms) - math.log(n))
    return np.array(out)


def _brute_loo(Z: np.ndarray, h: float) -> float:
    n, d = Z.shape
    total = 0.0
    for i in range(n):
        dist = np.sum((Z[i] - np.delete(Z, i, axis=0)) ** 2, axis=1)
        logk = -0.5 * dist / h**2 - d * math.log(h) - 0.5 * d * math.log(2 * math.pi)
        total += logsumexp(logk) - math.log(n - 1)
    return total


def _golden_reference(Z: np.ndarray, tol: float = 1e-5) -> float:
    """The reference: golden-section maximisation of the brute-force LOO objective on the reference bracket."""
    a, b = loo_bracket(*Z.shape)
    g = (math.sqrt(5) - 1) / 2
    c, d_ = b - g * (b - a), a + g * (b - a)
    fc, fd = _brute_loo(Z, c), _brute_loo(Z, d_)
    while b - a > tol:
        if fc > fd:
            b, d_, fd = d_, c, fc
            c = b - g * (b - a)
            fc = _brute_loo(Z, c)
        else:
            a, c, fc = c, d_, fd
            d_ = a + g * (b - a)
            fd = _brute_loo(Z, d_)
    return 0.5 * (a + b)


def test_log_prob_equals_brute_force_loop() -> None:
    X, Y = _sample(40, 3, 0), _sample(15, 3, 1)
    kde = KDE(bandwidth=0.45).fit(X)
    np.testing.assert_allclose(kde.log_prob(Y), _brute_log_prob(X, Y, 0.45, kde.scale_), rtol=1e-11)


def test_log_prob_equals_scipy_gaussian_kde_with_the_same_covariance() -> None:
    X, Y = _sample(120, 2, 2), _sample(30, 2, 3)
    kde = KDE().fit(X)
    ref = gaussian_kde(X.T)
    cov = np.diag((kde.bandwidth_ * kde.scale_) ** 2)
    ref._data_covariance, ref._data_cho_cov = cov, linalg.cholesky(cov, lower=True)
    ref.set_bandwidth(1.0)  # kernel covariance = cov exactly
    np.testing.assert_allclose(kde.log_prob(Y), ref.logpdf(Y.T), rtol=1e-10)


@pytest.mark.parametrize("n, d, seed", [(60, 1, 0), (50, 2, 1), (45, 4, 2)])
def test_loo_objective_and_bandwidth_against_golden_section_reference(n: int, d: int, seed: int) -> None:
    Z = _sample(n, d, seed)
    Z = Z / kde_scales(Z)
    for h in (0.2, 0.5, 1.3):
        assert loo_log_likelihood(Z, h) == pytest.approx(_brute_loo(Z, h), rel=1e-12)
    h_fast, h_ref = loo_bandwidth(Z), _golden_reference(Z)
    assert abs(h_fast - h_ref) < 1e-4
    assert loo_log_likelihood(Z, h_fast) >= _brute_loo(Z, h_ref) - 1e-9  # at least as high as the reference


def test_bandwidth_at_the_bracket_edge_is_returned_like_the_reference() -> None:
    # two tight far-apart clusters: the LOO optimum is tiny; whatever it is, the fast search agrees with golden section
    rng = np.random.default_rng(5)
    Z = np.concatenate([rng.normal(0, 1e-4, (10, 2)), rng.normal(50, 1e-4, (10, 2))])
    assert abs(loo_bandwidth(Z) - _golden_reference(Z)) < 1e-4


def test_check_value_on_tno_cutins() -> None:
    """The check value of docs/estimation.md on the shipped copy of the 297 TNO cut-ins (runs everywhere)."""
    from scenario_risk.data import tno

    X = tno()[["distance", "cutin_speed", "ego_speed"]].to_numpy()
    assert X.shape == (297, 3)
    kde = KDE().fit(X)
    np.testing.assert_allclose(kde.scale_, [12.913, 4.963, 3.110], atol=5e-4)
    assert kde.bandwidth_ == pytest.approx(0.381686, abs=5e-7)  # the README's figure, to its last digit


def test_fixed_bandwidth_and_factor() -> None:
    X = _sample(80, 2, 4)
    assert KDE(bandwidth=0.3, bandwidth_factor=2.0).fit(X).bandwidth_ == pytest.approx(0.6)
    loo = KDE().fit(X)
    wide = KDE(bandwidth_factor=1.5).fit(X)
    assert wide.loo_bandwidth_ == loo.bandwidth_ and wide.bandwidth_ == pytest.approx(1.5 * loo.bandwidth_)
    for bad in (dict(bandwidth=-1.0), dict(bandwidth=float("nan")), dict(bandwidth_factor=0.0)):
        with pytest.raises(ValueError, match="bandwidth"):
            KDE(**bad).fit(X)


def test_sample_moments_match_the_kernel_mixture() -> None:
    X = _sample(200, 3, 6)
    kde = KDE().fit(X)
    S = kde.sample(200_000, rng=np.random.default_rng(0))
    np.testing.assert_allclose(S.mean(0), X.mean(0), atol=0.02 * X.std(0).max())
    np.testing.assert_allclose(S.var(0), X.var(0) + (kde.bandwidth_ * kde.scale_) ** 2, rtol=0.03)
