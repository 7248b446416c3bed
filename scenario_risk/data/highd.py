"""highD recordings: reading the three CSV files of each recording and extracting cut-ins (data.md's rule).

Rule: a vehicle with exactly one lane change; t3 = the frame its laneId changes; t1 = the last frame before t3
with its centre within 0.375 m of its original lane centre; t5 = the first frame from t3 on within 0.375 m of the
new lane centre; the ego is its `followingId` at t3 and must keep the new lane through t1..t5. Parameters:
ego_speed = |ego xVelocity| at t1; cutin_speed = mean |xVelocity| of the cut-in vehicle over t1..t5;
lateral_speed = |y(t5) - y(t1)| / (t5 - t1) of its centre; distance = bumper gap at t1 (rear of the cut-in vehicle
minus front of the ego along the driving direction). Boxes: x, y are the upper-left corner, width is the length
along x, height the width along y; drivingDirection 1 drives towards -x, 2 towards +x.

The R157 scenarios have their own rules, in their own modules (docs/data.md): lead-vehicle braking in
scenario_risk.data.highd_lead_braking, cut-outs in scenario_risk.data.highd_cut_out; `extract_highd(folder,
scenario=...)` picks one.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from envs.params import PARAM_NAMES
from envs.scenarios import DEFAULT_SCENARIO, get_scenario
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


def read_recording(folder: str | os.PathLike, recording_id: int,
                   extra_columns: tuple[str, ...] = ()) -> Recording:  # fmt: skip
    """Read and check recording `recording_id` (files XX_recordingMeta.csv, XX_tracksMeta.csv, XX_tracks.csv).

    extra_columns: XX_tracks.csv columns required besides TRACK_COLUMNS (numeric and finite, like them), such as
    the lead-braking rule's xAcceleration and precedingId."""
    folder = Path(folder)
    stem = f"{recording_id:02d}"
    rec_path = folder / f"{stem}_recordingMeta.csv"
    meta_path = folder / f"{stem}_tracksMeta.csv"
    tracks_path = folder / f"{stem}_tracks.csv"
    required = tuple(dict.fromkeys(TRACK_COLUMNS + tuple(extra_columns)))
    rec = _read_csv(rec_path, RECORDING_COLUMNS)
    meta = _read_csv(meta_path, META_COLUMNS)
    tracks = _read_csv(tracks_path, required)
    _check_numeric(rec_path, rec, ("frameRate",))
    frame_rate = float(rec["frameRate"].iloc[0])
    if not frame_rate > 0:
        raise InputError(f"{rec_path}: row 1, column frameRate: must be > 0, got {frame_rate}")
    _check_numeric(meta_path, meta, ("id", "width", "height", "drivingDirection"))
    present = [c for c in NEIGHBOUR_COLUMNS if c in tracks.columns]
    _check_numeric(tracks_path, tracks, tuple(dict.fromkeys(required + tuple(present))))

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


def lane_centre(markings: np.ndarray, y: float) -> float:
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
        old_centre = lane_centre(markings, yc[k3 - 1])
        new_centre = lane_centre(markings, yc[k3])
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


EXTRA_COLUMNS: dict[str, tuple[str, ...]] = {
    "cut-in": (),
    "cut-out": ("precedingId",),
    "lead-braking": ("xAcceleration", "precedingId"),
}
"""XX_tracks.csv columns each scenario's rule needs besides TRACK_COLUMNS."""
INT_COLUMNS = ("recording_id", "vehicle_id", "ego_id", "revealed_id", "frame", "frame_t3", "frame_t5", "frame_end",
               "driving_direction")  # fmt: skip


@dataclass(frozen=True)
class TrackView:
    """A recording's tracks as per-row arrays (rows sorted by id, then frame) for the event rules.

    span: vehicle id -> (first row, end row) of its track; frame; lane (laneId); xc, yc: box centre [m];
    speed: |xVelocity| [m/s]; accel: xAcceleration along the driving direction [m/s^2] (NaN where the table has
    none); length [m] along x; preceding, following: highD neighbour ids (0 = none); sign: +1 for
    drivingDirection 2 (towards +x), -1 for 1; direction: drivingDirection.
    """

    span: dict[int, tuple[int, int]]
    frame: np.ndarray
    lane: np.ndarray
    xc: np.ndarray
    yc: np.ndarray
    speed: np.ndarray
    accel: np.ndarray
    length: np.ndarray
    preceding: np.ndarray
    following: np.ndarray
    sign: np.ndarray
    direction: np.ndarray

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
        """Rear of row `ahead`'s vehicle minus front of row `behind`'s, along the driving direction [m]."""
        return float(self.sign[behind] * (self.xc[ahead] - self.xc[behind])
                     - 0.5 * (self.length[ahead] + self.length[behind]))  # fmt: skip


def track_view(rec: Recording) -> TrackView:
    """The per-row arrays of a recording (see TrackView)."""
    t = rec.tracks
    ids = t["id"].to_numpy(np.int64)
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    ends = np.r_[starts[1:], len(ids)]
    direction = rec.meta.loc[ids, "drivingDirection"].to_numpy(np.int64)
    sign = np.where(direction == 2, 1.0, -1.0)
    zeros = np.zeros(len(t), np.int64)
    return TrackView(
        span={int(ids[s]): (int(s), int(e)) for s, e in zip(starts, ends)},
        frame=t["frame"].to_numpy(np.int64),
        lane=t["laneId"].to_numpy(np.int64),
        xc=(t["x"] + 0.5 * t["width"]).to_numpy(),
        yc=(t["y"] + 0.5 * t["height"]).to_numpy(),
        speed=np.abs(t["xVelocity"].to_numpy()),
        accel=sign * t["xAcceleration"].to_numpy() if "xAcceleration" in t else np.full(len(t), np.nan),
        length=t["width"].to_numpy(),
        preceding=t["precedingId"].to_numpy(np.int64) if "precedingId" in t else zeros,
        following=t["followingId"].to_numpy(np.int64),
        sign=sign,
        direction=direction,
    )


def require_columns(rec: Recording, scenario: str) -> None:
    """InputError unless the recording's tracks have the columns the scenario's rule needs."""
    missing = [c for c in EXTRA_COLUMNS[scenario] if c not in rec.tracks.columns]
    if missing:
        raise InputError(f"recording {rec.recording_id:02d}: {rec.recording_id:02d}_tracks.csv lacks column "
                         f"{', '.join(missing)}, which the {scenario} rule needs")  # fmt: skip


def keep_valid(table: pd.DataFrame, scenario: str) -> pd.DataFrame:
    """The rows whose parameters lie in the scenario's valid set (the others are no events of it; the cut-in
    rule likewise drops a gap <= 0)."""
    spec = get_scenario(scenario)
    if table.empty:
        return table
    return table[spec.is_valid(table[list(spec.param_names)].to_numpy(np.float64))].reset_index(drop=True)


def check_scenario(scenario: str) -> None:
    """ValueError unless `scenario` is a registered scenario with a highD extraction rule."""
    get_scenario(scenario)  # an unknown name: the registry's message, naming the known ones
    if scenario not in EXTRA_COLUMNS:
        raise InputError(f"no highD extraction rule for the {scenario} scenario (rules: {', '.join(EXTRA_COLUMNS)})")


def extract_events(rec: Recording, scenario: str = DEFAULT_SCENARIO,
                   max_revealed_speed: float | None = None) -> pd.DataFrame:  # fmt: skip
    """The events of one recording by the scenario's rule: its param_names, then provenance columns."""
    check_scenario(scenario)
    if scenario == "cut-in":
        return extract_cutins(rec)
    require_columns(rec, scenario)
    if scenario == "lead-braking":
        from scenario_risk.data.highd_lead_braking import extract_lead_braking

        return extract_lead_braking(rec)
    from scenario_risk.data.highd_cut_out import extract_cut_outs

    return extract_cut_outs(rec, max_revealed_speed=max_revealed_speed)


def check_max_revealed_speed(scenario: str, max_revealed_speed: float | None) -> None:
    """ValueError unless max_revealed_speed is None or a finite number >= 0 given with the cut-out."""
    if max_revealed_speed is None:
        return
    if scenario != "cut-out":
        raise InputError(f"max_revealed_speed applies to the cut-out only, not to the {scenario}")
    if not (isinstance(max_revealed_speed, (int, float)) and np.isfinite(max_revealed_speed)
            and max_revealed_speed >= 0):  # fmt: skip
        raise InputError(f"max_revealed_speed must be a finite number >= 0 [m/s], got {max_revealed_speed!r}")


def extract_highd(folder: str | os.PathLike, progress: bool = False, scenario: str = DEFAULT_SCENARIO,
                  max_revealed_speed: float | None = None) -> pd.DataFrame:  # fmt: skip
    """Events of every recording in a highD `data/` folder, as one parameter table: the scenario's param_names
    (envs.scenarios.get_scenario(scenario).param_names, SI units), then ids, frames and other provenance.

    scenario: "cut-in" (data.md's rule, the default), "lead-braking" or "cut-out" (the rules of their modules).
    max_revealed_speed [m/s]: cut-out only; keep the cut-outs whose revealed vehicle is at most this fast.
    progress: a bar over the recordings on stderr, shown only when stderr is a terminal (tqdm's disable=None).
    Unknown scenario, or an option that does not fit it: ValueError (InputError) before any file is read.
    """
    from tqdm.auto import tqdm

    check_scenario(scenario)
    check_max_revealed_speed(scenario, max_revealed_speed)
    ids = recording_ids(folder)
    bar = tqdm(ids, desc="highD recordings", unit="recording", leave=False, disable=None if progress else True)
    tables = [extract_events(read_recording(folder, r, EXTRA_COLUMNS[scenario]), scenario, max_revealed_speed)
              for r in bar]  # fmt: skip
    out = pd.concat(tables, ignore_index=True)
    return out.astype({c: np.int64 for c in INT_COLUMNS if c in out.columns})
