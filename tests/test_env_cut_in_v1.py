"""scenario_risk/CutIn-v1 (the cut-in on the generic env, the family's 8-field observation) against CutIn-v0 (the
cut-in's own env and 7 fields, kept as a shim): the same runs, observations equal on the first 7 fields and
other_accel 0, outcomes identical; a user's 7-field policy keeps working on CutIn-v0 and through envs.rollout."""

from __future__ import annotations

import gymnasium
import numpy as np

import envs
from envs.scenarios.cut_in.env import RANDOM_PARAMS_HIGH, RANDOM_PARAMS_LOW
from envs.fsm import FSM
from envs.params import is_valid
from envs.scenarios.common import OBS_FIELDS
from envs.vector import ScenarioVectorEnv

KEYS = ("collision", "min_ttc", "impact_speed")


def _cut_ins(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    X = rng.uniform(RANDOM_PARAMS_LOW, RANDOM_PARAMS_HIGH, size=(4 * n, 4))
    return np.ascontiguousarray(X[is_valid(X)][:n])


class SevenFieldFSM(FSM):
    """A user's policy written for CutIn-v0's 7 fields: refuses any other width."""

    def act(self, obs):
        assert obs.shape[1] == 7, obs.shape
        return super().act(obs)


def test_single_env_v1_equals_v0_step_by_step():
    X = _cut_ins(25, seed=1)
    v0, v1 = gymnasium.make(envs.ENV_ID), gymnasium.make(envs.CUT_IN_V1_ENV_ID)
    assert v1.observation_space.shape == (len(OBS_FIELDS),) == (8,) and v0.observation_space.shape == (7,)
    collided = 0
    for x in X:
        o0, _ = v0.reset(options={"params": x})
        o1, _ = v1.reset(options={"params": x})
        p0, p1 = FSM(), FSM()
        p0.reset(1), p1.reset(1)
        done0 = done1 = False
        while not (done0 or done1):
            np.testing.assert_array_equal(o1[:7], o0)
            assert o1[7] == 0.0
            o0, _, t0, tr0, i0 = v0.step(p0.act(o0[None])[0])
            o1, _, t1, tr1, i1 = v1.step(p1.act(o1[None])[0])
            done0, done1 = t0 or tr0, t1 or tr1
            assert (t0, tr0) == (t1, tr1)
        for key in KEYS:
            assert i0[key] == i1[key], key
        collided += bool(i1["collision"])
    assert 0 < collided < len(X)


def test_vector_env_v1_equals_the_rollout_and_v0():
    X = _cut_ins(2000, seed=2)
    venv = gymnasium.make_vec(envs.CUT_IN_V1_ENV_ID, num_envs=len(X), vectorization_mode="vector_entry_point")
    assert isinstance(venv, ScenarioVectorEnv) and venv.observation_space.shape == (len(X), 8)
    v0 = gymnasium.make_vec(envs.ENV_ID, num_envs=len(X), vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(options={"params": X})
    obs0, _ = v0.reset(options={"params": X})
    p1, p0 = FSM(), FSM()
    p1.reset(len(X)), p0.reset(len(X))
    done = np.zeros(len(X), dtype=bool)
    while not done.all():
        np.testing.assert_array_equal(obs[:, :7], obs0)
        assert not obs[:, 7].any()
        obs, _, term, trunc, info = venv.step(p1.act(obs))
        obs0, _, _, _, info0 = v0.step(p0.act(obs0))
        done = term | trunc
    expected = envs.rollout(X)
    for key in KEYS:
        np.testing.assert_array_equal(info[key], expected[key], err_msg=key)
        np.testing.assert_array_equal(info0[key], expected[key], err_msg=key)


def test_a_seven_field_policy_keeps_working_on_v0():
    X = _cut_ins(300, seed=3)
    expected = envs.rollout(X)
    out = envs.rollout(X, controller=SevenFieldFSM())
    venv = gymnasium.make_vec(envs.ENV_ID, num_envs=len(X), vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(options={"params": X})
    policy = SevenFieldFSM()
    policy.reset(len(X))
    done = np.zeros(len(X), dtype=bool)
    while not done.all():
        obs, _, term, trunc, info = venv.step(policy.act(obs))
        done = term | trunc
    for key in KEYS:
        np.testing.assert_array_equal(out[key], expected[key], err_msg=key)
        np.testing.assert_array_equal(info[key], expected[key], err_msg=key)


def test_v1_passes_the_env_checker():
    from gymnasium.utils.env_checker import check_env

    check_env(gymnasium.make(envs.CUT_IN_V1_ENV_ID).unwrapped, skip_render_check=True)
    env = gymnasium.make(envs.CUT_IN_V1_ENV_ID)
    a, _ = env.reset(seed=5)
    b, _ = env.reset(seed=5)
    np.testing.assert_array_equal(a, b)
