"""The cut-out as a highway-env environment (the kernel beside it, envs.scenarios.cut_out.kernel, defines the
scenario)."""

from __future__ import annotations

import numpy as np
from highway_env.road.road import Road

from envs.highway_base import EgoVehicle, _BoxVehicle
from envs.scenario_env import ScenarioEnv, StationaryVehicle
from envs.scenarios.cut_out import kernel as k


class CutOutVehicle(_BoxVehicle):
    """The lead that leaves the ego lane: constant speeds until on the adjacent lane centre; it stops dead where it
    hits the stationary vehicle (centre x_s [m] on y = 0)."""

    def __init__(self, road: Road, position, speed: float, lateral_speed: float, obstacle_x: float) -> None:
        super().__init__(road, position, heading=0.0, speed=speed)
        self.lateral_speed = lateral_speed  # away from the ego lane [m/s], positive
        self.obstacle_x = obstacle_x
        self.hit_obstacle = False
        self.color = (200, 60, 60)

    @property
    def velocity(self) -> np.ndarray:
        return np.array([self.speed, k.lateral_speed_now(self.position[1], self.lateral_speed, self.hit_obstacle)])

    def act(self, action=None) -> None:
        pass  # scripted

    def step(self, dt: float) -> None:
        self.position[0], self.position[1], self.speed, self.hit_obstacle = k.advance_cutout(
            self.position[0], self.position[1], self.speed, self.lateral_speed, self.hit_obstacle, self.obstacle_x
        )
        self.on_state_update()


class CutOutEnv(ScenarioEnv):
    """Cut-out at 10 Hz for 35 s: reset(options={"params": [ego_speed, gap, lateral_speed, obstacle_distance]})
    ([m/s], [m], [m/s], [m]); action: ego acceleration [m/s^2]."""

    scenario = "cut-out"

    def _make_vehicles(self, s):
        ego = EgoVehicle(self.road, [s[k.X_E], 0.0], s[k.V_E])
        lead = CutOutVehicle(self.road, [s[k.X_C], s[k.Y_C]], s[k.V_C], s[k.VY], s[k.X_S])
        obstacle = StationaryVehicle(self.road, [s[k.X_S], 0.0])
        self.cutout_vehicle, self.obstacle = lead, obstacle
        return ego, [lead, obstacle]

    def _sync_state(self) -> None:
        s, ego, lead = self._state, self.vehicle, self.cutout_vehicle
        s[k.X_E], s[k.V_E], s[k.A_E] = ego.position[0], ego.speed, ego.acceleration
        s[k.X_C], s[k.Y_C], s[k.V_C] = lead.position[0], lead.position[1], lead.speed
        s[k.CRASHED] = 1.0 if lead.hit_obstacle else 0.0
