"""Lead braking with a braking profile (envs.scenarios.lead_braking.profile): K = 0 is today's lead braking bit for
bit; the highway-env env, the vector env and the fused rollout agree exactly for K = 4 and 16 with every driver;
the profile keeps the speed drop and the mean deceleration; a plain-numpy oracle of the profile."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest

import envs
from envs.drivers import DRIVERS, Driver, driver_id
from envs.scenario_vector import LeadBrakingProfileVectorEnv, ScenarioVectorEnv
from envs.scenarios import get_scenario
from envs.scenarios.lead_braking import profile
from envs.scenarios.lead_braking.kernel import N_STATE as BASE_N_STATE

KEYS = ("collision", "min_ttc", "impact_speed")
PROFILES = ("lead-braking-k4", "lead-braking-k16")


def base_draws(rng: np.random.Generator, n: int) -> np.ndarray:
    """Mixed valid lead-braking parameters: collisions and misses for every driver (tests/test_r157_scenarios)."""
    v = rng.uniform(3.0, 36.0, n)
    return np.column_stack([v, rng.uniform(1.0, 70.0, n), rng.uniform(0.5, 9.5, n), rng.uniform(0.5, 40.0, n)])


def draws(K: int, rng: np.random.Generator, n: int, spread: float = 0.3) -> np.ndarray:
    """Base draws with coefficients N(0, (spread / k)^2): shapes from gentle to strongly front- or back-loaded."""
    return np.column_stack([base_draws(rng, n), rng.normal(0.0, 1.0, (n, K)) * spread / np.arange(1, K + 1)])


def profile_rollout(X: np.ndarray, driver: str) -> dict[str, np.ndarray]:
    """The profile kernel's fused rollout on any width 4 + K (K = 0 included, which no scenario registers)."""
    n = len(X)
    out = {"collision": np.zeros(n, dtype=bool), "min_ttc": np.empty(n), "impact_speed": np.empty(n)}
    profile.rollout_batch(np.ascontiguousarray(X), driver_id(driver), out["collision"], out["min_ttc"],
                          out["impact_speed"])
    return out


def vector_runs(scenario: str, X: np.ndarray, policy, early_termination: bool = True) -> dict[str, np.ndarray]:
    venv = ScenarioVectorEnv(len(X), early_termination=early_termination, scenario=scenario)
    if scenario != "lead-braking":
        venv = LeadBrakingProfileVectorEnv(len(X), early_termination=early_termination, scenario=scenario)
    obs, info = venv.reset(options={"params": X})
    policy.reset(len(X))
    done = np.zeros(len(X), dtype=bool)
    while not done.all():
        obs, _, terminated, truncated, info = venv.step(policy.act(obs))
        done = terminated | truncated
    return {key: info[key] for key in KEYS}


def single_env_runs(scenario: str, X: np.ndarray, driver: str) -> dict[str, np.ndarray]:
    env = gymnasium.make(get_scenario(scenario).env_id)
    policy = Driver(driver, scenario)
    out = {key: [] for key in KEYS}
    for params in X:
        obs, info = env.reset(options={"params": params})
        policy.reset(1)
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy.act(obs)[0])
        for key in KEYS:
            out[key].append(info[key])
    env.close()
    return {key: np.array(v) for key, v in out.items()}


@pytest.mark.parametrize("driver", DRIVERS)
def test_k0_is_todays_lead_braking_bit_for_bit(driver):
    """20 000 random valid scenarios: the profile kernel without coefficients gives today's outcomes exactly."""
    X = base_draws(np.random.default_rng(2026), 20_000)
    today = envs.rollout(X, scenario="lead-braking", controller=driver)
    new = profile_rollout(X, driver)
    for key in KEYS:
        assert np.array_equal(new[key], today[key]), key
    assert 0.02 < today["collision"].mean() < 0.5


def test_zero_coefficients_and_the_state_rows_of_k0_are_todays_lead_braking(rng):
    """c = 0 at K = 4 and 16 is today's scenario exactly (h = 1: m = 1.0); the profile's state rows at K = 0
    (vector-env path) too."""
    X = base_draws(rng, 1500)
    for driver in DRIVERS:
        today = envs.rollout(X, scenario="lead-braking", controller=driver)
        for K in (4, 16):
            flat = envs.rollout(np.column_stack([X, np.zeros((len(X), K))]), scenario=f"lead-braking-k{K}",
                                controller=driver)
            assert all(np.array_equal(flat[key], today[key]) for key in KEYS), (driver, K)
    n = 300
    state, obs = np.zeros((n, profile.n_state(0))), np.zeros((n, profile.OBS_DIM))
    base_state, base_obs = np.zeros((n, BASE_N_STATE)), np.zeros((n, profile.OBS_DIM))
    from envs.scenarios.lead_braking import kernel as base

    mask = np.ones(n, dtype=bool)
    profile.reset_batch(state, X[:n], mask, obs)
    base.reset_batch(base_state, X[:n], mask, base_obs)
    policy_a, policy_b = Driver("fsm", "lead-braking"), Driver("fsm", "lead-braking")
    policy_a.reset(n)
    policy_b.reset(n)
    term, trunc = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    for _ in range(120):
        assert np.array_equal(obs, base_obs)
        profile.step_batch(state, policy_a.act(obs)[:, 0].copy(), True, obs, term, trunc)
        base.step_batch(base_state, policy_b.act(base_obs)[:, 0].copy(), True, base_obs, term, trunc)
    assert np.array_equal(state[:, :BASE_N_STATE], base_state)


@pytest.mark.parametrize("scenario", PROFILES)
@pytest.mark.parametrize("driver", DRIVERS)
def test_single_env_vector_env_and_rollout_are_identical(scenario, driver, rng):
    K = get_scenario(scenario).kernel.K
    X = draws(K, rng, 300)
    fast = envs.rollout(X, scenario=scenario, controller=driver)
    vec = vector_runs(scenario, X, Driver(driver, scenario))
    single = single_env_runs(scenario, X[:40], driver)
    for key in KEYS:
        assert np.array_equal(fast[key], vec[key]), key
        assert np.array_equal(fast[key][:40], single[key]), key
    assert 0 < fast["collision"].sum() < len(X)


@pytest.mark.parametrize("scenario", PROFILES)
def test_fsm_policy_full_runs_and_the_fused_rollout_agree(scenario, rng):
    """The FSM stepped from Python equals the fused FSM; runs without early termination give the same outcomes
    for every driver (the lead never speeds up: m >= 0)."""
    from envs.fsm import FSM

    X = draws(get_scenario(scenario).kernel.K, rng, 300, spread=0.6)
    assert all(np.array_equal(envs.rollout(X, scenario=scenario)[k], vector_runs(scenario, X, FSM())[k])
               for k in KEYS)
    for driver in DRIVERS:
        early = envs.rollout(X, scenario=scenario, controller=driver)
        full = vector_runs(scenario, X, Driver(driver, scenario), early_termination=False)
        assert all(np.array_equal(early[k], full[k]) for k in KEYS), driver


def numpy_factor(c: np.ndarray, step: np.ndarray, du: float) -> np.ndarray:
    """Oracle: m(u_j) = (1 + sum c_k cos(k pi u_j))^2 / (1 + sum c_k^2 / 2), u_j = (j + 1/2) du; 1 from u_j >= 1."""
    u = (step + 0.5) * du
    h = 1.0 + np.cos(np.pi * np.outer(u, np.arange(1, len(c) + 1))) @ c
    return np.where(u < 1.0, h**2 / (1.0 + 0.5 * np.sum(c**2)), 1.0)


def test_the_braking_factor_against_a_numpy_oracle_and_its_mean(rng):
    for K in (1, 4, 16):
        for _ in range(20):
            c = rng.normal(0.0, 0.5, K) / np.arange(1, K + 1)
            du = rng.uniform(0.002, 0.2)
            steps = np.arange(int(1 / du) + 3)
            got = np.array([profile.braking_factor(c, int(j), du, profile.inverse_norm(c)) for j in steps])
            np.testing.assert_allclose(got, numpy_factor(c, steps, du), rtol=1e-12, atol=1e-14)
            assert got.min() >= 0.0
        steps = np.arange(int(1 / du) + 3)
        table = profile.braking_table(c, du, profile.inverse_norm(c), len(steps))  # the fused rollout's way
        assert np.array_equal(table, [profile.braking_factor(c, int(j), du, profile.inverse_norm(c)) for j in steps])
        # on a whole number N of steps the midpoint rule integrates m (a cosine polynomial of degree 2K < 2N)
        # exactly: the mean deceleration over the event is `deceleration`
        for N in (K + 1, 37, 100):
            c = rng.normal(0.0, 0.5, K) / np.arange(1, K + 1)
            m = [profile.braking_factor(c, j, 1.0 / N, profile.inverse_norm(c)) for j in range(N)]
            assert math.fsum(m) / N == pytest.approx(1.0, rel=1e-12)


def lead_trace(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(speeds, brake-light accelerations) of the lead over the first 350 states, ego holding its speed far behind."""
    env = gymnasium.make(get_scenario(f"lead-braking-k{len(params) - 4}").env_id, early_termination=False)
    obs, _ = env.reset(options={"params": params})
    speeds, accels = [obs[4]], [obs[7]]
    for _ in range(349):
        obs, *_ = env.step([0.0])
        speeds.append(obs[4])
        accels.append(obs[7])
    env.close()
    return np.array(speeds), np.array(accels)


def test_the_profile_keeps_the_speed_drop_and_the_mean_deceleration(rng):
    """A strongly shaped braking loses exactly the speed drop, never speeds up, takes the nominal duration to within
    a step (so its mean deceleration is `deceleration`), and shows its current deceleration as brake lights."""
    for _ in range(6):
        c = rng.normal(0.0, 0.5, 4) / np.arange(1, 5)
        v0, decel, drop = rng.uniform(15, 35), rng.uniform(1.0, 3.0), rng.uniform(3.0, 6.0)
        params = np.concatenate([[v0, 300.0, decel, drop], c])  # 300 m: no collision, the ego holds its speed
        speeds, accels = lead_trace(params)
        assert speeds[-1] == pytest.approx(v0 - drop, abs=1e-9) and np.all(np.diff(speeds) <= 0.0)
        braking = np.flatnonzero(accels < 0)
        duration = (braking[-1] + 1) * 0.1
        assert abs(duration - drop / decel) <= 0.3 + 1e-9  # ends within a few steps of T: mean deceleration kept
        assert np.array_equal(braking, np.arange(len(braking)))  # one braking from t = 0, brake lights throughout
        m = numpy_factor(c, braking, 0.1 * decel / drop)
        np.testing.assert_allclose(-accels[braking], decel * m, rtol=1e-12)
        assert np.all(speeds[braking[-1] + 1:] == speeds[-1])


def test_valid_set_and_refusals():
    spec = get_scenario("lead-braking-k4")
    good = np.array([30.0, 20.0, 4.0, 10.0, 0.3, -0.2, -1.5, 0.1])  # negative coefficients are valid
    assert spec.is_valid(good[None, :])[0] and envs.rollout(good, scenario="lead-braking-k4")["collision"].shape == (1,)
    for k, name in enumerate(spec.param_names):
        for bad in (np.nan, np.inf) + ((0.0, -1.0) if k < 4 else ()):
            x = good.copy()
            x[k] = bad
            assert not spec.is_valid(x[None, :])[0]
            with pytest.raises(ValueError, match=f"lead-braking-k4 {name} "):
                envs.rollout(x, scenario="lead-braking-k4")
            with pytest.raises(ValueError, match=name):
                LeadBrakingProfileVectorEnv(2, scenario="lead-braking-k4").reset(options={"params": np.tile(x, (2, 1))})
    with pytest.raises(ValueError, match="8 values"):
        envs.rollout(good[:4], scenario="lead-braking-k4")
    with pytest.raises(ValueError, match="numeric"):
        envs.rollout([["a"] * 8], scenario="lead-braking-k4")


@pytest.mark.parametrize("scenario", ("lead-braking-k4", "lead-braking-k8", "lead-braking-k16"))
def test_registered_envs_spaces_and_seeded_resets(scenario):
    from gymnasium.utils.env_checker import check_env

    spec = get_scenario(scenario)
    d = len(spec.param_names)
    assert spec.env_id == f"scenario_risk/LeadBrakingK{d - 4}-v0" and spec.param_names[4:] == tuple(
        f"profile_{k}" for k in range(1, d - 3))
    env = gymnasium.make(spec.env_id)
    obs, _ = env.reset(seed=3)
    assert np.array_equal(obs, env.reset(seed=3)[0]) and env.unwrapped.params.shape == (d,)
    assert spec.is_valid(env.unwrapped.params[None, :])[0]
    venv = gymnasium.make_vec(spec.env_id, num_envs=3, vectorization_mode="vector_entry_point")
    obs, info = venv.reset(seed=1)
    assert venv.observation_space.contains(obs) and info["params"].shape == (3, d)
    assert np.array_equal(info["params"], venv.reset(seed=1)[1]["params"])
    obs, info = venv.reset(options={"params": np.array(spec.check_params[:1]), "reset_mask": [True, False, False]})
    assert info["params"][0].tolist() == list(spec.check_params[0])
    check_env(gymnasium.make(spec.env_id).unwrapped, skip_render_check=True)


def test_the_assessor_runs_on_a_profile_scenario():
    """Assessor(scenario="lead-braking-k8") with its world as the density: adaptive IS, against crude MC."""
    from scenario_risk import Assessor
    from scenario_risk.data import world

    w = world("lead-braking-k8")
    est = Assessor(scenario="lead-braking-k8", driver="cc_human", crude_limit=0).estimate(
        w, seed=3, n_mc=4000, n_critical=50, n_is=4000)
    p = w.true_probability_of("cc_human")
    assert est.scenario == "lead-braking-k8" and math.isfinite(est.probability) and est.std_error > 0
    assert abs(est.probability - p) < 4 * math.hypot(est.std_error, w.true_std_error_of("cc_human"))
    assert est.runs.columns[1:13].tolist() == list(get_scenario("lead-braking-k8").param_names)


def test_a_policy_runs_through_the_profile_vector_env(rng):
    """envs.rollout(X, controller=policy) and Assessor(policy=...) step the registered vector env (4 + K parameters
    a run): the built-in driver as a policy gives the fused outcomes."""
    from scenario_risk import Assessor

    X = draws(8, rng, 200)
    policy = Driver("rss", "lead-braking-k8")
    fused = envs.rollout(X, scenario="lead-braking-k8", controller="rss")
    stepped = envs.rollout(X, scenario="lead-braking-k8", controller=policy)
    assessed = Assessor(scenario="lead-braking-k8", policy=policy).simulate(X)
    for key in KEYS:
        assert np.array_equal(stepped[key], fused[key]) and np.array_equal(assessed[key].to_numpy(), fused[key])
