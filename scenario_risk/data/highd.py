"""highD recordings: reading the three CSV files of each recording and extracting cut-ins (data.md's rule).

Rule: a vehicle with exactly one lane change; t3 = the frame its laneId changes; t1 = the last frame before t3
with its centre within 0.375 m of its original lane centre; t5 = the first frame from t3 on within 0.375 m of the
new lane centre; the ego is its `followingId` at t3 and must keep the new lane through t1..t5. Parameters:
ego_speed = |ego xVelocity| at t1; cutin_speed = mean |xVelocity| of the cut-in vehicle over t1..t5;
lateral_speed = |y(t5) - y(t1)| / (t5 - t1) of its centre; distance = bumper gap at t1 (rear of the cut-in vehicle
minus front of the ego along the driving direction). Boxes: x, y are the upper-left corner, width is the length
along x, height the width along y; drivingDirection 1 drives towards -x, 2 towards +x.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from envs.params import PARAM_NAMES
from scenario_risk.errors import InputError

LANE_CENTRE_TOLERANCE_M = 0.375
"""|centre - lane centre| [m] under which a vehicle counts as on its lane centre (start and end of a manoeuvre)."""

TRACK_COLUMNS = ("frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity", "followingId", "laneId")
META_COLUMNS = ("id", "width", "height", "class", "drivingDirection")
RECORDING_COLUMNS = ("id", "frameRate", "upperLaneMarkings", "lowerLaneMarkings")
NEIGHBOUR_COLUMNS = ("precedingId", "followingId", "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
                     "rightPrecedingId", "rightAlongsideId", "rightFollowingId")  # fmt: skip

_TRACKS_RE = re.compile(r"^(\d+)_tracks\.csv$")


@dataclass(frozen=True)
class Recording:
    """One highD recording: frame rate [Hz], lane markings [m] (y, image axes), tracks and tracksMeta tables."""

    recording_id: int
    frame_rate: float
    upper_markings: np.ndarray
    lower_markings: np.ndarray
    tracks: pd.DataFrame
    meta: pd.DataFrame


def _read_csv(path: Path, required: tuple[str, ...]) -> pd.DataFrame:
    if not path.is_file():
        raise InputError(f"{path}: missing highD file")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file")
    try:
        df = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read as CSV: {str(exc).splitlines()[0]}") from None
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in required if c not in df.columns]
    if missing:
        raise InputError(f"{path}: missing column {', '.join(missing)}")
    if len(df) == 0:
        raise InputError(f"{path}: no data rows (only a header)")
    return df


def _check_numeric(path: Path, df: pd.DataFrame, columns: tuple[str, ...]) -> None:
    for c in columns:
        values = pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=np.float64)
        bad = ~np.isfinite(values)
        if bad.any():
            r = int(np.flatnonzero(bad)[0])
            raise InputError(f"{path}: row {r + 1}, column {c}: {df[c].iloc[r]!r} is not a finite number")
        df[c] = values


def _markings(path: Path, text) -> np.ndarray:
    try:
        values = np.array([float(v) for v in str(text).split(";") if v.strip()])
    except ValueError:
        raise InputError(f"{path}: row 1, lane markings {text!r}: expected ';'-separated numbers") from None
    if len(values) and not np.all(np.diff(values) > 0):
        raise InputError(f"{path}: row 1, lane markings {text!r}: must increase")
    return values


def read_recording(folder: str | os.PathLike, recording_id: int) -> Recording:
    """Read and check recording `recording_id` (files XX_recordingMeta.csv, XX_tracksMeta.csv, XX_tracks.csv)."""
    folder = Path(folder)
    stem = f"{recording_id:02d}"
    rec_path = folder / f"{stem}_recordingMeta.csv"
    meta_path = folder / f"{stem}_tracksMeta.csv"
    tracks_path = folder / f"{stem}_tracks.csv"
    rec = _read_csv(rec_path, RECORDING_COLUMNS)
    meta = _read_csv(meta_path, META_COLUMNS)
    tracks = _read_csv(tracks_path, TRACK_COLUMNS)
    _check_numeric(rec_path, rec, ("frameRate",))
    frame_rate = float(rec["frameRate"].iloc[0])
    if not frame_rate > 0:
        raise InputError(f"{rec_path}: row 1, column frameRate: must be > 0, got {frame_rate}")
    _check_numeric(meta_path, meta, ("id", "width", "height", "drivingDirection"))
    present = [c for c in NEIGHBOUR_COLUMNS if c in tracks.columns]
    _check_numeric(tracks_path, tracks, tuple(dict.fromkeys(TRACK_COLUMNS + tuple(present))))

    bad_dir = ~meta["drivingDirection"].isin([1, 2]).to_numpy()
    if bad_dir.any():
        r = int(np.flatnonzero(bad_dir)[0])
        raise InputError(f"{meta_path}: row {r + 1}, column drivingDirection: must be 1 or 2")
    dup = meta["id"].duplicated().to_numpy()
    if dup.any():
        r = int(np.flatnonzero(dup)[0])
        raise InputError(f"{meta_path}: row {r + 1}, column id: vehicle {int(meta['id'].iloc[r])} listed twice")
    known = set(meta["id"].astype(np.int64))
    ids = tracks["id"].astype(np.int64).to_numpy()
    unknown = ~np.isin(ids, list(known))
    if unknown.any():
        r = int(np.flatnonzero(unknown)[0])
        raise InputError(
            f"{tracks_path}: row {r + 1}, column id: vehicle {ids[r]} is not in {meta_path.name}"
        )
    for c in present:
        ref = tracks[c].astype(np.int64).to_numpy()
        dangling = (ref != 0) & ~np.isin(ref, list(known))
        if dangling.any():
            r = int(np.flatnonzero(dangling)[0])
            raise InputError(f"{tracks_path}: row {r + 1}, column {c}: vehicle {ref[r]} is not in {meta_path.name}")
    without_track = sorted(known - set(ids.tolist()))
    if without_track:
        r = int(np.flatnonzero(meta["id"].to_numpy() == without_track[0])[0])
        raise InputError(f"{meta_path}: row {r + 1}, column id: vehicle {without_track[0]} has no track rows")
    key = tracks[["id", "frame"]].duplicated().to_numpy()
    if key.any():
        r = int(np.flatnonzero(key)[0])
        raise InputError(f"{tracks_path}: row {r + 1}, column frame: vehicle {ids[r]} has this frame twice")
    tracks = tracks.sort_values(["id", "frame"], kind="stable").reset_index(drop=True)
    return Recording(
        recording_id=recording_id,
        frame_rate=frame_rate,
        upper_markings=_markings(rec_path, rec["upperLaneMarkings"].iloc[0]),
        lower_markings=_markings(rec_path, rec["lowerLaneMarkings"].iloc[0]),
        tracks=tracks,
        meta=meta.set_index(meta["id"].astype(np.int64)),
    )


def recording_ids(folder: str | os.PathLike) -> list[int]:
    """Ids of the recordings in a highD data folder (from the XX_tracks.csv names), sorted."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: no such folder")
    ids = sorted(int(m.group(1)) for p in folder.iterdir() if (m := _TRACKS_RE.match(p.name)))
    if not ids:
        raise InputError(f"{folder}: no highD recording (no XX_tracks.csv file)")
    return ids


def _lane_centre(markings: np.ndarray, y: float) -> float:
    """Centre [m] of the marked lane containing y, NaN outside the marked lanes."""
    k = int(np.searchsorted(markings, y))
    if k == 0 or k == len(markings):
        return float("nan")
    return 0.5 * (markings[k - 1] + markings[k])


def extract_cutins(rec: Recording) -> pd.DataFrame:
    """Cut-ins of one recording (data.md's rule): the four parameters plus ids and frames, one row per cut-in."""
    t = rec.tracks
    ids = t["id"].to_numpy(np.int64)
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    ends = np.r_[starts[1:], len(ids)]
    span = {int(ids[s]): (s, e) for s, e in zip(starts, ends)}
    frame = t["frame"].to_numpy(np.int64)
    lane = t["laneId"].to_numpy(np.int64)
    xc = (t["x"] + 0.5 * t["width"]).to_numpy()
    yc = (t["y"] + 0.5 * t["height"]).to_numpy()
    vx = np.abs(t["xVelocity"].to_numpy())
    follower = t["followingId"].to_numpy(np.int64)
    length = t["width"].to_numpy()
    rows = []
    for vid, (s, e) in span.items():
        changes = np.flatnonzero(lane[s + 1 : e] != lane[s : e - 1])
        if len(changes) != 1:
            continue  # no lane change, or more than one: not a cut-in by the rule
        k3 = s + 1 + int(changes[0])
        direction = int(rec.meta.at[vid, "drivingDirection"])
        markings = rec.upper_markings if direction == 1 else rec.lower_markings
        old_centre = _lane_centre(markings, yc[k3 - 1])
        new_centre = _lane_centre(markings, yc[k3])
        if not (np.isfinite(old_centre) and np.isfinite(new_centre)):
            continue
        before = np.flatnonzero(np.abs(yc[s:k3] - old_centre) <= LANE_CENTRE_TOLERANCE_M)
        after = np.flatnonzero(np.abs(yc[k3:e] - new_centre) <= LANE_CENTRE_TOLERANCE_M)
        if not len(before) or not len(after):
            continue  # the manoeuvre starts before or ends after the track
        k1, k5 = s + int(before[-1]), k3 + int(after[0])
        ego = int(follower[k3])
        if ego == 0 or ego not in span:
            continue  # nobody follows in the new lane: no ego
        es, ee = span[ego]
        f1, f5 = frame[k1], frame[k5]
        in_window = np.flatnonzero((frame[es:ee] >= f1) & (frame[es:ee] <= f5)) + es
        if len(in_window) != f5 - f1 + 1 or np.any(lane[in_window] != lane[k3]):
            continue  # the ego is not there all the time, or it leaves its lane
        j1 = in_window[0]
        sign = 1.0 if direction == 2 else -1.0
        gap = sign * (xc[k1] - xc[j1]) - 0.5 * (length[k1] + length[j1])
        duration = (f5 - f1) / rec.frame_rate
        if gap <= 0 or duration <= 0:
            continue  # the cut-in vehicle is not ahead of the ego at t1
        rows.append({
            "ego_speed": vx[j1],
            "cutin_speed": float(vx[k1 : k5 + 1].mean()),
            "lateral_speed": abs(yc[k5] - yc[k1]) / duration,
            "distance": gap,
            "recording_id": rec.recording_id,
            "vehicle_id": vid,
            "ego_id": ego,
            "frame": int(f1),
            "frame_t3": int(frame[k3]),
            "frame_t5": int(f5),
            "driving_direction": direction,
            "cutin_class": str(rec.meta.at[vid, "class"]),
        })  # fmt: skip
    columns = [*PARAM_NAMES, "recording_id", "vehicle_id", "ego_id", "frame", "frame_t3", "frame_t5",
               "driving_direction", "cutin_class"]  # fmt: skip
    return pd.DataFrame(rows, columns=columns)


def extract_highd(folder: str | os.PathLike, progress: bool = False) -> pd.DataFrame:
    """Cut-ins of every recording in a highD `data/` folder, as one parameter table (PARAM_NAMES + ids).

    progress: a bar over the recordings on stderr, shown only when stderr is a terminal (tqdm's disable=None).
    """
    from tqdm.auto import tqdm

    ids = recording_ids(folder)
    bar = tqdm(ids, desc="highD recordings", unit="recording", leave=False, disable=None if progress else True)
    tables = [extract_cutins(read_recording(folder, r)) for r in bar]
    out = pd.concat(tables, ignore_index=True)
    return out.astype({"recording_id": np.int64, "vehicle_id": np.int64, "ego_id": np.int64, "frame": np.int64,
                       "frame_t3": np.int64, "frame_t5": np.int64, "driving_direction": np.int64})  # fmt: skip
