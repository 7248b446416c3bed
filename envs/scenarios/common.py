"""What every R157 scenario shares: the observation layout, the general 2-D TTC of two boxes, validation.

SI units throughout; vehicles are axis-aligned 4.3 m x 1.9 m boxes (envs.physics), 10 Hz, 35 s.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from types import ModuleType

import numpy as np
from numba import njit, prange

from envs.observation import OBS_FIELDS as CUT_IN_OBS_FIELDS
from envs.params import check_parameters, valid_rows  # noqa: F401  (valid_rows: part of this module's API)
from envs.physics import LENGTH_M, WIDTH_M

OBS_FIELDS: tuple[str, ...] = CUT_IN_OBS_FIELDS + (
    "other_accel",  # current acceleration of the perceived vehicle [m/s^2] (< 0: its brake lights are on)
)
"""Observation of the lead-braking and cut-out envs: the cut-in's seven fields about the one vehicle the ego
perceives, plus its acceleration. Nothing perceived: gap, lateral_gap, rel_x = +inf, the other's speeds 0."""
OBS_DIM = len(OBS_FIELDS)


@njit(cache=True, error_model="numpy")
def _overlap_times(d: float, v: float, half: float) -> tuple[float, float]:
    """Open time interval where |d + v t| < half; (inf, -inf) when empty."""
    if v == 0.0:
        if abs(d) < half:
            return -math.inf, math.inf
        return math.inf, -math.inf
    inv = 1.0 / v
    t1 = (-half - d) * inv
    t2 = (half - d) * inv
    return (t2, t1) if v < 0.0 else (t1, t2)


@njit(cache=True, error_model="numpy")
def box_ttc(dx: float, dy: float, vx: float, vy: float) -> float:
    """2-D time-to-collision [s] of two boxes at constant velocities; +inf if they would never overlap.

    dx, dy: other centre minus ego centre [m]; vx, vy: other velocity minus ego velocity [m/s]. The TTC is the
    start (t >= 0) of the intersection of the open time sets |dx + vx t| < L and |dy + vy t| < W.
    """
    lo_y, hi_y = _overlap_times(dy, vy, WIDTH_M)
    if hi_y <= 0.0:  # never side by side from now on (the common case of a vehicle moving away laterally)
        return math.inf
    lo_x, hi_x = _overlap_times(dx, vx, LENGTH_M)
    start = max(0.0, lo_x, lo_y)
    return start if start < min(hi_x, hi_y) else math.inf


@njit(cache=True, error_model="numpy")
def write_nothing_perceived(out: np.ndarray, v_e: float, a_e: float) -> None:
    """The observation when the ego perceives no vehicle."""
    out[0] = math.inf
    out[1] = math.inf
    out[2] = math.inf
    out[3] = v_e
    out[4] = 0.0
    out[5] = 0.0
    out[6] = a_e
    out[7] = 0.0


@njit(cache=True, error_model="numpy")
def write_perceived(out: np.ndarray, x_e: float, v_e: float, a_e: float, x_o: float, y_o: float, v_o: float,
                    vy_towards_ego: float, a_o: float) -> None:
    """The observation of one perceived vehicle (see OBS_FIELDS); the ego is on y = 0."""
    rel_x = x_o - x_e
    out[0] = abs(rel_x) - LENGTH_M
    out[1] = abs(y_o) - WIDTH_M
    out[2] = rel_x
    out[3] = v_e
    out[4] = v_o
    out[5] = vy_towards_ego
    out[6] = a_e
    out[7] = a_o


def validate_params(X, names: tuple[str, ...], units: tuple[str, ...], strictly_positive: tuple[bool, ...],
                    scenario: str, copy: bool = True) -> np.ndarray:
    """Parameter vectors as C-contiguous float64 (n, d) (one vector (d,) too), or a ValueError naming the first
    offending parameter, its row and the scenario (envs.params.check_parameters)."""
    return check_parameters(X, names, units, strictly_positive, label=scenario, copy=copy)


def batch_loops(kernel: ModuleType):
    """(rollout_batch, reset_batch, step_batch): a scenario kernel's three compiled batch loops, written once here.

    kernel: the kernel's module (in the kernel itself: sys.modules[__name__]), which names
      rollout_run(params, driver) -> (collided, min_ttc, impact)    a built-in driver on one row to the end
      reset_run(state_row, params)                                  the initial state row
      step_run(state_row, accel, early_termination) -> (terminated, truncated)
      write_obs(obs_row, state_row)                                 the vector env's observation (OBS_DIM,)
      DONE                                                          the state column of a finished run
    and calls them as kernel.<name>: numba resolves a module's attributes at compile time, as it does globals.

    The loops close over the module, not over its functions, because numba keys a cached closure by the pickle of
    its cells: a module pickles as its name, a dispatcher with a uuid of its process, so closures over the
    functions (or the functions passed as arguments) missed numba's disk cache in every process and their index
    files grew by an entry a process; these hit it, and run as fast as the per-kernel copies they replace
    (docs/benchmarks/batch_loops_cache.txt, scripts/investigations/batch_loops_cache.py). Their index files (here,
    in envs/scenarios/__pycache__) hold an entry per kernel. The loops also close over a hash of the kernel's
    source (`source`): numba stamps a cache by the file of the function, this one, so without it an edit of a
    kernel would leave its loops calling the old row functions; with it, the edit recompiles them, as when each
    kernel had its own copies.
    """
    source = int.from_bytes(hashlib.sha256(Path(kernel.__file__).read_bytes()).digest()[:7], "little")

    @njit(cache=True, parallel=True, error_model="numpy")
    def rollout_batch(params: np.ndarray, driver: int, collided: np.ndarray, min_ttc: np.ndarray,
                      impact: np.ndarray) -> None:
        """rollout_run over the rows (n, d), in parallel; writes the (n,) outcomes."""
        source  # noqa: B018  (a cell of the closure: its cache key)
        for i in prange(params.shape[0]):
            collided[i], min_ttc[i], impact[i] = kernel.rollout_run(params[i], driver)

    @njit(cache=True, error_model="numpy")
    def reset_batch(state: np.ndarray, params: np.ndarray, mask: np.ndarray, obs: np.ndarray) -> None:
        """Reset the runs where mask is True and write their observations."""
        source  # noqa: B018  (a cell of the closure: its cache key)
        for i in range(state.shape[0]):
            if mask[i]:
                kernel.reset_run(state[i], params[i])
                kernel.write_obs(obs[i], state[i])

    @njit(cache=True, error_model="numpy")
    def step_batch(state: np.ndarray, actions: np.ndarray, early_termination: bool, obs: np.ndarray,
                   terminated: np.ndarray, truncated: np.ndarray) -> None:
        """Step every unfinished run with its action (n,) [m/s^2]; finished runs stay frozen (flags False)."""
        source  # noqa: B018  (a cell of the closure: its cache key)
        for i in range(state.shape[0]):
            if state[i, kernel.DONE] != 0.0:
                terminated[i] = False
                truncated[i] = False
                continue
            terminated[i], truncated[i] = kernel.step_run(state[i], actions[i], early_termination)
            kernel.write_obs(obs[i], state[i])

    return rollout_batch, reset_batch, step_batch
