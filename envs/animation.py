"""Pictures of one run of a scenario: frames from the highway-env renderer, saved as an animated GIF or a PNG strip."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import gymnasium
import numpy as np

from envs.fsm import FSM
from envs.observation import OBS_FIELDS


def _caption(obs: np.ndarray, info: dict) -> str:
    o = dict(zip(OBS_FIELDS, obs))
    text = (f"t = {info['time_s']:4.1f} s   gap {o['gap']:5.1f} m   lateral gap {max(o['lateral_gap'], 0):3.1f} m   "
            f"ego {o['ego_speed']:4.1f} m/s ({o['ego_accel']:+4.1f} m/s²)   other {o['other_speed']:4.1f} m/s")
    if info["collision"]:
        text += f"   COLLISION at {info['impact_speed']:.2f} m/s"
    return text


def run_frames(
    params, policy=None, every: int = 1, scenario: str = "cut-in"
) -> tuple[list[np.ndarray], list[str], dict]:
    """Run one scenario (default the cut-in) with `policy` (default the FSM; a driver name works too).

    Returns every `every`-th frame (H, W, 3) uint8 (the last one always), a caption per frame, the final info.
    """
    from envs.drivers import Driver
    from envs.scenarios import get_scenario

    env = gymnasium.make(get_scenario(scenario).env_id, render_mode="rgb_array")
    if isinstance(policy, str):
        policy = Driver(policy, scenario)
    policy = policy or FSM()
    obs, info = env.reset(options={"params": params})
    if hasattr(policy, "reset"):
        policy.reset(1)
    frames, captions, k = [env.render()], [_caption(obs, info)], 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(policy.act(obs[None, :])[0])
        k += 1
        if k % every == 0 or terminated or truncated:
            frames.append(env.render())
            captions.append(_caption(obs, info))
    env.close()
    return frames, captions, info


def _strip_figure(frames: list[np.ndarray], captions: list[str], rows: int):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pick = np.unique(np.linspace(0, len(frames) - 1, min(rows, len(frames))).round().astype(int))
    h, w = frames[0].shape[:2]
    fig, axes = plt.subplots(len(pick), 1, figsize=(w / 100, len(pick) * (h / 100 + 0.3)), squeeze=False)
    for ax, i in zip(axes[:, 0], pick):
        ax.imshow(frames[i])
        ax.set_title(captions[i], fontsize=8, loc="left", family="monospace")
        ax.set_axis_off()
    fig.tight_layout()
    return fig


def save(frames: list[np.ndarray], path: str | Path, captions: list[str] | None = None, fps: float = 10.0) -> Path:
    """Write frames as an animated GIF (.gif) or a captioned PNG strip of 6 moments (.png), whole or not at all."""
    import imageio.v3 as iio

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".png"):
        raise ValueError(f"animation file must end in .gif or .png, got {path.name!r}")
    fd, tmp = tempfile.mkstemp(suffix=suffix, dir=path.parent if path.parent.exists() else None)
    os.close(fd)
    try:
        if suffix == ".gif":
            iio.imwrite(tmp, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
        else:
            fig = _strip_figure(frames, captions or [""] * len(frames), rows=6)
            fig.savefig(tmp, format="png", dpi=100)
            import matplotlib.pyplot as plt

            plt.close(fig)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path
