"""Dimension-generic compiled inverse of the study's flow (evaluation mode): plain numba loops over weight arrays,
compiled once for every (d, H, B, L).

Why: flow_eval's straight-line code is generated per shape and its compile time explodes with d (the d = 20
inverse did not compile in minutes), so above flow_training.COMPILED_MAX_D sampling fell back to torch's d
fixed-point passes per layer. The math here is flow_eval's sequential inverse (see its docstring): in the
autoregressive order, feature k needs only the hidden units of degree <= k, which depend only on features < k; so
each hidden unit is computed once, in order of its degree, and a layer costs one conditioner instead of d.

The MADE masks are honoured by the order: features in canonical order (position i has degree i + 1) and hidden
units sorted by degree (stable), so that every masked product reads a prefix of its inputs: a hidden unit of
degree m reads features 0..m-1 and the hidden units of degree <= m, output k reads the hidden units of degree <= k
(`inverse_state`; the prefix ends are `cum`). Points lie in the innermost loop (tiles of _TILE points), so LLVM
vectorises across points; no fastmath, so a draw depends on its z alone, whichever tile or thread holds it.
Tiles run in parallel (prange); NUMBA_NUM_THREADS = 1 makes it serial.

Batch norm is inverted in torch's operation order: ((z - beta) / w) * sqrt(var + eps) + mean (flow_model._flow_sample).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numba
import numpy as np

__all__ = ["inverse_state", "sample_from_base"]

_SCALE_EPS = 1e-3  # lower bound of the affine scale (flow_model._SCALE_EPS)
_TILE = 64  # points per tile: a tile's scratch, (3B + 2) x H x 64 floats (164 KB at d = 20, B = 2), stays in L2


@numba.njit(cache=True)
def _affine_rows(W, b, src, n_in, lo, hi, dst, nt):
    """dst[h, :nt] = b[h] + sum_{i < n_in} W[i, h] * src[i, :nt] for h in [lo, hi): points innermost."""
    for h in range(lo, hi):
        bh = b[h]
        for t in range(nt):
            dst[h, t] = bh
        for i in range(n_in):
            w = W[i, h]
            for t in range(nt):
                dst[h, t] += w * src[i, t]


@numba.njit(cache=True)
def _invert_tile(Win, bin_, Wa, ba, Wb, bb, Wout, bout, bnw, bnb, sd, mean, order, cum, Z, X, s, nt,
                 x, y, hs, u, w, a, o):
    """Rows s..s+nt of Z (base draws, data order) -> rows of X. Scratch: x, y (D, T); hs (B + 1, H, T) the residual
    stream; u, w (B, H, T) every block's two ReLU outputs (kept: later units read the earlier rows); a (H, T);
    o (2, T)."""
    L, D = order.shape
    B = Wa.shape[1]
    for j in range(D):
        for t in range(nt):
            x[j, t] = Z[s + t, j]  # data order, the top layer's output
    for l in range(L - 1, -1, -1):
        for i in range(D):  # batch norm inverted, read into canonical order
            f = order[l, i]
            for t in range(nt):
                y[i, t] = (x[f, t] - bnb[l, f]) / bnw[l, f] * sd[l, f] + mean[l, f]
        for k in range(D):
            lo, hi = cum[l, k], cum[l, k + 1]
            # the hidden units of degree k: they read features < k, final by now
            _affine_rows(Win[l], bin_[l], x, k, lo, hi, hs[0], nt)
            for r in range(B):
                for h in range(lo, hi):
                    for t in range(nt):
                        v = hs[r, h, t]
                        u[r, h, t] = v if v > 0.0 else 0.0
                _affine_rows(Wa[l, r], ba[l, r], u[r], hi, lo, hi, a, nt)
                for h in range(lo, hi):
                    for t in range(nt):
                        v = a[h, t]
                        w[r, h, t] = v if v > 0.0 else 0.0
                _affine_rows(Wb[l, r], bb[l, r], w[r], hi, lo, hi, a, nt)
                for h in range(lo, hi):
                    for t in range(nt):
                        hs[r + 1, h, t] = hs[r, h, t] + a[h, t]
            hB = hs[B]
            for c in range(2):
                col = k + c * D
                bc = bout[l, col]
                for t in range(nt):
                    o[c, t] = bc
                for g in range(hi):
                    wg = Wout[l, g, col]
                    for t in range(nt):
                        o[c, t] += wg * hB[g, t]
            for t in range(nt):
                x[k, t] = (y[k, t] - o[1, t]) / (1.0 / (1.0 + math.exp(-o[0, t])) + _SCALE_EPS)
        # back to data order for the layer below
        for i in range(D):
            for t in range(nt):
                y[i, t] = x[i, t]
        for i in range(D):
            f = order[l, i]
            for t in range(nt):
                x[f, t] = y[i, t]
    for j in range(D):
        for t in range(nt):
            X[s + t, j] = x[j, t]


@numba.njit(cache=True, parallel=True)
def _sample_all(Win, bin_, Wa, ba, Wb, bb, Wout, bout, bnw, bnb, sd, mean, order, cum, Z, X):
    """The inverse flow at every row of Z (n, D) -> X (n, D); tiles of _TILE points in parallel."""
    n, D = Z.shape
    B, H = Wa.shape[1], Wa.shape[2]
    n_tiles = (n + _TILE - 1) // _TILE
    for k in numba.prange(n_tiles):
        s = k * _TILE
        nt = min(_TILE, n - s)
        x = np.empty((D, _TILE))
        y = np.empty((D, _TILE))
        hs = np.empty((B + 1, H, _TILE))
        u = np.empty((B, H, _TILE))
        w = np.empty((B, H, _TILE))
        a = np.empty((H, _TILE))
        o = np.empty((2, _TILE))
        _invert_tile(Win, bin_, Wa, ba, Wb, bb, Wout, bout, bnw, bnb, sd, mean, order, cum, Z, X, s, nt,
                     x, y, hs, u, w, a, o)


def inverse_state(layers: Sequence[Mapping[str, np.ndarray]], bn_weight: np.ndarray, running_sd: np.ndarray,
                  running_mean: np.ndarray, degrees: np.ndarray) -> tuple[np.ndarray, ...]:
    """The kernel's arguments for one fitted flow, in canonical order (features by degree, hidden units by degree).

    Args (torch layout, data order, one member): layers, per layer the parameters of flow_model._Layout (w_in
    (d, H), b_in (1, H), w{r}a / w{r}b (H, H), b{r}a / b{r}b (1, H), w_out (H, 2d), b_out (1, 2d), bn_b (1, d));
    bn_weight (L, d) softplus(bn_w) + eps; running_sd (L, d) sqrt(running variance + eps); running_mean (L, d);
    degrees (L, d) the MADE input degrees (1..d). Returns a tuple of float64 / int64 arrays (it pickles).
    """
    L, D = degrees.shape
    H = layers[0]["w_in"].shape[1]
    B = sum(1 for k in layers[0] if k.startswith("w") and k.endswith("a"))
    hdeg = np.arange(H) % max(1, D - 1) + min(1, D - 1)  # flow_model._hidden_degrees
    hp = np.argsort(hdeg, kind="stable")
    # cum[k + 1]: the hidden units of degree <= k (a prefix of the sorted units); step k computes cum[k]..cum[k + 1]
    cum_row = np.concatenate([[0], np.searchsorted(hdeg[hp], np.arange(D), side="right")])
    f64 = np.float64
    Win, bin_ = np.empty((L, D, H)), np.empty((L, H))
    Wa, ba, Wb, bb = np.empty((L, B, H, H)), np.empty((L, B, H)), np.empty((L, B, H, H)), np.empty((L, B, H))
    Wout, bout = np.empty((L, H, 2 * D)), np.empty((L, 2 * D))
    order = np.empty((L, D), dtype=np.int64)
    for l, p in enumerate(layers):
        od = np.argsort(degrees[l], kind="stable")
        order[l] = od
        cols = np.concatenate([od, D + od])
        Win[l] = np.asarray(p["w_in"], f64)[od][:, hp]
        bin_[l] = np.asarray(p["b_in"], f64).reshape(-1)[hp]
        for r in range(B):
            Wa[l, r] = np.asarray(p[f"w{r}a"], f64)[hp][:, hp]
            ba[l, r] = np.asarray(p[f"b{r}a"], f64).reshape(-1)[hp]
            Wb[l, r] = np.asarray(p[f"w{r}b"], f64)[hp][:, hp]
            bb[l, r] = np.asarray(p[f"b{r}b"], f64).reshape(-1)[hp]
        Wout[l] = np.asarray(p["w_out"], f64)[hp][:, cols]
        bout[l] = np.asarray(p["b_out"], f64).reshape(-1)[cols]
    bnb = np.stack([np.asarray(p["bn_b"], f64).reshape(-1) for p in layers])
    cum = np.tile(cum_row.astype(np.int64), (L, 1))
    arrays = (Win, bin_, Wa, ba, Wb, bb, Wout, bout, np.asarray(bn_weight, f64), bnb, np.asarray(running_sd, f64),
              np.asarray(running_mean, f64), order, cum)
    return tuple(np.ascontiguousarray(a) for a in arrays)


def sample_from_base(state: tuple[np.ndarray, ...], Z: np.ndarray) -> np.ndarray:
    """The inverse flow (evaluation mode) at base draws Z (n, d) -> samples (n, d), float64; state: `inverse_state`."""
    d = state[12].shape[1]
    Z = np.ascontiguousarray(Z, dtype=np.float64)
    if Z.ndim != 2 or Z.shape[1] != d:
        raise ValueError(f"sample_from_base: base draws must have shape (n, {d}), got {Z.shape}")
    X = np.empty_like(Z)
    _sample_all(*state, Z, X)
    return X
