"""Issue #23's small items: bootstrap refits as clones (against the old refit functions, bit for bit), event words
from the scenario's spec, no private cross-module imports in the Assessor's and compare's modules."""

from __future__ import annotations

import argparse
import ast
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from scenario_risk import KDE, Assessor
from scenario_risk.bootstrap import refitter
from scenario_risk.density import clone

ROOT = Path(__file__).resolve().parents[1]


def _sim(X: np.ndarray) -> pd.DataFrame:
    return pd.DataFrame({"collision": X[:, 0] > 1.6, "min_ttc": np.maximum(1.6 - X[:, 0], 0.0)})


@pytest.fixture(scope="module")
def data() -> np.ndarray:
    return np.random.default_rng(5).standard_normal((300, 2))


def _boot(density, data, refit, method: str) -> tuple[float, np.ndarray]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        e = Assessor(simulator=_sim, crude_limit=10**6 if method == "auto" else 0).estimate(
            density, method=method, n_mc=2000, n_critical=50, n_is=2000, seed=7, n_bootstrap=4, data=data,
            refit=refit)
    return e.probability, e.bootstrap


@pytest.mark.parametrize("method", ["auto", "adaptive"])
def test_default_refit_is_the_densitys_clone_bit_for_bit(data, method):
    # oracle: the refit functions callers wrote before (a lambda fitting a fresh KDE of the same hyper-parameters)
    for kde, old in ((KDE().fit(data), lambda X: KDE().fit(X)),
                     (KDE(bandwidth=0.35).fit(data), lambda X: KDE(bandwidth=0.35).fit(X))):
        p_old, b_old = _boot(kde, data, old, method)
        p_new, b_new = _boot(kde, data, None, method)
        assert p_new == p_old
        np.testing.assert_array_equal(b_new, b_old)


@pytest.mark.parametrize("method", ["auto", "adaptive"])
def test_an_estimator_as_refit_is_cloned_as_assess_did_with_a_lambda(data, method):
    # assess's KDE refits (full-data bandwidth kept): the old lambda against the unfitted estimator it passes now
    from scenario_risk.bootstrap import assess_refit

    kde = KDE().fit(data)
    old = lambda X: clone(kde).set_params(bandwidth=kde.loo_bandwidth_).fit(X)  # noqa: E731
    template = assess_refit(kde, 7)
    assert isinstance(template, KDE) and not hasattr(template, "bandwidth_")
    assert template.bandwidth == kde.loo_bandwidth_
    p_old, b_old = _boot(kde, data, old, method)
    p_new, b_new = _boot(kde, data, template, method)
    assert p_new == p_old
    np.testing.assert_array_equal(b_new, b_old)


def test_a_users_refit_function_wins_and_a_density_without_params_needs_one(data):
    kde = KDE().fit(data)

    class Plain:  # the protocol only: log_prob and sample, no get_params
        def log_prob(self, X):
            return kde.log_prob(X)

        def sample(self, n, rng):
            return kde.sample(n, rng)

    same = refitter(lambda X: kde, Plain())
    assert same(data[:10]) is kde  # called as is, not cloned
    with pytest.raises(ValueError, match="refit="):
        refitter(None, Plain())
    with pytest.raises(ValueError, match="refit"):
        refitter(3, kde)
    # the estimate with the user's refit returning the density itself: every bootstrap value is P (all valid)
    p, b = _boot(kde, data, lambda X: kde, "adaptive")
    np.testing.assert_allclose(b, p, rtol=1e-12)
    with pytest.raises(ValueError, match="refit"):
        Assessor(simulator=_sim).estimate(Plain(), n_bootstrap=2, data=data)


def test_assess_says_each_event_as_its_scenario_spec_does():
    from envs.scenarios import SCENARIOS
    from scenario_risk.commands.assess import _per_event

    for name, spec in SCENARIOS.items():
        assert _per_event(argparse.Namespace(scenario=name, lateral_speed=None)) == spec.event
    fixed = _per_event(argparse.Namespace(scenario="cut-in", lateral_speed=1.25))
    assert fixed == "cut-in at the fixed lateral speed 1.25 m/s"


def _own_cut_in_module(rel: str) -> bool:
    """The cut-in's own modules: envs/cut_in.py, envs/scenarios/cut_in.py, or its folder envs/scenarios/cut_in/."""
    return rel in ("envs/cut_in.py", "envs/scenarios/cut_in.py") or rel.startswith("envs/scenarios/cut_in/")


def test_no_cut_in_branch_outside_the_cut_ins_own_modules():
    pattern = re.compile(r"""[!=]= *["']cut-in["']""")
    files = [p for base in ("scenario_risk", "envs") for p in sorted((ROOT / base).rglob("*.py"))
             if "__pycache__" not in p.parts and not _own_cut_in_module(p.relative_to(ROOT).as_posix())]
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in files
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert hits == []


ASSESSOR_AND_COMPARE = ("compare_data.py", "compare.py", "planning.py", "policy.py", "commands/assess.py",
                        "commands/compare.py", "commands/common.py", "assessor.py", "bootstrap.py", "options.py",
                        "result.py", "simulators.py")


@pytest.mark.parametrize("name", ASSESSOR_AND_COMPARE)
def test_no_private_name_imported_from_another_module(name):
    tree = ast.parse((ROOT / "scenario_risk" / name).read_text())
    private = [(n.module, a.name) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module
               and n.module.split(".")[0] in ("scenario_risk", "envs")
               for a in n.names if a.name.startswith("_") and not a.name.startswith("__")]
    assert private == []
