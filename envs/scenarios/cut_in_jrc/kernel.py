"""The JRC's cut-in (its kernel): x = (ego_speed [m/s], cutin_speed [m/s], lateral_speed [m/s], distance [m]), the cut-in as
the JRC reference code's cut-in loop (ec-jrc/JRC-FSM, utility/comparison_cut_in.py) runs it.

The parameters mean what the JRC's loop variables mean: ego and cut-in speeds (constant for the cut-in vehicle),
the lateral speed the cut-in vehicle reaches, and the bumper-to-bumper gap at the *nominal start*, where the
cut-in vehicle is on the adjacent lane centre (y = 3.5 m) with the full lateral speed. Where this differs from
our `cut-in` (scenario.md, which starts at that nominal state): the JRC loop prepends a *ramp* in which the
lateral speed of the cut-in vehicle grows by 1.5 m/s^2 x 0.1 s per step, 0, 0.15, 0.30, ... m/s, for
n_ramp = ceil(lateral_speed / 0.15) steps, both vehicles at constant longitudinal speed, and the ego perceives
it and may react already then. So the run starts n_ramp steps before the nominal start, the cut-in vehicle
further out (y = 3.5 m + the ramp's lateral travel) and (ego_speed - cutin_speed) n_ramp dt further ahead, and
lasts n_ramp + 350 steps (35 s after the nominal start, as the JRC loop's iterations + ramp). What the ego
perceives at every step is the cut-in's observation: gaps, the cut-in vehicle's speed and its *current* lateral
speed towards the ego lane (the ramp's value during the ramp).

Departures from the JRC profile, outcome-neutral: the JRC's lateral profile overshoots the ego-lane centre by
less than one step's travel (< lateral_speed x 0.1 s) and reports the full lateral speed one step after arriving;
ours stops on the centre line, like the cut-in (only |y| < 1.9 m, the lateral overlap, matters once there).
Coordinates: the ego starts at x = 0 (the JRC's at -ego_speed n_ramp dt).

Valid set: ego_speed > 0, cutin_speed >= 0, distance > 0 (the cut-in's) and 0 < lateral_speed <= 10 m/s (the
ramp then lasts at most 67 steps; the JRC sweeps 0.1-1.7 m/s). No exposure world is bundled for this scenario:
assess it with --data.
"""

from __future__ import annotations

import sys

import numpy as np
from numba import njit

from envs.drivers import RULE_LANE_ENTRY, decide, initial_reaction
from envs.physics import (
    DT_S,
    HORIZON_STEPS,
    LANE_WIDTH_M,
    LENGTH_M,
    WIDTH_M,
    advance_ego,
    boxes_overlap,
    outcome_is_settled,
    time_to_collision,
)
from envs.scenarios.common import OBS_DIM, batch_loops, valid_rows, validate_params, write_perceived  # noqa: F401 (envs.vector reads it)

from envs.scenarios.cut_in_jrc import NAME, PARAM_NAMES, PARAM_UNITS  # noqa: E402 (the spec: one place)
UNITS = PARAM_UNITS
STRICTLY_POSITIVE = (True, False, True, True)
"""Valid set of the cut-in: ego_speed, lateral_speed, distance > 0, cutin_speed >= 0; and LATERAL_SPEED_MAX."""
LATERAL_SPEED_MAX = 10.0
"""Upper end of the valid lateral speeds [m/s]: bounds the ramp (and so a run) to 67 + 350 steps."""
RANDOM_LOW = np.array([10.0, 5.0, 0.2, 2.0])
RANDOM_HIGH = np.array([40.0, 40.0, 2.0, 60.0])
"""Box of the draws of reset() without params (the cut-in env's)."""
DRIVER_RULE = RULE_LANE_ENTRY
LATERAL_ACCEL_MPS2 = 1.5
"""Lateral acceleration of the ramp [m/s^2] (the JRC loop's lat_accel)."""
RAMP_STEP_MPS = LATERAL_ACCEL_MPS2 / 10.0
"""Growth of the lateral speed per 0.1 s step during the ramp [m/s] (the JRC's lat_accel / freq)."""

X_E, V_E, A_E, X_C, Y_C, U_C, VY, N_RAMP, MIN_TTC, IMPACT, COLLIDED, DONE, STEPS = range(13)
N_STATE = 13


def validate(X, copy: bool = True) -> np.ndarray:
    """(n, 4) float64 parameters, or a ValueError naming the parameter (the lateral speed's bound included)."""
    arr = validate_params(X, PARAM_NAMES, PARAM_UNITS, STRICTLY_POSITIVE, NAME, copy=copy)
    too_fast = arr[:, 2] > LATERAL_SPEED_MAX
    if too_fast.any():
        row = int(np.flatnonzero(too_fast)[0])
        where = f" (row {row})" if arr.shape[0] > 1 else ""
        raise ValueError(f"{NAME} lateral_speed{where} must be <= {LATERAL_SPEED_MAX:g} [m/s] (the JRC ramp of "
                         f"{LATERAL_ACCEL_MPS2:g} m/s^2 up to it), got {float(arr[row, 2])!r}")
    return arr


def is_valid(X) -> np.ndarray:
    """Row-wise membership of the valid set, (n, 4) -> (n,) bool."""
    X = np.asarray(X, dtype=np.float64).reshape(-1, 4)
    with np.errstate(invalid="ignore"):
        return valid_rows(X, np.array(STRICTLY_POSITIVE)) & (X[:, 2] <= LATERAL_SPEED_MAX)


@njit(cache=True, error_model="numpy")
def ramp_steps(vy: float) -> int:
    """Steps of the ramp before the nominal start: those k >= 0 with k x RAMP_STEP_MPS < vy (the JRC's
    len(np.arange(0, -vy, -0.15)))."""
    n = 0
    while n * RAMP_STEP_MPS < vy:
        n += 1
    return n


@njit(cache=True, error_model="numpy")
def lateral_speed_now(k: int, y_c: float, vy: float) -> float:
    """The cut-in vehicle's lateral speed towards the ego lane after k steps [m/s]: the ramp's k x 0.15 m/s up to
    vy, 0 once on the ego-lane centre."""
    if y_c <= 0.0:
        return 0.0
    return min(k * RAMP_STEP_MPS, vy)


@njit(cache=True, error_model="numpy")
def advance_cutin(x_c: float, y_c: float, u_c: float, vy: float, k: int) -> tuple[float, float]:
    """Step k -> k + 1 of the cut-in vehicle: constant longitudinal speed, the lateral speed of step k, stopping
    exactly on the ego-lane centre."""
    return x_c + u_c * DT_S, max(y_c - lateral_speed_now(k, y_c, vy) * DT_S, 0.0)


@njit(cache=True, error_model="numpy")
def initial_run(params: np.ndarray) -> tuple[float, float, float, float, float, float, int, float]:
    """(x_e, v_e, x_c, y_c, u_c, vy, n_ramp, min_ttc) at the start of the ramp (t = 0)."""
    v_e, u_c, vy, distance = params[0], params[1], params[2], params[3]
    n_ramp = ramp_steps(vy)
    lateral_travel = 0.0
    for k in range(n_ramp):
        lateral_travel += k * RAMP_STEP_MPS * DT_S
    x_c = distance + LENGTH_M + (v_e - u_c) * n_ramp * DT_S
    y_c = LANE_WIDTH_M + lateral_travel
    return 0.0, v_e, x_c, y_c, u_c, vy, n_ramp, time_to_collision(x_c, v_e, u_c, y_c, lateral_speed_now(0, y_c, vy))


@njit(cache=True, error_model="numpy")
def record(x_e: float, v_e: float, x_c: float, y_c: float, u_c: float, vy: float, n_ramp: int, min_ttc: float,
           steps: int, early_termination: bool) -> tuple[float, int, bool, float, bool, bool]:
    """The records of a state just moved by one step: (min_ttc, steps, collided, impact_speed, terminated,
    truncated); early termination as the cut-in's (envs.physics.outcome_is_settled), the horizon n_ramp + 350."""
    steps += 1
    dx = x_c - x_e
    collided = boxes_overlap(dx, y_c)
    impact = 0.0
    if collided:
        min_ttc, impact = 0.0, v_e - u_c
    else:
        min_ttc = min(min_ttc, time_to_collision(dx, v_e, u_c, y_c, lateral_speed_now(steps, y_c, vy)))
    terminated = collided or (early_termination and outcome_is_settled(dx, v_e, u_c))
    truncated = not terminated and steps >= n_ramp + HORIZON_STEPS
    return min_ttc, steps, collided, impact, terminated, truncated


@njit(cache=True, error_model="numpy")
def reset_run(s: np.ndarray, params: np.ndarray) -> None:
    """State row at t = 0 (the start of the ramp)."""
    x_e, v_e, x_c, y_c, u_c, vy, n_ramp, min_ttc = initial_run(params)
    s[X_E], s[V_E], s[A_E] = x_e, v_e, 0.0
    s[X_C], s[Y_C], s[U_C], s[VY], s[N_RAMP] = x_c, y_c, u_c, vy, float(n_ramp)
    s[MIN_TTC], s[IMPACT], s[COLLIDED], s[DONE], s[STEPS] = min_ttc, 0.0, 0.0, 0.0, 0.0


@njit(cache=True, error_model="numpy")
def record_step(s: np.ndarray, early_termination: bool) -> tuple[bool, bool]:
    """`record` on a state row just moved by one step; returns (terminated, truncated)."""
    min_ttc, steps, collided, impact, terminated, truncated = record(
        s[X_E], s[V_E], s[X_C], s[Y_C], s[U_C], s[VY], int(s[N_RAMP]), s[MIN_TTC], int(s[STEPS]), early_termination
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
    x_e, v_e = advance_ego(s[X_E], s[V_E], accel)
    s[A_E] = (v_e - s[V_E]) / DT_S
    s[X_E], s[V_E] = x_e, v_e
    s[X_C], s[Y_C] = advance_cutin(s[X_C], s[Y_C], s[U_C], s[VY], int(s[STEPS]))
    return record_step(s, early_termination)


@njit(cache=True, error_model="numpy")
def write_obs(o: np.ndarray, s: np.ndarray) -> None:
    """Observation of a state row (envs.scenarios.common.OBS_FIELDS; the cut-in vehicle never brakes)."""
    write_perceived(o, s[X_E], s[V_E], s[A_E], s[X_C], s[Y_C], s[U_C],
                    lateral_speed_now(int(s[STEPS]), s[Y_C], s[VY]), 0.0)


@njit(cache=True, error_model="numpy")
def rollout_run(params: np.ndarray, driver: int) -> tuple[bool, float, float]:
    """A built-in driver on one parameter row to the end: (collision, min_ttc [s], impact_speed [m/s]); the steps
    of step_run and write_obs on local scalars."""
    x_e, v_e, x_c, y_c, u_c, vy, n_ramp, min_ttc = initial_run(params)
    a_e, steps = 0.0, 0
    reaction_s, dec, mode = initial_reaction(driver), 0.0, 0.0
    while True:
        rel_x = x_c - x_e
        accel, reaction_s, dec, mode = decide(
            driver, DRIVER_RULE, abs(rel_x) - LENGTH_M, abs(y_c) - WIDTH_M, rel_x, v_e, u_c,
            lateral_speed_now(steps, y_c, vy), a_e, 0.0, reaction_s, dec, mode,
        )  # fmt: skip
        x_new, v_new = advance_ego(x_e, v_e, accel)
        a_e = (v_new - v_e) / DT_S
        x_e, v_e = x_new, v_new
        x_c, y_c = advance_cutin(x_c, y_c, u_c, vy, steps)
        min_ttc, steps, collided, impact, terminated, truncated = record(
            x_e, v_e, x_c, y_c, u_c, vy, n_ramp, min_ttc, steps, True
        )
        if terminated or truncated:
            return collided, min_ttc, impact


rollout_batch, reset_batch, step_batch = batch_loops(sys.modules[__name__])
"""rollout_run over the rows in parallel, and the vector env's reset and step of a batch (written once:
envs.scenarios.common.batch_loops)."""


__all__ = ["NAME", "PARAM_NAMES", "UNITS", "is_valid", "validate", "rollout_batch", "RANDOM_LOW", "RANDOM_HIGH",
           "ramp_steps", "lateral_speed_now"]
