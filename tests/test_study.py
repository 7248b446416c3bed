"""The comparison study: metrics against brute force, seeds, plan, resumability, Dask against local, outputs."""

from __future__ import annotations

import os
import signal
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
              flow=(("n_init", 1), ("max_iter", 10), ("patience", 5)), max_rows=150, flow_group=2)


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
    assert len(p.fractions) == 30 and p.fractions[0] == pytest.approx(0.1) and p.fractions[-1] == pytest.approx(0.9237)
    # log-spaced; (0.9237 / 0.1)^(1/29) = 1.0797 (estimation.md's ratio 1.0826 would need 29 values)
    assert np.allclose(np.diff(np.log(p.fractions)), np.log(0.9237 / 0.1) / 29)
    assert (p.repetitions, p.n_mc, p.n_critical, p.n_is, p.flow, p.method) == (50, 10_000, 200, 10_000, (), "paper")
    with pytest.raises(InputError):
        Preset(name="bad", fractions=(0.5, 0.2), repetitions=2)
    with pytest.raises(InputError):
        Preset(name="bad", fractions=(0.5,), repetitions=2, flow=(("n_inits", 1),))
    with pytest.raises(InputError):
        get_preset("huge")


# -- running, resuming, distributing -------------------------------------------------------------------------


def test_reference_table(reference):
    t = reference.table
    assert reference.complete and len(t) == TINY.n_units * 2
    assert not t.duplicated(["fraction_index", "repetition", "estimator"]).any()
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
    assert first.ran == 1 and not first.complete and len(first.table) == 2  # the partial table so far
    (tmp_path / "units" / ".f01_r000.parquet.999.tmp").write_bytes(b"half-written")
    second = _run(X, world, tmp_path, workers=1, max_units=2)
    assert (second.skipped, second.ran) == (1, 2)
    folder = StudyFolder(tmp_path)
    # plan order: (f0: r0 r1), (f1: r0 r1), (f0: r2), ...; f0 r1 done, f1 r1 not: a half-done block
    assert folder.done() == {Unit(0, 0), Unit(0, 1), Unit(1, 0)}
    done_before = len(folder.done())
    last = _run(X, world, tmp_path, workers=1)
    assert last.complete and last.skipped == done_before
    pd.testing.assert_frame_equal(_comparable(last.table), _comparable(reference.table))
    again = _run(X, world, tmp_path, workers=1)
    assert again.ran == 0 and len(again.table) == len(reference.table)


def test_local_pool_and_dask_cluster_equal_in_process(data, reference, tmp_path):
    import distributed

    X, world = data
    pool = _run(X, world, tmp_path / "pool", workers=2)
    pd.testing.assert_frame_equal(_comparable(pool.table), _comparable(reference.table))
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None,
                                  silence_logs=50) as cluster:
        dask_run = _run(X, world, tmp_path / "dask", scheduler=cluster.scheduler_address)
    pd.testing.assert_frame_equal(_comparable(dask_run.table), _comparable(reference.table))


def test_other_study_in_same_folder_is_refused(data, reference, tmp_path):
    X, world = data
    _run(X, world, tmp_path, workers=1, max_units=1)
    with pytest.raises(InputError, match="different study"):
        run_study(TINY.with_(seed=1), X, tmp_path, world=world, progress=False, workers=1)


# -- tables, figures, report ---------------------------------------------------------------------------------


def test_summary_against_numpy(reference):
    t, s = reference.table, reference.summary
    assert len(s) == 2 * 3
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


def test_figures_and_report(reference, tmp_path):
    from scenario_risk.study.figures import write_figures
    from scenario_risk.study.report import render

    paths = write_figures(reference.summary, tmp_path)
    for png, pdf in paths.values():
        assert png.stat().st_size > 1000 and pdf.stat().st_size > 1000
    identity = {"preset": TINY.identity(), "data": {"name": "x", "rows": 150}, "truth": {"known_density": True}}
    text = render(reference.summary, reference.table, identity)
    assert "fig_risk.png" in text and "Findings" in text and "truth" in text
    kde = reference.summary.query("metric == 'loglik_test'")["kde_median"].iloc[0]
    assert f"{kde:.2f}" in text
    no_truth = reference.table.assign(true_loglik_test=np.nan, true_loglik_front=np.nan, true_probability=np.nan)
    text = render(summarize(no_truth), no_truth, {**identity, "truth": {"known_density": False}})
    assert "Against the truth" not in text and "true probability" not in text


# -- command line --------------------------------------------------------------------------------------------


def test_cli_bad_data_exits_2_without_output(tmp_path):
    from scenario_risk.cli import main

    bad = tmp_path / "bad.csv"
    bad.write_text("ego_speed,cutin_speed\n1,2\n")
    out = tmp_path / "out"
    assert main(["study", "--preset", "smoke", "--data", str(bad), "--out", str(out), "--quiet"]) == 2
    assert not out.exists()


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
    pd.testing.assert_frame_equal(_comparable(a), _comparable(b))
    assert (tmp_path / "killed" / "report.md").exists() and (tmp_path / "killed" / "fig_risk.pdf").exists()
