"""`scenario-risk compare`: table, figure and JSON agree; the R157 verdict follows the bounds; bad input exit 2."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from scenario_risk.cli import main

FAST = ["--rel-error", "0.2", "--quiet"]


def run_cli(argv, capsys):
    try:
        rc = main(["compare", *argv])
    except SystemExit as exc:  # argparse errors
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def test_table_json_and_figure_agree(tmp_path, capsys):
    out_dir = tmp_path / "cmp"
    rc, out, err = run_cli(["--drivers", "fsm,reg157,cc_human", "--density", "kde", *FAST, "--json", "--out",
                            str(out_dir)], capsys)
    assert rc == 0, err
    s = json.loads(out)
    assert s["scenario"] == "cut-in" and s["reference"] == "cc_human" and s["density"] == "kde"
    assert sorted(p.name for p in out_dir.iterdir()) == ["comparison.csv", "comparison.json", "comparison.png"]
    assert [p.name for p in tmp_path.iterdir()] == ["cmp"]  # no temporary folder left
    table = pd.read_csv(out_dir / "comparison.csv")
    assert table["driver"].tolist() == ["fsm", "reg157", "cc_human"]
    rows = {r["driver"]: r for r in s["rows"]}
    for r in table.itertuples(index=False):
        j = rows[r.driver]
        assert j["probability"] == pytest.approx(r.probability, rel=1e-12)
        assert j["ci_low"] <= j["probability"] <= j["ci_high"]
        if r.driver == "cc_human":
            assert j["verdict"] == "reference"
            continue
        # the verdict is what the ratio's bounds say, and the ratio is the ratio of the two estimates
        assert j["ratio"] == pytest.approx(j["probability"] / rows["cc_human"]["probability"], rel=1e-12)
        want = "yes" if j["ratio_high"] <= 1 else "no" if j["ratio_low"] > 1 else "undecided"
        assert j["verdict"] == want and j["ratio_low"] < j["ratio"] < j["ratio_high"]
        assert j["shared_draws"] and j["n_runs"] == s["n_shared"]
    assert json.loads((out_dir / "comparison.json").read_text())["rows"][0]["probability"] == rows["fsm"]["probability"]
    # the bundled data: the world's stored true P beside the estimates, where stored
    assert table.set_index("driver").loc["fsm", "true_probability"] == pytest.approx(1.9104e-3)


def test_text_answers_the_r157_question(capsys):
    rc, out, err = run_cli(["--drivers", "fsm,cc_human", "--density", "world", *FAST], capsys)
    assert rc == 0, err
    assert "P(collision) per cut-in event" in out and "At least as safe as the careful and competent human" in out
    assert "fsm: yes at 95 %" in out and "same" in out and "common random numbers" in out


def test_world_density_covers_the_stored_true_p(capsys):
    # the exact density of the synthetic world: the FSM's interval against its stored true P (1e7 runs), within
    # 4 standard errors of both
    rc, out, err = run_cli(["--drivers", "fsm,cc_human", "--density", "world", "--seed", "3", "--json", *FAST],
                           capsys)
    assert rc == 0, err
    r = next(r for r in json.loads(out)["rows"] if r["driver"] == "fsm")
    se = np.hypot(r["std_error"], 1.38e-5)
    assert abs(r["probability"] - r["true_probability"]) < 4 * se


@pytest.mark.parametrize("argv, needle", [
    (["--scenario", "cut-through"], "--scenario"),
    (["--drivers", "fsm,idm"], "unknown driver 'idm'"),
    (["--drivers", "fsm,fsm,cc_human"], "named more than once"),
    (["--drivers", "fsm,"], "--drivers"),
    (["--drivers", "fsm,rss"], "--reference cc_human is not among --drivers fsm,rss"),
    (["--reference", "human"], "--reference"),
    (["--rel-error", "0"], "--rel-error"),
    (["--density", "gmm"], "--density"),
    (["--density", "world", "--data", "{table}"], "--density world"),
    (["--max-simulations", "500"], "--max-simulations"),
    (["--data", "/no/such/file.csv"], "no such file"),
    (["--scenario", "lead-braking", "--data", "{table}"], "cut-in"),
])
def test_bad_input_exit_2_one_line_nothing_written(argv, needle, tmp_path, capsys):
    table = tmp_path / "cutins.csv"
    table.write_text("ego_speed,cutin_speed,lateral_speed,distance\n25,20,0.8,10\n26,21,0.9,12\n")
    argv = [a.replace("{table}", str(table)) for a in argv]
    out_dir = tmp_path / "out"
    rc, out, err = run_cli([*argv, "--out", str(out_dir), "--quiet"], capsys)
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1 and needle in err and "Traceback" not in err, err
    assert not out_dir.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["cutins.csv"]


def test_a_users_policy_beside_the_built_in_drivers(tmp_path, capsys):
    """--policy envs.fsm:FSM: the FSM through the vector env, estimated on its own, against the fused FSM on the
    shared draws: two estimates of the same P agree within 4 standard errors; the policy's row is named by its spec."""
    rc, out, err = run_cli(["--drivers", "fsm,cc_human", "--policy", "envs.fsm:FSM", "--density", "world",
                            *FAST, "--json"], capsys)
    assert rc == 0, err
    rows = {r["driver"]: r for r in json.loads(out)["rows"]}
    mine, fsm = rows["envs.fsm:FSM"], rows["fsm"]
    assert mine["shared_draws"] is False and fsm["shared_draws"] is True
    assert abs(mine["probability"] - fsm["probability"]) < 4 * np.hypot(mine["std_error"], fsm["std_error"])
    assert mine["ratio_low"] <= mine["ratio"] <= mine["ratio_high"]


@pytest.mark.parametrize("argv,needle", [
    (["--policy", "nosuchmodule:X"], "nosuchmodule"),
    (["--policy", "envs.fsm:FSM", "--policy", "envs.fsm:FSM"], "named twice"),
])
def test_bad_policy_exit_2(argv, needle, tmp_path, capsys):
    rc, out, err = run_cli(["--drivers", "fsm,cc_human", *argv, *FAST, "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


# --- the default: smoothed estimates of the world, with the empirical paired counts beside them ---------------


def test_default_is_smoothed_with_the_empirical_paired_counts(capsys):
    import envs
    from scenario_risk.data import bundled
    from scenario_risk.smoothed import smoothed_estimate

    X = bundled()[["ego_speed", "cutin_speed", "lateral_speed", "distance"]].to_numpy()
    rc, out, err = run_cli(["--drivers", "fsm,reg157,cc_human", *FAST, "--json"], capsys)
    assert rc == 0, err
    s = json.loads(out)
    assert s["density"] == "smoothed" and s["n_data"] == 2916
    hits = {d: envs.rollout(X, controller=d)["collision"] for d in ("fsm", "reg157", "cc_human")}  # oracle
    rows = {r["driver"]: r for r in s["rows"]}
    from scenario_risk.assessor import Assessor

    a = Assessor(driver="fsm")
    alone = smoothed_estimate(a.simulate, X, valid=a.valid, seed=0, rel_error=0.2, empirical=False)
    assert rows["fsm"]["probability"] == alone.probability  # the same estimate as assess's, exactly
    for d in ("fsm", "reg157"):
        e = s["empirical"][d]
        assert e["collisions"] == int(hits[d].sum()) and e["n"] == 2916
        assert e["both"] == int((hits[d] & hits["cc_human"]).sum())
        assert e["only_reference"] == int((~hits[d] & hits["cc_human"]).sum())
        assert e["ratio"] == pytest.approx(hits[d].sum() / hits["cc_human"].sum(), rel=1e-12)
        assert rows[d]["empirical_collisions"] == e["collisions"]
        assert rows[d]["ratio_low"] < rows[d]["ratio"] < rows[d]["ratio_high"]
    rc, out, err = run_cli(["--drivers", "fsm,cc_human", *FAST], capsys)
    assert "empirical (each of the 2916 cut-in events in the data simulated as it is" in out
    assert f"fsm: {int(hits['fsm'].sum())} of 2916 collide" in out and "estimator: smoothed data" in out
    rc, out, err = run_cli(["--drivers", "fsm,cc_human", *FAST, "--json", "--no-empirical"], capsys)
    assert json.loads(out)["empirical"] is None


def test_per_point_ratio_interval_on_binary_values_is_the_paired_interval():
    from scenario_risk.compare import paired_ratio_interval
    from scenario_risk.compare_data import per_point_ratio_interval

    rng = np.random.default_rng(4)
    x = rng.random(20000) < 0.05
    y = (x & (rng.random(20000) < 0.7)) | (rng.random(20000) < 0.03)
    r = per_point_ratio_interval(x.astype(float), y.astype(float))
    ref = paired_ratio_interval(int((x & y).sum()), int((x & ~y).sum()), int((~x & y).sum()), 20000)
    assert r.ratio == pytest.approx(ref.ratio, rel=1e-12)
    assert r.std_error_log == pytest.approx(ref.std_error_log, rel=2e-3)  # n - 1 against n in the moments
