"""The cut-in physics of scenario.md, written once as scalar compiled functions.

The highway-env environment, the native vector env and the fused rollout all call these, so the three agree to
the last bit. State of one run: ego (x_e, v_e) on y = 0; cutting-in vehicle (x_c, y_c) with constant longitudinal
speed u_c [m/s] and lateral speed vy [m/s] towards the ego lane until y_c = 0. SI units throughout.
"""

from __future__ import annotations

import math

from numba import njit

DT_S = 0.1
"""Time step [s] (10 Hz)."""
HORIZON_STEPS = 350
"""Steps of a full run (35 s)."""
LENGTH_M = 4.3
"""Vehicle length [m] (both vehicles)."""
WIDTH_M = 1.9
"""Vehicle width [m] (both vehicles)."""
LANE_WIDTH_M = 3.5
"""Lane width [m]; the cutting-in vehicle starts on the adjacent lane centre, y = 3.5 m."""


@njit(cache=True, error_model="numpy")
def initial_state(distance: float) -> tuple[float, float, float]:
    """(x_e, x_c, y_c) [m] at t = 0 for a bumper-to-bumper gap `distance` [m]."""
    return 0.0, distance + LENGTH_M, LANE_WIDTH_M


@njit(cache=True, error_model="numpy")
def current_lateral_speed(y_c: float, vy: float) -> float:
    """Lateral speed [m/s] of the cutting-in vehicle in a state: vy until it is on the ego lane centre, then 0."""
    return vy if y_c > 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def advance_ego(x_e: float, v_e: float, accel: float) -> tuple[float, float]:
    """One semi-implicit Euler step of the ego: the new speed max(v + a dt, 0) moves the vehicle."""
    v_next = max(v_e + accel * DT_S, 0.0)
    return x_e + v_next * DT_S, v_next


@njit(cache=True, error_model="numpy")
def advance_cutin(x_c: float, y_c: float, u_c: float, vy: float) -> tuple[float, float]:
    """One step of the cutting-in vehicle: constant speeds, stopping exactly on the ego lane centre."""
    return x_c + u_c * DT_S, max(y_c - current_lateral_speed(y_c, vy) * DT_S, 0.0)


@njit(cache=True, error_model="numpy")
def boxes_overlap(dx: float, y_c: float) -> bool:
    """Axis-aligned boxes overlap (strictly), dx = x_c - x_e [m], y_c the lateral offset [m]."""
    return abs(y_c) - WIDTH_M < 0.0 and abs(dx) - LENGTH_M < 0.0


@njit(cache=True, error_model="numpy")
def time_to_collision(dx: float, v_e: float, u_c: float, y_c: float, vy_now: float) -> float:
    """2-D time-to-collision [s] at constant velocities; +inf if the boxes would never overlap.

    Longitudinal overlap holds while |dx - vr t| < L (vr = v_e - u_c), lateral while |y_c| - vy t < W;
    the TTC is the start of the intersection of both open time sets with t >= 0.
    """
    vr = v_e - u_c
    if vr == 0.0:
        if abs(dx) >= LENGTH_M:
            return math.inf
        lon_lo, lon_hi = -math.inf, math.inf
    else:
        t1 = (dx - LENGTH_M) / vr
        t2 = (dx + LENGTH_M) / vr
        lon_lo, lon_hi = min(t1, t2), max(t1, t2)
    lat_gap = abs(y_c) - WIDTH_M
    if lat_gap < 0.0:
        lat_lo = -math.inf  # lateral overlap, once reached, lasts: the vehicle stops on y = 0
    elif vy_now > 0.0:
        lat_lo = lat_gap / vy_now
    else:
        return math.inf
    start = max(0.0, lon_lo, lat_lo)
    return start if start < lon_hi else math.inf


@njit(cache=True, error_model="numpy")
def outcome_is_settled(dx: float, v_e: float, u_c: float) -> bool:
    """True when no later step can change any outcome, for an ego that never speeds up (such as the FSM).

    Cutting-in vehicle fully ahead and not slower: the gap can only grow. Ego fully ahead and not slower: the
    other vehicle is irrelevant to the ego, which keeps its speed. Either way the boxes never overlap again and
    every later TTC is +inf.
    """
    return (dx >= LENGTH_M and v_e <= u_c) or (dx <= -LENGTH_M and v_e >= u_c)
