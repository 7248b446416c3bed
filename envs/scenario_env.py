"""The highway-env side of the R157 scenarios beyond the cut-in: one small subclass per scenario
(envs.lead_braking.LeadBrakingEnv, envs.cut_out.CutOutEnv) on this base.

The vehicles move themselves on a highway-env road by the scenario's compiled scalar functions (the same ones the
kernel calls), so this env, the native vector env and the fused rollout agree exactly; after each step the
scenario's compiled `record_step` writes the outcome records from the vehicles' new state and `write_obs` the
observation (envs.scenarios.common.OBS_FIELDS). Two straight 3.5 m lanes, 4.3 m x 1.9 m boxes, 10 Hz, 35 s.
"""

from __future__ import annotations

import copy
import os

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.common.observation import ObservationType
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork

from envs.cut_in import EgoAcceleration, _BoxVehicle
from envs.physics import DT_S, HORIZON_STEPS, LANE_WIDTH_M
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
        env._kernel.write_obs(out, env._state)
        return out


class ScenarioEnv(AbstractEnv):
    """Base of the R157 scenario envs; subclasses set `scenario` and build the vehicles in `_make_vehicles`.

    reset(options={"params": [...]}) sets the scenario (SI units, the scenario's four parameters); without params
    one is drawn from the env's seeded RNG. Every step's info carries the outcome so far: `collision` (bool),
    `min_ttc` [s], `impact_speed` [m/s]. Reward -1 on the collision step. Config (validated, unknown keys
    rejected): "early_termination" (default True, outcome-neutral for drivers that never speed up, such as all
    built-in drivers; False for others).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}
    scenario = "lead-braking"

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(
            {
                "simulation_frequency": round(1 / DT_S),  # [Hz]
                "policy_frequency": round(1 / DT_S),  # [Hz]
                "early_termination": True,
                "screen_width": 900,  # [px]
                "screen_height": 110,  # [px]
                "centering_position": [0.3, 0.35],
                "scaling": 6.0,  # [px/m]
                "show_trajectories": False,
            }
        )
        return config

    def configure(self, config: dict | None) -> None:
        if config:
            unknown = sorted(set(config) - set(self.default_config()))
            if unknown:
                raise ValueError(f"unknown config keys {unknown}; known: {sorted(self.default_config())}")
            for key in ("simulation_frequency", "policy_frequency"):
                if key in config and config[key] != round(1 / DT_S):
                    raise ValueError(f"{key} is fixed at {round(1 / DT_S)} Hz by the scenario, got {config[key]}")
        super().configure(config)

    def __init__(self, config: dict | None = None, render_mode: str | None = None, **kwargs) -> None:
        self._spec = get_scenario(self.scenario)
        self._kernel = self._spec.kernel
        self._state = np.zeros(self._kernel.N_STATE)
        self._params = None
        self.crashed_highway_env = False  # highway-env's own rectangle test on the latest state
        self._ended = (False, False)  # (terminated, truncated) of the latest step
        config = dict(config or {}, **kwargs)
        if render_mode == "rgb_array":
            os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
        super().__init__(config, render_mode)

    def define_spaces(self) -> None:
        self.observation_type = ScenarioObservation(self)
        self.action_type = EgoAcceleration(self)
        self.observation_space = self.observation_type.space()
        self.action_space = self.action_type.space()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        params = options.pop("params", None)
        if params is not None:
            params = self._spec.validate(params)
            if len(params) != 1:
                raise ValueError(f"params must be one {self.scenario} scenario of 4 values, got {len(params)} rows")
            params = params[0]
        self._params = params
        return super().reset(seed=seed, options=options)

    @property
    def params(self) -> np.ndarray:
        """The current run's parameters (the scenario's PARAM_NAMES), SI units."""
        return self._params.copy()

    @property
    def collision(self) -> bool:
        return bool(self._state[self._kernel.COLLIDED] != 0.0)

    def _road(self, length_m: float) -> Road:
        network = RoadNetwork()
        lines = [(LineType.CONTINUOUS_LINE, LineType.STRIPED), (LineType.NONE, LineType.CONTINUOUS_LINE)]
        for lane, line_types in enumerate(lines):
            y = lane * LANE_WIDTH_M
            network.add_lane(
                "a", "b", StraightLane([-100.0, y], [length_m, y], width=LANE_WIDTH_M, line_types=line_types)
            )
        return Road(network=network, np_random=self.np_random, record_history=self.config["show_trajectories"])

    def _reset(self) -> None:
        if self._params is None:
            self._params = self.np_random.uniform(self._kernel.RANDOM_LOW, self._kernel.RANDOM_HIGH)
        self._kernel.reset_run(self._state, np.ascontiguousarray(self._params, dtype=np.float64))
        self.road = self._road(float(self._params[0]) * HORIZON_STEPS * DT_S + 400.0)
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

    def step(self, action):
        if self._state[self._kernel.DONE] != 0.0:
            raise RuntimeError("the run has ended: call reset() before stepping again")
        return super().step(action)

    def _simulate(self, action=None) -> None:
        super()._simulate(action)
        self.crashed_highway_env = bool(self.vehicle.crashed)
        self._sync_state()
        self._ended = self._kernel.record_step(self._state, bool(self.config["early_termination"]))

    def _reward(self, action) -> float:
        return -1.0 if self.collision else 0.0

    def _is_terminated(self) -> bool:
        return bool(self._ended[0])

    def _is_truncated(self) -> bool:
        return bool(self._ended[1])

    def _info(self, obs, action=None) -> dict:
        k, s = self._kernel, self._state
        return {
            "collision": self.collision,
            "min_ttc": float(s[k.MIN_TTC]),
            "impact_speed": float(s[k.IMPACT]),
            "crashed": self.crashed_highway_env,
            "time_s": self.steps * DT_S,
            "params": self.params,
        }

    def __deepcopy__(self, memo):
        cls = self.__class__
        clone = cls.__new__(cls)
        memo[id(self)] = clone
        for key, value in self.__dict__.items():
            setattr(clone, key, None if key in ("viewer", "_record_video_wrapper") else copy.deepcopy(value, memo))
        return clone
