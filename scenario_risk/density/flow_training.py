"""Training the study's flow: many independent members at once, one early-stopping protocol, two trainers.

Training: 80/20 split, full-batch Adam (lr 1e-3), <= 5000 iterations, patience 100 on the validation
log-likelihood (evaluation mode), best parameters kept, best of 4 initialisations.

Why it is fast: K members (initialisations x data sets) live in one (K, P) parameter matrix and run through
batched matrix products (flow_model); one Adam update, one snapshot of the best parameters and one early-stopping
test per iteration serve all members; a member leaves the batch at the iteration it stops.

On the CPU the default trainer is "numba" up to d = COMPILED_MAX_D = 4 and "loops" above it instead (flow_numba_trainer, on flow_kernels): code generated per
(d, H, B, L) keeps one point's MADE in registers and vectorises across points; the permutations are moved into the
data (batch norm reads its rows in the next layer's order), which makes every mask a compile-time constant, so
masked weights cost nothing; one member per thread. Same model, split, initialisation and protocol as the torch trainer (tests compare losses and
gradients with torch autograd to 2e-15 of the largest gradient, and check that both trainers stop every member at
the same iteration); only the dropout noise stream differs.

The "loops" trainer (flow_loop_trainer) is the numba trainer's training (canonical layout, dropout stream, batch
norm, Adam, protocol) with the MADE written as dimension-generic loops instead of generated code: compiled once for
every d (about a minute), equal to the generated trainer to rounding (tests/test_density_flow_loop_trainer.py).

The early-stopping protocol, one for all trainers: after every iteration the member's validation log-likelihood
(evaluation mode) is computed; if it is strictly higher than the best so far, the parameters and running statistics
are kept as the best; a member stops at the first iteration `patience` iterations after its best (n_iter_ =
best_iter_ + patience), or at max_iter. NaN never counts as an improvement.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from scenario_risk.density.base import check_fit_data
from scenario_risk.density.flow_model import (FlowSettings, Params, _flat, _flow_log_prob, _Layout, _member_init,
                                              _member_masks, _select)
from scenario_risk.density.flow_loop_trainer import _train_loops
from scenario_risk.density.flow_numba_trainer import _train_numba
from scenario_risk.errors import InputError

__all__ = ["FittedFlow", "train_flows", "COMPILED_MAX_D"]

COMPILED_MAX_D = 4
"""Largest d for which trainer="auto" (and the CPU sampler, flow.NormalizingFlow.sample) uses the generated,
compiled kernels; above it, on the CPU, the dimension-generic compiled loops run: the loop trainer
(flow_loop_trainer, the same training to rounding) and the loop inverse (flow_inverse_loops). Why: the generated code
is straight-line MADE code, whose size grows as d^2 and LLVM's compile time faster (measured on this 2-core machine
under load: about a minute at d = 4, 27 min at d = 8, 95 min at d = 12, unfinished after 80 min at d = 20; once per
machine and shape); the loops compile once for every d (100 s from a fresh cache under load). Cached, the generated
trainer is the faster one at d = 4 and 8 (the loop trainer takes 2.0-2.4 x its fit time at d = 4, 1.2-1.5 x at
d = 8, docs/benchmarks/bench_flow_loop_trainer.txt), but a first fit at d = 5 to 8 that waits up to half an hour for
its compile is a trap (it was 8 until session 12: the d = 8 scenario lead-braking-k4 compiled for 27 min before its
first flow), so the generated code serves d <= 4, every base scenario's dimension, where its compile is a minute.
Both compiled trainers are much faster than torch's (loops: 8-10 x at d = 8, 1.1-27 x at d = 12 and 20, n = 1000,
3000). Devices other than the CPU train with torch."""

_ADAM_BETAS = (0.9, 0.999)
_ADAM_EPS = 1e-8


@dataclass(frozen=True)
class FittedFlow:
    """The member chosen for one data set (best validation log-likelihood of its n_init), in float64 on `device`:
    params and running statistics as flow_model takes them, the MADE input degrees (L, d), and its training record
    (validation log-likelihoods [nats] and iterations run of every initialisation)."""

    seed: int
    device: torch.device
    d: int
    params: Params
    running: torch.Tensor
    degrees: np.ndarray
    val_log_likelihood: float
    init_val_log_likelihoods: np.ndarray
    init_n_iter: np.ndarray
    n_iter: int
    best_iter: int


# ----------------------------------------------------------------------------------------------------------------
# Members: the split per data set; initialisation and permutations per (data set, init)
# ----------------------------------------------------------------------------------------------------------------


def _split(n: int, val_fraction: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random (train, validation) index split; at least 2 points on each side (batch-norm variance)."""
    n_val = min(max(2, int(round(val_fraction * n))), n - 2)
    perm = rng.permutation(n)
    return perm[n_val:], perm[:n_val]


@dataclass
class _Members:
    """The K = n_init x len(data) members of one batched run, member k = i * n_init + j for data set i, init j."""

    layout: _Layout
    train_sets: list[np.ndarray]
    val_sets: list[np.ndarray]
    masks: list[list[dict[str, np.ndarray]]]
    params: list[Params]
    degrees: list[np.ndarray]

    def structure(self, flat: list[torch.Tensor]) -> Params:
        """Flat tensors (the order of flow_model._flat) -> per-layer dicts."""
        it_ = iter(flat)
        return [{k: next(it_) for k in self.layout.shapes} for _ in range(self.layout.L)]


def _members(data: list[np.ndarray], seeds: list[int], settings: FlowSettings) -> _Members:
    layout = _Layout(data[0].shape[1], settings)
    m = _Members(layout, [], [], [], [], [])
    for X, seed in zip(data, seeds):
        tr, va = _split(X.shape[0], settings.val_fraction, np.random.default_rng([seed, 0]))
        for j in range(settings.n_init):
            rng = np.random.default_rng([seed, 1, j])
            masks, deg = _member_masks(layout, rng)
            gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
            m.params.append(_member_init(layout, masks, gen))
            m.masks.append(masks)
            m.degrees.append(deg)
            m.train_sets.append(X[tr])
            m.val_sets.append(X[va])
    return m


def _pick_best(results: dict[int, tuple], members: _Members, settings: FlowSettings, seeds: list[int],
               dev: torch.device) -> list[FittedFlow]:
    """The member with the best validation log-likelihood of every data set.
    results: member index -> (flat best parameters, best running statistics, best val, best iter, iterations)."""
    n_init = settings.n_init
    vals = np.array([[results[i * n_init + j][2] for j in range(n_init)] for i in range(len(seeds))])
    fitted = []
    for i, seed in enumerate(seeds):
        j = int(np.argmax(np.where(np.isfinite(vals[i]), vals[i], -np.inf)))
        flat, run_k, val_k, best_it, n_it = results[i * n_init + j]
        fitted.append(FittedFlow(
            seed=seed, device=dev, d=members.layout.d,
            params=[{k: v.to(device=dev, dtype=torch.float64) for k, v in p.items()} for p in members.structure(flat)],
            running=run_k.to(device=dev, dtype=torch.float64), degrees=members.degrees[i * n_init + j],
            val_log_likelihood=float(vals[i, j]), init_val_log_likelihoods=vals[i].copy(),
            init_n_iter=np.array([results[i * n_init + m][4] for m in range(n_init)]), n_iter=n_it, best_iter=best_it,
        ))
    return fitted


# ----------------------------------------------------------------------------------------------------------------
# The batched run
# ----------------------------------------------------------------------------------------------------------------


def _resolve_device(device: str | torch.device) -> torch.device:
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise InputError(f"device: not a torch device ({exc})") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise InputError(f"device: {device!r} requested but CUDA is not available here")
    return dev


class _FitProgress:
    """A progress bar over a batched flow fit, on stderr and only on a terminal: members trained (each stops early
    once its validation log-likelihood has not improved for `patience` iterations) and the iteration each running
    member has reached (of at most max_iter). Members train in parallel threads, as many at once as there are
    cores."""

    def __init__(self, n_members: int, max_iter: int, desc: str) -> None:
        from tqdm.auto import tqdm

        self.n_members, self.max_iter = n_members, max_iter
        self._bar = tqdm(total=n_members, desc=desc, unit="member", leave=False, dynamic_ncols=True, disable=None)

    def show(self, progress: np.ndarray) -> None:
        """progress (K,): iteration running (0: not started), or -(iterations run) once a member stopped."""
        self._bar.n = int((progress < 0).sum())
        running = sorted((int(i) for i in progress if i > 0), reverse=True)
        self._bar.set_postfix_str(f"iteration {', '.join(map(str, running[:4]))} of at most {self.max_iter}"
                                  if running else "", refresh=False)
        self._bar.refresh()

    def close(self) -> None:
        self._bar.close()


def train_flows(
    datasets: Sequence[np.ndarray],
    seeds: Sequence[int],
    *,
    settings: FlowSettings,
    device: str | torch.device = "cpu",
    max_members: int | None = None,
    trainer: str = "auto",
    progress: bool = False,
) -> list[FittedFlow]:
    """One fitted member per data set, trained in batched runs (the arguments of flow.fit_flows, which says more)."""
    if len(datasets) != len(seeds):
        raise InputError(f"fit_flows: {len(datasets)} data sets but {len(seeds)} seeds")
    if len(datasets) == 0:
        return []
    data = [check_fit_data(X) for X in datasets]
    d = data[0].shape[1]
    for i, X in enumerate(data):
        if X.shape[1] != d:
            raise InputError(f"fit_flows: data set {i} has {X.shape[1]} columns, data set 0 has {d}")
        if X.shape[0] < 5:
            raise InputError(f"fit_flows: data set {i} has {X.shape[0]} points; a flow needs at least 5")
    seeds = [int(s) for s in seeds]
    dev = _resolve_device(device)
    if trainer not in ("auto", "numba", "loops", "torch"):
        raise InputError(f"fit_flows trainer: expected 'auto', 'numba', 'loops' or 'torch', got {trainer!r}")
    if trainer == "auto":
        trainer = "torch" if dev.type != "cpu" else "numba" if d <= COMPILED_MAX_D else "loops"
    if trainer != "torch" and dev.type != "cpu":
        raise InputError(f"fit_flows: the {trainer} trainer runs on the CPU only, device is {device!r}")
    per_run = len(data) if max_members is None else max(1, int(max_members) // settings.n_init)
    fitted: list[FittedFlow] = []
    for start in range(0, len(data), per_run):
        batch = data[start : start + per_run]
        bar = None
        if progress:
            label = "fitting the flow" if len(data) == 1 else f"fitting flows {start + 1}-{start + len(batch)} of {len(data)}"
            bar = _FitProgress(len(batch) * settings.n_init, settings.max_iter, label)
        try:
            fitted += _fit_batch(batch, seeds[start : start + per_run], settings, dev, trainer, bar)
        finally:
            if bar is not None:
                bar.close()
    return fitted


def _fit_batch(data: list[np.ndarray], seeds: list[int], settings: FlowSettings, dev: torch.device, trainer: str,
               bar: _FitProgress | None = None) -> list[FittedFlow]:
    members = _members(data, seeds, settings)
    if trainer == "numba":
        results = _train_numba(members, settings, seeds, bar)
    elif trainer == "loops":
        results = _train_loops(members, settings, seeds, bar)
    else:
        results = _train_torch(members, settings, seeds, dev, bar)
    return _pick_best(results, members, settings, seeds, dev)


# ----------------------------------------------------------------------------------------------------------------
# The torch trainer: all members in one batched graph (on any torch device)
# ----------------------------------------------------------------------------------------------------------------


def _pad(arrays: list[np.ndarray], d: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """Stack arrays (n_k, d) into (K, n_max, d) with a (K, n_max, 1) row weight in {0, 1}; flag equal sizes."""
    n_max = max(a.shape[0] for a in arrays)
    out = np.zeros((len(arrays), n_max, d))
    weight = np.zeros((len(arrays), n_max, 1))
    for k, a in enumerate(arrays):
        out[k, : a.shape[0]] = a
        weight[k, : a.shape[0]] = 1.0
    return out, weight, all(a.shape[0] == n_max for a in arrays)


class _Dropout:
    """Dropout multipliers (0 or 1 / keep) for all layers and blocks of one iteration, from one seeded stream.

    On the CPU the uniforms come from numpy (several times faster than torch's CPU bernoulli); on other devices
    from a torch generator on that device.
    """

    def __init__(self, p: float, seed: int, dev: torch.device, dtype: torch.dtype) -> None:
        self.keep, self.dev, self.dtype = 1.0 - p, dev, dtype
        self.np_rng = np.random.default_rng(seed)
        self.gen = None if dev.type == "cpu" else torch.Generator(device=dev).manual_seed(seed)

    def draw(self, L: int, B: int, K: int, N: int, H: int) -> list[list[torch.Tensor]]:
        if self.keep == 1.0:
            u = torch.ones((L, B, K, N, H), dtype=self.dtype, device=self.dev)
            return [list(x) for x in u]
        if self.gen is None:
            u = torch.from_numpy(self.np_rng.random((L, B, K, N, H), dtype=np.float32))
        else:
            u = torch.rand((L, B, K, N, H), generator=self.gen, device=self.dev)
        m = (u < self.keep).to(self.dtype).mul_(1.0 / self.keep)
        return [list(x) for x in m]


class _TorchBatch:
    """The torch trainer's state of the members still training: row r of every tensor is member ids[r]; rows leave
    (`keep`) as members stop."""

    def __init__(self, members: _Members, dev: torch.device, dtype: torch.dtype) -> None:
        layout, K = members.layout, len(members.params)
        d, L = layout.d, layout.L
        self.structure = members.structure
        as_t = lambda a: torch.as_tensor(a, dtype=dtype, device=dev)  # noqa: E731
        Xtr, wtr, self.tr_equal = _pad(members.train_sets, d)
        Xva, wva, _ = _pad(members.val_sets, d)
        self.Xtr, self.wtr, self.Xva, wva = as_t(Xtr), as_t(wtr), as_t(Xva), as_t(wva)
        self.wtr2, self.wva2 = self.wtr.squeeze(-1), wva.squeeze(-1)
        self.tr_count, self.va_count = self.wtr2.sum(1), self.wva2.sum(1)
        params: Params = [
            {k: torch.cat([m[layer][k] for m in members.params]).to(device=dev, dtype=dtype) for k in layout.shapes}
            for layer in range(L)
        ]
        self.wmask: Params = [
            {k: as_t(np.stack([m[layer][k] for m in members.masks])) for k in members.masks[0][layer]}
            for layer in range(L)
        ]
        self.masked_names = [(layer, k) for layer in range(L) for k in layout.shapes if k in self.wmask[layer]]
        self.running = torch.zeros((K, L, 2, 1, d), dtype=dtype, device=dev)
        self.running[:, :, 1] = 1.0
        self.leaves = _flat(params)
        for t in self.leaves:
            t.requires_grad_(True)
        self.adam_m = [torch.zeros_like(t) for t in self.leaves]
        self.adam_v = [torch.zeros_like(t) for t in self.leaves]
        self.best = [t.detach().clone() for t in self.leaves]
        self.best_running = self.running.clone()
        self.best_val = torch.full((K,), -math.inf, dtype=dtype, device=dev)
        self.best_iter = torch.zeros(K, dtype=torch.long, device=dev)
        self.ids = torch.arange(K, device=dev)  # original member index of each row still in the batch

    def training_loss(self, drops: list[list[torch.Tensor]], momentum: float) -> tuple[torch.Tensor, torch.Tensor]:
        """The sum of per-member mean losses (every member gets exactly its own gradient), and the updated running
        statistics."""
        logp, new_running = _flow_log_prob(
            self.structure(self.leaves), self.running, self.Xtr, drops=drops,
            row_weight=None if self.tr_equal else self.wtr, momentum=momentum,
        )
        lsum = logp.sum(1) if self.tr_equal else (logp * self.wtr2).sum(1)
        return -(lsum / self.tr_count).sum(), new_running

    def adam_step(self, grads: list[torch.Tensor], it: int, lr: float) -> None:
        """One Adam update of every member (iteration it >= 1), in place; call under torch.no_grad()."""
        b1, b2 = _ADAM_BETAS
        gp = self.structure(grads)
        # masked weights start at 0 and, with zero gradients, Adam keeps them exactly at 0
        names = self.masked_names
        torch._foreach_mul_([gp[l][k] for l, k in names], [self.wmask[l][k] for l, k in names])
        torch._foreach_mul_(self.adam_m, b1)
        torch._foreach_add_(self.adam_m, grads, alpha=1.0 - b1)
        torch._foreach_mul_(self.adam_v, b2)
        torch._foreach_addcmul_(self.adam_v, grads, grads, value=1.0 - b2)
        denom = torch._foreach_sqrt(self.adam_v)
        torch._foreach_div_(denom, math.sqrt(1.0 - b2**it))
        torch._foreach_add_(denom, _ADAM_EPS)
        torch._foreach_addcdiv_(self.leaves, self.adam_m, denom, value=-lr / (1.0 - b1**it))

    def keep_best(self, it: int) -> None:
        """Validation log-likelihood (evaluation mode) of every member; where it improved, keep the parameters and
        running statistics as the best. Under torch.no_grad()."""
        val_lp, _ = _flow_log_prob(self.structure(self.leaves), self.running, self.Xva)
        val = (val_lp * self.wva2).sum(1) / self.va_count
        improved = val > self.best_val  # NaN never improves
        self.best_val = torch.where(improved, val, self.best_val)
        self.best_iter = torch.where(improved, it, self.best_iter)
        for t, b_ in zip(self.leaves, self.best):
            b_.copy_(torch.where(improved.view(-1, *([1] * (t.dim() - 1))), t, b_))
        self.best_running = torch.where(improved[:, None, None, None, None], self.running, self.best_running)

    def retire(self, rows: torch.Tensor, it: int, results: dict[int, tuple]) -> None:
        """Record the best state of the members in rows, stopped after iteration it (the form of `_pick_best`)."""
        for r in rows.tolist():
            results[int(self.ids[r])] = ([t[r : r + 1].clone() for t in self.best],
                                         self.best_running[r : r + 1].clone(), float(self.best_val[r]),
                                         int(self.best_iter[r]), it)

    def keep(self, alive: torch.Tensor) -> None:
        """Keep only the rows alive (the members still training)."""
        self.ids, self.Xtr, self.wtr, self.wtr2 = self.ids[alive], self.Xtr[alive], self.wtr[alive], self.wtr2[alive]
        self.Xva, self.wva2 = self.Xva[alive], self.wva2[alive]
        self.tr_count, self.va_count = self.tr_count[alive], self.va_count[alive]
        self.wmask = _select(self.wmask, alive)
        self.leaves = [t.detach()[alive].requires_grad_(True) for t in self.leaves]
        self.adam_m = [t[alive] for t in self.adam_m]
        self.adam_v = [t[alive] for t in self.adam_v]
        self.best = [t[alive] for t in self.best]
        self.running, self.best_running = self.running[alive], self.best_running[alive]
        self.best_val, self.best_iter = self.best_val[alive], self.best_iter[alive]


def _train_torch(members: _Members, settings: FlowSettings, seeds: list[int], dev: torch.device,
                 bar: _FitProgress | None) -> dict[int, tuple]:
    """Train every member in one batched torch graph; results as in `_pick_best`."""
    layout, K = members.layout, len(members.params)
    dtype = torch.float32 if settings.dtype == "float32" else torch.float64
    batch = _TorchBatch(members, dev, dtype)
    dropout = _Dropout(settings.dropout, int(np.random.default_rng([*seeds, 2]).integers(2**62)), dev, dtype)
    results: dict[int, tuple] = {}
    it = 0
    for it in range(1, settings.max_iter + 1):
        drops = dropout.draw(layout.L, layout.B, batch.Xtr.shape[0], batch.Xtr.shape[1], layout.H)
        loss, new_running = batch.training_loss(drops, settings.bn_momentum)
        grads = list(torch.autograd.grad(loss, batch.leaves))
        with torch.no_grad():
            batch.running = new_running
            batch.adam_step(grads, it, settings.lr)
            batch.keep_best(it)
            if bar is not None and it % 10 == 0:
                bar.show(np.array([-results[k][4] if k in results else it for k in range(K)]))
            # the one early-stopping protocol (flow_kernels' train_member runs the same): checked after every
            # iteration, a member stops at the first iteration `patience` after its best, its best kept
            stopped = (it - batch.best_iter) >= settings.patience
            if bool(stopped.any()):
                batch.retire(torch.nonzero(stopped).squeeze(1), it, results)
                if bool(stopped.all()):
                    batch.ids = batch.ids[:0]
                    break
                batch.keep(torch.nonzero(~stopped).squeeze(1))
    batch.retire(torch.arange(batch.ids.numel(), device=dev), it, results)
    if bar is not None:
        bar.show(np.array([-results[k][4] for k in range(K)]))
    return results
