"""Every kept script answers `--help` (its usage, exit 0) without running anything: the recipes the docs quote
still start. Sorted: scripts/bench (speed), scripts/validate (the docs' validation tables), scripts/data (how the
bundled world was fitted), scripts/investigations (one-off measurements kept beside their findings)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(p for p in (ROOT / "scripts").rglob("*.py") if not p.is_symlink())
FOLDERS = {"bench", "validate", "data", "investigations"}


def test_scripts_sit_in_their_folders():
    assert SCRIPTS and {p.parent.name for p in SCRIPTS} <= FOLDERS
    assert not [p for p in (ROOT / "scripts").glob("*.py") if not p.is_symlink()], "a script outside the folders"


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_script_answers_help(script):
    if script.parent.name == "bench" and script.name == "bench_density.py":
        pytest.importorskip("statsmodels")  # the benchmark extra (nflows, statsmodels) is imported at the top
    proc = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, cwd=ROOT,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "usage:" in proc.stdout
