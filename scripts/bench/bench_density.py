"""Benchmark the density estimators on one 2916 x 4 data set; prints one table with ratios from the same run.

    python scripts/bench/bench_density.py [--csv FILE] [--sm-n 300] [--nf-max-iter 5000] [--nf-seeds 8] [--threads 1]

KDE: fit time against a straightforward numpy golden-section implementation of the reference and against
statsmodels KDEMultivariate(bw="cv_ml") (on a subset: it is very slow; the subset size is printed).
NF: fit time and held-out log-likelihood (a fixed 20 % of the data) against nflows configured as the study's
flow, with the same protocol (80/20 split of the rest, full-batch Adam 1e-3, patience 100, best of 4), for
seeds 0..N-1 (fits alternate between the two, so that machine load hits both alike): the held-out figure of one
fit varies by a few hundredths of a nat with the seed, so the means over seeds are compared, with their standard
errors. (nflows 0.14's affine scale is softplus(a) + 1e-3; this project's is sigmoid(a + 2) + 1e-3, as in
earlier nflows: the one architectural difference; no significant effect measured, see the README.)
Throughput: log_prob and sample on 10^5 points. Needs the `bench` extra (statsmodels, nflows).
"""

from __future__ import annotations

import argparse
import math
import time
import warnings

import numpy as np
import torch
from scipy.special import logsumexp

from scenario_risk.density import KDE, NormalizingFlow
from scenario_risk.density.kde import kde_scales, loo_bracket


def load_data(csv: str | None) -> np.ndarray:
    import pandas as pd

    if csv:
        return pd.read_csv(csv).select_dtypes("number").to_numpy(float)
    try:
        from scenario_risk.data import bundled

        return bundled().to_numpy(float)
    except Exception:  # no bundled data: a correlated, skewed 4-D cut-in-like sample
        rng = np.random.default_rng(0)
        n = 2916
        ego = rng.normal(25, 4, n)
        dv = rng.gamma(2.0, 1.5, n)
        return np.column_stack([ego, ego - dv, rng.gamma(2, 0.4, n), 5 + 1.2 * ego * rng.lognormal(-0.5, 0.4, n)])


def straightforward_loo_bandwidth(Z: np.ndarray, tol: float = 1e-5, chunk: int = 512) -> float:
    """The reference as one would first write it: golden section, the LOO objective recomputed from scratch."""
    n, d = Z.shape

    def objective(h: float) -> float:
        total = 0.0
        for s in range(0, n, chunk):
            D = ((Z[s : s + chunk, None, :] - Z[None, :, :]) ** 2).sum(-1)
            logk = -0.5 * D / h**2
            logk[np.arange(D.shape[0]), s + np.arange(D.shape[0])] = -np.inf
            total += logsumexp(logk, axis=1).sum()
        return total - n * math.log(n - 1) - n * d * math.log(h) - 0.5 * n * d * math.log(2 * math.pi)

    a, b = loo_bracket(n, d)
    g = (math.sqrt(5) - 1) / 2
    c, e = b - g * (b - a), a + g * (b - a)
    fc, fe = objective(c), objective(e)
    while b - a > tol:
        if fc > fe:
            b, e, fe = e, c, fc
            c = b - g * (b - a)
            fc = objective(c)
        else:
            a, c, fc = c, e, fe
            e = a + g * (b - a)
            fe = objective(e)
    return 0.5 * (a + b)


def nflows_fit(X: np.ndarray, seed: int, max_iter: int, patience: int = 100, n_init: int = 4):
    """The study's flow in nflows, trained with the study's protocol; returns (best model (eval mode), iterations
    run over all initialisations)."""
    from nflows.distributions import StandardNormal
    from nflows.flows import Flow
    from nflows.transforms import (BatchNorm, CompositeTransform, MaskedAffineAutoregressiveTransform,
                                   RandomPermutation)

    d = X.shape[1]
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(X))
    n_val = int(round(0.2 * len(X)))
    xv = torch.tensor(X[perm[:n_val]], dtype=torch.float32)
    xt = torch.tensor(X[perm[n_val:]], dtype=torch.float32)
    best_model, best_val, iterations = None, -math.inf, 0
    for init in range(n_init):
        torch.manual_seed(seed * 100 + init)
        layers = []
        for _ in range(4):
            layers += [
                MaskedAffineAutoregressiveTransform(features=d, hidden_features=2 * d, num_blocks=2,
                                                    use_residual_blocks=True, dropout_probability=0.2),
                BatchNorm(d, momentum=0.05),
                RandomPermutation(d),
            ]
        flow = Flow(CompositeTransform(layers), StandardNormal([d]))
        opt = torch.optim.Adam(flow.parameters(), lr=1e-3)
        best_state, val_best, since = None, -math.inf, 0
        for _ in range(max_iter):
            iterations += 1
            flow.train()
            opt.zero_grad()
            loss = -flow.log_prob(xt).mean()
            loss.backward()
            opt.step()
            flow.eval()
            with torch.no_grad():
                v = flow.log_prob(xv).mean().item()
            if v > val_best:
                val_best, since = v, 0
                best_state = {k: t.clone() for k, t in flow.state_dict().items()}
            else:
                since += 1
                if since >= patience:
                    break
        flow.load_state_dict(best_state)
        flow.eval()
        if val_best > best_val:
            best_model, best_val = flow, val_best
    return best_model, iterations


def timed(f, *args, **kw):
    t = time.perf_counter()
    out = f(*args, **kw)
    return out, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--csv", help="read the data from this CSV (numeric columns) instead of the bundled set")
    ap.add_argument("--sm-n", type=int, default=300, help="subset size for statsmodels cv_ml (0: skip)")
    ap.add_argument("--nf-max-iter", type=int, default=5000, help="iteration cap for both flows (study: 5000)")
    ap.add_argument("--nf-seeds", type=int, default=8,
                    help="fit both flows with seeds 0..N-1 and compare mean held-out log-likelihoods (one fit's "
                         "value varies by a few hundredths of a nat with the seed)")
    ap.add_argument("--skip-nflows", action="store_true")
    ap.add_argument("--threads", type=int, default=1, help="torch and numba threads (same for all contenders)")
    args = ap.parse_args()
    if args.nf_seeds < 1:
        ap.error("--nf-seeds: expected a positive integer")
    torch.set_num_threads(args.threads)
    import numba

    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))

    X = load_data(args.csv)
    n, d = X.shape
    rows: list[tuple[str, str, str]] = []
    print(f"data: {n} x {d}; threads: {args.threads}")

    # ---- KDE fit
    KDE().fit(X[:50])  # load the compiled kernels
    kde, t_kde = timed(KDE().fit, X)
    Z = X / kde_scales(X)
    h_ref, t_ref = timed(straightforward_loo_bandwidth, Z)
    rows += [("KDE fit (LOO), this", f"{t_kde:.3f} s", f"h = {kde.bandwidth_:.6f}"),
             ("KDE fit, straightforward golden section", f"{t_ref:.3f} s",
              f"h = {h_ref:.6f}; speed-up {t_ref / t_kde:.1f}x; |dh| = {abs(h_ref - kde.bandwidth_):.1e}")]
    if args.sm_n:
        from statsmodels.nonparametric.kernel_density import KDEMultivariate

        sub = X[np.random.default_rng(0).choice(n, size=min(args.sm_n, n), replace=False)]
        with warnings.catch_warnings():  # its pandas-side FutureWarning about random generators
            warnings.simplefilter("ignore", FutureWarning)
            _, t_sm = timed(KDEMultivariate, sub, var_type="c" * d, bw="cv_ml")
        _, t_sub = timed(KDE().fit, sub)
        rows.append((f"statsmodels cv_ml on a {len(sub)}-point subset", f"{t_sm:.3f} s",
                     f"this KDE on the same subset {t_sub:.4f} s: speed-up {t_sm / t_sub:.0f}x "
                     "(cv_ml fits one bandwidth per dimension: timing only)"))

    # ---- NF fit, held-out log-likelihood on a fixed 20 %, over seeds 0..S-1 (fits alternate: same load for both)
    perm = np.random.default_rng(123).permutation(n)
    test, train = X[perm[: n // 5]], X[perm[n // 5 :]]
    NormalizingFlow(seed=0, max_iter=2).fit(train[:100])  # load the compiled kernels
    ours, theirs = [], []  # per seed: (held-out mean log-likelihood, seconds, member-iterations)
    nf = ref = None
    for seed in range(args.nf_seeds):
        fit, t_fit = timed(NormalizingFlow(seed=seed, max_iter=args.nf_max_iter).fit, train)
        ours.append((fit.log_prob(test).mean(), t_fit, int(np.sum(fit.init_n_iter_))))
        nf = fit if nf is None else nf
        if not args.skip_nflows:
            (model, iters), t_model = timed(nflows_fit, train, seed, args.nf_max_iter)
            with torch.no_grad():
                ll_model = model.log_prob(torch.tensor(test, dtype=torch.float32)).mean().item()
            theirs.append((ll_model, t_model, iters))
            ref = model if ref is None else ref
        print(f"  seed {seed}: held-out this {ours[-1][0]:.4f}" + (f", nflows {theirs[-1][0]:.4f}" if theirs else ""),
              flush=True)
    S = args.nf_seeds

    def summary(runs):
        ll, t, it = (np.array(c, dtype=float) for c in zip(*runs))
        se = ll.std(ddof=1) / math.sqrt(len(ll)) if len(ll) > 1 else float("nan")
        return ll, t, it, se

    ll_a, t_a, it_a, se_a = summary(ours)
    rows.append((f"NF fit, this (4 inits), mean of {S} seeds", f"{t_a.mean():.1f} s",
                 f"held-out {ll_a.mean():.4f} +- {se_a:.4f} nats (sd {ll_a.std(ddof=1) if S > 1 else 0:.4f}); "
                 f"{it_a.mean():.0f} iterations over the inits ({1e3 * t_a.sum() / it_a.sum():.2f} ms per "
                 f"member-iteration)"))
    if theirs:
        ll_b, t_b, it_b, se_b = summary(theirs)
        diff, se_d = ll_a.mean() - ll_b.mean(), math.hypot(se_a, se_b)
        rows.append((f"NF fit, nflows (4 inits, same protocol), mean of {S} seeds", f"{t_b.mean():.1f} s",
                     f"held-out {ll_b.mean():.4f} +- {se_b:.4f} nats (sd {ll_b.std(ddof=1) if S > 1 else 0:.4f}); "
                     f"{it_b.mean():.0f} iterations ({1e3 * t_b.sum() / it_b.sum():.2f} ms per member-iteration); "
                     f"wall-time ratio {t_b.sum() / t_a.sum():.1f}x"))
        rows.append(("NF held-out, this - nflows", f"{diff:+.4f} nats",
                     f"+- {se_d:.4f} (difference of the means over seeds; per seed the fits' randomness differs, "
                     f"so seeds are not paired: seed 0 alone {ll_a[0] - ll_b[0]:+.4f}); goal >= -0.02"))

    # ---- throughput on 10^5 points
    Q = np.concatenate([X] * (100_000 // n + 1))[:100_000]
    for name, est in (("KDE", kde), ("NF", nf)):
        _, t_lp = timed(est.log_prob, Q)
        _, t_s = timed(est.sample, 100_000, 0)
        rows.append((f"{name} log_prob / sample, 1e5 points", f"{t_lp:.3f} / {t_s:.3f} s",
                     f"{1e5 / t_lp:,.0f} / {1e5 / t_s:,.0f} points/s"))
    if ref is not None:
        with torch.no_grad():
            _, t_lp = timed(ref.log_prob, torch.tensor(Q, dtype=torch.float32))
            _, t_s = timed(ref.sample, 100_000)
        rows.append(("nflows log_prob / sample, 1e5 points", f"{t_lp:.3f} / {t_s:.3f} s",
                     f"{1e5 / t_lp:,.0f} / {1e5 / t_s:,.0f} points/s"))

    w = max(len(r[0]) for r in rows)
    print(f"{'measure':<{w}}  {'time':>14}  notes")
    for a, b, c in rows:
        print(f"{a:<{w}}  {b:>14}  {c}")


if __name__ == "__main__":
    main()
