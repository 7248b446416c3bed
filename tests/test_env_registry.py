"""Every scenario id makes its env and the one vector env class with the scenario as a registry keyword; the class
names users import keep working."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import envs  # noqa: F401  (registers the ids)
from envs.scenarios import SCENARIOS
from envs.vector import ScenarioVectorEnv


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_id_makes_the_one_vector_env_and_its_single_env(name):
    spec = SCENARIOS[name]
    registered = gymnasium.spec(spec.env_id)
    assert registered.vector_entry_point == "envs.vector:ScenarioVectorEnv"
    assert registered.kwargs == {"scenario": name}
    venv = gymnasium.make_vec(spec.env_id, num_envs=2, vectorization_mode="vector_entry_point")
    assert type(venv) is ScenarioVectorEnv and venv.scenario == name
    obs, info = venv.reset(seed=3)
    assert info["params"].shape == (2, len(spec.param_names)) and spec.is_valid(info["params"]).all()
    env = gymnasium.make(spec.env_id)
    assert env.unwrapped.scenario == name
    single, _ = env.reset(options={"params": info["params"][0]})
    np.testing.assert_array_equal(single, obs[0])
    env.close()


def test_class_names_fix_their_scenario():
    import importlib

    for name, spec in SCENARIOS.items():
        module, cls = spec.vector_entry_point.split(":")
        assert getattr(importlib.import_module(module), cls)(num_envs=1).scenario == name
        module, cls = spec.entry_point.split(":")
        assert getattr(importlib.import_module(module), cls)(scenario=name).scenario == name
    from envs.scenarios.lead_braking.env import LeadBrakingK8Env

    assert LeadBrakingK8Env().scenario == "lead-braking-k8"


def test_an_env_refuses_a_scenario_it_cannot_run():
    from envs.scenarios.cut_in.env import CutInEnv
    from envs.scenarios.cut_out.env import CutOutEnv

    with pytest.raises(ValueError, match="CutOutEnv runs cut-out, not 'lead-braking'"):
        CutOutEnv(scenario="lead-braking")
    with pytest.raises(ValueError, match="CutInEnv runs cut-in"):
        CutInEnv(scenario="cut-out")
    with pytest.raises(ValueError, match="unknown scenario"):
        ScenarioVectorEnv(1, scenario="cut-sideways")


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_each_spec_agrees_with_its_kernel(name):
    # the spec is what the rest of the code reads; the kernel is what simulates: names, units and rule the same
    # (the K-profile kernels share lead braking's rule)
    spec = SCENARIOS[name]
    k = spec.kernel
    rule = getattr(k, "DRIVER_RULE", None)
    assert (rule if rule is not None else SCENARIOS["lead-braking"].kernel.DRIVER_RULE) == spec.driver_rule
    units = k.PARAM_UNITS if isinstance(k.PARAM_UNITS, tuple) else tuple(k.PARAM_UNITS[p] for p in k.PARAM_NAMES)
    assert tuple(k.PARAM_NAMES) == spec.param_names and units == spec.units
