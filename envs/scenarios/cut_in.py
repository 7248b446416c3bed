"""The cut-in as a scenario of the R157 family: the existing definition (scenario.md, envs.params, envs.physics,
envs.kernel) unchanged, plus the fused rollout of the drivers other than the FSM.

The FSM keeps its own fused kernel (envs.kernel.rollout_batch), so `envs.rollout(X)` keeps every number it had.
The other drivers take the same steps as the vector env (envs.kernel.advance_run), so the vector env driven by
`envs.drivers.Driver(name)` equals this rollout exactly. The vector env's state row and batch steps
(N_STATE, COLLIDED, DONE, MIN_TTC, IMPACT, reset_batch, step_batch) are envs.kernel's, named here as every
scenario module names its own (envs.scenario_vector.ScenarioVectorEnv).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from envs.drivers import RULE_LANE_ENTRY, decide, initial_reaction
from envs.kernel import (  # noqa: F401  (the state row and the batch steps of the vector env)
    COLLIDED,
    DONE,
    IMPACT,
    MIN_TTC,
    N_STATE,
    advance_run,
    initial_run,
    reset_batch,
    rollout_batch as fsm_rollout_batch,
    step_batch,
)
from envs.observation import OBS_DIM  # noqa: F401 (envs.vector reads it)
from envs.physics import LENGTH_M, WIDTH_M, current_lateral_speed
from envs.params import PARAM_NAMES, PARAM_UNITS, is_valid, validate
from envs.cut_in import RANDOM_PARAMS_HIGH as RANDOM_HIGH, RANDOM_PARAMS_LOW as RANDOM_LOW

NAME = "cut-in"
DRIVER_RULE = RULE_LANE_ENTRY
UNITS: tuple[str, ...] = tuple(PARAM_UNITS[name] for name in PARAM_NAMES)


@njit(cache=True, error_model="numpy")
def rollout_run(params: np.ndarray, driver: int) -> tuple[bool, float, float]:
    """A built-in driver on one cut-in to the end: (collision, min_ttc [s], impact_speed [m/s]); the steps of the
    vector env (envs.kernel.advance_run) on local scalars, as envs.kernel.rollout_run does for the FSM."""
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
