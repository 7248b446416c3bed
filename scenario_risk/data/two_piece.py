"""The two-piece Student-t distribution: a skewed, optionally heavy-tailed law on the real line with an exact density.

Left of the mode m it is a half Student-t with scale `scale_left` and `df_left` degrees of freedom, right of it a
half Student-t with its own scale and degrees of freedom (df = inf is the normal). The two halves are weighted so
that the density is continuous at the mode; each half integrates to its weight, so the whole integrates to 1 and
sampling is exact: pick a side with its weight, draw |T| and scale it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import gammaln

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def _t_log_density_at_zero(df: float) -> float:
    """log of the standard Student-t density at 0 (df = inf: the standard normal)."""
    if math.isinf(df):
        return -_LOG_SQRT_2PI
    return float(gammaln((df + 1) / 2) - gammaln(df / 2) - 0.5 * math.log(df * math.pi))


def _t_log_kernel(z: np.ndarray, df: float) -> np.ndarray:
    """log t_df(z) - log t_df(0): the shape part of the standard Student-t log-density."""
    if math.isinf(df):
        return -0.5 * z * z
    return -0.5 * (df + 1) * np.log1p(z * z / df)


def _t_entropy(df: float) -> float:
    """Differential entropy [nats] of the standard Student-t (df = inf: the standard normal)."""
    if math.isinf(df):
        return 0.5 * math.log(2 * math.pi * math.e)
    from scipy.special import digamma

    h = (df + 1) / 2
    return float(
        h * (digamma(h) - digamma(df / 2)) + 0.5 * math.log(df) + gammaln(df / 2) + gammaln(0.5) - gammaln(h)
    )


@dataclass(frozen=True)
class TwoPiece:
    """Two-piece Student-t law; `mode` is a location, the scales are in the same unit as the variable.

    >>> d = TwoPiece(1.0, 1.0)   # both halves normal with the same scale: the standard normal
    >>> round(float(d.log_prob(np.array([0.0]), 0.0)[0]), 6)
    -0.918939
    """

    scale_left: float
    scale_right: float
    df_left: float = math.inf
    df_right: float = math.inf

    def __post_init__(self) -> None:
        for name in ("scale_left", "scale_right"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TwoPiece.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("df_left", "df_right"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TwoPiece.{name} must be > 0 (inf for normal), got {getattr(self, name)!r}")

    @property
    def weight_left(self) -> float:
        """Probability of the left half, chosen so that the density is continuous at the mode."""
        # density of the left half at the mode: w_L * 2 t_L(0) / s_L; equal to the right's.
        a = self.scale_left * math.exp(-_t_log_density_at_zero(self.df_left))
        b = self.scale_right * math.exp(-_t_log_density_at_zero(self.df_right))
        return a / (a + b)

    def log_prob(self, x: np.ndarray, mode: np.ndarray | float) -> np.ndarray:
        """Log-density [nats] at x given the mode (broadcasts); shapes (n,)."""
        w_left = self.weight_left
        left = x < mode
        scale = np.where(left, self.scale_left, self.scale_right)
        z = (x - mode) / scale
        out = np.empty(np.broadcast(x, mode).shape)
        c_left = math.log(2 * w_left) + _t_log_density_at_zero(self.df_left)
        c_right = math.log(2 * (1 - w_left)) + _t_log_density_at_zero(self.df_right)
        out[left] = c_left + _t_log_kernel(z[left], self.df_left)
        out[~left] = c_right + _t_log_kernel(z[~left], self.df_right)
        return out - np.log(scale)

    def sample(self, mode: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One exact draw per entry of `mode` (n,) -> (n,)."""
        n = np.shape(mode)[0]
        left = rng.random(n) < self.weight_left
        mag = np.empty(n)
        for side, df, scale in ((left, self.df_left, self.scale_left), (~left, self.df_right, self.scale_right)):
            k = int(side.sum())
            draws = rng.standard_normal(k) if math.isinf(df) else rng.standard_t(df, k)
            mag[side] = np.abs(draws) * scale
        return mode + np.where(left, -mag, mag)

    @property
    def entropy(self) -> float:
        """Differential entropy [nats], exact: H = H(side) + sum_side w_side (H(half t) + log scale)."""
        w = self.weight_left
        h = 0.0
        for p, df, s in ((w, self.df_left, self.scale_left), (1 - w, self.df_right, self.scale_right)):
            # a half-t has the entropy of the t minus log 2; scaled by s it gains log s
            h += p * (_t_entropy(df) - math.log(2) + math.log(s)) - p * math.log(p)
        return h
