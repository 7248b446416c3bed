"""The cut-out's data side, in one folder: its ScenarioData (here), its highD / exiD extraction rule (`rule`),
its exposure world (`world`) and its OpenSCENARIO writer (`openscenario`); the simulator side is
envs/scenarios/cut_out/."""

from __future__ import annotations

from envs.scenarios import cut_out as simulator
from scenario_risk.data.bundle_files import BundleFiles
from scenario_risk.data.scenario_data import Rule, ScenarioData
from scenario_risk.data.scenarios.cut_out import openscenario, rule, world

DATA = ScenarioData(
    simulator.SCENARIO, lambda: world.WORLD,
    BundleFiles("cut-out", "cut_out.csv", "cut_out.json", 3000, 1570),
    Rule(rule.NEEDS, rule.extract_cut_outs, options=("max_revealed_speed",)),
    openscenario=openscenario.WRITER,
)

__all__ = ["DATA"]
