"""The Fuzzy Safety Model (FSM; Mattas et al., JRC), the UN R157 benchmark driver, as scenario.md defines it.

Scalar compiled functions hold the model once; the numpy-broadcasting `pfs`/`cfs`, the batched `FSM` policy and
the fused rollout kernel all call them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, vectorize

from envs.observation import OBS_INDEX
from envs.physics import DT_S, LENGTH_M

TAU_S = 0.75
"""Reaction time [s]; also the initial reaction counter."""
B_COMF = 4.0
"""Comfortable deceleration [m/s^2]."""
B_MAX = 6.0
"""Maximum deceleration [m/s^2]."""
B_LEAD = 7.0
"""Assumed deceleration of the other vehicle [m/s^2]."""
MARGIN_D_M = 2.0
"""Distance margin m_d [m], subtracted from the gap in PFS."""
MARGIN_S_M = 2.0
"""Safe-distance margin m_s [m], added to PFS's safe distance."""
JERK = 12.65
"""Deceleration build-up [m/s^3]."""
DEC_CAP = 0.774 * 9.81
"""Deceleration cap [m/s^2]."""


@njit(cache=True, error_model="numpy")
def _ramp(d: float, d_safe: float, d_unsafe: float) -> float:
    """0 above the safe distance, 1 below the unsafe one, linear in between."""
    if d > d_safe:
        return 0.0
    if d < d_unsafe:
        return 1.0
    if d_safe == d_unsafe:  # degenerate ramp and d exactly on it: not unsafe
        return 0.0
    return (d - d_safe) / (d_unsafe - d_safe)


@njit(cache=True, error_model="numpy")
def pfs_scalar(gap: float, ego_speed: float, lead_speed: float) -> float:
    """Proactive fuzzy safety in [0, 1]; gap [m] bumper to bumper, speeds [m/s]."""
    d = gap - MARGIN_D_M
    lead_stop = lead_speed * lead_speed / (2.0 * B_LEAD)
    d_safe = ego_speed * TAU_S + ego_speed * ego_speed / (2.0 * B_COMF) - lead_stop + MARGIN_S_M
    d_unsafe = ego_speed * TAU_S + ego_speed * ego_speed / (2.0 * B_MAX) - lead_stop
    return _ramp(d, d_safe, d_unsafe)


@njit(cache=True, error_model="numpy")
def cfs_scalar(gap: float, ego_speed: float, lead_speed: float, ego_accel: float) -> float:
    """Critical fuzzy safety in [0, 1]; gap [m], speeds [m/s], ego acceleration [m/s^2]."""
    if ego_speed <= lead_speed:
        return 0.0
    a_f = max(ego_accel, -B_COMF)
    if ego_speed + TAU_S * a_f < lead_speed:
        closing = ego_speed - lead_speed
        return 1.0 if gap < closing * closing / abs(2.0 * ego_accel) else 0.0
    base = (ego_speed + a_f * TAU_S / 2.0 - lead_speed) * TAU_S
    closing = ego_speed + a_f * TAU_S - lead_speed
    d_safe = base + closing * closing / (2.0 * B_COMF)
    d_unsafe = base + closing * closing / (2.0 * B_MAX)
    return _ramp(gap, d_safe, d_unsafe)


@njit(cache=True, error_model="numpy")
def is_relevant(rel_x: float, lateral_gap: float, ego_speed: float, lead_speed: float, lateral_speed: float) -> bool:
    """Whether the other vehicle matters to the ego; rel_x = x_c - x_e [m], lateral_gap = |y_c| - W [m]."""
    if rel_x < 0.0:  # ego ahead
        return False
    if lateral_gap > 0.0:
        if lateral_speed <= 0.0:
            return False
        closing = ego_speed - lead_speed
        passing_s = math.inf if closing == 0.0 else (abs(rel_x) + LENGTH_M) / closing
        if lateral_gap / lateral_speed > passing_s + 0.1:  # arrives laterally after the ego has passed it
            return False
    return True


@njit(cache=True, error_model="numpy")
def fsm_decide(
    gap: float,
    lateral_gap: float,
    rel_x: float,
    ego_speed: float,
    lead_speed: float,
    lateral_speed: float,
    ego_accel: float,
    reaction_s: float,
    dec: float,
) -> tuple[float, float, float]:
    """One FSM decision: (ego acceleration [m/s^2], new reaction counter [s], new deceleration [m/s^2])."""
    if not is_relevant(rel_x, lateral_gap, ego_speed, lead_speed, lateral_speed):
        return 0.0, reaction_s, dec
    p = pfs_scalar(gap, ego_speed, lead_speed)
    c = cfs_scalar(gap, ego_speed, lead_speed, ego_accel)
    if p + c <= 0.0:
        return 0.0, reaction_s, dec
    if reaction_s > 0.0:  # one reaction delay per run; the counter is never reset
        return 0.0, reaction_s - DT_S, dec
    target = B_COMF + c * (B_MAX - B_COMF) if c > 0.0 else p * B_COMF
    dec = min(dec + JERK * DT_S, DEC_CAP, target)
    return -dec, reaction_s, dec


@vectorize(["float64(float64, float64, float64)"], cache=True)
def pfs(gap, ego_speed, lead_speed):
    """PFS in [0, 1], numpy-broadcasting: gap [m], ego and lead speeds [m/s]."""
    return pfs_scalar(gap, ego_speed, lead_speed)


@vectorize(["float64(float64, float64, float64, float64)"], cache=True)
def cfs(gap, ego_speed, lead_speed, ego_accel):
    """CFS in [0, 1], numpy-broadcasting: gap [m], speeds [m/s], ego acceleration [m/s^2]."""
    return cfs_scalar(gap, ego_speed, lead_speed, ego_accel)


_GAP, _LAT_GAP, _REL_X = OBS_INDEX["gap"], OBS_INDEX["lateral_gap"], OBS_INDEX["rel_x"]
_EGO_V, _OTHER_V, _OTHER_VY = OBS_INDEX["ego_speed"], OBS_INDEX["other_speed"], OBS_INDEX["other_lateral_speed"]
_EGO_A = OBS_INDEX["ego_accel"]


@njit(cache=True, error_model="numpy")
def _act_batch(obs: np.ndarray, reaction_s: np.ndarray, dec: np.ndarray, out: np.ndarray) -> None:
    for i in range(obs.shape[0]):
        o = obs[i]
        out[i, 0], reaction_s[i], dec[i] = fsm_decide(
            o[_GAP], o[_LAT_GAP], o[_REL_X], o[_EGO_V], o[_OTHER_V], o[_OTHER_VY], o[_EGO_A], reaction_s[i], dec[i]
        )


class FSM:
    """The FSM as a batched policy: observations (n, k) -> ego accelerations (n, 1) [m/s^2].

    Each of the n runs has its own state (reaction counter [s], deceleration [m/s^2]); `reset(n)` starts n runs.

    >>> import numpy as np
    >>> policy = FSM()
    >>> policy.reset(1)
    >>> obs = np.array([[50.0, 1.6, 54.3, 20.0, 20.0, 1.0, 0.0]])  # nothing to fear: same speeds, far gap
    >>> policy.act(obs)
    array([[0.]])
    """

    def __init__(self) -> None:
        self.reaction_s_ = np.empty(0)
        self.dec_ = np.empty(0)

    def reset(self, n: int = 1) -> None:
        """Start n new runs: reaction counter tau, deceleration 0."""
        self.reaction_s_ = np.full(int(n), TAU_S)
        self.dec_ = np.zeros(int(n))

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Ego acceleration (n, 1) [m/s^2] for observations (n, k) of the cut-in env; advances the per-run state."""
        obs = np.ascontiguousarray(obs, dtype=np.float64)
        if obs.ndim == 1:
            obs = obs[None, :]
        if obs.shape[0] != self.reaction_s_.shape[0]:
            raise ValueError(f"FSM was reset for {self.reaction_s_.shape[0]} runs, got {obs.shape[0]} observations")
        out = np.empty((obs.shape[0], 1))
        _act_batch(obs, self.reaction_s_, self.dec_, out)
        return out
