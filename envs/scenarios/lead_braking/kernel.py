"""Lead-vehicle braking: x = (ego_speed [m/s], gap [m], deceleration [m/s^2], speed_drop [m/s]).

At t = 0 the lead drives in the ego lane `gap` metres ahead (bumper to bumper) at the ego's speed and starts to
brake at the constant `deceleration` until it has lost `speed_drop` (to standstill when speed_drop >= its speed),
then holds its speed. The ego perceives the lead all the time, its brake lights included (`other_accel`).
One step k -> k+1: the driver reads state k; ego: v = max(v + a dt, 0), x += v dt; lead: v = max(v - d dt,
target) while braking, x += v dt; then the box-overlap test and the 2-D TTC on state k+1 (JRC car following,
docs/r157.md).
"""

from __future__ import annotations

import sys

import numpy as np
from numba import njit

from envs.drivers import RULE_EVENT, decide, initial_reaction
from envs.physics import DT_S, HORIZON_STEPS, LENGTH_M, WIDTH_M, advance_ego, boxes_overlap
from envs.scenarios.common import OBS_DIM, batch_loops, box_ttc, validate_params, valid_rows, write_perceived  # noqa: F401 (envs.vector reads it)

from envs.scenarios.lead_braking import NAME, PARAM_NAMES, PARAM_UNITS  # noqa: E402 (the spec: one place)
STRICTLY_POSITIVE = (True, True, True, True)
"""Valid set: every parameter finite and > 0."""
RANDOM_LOW = np.array([5.0, 5.0, 1.0, 2.0])
RANDOM_HIGH = np.array([36.0, 60.0, 9.0, 36.0])
"""Box of the draws of reset() without params."""
DRIVER_RULE = RULE_EVENT

X_E, V_E, A_E, X_L, V_L, V_TARGET, DECEL, MIN_TTC, IMPACT, COLLIDED, DONE, STEPS = range(12)
N_STATE = 12


def validate(X, copy: bool = True) -> np.ndarray:
    """(n, 4) float64 lead-braking parameters, or a ValueError naming the parameter."""
    return validate_params(X, PARAM_NAMES, PARAM_UNITS, STRICTLY_POSITIVE, NAME, copy=copy)


def is_valid(X) -> np.ndarray:
    """Row-wise membership of the valid set, (n, 4) -> (n,) bool."""
    return valid_rows(np.asarray(X, dtype=np.float64).reshape(-1, 4), np.array(STRICTLY_POSITIVE))


@njit(cache=True, error_model="numpy")
def lead_accel(v_l: float, v_target: float, decel: float) -> float:
    """The lead's current acceleration [m/s^2]: -decel while it brakes, 0 once at its target speed."""
    return -decel if v_l > v_target else 0.0


@njit(cache=True, error_model="numpy")
def advance_lead(x_l: float, v_l: float, v_target: float, decel: float) -> tuple[float, float]:
    """One step of the lead: brake at decel down to v_target, then hold it (the new speed moves it)."""
    if v_l > v_target:
        v_l = max(v_l - decel * DT_S, v_target)
    return x_l + v_l * DT_S, v_l


@njit(cache=True, error_model="numpy")
def ttc(x_e: float, v_e: float, x_l: float, v_l: float) -> float:
    """2-D TTC [s] of ego and lead (same lane) at their current velocities."""
    return box_ttc(x_l - x_e, 0.0, v_l - v_e, 0.0)


@njit(cache=True, error_model="numpy")
def reset_run(s: np.ndarray, params: np.ndarray) -> None:
    """State row at t = 0."""
    v0 = params[0]
    s[X_E], s[V_E], s[A_E] = 0.0, v0, 0.0
    s[X_L], s[V_L] = params[1] + LENGTH_M, v0
    s[V_TARGET], s[DECEL] = max(v0 - params[3], 0.0), params[2]
    s[MIN_TTC] = ttc(s[X_E], v0, s[X_L], v0)
    s[IMPACT], s[COLLIDED], s[DONE], s[STEPS] = 0.0, 0.0, 0.0, 0.0


@njit(cache=True, error_model="numpy")
def move(x_e: float, v_e: float, x_l: float, v_l: float, v_target: float, decel: float,
         accel: float) -> tuple[float, float, float, float, float]:
    """Both vehicles one step on: (x_e, v_e, a_e, x_l, v_l)."""
    x_e_new, v_e_new = advance_ego(x_e, v_e, accel)
    x_l, v_l = advance_lead(x_l, v_l, v_target, decel)
    return x_e_new, v_e_new, (v_e_new - v_e) / DT_S, x_l, v_l


@njit(cache=True, error_model="numpy")
def record(x_e: float, v_e: float, x_l: float, v_l: float, v_target: float, min_ttc: float, steps: int,
           early_termination: bool) -> tuple[float, int, bool, float, bool, bool]:
    """The records of a state just moved by one step: (min_ttc, steps, collided, impact_speed, terminated,
    truncated). Early termination, valid for an ego that never speeds up: a collision; the ego at a standstill
    (the lead stands or drives away); or the lead done braking, ahead and not slower (the gap only grows)."""
    steps += 1
    collided = boxes_overlap(x_l - x_e, 0.0)
    impact = 0.0
    if collided:
        min_ttc, impact = 0.0, v_e - v_l
    else:
        min_ttc = min(min_ttc, ttc(x_e, v_e, x_l, v_l))
    settled = v_e == 0.0 or (v_l <= v_target and v_e <= v_l and x_l - x_e >= LENGTH_M)
    terminated = collided or (early_termination and settled)
    truncated = not terminated and steps >= HORIZON_STEPS
    return min_ttc, steps, collided, impact, terminated, truncated


@njit(cache=True, error_model="numpy")
def record_step(s: np.ndarray, early_termination: bool) -> tuple[bool, bool]:
    """`record` on a state row just moved by one step; returns (terminated, truncated)."""
    min_ttc, steps, collided, impact, terminated, truncated = record(
        s[X_E], s[V_E], s[X_L], s[V_L], s[V_TARGET], s[MIN_TTC], int(s[STEPS]), early_termination
    )
    s[MIN_TTC], s[STEPS] = min_ttc, float(steps)
    if collided:
        s[COLLIDED], s[IMPACT] = 1.0, impact
    if terminated or truncated:
        s[DONE] = 1.0
    return terminated, truncated


@njit(cache=True, error_model="numpy")
def step_run(s: np.ndarray, accel: float, early_termination: bool) -> tuple[bool, bool]:
    """Advance a state row by dt with ego acceleration accel [m/s^2]; returns (terminated, truncated)."""
    s[X_E], s[V_E], s[A_E], s[X_L], s[V_L] = move(s[X_E], s[V_E], s[X_L], s[V_L], s[V_TARGET], s[DECEL], accel)
    return record_step(s, early_termination)


@njit(cache=True, error_model="numpy")
def write_obs(o: np.ndarray, s: np.ndarray) -> None:
    """Observation of a state row: the lead, with its brake lights."""
    write_perceived(o, s[X_E], s[V_E], s[A_E], s[X_L], 0.0, s[V_L], 0.0, lead_accel(s[V_L], s[V_TARGET], s[DECEL]))


@njit(cache=True, error_model="numpy")
def rollout_run(params: np.ndarray, driver: int) -> tuple[bool, float, float]:
    """A built-in driver on one parameter row to the end: (collision, min_ttc [s], impact_speed [m/s]).

    The steps of step_run and write_obs on local scalars."""
    v0, decel = params[0], params[2]
    v_target = max(v0 - params[3], 0.0)
    x_e, v_e, a_e, x_l, v_l = 0.0, v0, 0.0, params[1] + LENGTH_M, v0
    min_ttc, steps = ttc(x_e, v_e, x_l, v_l), 0
    reaction_s, dec, mode = initial_reaction(driver), 0.0, 0.0
    while True:
        rel_x = x_l - x_e
        accel, reaction_s, dec, mode = decide(
            driver, DRIVER_RULE, abs(rel_x) - LENGTH_M, abs(0.0) - WIDTH_M, rel_x, v_e, v_l, 0.0, a_e,
            lead_accel(v_l, v_target, decel), reaction_s, dec, mode,
        )  # fmt: skip
        x_e, v_e, a_e, x_l, v_l = move(x_e, v_e, x_l, v_l, v_target, decel, accel)
        min_ttc, steps, collided, impact, terminated, truncated = record(
            x_e, v_e, x_l, v_l, v_target, min_ttc, steps, True
        )
        if terminated or truncated:
            return collided, min_ttc, impact


rollout_batch, reset_batch, step_batch = batch_loops(sys.modules[__name__])
"""rollout_run over the rows in parallel, and the vector env's reset and step of a batch (written once:
envs.scenarios.common.batch_loops)."""


