"""Write an animated GIF or a PNG strip of one cut-in with the FSM driving the ego.

    python scripts/render_cutin.py 30 20 0.8 12 --out cutin.gif      # ego, cut-in, lateral speed [m/s], gap [m]
"""

from __future__ import annotations

import argparse

from envs.animation import run_frames, save


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, unit in [("ego_speed", "m/s"), ("cutin_speed", "m/s"), ("lateral_speed", "m/s"), ("distance", "m")]:
        parser.add_argument(name, type=float, help=f"[{unit}]")
    parser.add_argument("--out", default="cutin.gif", help=".gif (animated) or .png (strip)")
    args = parser.parse_args()
    frames, captions, info = run_frames([args.ego_speed, args.cutin_speed, args.lateral_speed, args.distance])
    path = save(frames, args.out, captions, legend=info["legend"])
    print(f"{path}: {len(frames)} frames; collision {info['collision']}, impact speed "
          f"{info['impact_speed']:.3f} m/s, min TTC {info['min_ttc']:.3f} s")


if __name__ == "__main__":
    main()
