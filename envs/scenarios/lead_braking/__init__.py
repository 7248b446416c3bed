"""Lead-vehicle braking, in one folder, with its braking-profile family: the specs (here: `SCENARIO`, lead
braking at a constant deceleration, and `PROFILE_SCENARIOS`, lead-braking-k4, -k8, -k16, whose deceleration over
the event is shaped by K cosine coefficients), the compiled kernels (`kernel`: lead braking; `profile`: the
profile's functions for every K, K = 0 being `kernel` bit for bit, and `profile.ProfileKernel(K)`, the kernel of one
K naming its parameters, state row and valid set: the specs' "envs.scenarios.lead_braking.profile:k<K>") and the
highway-env environments (`env`: LeadBrakingEnv, LeadBrakingProfileEnv
and LeadBrakingK4Env, K8, K16). The registry (envs.scenarios.SCENARIOS) imports the specs; docs/r157.md defines
the scenarios.
"""

from __future__ import annotations

from envs.scenarios.spec import Scenario

NAME = "lead-braking"
PARAM_NAMES: tuple[str, ...] = ("ego_speed", "gap", "deceleration", "speed_drop")
PARAM_UNITS: tuple[str, ...] = ("m/s", "m", "m/s^2", "m/s")
PROFILE_K = (4, 8, 16)  # d = 8, 12, 20

SCENARIO = Scenario(
    NAME, "scenario_risk/LeadBraking-v0", "envs.scenarios.lead_braking.kernel", PARAM_NAMES, PARAM_UNITS,
    1,  # envs.drivers.RULE_EVENT (the kernel's DRIVER_RULE; tests/test_env_registry.py checks they agree)
    "the lead brakes at a constant deceleration by a speed drop",
    "envs.scenarios.lead_braking.env:LeadBrakingEnv", "envs.scenario_vector:LeadBrakingVectorEnv",
    param_labels=("initial speed of ego and lead vehicle", "initial gap: lead's rear to ego's front",
                  "deceleration of the lead vehicle", "speed drop of the lead vehicle"),
    other_vehicles=("lead vehicle",),
    check_params=((30.0, 20.0, 4.0, 10.0), (25.0, 40.0, 2.0, 30.0)),
)


def profile_scenario(K: int) -> Scenario:
    """Lead braking with a braking profile of K cosine coefficients (the kernel: profile.ProfileKernel(K), named
    "envs.scenarios.lead_braking.profile:k<K>")."""
    base = SCENARIO
    return Scenario(
        f"lead-braking-k{K}", f"scenario_risk/LeadBrakingK{K}-v0", f"envs.scenarios.lead_braking.profile:k{K}",
        base.param_names + tuple(f"profile_{k}" for k in range(1, K + 1)), base.units + ("1",) * K, 1,
        f"the lead brakes by a speed drop at a mean deceleration, its deceleration over the event shaped by {K} "
        "cosine coefficients",
        "envs.scenarios.lead_braking.env:LeadBrakingProfileEnv", f"envs.scenario_vector:LeadBrakingK{K}VectorEnv",
        param_labels=base.param_labels[:2] + ("mean deceleration of the lead vehicle", base.param_labels[3])
        + tuple(f"braking-profile coefficient {k}" for k in range(1, K + 1)),
        other_vehicles=("lead vehicle",),
        check_params=tuple(row + tuple(0.2 * (-0.5) ** k for k in range(K)) for row in base.check_params),
        event_words=("lead-braking event", "lead-braking events"),
    )


PROFILE_SCENARIOS: dict[str, Scenario] = {f"lead-braking-k{K}": profile_scenario(K) for K in PROFILE_K}

__all__ = ["SCENARIO", "PROFILE_SCENARIOS", "profile_scenario", "NAME", "PARAM_NAMES", "PARAM_UNITS", "PROFILE_K"]
