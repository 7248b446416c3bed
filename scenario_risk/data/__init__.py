"""Scenario data: synthetic worlds with known densities, bundled samples, validated loading, highD extraction.

    from scenario_risk.data import load, bundled, world, SyntheticWorld
    df = load("cutins.csv")        # CSV or Parquet parameter table, validated (pandas DataFrame)
    df = load(path, scenario="lead-braking")   # validated against that scenario's columns and valid set
    df = bundled()                 # the bundled default data set (2916 synthetic cut-ins)
    df = bundled("cut-out")        # the bundled sample of another scenario's world
    w = SyntheticWorld()           # the cut-in world: exact log_prob(X), sample(n, rng), entropy, true_probability
    w = world("lead-braking")      # the exposure world of a scenario ("cut-in" is SyntheticWorld())
    w.true_probability_of("rss")   # stored true P of a driver (true_risk(driver): the whole record)
"""

from __future__ import annotations

from scenario_risk.data.bundled_set import bundled, synthetic_table, tno
from scenario_risk.data.loading import OutsideValidSetWarning, load, parameters
from scenario_risk.data.scenarios.cut_in.world import SyntheticWorld
from scenario_risk.data.worlds import world
from scenario_risk.data.writing import write_table

__all__ = [
    "OutsideValidSetWarning",
    "SyntheticWorld",
    "bundled",
    "extract_highd",
    "load",
    "parameters",
    "synthetic_table",
    "tno",
    "world",
    "write_table",
]


def __getattr__(name: str):
    if name == "extract_highd":
        from scenario_risk.data.extraction import extract_highd

        return extract_highd
    raise AttributeError(f"module 'scenario_risk.data' has no attribute {name!r}")
