"""Critical runs out to other simulators: OpenSCENARIO 1.x files on an OpenDRIVE road (`scenario-risk export`).

From the runs table of `scenario-risk assess --out` (runs.parquet) of the cut-in, the lead-braking or the cut-out,
the N most critical runs (collisions by impact speed, then smallest min TTC: `scenario_risk.sampling
.criticality_order`), or every collision, become one .xosc file each, written with the `scenariogeneration`
package, on one shared straight two-lane road `road.xodr`, with an index table `index.csv` (case -> parameters ->
outcome -> file). The scenario is told by the table's parameter columns (envs.scenarios).

What a file encodes (the scenario modules' geometry, scenario.md for the cut-in): every vehicle 4.3 m x 1.9 m, its
reference point the box centre; the ego on the centre of the left lane (OpenDRIVE lane -1, world y = EGO_Y_M),
at x = EGO_X_M, with its initial speed; the adjacent lane is the one on its right (lane -2, 3.5 m further right),
as in the envs and their pictures (scenario_risk.openscenario). All scripted motion starts at t = 0 and the run
stops at 35 s.

Each scenario's encoding is its data folder's writer (scenario_risk/data/scenarios/<name>/openscenario.py, its
ScenarioData's `openscenario`): the cut-in's linear lane change into the ego lane, lead braking's constant
deceleration to the lead's target speed, the cut-out's lane change of the lead away from a stationary vehicle. A
scenario without a writer (cut-in-jrc, whose lateral speed ramps up before the nominal start, the braking-profile
family) is not exported.

What it cannot encode: the system under test. The ego has no controller in the file (the FSM, or your ADS, is
what you attach in your simulator); without one most simulators hold its initial speed.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from envs.physics import DT_S, HORIZON_STEPS, LANE_WIDTH_M, LENGTH_M, WIDTH_M
from envs.scenarios import get_scenario
from scenario_risk import sampling
from scenario_risk.data.scenarios.cut_in.openscenario import CUTIN_LANE, CUTIN_Y_M, initial_state  # noqa: F401
from scenario_risk.data.spec import SCENARIO_DATA
from scenario_risk.data.writing import check_output_folder as writable_folder
from scenario_risk.errors import InputError
from scenario_risk.openscenario import (ADJACENT_LANE, ADJACENT_Y_M, EGO_LANE, EGO_X_M, EGO_Y_M,  # noqa: F401
                                        Writer, at_t0)

FORMATS = ("openscenario",)
HEIGHT_M = 1.5  # of the boxes, for 3-D viewers only (the scenario is planar)
HORIZON_S = HORIZON_STEPS * DT_S
ROAD_FILE, INDEX_FILE, SUMMARY_FILE = "road.xodr", "index.csv", "summary.json"
OUTCOMES = ("collision", "min_ttc", "impact_speed")
RUN_COLUMNS = (*get_scenario("cut-in").param_names, *OUTCOMES)  # a cut-in runs table's


def _param_names(scenario: str) -> tuple[str, ...]:
    return get_scenario(scenario).param_names


def read_runs(path: str | os.PathLike) -> pd.DataFrame:
    """The runs table of `assess --out` (runs.parquet), checked: InputError naming the file and what is wrong."""
    return read_assessment(path)[0]


def read_assessment(path: str | os.PathLike) -> tuple[pd.DataFrame, str, str]:
    """(runs, scenario, system under test in words) of `assess --out`'s runs.parquet, checked (InputError naming
    the file and what is wrong, or the scenario export does not write).

    The summary.json beside it, where there is one, names the scenario (the cut-in-jrc has the cut-in's columns),
    the system and a fixed lateral speed (`assess --lateral-speed V`: the column is added, V for every run)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file (expected runs.parquet from scenario-risk assess --out)")
    try:
        runs = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types for a file that is not Parquet
        raise InputError(f"{path}: cannot read as Parquet: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    summary = _summary_beside(path)
    told = summary.get("scenario")
    fixed = summary.get("lateral_speed")
    told_data = SCENARIO_DATA.get(told) if isinstance(told, str) else None
    if (told_data is not None and told_data.fixed_lateral_speed and isinstance(fixed, (int, float))
            and "lateral_speed" not in runs.columns and "distance" in runs.columns):
        runs.insert(list(runs.columns).index("distance"), "lateral_speed", float(fixed))
    # the summary's word where it names a scenario (the columns cannot tell the cut-in-jrc's from the cut-in's, nor a
    # braking-profile table from lead braking's, whose columns it holds), else the columns'
    scenario = runs_scenario(runs, str(path), told if told_data is not None else None)
    return runs, scenario, system_name(summary)


def _summary_beside(runs_path: Path) -> dict:
    """The summary.json that `assess --out` wrote beside runs.parquet; {} where there is none or it is unreadable."""
    try:
        summary = json.loads(runs_path.with_name(SUMMARY_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return summary if isinstance(summary, dict) else {}


def runs_scenario(runs: pd.DataFrame, source: str = "runs", scenario: str | None = None) -> str:
    """The scenario whose runs table `runs` is (its parameter columns; `scenario` when told), checked.

    InputError unless runs has that scenario's parameter and outcome columns, at least one row and finite
    parameters, and the scenario is one export writes (SCENARIOS)."""
    if scenario is not None and scenario not in SCENARIOS:
        raise InputError(f"export writes OpenSCENARIO for the {', '.join(SCENARIOS)} scenarios; this runs table is "
                         f"of scenario {scenario!r}")
    candidates = SCENARIOS if scenario is None else (scenario,)
    found = next((s for s in candidates if all(c in runs.columns for c in _param_names(s))), None)
    if found is None:
        expected = "; ".join(f"{s}: {', '.join(_param_names(s))}" for s in candidates)
        raise InputError(f"{source}: not a runs table of scenario-risk assess (no scenario's parameter columns: "
                         f"{expected}; found {', '.join(map(str, runs.columns[:12])) or 'none'})")
    missing = [c for c in OUTCOMES if c not in runs.columns]
    if missing:
        raise InputError(f"{source}: not a runs table of scenario-risk assess (missing column {', '.join(missing)}; "
                         f"found {', '.join(map(str, runs.columns[:12])) or 'none'})")
    if len(runs) == 0:
        raise InputError(f"{source}: the runs table has no rows")
    if not np.isfinite(runs[list(_param_names(found))].to_numpy(dtype=float)).all():
        raise InputError(f"{source}: the runs table has non-finite parameters")
    return found


def check_runs(runs: pd.DataFrame, source: str = "runs") -> None:
    """InputError unless runs is a runs table of a scenario export writes (see runs_scenario)."""
    runs_scenario(runs, source)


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


def road_length_m(cases: pd.DataFrame, scenario: str = "cut-in") -> float:
    """A road long enough for every case for the whole horizon [m], rounded up to 100 m."""
    reach = 0.0
    for record in cases.to_dict("records"):
        state = initial_states(scenario, record)
        start = max(v for k, v in state.items() if k.endswith("_x"))
        speed = max(v for k, v in state.items() if k.endswith("_speed"))
        reach = max(reach, start + LENGTH_M + speed * HORIZON_S + 200.0)
    return float(np.ceil(reach / 100.0) * 100.0)


def road(length_m: float):
    """The OpenDRIVE road: one straight road of two 3.5 m lanes driven in +s (lanes -1 and -2), from (0, 0)."""
    from scenariogeneration import xodr

    r = xodr.create_road(xodr.Line(length_m), id=0, left_lanes=0, right_lanes=2, lane_width=LANE_WIDTH_M)
    odr = xodr.OpenDrive("scenario_risk_road")
    odr.add_road(r)
    odr.adjust_roads_and_lanes()
    return odr


def initial_states(scenario: str, case: dict) -> dict:
    """World positions [m] and speeds [m/s] of every vehicle at t = 0 and the scripted motion's numbers (lane
    change duration [s], target speed [m/s], deceleration [m/s^2]) of one case of `scenario` (its parameters)."""
    return WRITERS[scenario].initial_states(case)


def _motion(scenario: str, s: dict) -> list:
    """The maneuver groups of a scenario's scripted vehicles."""
    return WRITERS[scenario].motion(s)


WRITERS: dict[str, Writer] = {name: d.openscenario for name, d in SCENARIO_DATA.items() if d.openscenario is not None}
"""The scenarios export writes: those whose ScenarioData has an OpenSCENARIO writer (its data folder's
openscenario.py)."""
SCENARIOS = tuple(WRITERS)
ACTORS = {name: w.actors for name, w in WRITERS.items()}
"""The entities beside the Ego in each scenario's files."""


def scenario(case: dict, road_file: str = ROAD_FILE, of: str = "cut-in", system: str = "the FSM"):
    """One case of scenario `of` as a scenariogeneration `xosc.Scenario`: case holds the scenario's parameters
    (and optionally the outcome with `system`, which go into the file's description)."""
    from scenariogeneration import xosc

    names = _param_names(of)
    s = initial_states(of, case)
    bbox = xosc.BoundingBox(WIDTH_M, LENGTH_M, HEIGHT_M, 0.0, 0.0, HEIGHT_M / 2)  # reference point: box centre
    axle_f = xosc.Axle(0.5, 0.65, 1.6, 1.3, 0.33)
    axle_r = xosc.Axle(0.0, 0.65, 1.6, -1.3, 0.33)
    entities = xosc.Entities()
    init = xosc.Init()
    step = xosc.TransitionDynamics(xosc.DynamicsShapes.step, xosc.DynamicsDimension.time, 0.0)
    for name in ("Ego", *ACTORS[of]):
        vehicle = xosc.Vehicle(f"{name}_car", xosc.VehicleCategory.car, bbox, axle_f, axle_r, 70.0, 10.0, 10.0)
        entities.add_scenario_object(name, vehicle)
        key = name.lower()
        init.add_init_action(name, xosc.TeleportAction(xosc.WorldPosition(s[f"{key}_x"], s[f"{key}_y"], 0.0, 0.0)))
        init.add_init_action(name, xosc.AbsoluteSpeedAction(s[f"{key}_speed"], step))

    tag = of.replace("-", "_")
    act = xosc.Act(f"{tag}_act", at_t0("act_start"))
    for group in _motion(of, s):
        act.add_maneuver_group(group)
    story = xosc.Story(f"{tag}_story")
    story.add_act(act)
    stop = xosc.ValueTrigger("horizon", 0.0, xosc.ConditionEdge.rising,
                             xosc.SimulationTimeCondition(HORIZON_S, xosc.Rule.greaterThan), "stop")
    board = xosc.StoryBoard(init, stop)
    board.add_story(story)

    params = ", ".join(f"{p} {float(case[p]):.6g}" for p in names)
    outcome = ""
    if "collision" in case:
        outcome = (f"; with {system}: collision {'yes' if case['collision'] else 'no'}, impact speed "
                   f"{float(case.get('impact_speed', 0.0)):.3f} m/s, min TTC {float(case.get('min_ttc', np.inf)):.3f} s")
    description = (f"scenario-risk {of} case {case.get('case', '')}: {params} (SI units){outcome}. The ego is "
                   "the system under test: attach your controller to entity Ego.")
    return xosc.Scenario(description, "scenario-risk", xosc.ParameterDeclarations(), entities, board,
                         xosc.RoadNetwork(roadfile=road_file), xosc.Catalog())


_xosc_scenario = scenario  # export_openscenario's argument `scenario` is the scenario's name


def system_name(summary: dict) -> str:
    """The system under test of an assessment summary in words: 'the FSM', 'the rss driver', 'the policy m:A'."""
    policy, driver = summary.get("policy"), summary.get("driver")
    if not isinstance(policy, str) or policy in ("", "fsm"):
        return "the FSM" if driver in (None, "fsm") else f"the {driver} driver"
    return f"the {policy} driver" if driver == policy else f"the policy {policy}"


def export_openscenario(runs: pd.DataFrame, out: str | os.PathLike, top: int | None = None,
                        collisions: bool = False, scenario: str | None = None,
                        system: str = "the FSM") -> pd.DataFrame:
    """Write the critical cases of `runs` (see `critical_cases`) to folder `out` (created; whole or not at all)
    and return the index.

    scenario: whose runs they are (default: told by the parameter columns); system: the system under test that
    produced the outcomes, for the files' descriptions. Files: case_001.xosc ... (one per case), road.xodr
    (shared), index.csv (case, file, scenario, the parameters, the initial world positions and speeds, the
    scripted motion's numbers, the run's stage, outcome and weight).
    """
    out = Path(out)
    check_output_folder(out)
    kind = runs_scenario(runs, scenario=scenario)
    names = _param_names(kind)
    cases = critical_cases(runs, top, collisions)
    if cases.empty:
        raise InputError("the runs table has no collision to export (nothing written); use --top N instead")
    width = max(3, len(str(len(cases))))
    rows = []
    # build in the nearest existing folder, so that a failure leaves nothing, not even new parent folders
    base = next(a for a in [out.absolute(), *out.absolute().parents] if a.exists())
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=base))
    try:
        road(road_length_m(cases, kind)).write_xml(str(tmp / ROAD_FILE))
        for record in cases.to_dict("records"):
            name = f"case_{record['case']:0{width}d}.xosc"
            _xosc_scenario(record, of=kind, system=system).write_xml(str(tmp / name))
            state = initial_states(kind, record)
            row = {"case": record["case"], "file": name, "road": ROAD_FILE, "scenario": kind,
                   **{p: record[p] for p in names}, **{k: v for k, v in state.items() if k not in names}}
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
    out = Path(out)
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
