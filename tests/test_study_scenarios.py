"""`scenario-risk study --scenario S --driver D`: the comparison study on the cut-out and lead braking.

Oracles: the world's stored true P and its exact density (scenario_risk.data.world), the public rollout
(envs.rollout with that scenario and driver) for the accurate P, the same driver stepped as a policy, and the
uninterrupted run for a resumed one (exact equality).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from scenario_risk.errors import InputError
from scenario_risk.study import get_preset, run_study
from scenario_risk.study.results import TIMING_COLUMNS, upgrade_identity
from scenario_risk.study.units import split

# (scenario, driver) of the end-to-end smoke runs: the two new scenarios (a driver other than the FSM, and the
# default FSM) and the cut-in with another driver than its FSM
CASES = [("cut-out", "cc_human"), ("lead-braking", "fsm"), ("cut-in", "rss")]
ROWS = get_preset("smoke").max_rows


def _study(out, *extra) -> int:
    from scenario_risk.cli import main

    return main(["study", "--preset", "smoke", "--workers", "1", "--quiet", "--out", str(out), *extra])


def _args(scenario: str, driver: str) -> list[str]:
    return ["--scenario", scenario] + ([] if driver == "fsm" else ["--driver", driver])


def _data(scenario: str) -> np.ndarray:
    """The scenario's bundled table in its parameter order, as the command reads it."""
    from envs.scenarios import get_scenario
    from scenario_risk.data import bundled

    return bundled(scenario)[list(get_scenario(scenario).param_names)].to_numpy(dtype=float)


def _identical(a: pd.DataFrame, b: pd.DataFrame) -> None:
    drop = lambda df: df.drop(columns=list(TIMING_COLUMNS)).reset_index(drop=True)  # noqa: E731
    pd.testing.assert_frame_equal(drop(a), drop(b), check_exact=True)


@pytest.fixture(scope="module", params=CASES, ids=[f"{s}-{d}" for s, d in CASES])
def smoke(request, tmp_path_factory):
    """The smoke preset of one scenario x driver, through the command, in one process."""
    scenario, driver = request.param
    out = tmp_path_factory.mktemp(scenario) / "study"
    assert _study(out, *_args(scenario, driver)) == 0
    return scenario, driver, out, pd.read_parquet(out / "results.parquet")


def test_rows_carry_the_scenario_driver_and_the_stored_true_p(smoke):
    from scenario_risk.data import world

    scenario, driver, out, t = smoke
    w = world(scenario)
    assert len(t) == get_preset("smoke").n_units * 4  # kde, nf, and the contenders smoothed, empirical
    t = t[t["estimator"].isin(["kde", "nf"])]
    assert (t["scenario"] == scenario).all() and (t["driver"] == driver).all()
    # the truth of the risk: the world's stored record of this scenario x driver, exactly
    assert (t["true_probability"] == w.true_probability_of(driver)).all()
    assert (t["true_std_error"] == w.true_std_error_of(driver)).all()
    assert (t["n_data"] == ROWS).all()
    for col in ("loglik_test", "loglik_front", "probability", "accurate_probability"):
        assert np.isfinite(t[col]).all(), col
    ident = json.loads((out / "study.json").read_text())
    assert (ident["preset"]["scenario"], ident["preset"]["driver"]) == (scenario, driver)
    assert ident["data"]["name"] == ("bundled synthetic cut-ins" if scenario == "cut-in"
                                     else f"bundled synthetic {scenario} events")


def test_truth_of_the_log_likelihoods_is_the_worlds_exact_density(smoke):
    from scenario_risk.data import world

    scenario, _, _, t = smoke
    X = _data(scenario)[:ROWS]
    for _, row in t[t["estimator"] == "kde"].iterrows():
        _, test = split(ROWS, row["fraction"], int(row["split_seed"]), X.shape[1])
        assert row["true_loglik_test"] == pytest.approx(np.mean(world(scenario).log_prob(X[test])), rel=1e-12)


def test_accurate_p_simulates_that_scenario_and_driver(smoke):
    """A unit's accurate P is crude MC of envs.rollout(X, scenario=S, controller=D) under the unit's KDE."""
    import envs
    from envs.scenarios import get_scenario
    from scenario_risk.density.kde import KDE
    from scenario_risk.study.accurate import accurate_probability, runs_needed

    scenario, driver, _, t = smoke
    preset = get_preset("smoke")
    X = _data(scenario)[:ROWS]
    row = t.query("fraction_index == 0 and repetition == 1 and estimator == 'kde'").iloc[0]
    fit, _ = split(ROWS, preset.fractions[0], int(row["split_seed"]), X.shape[1])
    first = int(min(100_000, max(1000, runs_needed(row["probability"], preset.accurate_rel) // 2)))
    a = accurate_probability(KDE().fit(X[fit]), np.random.default_rng(int(row["accurate_seed_kde"])),
                             simulate=lambda P: envs.rollout(P, scenario=scenario, controller=driver),
                             valid=get_scenario(scenario).is_valid, rel_half_width=preset.accurate_rel,
                             first_runs=first)
    assert (a.probability, a.runs) == (row["accurate_probability"], row["accurate_runs"])


def test_report_and_figures_name_scenario_parameters_and_driver(smoke):
    from envs.scenarios import get_scenario

    scenario, driver, out, _ = smoke
    text = (out / "report.md").read_text()
    spec = get_scenario(scenario)
    assert f"Scenario: {scenario} ({spec.description})" in text
    for name, unit in zip(spec.param_names, spec.units):
        assert f"{name} [{unit}]" in text
    assert ("the FSM" if driver == "fsm" else f"the {driver} driver") in text
    if scenario == "cut-in":
        assert "Collision probability per cut-in" in text
    else:
        assert f"Collision probability per {scenario} event" in text and "per cut-in" not in text
    for stem in ("fig_loglik_test", "fig_loglik_front", "fig_risk"):
        assert (out / f"{stem}.png").stat().st_size > 1000 and (out / f"{stem}.pdf").stat().st_size > 1000
    s = pd.read_parquet(out / "summary.parquet")
    assert (s["scenario"] == scenario).all() and (s["driver"] == driver).all()


def test_stopped_and_resumed_gives_identical_rows(smoke, tmp_path):
    """Stop after one unit (in-process), resume with two worker processes: the same rows, exactly."""
    scenario, driver, _, reference = smoke
    out = tmp_path / "resumed"
    assert _study(out, *_args(scenario, driver), "--max-units", "1") == 0
    assert len(list((out / "units").glob("f*.parquet"))) == 1
    from scenario_risk.cli import main

    assert main(["study", "--preset", "smoke", "--workers", "2", "--quiet", "--out", str(out),
                 *_args(scenario, driver)]) == 0
    _identical(pd.read_parquet(out / "results.parquet"), reference)


def test_a_folder_of_another_scenario_or_driver_is_refused(smoke, capsys):
    scenario, driver, out, _ = smoke
    before = sorted(p.name for p in out.rglob("*"))
    other = "cut-in" if scenario != "cut-in" else "cut-out"
    assert _study(out, "--scenario", other) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f'preset.scenario: "{scenario}" there, "{other}" here' in err
    other_driver = "reg157" if driver != "reg157" else "rss"
    assert _study(out, "--scenario", scenario, "--driver", other_driver) == 2
    err = capsys.readouterr().err
    assert f'preset.driver: "{driver}" there, "{other_driver}" here' in err
    assert "preset.scenario" not in err  # the same scenario: only the driver differs
    assert sorted(p.name for p in out.rglob("*")) == before  # nothing written


def test_a_policy_study_equals_the_built_in_driver_study_exactly(tmp_path):
    """Oracle: the cut-out's CC human driver stepped as a policy (its own vector env) gives the fused rollout's
    outcomes bit for bit, so the policy study's risk and accurate-P columns equal the driver study's."""

    module = tmp_path / "cc_policy.py"
    module.write_text("from envs.drivers import Driver\n\n\ndef make():\n    return Driver('cc_human', "
                      "scenario='cut-out')\n")
    X = _data("cut-out")
    preset = get_preset("smoke").with_(fractions=(0.5,), repetitions=2, estimators=("kde",), scenario="cut-out",
                                       driver="cc_human")
    drv = run_study(preset, X, tmp_path / "driver", progress=False, workers=1).table
    spec = f"{module}:make"
    pol = run_study(preset.with_(policy=spec), X, tmp_path / "policy", progress=False, workers=1).table
    cols = ["probability", "std_error", "ci_low", "ci_high", "collisions_mc", "collisions_is", "accurate_probability",
            "accurate_runs", "loglik_test"]
    pd.testing.assert_frame_equal(drv[cols], pol[cols], check_exact=True)
    assert (pol["driver"] == spec).all() and (pol["scenario"] == "cut-out").all()
    ident = json.loads((tmp_path / "policy" / "study.json").read_text())
    assert ident["preset"]["policy"] == spec and ident["preset"]["driver"] is None


# -- presets and manifests -----------------------------------------------------------------------------------


def test_preset_scenario_and_driver_fields():
    p = get_preset("smoke")
    assert (p.scenario, p.driver, p.policy) == ("cut-in", "fsm", None)  # the cut-in study as it always was
    assert p.with_(policy="envs.fsm:FSM").driver is None  # a policy replaces the driver
    assert p.with_(driver=None).driver == "fsm"
    with pytest.raises(InputError, match="unknown scenario 'cut-across'"):
        p.with_(scenario="cut-across")
    with pytest.raises(InputError, match="unknown driver 'idm'"):
        p.with_(driver="idm")
    with pytest.raises(InputError, match="fixed lateral speed is for the cut-in, not the cut-out"):
        p.with_(scenario="cut-out", lateral_speed=1.0)
    with pytest.raises(InputError, match="TNO data are cut-ins, not lead-braking events"):
        get_preset("real-quick").with_(lateral_speed=None, scenario="lead-braking")
    with pytest.raises(InputError, match="FSM only, not the rss driver"):
        get_preset("real-quick").with_(driver="rss")


def test_an_earlier_manifest_reads_as_the_cut_in_with_the_fsm(tmp_path):
    """A study written before the scenario field resumes as the cut-in study it was; another scenario is refused
    naming preset.scenario."""
    preset = get_preset("smoke")
    X = _data("cut-in")
    run_study(preset, X, tmp_path, progress=False, workers=1, max_units=0)
    manifest = tmp_path / "study.json"
    ident = json.loads(manifest.read_text())
    del ident["preset"]["scenario"], ident["preset"]["driver"]
    manifest.write_text(json.dumps(ident))
    assert run_study(preset, X, tmp_path, progress=False, workers=1, max_units=0).ran == 0  # accepted
    with pytest.raises(InputError, match=r'preset\.scenario: "cut-in" there, "cut-out" here'):
        run_study(preset.with_(scenario="cut-out"), _data("cut-out"), tmp_path, progress=False,
                  workers=1, max_units=0)
    old_policy = {"preset": {"name": "x", "policy": "m:A"}}
    assert upgrade_identity(old_policy)["preset"] == {"name": "x", "policy": "m:A", "scenario": "cut-in",
                                                      "driver": None, "accurate_max_runs": 50_000_000,
                                                      "contenders": []}


# -- bad combinations: exit 2, one line, nothing written --------------------------------------------------------


def _bad_cases():
    from scenario_risk.data.bundled_set import BUNDLED_CSV, bundle_files

    lead = str(bundle_files("lead-braking").csv)
    return [
        (["--preset", "real-quick", "--scenario", "cut-out"], "studies the shipped TNO cut-ins, not the cut-out"),
        (["--scenario", "lead-braking", "--lateral-speed", "1.0"], "--lateral-speed is for the cut-in only"),
        (["--preset", "real-quick", "--driver", "rss"], "--driver rss: a study at a fixed lateral speed runs the "
                                                        "built-in FSM only (--preset real-quick fixes it)"),
        (["--scenario", "cut-out", "--data", lead], "has the columns of the lead-braking scenario"),
        (["--scenario", "cut-out", "--data", str(BUNDLED_CSV)], "has the columns of the cut-in scenario"),
        (["--scenario", "lead-braking", "--driver", "rss", "--policy", "envs.fsm:FSM"], "not allowed with"),
        (["--scenario", "cut-out", "--policy", "no_such_module:X"], "no_such_module"),
        (["--scenario", "lead-braking", "--policy", "envs.fsm:FSM", "--truth", "synthetic"],
         "no truth for another policy"),
        (["--scenario", "lead-braking", "--driver", "idm"], "invalid choice: 'idm'"),
        (["--scenario", "cut-across"], "invalid choice: 'cut-across'"),
    ]


@pytest.mark.parametrize("case", range(10))
def test_bad_combinations_exit_2_in_one_line_and_write_nothing(case, tmp_path, capsys):
    from scenario_risk.cli import main

    extra, message = _bad_cases()[case]
    args = ["study", "--preset", "smoke", "--quiet", "--out", str(tmp_path / "out")]
    if "--preset" in extra:
        args = args[:1] + args[3:]
    try:
        code = main(args + extra)
    except SystemExit as exc:  # argparse's refusals (an unknown name, two systems under test) end here
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err, err
    assert "Traceback" not in err and list(tmp_path.iterdir()) == []


def test_every_scenario_holds_its_policy_check_states(tmp_path):
    """The check states are part of the scenario's spec: every registered scenario has two, valid, with the other
    vehicle perceived; a spec without them is refused; the JRC cut-in, once a KeyError, takes a policy."""
    import dataclasses

    from envs.fsm import FSM
    from envs.scenarios import SCENARIOS
    from scenario_risk.cli import main
    from scenario_risk.data import bundled
    from scenario_risk.policy import check_policy

    for name, spec in SCENARIOS.items():
        X = np.array(spec.check_params)
        assert X.shape == (2, len(spec.param_names)) and spec.is_valid(X).all(), name
        check_policy(FSM(), "envs.fsm:FSM", scenario=name)
    with pytest.raises(ValueError, match="two check states"):
        dataclasses.replace(SCENARIOS["cut-out"], check_params=())
    table = tmp_path / "t.csv"
    bundled("cut-in").head(60).to_csv(table, index=False)
    assert main(["assess", "--scenario", "cut-in-jrc", "--data", str(table), "--policy", "envs.fsm:FSM",
                 "--quiet", "--json", "--no-empirical"]) == 0
