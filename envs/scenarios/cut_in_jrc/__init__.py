"""The JRC's cut-in, in one folder: its spec (here), its compiled kernel (`kernel`, whose docstring defines the
scenario: the cut-in as the JRC reference loop runs it, with the lateral-speed ramp before the nominal start) and
its highway-env environment (`env`: CutInJRCEnv). The registry (envs.scenarios.SCENARIOS) imports `SCENARIO`.
"""

from __future__ import annotations

from envs.scenarios.spec import Scenario

NAME = "cut-in-jrc"
PARAM_NAMES: tuple[str, ...] = ("ego_speed", "cutin_speed", "lateral_speed", "distance")
PARAM_UNITS: tuple[str, ...] = ("m/s", "m/s", "m/s", "m")

SCENARIO = Scenario(
    NAME, "scenario_risk/CutInJRC-v0", "envs.scenarios.cut_in_jrc.kernel", PARAM_NAMES, PARAM_UNITS,
    0,  # envs.drivers.RULE_LANE_ENTRY (the kernel's DRIVER_RULE; tests/test_env_registry.py checks they agree)
    "the cut-in as the JRC reference loop runs it: the lateral speed ramps up before the nominal start",
    "envs.scenarios.cut_in_jrc.env:CutInJRCEnv", "envs.scenario_vector:CutInJRCVectorEnv",
    param_labels=("ego speed", "speed of the cut-in vehicle", "lateral speed the cut-in vehicle reaches",
                  "gap at the nominal start: cut-in's rear to ego's front"),
    other_vehicles=("cut-in vehicle",),
    check_params=((30.0, 20.0, 0.8, 12.0), (25.0, 25.0, 1.0, 30.0)),
)

__all__ = ["SCENARIO", "NAME", "PARAM_NAMES", "PARAM_UNITS"]
