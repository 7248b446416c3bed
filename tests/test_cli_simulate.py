"""`scenario-risk simulate` and the pictures of one cut-in."""

from __future__ import annotations

import json
import subprocess
import sys

import imageio.v3 as iio
import pytest

from envs.animation import run_frames, save
from scenario_risk.cli import main


def test_simulate_prints_the_check_value(capsys):
    assert main(["simulate", "30", "20", "0.8", "12", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["collision"] is True and out["impact_speed"] == pytest.approx(3.935, abs=1e-6)


@pytest.mark.parametrize("args, word", [(["30", "20", "0", "12"], "lateral_speed"), (["30", "x", "1", "12"], "cutin_speed")])
def test_bad_parameters_exit_2_with_one_line(args, word):
    proc = subprocess.run([sys.executable, "-m", "scenario_risk", "simulate", *args], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and word in lines[0] and "Traceback" not in proc.stderr


def test_gif_and_png_strip(tmp_path):
    frames, captions, info = run_frames((30.0, 20.0, 0.8, 12.0))
    assert info["collision"] and "COLLISION" in captions[-1] and len(frames) == len(captions) == 21
    gif = save(frames, tmp_path / "cutin.gif", captions)
    assert iio.imread(gif, index=None).shape[0] == len(frames)
    png = save(frames, tmp_path / "cutin.png", captions)
    assert iio.imread(png).ndim == 3
    with pytest.raises(ValueError, match=r"\.gif or \.png"):
        save(frames, tmp_path / "cutin.mp4")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cutin.gif", "cutin.png"]  # no temporary left over


@pytest.mark.parametrize("text, value", [("10000", 10000), ("1e4", 10000), ("1_000", 1000), ("0", None), ("2.5", None),
                                         ("1e400", None), ("nan", None), ("ten", None)])
def test_whole_number_argument(text, value):
    import argparse

    from scenario_risk.commands.common import whole_number

    if value is None:
        with pytest.raises(argparse.ArgumentTypeError, match="whole number"):
            whole_number(1)(text)
    else:
        assert whole_number(1)(text) == value
