"""The heavy-tailed check exposures and the product Student-t kernels: against independent implementations."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import special, stats

from scenario_risk.data.heavy_tailed import PRESETS, LogStudentMixture
from scenario_risk.sampling import ProductStudentKernelDensity


@pytest.mark.parametrize("name", PRESETS)
def test_log_prob_is_the_mixture_of_scipy_multivariate_t_laws(name):
    world = LogStudentMixture.preset(name)
    X = world.sample(500, np.random.default_rng(1))
    L = np.log(X)
    parts = [np.log(w) + stats.multivariate_t(loc=m, shape=c, df=df).logpdf(L)
             for m, c, df, w in zip(world.means, world.covs, world.dfs, world.weights)]
    ref = special.logsumexp(np.stack(parts), axis=0) - L.sum(axis=1)  # the Jacobian of x = exp(l)
    np.testing.assert_allclose(world.log_prob(X), ref, rtol=1e-12, atol=1e-12)
    assert np.all(X > 0) and world.log_prob(np.array([[-1.0, 20, 1, 10]]))[0] == -np.inf


def test_samples_follow_the_density():
    # a component's log-parameters: the median of each coordinate is its location (a t law is symmetric)
    world = LogStudentMixture.preset("log-t2")
    L = np.log(world.sample(200_000, np.random.default_rng(2)))
    np.testing.assert_allclose(np.median(L, axis=0), world.means[0], atol=0.01)
    with pytest.raises(ValueError, match="unknown heavy-tailed exposure"):
        LogStudentMixture.preset("cauchy")


def test_product_student_kernels_compiled_against_numpy_and_normalised():
    rng = np.random.default_rng(0)
    C = rng.standard_normal((50, 2))
    d = ProductStudentKernelDensity(C, np.array([1.0, 2.0]), 0.5, 1.0)
    X = np.concatenate([rng.standard_t(2, (2000, 2)) * 3, [[1e80, -1e80]]])
    np.testing.assert_allclose(d.log_prob(X), d.log_prob_numpy(X), rtol=1e-13)
    # integrates to 1: a fine grid over a wide box holds all but the Cauchy tails; a Cauchy kernel of scale h
    # centred c/s puts (2 / pi) atan((a - |c/s|) / h) of its mass within +-a, about (in units scaled by s)
    g = np.linspace(-400, 400, 1601)
    G = np.stack(np.meshgrid(g, 2 * g, indexing="ij"), axis=-1).reshape(-1, 2)
    mass = np.exp(d.log_prob(G)).sum() * (g[1] - g[0]) * 2 * (g[1] - g[0])
    inside = np.mean([(2 / np.pi) * np.arctan((400 - abs(c)) / 0.5) for c in C[:, 0]]) ** 2
    assert mass == pytest.approx(inside, rel=2e-3)
    S = d.sample(10_000, 3)
    assert S.shape == (10_000, 2) and np.all(np.isfinite(S))
