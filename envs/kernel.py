"""The batched cut-in kernel: the per-run step of scenario.md over many runs, compiled.

`step_run` advances one run by one step; `step_batch` applies it to a batch of runs with actions from any policy
(the native vector env), and `rollout_batch` fuses it with the FSM (the fast path behind `envs.rollout`).
Both batch functions write the same per-run records, so they agree exactly.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from envs.fsm import TAU_S, fsm_decide
from envs.observation import OBS_DIM, write_observation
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

# Columns of the per-run state array (n, N_STATE), float64.
X_E, V_E, A_E, X_C, Y_C, U_C, VY, MIN_TTC, IMPACT, COLLIDED, DONE, STEPS = range(12)
N_STATE = 12


@njit(cache=True)
def step_run(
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


@njit(cache=True)
def reset_run(state: np.ndarray, params: np.ndarray) -> None:
    """Initial state row (N_STATE,) of the run with parameters (ego_speed, cutin_speed, lateral_speed, distance)."""
    x_e, x_c, y_c = initial_state(params[3])
    state[X_E], state[V_E], state[A_E] = x_e, params[0], 0.0
    state[X_C], state[Y_C], state[U_C], state[VY] = x_c, y_c, params[1], params[2]
    state[MIN_TTC] = time_to_collision(x_c - x_e, params[0], params[1], y_c, current_lateral_speed(y_c, params[2]))
    state[IMPACT] = 0.0
    state[COLLIDED] = 0.0
    state[DONE] = 0.0
    state[STEPS] = 0.0


@njit(cache=True)
def _record_step(state: np.ndarray, accel: float, early_termination: bool) -> tuple[bool, bool]:
    """Step one run in place; returns (terminated, truncated)."""
    x_e, v_e, a_e, x_c, y_c, collided, ttc = step_run(
        state[X_E], state[V_E], state[X_C], state[Y_C], state[U_C], state[VY], accel
    )
    state[X_E], state[V_E], state[A_E], state[X_C], state[Y_C] = x_e, v_e, a_e, x_c, y_c
    state[STEPS] += 1.0
    if ttc < state[MIN_TTC]:
        state[MIN_TTC] = ttc
    terminated = collided or (early_termination and outcome_is_settled(x_c - x_e, v_e, state[U_C]))
    if collided:
        state[COLLIDED] = 1.0
        state[IMPACT] = v_e - state[U_C]
    truncated = not terminated and state[STEPS] >= HORIZON_STEPS
    if terminated or truncated:
        state[DONE] = 1.0
    return terminated, truncated


@njit(cache=True)
def reset_batch(state: np.ndarray, params: np.ndarray, mask: np.ndarray, obs: np.ndarray) -> None:
    """Reset the runs where mask is True and write their observations."""
    for i in range(state.shape[0]):
        if mask[i]:
            reset_run(state[i], params[i])
            s = state[i]
            write_observation(obs[i], s[X_E], s[V_E], s[A_E], s[X_C], s[Y_C], s[U_C], s[VY])


@njit(cache=True)
def step_batch(
    state: np.ndarray,
    actions: np.ndarray,
    early_termination: bool,
    obs: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
) -> None:
    """Step every unfinished run with its action (n,) [m/s^2]; finished runs stay frozen (flags False)."""
    for i in range(state.shape[0]):
        s = state[i]
        if s[DONE] != 0.0:
            terminated[i] = False
            truncated[i] = False
            continue
        terminated[i], truncated[i] = _record_step(s, actions[i], early_termination)
        write_observation(obs[i], s[X_E], s[V_E], s[A_E], s[X_C], s[Y_C], s[U_C], s[VY])


@njit(cache=True)
def _rollout_run(params: np.ndarray, state: np.ndarray) -> None:
    """Run the FSM on one parameter row to the end, in the state row given."""
    reset_run(state, params)
    reaction_s, dec = TAU_S, 0.0
    while state[DONE] == 0.0:
        rel_x = state[X_C] - state[X_E]
        accel, reaction_s, dec = fsm_decide(
            abs(rel_x) - LENGTH_M,
            abs(state[Y_C]) - WIDTH_M,
            rel_x,
            state[V_E],
            state[U_C],
            current_lateral_speed(state[Y_C], state[VY]),
            state[A_E],
            reaction_s,
            dec,
        )
        _record_step(state, accel, True)


_BLOCK = 256  # rows per parallel task: one scratch state per task, not per row


@njit(cache=True, parallel=True)
def rollout_batch(params: np.ndarray, collided: np.ndarray, min_ttc: np.ndarray, impact: np.ndarray) -> None:
    """Run the FSM on every parameter row (n, 4) to the end; writes the (n,) outcomes."""
    n = params.shape[0]
    for b in prange((n + _BLOCK - 1) // _BLOCK):
        state = np.empty(N_STATE)
        for i in range(b * _BLOCK, min(n, (b + 1) * _BLOCK)):
            _rollout_run(params[i], state)
            collided[i] = state[COLLIDED] != 0.0
            min_ttc[i] = state[MIN_TTC]
            impact[i] = state[IMPACT]


def new_state(n: int) -> np.ndarray:
    """An all-finished state array for n runs (reset before stepping)."""
    state = np.zeros((n, N_STATE))
    state[:, DONE] = 1.0
    return state


__all__ = ["OBS_DIM", "N_STATE", "step_run", "reset_batch", "step_batch", "rollout_batch", "new_state"]
