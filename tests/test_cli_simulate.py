"""`scenario-risk simulate` and the pictures of one cut-in."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from envs.animation import SCALE_BAR_M, run_frames, save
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


def _one_line_exit_2(argv):
    proc = subprocess.run([sys.executable, "-m", "scenario_risk", *argv], capture_output=True, text=True)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith(f"scenario-risk {argv[0]}: error: ")
    return lines[0]


def test_animation_into_a_missing_folder_or_under_a_file_is_one_line_and_writes_nothing(tmp_path):
    line = _one_line_exit_2(["simulate", "30", "20", "0.8", "12", "--animation", str(tmp_path / "no" / "such" / "c.png")])
    assert "does not exist" in line
    (tmp_path / "afile").write_text("x")
    line = _one_line_exit_2(["simulate", "30", "20", "0.8", "12", "--animation", str(tmp_path / "afile" / "c.gif")])
    assert "is a file, not a folder" in line
    line = _one_line_exit_2(["simulate", "30", "20", "0.8", "12", "--animation", str(tmp_path / "c.mp4")])
    assert ".gif or .png" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders; the os.access check is tested below")
def test_animation_into_a_read_only_folder_is_refused(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        line = _one_line_exit_2(["simulate", "30", "20", "0.8", "12", "--animation", str(folder / "c.png")])
        assert "no permission" in line and list(folder.iterdir()) == []
    finally:
        folder.chmod(0o755)


def test_animation_refuses_a_folder_the_os_says_is_not_writable(tmp_path, monkeypatch):
    from envs import animation

    real = os.access
    monkeypatch.setattr(animation.os, "access", lambda p, mode: False if Path(p) == tmp_path else real(p, mode))
    with pytest.raises(ValueError, match="no permission to write in folder"):
        animation.check_animation_path(tmp_path / "c.gif")


def test_pictures_have_ordinary_permissions_a_key_and_the_collision_marked(tmp_path):
    from envs.animation import Legend, annotate

    frames, captions, info = run_frames((30.0, 20.0, 0.8, 12.0))
    legend = info["legend"]
    assert isinstance(legend, Legend) and legend.px_per_m > 0 and legend.ego_rgb != legend.others[0][1]
    umask = os.umask(0o022)
    try:
        for name in ("c.gif", "c.png"):
            path = save(frames, tmp_path / name, captions, legend=legend)
            assert stat.S_IMODE(path.stat().st_mode) == 0o644
    finally:
        os.umask(umask)
    # the GIF: every frame captioned and keyed (taller than the render), same count
    gif = iio.imread(tmp_path / "c.gif", index=None)
    assert gif.shape[0] == len(frames) and gif.shape[1] > frames[0].shape[0]
    # a collision frame is outlined in red; a frame without one is not
    h, w = frames[0].shape[:2]
    crash = annotate(frames[-1], captions[-1], legend)
    calm = annotate(frames[0], captions[0], legend)
    red = np.array([220, 20, 20])
    assert (crash[24 + h // 2, 1] == red).all() and not (calm[24 + h // 2, 1] == red).all()
    # the key shows both vehicles' colours and a scale bar SCALE_BAR_M long at the renderer's scale
    band = calm[24 + h :]
    for rgb in (legend.ego_rgb, legend.others[0][1]):
        assert (band == np.array(rgb)).all(axis=2).sum() > 50
    dark = (band.max(axis=2) < 60)
    row = dark[dark.sum(axis=1).argmax()]
    runs = np.flatnonzero(np.diff(np.concatenate([[0], row.astype(int), [0]])))
    longest = max(b - a for a, b in zip(runs[::2], runs[1::2]))
    assert abs(longest - SCALE_BAR_M * legend.px_per_m) <= 3
    # the strip holds the collision moment (outlined) among its six
    strip = iio.imread(tmp_path / "c.png")
    assert ((strip[..., :3] == red).all(axis=2)).sum() > 4 * w


@pytest.mark.parametrize("scenario,params", [("lead-braking", ["25", "12", "6", "25"]), ("cut-out", ["25", "15", "1", "20"])])
@pytest.mark.parametrize("driver", ["fsm", "cc_human"])
def test_simulate_another_scenario_and_driver_is_the_rollout(scenario, params, driver, capsys, tmp_path):
    import numpy as np

    import envs

    png = tmp_path / "run.png"
    assert main(["simulate", *params, "--scenario", scenario, "--driver", driver, "--json", "--quiet",
                 "--animation", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    want = envs.rollout(np.array([[float(v) for v in params]]), scenario=scenario, controller=driver)
    assert out["scenario"] == scenario and out["driver"] == driver
    assert out["collision"] == bool(want["collision"][0]) and out["min_ttc"] == float(want["min_ttc"][0])
    assert iio.imread(png).ndim == 3


def test_simulate_names_the_scenarios_parameter_in_errors():
    proc = subprocess.run([sys.executable, "-m", "scenario_risk", "simulate", "25", "12", "x", "25", "--scenario",
                           "lead-braking"], capture_output=True, text=True)
    assert proc.returncode == 2 and "deceleration" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("scenario, values", [("cut-in", ["30", "20", "0.8"]), ("lead-braking", ["25", "12"]),
                                              ("cut-out", ["25", "15", "1", "20", "3"]), ("cut-in", [])])
def test_the_wrong_count_of_numbers_names_the_ones_expected(scenario, values):
    from envs.scenarios import get_scenario

    line = _one_line_exit_2(["simulate", *values, "--scenario", scenario])
    spec = get_scenario(scenario)
    expected = ", ".join(f"{n} [{u}]" for n, u in zip(spec.param_names, spec.units))
    assert line.endswith(f"simulate needs 4 numbers for {scenario}: {expected}; got {len(values)}"), line
