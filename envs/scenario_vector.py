"""Names of the one native vector env (envs.vector.ScenarioVectorEnv) fixed to each R157 scenario beyond the cut-in,
kept for imports and for code that builds a scenario's vector env by name (Scenario.vector_entry_point). The
registry does not use them: every id's vector entry point is ScenarioVectorEnv with kwargs={"scenario": name}.

Same conventions as `envs.vector.CutInVectorEnv`: observations (n, 8) float64 (envs.scenarios.common.OBS_FIELDS),
actions (n, 1) ego accelerations [m/s^2], (n,) `collision`, `min_ttc`, `impact_speed`, `done` in `info`; no
autoreset (a finished run stays frozen until reset, with `options={"params": X}` or
`{"reset_mask": m, "params": X}`).
"""

from __future__ import annotations

from envs.vector import ScenarioVectorEnv


class LeadBrakingVectorEnv(ScenarioVectorEnv):
    """The lead-braking scenario, n runs (X rows: ego_speed, gap, deceleration, speed_drop)."""

    scenario = "lead-braking"


class LeadBrakingProfileVectorEnv(ScenarioVectorEnv):
    """Lead braking with a braking profile, n runs (X rows: ego_speed, gap, deceleration, speed_drop, profile_1,
    ..., profile_K); subclasses fix K (4 + K parameters a run, as ScenarioVectorEnv keeps every scenario's d)."""

    scenario = "lead-braking-k4"


class LeadBrakingK4VectorEnv(LeadBrakingProfileVectorEnv):
    scenario = "lead-braking-k4"


class LeadBrakingK8VectorEnv(LeadBrakingProfileVectorEnv):
    scenario = "lead-braking-k8"


class LeadBrakingK16VectorEnv(LeadBrakingProfileVectorEnv):
    scenario = "lead-braking-k16"


class CutOutVectorEnv(ScenarioVectorEnv):
    """The cut-out scenario, n runs (X rows: ego_speed, gap, lateral_speed, obstacle_distance)."""

    scenario = "cut-out"


class CutInJRCVectorEnv(ScenarioVectorEnv):
    """The JRC's cut-in (envs/scenarios/cut_in_jrc/), n runs (X rows: ego_speed, cutin_speed, lateral_speed, distance)."""

    scenario = "cut-in-jrc"


__all__ = ["ScenarioVectorEnv", "LeadBrakingVectorEnv", "CutOutVectorEnv", "CutInJRCVectorEnv",
           "LeadBrakingProfileVectorEnv", "LeadBrakingK4VectorEnv", "LeadBrakingK8VectorEnv", "LeadBrakingK16VectorEnv"]
