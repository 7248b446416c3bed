"""The documentation: the site builds with warnings as errors, every page is reached from the index, the README
stays a front door (at most 300 lines, its links resolve, its Python block runs and prints its figures)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def _pages() -> set[str]:
    """Every Markdown page of the site (the raw benchmark tables and the build hooks aside)."""
    return {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")
            if p.relative_to(DOCS).parts[0] not in ("benchmarks", "hooks")}


def test_the_site_builds_with_warnings_as_errors(tmp_path):
    pytest.importorskip("mkdocs")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(tmp_path / "site")],
                          cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert (tmp_path / "site" / "api" / "index.html").read_text(encoding="utf-8").count("smoothed_estimate") >= 2
    cli = (tmp_path / "site" / "cli" / "index.html").read_text(encoding="utf-8")
    assert "usage: scenario-risk assess" in cli and "usage: scenario-risk export" in cli  # the hook ran


def test_every_page_is_reached_from_the_index():
    linked = {target for target in LINK.findall((DOCS / "index.md").read_text(encoding="utf-8"))}
    missing = _pages() - linked - {"index.md"}
    assert not missing, f"pages not linked from docs/index.md: {sorted(missing)}"


def test_the_readme_is_a_front_door_whose_links_resolve():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 300
    targets = [t for t in LINK.findall(text) if "://" not in t]
    assert targets, "the README links its pages"
    assert all((ROOT / t).exists() for t in targets), [t for t in targets if not (ROOT / t).exists()]
    assert _pages() - {"index.md", "changelog.md"} <= {t.removeprefix("docs/") for t in targets} | {
        f"{s}/report.md" for s in ("study-paper", "study-quick", "study-quick-lead-braking", "study-real-quick")}


def test_the_readme_python_block_runs_and_prints_its_figures(capsys):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"```python\n(import gymnasium, envs.*?)```", text, re.S)
    assert block, "README lost its Python example"
    exec(compile(block.group(1), "README.md", "exec"), {})
    smoothed, kde, truth = capsys.readouterr().out.splitlines()
    assert f"{float(smoothed.split()[0]):.4g}" == "0.002058"  # the quick start's default answer, to its digits
    assert "5 of 2916 collide" in smoothed
    assert f"{float(kde.split()[0]):.4g}" == "0.003835"  # the paper's plain KDE, quoted throughout the docs
    assert f"{float(truth):.3g}" == "0.00191"


def test_the_package_lists_its_public_names():
    import scenario_risk

    assert scenario_risk.__all__ == sorted(scenario_risk._EXPORTS)
