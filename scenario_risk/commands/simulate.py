"""`scenario-risk simulate`: one cut-in with the FSM, its outcome, and optionally a picture of it."""

from __future__ import annotations

import argparse
import json

from envs.params import PARAM_NAMES, PARAM_UNITS


def register(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="simulate one cut-in with the FSM and print its outcome")
    for name in PARAM_NAMES:
        p.add_argument(name, type=float, help=f"{name} [{PARAM_UNITS[name]}]")
    p.add_argument("--animation", metavar="FILE", help="also write the run as an animated .gif or a .png strip")
    p.add_argument("--json", action="store_true", help="print the outcome as one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import envs

    params = [getattr(args, name) for name in PARAM_NAMES]
    out = {key: value[0].item() for key, value in envs.rollout(envs.validate(params)).items()}
    if args.animation:
        from envs.animation import run_frames, save

        if not args.animation.lower().endswith((".gif", ".png")):
            raise ValueError(f"--animation must end in .gif or .png, got {args.animation!r}")
        frames, captions, _ = run_frames(params)
        save(frames, args.animation, captions)
    if args.json:
        print(json.dumps(dict(zip(PARAM_NAMES, params), **out)))
    else:
        ttc = "inf (never on a collision course)" if out["min_ttc"] == float("inf") else f"{out['min_ttc']:.3f} s"
        print(", ".join(f"{n} {v:g} {PARAM_UNITS[n]}" for n, v in zip(PARAM_NAMES, params)))
        print(f"collision: {'yes' if out['collision'] else 'no'}; impact speed {out['impact_speed']:.3f} m/s; min TTC {ttc}")
        if args.animation:
            print(f"animation: {args.animation}")
    return 0
