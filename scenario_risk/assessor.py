"""The Assessor: drives a batched simulator over draws of an exposure density and estimates P(collision).

    assessor = Assessor()                       # the cut-in env with the FSM, batched through envs.rollout
    est = assessor.estimate(density, seed=0)    # method="auto": to a 95 % half-width of 5 % of P
    est.probability, est.std_error, est.ci

Methods (the math is in `scenario_risk.sampling`):

- "auto" (default): a first crude-MC stage of N_MC runs sizes the answer. Where the crude runs that the precision
  target needs (planned from a one-sided 90 % lower bound of P) fit in the Assessor's crude_limit (20 million for
  the built-in fused rollout, which runs about a million a second; 0 for a user's simulator or policy, taken to be
  expensive), a fresh crude MC of that size gives the estimate and its exact Clopper-Pearson interval. Otherwise
  the adaptive importance sampling below to a 95 % half-width of rel_error * P: a pilot of 2000 runs from the
  final importance density plans the size of a fresh final stage from the same density, which alone makes the
  estimate (its size is fixed before its draws, as in the crude answer; it grows only where it misses the
  target), or max_simulations is reached (target_met says which).
- "adaptive": the same budget N_MC + N_IS, spent in cross-entropy-style stages. After the crude MC, each stage
  fits a KDE on the N_C most critical runs found so far and draws a small batch from the defensive mixture
  q = a_k KDE + a_w KDE(wider bandwidth) + a_p p  (the p share bounds every weight by 1 / a_p, the wide KDE reaches
  a little beyond the critical runs; with Adaptive(wide_kernel="student") it has Student-t kernels). Once N_C
  collisions are known, the importance density is fitted on N_C collisions drawn with probability proportional to
  their weight p / q_mix (q_mix: the deterministic mixture of all densities drawn from so far), which approximates
  p restricted to the failure set; in that final density a share a_t of the KDE goes to product Cauchy kernels on
  the same centres, whose tails fall as a power along every axis, so that p / q stays bounded where p restricted
  to the failure set has power-law tails that a Gaussian KDE cuts off. The rest of the budget is one final
  importance-sampling stage; only that stage enters the estimate (an unbiased one, as its q is fixed before its
  draws). Diagnostics (collisions, Pareto k-hat of the weighted outcomes) decide whether the interval is marked
  reliable.
- "paper": the study's procedure (docs/estimation.md): crude MC from p truncated to the valid set, the N_C most
  critical runs (collisions by impact speed, then smallest min TTC), a KDE on them as importance density q, one
  importance-sampling stage of N_IS runs, corrected for the two truncations.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd
from scipy import special

from scenario_risk import sampling
from scenario_risk.empirical import Empirical, disagreement
from scenario_risk.sampling import Density, Estimate, Mixture

METHODS = ("auto", "adaptive", "paper")
OUTCOMES = ("collision", "min_ttc", "impact_speed")

# k-hat above this: the weights' tail is too heavy for the normal interval (Vehtari et al. 2024).
KHAT_LIMIT = 0.7
# Fewer collisions than this in the IS stage: the standard error itself is too noisy to trust.
MIN_COLLISIONS = 20
# Out of adaptation stages with at least this many collisions: fit the final density on the collisions alone.
MIN_CRITICAL_COLLISIONS = 20
# Fewer collisions than this among the runs that shaped the importance density: it extrapolates from near misses.
MIN_SHAPING_COLLISIONS = 5
# method="auto": the precision it aims for when none is given (95 % half-width / P), and its default cap on runs.
AUTO_REL_ERROR = 0.05
# With a precision target, a pilot of this many runs (or n_is / 5) from the final importance density sizes a fresh
# final stage, planned with PLAN_MARGIN on the pilot's variance; the final stage grows only if it misses the target.
FIRST_FINAL_RUNS = 2_000
PLAN_MARGIN = 1.2
DEFAULT_MAX_SIMULATIONS = 10_000_000
# Crude Monte Carlo runs method="auto" may spend when the default simulator (the fused FSM rollout, about a
# million runs a second) is used; a user's simulator or policy is taken to be expensive (0) unless told otherwise.
FAST_CRUDE_LIMIT = 20_000_000
# method="auto": where the crude plan from the first stage exceeds crude_limit, the first stage grows by this factor
# while it stays within this share of crude_limit (a plan from few collisions is far too pessimistic).
PILOT_GROWTH = 10
PILOT_SHARE = 0.05


class RiskWarning(UserWarning):
    """An estimate whose interval should not be trusted as it is (no collision, heavy-tailed weights)."""


# ---------------------------------------------------------------------------------------------------------------
# Configuration


def _check_count(name: str, value: Any) -> None:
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
            _check_count(name, getattr(self, name))
        if self.n_critical < 2:
            raise ValueError(f"n_critical must be at least 2 (a KDE needs two points), got {self.n_critical}")
        if self.n_critical > self.n_mc:
            raise ValueError(f"n_critical ({self.n_critical}) must not exceed n_mc ({self.n_mc})")


@dataclass(frozen=True)
class Adaptive:
    """Options of the adaptive (staged, defensive) importance sampling."""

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
    edge_coordinates: str = "none"  # built-in scenarios: kernels in sampling.EdgeCoordinates (log-like near 0,
    # linear far out): "tails" (the Student kernels), "all" (every kernel component), "none"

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


SCENARIO_ADAPTIVE = Adaptive(kde_share=0.7, p_share=0.15, edge_coordinates="all")
"""The adaptive options for a built-in scenario (its parameters are all >= 0): every kernel component in edge
coordinates (sampling.EdgeCoordinates: log-like near 0, linear far out), and 0.15 of the mixture to p. On the cut-in under the synthetic world
the failure set has a second, thin part (cut-ins at gaps under 2 m at small closing speeds, about 5-10 % of P)
that the critical runs barely shape; the true relative error over the reported one was a median 1.87 with x-unit
kernels and 0.05 to p, 1.36 with 0.15 to p, 1.16 with these (docs/benchmarks/missed_mass.txt,
scripts/investigations/missed_mass.py)."""


# ---------------------------------------------------------------------------------------------------------------
# Result


@dataclass(frozen=True, eq=False)
class RiskEstimate:
    """P(collision) per scenario under the exposure density, with its uncertainty and diagnostics.

    probability: the estimate; std_error and ci (95 %): the simulation's uncertainty only (the density is taken as
    given). estimator: "crude MC" (ci is the exact Clopper-Pearson interval) or "importance sampling" (ci is the
    normal interval of the final stage). ess (effective number of collisions in the final stage), pareto_k (k-hat
    of the weighted outcomes; > 0.7: heavy-tailed), reliable (False: the interval is not vouched for; warnings say
    why), n_mc / n_is (crude-MC and importance-sampling runs, all stages), n_final (runs of the stage that gives
    the estimate), n_simulations (every run), collisions_mc / collisions_is, crude (the first crude-MC stage's
    estimate), rel_error (the precision aimed for, or None) and target_met, bootstrap (P under B refits of the
    density: the data uncertainty, or None), runs (every simulated run: stage, parameters, outcomes,
    log-densities, weight), importance_density (the density the final IS stage drew from; None for crude MC),
    scenario and driver (the built-in ones simulated; None for a user's simulator, driver None for a policy),
    empirical (`Empirical`: the data points the density was fitted on simulated themselves, "k of n collide" with
    its exact interval; None unless asked for with estimate(..., empirical=True)).
    """

    probability: float
    std_error: float
    ci: tuple[float, float]
    method: str
    n_mc: int
    n_critical: int
    n_is: int
    n_simulations: int
    tries_mc: int
    tries_is: int
    collisions_mc: int
    collisions_is: int
    ess: float
    pareto_k: float
    reliable: bool
    crude: Estimate
    seed: int | None
    warnings: tuple[str, ...] = ()
    stages: tuple[dict, ...] = ()
    bootstrap: np.ndarray | None = None
    runs: pd.DataFrame = field(default_factory=pd.DataFrame, repr=False)
    importance_density: Density | None = field(default=None, repr=False)
    estimator: str = "importance sampling"
    n_final: int = 0
    rel_error: float | None = None
    target_met: bool | None = None
    collisions_final: int = 0
    scenario: str | None = None
    driver: str | None = None
    empirical: Empirical | None = None

    @property
    def ci_low(self) -> float:
        return self.ci[0]

    @property
    def ci_high(self) -> float:
        return self.ci[1]

    @property
    def rel_half_width(self) -> float:
        """Half the simulation interval's width over the estimate (inf for an estimate of 0)."""
        return (self.ci[1] - self.ci[0]) / (2 * self.probability) if self.probability > 0 else math.inf

    @property
    def bootstrap_std(self) -> float | None:
        """Spread of P over the density refits (data uncertainty), or None without bootstrap."""
        if self.bootstrap is None or len(self.bootstrap) < 2:
            return None
        return float(np.std(self.bootstrap, ddof=1))

    @property
    def total_std_error(self) -> float | None:
        """Simulation and data uncertainty together, sqrt(std_error^2 + bootstrap_std^2); None without bootstrap."""
        b = self.bootstrap_std
        return None if b is None else math.hypot(self.std_error, b)

    @property
    def total_ci(self) -> tuple[float, float] | None:
        """95 % interval holding the simulation and the data uncertainty (normal, clipped at 0); None without
        bootstrap. It does not hold the choice of density estimator: a KDE and a flow fitted on the same data can
        disagree by more than either's interval."""
        t = self.total_std_error
        return None if t is None else sampling.normal_interval(self.probability, t)

    def to_dict(self) -> dict:
        """JSON-ready summary (no runs)."""
        d = {
            "probability": self.probability,
            "std_error": self.std_error,
            "ci_low": self.ci[0],
            "ci_high": self.ci[1],
            "estimator": self.estimator,
            "method": self.method,
            "scenario": self.scenario,
            "driver": self.driver,
            "per": f"scenario (one {self.scenario or 'scenario'} drawn from the exposure density)",
            "rel_half_width": None if math.isinf(self.rel_half_width) else self.rel_half_width,
            "rel_error_target": self.rel_error,
            "target_met": self.target_met,
            "n_mc": self.n_mc,
            "n_critical": self.n_critical,
            "n_is": self.n_is,
            "n_final": self.n_final,
            "n_simulations": self.n_simulations,
            "tries_mc": self.tries_mc,
            "tries_is": self.tries_is,
            "collisions_mc": self.collisions_mc,
            "collisions_is": self.collisions_is,
            "collisions_final": self.collisions_final,
            "ess": self.ess,
            "pareto_k": None if math.isnan(self.pareto_k) else self.pareto_k,
            "reliable": self.reliable,
            "crude_mc": {"probability": self.crude.probability, "std_error": self.crude.std_error,
                         "ci_low": self.crude.ci[0], "ci_high": self.crude.ci[1]},
            "seed": self.seed,
            "warnings": list(self.warnings),
            "stages": [dict(s) for s in self.stages],
        }
        if self.bootstrap is not None:
            b = np.asarray(self.bootstrap, dtype=float)
            d["bootstrap"] = {"n": int(b.size), "std": self.bootstrap_std, "values": b.tolist(),
                              "q025": float(np.quantile(b, 0.025)) if b.size else None,
                              "q975": float(np.quantile(b, 0.975)) if b.size else None}
            tci = self.total_ci
            d["total_std_error"] = self.total_std_error
            d["total_ci_low"], d["total_ci_high"] = (None, None) if tci is None else tci
        if self.empirical is not None:
            d["empirical"] = self.empirical.to_dict()
        return d

    @property
    def widest_ci(self) -> tuple[float, float]:
        """The widest interval the answer gives: the combined one with bootstrap refits, else the simulation's."""
        return self.total_ci or self.ci

    def summary(self, per: str = "scenario") -> str:
        """A few readable lines: the answer, what its interval is, and whether it is vouched for.

        per: what one draw of the exposure density is, e.g. "cut-in" (P is a probability per such event)."""
        lo, hi = self.ci
        if self.estimator == "crude MC":
            how = (f"crude Monte Carlo: {self.collisions_final} collisions in {self.n_final} runs drawn from the "
                   f"density (after a first stage of {self.crude.n} runs that sized it); Clopper-Pearson "
                   "interval (nominal: the run count, set by the first stage, grows if it misses the target)")
        else:
            how = (f"importance sampling: {self.collisions_is} collisions in the final {self.n_final} of "
                   f"{self.n_is} IS runs, after {self.collisions_mc} in {self.n_mc} crude-MC runs; normal interval")
        lines = [
            f"P(collision) per {per} = {self.probability:.4g}",
            f"  simulation: std. error {self.std_error:.2g}, 95 % interval [{lo:.3g}, {hi:.3g}] "
            f"(+-{100 * self.rel_half_width:.1f} %), {self.method} method",
            f"  {how}; {self.n_simulations} simulations in all",
        ]
        if self.estimator != "crude MC":
            lines.append(f"  weights: effective number of collisions {self.ess:.1f} (Kish), Pareto k-hat "
                         f"{self.pareto_k:.2f}")
        if self.bootstrap_std is not None:
            tlo, thi = self.total_ci
            lines.append(f"  data (density) uncertainty: std. error {self.bootstrap_std:.2g} over "
                         f"{len(self.bootstrap)} bootstrap refits of the density")
            lines.append(f"  combined (simulation + data) 95 % interval [{tlo:.3g}, {thi:.3g}]")
        if self.empirical is not None:
            lines.append(f"  {self.empirical.line()} ({self.empirical.n} more simulations)")
        if self.reliable:
            lines.append("  the simulation interval is reliable: it covers the P of the given density in about 95 % "
                         "of runs")
        else:
            lines.append("  the simulation interval is NOT vouched for (see the warnings)")
        if self.rel_error is not None and self.target_met is False:
            lines.append(f"  precision target +-{100 * self.rel_error:g} % not reached: the cap on simulations "
                         "stopped the run first")
        lines += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------------------
# Simulators


def _frame(out: Any, n: int) -> pd.DataFrame:
    df = pd.DataFrame({k: np.asarray(out[k]) for k in OUTCOMES if k in out})
    missing = [k for k in ("collision", "min_ttc") if k not in df]
    if missing or len(df) != n:
        raise ValueError(f"a simulator must return {n} rows with collision and min_ttc, got {list(df)} x {len(df)}")
    df["collision"] = df["collision"].astype(bool)
    df["min_ttc"] = df["min_ttc"].astype(float)
    df["impact_speed"] = df["impact_speed"].astype(float) if "impact_speed" in df else 0.0
    return df[list(OUTCOMES)]


@dataclass(frozen=True)
class BuiltInRollout:
    """The fused compiled rollout of a built-in driver in a scenario (envs.rollout); picklable for Dask."""

    scenario: str = "cut-in"
    driver: str = "fsm"

    def __call__(self, X: np.ndarray) -> dict:
        import envs

        return envs.rollout(X, scenario=self.scenario, controller=self.driver)


@dataclass(frozen=True)
class PolicyRollout:
    """A batched policy (reset(n), act(obs) -> (n, 1)) stepped through the scenario's native vector env."""

    policy: Any
    scenario: str = "cut-in"

    def __call__(self, X: np.ndarray) -> dict:
        if self.scenario == "cut-in":
            return vector_env_rollout(X, self.policy)
        import envs

        return envs.rollout(X, scenario=self.scenario, controller=self.policy)


@dataclass(frozen=True)
class ScenarioValid:
    """Membership of a scenario's valid set (envs.scenarios), X (n, d) -> (n,) bool."""

    scenario: str = "cut-in"

    def __call__(self, X: np.ndarray) -> np.ndarray:
        from envs.scenarios import get_scenario

        return get_scenario(self.scenario).is_valid(X)


def _all_valid(X: np.ndarray) -> np.ndarray:
    return np.ones(np.shape(X)[0], dtype=bool)


def vector_env_rollout(X: np.ndarray, policy: Any) -> dict:
    """Outcomes of the cut-in runs X (n, 4) with a batched policy (reset(n), act(obs) -> (n, 1)) in the vector env."""
    from envs.vector import run_policy

    return run_policy(X, policy)


def _progress(total: int, desc: str, enabled: bool, unit: str = "run"):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit=unit, leave=False, dynamic_ncols=True,
                disable=None)  # None: only on a terminal


def _check_rel_error(rel_error: Any) -> float | None:
    if rel_error is None:
        return None
    if isinstance(rel_error, bool) or not isinstance(rel_error, (int, float, np.floating)) or not (
        math.isfinite(rel_error) and 0 < rel_error < 1
    ):
        raise ValueError(f"rel_error must be a number between 0 and 1 (exclusive), got {rel_error!r}")
    return float(rel_error)


def crude_runs_needed(hits: int, n: int, rel_error: float, plan_level: float | None = 0.8) -> int:
    """Crude-MC runs whose 95 % half-width is rel_error * P, planned from hits in n earlier runs.

    plan_level: plan with the lower end of that two-sided exact interval (0.8: a one-sided 90 % lower bound of P),
    so that the planned sample reaches the target in most runs; None: with the point estimate (plus 5 %).
    A huge number when there is no hit (P unknown, possibly tiny).
    """
    if hits <= 0:
        return 2**62
    p = sampling.clopper_pearson(hits, n, plan_level)[0] if plan_level is not None else hits / n / 1.05
    return int(math.ceil(sampling.Z95**2 * (1 - p) / (rel_error**2 * p)))


def _planned_final_runs(pilot: Estimate, n_pilot: int, rel_error: float, n_budget: int, left: int) -> int:
    """Size of a fresh final importance-sampling stage from a pilot of n_pilot runs from the same density: the
    runs whose 95 % half-width is rel_error * P at the pilot's relative variance, plus PLAN_MARGIN; the stage
    budget n_budget where the pilot has too few collisions to plan from. Never above the runs left, at least 1."""
    if pilot.n_hits < MIN_COLLISIONS:
        n = n_budget
    else:
        half = (pilot.ci[1] - pilot.ci[0]) / 2
        n = int(math.ceil(n_pilot * (half / (rel_error * pilot.probability)) ** 2 * PLAN_MARGIN))
    return max(min(n, left), 1)


def _more_runs_needed(est: Estimate, n: int, rel_error: float | None, left: int) -> int:
    """Further final-stage runs for the half-width to reach rel_error * P (0: done, or no plan, or no runs left)."""
    if rel_error is None or est.n_hits == 0 or left <= 0:
        return 0
    half = (est.ci[1] - est.ci[0]) / 2
    if half <= rel_error * est.probability:
        return 0
    need = int(math.ceil(n * ((half / (rel_error * est.probability)) ** 2 * 1.1 - 1)))
    return max(min(need, left), 1)


# ---------------------------------------------------------------------------------------------------------------
# The Assessor


def default_importance_density(X: np.ndarray, bandwidth_factor: float = 1.0, bandwidth: float | None = None) -> Density:
    """A KDE on the critical runs X (n, d): its own leave-one-out bandwidth (or the given one) times the factor."""
    from scenario_risk.density import KDE

    return KDE(bandwidth=bandwidth, bandwidth_factor=bandwidth_factor).fit(X)


class Assessor:
    """Estimates P(collision) of a system under test by simulation over an exposure density.

    The system under test is one of: a built-in `driver` ("fsm" (default), "rss", "cc_human", "reg157") in a
    built-in `scenario` ("cut-in" (default), "cut-out", "lead-braking"), simulated by the fused `envs.rollout`;
    a `policy`, a batched policy (reset(n), act(obs) -> (n, 1)) stepped through that scenario's native vector env;
    or a `simulator`: X (n, d) -> DataFrame (or dict) with collision (bool), min_ttc [s] and optionally
    impact_speed [m/s], which defines its own scenario. valid: X -> (n,) bool, the parameter set both densities
    are truncated to (default: the scenario's valid set, envs.scenarios; all valid for a user simulator).
    importance_density: (X, bandwidth_factor=1.0) -> density fitted on the critical runs (default: the KDE).
    batch_size: runs per simulator call. progress: progress bars on stderr (simulation, density evaluation,
    bootstrap; only on a terminal). crude_limit: the most crude Monte Carlo runs method="auto" may spend on the
    answer (default: 2e7 for a built-in driver's fused rollout, 1e5 to 1e6 runs a second; 0 for a user's
    simulator or policy, which is taken to be expensive: give a number for a fast one).

    >>> import numpy as np, pandas as pd
    >>> class Normal:
    ...     def log_prob(self, X): return -0.5 * (X**2).sum(1) - X.shape[1] * 0.9189385332046727
    ...     def sample(self, n, rng): return np.random.default_rng(rng).standard_normal((n, 2))
    >>> sim = lambda X: pd.DataFrame({"collision": X[:, 0] > 1.0, "min_ttc": np.maximum(1.0 - X[:, 0], 0)})
    >>> est = Assessor(simulator=sim).estimate(Normal(), n_mc=1000, n_critical=50, n_is=1000, seed=1)
    >>> abs(est.probability - 0.1587) < 4 * est.std_error
    True
    """

    def __init__(
        self,
        simulator: Callable[[np.ndarray], Any] | None = None,
        valid: Callable[[np.ndarray], np.ndarray] | None = None,
        *,
        scenario: str = "cut-in",
        driver: str | None = None,
        policy: Any = None,
        importance_density: Callable[..., Density] | None = None,
        param_names: Sequence[str] | None = None,
        batch_size: int = 50_000,
        progress: bool = False,
        crude_limit: int | None = None,
    ):
        from envs.drivers import driver_id
        from envs.scenarios import get_scenario

        given = [name for name, v in (("simulator", simulator), ("driver", driver), ("policy", policy)) if v is not None]
        if len(given) > 1:
            raise ValueError(f"give one system under test, not both {' and '.join(given)}")
        _check_count("batch_size", batch_size)
        built_in = simulator is None
        if built_in:
            spec = get_scenario(scenario)  # ValueError naming the known scenarios
            self.scenario = spec.name
        elif scenario != "cut-in":
            raise ValueError("scenario= names a built-in scenario; a user simulator defines its own (drop scenario=)")
        else:
            self.scenario = None
        if driver is not None:
            driver_id(driver)  # ValueError naming the known drivers
        if crude_limit is None:
            crude_limit = FAST_CRUDE_LIMIT if built_in and policy is None else 0
        if isinstance(crude_limit, bool) or not isinstance(crude_limit, (int, np.integer)) or crude_limit < 0:
            raise ValueError(f"crude_limit must be a whole number >= 0, got {crude_limit!r}")
        self.crude_limit = int(crude_limit)
        self.driver = None if not built_in or policy is not None else (driver or "fsm")
        if policy is not None:
            self._simulator = PolicyRollout(policy, self.scenario)
        elif built_in:
            self._simulator = BuiltInRollout(self.scenario, self.driver)
        else:
            self._simulator = simulator
        if valid is None:
            valid = ScenarioValid(self.scenario) if built_in else _all_valid
        self.valid = valid
        if param_names is None and built_in:
            param_names = spec.param_names
        self.param_names = tuple(param_names) if param_names is not None else None
        self.importance_density = importance_density or default_importance_density
        self.batch_size = int(batch_size)
        self.progress = progress

    @property
    def default_options(self) -> Adaptive:
        """The adaptive options `estimate` uses unless given: SCENARIO_ADAPTIVE for a built-in scenario (driver or
        policy), Adaptive() for a user's simulator."""
        return SCENARIO_ADAPTIVE if self.scenario is not None else Adaptive()

    # -- simulation ---------------------------------------------------------------------------------------------

    def simulate(self, X: np.ndarray, _bar=None) -> pd.DataFrame:
        """Outcomes of the runs X (n, d): DataFrame with collision, min_ttc [s], impact_speed [m/s]."""
        X = np.asarray(X, dtype=float)
        if X.ndim != 2:
            raise ValueError(f"parameters must have shape (n, d), got {X.shape}")
        parts = []
        for start in range(0, X.shape[0], self.batch_size):
            chunk = X[start : start + self.batch_size]
            parts.append(_frame(self._simulator(chunk), chunk.shape[0]))
            if _bar is not None:
                _bar.update(chunk.shape[0])
        if not parts:
            return _frame({k: np.zeros(0) for k in OUTCOMES}, 0)
        return pd.concat(parts, ignore_index=True)

    def _draw_and_simulate(self, density: Density, n: int, rng: np.random.Generator, desc: str):
        X, tries = sampling.sample_valid(density, n, rng, self.valid)
        bar = _progress(n, desc, self.progress)
        try:
            out = self.simulate(X, bar)
        finally:
            if bar is not None:
                bar.close()
        return X, tries, out

    # -- estimation ---------------------------------------------------------------------------------------------

    def estimate(
        self,
        density: Density,
        method: str = "auto",
        n_mc: int = 10_000,
        n_critical: int = 200,
        n_is: int = 10_000,
        seed: int | np.random.Generator | None = 0,
        *,
        options: Adaptive | None = None,
        rel_error: float | None = None,
        max_simulations: int | None = None,
        n_bootstrap: int = 0,
        data: np.ndarray | None = None,
        refit: Callable[[np.ndarray], Density] | None = None,
        empirical: bool = False,
    ) -> RiskEstimate:
        """P(collision) for x ~ density truncated to the valid set.

        method: "auto" (default): a crude-MC stage of n_mc runs; then, where the crude runs that the precision
        target needs fit in the Assessor's crude_limit, a fresh crude MC of that size (Clopper-Pearson interval);
        otherwise the adaptive importance sampling. "adaptive" and "paper": see the module docstring.
        n_mc, n_critical, n_is: the budget (`ImportanceSampling`). options: `Adaptive` (default: SCENARIO_ADAPTIVE
        for a built-in scenario, Adaptive() for a user's simulator). seed: int or Generator; the same seed gives the
        same estimate. rel_error: a pilot from the final density sizes a fresh final stage whose 95 %
        half-width is rel_error * P, grown until it is at most that (default for "auto": 0.05; None for the
        others: the fixed budget);
        max_simulations: cap on all runs (default 1e7); target_met says whether the target was reached.
        n_bootstrap, data, refit: data uncertainty: refit(resample of data) B times and re-weight the same final
        runs with each refitted density (data: the (m, d) sample the density was fitted on).
        empirical: also simulate the m data points themselves (m more runs, not in n_simulations): est.empirical,
        "k of m collide" with its exact interval, and a warning where it and the widest interval do not overlap.
        """
        if empirical and data is None:
            raise ValueError("empirical=True needs the data the density was fitted on (data=)")
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
        budget = ImportanceSampling(n_mc, n_critical, n_is)
        options = options or self.default_options
        target = _check_rel_error(rel_error)
        if method == "auto" and target is None:
            target = AUTO_REL_ERROR
        cap = DEFAULT_MAX_SIMULATIONS if max_simulations is None else max_simulations
        _check_count("max_simulations", cap)
        if cap < budget.n_mc:
            raise ValueError(f"max_simulations ({cap}) is below the crude Monte Carlo stage (n_mc = {budget.n_mc})")
        if method != "auto" and cap < budget.n_mc + budget.n_is:
            raise ValueError(f"max_simulations ({cap}) is below the budget n_mc + n_is = {budget.n_mc + budget.n_is}")
        if n_bootstrap < 0 or (n_bootstrap > 0 and (data is None or refit is None)):
            raise ValueError("n_bootstrap > 0 needs the data and a refit function")
        seed_value = seed if isinstance(seed, (int, np.integer)) else None
        rng = sampling.as_rng(seed)

        # 1. crude Monte Carlo from p truncated to the valid set
        X_mc, tries_mc, out_mc = self._draw_and_simulate(density, budget.n_mc, rng, "crude MC")
        if method == "auto":
            # a plan from few pilot collisions is pessimistic (its lower bound of P lies far below P): where it
            # exceeds the crude limit, a pilot PILOT_GROWTH times larger decides, while it stays within PILOT_SHARE
            # of the limit (and the cap); the larger pilot is the first stage of either answer
            while True:
                n_plan = crude_runs_needed(int(out_mc["collision"].sum()), len(out_mc), target)
                n_more = (PILOT_GROWTH - 1) * len(out_mc)
                if (n_plan <= min(self.crude_limit, cap - len(out_mc))
                        or len(out_mc) + n_more > min(PILOT_SHARE * self.crude_limit, cap)):
                    break
                X_more, tries_more, out_more = self._draw_and_simulate(density, n_more, rng, "crude MC (pilot)")
                X_mc, tries_mc = np.concatenate([X_mc, X_more]), tries_mc + tries_more
                out_mc = pd.concat([out_mc, out_more], ignore_index=True)
            budget = replace(budget, n_mc=len(out_mc))
        crude = sampling.mc_estimate(out_mc["collision"].to_numpy())
        stages: list[dict] = [{"stage": "mc", "runs": budget.n_mc, "tries": tries_mc, "collisions": crude.n_hits}]
        if method == "auto":
            if n_plan <= min(self.crude_limit, cap - budget.n_mc):
                answer = self._crude_answer(density, budget, n_plan, target, cap, rng, X_mc, tries_mc, out_mc,
                                            crude, stages, seed_value, n_bootstrap, data, refit)
                return self._with_empirical(answer, data) if empirical else answer

        log_p_mc = self._log_prob(density, X_mc, "density at the crude-MC runs")
        log_zp = math.log(budget.n_mc / tries_mc)
        rel_var_zp = (1 - budget.n_mc / tries_mc) / budget.n_mc
        runs = [_runs_frame("mc", X_mc, out_mc, log_p_mc, log_p_mc, np.zeros(budget.n_mc))]

        if method == "paper":
            order = sampling.criticality_order(out_mc["collision"], out_mc["min_ttc"], out_mc["impact_speed"])
            critical = X_mc[order[: budget.n_critical]]
            runs[0]["critical"] = np.isin(np.arange(budget.n_mc), order[: budget.n_critical])
            q = self.importance_density(critical)
            n_final = budget.n_is
            stages[-1]["critical_collisions"] = int(out_mc["collision"].to_numpy()[order[: budget.n_critical]].sum())
        else:
            q, n_final = self._adapt(density, budget, options, rng, X_mc, out_mc, log_p_mc, log_zp, runs, stages)
        shaping = stages[-1]["critical_collisions"]

        # final importance-sampling stage; more draws from the same q until the precision target holds
        parts, tries_is, n_used = [], 0, sum(len(r) for r in runs)
        n_next = n_final
        if target is not None:
            # with a precision target, a pilot from q sizes the final sample, which is drawn afresh: its size is
            # fixed before its draws, as in the crude answer (a final stage that also held the runs that sized it
            # would stop early where those runs happen to understate the variance, and cover less)
            n_pilot = min(n_final, max(FIRST_FINAL_RUNS, budget.n_is // 5))
            X, tries, out = self._draw_and_simulate(q, n_pilot, rng, "importance sampling (pilot)")
            lp, lq = self._log_prob(density, X, "exposure density"), self._log_prob(q, X, "importance density")
            log_c = math.log(n_pilot / tries) - log_zp
            pilot = sampling.is_estimate(out["collision"].to_numpy(), lp, lq, log_c)
            runs.append(_runs_frame("pilot", X, out, lp, lq, sampling.log_weights(lp, lq, log_c)))
            stages.append({"stage": "pilot", "runs": n_pilot, "tries": tries, "collisions": pilot.n_hits})
            n_used += n_pilot
            n_next = _planned_final_runs(pilot, n_pilot, target, n_final, cap - n_used)
        for _ in range(12):
            X, tries, out = self._draw_and_simulate(q, n_next, rng, "importance sampling")
            parts.append((X, out, self._log_prob(density, X, "exposure density"), self._log_prob(q, X, "importance density")))
            tries_is += tries
            n_used += n_next
            X_is = np.concatenate([a[0] for a in parts])
            out_is = pd.concat([a[1] for a in parts], ignore_index=True)
            log_p = np.concatenate([a[2] for a in parts])
            log_q = np.concatenate([a[3] for a in parts])
            n_is_final = len(X_is)
            log_zq = math.log(n_is_final / tries_is)
            rel_var_c = rel_var_zp + (1 - n_is_final / tries_is) / n_is_final
            collided = out_is["collision"].to_numpy()
            est = sampling.is_estimate(collided, log_p, log_q, log_zq - log_zp, rel_var_c)
            n_next = _more_runs_needed(est, n_is_final, target, cap - n_used)
            if n_next == 0:
                break
        log_w = sampling.log_weights(log_p, log_q, log_zq - log_zp)
        final_frame = _runs_frame("is", X_is, out_is, log_p, log_q, log_w)
        runs.append(final_frame)
        stages.append({"stage": "is", "runs": n_is_final, "tries": tries_is, "collisions": est.n_hits})

        v = np.where(collided, np.exp(log_w), 0.0)
        khat = sampling.pareto_khat(v)
        messages: list[str] = []
        probability, se, ci = est.probability, est.std_error, est.ci
        if est.n_hits == 0 or not est.probability > 0:
            # No collision in the IS stage, or only collisions whose weights p/q underflow to 0 in float64 (far in
            # the exposure density's tail): 0, with the crude MC's exact upper bound (the IS stage gives none: its
            # density may simply miss the failure set; a zero-weight collision says nothing of its size).
            probability, se = 0.0, 0.0
            ci = (0.0, sampling.clopper_pearson(crude.n_hits, crude.n, 0.95)[1] if crude.n_hits
                  else sampling.zero_hits_upper(crude.n))
            seen = ("no collision observed in the importance-sampling stage" if est.n_hits == 0 else
                    f"the {est.n_hits} collisions of the importance-sampling stage all have importance weight 0 "
                    "(density ratio below float precision)")
            messages.append(f"{seen}: estimate 0, 95 % upper bound {ci[1]:.3g} from the crude MC")
        elif not (khat <= KHAT_LIMIT):  # NaN (too few collisions to fit) counts as a failure
            messages.append(f"heavy-tailed importance weights (Pareto k-hat {khat:.2f} > {KHAT_LIMIT}): "
                            "the interval cannot be trusted")
        if est.n_hits and shaping < MIN_SHAPING_COLLISIONS:
            messages.append(f"the importance density was shaped by near misses ({shaping} collisions among the "
                            f"{budget.n_critical} critical runs): it may miss part of the failure set, and the "
                            "interval be too narrow")
        if 0 < est.n_hits < MIN_COLLISIONS:
            messages.append(f"only {est.n_hits} collisions in the importance-sampling stage: the standard error "
                            "is itself uncertain")
        reliable = not messages
        target_met = None if target is None else bool(est.n_hits and (ci[1] - ci[0]) / 2 <= target * probability)

        boot = None
        if n_bootstrap:
            boot = self._bootstrap(data, refit, n_bootstrap, rng, X_is[collided], log_q[collided], log_zq,
                                   n_is_final)

        for m in messages:
            warnings.warn(m, RiskWarning, stacklevel=2)
        runs_df = pd.concat(runs, ignore_index=True)
        runs_df["critical"] = runs_df["critical"].fillna(False).astype(bool)
        runs_df["final"] = runs_df["stage"] == "is"
        n_is_all = int((runs_df["stage"] != "mc").sum())
        answer = RiskEstimate(
            probability=float(probability), std_error=float(se), ci=(float(ci[0]), float(ci[1])), method=method,
            n_mc=budget.n_mc, n_critical=budget.n_critical, n_is=n_is_all, n_simulations=len(runs_df),
            tries_mc=tries_mc, tries_is=tries_is, collisions_mc=crude.n_hits, collisions_is=est.n_hits,
            ess=est.ess, pareto_k=khat, reliable=reliable, crude=crude, seed=seed_value,
            warnings=tuple(messages), stages=tuple(stages), bootstrap=boot, runs=self._name_columns(runs_df),
            importance_density=q, estimator="importance sampling", n_final=n_is_final, rel_error=target,
            target_met=target_met, collisions_final=est.n_hits, scenario=self.scenario, driver=self.driver,
        )
        return self._with_empirical(answer, data) if empirical else answer

    def _with_empirical(self, est: RiskEstimate, data: np.ndarray) -> RiskEstimate:
        """est with the data points simulated themselves (those in the valid set), and a warning where that
        interval and the answer's widest do not overlap."""
        data = np.asarray(data, dtype=float)
        inside = np.asarray(self.valid(data), dtype=bool)
        emp = Empirical.from_outcomes(self.simulate(data[inside])["collision"].to_numpy(), int((~inside).sum()))
        message = disagreement(est.widest_ci, emp, "the density-based answer's widest")
        if message is not None:
            warnings.warn(message, RiskWarning, stacklevel=3)
        return replace(est, empirical=emp, warnings=est.warnings + ((message,) if message else ()))

    def _crude_answer(self, density, budget, n_plan, target, cap, rng, X_mc, tries_mc, out_mc, crude, stages,
                      seed_value, n_bootstrap, data, refit) -> RiskEstimate:
        """method="auto" where crude MC affords the target: a fresh crude MC of n_plan runs (its size fixed by the
        first stage), extended if it still misses the target (up to 11 times). The Clopper-Pearson interval would be
        exact for a fixed size; after a data-dependent extension it is nominal: its coverage is measured
        (scripts/validate/strict_coverage.py: 94.5-96 % strictly on the cut-in's 4 exposures x 200 seeds)."""
        parts, tries, n_used, n_next = [], 0, budget.n_mc, n_plan
        for _ in range(12):
            X, t, out = self._draw_and_simulate(density, n_next, rng, "crude MC (answer)")
            parts.append((X, out))
            tries += t
            n_used += n_next
            k = int(sum(int(o["collision"].sum()) for _, o in parts))
            n = sum(len(x) for x, _ in parts)
            n_next = min(crude_runs_needed(k, n, target, plan_level=None) - n, cap - n_used) if k else min(n, cap - n_used)
            lo, hi = sampling.clopper_pearson(k, n) if k else (0.0, sampling.zero_hits_upper(n))
            if (k and (hi - lo) / 2 <= target * k / n) or n_next <= 0:
                break
            n_next = min(max(n_next, 1000), cap - n_used)  # no extension smaller than 1000 runs, none past the cap
        X = np.concatenate([x for x, _ in parts])
        out = pd.concat([o for _, o in parts], ignore_index=True)
        collided = out["collision"].to_numpy()
        p = k / n
        se = math.sqrt(p * (1 - p) / n)
        messages = []
        if k == 0:
            messages.append(f"no collision in {n} crude Monte Carlo runs: estimate 0, exact 95 % upper bound {hi:.3g}")
        target_met = bool(k and (hi - lo) / 2 <= target * p)
        stages.append({"stage": "mc", "runs": n, "tries": tries, "collisions": k, "final": True})
        boot = None
        if n_bootstrap:
            Xc = X[collided]
            boot = self._bootstrap(data, refit, n_bootstrap, rng, Xc, self._log_prob(density, Xc, "exposure density"),
                                   math.log(n / tries), n)
        for m in messages:
            warnings.warn(m, RiskWarning, stacklevel=3)
        nan = np.full(len(X), np.nan)
        pilot = _runs_frame("mc", X_mc, out_mc, np.full(len(X_mc), np.nan), np.full(len(X_mc), np.nan),
                            np.zeros(len(X_mc)))
        final = _runs_frame("mc", X, out, nan, nan, np.zeros(len(X)))
        pilot["final"], final["final"] = False, True
        runs_df = pd.concat([pilot, final], ignore_index=True)
        runs_df["critical"] = False
        return RiskEstimate(
            probability=float(p), std_error=float(se), ci=(float(lo), float(hi)), method="auto",
            n_mc=budget.n_mc + n, n_critical=budget.n_critical, n_is=0, n_simulations=len(runs_df),
            tries_mc=tries_mc + tries, tries_is=0, collisions_mc=crude.n_hits + k, collisions_is=0,
            ess=float(k), pareto_k=float("nan"), reliable=True, crude=crude, seed=seed_value,
            warnings=tuple(messages), stages=tuple(stages), bootstrap=boot, runs=self._name_columns(runs_df),
            importance_density=None, estimator="crude MC", n_final=n, rel_error=target, target_met=target_met,
            collisions_final=k, scenario=self.scenario, driver=self.driver,
        )

    def _log_prob(self, density: Density, X: np.ndarray, desc: str, chunk: int = 20_000) -> np.ndarray:
        """density.log_prob(X) in chunks, with a progress bar when that takes more than a chunk."""
        n = X.shape[0]
        if n <= chunk:
            return np.asarray(density.log_prob(X), dtype=float)
        bar = _progress(n, desc, self.progress, unit="point")
        out = np.empty(n)
        try:
            for a in range(0, n, chunk):
                out[a : a + chunk] = np.asarray(density.log_prob(X[a : a + chunk]), dtype=float)
                if bar is not None:
                    bar.update(min(chunk, n - a))
        finally:
            if bar is not None:
                bar.close()
        return out

    def _adapt(self, density, budget, options, rng, X_mc, out_mc, log_p_mc, log_zp, runs, stages):
        """Cross-entropy-style stages; returns the final importance density and the runs left for it."""
        n_stage = max(budget.n_critical, int(options.stage_fraction * budget.n_is))
        if options.max_stages * n_stage > budget.n_is // 2:
            n_stage = max(1, budget.n_is // (2 * max(options.max_stages, 1)))
        # pool of all runs so far, and the densities they were drawn from (truncated: log q - log Z_q)
        X_all, out_all, log_p_all = X_mc, out_mc, log_p_mc
        proposals: list[tuple[Density, float, int]] = [(density, log_zp, budget.n_mc)]
        used = 0
        for k in range(options.max_stages + 1):
            collided = out_all["collision"].to_numpy()
            n_hits = int(collided.sum())
            final = n_hits >= budget.n_critical or k == options.max_stages
            if n_hits >= budget.n_critical or (final and n_hits >= MIN_CRITICAL_COLLISIONS):
                # p restricted to the failure set: collisions drawn by their deterministic-mixture weight
                idx_c = np.flatnonzero(collided)
                log_w = log_p_all[idx_c] - _log_mixture(proposals, X_all[idx_c])
                chosen = idx_c[sampling.weighted_subset(log_w, options.final_factor * budget.n_critical, rng)]
            else:
                order = sampling.criticality_order(collided, out_all["min_ttc"])  # collisions tie: all of them
                chosen = order[: budget.n_critical]
            critical = X_all[chosen]
            q = self._defensive(density, critical, options, final=final)
            stages[-1]["critical_collisions"] = int(collided[chosen].sum())
            if final:
                break
            X, tries, out = self._draw_and_simulate(q, n_stage, rng, f"adaptation {k + 1}")
            used += n_stage
            log_q = np.asarray(q.log_prob(X), dtype=float)
            log_zq = math.log(n_stage / tries)
            log_p = np.asarray(density.log_prob(X), dtype=float)
            runs.append(_runs_frame(f"stage{k + 1}", X, out, log_p, log_q, log_p - log_q + log_zq - log_zp))
            stages.append({"stage": f"stage{k + 1}", "runs": n_stage, "tries": tries,
                           "collisions": int(out["collision"].sum())})
            proposals.append((q, log_zq, n_stage))
            X_all = np.concatenate([X_all, X])
            out_all = pd.concat([out_all, out], ignore_index=True)
            log_p_all = np.concatenate([log_p_all, log_p])
        # mark the runs that shaped the final density
        offset = 0
        for frame in runs:
            frame["critical"] = np.isin(np.arange(offset, offset + len(frame)), chosen)
            offset += len(frame)
        return q, budget.n_is - used

    def _defensive(self, density: Density, critical: np.ndarray, options: Adaptive, final: bool = False) -> Density:
        edge = self._edge(critical) if options.edge_coordinates != "none" else None
        if edge is not None and options.edge_coordinates == "all":
            parts, shares = self._kernel_parts(edge.to_edge(critical), options, final)
            inner = sampling.Mixture(parts, shares) if len(parts) > 1 else parts[0]
            components, shares = [sampling.EdgeCoordinates(inner, edge.dims, edge.scale)], [sum(shares)]
        else:
            components, shares = self._kernel_parts(critical, options, final, tail_edge=edge)
        if options.p_share > 0:
            components.append(density)
            shares.append(options.p_share)
        return Mixture(components, shares) if len(components) > 1 else components[0]

    def _edge(self, critical: np.ndarray) -> sampling.EdgeCoordinates | None:
        """The edge coordinates the importance density may use: those of a built-in scenario (all of its parameters
        are >= 0) where every critical run is > 0, each scaled by the critical runs' median; None if none."""
        if self.scenario is None:
            return None
        dims = np.flatnonzero(np.all(critical > 0, axis=0))
        if dims.size == 0:
            return None
        return sampling.EdgeCoordinates(None, dims, np.median(critical[:, dims], axis=0))

    def _kernel_parts(self, critical: np.ndarray, options: Adaptive, final: bool,
                      tail_edge: sampling.EdgeCoordinates | None = None) -> tuple[list, list]:
        """The kernel components of the importance density on the critical runs and their shares: the KDE, on the
        final stage product Student-t kernels (in tail_edge's coordinates if given), the wide KDE."""
        kde = self.importance_density(critical)
        components, shares = [kde], [options.kde_share]
        h = getattr(kde, "loo_bandwidth_", None)
        if final and options.tail_share > 0 and h is not None and hasattr(kde, "scale_"):
            # product Student-t kernels: along every axis their tails fall as a power, so p / q stays bounded
            # where p restricted to the failure set has power-law tails that a Gaussian KDE cuts off
            if tail_edge is not None:
                from scenario_risk.density.kde import kde_scales

                Y = tail_edge.to_edge(critical)
                tails = sampling.EdgeCoordinates(sampling.ProductStudentKernelDensity(
                    Y, kde_scales(Y), options.tail_factor * float(h), options.tail_df), tail_edge.dims,
                    tail_edge.scale)
            else:
                tails = sampling.ProductStudentKernelDensity(critical, kde.scale_, options.tail_factor * float(h),
                                                             options.tail_df)
            components.append(tails)
            shares = [options.kde_share - options.tail_share, options.tail_share]
        if options.wide_share > 0:
            # the same kernel centres, wider; reuse the fitted bandwidth where the density exposes it
            if options.wide_kernel == "student":
                if h is None or not hasattr(kde, "scale_"):
                    raise ValueError("wide_kernel='student' needs an importance density with scale_ and "
                                     "loo_bandwidth_ (a KDE)")
                components.append(sampling.StudentKernelDensity(critical, kde.scale_, options.wide_factor * float(h),
                                                                options.wide_df))
            else:
                extra = {"bandwidth": float(h)} if h is not None and self.importance_density is default_importance_density else {}
                components.append(self.importance_density(critical, bandwidth_factor=options.wide_factor, **extra))
            shares.append(options.wide_share)
        return components, shares

    def _bootstrap(self, data, refit, B, rng, X_hit, log_q_hit, log_zq, n_final) -> np.ndarray:
        """P under B refits of the density on bootstrap resamples of the data, re-weighting the same final runs.

        X_hit, log_q_hit: the final stage's collisions and the log-density of what they were drawn from (the
        exposure density itself for crude MC); log_zq: its valid share; n_final: the stage's runs. Only the
        collisions carry weight, so only they are re-evaluated.
        """
        data = np.asarray(data, dtype=float)
        m = data.shape[0]
        values = np.empty(B)
        bar = _progress(B, "bootstrap refits", self.progress, unit="refit")
        try:
            for b in range(B):
                p_b = refit(data[rng.integers(0, m, size=m)])
                # the refitted density's own acceptance rate on the valid set (draws only, no simulation)
                n_z = 10_000
                _, tries = sampling.sample_valid(p_b, n_z, rng, self.valid)
                if len(X_hit):
                    lw = np.asarray(p_b.log_prob(X_hit), dtype=float) - log_q_hit + log_zq - math.log(n_z / tries)
                    values[b] = float(np.exp(special.logsumexp(lw)) / n_final)
                else:
                    values[b] = 0.0
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
        return values

    def _name_columns(self, df: pd.DataFrame) -> pd.DataFrame:
        """The runs with their parameter columns named, and the built-in scenario they ran in (None for a user's
        simulator) in attrs["scenario"]: the figures (scenario_risk.plots) take their labels from its spec."""
        d = sum(1 for c in df.columns if isinstance(c, int))
        names = self.param_names if self.param_names is not None and len(self.param_names) == d else None
        named = df.rename(columns={k: (names[k] if names else f"x{k}") for k in range(d)})
        named.attrs["scenario"] = self.scenario
        return named


def _log_mixture(proposals: list[tuple[Density, float, int]], X: np.ndarray) -> np.ndarray:
    """log of the deterministic mixture sum_s (n_s / N) q_s,V(x) of the truncated proposals."""
    total = sum(n for _, _, n in proposals)
    terms = [np.asarray(q.log_prob(X), dtype=float) - log_z + math.log(n / total) for q, log_z, n in proposals]
    return special.logsumexp(np.stack(terms), axis=0)


def _runs_frame(stage: str, X: np.ndarray, out: pd.DataFrame, log_p, log_q, log_w) -> pd.DataFrame:
    df = pd.DataFrame(X, columns=list(range(X.shape[1])))
    df.insert(0, "stage", stage)
    for k in OUTCOMES:
        df[k] = out[k].to_numpy()
    df["log_p"] = log_p
    df["log_q"] = log_q
    df["weight"] = np.exp(log_w)
    return df
