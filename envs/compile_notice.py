"""A one-time notice before the simulation kernels compile: the first run after install (or after a change to
their source) compiles them with numba for several seconds, then numba's on-disk cache makes later processes
load them in about a second.

Shown on stderr only when stderr is a terminal and not asked to be quiet (tqdm's disable=None convention).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

KERNEL_MODULES: tuple[str, ...] = ("envs.physics", "envs.fsm", "envs.scenarios.cut_in.kernel")
"""Modules whose compiled (numba, cache=True) functions every simulation path calls (the fused rollout too)."""

_shown = False


def uncompiled(modules: Sequence[str] = KERNEL_MODULES) -> list[str]:
    """The cached compiled functions that the next simulation will compile: those of every module in `modules`
    none of whose functions this process has loaded or numba's disk cache holds for the current source. [] when
    the kernels are ready.

    Per module, not per function: numba's cache is stamped per source file, so a fresh install or an edit makes a
    whole module cold at once, while a function that only one path uses (the vector env's step, say) may stay
    uncompiled for good in an installation that never takes that path; it is not worth a notice each time.
    """
    from numba.core.registry import CPUDispatcher

    missing = []
    for name in modules:
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        cold, any_ready = [], False
        for attr, obj in vars(module).items():
            if not isinstance(obj, CPUDispatcher) or getattr(obj, "__module__", None) != name:
                continue
            index_file = getattr(getattr(obj, "_cache", None), "_cache_file", None)
            if index_file is None:  # not disk-cached: compiled every time, nothing to announce
                continue
            try:
                ready = bool(obj.signatures) or bool(index_file._load_index())  # {}: missing or stale source stamp
            except Exception:
                ready = True  # numba internals moved: say nothing rather than something wrong
            any_ready |= ready
            if not ready:
                cold.append(f"{name}.{attr}")
        if not any_ready:
            missing += cold
    return missing


def notify_compile(quiet: bool = False, stream=None) -> bool:
    """Print the notice once per process if the kernels will compile; True if printed."""
    global _shown
    stream = stream or sys.stderr
    if _shown or quiet or not getattr(stream, "isatty", lambda: False)():
        return False
    if not uncompiled():
        return False
    print("compiling the simulation kernels (numba; once after install, about 10-20 s; cached on disk for "
          "every later run) ...", file=stream, flush=True)
    _shown = True
    return True
