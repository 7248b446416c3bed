"""Lead-vehicle braking events of a recording, as parameters of the lead-braking scenario.

Rule (docs/data.md, the lead-braking and cut-out extraction rules; in the spirit of the cut-in rule and of the
authors' "leading vehicle decelerating" scenarios, whose parameters are the lead's initial speed, its mean
deceleration = speed lost / duration and the speed lost):

1. a = the vehicle's acceleration along its driving direction [m/s^2] (Tracks.accel: highD's xAcceleration, its
   sign flipped for drivingDirection 1; exiD's lonAcceleration).
2. A braking of a vehicle (the lead) is a maximal run of consecutive frames with a < 0 in which a drops below
   -1 m/s^2 (the first such frame: the trigger); a run that begins on the first frame of the lead's track or ends
   on its last is no event, since its start or end is not seen (the recording's edge in space or time). The
   event spans from t_s, the frame of the lead's highest speed from the frame before the run (the last with
   a >= 0) to the trigger (the last such frame if several), to t_e, the frame of its lowest speed from the
   trigger to the frame after the run (the first with a >= 0 again; the first such frame if several): from the
   speed maximum before the braking to the minimum after it. A lead may brake several times: one row each.
3. The ego is the lead's following vehicle at t_s. For every frame t_s..t_e both vehicles are in the recording,
   the ego's preceding vehicle is the lead (the same lane, nobody between) and neither changes lane.
4. Parameters (v = the lead's speed [m/s]): ego_speed = the ego's speed at t_s; gap = the bumper gap at t_s (rear
   of the lead minus front of the ego, along the driving direction); deceleration = (v(t_s) - v(t_e)) /
   (t_e - t_s), the lead's mean deceleration over the event; speed_drop = v(t_s) - min v over t_s..t_e.
5. Rows outside the scenario's valid set (every parameter > 0) are dropped, as the cut-in rule drops a gap <= 0.

The scenario's lead starts at the ego's speed; in the data it need not: `lead_speed` = v(t_s) is written beside
the parameters (with ids, the frames t_s and t_e, the direction and the lead's class) so that users can see or
filter how far the data are from that assumption.

With a braking profile (lead-braking-k{K}, K > 0; extract_lead_braking(tracks, K)): the same events and base
parameters, then profile_1..profile_K fitted to the lead's speeds over t_s..t_e (scenario_risk.data.scenarios.lead_braking.profile_fit:
least squares of the normalised speed profile over the normalised time u = (t - t_s) / (t_e - t_s)), and, after
PROVENANCE, `profile_resolved` (how many of the K the event's frames resolve; the others are 0) and `profile_rms`
(the fit's root-mean-square residual, a share of the speed drop).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from envs.scenarios import get_scenario
from scenario_risk.data.scenarios.lead_braking.profile_fit import fit_profile
from scenario_risk.data.tracks import Tracks, keep_valid

SCENARIO = "lead-braking"
NEEDS = frozenset({"accel", "preceding"})
"""Tracks fields the rule reads besides those every recording has (see levelx.OPTIONAL_FIELDS)."""
BRAKE_THRESHOLD_MPS2 = -1.0
"""a [m/s^2] below which a deceleration counts as braking (the event's trigger)."""
REST_THRESHOLD_MPS2 = 0.0
"""a [m/s^2] at or above which the lead is not braking: a braking is a run of frames below it."""
PROVENANCE = ("recording_id", "vehicle_id", "ego_id", "frame", "frame_end", "driving_direction", "lead_class",
              "lead_speed")  # fmt: skip
PROFILE_PROVENANCE = ("profile_resolved", "profile_rms")
"""Columns after PROVENANCE with a braking profile (K > 0): coefficients fitted, residual of the fit [1]."""


def braking_events(accel: np.ndarray, speed: np.ndarray) -> list[tuple[int, int]]:
    """(t_s, t_e) row offsets of the braking events of one track (the rule's step 2), from its acceleration along
    the driving direction (m,) [m/s^2] and its speed (m,) [m/s]."""
    braking = accel < REST_THRESHOLD_MPS2
    edges = np.diff(np.r_[0, braking.astype(np.int8), 0])
    events = []
    for r0, r1 in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):  # [first, end) of each run
        hard = np.flatnonzero(accel[r0:r1] < BRAKE_THRESHOLD_MPS2)
        if r0 == 0 or r1 == len(accel) or not len(hard):
            continue  # light braking, or its start or end is not in the track
        trigger = r0 + int(hard[0])
        before = speed[r0 - 1 : trigger + 1]
        after = speed[trigger : r1 + 1]
        t_s = r0 - 1 + int(len(before) - 1 - np.argmax(before[::-1]))  # the last frame with the highest speed
        events.append((t_s, trigger + int(np.argmin(after))))
    return events


def scenario_name(K: int) -> str:
    """The scenario whose parameters the rule gives with K profile coefficients: lead-braking, lead-braking-k{K}."""
    return SCENARIO if K == 0 else f"{SCENARIO}-k{K}"


def profile_columns(speed: np.ndarray, K: int) -> dict[str, float]:
    """profile_1..profile_K and PROFILE_PROVENANCE of an event from the lead's speeds (n,) [m/s] over t_s..t_e;
    NaN coefficients where the speed does not fall (no event: keep_valid drops the row)."""
    if not speed[0] > speed[-1]:
        return {**{f"profile_{k}": np.nan for k in range(1, K + 1)}, "profile_resolved": 0, "profile_rms": np.nan}
    fit = fit_profile(speed, K)
    return {**{f"profile_{k}": float(c) for k, c in enumerate(fit.coefficients, 1)},
            "profile_resolved": fit.resolved, "profile_rms": fit.rms}  # fmt: skip


def extract_lead_braking(tracks: Tracks, K: int = 0) -> pd.DataFrame:
    """Lead-braking events of one recording (the module's rule): param_names, then PROVENANCE, one row each.

    K > 0: the lead-braking-k{K} table, the base parameters, profile_1..profile_K, PROVENANCE, then
    PROFILE_PROVENANCE; K = 0 is the lead-braking table (no profile columns)."""
    if not (isinstance(K, (int, np.integer)) and K >= 0):
        raise ValueError(f"K must be a whole number >= 0, got {K!r}")
    scenario = get_scenario(scenario_name(int(K)))
    v = tracks
    rows = []
    for lead, (s, e) in v.span.items():
        for k_s, k_e in braking_events(v.accel[s:e], v.speed[s:e]):
            f_s, f_e = int(v.frame[s + k_s]), int(v.frame[s + k_e])
            lead_rows = v.rows(lead, f_s, f_e)
            if lead_rows is None or v.changes_lane(lead_rows):
                continue  # a gap in its track, or the lead changes lane while braking
            i_s = int(lead_rows[0])
            ego = int(v.following[i_s])
            ego_rows = v.rows(ego, f_s, f_e)
            if ego_rows is None:
                continue  # nobody follows, or the ego is not there all the time
            if np.any(v.preceding[ego_rows] != lead) or v.changes_lane(ego_rows):
                continue  # the ego changes lane, or another vehicle comes between
            speed = v.speed[lead_rows]
            duration_s = (f_e - f_s) / v.frame_rate
            rows.append({
                "ego_speed": float(v.speed[ego_rows[0]]),
                "gap": v.bumper_gap(int(ego_rows[0]), i_s),
                "deceleration": float(speed[0] - speed[-1]) / duration_s,
                "speed_drop": float(speed[0] - speed.min()),
                "recording_id": v.recording_id,
                "vehicle_id": lead,
                "ego_id": ego,
                "frame": f_s,
                "frame_end": f_e,
                "driving_direction": int(v.direction[i_s]),
                "lead_class": v.classes[lead],
                "lead_speed": float(speed[0]),
                **(profile_columns(speed, int(K)) if K else {}),
            })  # fmt: skip
    columns = [*scenario.param_names, *PROVENANCE, *(PROFILE_PROVENANCE if K else ())]
    return keep_valid(pd.DataFrame(rows, columns=columns), scenario.name)
