"""The options of one estimate: its simulation budget and the adaptive importance sampling's settings.

Frozen dataclasses, validated on construction (`scenario_risk.assessor.Assessor.estimate` takes them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


def check_count(name: str, value: Any) -> None:
    """Raise ValueError naming `name` unless value is a positive whole number (bool refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")


@dataclass(frozen=True)
class ImportanceSampling:
    """Simulation budget of one estimate."""

    n_mc: int = 10_000  # crude Monte Carlo runs
    n_critical: int = 200  # most critical runs that shape the importance density
    n_is: int = 10_000  # importance-sampling runs (adaptive: all stages after the crude MC together)

    def __post_init__(self) -> None:
        for name in ("n_mc", "n_critical", "n_is"):
            check_count(name, getattr(self, name))
        if self.n_critical < 2:
            raise ValueError(f"n_critical must be at least 2 (a KDE needs two points), got {self.n_critical}")
        if self.n_critical > self.n_mc:
            raise ValueError(f"n_critical ({self.n_critical}) must not exceed n_mc ({self.n_mc})")


PROPOSALS = ("kde", "flow", "gaussian")  # Adaptive.proposal: the main component of the importance density


@dataclass(frozen=True)
class Adaptive:
    """Options of the adaptive (staged, defensive) importance sampling: the stages, the mixture shares of the
    importance density, its kernels, and `proposal` ("kde"; "flow": a normalizing flow fitted on the same
    collisions takes the final density's KDE share; "gaussian": a Gaussian, its covariance shrunk toward the
    exposure's, takes the KDE's share on every stage; `scenario-risk assess --proposal flow|gaussian`)."""

    stage_fraction: float = 0.1  # each adaptation stage draws this fraction of n_is
    max_stages: int = 5  # adaptation stages at most; the final stage keeps the rest (>= half of n_is)
    kde_share: float = 0.8  # mixture weight of the KDE on the critical runs
    wide_share: float = 0.15  # ... of the same KDE with an inflated bandwidth
    wide_factor: float = 3.0  # bandwidth inflation of the wide component (reaches further: faster stages)
    p_share: float = 0.05  # ... of the exposure density itself (bounds every weight by 1 / p_share)
    final_factor: int = 1  # the final density is fitted on up to final_factor * n_critical weighted collisions
    wide_kernel: str = "gaussian"  # kernels of the wide component: "gaussian", or "student" (t with wide_df degrees
    wide_df: float = 3.0  # of freedom: power-law tails, for heavy-tailed exposure densities; needs a KDE q)
    tail_share: float = 0.3  # final density only: this part of kde_share goes to product Student-t kernels
    tail_df: float = 1.0  # on the same centres (tail_df degrees of freedom, bandwidth tail_factor x the KDE's)
    tail_factor: float = 1.0
    edge_coordinates: str = "none"  # built-in scenarios: kernels in importance.EdgeCoordinates (log-like near 0,
    # linear far out): "tails" (the Student kernels), "all" (every kernel component), "none"
    proposal: str = "kde"  # the density that takes the KDE's share: "kde", "flow" (a normalizing flow fitted on
    # the same critical runs, importance.flow_proposal; the tail and wide kernels and p keep their shares), or
    # "gaussian" (importance.gaussian_proposal, every stage, the tail kernels kept; the stages go on to an
    # effective sample size of the collisions: importance.GAUSSIAN_MIN_ESS_SHARE)

    def __post_init__(self) -> None:
        if not 0 < self.stage_fraction <= 0.5 / max(self.max_stages, 1):
            raise ValueError("stage_fraction * max_stages must not exceed 0.5 (the final stage keeps half)")
        if self.max_stages < 0:
            raise ValueError(f"max_stages must be >= 0, got {self.max_stages}")
        shares = (self.kde_share, self.wide_share, self.p_share)
        if min(shares) < 0 or not math.isclose(sum(shares), 1.0) or self.kde_share == 0:
            raise ValueError(f"mixture shares must be >= 0 with a positive KDE share and sum to 1, got {shares}")
        if self.wide_factor < 1:
            raise ValueError(f"wide_factor must be >= 1, got {self.wide_factor}")
        if self.wide_kernel not in ("gaussian", "student"):
            raise ValueError(f"wide_kernel must be 'gaussian' or 'student', got {self.wide_kernel!r}")
        if not (math.isfinite(self.wide_df) and self.wide_df > 0):
            raise ValueError(f"wide_df must be a positive number, got {self.wide_df!r}")
        if not 0 <= self.tail_share < self.kde_share:
            raise ValueError(f"tail_share must be >= 0 and below kde_share, got {self.tail_share!r}")
        if not (math.isfinite(self.tail_df) and self.tail_df > 0 and math.isfinite(self.tail_factor)
                and self.tail_factor > 0):
            raise ValueError("tail_df and tail_factor must be positive numbers")
        if self.edge_coordinates not in ("none", "tails", "all"):
            raise ValueError(f"edge_coordinates must be 'none', 'tails' or 'all', got {self.edge_coordinates!r}")
        if self.proposal not in PROPOSALS:
            raise ValueError(f"proposal must be one of {', '.join(map(repr, PROPOSALS))}, got {self.proposal!r}")


SCENARIO_ADAPTIVE = Adaptive(kde_share=0.7, p_share=0.15, edge_coordinates="all")
"""The adaptive options for a built-in scenario (its parameters are all >= 0): every kernel component in edge
coordinates (importance.EdgeCoordinates: log-like near 0, linear far out), and 0.15 of the mixture to p. On the
cut-in under the synthetic world the failure set has a second, thin part (cut-ins at gaps under 2 m at small closing
speeds, about 5-10 % of P) that the critical runs barely shape; the true relative error over the reported one was a
median 1.87 with x-unit kernels and 0.05 to p, 1.36 with 0.15 to p, 1.16 with these (docs/benchmarks/missed_mass.txt,
scripts/investigations/missed_mass.py)."""
