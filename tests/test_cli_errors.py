"""Every user-caused failure of the command line: one line `scenario-risk <command>: error: ...`, exit 2, nothing
written, no traceback."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from scenario_risk import cli


def run(argv):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = cli.main(argv)
        except SystemExit as exc:
            rc = exc.code
    return rc, err.getvalue().strip().splitlines()


@pytest.mark.parametrize("argv, prog", [
    (["assess", "--n-mc", "0"], "scenario-risk assess"),          # argparse type error
    (["assess", "--data", "/no/such.csv"], "scenario-risk assess"),  # InputError from the command
    (["assess", "--frobnicate"], "scenario-risk assess"),          # unknown option
    (["simulate", "30", "20", "0", "12"], "scenario-risk simulate"),
    (["data", "synthetic", "--n", "5", "--seed", "0"], "scenario-risk data synthetic"),
    (["data", "synthetic", "--n", "5", "--seed", "0", "--out", "/no/such/dir/x.csv"], "scenario-risk data synthetic"),
    (["extract-highd", "/no/such/dir", "--out", "x.csv"], "scenario-risk extract-highd"),
    (["export", "--from", "/no/such.parquet", "--out", "x"], "scenario-risk export"),
    (["data", "synthetic", "--n", "5", "--seed", "-1", "--out", "x.csv"], "scenario-risk data synthetic"),
    (["assess", "--seed", "-1"], "scenario-risk assess"),
    (["frobnicate"], "scenario-risk"),
])  # fmt: skip
def test_one_prefix_for_every_command(argv, prog):
    rc, lines = run(argv)
    assert rc == 2 and len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), lines


def test_an_os_error_from_a_command_is_one_line(monkeypatch, tmp_path):
    from scenario_risk.commands import simulate

    def boom(args):
        raise PermissionError(13, "Permission denied", str(tmp_path / "x.png"))

    monkeypatch.setattr(simulate, "run", boom)
    rc, lines = run(["simulate", "30", "20", "0.8", "12"])
    assert rc == 2 and lines == [f"scenario-risk simulate: error: {tmp_path / 'x.png'}: permission denied"]


def _outputs(tmp_path: Path) -> list[tuple[list[str], str]]:
    (tmp_path / "afile").write_text("x")
    (tmp_path / "dir.csv").mkdir()
    return [
        (["--out", str(tmp_path / "missing" / "t.csv")], "does not exist"),
        (["--out", str(tmp_path / "afile" / "t.csv")], "is a file, not a folder"),
        (["--out", str(tmp_path / "dir.csv")], "is a folder"),
    ]


def test_data_commands_refuse_unwritable_outputs_before_any_work(tmp_path, monkeypatch):
    for out, needle in _outputs(tmp_path):
        for command in (["data", "synthetic", "--n", "5", "--seed", "0"], ["data", "true-risk", "--n-runs", "10"]):
            rc, lines = run([*command, *out])
            assert rc == 2 and len(lines) == 1 and needle in lines[0], (command, out, lines)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "dir.csv"]
    # a folder the OS says this process may not write in (root writes anywhere, so ask os.access)
    from scenario_risk.data import writing

    real = os.access
    monkeypatch.setattr(writing.os, "access", lambda p, m: False if Path(p) == tmp_path else real(p, m))
    rc, lines = run(["data", "synthetic", "--n", "5", "--seed", "0", "--out", str(tmp_path / "t.csv")])
    assert rc == 2 and "no permission to write in folder" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "dir.csv"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders; os.access is checked above")
def test_a_read_only_folder_is_refused(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        rc, lines = run(["data", "synthetic", "--n", "5", "--seed", "0", "--out", str(folder / "t.csv")])
        assert rc == 2 and "no permission" in lines[0] and list(folder.iterdir()) == []
    finally:
        folder.chmod(0o755)


def test_extract_highd_refuses_unwritable_outputs_before_reading(tmp_path):
    for out, needle in _outputs(tmp_path):
        rc, lines = run(["extract-highd", str(tmp_path), *out])
        assert rc == 2 and len(lines) == 1 and needle in lines[0], (out, lines)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "dir.csv"]


def test_written_tables_have_ordinary_permissions(tmp_path):
    umask = os.umask(0o022)
    try:
        rc, _ = run(["data", "synthetic", "--n", "5", "--seed", "0", "--out", str(tmp_path / "t.csv")])
    finally:
        os.umask(umask)
    assert rc == 0 and (tmp_path / "t.csv").stat().st_mode & 0o777 == 0o644


def test_no_traceback_as_a_user_runs_it(tmp_path):
    (tmp_path / "afile").write_text("x")
    proc = subprocess.run([sys.executable, "-m", "scenario_risk", "data", "synthetic", "--n", "5", "--seed", "0",
                           "--out", str(tmp_path / "afile" / "t.csv")], capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_ctrl_c_while_the_parser_is_built_is_one_line(monkeypatch, capsys):
    """Building the parser imports the scenarios and drivers (a second or two): a Ctrl-C then is exit 130 and one
    line, as during a command, not a traceback."""
    from scenario_risk import cli

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", interrupted)
    assert cli.main(["assess"]) == 130
    err = capsys.readouterr().err
    assert err.strip().splitlines() == ["scenario-risk: interrupted"]


@pytest.mark.parametrize("scenario", ["lead-braking", "cut-out"])
def test_another_scenarios_table_names_the_columns_needed_and_those_found(tmp_path, scenario):
    import pandas as pd

    from envs.scenarios import get_scenario
    from scenario_risk.data import bundled

    path = tmp_path / "cutins.csv"
    table = bundled().head(20)
    table.assign(id=range(20)).to_csv(path, index=False)
    rc, lines = run(["assess", "--scenario", scenario, "--data", str(path), "--quiet"])
    assert rc == 2 and len(lines) == 1, lines
    needs = ", ".join(get_scenario(scenario).param_names)
    assert f"{scenario} needs the columns {needs} and the file has {', '.join(table.columns)}, id;" in lines[0]
    assert lines[0].endswith("pass --scenario cut-in (in Python: scenario='cut-in')"), lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cutins.csv"]
    assert list(pd.read_csv(path).columns) == [*table.columns, "id"]


def test_assess_out_under_a_file_or_unwritable_says_why_and_writes_nothing(tmp_path, monkeypatch):
    (tmp_path / "afile").write_text("x")
    rc, lines = run(["assess", "--quiet", "--out", str(tmp_path / "afile" / "sub")])
    assert rc == 2 and lines == [f"scenario-risk assess: error: cannot write {tmp_path / 'afile' / 'sub'}: "
                                 f"{tmp_path / 'afile'} is a file, not a folder"], lines
    # a folder the OS says this process may not write in (root writes anywhere, so ask os.access)
    from scenario_risk.data import writing

    real = os.access
    monkeypatch.setattr(writing.os, "access", lambda p, m: False if Path(p) == tmp_path else real(p, m))
    for out, where in ((tmp_path, ""), (tmp_path / "new" / "dir", f" (in {tmp_path})")):
        for command in (["assess"], ["compare", "--scenario", "cut-in", "--drivers", "fsm,cc_human"]):
            rc, lines = run([*command, "--quiet", "--out", str(out)])
            assert rc == 2 and lines == [f"scenario-risk {command[0]}: error: cannot write {out}: permission "
                                         f"denied{where}"], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_assess_out_the_os_refuses_at_the_end_is_one_line_and_leaves_nothing(tmp_path, monkeypatch):
    """The check before the work passed, yet the OS refuses (a read-only mount, a folder made read-only meanwhile)."""
    import tempfile

    def refused(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(tmp_path / ".out.x.tmp"))

    monkeypatch.setattr(tempfile, "mkdtemp", refused)
    rc, lines = run(["assess", "--quiet", "--density", "kde", "--n-mc", "2000", "--n-is", "2000", "--bootstrap", "0",
                     "--no-empirical", "--out", str(tmp_path / "out")])
    assert rc == 2 and lines == [f"scenario-risk assess: error: cannot write {tmp_path / 'out'}: permission denied"]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders; os.access is patched above")
def test_assess_out_in_a_read_only_folder_is_refused(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        rc, lines = run(["assess", "--quiet", "--out", str(folder / "x")])
        assert rc == 2 and lines == [f"scenario-risk assess: error: cannot write {folder / 'x'}: permission denied "
                                     f"(in {folder})"] and list(folder.iterdir()) == []
    finally:
        folder.chmod(0o755)
