"""The R157 scenarios (lead braking, cut-out) and the four drivers: the single highway-env env, the vector env and
the fused rollout against each other (exactly) and against a plain-Python oracle (tests/r157_oracle.py)."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from conftest import random_cutins

import envs
import r157_oracle
from envs.drivers import DRIVERS, Driver
from envs.vector import CutInVectorEnv
from envs.scenario_vector import ScenarioVectorEnv
from envs.scenarios import SCENARIOS, get_scenario

NEW = ("lead-braking", "cut-out")
KEYS = ("collision", "min_ttc", "impact_speed")


def draws(scenario: str, rng: np.random.Generator, n: int) -> np.ndarray:
    """Mixed valid parameter sets: collisions and misses for every driver."""
    v = rng.uniform(3.0, 36.0, n)
    if scenario == "lead-braking":
        return np.column_stack([v, rng.uniform(1.0, 70.0, n), rng.uniform(0.5, 9.5, n), rng.uniform(0.5, 40.0, n)])
    if scenario == "cut-out":
        return np.column_stack([v, rng.uniform(1.0, 70.0, n), rng.uniform(0.1, 3.0, n), rng.uniform(0.5, 150.0, n)])
    return random_cutins(rng, n)


def single_env_runs(scenario: str, X: np.ndarray, driver: str, record: bool = False, **config):
    env = gymnasium.make(get_scenario(scenario).env_id, **config)
    policy = Driver(driver, scenario)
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


def vector_runs(scenario: str, X: np.ndarray, policy, early_termination: bool = True):
    if scenario == "cut-in":
        venv = CutInVectorEnv(num_envs=len(X), early_termination=early_termination)
    else:
        venv = ScenarioVectorEnv(num_envs=len(X), early_termination=early_termination, scenario=scenario)
    obs, info = venv.reset(options={"params": X})
    policy.reset(len(X))
    done = np.zeros(len(X), dtype=bool)
    while not done.all():
        obs, _, terminated, truncated, info = venv.step(policy.act(obs))
        done = terminated | truncated
    return {key: info[key] for key in KEYS}


@pytest.mark.parametrize("scenario", NEW)
@pytest.mark.parametrize("driver", DRIVERS)
def test_single_env_vector_env_and_rollout_are_identical(scenario, driver, rng):
    X = draws(scenario, rng, 60)
    fast = envs.rollout(X, scenario=scenario, controller=driver)
    single, _ = single_env_runs(scenario, X, driver)
    vec = vector_runs(scenario, X, Driver(driver, scenario))
    for key in KEYS:
        assert np.array_equal(fast[key], single[key]), key
        assert np.array_equal(fast[key], vec[key]), key
    assert 0 < fast["collision"].sum() < len(X)  # the draws mix collisions and misses


@pytest.mark.parametrize("driver", DRIVERS[1:])
def test_cut_in_with_the_other_drivers(driver, rng):
    X = random_cutins(rng, 400)
    fast = envs.rollout(X, controller=driver)
    vec = vector_runs("cut-in", X, Driver(driver, "cut-in"))
    from envs.scenarios.cut_in.env import run_episodes

    single = run_episodes(X[:40], policy=Driver(driver, "cut-in"))
    for key in KEYS:
        assert np.array_equal(fast[key], vec[key]), key
        assert np.array_equal(fast[key][:40], single[key]), key
    assert 0 < fast["collision"].sum() < len(X)


def test_fsm_policy_and_the_fused_fsm_agree_on_the_new_scenarios(rng):
    from envs.fsm import FSM

    for scenario in NEW:
        X = draws(scenario, rng, 300)
        fused = envs.rollout(X, scenario=scenario)
        via_policy = vector_runs(scenario, X, FSM())
        for key in KEYS:
            assert np.array_equal(fused[key], via_policy[key])


@pytest.mark.parametrize("scenario", NEW)
@pytest.mark.parametrize("driver", DRIVERS)
def test_rollout_matches_plain_python_oracle(scenario, driver, rng):
    X = draws(scenario, rng, 150)
    fast = envs.rollout(X, scenario=scenario, controller=driver)
    simulate = getattr(r157_oracle, scenario.replace("-", "_"))
    for i, params in enumerate(X):
        ref = simulate(params, r157_oracle.Driver(driver))
        assert fast["collision"][i] == ref["collision"], params
        np.testing.assert_allclose(fast["min_ttc"][i], ref["min_ttc"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(fast["impact_speed"][i], ref["impact_speed"], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("scenario", ("cut-in",) + NEW)
def test_early_termination_is_outcome_neutral_and_highway_env_sees_the_same_collisions(scenario, rng):
    """Every built-in driver: full 350-step runs give the outcomes of early-terminated ones, and highway-env's
    rectangle test reports our box overlap on every step."""
    X = draws(scenario, rng, 300)
    for driver in DRIVERS:
        early = envs.rollout(X, scenario=scenario, controller=driver)
        full = vector_runs(scenario, X, Driver(driver, scenario), early_termination=False)
        for key in KEYS:
            assert np.array_equal(early[key], full[key]), (driver, key)
    _, steps = single_env_runs(scenario, X[:40], "fsm", record=True, early_termination=False)
    assert len(steps) > 40 * 100
    for crashed, collision, reward in steps:
        assert crashed == collision and reward == (-1.0 if collision else 0.0)


def test_cc_human_is_never_in_a_collision_after_a_non_critical_cut_in(rng):
    """The JRC ends the CC run when the cut-in enters the lane with TTC > 2 s (no crash); ours follows it."""
    X = random_cutins(rng, 2000)
    X[:, 3] = rng.uniform(40.0, 120.0, len(X))
    X[:, 2] = rng.uniform(1.0, 2.5, len(X))  # in the lane within 1.6 s: TTC at entry > 2 s for most
    dv = X[:, 0] - X[:, 1]
    gap_at_entry = X[:, 3] - dv * (1.6 / X[:, 2])
    non_critical = (gap_at_entry > 2.5 * np.abs(dv) + 1.0) & (gap_at_entry > 0)
    out = envs.rollout(X[non_critical], controller="cc_human")
    assert non_critical.sum() > 500 and not out["collision"].any()


@pytest.mark.parametrize("scenario", NEW)
def test_invalid_parameters_are_refused_by_name(scenario):
    spec = get_scenario(scenario)
    good = draws(scenario, np.random.default_rng(0), 1)[0]
    env = gymnasium.make(spec.env_id)
    for k, name in enumerate(spec.param_names):
        for bad in (0.0, -1.0, np.nan, np.inf):
            x = good.copy()
            x[k] = bad
            with pytest.raises(ValueError, match=name):
                envs.rollout(x, scenario=scenario)
            with pytest.raises(ValueError, match=name):
                env.reset(options={"params": x})
            with pytest.raises(ValueError, match=name):
                ScenarioVectorEnv(2, scenario=scenario).reset(options={"params": np.tile(x, (2, 1))})
        assert not spec.is_valid(x[None, :])[0]
    with pytest.raises(ValueError, match="4 values"):
        envs.rollout(good[:3], scenario=scenario)
    with pytest.raises(ValueError, match="numeric"):
        envs.rollout([["a", 1, 2, 3]], scenario=scenario)
    obs, info = env.reset(options={"params": good})  # a refused reset leaves the env usable
    assert np.isfinite(obs[3])
    with pytest.raises(ValueError, match="unknown config keys"):
        gymnasium.make(spec.env_id, early_terminaton=False)


def test_unknown_scenario_and_driver_names_are_refused():
    with pytest.raises(ValueError, match="unknown scenario 'cutout'.*cut-in, cut-out, lead-braking"):
        envs.rollout([[30.0, 20.0, 1.0, 10.0]], scenario="cutout")
    with pytest.raises(ValueError, match="unknown controller 'human'.*cc_human"):
        envs.rollout([[30.0, 20.0, 1.0, 10.0]], scenario="cut-out", controller="human")
    with pytest.raises(ValueError, match="unknown controller"):
        Driver("idm")
    with pytest.raises(ValueError, match="unknown scenario"):
        Driver("fsm", scenario="overtake")


def test_registry_and_spaces():
    assert set(SCENARIOS) == {"cut-in", "cut-out", "lead-braking", "cut-in-jrc",  # cut-in-jrc: tests/test_cut_in_jrc.py
                              "lead-braking-k4", "lead-braking-k8", "lead-braking-k16"}  # test_lead_braking_profile.py
    for scenario in NEW:
        spec = get_scenario(scenario)
        env = gymnasium.make(spec.env_id)
        assert env.observation_space.dtype == np.float64 and env.observation_space.shape == (8,)
        obs, _ = env.reset(seed=3)
        obs2, _ = env.reset(seed=3)
        assert np.array_equal(obs, obs2) and spec.is_valid(env.unwrapped.params[None, :])[0]
        venv = gymnasium.make_vec(spec.env_id, num_envs=3, vectorization_mode="vector_entry_point")
        assert venv.observation_space.shape == (3, 8)
        obs, _ = venv.reset(seed=1)
        assert venv.observation_space.contains(obs)
        from gymnasium.utils.env_checker import check_env

        check_env(gymnasium.make(spec.env_id).unwrapped, skip_render_check=True)


def test_finished_runs_stay_frozen_and_partial_reset():
    X = np.array([[30.0, 5.0, 8.0, 30.0], [20.0, 60.0, 2.0, 3.0]])  # a collision, then a mild braking
    venv = ScenarioVectorEnv(num_envs=2, scenario="lead-braking")
    obs, info = venv.reset(options={"params": X})
    policy = Driver("fsm", "lead-braking")
    policy.reset(2)
    done = np.zeros(2, dtype=bool)
    while not done[0]:
        obs, reward, term, trunc, info = venv.step(policy.act(obs))
        done = term | trunc
    frozen = obs[0].copy()
    obs, reward, term, trunc, info = venv.step(policy.act(obs))
    assert np.array_equal(obs[0], frozen) and info["collision"][0] and reward[0] == 0.0
    obs, info = venv.reset(options={"params": X[:1], "reset_mask": [True, False]})
    assert not info["done"][0] and obs[0, 0] == pytest.approx(5.0)


def test_cut_out_perception_follows_the_wandering_zone():
    """The ego perceives nothing while the lead is within 0.375 m of its lane centre, then the stationary vehicle."""
    env = gymnasium.make("scenario_risk/CutOut-v0")
    obs, _ = env.reset(options={"params": [20.0, 30.0, 0.5, 60.0]})
    seen_at = []
    for k in range(12):
        seen_at.append(np.isfinite(obs[0]))
        obs, *_ = env.step([0.0])
    assert seen_at == [False] * 8 + [True] * 4  # 0.05 m per step: beyond 0.375 m from the 8th step
    assert obs[0] == pytest.approx(30.0 + 4.3 + 60.0 - 12 * 2.0)  # the gap to the stationary vehicle's rear


def test_lead_braking_brake_lights_and_speed_drop():
    env = gymnasium.make("scenario_risk/LeadBraking-v0")
    obs, _ = env.reset(options={"params": [20.0, 80.0, 4.0, 6.0]})
    accel, speeds = [], []
    for _ in range(30):
        accel.append(obs[7])
        speeds.append(obs[4])
        obs, *_ = env.step([0.0])
    assert accel[:15] == [-4.0] * 15 and accel[16:] == [0.0] * 14  # brakes 1.5 s: 20 -> 14 m/s
    assert speeds[-1] == pytest.approx(14.0)


@pytest.mark.parametrize("scenario", NEW)
def test_rgb_array_render_and_animation(scenario, tmp_path):
    spec = get_scenario(scenario)
    e = gymnasium.make(spec.env_id, render_mode="rgb_array")
    e.reset(options={"params": draws(scenario, np.random.default_rng(1), 1)[0]})
    frame = e.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0
    e.close()
    from envs.animation import run_frames, save

    frames, captions, info = run_frames(draws(scenario, np.random.default_rng(2), 1)[0], every=5, scenario=scenario)
    path = save(frames, tmp_path / f"{scenario}.png", captions)
    assert path.stat().st_size > 10_000
    gif = save(frames[:5], tmp_path / f"{scenario}.gif")
    assert gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
