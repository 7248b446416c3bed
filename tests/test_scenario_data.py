"""The data side's registry (scenario_risk.data.spec): one ScenarioData per registered scenario, passed down."""

from __future__ import annotations

import pytest

from envs.scenarios import DEFAULT_SCENARIO, SCENARIOS
from scenario_risk.data import bundled, load, world
from scenario_risk.data.bundle_files import BUNDLES, bundle_files
from scenario_risk.data.extraction import RULES, check_scenario
from scenario_risk.data.spec import SCENARIO_DATA, ScenarioData, scenario_data


def test_one_entry_per_registered_scenario_in_its_order():
    assert tuple(SCENARIO_DATA) == tuple(SCENARIOS)
    for name, data in SCENARIO_DATA.items():
        assert data.scenario is SCENARIOS[name]  # the simulator's spec, by reference
        assert data.bundle is None or data.bundle.scenario == name


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_a_name_a_spec_and_the_object_give_the_same_entry(name):
    data = scenario_data(name)
    assert scenario_data(SCENARIOS[name]) is data and scenario_data(data) is data
    assert data.is_default == (name == DEFAULT_SCENARIO)
    assert data.option == ("" if name == DEFAULT_SCENARIO else f" --scenario {name}")


def test_unknown_names_are_refused_naming_the_known_ones():
    with pytest.raises(ValueError, match="unknown scenario 'nope': use one of cut-in"):
        scenario_data("nope")


def test_the_derived_tables_are_the_entries():
    assert BUNDLES == {n: d.bundle for n, d in SCENARIO_DATA.items() if d.bundle is not None}
    assert RULES == {n: d.rule for n, d in SCENARIO_DATA.items() if d.rule is not None}
    assert set(BUNDLES) == {"cut-in", "cut-out", "lead-braking", "lead-braking-k4", "lead-braking-k8",
                            "lead-braking-k16"}
    assert set(RULES) == {"cut-in", "cut-out", "lead-braking", "lead-braking-k4", "lead-braking-k8",
                          "lead-braking-k16"}


@pytest.mark.parametrize("name", [n for n, d in SCENARIO_DATA.items() if d.bundle is not None])
def test_a_spec_is_passed_down_as_the_name_is(name):
    data = scenario_data(name)
    assert bundle_files(data) == bundle_files(name) and bundle_files(data).csv.is_file()
    assert type(world(data)) is type(world(name))
    assert bundled(data).equals(bundled(name))
    assert load(data.bundle.csv, scenario=data).equals(load(data.bundle.csv, scenario=name))


def test_a_scenario_without_data_says_so():
    jrc = scenario_data("cut-in-jrc")
    assert isinstance(jrc, ScenarioData) and jrc.world_factory is None and jrc.bundle is None and jrc.rule is None
    with pytest.raises(ValueError, match="no exposure world is defined for the cut-in-jrc scenario"):
        jrc.world()
    with pytest.raises(ValueError, match="no extraction rule for the cut-in-jrc scenario"):
        check_scenario(jrc)


def test_only_the_cut_in_has_its_variants():
    flags = {n: (d.fixed_lateral_speed, d.real_data, d.paper_data, d.optional_columns) for n, d in SCENARIO_DATA.items()}
    assert flags.pop("cut-in") == (True, ("tno",), True, ("lateral_speed",))
    assert set(flags.values()) == {(False, (), False, ())}
