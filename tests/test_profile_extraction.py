"""The braking-profile coefficients of lead-braking-k4, -k8, -k16 from recordings (scenario_risk.data.scenarios.lead_braking.profile_fit,
lead_braking_rule with K > 0): against the scenario's own profile, the continuous one (exact) and the simulator's
discrete-time one (envs.scenarios.lead_braking.profile.braking_factor, 0.1 s steps) planted in highD and exiD files
and read back through lxd-io; the edge cases; `extract` and `assess` end to end.

The oracle's tolerance: the rule measures an event from the last frame at or before the braking's start to the
first at or after its end (1/25 s each), so the recorded event is up to two frames longer than the planted T, and
the fitted profile, which spans the recorded event (the scenario's T = speed_drop / deceleration is that event's
duration), is the planted one stretched by up to 0.08 s / T. On 1650 draws of the worlds (K = 4, 8, 16, T 2-8 s,
random phases) max_k |c_fit - c_k| * T was 0.025 s at the median, 0.055 s at the 95th percentile and 0.11 s at
most (0.116 s on the tracks planted below): FRAME_TOLERANCE_S and TYPICAL_S below (at T = 3 s: 0.008 typically, 0.04 at worst). The fitted profile
reproduces the recorded speeds to 2e-3 of the speed drop (rms) all the same: within a frame, the data do not tell
the two apart.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from envs.physics import DT_S
from envs.scenarios import get_scenario
from envs.scenarios.lead_braking import profile as kernel
from helpers.highd_scripted import CAR, FRAME_RATE, lane_centre
from helpers.highd_scripted_r157 import LEAD_ALONG_M, TAU_S, Scene, accel_profile, constant, lead_braking_recording
from helpers.levelx_recordings import DATASETS, planted_folder
from scenario_risk.cli import main
from scenario_risk.data.extraction import extract
from scenario_risk.data.scenarios.lead_braking.rule import PROFILE_PROVENANCE, PROVENANCE
from scenario_risk.data.scenarios.lead_braking.profile_fit import fit_profile, resolvable, speed_profile
from scenario_risk.data.scenarios.lead_braking.profile_world import ProfileWorld

EXACT = 1e-9
FRAME_TOLERANCE_S = 0.15
"""max |c_fit - c| * T [s] on the simulator's brakings at 25 Hz (the rule's frame quantisation; measured 0.116)."""
TYPICAL_S = 0.04
"""median of max_k |c_fit - c_k| * T [s] (measured 0.025)."""
KS = (4, 8, 16)


def simulated_braking(v0: float, decel: float, drop: float, c: np.ndarray) -> tuple[list, float]:
    """The simulator's braking (0.1 s steps at decel * braking_factor, clamped at the target speed) as
    acceleration knots for accel_profile, and the time [s] the lead reaches its target speed."""
    params = np.r_[v0, 1.0, decel, drop, c]
    du, inv_norm = kernel.time_step(params), kernel.inverse_norm(c)
    v_target = max(v0 - drop, 0.0)
    knots, v, t, j = [], v0, 0.0, 0
    while True:
        d = decel * kernel.braking_factor(c, j, du, inv_norm)
        if v - d * DT_S <= v_target:
            end = t + (v - v_target) / d
            return [*knots, (t, -d), (end, -d), (end, 0.0)], end
        knots += [(t, -d), (t + DT_S, -d)]
        v, t, j = v - d * DT_S, t + DT_S, j + 1


def frame_window(motion, end: float, phase: float) -> np.ndarray:
    """The lead's speeds at 25 Hz from the last frame at or before the braking's start (time 0, `phase` [s] after
    a frame) to the first at or after its end: the rule's event."""
    t = np.arange(-1, int(np.ceil((end + phase) * FRAME_RATE)) + 1) / FRAME_RATE - phase
    return motion(t[(t >= -1 / FRAME_RATE) & (t < end + 1 / FRAME_RATE)])[1]


def drawn_brakings(seed: int, K: int, n: int, t_range=(2.0, 6.0)) -> pd.DataFrame:
    """n brakings: coefficients of the K world, duration T [s], mean deceleration [m/s^2], speeds [m/s]."""
    rng = np.random.default_rng(seed)
    c = ProfileWorld(K).sample(n, rng)[:, 4:]
    T = rng.uniform(*t_range, n)
    decel = rng.uniform(1.5, 3.5, n)
    return pd.DataFrame({"c": list(c), "T": T, "decel": decel, "drop": decel * T,
                         "ego_speed": rng.uniform(24.0, 32.0, n), "dv": rng.uniform(-0.5, 2.0, n),
                         "gap": rng.uniform(30.0, 50.0, n), "phase": rng.uniform(0.001, 0.039, n)})  # fmt: skip


# --- the fit against the scenario's profile -----------------------------------------------------------------------


@pytest.mark.parametrize("K", KS)
def test_the_continuous_profile_is_recovered_exactly(K):
    """Speeds of the continuous profile on any grid give c back to rounding, for the world's draws and for
    strongly shaped brakings whose h changes sign (the lead lets up completely for an instant)."""
    rng = np.random.default_rng(K)
    C = np.vstack([ProfileWorld(K).sample(40, rng)[:, 4:], rng.uniform(-1.0, 1.0, (20, K)) / np.arange(1, K + 1)])
    u = np.linspace(0.0, 1.0, 80)
    h = 1.0 + np.cos(np.pi * np.outer(np.linspace(0.0, 1.0, 2001), np.arange(1, K + 1))) @ C.T
    assert (h.min(axis=0) < 0).sum() >= 3  # sign changes of h are among them
    for c in C:
        fit = fit_profile(27.0 - 6.0 * speed_profile(c, u), K)
        np.testing.assert_allclose(fit.coefficients, c, rtol=0, atol=1e-8)
        assert fit.resolved == K and fit.rms < 1e-10


def test_speed_profile_is_the_integral_of_the_braking_factor():
    """S_c against the simulator's own m(u) (braking_factor at the midpoints of a fine grid), and its ends."""
    c = np.array([0.3, -0.5, 0.1, 0.2, -0.05])
    n = 20_000
    du = 1.0 / n
    m = np.array([kernel.braking_factor(c, j, du, kernel.inverse_norm(c)) for j in range(n)])
    u = np.arange(0, n + 1, 1000) * du
    np.testing.assert_allclose(speed_profile(c, u), np.r_[0.0, np.cumsum(m) * du][::1000], rtol=0, atol=1e-8)
    assert speed_profile(c, np.array([0.0, 1.0])).tolist() == pytest.approx([0.0, 1.0], abs=1e-15)


@pytest.mark.parametrize("K", KS)
def test_the_simulators_braking_at_25_hz_is_recovered_within_the_frame_tolerance(K):
    """The oracle: the lead follows the simulator's discrete-time profile (an independent path: braking_factor
    step by step, integrated exactly), sampled at 25 Hz over the rule's frame window."""
    b = drawn_brakings(100 + K, K, 150, t_range=(2.0, 8.0))
    scaled = []
    for row in b.itertuples():
        knots, end = simulated_braking(30.0, row.decel, row.drop, row.c)
        fit = fit_profile(frame_window(accel_profile(30.0, knots), end, row.phase), K)
        assert fit.resolved == K and fit.rms < 5e-3
        scaled.append(float(np.abs(fit.coefficients - row.c).max() * row.T))
    print(f"\nK = {K}: max |c_fit - c| * T = {max(scaled):.3f} s, median {np.median(scaled):.3f} s", end="")
    assert max(scaled) <= FRAME_TOLERANCE_S and np.median(scaled) <= TYPICAL_S


# --- edge cases ---------------------------------------------------------------------------------------------------


def test_k0_gives_no_coefficients_and_short_events_fit_what_they_resolve():
    u = np.linspace(0.0, 1.0, 9)
    c = np.array([0.3, -0.4, 0.1, 0.05, 0.02, 0.01])
    v = 20.0 - 4.0 * speed_profile(c, u)
    none = fit_profile(v, 0)
    assert none.coefficients.shape == (0,) and none.resolved == 0 and none.rms > 0
    short = fit_profile(v, 16)  # 9 frames: cos(k pi u) with >= 4 frames a period, k <= 4
    assert short.resolved == resolvable(9, 16) == 4 and (short.coefficients[4:] == 0).all()
    np.testing.assert_allclose(short.coefficients[:4], fit_profile(v, 4).coefficients, rtol=0, atol=1e-12)
    assert fit_profile(v[:2], 4).resolved == 0 and fit_profile(v[:2], 4).coefficients.tolist() == [0.0] * 4
    assert [resolvable(n, 16) for n in (1, 2, 3, 5, 32, 33, 100)] == [0, 0, 1, 2, 15, 16, 16]


def test_a_brief_acceleration_within_the_braking_is_fitted_not_refused():
    """m < 0 for a moment (the speed rises by 0.6 m/s over three frames mid-braking): coefficients finite and near
    the undisturbed ones, the residual says the profile is not the scenario's."""
    u = np.linspace(0.0, 1.0, 76)
    c = np.array([0.2, -0.4, 0.05, 0.0])
    v = 25.0 - 8.0 * speed_profile(c, u) + 0.6 * np.clip((np.arange(76) - 37) / 3, 0, 1)
    assert (np.diff(v) > 0).any()
    fit = fit_profile(v, 4)
    assert np.isfinite(fit.coefficients).all() and np.abs(fit.coefficients - c).max() < 0.15 and fit.rms > 5e-3


def test_noise_on_the_speeds_gives_nearly_unbiased_coefficients():
    """0.02 m/s of white noise on the speeds of a 3 s braking (76 frames) of 7.5 m/s, 200 seeded draws: each
    coefficient spreads by about 0.005 (measured 0.0043-0.0062) with a bias under 0.002."""
    K, n, drop, sigma = 8, 76, 7.5, 0.02
    c = ProfileWorld(K).sample(1, 7)[0, 4:]
    clean = 28.0 - drop * speed_profile(c, np.linspace(0.0, 1.0, n))
    rng = np.random.default_rng(8)
    fits = np.array([fit_profile(clean + sigma * rng.standard_normal(n), K).coefficients for _ in range(200)])
    spread = fits.std(axis=0)
    print(f"\nnoise 0.02 m/s: spread {spread.min():.4f}..{spread.max():.4f}", end="")
    assert (spread > 0.002).all() and (spread < 0.01).all()
    assert (np.abs(fits.mean(axis=0) - c) < 0.002).all()


@pytest.mark.parametrize("speed,K,pattern", [
    ([20.0, 20.0, 20.0], 4, "the speed must fall"),
    ([20.0, 19.0, 21.0], 4, "the speed must fall"),
    ([20.0, np.nan, 18.0], 4, "speed must be finite"),
    ([20.0], 4, "n >= 2"),
    ([20.0, 18.0], -1, "K must be a whole number >= 0"),
    ([20.0, 18.0], 2.5, "K must be a whole number >= 0"),
])  # fmt: skip
def test_refusals_name_the_problem(speed, K, pattern):
    with pytest.raises(ValueError, match=pattern):
        fit_profile(np.array(speed), K)


# --- planted recordings through lxd-io ----------------------------------------------------------------------------


def profile_recording(seed: int, K: int, n: int = 6):
    """Vehicles of a recording with n brakings of the simulator's K-coefficient profile, one a window (the ego
    follows the lead's speed profile TAU_S later), and the truth (highD ids)."""
    scene, truth = Scene(), []
    for k, b in enumerate(drawn_brakings(seed, K, n).itertuples()):
        direction, lane = (2, 1) if k % 2 == 0 else (1, k % 3)
        y = lane_centre(direction, lane)
        v_lead = b.ego_speed + b.dv
        knots, end = simulated_braking(v_lead, b.decel, b.drop, b.c)
        lead = scene.add(k, direction, LEAD_ALONG_M, accel_profile(v_lead, knots), constant(y), b.phase)
        ego_knots = [(t + TAU_S, a) for t, a in knots]
        ego = scene.add(k, direction, LEAD_ALONG_M - CAR[0] - b.gap, accel_profile(b.ego_speed, ego_knots),
                        constant(y), b.phase)  # fmt: skip
        t_b = scene.event_time(k, b.phase)
        truth.append({"vehicle_id": lead, "ego_id": ego, "t_b": t_b, "T": b.T, "end": end, "speed_drop": b.drop,
                      "ego_speed": b.ego_speed, **{f"profile_{i}": x for i, x in enumerate(b.c, 1)}})  # fmt: skip
    return scene.vehicles, pd.DataFrame(truth), []


@pytest.fixture(scope="module", params=[(d, K) for d in DATASETS for K in KS], ids=lambda p: f"{p[0]}-k{p[1]}")
def planted(tmp_path_factory, request):
    """(folder, truth, dataset, K) of two recordings of planted profile brakings in the data set's files."""
    dataset, K = request.param
    folder, truth, _ = planted_folder(tmp_path_factory.mktemp(f"profile_{dataset}_k{K}"), dataset,
                                      lambda seed: profile_recording(seed + 10 * K, K))  # fmt: skip
    return folder, truth, dataset, K


def _matched(found: pd.DataFrame, truth: pd.DataFrame) -> pd.DataFrame:
    truth = truth.assign(frame=np.floor(truth["t_b"] * FRAME_RATE).astype(np.int64))
    return truth.merge(found, on=["recording_id", "vehicle_id", "frame"], suffixes=("_true", ""),
                       validate="one_to_one")  # fmt: skip


def test_planted_profiles_are_extracted_within_the_frame_tolerance(planted):
    folder, truth, dataset, K = planted
    name = f"lead-braking-k{K}"
    found = extract(folder, dataset, scenario=name)
    names = list(get_scenario(name).param_names)
    assert list(found.columns) == [*names, *PROVENANCE, *PROFILE_PROVENANCE]
    m = _matched(found, truth)
    assert len(m) == len(found) == len(truth)
    assert (m["ego_id"] == m["ego_id_true"]).all() and (m["profile_resolved"] == K).all()
    for column in ("speed_drop", "ego_speed"):
        np.testing.assert_allclose(m[column], m[f"{column}_true"], rtol=0, atol=EXACT, err_msg=column)
    duration = (m["frame_end"] - m["frame"]) / FRAME_RATE  # the scenario's T = speed_drop / deceleration
    np.testing.assert_allclose(m["deceleration"], m["speed_drop_true"] / duration, rtol=0, atol=EXACT)
    assert ((duration - m["end"] >= 0) & (duration - m["end"] < 2 / FRAME_RATE)).all()
    coefficients = [f"profile_{k}" for k in range(1, K + 1)]
    error = np.abs(m[coefficients].to_numpy() - m[[f"{c}_true" for c in coefficients]].to_numpy())
    worst = float((error.max(axis=1) * m["T"]).max())
    print(f"\n{dataset} K = {K}: max |c_fit - c| * T = {worst:.3f} s, rms <= {m['profile_rms'].max():.2e}", end="")
    assert worst <= FRAME_TOLERANCE_S
    # the same events and base parameters as lead-braking
    base = extract(folder, dataset, scenario="lead-braking")
    pd.testing.assert_frame_equal(found[[*names[:4], *PROVENANCE]], base)


def test_k0_is_the_lead_braking_table(tmp_path):
    """On the lead-braking rule's own planted recording: K = 0 is lead-braking's table exactly (no profile
    columns), and lead-braking-k4 has its rows and columns, then the profile's."""
    from scenario_risk.data.extraction import extract_events
    from scenario_risk.data.scenarios.lead_braking.rule import NEEDS, extract_lead_braking
    from scenario_risk.data.levelx import read_tracks

    folder, truth, _ = planted_folder(tmp_path, "highd", lead_braking_recording)
    tracks = read_tracks(folder, 1, "highd", NEEDS)
    pd.testing.assert_frame_equal(extract_lead_braking(tracks, 0), extract_events(tracks, "lead-braking"))
    base = extract(folder, "highd", scenario="lead-braking")
    k4 = extract(folder, "highd", scenario="lead-braking-k4")
    assert len(base) == len(truth) and not any(c.startswith("profile") for c in base.columns)
    pd.testing.assert_frame_equal(k4[base.columns], base)
    assert list(k4.columns[4:8]) == [f"profile_{k}" for k in range(1, 5)]


def test_a_constant_deceleration_has_a_flat_profile():
    """The rule's own step braking (constant deceleration, tests/helpers/highd_scripted_r157.braking_knots) at
    25 Hz: c ~ 0 within the frame tolerance."""
    from helpers.highd_scripted_r157 import braking_knots

    for T, phase in ((1.5, 0.003), (3.0, 0.021), (6.0, 0.037)):
        fit = fit_profile(frame_window(accel_profile(25.0, braking_knots(0.0, 2.0, 2.0 * T, 0.0)), T, phase), 16)
        assert np.abs(fit.coefficients).max() * T <= FRAME_TOLERANCE_S


# --- the commands -------------------------------------------------------------------------------------------------


def _run(argv, capsys):
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("dataset", DATASETS)
def test_extract_then_assess_end_to_end(planted_in_both, dataset, tmp_path, capsys):
    folder, truth = planted_in_both[dataset]
    out = tmp_path / "k4.csv"
    rc, _, err = _run(["extract", "--dataset", dataset, str(folder), "--out", str(out), "--scenario",
                       "lead-braking-k4", "--quiet"], capsys)  # fmt: skip
    assert rc == 0, err
    assert f"wrote {len(truth)} lead-braking events" in err
    df = pd.read_csv(out)
    names = list(get_scenario("lead-braking-k4").param_names)
    assert list(df.columns[:8]) == names and len(df) == len(truth)
    rc, out_text, err = _run(["assess", "--scenario", "lead-braking-k4", "--data", str(out), "--density", "kde",
                              "--n-mc", "500", "--n-critical", "20", "--n-is", "500", "--bootstrap", "0",
                              "--max-simulations", "2000", "--quiet", "--json"], capsys)  # fmt: skip
    assert rc == 0, err
    s = json.loads(out_text)
    assert s["scenario"] == "lead-braking-k4" and s["n_data"] == len(truth) and 0 <= s["probability"] <= 1


@pytest.fixture(scope="module")
def planted_in_both(tmp_path_factory):
    """dataset -> (folder, truth) of K = 4 planted profile brakings."""
    return {d: planted_folder(tmp_path_factory.mktemp(f"cli_{d}"), d, lambda seed: profile_recording(seed, 4))[:2]
            for d in DATASETS}


@pytest.mark.parametrize("argv,needle", [
    (["extract", "--dataset", "highd", "{dir}", "--out", "{out}", "--scenario", "lead-braking-k5"],
     "unknown scenario 'lead-braking-k5'"),
    (["assess", "--scenario", "lead-braking-k8", "--data", "{k4}", "--density", "kde", "--quiet"], "profile_5"),
])  # fmt: skip
def test_bad_input_exits_2_with_one_line(planted_in_both, tmp_path, capsys, argv, needle):
    folder, _ = planted_in_both["highd"]
    k4 = tmp_path / "k4.csv"
    assert _run(["extract", "--dataset", "highd", str(folder), "--out", str(k4), "--scenario", "lead-braking-k4",
                 "--quiet"], capsys)[0] == 0  # fmt: skip
    out = tmp_path / "out.csv"
    argv = [a.replace("{dir}", str(folder)).replace("{out}", str(out)).replace("{k4}", str(k4)) for a in argv]
    rc, _, err = _run(argv, capsys)
    assert rc == 2, err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err, err
    assert not out.exists()
