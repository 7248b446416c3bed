"""What the rest of the code needs to know about a scenario: the `Scenario` spec object, one per scenario (its
folder's `SCENARIO`, or an entry of envs.scenarios.SCENARIOS)."""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Scenario:
    """What the rest of the code needs to know about a scenario, by name."""

    name: str
    env_id: str
    module: str  # the compiled scenario: a module path (envs.scenarios.<folder>.kernel), or "module:attribute" for
    # a kernel object in a module (envs.scenarios.lead_braking.profile:k8, the profile at K = 8)
    param_names: tuple[str, ...]
    units: tuple[str, ...]
    driver_rule: int
    description: str
    entry_point: str  # the highway-env env class (registered with kwargs={"scenario": name})
    vector_entry_point: str  # a name of the native vector env fixed to this scenario, for code that builds it by
    # name; the registry makes envs.vector:ScenarioVectorEnv(scenario=name) itself
    param_labels: tuple[str, ...]  # each parameter in words, without its unit (that is `units`): axes, tables
    other_vehicles: tuple[str, ...]  # the vehicles beside the ego, in the env's order (road.vehicles[1:]): the key
    check_params: tuple[tuple[float, ...], ...]  # two valid states with the other vehicle perceived, at which
    # a user's policy is called once before any work (scenario_risk.policy.check_policy)
    event_words: tuple[str, str] = ()  # one event and several, as text says them ("cut-in", "cut-ins"); default
    # "<name> event(s)"

    @property
    def event(self) -> str:
        """One event of the scenario in words, as in 'P(collision) per cut-in'."""
        return self.event_words[0] if self.event_words else f"{self.name} event"

    @property
    def events(self) -> str:
        """Events of the scenario, plural: 'cut-ins', 'lead-braking events'."""
        return self.event_words[1] if self.event_words else f"{self.name} events"

    def __post_init__(self) -> None:
        d = len(self.param_names)
        if len(self.units) != d or len(self.param_labels) != d:
            raise ValueError(f"{self.name}: {d} parameters, {len(self.units)} units, {len(self.param_labels)} labels")
        if not self.other_vehicles:
            raise ValueError(f"{self.name}: name at least one vehicle beside the ego")
        if len(self.check_params) != 2 or any(len(row) != d for row in self.check_params):
            raise ValueError(f"{self.name}: give two check states of {d} parameters each")

    def axis_label(self, name: str) -> str:
        """Parameter `name` in words with its unit, e.g. "initial ego speed [m/s]"; ValueError for another name."""
        if name not in self.param_names:
            raise ValueError(f"{self.name} has no parameter {name!r}: its parameters are {', '.join(self.param_names)}")
        i = self.param_names.index(name)
        return f"{self.param_labels[i]} [{self.units[i]}]"

    @property
    def perceived(self) -> str:
        """The vehicle the observation's other-vehicle fields (gaps, its speed) describe: the one vehicle beside
        the ego, or, where there are several, whichever the ego perceives."""
        return self.other_vehicles[0] if len(self.other_vehicles) == 1 else "perceived vehicle"

    @property
    def struck(self) -> str:
        """The vehicle an impact speed (ego speed minus its speed at the first contact) is measured against."""
        if len(self.other_vehicles) == 1:
            return self.other_vehicles[0]
        return "vehicle struck (" + " or ".join(n.removesuffix(" vehicle") for n in self.other_vehicles) + ")"

    @property
    def kernel(self) -> ModuleType | Any:
        """The module (or, for a "module:attribute" path, the object) with validate, is_valid, rollout_batch, and
        the vector env's state row and reset/step_batch."""
        module, _, attribute = self.module.partition(":")
        kernel = importlib.import_module(module)
        return getattr(kernel, attribute) if attribute else kernel

    def validate(self, X, copy: bool = True) -> np.ndarray:
        """(n, d) float64 parameters, or a ValueError naming the offending parameter."""
        return self.kernel.validate(X, copy=copy)

    def is_valid(self, X) -> np.ndarray:
        """Row-wise membership of the valid set, (n, d) -> (n,) bool."""
        return self.kernel.is_valid(X)


__all__ = ["Scenario"]
