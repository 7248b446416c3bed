"""Lead-vehicle braking as a highway-env environment (envs.scenarios.lead_braking.kernel defines the scenario), and with
a braking profile (envs.scenarios.lead_braking.profile, its ProfileKernel at K = 4, 8, 16: LeadBrakingK4Env, K8,
K16)."""

from __future__ import annotations

import numpy as np
from highway_env.road.road import Road

from envs.highway_base import EgoVehicle, _BoxVehicle
from envs.scenario_env import ScenarioEnv
from envs.scenarios.lead_braking import kernel as k
from envs.scenarios.lead_braking import profile as p


class LeadVehicle(_BoxVehicle):
    """The lead: brakes at a constant deceleration [m/s^2] down to its target speed [m/s], then holds it."""

    def __init__(self, road: Road, position, speed: float, target_speed: float, deceleration: float) -> None:
        super().__init__(road, position, heading=0.0, speed=speed)
        self.target_speed = target_speed
        self.deceleration = deceleration
        self.color = (200, 60, 60)

    def act(self, action=None) -> None:
        pass  # scripted

    def step(self, dt: float) -> None:
        self.position[0], self.speed = k.advance_lead(self.position[0], self.speed, self.target_speed,
                                                      self.deceleration)
        self.on_state_update()


class LeadBrakingEnv(ScenarioEnv):
    """Lead-vehicle braking at 10 Hz for 35 s: reset(options={"params": [ego_speed, gap, deceleration,
    speed_drop]}) ([m/s], [m], [m/s^2], [m/s]); action: ego acceleration [m/s^2]."""

    scenario = "lead-braking"

    def _make_vehicles(self, s):
        ego = EgoVehicle(self.road, [s[k.X_E], 0.0], s[k.V_E])
        lead = LeadVehicle(self.road, [s[k.X_L], 0.0], s[k.V_L], s[k.V_TARGET], s[k.DECEL])
        self.lead_vehicle = lead
        return ego, [lead]

    def _sync_state(self) -> None:
        s, ego, lead = self._state, self.vehicle, self.lead_vehicle
        s[k.X_E], s[k.V_E], s[k.A_E] = ego.position[0], ego.speed, ego.acceleration
        s[k.X_L], s[k.V_L] = lead.position[0], lead.speed


class ProfileLeadVehicle(LeadVehicle):
    """A lead whose deceleration over the braking follows its profile (envs.scenarios.lead_braking.profile):
    deceleration [m/s^2] is the mean, `profile` the K cosine coefficients; it counts its own steps from t = 0."""

    def __init__(self, road: Road, position, speed: float, target_speed: float, deceleration: float,
                 profile, du: float, inv_norm: float) -> None:
        super().__init__(road, position, speed, target_speed, deceleration)
        self.profile = np.array(profile, dtype=np.float64)
        self.du = du  # normalised time per step: dt / the nominal duration of the braking
        self.inv_norm = inv_norm
        self.steps = 0

    def step(self, dt: float) -> None:
        d_now = p.current_deceleration(self.speed, self.target_speed, self.deceleration, self.profile, self.steps,
                                       self.du, self.inv_norm)
        self.position[0], self.speed = k.advance_lead(self.position[0], self.speed, self.target_speed, d_now)
        self.steps += 1
        self.on_state_update()


class LeadBrakingProfileEnv(LeadBrakingEnv):
    """Lead braking with a braking profile (`scenario` fixes K, a keyword as the registry passes it): reset(options={"params": [ego_speed, gap,
    deceleration, speed_drop, profile_1, ..., profile_K]}) ([m/s], [m], [m/s^2], [m/s], dimensionless)."""

    scenario = "lead-braking-k4"
    scenarios = ("lead-braking-k4", "lead-braking-k8", "lead-braking-k16")

    def _make_vehicles(self, s):
        ego = EgoVehicle(self.road, [s[p.X_E], 0.0], s[p.V_E])
        lead = ProfileLeadVehicle(self.road, [s[p.X_L], 0.0], s[p.V_L], s[p.V_TARGET], s[p.DECEL], s[p.COEFFS:],
                                  s[p.DU], s[p.INV_NORM])
        self.lead_vehicle = lead
        return ego, [lead]


# The registry makes LeadBrakingProfileEnv(scenario="lead-braking-k<K>"); these names stay for imports.
class LeadBrakingK4Env(LeadBrakingProfileEnv):
    scenario = "lead-braking-k4"


class LeadBrakingK8Env(LeadBrakingProfileEnv):
    scenario = "lead-braking-k8"


class LeadBrakingK16Env(LeadBrakingProfileEnv):
    scenario = "lead-braking-k16"
