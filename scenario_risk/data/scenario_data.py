"""The data-side spec types: `ScenarioData` (what the data side needs to know about one scenario: its world,
bundled files, extraction rule and table layout; the simulator's spec by reference) and `Rule` (an extraction
rule). The registry of every scenario's ScenarioData is scenario_risk.data.spec.SCENARIO_DATA; a scenario folder
(scenario_risk/data/scenarios/<name>/) defines its own as `DATA`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import pandas as pd

from envs.scenarios import DEFAULT_SCENARIO, Scenario
from scenario_risk.data.bundle_files import BundleFiles


@dataclass(frozen=True)
class Rule:
    """A scenario's extraction rule: the optional Tracks fields it reads and Tracks -> parameter table."""

    needs: frozenset[str]
    extract: Callable[..., pd.DataFrame]
    options: tuple[str, ...] = ()  # keyword options the rule takes beyond the tracks (the cut-out's max_revealed_speed)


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
    openscenario: Any = None  # its scenario_risk.openscenario.Writer for `scenario-risk export` (None: not exported)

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
            from scenario_risk.data.spec import SCENARIO_DATA

            worlds = ", ".join(n for n, d in SCENARIO_DATA.items() if d.world_factory is not None)
            raise ValueError(f"no exposure world is defined for the {self.name} scenario (worlds: {worlds})")
        return self.world_factory()


__all__ = ["Rule", "ScenarioData"]
