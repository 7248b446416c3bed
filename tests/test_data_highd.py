"""highD extraction on scripted recordings with planted cut-ins and distractors; malformed recordings refused."""

from __future__ import annotations

import shutil

import numpy as np
import pandas as pd
import pytest

from envs.params import PARAM_NAMES
from scenario_risk.cli import main
from scenario_risk.data import load
from scenario_risk.data.highd import extract_highd
from scenario_risk.data.highd_format import write_recording
from helpers.highd_scripted import LOWER, UPPER, scripted_recording
from scenario_risk.errors import InputError

TOL = {"ego_speed": 0.1, "cutin_speed": 0.1, "lateral_speed": 0.05, "distance": 0.2}


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("highd")
    truths, distractors = [], []
    for rec_id, seed in ((1, 0), (2, 1)):
        vehicles, truth, dis = scripted_recording(seed)
        write_recording(folder, rec_id, vehicles, UPPER, LOWER)
        truths.append(truth.assign(recording_id=rec_id))
        distractors += [(rec_id, d) for d in dis]
    return folder, pd.concat(truths, ignore_index=True), distractors


def test_every_planted_cut_in_is_recovered_and_no_distractor(recording):
    folder, truth, distractors = recording
    found = extract_highd(folder)
    key = ["recording_id", "vehicle_id"]
    assert len(found) == len(truth)
    merged = truth.merge(found, on=key, suffixes=("_true", ""), validate="one_to_one")
    assert len(merged) == len(truth), "a planted cut-in was missed"
    assert (merged["ego_id_true"] == merged["ego_id"]).all()
    taken = set(map(tuple, found[key].to_numpy()))
    assert not taken & set(distractors)
    for name, tol in TOL.items():
        err = np.abs(merged[name] - merged[f"{name}_true"]).max()
        print(f"\n{name}: max error {err:.4f} (tolerance {tol})", end="")
        assert err <= tol, name
    assert set(merged["driving_direction"]) == {1, 2}
    assert (merged["cutin_class"] == np.where(merged["truck"], "Truck", "Car")).all()


def test_command_writes_a_table_that_loads(recording, tmp_path):
    folder, truth, _ = recording
    out = tmp_path / "cutins.parquet"
    assert main(["extract-highd", str(folder), "--out", str(out)]) == 0
    df = load(out)
    assert list(df.columns[:4]) == list(PARAM_NAMES) and len(df) == len(truth)
    assert {"recording_id", "vehicle_id", "ego_id", "frame"} <= set(df.columns)


def _broken_copy(recording, tmp_path, name: str, edit) -> tuple:
    folder = tmp_path / "data"
    shutil.copytree(recording[0], folder)
    path = folder / name
    edit(path)
    return folder, path


def _edit_csv(fn):
    def edit(path):
        df = pd.read_csv(path)
        fn(df)
        df.to_csv(path, index=False)

    return edit


def _set(col, row, value):
    def fn(df):
        df[col] = df[col].astype(object)
        df.loc[row, col] = value

    return fn


@pytest.mark.parametrize(
    "name,edit,pattern",
    [
        ("01_tracksMeta.csv", lambda p: p.unlink(), "01_tracksMeta.csv: missing highD file"),
        ("01_tracks.csv", lambda p: p.write_text(""), "01_tracks.csv: empty file"),
        ("01_tracks.csv", _edit_csv(lambda df: df.pop("laneId")), "missing column laneId"),
        ("01_tracks.csv", _edit_csv(_set("x", 5, "abc")), "row 6, column x: 'abc' is not a finite number"),
        ("01_tracks.csv", _edit_csv(_set("xVelocity", 3, np.nan)), "row 4, column xVelocity"),
        ("01_tracks.csv", _edit_csv(_set("id", 7, 999)), "row 8, column id: vehicle 999 is not in 01_tracksMeta"),
        ("01_tracks.csv", _edit_csv(_set("followingId", 2, 555)), "row 3, column followingId: vehicle 555"),
        ("01_tracksMeta.csv", _edit_csv(_set("drivingDirection", 0, 3)), "row 1, column drivingDirection"),
        ("01_recordingMeta.csv", _edit_csv(_set("frameRate", 0, "x")), "row 1, column frameRate"),
    ],
)  # fmt: skip
def test_malformed_recordings_give_one_clear_error_and_no_output(recording, tmp_path, capsys, name, edit, pattern):
    folder, path = _broken_copy(recording, tmp_path, name, edit)
    with pytest.raises(InputError, match=pattern.replace("(", r"\(")):
        extract_highd(folder)
    out = tmp_path / "out.csv"
    assert main(["extract-highd", str(folder), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and name[:2] in err
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]


def test_missing_folder_and_folder_without_recordings(tmp_path, capsys):
    assert main(["extract-highd", str(tmp_path / "none"), "--out", str(tmp_path / "o.csv")]) == 2
    assert "no such folder" in capsys.readouterr().err
    with pytest.raises(InputError, match="no highD recording"):
        extract_highd(tmp_path)
    assert list(tmp_path.iterdir()) == []
