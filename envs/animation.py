"""Pictures of one run of a scenario (the cut-in by default): highway-env frames with captions, a legend, the direction of travel and a scale bar,
saved as an animated GIF or a PNG strip of six moments (the collision frame always among them, outlined in red).
The vehicles' names in captions and key are the scenario's (envs.scenarios: `other_vehicles`, `perceived`).

The view follows the ego; traffic drives from left to right. Files are written whole or not at all, with the
permissions of an ordinary new file (0666 minus the umask: 0644 under the usual 022), never mkstemp's 0600.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import gymnasium
import numpy as np

from envs.fsm import FSM
from envs.observation import OBS_FIELDS

SCALE_BAR_M = 10.0
"""Length of the scale bar drawn under every frame [m]."""

_COLLISION_RGB = (220, 20, 20)
_BAND_RGB = (255, 255, 255)
_TEXT_RGB = (20, 20, 20)


@dataclass(frozen=True)
class Legend:
    """What a frame needs for its key: the renderer's scale [px/m], the ego's name and colour (RGB), and the name
    and colour of each vehicle beside it (`others`, the scenario's `other_vehicles`)."""

    px_per_m: float = 9.0
    ego_rgb: tuple[int, int, int] = (50, 200, 0)
    ego_name: str = "ego (the system under test)"
    others: tuple[tuple[str, tuple[int, int, int]], ...] = (("other vehicle", (200, 60, 60)),)


def system_name(policy) -> str:
    """The name of the system under test in a key: a built-in driver's label ("rss" -> "RSS", "cc_human" -> "CC
    human"), else the policy's `name` attribute, else its class name."""
    from envs.drivers import DRIVER_LABELS, Driver

    if isinstance(policy, str) and policy in DRIVER_LABELS:
        return DRIVER_LABELS[policy]
    if isinstance(policy, Driver):
        return DRIVER_LABELS[policy.name]
    return str(getattr(policy, "name", None) or type(policy).__name__)


def caption(obs: np.ndarray, info: dict, perceived: str) -> str:
    """The caption of one frame: time, what the ego perceives (the gaps to the `perceived` vehicle and its speed,
    or that it perceives none: infinite gap), the ego's speed and acceleration, and the collision if any.

    obs: the env's observation (OBS_FIELDS first); info: its step info (time_s, collision, impact_speed)."""
    o = dict(zip(OBS_FIELDS, obs))
    ego = f"ego {o['ego_speed']:4.1f} m/s ({o['ego_accel']:+4.1f} m/s²)"
    if np.isfinite(o["gap"]):
        seen = (f"bumper gap {o['gap']:5.1f} m   lateral gap {max(o['lateral_gap'], 0):3.1f} m   {ego}   "
                f"{perceived} {o['other_speed']:4.1f} m/s")
    else:  # nothing perceived: no gap to print, and no speed (the observation's 0 is a placeholder)
        seen = f"ego perceives no vehicle ahead   {ego}"
    text = f"t = {info['time_s']:4.1f} s   {seen}"
    if info["collision"]:
        text += f"   COLLISION at {info['impact_speed']:.2f} m/s"
    return text


def run_frames(
    params, policy=None, every: int = 1, progress: bool = False, scenario: str = "cut-in", system: str | None = None
) -> tuple[list[np.ndarray], list[str], dict]:
    """Run one scenario (default the cut-in) with `policy` (default the FSM; a driver name works too).

    Returns every `every`-th frame (H, W, 3) uint8 (the last one always), a caption per frame, and the final
    info, with "legend" (a `Legend`: the renderer's scale, the vehicles' names from the scenario's spec and their
    colours) added. system: the system under test's name in the key (default `system_name(policy)`).
    progress: a bar over the steps on stderr, shown only when stderr is a terminal (tqdm's disable=None).
    """
    from tqdm.auto import tqdm

    from envs.drivers import Driver
    from envs.physics import HORIZON_STEPS
    from envs.scenarios import get_scenario

    spec = get_scenario(scenario)
    env = gymnasium.make(spec.env_id, render_mode="rgb_array")
    if isinstance(policy, str):
        policy = Driver(policy, scenario)
    bar = tqdm(total=HORIZON_STEPS, desc="rendering", unit="step", leave=False, disable=None if progress else True)
    policy = policy or FSM()
    obs, info = env.reset(options={"params": params})
    base = env.unwrapped
    others = base.road.vehicles[1:]
    if len(others) != len(spec.other_vehicles):
        raise RuntimeError(f"{spec.name}: the env has {len(others)} vehicles beside the ego, the spec names "
                           f"{len(spec.other_vehicles)} ({', '.join(spec.other_vehicles)})")
    legend = Legend(px_per_m=float(base.config["scaling"]), ego_rgb=tuple(base.vehicle.color),
                    ego_name=f"ego ({system or system_name(policy)}, the system under test)",
                    others=tuple((name, tuple(v.color)) for name, v in zip(spec.other_vehicles, others)))
    if hasattr(policy, "reset"):
        policy.reset(1)
    frames, captions, k = [env.render()], [caption(obs, info, spec.perceived)], 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(policy.act(obs[None, :])[0])
        k += 1
        bar.update(1)
        if k % every == 0 or terminated or truncated:
            frames.append(env.render())
            captions.append(caption(obs, info, spec.perceived))
    bar.close()
    env.close()
    if not info["collision"]:  # say why the strip stops: the outcome is settled, or the horizon is reached
        ttc = "inf" if not np.isfinite(info["min_ttc"]) else f"{info['min_ttc']:.2f} s"
        captions[-1] += f"   END: no collision (min TTC {ttc})"
    return frames, captions, dict(info, legend=legend)


def _font(size: int, bold: bool = False):
    from matplotlib import font_manager
    from PIL import ImageFont

    path = font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans", weight="bold" if bold else "normal"))
    return ImageFont.truetype(path, size)


def annotate(frame: np.ndarray, caption: str, legend: Legend | None = None, key: bool = True) -> np.ndarray:
    """One frame made readable on its own: the caption above; below (key=True), the legend naming every vehicle,
    the direction of travel and a scale bar of SCALE_BAR_M metres (at the renderer's scale). A collision frame (its
    caption says COLLISION) gets a red outline and a red caption. Returns a new (H', W, 3) uint8 image."""
    from PIL import Image, ImageDraw

    pad = 6
    legend = legend or Legend()
    h, w = frame.shape[:2]
    small, bold = _font(12), _font(12, bold=True)
    vehicles = ((legend.ego_name, legend.ego_rgb), *legend.others)
    label = f"{SCALE_BAR_M:g} m (view follows the ego)"
    bar = int(round(SCALE_BAR_M * legend.px_per_m))
    names_w = sum(28 + int(small.getlength(name)) + 22 for name, _ in vehicles)
    travel_w = int(small.getlength("direction of travel")) + 6 + 40
    scale_w = bar + 8 + int(small.getlength(label))
    one_row = pad + names_w + travel_w + 16 + scale_w + pad <= w  # else the arrow and the scale bar on a 2nd row
    top, bottom = 24, (26 if one_row else 46) if key else 0
    collision = "COLLISION" in caption
    img = Image.new("RGB", (w, h + top + bottom), _BAND_RGB)
    img.paste(Image.fromarray(np.ascontiguousarray(frame[..., :3])), (0, top))
    draw = ImageDraw.Draw(img)
    draw.text((pad, 5), caption, fill=_COLLISION_RGB if collision else _TEXT_RGB, font=bold if collision else small)
    if collision:
        draw.rectangle([0, top, w - 1, top + h - 1], outline=_COLLISION_RGB, width=4)
    if not key:
        return np.asarray(img)
    y = top + h + 7
    x = pad
    for name, rgb in vehicles:
        draw.rectangle([x, y, x + 22, y + 10], fill=tuple(int(c) for c in rgb), outline=(60, 60, 60))
        draw.text((x + 28, y - 2), name, fill=_TEXT_RGB, font=small)
        x += 28 + int(small.getlength(name)) + 22
    if not one_row:
        x, y = pad, y + 20
    # direction of travel: an arrow pointing right
    draw.text((x, y - 2), "direction of travel", fill=_TEXT_RGB, font=small)
    x += int(small.getlength("direction of travel")) + 6
    draw.line([x, y + 5, x + 34, y + 5], fill=_TEXT_RGB, width=2)
    draw.polygon([(x + 40, y + 5), (x + 32, y), (x + 32, y + 10)], fill=_TEXT_RGB)
    # scale bar, right-aligned
    x1 = w - pad - int(small.getlength(label)) - 8
    x0 = x1 - bar
    draw.line([x0, y + 5, x1, y + 5], fill=_TEXT_RGB, width=2)
    draw.line([x0, y, x0, y + 10], fill=_TEXT_RGB, width=2)
    draw.line([x1, y, x1, y + 10], fill=_TEXT_RGB, width=2)
    draw.text((x1 + 8, y - 2), label, fill=_TEXT_RGB, font=small)
    return np.asarray(img)


def _strip(frames: list[np.ndarray], captions: list[str], legend: Legend | None, rows: int) -> np.ndarray:
    """rows moments, evenly spaced, the first and the last (the collision, if any) always included."""
    pick = np.unique(np.linspace(0, len(frames) - 1, min(rows, len(frames))).round().astype(int))
    crash = [i for i, c in enumerate(captions) if "COLLISION" in c]
    if crash and crash[0] not in pick:
        pick = np.unique(np.append(pick[:-1], crash[0]))
    parts = [annotate(frames[i], captions[i], legend, key=(j == 0)) for j, i in enumerate(pick)]  # one key, on top
    gap = np.full((8, parts[0].shape[1], 3), 255, dtype=np.uint8)
    return np.concatenate([p for part in parts for p in (part, gap)][:-1])


def _check_target(path: Path) -> None:
    folder = path.parent
    if not folder.exists():
        raise ValueError(f"{path}: folder {folder} does not exist (create it first)")
    if not folder.is_dir():
        raise ValueError(f"{path}: {folder} is a file, not a folder")
    if path.is_dir():
        raise ValueError(f"{path}: is a folder; the animation must be a file name")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"{path}: no permission to write in folder {folder}")


def check_animation_path(path: str | os.PathLike) -> Path:
    """Refuse an animation file name that cannot be written (suffix, folder, permission): ValueError naming it."""
    path = Path(path)
    if path.suffix.lower() not in (".gif", ".png"):
        raise ValueError(f"animation file must end in .gif or .png, got {path.name!r}")
    _check_target(path)
    return path


def save(frames: list[np.ndarray], path: str | os.PathLike, captions: list[str] | None = None, fps: float = 10.0,
         legend: Legend | None = None) -> Path:
    """Write frames as an animated GIF (.gif, every frame captioned, the last held 2 s) or a PNG strip of 6
    moments (.png), each with the legend, direction of travel and scale bar; whole or not at all.

    legend: from `run_frames`' info["legend"] (default: the env's standard scale and colours).
    """
    import imageio.v3 as iio

    path = check_animation_path(path)
    suffix = path.suffix.lower()
    captions = captions if captions is not None else [""] * len(frames)
    if len(captions) != len(frames) or not frames:
        raise ValueError(f"need one caption per frame and at least one frame, got {len(frames)} frames and "
                         f"{len(captions)} captions")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        if suffix == ".gif":
            images = np.stack([annotate(f, c, legend) for f, c in zip(frames, captions)])
            duration = [1000.0 / fps] * (len(images) - 1) + [2000.0]
            iio.imwrite(tmp, images, extension=".gif", duration=duration, loop=0)
        else:
            iio.imwrite(tmp, _strip(frames, captions, legend, rows=6), extension=".png")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path
