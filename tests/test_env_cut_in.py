"""The highway-env cut-in env with the FSM against scenario.md's check values and a plain-Python oracle."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from conftest import random_cutins
from gymnasium.utils.env_checker import check_env

import envs
import spec_oracle
from envs.fsm import FSM

CHECK_VALUES = [  # scenario.md: params, collision, impact_speed, min_ttc
    ((25.0, 15.0, 1.0, 20.0), False, 0.0, 0.339873),
    ((30.0, 20.0, 0.8, 12.0), True, 3.935, 0.0),
    ((20.0, 18.0, 1.5, 5.0), False, 0.0, 1.7),
    ((33.3, 27.8, 0.6, 30.0), False, 0.0, 4.654545),
    ((15.0, 5.0, 1.2, 25.0), False, 0.0, 1.348981),
]

BOUNDARY = {  # scenario.md: (ego, cut-in) [km/h] -> largest colliding gap + 1 for v_lat 0.3 ... 1.7 m/s
    (60, 20): [None, None, 21, 21, 21, 21],
    (60, 40): [None, None, 8, 8, 8, 8],
    (90, 60): [None, None, 14, 14, 14, 14],
    (120, 80): [None, None, 21, 21, 21, 21],
}
LATERAL_SPEEDS = [0.3, 0.5, 0.7, 1.0, 1.3, 1.7]


def run(env, params, record=False):
    """One run with the FSM; returns the last info and, if asked, per-step (state, highway-env crashed)."""
    obs, info = env.reset(options={"params": params})
    policy = FSM()
    policy.reset(1)
    steps = []
    while True:
        obs, reward, terminated, truncated, info = env.step(policy.act(obs)[0])
        if record:
            u = env.unwrapped
            steps.append((u.vehicle.position[0], u.cutin_vehicle.position[0], u.cutin_vehicle.position[1], info))
        if terminated or truncated:
            return info, steps


@pytest.fixture(scope="module")
def env():
    e = gymnasium.make("scenario_risk/CutIn-v0")
    yield e
    e.close()


@pytest.mark.parametrize("params, collision, impact_speed, min_ttc", CHECK_VALUES)
def test_check_values(env, params, collision, impact_speed, min_ttc):
    info, _ = run(env, params)
    assert info["collision"] is collision
    assert info["impact_speed"] == pytest.approx(impact_speed, abs=1e-6)
    assert info["min_ttc"] == pytest.approx(min_ttc, abs=1e-6)


GAPS = np.arange(1.0, 121.0)


def _boundary(collided) -> int | None:
    """Largest colliding gap of GAPS, + 1 (scenario.md's table), from a collision flag per gap; None: none."""
    hits = GAPS[np.asarray(collided, dtype=bool)]
    return int(hits.max()) + 1 if len(hits) else None


def test_boundary_table(env):
    # the 2880-run scan by the fused rollout (equal to this env: tests/test_batched.py), then the env
    # itself on both sides of every boundary; the whole scan through the env is the slow test below
    for (ego_kmh, cut_kmh), expected in BOUNDARY.items():
        for v_lat, want in zip(LATERAL_SPEEDS, expected):
            params = np.array([[ego_kmh / 3.6, cut_kmh / 3.6, v_lat, g] for g in GAPS])
            got = _boundary(envs.rollout(params, "fsm")["collision"])
            assert got == want, (ego_kmh, cut_kmh, v_lat)
            if got is not None:
                assert run(env, (ego_kmh / 3.6, cut_kmh / 3.6, v_lat, got - 1.0))[0]["collision"]
            for g in (got, 120.0) if got is not None else (1.0, 120.0):
                assert not run(env, (ego_kmh / 3.6, cut_kmh / 3.6, v_lat, float(g)))[0]["collision"]


@pytest.mark.slow
def test_boundary_table_through_the_env(env):
    for (ego_kmh, cut_kmh), expected in BOUNDARY.items():
        for v_lat, want in zip(LATERAL_SPEEDS, expected):
            got = _boundary([run(env, (ego_kmh / 3.6, cut_kmh / 3.6, v_lat, g))[0]["collision"] for g in GAPS])
            assert got == want, (ego_kmh, cut_kmh, v_lat)


def test_oracle_agrees_with_env_and_check_values(env, rng):
    for params, collision, impact_speed, min_ttc in CHECK_VALUES:
        ref = spec_oracle.simulate(params)
        assert ref["collision"] is collision
        assert ref["impact_speed"] == pytest.approx(impact_speed, abs=1e-6)
        assert ref["min_ttc"] == pytest.approx(min_ttc, abs=1e-6)
    for params in random_cutins(rng, 150):
        info, _ = run(env, params)
        ref = spec_oracle.simulate(params)
        assert info["collision"] == ref["collision"]
        np.testing.assert_allclose(info["min_ttc"], ref["min_ttc"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(info["impact_speed"], ref["impact_speed"], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("n", [250, pytest.param(1000, marks=pytest.mark.slow)])
def test_early_termination_and_highway_env_collisions_agree_with_full_runs(rng, n):
    """On n random cut-ins (250 in the default suite, 1000 in the slow one): early termination never changes an
    outcome, and highway-env's rectangle test (look-ahead switched off) reports exactly the spec's box overlap on
    every step of every full run."""
    X = random_cutins(rng, n)
    early = gymnasium.make("scenario_risk/CutIn-v0")
    full = gymnasium.make("scenario_risk/CutIn-v0", early_termination=False)
    collisions = 0
    for params in X:
        a, _ = run(early, params)
        b, steps = run(full, params, record=True)
        assert (a["collision"], a["min_ttc"], a["impact_speed"]) == (b["collision"], b["min_ttc"], b["impact_speed"])
        assert b["collision"] or len(steps) == spec_oracle.STEPS  # the full run really ran all 350 steps
        for x_e, x_c, y_c, info in steps:
            assert info["crashed"] == spec_oracle.overlap(x_e, x_c, y_c)
        collisions += b["collision"]
    assert 0.05 * n < collisions < 0.95 * n  # the set mixes collisions and misses


def test_check_env_passes():
    env = gymnasium.make("scenario_risk/CutIn-v0").unwrapped
    check_env(env, skip_render_check=True)


def test_spaces_are_float64(env):
    assert env.observation_space.dtype == np.float64
    assert env.action_space.dtype == np.float64
    obs, _ = env.reset(seed=3)
    assert obs.dtype == np.float64 and env.observation_space.contains(obs)


def test_same_seed_same_trajectory():
    def trajectory(seed, params=None):
        e = gymnasium.make("scenario_risk/CutIn-v0")
        options = None if params is None else {"params": params}
        obs, info = e.reset(seed=seed, options=options)
        policy, out = FSM(), [obs]
        policy.reset(1)
        while True:
            obs, r, term, trunc, info = e.step(policy.act(obs)[0])
            out.append(obs)
            if term or trunc:
                return np.array(out), info["params"]

    a, pa = trajectory(7)
    b, pb = trajectory(7)
    assert np.array_equal(a, b) and np.array_equal(pa, pb)
    c, pc = trajectory(8)
    assert not np.array_equal(pa, pc)  # another seed draws another scenario (4 parameters against 4)
    assert not np.array_equal(a[0], c[0])  # so the run starts from another observation too
    d, _ = trajectory(1, (30.0, 20.0, 0.8, 12.0))
    e, _ = trajectory(2, (30.0, 20.0, 0.8, 12.0))
    assert np.array_equal(d, e)


@pytest.mark.parametrize(
    "params, name",
    [
        ((np.nan, 20.0, 1.0, 10.0), "ego_speed"),
        ((30.0, np.inf, 1.0, 10.0), "cutin_speed"),
        ((30.0, -1.0, 1.0, 10.0), "cutin_speed"),
        ((-5.0, 20.0, 1.0, 10.0), "ego_speed"),
        ((0.0, 20.0, 1.0, 10.0), "ego_speed"),
        ((30.0, 20.0, 0.0, 10.0), "lateral_speed"),
        ((30.0, 20.0, 1.0, 0.0), "distance"),
        ((30.0, 20.0, 1.0, -np.inf), "distance"),
        ((30.0, 20.0, 1.0), "4 values"),
        (("fast", 20.0, 1.0, 10.0), "numeric"),
        (((30.0, 20.0, 1.0, 10.0), (30.0, 20.0, 1.0, 10.0)), "one cut-in scenario"),
    ],
)
def test_invalid_parameters_are_refused(env, params, name):
    with pytest.raises(ValueError, match=name):
        env.reset(options={"params": params})


def test_a_refused_reset_leaves_the_env_usable():
    env = gymnasium.make("scenario_risk/CutIn-v0")
    with pytest.raises(ValueError, match="distance"):
        env.reset(options={"params": (30.0, 20.0, 1.0, -1.0)})
    info, _ = run(env, (30.0, 20.0, 0.8, 12.0))
    assert info["collision"]


def test_unknown_config_key_is_refused():
    with pytest.raises(ValueError, match="early_terminaton"):
        gymnasium.make("scenario_risk/CutIn-v0", early_terminaton=False)


def test_zero_cutin_speed_is_valid(env):
    info, _ = run(env, (20.0, 0.0, 1.0, 40.0))
    assert isinstance(info["collision"], bool)


def test_registration_is_idempotent():
    import importlib

    importlib.reload(envs)
    envs._register()
    assert gymnasium.spec(envs.ENV_ID).entry_point == "envs.scenarios.cut_in.env:CutInEnv"


def test_rgb_array_render():
    e = gymnasium.make("scenario_risk/CutIn-v0", render_mode="rgb_array")
    e.reset(options={"params": (30.0, 20.0, 0.8, 12.0)})
    frame = e.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # a drawn road, not a blank image
    e.close()
