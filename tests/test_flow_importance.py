"""The flow as importance density (Adaptive(proposal="flow")): its weights against exact probabilities and
normalisation, the option's validation, and the default left as it was."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pandas as pd
import pytest
from helpers.scripts import load_script

from scenario_risk.assessor import Adaptive, Assessor, RiskWarning
from scenario_risk.density import KDE, NormalizingFlow
from scenario_risk.importance import (Mixture, defensive_mixture, default_importance_density, flow_fits,
                                      flow_proposal)
from scenario_risk.validation.analytic import Gaussian, Problem, gaussian_exposure


def quiet_estimate(problem: Problem, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RiskWarning)
        return Assessor(simulator=problem).estimate(problem.density, **kw)


def flow_components(q) -> list:
    return [c for c in getattr(q, "components", [q]) if isinstance(c, NormalizingFlow)]


def test_the_proposal_option_is_validated():
    assert Adaptive().proposal == "kde"
    with pytest.raises(ValueError, match="proposal") as info:
        Adaptive(proposal="nf")
    assert "'kde', 'flow'" in str(info.value) and "'nf'" in str(info.value)


def test_a_flow_proposal_needs_enough_runs():
    assert flow_fits(200, 20) and flow_fits(50, 4) and not flow_fits(49, 4) and not flow_fits(99, 20)
    # too few critical runs: the KDE keeps its share (no flow is fitted)
    X = gaussian_exposure(4).sample(30, 0)
    q = defensive_mixture(gaussian_exposure(4), X, Adaptive(), default_importance_density, built_in=False,
                          final=True, main=lambda Y: pytest.fail("a flow fitted on 30 runs"))
    assert not flow_components(q) and isinstance(q.components[0], KDE)


# d = 20 (its kernels compile once) with 40 000 IS runs: since the loop trainer fits every flow above d = 4 (session
# 12), the default 10 000 give heavy-tailed weights here (Pareto k-hat 0.77-1.11 on seeds 3-6, measured in session 13;
# the interval held the truth on all four), an answer rightly not vouched for; with 40 000, k-hat 0.50-0.55 on seeds
# 3-5
@pytest.mark.parametrize("d, n_is", [(4, 10_000), pytest.param(20, 40_000, marks=pytest.mark.slow)])
def test_flow_proposal_estimate_holds_the_exact_probability(d, n_is):
    # the oracle: the Gaussian corner's closed-form P; the flow takes the final density's KDE share
    problem = Problem("corner", 1e-3, gaussian_exposure(d))
    est = quiet_estimate(problem, method="adaptive", seed=3, n_is=n_is, options=Adaptive(proposal="flow"))
    q = est.importance_density
    assert len(flow_components(q)) == 1 and flow_components(q)[0].d_ == d
    assert est.reliable and est.ci[0] <= 1e-3 <= est.ci[1], (est.probability, est.ci)
    assert 0 < est.std_error < 0.1e-3
    # the reported runs carry that density's log q
    is_runs = est.runs[est.runs["stage"] == "is"]
    X = is_runs[[f"x{k}" for k in range(d)]].to_numpy()
    np.testing.assert_allclose(q.log_prob(X), is_runs["log_q"], rtol=0, atol=1e-9)


def test_flow_proposal_estimate_at_1e4_to_a_target():
    problem = Problem("corner", 1e-4, gaussian_exposure(4))
    est = quiet_estimate(problem, seed=5, rel_error=0.1, options=Adaptive(proposal="flow"))
    assert est.estimator == "importance sampling" and est.target_met and est.reliable
    assert est.ci[0] <= 1e-4 <= est.ci[1], (est.probability, est.ci)
    assert est.n_simulations < 30_000  # crude MC needs about 3.8e6 for +-10 %


def _final_mixture(d: int, final: bool, seed: int = 0):
    """The defensive mixture with a flow proposal on 300 draws of p restricted to a corner of p."""
    p = Gaussian(np.zeros(d), np.ones(d))
    Z = p.sample(20_000, seed)
    critical = Z[(Z[:, 0] > 1.0) & (Z[:, 1] > 0.5)][:300]
    q = defensive_mixture(p, critical, Adaptive(), default_importance_density, built_in=False, final=final,
                          main=lambda X, reference=None: flow_proposal(X, seed=seed))
    assert isinstance(q, Mixture) and len(flow_components(q)) == 1
    return p, q


def test_the_mixture_with_a_flow_integrates_to_one():
    # quadrature over a box that holds all but ~1e-9 of every (Gaussian) component: flow, KDE, wide KDE, p
    _, q = _final_mixture(2, final=False)
    u = np.linspace(-9.0, 11.0, 801)
    du = u[1] - u[0]
    G = np.stack(np.meshgrid(u, u, indexing="ij"), axis=-1).reshape(-1, 2)
    assert math.isclose(float(np.exp(q.log_prob(G)).sum() * du * du), 1.0, abs_tol=2e-3)
    flow = flow_components(q)[0]
    assert math.isclose(float(np.exp(flow.log_prob(G)).sum() * du * du), 1.0, abs_tol=2e-3)


@pytest.mark.parametrize("d", [2, 4])
def test_the_final_mixture_weights_have_mean_one(d):
    # E_q[p / q] = 1 for normalised p and q (the p share bounds the weights by 1 / p_share = 20): the final
    # density, with its product Cauchy kernels, whose mass no box holds
    p, q = _final_mixture(d, final=True, seed=1)
    X = q.sample(40_000, np.random.default_rng(2))
    w = np.exp(p.log_prob(X) - q.log_prob(X))
    assert w.max() <= 1 / Adaptive().p_share + 1e-9
    assert abs(w.mean() - 1.0) < 4 * w.std() / math.sqrt(len(w)), (w.mean(), w.std())


def test_the_default_proposal_fits_no_flow():
    problem = Problem("corner", 1e-3)
    est = quiet_estimate(problem, method="adaptive", seed=1)
    assert not flow_components(est.importance_density)


# --- the command line: assess --proposal kde|flow -------------------------------------------------------------


def _assess(argv, capsys):
    from scenario_risk.cli import main

    try:
        rc = main(["assess", *argv])
    except SystemExit as exc:  # argparse errors
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("proposal", ["flow", "gaussian"])
def test_assess_takes_the_proposal(proposal, capsys):
    # the cut-in's own adaptive importance sampling, the flow in the built-in scenario's edge coordinates; the
    # summary names the proposal
    small = ["--density", "kde", "--method", "adaptive", "--n-mc", "2000", "--n-critical", "60", "--n-is", "2000",
             "--bootstrap", "0", "--no-empirical", "--quiet", "--json"]
    rc, out, err = _assess([*small, "--proposal", proposal], capsys)
    assert rc == 0, err
    summary = json.loads(out)
    assert summary["proposal"] == proposal and summary["probability"] > 0
    assert summary["ci_low"] <= summary["probability"] <= summary["ci_high"]


@pytest.mark.parametrize("argv, words", [
    (["--proposal", "flow"], ["--proposal", "--density kde"]),          # the smoothed default has no proposal
    (["--density", "kde", "--proposal", "nf"], ["--proposal", "'nf'"]),  # argparse: the choices
])
def test_assess_refuses_a_bad_proposal(argv, words, capsys):
    rc, out, err = _assess([*argv, "--quiet"], capsys)
    assert rc == 2 and out == "" and "Traceback" not in err
    assert all(w in err for w in words), err


# --- the validation script (scripts/validate/validate_flow_is.py): the corner and a scenario's stored truth ---------


def test_the_validation_script_runs_a_scenario_against_its_stored_truth(tmp_path, capsys):
    # a corner and lead braking (d = 4) under its world, the KDE proposal, one seed: the scenario row's truth is the
    # world's stored P, its options the Assessor's for a built-in scenario (as `assess --proposal` runs it; the
    # script ran Adaptive() there until session 12), the corner's Adaptive(); a rerun on the same CSV runs nothing
    from scenario_risk.data import world

    script, csv = load_script("validate/validate_flow_is.py"), tmp_path / "runs.csv"
    argv = ["--seeds", "1", "--first-seed", "0", "--corners", "4:1e-3", "--scenario", "lead-braking",
            "--proposal", "kde", "--csv", str(csv)]
    assert script.main(argv) == 0
    runs = script.read_runs(str(csv))
    assert sorted(runs["problem"]) == ["corner", "lead-braking"] and runs["d"].tolist() == [4, 4]
    row = runs.set_index("problem").loc["lead-braking"]
    assert row["P"] == world("lead-braking").true_probability_of("cc_human") and row["driver"] == "cc_human"
    assert row["P_std_error"] > 0 and row["ci_low"] < row["estimate"] < row["ci_high"]
    out = capsys.readouterr().out
    assert row["options"] == "SCENARIO_ADAPTIVE" and runs.set_index("problem").loc["corner", "options"] == "Adaptive()"
    assert "| lead-braking (cc_human) | 4 | kde | SCENARIO_ADAPTIVE |" in out
    assert "| corner | 4 | kde | Adaptive() | 1e-03 |" in out
    assert script.main(argv) == 0 and len(script.read_runs(str(csv))) == 2
    assert script.main([*argv, "--user-options"]) == 0
    assert sorted(script.read_runs(str(csv))["options"]) == ["Adaptive()", "Adaptive()", "SCENARIO_ADAPTIVE"]


def test_the_validation_script_reads_runs_from_before_the_scenario_mode(tmp_path, capsys):
    # a CSV without the 'problem' and 'options' columns (the corner's runs before --scenario) is summarised as the
    # corner's, run with Adaptive()
    script, csv = load_script("validate/validate_flow_is.py"), tmp_path / "old.csv"
    cols = dict(d=4, proposal="kde", P=1e-3, estimate=[1.0e-3, 1.1e-3], std_error=5e-5, covered=True, reliable=True,
                target_met=True, target=0.1, rel_half_width=0.09, n_simulations=15_000, n_final=1000,
                max_simulations=10**7, seconds=1.0, seed=[0, 1])
    pd.DataFrame(cols).to_csv(csv, index=False)
    assert script.main(["--summarise", str(csv)]) == 0
    out = capsys.readouterr().out
    assert "| corner | 4 | kde | Adaptive() | 1e-03 | 2 |" in out
    assert math.isclose(script.summarise(script.read_runs(str(csv)))["mean/truth"].iloc[0], 1.05)


# ---------------------------------------------------------------------------------------------------------------
# Adaptive(proposal="gaussian"): the shrunk Gaussian of every stage


def test_the_gaussian_density_is_scipy_s_multivariate_normal():
    from scipy import stats

    from scenario_risk.importance import Gaussian as FullGaussian

    rng = np.random.default_rng(0)
    A = rng.standard_normal((5, 5))
    cov, mean = A @ A.T + 0.5 * np.eye(5), rng.standard_normal(5)
    g = FullGaussian(mean, cov)
    X = rng.standard_normal((50, 5)) * 2
    np.testing.assert_allclose(g.log_prob(X), stats.multivariate_normal(mean, cov).logpdf(X), rtol=1e-12)
    Y = g.sample(200_000, 1)
    np.testing.assert_allclose(np.cov(Y.T), cov, atol=0.05 * np.abs(cov).max())
    with pytest.raises(ValueError, match="positive definite"):
        FullGaussian(np.zeros(2), np.array([[1.0, 2.0], [2.0, 1.0]]))


def test_the_gaussian_proposal_shrinks_toward_the_exposure_s_covariance():
    from scenario_risk.importance import GAUSSIAN_SHRINK, gaussian_proposal

    rng = np.random.default_rng(1)
    X, R = rng.standard_normal((40, 3)) * [1.0, 0.2, 3.0], rng.standard_normal((5000, 3)) * [2.0, 2.0, 2.0]
    q = gaussian_proposal(X, R)
    expected = (1 - GAUSSIAN_SHRINK) * np.cov(X.T) + GAUSSIAN_SHRINK * np.cov(R.T)
    np.testing.assert_allclose(q.chol @ q.chol.T, expected, rtol=1e-12)
    np.testing.assert_allclose(q.mean, X.mean(0), rtol=1e-12)
    np.testing.assert_allclose(gaussian_proposal(X, None).chol @ gaussian_proposal(X, None).chol.T, np.cov(X.T),
                               rtol=1e-12)


def test_effective_size_is_kish_s():
    from scenario_risk.importance import effective_size

    assert effective_size(np.zeros(10)) == pytest.approx(10)
    w = np.array([1.0, 1.0, 2.0, 4.0])
    assert effective_size(np.log(w)) == pytest.approx(w.sum() ** 2 / (w**2).sum())
    assert effective_size(np.array([])) == 0.0 and effective_size(np.array([-np.inf, -np.inf])) == 0.0


@pytest.mark.parametrize("d, p", [(4, 1e-3), (20, 1e-4)])
def test_gaussian_proposal_holds_the_exact_probability_with_far_fewer_runs(d, p):
    # the oracle: the Gaussian corner's closed-form P; crude MC's runs for the same +-10 %: crude_runs_for
    from scenario_risk.importance import Gaussian as FullGaussian
    from scenario_risk.validation.analytic import crude_runs_for

    problem = Problem("corner", p, gaussian_exposure(d))
    est = quiet_estimate(problem, seed=4, rel_error=0.1, options=Adaptive(proposal="gaussian"))
    assert est.estimator == "importance sampling" and est.target_met and est.reliable
    assert est.ci[0] <= p <= est.ci[1], (est.probability, est.ci)
    assert isinstance(est.importance_density.components[0], FullGaussian)
    # crude MC for a 95 % half-width of 10 %: (1 - P) / (P (0.1 / 1.96)^2) runs
    assert est.n_simulations < crude_runs_for(p, 0.1 / 1.96) / (10 if d == 4 else 50), est.n_simulations
