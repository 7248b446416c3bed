"""The normalizing flow: the numba kernel against torch autograd, the trainers against each other, the batched
fit_flows API, and the flow against a single Gaussian on a multi-modal sample."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from scenario_risk.density import flow_model as M
from scenario_risk.density import flow_numba_trainer as NT
from scenario_risk.density import flow_training as T
from scenario_risk.density.flow_kernels import intrinsics, steps
from scenario_risk.density import FlowSettings, NormalizingFlow, fit_flows
from helpers.flow_members import random_member

torch.set_num_threads(1)  # the torch trainer's tiny ops lose badly to thread barriers on a shared 2-core machine

SMALL = dict(max_iter=60, patience=20, n_init=2)


@pytest.mark.parametrize("d", [1, 3])
def test_numba_loss_gradient_and_statistics_equal_torch_autograd(d: int) -> None:
    layout, params, fmask, degrees = random_member(d, 0)
    rng = np.random.default_rng(1)
    N = steps.TILE + 44  # two tiles, the second one partial
    X = rng.normal(size=(N, d)) * 3 + 5
    drops = (rng.random((layout.L, layout.B, N, layout.H)) < 0.8) / 0.8
    leaves = M._flat(params)
    for t in leaves:
        t.requires_grad_(True)
    running = torch.zeros((1, layout.L, 2, 1, d), dtype=torch.float64)
    tdrops = [[torch.from_numpy(drops[l, r][None]) for r in range(layout.B)] for l in range(layout.L)]
    lp, stats_t = M._flow_log_prob(params, running, torch.from_numpy(X[None]), drops=tdrops, momentum=1.0)
    loss = -lp.mean()
    g_torch = torch.cat([g.reshape(-1) for g in torch.autograd.grad(loss, leaves)]).numpy()
    theta = torch.cat([t.detach().reshape(-1) for t in leaves]).numpy().copy()
    loss_nb, grad, stats = NT._numba_loss_grad(layout, theta, degrees, X, drops)
    # the README's tolerance: 2e-15 of the largest gradient (measured: at most 6e-16 for d = 1, 3, 4)
    assert loss_nb == pytest.approx(loss.item(), rel=2e-15)
    assert (grad[fmask == 0] == 0).all()  # masked weights: no gradient at all (they are not in the kernel)
    np.testing.assert_allclose(grad * fmask, g_torch * fmask, rtol=0, atol=2e-15 * np.abs(g_torch).max())
    np.testing.assert_allclose(stats, stats_t[0, :, :, 0].numpy(), rtol=0, atol=2e-15 * np.abs(stats).max())
    with torch.no_grad():
        lp_eval, _ = M._flow_log_prob(
            [{k: v.detach() for k, v in p.items()} for p in params], torch.from_numpy(stats[None, :, :, None]),
            torch.from_numpy(X[None]),
        )
    val = NT._numba_eval_mean(layout, theta, stats, degrees, X)
    assert val == pytest.approx(lp_eval.mean().item(), rel=1e-12)


def test_numba_gradient_is_bitwise_reproducible_wherever_memory_lies() -> None:
    # the vectorised loops check for overlapping arrays at run time; with every block in one allocation the outcome
    # (and so the rounding) cannot depend on addresses
    layout, params, _, degrees = random_member(3, 4)
    theta = torch.cat([t.detach().reshape(-1) for t in M._flat(params)]).numpy()
    X = np.random.default_rng(2).normal(size=(300, 3))
    drops = (np.random.default_rng(3).random((layout.L, layout.B, 300, layout.H)) < 0.8) / 0.8
    ref = NT._numba_loss_grad(layout, theta, degrees, X, drops)
    keep = []
    for k in range(6):
        keep.append(np.ones(1 + 37 * k))  # move the allocator along
        loss, grad, stats = NT._numba_loss_grad(layout, theta, degrees, X, drops)
        assert loss == ref[0]
        np.testing.assert_array_equal(grad, ref[1])
        np.testing.assert_array_equal(stats, ref[2])


def test_vectorised_exp_and_log_are_accurate_to_rounding() -> None:
    K = intrinsics
    x = np.concatenate([np.linspace(-745, 745, 20001), np.random.default_rng(0).normal(size=5000) * 30])
    out = np.empty_like(x)
    K.vexp_array(x, out)
    inside = np.abs(x) <= 708
    np.testing.assert_allclose(out[inside], np.exp(x[inside]), rtol=4e-16, atol=0)
    assert np.isfinite(out).all() and (out > 0).all()  # clamped at +-708: finite, positive
    y = np.exp(np.random.default_rng(1).uniform(-700, 700, 20000))
    y = np.concatenate([y, 1 + np.linspace(-1e-3, 1e-3, 2001), [1.0, 2.0, 0.5, 1e-3, 1.001]])
    K.vlog_array(y, out := np.empty_like(y))
    np.testing.assert_allclose(out, np.log(y), rtol=4e-16, atol=2.3e-16)


def test_sample_inverts_the_density_direction() -> None:
    layout, params, _, _ = random_member(3, 2)
    running = torch.ones((1, layout.L, 2, 1, 3), dtype=torch.float64)
    running[:, :, 0] = 0.3
    z = torch.randn((1, 50, 3), dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        x = M._flow_sample([{k: v for k, v in p.items()} for p in params], running, z)
        # the density at x equals the base density at z times |dz/dx|: check by finite differences in 1 point
        lp, _ = M._flow_log_prob(params, running, x)
        eps = 1e-6
        jac = np.empty((3, 3))
        for j in range(3):
            dx = torch.zeros_like(x)
            dx[0, 0, j] = eps
            zp = _forward_z(params, running, x + dx)[0, 0]
            zm = _forward_z(params, running, x - dx)[0, 0]
            jac[:, j] = ((zp - zm) / (2 * eps)).numpy()
        np.testing.assert_allclose(_forward_z(params, running, x).numpy(), z.numpy(), atol=1e-9)
    expected = -0.5 * float((z[0, 0] ** 2).sum()) - 1.5 * np.log(2 * np.pi) + np.log(abs(np.linalg.det(jac)))
    assert lp[0, 0].item() == pytest.approx(expected, abs=1e-6)


def _forward_z(params, running, x):
    """z = f(x) in evaluation mode, written independently of _flow_log_prob (no log-determinant)."""
    for layer, p in enumerate(params):
        a, shift = M._conditioner(p, x, None, 2)
        y = (torch.sigmoid(a) + 1e-3) * x + shift
        w = torch.nn.functional.softplus(p["bn_w"]) + 1e-5
        x = w * (y - running[:, layer, 0]) / torch.sqrt(running[:, layer, 1] + 1e-5) + p["bn_b"]
    return x


def test_torch_and_numba_trainers_agree_without_dropout() -> None:
    X = np.random.default_rng(3).normal(size=(300, 2)) @ np.array([[1.0, 0.6], [0.0, 0.8]]) + 4
    settings = FlowSettings(dropout=0.0, max_iter=20, patience=100, n_init=2, dtype="float64")
    (a,) = fit_flows([X], [7], settings=settings, trainer="torch")
    (b,) = fit_flows([X], [7], settings=settings, trainer="numba")
    # same math; Adam's sign-like first steps on rounding-level gradients leave differences of ~1e-5
    np.testing.assert_allclose(a.init_val_log_likelihoods_, b.init_val_log_likelihoods_, rtol=1e-3)
    np.testing.assert_allclose(a.log_prob(X[:20]), b.log_prob(X[:20]), rtol=1e-3)


def test_both_trainers_stop_every_member_at_the_same_iteration() -> None:
    """One early-stopping protocol: on a small over-fitting case (40 points, 3 initialisations x 2 data sets, no
    dropout, float64) every member of both trainers stops at the same iteration, `patience` after its best."""
    X = np.random.default_rng(3).normal(size=(40, 2)) @ np.array([[1.0, 0.6], [0.0, 0.8]]) + 4
    settings = FlowSettings(dropout=0.0, max_iter=600, patience=20, n_init=3, dtype="float64", lr=3e-3)
    a = fit_flows([X, X[:20]], [7, 8], settings=settings, trainer="torch")
    b = fit_flows([X, X[:20]], [7, 8], settings=settings, trainer="numba")
    for fa, fb in zip(a, b):
        assert (fa.init_n_iter_ < settings.max_iter).all()  # every member stopped early, none ran out
        np.testing.assert_array_equal(fa.init_n_iter_, fb.init_n_iter_)
        assert fa.best_iter_ == fb.best_iter_ and fa.n_iter_ == fb.n_iter_ == fa.best_iter_ + settings.patience
        assert len(set(fa.init_n_iter_)) > 1  # members stop at their own iterations, not together


@pytest.mark.parametrize("trainer", ["torch", "numba"])
def test_progress_shows_every_member_and_changes_nothing(trainer: str, monkeypatch) -> None:
    """progress=True trains in a thread (numba) and reports the members' iterations; the model is bit for bit the
    one fitted without it, and the last report has every member stopped at its own iteration count."""
    shown = []

    class Recorder:
        def __init__(self, n_members, max_iter, desc):
            self.n_members = n_members

        def show(self, progress):
            shown.append(np.array(progress))

        def close(self):
            shown.append("closed")

    monkeypatch.setattr(T, "_FitProgress", Recorder)
    X = np.random.default_rng(3).normal(size=(40, 2)) @ np.array([[1.0, 0.6], [0.0, 0.8]]) + 4
    settings = FlowSettings(dropout=0.0, max_iter=600, patience=20, n_init=3, dtype="float64", lr=3e-3)
    (plain,) = fit_flows([X], [7], settings=settings, trainer=trainer)
    (with_bar,) = fit_flows([X], [7], settings=settings, trainer=trainer, progress=True)
    Y = X + 0.1
    assert np.array_equal(plain.log_prob(Y), with_bar.log_prob(Y))
    assert shown[-1] == "closed" and len(shown) >= 2
    np.testing.assert_array_equal(np.sort(-shown[-2]), np.sort(with_bar.init_n_iter_))
    assert all(np.all(np.abs(p) <= settings.max_iter) for p in shown[:-1])


@pytest.mark.parametrize("trainer", ["torch", "numba"])
def test_fit_flows_batches_data_sets_of_different_sizes(trainer: str) -> None:
    rng = np.random.default_rng(4)
    data = [rng.normal(size=(n, 3)) * [1, 2, 3] + [0, 5, 9] for n in (40, 90, 150)]
    settings = FlowSettings(max_iter=400 if trainer == "numba" else 40, patience=15, n_init=2)
    flows = fit_flows(data, [1, 2, 3], settings=settings, trainer=trainer)
    assert len(flows) == 3
    for f, X in zip(flows, data):
        assert f.d_ == 3 and np.isfinite(f.log_prob(X)).all()
        assert f.val_log_likelihood_ == max(f.init_val_log_likelihoods_)
        # own early stopping: stopped exactly `patience` iterations after its best (or at max_iter)
        assert f.n_iter_ == min(settings.max_iter, f.best_iter_ + settings.patience)
    again = fit_flows(data, [1, 2, 3], settings=settings, trainer=trainer)
    for f, g in zip(flows, again):
        np.testing.assert_array_equal(f.log_prob(data[0]), g.log_prob(data[0]))


_FIT_AND_SCORE = """
import sys, numpy as np, torch
from scenario_risk.density import NormalizingFlow
X = np.load(sys.argv[1])
for trainer in ("numba", "torch"):
    from scenario_risk.density import fit_flows, FlowSettings
    (f,) = fit_flows([X], [11], settings=FlowSettings(max_iter=60, patience=10, n_init=2), trainer=trainer)
    np.save(sys.argv[2] + trainer + ".npy", np.concatenate([f.log_prob(X), f.sample(50, 3).ravel()]))
"""


def test_same_seed_same_model_bit_for_bit_across_processes(tmp_path) -> None:
    """The README's claim: two fresh processes fit the same flow from the same seed, bit for bit (both trainers)."""
    import os
    import subprocess
    import sys

    X = np.random.default_rng(9).normal(size=(120, 3)) * [1.0, 2.0, 0.5] + [0.0, 3.0, 1.0]
    np.save(tmp_path / "X.npy", X)
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[1])  # this checkout's package, whatever is installed
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]))
    for run in ("a", "b"):
        subprocess.run([sys.executable, "-c", _FIT_AND_SCORE, str(tmp_path / "X.npy"), str(tmp_path / run)],
                       check=True, env=env, timeout=600)
    for trainer in ("numba", "torch"):
        a, b = np.load(tmp_path / f"a{trainer}.npy"), np.load(tmp_path / f"b{trainer}.npy")
        assert np.isfinite(a).all()
        np.testing.assert_array_equal(a, b)


def test_defaults_are_the_study_protocol() -> None:
    s = NormalizingFlow().settings()
    assert (s.n_layers, s.hidden_factor, s.n_blocks, s.dropout, s.bn_momentum) == (4, 2, 2, 0.2, 0.05)
    assert (s.val_fraction, s.lr, s.max_iter, s.patience, s.n_init) == (0.2, 1e-3, 5000, 100, 4)


def test_bad_settings_and_arguments() -> None:
    X = np.random.default_rng(0).normal(size=(50, 2))
    with pytest.raises(ValueError, match="dropout"):
        NormalizingFlow(dropout=1.5).fit(X)
    with pytest.raises(ValueError, match="seeds"):
        fit_flows([X, X], [1])
    with pytest.raises(ValueError, match="columns"):
        fit_flows([X, X[:, :1]], [1, 2])


def test_cuda_is_refused_where_there_is_none() -> None:
    if torch.cuda.is_available():
        pytest.skip("a CUDA device is present: nothing to refuse")
    X = np.random.default_rng(0).normal(size=(50, 2))
    with pytest.raises(ValueError, match="CUDA is not available"):
        NormalizingFlow(device="cuda").fit(X)


def _mixture(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres = np.array([[0, 0, 0, 0], [4, 4, 0, -3], [-3, 5, 4, 2]], dtype=float)
    return centres[rng.integers(3, size=n)] + rng.normal(size=(n, 4)) * [1.0, 0.7, 0.5, 0.8]


def test_flow_beats_a_single_gaussian_on_a_multimodal_sample() -> None:
    X, T = _mixture(800, 5), _mixture(2000, 6)
    flow = NormalizingFlow(seed=0, max_iter=1500, patience=50, n_init=2).fit(X)
    mu, cov = X.mean(0), np.cov(X.T)
    diff = T - mu
    gauss = -0.5 * np.einsum("ni,ij,nj->n", diff, np.linalg.inv(cov), diff) - 0.5 * np.log(
        np.linalg.det(2 * np.pi * cov)
    )
    assert flow.log_prob(T).mean() > gauss.mean() + 0.3


@pytest.mark.slow
def test_kernel_compilation_is_announced_once(tmp_path) -> None:
    """A cold kernel cache prints one line on stderr; the next process loads the cache and prints nothing."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[1])
    env = dict(os.environ, SCENARIO_RISK_KERNEL_DIR=str(tmp_path), PYTHONPATH=root)
    code = "from scenario_risk.density import flow_kernels; flow_kernels.kernels(1, 2, 2, 4)"
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900)
    second = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900)
    assert first.returncode == second.returncode == 0
    assert first.stderr.count("compiling the flow kernels once for d=1") == 1
    assert "compiling" not in second.stderr


def test_above_the_compiled_dimension_auto_is_the_loop_trainer() -> None:
    # the oracle: trainer="loops" itself (tests/test_density_flow_loop_trainer.py compares it with the generated
    # and torch trainers); same data and seed give the same model bit for bit; the samples (the loop inverse,
    # flow_inverse_loops) are the torch inverse's at the same base draws to float64 rounding
    d = T.COMPILED_MAX_D + 1
    X = np.random.default_rng(0).normal(size=(60, d))
    settings = FlowSettings(n_init=1, max_iter=15, patience=5)
    (auto,), (loops,) = fit_flows([X], [3], settings=settings), fit_flows([X], [3], settings=settings,
                                                                          trainer="loops")
    for a, b in zip(auto.params_, loops.params_):
        for key in a:
            assert torch.equal(a[key], b[key]), key
    z = np.random.default_rng(5).standard_normal((7, d))
    ref = auto._sample_torch(z)
    assert np.abs(auto.sample(7, 5) - ref).max() <= 1e-12 * np.abs(ref).max()
