"""Bundled sets of every scenario, their stored true P per driver, scenario-aware loading and the data commands."""

from __future__ import annotations

import hashlib
import json
import math
import re

import numpy as np
import pandas as pd
from helpers.tables import assert_regenerated
import pytest

from envs.scenarios import get_scenario
from scenario_risk.cli import main
from scenario_risk.data import bundled, load, parameters, world
from scenario_risk.data.bundle_files import BUNDLES
from scenario_risk.data.true_risk import crude_monte_carlo, driver_collisions
from scenario_risk.data.worlds import WORLD_MODULES
from scenario_risk.data.world_facts import DRIVERS
from scenario_risk.errors import InputError

PAIRS = [(s, d) for s in BUNDLES for d in DRIVERS]


@pytest.mark.parametrize("scenario", ["lead-braking", "cut-out"])
def test_bundled_file_is_regenerated(tmp_path, scenario):
    files = BUNDLES[scenario]
    out = tmp_path / files.csv_name
    argv = ["data", "synthetic", "--scenario", scenario, "--n", str(files.n), "--seed", str(files.seed),
            "--out", str(out)]
    assert main(argv) == 0
    assert_regenerated(out, files.csv)
    assert files.regenerate == " ".join(["scenario-risk", *argv[:-1], files.csv_name])
    df = bundled(scenario)
    assert list(df.columns) == list(get_scenario(scenario).param_names) and len(df) == files.n
    assert get_scenario(scenario).is_valid(parameters(df, scenario)).all()


def test_bundled_without_argument_is_the_cut_in_set():
    pd.testing.assert_frame_equal(bundled(), load(BUNDLES["cut-in"].csv))
    pd.testing.assert_frame_equal(bundled(), bundled("cut-in"))
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        bundled("nope")


@pytest.mark.parametrize("scenario", list(BUNDLES))
def test_metadata_describes_its_bundled_file(scenario):
    files = BUNDLES[scenario]
    meta = json.loads(files.meta.read_text())
    assert meta["scenario"] == scenario
    assert meta["data"]["sha256"] == hashlib.sha256(files.csv.read_bytes()).hexdigest()
    assert meta["data"]["rows"] == files.n and meta["data"]["seed"] == files.seed
    assert meta["data"]["regenerate"] == files.regenerate
    assert list(meta["data"]["columns"]) == list(get_scenario(scenario).param_names)
    assert meta["true_risk"] == meta["true_risk_by_driver"]["fsm"]  # the earlier layout, kept
    w = world(scenario)
    assert w.entropy == meta["entropy"]["value"]


QUOTED_ENTROPY = {"cut-in": "9.940", "lead-braking": "11.611", "cut-out": "13.591"}  # docs/scenarios.md, data-sets.md


@pytest.mark.parametrize("scenario", sorted(QUOTED_ENTROPY))
def test_the_stored_entropy_is_found_again_from_fresh_draws(scenario):
    """The stored -E log p (10^7 draws, +-0.0005 nats) against 2e5 fresh exact draws: +-0.016 nats (4 s.e.)."""
    w = world(scenario)
    assert f"{w.entropy:.3f}" == QUOTED_ENTROPY[scenario]
    fresh, se = w.entropy_estimate(200_000, rng=20261219)
    assert abs(fresh - w.entropy) < 4 * math.hypot(se, w.entropy_std_error)


@pytest.mark.parametrize("scenario,driver", PAIRS)
def test_stored_true_risk_records(scenario, driver):
    w = world(scenario)
    record = w.true_risk(driver)
    p, se, n = record["probability"], record["std_error"], record["n_runs"]
    assert record["collisions"] == round(p * n) and se == pytest.approx(math.sqrt(p * (1 - p) / n), rel=1e-12)
    assert record["ci95"] == pytest.approx([p - 1.96 * se, p + 1.96 * se], rel=1e-12)
    assert f"controller='{driver}'" in record["method"] and record["command"].startswith("scenario-risk data true-risk")
    if scenario != "cut-in":
        assert f"--scenario {scenario}" in record["command"] and f"scenario='{scenario}'" in record["method"]
    assert record["relative_std_error"] <= 0.02, f"{scenario} {driver}: relative standard error above 2 %"
    assert w.true_probability_of(driver) == p and w.true_std_error_of(driver) == se
    assert w.true_probability(driver) == p and w.true_std_error(driver) == se
    assert w.true_probability == w.true_probability_of("fsm")


def test_the_cut_in_fsm_record_is_the_earlier_one():
    record = world("cut-in").true_risk("fsm")
    assert record["command"] == "scenario-risk data true-risk --n-runs 10000000 --seed 1"
    assert record["n_runs"] == 10_000_000 and record["collisions"] == 19104


@pytest.mark.parametrize("scenario,driver", PAIRS)
def test_stored_true_risk_agrees_with_a_fresh_crude_monte_carlo(scenario, driver):
    w = world(scenario)
    p = w.true_probability_of(driver)
    n = int(min(max(200_000, 150 / p), 1_000_000))  # about 150 collisions or more
    fresh = crude_monte_carlo(w, n, seed=20261215, chunk=250_000, simulate=driver_collisions(scenario, driver))
    se = math.hypot(fresh.std_error, w.true_std_error_of(driver))
    print(f"\n{scenario} {driver}: stored {p:.4e}, fresh {fresh.probability:.4e} +- {fresh.std_error:.1e} ({n} runs)")
    assert abs(fresh.probability - p) < 4 * se


@pytest.mark.slow
@pytest.mark.parametrize("scenario,driver", PAIRS)
def test_stored_true_risk_holds_at_its_quoted_precision(scenario, driver):
    """The stored P is quoted to its relative standard error (0.15-0.72 %): at least 10^7 fresh draws, more where P
    is small (relative s.e. at most 1.05 %), must find it within 4 combined standard errors, i.e. to within 5 %
    (the fast test above: 4-33 %)."""
    w = world(scenario)
    p = w.true_probability_of(driver)
    n = max(10_000_000, math.ceil(1 / (p * 0.0105**2) / 1_000_000) * 1_000_000)  # lead braking, Reg157: 3.1e7
    fresh = crude_monte_carlo(w, n, seed=20261219, chunk=1_000_000, simulate=driver_collisions(scenario, driver))
    se = math.hypot(fresh.std_error, w.true_std_error_of(driver))
    assert 4 * se / p < 0.05
    assert abs(fresh.probability - p) < 4 * se


def test_unknown_driver_or_missing_record():
    with pytest.raises(ValueError, match="unknown driver 'idm'.*fsm, rss, cc_human, reg157"):
        world("cut-out").true_risk("idm")
    with pytest.raises(ValueError, match="default world"):
        import dataclasses

        _ = dataclasses.replace(world("cut-out"), model="other").true_probability


@pytest.mark.parametrize("written,asked", [(a, b) for a in WORLD_MODULES for b in WORLD_MODULES if a != b])
def test_load_refuses_another_scenarios_columns(tmp_path, written, asked):
    path = tmp_path / "t.csv"
    pd.DataFrame(world(written).sample(5, 0), columns=list(get_scenario(written).param_names)).to_csv(path, index=False)
    with pytest.raises(InputError) as info:
        load(path, scenario=asked)
    message = str(info.value)
    assert message.startswith(f"{path} has the columns of the {written} scenario (")
    assert f"not of the {asked} scenario" in message and f"pass --scenario {written}" in message
    assert ", ".join(get_scenario(written).param_names) in message


@pytest.mark.parametrize("scenario", ["lead-braking", "cut-out"])
def test_load_validates_the_scenarios_valid_set(tmp_path, scenario):
    names = get_scenario(scenario).param_names
    units = get_scenario(scenario).units
    X = world(scenario).sample(3, 1)
    path = tmp_path / "t.csv"
    df = pd.DataFrame(X, columns=list(names)).assign(recording_id=[7, 8, 9])
    df.to_csv(path, index=False)
    loaded = load(path, scenario=scenario)
    assert list(loaded.columns) == [*names, "recording_id"] and loaded["recording_id"].tolist() == [7, 8, 9]
    np.testing.assert_array_equal(parameters(loaded, scenario), X)
    for k, name in enumerate(names):
        bad = df.copy()
        bad.loc[1, name] = 0.0
        bad.to_csv(path, index=False)
        with pytest.raises(InputError, match=re.escape(f"row 2, column {name}: must be > 0 [{units[k]}], got 0")):
            load(path, scenario=scenario)
    df.drop(columns=[names[3]]).to_csv(path, index=False)
    with pytest.raises(InputError, match=f"missing column {names[3]}; a {scenario} parameter table needs"):
        load(path, scenario=scenario)
    with pytest.raises(ValueError, match="unknown scenario"):
        load(path, scenario="merge")


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.mark.parametrize("argv,pattern", [
    (["data", "synthetic", "--scenario", "merge", "--n", "5", "--seed", "0"], "unknown scenario 'merge'"),
    (["data", "true-risk", "--scenario", "merge", "--n-runs", "10"], "unknown scenario 'merge'"),
    (["data", "true-risk", "--driver", "idm", "--n-runs", "10"], "unknown driver 'idm'"),
])  # fmt: skip
def test_data_commands_refuse_unknown_names(tmp_path, capsys, argv, pattern):
    out = tmp_path / ("x.csv" if "synthetic" in argv else "x.json")
    with pytest.raises(SystemExit) as info:  # argparse's: the cli's parser prints its one line and exits 2
        main([*argv, "--out", str(out)])
    assert info.value.code == 2
    assert pattern in _one_line_error(capsys)
    assert not out.exists()


def test_true_risk_refuses_another_scenarios_file(tmp_path, capsys):
    path = tmp_path / "meta.json"
    path.write_bytes(BUNDLES["cut-in"].meta.read_bytes())
    assert main(["data", "true-risk", "--scenario", "cut-out", "--n-runs", "1000", "--out", str(path)]) == 2
    assert "holds the metadata of the cut-in scenario, not of the cut-out scenario" in _one_line_error(capsys)
    assert path.read_bytes() == BUNDLES["cut-in"].meta.read_bytes()


def test_true_risk_updates_one_driver_and_keeps_the_others(tmp_path):
    path = tmp_path / "meta.json"
    path.write_bytes(BUNDLES["cut-out"].meta.read_bytes())
    before = json.loads(path.read_text())
    assert main(["data", "true-risk", "--scenario", "cut-out", "--driver", "rss", "--n-runs", "20000", "--seed", "5",
                 "--out", str(path)]) == 0  # fmt: skip
    after = json.loads(path.read_text())
    assert after["true_risk_by_driver"]["rss"]["n_runs"] == 20_000
    assert after["true_risk_by_driver"]["rss"]["command"] == (
        "scenario-risk data true-risk --scenario cut-out --driver rss --n-runs 20000 --seed 5")
    for key in ("data", "entropy", "true_risk", "model"):
        assert after[key] == before[key]
    assert {d: r for d, r in after["true_risk_by_driver"].items() if d != "rss"} == {
        d: r for d, r in before["true_risk_by_driver"].items() if d != "rss"}
    assert main(["data", "true-risk", "--scenario", "cut-out", "--n-runs", "20000", "--seed", "5",
                 "--out", str(path)]) == 0  # fmt: skip
    fsm = json.loads(path.read_text())
    assert fsm["true_risk"]["n_runs"] == 20_000 and fsm["entropy"]["method"].endswith("20000 exact draws")
    assert fsm["true_risk_by_driver"]["rss"] == after["true_risk_by_driver"]["rss"]
