"""The batched kernel (vector env, fused rollout) against the single highway-env env and the oracle."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from conftest import random_cutins

import envs
import spec_oracle
from envs.scenarios.cut_in.env import run_episodes
from envs.fsm import FSM, cfs, pfs


def test_rollout_matches_single_env(rng):
    X = random_cutins(rng, 500)
    fast, ref = envs.rollout(X), run_episodes(X)
    assert np.array_equal(fast["collision"], ref["collision"])
    assert 25 < ref["collision"].sum() < 475
    for key in ("min_ttc", "impact_speed"):  # the README: bit for bit (one compiled physics, written once)
        np.testing.assert_array_equal(fast[key], ref[key])


def test_vector_env_with_fsm_equals_rollout_exactly(rng):
    X = random_cutins(rng, 3000)
    fast = envs.rollout(X)
    venv = gymnasium.make_vec("scenario_risk/CutIn-v0", num_envs=len(X), vectorization_mode="vector_entry_point")
    obs, info = venv.reset(seed=0, options={"params": X})
    policy = FSM()
    policy.reset(len(X))
    done = np.zeros(len(X), dtype=bool)
    while not done.all():
        obs, reward, terminated, truncated, info = venv.step(policy.act(obs))
        done = terminated | truncated
    for key in fast:
        assert np.array_equal(info[key], fast[key]), key


def test_rollout_matches_plain_python_oracle(rng):
    X = random_cutins(rng, 400)
    fast = envs.rollout(X)
    for i, params in enumerate(X):
        ref = spec_oracle.simulate(params)
        assert fast["collision"][i] == ref["collision"]
        np.testing.assert_allclose(fast["min_ttc"][i], ref["min_ttc"], rtol=1e-9)
        np.testing.assert_allclose(fast["impact_speed"][i], ref["impact_speed"], rtol=1e-9)


def test_chunks_do_not_change_results(rng):
    X = random_cutins(rng, 1001)
    whole, chunked = envs.rollout(X), envs.rollout(X, chunk_size=97)
    for key in whole:
        assert np.array_equal(whole[key], chunked[key])


def test_rollout_single_vector_and_bad_input():
    out = envs.rollout([30.0, 20.0, 0.8, 12.0])
    assert out["collision"].tolist() == [True]
    with pytest.raises(ValueError, match=r"distance \(row 1\)"):
        envs.rollout([[30.0, 20.0, 0.8, 12.0], [30.0, 20.0, 0.8, -1.0]])
    with pytest.raises(ValueError, match="controller"):
        envs.rollout([[30.0, 20.0, 0.8, 12.0]], controller="idm")


class ConstantSpeed:
    """A batched policy that never brakes."""

    def act(self, obs):
        return np.zeros((len(obs), 1))


def test_other_controllers_through_the_vector_env(rng):
    X = random_cutins(rng, 200)
    out = envs.rollout(X, controller=ConstantSpeed())
    for i, params in enumerate(X):
        ref = spec_oracle.simulate(params, speed_rule=_OracleConstantSpeed())
        assert out["collision"][i] == ref["collision"]
        np.testing.assert_allclose(out["min_ttc"][i], ref["min_ttc"], rtol=1e-9)
        np.testing.assert_allclose(out["impact_speed"][i], ref["impact_speed"], rtol=1e-9)
    # The FSM through the same path equals the fused kernel.
    fsm_path = envs.rollout(X, controller=FSM())
    fused = envs.rollout(X)
    for key in fused:
        assert np.array_equal(fsm_path[key], fused[key])


class _OracleConstantSpeed:
    def speed(self, x_e, v_e, *rest):
        return v_e


def test_finished_envs_stay_frozen_and_partial_reset(rng):
    X = np.array([[30.0, 20.0, 0.8, 12.0], [20.0, 25.0, 1.0, 30.0], [25.0, 15.0, 1.0, 20.0]])
    venv = envs.vector.CutInVectorEnv(num_envs=3)
    obs, info = venv.reset(options={"params": X})
    policy = FSM()
    policy.reset(3)
    obs, _, term, trunc, info = venv.step(policy.act(obs))
    assert term[1] and not term[0]  # cut-in faster and ahead: settled at once
    frozen = obs[1].copy()
    for _ in range(5):
        obs, reward, term, trunc, info = venv.step(policy.act(obs))
        assert np.array_equal(obs[1], frozen) and term[1] and reward[1] == 0.0
    before, done_before = obs.copy(), info["done"].copy()
    obs, info = venv.reset(options={"params": X[1:2], "reset_mask": [False, True, False]})
    assert not info["done"][1] and obs[1, 0] == pytest.approx(30.0)  # env 1 restarted: gap back at 30 m
    assert np.array_equal(obs[[0, 2]], before[[0, 2]]) and np.array_equal(info["done"][[0, 2]], done_before[[0, 2]])


def test_vector_env_checks_and_spaces():
    venv = gymnasium.make_vec("scenario_risk/CutIn-v0", num_envs=4, vectorization_mode="vector_entry_point")
    assert venv.single_observation_space.dtype == np.float64 and venv.observation_space.shape == (4, 7)
    obs, _ = venv.reset(seed=1)
    obs2, _ = venv.reset(seed=1)
    assert np.array_equal(obs, obs2) and venv.observation_space.contains(obs)
    with pytest.raises(ValueError, match="lateral_speed"):
        venv.reset(options={"params": np.tile([30.0, 20.0, 0.0, 12.0], (4, 1))})
    with pytest.raises(ValueError, match="actions"):
        venv.step(np.zeros((4, 2)))


def test_pfs_cfs_broadcast_like_the_oracle(rng):
    gap = rng.uniform(-2.0, 80.0, (50, 1))
    ego = rng.uniform(0.0, 40.0, (1, 40))
    lead = rng.uniform(0.0, 40.0, (50, 40))
    accel = rng.choice([0.0, -1.0, -3.0, -6.0, 1.0], (50, 40))
    p, c = pfs(gap, ego, lead), cfs(gap, ego, lead, accel)
    assert p.shape == c.shape == (50, 40)
    for i in range(50):
        for j in range(40):
            assert p[i, j] == pytest.approx(spec_oracle.pfs(gap[i, 0], ego[0, j], lead[i, j]), abs=1e-12)
            assert c[i, j] == pytest.approx(spec_oracle.cfs(gap[i, 0], ego[0, j], lead[i, j], accel[i, j]), abs=1e-12)
