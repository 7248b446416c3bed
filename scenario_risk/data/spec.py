"""The data side of each scenario as one object: its world, bundled files, extraction rule and table layout.

    from scenario_risk.data.spec import SCENARIO_DATA, scenario_data
    data = scenario_data("cut-out")        # or scenario_data(envs.scenarios.get_scenario("cut-out")), or data itself
    data.scenario                          # the simulator's spec (envs.scenarios.Scenario), by reference
    data.world()                           # its exposure world; data.bundle.csv, data.rule.extract(tracks)
    data.is_default                        # the cut-in: the default scenario of every command

A scenario with data is one ScenarioData line in SCENARIO_DATA (explicit imports of its world and rule modules;
each is its folder's `DATA`, scenario_risk/data/scenarios/<name>/, with its rule and world beside it);
the code below passes the object down instead of looking its name up in one table per concern. The types are in
scenario_risk.data.scenario_data (and importable from here).
"""

from __future__ import annotations

from collections.abc import Mapping

from envs.scenarios import DEFAULT_SCENARIO, SCENARIOS, Scenario, get_scenario
from scenario_risk.data.scenario_data import Rule, ScenarioData
from scenario_risk.data.scenarios import cut_in, cut_out, lead_braking
from scenario_risk.data.scenarios.cut_in import CUT_IN_MODEL, CUT_IN_RULES  # noqa: F401 (importable from here)


SCENARIO_DATA: dict[str, ScenarioData] = {d.name: d for d in (
    cut_in.DATA,
    cut_out.DATA,
    lead_braking.DATA,
    ScenarioData(SCENARIOS["cut-in-jrc"]),  # simulator only: no world, data or rule
    *lead_braking.PROFILE_DATA.values(),
)}
"""Every registered scenario's data side, in the order of envs.scenarios.SCENARIOS."""
if tuple(SCENARIO_DATA) != tuple(SCENARIOS):  # a scenario registered on one side only
    raise ImportError(f"scenario_risk.data.spec lists {', '.join(SCENARIO_DATA)}; envs.scenarios {', '.join(SCENARIOS)}")


def scenario_data(scenario: str | Scenario | ScenarioData = DEFAULT_SCENARIO) -> ScenarioData:
    """The data side of a scenario given by name, simulator spec or itself; ValueError naming the known ones."""
    if isinstance(scenario, ScenarioData):
        return scenario
    if isinstance(scenario, Scenario):
        scenario = scenario.name
    get_scenario(scenario)  # an unknown name: the registry's message, naming the known ones
    return SCENARIO_DATA[scenario]


def table_columns(data: ScenarioData) -> tuple[tuple[str, ...], dict[str, str], Mapping, tuple[str, ...]]:
    """(parameter names, units, valid-set rules, optional parameters) of a table of the scenario."""
    spec = data.scenario
    units = dict(zip(spec.param_names, spec.units))
    if data.column_rules is not None:
        return spec.param_names, units, data.column_rules, data.optional_columns
    rules = {n: (s, "> 0" if s else ">= 0") for n, s in zip(spec.param_names, spec.kernel.STRICTLY_POSITIVE)}
    for n, signed in zip(spec.param_names, getattr(spec.kernel, "SIGNED", ())):
        if signed:  # any finite number (the braking-profile coefficients), checked by loading._numeric_column
            rules[n] = (None, "finite")
    return spec.param_names, units, rules, data.optional_columns


__all__ = ["CUT_IN_RULES", "Rule", "SCENARIO_DATA", "ScenarioData", "scenario_data", "table_columns"]
