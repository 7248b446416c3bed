"""The R157 scenario family: one spec object per scenario (envs.scenarios.spec.Scenario), and the registry that
names them.

    from envs.scenarios import get_scenario, SCENARIOS
    spec = get_scenario("cut-out")        # .param_names, .units, .validate(X), .is_valid(X), .env_id, ...
    spec.axis_label("gap")                # "initial gap: cut-out's rear to ego's front [m]"

A scenario's kernel holds its valid set, the initial state, the other vehicles' motion, what the ego perceives and
the outcome records, as compiled functions on one state row (reset_run, step_run, write_obs) shared by its
highway-env env, its vector env and its fused rollout (rollout_run); the batch loops over them are made once for
every kernel by envs.scenarios.common.batch_loops. Each scenario is one folder (e.g. envs/scenarios/cut_out/:
the spec in its __init__, kernel.py, env.py; lead braking's holds its braking-profile family too) imported below. Adding a scenario as a folder: the folder (spec, kernel, env: a small subclass of
envs.scenario_env.ScenarioEnv), one import and one line in SCENARIOS (registered from there with
kwargs={"scenario": name}: the vector env is envs.vector.ScenarioVectorEnv for every scenario), its tests.
"""

from __future__ import annotations

from envs.scenarios import cut_in, cut_in_jrc, cut_out, lead_braking
from envs.scenarios.spec import Scenario

SCENARIOS: dict[str, Scenario] = {
    "cut-in": cut_in.SCENARIO,
    "cut-out": cut_out.SCENARIO,
    "lead-braking": lead_braking.SCENARIO,
    "cut-in-jrc": cut_in_jrc.SCENARIO,
}
"""The registered scenarios; the cut-in is the default everywhere."""


SCENARIOS.update(lead_braking.PROFILE_SCENARIOS)  # lead-braking-k4, -k8, -k16: d = 8, 12, 20
DEFAULT_SCENARIO = "cut-in"


def get_scenario(name: str) -> Scenario:
    """The scenario called `name`; ValueError naming the known ones otherwise."""
    if not isinstance(name, str) or name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}: use one of {', '.join(SCENARIOS)}")
    return SCENARIOS[name]


__all__ = ["Scenario", "SCENARIOS", "DEFAULT_SCENARIO", "get_scenario"]
