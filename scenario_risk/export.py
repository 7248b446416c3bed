"""Critical cut-ins out to other simulators: OpenSCENARIO 1.x files on an OpenDRIVE road (`scenario-risk export`).

From the runs table of `scenario-risk assess --out` (runs.parquet), the N most critical runs (collisions by impact
speed, then smallest min TTC: `scenario_risk.sampling.criticality_order`), or every collision, become one .xosc file
each, written with the `scenariogeneration` package, on one shared straight two-lane road `road.xodr`, with an index
table `index.csv` (case -> parameters -> outcome -> file).

What a file encodes (scenario.md's geometry): both vehicles 4.3 m x 1.9 m, their reference point the box centre;
the ego on the centre of the right lane (OpenDRIVE lane -2, world y = EGO_Y_M), at x = EGO_X_M, with speed
`ego_speed`; the cut-in vehicle on the centre of the lane to its left (lane -1, 3.5 m further left), its rear
`distance` ahead of the ego's front, with the constant speed `cutin_speed`, changing into the ego lane from t = 0
with a linear lane change (constant lateral speed `lateral_speed`) that lasts 3.5 m / `lateral_speed`; the run
stops at 35 s. What it cannot encode: the system under test. The ego has no controller in the file (the FSM, or
your ADS, is what you attach in your simulator); without one most simulators hold its initial speed.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from envs.params import PARAM_NAMES
from envs.physics import DT_S, HORIZON_STEPS, LANE_WIDTH_M, LENGTH_M, WIDTH_M
from scenario_risk import sampling
from scenario_risk.data.writing import check_output_folder as writable_folder
from scenario_risk.errors import InputError

FORMATS = ("openscenario",)
HEIGHT_M = 1.5  # of the boxes, for 3-D viewers only (the scenario is planar)
HORIZON_S = HORIZON_STEPS * DT_S
EGO_X_M = 50.0  # the ego's start on the road [m]: room behind it for a viewer
EGO_LANE, CUTIN_LANE = -2, -1  # OpenDRIVE lane ids: right lanes of a road driven in +s
EGO_Y_M = -1.5 * LANE_WIDTH_M  # centre of lane -2 [m]
CUTIN_Y_M = EGO_Y_M + LANE_WIDTH_M  # centre of lane -1 [m]
ROAD_FILE, INDEX_FILE = "road.xodr", "index.csv"
RUN_COLUMNS = (*PARAM_NAMES, "collision", "min_ttc", "impact_speed")


def read_runs(path: str | os.PathLike) -> pd.DataFrame:
    """The runs table of `assess --out` (runs.parquet), checked: InputError naming the file and what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file (expected runs.parquet from scenario-risk assess --out)")
    try:
        runs = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types for a file that is not Parquet
        raise InputError(f"{path}: cannot read as Parquet: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    check_runs(runs, str(path))
    return runs


def check_runs(runs: pd.DataFrame, source: str = "runs") -> None:
    """InputError unless runs has the cut-in parameter and outcome columns, at least one row, finite parameters."""
    missing = [c for c in RUN_COLUMNS if c not in runs.columns]
    if missing:
        raise InputError(f"{source}: not a runs table of scenario-risk assess (missing column "
                         f"{', '.join(missing)}; found {', '.join(map(str, runs.columns[:10])) or 'none'})")
    if len(runs) == 0:
        raise InputError(f"{source}: the runs table has no rows")
    X = runs[list(PARAM_NAMES)].to_numpy(dtype=float)
    if not np.isfinite(X).all():
        raise InputError(f"{source}: the runs table has non-finite parameters")


DEFAULT_TOP = 10


def critical_cases(runs: pd.DataFrame, top: int | None = None, collisions: bool = False) -> pd.DataFrame:
    """The runs to export, most critical first: the `top` (default DEFAULT_TOP) most critical, or
    (collisions=True) every collision, at most `top` of them if given.

    Order: collisions by impact speed (largest first), then the smallest min TTC (criticality_order). Returns
    the chosen rows with a `case` column 1, 2, ... and the original row number as `run`.
    """
    check_runs(runs)
    if top is None and not collisions:
        top = DEFAULT_TOP
    if top is not None and (isinstance(top, bool) or not float(top).is_integer() or top < 1):
        raise InputError(f"--top must be a whole number >= 1, got {top!r}")
    order = sampling.criticality_order(runs["collision"].to_numpy(dtype=bool), runs["min_ttc"].to_numpy(dtype=float),
                                       runs["impact_speed"].to_numpy(dtype=float))
    if collisions:
        order = order[runs["collision"].to_numpy(dtype=bool)[order]]
        if top is not None:
            order = order[: int(top)]
    else:
        order = order[: int(top)]
    cases = runs.iloc[order].copy()
    cases.insert(0, "run", order)
    cases.insert(0, "case", np.arange(1, len(order) + 1))
    return cases.reset_index(drop=True)


def road_length_m(cases: pd.DataFrame) -> float:
    """A road long enough for every case for the whole horizon [m], rounded up to 100 m."""
    speed = float(np.max(cases[["ego_speed", "cutin_speed"]].to_numpy()))
    reach = EGO_X_M + float(cases["distance"].max()) + LENGTH_M + speed * HORIZON_S + 200.0
    return float(np.ceil(reach / 100.0) * 100.0)


def road(length_m: float):
    """The OpenDRIVE road: one straight road of two 3.5 m lanes driven in +s (lanes -1 and -2), from (0, 0)."""
    from scenariogeneration import xodr

    r = xodr.create_road(xodr.Line(length_m), id=0, left_lanes=0, right_lanes=2, lane_width=LANE_WIDTH_M)
    odr = xodr.OpenDrive("cut_in_road")
    odr.add_road(r)
    odr.adjust_roads_and_lanes()
    return odr


def initial_state(ego_speed: float, cutin_speed: float, lateral_speed: float, distance: float) -> dict:
    """World positions [m], speeds [m/s] and the lane change duration [s] of one case (scenario.md's t = 0)."""
    return {
        "ego_x": EGO_X_M, "ego_y": EGO_Y_M, "ego_speed": float(ego_speed),
        "cutin_x": EGO_X_M + float(distance) + LENGTH_M, "cutin_y": CUTIN_Y_M, "cutin_speed": float(cutin_speed),
        "lane_change_s": LANE_WIDTH_M / float(lateral_speed),
    }  # fmt: skip


def scenario(case: dict, road_file: str = ROAD_FILE):
    """One cut-in as a scenariogeneration `xosc.Scenario`: case holds the four parameters (and optionally the
    outcome, which goes into the file's description)."""
    from scenariogeneration import xosc

    s = initial_state(*(case[p] for p in PARAM_NAMES))
    bbox = xosc.BoundingBox(WIDTH_M, LENGTH_M, HEIGHT_M, 0.0, 0.0, HEIGHT_M / 2)  # reference point: box centre
    axle_f = xosc.Axle(0.5, 0.65, 1.6, 1.3, 0.33)
    axle_r = xosc.Axle(0.0, 0.65, 1.6, -1.3, 0.33)
    entities = xosc.Entities()
    for name in ("Ego", "CutIn"):
        vehicle = xosc.Vehicle(f"{name}_car", xosc.VehicleCategory.car, bbox, axle_f, axle_r, 70.0, 10.0, 10.0)
        entities.add_scenario_object(name, vehicle)

    init = xosc.Init()
    step = xosc.TransitionDynamics(xosc.DynamicsShapes.step, xosc.DynamicsDimension.time, 0.0)
    init.add_init_action("Ego", xosc.TeleportAction(xosc.WorldPosition(s["ego_x"], s["ego_y"], 0.0, 0.0)))
    init.add_init_action("Ego", xosc.AbsoluteSpeedAction(s["ego_speed"], step))
    init.add_init_action("CutIn", xosc.TeleportAction(xosc.WorldPosition(s["cutin_x"], s["cutin_y"], 0.0, 0.0)))
    init.add_init_action("CutIn", xosc.AbsoluteSpeedAction(s["cutin_speed"], step))

    start = xosc.ValueTrigger("cut_in_start", 0.0, xosc.ConditionEdge.none,
                              xosc.SimulationTimeCondition(0.0, xosc.Rule.greaterOrEqual))
    lane_change = xosc.AbsoluteLaneChangeAction(
        EGO_LANE, xosc.TransitionDynamics(xosc.DynamicsShapes.linear, xosc.DynamicsDimension.time, s["lane_change_s"]))
    event = xosc.Event("cut_in_lane_change", xosc.Priority.override)
    event.add_trigger(start)
    event.add_action("cut_in_constant_lateral_speed", lane_change)
    maneuver = xosc.Maneuver("cut_in_maneuver")
    maneuver.add_event(event)
    group = xosc.ManeuverGroup("cut_in_group")
    group.add_actor("CutIn")
    group.add_maneuver(maneuver)
    act = xosc.Act("cut_in_act", xosc.ValueTrigger("act_start", 0.0, xosc.ConditionEdge.none,
                                                   xosc.SimulationTimeCondition(0.0, xosc.Rule.greaterOrEqual)))
    act.add_maneuver_group(group)
    story = xosc.Story("cut_in_story")
    story.add_act(act)
    stop = xosc.ValueTrigger("horizon", 0.0, xosc.ConditionEdge.rising,
                             xosc.SimulationTimeCondition(HORIZON_S, xosc.Rule.greaterThan), "stop")
    board = xosc.StoryBoard(init, stop)
    board.add_story(story)

    params = ", ".join(f"{p} {float(case[p]):.6g}" for p in PARAM_NAMES)
    outcome = ""
    if "collision" in case:
        outcome = (f"; with the FSM: collision {'yes' if case['collision'] else 'no'}, impact speed "
                   f"{float(case.get('impact_speed', 0.0)):.3f} m/s, min TTC {float(case.get('min_ttc', np.inf)):.3f} s")
    description = (f"scenario-risk cut-in case {case.get('case', '')}: {params} (SI units){outcome}. The ego is "
                   "the system under test: attach your controller to entity Ego.")
    return xosc.Scenario(description, "scenario-risk", xosc.ParameterDeclarations(), entities, board,
                         xosc.RoadNetwork(roadfile=road_file), xosc.Catalog())


def export_openscenario(runs: pd.DataFrame, out: str | os.PathLike, top: int | None = None,
                        collisions: bool = False) -> pd.DataFrame:
    """Write the critical cases of `runs` (see `critical_cases`) to folder `out` (created; whole or not at all)
    and return the index.

    Files: case_001.xosc ... (one per case), road.xodr (shared), index.csv (case, file, the four parameters, the
    initial world positions, the lane change duration, the run's stage, outcome and weight).
    """
    out = Path(out)
    check_output_folder(out)
    cases = critical_cases(runs, top, collisions)
    if cases.empty:
        raise InputError("the runs table has no collision to export (nothing written); use --top N instead")
    width = max(3, len(str(len(cases))))
    rows = []
    # build in the nearest existing folder, so that a failure leaves nothing, not even new parent folders
    base = next(a for a in [out.absolute(), *out.absolute().parents] if a.exists())
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=base))
    try:
        road(road_length_m(cases)).write_xml(str(tmp / ROAD_FILE))
        for record in cases.to_dict("records"):
            name = f"case_{record['case']:0{width}d}.xosc"
            scenario(record).write_xml(str(tmp / name))
            state = initial_state(*(record[p] for p in PARAM_NAMES))
            row = {"case": record["case"], "file": name, "road": ROAD_FILE, **{p: record[p] for p in PARAM_NAMES},
                   **{k: v for k, v in state.items() if k not in PARAM_NAMES}}
            for extra in ("collision", "impact_speed", "min_ttc", "stage", "weight", "run"):
                if extra in record:
                    row[extra] = record[extra]
            rows.append(row)
        index = pd.DataFrame(rows)
        index.to_csv(tmp / INDEX_FILE, index=False, lineterminator="\n")
        _publish(tmp, out, [ROAD_FILE, INDEX_FILE, *index["file"]])
    finally:
        with contextlib.suppress(FileNotFoundError):
            shutil.rmtree(tmp)
    return index


def check_output_folder(out: Path) -> None:
    """InputError unless out is a folder that can be created or written into (checked before any work)."""
    writable_folder(out)
    if any(out.glob("case_*.xosc")):
        raise InputError(f"--out {out}: already holds exported cases; choose an empty or new folder")


def _publish(tmp: Path, out: Path, names: Sequence[str]) -> None:
    """Move the finished files in with ordinary permissions; a new folder is renamed into place in one step."""
    umask = os.umask(0)
    os.umask(umask)
    for name in names:
        os.chmod(tmp / name, 0o666 & ~umask)
    os.chmod(tmp, 0o777 & ~umask)
    out = out.absolute()
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        os.rename(tmp, out)
        return
    for name in names:  # the index last: its presence marks a complete set
        if name != INDEX_FILE:
            os.replace(tmp / name, out / name)
    os.replace(tmp / INDEX_FILE, out / INDEX_FILE)
