"""The `cut-in-jrc` scenario (envs/scenarios/cut_in_jrc/): single env, vector env and fused rollout against each
other (exactly) and against a plain-Python oracle (tests/cut_in_jrc_oracle.py), which without its ramp is also the
oracle of the plain cut-in with every driver; its ramp, its horizon, its valid set. The agreement with the JRC code itself: tests/test_jrc_agreement.py (needs a JRC snapshot)."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from conftest import random_cutins

import cut_in_jrc_oracle
import envs
import r157_oracle
from envs.drivers import DRIVERS, Driver
from envs.fsm import FSM
from envs.scenario_vector import CutInJRCVectorEnv, ScenarioVectorEnv
from envs.scenarios import get_scenario
from envs.scenarios.cut_in_jrc import kernel as k

SCENARIO = "cut-in-jrc"
KEYS = ("collision", "min_ttc", "impact_speed")


def single_env_runs(X: np.ndarray, policy, record: bool = False, **config):
    env = gymnasium.make("scenario_risk/CutInJRC-v0", **config)
    out = {key: [] for key in KEYS}
    steps = []
    for params in X:
        obs, info = env.reset(options={"params": params})
        policy.reset(1)
        terminated = truncated = False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, info = env.step(policy.act(obs)[0])
            if record:
                steps.append((info["crashed"], info["collision"], reward))
        for key in KEYS:
            out[key].append(info[key])
    env.close()
    return {key: np.array(values) for key, values in out.items()}, steps


def vector_runs(X: np.ndarray, policy, early_termination: bool = True):
    venv = CutInJRCVectorEnv(num_envs=len(X), early_termination=early_termination)
    obs, info = venv.reset(options={"params": X})
    policy.reset(len(X))
    done = np.zeros(len(X), dtype=bool)
    while not done.all():
        obs, _, terminated, truncated, info = venv.step(policy.act(obs))
        done = terminated | truncated
    return {key: info[key] for key in KEYS}


@pytest.mark.parametrize("driver", DRIVERS)
def test_single_env_vector_env_and_rollout_are_identical(driver, rng):
    X = random_cutins(rng, 60)
    fast = envs.rollout(X, scenario=SCENARIO, controller=driver)
    single, _ = single_env_runs(X, Driver(driver, SCENARIO))
    vec = vector_runs(X, Driver(driver, SCENARIO))
    for key in KEYS:
        assert np.array_equal(fast[key], single[key]), key
        assert np.array_equal(fast[key], vec[key]), key
    assert 0 < fast["collision"].sum() < len(X)  # the draws mix collisions and misses


def test_fsm_policy_and_the_fused_fsm_agree(rng):
    X = random_cutins(rng, 400)
    fused = envs.rollout(X, scenario=SCENARIO)
    via_policy = vector_runs(X, FSM())
    via_rollout = envs.rollout(X, scenario=SCENARIO, controller=FSM())
    for key in KEYS:
        assert np.array_equal(fused[key], via_policy[key]), key
        assert np.array_equal(fused[key], via_rollout[key]), key


@pytest.mark.parametrize("driver", DRIVERS)
def test_rollout_matches_plain_python_oracle(driver, rng):
    X = random_cutins(rng, 200)
    fast = envs.rollout(X, scenario=SCENARIO, controller=driver)
    for i, params in enumerate(X):
        ref = cut_in_jrc_oracle.cut_in_jrc(params, r157_oracle.Driver(driver, cut_in=True))
        assert fast["collision"][i] == ref["collision"], params
        np.testing.assert_allclose(fast["min_ttc"][i], ref["min_ttc"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(fast["impact_speed"][i], ref["impact_speed"], rtol=1e-9, atol=1e-12)
    assert 0 < fast["collision"].sum() < len(X)


@pytest.mark.parametrize("driver", DRIVERS)
def test_the_plain_cut_in_matches_the_oracle_without_the_ramp(driver, rng):
    """The cut-in of scenario.md with every built-in driver against the oracle run from the nominal start (the FSM
    has its own oracle too, tests/spec_oracle.py)."""
    X = random_cutins(rng, 200)
    fast = envs.rollout(X, scenario="cut-in", controller=driver)
    for i, params in enumerate(X):
        ref = cut_in_jrc_oracle.cut_in_jrc(params, r157_oracle.Driver(driver, cut_in=True), ramped=False)
        assert ref["ramp"] == 0 and fast["collision"][i] == ref["collision"], params
        np.testing.assert_allclose(fast["min_ttc"][i], ref["min_ttc"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(fast["impact_speed"][i], ref["impact_speed"], rtol=1e-9, atol=1e-12)
    assert 0 < fast["collision"].sum() < len(X)


def test_early_termination_is_outcome_neutral_and_highway_env_sees_the_same_collisions(rng):
    X = random_cutins(rng, 300)
    for driver in DRIVERS:
        early = envs.rollout(X, scenario=SCENARIO, controller=driver)
        full = vector_runs(X, Driver(driver, SCENARIO), early_termination=False)
        for key in KEYS:
            assert np.array_equal(early[key], full[key]), (driver, key)
    _, steps = single_env_runs(X[:40], Driver("fsm", SCENARIO), record=True, early_termination=False)
    assert len(steps) > 40 * 100
    assert any(collision for _, collision, _ in steps)
    for crashed, collision, reward in steps:
        assert crashed == collision and reward == (-1.0 if collision else 0.0)


@pytest.mark.parametrize("lateral_speed, ramp", [(0.1, 1), (0.15, 1), (0.3, 2), (0.31, 3), (1.0, 7), (1.7, 12)])
def test_the_ramp_ends_on_the_cut_ins_start(lateral_speed, ramp):
    """Holding its speed, the ego sees the lateral speed grow by 0.15 m/s per step; after `ramp` steps (the JRC's
    len(np.arange(0, -lat, -0.15))) the state is the cut-in's start: gap `distance`, y = 3.5 m, full lateral
    speed; the run lasts ramp + 350 steps."""
    assert k.ramp_steps(lateral_speed) == ramp == len(np.arange(0, -lateral_speed, -1.5 / 10))
    env = gymnasium.make("scenario_risk/CutInJRC-v0", early_termination=False)
    distance = 80.0
    obs, _ = env.reset(options={"params": [20.0, 25.0, lateral_speed, distance]})  # the cut-in drives away
    seen = [obs]
    for _ in range(ramp):
        obs, *_ = env.step([0.0])
        seen.append(obs)
    lateral_speeds = [o[5] for o in seen]
    assert lateral_speeds[:ramp] == pytest.approx([0.15 * j for j in range(ramp)], abs=1e-12)
    assert lateral_speeds[ramp] == lateral_speed
    assert obs[0] == pytest.approx(distance, abs=1e-9)  # the gap at the nominal start
    assert obs[1] == pytest.approx(3.5 - 1.9, abs=1e-9)  # the cut-in vehicle on the adjacent lane centre
    assert seen[0][1] == pytest.approx(1.6 + 0.015 * ramp * (ramp - 1) / 2, abs=1e-12)  # further out at t = 0
    steps, truncated = ramp, False
    while not truncated:
        obs, _, terminated, truncated, info = env.step([0.0])
        steps += 1
        assert not terminated
    assert steps == ramp + 350 and not info["collision"]


def test_drivers_that_wait_for_the_lane_entry_see_the_cut_in(rng):
    """CC human and Reg157 act only once the cut-in vehicle is within 0.5 m of the ego lane, long after the ramp:
    in the JRC's cut-in they meet the cut-in at its start, so the outcomes are the cut-in's. The FSM and RSS
    react during the ramp and do differ (the reason this scenario exists)."""
    X = random_cutins(rng, 3000)
    for driver in ("cc_human", "reg157"):
        jrc_loop = envs.rollout(X, scenario=SCENARIO, controller=driver)
        ours = envs.rollout(X, scenario="cut-in", controller=driver)
        assert np.array_equal(jrc_loop["collision"], ours["collision"]), driver
        np.testing.assert_allclose(jrc_loop["impact_speed"], ours["impact_speed"], atol=1e-9)
        # the same min TTC, up to the rounding of the ramp's summed positions (measured: at most 3e-10 s)
        np.testing.assert_allclose(jrc_loop["min_ttc"], ours["min_ttc"], rtol=1e-9, atol=1e-9)
    differ = [np.sum(envs.rollout(X, scenario=SCENARIO, controller=d)["collision"]
                     != envs.rollout(X, scenario="cut-in", controller=d)["collision"]) for d in ("fsm", "rss")]
    assert min(differ) > 0


def test_invalid_parameters_are_refused_by_name():
    good = np.array([25.0, 20.0, 1.0, 20.0])
    env = gymnasium.make("scenario_risk/CutInJRC-v0")
    spec = get_scenario(SCENARIO)
    for j, name in enumerate(spec.param_names):
        for bad in ((-1.0, np.nan, np.inf) if name == "cutin_speed" else (0.0, -1.0, np.nan, np.inf)):
            x = good.copy()
            x[j] = bad
            with pytest.raises(ValueError, match=name):
                envs.rollout(x, scenario=SCENARIO)
            with pytest.raises(ValueError, match=name):
                env.reset(options={"params": x})
            with pytest.raises(ValueError, match=name):
                ScenarioVectorEnv(2, scenario=SCENARIO).reset(options={"params": np.tile(x, (2, 1))})
            assert not spec.is_valid(x[None, :])[0]
    too_fast = np.array([good, [25.0, 20.0, 10.5, 20.0]])
    with pytest.raises(ValueError, match=r"lateral_speed \(row 1\) must be <= 10"):
        envs.rollout(too_fast, scenario=SCENARIO)
    assert spec.is_valid(too_fast).tolist() == [True, False]
    edge = np.array([[25.0, 0.0, 10.0, 20.0]])  # a standing cut-in vehicle, the fastest ramp: valid
    assert spec.is_valid(edge)[0] and envs.rollout(edge, scenario=SCENARIO)["collision"].shape == (1,)
    obs, _ = env.reset(options={"params": good})  # a refused reset leaves the env usable
    assert np.isfinite(obs[3])


def test_registry_spaces_and_no_world():
    spec = get_scenario(SCENARIO)
    assert spec.env_id == "scenario_risk/CutInJRC-v0" and spec.param_names == get_scenario("cut-in").param_names
    env = gymnasium.make(spec.env_id)
    assert env.observation_space.shape == (8,)
    obs, _ = env.reset(seed=3)
    obs2, _ = env.reset(seed=3)
    assert np.array_equal(obs, obs2) and spec.is_valid(env.unwrapped.params[None, :])[0]
    venv = gymnasium.make_vec(spec.env_id, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv, ScenarioVectorEnv) and venv.scenario == SCENARIO  # the one class, kwargs={"scenario": ...}
    assert venv.observation_space.shape == (3, 8)
    from gymnasium.utils.env_checker import check_env

    check_env(gymnasium.make(spec.env_id).unwrapped, skip_render_check=True)
    from scenario_risk.data.worlds import world

    with pytest.raises(ValueError, match="no exposure world is defined for the cut-in-jrc scenario"):
        world(SCENARIO)


def test_rgb_array_render_and_animation(tmp_path):
    e = gymnasium.make("scenario_risk/CutInJRC-v0", render_mode="rgb_array")
    e.reset(options={"params": [25.0, 20.0, 1.0, 20.0]})
    frame = e.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0
    e.close()
    from envs.animation import run_frames, save

    frames, captions, info = run_frames([24.6, 11.9, 1.44, 21.5], policy="fsm", every=5, scenario=SCENARIO)
    assert not info["collision"]  # the FSM brakes during the ramp (our cut-in: a collision at 6.6 m/s)
    assert save(frames, tmp_path / "cut_in_jrc.png", captions).stat().st_size > 10_000
    assert save(frames[:5], tmp_path / "cut_in_jrc.gif").read_bytes()[:6] in (b"GIF89a", b"GIF87a")


@pytest.mark.parametrize("command", [["assess"], ["compare"], ["compare", "--density", "world"]])
def test_the_cli_without_data_says_there_is_none(command, capsys, tmp_path):
    from scenario_risk.cli import main

    out = tmp_path / "out"
    assert main([*command, "--scenario", SCENARIO, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cut-in-jrc" in err[0] and ("--data" in err[0] or "no exposure world" in err[0]), err
    assert not out.exists()


def test_tables_load_as_the_cut_ins_and_another_scenarios_are_refused(tmp_path):
    import pandas as pd

    from scenario_risk.data import load, parameters
    from scenario_risk.errors import InputError

    X = random_cutins(np.random.default_rng(4), 5)
    path = tmp_path / "t.csv"
    pd.DataFrame(X, columns=list(k.PARAM_NAMES)).to_csv(path, index=False)
    np.testing.assert_array_equal(parameters(load(path, scenario=SCENARIO), SCENARIO), X)
    pd.DataFrame(X, columns=list(get_scenario("cut-out").param_names)).to_csv(path, index=False)
    with pytest.raises(InputError, match="has the columns of the cut-out scenario.*not of the cut-in-jrc scenario"):
        load(path, scenario=SCENARIO)
