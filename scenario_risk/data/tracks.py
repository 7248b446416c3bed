"""One recording's tracks as the extraction rules read them, whatever data set they come from.

A reader (scenario_risk.data.levelx) turns a highD or exiD recording into a `Tracks`: per-row arrays, rows sorted
by vehicle, then frame. The rules (scenarios/<name>/rule) read nothing else, so a rule is
the same for every data set; what differs between the data sets (image axes and lane markings in highD, curved
roads, lanelets and per-lane offsets in exiD) is settled by the reader.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from envs.scenarios import get_scenario

NO_VEHICLE = -1
"""The id in `preceding` and `following` where there is no vehicle (highD writes 0 there, exiD -1)."""


@dataclass(frozen=True)
class Tracks:
    """A recording's tracks as per-row arrays (n,), rows sorted by vehicle id, then frame.

    span: vehicle id -> (first row, end row) of its track; frame: frame number; lane_change: True on a vehicle's
    first row in a new lane (never on a track's first row); lane_offset [m]: signed lateral distance of the
    vehicle's centre from the centre of the lane it is in (NaN outside the marked lanes); lateral [m]: a lateral
    coordinate of the centre, continuous along each track (only differences within one track mean anything);
    x, y [m]: the centre in the recording's plane; heading_x, heading_y: unit vector of the driving direction;
    speed [m/s] along it; accel [m/s^2] along it (NaN where the recording has none); length [m] of the vehicle;
    preceding, following: ids of the vehicles ahead and behind in the same lane (NO_VEHICLE: none);
    direction: highD's drivingDirection (1: towards -x, 2: towards +x), 0 where the data set has none (exiD).
    classes: vehicle id -> its class ("Car", "Truck"; exiD: "car", "van", "truck", ...).
    """

    recording_id: int
    frame_rate: float
    span: dict[int, tuple[int, int]]
    frame: np.ndarray
    lane_change: np.ndarray
    lane_offset: np.ndarray
    lateral: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading_x: np.ndarray
    heading_y: np.ndarray
    speed: np.ndarray
    accel: np.ndarray
    length: np.ndarray
    preceding: np.ndarray
    following: np.ndarray
    direction: np.ndarray
    classes: dict[int, str]

    def rows(self, vehicle_id: int, first_frame: int, last_frame: int) -> np.ndarray | None:
        """Rows of `vehicle_id` for every frame first_frame..last_frame, or None unless it has all of them."""
        if vehicle_id not in self.span:
            return None
        s, e = self.span[vehicle_id]
        k0 = s + int(np.searchsorted(self.frame[s:e], first_frame))
        n = last_frame - first_frame + 1
        if k0 + n > e or self.frame[k0] != first_frame or self.frame[k0 + n - 1] != last_frame:
            return None  # a track's frames are unique and sorted, so matching ends mean every frame between
        return np.arange(k0, k0 + n)

    def bumper_gap(self, behind: int, ahead: int) -> float:
        """Rear of row `ahead`'s vehicle minus front of row `behind`'s, along the driving direction of `behind`
        [m] (rows of one frame)."""
        along = (self.heading_x[behind] * (self.x[ahead] - self.x[behind])
                 + self.heading_y[behind] * (self.y[ahead] - self.y[behind]))  # fmt: skip
        return float(along - 0.5 * (self.length[ahead] + self.length[behind]))

    def changes_lane(self, rows: np.ndarray) -> bool:
        """Whether the vehicle of `rows` (consecutive frames of one track) changes lane between the first and the
        last of them."""
        return bool(self.lane_change[rows[1:]].any())


def keep_valid(table: pd.DataFrame, scenario: str) -> pd.DataFrame:
    """The rows whose parameters lie in the scenario's valid set (the others are no events of it)."""
    spec = get_scenario(scenario)
    if table.empty:
        return table
    return table[spec.is_valid(table[list(spec.param_names)].to_numpy(np.float64))].reset_index(drop=True)
