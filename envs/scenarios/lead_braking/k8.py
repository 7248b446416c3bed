"""Lead braking with a braking profile of 8 cosine coefficients (d = 12): envs.scenarios.lead_braking.profile at K = 8.

x = (ego_speed, gap, deceleration, speed_drop, profile_1, ..., profile_8); the compiled functions are the
profile module's, shared by every K; this module names the scenario, its state-row width and its valid set.
"""

from __future__ import annotations

from envs.scenarios.lead_braking import profile
from envs.scenarios.lead_braking.profile import (  # noqa: F401  (the kernel interface: envs.vector, scenario_env)
    COLLIDED, DONE, IMPACT, MIN_TTC, OBS_DIM, STEPS, record_step, reset_batch, reset_run, rollout_batch,
    step_batch, write_obs,
)

K = 8
NAME = profile.name(K)
PARAM_NAMES: tuple[str, ...] = profile.param_names(K)
PARAM_UNITS: tuple[str, ...] = profile.param_units(K)
STRICTLY_POSITIVE = (True, True, True, True) + (False,) * K
"""The base parameters > 0; the coefficients any finite number (SIGNED)."""
SIGNED = (False,) * 4 + (True,) * K
RANDOM_LOW, RANDOM_HIGH = profile.random_box(K)
N_STATE = profile.n_state(K)


def validate(X, copy: bool = True):
    """(n, 12) float64 parameters, or a ValueError naming the parameter."""
    return profile.validate(X, K, copy=copy)


def is_valid(X):
    """Row-wise membership of the valid set, (n, 12) -> (n,) bool."""
    return profile.is_valid(X, K)
