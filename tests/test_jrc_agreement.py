"""Agreement with the JRC reference code (ec-jrc/JRC-FSM), run in the test from a local git snapshot.

The JRC code (EUPL-1.2) is not part of this project and is not shipped: set JRC_FSM to a git snapshot or checkout
of it to run this test; without it the test is skipped. scripts/compare_jrc.py is the full comparison
(docs/benchmarks/compare_jrc.txt).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import envs
from scenario_risk.validation import jrc as compare_jrc

JRC_PATH = os.environ.get("JRC_FSM", "")
pytestmark = pytest.mark.skipif(not (JRC_PATH and Path(JRC_PATH).exists()),
                                reason="the JRC reference code is not shipped (EUPL): set JRC_FSM to a snapshot of it")


@pytest.fixture(scope="module")
def jrc():
    return compare_jrc.JRC(compare_jrc.load_jrc(JRC_PATH))


@pytest.mark.parametrize("scenario", ["cut-in", "cut-out", "lead-braking"])
@pytest.mark.parametrize("model", list(compare_jrc.OUR_DRIVERS))
def test_same_collision_outcome_as_the_jrc_code_or_a_known_difference(jrc, scenario, model):
    cases = compare_jrc.draw_cases(scenario, 30, np.random.default_rng([7, len(scenario), len(model)]))
    ref, _ = compare_jrc.run_jrc(scenario, jrc, model, cases)
    X = compare_jrc.ours_params(scenario, jrc, model, cases)
    ours = envs.rollout(X, scenario=scenario, controller=compare_jrc.OUR_DRIVERS[model])["collision"]
    labels = [compare_jrc.classify(scenario, jrc, model, cases[i], ours[i]) for i in np.flatnonzero(ours != ref)]
    assert "unexplained" not in labels
    assert (ours == ref).mean() >= (0.9 if scenario == "cut-in" else 0.96)
    if scenario != "cut-in":
        assert set(labels) <= {"knife-edge"}


def test_the_harness_drives_the_jrc_models_as_its_own_loops_do(jrc, capsys):
    compare_jrc.check_harness(jrc)
    out = capsys.readouterr().out
    assert out.count(", 0 differ") == 3, out
