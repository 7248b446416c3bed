"""How the study's report, tables and figures name its scenario: the event, the parameters with their units.

Pure functions of a scenario name (envs.scenarios); the cut-in keeps the words it always had.

>>> event_name("cut-in"), event_name("lead-braking")
('cut-in', 'lead-braking event')
>>> parameters("cut-out")
'ego_speed [m/s], gap [m], lateral_speed [m/s], obstacle_distance [m]'
"""

from __future__ import annotations

__all__ = ["event_name", "events_name", "parameters", "describe", "extremes"]

_EXTREMES = {"cut-in": "the extreme cut-ins, fast and far or slow and close"}


def event_name(scenario: str) -> str:
    """One event of the scenario, as the report says 'collision probability per ...' (the scenario's spec)."""
    from envs.scenarios import get_scenario

    return get_scenario(scenario).event


def events_name(scenario: str) -> str:
    """Events of the scenario, plural (the scenario's spec)."""
    from envs.scenarios import get_scenario

    return get_scenario(scenario).events


def parameters(scenario: str) -> str:
    """The scenario's parameters in their order, each with its unit, e.g. 'ego_speed [m/s], gap [m], ...'."""
    from envs.scenarios import get_scenario

    spec = get_scenario(scenario)
    return ", ".join(f"{n} [{u}]" for n, u in zip(spec.param_names, spec.units))


def describe(scenario: str) -> str:
    """One line: the scenario, what happens in it and its parameters with units."""
    from envs.scenarios import get_scenario

    return f"{scenario} ({get_scenario(scenario).description}); parameters {parameters(scenario)}"


def extremes(scenario: str) -> str:
    """What the Pareto-front test points are in this scenario (all parameters large, or all small)."""
    return _EXTREMES.get(scenario, f"the extreme {events_name(scenario)} ({parameters(scenario)})")
