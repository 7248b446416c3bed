"""The cut-in as OpenSCENARIO (`scenario-risk export`): the cut-in vehicle on the adjacent lane centre, its rear
`distance` ahead of the ego's front, at the constant `cutin_speed`, changing into the ego lane with a linear lane
change (constant lateral speed `lateral_speed`) that lasts 3.5 m / `lateral_speed` (scenario.md's t = 0)."""

from __future__ import annotations

from envs.physics import LANE_WIDTH_M, LENGTH_M
from scenario_risk.openscenario import (ADJACENT_LANE, ADJACENT_Y_M, EGO_LANE, EGO_X_M, EGO_Y_M, Writer, group,
                                       lane_change)

CUTIN_LANE, CUTIN_Y_M = ADJACENT_LANE, ADJACENT_Y_M  # where the cut-in vehicle starts


def initial_state(ego_speed: float, cutin_speed: float, lateral_speed: float, distance: float) -> dict:
    """World positions [m], speeds [m/s] and the lane change duration [s] of one cut-in (scenario.md's t = 0)."""
    return {
        "ego_x": EGO_X_M, "ego_y": EGO_Y_M, "ego_speed": float(ego_speed),
        "cutin_x": EGO_X_M + float(distance) + LENGTH_M, "cutin_y": CUTIN_Y_M, "cutin_speed": float(cutin_speed),
        "lane_change_s": LANE_WIDTH_M / float(lateral_speed),
    }  # fmt: skip


def state(case: dict) -> dict:
    return initial_state(case["ego_speed"], case["cutin_speed"], case["lateral_speed"], case["distance"])


def motion(s: dict) -> list:
    return [group("CutIn", "cut_in_lane_change", "cut_in_constant_lateral_speed",
                  lane_change(EGO_LANE, s["lane_change_s"]))]


WRITER = Writer(("CutIn",), state, motion)
