"""The Assessor against analytic failure probabilities (4-D Gaussians), its contract, and the cut-in simulators."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from scenario_risk import Assessor, RiskEstimate
from scenario_risk.assessor import Adaptive, ImportanceSampling, RiskWarning

from scenario_risk.validation import analytic as validation
Problem, DENSITY = validation.Problem, validation.DENSITY


def quiet_estimate(assessor, density, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RiskWarning)
        return assessor.estimate(density, **kw)


# --- configuration --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"n_mc": 0}, "n_mc"),
        ({"n_is": -5}, "n_is"),
        ({"n_critical": 300, "n_mc": 200}, "must not exceed"),
        ({"n_critical": 1}, "at least 2"),
        ({"n_mc": 10.5}, "n_mc"),
    ],
)
def test_budget_is_validated(kw, match):
    with pytest.raises(ValueError, match=match):
        ImportanceSampling(**kw)


def test_adaptive_options_are_validated():
    with pytest.raises(ValueError, match="shares"):
        Adaptive(kde_share=0.5, wide_share=0.1, p_share=0.1)
    with pytest.raises(ValueError, match="stage_fraction"):
        Adaptive(stage_fraction=0.2, max_stages=5)


def test_unknown_method_is_refused():
    with pytest.raises(ValueError, match="unknown method"):
        Assessor(simulator=Problem("linear", 1e-3)).estimate(DENSITY, method="magic")


# --- analytic validation (quick; the full sweep is the slow test and scripts/validate/validate_estimators.py) -----------


@pytest.mark.parametrize("method", ["paper", "adaptive"])
@pytest.mark.parametrize("shape", ["linear", "corner"])
def test_estimate_near_1e3_agrees_with_truth(method, shape):
    problem = Problem(shape, 1e-3)
    ests = [quiet_estimate(Assessor(simulator=problem), DENSITY, method=method, seed=s) for s in range(4)]
    for e in ests:
        assert abs(e.probability - 1e-3) < 3.5 * e.std_error, (e.probability, e.std_error)
        assert e.reliable and 0 < e.std_error < 0.2e-3
    assert np.mean([e.ci[0] <= 1e-3 <= e.ci[1] for e in ests]) >= 0.75


@pytest.mark.parametrize("shape", ["linear", "corner"])
def test_adaptive_reaches_1e6(shape):
    problem = Problem(shape, 1e-6)
    e = quiet_estimate(Assessor(simulator=problem), DENSITY, method="adaptive", seed=11)
    assert abs(e.probability - 1e-6) < 4 * e.std_error and e.std_error < 0.2e-6
    assert e.collisions_mc == 0 and e.collisions_is > 1000
    assert e.n_simulations == 20_000 == e.n_mc + e.n_is  # the same budget as the paper's procedure
    # the default (auto) on a user simulator (taken as expensive: no crude answer) keeps simulating the final
    # stage until the 95 % half-width is at most 5 % of P
    a = quiet_estimate(Assessor(simulator=problem), DENSITY, seed=11)
    assert a.estimator == "importance sampling" and a.target_met and a.rel_half_width <= 0.05
    assert abs(a.probability - 1e-6) < 4 * a.std_error and a.n_simulations > 20_000


@pytest.mark.parametrize("method", ["paper", "adaptive"])
def test_the_estimate_carries_its_importance_density(method):
    # true_error raises unless the returned density gives the IS runs' log q; on the linear region at 1e-3 the
    # reported relative error is close to the true one of that density (from 2e5 more draws)
    row = validation.true_error(Problem("linear", 1e-3), method, seed=1, n_draws=200_000)
    assert 0.5 < row["reported rel. SE"] / row["true rel. SE"] < 2.0


def test_student_exposure_problem_has_its_stated_probability():
    problem = Problem("corner", 1e-3, validation.EXPOSURES["student"])
    hits = problem(problem.density.sample(2_000_000, 3))["collision"].to_numpy()
    assert abs(hits.mean() - 1e-3) < 4 * math.sqrt(1e-3 / 2_000_000)
    with pytest.raises(ValueError, match="Gaussian"):
        Problem("linear", 1e-3, validation.EXPOSURES["student"])


def test_student_wide_kernels_on_a_heavy_tailed_exposure():
    problem = Problem("corner", 1e-5, validation.EXPOSURES["student"])
    est = quiet_estimate(Assessor(simulator=problem), problem.density, seed=4,
                         options=Adaptive(wide_kernel="student"))
    assert abs(est.probability - 1e-5) < 3 * est.std_error
    with pytest.raises(ValueError, match="wide_kernel"):
        Adaptive(wide_kernel="cauchy")
    with pytest.raises(ValueError, match="KDE"):
        quiet_estimate(Assessor(simulator=problem, importance_density=lambda X, **kw: DENSITY), problem.density,
                       options=Adaptive(wide_kernel="student"))


def test_paper_at_1e6_is_flagged():
    e = quiet_estimate(Assessor(simulator=Problem("linear", 1e-6)), DENSITY, method="paper", seed=0)
    assert not e.reliable and e.warnings


def test_truncated_density_uses_the_acceptance_correction():
    # valid set z_1 > -0.5 (31 % of p rejected); truth = P(failure and valid) / P(valid), by the bivariate normal
    problem = Problem("linear", 1e-3)
    valid = lambda X: (X[:, 0] - DENSITY.mean[0]) / DENSITY.scale[0] > -0.5
    joint = stats.multivariate_normal(mean=[0, 0], cov=[[1, 0.5], [0.5, 1]]).cdf([-problem.t, 0.5])
    truth = joint / stats.norm.cdf(0.5)
    for method in ("paper", "adaptive"):
        e = quiet_estimate(Assessor(simulator=problem, valid=valid), DENSITY, method=method, seed=2)
        assert e.tries_mc > e.n_mc
        assert abs(e.probability - truth) < 3.5 * e.std_error, (method, e.probability / truth)


# --- contract -------------------------------------------------------------------------------------------------


def test_zero_collisions_give_zero_with_an_upper_bound_and_a_warning():
    never = lambda X: pd.DataFrame({"collision": np.zeros(len(X), bool), "min_ttc": np.abs(X[:, 0]) + 1.0})
    for method in ("paper", "adaptive"):
        with pytest.warns(RiskWarning, match="no collision"):
            e = Assessor(simulator=never).estimate(DENSITY, method=method, n_mc=1000, n_critical=50, n_is=1000)
        assert e.probability == 0.0 and e.std_error == 0.0 and not e.reliable
        assert e.ci == pytest.approx((0.0, 1 - 0.05 ** (1 / 1000)))
        assert not any(isinstance(v, float) and math.isnan(v) for v in e.to_dict().values())


def test_collisions_with_zero_weight_give_the_crude_upper_bound_not_an_empty_interval():
    # Oracle: a collision drawn where p/q is below float precision (weight exp(log p - log q) = 0 in float64) adds
    # nothing to the IS sum; the estimate is then 0 and the only bound the runs give is the crude MC's exact one,
    # as with no collision at all (not [0, 0]).
    from scenario_risk.density import KDE
    from scenario_risk.sampling import zero_hits_upper

    rng = np.random.default_rng(10)  # 20 cut-ins around a harmless one: the crude MC sees no collision, the
    X = np.array([25.0, 35.0, 0.5, 60.0]) + rng.normal(0.0, [0.5, 0.5, 0.05, 0.5], (20, 4))  # wide IS one
    with pytest.warns(RiskWarning, match="importance weight 0"):
        e = Assessor().estimate(KDE().fit(X), seed=0)
    is_runs = e.runs[e.runs["stage"] == "is"]
    assert e.collisions_mc == 0 and e.collisions_is >= 1
    assert (is_runs.loc[is_runs["collision"], "weight"] == 0.0).all()
    assert e.probability == 0.0 and e.std_error == 0.0 and not e.reliable
    assert e.ci == (0.0, zero_hits_upper(e.crude.n)) and e.ci[1] > 0


def test_same_seed_same_estimate_other_seed_other():
    a = Assessor(simulator=Problem("corner", 1e-4))
    e1, e2, e3 = (quiet_estimate(a, DENSITY, n_mc=2000, n_critical=50, n_is=2000, seed=s) for s in (3, 3, 4))
    assert e1.probability == e2.probability and e1.runs.equals(e2.runs)
    assert e1.probability != e3.probability


def test_result_fields_and_runs():
    problem = Problem("linear", 1e-4)
    e = quiet_estimate(Assessor(simulator=problem), DENSITY, method="adaptive", n_mc=2000, n_critical=100,
                       n_is=3000, seed=0)
    assert isinstance(e, RiskEstimate)
    assert e.ci == (e.ci_low, e.ci_high) and e.ci_low <= e.probability <= e.ci_high
    runs = e.runs
    assert len(runs) == e.n_simulations == 5000
    assert set(runs["stage"]) >= {"mc", "is"}
    assert {"x0", "x3", "collision", "min_ttc", "impact_speed", "log_p", "log_q", "weight", "critical"} <= set(runs)
    assert runs["critical"].sum() == 100
    is_ = runs[runs["stage"] == "is"]
    # the estimate is the mean of the recorded weighted outcomes
    assert e.probability == pytest.approx((is_["weight"] * is_["collision"]).sum() / len(is_), rel=1e-9)
    d = e.to_dict()
    assert {"probability", "std_error", "ci_low", "ci_high", "n_mc", "n_is", "pareto_k", "ess"} <= set(d)
    assert "P(collision)" in e.summary()


def test_bootstrap_reweights_the_same_runs():
    from scenario_risk.density.kde import KDE

    data = DENSITY.sample(400, 0)
    p = KDE().fit(data)
    problem = Problem("linear", 1e-3)
    e = quiet_estimate(Assessor(simulator=problem), p, n_mc=2000, n_critical=100, n_is=2000, seed=1,
                       n_bootstrap=5, data=data, refit=lambda X: KDE().fit(X))
    assert e.bootstrap.shape == (5,) and np.all(e.bootstrap > 0)
    assert e.bootstrap_std > 0 and e.to_dict()["bootstrap"]["n"] == 5
    # with the same density the re-weighting gives the estimate back
    e0 = quiet_estimate(Assessor(simulator=problem), p, n_mc=2000, n_critical=100, n_is=2000, seed=1,
                        n_bootstrap=1, data=data, refit=lambda X: p)
    assert e0.bootstrap[0] == pytest.approx(e0.probability, rel=0.05)  # only Z_p is re-estimated
    with pytest.raises(ValueError, match="refit"):
        Assessor(simulator=problem).estimate(p, n_bootstrap=2)


def test_any_density_object_and_simulator_dict():
    class Custom:
        def log_prob(self, X):
            return stats.norm.logpdf(X).sum(axis=1)

        def sample(self, n, rng):
            return np.random.default_rng(rng).standard_normal((n, 2))

    sim = lambda X: {"collision": X[:, 0] > 2.0, "min_ttc": np.maximum(2.0 - X[:, 0], 0.0)}
    e = quiet_estimate(Assessor(simulator=sim), Custom(), n_mc=2000, n_critical=100, n_is=2000, seed=0)
    assert abs(e.probability - stats.norm.sf(2.0)) < 4 * e.std_error


def test_bad_simulator_output_is_refused():
    with pytest.raises(ValueError, match="collision and min_ttc"):
        Assessor(simulator=lambda X: {"collision": X[:, 0] > 0}).simulate(np.zeros((3, 4)))


# --- the cut-in ------------------------------------------------------------------------------------------------


def test_default_assessor_simulates_the_cut_in_with_the_fsm(rng):
    import envs
    from conftest import random_cutins

    X = random_cutins(rng, 300)
    df = Assessor(batch_size=128).simulate(X)
    ref = envs.rollout(X, controller="fsm")
    assert list(df.columns) == ["collision", "min_ttc", "impact_speed"] and len(df) == 300
    np.testing.assert_array_equal(df["collision"].to_numpy(), ref["collision"])
    np.testing.assert_allclose(df["min_ttc"].to_numpy(), ref["min_ttc"])


def test_policy_through_the_vector_env_matches_the_fused_rollout(rng):
    from conftest import random_cutins
    from envs.fsm import FSM

    X = random_cutins(rng, 200)
    a = Assessor(policy=FSM()).simulate(X)
    b = Assessor().simulate(X)
    np.testing.assert_array_equal(a["collision"].to_numpy(), b["collision"].to_numpy())
    np.testing.assert_allclose(a["min_ttc"].to_numpy(), b["min_ttc"].to_numpy(), rtol=1e-9)


def test_cut_in_default_valid_set_rejects_invalid_draws():
    class Wide:  # half of its draws have a negative lateral speed
        def log_prob(self, X):
            return stats.norm.logpdf(X, [25, 22, 0.0, 20], [3, 3, 1, 5]).sum(axis=1)

        def sample(self, n, rng):
            return np.random.default_rng(rng).normal([25, 22, 0.0, 20], [3, 3, 1, 5], size=(n, 4))

    e = quiet_estimate(Assessor(), Wide(), method="adaptive", n_mc=1000, n_critical=50, n_is=1000, seed=0)
    assert e.tries_mc == pytest.approx(2000, rel=0.1)
    assert list(e.runs.columns[1:5]) == ["ego_speed", "cutin_speed", "lateral_speed", "distance"]
    assert (e.runs["lateral_speed"] > 0).all()


# --- slow: the coverage sweep -----------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("shape", ["linear", "corner"])
@pytest.mark.parametrize("p", [1e-3, 1e-4, 1e-5, 1e-6])
def test_adaptive_coverage_over_100_seeds(shape, p):
    problem = Problem(shape, p)
    runs = pd.DataFrame([validation.run_one(problem, "adaptive", s) for s in range(100)])
    coverage = runs["covered"].mean()
    sem = runs["estimate"].std(ddof=1) / 10
    assert 0.90 <= coverage <= 0.99, coverage
    assert abs(runs["estimate"].mean() - p) < 3 * sem


# --- method="auto": crude MC where affordable, a precision target, the bootstrap ----------------------------


def test_auto_answers_with_a_fresh_exact_crude_mc_when_affordable():
    from scenario_risk.sampling import clopper_pearson

    problem = Problem("linear", 1e-2)
    e = quiet_estimate(Assessor(simulator=problem, crude_limit=10**6), DENSITY, seed=3)
    assert e.estimator == "crude MC" and e.target_met and e.rel_half_width <= 0.05
    final = e.runs[e.runs["final"]]
    k = int(final["collision"].sum())
    assert len(final) == e.n_final == e.n_mc - 10_000 and k == e.collisions_final
    assert e.ci == clopper_pearson(k, e.n_final)  # exactly the Clopper-Pearson interval of the fresh runs
    assert e.probability == k / e.n_final and abs(e.probability - 1e-2) < 4 * e.std_error
    # a user's simulator is taken to be expensive: no crude answer unless crude_limit says so
    assert quiet_estimate(Assessor(simulator=problem), DENSITY, seed=3).estimator == "importance sampling"


def test_auto_crude_interval_covers_at_its_level():
    # 80 seeds at a loose target (cheap): the exact interval covers the known P in about 95 % of them; fewer than
    # 85 % would happen with probability < 1e-3 for a true 95 % interval
    problem = Problem("linear", 2e-2)
    covered = [e.ci[0] <= 2e-2 <= e.ci[1] for e in (
        quiet_estimate(Assessor(simulator=problem, crude_limit=10**5), DENSITY, seed=s, n_mc=1000, n_critical=20,
                       rel_error=0.25) for s in range(80))]
    assert np.mean(covered) >= 0.85


def test_precision_target_is_met_or_the_cap_says_so():
    problem = Problem("corner", 1e-4)
    e = quiet_estimate(Assessor(simulator=problem), DENSITY, method="adaptive", seed=0, rel_error=0.02)
    assert e.target_met and e.rel_half_width <= 0.02 and e.n_simulations > 20_000
    capped = quiet_estimate(Assessor(simulator=problem), DENSITY, method="adaptive", seed=0, rel_error=0.001,
                            max_simulations=30_000)
    assert capped.target_met is False and capped.n_simulations <= 30_000
    assert "not reached" in capped.summary()


def test_a_pilot_sizes_a_fresh_final_stage_that_alone_makes_the_estimate():
    from scenario_risk import sampling
    from scenario_risk.assessor import FIRST_FINAL_RUNS, PLAN_MARGIN

    problem = Problem("corner", 1e-4)
    e = quiet_estimate(Assessor(simulator=problem), DENSITY, method="adaptive", seed=3, rel_error=0.05)
    names = [s["stage"] for s in e.stages]
    assert names[-2:] == ["pilot", "is"]
    pilot, final = e.runs[e.runs["stage"] == "pilot"], e.runs[e.runs["final"]]
    assert len(pilot) == FIRST_FINAL_RUNS and not pilot["final"].any() and set(final["stage"]) == {"is"}
    # the final stage's size is the pilot's plan (or the plan grown once it missed the target), fixed before its
    # draws: recompute the plan from the pilot's runs alone (to the rounding of the ceiling)
    v = np.where(pilot["collision"], pilot["weight"], 0.0)
    rel_half = sampling.Z95 * v.std() / math.sqrt(len(v)) / v.mean()
    plan = math.ceil(len(v) * (rel_half / 0.05) ** 2 * PLAN_MARGIN)
    assert len(final) == e.n_final and (abs(len(final) - plan) <= 1 or (len(final) > plan and e.target_met))
    # the estimate is the mean of the final stage's weighted outcomes only (no truncation here), bit for bit
    assert e.probability == float(np.where(final["collision"], final["weight"], 0.0).mean())


@pytest.mark.parametrize(
    "kw, needle",
    [({"rel_error": 0}, "rel_error"), ({"rel_error": 1.0}, "rel_error"), ({"rel_error": -0.2}, "rel_error"),
     ({"rel_error": float("nan")}, "rel_error"), ({"rel_error": "5%"}, "rel_error"),
     ({"max_simulations": 500}, "below the crude Monte Carlo stage"),
     ({"method": "adaptive", "max_simulations": 15_000}, "below the budget"),
     ({"max_simulations": 0}, "max_simulations")],
)
def test_bad_precision_arguments(kw, needle):
    with pytest.raises(ValueError, match=needle):
        Assessor(simulator=Problem("linear", 1e-3)).estimate(DENSITY, **kw)
    with pytest.raises(ValueError, match="crude_limit"):
        Assessor(crude_limit=-1)


@pytest.mark.parametrize("method, crude_limit", [("auto", 10**6), ("adaptive", 0)])
def test_bootstrap_with_the_same_density_reproduces_the_estimate(method, crude_limit):
    # oracle: a refit that returns the fitted density itself re-weights the final runs by p / p = 1 (all draws
    # valid: both acceptance rates are 1), so every bootstrap value is the estimate itself
    problem = Problem("linear", 1e-2)
    e = quiet_estimate(Assessor(simulator=problem, crude_limit=crude_limit), DENSITY, method=method, seed=1,
                       n_bootstrap=3, data=np.zeros((10, 4)), refit=lambda X: DENSITY)
    np.testing.assert_allclose(e.bootstrap, e.probability, rtol=1e-12)
    assert e.bootstrap_std == pytest.approx(0.0, abs=1e-12 * e.probability)
    assert e.total_ci == pytest.approx(e.ci) if method == "adaptive" else e.total_ci[0] <= e.ci[0]


def test_crude_runs_needed_reaches_the_target_at_the_planning_bound():
    from scenario_risk.assessor import crude_runs_needed
    from scenario_risk.sampling import Z95, clopper_pearson

    n = crude_runs_needed(40, 10_000, 0.05)
    p_lo = clopper_pearson(40, 10_000, 0.8)[0]
    assert Z95 * math.sqrt(p_lo * (1 - p_lo) / n) == pytest.approx(0.05 * p_lo, rel=1e-3)
    assert crude_runs_needed(0, 10_000, 0.05) > 10**18
