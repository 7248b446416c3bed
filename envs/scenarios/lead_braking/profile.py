"""Lead braking with a braking profile: x = (ego_speed, gap, deceleration, speed_drop, profile_1, ..., profile_K).

The lead brakes from t = 0 until it has lost `speed_drop` (to standstill when speed_drop >= its speed), as in
envs.scenarios.lead_braking.kernel, but its deceleration varies over the event. With the nominal event duration
T = (v0 - v_target) / deceleration [s] and the normalised time u = t / T, the lead brakes at

    deceleration * m(u),   m(u) = h(u)^2 / (1 + sum_k c_k^2 / 2),   h(u) = 1 + sum_{k=1..K} c_k cos(k pi u)

so m >= 0 (the lead never speeds up while it brakes) and its mean over [0, 1] is exactly 1 (the cosines are
orthogonal on [0, 1]): `deceleration` stays the mean deceleration and `speed_drop` the speed lost, for every
real coefficient vector c = (profile_1, ..., profile_K). m is a density on [0, 1]: the share of the speed drop
lost per unit of normalised time, and h its square root (docs/r157.md, "Lead braking with a braking profile").
c = 0 is today's constant deceleration; K = 0 is envs.scenarios.lead_braking.kernel, bit for bit.

Discrete time: step j -> j + 1 (t_j = j dt) brakes at deceleration * m(u_j), u_j = (j + 1/2) dt / T (midpoint);
where u_j >= 1 (the discrete sum ran short of the drop by less than a step) the lead finishes at the mean
deceleration. Everything else (the ego's step, the records, early termination, the drivers' rule, the brake
lights `other_accel` = the current -deceleration * m) is envs.scenarios.lead_braking.kernel's own compiled functions,
called with the current deceleration; this module adds only that deceleration.

The compiled functions here serve every K (K is the width of the row); `ProfileKernel(K)` is the kernel of one
K, what envs.scenarios.spec.Scenario.kernel gives the rest of the code: its parameter names, state-row width and
valid set beside these functions. The specs name it "envs.scenarios.lead_braking.profile:k<K>" (this module's
`k4`, `k8`, `k16`, ..., made on first use for any K).
"""

from __future__ import annotations

import functools
import math
import re
import sys
from dataclasses import dataclass

import numpy as np
from numba import njit

from envs.drivers import decide, initial_reaction
from envs.physics import DT_S, HORIZON_STEPS, LENGTH_M, WIDTH_M
from envs.scenarios.lead_braking import kernel as base
from envs.scenarios.common import (  # noqa: F401  (OBS_DIM: the vector env's)
    OBS_DIM, batch_loops, valid_rows, write_perceived,
)

BASE_NAMES = base.PARAM_NAMES
BASE_UNITS = base.PARAM_UNITS
DRIVER_RULE = base.DRIVER_RULE
PROFILE_RANDOM = 0.4
"""reset() without params draws every coefficient uniform in +-PROFILE_RANDOM (the base box: lead_braking's)."""

X_E, V_E, A_E, X_L, V_L, V_TARGET, DECEL, MIN_TTC, IMPACT, COLLIDED, DONE, STEPS = range(12)  # lead_braking's
DU, INV_NORM, COEFFS = 12, 13, 14
"""State-row columns after lead_braking's twelve: the normalised time per step dt / T, the normaliser
1 / (1 + sum c_k^2 / 2), then the K coefficients."""


def name(K: int) -> str:
    """The registered scenario name of K coefficients: "lead-braking-k8"."""
    return f"lead-braking-k{K}"


def param_names(K: int) -> tuple[str, ...]:
    return BASE_NAMES + tuple(f"profile_{k}" for k in range(1, K + 1))


def param_units(K: int) -> tuple[str, ...]:
    return BASE_UNITS + ("1",) * K


def n_state(K: int) -> int:
    return COEFFS + K


def random_box(K: int) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the draws of reset() without params."""
    return (np.concatenate([base.RANDOM_LOW, np.full(K, -PROFILE_RANDOM)]),
            np.concatenate([base.RANDOM_HIGH, np.full(K, PROFILE_RANDOM)]))


def is_valid(X, K: int) -> np.ndarray:
    """Row-wise membership of the valid set, (n, 4 + K) -> (n,) bool: the four base parameters finite and > 0,
    every coefficient finite (any sign)."""
    X = np.asarray(X, dtype=np.float64).reshape(-1, 4 + K)
    with np.errstate(invalid="ignore"):
        return valid_rows(X[:, :4], np.ones(4, dtype=bool)) & np.isfinite(X[:, 4:]).all(axis=1)


def validate(X, K: int, copy: bool = True) -> np.ndarray:
    """(n, 4 + K) C-contiguous float64 parameters (one vector (4 + K,) too), or a ValueError naming the scenario,
    the first offending parameter and its row."""
    names, units, label = param_names(K), param_units(K), name(K)
    try:
        arr = np.array(X, dtype=np.float64, order="C", copy=True if copy else None)
    except (TypeError, ValueError):
        raise ValueError(f"{label} parameters must be numeric {names}, got {X!r}") from None
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != len(names):
        raise ValueError(f"{label} parameters must be {len(names)} values {names} per scenario, got shape "
                         f"{np.shape(X)}")
    ok = is_valid(arr, K)
    if not ok.all():
        row = int(np.flatnonzero(~ok)[0])
        for k, value in enumerate(arr[row]):
            if not np.isfinite(value):
                problem = "must be finite"
            elif k < 4 and value <= 0:
                problem = "must be > 0"
            else:
                continue
            where = f" (row {row})" if arr.shape[0] > 1 else ""
            raise ValueError(f"{label} {names[k]}{where} {problem} [{units[k]}], got {float(value)!r}")
    return arr


@njit(cache=True, error_model="numpy")
def inverse_norm(c: np.ndarray) -> float:
    """1 / (1 + sum c_k^2 / 2): one over the mean of h^2 on [0, 1]."""
    total = 1.0
    for k in range(c.shape[0]):
        total += 0.5 * c[k] * c[k]
    return 1.0 / total


@njit(cache=True, error_model="numpy")
def time_step(params: np.ndarray) -> float:
    """dt / T: the normalised time of one step, T = (v0 - v_target) / deceleration [s] the nominal duration."""
    v0 = params[0]
    return DT_S * params[2] / (v0 - max(v0 - params[3], 0.0))


@njit(cache=True, error_model="numpy")
def braking_factor(c: np.ndarray, step: int, du: float, inv_norm: float) -> float:
    """m(u_j), u_j = (j + 1/2) du: the lead's deceleration on step j over its mean (1.0 for K = 0, and from
    u_j >= 1 on)."""
    K = c.shape[0]
    if K == 0:
        return 1.0
    u = (step + 0.5) * du
    if u >= 1.0:
        return 1.0
    x = math.cos(math.pi * u)
    x2 = 2.0 * x
    h = 1.0 + c[0] * x
    t_prev, t = 1.0, x  # Chebyshev recurrence: cos(k pi u) = T_k(cos(pi u))
    for k in range(1, K):
        t_prev, t = t, x2 * t - t_prev
        h += c[k] * t
    return h * h * inv_norm


@njit(cache=True, error_model="numpy")
def braking_table(c: np.ndarray, du: float, inv_norm: float, n: int) -> np.ndarray:
    """braking_factor(c, j, du, inv_norm) for j < n, bit for bit, evaluated a coefficient at a time over all j
    (vectorised: the per-step Chebyshev recurrence is one serial chain of K steps). The fused rollout's way."""
    buf = np.empty((4, n))
    x2, t, t_prev, h = buf[0], buf[1], buf[2], buf[3]
    for j in range(n):
        u = (j + 0.5) * du
        x = math.cos(math.pi * u) if u < 1.0 else 0.0
        x2[j] = 2.0 * x
        t[j] = x
        t_prev[j] = 1.0
        h[j] = 1.0 + c[0] * x
    for k in range(1, c.shape[0]):
        ck = c[k]
        for j in range(n):
            t_next = x2[j] * t[j] - t_prev[j]
            t_prev[j] = t[j]
            t[j] = t_next
            h[j] += ck * t_next
    for j in range(n):
        h[j] = h[j] * h[j] * inv_norm if (j + 0.5) * du < 1.0 else 1.0
    return h


@njit(cache=True, error_model="numpy")
def current_deceleration(v_l: float, v_target: float, decel: float, c: np.ndarray, step: int, du: float,
                         inv_norm: float) -> float:
    """The lead's deceleration [m/s^2] on step `step`: decel * m(u_j) while it brakes (decel once done: unused)."""
    if v_l > v_target:
        return decel * braking_factor(c, step, du, inv_norm)
    return decel


@njit(cache=True, error_model="numpy")
def row_deceleration(s: np.ndarray) -> float:
    """current_deceleration of a state row (its step count is the step about to be taken)."""
    return current_deceleration(s[V_L], s[V_TARGET], s[DECEL], s[COEFFS:], int(s[STEPS]), s[DU], s[INV_NORM])


@njit(cache=True, error_model="numpy")
def reset_run(s: np.ndarray, params: np.ndarray) -> None:
    """State row at t = 0: lead_braking's twelve columns, then dt / T, the normaliser and the coefficients."""
    base.reset_run(s, params)
    s[DU] = time_step(params)
    s[INV_NORM] = inverse_norm(params[4:])
    s[COEFFS:] = params[4:]


record_step = base.record_step
"""The records of a state row just moved by one step (lead_braking's: the same twelve columns)."""


@njit(cache=True, error_model="numpy")
def step_run(s: np.ndarray, accel: float, early_termination: bool) -> tuple[bool, bool]:
    """Advance a state row by dt with ego acceleration accel [m/s^2]; returns (terminated, truncated)."""
    d_now = row_deceleration(s)
    s[X_E], s[V_E], s[A_E], s[X_L], s[V_L] = base.move(s[X_E], s[V_E], s[X_L], s[V_L], s[V_TARGET], d_now, accel)
    return base.record_step(s, early_termination)


@njit(cache=True, error_model="numpy")
def write_obs(o: np.ndarray, s: np.ndarray) -> None:
    """Observation of a state row: the lead, with its brake lights (its current acceleration)."""
    a_l = base.lead_accel(s[V_L], s[V_TARGET], row_deceleration(s))
    write_perceived(o, s[X_E], s[V_E], s[A_E], s[X_L], 0.0, s[V_L], 0.0, a_l)


@njit(cache=True, error_model="numpy")
def rollout_run(params: np.ndarray, driver: int) -> tuple[bool, float, float]:
    """A built-in driver on one parameter row (4 + K,) to the end: (collision, min_ttc [s], impact_speed [m/s]).

    lead_braking.rollout_run with the lead's current deceleration; the steps of step_run and write_obs, the
    braking factors of the steps with u_j < 1 computed up front (braking_table, the same numbers)."""
    v0, decel = params[0], params[2]
    v_target = max(v0 - params[3], 0.0)
    c = params[4:]
    du, inv_norm = time_step(params), inverse_norm(c)
    n_table = 0 if c.shape[0] == 0 else int(min(math.ceil(1.0 / du - 0.5) + 1.0, HORIZON_STEPS))
    table = braking_table(c, du, inv_norm, n_table)
    x_e, v_e, a_e, x_l, v_l = 0.0, v0, 0.0, params[1] + LENGTH_M, v0
    min_ttc, steps = base.ttc(x_e, v_e, x_l, v_l), 0
    reaction_s, dec, mode = initial_reaction(driver), 0.0, 0.0
    while True:
        if steps < n_table and v_l > v_target:
            d_now = decel * table[steps]
        else:
            d_now = current_deceleration(v_l, v_target, decel, c, steps, du, inv_norm)
        rel_x = x_l - x_e
        accel, reaction_s, dec, mode = decide(
            driver, DRIVER_RULE, abs(rel_x) - LENGTH_M, abs(0.0) - WIDTH_M, rel_x, v_e, v_l, 0.0, a_e,
            base.lead_accel(v_l, v_target, d_now), reaction_s, dec, mode,
        )  # fmt: skip
        x_e, v_e, a_e, x_l, v_l = base.move(x_e, v_e, x_l, v_l, v_target, d_now, accel)
        min_ttc, steps, collided, impact, terminated, truncated = base.record(
            x_e, v_e, x_l, v_l, v_target, min_ttc, steps, True
        )
        if terminated or truncated:
            return collided, min_ttc, impact


rollout_batch, reset_batch, step_batch = batch_loops(sys.modules[__name__])
"""rollout_run over the rows in parallel, and the vector env's reset and step of a batch (written once:
envs.scenarios.common.batch_loops)."""


@dataclass(frozen=True)
class ProfileKernel:
    """The kernel of lead braking with a braking profile of K coefficients (d = 4 + K), as the vector env, the
    highway-env env and the fused rollout read it: this module's compiled functions (shared by every K) and state
    columns, with the scenario's names, state-row width, valid set and draws of reset() without params."""

    K: int

    rollout_batch = staticmethod(rollout_batch)  # staticmethod: a numba dispatcher would bind as a method
    reset_batch = staticmethod(reset_batch)
    step_batch = staticmethod(step_batch)
    reset_run = staticmethod(reset_run)
    record_step = staticmethod(record_step)
    write_obs = staticmethod(write_obs)
    COLLIDED, DONE, IMPACT, MIN_TTC, STEPS = COLLIDED, DONE, IMPACT, MIN_TTC, STEPS
    OBS_DIM = OBS_DIM
    DRIVER_RULE = DRIVER_RULE

    @property
    def NAME(self) -> str:
        return name(self.K)

    @property
    def PARAM_NAMES(self) -> tuple[str, ...]:
        return param_names(self.K)

    @property
    def PARAM_UNITS(self) -> tuple[str, ...]:
        return param_units(self.K)

    @property
    def STRICTLY_POSITIVE(self) -> tuple[bool, ...]:
        """The base parameters > 0; the coefficients any finite number (SIGNED)."""
        return (True,) * 4 + (False,) * self.K

    @property
    def SIGNED(self) -> tuple[bool, ...]:
        return (False,) * 4 + (True,) * self.K

    @property
    def N_STATE(self) -> int:
        return n_state(self.K)

    @functools.cached_property
    def RANDOM_LOW(self) -> np.ndarray:
        return random_box(self.K)[0]

    @functools.cached_property
    def RANDOM_HIGH(self) -> np.ndarray:
        return random_box(self.K)[1]

    def validate(self, X, copy: bool = True) -> np.ndarray:
        """(n, 4 + K) float64 parameters, or a ValueError naming the parameter."""
        return validate(X, self.K, copy=copy)

    def is_valid(self, X) -> np.ndarray:
        """Row-wise membership of the valid set, (n, 4 + K) -> (n,) bool."""
        return is_valid(X, self.K)


@functools.cache
def _kernel(K: int) -> ProfileKernel:
    return ProfileKernel(K)


def __getattr__(attr: str) -> ProfileKernel:
    """`k<K>` (k4, k8, k16, ...): the ProfileKernel of K coefficients, one object per K."""
    match = re.fullmatch(r"k([1-9][0-9]*)", attr)
    if match is None:
        raise AttributeError(f"module {__name__!r} has no attribute {attr!r}")
    return _kernel(int(match.group(1)))
