"""Writing recordings in the highD format from vehicle trajectories (for tests and synthetic traffic).

Input: centre trajectories in highD's image axes (x along the road, y downwards) sampled at the frame rate, and
the lane markings. Output: XX_tracks.csv, XX_tracksMeta.csv, XX_recordingMeta.csv with highD's corner convention
(x, y = upper-left corner; width = length, height = width), laneIds counted over all markings from the top (first
upper lane = 2), neighbour ids per frame (0 when absent) and the derived columns (dhw, thw, ttc, ...).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from scenario_risk.data.writing import write_table

TRACKS_HEADER = ("frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity", "xAcceleration",
                 "yAcceleration", "frontSightDistance", "backSightDistance", "dhw", "thw", "ttc",
                 "precedingXVelocity", "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId",
                 "leftFollowingId", "rightPrecedingId", "rightAlongsideId", "rightFollowingId", "laneId")  # fmt: skip


@dataclass(frozen=True)
class Trajectory:
    """One vehicle: frames (m,) counted from 1, centre x, y [m] and velocities [m/s] (m,), size [m], class."""

    vehicle_id: int
    frames: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    length: float = 4.5
    width: float = 1.9
    cls: str = "Car"


def lane_ids(y: np.ndarray, upper: np.ndarray, lower: np.ndarray) -> np.ndarray:
    """highD laneId of centre y [m]: 1 + number of markings (upper, then lower) above it."""
    markings = np.sort(np.r_[upper, lower])
    return 1 + np.searchsorted(markings, y)


def _nearest(df: pd.DataFrame, target_lane: np.ndarray, query: np.ndarray, key: np.ndarray,
             direction: str) -> np.ndarray:  # fmt: skip
    """Per row: id of the vehicle in lane target_lane, same frame, whose `key` is nearest to `query` in
    `direction` ("forward": key >= query, "backward": key <= query); 0 if none."""
    left = pd.DataFrame({"frame": df["frame"].to_numpy(), "lane": target_lane, "q": query, "row": np.arange(len(df))})
    right = pd.DataFrame({"frame": df["frame"].to_numpy(), "lane": df["laneId"].to_numpy(), "q": key,
                          "other": df["id"].to_numpy()})  # fmt: skip
    merged = pd.merge_asof(left.sort_values("q"), right.sort_values("q"), on="q", by=["frame", "lane"],
                           direction=direction)  # fmt: skip
    out = np.zeros(len(df), np.int64)
    out[merged["row"].to_numpy()] = merged["other"].fillna(0).to_numpy(np.int64)
    return out


def _neighbours(df: pd.DataFrame, lane_offset: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Preceding, alongside, following ids [0 = none] in lane laneId + lane_offset * (driver's left step).

    Preceding: nearest vehicle whose rear is ahead of our front; following: nearest whose front is behind our
    rear; alongside (adjacent lanes only): the nearest by centre whose extent overlaps ours.
    """
    along = df["along"].to_numpy()
    half = 0.5 * df["width"].to_numpy()
    lane = df["laneId"].to_numpy() + lane_offset * df["side"].to_numpy()
    preceding = _nearest(df, lane, along + half, along - half, "forward")
    following = _nearest(df, lane, along - half, along + half, "backward")
    alongside = np.zeros(len(df), np.int64)
    if lane_offset != 0:
        for direction in ("forward", "backward"):
            cand = _nearest(df, lane, along, along, direction)
            free = (alongside == 0) & (cand != 0) & (cand != preceding) & (cand != following)
            alongside[free] = cand[free]
    return preceding, alongside, following


def tracks_table(vehicles: list[Trajectory], upper: np.ndarray, lower: np.ndarray, frame_rate: float,
                 segment_length: float) -> pd.DataFrame:  # fmt: skip
    """The XX_tracks.csv table of the vehicles (rows sorted by id, then frame)."""
    parts = []
    for v in vehicles:
        direction = 1 if np.mean(v.vx) < 0 else 2
        ax = np.gradient(v.vx) * frame_rate if len(v.vx) > 1 else np.zeros(1)
        ay = np.gradient(v.vy) * frame_rate if len(v.vy) > 1 else np.zeros(1)
        sign = 1.0 if direction == 2 else -1.0
        front = v.x + sign * 0.5 * v.length
        parts.append(pd.DataFrame({
            "frame": v.frames.astype(np.int64), "id": v.vehicle_id,
            "x": v.x - 0.5 * v.length, "y": v.y - 0.5 * v.width, "width": v.length, "height": v.width,
            "xVelocity": v.vx, "yVelocity": v.vy, "xAcceleration": ax, "yAcceleration": ay,
            "frontSightDistance": segment_length - front if direction == 2 else front,
            "backSightDistance": (v.x - 0.5 * v.length) if direction == 2 else segment_length - v.x - 0.5 * v.length,
            "laneId": lane_ids(v.y, upper, lower), "along": sign * v.x,
            "side": -1 if direction == 2 else 1,  # laneId step to the driver's left
        }))  # fmt: skip
    df = pd.concat(parts, ignore_index=True)
    length = df["width"].to_numpy()
    pre, _, fol = _neighbours(df, 0)
    lp, la, lf = _neighbours(df, 1)
    rp, ra, rf = _neighbours(df, -1)
    df["precedingId"], df["followingId"] = pre, fol
    df["leftPrecedingId"], df["leftAlongsideId"], df["leftFollowingId"] = lp, la, lf
    df["rightPrecedingId"], df["rightAlongsideId"], df["rightFollowingId"] = rp, ra, rf
    # headways to the preceding vehicle of the same frame
    idx = pd.MultiIndex.from_arrays([df["frame"], df["id"]])
    lookup = pd.Series(np.arange(len(df)), index=idx)
    has = pre != 0
    j = np.zeros(len(df), np.int64)
    j[has] = lookup.reindex(pd.MultiIndex.from_arrays([df["frame"][has], pre[has]])).to_numpy()
    along = df["along"].to_numpy()
    speed = np.abs(df["xVelocity"].to_numpy())
    gap = np.where(has, along[j] - along - 0.5 * (length + length[j]), 0.0)
    closing = speed - np.where(has, speed[j], 0.0)
    df["dhw"] = gap
    df["thw"] = np.where(has & (speed > 0), gap / np.maximum(speed, 1e-9), 0.0)
    df["ttc"] = np.where(has & (closing > 0), gap / np.maximum(closing, 1e-9), 0.0)
    df["precedingXVelocity"] = np.where(has, df["xVelocity"].to_numpy()[j], 0.0)
    df = df.sort_values(["id", "frame"], kind="stable").reset_index(drop=True)
    return df[list(TRACKS_HEADER)]


def tracks_meta_table(tracks: pd.DataFrame, vehicles: list[Trajectory]) -> pd.DataFrame:
    """The XX_tracksMeta.csv table, one row per vehicle."""
    rows = []
    for v in vehicles:
        t = tracks[tracks["id"] == v.vehicle_id]
        speed = np.abs(t["xVelocity"].to_numpy())
        dhw, thw, ttc = (t[c].to_numpy() for c in ("dhw", "thw", "ttc"))
        rows.append({
            "id": v.vehicle_id, "width": v.length, "height": v.width,
            "initialFrame": int(t["frame"].min()), "finalFrame": int(t["frame"].max()), "numFrames": len(t),
            "class": v.cls, "drivingDirection": 1 if np.mean(v.vx) < 0 else 2,
            "traveledDistance": float(abs(v.x[-1] - v.x[0])),
            "minXVelocity": speed.min(), "maxXVelocity": speed.max(), "meanXVelocity": speed.mean(),
            "minDHW": dhw[dhw > 0].min() if (dhw > 0).any() else -1,
            "minTHW": thw[thw > 0].min() if (thw > 0).any() else -1,
            "minTTC": ttc[ttc > 0].min() if (ttc > 0).any() else -1,
            "numLaneChanges": int(np.count_nonzero(np.diff(t["laneId"].to_numpy()))),
        })  # fmt: skip
    return pd.DataFrame(rows)


def write_recording(folder: str | os.PathLike, recording_id: int, vehicles: list[Trajectory], upper, lower,
                    frame_rate: float = 25.0, segment_length: float = 420.0,
                    speed_limit: float = -1.0) -> Path:  # fmt: skip
    """Write the three highD files of one recording into `folder`; returns the folder."""
    folder = Path(folder)
    upper, lower = np.asarray(upper, float), np.asarray(lower, float)
    tracks = tracks_table(vehicles, upper, lower, frame_rate, segment_length)
    meta = tracks_meta_table(tracks, vehicles)
    n_frames = int(tracks["frame"].max())
    recording = pd.DataFrame([{
        "id": recording_id, "frameRate": frame_rate, "locationId": 0, "speedLimit": speed_limit,
        "month": "01.2025", "weekDay": "Monday", "startTime": "08:00", "duration": n_frames / frame_rate,
        "totalDrivenDistance": float(meta["traveledDistance"].sum()),
        "totalDrivenTime": float(meta["numFrames"].sum() / frame_rate), "numVehicles": len(meta),
        "numCars": int((meta["class"] == "Car").sum()), "numTrucks": int((meta["class"] == "Truck").sum()),
        "upperLaneMarkings": ";".join(f"{m:.2f}" for m in upper),
        "lowerLaneMarkings": ";".join(f"{m:.2f}" for m in lower),
    }])  # fmt: skip
    stem = f"{recording_id:02d}"
    write_table(recording, folder / f"{stem}_recordingMeta.csv")
    write_table(meta, folder / f"{stem}_tracksMeta.csv")
    write_table(tracks, folder / f"{stem}_tracks.csv")
    return folder
