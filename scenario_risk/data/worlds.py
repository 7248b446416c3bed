"""The exposure world of each scenario: `world("cut-in" | "cut-out" | "lead-braking" | ...)`.

    w = world("lead-braking")
    w.log_prob(X), w.sample(n, rng)          # exact; X (n, 4) in the scenario's param_names order, SI units
    w.scenario, w.names
    w.true_risk("rss"), w.true_probability_of("rss"), w.true_std_error_of("rss")
    w.true_probability, w.true_std_error     # the FSM's (floats); callable: w.true_probability("rss")

"cut-in" is `SyntheticWorld()` (scenario_risk/data/scenarios/cut_in/world.py), unchanged; the others are ExposureWorld
instances (scenarios/lead_braking/world.py and profile_world.py, scenarios/cut_out/world.py). Which scenario has which
world: its ScenarioData (scenario_risk/data/spec.py). What they store: world_facts.py.
"""

from __future__ import annotations

from envs.scenarios import DEFAULT_SCENARIO, Scenario
from scenario_risk.data.spec import SCENARIO_DATA, ScenarioData, scenario_data


def world(scenario: str | Scenario | ScenarioData = DEFAULT_SCENARIO):
    """The default exposure world of `scenario` (a name or its spec); ValueError naming the known scenarios or
    worlds otherwise."""
    return scenario_data(scenario).world()


def __getattr__(name: str):
    if name == "WORLD_MODULES":  # the earlier name table, kept for its keys: the scenarios that have a world
        return {n: d for n, d in SCENARIO_DATA.items() if d.world_factory is not None}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
