"""The study across dimensions: KDE against the normalizing flow as the scenario's parameter count d grows.

Lead braking (d = 4) and lead braking with a braking profile of K cosine coefficients (d = 4 + K: 8, 12, 20) have
exact worlds (scenario_risk.data.world) and a stored true collision probability per driver. Per (d, n, repetition)
a unit draws a fresh data set of n events from the world of that d, fits the KDE and the flow on it, scores both
on fresh world draws (held-out and Pareto-front log-likelihood, beside the world's own), estimates the risk under
each fitted density with the Assessor, and scores the answers from the data alone (smoothed, empirical) on the same
data set, every P against the world's true P.

Common random numbers across d: the data and test seeds derive from (study seed, n, repetition) only, and every
profile world draws its base parameters first and its coefficients one at a time (profile_world.py), so the
d = 4 data of a repetition are the first four columns of its d = 20 data (exactly), and d = 8 the first eight (to
float rounding: the leading block of a larger Cholesky factor): the dimension is the only thing that changes along
a row of cells. Every other seed also names d.

Results go to a StudyFolder (one Parquet file per unit, written atomically; a rerun skips what is done). The unit
key is (cell index, repetition), the cell index d_index x len(sizes) + n_index of the preset.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing as mp
import os
import time
import warnings
from dataclasses import dataclass, fields, replace

import numpy as np
import pandas as pd

from scenario_risk.errors import InputError
from scenario_risk.study import metrics
from scenario_risk.study.presets import _FLOW_FIELDS, CONTENDERS
from scenario_risk.study.results import StudyFolder, summarize  # noqa: F401 (summarize: the fraction study's)
from scenario_risk.study.units import Unit
from scenario_risk.study.workers import start_worker

__all__ = ["DimsPreset", "DIMS_PRESETS", "DIM_SCENARIOS", "get_dims_preset", "scenario_of_dim", "dims_seeds",
           "run_unit", "DimsFolder", "run_dims", "DimsRun"]

DIM_SCENARIOS = {4: "lead-braking", 8: "lead-braking-k4", 12: "lead-braking-k8", 20: "lead-braking-k16"}
"""The dimension family: d -> the scenario of d parameters (lead braking, then K = d - 4 profile coefficients)."""
FAMILIES = ("lead-braking",)
"""Scenarios that have a family of worlds in growing dimension (the d = 4 member's name)."""

# Purposes of the derived seeds (the last SeedSequence word).
_DATA, _TEST, _FLOW, _RISK, _SMOOTHED = 0, 1, 2, 3, 4
_ESTIMATORS = ("kde", "nf")


def scenario_of_dim(d: int) -> str:
    """The scenario with d parameters in the lead-braking family; InputError naming the known d otherwise."""
    try:
        return DIM_SCENARIOS[int(d)]
    except (KeyError, TypeError, ValueError):
        raise InputError(f"no lead-braking world with d = {d!r} parameters; known: "
                         f"{', '.join(str(k) for k in DIM_SCENARIOS)}") from None


@dataclass(frozen=True)
class DimsPreset:
    """One design of the study across dimensions (its whole identity).

    dims: parameter counts, increasing, from DIM_SCENARIOS; sizes: data-set sizes n, increasing (>= 20);
    repetitions: fresh data sets per (d, n) cell; skip: cells (d, n) left out of the design (too expensive: the
    report lists them); fewer: ((d, n), repetitions) cells run with fewer repetitions than `repetitions`;
    n_test: fresh world draws per unit for the log-likelihoods; rel_error: the relative 95 % half-width of the
    risk under a fitted density (Assessor.estimate, method "auto"); max_simulations: its cap; flow: overrides of
    the flow protocol (FlowSettings field -> value; empty: the study's exact protocol); contenders: the answers from
    the data alone (presets.CONTENDERS); driver: the built-in driver under test; seed: the study seed.
    """

    name: str
    dims: tuple[int, ...] = (4, 8, 12, 20)
    sizes: tuple[int, ...] = (300, 1000, 3000, 10_000)
    repetitions: int = 5
    skip: tuple[tuple[int, int], ...] = ()
    fewer: tuple[tuple[tuple[int, int], int], ...] = ()
    n_test: int = 5000
    rel_error: float = 0.1
    max_simulations: int = 2_000_000
    flow: tuple[tuple[str, object], ...] = ()
    contenders: tuple[str, ...] = CONTENDERS
    scenario: str = "lead-braking"
    driver: str = "fsm"
    seed: int = 0

    def __post_init__(self) -> None:
        if self.scenario not in FAMILIES:
            raise InputError(f"preset {self.name}: the study across dimensions has a family of worlds for "
                             f"{', '.join(FAMILIES)} only, not {self.scenario!r}")
        for name, values, low in (("dims", self.dims, 1), ("sizes", self.sizes, 20)):
            v = np.asarray(values)
            if (v.ndim != 1 or v.size == 0 or not all(isinstance(x, (int, np.integer)) and not isinstance(x, bool)
                                                      for x in values) or np.any(v < low) or np.any(np.diff(v) <= 0)):
                raise InputError(f"preset {self.name}: {name} must be increasing whole numbers >= {low}, got "
                                 f"{values!r}")
        for d in self.dims:
            scenario_of_dim(d)
        for name in ("repetitions", "n_test", "max_simulations"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise InputError(f"preset {self.name}: {name} must be a positive whole number, got {v!r}")
        if not 0.0 < self.rel_error < 1.0:
            raise InputError(f"preset {self.name}: rel_error must be in (0, 1), got {self.rel_error!r}")
        cells = set(self.cells_all)
        for cell in list(self.skip) + [c for c, _ in self.fewer]:
            if tuple(cell) not in cells:
                raise InputError(f"preset {self.name}: cell {cell!r} is not a (d, n) of the design")
        for cell, r in self.fewer:
            if isinstance(r, bool) or not isinstance(r, int) or not 1 <= r <= self.repetitions:
                raise InputError(f"preset {self.name}: cell {cell!r} repetitions must be 1..{self.repetitions}, "
                                 f"got {r!r}")
        for key, _ in self.flow:
            if key not in _FLOW_FIELDS:
                raise InputError(f"preset {self.name}: unknown flow setting {key!r} (known: {', '.join(_FLOW_FIELDS)})")
        if any(c not in CONTENDERS for c in self.contenders):
            raise InputError(f"preset {self.name}: contenders must be among {CONTENDERS}, got {self.contenders}")
        from envs.drivers import DRIVERS

        if self.driver not in DRIVERS:
            raise InputError(f"preset {self.name}: unknown driver {self.driver!r}; use one of {', '.join(DRIVERS)}")

    @property
    def cells_all(self) -> list[tuple[int, int]]:
        """Every (d, n) of dims x sizes, d-major."""
        return [(int(d), int(n)) for d in self.dims for n in self.sizes]

    @property
    def cells(self) -> list[tuple[int, int]]:
        """The (d, n) cells the design runs (without `skip`)."""
        skip = {tuple(c) for c in self.skip}
        return [c for c in self.cells_all if c not in skip]

    def cell_index(self, d: int, n: int) -> int:
        return self.cells_all.index((int(d), int(n)))

    def repetitions_of(self, d: int, n: int) -> int:
        return dict((tuple(c), r) for c, r in self.fewer).get((int(d), int(n)), self.repetitions)

    @property
    def units(self) -> list[tuple[int, int, int]]:
        """Every (d, n, repetition) of the design in the order they run: first the cells with the full repetitions,
        then the dearest (those in `fewer`); within each, repetition-major (a prefix covers every cell of it), the
        cheaper cells of a repetition first. So a run cut short by time has the full cells complete."""
        out = []
        for dear in (False, True):
            cells = [c for c in self.cells if ((self.repetitions_of(*c) < self.repetitions) == dear)]
            if not cells:
                continue
            cells.sort(key=lambda c: (c[1] * (1 + c[0] // 8), c))  # a rough cost order
            reps = max(self.repetitions_of(*c) for c in cells)
            out += [(d, n, r) for r in range(reps) for d, n in cells if r < self.repetitions_of(d, n)]
        return out

    @property
    def n_units(self) -> int:
        return len(self.units)

    def flow_settings(self):
        from scenario_risk.density.flow import FlowSettings

        return FlowSettings(**dict(self.flow))

    def identity(self) -> dict:
        """JSON-ready description; a study folder holds results of exactly one identity."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["kind"] = "dims"
        d["dims"] = [int(x) for x in self.dims]
        d["sizes"] = [int(x) for x in self.sizes]
        d["skip"] = [list(c) for c in self.skip]
        d["fewer"] = [[list(c), r] for c, r in self.fewer]
        d["flow"] = {k: v for k, v in self.flow}
        d["contenders"] = list(self.contenders)
        return {"preset": d}

    def with_(self, **changes) -> "DimsPreset":
        return replace(self, **changes)


DIMS_PRESETS: dict[str, DimsPreset] = {
    # The design of issue #25 as run in docs/study-dims/: d = 4, 8, 12, 20 x n = 300 ... 10 000, the study's flow
    # protocol, the FSM (true P 0.011 at d = 4, 0.014 above: n P = 3 to 140 events with a collision). The dearest
    # cells (n = 10 000, and n = 3000 at d = 12 and 20) get 5 repetitions instead of 6. The first run (session 10)
    # skipped n = 10 000 at d = 8, 12, 20 (5-8 flow-minutes a unit with torch above d = 8); they were added in
    # session 12, fitted by the loop-based compiled trainer (the default above d = 4 since then; the units before
    # used the generated trainer at d = 8 and torch above, equal to it to rounding; docs/study.md).
    "dims": DimsPreset(name="dims", repetitions=6,
                       fewer=(((4, 10_000), 5), ((8, 10_000), 5), ((12, 3000), 5), ((12, 10_000), 5),
                              ((20, 3000), 5), ((20, 10_000), 5))),
    # Seconds, for tests: two dimensions, two small sizes, a flow of a few iterations; d = 4 and 12 (the generated
    # and the loop trainer, flow_training.COMPILED_MAX_D).
    "dims-smoke": DimsPreset(name="dims-smoke", dims=(4, 12), sizes=(60, 120), repetitions=2, n_test=300,
                             rel_error=0.5, max_simulations=50_000,
                             flow=(("n_init", 1), ("max_iter", 20), ("patience", 5))),
}


def get_dims_preset(name: str) -> DimsPreset:
    try:
        return DIMS_PRESETS[name]
    except KeyError:
        raise InputError(f"unknown preset {name!r}; choose one of {', '.join(DIMS_PRESETS)}") from None


def _seed(*words: int) -> int:
    return int(np.random.SeedSequence([int(w) for w in words]).generate_state(1, dtype=np.uint32)[0])


def dims_seeds(study_seed: int, d: int, n: int, repetition: int) -> dict[str, int]:
    """The unit's seeds. data and test: from (study seed, n, repetition) only, the same at every d (common random
    numbers, the module docstring); flow, risk, smoothed: also from d."""
    return {
        "data_seed": _seed(study_seed, 0, n, repetition, _DATA),
        "test_seed": _seed(study_seed, 0, n, repetition, _TEST),
        "flow_seed": _seed(study_seed, d, n, repetition, _FLOW),
        "risk_seed_kde": _seed(study_seed, d, n, repetition, _RISK, 0),
        "risk_seed_nf": _seed(study_seed, d, n, repetition, _RISK, 1),
        "risk_seed_smoothed": _seed(study_seed, d, n, repetition, _SMOOTHED),
    }


def _abs_log_ratio(p: float, truth: float) -> float:
    """|log(P / true P)|; inf for P = 0 (an empirical k = 0)."""
    return abs(math.log(p / truth)) if p > 0 else math.inf


def _risk(assessor, density, preset: DimsPreset, seed: int) -> dict:
    t = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est = assessor.estimate(density, method="auto", seed=seed, rel_error=preset.rel_error,
                                max_simulations=preset.max_simulations)
    return {"probability": est.probability, "std_error": est.std_error, "ci_low": est.ci[0], "ci_high": est.ci[1],
            "simulations": int(est.n_simulations), "target_met": bool(est.target_met),
            "risk_warnings": len(caught), "risk_s": time.perf_counter() - t}


def _contenders(assessor, X: np.ndarray, preset: DimsPreset, seed: int) -> list[dict]:
    from scenario_risk.smoothed import smoothed_estimate

    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sm = smoothed_estimate(assessor.simulate, X, valid=assessor.valid, seed=seed)
    risk_s = time.perf_counter() - t
    emp = sm.empirical
    out = {
        "smoothed": {"probability": sm.probability, "std_error": sm.std_error, "ci_low": sm.ci[0],
                     "ci_high": sm.ci[1], "simulations": int(sm.n_simulations), "target_met": True,
                     "risk_warnings": 0, "risk_s": risk_s},
        "empirical": {"probability": emp.probability,
                      "std_error": math.sqrt(emp.probability * (1 - emp.probability) / emp.n),
                      "ci_low": emp.ci[0], "ci_high": emp.ci[1], "simulations": int(emp.n), "target_met": True,
                      "risk_warnings": 0, "risk_s": 0.0},
    }
    return [{"estimator": c, **out[c]} for c in preset.contenders]


def run_unit(preset: DimsPreset, d: int, n: int, repetition: int, report=None) -> pd.DataFrame:
    """One unit: a fresh data set of n from the world of d, the KDE and the flow fitted and scored, the contenders;
    one row per estimator. Pure apart from the clock (the `*_s` columns)."""
    import numba
    import torch

    from scenario_risk.assessor import Assessor
    from scenario_risk.data import world as world_of
    from scenario_risk.density.flow import fit_flows
    from scenario_risk.density.kde import KDE

    torch.set_num_threads(1)  # one core per worker; the parallelism is across workers
    numba.set_num_threads(1)
    say = report if report is not None else (lambda text: None)
    scenario = scenario_of_dim(d)
    world = world_of(scenario)
    s = dims_seeds(preset.seed, d, n, repetition)
    X = world.sample(n, s["data_seed"])
    X_test = world.sample(preset.n_test, s["test_seed"])
    front = metrics.pareto_front(X_test)
    lp_true = np.asarray(world.log_prob(X_test), dtype=float)
    true_p, true_se = world.true_probability_of(preset.driver), world.true_std_error_of(preset.driver)
    common = {"scenario": scenario, "driver": preset.driver, "study_seed": preset.seed,
              "fraction_index": preset.cell_index(d, n), "d": int(d), "n": int(n), "repetition": int(repetition),
              **s, "n_test": preset.n_test, "n_front": int(front.sum()),
              "true_loglik_test": metrics.mean_log_likelihood(lp_true),
              "true_loglik_front": metrics.mean_log_likelihood(lp_true[front]),
              "true_probability": true_p, "true_std_error": true_se}
    assessor = Assessor(scenario=scenario, driver=preset.driver)
    name = f"d{d} n{n} r{repetition}"
    rows = []
    for est in _ESTIMATORS:
        say(f"{name}: fitting the {est.upper()}")
        t = time.perf_counter()
        if est == "kde":
            density = KDE().fit(X)
            fit = {"kde_bandwidth": float(density.bandwidth_), "nf_iterations": -1, "nf_val_loglik": math.nan}
        else:
            density = fit_flows([X], [s["flow_seed"]], settings=preset.flow_settings())[0]
            fit = {"kde_bandwidth": math.nan, "nf_iterations": int(density.n_iter_),
                   "nf_val_loglik": float(density.val_log_likelihood_)}
        fit_s = time.perf_counter() - t
        t = time.perf_counter()
        lp = np.asarray(density.log_prob(X_test), dtype=float)
        score = {"loglik_test": metrics.mean_log_likelihood(lp), "loglik_front": metrics.mean_log_likelihood(lp[front]),
                 "loglik_s": time.perf_counter() - t}
        say(f"{name}: the risk under the {est.upper()}")
        rows.append({**common, "estimator": est, "fit_s": fit_s, **fit, **score,
                     **_risk(assessor, density, preset, s[f"risk_seed_{est}"])})
    if preset.contenders:
        say(f"{name}: the smoothed and empirical answers")
        none = {"fit_s": 0.0, "kde_bandwidth": math.nan, "nf_iterations": -1, "nf_val_loglik": math.nan,
                "loglik_test": math.nan, "loglik_front": math.nan, "loglik_s": 0.0}
        rows += [{**common, **none, **c} for c in _contenders(assessor, X, preset, s["risk_seed_smoothed"])]
    df = pd.DataFrame(rows)
    df["ratio"] = df["probability"] / df["true_probability"]
    df["abs_log_ratio"] = [_abs_log_ratio(p, true_p) for p in df["probability"]]
    df["holds_truth"] = metrics.holds_truth(df)
    return df


class DimsFolder(StudyFolder):
    """The files of a study across dimensions: StudyFolder's, units keyed (cell index, repetition), the tidy table
    sorted (d, n, repetition, estimator)."""

    SORT = ["d", "n", "repetition", "estimator"]

    def open(self, identity: dict) -> None:
        """StudyFolder.open without its upgrade of fraction-study manifests (the preset fields added to those since
        they were first written): a dims manifest is compared as written."""
        import json

        from scenario_risk.study.results import _differences, _short  # the fraction study's wording

        if self.manifest.exists():
            old, new = json.loads(self.manifest.read_text()), json.loads(json.dumps(identity))
            if old.get("preset", {}).get("kind") != "dims":
                raise InputError(f"{self.root}: holds a study over data fractions, not one across dimensions; choose "
                                 "another --out")
            if old != new:
                diff = "; ".join(f"{k}: {_short(a)} there, {_short(b)} here" for k, a, b in _differences(old, new))
                raise InputError(f"{self.root}: holds a different study ({diff}); choose another --out, or run the "
                                 "same settings to resume")
            self._clean()
        else:
            super().open(identity)

    def _clean(self) -> None:
        self.units_dir.mkdir(parents=True, exist_ok=True)
        for leftover in self.units_dir.glob(".*.tmp"):  # an interrupted write: never a result
            leftover.unlink(missing_ok=True)

    def assemble(self) -> pd.DataFrame:
        files = sorted(self.units_dir.glob("f*_r*.parquet"))
        if not files:
            raise InputError(f"{self.root}: no finished units")
        df = pd.concat([pd.read_parquet(p) for p in files], ignore_index=True)
        order = {e: i for i, e in enumerate(_ESTIMATORS + CONTENDERS)}
        df = df.sort_values(self.SORT, key=lambda c: c.map(order) if c.name == "estimator" else c, kind="stable")
        df = df.reset_index(drop=True)
        tmp = self.table.with_name(f".{self.table.name}.{os.getpid()}.tmp")
        df.to_parquet(tmp, index=False)
        os.replace(tmp, self.table)
        return df


@dataclass(frozen=True)
class DimsRun:
    """What one call did: units done before, run now, in all; wall time [s]; the tidy table of the units done."""

    total: int
    skipped: int
    ran: int
    wall_s: float
    table: pd.DataFrame | None = None

    @property
    def complete(self) -> bool:
        return self.skipped + self.ran == self.total


_PRESET: DimsPreset | None = None


def _init_worker(preset: DimsPreset) -> None:
    global _PRESET
    _PRESET = preset
    start_worker()


def _run_in_worker(d: int, n: int, repetition: int) -> pd.DataFrame:
    return run_unit(_PRESET, d, n, repetition)


def run_dims(preset: DimsPreset, out: str | os.PathLike, *, workers: int = 2, progress: bool = True,
             max_units: int | None = None, opened=None) -> DimsRun:
    """Run (or resume) the study across dimensions into `out`: every unit not on disk, each written as it
    finishes; then the tidy table (results.parquet) of the units done. workers: local processes (1: this one);
    max_units: stop after this many units in this call; opened: called once the folder is accepted."""
    from scenario_risk.study.runner import _progress

    folder = DimsFolder(out)
    folder.open(preset.identity())
    if opened is not None:
        opened()
    done = folder.done()
    key = {u: Unit(preset.cell_index(u[0], u[1]), u[2]) for u in preset.units}
    todo = [u for u in preset.units if key[u] not in done]
    skipped = preset.n_units - len(todo)
    if max_units is not None:
        todo = todo[:max_units]
    start = time.perf_counter()
    bar = _progress(preset.n_units, skipped, progress)
    ran = 0
    try:
        if workers <= 1 or len(todo) <= 1:
            for u in todo:
                folder.write_unit(key[u], run_unit(preset, *u, report=lambda text: bar.set_postfix_str(text)))
                ran += 1
                bar.update(1)
        else:
            # spawn, not fork: the parent may already run OpenMP threads (torch, numba)
            ctx = mp.get_context("spawn")
            with cf.ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx,
                                        initializer=_init_worker, initargs=(preset,)) as pool:
                futures = {pool.submit(_run_in_worker, *u): u for u in todo}
                try:
                    for fut in cf.as_completed(futures):
                        folder.write_unit(key[futures[fut]], fut.result())
                        ran += 1
                        bar.update(1)
                except BaseException:
                    for f in futures:
                        f.cancel()
                    raise
    finally:
        bar.close()
    wall = time.perf_counter() - start
    table = folder.assemble() if skipped + ran else None
    return DimsRun(total=preset.n_units, skipped=skipped, ran=ran, wall_s=wall, table=table)
