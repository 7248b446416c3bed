"""The cut-in as a scenario of the R157 family (scenario.md, envs.params, envs.physics): its state row, the per-run
step, the batch steps of the vector env and the fused rollout of every built-in driver, compiled.

`advance_run` is the one step of a run with its records; `step_batch` applies it to a batch of runs with actions
from any policy (the native vector env) and `rollout_batch` fuses it with a built-in driver (the fast path behind
`envs.rollout`), so the vector env driven by `envs.drivers.Driver(name)` equals the rollout exactly. The FSM takes
the generic driver path too: it equals the cut-in's former FSM-only kernel bit for bit (tests/test_kernel_cut_in.py
and its oracle tests/cut_in_kernel_oracle.py).
"""

from __future__ import annotations

import sys

import numpy as np
from numba import njit

from envs.scenarios import common
from envs.scenarios.common import batch_loops, write_perceived
from envs.scenarios.cut_in import RANDOM_PARAMS_HIGH as RANDOM_HIGH, RANDOM_PARAMS_LOW as RANDOM_LOW
from envs.drivers import RULE_LANE_ENTRY, decide, initial_reaction
from envs.observation import OBS_DIM, write_observation
from envs.params import PARAM_NAMES, PARAM_UNITS, is_valid, validate
from envs.physics import (
    DT_S,
    HORIZON_STEPS,
    LENGTH_M,
    WIDTH_M,
    advance_cutin,
    advance_ego,
    boxes_overlap,
    current_lateral_speed,
    initial_state,
    outcome_is_settled,
    time_to_collision,
)

from envs.scenarios.cut_in import NAME  # noqa: E402 (the spec: one place)
DRIVER_RULE = RULE_LANE_ENTRY
UNITS: tuple[str, ...] = tuple(PARAM_UNITS[name] for name in PARAM_NAMES)

# Columns of the per-run state array (n, N_STATE), float64.
X_E, V_E, A_E, X_C, Y_C, U_C, VY, MIN_TTC, IMPACT, COLLIDED, DONE, STEPS = range(12)
N_STATE = 12


@njit(cache=True, error_model="numpy")
def step_scalars(
    x_e: float, v_e: float, x_c: float, y_c: float, u_c: float, vy: float, accel: float
) -> tuple[float, float, float, float, float, bool, float]:
    """Advance one run by dt with ego acceleration `accel` [m/s^2].

    Returns (x_e, v_e, a_e, x_c, y_c, collided, ttc) of the new state; ttc = 0 on a collision.
    """
    x_e_new, v_e_new = advance_ego(x_e, v_e, accel)
    x_c_new, y_c_new = advance_cutin(x_c, y_c, u_c, vy)
    a_e = (v_e_new - v_e) / DT_S
    dx = x_c_new - x_e_new
    if boxes_overlap(dx, y_c_new):
        return x_e_new, v_e_new, a_e, x_c_new, y_c_new, True, 0.0
    ttc = time_to_collision(dx, v_e_new, u_c, y_c_new, current_lateral_speed(y_c_new, vy))
    return x_e_new, v_e_new, a_e, x_c_new, y_c_new, False, ttc


@njit(cache=True, error_model="numpy")
def initial_run(params: np.ndarray) -> tuple[float, float, float, float, float, float, float]:
    """(x_e, v_e, x_c, y_c, u_c, vy, min_ttc) at t = 0 for parameters (ego_speed, cutin_speed, lateral_speed,
    distance)."""
    x_e, x_c, y_c = initial_state(params[3])
    v_e, u_c, vy = params[0], params[1], params[2]
    return x_e, v_e, x_c, y_c, u_c, vy, time_to_collision(x_c - x_e, v_e, u_c, y_c, current_lateral_speed(y_c, vy))


@njit(cache=True, error_model="numpy")
def reset_run(state: np.ndarray, params: np.ndarray) -> None:
    """Initial state row (N_STATE,) of the run with parameters (ego_speed, cutin_speed, lateral_speed, distance)."""
    x_e, v_e, x_c, y_c, u_c, vy, min_ttc = initial_run(params)
    state[X_E], state[V_E], state[A_E] = x_e, v_e, 0.0
    state[X_C], state[Y_C], state[U_C], state[VY] = x_c, y_c, u_c, vy
    state[MIN_TTC] = min_ttc
    state[IMPACT] = 0.0
    state[COLLIDED] = 0.0
    state[DONE] = 0.0
    state[STEPS] = 0.0


@njit(cache=True, error_model="numpy")
def advance_run(
    x_e: float, v_e: float, x_c: float, y_c: float, u_c: float, vy: float, min_ttc: float, steps: int,
    accel: float, early_termination: bool,
) -> tuple[float, float, float, float, float, float, int, bool, float, bool, bool]:
    """One step of a run with its records: step_scalars, the running min TTC, the end of the run.

    Returns (x_e, v_e, a_e, x_c, y_c, min_ttc, steps, collided, impact_speed, terminated, truncated).
    """
    x_e, v_e, a_e, x_c, y_c, collided, ttc = step_scalars(x_e, v_e, x_c, y_c, u_c, vy, accel)
    steps += 1
    min_ttc = min(min_ttc, ttc)
    impact = v_e - u_c if collided else 0.0
    terminated = collided or (early_termination and outcome_is_settled(x_c - x_e, v_e, u_c))
    truncated = not terminated and steps >= HORIZON_STEPS
    return x_e, v_e, a_e, x_c, y_c, min_ttc, steps, collided, impact, terminated, truncated


@njit(cache=True, error_model="numpy")
def step_run(state: np.ndarray, accel: float, early_termination: bool) -> tuple[bool, bool]:
    """Step one run of the state array in place with ego acceleration accel [m/s^2]; returns (terminated,
    truncated)."""
    x_e, v_e, a_e, x_c, y_c, min_ttc, steps, collided, impact, terminated, truncated = advance_run(
        state[X_E], state[V_E], state[X_C], state[Y_C], state[U_C], state[VY], state[MIN_TTC], int(state[STEPS]),
        accel, early_termination,
    )  # fmt: skip
    state[X_E], state[V_E], state[A_E], state[X_C], state[Y_C] = x_e, v_e, a_e, x_c, y_c
    state[MIN_TTC], state[STEPS] = min_ttc, float(steps)
    if collided:
        state[COLLIDED], state[IMPACT] = 1.0, impact
    if terminated or truncated:
        state[DONE] = 1.0
    return terminated, truncated


@njit(cache=True, error_model="numpy")
def write_obs(out: np.ndarray, state: np.ndarray) -> None:
    """The vector env's observation (OBS_DIM,) of a state row: envs.observation's seven fields."""
    s = state
    write_observation(out, s[X_E], s[V_E], s[A_E], s[X_C], s[Y_C], s[U_C], s[VY])


@njit(cache=True, error_model="numpy")
def rollout_run(params: np.ndarray, driver: int) -> tuple[bool, float, float]:
    """A built-in driver on one cut-in to the end: (collision, min_ttc [s], impact_speed [m/s]); the steps of the
    vector env (advance_run) on local scalars rather than a state row."""
    x_e, v_e, x_c, y_c, u_c, vy, min_ttc = initial_run(params)
    a_e, steps = 0.0, 0
    reaction_s, dec, mode = initial_reaction(driver), 0.0, 0.0
    while True:
        rel_x = x_c - x_e
        accel, reaction_s, dec, mode = decide(
            driver, DRIVER_RULE, abs(rel_x) - LENGTH_M, abs(y_c) - WIDTH_M, rel_x, v_e, u_c,
            current_lateral_speed(y_c, vy), a_e, 0.0, reaction_s, dec, mode,
        )  # fmt: skip
        x_e, v_e, a_e, x_c, y_c, min_ttc, steps, collided, impact, terminated, truncated = advance_run(
            x_e, v_e, x_c, y_c, u_c, vy, min_ttc, steps, accel, True
        )
        if terminated or truncated:
            return collided, min_ttc, impact


rollout_batch, reset_batch, step_batch = batch_loops(sys.modules[__name__])
"""rollout_run over the rows (n, 4) in parallel, and the vector env's reset and step of a batch (written once:
envs.scenarios.common.batch_loops)."""


__all__ = ["NAME", "PARAM_NAMES", "UNITS", "OBS_DIM", "N_STATE", "is_valid", "validate", "step_run", "step_scalars",
           "reset_batch", "step_batch", "rollout_batch", "RANDOM_LOW", "RANDOM_HIGH", "R157_OBS_DIM", "write_obs",
           "write_r157_obs", "record_step"]


# The R157 family's observation layout (envs.scenarios.common.OBS_FIELDS) for scenario_risk/CutIn-v1: the cut-in's
# seven fields and other_accel, which is 0 exactly (the cut-in vehicle never changes speed).
R157_OBS_DIM = common.OBS_DIM


@njit(cache=True, error_model="numpy")
def write_r157_obs(out: np.ndarray, state: np.ndarray) -> None:
    """The R157 layout's observation (R157_OBS_DIM,) of a state row (scenario_risk/CutIn-v1's; envs.scenario_env
    reads write_r157_obs where a kernel has one, else write_obs); its first seven fields are write_obs's."""
    s = state
    write_perceived(out, s[X_E], s[V_E], s[A_E], s[X_C], s[Y_C], s[U_C], current_lateral_speed(s[Y_C], s[VY]), 0.0)


@njit(cache=True, error_model="numpy")
def record_step(state: np.ndarray, early_termination: bool) -> tuple[bool, bool]:
    """The records of a step whose new positions and speeds (x_e, v_e, a_e, x_c, y_c) the highway-env env has written
    into the state row: advance_run's records from them; returns (terminated, truncated)."""
    s = state
    dx = s[X_C] - s[X_E]
    collided = boxes_overlap(dx, s[Y_C])
    ttc = 0.0 if collided else time_to_collision(dx, s[V_E], s[U_C], s[Y_C], current_lateral_speed(s[Y_C], s[VY]))
    steps = int(s[STEPS]) + 1
    s[MIN_TTC], s[STEPS] = min(s[MIN_TTC], ttc), float(steps)
    terminated = collided or (early_termination and outcome_is_settled(dx, s[V_E], s[U_C]))
    truncated = not terminated and steps >= HORIZON_STEPS
    if collided:
        s[COLLIDED], s[IMPACT] = 1.0, s[V_E] - s[U_C]
    if terminated or truncated:
        s[DONE] = 1.0
    return terminated, truncated
