"""Cut-outs of a recording, as parameters of the cut-out scenario.

Rule (docs/data.md, the lead-braking and cut-out extraction rules; the cut-in rule's manoeuvre seen from the
vehicle behind in the lane it leaves):

1. The lead changes lane exactly once in its track; t1, t3, t5 as in the cut-in rule
   (scenario_risk.data.lane_change).
2. The ego lane is the lead's lane before t3. The ego is the lead's following vehicle at t1, the revealed vehicle
   its preceding vehicle at t1 (the vehicle ahead in the ego lane that the lane change uncovers). Both are in the
   recording for every frame t1..t5 and keep the ego lane throughout; the ego's preceding vehicle is the lead on
   every frame before t3 and the revealed vehicle at t3 (nobody came between).
3. Parameters at t1: ego_speed = the ego's speed; gap = the bumper gap from the ego's front to the lead's rear;
   lateral_speed = the lead's lateral displacement over t1..t5 divided by the duration (as the cut-in rule
   measures it); obstacle_distance = the bumper gap from the lead's front to the revealed vehicle's rear (along
   the driving direction).
4. Rows outside the scenario's valid set (every parameter > 0) are dropped, as the cut-in rule drops a gap <= 0.
   With max_revealed_speed [m/s] given, only cut-outs whose revealed vehicle is at most that fast at t1 are kept.

What the table means: the geometry at the start of the lane change. The scenario's revealed vehicle stands still
and its lead drives at the ego's speed; in the data the revealed vehicle almost always moves (in flowing traffic
at about the ego's speed) and the lead's speed differs from the ego's. Both speeds at t1 are written beside the
parameters (`revealed_speed`, `lead_speed`, with ids, the frames t1, t3, t5, the direction and the lead's class),
and `max_revealed_speed` (`--max-revealed-speed` on the command line) keeps the slow or stopped ones; by default
no cut-out is dropped for its revealed vehicle's speed.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from envs.scenarios import get_scenario
from scenario_risk.data.lane_change import single_lane_change
from scenario_risk.data.tracks import Tracks, keep_valid

SCENARIO = "cut-out"
NEEDS = frozenset({"preceding"})
"""Tracks fields the rule reads besides those every recording has (see levelx.OPTIONAL_FIELDS)."""
PROVENANCE = ("recording_id", "vehicle_id", "ego_id", "revealed_id", "frame", "frame_t3", "frame_t5",
              "driving_direction", "lead_class", "lead_speed", "revealed_speed")  # fmt: skip


def extract_cut_outs(tracks: Tracks, max_revealed_speed: float | None = None) -> pd.DataFrame:
    """Cut-outs of one recording (the module's rule): param_names, then PROVENANCE, one row each.

    max_revealed_speed [m/s]: keep only cut-outs whose revealed vehicle's speed at t1 is at most this (None:
    all)."""
    v = tracks
    rows = []
    for lead in v.span:
        manoeuvre = single_lane_change(v, lead)
        if manoeuvre is None:
            continue
        k1, k3, k5 = manoeuvre.k1, manoeuvre.k3, manoeuvre.k5
        f1, f3, f5 = int(v.frame[k1]), int(v.frame[k3]), int(v.frame[k5])
        ego, revealed = int(v.following[k1]), int(v.preceding[k1])
        ego_rows, revealed_rows = v.rows(ego, f1, f5), v.rows(revealed, f1, f5)
        if ego_rows is None or revealed_rows is None:
            continue  # nobody behind or nothing ahead in the ego lane, or one of them not there all the time
        if v.changes_lane(ego_rows) or v.changes_lane(revealed_rows):
            continue  # the ego or the revealed vehicle leaves the ego lane
        n_before = f3 - f1
        if np.any(v.preceding[ego_rows[:n_before]] != lead) or v.preceding[ego_rows[n_before]] != revealed:
            continue  # another vehicle comes between
        revealed_speed = float(v.speed[revealed_rows[0]])
        if max_revealed_speed is not None and revealed_speed > max_revealed_speed:
            continue
        duration_s = (f5 - f1) / v.frame_rate
        rows.append({
            "ego_speed": float(v.speed[ego_rows[0]]),
            "gap": v.bumper_gap(int(ego_rows[0]), k1),
            "lateral_speed": abs(v.lateral[k5] - v.lateral[k1]) / duration_s,
            "obstacle_distance": v.bumper_gap(k1, int(revealed_rows[0])),
            "recording_id": v.recording_id,
            "vehicle_id": lead,
            "ego_id": ego,
            "revealed_id": revealed,
            "frame": f1,
            "frame_t3": f3,
            "frame_t5": f5,
            "driving_direction": int(v.direction[k1]),
            "lead_class": v.classes[lead],
            "lead_speed": float(v.speed[k1]),
            "revealed_speed": revealed_speed,
        })  # fmt: skip
    columns = [*get_scenario(SCENARIO).param_names, *PROVENANCE]
    return keep_valid(pd.DataFrame(rows, columns=columns), SCENARIO)
