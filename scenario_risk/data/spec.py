"""The data side of each scenario as one object: its world, bundled files, extraction rule and table layout.

    from scenario_risk.data.spec import SCENARIO_DATA, scenario_data
    data = scenario_data("cut-out")        # or scenario_data(envs.scenarios.get_scenario("cut-out")), or data itself
    data.scenario                          # the simulator's spec (envs.scenarios.Scenario), by reference
    data.world()                           # its exposure world; data.bundle.csv, data.rule.extract(tracks)
    data.is_default                        # the cut-in: the default scenario of every command

A scenario with data is one ScenarioData line in SCENARIO_DATA (explicit imports of its world and rule modules);
the code below passes the object down instead of looking its name up in one table per concern.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial
from typing import Any

import pandas as pd

from envs.scenarios import DEFAULT_SCENARIO, SCENARIOS, Scenario, get_scenario
from scenario_risk.data import (
    cut_in_rule,
    cut_out_rule,
    cut_out_world,
    lead_braking_rule,
    lead_braking_world,
    profile_world,
    synthetic,
)
from scenario_risk.data.bundle_files import BundleFiles


@dataclass(frozen=True)
class Rule:
    """A scenario's extraction rule: the optional Tracks fields it reads and Tracks -> parameter table."""

    needs: frozenset[str]
    extract: Callable[..., pd.DataFrame]
    options: tuple[str, ...] = ()  # keyword options the rule takes beyond the tracks (the cut-out's max_revealed_speed)


# The cut-in's valid set of scenario.md, per column: (strictly positive?, text of the rule); the other scenarios'
# come from their kernels (STRICTLY_POSITIVE, SIGNED).
CUT_IN_RULES: dict[str, tuple[bool, str]] = {
    "ego_speed": (True, "> 0"),
    "cutin_speed": (False, ">= 0"),
    "lateral_speed": (True, "> 0"),
    "distance": (True, "> 0"),
}
CUT_IN_MODEL = ("scenario_risk.data.SyntheticWorld() (scenario_risk/data/synthetic.py): cars + trucks, chains of "
                "two-piece Student-t laws on log ego speed, log speed ratio, log lateral speed, log time headway")


@dataclass(frozen=True)
class ScenarioData:
    """What the data side needs to know about one scenario; the simulator's spec is `scenario`."""

    scenario: Scenario
    world_factory: Callable[[], Any] | None = None  # its default exposure world (None: none is defined)
    bundle: BundleFiles | None = None  # its bundled sample (None: none is shipped)
    rule: Rule | None = None  # its highD/exiD extraction rule (None: none is written)
    column_rules: Mapping[str, tuple[bool | None, str]] | None = None  # valid set per column (None: the kernel's)
    optional_columns: tuple[str, ...] = ()  # columns a table may lack (then for density estimation only)
    world_model: str | None = None  # the world in words for the bundled metadata (None: the world's own .model)
    world_expr: str | None = None  # the world as Python in stored records (None: "world('<name>')")
    fixed_lateral_speed: bool = False  # has the variant at one fixed lateral speed (`--lateral-speed V`)
    real_data: tuple[str, ...] = ()  # shipped real data sets a preset may study ("tno")
    paper_data: bool = False  # the paper's data (highD cut-ins) are of this scenario: its tables compare directly

    @property
    def name(self) -> str:
        return self.scenario.name

    @property
    def is_default(self) -> bool:
        """Whether this is the default scenario of every command and function (DEFAULT_SCENARIO)."""
        return self.scenario.name == DEFAULT_SCENARIO

    @property
    def option(self) -> str:
        """The command-line option that selects it: "" for the default, else " --scenario <name>"."""
        return "" if self.is_default else f" --scenario {self.name}"

    def world(self):
        """Its default exposure world; ValueError where none is defined."""
        if self.world_factory is None:
            worlds = ", ".join(n for n, d in SCENARIO_DATA.items() if d.world_factory is not None)
            raise ValueError(f"no exposure world is defined for the {self.name} scenario (worlds: {worlds})")
        return self.world_factory()


def _profile(K: int) -> ScenarioData:
    name = f"lead-braking-k{K}"
    return ScenarioData(SCENARIOS[name], lambda: profile_world.WORLDS[name],
                        BundleFiles(name, f"lead_braking_k{K}.csv", f"lead_braking_k{K}.json", 3000, 157),
                        Rule(lead_braking_rule.NEEDS, partial(lead_braking_rule.extract_lead_braking, K=K)))


SCENARIO_DATA: dict[str, ScenarioData] = {d.name: d for d in (
    ScenarioData(SCENARIOS["cut-in"], synthetic.SyntheticWorld,
                 BundleFiles("cut-in", "cutins.csv", "cutins.json", 2916, 2916),  # as many as the study took from highD
                 Rule(cut_in_rule.NEEDS, cut_in_rule.extract_cut_ins),
                 column_rules=CUT_IN_RULES, optional_columns=("lateral_speed",), world_model=CUT_IN_MODEL,
                 world_expr="SyntheticWorld()", fixed_lateral_speed=True, real_data=("tno",), paper_data=True),
    ScenarioData(SCENARIOS["cut-out"], lambda: cut_out_world.WORLD,
                 BundleFiles("cut-out", "cut_out.csv", "cut_out.json", 3000, 1570),
                 Rule(cut_out_rule.NEEDS, cut_out_rule.extract_cut_outs, options=("max_revealed_speed",))),
    ScenarioData(SCENARIOS["lead-braking"], lambda: lead_braking_world.WORLD,
                 BundleFiles("lead-braking", "lead_braking.csv", "lead_braking.json", 3000, 157),
                 Rule(lead_braking_rule.NEEDS, lead_braking_rule.extract_lead_braking)),
    ScenarioData(SCENARIOS["cut-in-jrc"]),  # simulator only: no world, data or rule
    _profile(4), _profile(8), _profile(16),  # base columns: lead_braking.csv's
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
