"""`envs.rollout`: outcomes of many cut-in runs at once."""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.kernel import rollout_batch
from envs.params import validate

DEFAULT_CHUNK = 262_144
"""Rows simulated per chunk: bounds the working memory whatever the size of X."""


def rollout(X, controller: Any = "fsm", chunk_size: int = DEFAULT_CHUNK) -> dict[str, np.ndarray]:
    """Simulate every parameter row of X (n, 4) to its end; returns (n,) arrays.

    `collision` (bool), `min_ttc` [s] (+inf: never on a collision course), `impact_speed` [m/s] (0 without
    collision). controller="fsm" runs the fused compiled path. Any other controller, a batched policy with
    `act(obs (n, k)) -> (n, 1)` and optionally `reset(n)`, is stepped through the native vector env.
    """
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    X = np.asarray(X) if not isinstance(X, np.ndarray) else X
    n = 1 if np.ndim(X) == 1 else len(X)
    out = {
        "collision": np.zeros(n, dtype=bool),
        "min_ttc": np.empty(n),
        "impact_speed": np.empty(n),
    }
    if isinstance(controller, str) and controller != "fsm":
        raise ValueError(f"unknown controller {controller!r}: use 'fsm' or a batched policy with act(obs)")
    for start in range(0, n, chunk_size):
        chunk = validate(X[start : start + chunk_size] if np.ndim(X) > 1 else X, copy=False)
        sl = slice(start, start + len(chunk))
        if isinstance(controller, str):
            rollout_batch(chunk, out["collision"][sl], out["min_ttc"][sl], out["impact_speed"][sl])
        else:
            from envs.vector import run_policy

            res = run_policy(chunk, controller)
            for key in out:
                out[key][sl] = res[key]
    return out
