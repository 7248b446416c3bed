"""The cut-in's former fused FSM kernel (envs/kernel.py until the cut-in took the generic rollout of
envs.scenarios.cut_in.kernel), kept verbatim as the tests' oracle: the slow simple version the generic rollout with the FSM
must equal bit for bit (tests/test_kernel_cut_in.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from envs.fsm import TAU_S, fsm_decide
from envs.observation import write_observation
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


@njit(cache=True, error_model="numpy")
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
    """One step of a run with its records: step_run, the running min TTC, the end of the run.

    Returns (x_e, v_e, a_e, x_c, y_c, min_ttc, steps, collided, impact_speed, terminated, truncated).
    """
    x_e, v_e, a_e, x_c, y_c, collided, ttc = step_run(x_e, v_e, x_c, y_c, u_c, vy, accel)
    steps += 1
    min_ttc = min(min_ttc, ttc)
    impact = v_e - u_c if collided else 0.0
    terminated = collided or (early_termination and outcome_is_settled(x_c - x_e, v_e, u_c))
    truncated = not terminated and steps >= HORIZON_STEPS
    return x_e, v_e, a_e, x_c, y_c, min_ttc, steps, collided, impact, terminated, truncated


@njit(cache=True, error_model="numpy")
def _record_step(state: np.ndarray, accel: float, early_termination: bool) -> tuple[bool, bool]:
    """Step one run of the state array in place; returns (terminated, truncated)."""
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
def reset_batch(state: np.ndarray, params: np.ndarray, mask: np.ndarray, obs: np.ndarray) -> None:
    """Reset the runs where mask is True and write their observations."""
    for i in range(state.shape[0]):
        if mask[i]:
            reset_run(state[i], params[i])
            s = state[i]
            write_observation(obs[i], s[X_E], s[V_E], s[A_E], s[X_C], s[Y_C], s[U_C], s[VY])


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
def rollout_run(params: np.ndarray) -> tuple[bool, float, float]:
    """Run the FSM on one parameter row to its end: (collision, min_ttc [s], impact_speed [m/s]).

    The same steps as the vector env with the FSM policy, on local scalars rather than a state row.
    """
    x_e, v_e, x_c, y_c, u_c, vy, min_ttc = initial_run(params)
    a_e, reaction_s, dec, steps = 0.0, TAU_S, 0.0, 0
    while True:
        rel_x = x_c - x_e
        accel, reaction_s, dec = fsm_decide(
            abs(rel_x) - LENGTH_M, abs(y_c) - WIDTH_M, rel_x, v_e, u_c, current_lateral_speed(y_c, vy), a_e,
            reaction_s, dec,
        )  # fmt: skip
        x_e, v_e, a_e, x_c, y_c, min_ttc, steps, collided, impact, terminated, truncated = advance_run(
            x_e, v_e, x_c, y_c, u_c, vy, min_ttc, steps, accel, True
        )
        if terminated or truncated:
            return collided, min_ttc, impact


@njit(cache=True, parallel=True, error_model="numpy")
def rollout_batch(params: np.ndarray, collided: np.ndarray, min_ttc: np.ndarray, impact: np.ndarray) -> None:
    """Run the FSM on every parameter row (n, 4) to the end; writes the (n,) outcomes."""
    for i in prange(params.shape[0]):
        collided[i], min_ttc[i], impact[i] = rollout_run(params[i])


