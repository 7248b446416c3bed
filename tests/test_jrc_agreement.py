"""Agreement with the JRC reference code (ec-jrc/JRC-FSM), run in the test from a local git snapshot.

The JRC code (EUPL-1.2) is not part of this project and is not shipped: set JRC_FSM to a git snapshot or checkout
of it to run this test; without it the test is skipped. scripts/validate/compare_jrc.py is the full comparison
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


@pytest.mark.parametrize("model", list(compare_jrc.OUR_DRIVERS))
def test_cut_in_jrc_has_the_jrc_cut_in_outcome(jrc, model):
    """The JRC loop's cut-in as our scenario: the JRC's outcome on every pinned draw, the FSM and RSS included
    (whose disagreements on our cut-in all come from the ramp), on draws where our cut-in differs too."""
    rng = np.random.default_rng([7, 13, len(model)])
    cases = compare_jrc.draw_cases("cut-in-jrc", 60, rng)
    ref, _ = compare_jrc.run_jrc("cut-in-jrc", jrc, model, cases)
    X = compare_jrc.ours_params("cut-in-jrc", jrc, model, cases)
    ours = envs.rollout(X, scenario="cut-in-jrc", controller=compare_jrc.OUR_DRIVERS[model])["collision"]
    assert np.array_equal(ours, ref)
    assert 0 < ref.sum() < len(ref)
    # pinned cases where our cut-in (no ramp) disagrees with the JRC and cut-in-jrc does not
    pinned = {"FSM": [[88.5506, 42.7955, 1.4357, 21.5315], [41.9467, 13.575, 1.4801, 10.6314]],
              "RSS": [[45.451, 34.4367, 1.6769, 3.5521], [108.2471, 51.7362, 1.4183, 30.8396]]}.get(model, [])
    for case in np.array(pinned).reshape(-1, 4):
        ref_case = jrc.cut_in(model, *case)
        X = compare_jrc.ours_params("cut-in", jrc, model, case[None, :])
        driver = compare_jrc.OUR_DRIVERS[model]
        assert envs.rollout(X, scenario="cut-in-jrc", controller=driver)["collision"][0] == ref_case
        assert envs.rollout(X, scenario="cut-in", controller=driver)["collision"][0] != ref_case


def test_mappings_of_a_jrc_case_onto_our_cut_in(jrc):
    """The nominal-start mapping is the comparison's own; the ramp-start mappings are rows of the same cases."""
    cases = compare_jrc.draw_cases("cut-in", 50, np.random.default_rng(3))
    maps = compare_jrc.cut_in_mappings(cases)
    assert np.array_equal(maps["nominal start"], compare_jrc.ours_params("cut-in", jrc, "FSM", cases))
    n = compare_jrc.ramp_steps(cases[:, 2])
    assert np.array_equal(n, [len(np.arange(0, -lat, -0.15)) for lat in cases[:, 2]])
    assert np.all(maps["ramp start, gap"][:, 3] > cases[:, 3])  # the ego is faster: the gap was larger earlier
    assert np.all(maps["ramp start, gap and lane entry"][:, 2] < cases[:, 2])


def test_the_harness_drives_the_jrc_models_as_its_own_loops_do(jrc, capsys):
    compare_jrc.check_harness(jrc)
    out = capsys.readouterr().out
    assert out.count(", 0 differ") == 3, out
