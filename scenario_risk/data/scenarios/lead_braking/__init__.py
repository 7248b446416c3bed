"""Lead braking's data side, in one folder, with its braking-profile family: the ScenarioData of lead braking
(`DATA`) and of lead-braking-k4, -k8, -k16 (`PROFILE_DATA`), the highD / exiD extraction rule (`rule`; with K > 0
it fits the profile coefficients, `profile_fit`), the exposure worlds (`world`: lead braking; `profile_world`:
the profile worlds, whose 4-D marginal is `world`'s) and lead braking's OpenSCENARIO writer (`openscenario`).
The simulator side is envs/scenarios/lead_braking/.
"""

from __future__ import annotations

from functools import partial

from envs.scenarios import lead_braking as simulator
from scenario_risk.data.bundle_files import BundleFiles
from scenario_risk.data.scenario_data import Rule, ScenarioData
from scenario_risk.data.scenarios.lead_braking import openscenario, profile_world, rule, world

DATA = ScenarioData(
    simulator.SCENARIO, lambda: world.WORLD,
    BundleFiles("lead-braking", "lead_braking.csv", "lead_braking.json", 3000, 157),
    Rule(rule.NEEDS, rule.extract_lead_braking),
    openscenario=openscenario.WRITER,
)


def _profile(K: int) -> ScenarioData:
    name = f"lead-braking-k{K}"
    return ScenarioData(simulator.PROFILE_SCENARIOS[name], lambda: profile_world.WORLDS[name],
                        BundleFiles(name, f"lead_braking_k{K}.csv", f"lead_braking_k{K}.json", 3000, 157),
                        Rule(rule.NEEDS, partial(rule.extract_lead_braking, K=K)))


PROFILE_DATA: dict[str, ScenarioData] = {f"lead-braking-k{K}": _profile(K) for K in simulator.PROFILE_K}
"""Bundled samples' base columns: lead_braking.csv's (the same seed draws the base parameters first)."""

__all__ = ["DATA", "PROFILE_DATA"]
