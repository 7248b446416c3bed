"""Gymnasium environments of the UN R157 scenarios (cut-in, cut-out, lead-vehicle braking) and their drivers.

    import envs                                    # registers the ids below (idempotent)
    env = gymnasium.make("scenario_risk/CutIn-v0")  # also scenario_risk/CutOut-v0, scenario_risk/LeadBraking-v0
    env = gymnasium.make("scenario_risk/CutIn-v1")  # the cut-in with the family's 8-field observation
    venv = gymnasium.make_vec("scenario_risk/CutIn-v0", num_envs=n, vectorization_mode="vector_entry_point")
    out = envs.rollout(X)                          # fused batched simulation of the cut-in with the FSM
    out = envs.rollout(X, scenario="cut-out", controller="cc_human")   # any scenario x built-in driver
"""

from __future__ import annotations

import gymnasium

from envs.params import PARAM_NAMES, is_valid, validate

ENV_ID = "scenario_risk/CutIn-v0"
CUT_IN_V1_ENV_ID = "scenario_risk/CutIn-v1"
"""The cut-in on the family's generic env and observation layout (8 fields, envs.scenarios.common.OBS_FIELDS);
CutIn-v0 stays the cut-in's own env with its 7 fields (envs.observation.OBS_FIELDS, their first 7)."""
CUT_OUT_ENV_ID = "scenario_risk/CutOut-v0"
LEAD_BRAKING_ENV_ID = "scenario_risk/LeadBraking-v0"

__all__ = ["ENV_ID", "CUT_IN_V1_ENV_ID", "CUT_OUT_ENV_ID", "LEAD_BRAKING_ENV_ID", "PARAM_NAMES", "is_valid", "validate", "rollout", "fsm"]


def _register() -> None:
    from envs.scenarios import SCENARIOS

    for spec in SCENARIOS.values():
        if spec.env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=spec.env_id,
            entry_point=spec.entry_point,
            # One vector env class for every scenario; the scenario goes in as a keyword (the single env takes it
            # too and checks it is one it can run).
            vector_entry_point="envs.vector:ScenarioVectorEnv",
            kwargs={"scenario": spec.name},
            max_episode_steps=None,  # the scenario truncates itself at 350 steps (35 s)
            # Gymnasium's passive checker breaks when the first reset raises (a refused parameter vector): the
            # next step fails with a TypeError inside the checker. The tests run the full `check_env` instead.
            disable_env_checker=True,
        )
    if CUT_IN_V1_ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=CUT_IN_V1_ENV_ID, entry_point="envs.scenarios.cut_in.env:CutInScenarioEnv",
            vector_entry_point="envs.vector:ScenarioVectorEnv", kwargs={"scenario": "cut-in", "layout": "r157"},
            max_episode_steps=None, disable_env_checker=True,  # as above
        )


_register()


def __getattr__(name: str):
    # Imported on first use: the compiled kernel is only loaded by those who simulate.
    if name == "rollout":
        from envs.batch_rollout import rollout

        globals()["rollout"] = rollout
        return rollout
    if name == "fsm":
        import envs.fsm as fsm

        return fsm
    raise AttributeError(f"module 'envs' has no attribute {name!r}")
