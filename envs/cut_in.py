"""The cut-in scenario as a highway-env environment: the reference simulation, with rendering.

Two straight 3.5 m lanes; the ego drives on y = 0 and never steers; the cutting-in vehicle starts on the adjacent
lane centre (y = 3.5 m) and moves in at constant speeds until it reaches the ego lane centre (scenario.md).
The action is the ego acceleration [m/s^2]; `envs.fsm.FSM` is the default system under test.
"""

from __future__ import annotations

import copy
import os

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.common.action import ActionType
from highway_env.envs.common.observation import ObservationType
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

from envs.observation import OBS_DIM, write_observation
from envs.params import validate
from envs.physics import (
    DT_S,
    HORIZON_STEPS,
    LANE_WIDTH_M,
    LENGTH_M,
    WIDTH_M,
    advance_cutin,
    advance_ego,
    boxes_overlap,
    current_lateral_speed,
    initial_state,
    outcome_is_settled,
    time_to_collision,
)

# Parameters drawn when reset() gets none: a broad box over the valid set (ego, cut-in, lateral speed, gap).
RANDOM_PARAMS_LOW = np.array([10.0, 5.0, 0.2, 2.0])
RANDOM_PARAMS_HIGH = np.array([40.0, 40.0, 2.0, 60.0])


class _BoxVehicle(Vehicle):
    """An axis-aligned 4.3 m x 1.9 m vehicle whose collisions mean the overlap of the boxes now.

    highway-env's rectangle test also looks ahead by one step and stores a push-back "impact" for the next step;
    the scenario has no such push and ends on the first overlap, so the look-ahead is switched off (dt = 0) and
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


class CutInVehicle(_BoxVehicle):
    """The cutting-in vehicle: constant longitudinal speed, constant lateral speed until on the ego lane centre."""

    def __init__(self, road: Road, position, speed: float, lateral_speed: float) -> None:
        super().__init__(road, position, heading=0.0, speed=speed)
        self.lateral_speed = lateral_speed  # towards the ego lane [m/s], positive
        self.color = (200, 60, 60)

    @property
    def velocity(self) -> np.ndarray:
        return np.array([self.speed, -current_lateral_speed(self.position[1], self.lateral_speed)])

    def act(self, action=None) -> None:
        pass  # scripted: no decisions

    def step(self, dt: float) -> None:
        self.position[0], self.position[1] = advance_cutin(
            self.position[0], self.position[1], self.speed, self.lateral_speed
        )
        self.on_state_update()


class CutInObservation(ObservationType):
    """What a driver model needs, float64 (see envs.observation.OBS_FIELDS)."""

    def space(self) -> spaces.Space:
        return spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float64)

    def observe(self) -> np.ndarray:
        env: CutInEnv = self.env
        ego, other = env.vehicle, env.cutin_vehicle
        out = np.empty(OBS_DIM)
        write_observation(
            out, ego.position[0], ego.speed, ego.acceleration, other.position[0], other.position[1],
            other.speed, other.lateral_speed,
        )  # fmt: skip
        return out


ACCEL_BOUND = 10.0
"""Bound of the action space Box(-10, 10) [m/s^2], about 1 g; an action outside it is clipped to it (as
Gymnasium's continuous-control envs do), by this env and the vector env alike; a non-finite one is refused."""


def clip_acceleration(accel):
    """The ego acceleration [m/s^2] that is applied: clipped to [-ACCEL_BOUND, ACCEL_BOUND]."""
    return np.clip(accel, -ACCEL_BOUND, ACCEL_BOUND)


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


class CutInEnv(AbstractEnv):
    """Cut-in scenario at 10 Hz for 35 s; the episode ends on a collision, or earlier once nothing can change.

    reset(options={"params": [ego_speed, cutin_speed, lateral_speed, distance]}) sets the scenario (SI units);
    without params one is drawn from the env's seeded RNG. Every step's info carries the outcome so far:
    `collision` (bool), `min_ttc` [s], `impact_speed` [m/s]; the last step's info is the run's outcome.
    Reward: -1 on the collision step, else 0.

    Config (validated, unknown keys rejected): "early_termination" (default True) stops once the outcome is
    settled, which assumes an ego that never speeds up while the other vehicle is ahead and keeps its speed once
    ahead of it, as the FSM does; set it False for other controllers.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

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
                "centering_position": [0.35, 0.35],
                "scaling": 9.0,  # [px/m]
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
        self.cutin_vehicle: CutInVehicle | None = None
        self._params = None
        self.collision = False
        self.min_ttc = np.inf
        self.impact_speed = 0.0
        self.crashed_highway_env = False  # highway-env's own rectangle test on the latest state
        self._settled = False
        config = dict(config or {}, **kwargs)
        if render_mode == "rgb_array":
            # Frames need no window: SDL's offscreen driver draws on headless machines too. (highway-env
            # draws nothing under the "dummy" driver.)
            os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
        super().__init__(config, render_mode)

    def define_spaces(self) -> None:
        self.observation_type = CutInObservation(self)
        self.action_type = EgoAcceleration(self)
        self.observation_space = self.observation_type.space()
        self.action_space = self.action_type.space()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        params = options.pop("params", None)
        # Checked before anything runs, so a bad vector never starts; None: _reset draws one from the RNG,
        # which super().reset seeds first.
        if params is not None:
            params = validate(params)
            if len(params) != 1:
                raise ValueError(f"params must be one scenario of 4 values, got {len(params)} rows")
            params = params[0]
        self._params = params
        return super().reset(seed=seed, options=options)

    @property
    def params(self) -> np.ndarray:
        """(ego_speed, cutin_speed, lateral_speed, distance) of the current run, SI units."""
        return self._params.copy()

    def _reset(self) -> None:
        if self._params is None:
            self._params = self.np_random.uniform(RANDOM_PARAMS_LOW, RANDOM_PARAMS_HIGH)
        ego_speed, cutin_speed, lateral_speed, distance = (float(p) for p in self._params)
        x_e, x_c, y_c = initial_state(distance)
        horizon_m = (ego_speed + cutin_speed) * HORIZON_STEPS * DT_S + distance + 200.0
        network = RoadNetwork()
        lines = [
            (LineType.CONTINUOUS_LINE, LineType.STRIPED),
            (LineType.NONE, LineType.CONTINUOUS_LINE),
        ]
        for lane, line_types in enumerate(lines):
            y = lane * LANE_WIDTH_M
            network.add_lane(
                "a", "b", StraightLane([-100.0, y], [horizon_m, y], width=LANE_WIDTH_M, line_types=line_types)
            )
        self.road = Road(network=network, np_random=self.np_random, record_history=self.config["show_trajectories"])
        ego = EgoVehicle(self.road, [x_e, 0.0], ego_speed)
        self.cutin_vehicle = CutInVehicle(self.road, [x_c, y_c], cutin_speed, lateral_speed)
        self.road.vehicles = [ego, self.cutin_vehicle]
        self.vehicle = ego
        self.collision, self.impact_speed, self._settled = False, 0.0, False
        self.crashed_highway_env = False
        self.min_ttc = time_to_collision(
            x_c - x_e, ego_speed, cutin_speed, y_c, current_lateral_speed(y_c, lateral_speed)
        )

    def step(self, action):
        if self.collision or self._settled or self.steps >= HORIZON_STEPS:
            raise RuntimeError("the run has ended: call reset() before stepping again")
        return super().step(action)

    def _simulate(self, action=None) -> None:
        super()._simulate(action)
        ego, other = self.vehicle, self.cutin_vehicle
        self.crashed_highway_env = bool(ego.crashed)
        dx = other.position[0] - ego.position[0]
        if boxes_overlap(dx, other.position[1]):
            self.collision = True
            self.impact_speed = ego.speed - other.speed
            self.min_ttc = 0.0
        else:
            ttc = time_to_collision(
                dx, ego.speed, other.speed, other.position[1],
                current_lateral_speed(other.position[1], other.lateral_speed),
            )  # fmt: skip
            self.min_ttc = min(self.min_ttc, ttc)
            self._settled = self.config["early_termination"] and outcome_is_settled(dx, ego.speed, other.speed)

    def _reward(self, action) -> float:
        return -1.0 if self.collision else 0.0

    def _is_terminated(self) -> bool:
        return self.collision or self._settled

    def _is_truncated(self) -> bool:
        return not self._is_terminated() and self.steps >= HORIZON_STEPS

    def _info(self, obs, action=None) -> dict:
        return {
            "collision": self.collision,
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


def run_episodes(X: np.ndarray, policy=None) -> dict[str, np.ndarray]:
    """The reference simulation: one highway-env episode per row of X (n, 4), the batched policy (default the FSM)
    stepped for one run at a time; (n,) collision, min_ttc, impact_speed. Slow: the oracle of the batched
    simulators and the baseline of scripts/bench_simulation.py."""
    import gymnasium

    from envs import ENV_ID
    from envs.fsm import FSM

    env = gymnasium.make(ENV_ID)
    policy = FSM() if policy is None else policy
    out = {"collision": [], "min_ttc": [], "impact_speed": []}
    for params in X:
        obs, info = env.reset(options={"params": params})
        if hasattr(policy, "reset"):
            policy.reset(1)
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy.act(obs)[0])
        for key in out:
            out[key].append(info[key])
    env.close()
    return {key: np.array(values) for key, values in out.items()}
