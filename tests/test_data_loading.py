"""Loading parameter tables: valid CSV/Parquet load; each malformed input gives one clear error and no output."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from envs.params import PARAM_NAMES
from scenario_risk.cli import main
from scenario_risk.data.bundled_set import TNO_CSV
from scenario_risk.data import OutsideValidSetWarning, load, parameters, tno, write_table
from scenario_risk.errors import InputError

GOOD = "ego_speed,cutin_speed,lateral_speed,distance,recording_id\n25,27,0.6,20,1\n30,28.5,1.1,35.5,2\n"


def _write(tmp_path, text: str, name: str = "t.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_csv_and_parquet_load_with_extra_columns_passed_through(tmp_path):
    df = load(_write(tmp_path, GOOD))
    assert list(df.columns) == [*PARAM_NAMES, "recording_id"]
    assert df["recording_id"].tolist() == [1, 2]
    np.testing.assert_array_equal(parameters(df), [[25, 27, 0.6, 20], [30, 28.5, 1.1, 35.5]])
    pq = write_table(df, tmp_path / "t.parquet")
    pd.testing.assert_frame_equal(load(pq), df, check_dtype=False)


def test_column_order_in_the_file_does_not_matter(tmp_path):
    df = load(_write(tmp_path, "distance,lateral_speed,cutin_speed,ego_speed\n20,0.6,27,25\n"))
    assert list(df.columns) == list(PARAM_NAMES)
    np.testing.assert_array_equal(parameters(df), [[25, 27, 0.6, 20]])


def test_tno_table_with_three_columns_loads_for_density_estimation():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        df = tno()  # no warning: the one negative cut-in speed is kept on purpose
    assert list(df.columns) == ["ego_speed", "cutin_speed", "distance"] and len(df) == 297
    assert df["distance"].mean() == pytest.approx(28.4, abs=0.05)
    with pytest.warns(OutsideValidSetWarning, match="row 279, column cutin_speed"):
        assert len(load(TNO_CSV)) == 297
    with pytest.raises(InputError, match="row 279, column cutin_speed: must be >= 0"):
        load(TNO_CSV, valid_set=True)


@pytest.mark.parametrize(
    "text,pattern",
    [
        ("ego_speed,cutin_speed,distance,lateral_speed\n", "no data rows"),
        ("", None),
        ("ego_speed,lateral_speed,distance\n25,0.6,20\n", "missing column cutin_speed"),
        ("ego_speed,cutin_speed,lateral_speed,distance\n25,27,0.6,20\n25,fast,0.6,20\n",
         "row 2, column cutin_speed: 'fast' is not a number"),
        ("ego_speed,cutin_speed,lateral_speed,distance\n25,27,0.6,20\n25,27,,20\n",
         "row 2, column lateral_speed: is missing"),
        ("ego_speed,cutin_speed,lateral_speed,distance\n25,27,NaN,20\n", "row 1, column lateral_speed: is missing"),
        ("ego_speed,cutin_speed,lateral_speed,distance\n25,27,0.6,inf\n", "row 1, column distance: must be finite"),
        ("ego_speed,cutin_speed,lateral_speed,distance\n25,27,0.6,20\n-3,27,0.6,20\n",
         "row 2, column ego_speed: must be > 0"),
        ("ego_speed,cutin_speed,lateral_speed,distance\n25,-1,0.6,20\n", "row 1, column cutin_speed: must be >= 0"),
        ("ego_speed,cutin_speed,lateral_speed,distance\n25,27,0,20\n", "row 1, column lateral_speed: must be > 0"),
        ("ego_speed,ego_speed,cutin_speed,lateral_speed,distance\n1,1,1,1,1\n", "appears more than once"),
        ("ego_speed,cutin_speed\n\"25,27\n", None),
    ],
)  # fmt: skip
def test_malformed_tables_give_one_clear_error_naming_file_row_and_column(tmp_path, text, pattern):
    p = _write(tmp_path, text)
    with pytest.raises(InputError) as info:
        load(p)
    message = str(info.value)
    assert str(p) in message and "\n" not in message
    if pattern:
        assert pattern in message
    if text == "":
        assert "empty file" in message


def test_missing_file_and_unknown_format(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load(tmp_path / "absent.csv")
    with pytest.raises(InputError, match="unknown table format"):
        load(_write(tmp_path, GOOD, "t.xlsx"))


def test_parquet_with_a_text_column_names_the_cell(tmp_path):
    df = pd.DataFrame({"ego_speed": ["25", "x"], "cutin_speed": [1.0, 2.0], "lateral_speed": [1.0, 1.0],
                       "distance": [3.0, 4.0]})  # fmt: skip
    df.to_parquet(tmp_path / "t.parquet")
    with pytest.raises(InputError, match="row 2, column ego_speed: 'x' is not a number"):
        load(tmp_path / "t.parquet")


def test_atomic_write_leaves_nothing_behind_on_failure(tmp_path):
    class Boom(pd.DataFrame):
        def to_csv(self, *a, **k):
            open(a[0], "w").write("half")
            raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        write_table(Boom({"a": [1]}), tmp_path / "out.csv")
    assert list(tmp_path.iterdir()) == []


def test_command_line_bad_input_exit_status_2_one_line(tmp_path, capsys):
    out = tmp_path / "out.csv"
    assert main(["data", "synthetic", "--n", "5", "--seed", "0", "--out", str(tmp_path / "x.txt")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown table format" in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_messages_show_plain_numbers_not_numpy_reprs(tmp_path):
    p = _write(tmp_path, "ego_speed,cutin_speed,lateral_speed,distance\n25,-3,0.6,20\n")
    with pytest.raises(InputError) as info:
        load(p)
    assert "got -3 " in str(info.value) and "np.float64" not in str(info.value)


def test_a_semicolon_separated_csv_gets_a_delimiter_hint_and_every_missing_column(tmp_path):
    p = _write(tmp_path, "ego_speed;cutin_speed;lateral_speed;distance\n25;27;0,6;20\n")
    with pytest.raises(InputError) as info:
        load(p)
    message = str(info.value)
    assert "missing columns ego_speed, cutin_speed, lateral_speed, distance" in message
    assert "semicolons as the delimiter" in message and "\n" not in message
    # a comma file that lacks only required columns names all of them, the optional one too
    p = _write(tmp_path, "cutin_speed,other\n1,2\n", "two.csv")
    with pytest.raises(InputError, match=r"missing columns ego_speed, lateral_speed, distance \(lateral_speed may"):
        load(p)
