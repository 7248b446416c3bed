"""The cut-out's kernel: x = (ego_speed [m/s], gap [m], lateral_speed [m/s], obstacle_distance [m]).

At t = 0 the lead drives in the ego lane `gap` metres ahead (bumper to bumper) at the ego's speed and starts to
leave the lane at the constant `lateral_speed` until it is on the adjacent lane centre (3.5 m aside); a stationary
vehicle stands in the ego lane `obstacle_distance` metres beyond the lead's front bumper (to its rear bumper).
Perception (JRC, docs/r157.md): while the lead is within the wandering zone (lateral offset <= 0.375 m) the ego
perceives nothing; beyond it, the stationary vehicle. If the lead's box overlaps the stationary vehicle's, the
lead stops dead there and the ego perceives the stopped lead. The ego may collide with either vehicle.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from numba import njit

from envs.drivers import RULE_EVENT, decide, initial_reaction
from envs.physics import DT_S, HORIZON_STEPS, LANE_WIDTH_M, LENGTH_M, WIDTH_M, advance_ego, boxes_overlap
from envs.scenarios.common import (
    OBS_DIM,  # noqa: F401 (envs.vector reads it)
    batch_loops,
    box_ttc,
    valid_rows,
    validate_params,
)

from envs.scenarios.cut_out import NAME, PARAM_NAMES, PARAM_UNITS  # noqa: E402 (the spec: one place)
STRICTLY_POSITIVE = (True, True, True, True)
"""Valid set: every parameter finite and > 0."""
RANDOM_LOW = np.array([5.0, 5.0, 0.1, 2.0])
RANDOM_HIGH = np.array([36.0, 60.0, 3.0, 150.0])
"""Box of the draws of reset() without params."""
DRIVER_RULE = RULE_EVENT
WANDERING_ZONE_M = 0.375
"""Lateral offset of the lead [m] beyond which the ego sees past it (R157 Annex 4 Appendix 3; JRC 0.375)."""

X_E, V_E, A_E, X_C, Y_C, V_C, VY, CRASHED, X_S, MIN_TTC, IMPACT, COLLIDED, DONE, STEPS = range(14)
N_STATE = 14


def validate(X, copy: bool = True) -> np.ndarray:
    """(n, 4) float64 cut-out parameters, or a ValueError naming the parameter."""
    return validate_params(X, PARAM_NAMES, PARAM_UNITS, STRICTLY_POSITIVE, NAME, copy=copy)


def is_valid(X) -> np.ndarray:
    """Row-wise membership of the valid set, (n, 4) -> (n,) bool."""
    return valid_rows(np.asarray(X, dtype=np.float64).reshape(-1, 4), np.array(STRICTLY_POSITIVE))


@njit(cache=True, error_model="numpy")
def lateral_speed_now(y_c: float, vy: float, crashed: bool) -> float:
    """The lead's current lateral speed away from the ego lane [m/s]: vy until on the adjacent lane centre."""
    return vy if (not crashed and y_c < LANE_WIDTH_M) else 0.0


@njit(cache=True, error_model="numpy")
def advance_cutout(x_c: float, y_c: float, v_c: float, vy: float, crashed: bool,
                   x_s: float) -> tuple[float, float, float, bool]:
    """One step of the lead: constant speeds, stopping on the adjacent lane centre; it stops dead where its box
    overlaps the stationary vehicle's (centre x_s on y = 0). Returns (x_c, y_c, v_c, crashed)."""
    if crashed:
        return x_c, y_c, v_c, crashed
    x_c = x_c + v_c * DT_S
    y_c = min(y_c + lateral_speed_now(y_c, vy, False) * DT_S, LANE_WIDTH_M)
    if boxes_overlap(x_s - x_c, y_c):
        return x_c, y_c, 0.0, True
    return x_c, y_c, v_c, False


@njit(cache=True, error_model="numpy")
def ttc(x_e: float, v_e: float, x_c: float, y_c: float, v_c: float, vy: float, crashed: bool, x_s: float) -> float:
    """Smallest 2-D TTC [s] of the ego with the lead and with the stationary vehicle."""
    lead = box_ttc(x_c - x_e, y_c, v_c - v_e, lateral_speed_now(y_c, vy, crashed))
    return min(lead, box_ttc(x_s - x_e, 0.0, -v_e, 0.0))


@njit(cache=True, error_model="numpy")
def reset_run(s: np.ndarray, params: np.ndarray) -> None:
    """State row at t = 0."""
    v0 = params[0]
    s[X_E], s[V_E], s[A_E] = 0.0, v0, 0.0
    s[X_C], s[Y_C], s[V_C], s[VY], s[CRASHED] = params[1] + LENGTH_M, 0.0, v0, params[2], 0.0
    s[X_S] = s[X_C] + params[3] + LENGTH_M
    s[MIN_TTC] = ttc(s[X_E], v0, s[X_C], 0.0, v0, params[2], False, s[X_S])
    s[IMPACT], s[COLLIDED], s[DONE], s[STEPS] = 0.0, 0.0, 0.0, 0.0


@njit(cache=True, error_model="numpy")
def move(x_e: float, v_e: float, x_c: float, y_c: float, v_c: float, vy: float, crashed: bool, x_s: float,
         accel: float) -> tuple[float, float, float, float, float, float, bool]:
    """Every vehicle one step on: (x_e, v_e, a_e, x_c, y_c, v_c, crashed)."""
    x_e_new, v_e_new = advance_ego(x_e, v_e, accel)
    x_c, y_c, v_c, crashed = advance_cutout(x_c, y_c, v_c, vy, crashed, x_s)
    return x_e_new, v_e_new, (v_e_new - v_e) / DT_S, x_c, y_c, v_c, crashed


@njit(cache=True, error_model="numpy")
def record(x_e: float, v_e: float, x_c: float, y_c: float, v_c: float, vy: float, crashed: bool, x_s: float,
           min_ttc: float, steps: int, early_termination: bool) -> tuple[float, int, bool, float, bool, bool]:
    """The records of a state just moved by one step: (min_ttc, steps, collided, impact_speed, terminated,
    truncated). Early termination (valid for an ego that never speeds up): a collision, or the ego at a standstill
    (the stationary vehicle stays, the lead stands or drives away)."""
    steps += 1
    hit_lead = boxes_overlap(x_c - x_e, y_c)
    collided = hit_lead or boxes_overlap(x_s - x_e, 0.0)
    impact = 0.0
    if collided:
        min_ttc = 0.0
        impact = v_e - v_c if hit_lead else v_e
    else:
        min_ttc = min(min_ttc, ttc(x_e, v_e, x_c, y_c, v_c, vy, crashed, x_s))
    terminated = collided or (early_termination and v_e == 0.0)
    truncated = not terminated and steps >= HORIZON_STEPS
    return min_ttc, steps, collided, impact, terminated, truncated


@njit(cache=True, error_model="numpy")
def record_step(s: np.ndarray, early_termination: bool) -> tuple[bool, bool]:
    """`record` on a state row just moved by one step; returns (terminated, truncated)."""
    min_ttc, steps, collided, impact, terminated, truncated = record(
        s[X_E], s[V_E], s[X_C], s[Y_C], s[V_C], s[VY], s[CRASHED] != 0.0, s[X_S], s[MIN_TTC], int(s[STEPS]),
        early_termination,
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
    x_e, v_e, a_e, x_c, y_c, v_c, crashed = move(
        s[X_E], s[V_E], s[X_C], s[Y_C], s[V_C], s[VY], s[CRASHED] != 0.0, s[X_S], accel
    )
    s[X_E], s[V_E], s[A_E], s[X_C], s[Y_C], s[V_C] = x_e, v_e, a_e, x_c, y_c, v_c
    s[CRASHED] = 1.0 if crashed else 0.0
    return record_step(s, early_termination)


@njit(cache=True, error_model="numpy")
def perceive(x_e: float, x_c: float, y_c: float, crashed: bool,
             x_s: float) -> tuple[float, float, float, float]:
    """What the ego perceives: (gap, lateral_gap, rel_x [m], speed [m/s]) of the stopped lead, else of the
    stationary vehicle once the lead is out of the wandering zone, else nothing (+inf, +inf, +inf, 0)."""
    if crashed:
        rel_x = x_c - x_e
        return abs(rel_x) - LENGTH_M, abs(y_c) - WIDTH_M, rel_x, 0.0
    if y_c > WANDERING_ZONE_M:
        rel_x = x_s - x_e
        return abs(rel_x) - LENGTH_M, -WIDTH_M, rel_x, 0.0
    return math.inf, math.inf, math.inf, 0.0


@njit(cache=True, error_model="numpy")
def write_obs(o: np.ndarray, s: np.ndarray) -> None:
    """Observation of a state row (envs.scenarios.common.OBS_FIELDS); every perceived vehicle stands still."""
    o[0], o[1], o[2], o[4] = perceive(s[X_E], s[X_C], s[Y_C], s[CRASHED] != 0.0, s[X_S])
    o[3], o[5], o[6], o[7] = s[V_E], 0.0, s[A_E], 0.0


@njit(cache=True, error_model="numpy")
def rollout_run(params: np.ndarray, driver: int) -> tuple[bool, float, float]:
    """A built-in driver on one parameter row to the end: (collision, min_ttc [s], impact_speed [m/s]).

    The steps of step_run and write_obs on local scalars."""
    v0, vy = params[0], params[2]
    x_e, v_e, a_e = 0.0, v0, 0.0
    x_c, y_c, v_c, crashed = params[1] + LENGTH_M, 0.0, v0, False
    x_s = x_c + params[3] + LENGTH_M
    min_ttc, steps = ttc(x_e, v_e, x_c, y_c, v_c, vy, crashed, x_s), 0
    reaction_s, dec, mode = initial_reaction(driver), 0.0, 0.0
    while True:
        gap, lateral_gap, rel_x, v_o = perceive(x_e, x_c, y_c, crashed, x_s)
        accel, reaction_s, dec, mode = decide(
            driver, DRIVER_RULE, gap, lateral_gap, rel_x, v_e, v_o, 0.0, a_e, 0.0, reaction_s, dec, mode
        )
        x_e, v_e, a_e, x_c, y_c, v_c, crashed = move(x_e, v_e, x_c, y_c, v_c, vy, crashed, x_s, accel)
        min_ttc, steps, collided, impact, terminated, truncated = record(
            x_e, v_e, x_c, y_c, v_c, vy, crashed, x_s, min_ttc, steps, True
        )
        if terminated or truncated:
            return collided, min_ttc, impact


rollout_batch, reset_batch, step_batch = batch_loops(sys.modules[__name__])
"""rollout_run over the rows in parallel, and the vector env's reset and step of a batch (written once:
envs.scenarios.common.batch_loops)."""
