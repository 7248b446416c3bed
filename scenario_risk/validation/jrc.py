"""Agreement of our scenarios and drivers with the JRC reference code (github ec-jrc/JRC-FSM, EUPL-1.2).

The JRC code is not part of this project: the script copies its `utility/` modules from a local git snapshot (--jrc
PATH, a git dir or checkout; default: $JRC_FSM; e.g. `git clone https://github.com/ec-jrc/JRC-FSM`) into a temporary
folder and imports them from there. For each scenario x driver both define it draws random cases over the JRC sweep
ranges, runs the JRC model (its vehicles, `movement.control` and the model's check/react/distance functions, driven
the way its comparison_*.py loops drive them) beside `envs.rollout`, and prints the agreement rate of the collision
outcome with every disagreement classified.

    python scripts/validate/compare_jrc.py [--n 1000] [--seed 0] [--jrc PATH] [--check-harness]

Scenarios: our cut-in (scenario.md: starts at the nominal start), `cut-in-jrc` (envs/scenarios/cut_in_jrc/: the
JRC loop's cut-in, lateral-speed ramp included; the same JRC runs, on the same draws as the cut-in), cut-out and
lead braking. For the cut-in it also prints the agreement of three mappings of a JRC case onto our cut-in's
parameters (cut_in_mappings): can our cut-in reproduce the JRC's by a choice of parameters?

--check-harness first runs the JRC's own comparison loops (`run_loop`) on small grids and checks that the
per-case harness here reproduces their Crash column exactly.
"""

from __future__ import annotations

import argparse
import importlib
import os
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

import numpy as np


import envs
from envs.scenarios import DEFAULT_SCENARIO, get_scenario

JRC_FILES = ("global_parameters", "vehicle", "movement", "models", "fuzzy_functs",
             "comparison_cut_in", "comparison_cut_out", "comparison_car_following")
KMH = 3.6
DT = 0.1
STEPS = 350
L_M = 4.3
OBSTACLE_SHIFT_M = 0.35
"""The JRC's stationary vehicle keeps the vehicle default length 5 m (never set to 4.3): its rear bumper is
(5 - 4.3)/2 m nearer than front_distance says."""

OUR_DRIVERS = {"FSM": "fsm", "RSS": "rss", "CC_human_driver": "cc_human", "Reg157": "reg157"}
SCENARIOS = ("cut-in", "cut-in-jrc", "cut-out", "lead-braking")
DRAW_INDEX = {"cut-in": 0, "cut-in-jrc": 0, "cut-out": 1, "lead-braking": 2}
"""Seed index of each scenario's draws: the cut-in-jrc runs on the cut-in's draws (the same JRC cases)."""
JRC_CUT_IN = ("cut-in", "cut-in-jrc")
"""Our scenarios compared with the JRC cut-in loop."""


def load_jrc(path: str) -> types.ModuleType:
    """Copy the JRC `utility` modules into a temporary folder and import them as the package `utility`."""
    tmp = Path(tempfile.mkdtemp(prefix="jrc_fsm_"))
    pkg = tmp / "utility"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    git_dir = path if Path(path, "HEAD").exists() else None
    for name in JRC_FILES:
        rel = f"utility/{name}.py"
        if git_dir:
            text = subprocess.run(["git", f"--git-dir={git_dir}", "show", f"HEAD:{rel}"], check=True,
                                  capture_output=True, text=True).stdout
        else:
            text = Path(path, rel).read_text()
        (pkg / f"{name}.py").write_text(text)
    sys.path.insert(0, str(tmp))
    utility = importlib.import_module("utility")
    for name in JRC_FILES:
        importlib.import_module(f"utility.{name}")
    utility.tmp_dir = tmp
    return utility


class JRC:
    """One JRC run per call, driven as its comparison loops drive it (see docs/r157.md)."""

    def __init__(self, utility: types.ModuleType) -> None:
        self.mvt, self.md, self.gp = utility.movement, utility.models, utility.global_parameters
        md = self.md
        # check, react and initial distance per scenario (cut-in has no initial distance function)
        self.models = {
            "cut_in": {"FSM": (md.FSM_check_safety, md.FSM_react), "RSS": (md.RSS_check_safety, md.RSS_react),
                       "CC_human_driver": (md.CC_check_safety_cut_in, md.CC_react),
                       "Reg157": (md.Reg157_check_safety_cut_in, md.Reg157_react)},
            "follow": {"FSM": (md.FSM_check_safety, md.FSM_react, md.FSM_distance),
                       "RSS": (md.RSS_check_safety, md.RSS_react, md.RSS_distance),
                       "CC_human_driver": (md.CC_check_safety, md.CC_react, md.CC_distance),
                       # Reg157 is not in the comparison loops; one_case_*.py defines it so:
                       "Reg157": (md.Reg157_check_safety, md.Reg157_react, md.CC_distance)},
        }
        self.imaginary = self.mvt.create_profile_decel(np.array([42 + L_M, 0]), 0, 10, 10, 10)

    def initial_distance(self, model: str, speed_ms: float) -> float:
        return float(self.models["follow"][model][2](self.imaginary, speed_ms))

    def _sized(self, *vehicles) -> None:
        for v in vehicles:
            v.width, v.length = self.gp.width, self.gp.length

    def car_following(self, model: str, speed_kmh: float, decel: float, gap_offset: float = 0.0) -> bool:
        check, react, dist = self.models["follow"][model]
        v = speed_kmh / KMH
        gap = dist(self.imaginary, v) + gap_offset
        lead = self.mvt.create_profile_decel(np.array([gap + L_M, 0]), decel, v, STEPS, 10)
        ego = self.mvt.create_profile_decel(np.array([0, 0]), 0, v, STEPS, 10)
        self._sized(lead, ego)
        ego.cfs, ego.pfs = 0, 0
        for i in range(STEPS - 1):
            self.mvt.control(ego, lead, 10, check, react, i)
            if ego.speed_profile_long[i] == 0 or ego.crash:
                break
        return bool(ego.crash)

    def cut_out(self, model: str, speed_kmh: float, front_distance: float, lateral_speed: float,
                gap_offset: float = 0.0) -> tuple[bool, bool]:
        check, react, dist = self.models["follow"][model]
        v = speed_kmh / KMH
        start_c = np.array([dist(self.imaginary, v) + gap_offset + L_M, 4])
        stopped = self.mvt.create_profile_decel(np.array([start_c[0] + front_distance + L_M, 0]), 0, 0, STEPS, 10)
        lead = self.mvt.create_profile_cutting_in(start_c, v, -lateral_speed, STEPS, 10)
        lead.pos_profile_lat = lead.pos_profile_lat - 4
        ego = self.mvt.create_profile_decel(np.array([0, 0]), 0, v, STEPS, 10)
        self._sized(lead, ego)  # the stationary vehicle keeps the default size, as in the JRC loop
        ego.cfs, ego.pfs = 0, 0
        for i in range(STEPS - 1):
            gap_x = abs(stopped.pos_profile_long[i] - lead.pos_profile_long[i]) - stopped.length / 2 - lead.length / 2
            gap_y = abs(stopped.pos_profile_lat[i] - lead.pos_profile_lat[i]) - stopped.width / 2 - lead.width / 2
            if gap_x < 0 and gap_y < 0:
                lead.crash = True
                for arr in ("speed_profile_long", "speed_profile_lat"):
                    getattr(lead, arr)[i:] = 0
                lead.pos_profile_lat[i:] = lead.pos_profile_lat[i]
                lead.pos_profile_long[i:] = lead.pos_profile_long[i]
            if lead.crash:
                self.mvt.control(ego, lead, 10, check, react, i)
            elif lead.pos_profile_lat[i] < self.gp.wandering_zone:
                self.mvt.control(ego, stopped, 10, check, react, i)
            if ego.speed_profile_long[i] == 0:
                break
        return bool(ego.crash), bool(lead.crash)

    def cut_in(self, model: str, ego_kmh: float, cutin_kmh: float, lateral_speed: float, gap: float,
               prefix: bool = True) -> bool:
        check, react = self.models["cut_in"][model]
        vc, ve = cutin_kmh / KMH, ego_kmh / KMH
        start_c = np.array([gap + L_M, 1.6 + self.gp.width])
        cut = self.mvt.create_profile_cutting_in(start_c, vc, -lateral_speed, STEPS, 10)
        ego = self.mvt.create_profile_cutting_in(np.array([0, 0]), ve, 0, STEPS, 10)
        ego.large_TTC = False
        # The JRC loop prepends the lateral speed's ramp-up (1.5 m/s^2) before the nominal start, both vehicles
        # at constant longitudinal speed, ending on the nominal start positions.
        ramp = np.arange(0, -lateral_speed, -1.5 / 10) if prefix else np.zeros(0)
        n_pre = len(ramp)

        def prepend(v_lon, v_lat, start):
            lat_pos = np.append(np.cumsum(-v_lat[::-1] / 10)[::-1] + start[1], start[1])
            lon_pos = np.append(np.cumsum(-np.full(n_pre, v_lon)[::-1] / 10)[::-1] + start[0], start[0])
            return lon_pos, lat_pos

        lon, lat = prepend(vc, ramp, start_c)
        cut.speed_profile_long = np.append(np.full(n_pre + 1, vc), cut.speed_profile_long)
        cut.speed_profile_lat = np.append(np.append(ramp, [-lateral_speed]), cut.speed_profile_lat)
        cut.pos_profile_long = np.append(lon, cut.pos_profile_long)
        cut.pos_profile_lat = np.append(lat, cut.pos_profile_lat)
        lon, lat = prepend(ve, np.zeros(n_pre), np.array([0.0, 0.0]))
        ego.speed_profile_long = np.append(np.full(n_pre + 1, ve), ego.speed_profile_long)
        ego.speed_profile_lat = np.append(np.zeros(n_pre + 1), ego.speed_profile_lat)
        ego.pos_profile_long = np.append(lon, ego.pos_profile_long)
        ego.pos_profile_lat = np.append(lat, ego.pos_profile_lat)
        self._sized(cut, ego)
        for i in range(STEPS + n_pre):
            ego.cfs, ego.pfs = 0, 0
            self.mvt.control(ego, cut, 10, check, react, i)
            if ego.large_TTC:
                break
        self.last_large_ttc = bool(ego.large_TTC)
        return bool(ego.crash)


# ---------------------------------------------------------------- random draws over the JRC sweep ranges

def draw_cases(scenario: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """JRC-side parameters, uniform over the JRC sweep ranges (speeds 10-130 km/h)."""
    if scenario == "lead-braking":  # speed [km/h], deceleration [g] (comparison_car_following: 12..128, 0.05..0.95)
        return np.column_stack([rng.uniform(10, 130, n), rng.uniform(0.05, 0.95, n)])
    if scenario == "cut-out":  # speed [km/h], front distance [m], lateral speed [m/s] (10..130, 2..152, 0.1..2.9)
        return np.column_stack([rng.uniform(10, 130, n), rng.uniform(2, 152, n), rng.uniform(0.1, 2.9, n)])
    # cut-in and cut-in-jrc: ego [km/h] 10..130, cut-in 10..ego-10 [km/h], lateral speed 0.1..1.7 [m/s], gap 1..120 m
    ego = rng.uniform(20, 130, n)
    return np.column_stack([ego, rng.uniform(10, ego - 10), rng.uniform(0.1, 1.7, n), rng.uniform(1, 120, n)])


def ours_params(scenario: str, jrc: JRC, model: str, cases: np.ndarray) -> np.ndarray:
    """Our parameter rows for the JRC cases: the JRC's initial gap becomes `gap`."""
    v = cases[:, 0] / KMH
    if scenario in JRC_CUT_IN:  # the JRC's loop variables, in SI units
        return np.column_stack([v, cases[:, 1] / KMH, cases[:, 2], cases[:, 3]])
    gap = np.array([jrc.initial_distance(model, s) for s in v])
    if scenario == "lead-braking":  # the JRC lead brakes to standstill: speed_drop = speed
        return np.column_stack([v, gap, cases[:, 1] * jrc.gp.g, v])
    return np.column_stack([v, gap, cases[:, 2], cases[:, 1] - OBSTACLE_SHIFT_M])


def run_jrc(scenario: str, jrc: JRC, model: str, cases: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ego crash, lead crash) per case; the second is only meaningful for the cut-out."""
    crash, lead_crash = np.zeros(len(cases), bool), np.zeros(len(cases), bool)
    for i, c in enumerate(cases):
        if scenario == "lead-braking":
            crash[i] = jrc.car_following(model, c[0], c[1] * jrc.gp.g)
        elif scenario == "cut-out":
            crash[i], lead_crash[i] = jrc.cut_out(model, c[0], c[1], c[2])
        else:
            crash[i] = jrc.cut_in(model, *c)
    return crash, lead_crash


def ramp_steps(lateral_speed: np.ndarray) -> np.ndarray:
    """Steps of the JRC's lateral-speed ramp before its nominal start: len(np.arange(0, -lat, -1.5 / 10))."""
    return np.array([len(np.arange(0, -lat, -1.5 / 10)) for lat in np.asarray(lateral_speed, dtype=float)])


def cut_in_mappings(cases: np.ndarray) -> dict[str, np.ndarray]:
    """JRC cut-in cases (km/h, km/h, m/s, m) mapped onto our cut-in's parameters, three ways.

    nominal start: our start = the JRC's nominal start (y = 3.5 m, full lateral speed reached, gap = long_dist),
        where the two scenarios coincide (compare_jrc's mapping);
    ramp start, gap: our start = the JRC's first step (ramp start): the gap then, long_dist + (v_e - v_c) n dt;
    ramp start, gap and lane entry: as the previous, with the lateral speed that brings our vehicle to the ego
        lane's edge (lateral overlap, y = 1.9 m) at the JRC's time, 1.6 / (n dt + 1.6 / lat).
    """
    ve, vc, lat, gap = cases[:, 0] / KMH, cases[:, 1] / KMH, cases[:, 2], cases[:, 3]
    n = ramp_steps(lat)
    gap_at_ramp_start = gap + (ve - vc) * n * DT
    lane_edge_m = 1.6  # from the adjacent lane centre (3.5 m) to lateral overlap (1.9 m)
    same_entry = lane_edge_m / (n * DT + lane_edge_m / lat)
    return {
        "nominal start": np.column_stack([ve, vc, lat, gap]),
        "ramp start, gap": np.column_stack([ve, vc, lat, gap_at_ramp_start]),
        "ramp start, gap and lane entry": np.column_stack([ve, vc, same_entry, gap_at_ramp_start]),
    }


CLASSES = {
    "prefix": "cut-in: the JRC starts the cut-in vehicle further out, its lateral speed ramping up at 1.5 m/s^2 "
              "before the nominal start (y = 3.5 m), and the driver already reacts to it there; without that "
              "prefix the JRC gives our outcome (our cut-in starts at 3.5 m with the full lateral speed, "
              "scenario.md)",
    "knife-edge": "the driver's initial gap is exactly its own safe distance (the JRC's *_distance), where its "
                  "check is 0 up to rounding: the JRC's positions (cumulative sums) put it 1e-16 on the unsafe "
                  "side, so its reaction starts one step earlier; with the JRC gap 1e-9 m larger the JRC gives "
                  "our outcome",
    "rounding": "cut-in-jrc: the JRC case with long_dist 1e-9 m larger or smaller gives our outcome (the JRC's "
                "positions are cumulative sums, ours stepwise: they differ by about 1e-15 m)",
    "unexplained": "not one of the above",
}


def _prefix(jrc: JRC, model: str, case: np.ndarray, ours: bool) -> str | None:
    return "prefix" if jrc.cut_in(model, *case, prefix=False) == ours else None


def _rounding(jrc: JRC, model: str, case: np.ndarray, ours: bool) -> str | None:
    for offset in (1e-9, -1e-9):
        if jrc.cut_in(model, case[0], case[1], case[2], case[3] + offset) == ours:
            return "rounding"
    return None


def _following_knife_edge(jrc: JRC, model: str, case: np.ndarray, ours: bool) -> str | None:
    return "knife-edge" if jrc.car_following(model, case[0], case[1] * jrc.gp.g, gap_offset=1e-9) == ours else None


def _cut_out_knife_edge(jrc: JRC, model: str, case: np.ndarray, ours: bool) -> str | None:
    return "knife-edge" if jrc.cut_out(model, *case, gap_offset=1e-9)[0] == ours else None


EXPLANATIONS = {"cut-in": _prefix, "cut-in-jrc": _rounding, "lead-braking": _following_knife_edge,
                "cut-out": _cut_out_knife_edge}
"""The known difference each scenario's disagreements are tried against (CLASSES): a rerun without it."""


def classify(scenario: str, jrc: JRC, model: str, case: np.ndarray, ours: bool) -> str:
    """Which known difference explains a disagreement: rerun the JRC case without that difference."""
    return EXPLANATIONS.get(scenario, _cut_out_knife_edge)(jrc, model, case, ours) or "unexplained"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000, help="random cases per scenario x driver")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jrc", default=os.environ.get("JRC_FSM", ""),
                        help="JRC-FSM git dir or checkout (default: $JRC_FSM)")
    parser.add_argument("--scenarios", default=",".join(SCENARIOS))
    parser.add_argument("--drivers", default=",".join(OUR_DRIVERS))
    parser.add_argument("--check-harness", action="store_true")
    args = parser.parse_args()
    if not args.jrc or not Path(args.jrc).exists():
        where = f"not found at {args.jrc}" if args.jrc else "not given"
        print(f"JRC reference code {where}: pass --jrc PATH or set JRC_FSM (a clone of github.com/ec-jrc/JRC-FSM)",
              file=sys.stderr)
        raise SystemExit(2)
    jrc = JRC(load_jrc(args.jrc))
    if args.check_harness:
        check_harness(jrc)
    print(f"JRC reference: {args.jrc} (commit {jrc_commit(args.jrc)}); {args.n} random cases per scenario x driver, "
          f"seed {args.seed}")
    total_agree = total = 0
    counts: dict[str, int] = {}
    scenarios, drivers = args.scenarios.split(","), args.drivers.split(",")
    unknown = [s for s in scenarios if s not in DRAW_INDEX] + [d for d in drivers if d not in OUR_DRIVERS]
    if unknown:
        print(f"unknown scenario or driver {unknown[0]!r}: scenarios {', '.join(SCENARIOS)}; drivers "
              f"{', '.join(OUR_DRIVERS)}", file=sys.stderr)
        raise SystemExit(2)
    for scenario in scenarios:
        for model in drivers:
            rng = np.random.default_rng([args.seed, DRAW_INDEX[scenario], list(OUR_DRIVERS).index(model)])
            cases = draw_cases(scenario, args.n, rng)
            t0 = time.perf_counter()
            ref, lead_crash = run_jrc(scenario, jrc, model, cases)
            t_jrc = time.perf_counter() - t0
            X = ours_params(scenario, jrc, model, cases)
            valid = get_scenario(scenario).is_valid(X)
            out = envs.rollout(X[valid], scenario=scenario, controller=OUR_DRIVERS[model])
            ours = np.zeros(len(cases), bool)
            ours[valid] = out["collision"]
            agree = (ours == ref) & valid
            total_agree += agree.sum()
            total += valid.sum()
            print(f"\n{scenario:<13} {model:<16} agreement {agree.sum()}/{valid.sum()} = "
                  f"{agree.sum() / valid.sum():.2%}  (JRC collides in {ref[valid].sum()}, we in {ours[valid].sum()}; "
                  f"JRC {t_jrc:.1f} s)" + (f"; {(~valid).sum()} cases outside our valid set" if (~valid).any() else ""))
            for i in np.flatnonzero(valid & ~agree):
                label = classify(scenario, jrc, model, cases[i], ours[i])
                counts[label] = counts.get(label, 0) + 1
                print(f"    disagree ({label}): JRC case {np.round(cases[i], 4).tolist()} -> ours "
                      f"{np.round(X[i], 4).tolist()}: JRC crash {ref[i]}, ours {ours[i]}"
                      + (f", JRC lead hits obstacle {lead_crash[i]}" if scenario == "cut-out" else ""))
            if scenario == DEFAULT_SCENARIO:  # envs.rollout's default below: the mappings onto our cut-in
                for name, X_mapped in cut_in_mappings(cases).items():
                    mapped = envs.rollout(X_mapped, controller=OUR_DRIVERS[model])["collision"]
                    print(f"    mapping '{name}' of the JRC case onto our cut-in: agreement "
                          f"{(mapped == ref).sum()}/{len(ref)} = {(mapped == ref).mean():.2%} (we collide in "
                          f"{mapped.sum()})")
    print(f"\nall scenario x driver pairs: agreement {total_agree}/{total} = {total_agree / total:.2%}")
    print("disagreements by class:" + ("" if counts else " none"))
    for label, count in counts.items():
        print(f"  {label}: {count}: {CLASSES[label]}")


def jrc_commit(path: str) -> str:
    try:
        return subprocess.run(["git", f"--git-dir={path}", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (subprocess.CalledProcessError, FileNotFoundError):
        return "unknown"


def check_harness(jrc: JRC) -> None:
    """Run the JRC's own comparison loops on small grids and compare their Crash column with the harness here."""
    import pandas as pd

    class _Grid:
        """numpy seen through the JRC module: np.arange on the sweep grids returns the small grid given."""

        def __init__(self, grids):
            self._grids = grids

        def __getattr__(self, name):
            return getattr(np, name)

        def arange(self, *a):
            return self._grids.get(tuple(float(x) for x in a), None) if tuple(float(x) for x in a) in self._grids \
                else np.arange(*a)

    util = sys.modules["utility"]
    cwd = os.getcwd()
    os.chdir(util.tmp_dir)
    os.makedirs("results", exist_ok=True)
    try:
        cf = util.comparison_car_following
        cf.np = _Grid({(0.05, 1.0, 0.05): np.array([0.2, 0.55, 0.9]), (12.0, 130.0, 2.0): np.array([30, 76, 124])})
        cf.run_loop()
        bad = 0
        for model in ("FSM", "CC_human_driver", "RSS"):
            df = pd.read_csv(f"results/car_following/{model}_car_following.csv")
            mine = [jrc.car_following(model, v, d * jrc.gp.g) for d, v in zip(df.max_deceleration, df.velocity)]
            bad += int(np.sum(np.array(mine) != df.Crash.to_numpy()))
        print(f"harness check, car following: {len(df) * 3} JRC loop cases, {bad} differ")
        co = util.comparison_cut_out
        co.np = _Grid({(10.0, 132.0, 10.0): np.array([40, 90, 130]), (2.0, 152.0, 5.0): np.array([7, 42, 97]),
                       (0.1, 3.1, 0.2): np.array([0.3, 1.1, 2.5])})
        try:
            co.run_loop()
        except SystemExit:
            pass
        bad = 0
        for model in ("FSM", "CC_human_driver", "RSS"):
            df = pd.read_csv(f"results/cut_out/{model}_cut_out.csv")
            mine = [jrc.cut_out(model, v, d, -lat)[0]
                    for v, d, lat in zip(df.velocity, df.front_distance, df.lateral_velocities)]
            bad += int(np.sum(np.array(mine) != df.Crash.to_numpy()))
        print(f"harness check, cut-out: {len(df) * 3} JRC loop cases, {bad} differ")
        ci = util.comparison_cut_in
        ci.np = _Grid({(1.0, 60.0, 1.0): np.array([4, 15, 33]), (0.0, 1.8, 0.1): np.array([0.3, 0.9, 1.6])})
        ci.run_loop("low")
        bad = n = 0
        for model in OUR_DRIVERS:
            for ego in (20, 40, 60):
                for cut in range(10, ego, 10):
                    df = pd.read_csv(f"results/cut_in_low_speed/{model}_{ego}_{cut}.csv")
                    mine = [jrc.cut_in(model, ego, cut, lat, d) for d, lat in zip(df.long_dist, df.lat_vel)]
                    bad += int(np.sum(np.array(mine) != df.Crash.to_numpy()))
                    n += len(df)
        print(f"harness check, cut-in (low speeds, ego 20/40/60 km/h): {n} JRC loop cases, {bad} differ")
    finally:
        os.chdir(cwd)


if __name__ == "__main__":
    main()
