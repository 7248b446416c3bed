"""Can the scenario kernels' three numba batch loops (rollout_batch, reset_batch, step_batch) be written once and
keep numba's on-disk cache and their speed? The measurement behind envs.scenarios.common.batch_loops (issue #23),
written up in docs/benchmarks/batch_loops_cache.txt.

Contenders, each written to its own file in a temporary folder (numba caches only functions of a real file):
  copies     the loops as each kernel had them: top-level @njit(cache=True) functions naming the scenario's
             row functions as globals (one file per scenario).
  functions  one factory taking the row functions (rollout_run, reset_run, step_run, write_obs) and returning
             the loops as closures over them.
  module     one factory taking the kernel *module* and returning closures that call kernel.rollout_run etc.
             (numba resolves a module attribute at compile time, as it does a global).
  argument   one set of top-level loops taking the row functions as first-class arguments.

`cache` mode: three fresh processes in a row per contender, each on its own empty NUMBA_CACHE_DIR (so the first
process compiles everything, the scenario's row functions too, and the next two should load everything): per
process the wall time of import + building the loops + the first call of each loop on every scenario, the
loops' cache hits and misses, and the entries of their index files (an index that grows by a process's worth
each time is a cache that never hits). `trees` mode: the same on the repository's own kernels (every registered
scenario) before (--base, unpacked by git archive) and after (the working tree), rounds alternating the order.
`edit` mode: the
working tree's kernels cached, then one kernel edited: only its loops recompile. `speed` mode: one process, `copies` against `module` (and the kernels'
own loops, `repo`), alternated call by call, several repetitions: the fused rollout (rollout_batch) on
bench_simulation's mixed draws and the vector env's reset_batch + step_batch to the end of every run.

    python scripts/investigations/batch_loops_cache.py cache [--processes 3]
    python scripts/investigations/batch_loops_cache.py trees --base e459c3e [--processes 3] [--rounds 2]
    python scripts/investigations/batch_loops_cache.py edit
    python scripts/investigations/batch_loops_cache.py speed [--n 20000] [--n-vector 2000] [--repeat 7] [--threads 1]
    python scripts/investigations/batch_loops_cache.py asm --base e459c3e
"""

from __future__ import annotations

import argparse
import difflib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from functools import partial
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

SCENARIOS = {  # tag: (kernel module, scenario name for the draws)
    "cut_in": ("envs.scenarios.cut_in.kernel", "cut-in"),
    "cut_out": ("envs.scenarios.cut_out.kernel", "cut-out"),
    "lead_braking": ("envs.scenarios.lead_braking.kernel", "lead-braking"),
    "cut_in_jrc": ("envs.scenarios.cut_in_jrc.kernel", "cut-in-jrc"),
    "profile_k4": ("envs.scenarios.lead_braking.profile", "lead-braking-k4"),
}

LOOPS = '''
@njit(cache=True, parallel=True, error_model="numpy")
def rollout_batch{suffix}({rollout_args}params, driver, collided, min_ttc, impact):
    for i in prange(params.shape[0]):
        collided[i], min_ttc[i], impact[i] = {k}rollout_run(params[i], driver)


@njit(cache=True, error_model="numpy")
def reset_batch{suffix}({reset_args}state, params, mask, obs):
    for i in range(state.shape[0]):
        if mask[i]:
            {k}reset_run(state[i], params[i])
            {k}write_obs(obs[i], state[i])


@njit(cache=True, error_model="numpy")
def step_batch{suffix}({step_args}state, actions, early_termination, obs, terminated, truncated):
    for i in range(state.shape[0]):
        if state[i, {k}{done}] != 0.0:
            terminated[i] = False
            truncated[i] = False
            continue
        terminated[i], truncated[i] = {k}step_run(state[i], actions[i], early_termination)
        {k}write_obs(obs[i], state[i])
'''
"""The loops as the kernels had them, with the row functions named `{k}<name>` ("" or "kernel.") or passed as
arguments."""
PLAIN = dict(suffix="", rollout_args="", reset_args="", step_args="", k="", done="DONE")
HEADER = "import numpy as np\nfrom numba import njit, prange\n"


def closure(factory: str, k: str) -> str:
    """A factory returning the loops as closures."""
    body = textwrap.indent(LOOPS.format(**dict(PLAIN, k=k)), "    ")
    return f"\n\ndef {factory}:\n{body}\n    return rollout_batch, reset_batch, step_batch\n"


def write_contenders(folder: Path) -> None:
    for tag, (module, _) in SCENARIOS.items():
        (folder / f"bl_copies_{tag}.py").write_text(
            HEADER + f"\nfrom {module} import DONE, reset_run, rollout_run, step_run, write_obs\n\n"
            + LOOPS.format(**PLAIN))
    (folder / "bl_variants.py").write_text(
        HEADER + closure("by_functions(rollout_run, reset_run, step_run, write_obs, DONE)", "")
        + closure("by_module(kernel)", "kernel.")
        + LOOPS.format(suffix="_arg", rollout_args="rollout_run, ", reset_args="reset_run, write_obs, ",
                       step_args="step_run, write_obs, done, ", k="", done="done"))


def build(variant: str, tag: str):
    """(rollout_batch, reset_batch, step_batch) of a contender for one scenario, as callables with the kernels'
    signatures; the dispatchers whose cache statistics count."""
    import importlib

    k = importlib.import_module(SCENARIOS[tag][0])
    if variant == "repo":
        return (k.rollout_batch, k.reset_batch, k.step_batch), (k.rollout_batch, k.reset_batch, k.step_batch)
    if variant == "copies":
        m = importlib.import_module(f"bl_copies_{tag}")
        return (m.rollout_batch, m.reset_batch, m.step_batch), (m.rollout_batch, m.reset_batch, m.step_batch)
    v = importlib.import_module("bl_variants")
    if variant == "functions":
        loops = v.by_functions(k.rollout_run, k.reset_run, k.step_run, k.write_obs, k.DONE)
        return loops, loops
    if variant == "module":
        loops = v.by_module(k)
        return loops, loops
    if variant == "argument":
        done = k.DONE
        calls = (lambda *a: v.rollout_batch_arg(k.rollout_run, *a),
                 lambda *a: v.reset_batch_arg(k.reset_run, k.write_obs, *a),
                 lambda *a: v.step_batch_arg(k.step_run, k.write_obs, done, *a))
        return calls, (v.rollout_batch_arg, v.reset_batch_arg, v.step_batch_arg)
    raise ValueError(variant)


def small_inputs(tag: str, n: int = 8):
    import importlib

    import numpy as np

    k = importlib.import_module(SCENARIOS[tag][0])
    d = 8 if tag == "profile_k4" else 4
    params = np.tile(np.array([20.0, 30.0, 2.0, 20.0] + [0.1] * (d - 4)), (n, 1))
    n_state = k.n_state(4) if tag == "profile_k4" else k.N_STATE
    return k, params, np.zeros((n, n_state)), np.zeros((n, k.OBS_DIM))


def child_repo() -> None:
    """One fresh process on the tree it runs in: import, then the first call of each batch loop of every registered
    scenario's kernel (spec.kernel, whatever the tree's kernels are); stats as one JSON line."""
    import numpy as np

    t0 = time.perf_counter()
    from envs.scenarios import SCENARIOS

    out = {"import_s": time.perf_counter() - t0, "loops": {}}
    for name, spec in SCENARIOS.items():
        t = time.perf_counter()
        k = spec.kernel
        n, d = 8, len(spec.param_names)
        params = np.ascontiguousarray(np.tile(np.array(spec.check_params[0]), (n, 1)))
        state, obs = np.zeros((n, k.N_STATE)), np.zeros((n, k.OBS_DIM))
        k.rollout_batch(params, 0, np.zeros(n, dtype=bool), np.empty(n), np.empty(n))
        t_rollout = time.perf_counter()
        k.reset_batch(state, params, np.ones(n, dtype=bool), obs)
        t_reset = time.perf_counter()
        k.step_batch(state, np.zeros(n), True, obs, np.zeros(n, dtype=bool), np.zeros(n, dtype=bool))
        t_step = time.perf_counter()
        for loop, dt in zip(("rollout_batch", "reset_batch", "step_batch"),
                            (t_rollout - t, t_reset - t_rollout, t_step - t_reset)):
            f = getattr(k, loop)
            out["loops"][f"{name}.{loop}"] = {
                "first_call_s": dt, "hits": sum(f.stats.cache_hits.values()),
                "misses": sum(f.stats.cache_misses.values()),
                "index_entries": len(f._cache._cache_file._load_index()),
            }
        assert d == params.shape[1]
    out["total_s"] = time.perf_counter() - t0
    print(json.dumps(out))


def child(variant: str) -> None:
    """One fresh process: import, build and first call of each loop per scenario; stats as one JSON line."""
    import numpy as np

    t0 = time.perf_counter()
    import envs.scenarios  # noqa: F401  (the import, timed)

    out = {"import_s": time.perf_counter() - t0, "loops": {}}
    for tag in SCENARIOS:
        t = time.perf_counter()
        (rollout, reset, step), dispatchers = build(variant, tag)
        k, params, state, obs = small_inputs(tag)
        n = len(params)
        rollout(params, 0, np.zeros(n, dtype=bool), np.empty(n), np.empty(n))
        t_rollout = time.perf_counter()
        reset(state, params, np.ones(n, dtype=bool), obs)
        t_reset = time.perf_counter()
        step(state, np.zeros(n), True, obs, np.zeros(n, dtype=bool), np.zeros(n, dtype=bool))
        t_step = time.perf_counter()
        for name, f, dt in zip(("rollout_batch", "reset_batch", "step_batch"), dispatchers,
                               (t_rollout - t, t_reset - t_rollout, t_step - t_reset)):
            index = f._cache._cache_file._load_index()
            out["loops"][f"{tag}.{name}"] = {
                "first_call_s": dt, "hits": sum(f.stats.cache_hits.values()),
                "misses": sum(f.stats.cache_misses.values()), "index_entries": len(index),
            }
    out["total_s"] = time.perf_counter() - t0
    print(json.dumps(out))


def run_child(args: list[str], env: dict, cwd: Path) -> tuple[float, dict | None, str]:
    t = time.perf_counter()
    res = subprocess.run([sys.executable, str(Path(__file__).resolve()), *args], env=env, cwd=cwd,
                         capture_output=True, text=True)
    wall = time.perf_counter() - t
    if res.returncode != 0:
        return wall, None, res.stderr[-3000:]
    warn = sorted({line.strip() for line in res.stderr.splitlines() if "Cannot cache" in line})
    return wall, json.loads(res.stdout.strip().splitlines()[-1]), "; ".join(warn)


def describe(label: str, wall: float, data: dict) -> str:
    loops = data["loops"].values()
    per_loop = {name: sum(v["first_call_s"] for key, v in data["loops"].items() if key.endswith(name))
                for name in ("rollout_batch", "reset_batch", "step_batch")}
    return (f"{label}: process wall {wall:6.1f} s, import {data['import_s']:5.2f} s, import + first calls "
            f"{data['total_s']:6.2f} s (first calls: " + ", ".join(f"{n} {s:.2f} s" for n, s in per_loop.items())
            + f"); loop cache hits {sum(v['hits'] for v in loops)}, misses {sum(v['misses'] for v in loops)}, index "
            f"entries (max over loops) {max(v['index_entries'] for v in loops)}")


def trees_mode(base: str, processes: int, rounds: int) -> None:
    """The repository's own kernels before (`base`, unpacked with git archive) and after (the working tree)."""
    print(f"the kernels' batch loops before ({base}) and after (working tree): per round and tree {processes} fresh "
          f"processes in a row on an empty NUMBA_CACHE_DIR (the first compiles everything); every registered "
          f"scenario; rounds alternate the order; load average {os.getloadavg()[0]:.1f} ({os.cpu_count()} CPUs)")
    with tempfile.TemporaryDirectory() as tmp:
        before = Path(tmp) / "before"
        before.mkdir()
        archive = subprocess.run(["git", "archive", base], cwd=ROOT, capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(before)], input=archive, check=True)
        trees = {"before": before, "after": ROOT}
        totals = {t: {"cold": [], "warm": []} for t in trees}
        for r in range(rounds):
            for tree in (("before", "after") if r % 2 == 0 else ("after", "before")):
                cache = Path(tmp) / f"cache_{tree}_{r}"
                env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(trees[tree]))
                for p in range(processes):
                    wall, data, err = run_child(["child-repo"], env, trees[tree])
                    if data is None:
                        print(f"{tree} round {r + 1} process {p + 1}: failed\n{err}")
                        break
                    totals[tree]["cold" if p == 0 else "warm"].append(data["total_s"])
                    print(describe(f"{tree:<7} round {r + 1} process {p + 1}", wall, data)
                          + (f"; warnings: {err}" if err else ""))
        for tree, t in totals.items():
            print(f"{tree}: cold import + first calls median {statistics.median(t['cold']):.2f} s over "
                  f"{len(t['cold'])}, warm median {statistics.median(t['warm']):.2f} s over {len(t['warm'])}")
        print(f"load average after: {os.getloadavg()[0]:.1f}")


def edit_mode() -> None:
    """The working tree's envs/ copied: a cold process, a warm one, then a comment appended to the cut-out's kernel
    and one more process: the cut-out's loops must miss (its source hash is a cell of their closures), the others
    hit, and the shared index files grow by one entry."""
    import shutil

    print("an edit of one kernel after the kernels are cached: envs/ of the working tree copied, its own empty "
          "NUMBA_CACHE_DIR")
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        shutil.copytree(ROOT / "envs", tree / "envs", ignore=shutil.ignore_patterns("__pycache__"))
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "cache"), PYTHONPATH=str(tree))
        for label in ("cold", "warm", "after the edit"):
            if label == "after the edit":
                with open(tree / "envs" / "scenarios" / "cut_out" / "kernel.py", "a") as f:
                    f.write("# an edit\n")
            wall, data, err = run_child(["child-repo"], env, tree)
            if data is None:
                print(f"{label}: failed\n{err}")
                return
            print(describe(f"{label:<15}", wall, data))
            print("    misses by scenario: " + ", ".join(
                f"{key.rsplit('.', 1)[0]} {v['misses']}" for key, v in data["loops"].items()
                if key.endswith("rollout_batch")) + " (rollout_batch; reset and step alike)")


def instructions(f) -> list[str]:
    """The instruction lines of a compiled function's machine code: labels, data and directives left out, the
    names of symbols, labels and constants blanked (they name the function's module and qualname)."""
    import re

    lines = []
    for line in f.inspect_asm(f.signatures[0]).splitlines():
        line = line.split("#")[0].strip()
        if not line or line.startswith(".") or line.endswith(":"):
            continue
        line = re.sub(r'"\.(const|bytes)\.[^"]*"|\.(const|bytes)\.[\w.-]+', "CONST", line)
        lines.append(re.sub(r"[\w.]*_ZN[\w.]+|\.L\w+", "SYM", line))
    return lines


def child_asm() -> None:
    """The instructions of every registered scenario's batch loops in the tree this process runs in (one JSON line);
    NUMBA_CACHE_DIR empty, so that they compile here (code loaded from the cache has no assembly to show)."""
    import numpy as np

    from envs.scenarios import SCENARIOS

    out = {}
    for name, spec in SCENARIOS.items():
        k = spec.kernel
        n = 8
        params = np.ascontiguousarray(np.tile(np.array(spec.check_params[0]), (n, 1)))
        state, obs = np.zeros((n, k.N_STATE)), np.zeros((n, k.OBS_DIM))
        k.rollout_batch(params, 0, np.zeros(n, dtype=bool), np.empty(n), np.empty(n))
        k.reset_batch(state, params, np.ones(n, dtype=bool), obs)
        k.step_batch(state, np.zeros(n), True, obs, np.zeros(n, dtype=bool), np.zeros(n, dtype=bool))
        for loop in ("rollout_batch", "reset_batch", "step_batch"):
            out[f"{name}.{loop}"] = instructions(getattr(k, loop))
    print(json.dumps(out))


def asm_mode(base: str) -> None:
    """Machine code of the batch loops before (`base`) and after (the working tree), each compiled afresh."""
    print(f"machine code of every registered scenario's batch loops, before ({base}) against after (working tree), "
          "each tree compiled on an empty NUMBA_CACHE_DIR: instruction lines (labels, data and directives left out; "
          "symbol, label and constant names blanked) removed + added (difflib) / instruction lines before")
    with tempfile.TemporaryDirectory() as tmp:
        before = Path(tmp) / "before"
        before.mkdir()
        archive = subprocess.run(["git", "archive", base], cwd=ROOT, capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(before)], input=archive, check=True)
        code = {}
        for tree, folder in (("before", before), ("after", ROOT)):
            env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / f"cache_{tree}"), PYTHONPATH=str(folder))
            _, code[tree], err = run_child(["child-asm"], env, folder)
            if code[tree] is None:
                print(f"{tree}: failed\n{err}")
                return
        scenarios = dict.fromkeys(key.rsplit(".", 1)[0] for key in code["before"])
        for scenario in scenarios:
            row = []
            for loop in ("rollout_batch", "reset_batch", "step_batch"):
                a, b = code["before"][f"{scenario}.{loop}"], code["after"][f"{scenario}.{loop}"]
                diff = sum(1 for line in difflib.unified_diff(a, b, lineterm="", n=0)
                           if line[:1] in "+-" and not line.startswith(("+++", "---")))
                row.append(f"{loop} {diff}/{len(a)}" + (f" ({len(b)} after)" if len(b) != len(a) else ""))
            print(f"{scenario:<18}" + ", ".join(row))


def cache_mode(processes: int) -> None:
    print(f"numba cache of the batch loops: {processes} fresh processes in a row per contender, each contender on its "
          f"own empty NUMBA_CACHE_DIR; scenarios {', '.join(SCENARIOS)}; load average {os.getloadavg()[0]:.1f} "
          f"({os.cpu_count()} CPUs)")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_contenders(folder)
        for variant in ("copies", "functions", "module", "argument"):
            cache = folder / f"cache_{variant}"
            env = dict(os.environ, NUMBA_CACHE_DIR=str(cache),
                       PYTHONPATH=os.pathsep.join([str(folder), str(ROOT), os.environ.get("PYTHONPATH", "")]))
            for p in range(processes):
                t = time.perf_counter()
                res = subprocess.run([sys.executable, __file__, "child", variant], env=env, cwd=ROOT,
                                     capture_output=True, text=True)
                wall = time.perf_counter() - t
                if res.returncode != 0:
                    print(f"{variant} process {p + 1}: failed\n{res.stderr[-3000:]}")
                    break
                warn = sorted({line.strip() for line in res.stderr.splitlines() if "Cannot cache" in line})
                data = json.loads(res.stdout.strip().splitlines()[-1])
                loops = data["loops"].values()
                per_loop = {name: sum(v["first_call_s"] for key, v in data["loops"].items() if key.endswith(name))
                            for name in ("rollout_batch", "reset_batch", "step_batch")}
                print(f"{variant:<10} process {p + 1}: process wall {wall:6.1f} s, import {data['import_s']:5.2f} s, "
                      f"import + first calls {data['total_s']:6.2f} s (first calls: "
                      + ", ".join(f"{n} {s:.2f} s" for n, s in per_loop.items())
                      + f"); loop cache hits {sum(v['hits'] for v in loops)}, misses {sum(v['misses'] for v in loops)}"
                      f", index entries (max over loops) {max(v['index_entries'] for v in loops)}"
                      + (f"; warnings: {warn}" if warn else ""))


def rollout_job(loops: dict, X, driver: str, c: str):
    import numpy as np

    from envs.drivers import driver_id

    n = len(X)
    out = (np.zeros(n, dtype=bool), np.empty(n), np.empty(n))
    loops[c][0](X, driver_id(driver), *out)
    return out


def vector_job(loops: dict, X, k, n_state: int, c: str):
    """reset_batch, then step_batch with a constant braking action until every run has ended."""
    import numpy as np

    m = len(X)
    state, obs = np.zeros((m, n_state)), np.zeros((m, k.OBS_DIM))
    term, trunc = np.zeros(m, dtype=bool), np.zeros(m, dtype=bool)
    loops[c][1](state, np.ascontiguousarray(X), np.ones(m, dtype=bool), obs)
    actions = np.full(m, -0.5)
    for _ in range(400):
        loops[c][2](state, actions, True, obs, term, trunc)
        if (state[:, k.DONE] != 0.0).all():
            break
    return state, obs


def speed_mode(n: int, n_vector: int, repeat: int, threads: int) -> None:
    import numba
    import numpy as np

    if threads:
        numba.set_num_threads(threads)
    clock = time.process_time if threads == 1 else time.perf_counter  # one thread: CPU time, what load changes least

    sys.path.insert(0, str(ROOT / "scripts" / "bench"))
    from bench_simulation import mixed_params

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_contenders(folder)
        sys.path.insert(0, str(folder))
        contenders = ("copies", "module", "repo")
        print(f"run time of the batch loops, one process, contenders alternated call by call ({', '.join(contenders)}"
              f"), {repeat} repetitions after a warm-up; rollout_batch: {n:,} mixed draws (bench_simulation), driver "
              f"fsm and reg157; vector: reset_batch + step_batch (action -0.5 m/s^2) until every one of {n_vector:,} "
              f"runs ends; numba threads {numba.get_num_threads()}, timed by {clock.__name__}; ms and ratios of the "
              f"medians, then ratios of the bests; load average {os.getloadavg()[0]:.1f} ({os.cpu_count()} CPUs)")
        print(f"{'scenario':<14}{'loop':<20}" + "".join(f"{c + ' ms':>12}" for c in contenders)
              + f"{'module/copies':>15}{'repo/copies':>13}{'best m/c':>12}{'best r/c':>12}{'identical':>11}")
        ratios = {c: [] for c in contenders}
        best_ratios = {c: [] for c in contenders}
        for tag, (_, scenario) in SCENARIOS.items():
            X = mixed_params(scenario, np.random.default_rng([0, len(tag)]), n)
            loops = {c: build(c, tag)[0] for c in contenders}
            k, _, _, _ = small_inputs(tag)
            n_state = k.n_state(4) if tag == "profile_k4" else k.N_STATE
            jobs = [(f"rollout {d}", partial(rollout_job, loops, X, d)) for d in ("fsm", "reg157")]
            jobs.append(("reset+step_batch", partial(vector_job, loops, X[:n_vector], k, n_state)))
            for label, job in jobs:
                results = {c: job(c) for c in contenders}  # warm-up
                same = all(all(np.array_equal(a, b) for a, b in zip(results["copies"], results[c]))
                           for c in contenders)
                times = {c: [] for c in contenders}
                for r in range(repeat):
                    order = contenders if r % 2 == 0 else contenders[::-1]
                    for c in order:
                        t = clock()
                        job(c)
                        times[c].append(clock() - t)
                med = {c: statistics.median(v) for c, v in times.items()}
                best = {c: min(v) for c, v in times.items()}
                for c in contenders:
                    ratios[c].append(med[c] / med["copies"])
                    best_ratios[c].append(best[c] / best["copies"])
                print(f"{tag:<14}{label:<20}" + "".join(f"{1e3 * med[c]:>12.1f}" for c in contenders)
                      + f"{med['module'] / med['copies']:>15.3f}{med['repo'] / med['copies']:>13.3f}"
                      + f"{best['module'] / best['copies']:>12.3f}{best['repo'] / best['copies']:>12.3f}{str(same):>11}")
        for c in ("module", "repo"):
            for what, rs in (("medians", ratios[c]), ("bests", best_ratios[c])):
                r = np.array(rs)
                print(f"{c}/copies of the {what} over {len(r)} rows: geometric mean {np.exp(np.log(r).mean()):.3f} "
                      f"(min {r.min():.3f}, max {r.max():.3f})")
        print(f"load average after: {os.getloadavg()[0]:.1f}")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mode", choices=("cache", "trees", "edit", "speed", "asm", "child", "child-repo", "child-asm"))
    p.add_argument("--threads", type=int, default=0, help="speed: numba threads (1: CPU time); 0: numba's default")
    p.add_argument("--base", default="HEAD", help="trees, asm: the revision before (git archive)")
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("variant", nargs="?")
    p.add_argument("--processes", type=int, default=3)
    p.add_argument("--n", type=int, default=20_000)
    p.add_argument("--n-vector", type=int, default=2_000)
    p.add_argument("--repeat", type=int, default=7)
    a = p.parse_args(argv)
    if a.mode == "child":
        child(a.variant)
    elif a.mode == "child-repo":
        child_repo()
    elif a.mode == "asm":
        asm_mode(a.base)
    elif a.mode == "child-asm":
        child_asm()
    elif a.mode == "edit":
        edit_mode()
    elif a.mode == "trees":
        trees_mode(a.base, a.processes, a.rounds)
    elif a.mode == "cache":
        cache_mode(a.processes)
    else:
        speed_mode(a.n, a.n_vector, a.repeat, a.threads)


if __name__ == "__main__":
    main()
