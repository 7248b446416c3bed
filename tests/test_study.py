"""The comparison study: metrics against brute force, seeds, plan, resumability, Dask against local, outputs."""

from __future__ import annotations

import os
import signal
import re
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from scenario_risk.errors import InputError
from scenario_risk.study import Preset, get_preset, run_study
from scenario_risk.study import metrics
from scenario_risk.study.results import TIMING_COLUMNS, StudyFolder, summarize
from scenario_risk.study.units import Unit, plan, split, unit_seeds

TINY = Preset(name="tiny", fractions=(0.3, 0.6), repetitions=3, n_mc=200, n_critical=10, n_is=200,
              flow=(("n_init", 1), ("max_iter", 10), ("patience", 5)), max_rows=150, flow_group=2, accurate_rel=0.3)


@pytest.fixture(scope="module")
def data():
    from scenario_risk.data import SyntheticWorld, bundled

    world = SyntheticWorld()
    return bundled().to_numpy(), world


def _run(X, world, out, **kw):
    return run_study(TINY, X, out, world=world, true_probability=world.true_probability,
                     true_std_error=world.true_std_error, progress=False, **kw)


def _comparable(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=list(TIMING_COLUMNS)).reset_index(drop=True)


def _assert_identical(a: pd.DataFrame, b: pd.DataFrame) -> None:
    """The README's "identical rows": every value equal, no tolerance (timings aside)."""
    pd.testing.assert_frame_equal(_comparable(a), _comparable(b), check_exact=True)


@pytest.fixture(scope="module")
def reference(data, tmp_path_factory):
    """The uninterrupted in-process run of TINY."""
    X, world = data
    return _run(X, world, tmp_path_factory.mktemp("ref"), workers=1)


# -- metrics -------------------------------------------------------------------------------------------------


def _brute_front(X):
    n = len(X)
    upper = [not any(all(X[j, k] > X[i, k] for k in range(X.shape[1])) for j in range(n) if j != i) for i in range(n)]
    lower = [not any(all(X[j, k] < X[i, k] for k in range(X.shape[1])) for j in range(n) if j != i) for i in range(n)]
    return np.array(upper) | np.array(lower)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pareto_front_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((700, 4))  # > one chunk of 512 rows
    X[:100] = np.round(X[:100])  # ties: strict dominance must not count equal coordinates
    assert np.array_equal(metrics.pareto_front(X), _brute_front(X))


def test_pareto_front_small_cases():
    X = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0], [1.0, 2.0], [1.0, 1.0]])
    # (1,1) twice: neither strictly dominates the other, but (0,0) < both and nothing beats (2,0)/(1,2)
    assert metrics.maximal(X).tolist() == [False, True, True, True, True]
    assert metrics.pareto_front(X[[0]]).tolist() == [True]


def test_mann_whitney():
    from scipy import stats

    rng = np.random.default_rng(3)
    a, b = rng.normal(0, 1, 20), rng.normal(1, 1, 25)
    assert metrics.mann_whitney(a, b) == pytest.approx(stats.mannwhitneyu(a, b).pvalue)
    assert metrics.mann_whitney([1.0, 1.0], [1.0, 1.0]) == 1.0
    assert np.isnan(metrics.mann_whitney([], [1.0]))


# -- seeds, splits, plan, presets ----------------------------------------------------------------------------


def test_unit_seeds_deterministic_and_distinct():
    seeds = [tuple(unit_seeds(0, Unit(f, r)).values()) for f in range(30) for r in range(50)]
    assert seeds == [tuple(unit_seeds(0, Unit(f, r)).values()) for f in range(30) for r in range(50)]
    flat = [s for t in seeds for s in t]
    assert len(set(flat)) == len(flat)
    assert unit_seeds(1, Unit(0, 0)) != unit_seeds(0, Unit(0, 0))


def test_split_is_a_partition():
    fit, test = split(2916, 0.1, seed=5)
    assert fit.size == 292 and test.size == 2916 - 292
    assert np.array_equal(np.sort(np.concatenate([fit, test])), np.arange(2916))
    f2, _ = split(2916, 0.1, seed=5)
    assert np.array_equal(fit, f2)


def test_plan_covers_every_unit_once_and_prefixes_cover_fractions():
    p = get_preset("paper").with_(flow_group=7)
    tasks = plan(p)
    units = [u for t in tasks for u in t.units]
    assert len(units) == len(set(units)) == 1500
    assert {t.fraction_index for t in tasks[:30]} == set(range(30))


def test_presets():
    p = get_preset("paper")
    # the paper's fractions: 0.1 x 1.08264^k, k = 0..29, i.e. logspace(-1, 0, 30), from 0.1 to 1.0
    assert np.array_equal(p.fractions, np.logspace(-1, 0, 30)) and p.fractions[-1] == 1.0
    assert np.allclose(np.diff(np.log(p.fractions)), np.log(1.08264), atol=1e-5)
    assert p.fractions[-2] == pytest.approx(0.9237, abs=1e-4)  # the last one with a test set
    assert (p.repetitions, p.n_mc, p.n_critical, p.n_is, p.flow, p.method) == (50, 10_000, 200, 10_000, (), "paper")
    assert p.accurate_rel == 0.03 and get_preset("quick").fractions[-1] == 1.0
    real = get_preset("real-quick")
    assert (real.data, real.lateral_speed, real.fractions) == ("tno", 1.0, get_preset("quick").fractions)
    with pytest.raises(InputError):
        Preset(name="bad", fractions=(0.5, 0.2), repetitions=2)
    with pytest.raises(InputError, match=r"\(0, 1\]"):
        Preset(name="bad", fractions=(0.5, 1.2), repetitions=2)
    with pytest.raises(InputError, match="lateral_speed"):
        Preset(name="bad", fractions=(0.5,), repetitions=2, lateral_speed=-1.0)
    with pytest.raises(InputError):
        Preset(name="bad", fractions=(0.5,), repetitions=2, flow=(("n_inits", 1),))
    with pytest.raises(InputError):
        get_preset("huge")


# -- running, resuming, distributing -------------------------------------------------------------------------


def test_reference_table(reference):
    t = reference.table
    assert reference.complete and len(t) == TINY.n_units * 4  # kde, nf, and the contenders smoothed, empirical
    assert not t.duplicated(["fraction_index", "repetition", "estimator"]).any()
    t = t[t["estimator"].isin(["kde", "nf"])].reset_index(drop=True)
    assert t["n_fit"].tolist() == [45] * 6 + [90] * 6
    assert np.all(t["n_fit"] + t["n_test"] == 150)
    for col in ("loglik_test", "loglik_front", "true_loglik_test", "probability", "std_error"):
        assert np.isfinite(t[col]).all(), col
    assert (t["n_front"] >= 2).all()
    # both estimators of a unit see the same split
    assert (t.groupby(["fraction_index", "repetition"])["true_loglik_test"].nunique() == 1).all()


def test_resume_after_stop_equals_uninterrupted(data, reference, tmp_path):
    """Stop after 1, then after 2 more units (mid-task: flow_group = 2), leave a stale temp file, resume."""
    X, world = data
    first = _run(X, world, tmp_path, workers=1, max_units=1)
    assert first.ran == 1 and not first.complete and len(first.table) == 4  # the partial table so far (4 answers)
    stale = tmp_path / "units" / ".f01_r000.parquet.999.tmp"
    stale.write_bytes(b"half-written")  # what an interrupted write leaves behind
    second = _run(X, world, tmp_path, workers=1, max_units=2)
    assert not stale.exists()  # the resume removed it
    assert (second.skipped, second.ran) == (1, 2)
    folder = StudyFolder(tmp_path)
    # plan order: (f0: r0 r1), (f1: r0 r1), (f0: r2), ...; f0 r1 done, f1 r1 not: a half-done block
    assert folder.done() == {Unit(0, 0), Unit(0, 1), Unit(1, 0)}
    done_before = len(folder.done())
    last = _run(X, world, tmp_path, workers=1)
    assert last.complete and last.skipped == done_before
    _assert_identical(last.table, reference.table)
    again = _run(X, world, tmp_path, workers=1)
    assert again.ran == 0 and len(again.table) == len(reference.table)


def test_local_pool_and_dask_cluster_equal_in_process(data, reference, tmp_path):
    import distributed

    X, world = data
    pool = _run(X, world, tmp_path / "pool", workers=2)
    _assert_identical(pool.table, reference.table)
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None,
                                  silence_logs=50) as cluster:
        dask_run = _run(X, world, tmp_path / "dask", scheduler=cluster.scheduler_address)
    _assert_identical(dask_run.table, reference.table)


def test_a_task_reports_its_stages_for_the_progress_display(data):
    from scenario_risk.study.units import Context, Task, run_task

    X, _ = data
    lines = []
    rows = run_task(Task(0, (0, 1)), Context(X=X[:150], preset=TINY), report=lines.append)
    assert len(rows) == 2
    assert lines[0] == "f00 r0-1: fitting 2 x 1 flow members"  # the long silent stage, named
    assert lines[1:] == ["f00 r0-1: risk of repetition 0", "f00 r0-1: the smoothed and empirical answers of "
                         "repetition 0", "f00 r0-1: risk of repetition 1",
                         "f00 r0-1: the smoothed and empirical answers of repetition 1"]


def test_other_study_in_same_folder_is_refused(data, reference, tmp_path):
    X, world = data
    _run(X, world, tmp_path, workers=1, max_units=1)
    with pytest.raises(InputError, match=r"different study \(preset\.seed: 0 there, 1 here\);"):
        run_study(TINY.with_(seed=1), X, tmp_path, world=world, true_probability=world.true_probability,
                  progress=False, workers=1)


# -- tables, figures, report ---------------------------------------------------------------------------------


def test_summary_against_numpy(reference):
    t, s = reference.table, reference.summary
    assert len(s) == 2 * 4  # 2 fractions x (2 log-likelihoods, paper P, accurate P)
    g = t[(t.fraction_index == 1) & (t.estimator == "nf")]["loglik_front"]
    row = s[(s.fraction_index == 1) & (s.metric == "loglik_front")].iloc[0]
    assert row["nf_median"] == pytest.approx(np.median(g))
    assert row["nf_q75"] == pytest.approx(np.quantile(g, 0.75))
    assert row["truth_median"] == pytest.approx(np.median(t[(t.fraction_index == 1) & (t.estimator == "nf")]
                                                          ["true_loglik_front"]))
    risk = s[s.metric == "probability"]
    assert np.allclose(risk["truth_median"], t["true_probability"].iloc[0])
    p = metrics.mann_whitney(t[(t.fraction_index == 0) & (t.estimator == "kde")]["probability"],
                             t[(t.fraction_index == 0) & (t.estimator == "nf")]["probability"])
    assert risk["p_value"].iloc[0] == pytest.approx(p)
    se = t[(t.fraction_index == 0) & (t.estimator == "nf")]["std_error"]
    assert risk["nf_se_median"].iloc[0] == pytest.approx(np.median(se))


def test_figures_and_report(reference, tmp_path):
    from scenario_risk.study.figures import write_figures
    from scenario_risk.study.report import render

    paths = write_figures(reference.summary, tmp_path)
    for png, pdf in paths.values():
        assert png.stat().st_size > 1000 and pdf.stat().st_size > 1000
    identity = {"preset": TINY.identity(), "data": {"name": "x", "rows": 150}, "truth": {"known_density": True}}
    text = render(reference.summary, reference.table, identity)
    assert "fig_risk.png" in text and "Findings" in text and "truth" in text
    assert text.index("In one sentence") < text.index("## Findings")  # the engineering finding first
    assert "Pareto-front test points.** The test points that no other" in text
    assert "2 / C(6, 3) = 0.1" in text  # 3 repetitions: the smallest attainable two-sided U-test p
    assert "accurate P" in text and "Density error" in text and "Estimator error" in text
    kde = reference.summary.query("metric == 'loglik_test'")["kde_median"].iloc[0]
    assert f"{kde:.2f}" in text
    no_accurate = reference.table.assign(accurate_probability=np.nan, accurate_std_error=np.nan)
    text = render(summarize(no_accurate), no_accurate, identity)
    assert "cannot say how much of that is the density" in text and "Estimator error" not in text
    no_truth = reference.table.assign(true_loglik_test=np.nan, true_loglik_front=np.nan, true_probability=np.nan)
    text = render(summarize(no_truth), no_truth, {**identity, "truth": {"known_density": False}})
    assert "Against the truth" not in text and "true probability" not in text


def test_u_test_minimum_p_and_holm():
    from scipy import stats

    from scenario_risk.study.report import holm, min_u_test_p

    assert min_u_test_p(4, 4) == pytest.approx(2 / 70)  # 0.029: the number
    assert stats.mannwhitneyu([5, 6, 7, 8], [1, 2, 3, 4]).pvalue == pytest.approx(min_u_test_p(4, 4))
    p = np.array([0.01, 0.04, 0.03, np.nan, 0.2])
    # Holm over the 4 finite p: 0.01 <= 0.05/4; next 0.03 > 0.05/3 stops
    assert holm(p).tolist() == [True, False, False, False, False]
    assert holm(np.array([0.001, 0.01, 0.02])).tolist() == [True, True, True]


def test_fraction_one_is_a_risk_only_unit(data, tmp_path):
    """At fraction 1 every row fits, there is no test set: NaN log-likelihoods, a risk, the same KDE each time."""
    X, world = data
    preset = TINY.with_(fractions=(0.5, 1.0), repetitions=2, flow_group=1)
    run = run_study(preset, X, tmp_path, world=world, true_probability=world.true_probability,
                    true_std_error=world.true_std_error, progress=False, workers=1)
    t = run.table
    full = t[(t.fraction == 1.0) & t.estimator.isin(["kde", "nf"])]
    assert (full.n_fit == 150).all() and (full.n_test == 0).all() and (full.n_front == 0).all()
    assert full[["loglik_test", "loglik_front", "true_loglik_test"]].isna().all().all()
    assert np.isfinite(full[["probability", "accurate_probability"]]).all().all()
    assert full.loc[full.estimator == "kde", "kde_bandwidth"].nunique() == 1  # deterministic: one fit
    s = run.summary
    assert np.isnan(s[(s.fraction == 1.0) & (s.metric == "loglik_test")]["kde_median"]).all()
    assert np.isfinite(s[(s.fraction == 1.0) & (s.metric == "accurate_probability")]["kde_median"]).all()


def test_contenders_answer_from_the_fit_part_against_the_truth(reference, data):
    """smoothed and empirical rows: one each per unit, the empirical count that of the fit part's own runs."""
    import envs
    from scenario_risk.study.report import world_table
    from scenario_risk.study.units import split, unit_seeds
    from scenario_risk.study.units import Unit

    X, world = data
    X = X[: TINY.max_rows]  # the study's rows
    t = reference.table
    for c in ("smoothed", "empirical"):
        g = t[t.estimator == c]
        assert len(g) == TINY.n_units and np.isnan(g["loglik_test"]).all()
        assert ((g["ci_low"] <= g["probability"]) & (g["probability"] <= g["ci_high"])).all()
    row = t[(t.estimator == "empirical")].iloc[0]
    unit = Unit(int(row.fraction_index), int(row.repetition))
    fit, _ = split(len(X), TINY.fractions[unit.fraction_index], unit_seeds(TINY.seed, unit)["split_seed"], 4)
    assert row.collisions_mc == int(envs.rollout(X[fit])["collision"].sum())  # oracle: the fit part, run as it is
    assert row.probability == row.collisions_mc / fit.size
    table = world_table(t)
    assert table is not None and "smoothed data" in table and "empirical (k of n)" in table


def test_accurate_p_columns(reference):
    t = reference.table
    t = t[t["estimator"].isin(["kde", "nf"])]
    assert t["accurate_target_met"].all() and (t["accurate_runs"] > 0).all()
    p = t["accurate_probability"]
    assert ((t["accurate_ci_low"] <= p) & (p <= t["accurate_ci_high"])).all()
    half = (t["accurate_ci_high"] - t["accurate_ci_low"]) / 2
    assert (half <= 0.3 * t["accurate_probability"]).all()  # TINY's accurate_rel


def test_accurate_p_of_a_unit_is_its_own_crude_mc(data, reference):
    """The table's accurate P is study.accurate on the unit's KDE with the unit's seed (recomputed here)."""
    from scenario_risk.density.kde import KDE
    from scenario_risk.study.accurate import accurate_probability, runs_needed

    X, _ = data
    X = X[:150]
    row = reference.table.query("fraction_index == 0 and repetition == 1 and estimator == 'kde'").iloc[0]
    fit, _ = split(150, TINY.fractions[0], int(row["split_seed"]))
    first = int(min(100_000, max(1000, runs_needed(row["probability"], 0.3) // 2)))
    a = accurate_probability(KDE().fit(X[fit]), np.random.default_rng(int(row["accurate_seed_kde"])),
                             rel_half_width=0.3, first_runs=first)
    assert (a.probability, a.runs) == (row["accurate_probability"], row["accurate_runs"])


def test_real_tno_data_at_a_fixed_lateral_speed(tmp_path):
    from scenario_risk.data import tno
    from scenario_risk.fixed_lateral_speed import REDUCED_NAMES

    X = tno()[list(REDUCED_NAMES)].to_numpy()
    preset = TINY.with_(fractions=(0.5,), repetitions=2, flow_group=2, max_rows=None, lateral_speed=1.0,
                        n_mc=2000, n_critical=40, n_is=2000)
    run = run_study(preset, X, tmp_path, progress=False, workers=1)
    t = run.table
    assert len(t) == 8 and (t.n_data == 297).all()  # 2 units x (kde, nf, smoothed, empirical)
    t = t[t.estimator.isin(["kde", "nf"])]
    assert np.isfinite(t[["loglik_test", "probability", "accurate_probability"]]).all().all()
    assert (t["accurate_probability"] > 0).all() and t["true_probability"].isna().all()
    ident = __import__("json").loads((tmp_path / "study.json").read_text())
    assert "1 m/s" in ident["data"]["lateral_speed"] and ident["preset"]["lateral_speed"] == 1.0
    with pytest.raises(InputError, match="3 columns"):
        run_study(preset, np.c_[X, X[:, :1]], tmp_path / "other", progress=False, workers=1)


def test_a_policy_through_the_vector_env_gives_the_fsm_study_exactly(data, tmp_path):
    # oracle: the FSM stepped from Python through the vector env gives outcomes identical to the fused rollout,
    # so a study with policy envs.fsm:FSM must reproduce the FSM study's risk and accurate-P columns exactly
    X, world = data
    preset = TINY.with_(fractions=(0.6,), repetitions=2, estimators=("kde",))
    fsm = run_study(preset, X, tmp_path / "fsm", progress=False, workers=1).table
    pol = run_study(preset.with_(policy="envs.fsm:FSM"), X, tmp_path / "policy", progress=False, workers=1).table
    cols = ["probability", "std_error", "ci_low", "ci_high", "collisions_mc", "collisions_is", "accurate_probability",
            "accurate_runs", "loglik_test"]
    pd.testing.assert_frame_equal(fsm[cols].reset_index(drop=True), pol[cols].reset_index(drop=True),
                                  check_exact=True)
    ident = __import__("json").loads((tmp_path / "policy" / "study.json").read_text())
    assert ident["preset"]["policy"] == "envs.fsm:FSM"
    with pytest.raises(InputError, match="module:attribute"):
        TINY.with_(policy="envs.fsm.FSM")


def test_study_policy_on_the_command_line(tmp_path, capsys):
    from scenario_risk.cli import main

    out = tmp_path / "s"
    assert main(["study", "--preset", "smoke", "--policy", "no_such_module:X", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "no_such_module" in err and not out.exists()
    assert main(["study", "--preset", "smoke", "--policy", "envs.fsm:FSM", "--truth", "synthetic", "--out",
                 str(out), "--quiet"]) == 2
    assert "true P is the FSM's" in capsys.readouterr().err and not out.exists()


# -- command line --------------------------------------------------------------------------------------------


def test_cli_bad_data_exits_2_without_output(tmp_path):
    from scenario_risk.cli import main

    bad = tmp_path / "bad.csv"
    bad.write_text("ego_speed,cutin_speed\n1,2\n")
    out = tmp_path / "out"
    assert main(["study", "--preset", "smoke", "--data", str(bad), "--out", str(out), "--quiet"]) == 2
    assert not out.exists()


def test_cli_three_column_table_says_what_to_do(tmp_path, capsys):
    from scenario_risk.cli import main
    from scenario_risk.data.bundled_set import TNO_CSV

    out = tmp_path / "out"
    assert main(["study", "--preset", "smoke", "--data", str(TNO_CSV), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--lateral-speed" in err and not out.exists()


@pytest.mark.parametrize("extra, message", [
    ([], "bundled synthetic set has its own lateral speeds"),
    (["--data", "BUNDLED"], "has its own lateral_speed column"),
    (["--truth", "synthetic", "--data", "TNO"], "no truth for a study at a fixed lateral speed"),
])
def test_cli_lateral_speed_refusals(tmp_path, capsys, extra, message):
    from scenario_risk.cli import main
    from scenario_risk.data.bundled_set import BUNDLED_CSV, TNO_CSV

    extra = [{"BUNDLED": str(BUNDLED_CSV), "TNO": str(TNO_CSV)}.get(a, a) for a in extra]
    out = tmp_path / "out"
    assert main(["study", "--preset", "smoke", "--lateral-speed", "1.0", "--out", str(out), "--quiet", *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and not out.exists()
    with pytest.raises(SystemExit):
        main(["study", "--preset", "smoke", "--lateral-speed", "-1", "--out", str(out)])


def test_cli_unreachable_scheduler_fails_fast_in_one_line(tmp_path):
    out = tmp_path / "out"
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "scenario_risk", "study", "--preset", "smoke", "--quiet", "--out",
                        str(out), "--scheduler", "tcp://127.0.0.1:1"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "tcp://127.0.0.1:1" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()
    from scenario_risk.study.runner import CONNECT_TIMEOUT_S

    assert time.perf_counter() - t < CONNECT_TIMEOUT_S + 25  # the connect timeout plus start-up, not 30 s of retries


def _as_a_terminal_job() -> None:
    """In the child before exec: SIGINT as a terminal's foreground job has it (default action, not blocked), so
    that the test does not depend on what the test process inherited or set (an ignored SIGINT passes on through
    exec, and Python then installs no KeyboardInterrupt handler)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


@pytest.mark.slow
def test_cli_ctrl_c_says_how_to_resume(tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "scenario_risk", "study", "--preset", "smoke", "--workers", "1", "--quiet",
           "--out", str(out)]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, preexec_fn=_as_a_terminal_job)
    deadline = time.time() + 240
    # interrupt as soon as the folder is accepted (its manifest written): the whole smoke study takes a few
    # seconds, so waiting for a first unit file let it finish before the signal on a fast machine
    while time.time() < deadline and not (out / "study.json").exists():
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    saved = len(list((out / "units").glob("f*.parquet"))) if (out / "units").is_dir() else 0
    assert proc.returncode == 130, err
    assert f"{saved} of 4 units are saved" in err and f"same --out {out}" in err and "Traceback" not in err


@pytest.mark.slow
def test_cli_killed_study_resumes_to_the_same_table(tmp_path):
    """A real kill: SIGKILL the command once two unit files exist, rerun, compare with an uninterrupted run."""
    cmd = [sys.executable, "-m", "scenario_risk", "study", "--preset", "smoke", "--workers", "2", "--quiet"]
    subprocess.run(cmd + ["--out", str(tmp_path / "ref")], check=True, timeout=300)
    proc = subprocess.Popen(cmd + ["--out", str(tmp_path / "killed")], start_new_session=True)
    units = tmp_path / "killed" / "units"
    deadline = time.time() + 240
    while time.time() < deadline and len(list(units.glob("f*.parquet"))) < 2:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the command and its worker processes, like a lost machine
    proc.wait()
    n_done = len(list(units.glob("f*.parquet")))
    assert 2 <= n_done < 4
    subprocess.run(cmd + ["--out", str(tmp_path / "killed")], check=True, timeout=300)
    a = pd.read_parquet(tmp_path / "ref" / "results.parquet")
    b = pd.read_parquet(tmp_path / "killed" / "results.parquet")
    _assert_identical(a, b)
    assert (tmp_path / "killed" / "report.md").exists() and (tmp_path / "killed" / "fig_risk.pdf").exists()


def test_report_marks_an_accurate_p_short_of_its_target(reference):
    from scenario_risk.study.report import render

    t = reference.table.copy()
    t.loc[t.index[t.estimator == "kde"][0], "accurate_target_met"] = False
    identity = {"preset": TINY.identity(), "data": {"name": "x", "rows": 150}, "truth": {"known_density": True}}
    text = render(summarize(t), t, identity)
    assert "short of its target** in 1 of 12 rows" in text and "*" in text.split("## Collision probability")[-1]


def test_cli_report_only_reports_the_folders_own_study(tmp_path, capsys):
    """--report-only runs nothing and reports the study the folder holds, even under another preset's name: the
    tables it writes equal those of a run of that study (summarize of its units), and its report names its preset."""
    from scenario_risk.cli import main

    out = tmp_path / "s"
    assert main(["study", "--preset", "smoke", "--out", str(out), "--quiet", "--max-units", "1"]) == 0
    units = sorted(p.name for p in (out / "units").iterdir())
    (out / "report.md").unlink()
    capsys.readouterr()
    assert main(["study", "--preset", "quick", "--seed", "7", "--out", str(out), "--quiet", "--report-only"]) == 0
    captured = capsys.readouterr()
    assert "holds a study of preset smoke" in captured.err
    assert "1 of 4 units reported" in captured.out
    assert sorted(p.name for p in (out / "units").iterdir()) == units  # nothing ran
    table = pd.read_parquet(out / "results.parquet")
    pd.testing.assert_frame_equal(pd.read_parquet(out / "summary.parquet"), summarize(table), check_exact=True)
    assert "smoke" in (out / "report.md").read_text()


def test_cli_report_only_without_a_study_exits_2(tmp_path, capsys):
    from scenario_risk.cli import main

    out = tmp_path / "empty"
    assert main(["study", "--preset", "smoke", "--out", str(out), "--quiet", "--report-only"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "holds no study" in err and not out.exists()


def test_the_study_reports_one_wall_time(tmp_path):
    """The report and the command's last line give the same wall time, from the command's start (imports included)
    to its tables; the clock around the process adds only the interpreter's start and the figures and report."""
    out = tmp_path / "out"
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "scenario_risk", "study", "--preset", "smoke", "--workers", "1",
                        "--quiet", "--out", str(out)], capture_output=True, text=True, timeout=600)
    clock = time.perf_counter() - t
    assert r.returncode == 0, r.stderr
    printed = re.search(r" in (\d+) s \(as the report says\)", r.stdout).group(1)
    reported = re.search(r"Wall time of this call: (\d+) s", (out / "report.md").read_text()).group(1)
    assert printed == reported
    assert int(printed) <= clock + 0.5


def test_the_world_table_per_fraction_and_its_figure(tmp_path):
    """Per fraction and contender: the median of P / true P and the share of intervals holding the truth, against
    a table whose answers are chosen by hand; the figure is written where there are contenders, not otherwise."""
    from scenario_risk.study.figures import write_world_figure
    from scenario_risk.study.report import world_by_fraction

    rows = []
    for fraction, ps in ((0.1, (0.5, 1.0, 3.0)), (1.0, (1.0, 1.5, 2.0))):
        for rep, p in enumerate(ps):
            for est, width in (("kde", 0.1), ("smoothed", 2.5)):
                rows.append({"fraction": fraction, "repetition": rep, "estimator": est, "probability": p,
                             "ci_low": p / (1 + width), "ci_high": p * (1 + width), "true_probability": 1.0})
    table = pd.DataFrame(rows)
    text = world_by_fraction(table).splitlines()
    assert text[2] == "| 10 % | 1.00 (33 %) | 1.00 (100 %) |"  # kde covers 1 only at p = 1; smoothed always
    assert text[3] == "| 100 % | 1.50 (33 %) | 1.50 (100 %) |"  # p = 2 with width 2.5: [0.57, 7] holds 1
    assert write_world_figure(table, tmp_path)[0].stat().st_size > 10_000
    assert world_by_fraction(table[table["estimator"] == "kde"]) is None
    assert write_world_figure(table[table["estimator"] == "kde"], tmp_path / "none") is None
