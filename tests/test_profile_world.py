"""The braking-profile world (scenario_risk.data.scenarios.lead_braking.profile_world): its 4-D marginal is world("lead-braking") exactly,
its log-density is normalised and matches its sampler (whitened draws against their analytic law), and a scipy
oracle of the conditional."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from scipy import stats
from helpers.tables import assert_regenerated

from envs.scenarios import get_scenario
from scenario_risk.data import bundled, parameters, world
from scenario_risk.data.scenarios.lead_braking.world import A_MAX, A_REF
from scenario_risk.data.scenarios.lead_braking.profile_world import MEAN_1, MEAN_2, ProfileWorld, covariance

PROFILES = ("lead-braking-k4", "lead-braking-k8", "lead-braking-k16")


@pytest.mark.parametrize("scenario", PROFILES)
def test_the_base_columns_are_the_lead_braking_worlds_draws(scenario):
    """The same seed gives world("lead-braking")'s draws bit for bit (so the 4-D marginal is that world, exactly),
    and the first coefficients of a larger K are a smaller K's, draw for draw."""
    w = world(scenario)
    X = w.sample(50_000, 7)
    assert X.shape == (50_000, len(get_scenario(scenario).param_names)) and w.names == get_scenario(scenario).param_names
    assert np.array_equal(X[:, :4], world("lead-braking").sample(50_000, 7))
    big = world("lead-braking-k16").sample(50_000, 7)
    np.testing.assert_allclose(big[:, : X.shape[1]], X, rtol=0, atol=1e-12)
    assert get_scenario(scenario).is_valid(X).all()
    assert np.array_equal(X, w.sample(50_000, np.random.default_rng(7)))


def test_log_prob_is_the_base_world_plus_a_gaussian_oracle(rng):
    """log p(x, c) - log p_lead_braking(x) is the log-density of N((1 - q) mu, (1 - q)^2 Sigma) (scipy)."""
    w = world("lead-braking-k8")
    X = w.sample(200, rng)
    cond = w.log_prob(X) - world("lead-braking").log_prob(X[:, :4])
    q = X[:, 2] / A_MAX
    for i in range(len(X)):
        mu = np.zeros(8)
        mu[0] = MEAN_1[0] + MEAN_1[1] * (math.log(q[i] / (1 - q[i])) - A_REF)
        mu[1] = MEAN_2
        want = stats.multivariate_normal((1 - q[i]) * mu, (1 - q[i]) ** 2 * covariance(8)).logpdf(X[i, 4:])
        assert cond[i] == pytest.approx(want, rel=1e-10, abs=1e-10)


@pytest.mark.parametrize("scenario", PROFILES)
def test_draws_whitened_by_the_density_are_standard_normal(scenario):
    """Sampling against the density: L^-1 (c / (1 - q) - mu) of the draws must be independent N(0, 1) (KS per
    coordinate and on the Mahalanobis distance against chi^2_K), whatever the base parameters."""
    w = world(scenario)
    X = w.sample(40_000, 11)
    location, scale = w.location_scale(X)
    W = np.linalg.solve(np.linalg.cholesky(w.covariance), ((X[:, 4:] - location) / scale[:, None]).T).T
    for k in range(w.K):
        assert stats.kstest(W[:, k], "norm").pvalue > 1e-3, k
    assert stats.kstest(np.sum(W**2, axis=1), stats.chi2(w.K).cdf).pvalue > 1e-3
    harsh = X[:, 2] > 3.0  # the conditional law holds given the base: the harsh brakings on their own
    assert harsh.sum() > 2000 and stats.kstest(W[harsh, 0], "norm").pvalue > 1e-3
    assert abs(np.corrcoef(W[:, 0], np.log(X[:, 2]))[0, 1]) < 0.03


@pytest.mark.parametrize("scenario", PROFILES)
def test_log_prob_integrates_to_one(scenario):
    """Importance sampling, E_q[p / q] = 1, from the base world's own draws times coefficients wider than the world's
    and heavier-tailed: c = (1 - q) (m0 + 1.5 L t), t independent Student-t (5 dof), m0 a fixed centre (the
    world's mean moves with the deceleration); for K = 4 also from plain independent Student-t coefficients."""
    w = world(scenario)
    rng = np.random.default_rng(3)
    n = 400_000
    base = world("lead-braking").sample(n, rng)
    log_base = world("lead-braking").log_prob(base)
    shrink = 1.0 - base[:, 2] / A_MAX
    L = np.linalg.cholesky(w.covariance)
    T = stats.t.rvs(5.0, size=(n, w.K), random_state=rng)
    m0 = np.array([0.05, -0.4] + [0.0] * (w.K - 2))
    C = shrink[:, None] * (m0 + 1.5 * T @ L.T)
    log_q = (log_base + np.sum(stats.t.logpdf(T, 5.0), axis=1) - w.K * math.log(1.5)
             - np.sum(np.log(np.diag(L))) - w.K * np.log(shrink))
    proposals = {"structured": (C, log_q)}
    if w.K == 4:
        scale = 2.0 * np.sqrt(np.diag(w.covariance))
        T = stats.t.rvs(3.0, size=(n, w.K), random_state=rng)
        proposals["independent"] = (m0 + scale * T, log_base + np.sum(stats.t.logpdf(T, 3.0) - np.log(scale), axis=1))
    for name, (C, log_q) in proposals.items():
        ratio = np.exp(w.log_prob(np.column_stack([base, C])) - log_q)
        est, se = ratio.mean(), ratio.std() / math.sqrt(n)
        print(f"\n{scenario} ({name} proposal): int p = {est:.4f} +- {se:.4f}")
        assert se < 0.02 and abs(est - 1.0) < 4 * se


def test_support_nan_and_shape():
    w = world("lead-braking-k4")
    x = w.sample(1, 0)[0]
    rows = np.tile(x, (5, 1))
    rows[1, 2] = A_MAX  # beyond the base world's support
    rows[2, 5] = np.inf
    rows[3, 6] = np.nan
    rows[4, 4] = -3.0  # far out, but inside: every real coefficient is a valid profile
    lp = w.log_prob(rows)
    assert np.isfinite(lp[0]) and lp[1] == -np.inf and lp[2] == -np.inf and np.isnan(lp[3]) and np.isfinite(lp[4])
    with pytest.raises(ValueError, match=r"shape \(n, 8\)"):
        w.log_prob(rows[:, :7])
    with pytest.raises(ValueError, match="K must be"):
        ProfileWorld(17)
    assert pickle.loads(pickle.dumps(w)) == w and world("lead-braking-k4") is w


@pytest.mark.parametrize("scenario", PROFILES)
def test_bundled_sample_is_regenerated_and_loads(tmp_path, scenario):
    """The bundled table: 3000 draws from seed 157 (its base columns are lead_braking.csv's), loaded with its signed
    coefficients, regenerated byte for byte by `scenario-risk data synthetic`."""
    from scenario_risk.cli import main
    from scenario_risk.data.bundle_files import bundle_files

    files = bundle_files(scenario)
    df = bundled(scenario)
    X = parameters(df, scenario)
    assert X.shape == (3000, len(get_scenario(scenario).param_names)) and (X[:, 4:] < 0).any()
    assert np.array_equal(X[:, :4], parameters(bundled("lead-braking"), "lead-braking"))
    out = tmp_path / files.csv_name
    argv = ["data", "synthetic", "--scenario", scenario, "--n", "3000", "--seed", "157", "--out", str(out)]
    assert main(argv) == 0
    assert_regenerated(out, files.csv)
    assert files.regenerate == " ".join(["scenario-risk", *argv[:-1], files.csv_name])
