"""`scenario-risk rate`: the rates it prints are rate x P of the estimator's own answer; the bias-aware total is the
default; bad input is one line, exit 2, nothing written.

Calls that do not test the bias-aware total pass --no-bias-aware: it costs 3 x --smoothed more KDE fits."""

from __future__ import annotations

import contextlib
import io
import json
import re

import pytest

from scenario_risk import cli


def run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            rc = cli.main(argv)
        except SystemExit as exc:
            rc = exc.code
    return rc, out.getvalue(), err.getvalue().strip().splitlines()


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("rate") / "fsm"
    rc, stdout, _ = run(["rate", "--driver", "fsm", "--bootstrap", "3", "--no-bias-aware", "--json", "--quiet",
                         "--out", str(out)])
    assert rc == 0
    return json.loads(stdout), out


def test_rates_are_the_stated_rate_times_the_estimators_own_p(result):
    from scenario_risk import KDE, Assessor
    from scenario_risk.data import bundled, parameters
    from scenario_risk.rate.rates import stated_rate

    summary, _ = result
    X = parameters(bundled())
    est = Assessor().estimate(KDE().fit(X), seed=0)
    row = summary["per_event"][0]
    assert row["collision"]["probability"] == est.probability  # the same estimate, exactly
    assert 0 < row["injury"]["probability"] < row["collision"]["probability"]
    for unit in ("hour", "km"):
        t = summary["totals"][f"fsm/collision/{unit}"]
        assert t["expected"] == stated_rate("cut-in", unit).rate * est.probability
        assert t["ci_low"] < t["expected"] < t["ci_high"]
        assert sum(t["parts"].values()) == pytest.approx(t["variance"], rel=1e-12)
    assert summary["human"]["rate"] == pytest.approx(15237 / 214e9)


def test_out_folder_holds_the_summary_and_both_figures(result):
    summary, out = result
    assert sorted(p.name for p in out.iterdir()) == ["impact_speeds.png", "rates.json", "rates.png"]
    on_disk = json.loads((out / "rates.json").read_text())
    assert on_disk["totals"] == summary["totals"]
    assert "totals_bias_aware" not in summary and "totals_bias_aware" not in on_disk  # --no-bias-aware


@pytest.mark.parametrize("argv, message", [
    (["rate", "--driver", "robot"], "unknown driver robot"),
    (["rate", "--driver", "fsm", "--scenarios", "merge"], "unknown scenario merge"),
    (["rate", "--driver", "fsm", "--scenarios", "cut-out"], "no stated exposure rate for cut-out (cut-out: no cited"),
    (["rate", "--driver", "fsm", "--scenarios", "lead-braking"], "lead-braking: no cited rate"),
    (["rate", "--driver", "all", "--scenarios", "cut-in,lead-braking,cut-out"],
     "no stated exposure rate for lead-braking, cut-out ("),
    (["rate", "--driver", "fsm", "--scenarios", "cut-out", "--data", "x.csv"], "--data FILE --highd DIR counts one"),
    (["rate", "--driver", "fsm", "--bootstrap", "1"], "expected a whole number >= 2"),
    (["rate", "--driver", "fsm", "--data", "/no/such.csv"], "/no/such.csv"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, argv, message):
    out = tmp_path / "res"
    rc, stdout, err = run(argv + ["--out", str(out), "--quiet"])
    assert rc == 2 and len(err) == 1 and err[0].startswith("scenario-risk rate: error:") and message in err[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_an_out_path_that_is_a_file_is_refused_before_any_work(tmp_path):
    f = tmp_path / "x"
    f.write_text("keep")
    rc, _, err = run(["rate", "--driver", "fsm", "--out", str(f)])
    assert rc == 2 and "exists and is not a folder" in err[0] and f.read_text() == "keep"


def test_text_output_names_the_sources(tmp_path):
    rc, stdout, _ = run(["rate", "--driver", "rss", "--bootstrap", "2", "--no-bias-aware", "--quiet"])
    assert rc == 0
    assert "Malliaris" in stdout and "police-recorded" in stdout and "Garwood" in stdout
    assert not re.search(r"\bnan\b|\binf\b", stdout.lower())


def test_highd_recordings_with_no_event_give_an_explicit_zero_bound(tmp_path):
    from scenario_risk.rate.exposure import ExposureRate
    from tests.helpers.highd_exposure_recordings import constant_speed_recording

    (tmp_path / "highd").mkdir()
    km, hours = constant_speed_recording(tmp_path / "highd", 1, [30.0, 28.0], [600, 500])
    empty = tmp_path / "cutins.csv"
    empty.write_text("ego_speed,cutin_speed,lateral_speed,distance\n")
    rc, stdout, err = run(["rate", "--driver", "fsm,rss", "--data", str(empty), "--highd", str(tmp_path / "highd"),
                           "--json", "--quiet"])  # the default (bias-aware): no fit, so nothing to correct
    assert rc == 0, err
    s = json.loads(stdout)
    t = s["totals"]["rss/collision/km"]
    assert t["expected"] == 0.0 and t["ci_low"] == 0.0
    assert t["ci_high"] == pytest.approx(ExposureRate(0, km, "km").upper_bound(0.975))
    assert s["exposure"]["cut-in/hour"]["exposure"] == pytest.approx(hours)


def test_highd_needs_the_extracted_events(tmp_path):
    rc, _, err = run(["rate", "--driver", "fsm", "--highd", str(tmp_path)])
    assert rc == 2 and "--highd DIR needs --data FILE" in err[0]


def test_highd_exposure_turns_the_extracted_count_into_the_rate(tmp_path):
    from scenario_risk.data import bundled
    from tests.helpers.highd_exposure_recordings import constant_speed_recording

    (tmp_path / "highd").mkdir()
    km, hours = constant_speed_recording(tmp_path / "highd", 4, [30.0, 25.0], [900, 700])
    data = tmp_path / "cutins.csv"
    bundled().iloc[:400].to_csv(data, index=False)
    rc, stdout, err = run(["rate", "--driver", "reg157", "--data", str(data), "--highd", str(tmp_path / "highd"),
                           "--bootstrap", "2", "--no-bias-aware", "--json", "--quiet"])
    assert rc == 0, err
    s = json.loads(stdout)
    p = s["per_event"][0]["collision"]["probability"]
    assert s["exposure"]["cut-in/hour"]["rate"] == 400 / hours
    assert s["totals"]["reg157/collision/km"]["expected"] == pytest.approx(400 / km * p, rel=1e-12)


BIAS_ARGS = ["rate", "--driver", "fsm", "--bootstrap", "2", "--smoothed", "3", "--quiet"]


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """The default call (which is the bias-aware one), writing to a folder of its own."""
    base = tmp_path_factory.mktemp("bias")
    rc, stdout, err = run(BIAS_ARGS + ["--out", str(base / "default")])
    assert rc == 0, err
    return {"default": (stdout, base / "default")}


def test_the_bias_aware_total_is_the_default_of_the_parser():
    from scenario_risk.cli import build_parser

    parse = build_parser().parse_args
    assert parse(["rate", "--driver", "fsm"]).bias_aware is True
    assert parse(["rate", "--driver", "fsm", "--bias-aware"]).bias_aware is True
    assert parse(["rate", "--driver", "fsm", "--no-bias-aware"]).bias_aware is False


def test_the_default_prints_and_writes_the_bias_aware_total(default_run):
    text, folder = default_run["default"]
    assert re.search(r"^fsm +bias-aware +\d", text, re.M)
    assert "--no-bias-aware skipped it" not in text
    aware = json.loads((folder / "rates.json").read_text())["totals_bias_aware"]
    assert sorted(aware) == sorted(f"fsm/{k}/{u}" for k in ("collision", "injury") for u in ("hour", "km"))


def test_no_bias_aware_leaves_the_bias_aware_total_out_and_the_plain_one_as_it_was(default_run, tmp_path):
    rc, text, err = run(BIAS_ARGS + ["--no-bias-aware", "--out", str(tmp_path / "res")])
    assert rc == 0, err
    assert not re.search(r"bias-aware +\d", text)
    note = [line for line in text.splitlines() if "--no-bias-aware" in line]
    assert len(note) == 1 and "nor its smoothing bias (no bias-aware total: --no-bias-aware skipped it)" in note[0]
    plain = json.loads((tmp_path / "res" / "rates.json").read_text())
    default = json.loads((default_run["default"][1] / "rates.json").read_text())
    assert "totals_bias_aware" not in plain
    assert plain["totals"] == default["totals"] and plain["per_event"] == default["per_event"]  # the option adds
    # the figure without the bias-aware markers is another figure (the plain parts are the same, above)
    assert (tmp_path / "res" / "rates.png").read_bytes() != (default_run["default"][1] / "rates.png").read_bytes()


def test_help_names_both_spellings_and_the_flag_still_parses():
    rc, stdout, _ = run(["rate", "--help"])
    assert rc == 0 and "--bias-aware, --no-bias-aware" in stdout
    from scenario_risk.cli import build_parser

    parse = build_parser().parse_args
    assert parse(["rate", "--driver", "fsm"]).bias_aware is True
    assert parse(["rate", "--driver", "fsm", "--bias-aware"]).bias_aware is True
    assert parse(["rate", "--driver", "fsm", "--no-bias-aware"]).bias_aware is False


def test_no_collision_by_default_gives_the_plain_bound_not_an_error(tmp_path):
    # a world of harmless cut-ins (the cut-in vehicle 15 m/s faster, 70 m ahead): no collision, nothing to correct on
    # the log scale, so the bias-aware total is the plain bound [0, U] (DriverScenario.bias_term): no error
    import numpy as np
    import pandas as pd

    rng = np.random.default_rng(15)
    X = np.array([25.0, 40.0, 0.3, 70.0]) + rng.normal(0.0, [0.5, 0.5, 0.05, 0.5], (20, 4))
    data = tmp_path / "safe.csv"
    pd.DataFrame(X, columns=["ego_speed", "cutin_speed", "lateral_speed", "distance"]).to_csv(data, index=False)
    rc, stdout, err = run(["rate", "--driver", "fsm", "--data", str(data), "--bootstrap", "2", "--smoothed", "2",
                           "--json", "--quiet"])
    assert rc == 0, err
    s = json.loads(stdout)
    assert s["per_event"][0]["collision"]["probability"] == 0.0
    assert s["totals_bias_aware"] == s["totals"]
    t = s["totals_bias_aware"]["fsm/collision/km"]
    assert t["expected"] == 0.0 and t["ci_low"] == 0.0 and t["ci_high"] > 0.0


def test_bias_aware_totals_correct_the_kdes_upward_smoothing_bias(default_run):
    # the KDE of the bundled cut-ins puts about twice the world's P on collisions (docs/assess.md): the smoothed bootstrap
    # sees that and corrects downwards
    s = json.loads((default_run["default"][1] / "rates.json").read_text())
    plain, aware = s["totals"]["fsm/collision/km"], s["totals_bias_aware"]["fsm/collision/km"]
    assert 0 < aware["expected"] < plain["expected"]
    assert aware["ci_low"] < aware["expected"] < aware["ci_high"]
    from scenario_risk import KDE, Assessor
    from scenario_risk.data import bundled, parameters

    assert s["per_event"][0]["collision"]["probability"] == Assessor().estimate(
        KDE().fit(parameters(bundled())), seed=0).probability


def test_highd_recording_with_a_zero_duration_is_exit_2_and_nothing_written(tmp_path):
    import pandas as pd

    from tests.helpers.highd_exposure_recordings import constant_speed_recording

    (tmp_path / "highd").mkdir()
    constant_speed_recording(tmp_path / "highd", 1, [30.0], [300])
    meta = tmp_path / "highd" / "01_recordingMeta.csv"
    rec = pd.read_csv(meta)
    rec["duration"] = 0.0
    rec.to_csv(meta, index=False)
    data = tmp_path / "cutins.csv"
    data.write_text("ego_speed,cutin_speed,lateral_speed,distance\n")
    out = tmp_path / "res"
    rc, _, err = run(["rate", "--driver", "fsm", "--data", str(data), "--highd", str(tmp_path / "highd"),
                      "--out", str(out)])
    assert rc == 2 and len(err) == 1 and "column duration: must be > 0 s, got 0" in err[0]
    assert not out.exists()


def test_the_sum_over_scenario_types_is_the_per_type_sum(monkeypatch):
    # a test-only rate for lead-braking (none is cited, rates.json "uncited"): the command fits each type's own
    # bundled data, and its summed total is the sum of the single-type totals (independent types: variances add)
    import copy

    from scenario_risk import KDE, Assessor
    from scenario_risk.commands.common import load_parameters
    from scenario_risk.rate import rates

    table = copy.deepcopy(rates._table())
    table["uncited"].pop("lead-braking")
    table["scenarios"]["lead-braking"] = {u: {"events": 50, "exposure": e, "counts": "test only", "source": "test",
                                              "short": "test"} for u, e in (("hour", 10.0), ("km", 700.0))}
    monkeypatch.setattr(rates, "_table", lambda: table)
    base = ["rate", "--driver", "fsm", "--bootstrap", "2", "--no-bias-aware", "--json", "--quiet", "--scenarios"]
    single, both = {}, None
    for s in ("cut-in", "lead-braking", "cut-in,lead-braking"):
        rc, stdout, err = run(base + [s])
        assert rc == 0, err
        single[s] = json.loads(stdout)
    both = single.pop("cut-in,lead-braking")
    assert [r["scenario"] for r in both["per_event"]] == ["cut-in", "lead-braking"]
    p_lb = Assessor(scenario="lead-braking", driver="fsm").estimate(
        KDE().fit(load_parameters(None, "rate", "lead-braking")), seed=0).probability
    assert both["per_event"][1]["collision"]["probability"] == p_lb  # its own data, not the cut-ins
    for key, t in both["totals"].items():
        parts = [single[s]["totals"][key] for s in ("cut-in", "lead-braking")]
        assert t["expected"] == pytest.approx(sum(x["expected"] for x in parts), rel=1e-12)
        assert t["variance"] == pytest.approx(sum(x["variance"] for x in parts), rel=1e-12)
        assert sum(t["parts"].values()) == pytest.approx(t["variance"], rel=1e-12)
    unit_rate = 50 / 700.0
    assert single["lead-braking"]["totals"]["fsm/collision/km"]["expected"] == pytest.approx(unit_rate * p_lb,
                                                                                             rel=1e-12)


def test_a_scenario_without_a_stated_rate_is_counted_in_the_users_highd_recordings(tmp_path):
    from scenario_risk.rate.exposure import ExposureRate
    from tests.helpers.highd_exposure_recordings import constant_speed_recording

    (tmp_path / "highd").mkdir()
    km, hours = constant_speed_recording(tmp_path / "highd", 1, [30.0, 28.0], [600, 500])
    empty = tmp_path / "brakings.csv"
    empty.write_text("ego_speed,gap,deceleration,speed_drop\n")
    rc, stdout, err = run(["rate", "--driver", "fsm", "--scenarios", "lead-braking", "--data", str(empty),
                           "--highd", str(tmp_path / "highd"), "--json", "--quiet"])
    assert rc == 0, err
    s = json.loads(stdout)
    assert s["scenarios"] == ["lead-braking"] and s["exposure"]["lead-braking/km"]["exposure"] == pytest.approx(km)
    t = s["totals"]["fsm/collision/km"]
    assert t["expected"] == 0.0 and t["ci_high"] == pytest.approx(ExposureRate(0, km, "km").upper_bound(0.975))


def test_smoothed_total_is_the_rate_times_the_smoothed_p_and_the_empirical_count(result):
    import envs
    from scenario_risk.assessor import Assessor
    from scenario_risk.data import bundled, parameters
    from scenario_risk.rate.rates import stated_rate
    from scenario_risk.smoothed import smoothed_estimate

    summary, _ = result
    X = parameters(bundled())
    a = Assessor()
    est = smoothed_estimate(a.simulate, X, valid=a.valid, seed=0)  # what `assess` prints by default
    row = summary["per_event_smoothed"][0]
    assert row["collision"]["probability"] == est.probability  # the same estimate, exactly
    assert 0 < row["injury"]["probability"] < row["collision"]["probability"]
    assert row["empirical"]["collisions"] == int(envs.rollout(X)["collision"].sum())
    for unit in ("hour", "km"):
        t = summary["totals_smoothed"][f"fsm/collision/{unit}"]
        assert t["expected"] == stated_rate("cut-in", unit).rate * est.probability
        assert t["ci_low"] < t["expected"] < t["ci_high"]
        from scenario_risk.rate.propagated import propagated_interval

        assert (t["ci_low"], t["ci_high"]) == propagated_interval(
            [(stated_rate("cut-in", unit), est.probability, est.std_error, est.n_data)])
    rc, stdout, _ = run(["rate", "--driver", "fsm", "--bootstrap", "3", "--no-bias-aware", "--no-smoothed-total",
                         "--json", "--quiet"])
    assert rc == 0 and "totals_smoothed" not in json.loads(stdout)
    rc, stdout, _ = run(["rate", "--driver", "fsm", "--bootstrap", "2", "--no-bias-aware", "--quiet"])
    rows = [line.split()[1] for line in stdout.splitlines() if line.startswith("fsm ")]
    assert rc == 0 and rows[1:] == ["smoothed", "sum"]  # the default total first, then the paper's plain KDE


def test_help_prints_single_percent_signs_and_the_default_driver():
    rc, stdout, _ = run(["rate", "--help"])
    text = " ".join(stdout.split())
    assert rc == 0 and "%%" not in stdout and "95 % interval" in text
    assert "or all (default fsm)" in text
    from scenario_risk.cli import build_parser

    assert build_parser().parse_args(["rate"]).driver == "fsm"  # --driver is optional: fsm, as everywhere


def _totals(drivers, scenarios=("cut-in",), scale=1.0):
    from scenario_risk.rate.exposure import ExposureRate
    from scenario_risk.rate.total import Term, total

    rate = ExposureRate(120, 3.0e7, "km")
    return {(d, kind, "km"): total([Term(s, rate, scale * p * (1 + i), 0.1 * p, 0.05 * p, 5)
                                    for s in scenarios])
            for i, d in enumerate(drivers) for kind, p in (("collision", 4e-3), ("injury", 1e-3))}


def _smoothed_points(drivers, scale=0.8):
    return {key: {"expected": t.expected * scale, "ci_low": t.ci()[0] * scale, "ci_high": t.ci()[1] * scale}
            for key, t in _totals(drivers).items()}


@pytest.mark.parametrize("drivers, bias_aware, smoothed", [(["fsm"], True, True), (["fsm"], False, False),
                                                           (["fsm"], False, True), (["fsm", "rss", "reg157"], True, True)])
def test_every_marker_of_the_rates_figure_has_its_own_tick_naming_it(drivers, bias_aware, smoothed):
    from scenario_risk.rate.figures import plot_rates
    from scenario_risk.rate.rates import human_rate

    tot = _totals(drivers)
    fig = plot_rates(tot, human_rate("km"), _totals(drivers, scale=1.3) if bias_aware else None,
                     _smoothed_points(drivers) if smoothed else None)
    ax = fig.axes[0]
    ticks = ax.get_xticks()
    labels = [t.get_text() for t in ax.get_xticklabels()]
    markers = sorted(float(line.get_xdata()[0]) for line in ax.get_lines()
                     if line.get_marker() in ("o", "v", "D") and len(line.get_xdata()) == 1)
    per_driver = 2 * (1 + bias_aware + smoothed)
    assert len(markers) == len(ticks) == len(labels) == per_driver * len(drivers)
    assert list(ticks) == markers  # one tick under each marker, none between them
    assert len(set(labels)) == len(labels)
    for i, d in enumerate(drivers):
        mine = labels[i * per_driver:(i + 1) * per_driver]
        assert all(label.startswith(f"{d}\n") for label in mine)
        assert sum("injury" in label for label in mine) == per_driver // 2
        assert sum("bias-aware" in label for label in mine) == (2 if bias_aware else 0)
        assert sum("smoothed" in label for label in mine) == (2 if smoothed else 0)
        if smoothed:  # the default first in each kind's group
            assert "smoothed" in mine[0] and "smoothed" in mine[per_driver // 2]


def test_the_rates_figure_draws_the_smoothed_totals_where_they_are():
    # the oracle: the values given; the diamond at the smoothed expected value, its bar the propagated interval
    from scenario_risk.rate.figures import plot_rates
    from scenario_risk.rate.rates import human_rate

    points = _smoothed_points(["fsm"])
    ax = plot_rates(_totals(["fsm"]), human_rate("km"), None, points).axes[0]
    diamonds = [line for line in ax.get_lines() if line.get_marker() == "D"]
    got = sorted(float(line.get_ydata()[0]) for line in diamonds)
    assert got == pytest.approx(sorted(p["expected"] * 1e6 for p in points.values()), rel=1e-12)
