"""The observation of the cut-in env: what a driver model needs, float64, one row per run."""

from __future__ import annotations

import numpy as np
from numba import njit

from envs.physics import LENGTH_M, WIDTH_M, current_lateral_speed

OBS_FIELDS: tuple[str, ...] = (
    "gap",  # bumper-to-bumper gap |x_e - x_c| - L [m]
    "lateral_gap",  # free lateral space |y_c| - W [m] (negative once the boxes overlap laterally)
    "rel_x",  # x_c - x_e [m], centre to centre (> 0: the other vehicle is ahead)
    "ego_speed",  # [m/s]
    "other_speed",  # longitudinal speed of the cutting-in vehicle [m/s]
    "other_lateral_speed",  # its current lateral speed towards the ego lane [m/s] (0 on the centre line)
    "ego_accel",  # (v_e[k] - v_e[k-1]) / dt [m/s^2], 0 at k = 0
)
OBS_INDEX: dict[str, int] = {name: k for k, name in enumerate(OBS_FIELDS)}
OBS_DIM = len(OBS_FIELDS)


@njit(cache=True, error_model="numpy")
def write_observation(
    out: np.ndarray, x_e: float, v_e: float, a_e: float, x_c: float, y_c: float, u_c: float, vy: float
) -> None:
    """Fill `out` (OBS_DIM,) with the observation of a state (see OBS_FIELDS)."""
    rel_x = x_c - x_e
    out[0] = abs(rel_x) - LENGTH_M
    out[1] = abs(y_c) - WIDTH_M
    out[2] = rel_x
    out[3] = v_e
    out[4] = u_c
    out[5] = current_lateral_speed(y_c, vy)
    out[6] = a_e
