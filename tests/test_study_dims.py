"""The study across dimensions (scenario_risk.study.dims): the dims-smoke preset end to end, its reproducibility and
resumption, the truth recomputed independently, the crossover rule on a planted table, and bad input."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from scenario_risk.study.dims import (DIMS_PRESETS, DimsFolder, DimsPreset, dims_seeds, get_dims_preset, run_dims,
                                      run_unit)

SMOKE = DIMS_PRESETS["dims-smoke"]


def _untimed(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=[c for c in df.columns if c.endswith("_s")])


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The dims-smoke study run uninterrupted in this process: (folder, table)."""
    out = tmp_path_factory.mktemp("dims") / "smoke"
    run = run_dims(SMOKE, out, workers=1, progress=False)
    assert run.complete and run.ran == SMOKE.n_units
    return out, run.table


def test_smoke_table_has_every_unit_and_answer(reference):
    _, table = reference
    assert SMOKE.n_units == len(SMOKE.dims) * len(SMOKE.sizes) * SMOKE.repetitions
    assert len(table) == SMOKE.n_units * 4
    assert set(table["estimator"]) == {"kde", "nf", "smoothed", "empirical"}
    assert table.groupby(["d", "n"]).ngroups == len(SMOKE.cells)
    dens = table[table["estimator"].isin(("kde", "nf"))]
    assert np.isfinite(dens[["loglik_test", "loglik_front", "probability"]].to_numpy()).all()
    assert (table["scenario"].map({"lead-braking": 4, "lead-braking-k8": 12}) == table["d"]).all()


def test_truth_computed_independently(reference):
    """The truth columns are the world's own: its log_prob mean on the same fresh draws (seeded by the unit's
    test_seed), its stored true P; the data are world.sample(n, data_seed); P / true P uses the stored truth."""
    from scenario_risk.data import world
    from scenario_risk.density import KDE
    from scenario_risk.study import metrics

    _, table = reference
    for (d, n, r), g in table.groupby(["d", "n", "repetition"]):
        w = world(g["scenario"].iloc[0])
        s = dims_seeds(SMOKE.seed, d, n, r)
        assert g["test_seed"].iloc[0] == s["test_seed"] and g["data_seed"].iloc[0] == s["data_seed"]
        T = w.sample(SMOKE.n_test, s["test_seed"])
        lp = w.log_prob(T)
        front = metrics.maximal(T) | metrics.maximal(-T)
        assert g["true_loglik_test"].iloc[0] == pytest.approx(lp.mean(), rel=1e-12)
        assert g["true_loglik_front"].iloc[0] == pytest.approx(lp[front].mean(), rel=1e-12)
        assert (g["true_probability"] == w.true_probability_of("fsm")).all()
        assert np.allclose(g["ratio"], g["probability"] / w.true_probability_of("fsm"), rtol=1e-14)
        kde_row = g[g["estimator"] == "kde"].iloc[0]
        kde = KDE().fit(w.sample(n, s["data_seed"]))
        assert kde_row["kde_bandwidth"] == pytest.approx(kde.bandwidth_, rel=1e-12)
        assert kde_row["loglik_test"] == pytest.approx(kde.log_prob(T).mean(), rel=1e-10)
        for _, row in g.iterrows():
            covers = row["ci_low"] <= row["true_probability"] <= row["ci_high"]
            assert bool(row["holds_truth"]) == covers
            p = row["probability"]
            assert row["abs_log_ratio"] == (abs(math.log(p / row["true_probability"])) if p > 0 else math.inf)


def test_common_random_numbers_across_d():
    """A repetition's d = 4 data are the first four columns of its d = 8 and d = 20 data, exactly; its d = 8 data the
    first eight of d = 20 to rounding (the leading block of a larger Cholesky factor)."""
    from scenario_risk.data import world

    s = dims_seeds(0, 4, 50, 1)
    assert s["data_seed"] == dims_seeds(0, 20, 50, 1)["data_seed"]
    assert s["flow_seed"] != dims_seeds(0, 20, 50, 1)["flow_seed"]
    X4 = world("lead-braking").sample(50, s["data_seed"])
    X8 = world("lead-braking-k4").sample(50, s["data_seed"])
    X20 = world("lead-braking-k16").sample(50, s["data_seed"])
    np.testing.assert_array_equal(X4, X8[:, :4])
    np.testing.assert_array_equal(X4, X20[:, :4])
    np.testing.assert_allclose(X8, X20[:, :8], rtol=1e-12, atol=1e-15)


def test_same_seed_same_rows(reference):
    _, table = reference
    d, n, r = SMOKE.units[-1]
    again = run_unit(SMOKE, d, n, r)
    mine = table[(table["d"] == d) & (table["n"] == n) & (table["repetition"] == r)].reset_index(drop=True)
    pd.testing.assert_frame_equal(_untimed(again), _untimed(mine), check_exact=True)
    other = run_unit(SMOKE.with_(seed=1), d, n, r)
    assert not np.array_equal(other["loglik_test"].to_numpy()[:2], mine["loglik_test"].to_numpy()[:2])


def test_resume_after_stop_equals_uninterrupted(reference, tmp_path):
    _, table = reference
    first = run_dims(SMOKE, tmp_path, workers=1, progress=False, max_units=3)
    assert (first.ran, first.complete) == (3, False)
    (tmp_path / "units" / ".f00_r000.parquet.99.tmp").write_bytes(b"half a file")  # an interrupted write
    second = run_dims(SMOKE, tmp_path, workers=1, progress=False)
    assert (second.skipped, second.ran, second.complete) == (3, SMOKE.n_units - 3, True)
    assert not list((tmp_path / "units").glob(".*.tmp"))
    pd.testing.assert_frame_equal(_untimed(second.table), _untimed(table), check_exact=True)
    third = run_dims(SMOKE, tmp_path, workers=1, progress=False)
    assert (third.skipped, third.ran) == (SMOKE.n_units, 0)


def test_another_study_in_the_folder_is_refused(reference, tmp_path):
    from scenario_risk.errors import InputError

    run_dims(SMOKE.with_(sizes=(60,), repetitions=1), tmp_path, workers=1, progress=False, max_units=1)
    with pytest.raises(InputError, match=r"preset.seed: 0 there, 3 here"):
        run_dims(SMOKE.with_(sizes=(60,), repetitions=1, seed=3), tmp_path, workers=1, progress=False)
    assert len(DimsFolder(tmp_path).done()) == 1
    fractions = tmp_path / "fractions"
    fractions.mkdir()
    (fractions / "study.json").write_text('{"preset": {"name": "quick"}}')
    with pytest.raises(InputError, match="holds a study over data fractions"):
        run_dims(SMOKE, fractions, workers=1, progress=False)


def _planted(nf_ahead_from: int) -> pd.DataFrame:
    """A study table where the NF's log-likelihood is 1 nat above the KDE's from d = nf_ahead_from on and 1 below
    before, with 6 repetitions of noise 0.1."""
    rng = np.random.default_rng(0)
    rows = []
    for d in (4, 8, 12, 20):
        for n in (300, 1000):
            for r in range(6):
                base = {"d": d, "n": n, "repetition": r, "scenario": f"s{d}", "true_loglik_test": 0.0,
                        "true_loglik_front": 0.0, "true_probability": 0.01, "n_front": 10, "n_test": 100}
                sign = 1.0 if d >= nf_ahead_from else -1.0
                for est, shift in (("kde", -sign), ("nf", sign), ("smoothed", np.nan), ("empirical", np.nan)):
                    ll = shift + 0.1 * rng.standard_normal() - 5.0
                    p = 0.01 * (1.0 + 0.05 * rng.standard_normal()) * (1.0 if est != "kde" else 1.0 + (d >= 12))
                    rows.append({**base, "estimator": est, "loglik_test": ll, "loglik_front": ll, "probability": p,
                                 "ratio": p / 0.01, "abs_log_ratio": abs(math.log(p / 0.01)),
                                 "holds_truth": True, "fit_s": 0.0, "risk_s": 0.0})
    return pd.DataFrame(rows)


def test_crossover_on_a_planted_table():
    from scenario_risk.study.dims_report import crossover, crossover_n, render, summarize_dims, winners

    summary = summarize_dims(_planted(12))
    assert crossover(summary, "loglik_test") == {300: 12, 1000: 12}
    w = winners(summary, "loglik_test")
    assert list(w[300]) == ["KDE**", "KDE**", "NF**", "NF**"]
    assert crossover(summarize_dims(_planted(4)), "loglik_test") == {300: 4, 1000: 4}
    assert crossover(summarize_dims(_planted(99)), "loglik_test") == {300: None, 1000: None}
    assert crossover(summary, "abs_log_ratio") == {300: 12, 1000: 12}  # the KDE's P doubles from d = 12 on
    assert crossover_n(summary, "loglik_test") == {4: None, 8: None, 12: 300, 20: 300}
    r = summary[(summary["metric"] == "loglik_test") & (summary["d"] == 4) & (summary["n"] == 300)].iloc[0]
    assert r["p_value"] == pytest.approx(2 / math.comb(12, 6)) and r["diff_median"] < -1.5
    identity = {"preset": {**get_dims_preset("dims-smoke").identity()["preset"], "dims": [4, 8, 12, 20],
                           "sizes": [300, 1000]}}
    text = render(summary, _planted(12), identity)
    assert "n = 300: NF at d = 12, 20, KDE at d = 4, 8" in text
    assert "d = 4: not at the largest n run; d = 8: not at the largest n run; d = 12: from n = 300 on" in text


def test_command_end_to_end(tmp_path, capsys):
    from scenario_risk.cli import main

    out = tmp_path / "cli"
    argv = ["study", "--preset", "dims-smoke", "--sizes", "60", "--dims", "4,12", "--out", str(out), "--quiet",
            "--workers", "1"]
    assert main(argv) == 0
    for name in ("report.md", "results.parquet", "summary.parquet", "study.json", "fig_dims_loglik.png",
                 "fig_dims_loglik.pdf", "fig_dims_gap.png", "fig_dims_risk.pdf"):
        assert (out / name).is_file(), name
    report = (out / "report.md").read_text()
    assert "## The answer" in report and "On the held-out log-likelihood, ahead with U test" in report
    table = pd.read_parquet(out / "results.parquet")
    assert sorted(table["n"].unique()) == [60] and len(table) == 2 * 2 * 4
    capsys.readouterr()
    assert main(["study", "--preset", "dims-smoke", "--report-only", "--out", str(out)]) == 0
    assert "4 units (0 run now, 4 resumed)" in capsys.readouterr().out


@pytest.mark.parametrize("argv, words", [
    (["--dims", "4,5"], "no lead-braking world with d = 5"),
    (["--dims", "8,4"], "dims must be increasing"),
    (["--sizes", "10"], "sizes must be increasing whole numbers >= 20"),
    (["--scenario", "cut-in"], "has a family of worlds for lead-braking only"),
    (["--policy", "m:x"], "--policy: the study across dimensions"),
])
def test_bad_input_is_one_line_and_writes_nothing(argv, words, tmp_path, capsys):
    from scenario_risk.cli import main

    out = tmp_path / "never"
    assert main(["study", "--preset", "dims-smoke", "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not out.exists()


def test_dims_options_need_a_dims_preset(tmp_path, capsys):
    from scenario_risk.cli import main

    assert main(["study", "--preset", "smoke", "--dims", "4,8", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--dims and --sizes are for the study across dimensions" in err[0]


def test_api_errors_are_value_errors():
    with pytest.raises(ValueError, match="d = 5"):
        DimsPreset(name="x", dims=(4, 5))
    with pytest.raises(ValueError, match="not a \\(d, n\\) of the design"):
        DimsPreset(name="x", skip=((4, 77),))
    with pytest.raises(ValueError, match="repetitions must be a positive"):
        DimsPreset(name="x", repetitions=0)
    with pytest.raises(ValueError, match="unknown preset"):
        get_dims_preset("dimz")
    p = DIMS_PRESETS["dims"]
    assert len(p.cells) == 16 and p.repetitions_of(20, 10_000) == 5 and p.repetitions_of(4, 300) == 6
    assert DimsPreset(name="x", skip=((12, 10_000),)).cells == [c for c in p.cells if c != (12, 10_000)]
    assert len(set(p.units)) == p.n_units == sum(p.repetitions_of(*c) for c in p.cells)


def test_a_grid_given_on_the_command_line_runs_whole():
    """--dims/--sizes run their grid with the preset's repetitions and none of its cuts (the cut cells of the dims
    preset run on their own so)."""
    from scenario_risk.cli import build_parser
    from scenario_risk.commands.study import _dims_preset

    args = build_parser().parse_args(["study", "--preset", "dims", "--dims", "8,12,20", "--sizes", "10000"])
    p = _dims_preset(args)
    assert p.cells == [(8, 10_000), (12, 10_000), (20, 10_000)] and p.n_units == 18
    assert _dims_preset(build_parser().parse_args(["study", "--preset", "dims"])) == DIMS_PRESETS["dims"]
