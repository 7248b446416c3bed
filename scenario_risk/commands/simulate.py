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
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import envs

    params = [getattr(args, name) for name in PARAM_NAMES]
    X = envs.validate(params)
    if args.animation:
        from envs.animation import check_animation_path

        check_animation_path(args.animation)  # before any work: a bad name costs nothing
    out = {key: value[0].item() for key, value in envs.rollout(X).items()}
    if args.animation:
        from envs.animation import run_frames, save

        frames, captions, info = run_frames(params, progress=not args.quiet)
        save(frames, args.animation, captions, legend=info["legend"])
    if args.json:
        print(json.dumps(dict(zip(PARAM_NAMES, params), **out)))
    else:
        ttc = "inf (never on a collision course)" if out["min_ttc"] == float("inf") else f"{out['min_ttc']:.3f} s"
        print(", ".join(f"{n} {v:g} {PARAM_UNITS[n]}" for n, v in zip(PARAM_NAMES, params)))
        print(f"collision: {'yes' if out['collision'] else 'no'}; impact speed {out['impact_speed']:.3f} m/s; min TTC {ttc}")
        if args.animation:
            print(f"animation: {args.animation}")
    return 0
