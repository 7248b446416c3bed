"""Scenarios per second of the three ways to simulate the cut-in with the FSM, measured side by side.

(a) the highway-env env stepped one scenario at a time, (b) the native vector env stepped with the FSM policy,
(c) the fused `envs.rollout`, (d) the vector env driven by a user's numpy policy; on one random mixed parameter set (collisions and near misses). Also checks that
(c) agrees with (a) on every vector, and runs 10^7 scenarios in chunks while recording peak memory. Every
contender is timed the same way: the best of --repeat runs on the same set, after one untimed warm-up call.
Then every R157 scenario x built-in driver: `envs.rollout` against its single highway-env env, side by side; and
lead braking with a braking profile at d = 4, 8, 12, 20 (K = 0, 4, 8, 16 coefficients) for every driver.

    python scripts/bench/bench_simulation.py [--n 5000] [--repeat 3] [--big 10000000] [--seed 0] [--r157-n 200000] [--r157-single 300]
    python scripts/bench/bench_simulation.py --profile-only [--profile-n 200000]     # the d = 4 ... 20 table alone
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time
import tracemalloc

import gymnasium
import numpy as np

import envs
from envs.scenarios.cut_in.env import run_episodes
from envs.fsm import FSM


def mixed_cutins(rng: np.random.Generator, n: int, block: int = 1_000_000) -> np.ndarray:
    """n valid cut-ins (n, 4), filled block by block so that a large set costs no more than its own memory."""
    X = np.empty((n, 4))
    for start in range(0, n, block):
        m = min(block, n - start)
        ego = rng.uniform(8.0, 40.0, m)
        X[start : start + m, 0] = ego
        X[start : start + m, 1] = np.clip(ego + rng.normal(-3.0, 6.0, m), 0.0, None)
        X[start : start + m, 2] = rng.uniform(0.15, 2.5, m)
        X[start : start + m, 3] = rng.uniform(0.5, 60.0, m)
    return X


def mixed_params(scenario: str, rng: np.random.Generator, n: int) -> np.ndarray:
    """n valid parameter rows of a scenario, mixing collisions and misses for every built-in driver; the braking
    profiles: lead braking's rows with the profile world's coefficients given them."""
    if scenario in ("cut-in", "cut-in-jrc"):
        return mixed_cutins(rng, n)
    v = rng.uniform(5.0, 36.0, n)
    if scenario.startswith("lead-braking-k"):
        return with_profile(mixed_params("lead-braking", rng, n), int(scenario.removeprefix("lead-braking-k")), rng)
    if scenario == "lead-braking":
        return np.column_stack([v, rng.uniform(2.0, 70.0, n), rng.uniform(1.0, 9.5, n), rng.uniform(2.0, 40.0, n)])
    return np.column_stack([v, rng.uniform(2.0, 70.0, n), rng.uniform(0.1, 3.0, n), rng.uniform(1.0, 150.0, n)])


def with_profile(X: np.ndarray, K: int, rng: np.random.Generator) -> np.ndarray:
    """Lead-braking rows (n, 4) with K braking-profile coefficients drawn from the profile world's conditional law
    given them (scenario_risk.data.scenarios.lead_braking.profile_world); the deceleration clipped into its support (0, 10) m/s^2."""
    from scenario_risk.data.scenarios.lead_braking.profile_world import ProfileWorld

    if K == 0:
        return X
    base = X.copy()
    base[:, 2] = np.minimum(base[:, 2], 9.9)
    w = ProfileWorld(K)
    location, scale = w.location_scale(base)
    eps = rng.standard_normal((len(X), K))
    return np.column_stack([X, location + scale[:, None] * (eps @ np.linalg.cholesky(w.covariance).T)])


def single_env_rate(scenario: str, driver: str, X: np.ndarray) -> tuple[float, dict[str, np.ndarray]]:
    """Scenarios/s of the highway-env env of a scenario, one run at a time, with a built-in driver."""
    from envs.drivers import Driver
    from envs.scenarios import get_scenario

    env = gymnasium.make(get_scenario(scenario).env_id)
    policy = Driver(driver, scenario)
    out = {"collision": [], "min_ttc": [], "impact_speed": []}
    t0 = time.perf_counter()
    for params in X:
        obs, info = env.reset(options={"params": params})
        policy.reset(1)
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy.act(obs)[0])
        for key in out:
            out[key].append(info[key])
    rate = len(X) / (time.perf_counter() - t0)
    env.close()
    return rate, {key: np.array(v) for key, v in out.items()}


def cpu_per_run_us(scenario: str, driver: str, X: np.ndarray) -> float:
    """CPU time per run [us] of envs.rollout on one thread (best of 3): what the load of other jobs changes least."""
    import numba

    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        best = np.inf
        for _ in range(3):
            t0 = time.process_time()
            envs.rollout(X, scenario=scenario, controller=driver)
            best = min(best, time.process_time() - t0)
    finally:
        numba.set_num_threads(threads)
    return 1e6 * best / len(X)


def run_lengths(scenario: str, driver: str, X: np.ndarray) -> tuple[float, float]:
    """(mean steps per run, fraction of runs lasting all 35 s) in the vector env stepped with the driver."""
    import importlib

    from envs.drivers import Driver
    from envs.scenarios import get_scenario

    module, cls = get_scenario(scenario).vector_entry_point.split(":")
    venv = getattr(importlib.import_module(module), cls)(len(X))
    policy = Driver(driver, scenario)
    obs, _ = venv.reset(options={"params": X})
    policy.reset(len(X))
    done = np.zeros(len(X), dtype=bool)
    while not done.all():
        obs, _, terminated, truncated, _ = venv.step(policy.act(obs))
        done = terminated | truncated
    steps = venv._state[:, venv._k.STEPS]
    horizon = 350 + (venv._state[:, venv._k.N_RAMP] if scenario == "cut-in-jrc" else 0)  # cut-in-jrc: ramp + 35 s
    return float(steps.mean()), float(np.mean(steps == horizon))


def r157_table(n: int, n_single: int, seed: int, repeat: int = 3) -> None:
    """Every scenario x built-in driver: envs.rollout and the single env on the same draws, side by side."""
    from envs.drivers import DRIVERS
    from envs.scenarios import SCENARIOS

    import os

    print()
    print(f"R157 scenarios x built-in drivers: envs.rollout on {n:,} mixed draws, the single highway-env env on the "
          f"first {n_single}, each the best of {repeat} timed calls after a warm-up; load average before: "
          f"{os.getloadavg()[0]:.1f}")
    print(f"{'scenario':<14}{'driver':<10}{'collide':>9}{'rollout /s':>14}{'single env /s':>15}{'x single':>10}"
          f"{'identical':>11}{'CPU us':>10}{'steps':>8}{'35 s':>8}")
    for s_index, scenario in enumerate(s for s in SCENARIOS if not s.startswith("lead-braking-k")):
        X = mixed_params(scenario, np.random.default_rng([seed, s_index]), n)
        for driver in DRIVERS:
            envs.rollout(X[:10], scenario=scenario, controller=driver)  # warm-up: the compiled kernel loaded
            single_env_rate(scenario, driver, X[:2])  # warm-up of the single env
            rate_r, fast = timed(lambda X, s=scenario, d=driver: envs.rollout(X, scenario=s, controller=d), X, repeat=repeat)
            rate_s, single = timed(lambda X, s=scenario, d=driver: single_env_rate(s, d, X)[1], X[:n_single], repeat=repeat)
            same = all(np.array_equal(fast[k][:n_single], single[k]) for k in single)
            cpu_us = cpu_per_run_us(scenario, driver, X[:50_000])
            steps, full = run_lengths(scenario, driver, X[:2000])
            print(f"{scenario:<14}{driver:<10}{fast['collision'].mean():>9.3f}{rate_r:>14,.0f}{rate_s:>15,.0f}"
                  f"{rate_r / rate_s:>10,.0f}{str(same):>11}{cpu_us:>10.2f}{steps:>8.0f}{full:>8.1%}")
    print(f"load average after: {os.getloadavg()[0]:.1f} ({os.cpu_count()} CPUs)")


def profile_table(n: int, n_single: int, seed: int, repeat: int = 3) -> None:
    """Lead braking with a braking profile, d = 4 + K for K = 0, 4, 8, 16, every driver: envs.rollout on mixed
    draws (with the world's coefficients given them) and on draws of the scenario's world, the single env on a few,
    CPU time per run on one thread."""
    from envs.drivers import DRIVERS
    from scenario_risk.data import world

    print()
    print(f"Lead braking with a braking profile (K coefficients, d = 4 + K): envs.rollout on {n:,} mixed draws "
          f"(lead-braking's mixed rows, coefficients from the profile world given them) and on {n:,} draws of the "
          f"scenario's world; the single env on the first {n_single} mixed draws; each the best of {repeat} timed "
          f"calls after a warm-up; CPU us per run on one thread (best of 3, 50,000 mixed or world draws); load "
          f"average before: "
          f"{os.getloadavg()[0]:.1f}")
    print(f"{'d':>3}{'K':>4}  {'driver':<10}{'collide':>9}{'mixed /s':>12}{'world /s':>12}{'world P':>10}"
          f"{'single /s':>11}{'identical':>11}{'CPU us':>9}{'world us':>10}{'steps':>7}")
    base = mixed_params("lead-braking", np.random.default_rng([seed, 25]), n)
    for K in (0, 4, 8, 16):
        scenario = "lead-braking" if K == 0 else f"lead-braking-k{K}"
        X = with_profile(base, K, np.random.default_rng([seed, 26]))
        W = world(scenario).sample(n, seed)
        for driver in DRIVERS:
            run = lambda X, s=scenario, d=driver: envs.rollout(X, scenario=s, controller=d)  # noqa: E731
            run(X[:10])
            single_env_rate(scenario, driver, X[:2])
            rate_m, fast = timed(run, X, repeat)
            rate_w, on_world = timed(run, W, repeat)
            rate_s, single = timed(lambda X, s=scenario, d=driver: single_env_rate(s, d, X)[1], X[:n_single],
                                   repeat=1)
            same = all(np.array_equal(fast[k][:n_single], single[k]) for k in single)
            steps, _ = run_lengths(scenario, driver, X[:2000])
            print(f"{4 + K:>3}{K:>4}  {driver:<10}{fast['collision'].mean():>9.3f}{rate_m:>12,.0f}{rate_w:>12,.0f}"
                  f"{on_world['collision'].mean():>10.2e}{rate_s:>11,.0f}{str(same):>11}"
                  f"{cpu_per_run_us(scenario, driver, X[:50_000]):>9.2f}"
                  f"{cpu_per_run_us(scenario, driver, W[:50_000]):>10.2f}{steps:>7.0f}")
    print(f"load average after: {os.getloadavg()[0]:.1f} ({os.cpu_count()} CPUs)")


def max_relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    same = a == b  # equal infinities included
    return float(np.max(np.abs(a[~same] - b[~same]) / np.abs(b[~same]), initial=0.0))


def vector_env(X: np.ndarray) -> dict[str, np.ndarray]:
    venv = gymnasium.make_vec("scenario_risk/CutIn-v0", num_envs=len(X), vectorization_mode="vector_entry_point")
    policy = FSM()
    obs, info = venv.reset(options={"params": X})
    policy.reset(len(X))
    done = np.zeros(len(X), dtype=bool)
    while not done.all():
        obs, _, terminated, truncated, info = venv.step(policy.act(obs))
        done = terminated | truncated
    return {key: info[key] for key in ("collision", "min_ttc", "impact_speed")}


class NumpyIDM:
    """A user's controller written in plain numpy: the Intelligent Driver Model on the other vehicle once it is
    laterally close (a stand-in for "your own batched policy")."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        gap, lat_gap, rel_x, v, v_lead = obs[:, 0], obs[:, 1], obs[:, 2], obs[:, 3], obs[:, 4]
        follows = (rel_x > 0) & (lat_gap < 0.5)
        s_star = 2.0 + v * 1.2 + v * (v - v_lead) / (2 * np.sqrt(1.5 * 2.0))
        accel = 1.5 * (1 - (v / 36.0) ** 4 - np.where(follows, (s_star / np.maximum(gap, 0.1)) ** 2, 0.0))
        return np.clip(accel, -8.0, 1.5)[:, None]


def timed(fn, X, repeat: int):
    """(scenarios per second of the best of `repeat` calls, the last output)."""
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(X)
        best = min(best, time.perf_counter() - t0)
    return len(X) / best, out


def first_call_cost() -> float:
    """Seconds for `import envs` plus a first rollout in a fresh process (compiled code from numba's cache)."""
    code = "import time; t=time.perf_counter(); import envs; envs.rollout([[30,20,.8,12]]); print(time.perf_counter()-t)"
    return float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=5000, help="scenarios in the side-by-side set")
    parser.add_argument("--big", type=int, default=10_000_000, help="scenarios in the chunked run (0: skip)")
    parser.add_argument("--repeat", type=int, default=3, help="timed calls per contender; the best counts")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--r157-n", type=int, default=200_000, help="draws per scenario x driver for envs.rollout")
    parser.add_argument("--r157-single", type=int, default=300, help="of them, run in the single env (0: skip)")
    parser.add_argument("--profile-n", type=int, default=200_000,
                        help="draws per d x driver of the braking-profile table (0: skip)")
    parser.add_argument("--profile-single", type=int, default=100, help="of them, run in the single env")
    parser.add_argument("--profile-only", action="store_true", help="run the braking-profile table alone")
    args = parser.parse_args()
    if args.profile_only:
        profile_table(args.profile_n, args.profile_single, args.seed, args.repeat)
        return

    X = mixed_cutins(np.random.default_rng(args.seed), args.n)
    idm_rollout = lambda X: envs.rollout(X, controller=NumpyIDM())  # noqa: E731
    contenders = {"a": run_episodes, "b": vector_env, "c": envs.rollout, "d": idm_rollout}
    for fn in contenders.values():  # warm-up: compiled code loaded, first-call costs paid, for every contender
        fn(X[:10])
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    results = {k: timed(fn, X, args.repeat) for k, fn in contenders.items()}
    (rate_a, ref), (rate_b, vec), (rate_c, fast), (rate_d, idm) = (results[k] for k in "abcd")

    same_flag = np.array_equal(fast["collision"], ref["collision"])
    rel = {k: max_relative_difference(fast[k], ref[k]) for k in ("min_ttc", "impact_speed")}
    bitwise = all(np.array_equal(fast[k], ref[k]) for k in ("min_ttc", "impact_speed"))
    vec_exact = all(np.array_equal(fast[k], vec[k]) for k in fast)

    print(f"{args.n} mixed cut-ins: {fast['collision'].sum()} collisions, "
          f"{np.sum(~fast['collision'] & (fast['min_ttc'] < 1.0))} near misses (min TTC < 1 s)")
    print(f"best of {args.repeat} timed calls per contender; load average before timing {load:.2f} "
          f"({os.cpu_count()} CPUs)")
    print()
    print(f"{'simulator':<44}{'scenarios/s':>14}{'x (a)':>10}")
    print(f"{'(a) highway-env env, one at a time, FSM':<44}{rate_a:>14,.0f}{1.0:>10.1f}")
    print(f"{'(b) vector env stepped with FSM policy':<44}{rate_b:>14,.0f}{rate_b / rate_a:>10.1f}")
    print(f"{'(c) envs.rollout (fused)':<44}{rate_c:>14,.0f}{rate_c / rate_a:>10.1f}")
    print(f"{'(d) vector env, a numpy IDM policy (350 st.)':<44}{rate_d:>14,.0f}{rate_d / rate_a:>10.1f}")
    print()
    print(f"agreement (c) vs (a): same collision flag on all {args.n}: {same_flag}; min_ttc and impact_speed bit "
          f"for bit: {bitwise} (max relative difference min_ttc {rel['min_ttc']:.2e}, impact_speed "
          f"{rel['impact_speed']:.2e})")
    print(f"(b) equals (c) exactly: {vec_exact}; (d) the IDM collides in {idm['collision'].sum()} of {args.n}")

    if args.big:
        rng = np.random.default_rng(args.seed + 1)
        Xbig = mixed_cutins(rng, args.big)
        tracemalloc.start()
        t0 = time.perf_counter()
        big = envs.rollout(Xbig)
        dt = time.perf_counter() - t0
        _, rollout_peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"{args.big:,} scenarios in chunks of {envs.batch_rollout.DEFAULT_CHUNK:,}: {dt:.1f} s "
              f"({args.big / dt:,.0f} /s), {big['collision'].mean():.4f} collide; allocated by rollout "
              f"{rollout_peak / 2**20:,.0f} MB (its outputs included); peak memory of the whole process "
              f"{peak_mb:,.0f} MB, the {Xbig.nbytes / 2**20:,.0f} MB of parameters included")
    print(f"first call in a fresh process (import + cached compiled kernel): {first_call_cost():.2f} s")
    if args.r157_single:
        r157_table(args.r157_n, args.r157_single, args.seed, args.repeat)
    if args.profile_n:
        profile_table(args.profile_n, args.profile_single, args.seed, args.repeat)


if __name__ == "__main__":
    main()
