"""The R157 scenario family: one spec object per scenario (envs.scenarios.spec.Scenario), and the registry that
names them.

    from envs.scenarios import get_scenario, SCENARIOS
    spec = get_scenario("cut-out")        # .param_names, .units, .validate(X), .is_valid(X), .env_id, ...
    spec.axis_label("gap")                # "initial gap: cut-out's rear to ego's front [m]"

A scenario's kernel holds its valid set, the initial state, the other vehicles' motion, what the ego perceives and
the outcome records, as compiled functions on one state row (reset_run, step_run, write_obs) shared by its
highway-env env, its vector env and its fused rollout. The cut-out and the JRC's cut-in are one folder each
(e.g. envs/scenarios/cut_out/: the spec in its __init__, kernel.py, env.py) imported below; the others are still a
kernel module here, an env module in envs/ and an entry in SCENARIOS. Adding a scenario as a folder: the folder (spec, kernel, env: a small subclass of
envs.scenario_env.ScenarioEnv), one import and one line in SCENARIOS (registered from there with
kwargs={"scenario": name}: the vector env is envs.vector.ScenarioVectorEnv for every scenario), its tests.
"""

from __future__ import annotations

from envs.scenarios import cut_in_jrc, cut_out
from envs.scenarios.spec import Scenario

SCENARIOS: dict[str, Scenario] = {
    "cut-in": Scenario(
        "cut-in", "scenario_risk/CutIn-v0", "envs.scenarios.cut_in",
        ("ego_speed", "cutin_speed", "lateral_speed", "distance"), ("m/s", "m/s", "m/s", "m"), 0,
        "a vehicle from the adjacent lane moves in ahead of the ego",
        "envs.cut_in:CutInEnv", "envs.vector:CutInVectorEnv",
        param_labels=("initial ego speed", "speed of the cut-in vehicle", "lateral speed of the cut-in vehicle",
                      "initial gap: cut-in's rear to ego's front"),
        other_vehicles=("cut-in vehicle",),
        check_params=((30.0, 20.0, 0.8, 12.0), (25.0, 25.0, 1.0, 30.0)),
        event_words=("cut-in", "cut-ins"),
    ),
    "cut-out": cut_out.SCENARIO,
    "lead-braking": Scenario(
        "lead-braking", "scenario_risk/LeadBraking-v0", "envs.scenarios.lead_braking",
        ("ego_speed", "gap", "deceleration", "speed_drop"), ("m/s", "m", "m/s^2", "m/s"), 1,
        "the lead brakes at a constant deceleration by a speed drop",
        "envs.lead_braking:LeadBrakingEnv", "envs.scenario_vector:LeadBrakingVectorEnv",
        param_labels=("initial speed of ego and lead vehicle", "initial gap: lead's rear to ego's front",
                      "deceleration of the lead vehicle", "speed drop of the lead vehicle"),
        other_vehicles=("lead vehicle",),
        check_params=((30.0, 20.0, 4.0, 10.0), (25.0, 40.0, 2.0, 30.0)),
    ),
    "cut-in-jrc": cut_in_jrc.SCENARIO,
}
"""The registered scenarios; the cut-in is the default everywhere."""


def _lead_braking_profile(K: int) -> Scenario:
    """Lead braking with a braking profile of K cosine coefficients (envs.scenarios.lead_braking_profile)."""
    base = SCENARIOS["lead-braking"]
    return Scenario(
        f"lead-braking-k{K}", f"scenario_risk/LeadBrakingK{K}-v0", f"envs.scenarios.lead_braking_k{K}",
        base.param_names + tuple(f"profile_{k}" for k in range(1, K + 1)), base.units + ("1",) * K, 1,
        f"the lead brakes by a speed drop at a mean deceleration, its deceleration over the event shaped by {K} "
        "cosine coefficients",
        "envs.lead_braking:LeadBrakingProfileEnv", f"envs.scenario_vector:LeadBrakingK{K}VectorEnv",
        param_labels=base.param_labels[:2] + ("mean deceleration of the lead vehicle", base.param_labels[3])
        + tuple(f"braking-profile coefficient {k}" for k in range(1, K + 1)),
        other_vehicles=("lead vehicle",),
        check_params=tuple(row + tuple(0.2 * (-0.5) ** k for k in range(K)) for row in base.check_params),
        event_words=("lead-braking event", "lead-braking events"),
    )


SCENARIOS.update({f"lead-braking-k{K}": _lead_braking_profile(K) for K in (4, 8, 16)})  # d = 8, 12, 20
DEFAULT_SCENARIO = "cut-in"


def get_scenario(name: str) -> Scenario:
    """The scenario called `name`; ValueError naming the known ones otherwise."""
    if not isinstance(name, str) or name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}: use one of {', '.join(SCENARIOS)}")
    return SCENARIOS[name]


__all__ = ["Scenario", "SCENARIOS", "DEFAULT_SCENARIO", "get_scenario"]
