"""The loop-based compiled flow trainer (flow_loop_trainer) against its oracles: torch autograd and the generated
kernels per step (same member, data and dropout multipliers), and whole trainings against the generated trainer
and the torch trainer on the same data, seed, initial parameters and dropout masks.

What "the same" means: the loop trainer runs the generated trainer's canonical parameters, workspace, dropout stream
(flow_kernels.steps.dropout_fill: the same masks element for element), batch-norm, Adam and early-stopping steps;
only the MADE arithmetic is written differently (loops), so sums run in another order and results agree to
rounding. Over a training, the differences stay at rounding level (5e-11 of the largest parameter) in every
parameter but two kinds whose training gradient is zero in exact arithmetic (batch norm removes it): the shift half
of every layer's b_out, and the last layer's bn_b (its gradient is bn_b itself plus rounding). There the gradient is
rounding noise, which Adam's normalised step turns into small drifts (up to 5e-5 for the last bn_b early in a
training); that shifts every base coordinate z by as much. So the tests compare those entries loosely, every other
parameter to 1e-9 of the largest, and the fitted log-densities to 1e-8 once the last bn_b is set equal (the b_out
shifts are compensated by the running means, which agree to 1e-8); every member stops at the same iteration.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from scenario_risk.density import FlowSettings, fit_flows
from scenario_risk.density import flow_loop_trainer as LT
from scenario_risk.density import flow_model as M
from scenario_risk.density import flow_numba_trainer as NT
from scenario_risk.density import flow_training as T
from scenario_risk.density.flow_kernels import steps
from helpers.flow_members import random_member

torch.set_num_threads(1)


def _step_case(d: int, N: int = steps.TILE + 44):
    layout, params, fmask, degrees = random_member(d, 0)
    rng = np.random.default_rng(1)
    X = rng.normal(size=(N, d)) * 3 + 5
    drops = (rng.random((layout.L, layout.B, N, layout.H)) < 0.8) / 0.8
    theta = torch.cat([t.detach().reshape(-1) for t in M._flat(params)]).numpy().copy()
    return layout, params, fmask, degrees, X, drops, theta


@pytest.mark.parametrize("d", [1, 3, 12, 20])
def test_loop_loss_gradient_and_statistics_equal_torch_autograd(d: int) -> None:
    """One training step (two tiles, the second partial; dropout): the tolerance of the generated kernels' test,
    2e-15 of the largest gradient; the evaluation-mode criterion to 1e-12."""
    layout, params, fmask, degrees, X, drops, theta = _step_case(d)
    leaves = M._flat(params)
    for t in leaves:
        t.requires_grad_(True)
    running = torch.zeros((1, layout.L, 2, 1, d), dtype=torch.float64)
    tdrops = [[torch.from_numpy(drops[l, r][None]) for r in range(layout.B)] for l in range(layout.L)]
    lp, stats_t = M._flow_log_prob(params, running, torch.from_numpy(X[None]), drops=tdrops, momentum=1.0)
    loss = -lp.mean()
    g_torch = torch.cat([g.reshape(-1) for g in torch.autograd.grad(loss, leaves)]).numpy()
    loss_lt, grad, stats = LT._loop_loss_grad(layout, theta, degrees, X, drops)
    assert loss_lt == pytest.approx(loss.item(), rel=2e-15)
    assert (grad[fmask == 0] == 0).all()  # masked weights are never read nor written
    np.testing.assert_allclose(grad, g_torch * fmask, rtol=0, atol=2e-15 * np.abs(g_torch).max())
    np.testing.assert_allclose(stats, stats_t[0, :, :, 0].numpy(), rtol=0, atol=2e-15 * np.abs(stats).max())
    with torch.no_grad():
        lp_eval, _ = M._flow_log_prob([{k: v.detach() for k, v in p.items()} for p in params],
                                      torch.from_numpy(stats[None, :, :, None]), torch.from_numpy(X[None]))
    assert LT._loop_eval_mean(layout, theta, stats, degrees, X) == pytest.approx(lp_eval.mean().item(), rel=1e-12)


def test_loop_kernels_equal_the_generated_kernels() -> None:
    # d = 3: the generated kernels the suite compiles anyway (tests/test_density_flow.py)
    layout, _, fmask, degrees, X, drops, theta = _step_case(3)
    loss_g, grad_g, stats_g = NT._numba_loss_grad(layout, theta, degrees, X, drops)
    loss_l, grad_l, stats_l = LT._loop_loss_grad(layout, theta, degrees, X, drops)
    assert loss_l == pytest.approx(loss_g, rel=2e-15)
    assert (grad_l[fmask == 0] == 0).all() and (grad_g[fmask == 0] == 0).all()
    np.testing.assert_allclose(grad_l, grad_g, rtol=0, atol=2e-15 * np.abs(grad_g).max())
    np.testing.assert_allclose(stats_l, stats_g, rtol=0, atol=2e-15 * np.abs(stats_g).max())
    assert LT._loop_eval_mean(layout, theta, stats_g, degrees, X) == pytest.approx(
        NT._numba_eval_mean(layout, theta, stats_g, degrees, X), rel=1e-13)


def _invariant(layout: M._Layout) -> list[np.ndarray]:
    """Per layer and parameter, the entries whose training gradient is zero in exact arithmetic (module docstring):
    the shift half of b_out, and the last layer's bn_b."""
    out = []
    for layer in range(layout.L):
        for k, s in layout.shapes.items():
            m = np.zeros(s, dtype=bool)
            if k == "b_out":
                m[..., layout.d:] = True
            if k == "bn_b" and layer == layout.L - 1:
                m[:] = True
            out.append(m)
    return out


def _assert_same_training(a, b, X: np.ndarray) -> None:
    """Two fits of the same data, seed, initial parameters and dropout masks (module docstring): the same stopping
    iterations; every identifiable parameter to 1e-9 of the largest parameter (measured on the four cases here:
    <= 5e-11), the running statistics to 1e-8 of the largest (<= 3e-10); the fitted log-density to 1e-8, relative,
    once the last layer's bn_b is set equal (a's put into b; <= 3e-10); the zero-gradient entries themselves to
    5e-4 (half an Adam step, lr = 1e-3; measured <= 5e-5, the last bn_b early in a training) and the validation
    log-likelihoods to 1e-4, relative (<= 3e-6)."""
    np.testing.assert_array_equal(a.init_n_iter_, b.init_n_iter_)
    assert a.best_iter_ == b.best_iter_
    scale = max(float(t.abs().max()) for p in b.params_ for t in p.values())
    masks = iter(_invariant(M._Layout(a.d_, FlowSettings())))
    for pa, pb in zip(a.params_, b.params_):
        for key in pa:
            diff = (pa[key] - pb[key]).abs()[0].numpy()
            m = next(masks)
            assert diff[~m].max(initial=0.0) <= 1e-9 * scale, key
            assert diff.max() <= 5e-4, key
    b.params_[-1]["bn_b"].copy_(a.params_[-1]["bn_b"])
    np.testing.assert_allclose(a.running_.numpy(), b.running_.numpy(), rtol=0,
                               atol=1e-8 * float(b.running_.abs().max()))
    np.testing.assert_allclose(a.init_val_log_likelihoods_, b.init_val_log_likelihoods_, rtol=1e-4)
    np.testing.assert_allclose(a.log_prob(X), b.log_prob(X), rtol=1e-8, atol=0)


def _fit_data(d: int, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, d)) @ (np.triu(np.ones((d, d))) * 0.5) + np.arange(d)


@pytest.mark.parametrize("d", [3, pytest.param(4, marks=pytest.mark.slow)])
def test_loop_trainer_trains_as_the_generated_trainer(d: int) -> None:
    """The full protocol with dropout on two data sets of different sizes (padding-free members, own early
    stopping): the generated trainer's result to rounding. d = 3 uses the generated kernels the suite compiles
    anyway; d = 4 (slow) the ones of the issue's comparison (about a minute to compile on a fresh machine)."""
    X = _fit_data(d, 300, 3)
    settings = FlowSettings(max_iter=400, patience=30, n_init=2)
    a = fit_flows([X, X[:170]], [7, 8], settings=settings, trainer="loops")
    b = fit_flows([X, X[:170]], [7, 8], settings=settings, trainer="numba")
    assert any((f.init_n_iter_ < settings.max_iter).any() for f in b)  # early stopping is exercised
    for fa, fb in zip(a, b):
        _assert_same_training(fa, fb, X)


class _StreamDropout:
    """flow_training._Dropout drawing the loop trainer's dropout stream (one member: n_init = 1, one data set), so
    that the torch trainer sees the masks the loop trainer draws."""

    seed = 0

    def __init__(self, p: float, seed: int, dev: torch.device, dtype: torch.dtype) -> None:
        self.keep, self.dtype = 1.0 - p, dtype
        self.key = NT.member_seeds([_StreamDropout.seed], 1, 1)[0]
        self.counter = np.uint64(0)

    def draw(self, L: int, B: int, K: int, N: int, H: int) -> list[list[torch.Tensor]]:
        assert K == 1
        T_ = steps.TILE
        nt = (N + T_ - 1) // T_
        W = np.zeros(L * nt * B * H * T_)
        # the counter stays a uint64 (numba returns a Python int; an int64 counter would mix into float arithmetic)
        self.counter = np.uint64(steps.dropout_fill(W, 0, W.size, self.key, self.counter,
                                                    np.uint64(round(self.keep * 4294967296.0)), 1.0 / self.keep))
        dr = W.reshape(L, nt, B, H, T_).transpose(0, 2, 1, 4, 3).reshape(L, B, nt * T_, H)[:, :, :N]
        return [[torch.from_numpy(np.ascontiguousarray(dr[l, r]))[None].to(self.dtype) for r in range(B)]
                for l in range(L)]


@pytest.mark.parametrize("d, n, max_iter", [(12, 200, 150), (20, 120, 60)])
def test_loop_trainer_trains_as_the_torch_trainer(d: int, n: int, max_iter: int, monkeypatch) -> None:
    """Above the generated trainer's reach: the torch trainer (float64, autograd, torch's Adam steps) fed the loop
    trainer's dropout masks gives the loop trainer's training, to rounding (the module docstring's tolerances)."""
    X = _fit_data(d, n, 5)
    settings = FlowSettings(max_iter=max_iter, patience=15, n_init=1, dtype="float64")
    (a,) = fit_flows([X], [11], settings=settings, trainer="loops")
    _StreamDropout.seed = 11
    monkeypatch.setattr(T, "_Dropout", _StreamDropout)
    (b,) = fit_flows([X], [11], settings=settings, trainer="torch")
    _assert_same_training(a, b, X)


def test_loop_trainer_reproducible_and_threads_independent() -> None:
    """The same call gives the same model bit for bit; members are trained independently (the same member alone or
    beside others gives the same result)."""
    X = _fit_data(5, 120, 2)
    settings = FlowSettings(max_iter=80, patience=20, n_init=2)
    (a,), (b,) = fit_flows([X], [4], settings=settings, trainer="loops"), fit_flows([X], [4], settings=settings,
                                                                                   trainer="loops")
    c = fit_flows([X[:60], X], [9, 4], settings=settings, trainer="loops")[1]
    for f in (b, c):
        np.testing.assert_array_equal(a.log_prob(X), f.log_prob(X))
        np.testing.assert_array_equal(a.init_n_iter_, f.init_n_iter_)
