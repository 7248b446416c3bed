"""Dimension-generic compiled trainer of the study's flow: plain numba loops over the parameter vector, compiled once
for every (d, H, B, L), computing the training of the generated kernels (flow_kernels, flow_numba_trainer).

Why: the generated trainer is straight-line MADE code per shape whose compile time explodes with d (about a minute
at d = 4, 27 min at d = 8, 95 min at d = 12, unfinished at d = 20). This module is the same training written as
loops, on the generated trainer's conventions, so that everything but the MADE arithmetic is shared with it:

- the same canonical coordinates and parameter vector (flow_kernels.layout.canonical_index; features by degree,
  batch norm reading its rows in the next layer's order), the same member seeds, split and initialisation;
- the same workspace layout (tiles of flow_kernels.steps.TILE points) and the same dimension-generic steps
  (flow_kernels.steps: the counter-based dropout stream, so the dropout masks are the generated trainer's, element
  for element; batch norm forward and backward; the base density's sum of squares; Adam), the same early-stopping
  protocol (flow_training) and the same member-per-thread driver;
- the MADE layer (forward, hand-derived backward with the forward recomputed per point, evaluation) as loops:
  hidden units visited sorted by degree (stable), so that every masked product reads a prefix of its inputs (a
  hidden unit of degree m reads features 0..m-1 and the units of degree <= m; output column c reads the units of
  degree <= c mod d), as in flow_inverse_loops; masked weights are never read nor written (their gradient stays 0, so
  Adam keeps them at 0). Points are innermost (sub-tiles of _SUB points), so LLVM vectorises across points.

Equal to the generated trainer to floating-point rounding, not bit for bit (sums over points and weights run in
another order); the tests (tests/test_density_flow_loop_trainer.py) compare loss, gradient and batch statistics with
torch autograd and with the generated kernels, and whole trainings with the generated trainer.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numba
import numpy as np
import torch

from scenario_risk.density.flow_kernels.intrinsics import _JIT, vexp, vlog
from scenario_risk.density.flow_kernels.layout import canonical_index
from scenario_risk.density.flow_kernels.steps import (TILE, adam_step, bn_backward, bn_forward, dropout_fill,
                                                      sum_squares, tile_rows)
from scenario_risk.density.flow_model import FlowSettings, _flat, _Layout
from scenario_risk.density.flow_numba_trainer import (_run_kernel, _running_to_torch_order, best_buffers, member_seeds,
                                                      pack_members, unpack_results)

if TYPE_CHECKING:
    from scenario_risk.density.flow_training import _FitProgress, _Members

__all__: list[str] = []

_SCALE_EPS = 1e-3
_BN_EPS = 1e-5
_LOG_2PI = math.log(2.0 * math.pi)
_SUB = 64  # points per sub-tile (a divisor of TILE): the scratch, about (4B + 6) x H x 64 floats, stays in L2
_PROD = 100  # features per product of scales (each >= 1e-3: no underflow), as the generated code


# ----------------------------------------------------------------------------------------------------------------
# Shape tables: hidden units sorted by degree and the prefix lengths of the masks
# ----------------------------------------------------------------------------------------------------------------


def _tables(D: int, H: int) -> np.ndarray:
    """(4, max(H, D)) int64: row 0 hp (the hidden units sorted by degree, stable), row 1 cin[s] (features that
    sorted unit s reads), row 2 chh[s] (sorted units that sorted unit s reads), row 3 cout[k] (sorted units that
    output columns k and d + k read)."""
    hdeg = np.arange(H) % max(1, D - 1) + min(1, D - 1)  # flow_model._hidden_degrees
    hp = np.argsort(hdeg, kind="stable")
    sdeg = hdeg[hp]
    out = np.zeros((4, max(H, D)), dtype=np.int64)
    out[0, :H] = hp
    out[1, :H] = sdeg  # w_in[j, h] kept iff deg(h) >= j + 1
    out[2, :H] = np.searchsorted(sdeg, sdeg, side="right")  # w[h, h2] kept iff deg(h2) >= deg(h)
    out[3, :D] = np.searchsorted(sdeg, np.arange(D), side="right")  # w_out[h, c] kept iff c mod d + 1 > deg(h)
    return out


@numba.njit(**_JIT)
def workspace_layout(D, H, B, L, nt):  # pragma: no cover - compiled
    """The generated kernels' workspace (flow_kernels.template.workspace_layout) for any shape: XS (L + 1 layers of
    inputs), YS (L layers of outputs and sigmoids), DR (dropout), G, G2; offsets and size."""
    sx = nt * D * TILE
    oys = (L + 1) * sx
    odr = oys + L * nt * 2 * D * TILE
    og = odr + L * nt * B * H * TILE
    og2 = og + sx
    return oys, odr, og, og2, og2 + sx


# ----------------------------------------------------------------------------------------------------------------
# One MADE layer on one sub-tile of n points (scratch rows in sorted hidden order)
# ----------------------------------------------------------------------------------------------------------------


@numba.njit(**_JIT)
def _made_sub(theta, o, D, H, B, tab, x, dr, use_dr, hs, u, a, v, n):  # pragma: no cover - compiled
    """Forward of one MADE on x (D, n): hs (B + 1, H, n) the residual stream, u = relu(hs[r]), a the pre-activation
    of the block's first dense layer, v = relu(a) * dropout (dr (B, H, n) if use_dr)."""
    hp, cin, chh = tab[0], tab[1], tab[2]
    WIN, BIN = 0, D * H
    for s in range(H):
        h = hp[s]
        bh = theta[o + BIN + h]
        for t in range(n):
            hs[0, s, t] = bh
        for j in range(cin[s]):
            w = theta[o + WIN + j * H + h]
            for t in range(n):
                hs[0, s, t] += w * x[j, t]
    for r in range(B):
        WA = D * H + H + r * 2 * (H * H + H)
        BA = WA + H * H
        WB = BA + H
        BB = WB + H * H
        for s in range(H):
            for t in range(n):
                z = hs[r, s, t]
                u[r, s, t] = z if z > 0.0 else 0.0
        for s2 in range(H):
            h2 = hp[s2]
            bh = theta[o + BA + h2]
            for t in range(n):
                a[r, s2, t] = bh
            for s in range(chh[s2]):
                w = theta[o + WA + hp[s] * H + h2]
                for t in range(n):
                    a[r, s2, t] += w * u[r, s, t]
            if use_dr:
                for t in range(n):
                    z = a[r, s2, t]
                    v[r, s2, t] = z * dr[r, s2, t] if z > 0.0 else 0.0
            else:
                for t in range(n):
                    z = a[r, s2, t]
                    v[r, s2, t] = z if z > 0.0 else 0.0
        for s2 in range(H):
            h2 = hp[s2]
            bh = theta[o + BB + h2]
            for t in range(n):
                hs[r + 1, s2, t] = bh
            for s in range(chh[s2]):
                w = theta[o + WB + hp[s] * H + h2]
                for t in range(n):
                    hs[r + 1, s2, t] += w * v[r, s, t]
            for t in range(n):
                hs[r + 1, s2, t] = hs[r, s2, t] + hs[r + 1, s2, t]


@numba.njit(**_JIT)
def _made_out(theta, o, D, H, B, tab, hs, op, n):  # pragma: no cover - compiled
    """op (2D, n) <- the MADE's output layer on hs[B] (log-scale pre-activation incl. the +2, then the shift)."""
    hp, cout = tab[0], tab[3]
    WOUT = D * H + H + B * 2 * (H * H + H)
    BOUT = WOUT + 2 * D * H
    for c in range(2 * D):
        bc = theta[o + BOUT + c]
        for t in range(n):
            op[c, t] = bc
        for s in range(cout[c % D]):
            w = theta[o + WOUT + hp[s] * 2 * D + c]
            for t in range(n):
                op[c, t] += w * hs[B, s, t]


@numba.njit(**_JIT)
def _log_scale_sum(D, cs, prod, n):  # pragma: no cover - compiled
    """sum over the n points of log prod_j cs[j] (products of at most _PROD factors)."""
    total = 0.0
    for g in range(0, D, _PROD):
        for t in range(n):
            prod[t] = cs[g, t]
        for j in range(g + 1, min(D, g + _PROD)):
            for t in range(n):
                prod[t] *= cs[j, t]
        for t in range(n):
            total += vlog(prod[t])
    return total


@numba.njit(**_JIT)
def _scratch(D, H, B):  # pragma: no cover - compiled
    """One allocation for one member's sub-tile scratch; the views (x, dr, hs, u, a, v, op, cs, prod, dh, dv, gy)."""
    S = _SUB
    sizes = (D * S, B * H * S, (B + 1) * H * S, B * H * S, B * H * S, B * H * S, 2 * D * S, D * S, S, H * S, H * S,
             D * S)
    A = np.zeros(sum(sizes))
    o = 0
    x = A[o:o + D * S].reshape((D, S))
    o += D * S
    dr = A[o:o + B * H * S].reshape((B, H, S))
    o += B * H * S
    hs = A[o:o + (B + 1) * H * S].reshape((B + 1, H, S))
    o += (B + 1) * H * S
    u = A[o:o + B * H * S].reshape((B, H, S))
    o += B * H * S
    a = A[o:o + B * H * S].reshape((B, H, S))
    o += B * H * S
    v = A[o:o + B * H * S].reshape((B, H, S))
    o += B * H * S
    op = A[o:o + 2 * D * S].reshape((2 * D, S))
    o += 2 * D * S
    cs = A[o:o + D * S].reshape((D, S))
    o += D * S
    prod = A[o:o + S]
    o += S
    dh = A[o:o + H * S].reshape((H, S))
    o += H * S
    dv = A[o:o + H * S].reshape((H, S))
    o += H * S
    gy = A[o:o + D * S].reshape((D, S))
    return x, dr, hs, u, a, v, op, cs, prod, dh, dv, gy


# ----------------------------------------------------------------------------------------------------------------
# One MADE layer on all tiles (the generated kernels' made_forward, made_backward and made_eval)
# ----------------------------------------------------------------------------------------------------------------


@numba.njit(**_JIT)
def _load_sub(WX, WD, k, t0, n, D, H, B, hp, x, dr):  # pragma: no cover - compiled
    """x (D, n) and dr (B, H, n) <- sub-tile t0 of tile k: the layer's inputs and the dropout multipliers of its
    blocks (hidden units in degree order, hp); returns the inputs' offset in WX."""
    bx = k * D * TILE + t0
    for j in range(D):
        for t in range(n):
            x[j, t] = WX[bx + j * TILE + t]
    bd = k * B * H * TILE + t0
    for r in range(B):
        for s in range(H):
            row = bd + (r * H + hp[s]) * TILE
            for t in range(n):
                dr[r, s, t] = WD[row + t]
    return bx


@numba.njit(**_JIT)
def made_forward(theta, o, D, H, B, tab, WX, WY, WD, nt, N, sc):  # pragma: no cover - compiled
    """Training forward of one MADE layer: YS <- (y, sigmoid); returns the sum over points of log prod(scale)."""
    x, dr, hs, u, a, v, op, cs, prod = sc[0], sc[1], sc[2], sc[3], sc[4], sc[5], sc[6], sc[7], sc[8]
    hp = tab[0]
    total = 0.0
    for k in range(nt):
        for t0 in range(0, TILE, _SUB):
            n = min(_SUB, N - k * TILE - t0)
            if n <= 0:
                break
            _load_sub(WX, WD, k, t0, n, D, H, B, hp, x, dr)
            _made_sub(theta, o, D, H, B, tab, x, dr, True, hs, u, a, v, n)
            _made_out(theta, o, D, H, B, tab, hs, op, n)
            by = k * 2 * D * TILE + t0
            for j in range(D):
                for t in range(n):
                    sg = 1.0 / (1.0 + vexp(-op[j, t]))
                    c = sg + _SCALE_EPS
                    cs[j, t] = c
                    WY[by + j * TILE + t] = c * x[j, t] + op[D + j, t]
                    WY[by + (D + j) * TILE + t] = sg
            total += _log_scale_sum(D, cs, prod, n)
    return total


@numba.njit(**_JIT)
def _dense_backward(theta, w0, b0, hp, chh, H, inp, dout, din, grad, n):  # pragma: no cover - compiled
    """Backward through one masked dense layer H -> H of a residual block (weights at theta[w0:], row-major by
    input unit, bias at theta[b0:]) on one sub-tile: the bias and weight gradients from its input inp (H, n) and
    d loss / d its output dout (H, n) added to grad; din (H, n) <- d loss / d its input."""
    for s2 in range(H):
        h2 = hp[s2]
        acc = 0.0
        for t in range(n):
            acc += dout[s2, t]
        grad[b0 + h2] += acc
        for s in range(chh[s2]):
            acc = 0.0
            for t in range(n):
                acc += inp[s, t] * dout[s2, t]
            grad[w0 + hp[s] * H + h2] += acc
    for s in range(H):
        for t in range(n):
            din[s, t] = 0.0
    for s2 in range(H):
        h2 = hp[s2]
        for s in range(chh[s2]):
            w = theta[w0 + hp[s] * H + h2]
            for t in range(n):
                din[s, t] += w * dout[s2, t]


@numba.njit(**_JIT)
def _block_backward(theta, o, D, H, r, tab, grad, dh, dv, u, a, v, dr, hs, n):  # pragma: no cover - compiled
    """Backward through residual block r of a MADE on one sub-tile: dh (H, n), d loss / d the block's output, in,
    d loss / d its input hs[r] out; the block's gradients added to grad (dv and a[r] are scratch)."""
    hp, chh = tab[0], tab[2]
    WA = D * H + H + r * 2 * (H * H + H)
    BA = WA + H * H
    WB = BA + H
    BB = WB + H * H
    # second dense layer of the block: dh is d loss / d its output; dv <- d loss / d its input
    _dense_backward(theta, o + WB, o + BB, hp, chh, H, v[r], dh, dv, grad, n)
    for s in range(H):  # dv <- d loss / d a (through dropout and the ReLU)
        for t in range(n):
            dv[s, t] = dv[s, t] * dr[r, s, t] if a[r, s, t] > 0.0 else 0.0
    # first dense layer of the block; dh <- d loss / d hs[r]: the skip path, plus the block's path where hs[r] > 0
    # (the block's part goes into a[r], whose forward values are no longer needed)
    du = a[r]
    _dense_backward(theta, o + WA, o + BA, hp, chh, H, u[r], dv, du, grad, n)
    for s in range(H):
        for t in range(n):
            dh[s, t] = dh[s, t] + du[s, t] if hs[r, s, t] > 0.0 else dh[s, t]


@numba.njit(**_JIT)
def made_backward(theta, o, D, H, B, tab, WX, WY, WD, WG, grad, inv_n, nt, N, sc):  # pragma: no cover - compiled
    """Training backward of one MADE layer: G (d loss / d y) -> d loss / d x in place; gradients added to grad."""
    x, dr, hs, u, a, v, op, dh, dv, gy = sc[0], sc[1], sc[2], sc[3], sc[4], sc[5], sc[6], sc[9], sc[10], sc[11]
    hp, cin, cout = tab[0], tab[1], tab[3]
    D2 = 2 * D
    WIN, BIN = 0, D * H
    WOUT = D * H + H + B * 2 * (H * H + H)
    BOUT = WOUT + 2 * D * H
    for k in range(nt):
        for t0 in range(0, TILE, _SUB):
            n = min(_SUB, N - k * TILE - t0)
            if n <= 0:
                break
            bx = _load_sub(WX, WD, k, t0, n, D, H, B, hp, x, dr)
            _made_sub(theta, o, D, H, B, tab, x, dr, True, hs, u, a, v, n)
            by = k * D2 * TILE + t0
            for j in range(D):
                for t in range(n):
                    sg = WY[by + (D + j) * TILE + t]
                    g = WG[bx + j * TILE + t]
                    gy[j, t] = g
                    op[j, t] = (g * x[j, t] - inv_n / (sg + _SCALE_EPS)) * sg * (1.0 - sg)
                    op[D + j, t] = g
            # output layer (op: d loss / d output)
            for c in range(D2):
                acc = 0.0
                for t in range(n):
                    acc += op[c, t]
                grad[o + BOUT + c] += acc
                for s in range(cout[c % D]):
                    acc = 0.0
                    for t in range(n):
                        acc += hs[B, s, t] * op[c, t]
                    grad[o + WOUT + hp[s] * D2 + c] += acc
            for s in range(H):
                for t in range(n):
                    dh[s, t] = 0.0
            for c in range(D2):
                for s in range(cout[c % D]):
                    w = theta[o + WOUT + hp[s] * D2 + c]
                    for t in range(n):
                        dh[s, t] += w * op[c, t]
            for r in range(B - 1, -1, -1):
                _block_backward(theta, o, D, H, r, tab, grad, dh, dv, u, a, v, dr, hs, n)
            for s in range(H):
                h = hp[s]
                acc = 0.0
                for t in range(n):
                    acc += dh[s, t]
                grad[o + BIN + h] += acc
                for j in range(cin[s]):
                    acc = 0.0
                    for t in range(n):
                        acc += x[j, t] * dh[s, t]
                    grad[o + WIN + j * H + h] += acc
            for j in range(D):
                for t in range(n):
                    x[j, t] = 0.0
            for s in range(H):
                h = hp[s]
                for j in range(cin[s]):
                    w = theta[o + WIN + j * H + h]
                    for t in range(n):
                        x[j, t] += w * dh[s, t]
            for j in range(D):
                for t in range(n):
                    sg = WY[by + (D + j) * TILE + t]
                    WG[bx + j * TILE + t] = gy[j, t] * (sg + _SCALE_EPS) + x[j, t]


@numba.njit(**_JIT)
def made_eval(theta, o, D, H, B, tab, coef, WA, pin, WB, nt, N, sc):  # pragma: no cover - compiled
    """Evaluation of one layer (running statistics, no dropout): A rows pin -> WB; returns sum log prod(scale)."""
    x, dr, hs, u, a, v, op, cs, prod = sc[0], sc[1], sc[2], sc[3], sc[4], sc[5], sc[6], sc[7], sc[8]
    total = 0.0
    for k in range(nt):
        for t0 in range(0, TILE, _SUB):
            n = min(_SUB, N - k * TILE - t0)
            if n <= 0:
                break
            bx = k * D * TILE + t0
            for j in range(D):
                r = bx + pin[j] * TILE
                for t in range(n):
                    x[j, t] = WA[r + t]
            _made_sub(theta, o, D, H, B, tab, x, dr, False, hs, u, a, v, n)
            _made_out(theta, o, D, H, B, tab, hs, op, n)
            for j in range(D):
                mu, sa, be = coef[0, j], coef[1, j], coef[2, j]
                for t in range(n):
                    c = 1.0 / (1.0 + vexp(-op[j, t])) + _SCALE_EPS
                    cs[j, t] = c
                    WB[bx + j * TILE + t] = (c * x[j, t] + op[D + j, t] - mu) * sa + be
            total += _log_scale_sum(D, cs, prod, n)
    return total


# ----------------------------------------------------------------------------------------------------------------
# The member-level driver (flow_kernels.template, dimension-generic)
# ----------------------------------------------------------------------------------------------------------------


@numba.njit(**_JIT)
def loss_grad(theta, W, perms, D, H, B, L, tab, nt, N, grad, stats, sc):  # pragma: no cover - compiled
    """Training-mode mean negative log-likelihood of the tiled canonical data in XS block 0 of W (workspace_layout)
    and its gradient (grad overwritten); stats (L, 2, D) <- the batch statistics (template.loss_grad)."""
    oys, odr, og, og2, size = workspace_layout(D, H, B, L, nt)
    PER = D * H + H + B * 2 * (H * H + H) + 2 * D * H + 2 * D + 2 * D
    sx = nt * D * TILE
    sy = nt * 2 * D * TILE
    sd = nt * B * H * TILE
    grad[:] = 0.0
    logdet = 0.0
    for l in range(L):
        o = l * PER
        X = W[l * sx:(l + 1) * sx]
        Y = W[oys + l * sy:oys + (l + 1) * sy]
        logdet += made_forward(theta, o, D, H, B, tab, X, Y, W[odr + l * sd:odr + (l + 1) * sd], nt, N, sc)
        logdet += N * bn_forward(theta, o + PER - 2 * D, Y, 0, W[(l + 1) * sx:(l + 2) * sx], 0, perms[l + 1], nt, N,
                                 D, stats[l])
    ss = sum_squares(W[L * sx:(L + 1) * sx], 0, nt, N, D, 1.0 / N, W[og:og2], 0)
    loss = (0.5 * ss - logdet) / N + 0.5 * D * _LOG_2PI
    for l in range(L - 1, -1, -1):
        o = l * PER
        Y = W[oys + l * sy:oys + (l + 1) * sy]
        Ga = W[og:og + sx]
        Gb = W[og2:og2 + sx]
        bn_backward(theta, o + PER - 2 * D, Y, 0, Ga, 0, Gb, 0, perms[l + 1], stats[l], nt, N, D, grad)
        made_backward(theta, o, D, H, B, tab, W[l * sx:(l + 1) * sx], Y, W[odr + l * sd:odr + (l + 1) * sd], Gb,
                      grad, 1.0 / N, nt, N, sc)
        og, og2 = og2, og
    return loss


@numba.njit(**_JIT)
def eval_mean(theta, running, V, perms, D, H, B, L, tab, nt, N, coef, sc):  # pragma: no cover - compiled
    """Evaluation-mode mean log-likelihood [nats] of the tiled raw data (data order) in the first third of V;
    running (L, 2, D) canonical running statistics; coef (3, D) scratch (template.eval_mean)."""
    PER = D * H + H + B * 2 * (H * H + H) + 2 * D * H + 2 * D + 2 * D
    sv = nt * D * TILE
    total = 0.0
    const = 0.0
    oa = 0
    for l in range(L):
        o = l * PER
        obn = o + PER - 2 * D
        for j in range(D):
            c = theta[obn + j]
            w = (c if c > 20.0 else math.log1p(math.exp(c))) + _BN_EPS
            iv = 1.0 / math.sqrt(running[l, 1, j] + _BN_EPS)
            const += math.log(w) + math.log(iv)
            coef[0, j] = running[l, 0, j]
            coef[1, j] = w * iv
            coef[2, j] = theta[obn + D + j]
        ob = sv if l % 2 == 0 else 2 * sv
        total += made_eval(theta, o, D, H, B, tab, coef, V[oa:oa + sv], perms[l], V[ob:ob + sv], nt, N, sc)
        oa = ob
    ss = sum_squares(V[oa:oa + sv], 0, nt, N, D, 0.0, V[:0], -1)
    return (total - 0.5 * ss) / N + const - 0.5 * D * _LOG_2PI


@numba.njit(**_JIT)
def train_member(theta, Xtr, Xva, perms, H, B, tab, seed, dropout, momentum, lr, max_iter, patience, best_theta,
                 best_running, progress, k):  # pragma: no cover - compiled
    """Train one member in place (template.train_member): theta (L * PER,) canonical; best parameters into
    best_theta, best running statistics (L, 2, D, canonical) into best_running; progress[k] the iteration running,
    -(iterations run) once stopped. Returns (best validation mean log-likelihood, best iteration, iterations run)."""
    L, D = best_running.shape[0], best_running.shape[2]
    N, NV = Xtr.shape[0], Xva.shape[0]
    nt, ntv = (N + TILE - 1) // TILE, (NV + TILE - 1) // TILE
    P = theta.shape[0]
    oys, odr, og, og2, size = workspace_layout(D, H, B, L, nt)
    sv = ntv * D * TILE
    A = np.zeros(2 * P + size + 3 * sv + 3 * D)  # one allocation, as in the generated trainer
    th = A[:P]
    th[:] = theta
    grad = A[P:2 * P]
    W = A[2 * P:2 * P + size]
    V = A[2 * P + size:2 * P + size + 3 * sv]
    coef = A[2 * P + size + 3 * sv:].reshape((3, D))
    sc = _scratch(D, H, B)
    tile_rows(Xtr, perms[0], W[:nt * D * TILE])
    W[odr:og] = 1.0
    tile_rows(Xva, np.arange(D), V[:sv])
    m1 = np.zeros(P)
    m2 = np.zeros(P)
    stats = np.empty((L, 2, D))
    running = np.zeros((L, 2, D))
    running[:, 1, :] = 1.0
    keep = 1.0 - dropout
    threshold = np.uint64(round(keep * 4294967296.0))
    scale = 1.0 / keep
    key = np.uint64(seed)
    counter = np.uint64(0)
    best_val = -np.inf
    best_it = 0
    it = 0
    for it in range(1, max_iter + 1):
        if dropout > 0.0:
            counter = dropout_fill(W, odr, og - odr, key, counter, threshold, scale)
        loss_grad(th, W, perms, D, H, B, L, tab, nt, N, grad, stats, sc)
        for a in range(L):
            for s in range(2):
                for j in range(D):
                    running[a, s, j] += momentum * (stats[a, s, j] - running[a, s, j])
        adam_step(th, grad, m1, m2, it, lr)
        val = eval_mean(th, running, V, perms, D, H, B, L, tab, ntv, NV, coef, sc)
        if val > best_val:
            best_val = val
            best_it = it
            best_theta[:] = th
            best_running[:] = running
        elif it - best_it >= patience:
            break
        progress[k] = it
    progress[k] = -it
    theta[:] = th
    return best_val, best_it, it


@numba.njit(cache=True, parallel=True, nogil=True)
def train_all(thetas, Xtr, tr_off, Xva, va_off, perms, H, B, tab, seeds, dropout, momentum, lr, max_iter, patience,
              best_theta, best_running, best_val, best_iter, n_iter, progress):  # pragma: no cover - compiled
    """All members, one per thread (template.train_all); member k trains on Xtr[tr_off[k]:tr_off[k+1]]."""
    for k in numba.prange(thetas.shape[0]):
        v, bi, ni = train_member(thetas[k], Xtr[tr_off[k]:tr_off[k + 1]], Xva[va_off[k]:va_off[k + 1]], perms[k], H,
                                 B, tab, seeds[k], dropout, momentum, lr, max_iter, patience, best_theta[k],
                                 best_running[k], progress, k)
        best_val[k] = v
        best_iter[k] = bi
        n_iter[k] = ni


# ----------------------------------------------------------------------------------------------------------------
# Glue: the torch layout of flow_training's members <-> the canonical one (as flow_numba_trainer)
# ----------------------------------------------------------------------------------------------------------------


def _train_loops(members: _Members, settings: FlowSettings, seeds: list[int],
                 bar: _FitProgress | None = None) -> dict[int, tuple]:
    """Train all members with the loop kernels (one per thread); results as in flow_training._pick_best."""
    layout = members.layout
    d, H, B, L, K = layout.d, layout.H, layout.B, layout.L, len(members.params)
    states, data = pack_members(members, canonical_index)
    best = best_buffers(data[0], L, d)
    args = (*data, H, B, _tables(d, H), member_seeds(seeds, settings.n_init, K), float(settings.dropout),
            float(settings.bn_momentum), float(settings.lr), int(settings.max_iter), int(settings.patience), *best)
    _ensure_compiled()
    _run_kernel(train_all, args, bar, best[-1])
    return unpack_results(members, states, *best[:-1])


def _loop_loss_grad(layout: _Layout, theta: np.ndarray, degrees: np.ndarray, X: np.ndarray,
                    drops: np.ndarray | None) -> tuple[float, np.ndarray, np.ndarray]:
    """The loop trainer's training-mode loss, gradient and batch statistics of one member in the torch layout
    (flow_numba_trainer._numba_loss_grad's contract): theta (P,), X (N, d), drops (L, B, N, H) or None.
    Returns (loss, grad (P,), stats (L, 2, d) in data order). For tests."""
    d, H, B, L = layout.d, layout.H, layout.B, layout.L
    idx, perms = canonical_index(d, H, B, L, degrees)
    N = X.shape[0]
    nt = (N + TILE - 1) // TILE
    oys, odr, og, og2, size = workspace_layout(d, H, B, L, nt)
    P = idx.shape[0]
    A = np.zeros(2 * P + size)
    theta_c, grad_c, W = A[:P], A[P : 2 * P], A[2 * P :]
    theta_c[:] = theta[idx]
    tile_rows(np.ascontiguousarray(X, dtype=np.float64), perms[0], W[: nt * d * TILE])
    DR = np.ones((L, nt, B * H, TILE))
    if drops is not None:
        for n in range(N):
            DR[:, n // TILE, :, n % TILE] = drops[:, :, n, :].reshape(L, B * H)
    W[odr:og] = DR.reshape(-1)
    stats = np.empty((L, 2, d))
    loss = loss_grad(theta_c, W, perms, d, H, B, L, _tables(d, H), nt, N, grad_c, stats, _scratch(d, H, B))
    grad = np.empty_like(grad_c)
    grad[idx] = grad_c
    return float(loss), grad, _running_to_torch_order(stats, degrees)


def _loop_eval_mean(layout: _Layout, theta: np.ndarray, running: np.ndarray, degrees: np.ndarray,
                    X: np.ndarray) -> float:
    """The loop trainer's validation criterion (evaluation-mode mean log-likelihood) in the torch layout:
    theta (P,), running (L, 2, d) in data order, X (N, d). For tests."""
    d, H, B, L = layout.d, layout.H, layout.B, layout.L
    idx, perms = canonical_index(d, H, B, L, degrees)
    N = X.shape[0]
    nt = (N + TILE - 1) // TILE
    V = np.zeros(3 * nt * d * TILE)
    tile_rows(np.ascontiguousarray(X, dtype=np.float64), np.arange(d), V[: nt * d * TILE])
    running_c = np.empty_like(running)
    for layer in range(L):
        running_c[layer] = running[layer][:, np.argsort(degrees[layer], kind="stable")]
    return float(eval_mean(np.ascontiguousarray(theta[idx]), running_c, V, perms, d, H, B, L, _tables(d, H), nt, N,
                           np.empty((3, d)), _scratch(d, H, B)))


def _warm_up() -> None:
    """Compile (and cache) every entry point with the argument types the callers use (one tiny member, d = 2)."""
    from scenario_risk.density.flow_model import _member_init, _member_masks

    layout = _Layout(2, FlowSettings())
    masks, degrees = _member_masks(layout, np.random.default_rng(0))
    theta = torch.cat([t.reshape(-1) for t in _flat(_member_init(layout, masks, torch.Generator().manual_seed(0)))])
    X = np.random.default_rng(0).normal(size=(8, 2))
    _loop_loss_grad(layout, theta.numpy(), degrees, X, None)
    _loop_eval_mean(layout, theta.numpy(), np.ones((layout.L, 2, 2)), degrees, X)
    from scenario_risk.density.flow_training import _members

    members = _members([X], [0], FlowSettings(n_init=1, max_iter=2))
    _train_loops(members, FlowSettings(n_init=1, max_iter=2), [0])


_COMPILED = False


def _cache_is_warm() -> bool:
    """Whether numba's on-disk cache holds train_all (its index file, in NUMBA_CACHE_DIR or next to this file)."""
    import os
    import sys
    from pathlib import Path

    tag = f"{train_all.py_func.__qualname__}-{train_all.py_func.__code__.co_firstlineno}.py" \
          f"{sys.version_info[0]}{sys.version_info[1]}.nbi"
    dirs = [Path(os.environ["NUMBA_CACHE_DIR"])] if os.environ.get("NUMBA_CACHE_DIR") else []
    dirs.append(Path(__file__).parent / "__pycache__")
    return any(any(d.rglob(f"{Path(__file__).stem}.{tag}")) for d in dirs if d.exists())


def _ensure_compiled() -> None:
    """Compile the entry points in a subprocess when numba's cache is cold (as flow_kernels.loader does, for its
    reason: machine code loaded from the cache can round differently from the code compiled in-process, and every
    process should run the same code: same seed, same model, bit for bit); say so on stderr. Once per process."""
    global _COMPILED
    if _COMPILED:
        return
    import os
    import subprocess
    import sys

    if not _cache_is_warm() and not os.environ.get("SCENARIO_RISK_KERNEL_NO_SUBPROCESS"):
        print("compiling the flow trainer's loop kernels once (about a minute, for every d; cached afterwards)",
              file=sys.stderr, flush=True)
        env = dict(os.environ, SCENARIO_RISK_KERNEL_NO_SUBPROCESS="1")
        subprocess.run([sys.executable, "-c", "from scenario_risk.density import flow_loop_trainer as m; m._warm_up()"],
                       check=False, env=env)  # on failure: compiled here instead
    _COMPILED = True
