"""The JRC's cut-in as a highway-env environment (the kernel beside it, envs.scenarios.cut_in_jrc.kernel, defines
the scenario)."""

from __future__ import annotations

import numpy as np
from highway_env.road.road import Road

from envs.highway_base import EgoVehicle, _BoxVehicle
from envs.scenario_env import ScenarioEnv
from envs.scenarios.cut_in_jrc import kernel as k


class RampCutInVehicle(_BoxVehicle):
    """The cutting-in vehicle of the JRC loop: constant longitudinal speed; its lateral speed towards the ego lane
    ramps up by 0.15 m/s per step to `lateral_speed` [m/s], then holds until it is on the ego-lane centre."""

    def __init__(self, road: Road, position, speed: float, lateral_speed: float) -> None:
        super().__init__(road, position, heading=0.0, speed=speed)
        self.lateral_speed = lateral_speed  # the speed the ramp reaches [m/s], positive
        self.steps = 0  # steps taken since the start of the ramp
        self.color = (200, 60, 60)

    @property
    def velocity(self) -> np.ndarray:
        return np.array([self.speed, -k.lateral_speed_now(self.steps, self.position[1], self.lateral_speed)])

    def act(self, action=None) -> None:
        pass  # scripted

    def step(self, dt: float) -> None:
        self.position[0], self.position[1] = k.advance_cutin(
            self.position[0], self.position[1], self.speed, self.lateral_speed, self.steps
        )
        self.steps += 1
        self.on_state_update()


class CutInJRCEnv(ScenarioEnv):
    """The JRC's cut-in at 10 Hz, the ramp then 35 s: reset(options={"params": [ego_speed, cutin_speed,
    lateral_speed, distance]}) ([m/s], [m/s], [m/s], [m]; distance at the nominal start); action: ego
    acceleration [m/s^2]. Observations: envs.scenarios.common.OBS_FIELDS."""

    scenario = "cut-in-jrc"

    def _make_vehicles(self, s):
        ego = EgoVehicle(self.road, [s[k.X_E], 0.0], s[k.V_E])
        cut_in = RampCutInVehicle(self.road, [s[k.X_C], s[k.Y_C]], s[k.U_C], s[k.VY])
        self.cutin_vehicle = cut_in
        return ego, [cut_in]

    def _sync_state(self) -> None:
        s, ego, cut_in = self._state, self.vehicle, self.cutin_vehicle
        s[k.X_E], s[k.V_E], s[k.A_E] = ego.position[0], ego.speed, ego.acceleration
        s[k.X_C], s[k.Y_C] = cut_in.position[0], cut_in.position[1]
