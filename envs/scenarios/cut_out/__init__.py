"""The cut-out, in one folder: its spec (here), its compiled kernel (`kernel`: the initial state, the lead's and
the stationary vehicle's motion, what the ego perceives, the outcome records, the fused rollout) and its highway-env
environment (`env`: CutOutEnv). The registry (envs.scenarios.SCENARIOS) imports `SCENARIO` from here.

x = (ego_speed [m/s], gap [m], lateral_speed [m/s], obstacle_distance [m]); docs/r157.md defines the scenario.
"""

from __future__ import annotations

from envs.scenarios.spec import Scenario

NAME = "cut-out"
PARAM_NAMES: tuple[str, ...] = ("ego_speed", "gap", "lateral_speed", "obstacle_distance")
PARAM_UNITS: tuple[str, ...] = ("m/s", "m", "m/s", "m")

SCENARIO = Scenario(
    NAME, "scenario_risk/CutOut-v0", "envs.scenarios.cut_out.kernel", PARAM_NAMES, PARAM_UNITS,
    1,  # envs.drivers.RULE_EVENT (the kernel's DRIVER_RULE; tests/test_env_registry.py checks they agree)
    "the lead leaves the ego lane and reveals a stationary vehicle",
    "envs.scenarios.cut_out.env:CutOutEnv", "envs.scenario_vector:CutOutVectorEnv",
    param_labels=("initial ego speed", "initial gap: cut-out's rear to ego's front",
                  "lateral speed of the cut-out vehicle", "distance: cut-out's front to stationary vehicle's rear"),
    other_vehicles=("cut-out vehicle", "stationary vehicle"),
    check_params=((30.0, 20.0, 1.0, 40.0), (25.0, 35.0, 0.5, 80.0)),
)

__all__ = ["SCENARIO", "NAME", "PARAM_NAMES", "PARAM_UNITS"]
