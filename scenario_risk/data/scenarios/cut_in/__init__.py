"""The cut-in's data side, in one folder: its ScenarioData (`DATA`: the valid set per column, the bundled 2916
draws, the real TNO cut-ins a preset may study), its highD / exiD extraction rule (`rule`, docs/data.md), its
exposure world (`world`: SyntheticWorld, also `scenario_risk.data.SyntheticWorld`) and its OpenSCENARIO writer
(`openscenario`). The simulator side is
envs/scenarios/cut_in/.
"""

from __future__ import annotations

from envs.scenarios import cut_in as simulator
from scenario_risk.data.bundle_files import BundleFiles
from scenario_risk.data.scenario_data import Rule, ScenarioData
from scenario_risk.data.scenarios.cut_in import openscenario, rule, world

# The cut-in's valid set of scenario.md, per column: (strictly positive?, text of the rule); the other scenarios'
# come from their kernels (STRICTLY_POSITIVE, SIGNED).
CUT_IN_RULES: dict[str, tuple[bool, str]] = {
    "ego_speed": (True, "> 0"),
    "cutin_speed": (False, ">= 0"),
    "lateral_speed": (True, "> 0"),
    "distance": (True, "> 0"),
}
CUT_IN_MODEL = ("scenario_risk.data.SyntheticWorld() (scenario_risk/data/scenarios/cut_in/world.py): cars + trucks, "
                "chains of two-piece Student-t laws on log ego speed, log speed ratio, log lateral speed, log time "
                "headway")

DATA = ScenarioData(
    simulator.SCENARIO, world.SyntheticWorld,
    BundleFiles("cut-in", "cutins.csv", "cutins.json", 2916, 2916),  # as many as the study took from highD
    Rule(rule.NEEDS, rule.extract_cut_ins),
    column_rules=CUT_IN_RULES, optional_columns=("lateral_speed",), world_model=CUT_IN_MODEL,
    world_expr="SyntheticWorld()", fixed_lateral_speed=True, real_data=("tno",), paper_data=True,
    openscenario=openscenario.WRITER,
)

__all__ = ["DATA", "CUT_IN_RULES", "CUT_IN_MODEL"]
