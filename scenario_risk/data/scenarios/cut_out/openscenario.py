"""The cut-out as OpenSCENARIO (`scenario-risk export`): the lead in the ego lane `gap` ahead at the ego's speed,
leaving for the adjacent lane with a linear lane change that lasts 3.5 m / `lateral_speed`; a stationary vehicle in
the ego lane `obstacle_distance` beyond the lead's front. (The env stops the lead dead where it hits the stationary
vehicle; in the file that is the simulator's collision to handle.)"""

from __future__ import annotations

from envs.physics import LANE_WIDTH_M, LENGTH_M
from scenario_risk.openscenario import ADJACENT_LANE, EGO_Y_M, Writer, group, lane_change, lead_state


def state(case: dict) -> dict:
    s = lead_state(case)
    s.update(obstacle_x=s["lead_x"] + float(case["obstacle_distance"]) + LENGTH_M, obstacle_y=EGO_Y_M,
             obstacle_speed=0.0, lane_change_s=LANE_WIDTH_M / float(case["lateral_speed"]))
    return s


def motion(s: dict) -> list:
    return [group("Lead", "cut_out_lane_change", "cut_out_constant_lateral_speed",
                  lane_change(ADJACENT_LANE, s["lane_change_s"]))]


WRITER = Writer(("Lead", "Obstacle"), state, motion)
