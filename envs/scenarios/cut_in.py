"""The cut-in as a scenario of the R157 family: the existing definition (scenario.md, envs.params, envs.physics,
envs.kernel) unchanged, plus the fused rollout of the drivers other than the FSM.

The FSM keeps its own fused kernel (envs.kernel.rollout_batch), so `envs.rollout(X)` keeps every number it had.
The other drivers step the same state rows as the vector env (envs.kernel.reset_run / _record_step), so the
vector env driven by `envs.drivers.Driver(name)` equals this rollout exactly.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from envs.drivers import RULE_LANE_ENTRY, decide, initial_reaction
from envs.kernel import COLLIDED, IMPACT, MIN_TTC, N_STATE, _record_step, reset_run, rollout_batch as fsm_rollout_batch
from envs.observation import OBS_DIM, write_observation
from envs.params import PARAM_NAMES, PARAM_UNITS, is_valid, validate
from envs.cut_in import RANDOM_PARAMS_HIGH as RANDOM_HIGH, RANDOM_PARAMS_LOW as RANDOM_LOW

NAME = "cut-in"
DRIVER_RULE = RULE_LANE_ENTRY
UNITS: tuple[str, ...] = tuple(PARAM_UNITS[name] for name in PARAM_NAMES)
_X_E, _V_E, _A_E, _X_C, _Y_C, _U_C, _VY = range(7)


@njit(cache=True, error_model="numpy")
def _write_obs(o: np.ndarray, s: np.ndarray) -> None:
    write_observation(o, s[_X_E], s[_V_E], s[_A_E], s[_X_C], s[_Y_C], s[_U_C], s[_VY])


@njit(cache=True, error_model="numpy")
def rollout_run(params: np.ndarray, driver: int) -> tuple[bool, float, float]:
    """A built-in driver on one cut-in to the end: (collision, min_ttc [s], impact_speed [m/s])."""
    s = np.empty(N_STATE)
    o = np.empty(OBS_DIM)
    reset_run(s, params)
    _write_obs(o, s)
    reaction_s, dec, mode = initial_reaction(driver), 0.0, 0.0
    while True:
        accel, reaction_s, dec, mode = decide(
            driver, DRIVER_RULE, o[0], o[1], o[2], o[3], o[4], o[5], o[6], 0.0, reaction_s, dec, mode
        )
        terminated, truncated = _record_step(s, accel, True)
        _write_obs(o, s)
        if terminated or truncated:
            return s[COLLIDED] != 0.0, s[MIN_TTC], s[IMPACT]


@njit(cache=True, parallel=True, error_model="numpy")
def driver_rollout_batch(params: np.ndarray, driver: int, collided: np.ndarray, min_ttc: np.ndarray,
                         impact: np.ndarray) -> None:
    for i in prange(params.shape[0]):
        collided[i], min_ttc[i], impact[i] = rollout_run(params[i], driver)


def rollout_batch(params: np.ndarray, driver: int, collided: np.ndarray, min_ttc: np.ndarray,
                  impact: np.ndarray) -> None:
    """The fused rollout of a built-in driver over the rows (n, 4); the FSM through its own kernel."""
    if driver == 0:
        fsm_rollout_batch(params, collided, min_ttc, impact)
    else:
        driver_rollout_batch(params, driver, collided, min_ttc, impact)


__all__ = ["NAME", "PARAM_NAMES", "UNITS", "is_valid", "validate", "rollout_batch", "RANDOM_LOW", "RANDOM_HIGH"]
