"""What every scenario's OpenSCENARIO writer shares (`scenario-risk export`, scenario_risk.export): the road's
geometry, the `Writer` a scenario's data folder gives (scenario_risk/data/scenarios/<name>/openscenario.py), and
the maneuver pieces its motion is made of. The `scenariogeneration` package is imported on use only.

The road: one straight road of two 3.5 m lanes driven in +s; the ego on the centre of the left lane (OpenDRIVE lane
-1, world y = EGO_Y_M) at x = EGO_X_M; the adjacent lane is the one on its right (lane -2, 3.5 m further right), as
in the envs (the other lane's y = +3.5 m is highway-env's lane 1, to the right of the driving direction).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from envs.physics import LANE_WIDTH_M, LENGTH_M

EGO_X_M = 50.0  # the ego's start on the road [m]: room behind it for a viewer
EGO_LANE, ADJACENT_LANE = -1, -2  # OpenDRIVE lane ids of a road driven in +s: the ego's, and the one on its right
EGO_Y_M = -0.5 * LANE_WIDTH_M  # centre of lane -1 [m]
ADJACENT_Y_M = EGO_Y_M - LANE_WIDTH_M  # centre of lane -2 [m]: the envs' y = +3.5 m, the ego's right


@dataclass(frozen=True)
class Writer:
    """How one scenario's case becomes OpenSCENARIO: the entities beside the Ego, their state at t = 0 from the
    case's parameters (world positions [m] and speeds [m/s] as "<entity>_x", "_y", "_speed", and the scripted
    motion's numbers), and their scripted motion (maneuver groups) from that state."""

    actors: tuple[str, ...]
    initial_states: Callable[[dict], dict]
    motion: Callable[[dict], list]


def lead_state(case: dict) -> dict:
    """The ego and the lead `gap` ahead of it (its rear to the ego's front), both at the ego's speed."""
    v0, gap = float(case["ego_speed"]), float(case["gap"])
    lead_x = EGO_X_M + gap + LENGTH_M  # the lead's rear `gap` ahead of the ego's front
    return {"ego_x": EGO_X_M, "ego_y": EGO_Y_M, "ego_speed": v0, "lead_x": lead_x, "lead_y": EGO_Y_M, "lead_speed": v0}


def at_t0(name: str):
    """A trigger that fires at t = 0."""
    from scenariogeneration import xosc

    return xosc.ValueTrigger(name, 0.0, xosc.ConditionEdge.none,
                             xosc.SimulationTimeCondition(0.0, xosc.Rule.greaterOrEqual))


def group(actor: str, event_name: str, action_name: str, action):
    """A maneuver group: `actor` does `action` from t = 0."""
    from scenariogeneration import xosc

    event = xosc.Event(event_name, xosc.Priority.override)
    event.add_trigger(at_t0(f"{event_name}_start"))
    event.add_action(action_name, action)
    maneuver = xosc.Maneuver(f"{event_name}_maneuver")
    maneuver.add_event(event)
    maneuver_group = xosc.ManeuverGroup(f"{event_name}_group")
    maneuver_group.add_actor(actor)
    maneuver_group.add_maneuver(maneuver)
    return maneuver_group


def lane_change(target_lane: int, duration_s: float):
    """A linear lane change into `target_lane` that lasts duration_s [s] (a constant lateral speed)."""
    from scenariogeneration import xosc

    return xosc.AbsoluteLaneChangeAction(
        target_lane, xosc.TransitionDynamics(xosc.DynamicsShapes.linear, xosc.DynamicsDimension.time, duration_s))


__all__ = ["Writer", "EGO_X_M", "EGO_LANE", "ADJACENT_LANE", "EGO_Y_M", "ADJACENT_Y_M", "lead_state", "at_t0", "group",
           "lane_change"]
