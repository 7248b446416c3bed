"""The native Gymnasium vector env of every scenario: n runs stepped at once by the scenario's compiled kernel.

`ScenarioVectorEnv(num_envs, scenario=...)` steps the state rows of envs.scenarios.<name> (reset_batch,
step_batch: the same functions the fused rollout's steps are checked against); `CutInVectorEnv` is the cut-in's
(`scenario_risk/CutIn-v0`), envs.scenario_vector holds the others'. Same observations, actions and outcomes as the
scenario's highway-env env, row by row; actions outside Box(-10, 10) [m/s^2] are clipped to it, as there.
Finished runs stay frozen (no autoreset) until they are reset, with `options={"params": X}` for all of them or
`options={"reset_mask": m, "params": X}` for some.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from envs.highway_base import ACCEL_BOUND, clip_acceleration
from envs.scenarios import DEFAULT_SCENARIO, get_scenario


class ScenarioVectorEnv(VectorEnv):
    """n runs of one scenario; `info` always holds (n,) arrays `collision`, `min_ttc` [s], `impact_speed` [m/s],
    `done`.

    `scenario` names it (a subclass fixes it; the argument overrides); `layout`: "scenario" (its own observation)
    or "r157" (the family's 8 fields, envs.scenarios.common.OBS_FIELDS; the same for all but the cut-in, whose own
    is their first 7: scenario_risk/CutIn-v1). `terminated`/`truncated` stay True for a
    finished run until it is reset, so `while not (term | trunc).all()` steps a batch to its end.
    early_termination: valid for drivers that never speed up (the FSM and every built-in driver); pass False for
    other controllers.
    """

    metadata = {"autoreset_mode": AutoresetMode.DISABLED, "render_modes": []}
    scenario = DEFAULT_SCENARIO

    def __init__(self, num_envs: int = 1, early_termination: bool = True, render_mode: str | None = None,
                 scenario: str | None = None, layout: str = "scenario") -> None:
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        spec = get_scenario(scenario or self.scenario)
        if render_mode is not None:
            raise ValueError(f"the vector env does not render; use gymnasium.make({spec.env_id!r})")
        self.scenario = spec.name
        self._k = k = spec.kernel
        self.num_envs = int(num_envs)
        self.early_termination = bool(early_termination)
        self.render_mode = None
        if layout not in ("scenario", "r157"):
            raise ValueError(f"layout must be 'scenario' or 'r157', got {layout!r}")
        self.layout = layout
        # "r157": the family's layout (envs.scenarios.common.OBS_FIELDS); a kernel whose own layout is a prefix of it
        # names R157_OBS_DIM, and the fields it does not write are 0 (the cut-in's other_accel).
        obs_dim = getattr(k, "R157_OBS_DIM", k.OBS_DIM) if layout == "r157" else k.OBS_DIM
        self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float64)
        self.single_action_space = spaces.Box(-ACCEL_BOUND, ACCEL_BOUND, shape=(1,), dtype=np.float64)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._state = np.zeros((self.num_envs, k.N_STATE))
        self._state[:, k.DONE] = 1.0  # every run finished until it is reset
        self._params = np.full((self.num_envs, len(spec.param_names)), np.nan)
        self._obs = np.zeros((self.num_envs, k.OBS_DIM))
        self._terminated = np.zeros(self.num_envs, dtype=bool)
        self._truncated = np.zeros(self.num_envs, dtype=bool)
        self._step_term = np.zeros(self.num_envs, dtype=bool)
        self._step_trunc = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        k = self._k
        mask, params = reset_rows(options, self.num_envs, k.validate, self._params,
                                  lambda n: self.np_random.uniform(k.RANDOM_LOW, k.RANDOM_HIGH,
                                                                   size=(n, len(k.RANDOM_LOW))))
        self._params[mask] = params[mask]
        k.reset_batch(self._state, self._params, mask, self._obs)
        self._terminated[mask] = False
        self._truncated[mask] = False
        return self._observation(), self._info()

    def step(self, actions):
        accel = ego_accelerations(actions, self.num_envs)
        k = self._k
        k.step_batch(self._state, accel, self.early_termination, self._obs, self._step_term, self._step_trunc)
        rewards = np.where(self._step_term & (self._state[:, k.COLLIDED] != 0.0), -1.0, 0.0)
        self._terminated |= self._step_term
        self._truncated |= self._step_trunc
        return self._observation(), rewards, self._terminated.copy(), self._truncated.copy(), self._info()

    def _observation(self) -> np.ndarray:
        width = self.single_observation_space.shape[0]
        if width == self._obs.shape[1]:
            return self._obs.copy()
        out = np.zeros((self.num_envs, width))
        out[:, : self._obs.shape[1]] = self._obs
        return out

    def _info(self) -> dict:
        s, k = self._state, self._k
        return {
            "collision": s[:, k.COLLIDED] != 0.0,
            "min_ttc": s[:, k.MIN_TTC].copy(),
            "impact_speed": s[:, k.IMPACT].copy(),
            "done": s[:, k.DONE] != 0.0,
            "params": self._params.copy(),
        }


class CutInVectorEnv(ScenarioVectorEnv):
    """The cut-in, n runs (X rows: ego_speed, cutin_speed, lateral_speed, distance); the kernel of envs.scenarios.cut_in.kernel.
    early_termination: as in CutInEnv (valid for the FSM and the built-in drivers; False for other controllers)."""

    scenario = "cut-in"


def reset_rows(options: dict | None, num_envs: int, validate, current: np.ndarray, draw) -> tuple[np.ndarray, np.ndarray]:
    """(mask (n,) of the runs to reset, their parameters (n, k)) from a vector env's reset options.

    options: {"params": X} (n rows, one row for all, or one per reset run, in order) and/or {"reset_mask": m};
    validate: the scenario's parameter check; current: the parameters the runs have now; draw(n): n random rows
    (the env's seeded RNG) when no params are given. Unknown options are refused.
    """
    options = dict(options or {})
    mask = np.ones(num_envs, dtype=bool)
    if "reset_mask" in options:
        mask = np.asarray(options.pop("reset_mask"), dtype=bool)
        if mask.shape != (num_envs,):
            raise ValueError(f"reset_mask must have shape ({num_envs},), got {mask.shape}")
    params = options.pop("params", None)
    if options:
        raise ValueError(f"unknown reset options {sorted(options)}; known: params, reset_mask")
    if params is None:
        return mask, draw(num_envs)
    params = validate(params)
    if params.shape[0] == 1:
        params = np.repeat(params, num_envs, axis=0)
    if params.shape[0] not in (num_envs, int(mask.sum())):
        raise ValueError(f"params must have {num_envs} rows (or one per reset env), got {params.shape[0]}")
    if params.shape[0] != num_envs:  # one row per reset env, in order
        full = current.copy()
        full[mask] = params
        params = full
    return mask, params


def ego_accelerations(actions, num_envs: int) -> np.ndarray:
    """A vector env's actions (n, 1) as the (n,) ego accelerations [m/s^2] applied: finite, clipped to the action
    space as the single env clips them."""
    actions = np.asarray(actions, dtype=np.float64).reshape(num_envs, -1)
    if actions.shape[1] != 1:
        raise ValueError(f"actions must have shape ({num_envs}, 1), got {np.shape(actions)}")
    if not np.isfinite(actions).all():
        raise ValueError("actions must be finite ego accelerations [m/s^2]")
    return np.ascontiguousarray(clip_acceleration(actions[:, 0]))


def run_policy(X: np.ndarray, policy, early_termination: bool | None = None,
               scenario: str = DEFAULT_SCENARIO) -> dict[str, np.ndarray]:
    """Step the scenario's vector env with a batched policy until every run of X (n, d) has ended; (n,) outcomes.

    early_termination defaults to True only for the FSM and for policies that declare `never_accelerates` (the
    built-in drivers, envs.drivers.Driver): another controller may speed up after the point where a driver that
    never does has its outcome settled.
    """
    from envs.fsm import FSM

    if early_termination is None:
        early_termination = isinstance(policy, FSM) or bool(getattr(policy, "never_accelerates", False))
    venv = ScenarioVectorEnv(num_envs=len(X), early_termination=early_termination, scenario=scenario)
    obs, info = venv.reset(options={"params": X})
    if hasattr(policy, "reset"):
        policy.reset(len(X))
    done = np.zeros(len(X), dtype=bool)
    while not done.all():
        obs, _, terminated, truncated, info = venv.step(policy.act(obs))
        done = terminated | truncated
    return {"collision": info["collision"], "min_ttc": info["min_ttc"], "impact_speed": info["impact_speed"]}
