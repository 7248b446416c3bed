"""Cut-ins of a recording, as parameters of the cut-in scenario (docs/data.md, the cut-in extraction rule).

1. The cut-in vehicle changes lane exactly once; t1, t3, t5 as in scenario_risk.data.lane_change.
2. The ego is the vehicle following it in the new lane at t3; it is in the recording for every frame t1..t5 and
   keeps its lane.
3. Parameters: ego_speed = the ego's speed at t1; cutin_speed = the cut-in vehicle's mean speed over t1..t5;
   lateral_speed = its lateral displacement over t1..t5 divided by the duration; distance = the bumper gap at t1
   (rear of the cut-in vehicle minus front of the ego, along the ego's driving direction). A gap <= 0 (the
   cut-in vehicle not ahead of the ego at t1) is no cut-in.
"""

from __future__ import annotations

import pandas as pd

from envs.params import PARAM_NAMES
from scenario_risk.data.lane_change import single_lane_change
from scenario_risk.data.tracks import Tracks

NEEDS: frozenset[str] = frozenset()
"""Tracks fields the rule reads besides those every recording has (see levelx.OPTIONAL_FIELDS)."""
PROVENANCE = ("recording_id", "vehicle_id", "ego_id", "frame", "frame_t3", "frame_t5", "driving_direction",
              "cutin_class")  # fmt: skip


def extract_cut_ins(tracks: Tracks) -> pd.DataFrame:
    """Cut-ins of one recording (the module's rule): the four parameters, then PROVENANCE, one row each."""
    rows = []
    for vid in tracks.span:
        manoeuvre = single_lane_change(tracks, vid)
        if manoeuvre is None:
            continue
        k1, k3, k5 = manoeuvre.k1, manoeuvre.k3, manoeuvre.k5
        f1, f5 = int(tracks.frame[k1]), int(tracks.frame[k5])
        ego = int(tracks.following[k3])
        ego_rows = tracks.rows(ego, f1, f5)
        if ego_rows is None or tracks.changes_lane(ego_rows):
            continue  # nobody follows in the new lane, the ego is not there all the time, or it leaves its lane
        j1 = int(ego_rows[0])
        gap = tracks.bumper_gap(j1, k1)
        duration_s = (f5 - f1) / tracks.frame_rate
        if gap <= 0 or duration_s <= 0:
            continue  # the cut-in vehicle is not ahead of the ego at t1
        rows.append({
            "ego_speed": tracks.speed[j1],
            "cutin_speed": float(tracks.speed[k1 : k5 + 1].mean()),
            "lateral_speed": abs(tracks.lateral[k5] - tracks.lateral[k1]) / duration_s,
            "distance": gap,
            "recording_id": tracks.recording_id,
            "vehicle_id": vid,
            "ego_id": ego,
            "frame": f1,
            "frame_t3": int(tracks.frame[k3]),
            "frame_t5": f5,
            "driving_direction": int(tracks.direction[k1]),
            "cutin_class": tracks.classes[vid],
        })  # fmt: skip
    return pd.DataFrame(rows, columns=[*PARAM_NAMES, *PROVENANCE])
