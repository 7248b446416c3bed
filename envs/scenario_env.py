"""The highway-env side of the R157 scenarios beyond the cut-in: one small subclass per scenario
(envs.scenarios.lead_braking.env.LeadBrakingEnv, envs.scenarios.cut_out.env.CutOutEnv) on this base.

The vehicles move themselves on a highway-env road by the scenario's compiled scalar functions (the same ones the
kernel calls), so this env, the native vector env and the fused rollout agree exactly; after each step the
scenario's compiled `record_step` writes the outcome records from the vehicles' new state and `write_obs` (the
cut-in's `write_r157_obs`) the observation (envs.scenarios.common.OBS_FIELDS). Two straight 3.5 m lanes, 4.3 m x
1.9 m boxes, 10 Hz, 35 s.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.observation import ObservationType
from highway_env.road.road import Road

from envs.highway_base import FixedStepEnv, _BoxVehicle
from envs.physics import DT_S, HORIZON_STEPS
from envs.scenarios import get_scenario
from envs.scenarios.common import OBS_DIM


class StationaryVehicle(_BoxVehicle):
    """A vehicle standing still (heading 0)."""

    def __init__(self, road: Road, position) -> None:
        super().__init__(road, position, heading=0.0, speed=0.0)
        self.color = (120, 120, 120)

    def act(self, action=None) -> None:
        pass

    def step(self, dt: float) -> None:
        pass


class ScenarioObservation(ObservationType):
    """The scenario's observation of the current state (envs.scenarios.common.OBS_FIELDS)."""

    def space(self) -> spaces.Space:
        return spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float64)

    def observe(self) -> np.ndarray:
        env: ScenarioEnv = self.env
        env._sync_state()
        out = np.empty(OBS_DIM)
        env._write_obs(out, env._state)
        return out


class ScenarioEnv(FixedStepEnv):
    """Base of the R157 scenario envs; subclasses set `scenario` and build the vehicles in `_make_vehicles`.

    reset(options={"params": [...]}) sets the scenario (SI units, the scenario's four parameters); without params
    one is drawn from the env's seeded RNG. Every step's info carries the outcome so far: `collision` (bool),
    `min_ttc` [s], `impact_speed` [m/s]. Reward -1 on the collision step. Config (validated, unknown keys
    rejected): "early_termination" (default True, outcome-neutral for drivers that never speed up, such as all
    built-in drivers; False for others).
    """

    scenario = "lead-braking"
    observation_class = ScenarioObservation

    def __init__(self, config: dict | None = None, render_mode: str | None = None, scenario: str | None = None,
                 layout: str = "r157", **kwargs) -> None:
        if layout != "r157":  # the registry's keyword, as for the vector env: this env has the family's layout only
            raise ValueError(f"{type(self).__name__} observes the 'r157' layout, not {layout!r}")
        self._choose_scenario(scenario)
        self._spec = get_scenario(self.scenario)
        self._kernel = self._spec.kernel
        # the family's layout: the kernel's write_obs, or its write_r157_obs where its own layout is shorter (cut-in)
        self._write_obs = getattr(self._kernel, "write_r157_obs", self._kernel.write_obs)
        self._state = np.zeros(self._kernel.N_STATE)
        self._ended = (False, False)  # (terminated, truncated) of the latest step
        super().__init__(config, render_mode, **kwargs)

    def _validate(self, params) -> np.ndarray:
        return self._spec.validate(params)

    @property
    def collision(self) -> bool:
        return bool(self._state[self._kernel.COLLIDED] != 0.0)

    @property
    def min_ttc(self) -> float:
        """The smallest time to collision so far [s] (0 on a collision, +inf if never on a collision course)."""
        return float(self._state[self._kernel.MIN_TTC])

    @property
    def impact_speed(self) -> float:
        """Ego speed minus the struck vehicle's at the first overlap [m/s]; 0 without a collision."""
        return float(self._state[self._kernel.IMPACT])

    def _reset(self) -> None:
        if self._params is None:
            self._params = self.np_random.uniform(self._kernel.RANDOM_LOW, self._kernel.RANDOM_HIGH)
        self._kernel.reset_run(self._state, np.ascontiguousarray(self._params, dtype=np.float64))
        self.road = self._straight_road(float(self._params[0]) * HORIZON_STEPS * DT_S + 400.0)
        self.vehicle, others = self._make_vehicles(self._state)
        self.road.vehicles = [self.vehicle, *others]
        self.crashed_highway_env = False
        self._ended = (False, False)

    def _make_vehicles(self, state: np.ndarray):
        """(ego, [other vehicles]) placed from the initial state row."""
        raise NotImplementedError

    def _sync_state(self) -> None:
        """Copy the vehicles' state into the scenario state row (positions, speeds)."""
        raise NotImplementedError

    def run_ended(self) -> bool:
        return self._state[self._kernel.DONE] != 0.0

    def _simulate(self, action=None) -> None:
        super()._simulate(action)
        self.crashed_highway_env = bool(self.vehicle.crashed)
        self._sync_state()
        self._ended = self._kernel.record_step(self._state, bool(self.config["early_termination"]))

    def _is_terminated(self) -> bool:
        return bool(self._ended[0])

    def _is_truncated(self) -> bool:
        return bool(self._ended[1])
