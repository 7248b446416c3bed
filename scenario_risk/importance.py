"""The importance densities: the kernel densities and mixtures an importance density q is built from, and the
defensive mixture the Assessor fits on the critical runs.

Every density here has `log_prob(X) -> (n,)` and `sample(n, rng) -> (n, d)` (samples (n, d), log-densities in nats).
The defensive mixture (`defensive_mixture`) is

    q = a_k KDE + a_w KDE(wider bandwidth) + a_p p

on the critical runs (the p share bounds every weight p / q by 1 / a_p, the wide KDE reaches a little beyond the
critical runs); in the final density a share a_t of the KDE goes to product Student-t kernels on the same centres;
for a built-in scenario its kernels may sit in `EdgeCoordinates` (options.Adaptive.edge_coordinates). With
Adaptive(proposal="flow") a normalizing flow fitted on the same critical runs (`flow_proposal`) takes the KDE's
own share a_k (a_k - a_t in the final density); the tail kernels, the wide KDE (both with the KDE's bandwidth) and
p keep theirs:

    q = a_k flow + a_w KDE(wider bandwidth) + a_p p

With Adaptive(proposal="gaussian") a Gaussian (`gaussian_proposal`: the critical runs' mean and covariance, the
covariance shrunk toward the exposure's) takes the KDE's share on every stage (the tail kernels keep theirs in the
final density: without them it covered 76 % on lead braking), and the stages go on until the collisions' weights
have an effective sample size of GAUSSIAN_MIN_ESS_SHARE * n_critical: in many dimensions a KDE or a flow on a few
hundred runs is too narrow along the directions the failure set leaves free, and p / q explodes there
(docs/flow-importance.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy import special

from scenario_risk.options import Adaptive
from scenario_risk.sampling import Density, as_rng

# ---------------------------------------------------------------------------------------------------------------
# Densities built from densities


class _StudentKernels:
    """What both Student-t kernel densities share: centres in scaled units, bandwidth, df, the normalising constant.

    centers (n, d), scale (d,) per-dimension scale s, bandwidth h (in scaled units), df > 0 degrees of freedom;
    a subclass gives the log normalising constant of its unit kernel in d dimensions.
    """

    def __init__(self, centers: np.ndarray, scale: np.ndarray, bandwidth: float, df: float, chunk: int = 2048):
        Z = np.asarray(centers, dtype=float)
        s = np.asarray(scale, dtype=float)
        if Z.ndim != 2 or s.shape != (Z.shape[1],) or not (np.all(s > 0) and bandwidth > 0 and df > 0):
            raise ValueError("Student kernels need centers (n, d), a positive scale (d,), bandwidth and df")
        self.scale, self.bandwidth, self.df, self.chunk = s, float(bandwidth), float(df), int(chunk)
        self.centers = Z / s
        n, d = Z.shape
        self._const = (self._kernel_log_norm(d) - math.log(n) - d * math.log(self.bandwidth)
                       - float(np.log(s).sum()))

    def _kernel_log_norm(self, d: int) -> float:
        raise NotImplementedError


class StudentKernelDensity(_StudentKernels):
    """Kernel density with Student-t kernels: (1/n) sum_i t_df((x - x_i) / (h s)) / prod(h s).

    centers (n, d), scale (d,) per-dimension scale s, bandwidth h (in scaled units), df > 0 degrees of freedom; the
    kernel is the d-variate t with identity shape. Its tails fall as a power of the distance, so an importance
    density with such kernels keeps p / q bounded far out under a heavy-tailed (power-law) exposure, where
    Gaussian kernels do not.
    """

    def _kernel_log_norm(self, d: int) -> float:
        df = self.df
        return special.gammaln(0.5 * (df + d)) - special.gammaln(0.5 * df) - 0.5 * d * math.log(df * math.pi)

    def log_prob(self, X: np.ndarray) -> np.ndarray:
        U = np.asarray(X, dtype=float) / self.scale
        d = U.shape[1]
        out = np.empty(U.shape[0])
        for a in range(0, U.shape[0], self.chunk):
            r2 = ((U[a : a + self.chunk, None, :] - self.centers[None]) ** 2).sum(-1) / self.bandwidth**2
            out[a : a + self.chunk] = special.logsumexp(-0.5 * (self.df + d) * np.log1p(r2 / self.df), axis=1)
        return out + self._const

    def sample(self, n: int, rng) -> np.ndarray:
        rng = as_rng(rng)
        i = rng.integers(self.centers.shape[0], size=n)
        g = rng.standard_normal((n, self.centers.shape[1])) / np.sqrt(rng.chisquare(self.df, n) / self.df)[:, None]
        return (self.centers[i] + self.bandwidth * g) * self.scale



class ProductStudentKernelDensity(_StudentKernels):
    """Kernel density with product Student-t kernels: (1/n) sum_i prod_k t_df((x_k - x_ik) / (h s_k)) / (h s_k).

    centers (n, d), scale (d,), bandwidth h (scaled units), df > 0. Unlike the multivariate t (whose density falls
    as r^-(df + d) in every direction), a product kernel falls as |x_k|^-(df + 1) along each axis, so it keeps
    p / q bounded where p's marginal tails are power laws of index df or heavier.
    """

    def _kernel_log_norm(self, d: int) -> float:
        df = self.df
        return d * (special.gammaln(0.5 * (df + 1)) - special.gammaln(0.5 * df) - 0.5 * math.log(df * math.pi))

    def log_prob(self, X: np.ndarray) -> np.ndarray:
        from scenario_risk.student_kernels import log_sum_product_t

        U = np.ascontiguousarray(np.asarray(X, dtype=float) / self.scale)
        return log_sum_product_t(U, np.ascontiguousarray(self.centers), self.bandwidth, self.df) + self._const

    def log_prob_numpy(self, X: np.ndarray) -> np.ndarray:
        """The same in plain numpy (the compiled kernel's test oracle)."""
        U = np.asarray(X, dtype=float) / self.scale
        out = np.empty(U.shape[0])
        for a in range(0, U.shape[0], self.chunk):
            r = (U[a : a + self.chunk, None, :] - self.centers[None]) / self.bandwidth
            out[a : a + self.chunk] = special.logsumexp(
                -0.5 * (self.df + 1) * np.log1p(r * r / self.df).sum(-1), axis=1)
        return out + self._const

    def sample(self, n: int, rng) -> np.ndarray:
        rng = as_rng(rng)
        i = rng.integers(self.centers.shape[0], size=n)
        return (self.centers[i] + self.bandwidth * rng.standard_t(self.df, (n, self.centers.shape[1]))) * self.scale


class EdgeCoordinates:
    """The density of x >= 0 on the coordinates `dims` whose transform y = t(x) follows `base` (the other
    coordinates as they are), with t(x) = x / s + log(1 - e^(-x / s)) = log(e^(x / s) - 1), the inverse of
    x = s softplus(y), per dimension scale s > 0.

    t is log-like below s (t(x) ~ log(x / s)) and linear above (t(x) ~ x / s), so kernels placed in y reach a
    positive parameter's edge at 0 as a power of log x (a Cauchy kernel falls as 1 / (x log^2 x) there, where p
    may pile up: short gaps) and its far side as a power of x itself, as kernels in x do (never at speeds like
    e^50 m/s, which a log transform would draw). log q(x) = log base(t(x)) + sum_dims log t'(x), t'(x) =
    1 / (s (1 - e^(-x / s))); -inf where some x_k <= 0 on dims.

    >>> import numpy as np
    >>> class StdNormal:
    ...     def log_prob(self, Y): return -0.5 * (Y**2).sum(1) - 0.5 * Y.shape[1] * np.log(2 * np.pi)
    ...     def sample(self, n, rng): return np.random.default_rng(rng).standard_normal((n, 1))
    >>> q = EdgeCoordinates(StdNormal(), [0], [2.0])
    >>> X = q.sample(3, 0); bool(np.all(X > 0)), np.allclose(q.to_edge(X), StdNormal().sample(3, 0))
    (True, True)
    """

    def __init__(self, base: Density | None, dims: Sequence[int], scale: Sequence[float]):
        self.base = base
        self.dims = np.asarray(list(dims), dtype=int)
        self.scale = np.asarray(list(scale), dtype=float)
        if self.scale.shape != self.dims.shape or not np.all(np.isfinite(self.scale) & (self.scale > 0)):
            raise ValueError(f"EdgeCoordinates needs one finite scale > 0 per dimension, got {list(scale)!r}")

    def to_edge(self, X: np.ndarray) -> np.ndarray:
        """y = t(x) on dims (x > 0 there), the other columns as they are."""
        Y = np.array(X, dtype=float, copy=True)
        u = Y[:, self.dims] / self.scale
        with np.errstate(divide="ignore", invalid="ignore"):
            Y[:, self.dims] = u + np.log(-np.expm1(-u))
        return Y

    def log_prob(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        inside = np.all(X[:, self.dims] > 0, axis=1)
        out = np.full(X.shape[0], -np.inf)
        if inside.any():
            Xi = X[inside]
            u = Xi[:, self.dims] / self.scale
            log_jac = -(np.log(self.scale) + np.log(-np.expm1(-u))).sum(axis=1)
            out[inside] = np.asarray(self.base.log_prob(self.to_edge(Xi)), dtype=float) + log_jac
        return out

    def sample(self, n: int, rng) -> np.ndarray:
        Y = np.array(self.base.sample(n, rng), dtype=float, copy=True)
        y = Y[:, self.dims]
        softplus = np.maximum(y, 0.0) + np.log1p(np.exp(-np.abs(y)))
        # far below y = -690 softplus underflows (to 0, outside the support): such draws become s 1e-300, where
        # t and t' are still finite (a gap of 1e-300 m is a gap of 0 to any simulator)
        Y[:, self.dims] = self.scale * np.maximum(softplus, 1e-300)
        return Y


class Mixture:
    """Finite mixture sum_j a_j q_j of densities; weights are normalised.

    >>> class Point:
    ...     def __init__(self, x): self.x = x
    ...     def log_prob(self, X): return np.where(X[:, 0] == self.x, 0.0, -np.inf)
    ...     def sample(self, n, rng): return np.full((n, 1), self.x)
    >>> m = Mixture([Point(0.0), Point(1.0)], [3, 1])
    >>> float(m.sample(1000, 0).mean()) # doctest: +ELLIPSIS
    0.2...
    """

    def __init__(self, components: Sequence[Density], weights: Sequence[float]):
        w = np.asarray(weights, dtype=float)
        if len(components) == 0 or w.shape != (len(components),) or np.any(w < 0) or w.sum() <= 0:
            raise ValueError("a mixture needs one non-negative weight per component, not all zero")
        keep = w > 0
        self.components = [c for c, k in zip(components, keep) if k]
        self.weights = w[keep] / w[keep].sum()

    def log_prob(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        lp = np.stack([np.asarray(c.log_prob(X), dtype=float) for c in self.components])
        return special.logsumexp(lp + np.log(self.weights)[:, None], axis=0)

    def sample(self, n: int, rng) -> np.ndarray:
        rng = as_rng(rng)
        counts = rng.multinomial(n, self.weights)
        X = np.concatenate([np.asarray(c.sample(int(m), rng), dtype=float) for c, m in zip(self.components, counts) if m > 0])
        return X[rng.permutation(n)]


# ---------------------------------------------------------------------------------------------------------------
# The defensive mixture on the critical runs


def default_importance_density(X: np.ndarray, bandwidth_factor: float = 1.0, bandwidth: float | None = None) -> Density:
    """A KDE on the critical runs X (n, d): its own leave-one-out bandwidth (or the given one) times the factor."""
    from scenario_risk.density import KDE

    return KDE(bandwidth=bandwidth, bandwidth_factor=bandwidth_factor).fit(X)


# A flow proposal needs at least this many critical runs, and FLOW_POINTS_PER_DIM per dimension (its trainer holds
# a fifth out for early stopping); with fewer (only where the last adaptation stage ends with fewer collisions than
# n_critical) the KDE keeps its share.
FLOW_MIN_POINTS = 50
FLOW_POINTS_PER_DIM = 5
# The flow proposal's training protocol: the study's flow (scenario_risk.density.NormalizingFlow) with these
# changes; the defensive mixture around it and the final stage's own interval carry what a flow fitted on a
# few hundred runs gets wrong.
FLOW_PROPOSAL_SETTINGS: dict = {}


def flow_proposal(X: np.ndarray, seed: int) -> Density:
    """A normalizing flow (the project's compiled trainer, `scenario_risk.density.NormalizingFlow`) fitted on the
    critical runs X (n, d) with FLOW_PROPOSAL_SETTINGS; seed: its split, initialisations and permutations."""
    from scenario_risk.density import NormalizingFlow

    return NormalizingFlow(seed=seed, **FLOW_PROPOSAL_SETTINGS).fit(X)


class Gaussian:
    """The multivariate normal density N(mean, cov), full covariance: `log_prob`, `sample`."""

    def __init__(self, mean: np.ndarray, cov: np.ndarray):
        self.mean = np.asarray(mean, dtype=float)
        d = self.mean.shape[0]
        cov = np.asarray(cov, dtype=float)
        if self.mean.ndim != 1 or cov.shape != (d, d):
            raise ValueError(f"a Gaussian needs a mean (d,) and a covariance (d, d), got {self.mean.shape}, "
                             f"{cov.shape}")
        try:
            self.chol = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            raise ValueError("the Gaussian's covariance is not positive definite") from None
        self._log_norm = -float(np.log(np.diag(self.chol)).sum()) - 0.5 * d * math.log(2 * math.pi)

    def log_prob(self, X: np.ndarray) -> np.ndarray:
        from scipy.linalg import solve_triangular

        Z = solve_triangular(self.chol, (np.asarray(X, dtype=float) - self.mean).T, lower=True)
        return self._log_norm - 0.5 * np.einsum("ij,ij->j", Z, Z)

    def sample(self, n: int, rng) -> np.ndarray:
        return self.mean + as_rng(rng).standard_normal((n, self.mean.shape[0])) @ self.chol.T


# Adaptive(proposal="gaussian"): the mean and covariance of the critical runs, the covariance shrunk toward the
# exposure density's by this share (its draws: the crude stage's). Fitted on a few hundred runs in many dimensions,
# a sample covariance is too narrow along some directions the failure set leaves free (its eigenvalues spread), and
# p / q explodes there; the shrinkage keeps every direction at least GAUSSIAN_SHRINK of the exposure's variance.
# Chosen on design seeds 0-2 of the d = 20 corner, P = 1e-3 (0.3 and 0.5 alike, 0 far worse:
# scripts/investigations/importance_high_d.py, docs/benchmarks/importance_high_d.txt).
GAUSSIAN_SHRINK = 0.3
# ... and the stages go on (to Adaptive.max_stages) until the collisions' importance weights have an effective
# sample size of at least this share of n_critical: a Gaussian fitted on collisions of a few effective draws is
# the previous stage's shape, not p restricted to the failure set.
GAUSSIAN_MIN_ESS_SHARE = 0.25


def gaussian_proposal(X: np.ndarray, reference: np.ndarray | None, shrink: float = GAUSSIAN_SHRINK) -> Gaussian:
    """A Gaussian on the critical runs X (n, d): their mean, and their covariance shrunk toward the covariance of
    the exposure's draws `reference` (m, d) by `shrink` (no shrinkage without reference)."""
    X = np.asarray(X, dtype=float)
    cov = np.cov(X, rowvar=False).reshape(X.shape[1], X.shape[1])
    if reference is not None and shrink > 0:
        R = np.asarray(reference, dtype=float)
        R = R[np.all(np.isfinite(R), axis=1)]
        cov = (1 - shrink) * cov + shrink * np.cov(R, rowvar=False).reshape(cov.shape)
    return Gaussian(X.mean(axis=0), cov)


def effective_size(log_w: np.ndarray) -> float:
    """Kish's effective sample size (sum w)^2 / sum w^2 of the weights exp(log_w); 0 for none."""
    log_w = np.asarray(log_w, dtype=float)
    if log_w.size == 0 or not np.any(np.isfinite(log_w)):
        return 0.0
    w = np.exp(log_w - np.max(log_w))
    return float(w.sum() ** 2 / (w**2).sum())


def flow_fits(n: int, d: int) -> bool:
    """Whether n critical runs in d dimensions are enough for a flow proposal (FLOW_MIN_POINTS, FLOW_POINTS_PER_DIM)."""
    return n >= max(FLOW_MIN_POINTS, FLOW_POINTS_PER_DIM * d)


def defensive_mixture(density: Density, critical: np.ndarray, options: Adaptive, fit: Callable[..., Density],
                      built_in: bool, final: bool = False,
                      main: Callable[[np.ndarray, np.ndarray | None], Density] | None = None,
                      reference: np.ndarray | None = None) -> Density:
    """The importance density on the critical runs (n, d): its kernel components (fitted with `fit`, the
    Assessor's importance_density), in edge coordinates where options and a built-in scenario (built_in) allow,
    and the exposure density p with options.p_share. final: the last stage's density (with the tail kernels).
    main: main(runs, reference) fits the density that takes the KDE's own share on the same runs
    (options.proposal="flow": a `flow_proposal`; "gaussian": a `gaussian_proposal`; None: the KDE; the KDE keeps it
    where `flow_fits` says the runs are too few); reference: draws of p (the crude stage's) it may use, passed in
    the coordinates the runs are fitted in."""
    if main is not None and not flow_fits(*critical.shape):
        main = None
    edge = edge_coordinates(critical) if built_in and options.edge_coordinates != "none" else None
    if edge is not None and options.edge_coordinates == "all":
        if reference is not None and main is not None:
            R = np.asarray(reference, dtype=float)
            with np.errstate(divide="ignore", invalid="ignore"):
                reference = edge.to_edge(R[np.all(R[:, edge.dims] > 0, axis=1)])
        parts, shares = kernel_parts(edge.to_edge(critical), options, fit, final, main=main, reference=reference)
        inner = Mixture(parts, shares) if len(parts) > 1 else parts[0]
        components, shares = [EdgeCoordinates(inner, edge.dims, edge.scale)], [sum(shares)]
    else:
        components, shares = kernel_parts(critical, options, fit, final, tail_edge=edge, main=main, reference=reference)
    if options.p_share > 0:
        components.append(density)
        shares.append(options.p_share)
    return Mixture(components, shares) if len(components) > 1 else components[0]


def edge_coordinates(critical: np.ndarray) -> EdgeCoordinates | None:
    """The edge coordinates an importance density of a built-in scenario (all of its parameters are >= 0) may use:
    the dimensions where every critical run is > 0, each scaled by the critical runs' median; None if none."""
    dims = np.flatnonzero(np.all(critical > 0, axis=0))
    if dims.size == 0:
        return None
    return EdgeCoordinates(None, dims, np.median(critical[:, dims], axis=0))


def kernel_parts(critical: np.ndarray, options: Adaptive, fit: Callable[..., Density], final: bool,
                 tail_edge: EdgeCoordinates | None = None,
                 main: Callable[[np.ndarray, np.ndarray | None], Density] | None = None,
                 reference: np.ndarray | None = None) -> tuple[list, list]:
    """The kernel components of the importance density on the critical runs and their shares: the KDE (`fit`; or
    in its place the density `main` fits, given the exposure's draws `reference`, the KDE then giving the other
    components their bandwidth), on the final stage product Student-t kernels (in tail_edge's coordinates if
    given), the wide KDE."""
    kde = fit(critical)
    components, shares = [kde if main is None else main(critical, reference)], [options.kde_share]
    h = getattr(kde, "loo_bandwidth_", None)
    if final and options.tail_share > 0 and h is not None and hasattr(kde, "scale_"):
        # product Student-t kernels: along every axis their tails fall as a power, so p / q stays bounded
        # where p restricted to the failure set has power-law tails that a Gaussian KDE cuts off
        if tail_edge is not None:
            from scenario_risk.density.kde import kde_scales

            Y = tail_edge.to_edge(critical)
            tails = EdgeCoordinates(ProductStudentKernelDensity(
                Y, kde_scales(Y), options.tail_factor * float(h), options.tail_df), tail_edge.dims,
                tail_edge.scale)
        else:
            tails = ProductStudentKernelDensity(critical, kde.scale_, options.tail_factor * float(h),
                                                options.tail_df)
        components.append(tails)
        shares = [options.kde_share - options.tail_share, options.tail_share]
    if options.wide_share > 0:
        # the same kernel centres, wider; reuse the fitted bandwidth where the density exposes it
        if options.wide_kernel == "student":
            if h is None or not hasattr(kde, "scale_"):
                raise ValueError("wide_kernel='student' needs an importance density with scale_ and "
                                 "loo_bandwidth_ (a KDE)")
            components.append(StudentKernelDensity(critical, kde.scale_, options.wide_factor * float(h),
                                                   options.wide_df))
        else:
            extra = {"bandwidth": float(h)} if h is not None and fit is default_importance_density else {}
            components.append(fit(critical, bandwidth_factor=options.wide_factor, **extra))
        shares.append(options.wide_share)
    return components, shares


def log_deterministic_mixture(proposals: Sequence[tuple[Density, float, int]], X: np.ndarray) -> np.ndarray:
    """log of the deterministic mixture sum_s (n_s / N) q_s,V(x) of the truncated proposals (q_s, log Z_s, n_s):
    the density the pooled draws of all stages so far came from. X (m, d) -> (m,)."""
    total = sum(n for _, _, n in proposals)
    terms = [np.asarray(q.log_prob(X), dtype=float) - log_z + math.log(n / total) for q, log_z, n in proposals]
    return special.logsumexp(np.stack(terms), axis=0)
