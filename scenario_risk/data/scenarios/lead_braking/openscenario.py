"""Lead braking as OpenSCENARIO (`scenario-risk export`): the lead in the ego lane `gap` ahead at the ego's speed,
braking at the constant `deceleration` (a linear speed change at that rate) to max(ego_speed - speed_drop, 0), then
holding its speed."""

from __future__ import annotations

from scenario_risk.openscenario import Writer, group, lead_state


def state(case: dict) -> dict:
    s = lead_state(case)
    s["lead_target_speed"] = max(float(case["ego_speed"]) - float(case["speed_drop"]), 0.0)
    s["lead_deceleration"] = float(case["deceleration"])
    return s


def motion(s: dict) -> list:
    from scenariogeneration import xosc

    braking = xosc.AbsoluteSpeedAction(s["lead_target_speed"], xosc.TransitionDynamics(
        xosc.DynamicsShapes.linear, xosc.DynamicsDimension.rate, s["lead_deceleration"]))
    return [group("Lead", "lead_braking", "lead_constant_deceleration", braking)]


WRITER = Writer(("Lead",), state, motion)
