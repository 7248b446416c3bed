"""What every scenario's highway-env environment shares: the box vehicles, the ego and its action, and the base
env (10 Hz fixed, validated config, two straight 3.5 m lanes, headless frames, copyable for planning).

`envs.scenarios.cut_in.env.CutInEnv` and `envs.scenario_env.ScenarioEnv` (lead braking, cut-out, the JRC's cut-in) derive from
`FixedStepEnv`; each adds its vehicles, its outcome records and its end of the run.
"""

from __future__ import annotations

import copy
import os

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.common.action import ActionType
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

from envs.physics import DT_S, LANE_WIDTH_M, LENGTH_M, WIDTH_M, advance_ego

ACCEL_BOUND = 10.0
"""Bound of the action space Box(-10, 10) [m/s^2], about 1 g; an action outside it is clipped to it (as
Gymnasium's continuous-control envs do), by the single envs and the vector envs alike; a non-finite one is
refused."""


def clip_acceleration(accel):
    """The ego acceleration [m/s^2] that is applied: clipped to [-ACCEL_BOUND, ACCEL_BOUND]."""
    return np.clip(accel, -ACCEL_BOUND, ACCEL_BOUND)


class _BoxVehicle(Vehicle):
    """An axis-aligned 4.3 m x 1.9 m vehicle whose collisions mean the overlap of the boxes now.

    highway-env's rectangle test also looks ahead by one step and stores a push-back "impact" for the next step;
    the scenarios have no such push and end on the first overlap, so the look-ahead is switched off (dt = 0) and
    the impact dropped.
    """

    LENGTH = LENGTH_M
    WIDTH = WIDTH_M

    def handle_collisions(self, other, dt: float = 0) -> None:
        super().handle_collisions(other, 0.0)
        self.impact = None
        other.impact = None


class EgoVehicle(_BoxVehicle):
    """The ego: straight on y = 0, speed from its acceleration by semi-implicit Euler, never negative."""

    def __init__(self, road: Road, position, speed: float) -> None:
        super().__init__(road, position, heading=0.0, speed=speed)
        self.acceleration = 0.0  # (v[k] - v[k-1]) / dt [m/s^2], what the driver model reads
        self.color = (50, 200, 0)

    def step(self, dt: float) -> None:
        x_e, v_e = advance_ego(self.position[0], self.speed, float(self.action["acceleration"]))
        self.acceleration = (v_e - self.speed) / DT_S
        self.position[0], self.speed = x_e, v_e
        self.on_state_update()


class EgoAcceleration(ActionType):
    """Continuous ego acceleration [m/s^2], shape (1,), clipped to the action space [-10, 10] (the speed is
    floored at 0); NaN or inf is refused with a ValueError."""

    def space(self) -> spaces.Space:
        return spaces.Box(-ACCEL_BOUND, ACCEL_BOUND, shape=(1,), dtype=np.float64)

    @property
    def vehicle_class(self):
        return EgoVehicle

    def act(self, action) -> None:
        accel = np.asarray(action, dtype=np.float64).reshape(-1)
        if accel.shape != (1,) or not np.isfinite(accel[0]):
            raise ValueError(f"action must be one finite ego acceleration [m/s^2], got {action!r}")
        self.controlled_vehicle.act({"steering": 0.0, "acceleration": float(clip_acceleration(accel[0]))})


class FixedStepEnv(AbstractEnv):
    """Base of the scenario envs: one decision per 0.1 s step, config keys checked, reward -1 on the collision step.

    A subclass sets `scenario` (its name), `observation_class` (an ObservationType), `display` (the view's
    centring and scale), and implements `_validate(params)` (the scenario's check, (n, 4) float64), `_reset`,
    `_simulate`, `run_ended`, `_is_terminated`, `_is_truncated` and the outcome so far: `collision`, `min_ttc`
    [s], `impact_speed` [m/s] (attributes or properties).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}
    scenario = ""
    observation_class: type = None
    display = {"centering_position": [0.3, 0.35], "scaling": 6.0}  # [px/m] scale

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(
            {
                "simulation_frequency": round(1 / DT_S),  # [Hz]
                "policy_frequency": round(1 / DT_S),  # [Hz]: one decision per simulation step
                "early_termination": True,
                "screen_width": 900,  # [px]
                "screen_height": 110,  # [px]
                "show_trajectories": False,
                **copy.deepcopy(cls.display),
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

    scenarios: tuple[str, ...] = ()
    """The scenarios the class can run (the registry's `kwargs={"scenario": ...}`); default: its `scenario`."""

    def __init__(self, config: dict | None = None, render_mode: str | None = None, scenario: str | None = None,
                 **kwargs) -> None:
        self._choose_scenario(scenario)
        self._params = None
        self.crashed_highway_env = False  # highway-env's own rectangle test on the latest state
        config = dict(config or {}, **kwargs)
        if render_mode == "rgb_array":
            # Frames need no window: SDL's offscreen driver draws on headless machines too. (highway-env
            # draws nothing under the "dummy" driver.)
            os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
        super().__init__(config, render_mode)

    def _choose_scenario(self, scenario: str | None) -> None:
        """Run `scenario` (None: the class's own); ValueError for one the class cannot run."""
        if scenario is None:
            return
        runs = self.scenarios or (self.scenario,)
        if scenario not in runs:
            raise ValueError(f"{type(self).__name__} runs {', '.join(runs)}, not {scenario!r}")
        self.scenario = scenario

    def define_spaces(self) -> None:
        self.observation_type = self.observation_class(self)
        self.action_type = EgoAcceleration(self)
        self.observation_space = self.observation_type.space()
        self.action_space = self.action_type.space()

    def _validate(self, params) -> np.ndarray:
        raise NotImplementedError

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        params = options.pop("params", None)
        # Checked before anything runs, so a bad vector never starts; None: _reset draws one from the RNG,
        # which super().reset seeds first.
        if params is not None:
            params = self._validate(params)
            if len(params) != 1:
                raise ValueError(f"params must be one {self.scenario} scenario of 4 values, got {len(params)} rows")
            params = params[0]
        self._params = params
        return super().reset(seed=seed, options=options)

    @property
    def params(self) -> np.ndarray:
        """The current run's parameters (the scenario's four, envs.scenarios), SI units."""
        return self._params.copy()

    def _straight_road(self, length_m: float) -> Road:
        """Two straight 3.5 m lanes (the ego's on y = 0, the adjacent one on y = 3.5 m) from x = -100 m to length_m."""
        network = RoadNetwork()
        lines = [(LineType.CONTINUOUS_LINE, LineType.STRIPED), (LineType.NONE, LineType.CONTINUOUS_LINE)]
        for lane, line_types in enumerate(lines):
            y = lane * LANE_WIDTH_M
            network.add_lane(
                "a", "b", StraightLane([-100.0, y], [length_m, y], width=LANE_WIDTH_M, line_types=line_types)
            )
        return Road(network=network, np_random=self.np_random, record_history=self.config["show_trajectories"])

    def run_ended(self) -> bool:
        """Whether the current run is over (stepping it again is refused)."""
        raise NotImplementedError

    def step(self, action):
        if self.run_ended():
            raise RuntimeError("the run has ended: call reset() before stepping again")
        return super().step(action)

    def _reward(self, action) -> float:
        return -1.0 if self.collision else 0.0

    def _info(self, obs, action=None) -> dict:
        return {
            "collision": bool(self.collision),
            "min_ttc": float(self.min_ttc),
            "impact_speed": float(self.impact_speed),
            "crashed": self.crashed_highway_env,
            "time_s": self.steps * DT_S,
            "params": self.params,
        }

    def __deepcopy__(self, memo):
        # highway-env copies envs for planning; the viewer holds pygame surfaces that cannot be copied.
        cls = self.__class__
        clone = cls.__new__(cls)
        memo[id(self)] = clone
        for key, value in self.__dict__.items():
            setattr(clone, key, None if key in ("viewer", "_record_video_wrapper") else copy.deepcopy(value, memo))
        return clone


__all__ = ["ACCEL_BOUND", "clip_acceleration", "EgoVehicle", "EgoAcceleration", "FixedStepEnv"]
