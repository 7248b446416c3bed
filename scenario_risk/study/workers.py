"""The local worker processes of a study: what every worker does when it starts.

A study's parent hands units to spawned worker processes (runner, dims). When the parent ends without its cleanup
(`kill`, a SIGTERM or SIGKILL, an out-of-memory kill), nobody is left to take a worker's result, yet the worker
would go on computing its unit for minutes (seen in session 12: two orphaned workers ran 12 min). So each worker
watches its parent and ends itself once the parent is gone.
"""

from __future__ import annotations

import os
import threading
import time

__all__ = ["start_worker"]

PARENT_POLL_S = 1.0
"""How often a worker looks for its parent [s]."""


def start_worker(poll_s: float = PARENT_POLL_S) -> None:
    """In a freshly started worker process: one thread per OpenMP pool (OMP_NUM_THREADS=1 unless set), and a daemon
    thread that ends the process (os._exit) as soon as its parent process is no longer its parent (the parent
    died: the worker was handed to another process)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="watch-parent", daemon=True).start()
