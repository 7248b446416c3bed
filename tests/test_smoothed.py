"""The smoothed estimator (scenario_risk.smoothed) and the empirical estimate against oracles: a plain loop over
the data points, Clopper-Pearson, the analytic P of a log-normal world, and the built-in rollout point by point."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from scenario_risk import sampling
from scenario_risk.empirical import Empirical, disagreement
from scenario_risk.smoothed import (effective_binomial_interval, extrapolation_weights, smoothed_estimate,
                                    smoothing_coordinates)

T = 3.0  # failure: x_0 > T


def threshold_sim(X):
    return pd.DataFrame({"collision": X[:, 0] > T, "min_ttc": np.abs(X[:, 0] - T)})


def test_per_point_values_equal_a_plain_loop_over_points_and_draws():
    # oracle: the same normal draws, taken in the documented order, neighbour by neighbour in plain Python
    rng = np.random.default_rng(3)
    X = np.exp(rng.normal(0.5, 0.6, size=(40, 2)))
    est = smoothed_estimate(threshold_sim, X, draws=8, rel_error=None, seed=11)
    U = np.log(X)
    _, scale, log_cols = smoothing_coordinates(X)
    assert log_cols.all()
    Z = np.random.default_rng(11).standard_normal((40, 8, 2))
    a, b = extrapolation_weights((0.15, 0.30))
    expect = []
    for i in range(40):
        c = 0.0
        for j in range(8):
            hit = [float(math.exp(U[i, 0] + h * scale[0] * Z[i, j, 0]) > T) for h in (0.15, 0.30)]
            c += a * hit[0] + b * hit[1]
        expect.append(c / 8)
    assert np.array_equal(est.per_point, np.array(expect))
    assert est.probability == max(float(np.mean(expect)), 0.0)
    assert est.empirical == Empirical(int(np.sum(X[:, 0] > T)), 40)
    assert est.n_simulations == 40 + 2 * 40 * 8


def test_extrapolation_weights_cancel_the_h2_term():
    a, b = extrapolation_weights((0.15, 0.30))
    assert a + b == pytest.approx(1, abs=1e-15) and a * 0.15**2 + b * 0.30**2 == pytest.approx(0, abs=1e-15)
    for bad in ((0.3, 0.15), (0.0, 0.3), (0.1, math.inf)):
        with pytest.raises(ValueError, match="bandwidths"):
            extrapolation_weights(bad)


def test_effective_binomial_interval_is_clopper_pearson_at_the_binomial_standard_error():
    for k, n in ((1, 300), (7, 2916), (120, 2916)):
        p = k / n
        lo, hi = effective_binomial_interval(p, math.sqrt(p * (1 - p) / n), n)
        cp = sampling.clopper_pearson(k, n)
        assert lo == pytest.approx(cp[0], rel=1e-9) and hi == pytest.approx(cp[1], rel=1e-9)
    assert effective_binomial_interval(0.0, 0.0, 100) == (0.0, sampling.zero_hits_upper(100, 0.975))


def test_removes_the_smoothing_bias_of_a_log_normal_world_and_covers_its_p():
    # world: log x_0 ~ N(0, 0.5^2), P = P(x_0 > 3) = 1 - Phi(log 3 / 0.5) = 0.01413; a log-space KDE of bandwidth h
    # (scale s = sd of log x_0) has P(h) = 1 - Phi(log 3 / (0.5 sqrt(1 + h^2))), 7 % too high at h = 0.3
    truth = 1 - stats.norm.cdf(math.log(T) / 0.5)
    est, cover, plain2 = [], [], []
    for seed in range(200):
        X = np.exp(np.random.default_rng([seed, 7]).normal(0.0, 0.5, size=(2000, 1)))
        e = smoothed_estimate(threshold_sim, X, draws=16, rel_error=None, seed=seed)
        est.append(e.probability)
        cover.append(e.ci[0] <= truth <= e.ci[1])
        plain2.append(e.plain[1])
    est, plain2 = np.array(est), np.array(plain2)
    se_mean = est.std(ddof=1) / math.sqrt(len(est))
    assert abs(est.mean() - truth) < 3 * se_mean  # unbiased to within the noise of 200 data sets
    assert plain2.mean() - truth > 5 * plain2.std(ddof=1) / math.sqrt(len(plain2))  # the plain KDE is not
    assert 0.93 <= np.mean(cover) <= 0.985


def test_the_simulation_share_meets_its_target_by_doubling_the_draws():
    X = np.exp(np.random.default_rng(1).normal(0.6, 0.5, size=(500, 2)))
    e = smoothed_estimate(threshold_sim, X, draws=4, rel_error=0.05, sim_share=None, seed=2)
    assert e.target_met and e.sim_rel_half_width <= 0.05 and e.draws in {4 * 2**k for k in range(12)}
    capped = smoothed_estimate(threshold_sim, X, draws=4, rel_error=0.001, sim_share=None, seed=2,
                               max_simulations=30_000)
    assert not capped.target_met and capped.n_simulations <= 30_000
    # the share rule: the simulation's part of the variance at most 5 % of the whole, and not long before it
    shared = smoothed_estimate(threshold_sim, X, draws=4, rel_error=None, sim_share=0.05, seed=2)
    assert shared.target_met and (shared.sim_std_error / shared.std_error) ** 2 <= 0.05
    half = smoothed_estimate(threshold_sim, X, draws=shared.draws // 2, rel_error=None, sim_share=None, seed=2)
    assert shared.draws == 4 or (half.sim_std_error / half.std_error) ** 2 > 0.05


def test_a_constant_column_is_not_smoothed_and_bad_input_is_refused():
    X = np.column_stack([np.exp(np.random.default_rng(0).normal(1, 0.3, 50)), np.full(50, 2.0)])
    seen = []
    smoothed_estimate(lambda Y: (seen.append(Y[:, 1].copy()), threshold_sim(Y))[1], X, draws=2, rel_error=None)
    assert all(np.all(v == 2.0) for v in seen)
    for bad, match in ((np.ones(3), "shape"), (np.array([[1.0, np.nan], [1.0, 2.0]]), "finite")):
        with pytest.raises(ValueError, match=match):
            smoothed_estimate(threshold_sim, bad)
    with pytest.raises(ValueError, match="draws"):
        smoothed_estimate(threshold_sim, X, draws=1)


def test_neighbours_outside_the_valid_set_are_redrawn():
    X = np.exp(np.random.default_rng(0).normal(1, 0.3, size=(60, 1)))
    X = X[X[:, 0] < 3.5]  # the data lie in the valid set; some of their neighbours do not
    seen = []

    def sim(Y):
        seen.append(Y.copy())
        return threshold_sim(Y)

    smoothed_estimate(sim, X, draws=8, rel_error=None, valid=lambda Y: Y[:, 0] < 3.5, empirical=False)
    assert all(np.all(Y[:, 0] < 3.5) for Y in seen)


def test_built_in_rollout_per_point_oracle_on_the_cut_in():
    # the Assessor's simulator point by point: r_i(h) of data point i from its own neighbours run one at a time
    import envs
    from scenario_risk.assessor import Assessor
    from scenario_risk.data import bundled

    X = bundled()[["ego_speed", "cutin_speed", "lateral_speed", "distance"]].to_numpy()[:25]
    a = Assessor()
    e = smoothed_estimate(a.simulate, X, draws=4, rel_error=None, seed=5, valid=a.valid)
    U = np.log(X)
    _, scale, _ = smoothing_coordinates(X)
    Z = np.random.default_rng(5).standard_normal((25, 4, 4))
    w1, w2 = extrapolation_weights((0.15, 0.30))
    for i in range(25):
        hits = [[bool(envs.rollout(np.exp(U[i] + h * scale * Z[i, j])[None, :])["collision"][0]) for j in range(4)]
                for h in (0.15, 0.30)]
        assert e.per_point[i] == pytest.approx(np.mean([w1 * x + w2 * y for x, y in zip(*hits)]), abs=1e-15)
    assert e.empirical.collisions == int(envs.rollout(X)["collision"].sum())


def test_empirical_interval_and_disagreement():
    e = Empirical(3, 1000)
    assert e.probability == 0.003 and e.ci == sampling.clopper_pearson(3, 1000)
    assert disagreement((0.0005, 0.002), e) is None
    msg = disagreement((0.02, 0.05), e)
    assert msg is not None and "above" in msg and "3 of 1000" in msg
    with pytest.raises(ValueError):
        Empirical(5, 3)


def test_one_wild_event_moves_the_answer_by_less_than_its_interval():
    # a speed drop of 600 m/s (real data has such events: a tracking error) added to the bundled lead-braking data
    from scenario_risk.assessor import Assessor
    from scenario_risk.data import bundled

    X = bundled(scenario="lead-braking")[["ego_speed", "gap", "deceleration", "speed_drop"]].to_numpy()
    a = Assessor(scenario="lead-braking", driver="fsm")
    clean = smoothed_estimate(a.simulate, X, valid=a.valid, seed=0)
    wild = np.vstack([X, [[25.0, 30.0, 2.0, 600.0]]])
    dirty = smoothed_estimate(a.simulate, wild, valid=a.valid, seed=0)
    half = (clean.ci[1] - clean.ci[0]) / 2
    assert abs(dirty.probability - clean.probability) < 0.25 * half
    assert dirty.ci[0] < clean.probability < dirty.ci[1]
