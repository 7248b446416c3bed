"""The cut-in scenario as a highway-env environment: the reference simulation, with rendering.

Two straight 3.5 m lanes; the ego drives on y = 0 and never steers; the cutting-in vehicle starts on the adjacent
lane centre (y = 3.5 m) and moves in at constant speeds until it reaches the ego lane centre (scenario.md).
The action is the ego acceleration [m/s^2]; `envs.fsm.FSM` is the default system under test.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.observation import ObservationType
from highway_env.road.road import Road

from envs.highway_base import (  # noqa: F401  (ACCEL_BOUND, clip_acceleration, EgoAcceleration: public here too)
    ACCEL_BOUND,
    EgoAcceleration,
    EgoVehicle,
    FixedStepEnv,
    _BoxVehicle,
    clip_acceleration,
)
from envs.observation import OBS_DIM, write_observation
from envs.params import validate
from envs.scenario_env import ScenarioEnv
from envs.physics import (
    DT_S,
    HORIZON_STEPS,
    advance_cutin,
    boxes_overlap,
    current_lateral_speed,
    initial_state,
    outcome_is_settled,
    time_to_collision,
)

from envs.scenarios.cut_in import RANDOM_PARAMS_HIGH, RANDOM_PARAMS_LOW  # noqa: E402, F401 (the spec's; public here)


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


class CutInEnv(FixedStepEnv):
    """Cut-in scenario at 10 Hz for 35 s; the episode ends on a collision, or earlier once nothing can change.

    reset(options={"params": [ego_speed, cutin_speed, lateral_speed, distance]}) sets the scenario (SI units);
    without params one is drawn from the env's seeded RNG. Every step's info carries the outcome so far:
    `collision` (bool), `min_ttc` [s], `impact_speed` [m/s]; the last step's info is the run's outcome.
    Reward: -1 on the collision step, else 0.

    Config (validated, unknown keys rejected): "early_termination" (default True) stops once the outcome is
    settled, which assumes an ego that never speeds up while the other vehicle is ahead and keeps its speed once
    ahead of it, as the FSM does; set it False for other controllers.
    """

    scenario = "cut-in"
    observation_class = CutInObservation
    display = {"centering_position": [0.35, 0.35], "scaling": 9.0}

    def __init__(self, config: dict | None = None, render_mode: str | None = None, **kwargs) -> None:
        self.cutin_vehicle: CutInVehicle | None = None
        self.collision = False
        self.min_ttc = np.inf
        self.impact_speed = 0.0
        self._settled = False
        super().__init__(config, render_mode, **kwargs)

    def _validate(self, params) -> np.ndarray:
        return validate(params)

    def _reset(self) -> None:
        if self._params is None:
            self._params = self.np_random.uniform(RANDOM_PARAMS_LOW, RANDOM_PARAMS_HIGH)
        ego_speed, cutin_speed, lateral_speed, distance = (float(p) for p in self._params)
        x_e, x_c, y_c = initial_state(distance)
        self.road = self._straight_road((ego_speed + cutin_speed) * HORIZON_STEPS * DT_S + distance + 200.0)
        ego = EgoVehicle(self.road, [x_e, 0.0], ego_speed)
        self.cutin_vehicle = CutInVehicle(self.road, [x_c, y_c], cutin_speed, lateral_speed)
        self.road.vehicles = [ego, self.cutin_vehicle]
        self.vehicle = ego
        self.collision, self.impact_speed, self._settled = False, 0.0, False
        self.crashed_highway_env = False
        self.min_ttc = time_to_collision(
            x_c - x_e, ego_speed, cutin_speed, y_c, current_lateral_speed(y_c, lateral_speed)
        )

    def run_ended(self) -> bool:
        return self.collision or self._settled or self.steps >= HORIZON_STEPS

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

    def _is_terminated(self) -> bool:
        return self.collision or self._settled

    def _is_truncated(self) -> bool:
        return not self._is_terminated() and self.steps >= HORIZON_STEPS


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



class CutInScenarioEnv(ScenarioEnv):
    """The cut-in on the family's generic env (`scenario_risk/CutIn-v1`): CutInEnv's vehicles and steps, the R157
    observation layout (envs.scenarios.common.OBS_FIELDS: CutInEnv's seven fields and other_accel, 0 here) and the
    records of envs.scenarios.cut_in.kernel.record_step; outcomes identical to CutInEnv's."""

    scenario = "cut-in"

    def _make_vehicles(self, s):
        from envs.scenarios.cut_in import kernel as k

        ego = EgoVehicle(self.road, [s[k.X_E], 0.0], s[k.V_E])
        self.cutin_vehicle = CutInVehicle(self.road, [s[k.X_C], s[k.Y_C]], s[k.U_C], s[k.VY])
        return ego, [self.cutin_vehicle]

    def _sync_state(self) -> None:
        from envs.scenarios.cut_in import kernel as k

        s, ego, other = self._state, self.vehicle, self.cutin_vehicle
        s[k.X_E], s[k.V_E], s[k.A_E] = ego.position[0], ego.speed, ego.acceleration
        s[k.X_C], s[k.Y_C] = other.position[0], other.position[1]
