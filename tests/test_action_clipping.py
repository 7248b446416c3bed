"""Actions outside the action space Box(-10, 10) [m/s^2] are clipped to it, by the single env and the vector env
alike; non-finite actions are refused."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import envs  # noqa: F401  (registers the ids)
from envs.scenarios.cut_in.env import ACCEL_BOUND
from envs.observation import OBS_INDEX
from envs.physics import DT_S

PARAMS = [30.0, 20.0, 0.8, 40.0]


def _speeds_single(actions):
    env = gymnasium.make("scenario_risk/CutIn-v0", early_termination=False)
    obs, _ = env.reset(options={"params": PARAMS})
    speeds = []
    for a in actions:
        obs, *_ = env.step(np.array([a]))
        speeds.append(obs[OBS_INDEX["ego_speed"]])
    return np.array(speeds)


def test_single_env_applies_the_clipped_action_against_the_spec():
    env = gymnasium.make("scenario_risk/CutIn-v0")
    assert env.action_space.low[0] == -ACCEL_BOUND and env.action_space.high[0] == ACCEL_BOUND
    for a in (100.0, -100.0, 3.0, -7.5, ACCEL_BOUND, 1e300):
        v = _speeds_single([a])[0]
        assert v == max(PARAMS[0] + float(np.clip(a, -ACCEL_BOUND, ACCEL_BOUND)) * DT_S, 0.0)
    # 100 m/s^2 for 5 steps is the same run as 10 m/s^2
    np.testing.assert_array_equal(_speeds_single([100.0] * 5), _speeds_single([10.0] * 5))


def test_vector_env_agrees_with_the_single_env_on_random_out_of_range_actions():
    rng = np.random.default_rng(3)
    n, steps = 6, 40
    actions = rng.uniform(-40, 40, size=(steps, n))
    X = np.column_stack([rng.uniform(20, 35, n), rng.uniform(10, 30, n), rng.uniform(0.3, 1.5, n),
                         rng.uniform(5, 60, n)])
    venv = gymnasium.make_vec("scenario_risk/CutIn-v0", num_envs=n, vectorization_mode="vector_entry_point",
                              early_termination=False)
    obs_v, _ = venv.reset(options={"params": X})
    trace_v, done = [], np.zeros(n, bool)
    for k in range(steps):
        obs_v, _, term, trunc, info_v = venv.step(actions[k][:, None])
        trace_v.append(obs_v.copy())
        done |= term | trunc
    trace_v = np.array(trace_v)
    for i in range(n):
        env = gymnasium.make("scenario_risk/CutIn-v0", early_termination=False)
        obs, _ = env.reset(options={"params": X[i]})
        for k in range(steps):
            obs, _, term, trunc, info = env.step(np.array([actions[k, i]]))
            np.testing.assert_array_equal(obs, trace_v[k, i])
            if term or trunc:
                break
        assert info["collision"] == info_v["collision"][i]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_are_refused_by_both(bad):
    env = gymnasium.make("scenario_risk/CutIn-v0")
    env.reset(options={"params": PARAMS})
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([bad]))
    venv = gymnasium.make_vec("scenario_risk/CutIn-v0", num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(options={"params": np.array([PARAMS, PARAMS])})
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.array([[0.0], [bad]]))
