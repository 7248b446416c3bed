"""The cut-in's generic fused rollout with the FSM equals its former FSM-only kernel (tests/cut_in_kernel_oracle.py)
bit for bit, on every outcome column of 200 000 random valid cut-ins."""

from __future__ import annotations

import numpy as np

import envs
from envs.scenarios.cut_in.env import RANDOM_PARAMS_HIGH, RANDOM_PARAMS_LOW
from envs.params import is_valid
from cut_in_kernel_oracle import rollout_batch as oracle_rollout_batch

N = 200_000


def _valid_cut_ins(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rows = []
    while sum(len(r) for r in rows) < n:
        X = rng.uniform(RANDOM_PARAMS_LOW, RANDOM_PARAMS_HIGH, size=(n, 4))
        rows.append(X[is_valid(X)])
    return np.ascontiguousarray(np.concatenate(rows)[:n])


def test_generic_rollout_equals_the_former_fsm_kernel():
    X = _valid_cut_ins(N, seed=157)
    expected = {"collision": np.zeros(N, dtype=bool), "min_ttc": np.empty(N), "impact_speed": np.empty(N)}
    oracle_rollout_batch(X, expected["collision"], expected["min_ttc"], expected["impact_speed"])
    out = envs.rollout(X, controller="fsm")
    assert 0 < expected["collision"].sum() < N  # both outcomes occur
    for key in expected:
        assert out[key].dtype == expected[key].dtype
        np.testing.assert_array_equal(out[key], expected[key], err_msg=key)
        assert np.array_equal(np.signbit(out[key]), np.signbit(expected[key])), key  # -0.0 too
