"""`scenario-risk assess`: outputs, JSON, and bad input (exit 2, one line, no traceback, nothing written)."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd
import pytest

from scenario_risk.cli import main

SMALL = ["--density", "kde", "--n-mc", "2000", "--n-critical", "50", "--n-is", "2000", "--quiet"]


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    from scenario_risk.data import SyntheticWorld

    X = SyntheticWorld().sample(600, rng=0)
    path = tmp_path_factory.mktemp("data") / "cutins.parquet"
    pd.DataFrame(X, columns=["ego_speed", "cutin_speed", "lateral_speed", "distance"]).to_parquet(path)
    return path


def run_cli(argv, capsys):
    try:
        rc = main(["assess", *argv])
    except SystemExit as exc:  # argparse errors
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def test_json_and_files(table, tmp_path, capsys):
    out_dir = tmp_path / "result"
    rc, out, err = run_cli(["--data", str(table), *SMALL, "--method", "adaptive", "--json", "--out", str(out_dir)],
                           capsys)
    assert rc == 0, err
    summary = json.loads(out)
    for key in ("probability", "std_error", "ci_low", "ci_high", "n_mc", "n_is", "pareto_k", "collisions_is"):
        assert key in summary
    assert summary["n_mc"] == 2000 and summary["ci_low"] <= summary["probability"] <= summary["ci_high"]
    assert summary["density"] == "kde" and "true_probability" not in summary
    assert sorted(p.name for p in out_dir.iterdir()) == ["assessment.png", "runs.parquet", "summary.json"]
    runs = pd.read_parquet(out_dir / "runs.parquet")
    assert len(runs) == summary["n_simulations"] == 4000
    assert {"stage", "ego_speed", "distance", "collision", "min_ttc", "impact_speed", "weight"} <= set(runs)
    assert json.loads((out_dir / "summary.json").read_text())["probability"] == summary["probability"]
    assert [p.name for p in tmp_path.iterdir()] == ["result"]  # no temporary folder left behind
    # a second run into the existing folder replaces the files
    rc, out, _ = run_cli(["--data", str(table), *SMALL, "--method", "adaptive", "--seed", "1", "--json", "--out",
                          str(out_dir)], capsys)
    assert rc == 0 and json.loads((out_dir / "summary.json").read_text())["seed"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["result"]


def test_readable_summary_paper_method(table, capsys):
    rc, out, _ = run_cli(["--data", str(table), *SMALL, "--method", "paper"], capsys)
    assert rc == 0
    assert "P(collision) per cut-in =" in out and "paper method" in out and "importance sampling:" in out


def test_student_wide_kernel_is_used_and_reported(table, capsys):
    adaptive = [*SMALL, "--method", "adaptive", "--json"]
    rc, out, err = run_cli(["--data", str(table), *adaptive, "--wide-kernel", "student"], capsys)
    assert rc == 0, err
    student = json.loads(out)
    rc, out, err = run_cli(["--data", str(table), *adaptive], capsys)
    gaussian = json.loads(out)
    assert student["wide_kernel"] == "student" and gaussian["wide_kernel"] == "gaussian"
    assert student["probability"] != gaussian["probability"]  # same seed: only the importance density differs


def test_bundled_data_prints_the_true_probability(capsys):
    rc, out, err = run_cli([*SMALL, "--json"], capsys)
    assert rc == 0, err
    summary = json.loads(out)
    assert summary["data"] == "bundled" and summary["n_data"] == 2916
    assert summary["true_probability"] == pytest.approx(1.9e-3, rel=0.05)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--data", "/no/such/file.csv"], "no such file"),
        (["--data", "{bad_column}"], "lateral_speed"),
        (["--density", "kde", "--n-mc", "100", "--n-critical", "200"], "must not exceed"),
        (["--n-mc", "0"], "--n-mc"),
        (["--n-is", "-5"], "--n-is"),
        (["--n-critical", "abc"], "--n-critical"),
        (["--density", "gmm"], "--density"),
        (["--bootstrap", "-1"], "--bootstrap"),
        (["--wide-kernel", "cauchy"], "--wide-kernel"),
        (["--density", "kde", "--n-critical", "5"], "--n-critical 5: the importance density is a KDE"),
        (["--rel-error", "0"], "--rel-error"),
        (["--rel-error", "1"], "--rel-error"),
        (["--rel-error", "-0.1"], "--rel-error"),
        (["--rel-error", "nan"], "--rel-error"),
        (["--density", "kde", "--max-simulations", "5000"], "below the crude Monte Carlo stage"),
        (["--density", "kde", "--method", "adaptive", "--max-simulations", "15000"], "below the budget"),
    ],
)
def test_bad_input_exit_2_one_line_nothing_written(argv, needle, tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("ego_speed,cutin_speed,lat_speed,distance\n25,20,0.8,10\n")
    argv = [a.replace("{bad_column}", str(bad)) for a in argv]
    out_dir = tmp_path / "out"
    rc, out, err = run_cli([*argv, "--out", str(out_dir), "--quiet"], capsys)
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and needle in err and "Traceback" not in err
    assert not out_dir.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]


def test_out_is_a_file_is_refused(table, tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("x")
    rc, _, err = run_cli(["--data", str(table), *SMALL, "--out", str(f)], capsys)
    assert rc == 2 and "not a folder" in err and f.read_text() == "x"


def test_console_entry_point_bad_input():
    proc = subprocess.run([sys.executable, "-m", "scenario_risk", "assess", "--density", "kde", "--n-mc", "10",
                           "--n-critical", "20"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "--n-critical" in proc.stderr and proc.stdout == ""


def test_kde_output_shows_simulation_data_and_combined_intervals(capsys):
    # the default on the bundled data: crude MC to +-5 % (exact interval), the data uncertainty from bootstrap
    # refits of the KDE beside it, and a combined interval that holds both
    rc, out, err = run_cli(["--density", "kde", "--json", "--quiet"], capsys)
    assert rc == 0, err
    s = json.loads(out)
    assert s["estimator"] == "crude MC" and s["method"] == "auto" and s["target_met"]
    assert (s["ci_high"] - s["ci_low"]) / 2 <= 0.05 * s["probability"]
    assert s["bootstrap"]["n"] == 20 and s["bootstrap"]["std"] > 0
    total = (s["std_error"] ** 2 + s["bootstrap"]["std"] ** 2) ** 0.5
    assert s["total_ci_low"] < s["ci_low"] and s["total_ci_high"] > s["ci_high"]
    assert s["total_ci_high"] == pytest.approx(s["probability"] + 1.959963984540054 * total, rel=1e-12)
    rc, out, _ = run_cli(["--density", "kde", "--quiet", "--bootstrap", "3"], capsys)
    assert rc == 0
    for text in ("P(collision) per cut-in", "Clopper-Pearson", "data (density) uncertainty", "combined",
                 "choice of density estimator"):
        assert text in out


def test_rel_error_target_is_reached_and_the_cap_is_reported(table, capsys):
    rc, out, err = run_cli(["--data", str(table), "--density", "kde", "--quiet", "--json", "--bootstrap", "0",
                            "--rel-error", "0.2"],
                           capsys)
    assert rc == 0, err
    s = json.loads(out)
    assert s["target_met"] and (s["ci_high"] - s["ci_low"]) / 2 <= 0.2 * s["probability"]
    rc, out, err = run_cli(["--data", str(table), "--density", "kde", "--quiet", "--bootstrap", "0", "--rel-error", "0.01",
                            "--max-simulations", "20000"], capsys)
    assert rc == 0, err
    assert "precision target +-1 % not reached" in out


def test_real_tno_cut_ins_with_a_fixed_lateral_speed(capsys, tmp_path):
    from pathlib import Path

    import scenario_risk

    tno = Path(scenario_risk.__file__).parent / "data" / "bundled" / "tno_cutins.csv"
    rc, out, err = run_cli(["--data", str(tno), "--density", "kde", "--quiet", "--json", "--bootstrap", "0",
                            "--rel-error", "0.2"],
                           capsys)
    assert rc == 2 and "--lateral-speed V" in err and len(err.strip().splitlines()) == 1
    rc, out, err = run_cli(["--data", str(tno), "--density", "kde", "--lateral-speed", "1.0", "--quiet", "--json",
                            "--bootstrap", "0",
                            "--rel-error", "0.2"], capsys)
    assert rc == 0, err
    s = json.loads(out)
    assert s["lateral_speed"] == 1.0 and s["n_data"] == 297 and s["target_met"] and s["probability"] > 0
    for argv, needle in ((["--lateral-speed", "1"], "needs --data"), (["--data", str(tno), "--lateral-speed", "0"],
                                                                      "--lateral-speed")):
        rc, _, err = run_cli([*argv, "--quiet", "--out", str(tmp_path / "o")], capsys)
        assert rc == 2 and needle in err and not (tmp_path / "o").exists()


# --- --scenario / --driver ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def lead_braking_table(tmp_path_factory):
    from envs.scenarios import get_scenario
    from scenario_risk.data import world

    X = world("lead-braking").sample(800, rng=0)
    path = tmp_path_factory.mktemp("data") / "lead_braking.csv"
    pd.DataFrame(X, columns=list(get_scenario("lead-braking").param_names)).to_csv(path, index=False)
    return path


def test_another_scenario_and_driver_is_named_in_text_and_json(lead_braking_table, capsys):
    argv = ["--scenario", "lead-braking", "--driver", "cc_human", "--data", str(lead_braking_table), *SMALL,
            "--bootstrap", "0", "--rel-error", "0.2"]
    rc, out, err = run_cli([*argv, "--json"], capsys)
    assert rc == 0, err
    s = json.loads(out)
    assert (s["scenario"], s["driver"], s["policy"]) == ("lead-braking", "cc_human", "cc_human")
    assert s["n_data"] == 800 and s["probability"] > 0 and "true_probability" not in s  # not the bundled data
    rc, out, err = run_cli(argv, capsys)
    assert rc == 0, err
    assert "P(collision) per lead-braking event =" in out and "800 lead-braking events" in out
    assert "system under test: cc_human" in out and "cut-in" not in out


def test_driver_is_the_one_simulated(table, capsys):
    # the same data, seed and budget: the estimate is the driver's (different P), and the FSM is the default
    common = ["--data", str(table), *SMALL, "--bootstrap", "0", "--rel-error", "0.2", "--json"]
    results = {}
    for d in (None, "fsm", "cc_human"):
        rc, out, err = run_cli([*common] + ([] if d is None else ["--driver", d]), capsys)
        assert rc == 0, err
        results[d] = json.loads(out)
    assert results[None]["probability"] == results["fsm"]["probability"] and results[None]["driver"] == "fsm"
    assert results["cc_human"]["driver"] == "cc_human"
    assert results["cc_human"]["probability"] > 3 * results["fsm"]["probability"]  # 0.024 against 0.0019 (world)


@pytest.mark.parametrize("argv, needle", [
    (["--scenario", "cut-through"], "--scenario"),
    (["--driver", "idm"], "--driver"),
    (["--driver", "rss", "--policy", "envs.fsm:FSM"], "not allowed with argument"),
    (["--scenario", "cut-out", "--lateral-speed", "1.0"], "--lateral-speed is for the cut-in only"),
    (["--driver", "rss", "--lateral-speed", "1.0", "--data", "{cutins}"], "not with --driver rss"),
    (["--scenario", "lead-braking", "--data", "{cutins}"], "cut-in"),
    (["--scenario", "cut-out", "--data", "{lead}"], "lead-braking"),
    (["--data", "{lead}"], "lead-braking"),
])
def test_bad_scenario_input_exit_2_one_line_nothing_written(argv, needle, lead_braking_table, table, tmp_path,
                                                            capsys):
    argv = [a.replace("{cutins}", str(table)).replace("{lead}", str(lead_braking_table)) for a in argv]
    out_dir = tmp_path / "out"
    rc, out, err = run_cli([*argv, "--out", str(out_dir), "--quiet"], capsys)
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1 and needle in err and "Traceback" not in err, err
    assert not out_dir.exists() and list(tmp_path.iterdir()) == []


def test_bundled_set_of_another_scenario_prints_the_drivers_true_probability(capsys):
    from scenario_risk.data import bundled, world

    rc, out, err = run_cli(["--scenario", "cut-out", "--driver", "cc_human", "--density", "kde", "--quiet", "--json",
                            "--bootstrap", "0",
                            "--rel-error", "0.2"], capsys)
    assert rc == 0, err
    s = json.loads(out)
    assert s["data"] == "bundled" and s["n_data"] == len(bundled(scenario="cut-out"))
    assert s["true_probability"] == world("cut-out").true_probability_of("cc_human")
    assert s["true_probability"] != world("cut-out").true_probability_of("fsm")  # the driver's own, not the FSM's


# --- the default: the smoothed estimator, with the empirical estimate beside it --------------------------------


def _near_misses(n: int) -> pd.DataFrame:
    """Cut-ins of the world that do not collide but would with a 10 % shorter gap: a data set whose smoothed
    neighbourhoods collide often while no data point does."""
    import envs
    from scenario_risk.data import SyntheticWorld

    X = SyntheticWorld().sample(400_000, rng=5)
    closer = X.copy()
    closer[:, 3] *= 0.9
    near = ~envs.rollout(X)["collision"] & envs.rollout(closer)["collision"]
    assert near.sum() >= n
    return pd.DataFrame(X[near][:n], columns=["ego_speed", "cutin_speed", "lateral_speed", "distance"])


def test_default_is_the_smoothed_estimate_with_the_empirical_beside_it(capsys):
    import envs
    from scenario_risk.data import bundled

    rc, out, err = run_cli(["--json", "--quiet"], capsys)
    assert rc == 0, err
    s = json.loads(out)
    k = int(envs.rollout(bundled()[["ego_speed", "cutin_speed", "lateral_speed", "distance"]].to_numpy())
            ["collision"].sum())  # oracle: the data points run one batch through the fused rollout
    assert s["density"] == "smoothed" and s["estimator"].startswith("smoothed data")
    assert s["empirical"]["collisions"] == k and s["empirical"]["n"] == 2916
    assert s["empirical"]["probability"] == k / 2916 and s["ci_low"] <= s["probability"] <= s["ci_high"]
    assert s["target_met"] and (s["sim_rel_half_width"] <= 0.05 or s["sim_share"] <= 0.05) and s["warnings"] == []
    for key in ("probability", "std_error", "ci_low", "ci_high", "n_mc", "n_is"):
        assert key in s
    rc, out, err = run_cli(["--quiet"], capsys)
    assert rc == 0, err
    assert f"empirical (each of the 2916 cut-ins in the data simulated as it is): {k} of 2916 collide" in out
    assert "data and simulation together" in out and "warning" not in out


def test_default_warns_in_one_line_when_the_answer_and_the_empirical_disagree(tmp_path, capsys):
    path = tmp_path / "near.csv"
    _near_misses(120).to_csv(path, index=False)
    rc, out, err = run_cli(["--data", str(path), "--quiet"], capsys)
    assert rc == 0, err
    lines = [ln for ln in out.splitlines() if "warning:" in ln]
    assert len(lines) == 1 and "0 of 120 data points collide" in lines[0] and "disagree" in lines[0]
    assert "0 of 120 collide" in out
    rc, out, err = run_cli(["--data", str(path), "--quiet", "--json"], capsys)
    s = json.loads(out)
    assert s["ci_low"] > s["empirical"]["ci_high"] and len(s["warnings"]) == 1
    rc, out, err = run_cli(["--data", str(path), "--quiet", "--density", "kde"], capsys)  # the plain KDE too
    assert rc == 0, err
    assert any("disagree" in ln for ln in out.splitlines() if "warning:" in ln)


def test_no_empirical_skips_it_and_density_options_need_a_density(table, capsys):
    rc, out, err = run_cli(["--data", str(table), "--quiet", "--json", "--no-empirical"], capsys)
    assert rc == 0, err
    assert json.loads(out)["empirical"] is None
    rc, out, err = run_cli(["--data", str(table), *SMALL, "--json", "--no-empirical", "--bootstrap", "0"], capsys)
    assert rc == 0, err
    assert "empirical" not in json.loads(out)
    rc, out, err = run_cli(["--data", str(table), *SMALL, "--json", "--bootstrap", "0"], capsys)
    assert json.loads(out)["empirical"]["n"] == 600
    for flag in (["--method", "paper"], ["--n-is", "500"], ["--bootstrap", "3"], ["--max-simulations", "100"]):
        rc, out, err = run_cli(["--data", str(table), "--quiet", *flag], capsys)
        assert rc == 2 and len(err.strip().splitlines()) == 1 and flag[0] in err and "Traceback" not in err
    rc, out, err = run_cli(["--data", str(table), "--quiet", "--max-simulations", "100"], capsys)
    assert rc == 2 and "below one pass of the smoothed estimator" in err and "--n-mc" not in err


def test_default_with_the_fsm_as_a_policy_equals_the_fused_driver_exactly(table, capsys):
    # the vector env stepped by the FSM from Python and the fused rollout give identical outcomes, run for run
    common = ["--data", str(table), "--quiet", "--json", "--rel-error", "0.3"]
    rc, out, err = run_cli([*common, "--policy", "envs.fsm:FSM"], capsys)
    assert rc == 0, err
    policy = json.loads(out)
    rc, out, err = run_cli(common, capsys)
    fused = json.loads(out)
    for key in ("probability", "std_error", "ci_low", "ci_high", "n_simulations", "empirical"):
        assert policy[key] == fused[key], key
    assert policy["policy"] == "envs.fsm:FSM" and fused["policy"] == "fsm"
