"""The CPU trainer of the study's flow: the generated, vectorised numba kernels (flow_kernels) on every member, one
member per thread, and the glue between the torch layout of the parameters and the kernels' canonical one.

An alternative to the batched torch graph (flow_training), whose cost on a CPU is per-operation memory traffic over
(K, N, H) activations of a tiny network (H = 2d = 8): the generated code keeps a point's whole MADE in registers and
vectorises across points, with a hand-derived backward pass; members are independent, so they run in parallel
(prange), each with its own early stopping (the protocol of flow_training) and no padding. The torch functions of
flow_model are its oracle (tests compare losses, gradients and validation log-likelihoods through
`_numba_loss_grad` and `_numba_eval_mean`).
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

import numpy as np
import torch

from scenario_risk.density import flow_kernels
from scenario_risk.density.flow_kernels import steps
from scenario_risk.density.flow_model import FlowSettings, _flat, _Layout

if TYPE_CHECKING:
    from scenario_risk.density.flow_training import _FitProgress, _Members

__all__: list[str] = []


def _train_numba(members: _Members, settings: FlowSettings, seeds: list[int],
                 bar: _FitProgress | None = None) -> dict[int, tuple]:
    """Run the generated CPU kernels on all members (one per thread); results as in `_pick_best`."""
    layout = members.layout
    d, H, B, L, K = layout.d, layout.H, layout.B, layout.L, len(members.params)
    states, data = pack_members(members, flow_kernels.canonical_index)
    best = best_buffers(data[0], L, d)
    args = (*data, member_seeds(seeds, settings.n_init, K), float(settings.dropout), float(settings.bn_momentum),
            float(settings.lr), int(settings.max_iter), int(settings.patience), *best)
    _run_kernel(flow_kernels.kernels(d, H, B, L).train_all, args, bar, best[-1])
    return unpack_results(members, states, *best[:-1])


# ----------------------------------------------------------------------------------------------------------------
# Glue between flow_training's members (torch layout) and a compiled trainer's canonical arrays; shared with
# flow_loop_trainer
# ----------------------------------------------------------------------------------------------------------------


def pack_members(members: _Members, canonical_index) -> tuple[list, tuple]:
    """The members in a compiled trainer's canonical layout: (states, (thetas (K, P), training rows, their offsets
    (K + 1,), validation rows, their offsets, perms (K, L, d))); states: each member's (canonical index, perms)
    from canonical_index(d, H, B, L, degrees)."""
    layout = members.layout
    d, H, B, L = layout.d, layout.H, layout.B, layout.L
    states = [canonical_index(d, H, B, L, deg) for deg in members.degrees]
    thetas_t = np.stack([torch.cat([t.reshape(-1) for t in _flat(p)]).numpy() for p in members.params])
    thetas = np.ascontiguousarray(np.stack([th[idx] for th, (idx, _) in zip(thetas_t, states)]))
    perms = np.ascontiguousarray(np.stack([pm for _, pm in states]))
    tr_off = np.concatenate([[0], np.cumsum([len(a) for a in members.train_sets])]).astype(np.int64)
    va_off = np.concatenate([[0], np.cumsum([len(a) for a in members.val_sets])]).astype(np.int64)
    train = np.ascontiguousarray(np.concatenate(members.train_sets), dtype=np.float64)
    val = np.ascontiguousarray(np.concatenate(members.val_sets), dtype=np.float64)
    return states, (thetas, train, tr_off, val, va_off, perms)


def member_seeds(seeds: list[int], n_init: int, K: int) -> np.ndarray:
    """The dropout stream's key of every member (K,): initialisation k % n_init of data set k // n_init."""
    return np.array(
        [np.random.SeedSequence([seeds[k // n_init], 3, k % n_init]).generate_state(1, np.uint64)[0] for k in range(K)],
        dtype=np.uint64,
    )


def best_buffers(thetas: np.ndarray, L: int, d: int) -> tuple:
    """What a compiled trainer writes: (best_theta, best_running (K, L, 2, d), best_val, best_iter, n_iter,
    progress (K,), the members' iterations so far)."""
    K = thetas.shape[0]
    return (thetas.copy(), np.zeros((K, L, 2, d)), np.empty(K), np.zeros(K, dtype=np.int64),
            np.zeros(K, dtype=np.int64), np.zeros(K, dtype=np.int64))


def unpack_results(members: _Members, states: list, best_theta: np.ndarray, best_running: np.ndarray,
                   best_val: np.ndarray, best_iter: np.ndarray, n_iter: np.ndarray) -> dict[int, tuple]:
    """The trainer's best members back in the torch layout, as flow_training._pick_best takes them."""
    layout = members.layout
    L = layout.L
    sizes = [int(np.prod(s)) for s in layout.shapes.values()] * L
    shapes = [s for s in layout.shapes.values()] * L
    results = {}
    for k in range(len(states)):
        theta_k = np.empty_like(best_theta[k])
        theta_k[states[k][0]] = best_theta[k]
        flat = [torch.from_numpy(c.copy()).reshape(1, *s)
                for c, s in zip(np.split(theta_k, np.cumsum(sizes)[:-1]), shapes)]
        running = torch.from_numpy(_running_to_torch_order(best_running[k], members.degrees[k])[None, :, :, None, :]
                                   .copy())
        results[k] = (flat, running, float(best_val[k]), int(best_iter[k]), int(n_iter[k]))
    return results


def _run_kernel(train_all, args: tuple, bar: _FitProgress | None, progress: np.ndarray) -> None:
    """train_all(*args), showing the members' iterations (progress, written by the kernel) on the bar if any."""
    if bar is None:
        train_all(*args)
        return
    # the kernel releases the GIL: train in a thread, show its members' iterations from here
    failure: list[BaseException] = []

    def train() -> None:
        try:
            train_all(*args)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
            failure.append(exc)

    worker = threading.Thread(target=train, name="flow-training", daemon=True)
    worker.start()
    while True:  # the last report comes after the training ended: every member's final count
        worker.join(0.25)
        bar.show(progress)
        if not worker.is_alive():
            break
    if failure:
        raise failure[0]


def _member_kernel_state(layout: _Layout, degrees: np.ndarray):
    """(kernel module, canonical index, perms) of one member with input degrees (L, d)."""
    d, H, B, L = layout.d, layout.H, layout.B, layout.L
    idx, perms = flow_kernels.canonical_index(d, H, B, L, degrees)
    return flow_kernels.kernels(d, H, B, L), idx, perms


def _running_to_torch_order(running_c: np.ndarray, degrees: np.ndarray) -> np.ndarray:
    """(L, 2, d) canonical running statistics -> data-order (L, 2, d)."""
    out = np.empty_like(running_c)
    for layer in range(running_c.shape[0]):
        out[layer][:, np.argsort(degrees[layer], kind="stable")] = running_c[layer]
    return out


def _numba_loss_grad(layout: _Layout, theta: np.ndarray, degrees: np.ndarray, X: np.ndarray,
                     drops: np.ndarray | None) -> tuple[float, np.ndarray, np.ndarray]:
    """The numba trainer's training-mode loss (mean negative log-likelihood), gradient and batch statistics for one
    member in the torch layout: theta (P,), X (N, d), drops (L, B, N, H) dropout multipliers or None.
    Returns (loss, grad (P,), stats (L, 2, d) in data order). For tests: the trainer itself never leaves the kernel."""
    d, H, B, L = layout.d, layout.H, layout.B, layout.L
    mod, idx, perms = _member_kernel_state(layout, degrees)
    T = steps.TILE
    N = X.shape[0]
    nt = (N + T - 1) // T
    oys, odr, og, og2, size = mod.workspace_layout(nt)
    P = idx.shape[0]
    A = np.zeros(2 * P + size)  # one allocation, as in the trainer: the code path cannot depend on addresses
    theta_c, grad_c, W = A[:P], A[P : 2 * P], A[2 * P :]
    theta_c[:] = theta[idx]
    steps.tile_rows(np.ascontiguousarray(X, dtype=np.float64), perms[0], W[: nt * d * T])
    DR = np.ones((L, nt, B * H, T))
    if drops is not None:
        for n in range(N):
            DR[:, n // T, :, n % T] = drops[:, :, n, :].reshape(L, B * H)
    W[odr:og] = DR.reshape(-1)
    stats = np.empty((L, 2, d))
    loss = mod.loss_grad(theta_c, W, perms, nt, N, grad_c, stats)
    grad = np.empty_like(grad_c)
    grad[idx] = grad_c
    return float(loss), grad, _running_to_torch_order(stats, degrees)


def _numba_eval_mean(layout: _Layout, theta: np.ndarray, running: np.ndarray, degrees: np.ndarray,
                     X: np.ndarray) -> float:
    """The numba trainer's validation criterion (evaluation-mode mean log-likelihood) in the torch layout:
    theta (P,), running (L, 2, d) in data order, X (N, d)."""
    d, L = layout.d, layout.L
    mod, idx, perms = _member_kernel_state(layout, degrees)
    T = steps.TILE
    N = X.shape[0]
    nt = (N + T - 1) // T
    V = np.zeros(3 * nt * d * T)
    steps.tile_rows(np.ascontiguousarray(X, dtype=np.float64), np.arange(d), V[: nt * d * T])
    running_c = np.empty_like(running)
    for layer in range(L):
        running_c[layer] = running[layer][:, np.argsort(degrees[layer], kind="stable")]
    return float(mod.eval_mean(np.ascontiguousarray(theta[idx]), running_c, V, perms, nt, N, np.empty((3, d))))
