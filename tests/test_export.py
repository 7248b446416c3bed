"""`scenario-risk export`: critical cases as OpenSCENARIO files, parsed back and checked against their runs."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import envs
from envs.params import PARAM_NAMES
from envs.physics import LANE_WIDTH_M, LENGTH_M
from scenario_risk.errors import InputError
from scenario_risk.export import critical_cases, export_openscenario, read_runs


@pytest.fixture(scope="module")
def runs_file(tmp_path_factory):
    from scenario_risk import KDE, Assessor
    from scenario_risk.data import bundled

    est = Assessor().estimate(KDE().fit(bundled().to_numpy()), n_mc=2000, n_critical=50, n_is=2000, seed=3,
                              method="adaptive")
    path = tmp_path_factory.mktemp("assess") / "runs.parquet"
    est.runs.to_parquet(path, index=False)
    return path


def _floats(el, *names):
    return [float(el.get(n)) for n in names]


def parse_case(path: Path) -> dict:
    """The initial states and the cut-in's lane change of one .xosc, read with xml.etree only."""
    root = ET.parse(path).getroot()
    out = {"version": (root.find("FileHeader").get("revMajor"), root.find("FileHeader").get("revMinor")),
           "road": root.find("RoadNetwork/LogicFile").get("filepath")}
    for private in root.iter("Private"):
        name = private.get("entityRef")
        pos = private.find(".//TeleportAction/Position/WorldPosition")
        out[f"{name}_x"], out[f"{name}_y"], out[f"{name}_h"] = _floats(pos, "x", "y", "h")
        out[f"{name}_speed"] = float(private.find(".//AbsoluteTargetSpeed").get("value"))
        assert private.find(".//SpeedActionDynamics").get("dynamicsShape") == "step"
    for obj in root.iter("ScenarioObject"):
        dims = obj.find(".//BoundingBox/Dimensions")
        centre = obj.find(".//BoundingBox/Center")
        out[f"{obj.get('name')}_box"] = _floats(dims, "length", "width") + _floats(centre, "x", "y")
    lc = root.find(".//Story//LaneChangeAction")
    if lc is not None:
        dyn = lc.find("LaneChangeActionDynamics")
        out["lc_shape"], out["lc_dimension"] = dyn.get("dynamicsShape"), dyn.get("dynamicsDimension")
        out["lc_duration"] = float(dyn.get("value"))
        out["lc_target"] = int(lc.find(".//AbsoluteTargetLane").get("value"))
    speed = root.find(".//Story//SpeedAction")  # the lead's braking
    if speed is not None:
        dyn = speed.find("SpeedActionDynamics")
        out["sa_shape"], out["sa_dimension"] = dyn.get("dynamicsShape"), dyn.get("dynamicsDimension")
        out["sa_rate"] = float(dyn.get("value"))
        out["sa_target"] = float(speed.find(".//AbsoluteTargetSpeed").get("value"))
    out["lc_actor"] = root.find(".//ManeuverGroup/Actors/EntityRef").get("entityRef")
    out["lc_start"] = float(root.find(".//Event//SimulationTimeCondition").get("value"))
    out["stop"] = float(root.find("Storyboard/StopTrigger//SimulationTimeCondition").get("value"))
    return out


def lane_centres(path: Path) -> dict[int, float]:
    """World y [m] of each lane centre of the straight road (reference line along y = 0, heading 0)."""
    root = ET.parse(path).getroot()
    geometry = root.find(".//planView/geometry")
    assert float(geometry.get("hdg")) == 0.0 and float(geometry.get("y")) == 0.0
    edge, centres = 0.0, {}
    for lane in sorted(root.findall(".//laneSection/right/lane"), key=lambda el: -int(el.get("id"))):
        w = float(lane.find("width").get("a"))
        centres[int(lane.get("id"))] = edge - w / 2
        edge -= w
    return centres


def test_files_parse_back_to_the_cases_parameters_and_outcomes(runs_file, tmp_path):
    runs = read_runs(runs_file)
    index = export_openscenario(runs, tmp_path / "cases", top=6)
    folder = tmp_path / "cases"
    assert sorted(p.name for p in folder.iterdir()) == sorted([*index["file"], "road.xodr", "index.csv"])
    assert [p.name for p in tmp_path.iterdir()] == ["cases"]  # no temporary left
    pd.testing.assert_frame_equal(pd.read_csv(folder / "index.csv"), index, check_dtype=False, check_exact=True)
    centres = lane_centres(folder / "road.xodr")
    expected = critical_cases(runs, 6)
    # the oracle of "most critical": a brute-force sort of the same table
    hits = runs[runs["collision"]].sort_values("impact_speed", ascending=False, kind="stable")
    if len(hits) >= 6:
        np.testing.assert_array_equal(expected["impact_speed"].to_numpy(), hits["impact_speed"].to_numpy()[:6])
    recovered = []
    for row in index.itertuples():
        f = parse_case(folder / row.file)
        case = expected.iloc[row.case - 1]
        assert f["version"] == ("1", "3") and f["road"] == "road.xodr"
        assert f["Ego_speed"] == case["ego_speed"] and f["CutIn_speed"] == case["cutin_speed"]
        assert f["Ego_box"] == f["CutIn_box"] == [LENGTH_M, 1.9, 0.0, 0.0]  # reference point: the box centre
        assert f["Ego_h"] == f["CutIn_h"] == 0.0
        # scenario.md at t = 0: the cut-in's rear `distance` ahead of the ego's front, one lane (3.5 m) across, on
        # the ego's right (world y points left at heading 0), as in the env (test_the_cut_in_comes_from_the_right)
        assert f["CutIn_x"] - f["Ego_x"] - LENGTH_M == pytest.approx(case["distance"], abs=1e-9)
        assert f["CutIn_y"] - f["Ego_y"] == -LANE_WIDTH_M
        assert f["Ego_y"] == centres[f["lc_target"]] == centres[-1] and f["CutIn_y"] == centres[-2]
        # lateral motion: linear in time into the ego lane from t = 0, at the case's lateral speed
        assert (f["lc_shape"], f["lc_dimension"], f["lc_actor"], f["lc_start"]) == ("linear", "time", "CutIn", 0.0)
        assert LANE_WIDTH_M / f["lc_duration"] == pytest.approx(case["lateral_speed"], rel=1e-12)
        assert f["stop"] == 35.0
        recovered.append([f["Ego_speed"], f["CutIn_speed"], LANE_WIDTH_M / f["lc_duration"],
                          f["CutIn_x"] - f["Ego_x"] - LENGTH_M])
    # the recovered parameters replay to the runs' outcomes with the FSM
    out = envs.rollout(np.array(recovered))
    np.testing.assert_array_equal(out["collision"], expected["collision"].to_numpy())
    np.testing.assert_allclose(out["impact_speed"], expected["impact_speed"].to_numpy(), atol=1e-6)


def test_files_are_valid_openscenario_and_opendrive(runs_file, tmp_path):
    import xmlschema
    import scenariogeneration

    schemas = Path(scenariogeneration.__file__).resolve().parents[1] / "schemas"
    index = export_openscenario(read_runs(runs_file), tmp_path / "c", top=2)
    xosc = xmlschema.XMLSchema(str(schemas / "OpenSCENARIO_1_3_1.xsd"))
    for name in index["file"]:
        xosc.validate(str(tmp_path / "c" / name))
    xmlschema.XMLSchema(str(schemas / "opendrive_17_core.xsd")).validate(str(tmp_path / "c" / "road.xodr"))


def test_collisions_exports_every_collision_most_critical_first(runs_file, tmp_path):
    runs = read_runs(runs_file).sample(500, random_state=0)  # a few dozen collisions keep it quick
    index = export_openscenario(runs, tmp_path / "all", collisions=True)
    assert len(index) == int(runs["collision"].sum()) and index["collision"].all()
    assert (np.diff(index["impact_speed"].to_numpy()) <= 0).all()
    assert len(list((tmp_path / "all").glob("case_*.xosc"))) == len(index)


def _cli(*argv, subprocess_run=False):
    """Exit status and stderr lines of `scenario-risk export argv` (in this process unless subprocess_run)."""
    if subprocess_run:
        proc = subprocess.run([sys.executable, "-m", "scenario_risk", "export", *argv], capture_output=True, text=True)
        return proc.returncode, proc.stderr.strip().splitlines()
    import contextlib
    import io

    from scenario_risk.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            rc = main(["export", *argv])
        except SystemExit as exc:  # argparse
            rc = exc.code
    return rc, err.getvalue().strip().splitlines()


def test_bad_input_is_one_line_exit_2_and_writes_nothing(runs_file, tmp_path):
    out = tmp_path / "out"
    params = tmp_path / "params.parquet"
    pd.DataFrame(np.ones((3, 4)), columns=list(PARAM_NAMES)).to_parquet(params)
    (tmp_path / "afile").write_text("x")
    (tmp_path / "text.parquet").write_text("not parquet")
    cases = [
        (["--from", str(tmp_path / "none.parquet"), "--out", str(out)], "no such file"),
        (["--from", str(params), "--out", str(out)], "not a runs table"),
        (["--from", str(tmp_path / "text.parquet"), "--out", str(out)], "cannot read as Parquet"),
        (["--from", str(runs_file), "--top", "0", "--out", str(out)], "whole number >= 1"),
        (["--from", str(runs_file), "--top", "-3", "--out", str(out)], "whole number >= 1"),
        (["--from", str(runs_file), "--out", str(tmp_path / "afile")], "exists and is not a folder"),
        (["--from", str(runs_file), "--out", str(tmp_path / "afile" / "sub")], "is a file, not a folder"),
        (["--from", str(runs_file), "--format", "carla", "--out", str(out)], "invalid choice"),
    ]
    for k, (argv, needle) in enumerate(cases):
        rc, lines = _cli(*argv, subprocess_run=k == 0)  # one as a user runs it: no traceback
        assert rc == 2 and len(lines) == 1 and lines[0].startswith("scenario-risk export: error: "), (argv, lines)
        assert needle in lines[0], (needle, lines)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "params.parquet", "text.parquet"]
    # a table without collisions: --collisions refuses, --top works
    runs = read_runs(runs_file)
    calm = tmp_path / "calm.parquet"
    runs[~runs["collision"]].to_parquet(calm)
    rc, lines = _cli("--from", str(calm), "--collisions", "--out", str(out))
    assert rc == 2 and "no collision" in lines[0] and not out.exists()
    with pytest.raises(InputError, match="--top must be"):
        critical_cases(runs, top=0)


def test_command_writes_the_top_n(runs_file, tmp_path):
    rc, lines = _cli("--from", str(runs_file), "--top", "3", "--out", str(tmp_path / "x" / "y"))
    assert rc == 0 and "wrote 3 case(s)" in lines[-1]
    index = pd.read_csv(tmp_path / "x" / "y" / "index.csv")
    assert list(index["file"]) == ["case_001.xosc", "case_002.xosc", "case_003.xosc"]
    rc, lines = _cli("--from", str(runs_file), "--top", "3", "--out", str(tmp_path / "x" / "y"))
    assert rc == 2 and "already holds exported cases" in lines[0]


def test_the_cut_in_comes_from_the_right_as_in_the_env(runs_file, tmp_path):
    """Oracle: the env. Its cut-in vehicle starts on highway-env's lane 1 (y = +3.5 m), the lane that highway-env's
    own LANE_RIGHT leads to from the ego's lane 0; the picture draws it there. The file starts it on OpenDRIVE lane
    -2, the right one of the road's two right lanes (driven in +s: lane -1 is the left one), to the ego's right."""
    import gymnasium

    env = gymnasium.make("scenario_risk/CutIn-v0").unwrapped
    env.reset(options={"params": [30.0, 20.0, 0.8, 12.0]})
    network = env.road.network
    ego_lane = network.get_closest_lane_index(env.vehicle.position)
    cutin_lane = network.get_closest_lane_index(env.cutin_vehicle.position)
    assert cutin_lane[2] == ego_lane[2] + 1  # highway-env: LANE_RIGHT is lane index + 1
    env.close()

    index = export_openscenario(read_runs(runs_file), tmp_path / "c", top=1)
    f = parse_case(tmp_path / "c" / index["file"][0])
    root = ET.parse(tmp_path / "c" / "road.xodr").getroot()
    assert sorted(int(el.get("id")) for el in root.findall(".//laneSection/right/lane")) == [-2, -1]
    centres = lane_centres(tmp_path / "c" / "road.xodr")
    assert (f["Ego_y"], f["CutIn_y"]) == (centres[-1], centres[-2]) and f["CutIn_y"] < f["Ego_y"]
    assert f["Ego_h"] == 0.0 and f["lc_target"] == -1  # heading +x: smaller world y is the driver's right
    assert index["cutin_y"][0] - index["ego_y"][0] == -LANE_WIDTH_M


def _scenario_runs(scenario: str, n: int = 4000, seed: int = 0) -> pd.DataFrame:
    """A runs table of `scenario` as assess writes it: its parameters (the world's draws) and the FSM's outcomes."""
    from envs.scenarios import get_scenario
    from scenario_risk.data import world

    names = list(get_scenario(scenario).param_names)
    X = world(scenario).sample(n, np.random.default_rng(seed))
    out = envs.rollout(X, scenario=scenario)
    runs = pd.DataFrame(X, columns=names)
    runs.insert(0, "stage", "mc")
    for key in ("collision", "min_ttc", "impact_speed"):
        runs[key] = out[key]
    runs["weight"] = 1.0
    return runs


def _recovered(scenario: str, f: dict) -> list[float]:
    """The scenario's parameters read back from one parsed file."""
    v0, gap = f["Ego_speed"], f["Lead_x"] - f["Ego_x"] - LENGTH_M
    if scenario == "lead-braking":
        return [v0, gap, f["sa_rate"], v0 - f["sa_target"]]  # target 0: any drop >= v0 is the same run
    return [v0, gap, LANE_WIDTH_M / f["lc_duration"], f["Obstacle_x"] - f["Lead_x"] - LENGTH_M]


@pytest.mark.parametrize("scenario", ["lead-braking", "cut-out"])
def test_lead_braking_and_cut_out_export_and_replay_to_their_outcomes(tmp_path, scenario):
    import xmlschema
    import scenariogeneration

    runs = _scenario_runs(scenario)
    path = tmp_path / "assess" / "runs.parquet"
    path.parent.mkdir()
    runs.to_parquet(path, index=False)
    rc, lines = _cli("--from", str(path), "--top", "5", "--out", str(tmp_path / "cases"))
    assert rc == 0 and f"of {len(runs)} {scenario} runs" in lines[-1], lines
    folder = tmp_path / "cases"
    index = pd.read_csv(folder / "index.csv")
    assert (index["scenario"] == scenario).all() and len(index) == 5
    expected = critical_cases(runs, 5)
    centres = lane_centres(folder / "road.xodr")
    schema = xmlschema.XMLSchema(str(Path(scenariogeneration.__file__).resolve().parents[1] / "schemas"
                                     / "OpenSCENARIO_1_3_1.xsd"))
    recovered = []
    for row in index.itertuples():
        schema.validate(str(folder / row.file))
        f = parse_case(folder / row.file)
        case = expected.iloc[row.case - 1]
        # the lead in the ego lane at the ego's speed, `gap` ahead (bumper to bumper); scripted from t = 0
        assert f["Ego_y"] == f["Lead_y"] == centres[-1] and f["Lead_speed"] == f["Ego_speed"] == case["ego_speed"]
        assert (f["lc_actor"], f["lc_start"], f["stop"]) == ("Lead", 0.0, 35.0)
        if scenario == "lead-braking":
            assert "lc_target" not in f and (f["sa_shape"], f["sa_dimension"]) == ("linear", "rate")
            assert f["sa_target"] == max(case["ego_speed"] - case["speed_drop"], 0.0)
            assert f["sa_rate"] == case["deceleration"]
        else:  # the lead leaves for the adjacent lane, the env's y = +3.5 m: the ego's right; the obstacle stands
            assert (f["lc_shape"], f["lc_dimension"], f["lc_target"]) == ("linear", "time", -2)
            assert f["Obstacle_y"] == f["Ego_y"] and f["Obstacle_speed"] == 0.0
            assert f["Obstacle_box"] == f["Lead_box"] == f["Ego_box"] == [LENGTH_M, 1.9, 0.0, 0.0]
        recovered.append(_recovered(scenario, f))
    exact = 4 if scenario == "cut-out" else 3  # a lead braking to a standstill: its speed drop is any drop >= v0
    np.testing.assert_allclose(np.array(recovered)[:, :exact], expected[list(runs.columns[1:1 + exact])].to_numpy(),
                               rtol=1e-12, atol=1e-9)
    # the oracle: the recovered parameters replay to the runs' outcomes with the FSM
    out = envs.rollout(np.array(recovered), scenario=scenario)
    np.testing.assert_array_equal(out["collision"], expected["collision"].to_numpy())
    np.testing.assert_allclose(out["impact_speed"], expected["impact_speed"].to_numpy(), atol=1e-6)


def test_a_scenario_export_does_not_write_is_one_line_naming_it(runs_file, tmp_path):
    import json
    import shutil

    folder = tmp_path / "jrc"
    folder.mkdir()
    shutil.copy(runs_file, folder / "runs.parquet")
    (folder / "summary.json").write_text(json.dumps({"scenario": "cut-in-jrc", "policy": "fsm"}))
    rc, lines = _cli("--from", str(folder / "runs.parquet"), "--out", str(tmp_path / "out"))
    assert rc == 2 and lines == ["scenario-risk export: error: export writes OpenSCENARIO for the cut-in, "
                                 "cut-out, lead-braking scenarios; this runs table is of scenario 'cut-in-jrc'"]
    assert not (tmp_path / "out").exists()


def test_a_braking_profile_table_is_refused_not_exported_as_lead_braking(tmp_path):
    # its columns hold lead braking's: without the summary's word it would be written without its profile
    import json

    from envs.scenarios import get_scenario

    spec = get_scenario("lead-braking-k4")
    runs = pd.DataFrame([spec.check_params[0]] * 3, columns=list(spec.param_names))
    runs["collision"], runs["min_ttc"], runs["impact_speed"] = [True, False, False], [0.0, 1.0, 2.0], [3.0, 0.0, 0.0]
    folder = tmp_path / "k4"
    folder.mkdir()
    runs.to_parquet(folder / "runs.parquet")
    (folder / "summary.json").write_text(json.dumps({"scenario": "lead-braking-k4", "policy": "fsm"}))
    rc, lines = _cli("--from", str(folder / "runs.parquet"), "--out", str(tmp_path / "out"))
    assert rc == 2 and lines == ["scenario-risk export: error: export writes OpenSCENARIO for the cut-in, "
                                 "cut-out, lead-braking scenarios; this runs table is of scenario 'lead-braking-k4'"]
    assert not (tmp_path / "out").exists()


def test_a_fixed_lateral_speed_assessment_exports_at_that_speed(runs_file, tmp_path):
    """assess --lateral-speed V writes runs without the column and V in summary.json: every case at V."""
    import json

    folder = tmp_path / "fixed"
    folder.mkdir()
    read_runs(runs_file).drop(columns="lateral_speed").to_parquet(folder / "runs.parquet")
    (folder / "summary.json").write_text(json.dumps({"scenario": "cut-in", "lateral_speed": 1.25,
                                                     "policy": "fsm", "driver": "fsm"}))
    rc, lines = _cli("--from", str(folder / "runs.parquet"), "--top", "2", "--out", str(tmp_path / "out"))
    assert rc == 0, lines
    index = pd.read_csv(tmp_path / "out" / "index.csv")
    assert (index["lateral_speed"] == 1.25).all() and (index["lane_change_s"] == LANE_WIDTH_M / 1.25).all()


def test_a_scenario_s_writer_is_in_its_data_folder():
    # export writes what the scenarios' ScenarioData give (their data folder's openscenario.py), nothing else
    from scenario_risk.data.spec import SCENARIO_DATA
    from scenario_risk.export import SCENARIOS, WRITERS

    assert SCENARIOS == tuple(n for n, d in SCENARIO_DATA.items() if d.openscenario is not None)
    assert set(SCENARIOS) == {"cut-in", "lead-braking", "cut-out"}
    for name in SCENARIOS:
        module = WRITERS[name].initial_states.__module__
        assert module == f"scenario_risk.data.scenarios.{name.replace('-', '_')}.openscenario", (name, module)
