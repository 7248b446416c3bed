"""Write an animated GIF or a PNG strip of one run of any R157 scenario with any built-in driver.

    python scripts/render_scenario.py cut-out 25 30 0.8 40 --driver cc_human --out cutout.png
    python scripts/render_scenario.py lead-braking 30 20 6 30 --driver reg157 --out braking.gif

The four numbers are the scenario's parameters in order (envs.scenarios.SCENARIOS[...].param_names, SI units).
Bad input: one line on stderr, exit status 2, no file written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from envs.animation import run_frames, save  # noqa: E402
from envs.drivers import DRIVERS  # noqa: E402
from envs.scenarios import SCENARIOS, get_scenario  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", choices=list(SCENARIOS))
    parser.add_argument("params", type=float, nargs=4, help="the scenario's four parameters, SI units")
    parser.add_argument("--driver", default="fsm", choices=list(DRIVERS))
    parser.add_argument("--out", default="scenario.gif", help=".gif (animated) or .png (strip)")
    parser.add_argument("--every", type=int, default=1, help="keep every k-th frame")
    args = parser.parse_args()
    try:
        get_scenario(args.scenario).validate(args.params)
        if Path(args.out).suffix.lower() not in (".gif", ".png"):
            raise ValueError(f"animation file must end in .gif or .png, got {Path(args.out).name!r}")
        frames, captions, info = run_frames(args.params, policy=args.driver, every=args.every, scenario=args.scenario)
        path = save(frames, args.out, captions, legend=info["legend"])
    except (ValueError, OSError) as err:
        print(f"render_scenario: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    print(f"{path}: {len(frames)} frames; collision {info['collision']}, impact speed "
          f"{info['impact_speed']:.3f} m/s, min TTC {info['min_ttc']:.3f} s")


if __name__ == "__main__":
    main()
