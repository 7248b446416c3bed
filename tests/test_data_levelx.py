"""The lxd-io reader (scenario_risk.data.levelx): its fast whole-table path against lxd-io's public per-track API,
exiD and highD files of the same traffic against each other, the folder layouts, and the module structure."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from helpers.highd_scripted import LOWER, UPPER, scripted_recording
from helpers.highd_scripted_r157 import cut_out_recording, lead_braking_recording
from helpers.levelx_recordings import DATASETS, ID_COLUMNS, planted_folder
from scenario_risk.cli import main
from scenario_risk.data.extraction import extract
from scenario_risk.data.highd_format import write_recording
from scenario_risk.data.levelx import data_folder, read_tracks
from scenario_risk.data.tracks import Tracks

BUILDS = {"cut-in": scripted_recording, "lead-braking": lead_braking_recording, "cut-out": cut_out_recording}
"""The planted recordings, by the scenario whose events they plant."""
ROUNDING = 1e-9
"""Tolerance [m, m/s] between the two data sets' rows: exiD's road is turned by 30 degrees, so its positions and
headings carry rounding that highD's image axes do not."""


@pytest.fixture(scope="module", params=list(BUILDS))
def both(tmp_path_factory, request):
    """The same planted traffic in highD and in exiD files: {dataset: folder, "planted": its scenario}."""
    build = BUILDS[request.param]
    folders = {d: planted_folder(tmp_path_factory.mktemp(f"{request.param}_{d}"), d, build, seeds=((1, 0),))[0]
               for d in DATASETS}  # fmt: skip
    return {**folders, "planted": request.param}


@pytest.mark.parametrize("dataset", DATASETS)
def test_the_whole_table_is_what_lxd_io_gives_track_by_track(both, dataset):
    fast = read_tracks(both[dataset], 1, dataset, frozenset({"accel", "preceding"}))
    slow = read_tracks(both[dataset], 1, dataset, frozenset({"accel", "preceding"}), per_track=True)
    for name in Tracks.__dataclass_fields__:
        a, b = getattr(fast, name), getattr(slow, name)
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), name
        else:
            assert a == b, name


@pytest.mark.parametrize("scenario", list(BUILDS))
def test_exid_and_highd_files_of_the_same_traffic_give_the_same_events(both, scenario):
    highd, exid = extract(both["highd"], "highd", scenario), extract(both["exid"], "exid", scenario)
    assert list(exid.columns) == list(highd.columns) and len(exid) == len(highd)
    assert len(highd) > 0 or scenario != both["planted"]  # the planted scenario's events are there
    ids = [c for c in ID_COLUMNS if c in highd.columns]
    np.testing.assert_array_equal(exid[ids].to_numpy(), highd[ids].to_numpy() - 1)  # exiD counts from 0
    assert (exid["driving_direction"] == 0).all()
    frames = [c for c in highd.columns if c.startswith("frame") or c == "recording_id"]
    pd.testing.assert_frame_equal(exid[frames], highd[frames])
    text = [c for c in highd.columns if c.endswith("_class")]
    assert (exid[text].to_numpy() == np.char.lower(highd[text].to_numpy().astype(str))).all()
    values = [c for c in highd.columns if c not in {*ids, *frames, *text, "driving_direction"}]
    np.testing.assert_allclose(exid[values].to_numpy(float), highd[values].to_numpy(float), rtol=0, atol=ROUNDING)


def test_a_data_set_folder_or_its_data_folder(tmp_path):
    vehicles, _, _ = scripted_recording(0)
    (tmp_path / "highD" / "data").mkdir(parents=True)
    write_recording(tmp_path / "highD" / "data", 1, vehicles, UPPER, LOWER)
    assert data_folder(tmp_path / "highD") == tmp_path / "highD" / "data"
    pd.testing.assert_frame_equal(extract(tmp_path / "highD", "highd"), extract(tmp_path / "highD" / "data", "highd"))


def test_the_extract_command_needs_the_data_set(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["extract", str(tmp_path), "--out", str(tmp_path / "x.csv")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("scenario-risk extract: error: ") and "--dataset" in err
    assert main(["extract", "--dataset", "exid", str(tmp_path / "none"), "--out", str(tmp_path / "x.csv")]) == 2
    assert "no such folder" in capsys.readouterr().err


def test_exid_extraction_prints_nothing_on_stdout(both, tmp_path, capsys):
    """lxd-io logs to stdout; the reader silences it, so stdout stays the command's (a table path, JSON)."""
    assert main(["extract", "--dataset", "exid", str(both["exid"]), "--out", str(tmp_path / "x.csv")]) == 0
    assert capsys.readouterr().out == ""


DATA = Path(__file__).resolve().parents[1] / "scenario_risk" / "data"
RULES = ("scenarios/cut_in/rule", "scenarios/lead_braking/rule", "scenarios/cut_out/rule")  # paths under scenario_risk/data


def _dotted(module: str) -> str:
    return "scenario_risk.data." + module.replace("/", ".")


def _imports(module: str) -> set[str]:
    tree = ast.parse((DATA / f"{module}.py").read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return {n for n in names if n.startswith("scenario_risk")}


def test_the_rules_read_tracks_only_and_nothing_imports_in_a_circle():
    allowed = {"scenario_risk.data.tracks", "scenario_risk.data.lane_change",
               "scenario_risk.data.scenarios.lead_braking.profile_fit"}  # pure math of the braking profile
    for rule in RULES:
        modules = {n for n in _imports(rule) if not any(n.startswith(f"{m}.") for m in allowed)}
        assert modules <= allowed, (rule, modules - allowed)  # no reader, no dispatcher, no other rule
    for module in ("tracks", "lane_change", "levelx"):
        assert not any(n.startswith(_dotted(r)) for n in _imports(module) for r in (*RULES, "extraction")), module
    assert not any("extraction" in n for r in RULES for n in _imports(r))
