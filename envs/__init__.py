"""Gymnasium environments of the cut-in scenario, with the Fuzzy Safety Model as the default ego driver.

    import envs                                    # registers "scenario_risk/CutIn-v0" (idempotent)
    env = gymnasium.make("scenario_risk/CutIn-v0")
    venv = gymnasium.make_vec("scenario_risk/CutIn-v0", num_envs=n, vectorization_mode="vector_entry_point")
    out = envs.rollout(X)                          # fused batched simulation with the FSM
"""

from __future__ import annotations

import gymnasium

from envs.params import PARAM_NAMES, is_valid, validate

ENV_ID = "scenario_risk/CutIn-v0"

__all__ = ["ENV_ID", "PARAM_NAMES", "is_valid", "validate", "rollout", "fsm"]


def _register() -> None:
    if ENV_ID in gymnasium.registry:
        return
    gymnasium.register(
        id=ENV_ID,
        entry_point="envs.cut_in:CutInEnv",
        vector_entry_point="envs.vector:CutInVectorEnv",
        max_episode_steps=None,  # the scenario truncates itself at 350 steps (35 s)
        # Gymnasium's passive checker breaks when the first reset raises (a refused parameter vector): the
        # next step fails with a TypeError inside the checker. The tests run the full `check_env` instead.
        disable_env_checker=True,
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
