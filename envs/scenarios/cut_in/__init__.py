"""The cut-in, the default scenario, in one folder: its spec (here), its compiled kernel (`kernel`: the state row,
the per-run step, the vector env's batch steps and the fused rollout of every built-in driver) and its highway-env
environments (`env`: CutInEnv, the seed's env with its own 7-field observation, `scenario_risk/CutIn-v0`, and
CutInScenarioEnv, the family's generic env with 8 fields, `scenario_risk/CutIn-v1`). Its parameters and valid set
are envs.params (also `envs.PARAM_NAMES`, `envs.validate`), its 7-field observation envs.observation. The registry
(envs.scenarios.SCENARIOS) imports `SCENARIO`; docs/scenario.md defines the scenario.
"""

from __future__ import annotations

import numpy as np

from envs.params import PARAM_NAMES, PARAM_UNITS
from envs.scenarios.spec import Scenario

NAME = "cut-in"

# Parameters drawn when reset() gets none: a broad box over the valid set (ego, cut-in, lateral speed, gap).
RANDOM_PARAMS_LOW = np.array([10.0, 5.0, 0.2, 2.0])
RANDOM_PARAMS_HIGH = np.array([40.0, 40.0, 2.0, 60.0])

SCENARIO = Scenario(
    NAME, "scenario_risk/CutIn-v0", "envs.scenarios.cut_in.kernel", PARAM_NAMES,
    tuple(PARAM_UNITS[name] for name in PARAM_NAMES),
    0,  # envs.drivers.RULE_LANE_ENTRY (the kernel's DRIVER_RULE; tests/test_env_registry.py checks they agree)
    "a vehicle from the adjacent lane moves in ahead of the ego",
    "envs.scenarios.cut_in.env:CutInEnv", "envs.vector:CutInVectorEnv",
    param_labels=("initial ego speed", "speed of the cut-in vehicle", "lateral speed of the cut-in vehicle",
                  "initial gap: cut-in's rear to ego's front"),
    other_vehicles=("cut-in vehicle",),
    check_params=((30.0, 20.0, 0.8, 12.0), (25.0, 25.0, 1.0, 30.0)),
    event_words=("cut-in", "cut-ins"),
)

__all__ = ["SCENARIO", "NAME", "RANDOM_PARAMS_LOW", "RANDOM_PARAMS_HIGH"]
