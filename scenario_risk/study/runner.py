"""Running a study: plan the tasks, skip finished units, execute locally or on a Dask cluster, write each unit.

Local (default): a pool of worker processes (`workers`, 2 here), or the calling process for workers=1.
Distributed: `scheduler` is the address of a dask.distributed scheduler (or a `distributed.Client`); the data
and the preset are scattered once, the same tasks run on its workers, and the results come back to this
process, which writes every finished unit at once. A killed study loses only the tasks in flight.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing as mp
import os
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from scenario_risk.errors import InputError
from scenario_risk.study.presets import Preset
from scenario_risk.study.results import StudyFolder, fingerprint, summarize
from scenario_risk.study.units import Context, Task, plan, run_task
from scenario_risk.study.workers import start_worker

__all__ = ["StudyRun", "connect", "pending", "execute", "run_study"]

CONNECT_TIMEOUT_S = 5.0
"""How long to wait for a Dask scheduler before giving up with one clear error."""


def connect(address: str, timeout_s: float = CONNECT_TIMEOUT_S):
    """A distributed.Client for the scheduler at `address`, or InputError (one line) when it cannot be reached
    within timeout_s seconds."""
    import distributed

    try:
        return distributed.Client(address, timeout=timeout_s)
    except (OSError, TimeoutError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"--scheduler {address}: no Dask scheduler reachable within {timeout_s:g} s ({reason})") \
            from None


@dataclass(frozen=True)
class StudyRun:
    """What one call did: units done before, run now, left; wall time [s]; the tables when complete."""

    total: int
    skipped: int
    ran: int
    wall_s: float
    table: pd.DataFrame | None = None
    summary: pd.DataFrame | None = None

    @property
    def complete(self) -> bool:
        return self.skipped + self.ran == self.total


def pending(tasks: list[Task], done: set) -> list[tuple[Task, frozenset[int]]]:
    """Tasks with at least one unfinished unit, each with the repetitions to skip."""
    out = []
    for task in tasks:
        skip = frozenset(u.repetition for u in task.units if u in done)
        if len(skip) < len(task.units):
            out.append((task, skip))
    return out


# -- local worker processes: the context travels once per worker, through the initializer

_CONTEXT: Context | None = None
_STATUS = None  # the worker's queue of status lines for the parent's progress display


def _init_worker(context: Context, status=None) -> None:
    global _CONTEXT, _STATUS
    _CONTEXT, _STATUS = context, status
    start_worker()


def _say(text: str) -> None:
    if _STATUS is not None:
        try:
            _STATUS.put_nowait((os.getpid(), text, time.time()))
        except Exception:  # a full or closed queue costs a status line, never a unit
            pass


def _run_in_worker(task: Task, skip: frozenset[int]):
    return run_task(task, _CONTEXT, skip, report=_say)


def _progress(total: int, initial: int, enabled: bool):
    from tqdm.auto import tqdm

    # disable=None: tqdm's own rule, no bar when stderr is not a terminal
    return tqdm(total=total, initial=initial, unit="unit", desc="study", disable=None if enabled else True,
                smoothing=0.1, dynamic_ncols=True)


class _Status:
    """What each worker does now (its latest status line and since when), shown as the bar's postfix: the
    flow fits of a task take minutes without a unit finishing."""

    def __init__(self, bar) -> None:
        self.bar, self.now = bar, {}

    def __call__(self, text: str, who=0, since: float | None = None) -> None:
        self.now[who] = (text, time.time() if since is None else since)
        self.show()

    def show(self) -> None:
        t = time.time()
        self.bar.set_postfix_str("; ".join(f"{text} ({t - t0:.0f} s)" for text, t0 in self.now.values()),
                                 refresh=True)


def execute(
    context: Context,
    folder: StudyFolder,
    *,
    workers: int = 2,
    scheduler=None,
    progress: bool = True,
    max_units: int | None = None,
) -> tuple[int, int]:
    """Run every unfinished unit of the study in `folder`; returns (units skipped, units run now).

    max_units: stop once this many units have been written in this call (the tasks still in flight are
    dropped, as if the study had been killed); 0: run nothing (only the tables of the units done).
    """
    tasks = plan(context.preset)
    done = folder.done()
    todo = pending(tasks, done)
    total = context.preset.n_units
    skipped = sum(1 for t in tasks for u in t.units if u in done)
    ran = 0
    bar = _progress(total, skipped, progress)
    status = _Status(bar)

    def record(results) -> bool:
        nonlocal ran
        for unit, rows in results:
            if max_units is not None and ran >= max_units:
                break  # the rest of this task is dropped, as if the study had been killed mid-task
            folder.write_unit(unit, rows)
            ran += 1
            bar.update(1)
        return max_units is not None and ran >= max_units

    try:
        if not todo or max_units == 0:
            return skipped, 0
        if scheduler is not None:
            _execute_dask(context, todo, scheduler, record)
        elif workers <= 1:
            for task, skip in todo:
                if record(run_task(task, context, skip, report=status)):
                    break
        else:
            _execute_pool(context, todo, workers, record, status)
    finally:
        bar.close()
    return skipped, ran


def _drain(queue, status) -> None:
    import queue as queue_mod

    while True:
        try:
            who, text, since = queue.get_nowait()
        except (queue_mod.Empty, OSError, ValueError, EOFError):
            return
        status(text, who, since)


def _execute_pool(context, todo, workers, record, status) -> None:
    # spawn, not fork: the parent may already run OpenMP threads (torch, numba), which a fork would break
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    pool = cf.ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx,
                                  initializer=_init_worker, initargs=(context, queue))
    stopped = False
    try:
        futures = set(pool.submit(_run_in_worker, task, skip) for task, skip in todo)
        while futures and not stopped:
            finished, futures = cf.wait(futures, timeout=1.0, return_when=cf.FIRST_COMPLETED)
            _drain(queue, status)
            status.show()
            for fut in finished:
                if record(fut.result()):
                    stopped = True
                    break
    except BaseException:
        stopped = True
        raise
    finally:
        # on a stop (max_units, Ctrl-C, an error) the tasks in flight are dropped, not awaited: a task already
        # handed to a worker cannot be cancelled, so its process is ended (a private attribute, read defensively)
        workers = list((getattr(pool, "_processes", None) or {}).values()) if stopped else []
        pool.shutdown(wait=not stopped, cancel_futures=True)
        for proc in workers:
            if proc.is_alive():
                proc.terminate()


def _execute_dask(context, todo, scheduler, record) -> None:
    import distributed

    own = not isinstance(scheduler, distributed.Client)
    client = connect(scheduler) if own else scheduler
    try:
        [ctx] = client.scatter([context], broadcast=True)
        futures = [client.submit(run_task, task, ctx, skip, pure=False) for task, skip in todo]
        try:
            for fut in distributed.as_completed(futures):
                if record(fut.result()):
                    break
        finally:
            client.cancel(futures)
    finally:
        if own:
            client.close()


def run_study(
    preset: Preset,
    X: np.ndarray,
    out: str | os.PathLike,
    *,
    world=None,
    true_probability: float = math.nan,
    true_std_error: float = math.nan,
    data_name: str = "",
    workers: int = 2,
    scheduler=None,
    progress: bool = True,
    max_units: int | None = None,
    opened=None,
) -> StudyRun:
    """Run (or resume) a study into `out`, then write the tidy and the summary table of the units done so far.

    X: (n, d) data of the preset's scenario; world: the true density (log_prob) or None; true_probability /
    true_std_error: the true collision probability of the preset's scenario x driver where known. opened: None or
    a callable run once the folder is accepted (the command's notes: a refused folder gets its one error line
    only). Figures and report: `scenario_risk.study.figures` / `.report`.
    """
    X = np.ascontiguousarray(X, dtype=np.float64)
    rows_in_file = int(X.shape[0])
    if preset.max_rows is not None:
        X = X[: preset.max_rows]
    lateral = None
    if preset.lateral_speed is not None:
        from scenario_risk.fixed_lateral_speed import REDUCED_NAMES, FixedLateralSpeed

        if X.shape[1] != len(REDUCED_NAMES):
            raise InputError(f"preset {preset.name}: a fixed lateral speed needs the {len(REDUCED_NAMES)} columns "
                             f"{', '.join(REDUCED_NAMES)}, got {X.shape[1]}")
        lateral = FixedLateralSpeed(preset.lateral_speed).describe()
    context = Context(X=X, preset=preset, world=world, true_probability=float(true_probability),
                      true_std_error=float(true_std_error))
    folder = StudyFolder(out)
    identity = {
        "preset": preset.identity(),
        "data": {"name": data_name, "rows": int(X.shape[0]), "rows_in_file": rows_in_file, "sha256": fingerprint(X),
                 "lateral_speed": lateral},
        "truth": {"known_density": world is not None,
                  "true_probability": None if math.isnan(true_probability) else float(true_probability)},
    }
    folder.open(identity)
    if opened is not None:
        opened()
    start = time.perf_counter()
    skipped, ran = execute(context, folder, workers=workers, scheduler=scheduler, progress=progress,
                           max_units=max_units)
    wall = time.perf_counter() - start
    table = summary = None
    if skipped + ran > 0:  # a partial study gets its tables too (the report says it is partial)
        table = folder.assemble()
        summary = summarize(table)
        summary.to_parquet(folder.summary, index=False)
    return StudyRun(total=preset.n_units, skipped=skipped, ran=ran, wall_s=wall, table=table, summary=summary)
