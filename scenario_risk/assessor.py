"""The Assessor: drives a batched simulator over draws of an exposure density and estimates P(collision).

    assessor = Assessor()                       # the cut-in env with the FSM, batched through envs.rollout
    est = assessor.estimate(density, seed=0)    # method="auto": to a 95 % half-width of 5 % of P
    est.probability, est.std_error, est.ci

Methods (the math is in `scenario_risk.sampling`, the importance densities in `scenario_risk.importance`):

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
  to the failure set has power-law tails that a Gaussian KDE cuts off. With Adaptive(proposal="flow") a
  normalizing flow fitted on the same collisions takes the final density's KDE share (`importance.flow_proposal`;
  the adaptation stages keep the KDE); with Adaptive(proposal="gaussian") a Gaussian whose covariance is shrunk
  toward the exposure's takes the KDE's share on every stage (`importance.gaussian_proposal`; for many
  parameters). The rest of the budget is one final
  importance-sampling stage; only that stage enters the estimate (an unbiased one, as its q is fixed before its
  draws). Diagnostics (collisions, Pareto k-hat of the weighted outcomes) decide whether the interval is marked
  reliable.
- "paper": the study's procedure (docs/estimation.md): crude MC from p truncated to the valid set, the N_C most
  critical runs (collisions by impact speed, then smallest min TTC), a KDE on them as importance density q, one
  importance-sampling stage of N_IS runs, corrected for the two truncations.

Where the parts live: the options in `scenario_risk.options`, the answer in `scenario_risk.result`, the run counts
in `scenario_risk.planning`, the importance densities in `scenario_risk.importance`, the simulators in
`scenario_risk.simulators`, the diagnostics in `scenario_risk.reliability`, the data uncertainty in
`scenario_risk.bootstrap`; this module drives them, one method a stage of `Assessor.estimate`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pandas as pd

from scenario_risk import sampling
from scenario_risk.bootstrap import Refit, bootstrap_probabilities, refitter
from scenario_risk.empirical import Empirical, disagreement
from scenario_risk.importance import (GAUSSIAN_MIN_ESS_SHARE, defensive_mixture, default_importance_density,
                                     effective_size, flow_proposal, gaussian_proposal,
                                     log_deterministic_mixture)
from scenario_risk.options import SCENARIO_ADAPTIVE, Adaptive, ImportanceSampling, check_count
from scenario_risk.planning import (AUTO_REL_ERROR, DEFAULT_MAX_SIMULATIONS, FAST_CRUDE_LIMIT, FIRST_FINAL_RUNS,
                                    MAX_EXTENSIONS, MIN_COLLISIONS, PILOT_GROWTH, PILOT_SHARE, PLAN_MARGIN,
                                    check_rel_error, crude_interval, crude_runs_needed, meets_target,
                                    more_runs_needed, pilot_growth, planned_final_runs, run_crude)
from scenario_risk.progress import progress_bar
from scenario_risk.reliability import KHAT_LIMIT, MIN_SHAPING_COLLISIONS, check_importance_estimate
from scenario_risk.result import RiskEstimate, RiskWarning, name_columns, runs_frame
from scenario_risk.sampling import Density, Estimate
from scenario_risk.simulators import (OUTCOMES, BuiltInRollout, PolicyRollout, ScenarioValid, all_valid,
                                      simulate_in_batches, vector_env_rollout)

# Public: the Assessor, and the names this module gave before its parts moved out (their importers keep working).
__all__ = [
    "AUTO_REL_ERROR", "DEFAULT_MAX_SIMULATIONS", "FAST_CRUDE_LIMIT", "FIRST_FINAL_RUNS", "KHAT_LIMIT", "METHODS",
    "MIN_COLLISIONS", "MIN_CRITICAL_COLLISIONS", "MIN_SHAPING_COLLISIONS", "OUTCOMES", "PILOT_GROWTH", "PILOT_SHARE",
    "PLAN_MARGIN", "SCENARIO_ADAPTIVE", "Adaptive", "Assessor", "BuiltInRollout", "ImportanceSampling",
    "PolicyRollout", "RiskEstimate", "RiskWarning", "ScenarioValid", "crude_runs_needed",
    "default_importance_density", "vector_env_rollout",
]

METHODS = ("auto", "adaptive", "paper")
# Out of adaptation stages with at least this many collisions: fit the final density on the collisions alone.
MIN_CRITICAL_COLLISIONS = 20


@dataclass(frozen=True)
class _Request:
    """One call of `Assessor.estimate`, validated: what every stage reads."""

    density: Density
    method: str
    budget: ImportanceSampling
    options: Adaptive
    target: float | None  # the precision target (95 % half-width / P), or None: the fixed budget
    cap: int  # most runs in all
    rng: np.random.Generator
    seed: int | None
    n_bootstrap: int
    data: np.ndarray | None
    refit: Refit | None  # resample -> fitted density (`bootstrap.refitter`); None without bootstrap


@dataclass(frozen=True)
class _Runs:
    """The runs of a stage: parameters X (n, d), the draws their valid set took (tries), outcomes (n rows)."""

    X: np.ndarray
    tries: int
    out: pd.DataFrame

    @property
    def collided(self) -> np.ndarray:
        return self.out["collision"].to_numpy()


@dataclass(frozen=True)
class _FinalStage:
    """The final importance-sampling stage: its runs, log p and log q there [nats], log Z_q (its valid share), the
    log-weights of its runs and its estimate."""

    runs: _Runs
    log_p: np.ndarray
    log_q: np.ndarray
    log_zq: float
    log_w: np.ndarray
    est: Estimate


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
        from envs.scenarios import DEFAULT_SCENARIO, get_scenario

        given = [name for name, v in (("simulator", simulator), ("driver", driver), ("policy", policy)) if v is not None]
        if len(given) > 1:
            raise ValueError(f"give one system under test, not both {' and '.join(given)}")
        check_count("batch_size", batch_size)
        built_in = simulator is None
        if built_in:
            spec = get_scenario(scenario)  # ValueError naming the known scenarios
            self.scenario = spec.name
        elif scenario != DEFAULT_SCENARIO:  # scenario= given beside a simulator (the default is no choice)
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
            valid = ScenarioValid(self.scenario) if built_in else all_valid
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
        return simulate_in_batches(self._simulator, X, self.batch_size, _bar)

    def _draw_and_simulate(self, density: Density, n: int, rng: np.random.Generator, desc: str):
        X, tries = sampling.sample_valid(density, n, rng, self.valid)
        bar = progress_bar(n, desc, self.progress)
        try:
            out = self.simulate(X, bar)
        finally:
            if bar is not None:
                bar.close()
        return X, tries, out

    def _runs(self, density: Density, n: int, rng: np.random.Generator, desc: str) -> _Runs:
        return _Runs(*self._draw_and_simulate(density, n, rng, desc))

    def _log_prob(self, density: Density, X: np.ndarray, desc: str, chunk: int = 20_000) -> np.ndarray:
        """density.log_prob(X) in chunks, with a progress bar when that takes more than a chunk."""
        n = X.shape[0]
        if n <= chunk:
            return np.asarray(density.log_prob(X), dtype=float)
        bar = progress_bar(n, desc, self.progress, unit="point")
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
        refit: Refit | Any | None = None,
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
        n_bootstrap, data, refit: data uncertainty: the density refitted on n_bootstrap resamples of data (the
        (m, d) sample it was fitted on), the same final runs re-weighted with each. refit None (default): an
        unfitted clone of the density fitted on each resample (scikit-learn's convention, `density.clone`; needs
        get_params); an estimator: a clone of it fitted instead (``KDE(bandwidth=kde.loo_bandwidth_)`` keeps the
        full-data bandwidth, as `assess` does); a function resample -> fitted density: called as is. A given refit
        wins over the density's clone (`bootstrap.refitter`).
        empirical: also simulate the m data points themselves (m more runs, not in n_simulations): est.empirical,
        "k of m collide" with its exact interval, and a warning where it and the widest interval do not overlap.
        """
        req = self._request(density, method, n_mc, n_critical, n_is, seed, options, rel_error, max_simulations,
                            n_bootstrap, data, refit, empirical)
        req, first, n_plan = self._crude_phase(req)
        crude = sampling.mc_estimate(first.collided)
        stages: list[dict] = [{"stage": "mc", "runs": req.budget.n_mc, "tries": first.tries,
                               "collisions": crude.n_hits}]
        if req.method == "auto" and n_plan <= min(self.crude_limit, req.cap - req.budget.n_mc):
            answer = self._crude_answer(req, first, crude, n_plan, stages)
        else:
            answer = self._importance_answer(req, first, crude, stages)
        return self._with_empirical(answer, data) if empirical else answer

    def _request(self, density, method, n_mc, n_critical, n_is, seed, options, rel_error, max_simulations,
                 n_bootstrap, data, refit, empirical) -> _Request:
        """estimate's arguments, validated, with their defaults filled in."""
        if empirical and data is None:
            raise ValueError("empirical=True needs the data the density was fitted on (data=)")
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
        budget = ImportanceSampling(n_mc, n_critical, n_is)
        options = options or self.default_options
        target = check_rel_error(rel_error)
        if method == "auto" and target is None:
            target = AUTO_REL_ERROR
        cap = DEFAULT_MAX_SIMULATIONS if max_simulations is None else max_simulations
        check_count("max_simulations", cap)
        if cap < budget.n_mc:
            raise ValueError(f"max_simulations ({cap}) is below the crude Monte Carlo stage (n_mc = {budget.n_mc})")
        if method != "auto" and cap < budget.n_mc + budget.n_is:
            raise ValueError(f"max_simulations ({cap}) is below the budget n_mc + n_is = {budget.n_mc + budget.n_is}")
        if n_bootstrap < 0 or (n_bootstrap > 0 and data is None):
            raise ValueError("n_bootstrap > 0 needs the data the density was fitted on (data=) to refit it on "
                             "resamples (refit=: how, by default a clone of the density)")
        refit_fn = refitter(refit, density) if n_bootstrap > 0 else None
        seed_value = seed if isinstance(seed, (int, np.integer)) else None
        return _Request(density, method, budget, options, target, cap, sampling.as_rng(seed), seed_value,
                        n_bootstrap, data, refit_fn)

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

    # -- stage 1: crude Monte Carlo, and the crude answer ------------------------------------------------------

    def _crude_phase(self, req: _Request) -> tuple[_Request, _Runs, int | None]:
        """Crude MC of n_mc runs from p truncated to the valid set. method="auto": the crude plan for the target
        (None for the other methods), the first stage grown by `planning.pilot_growth` while that plan exceeds
        the crude limit (the larger pilot is the first stage of either answer); the request's n_mc is then the
        runs it took."""
        first = self._runs(req.density, req.budget.n_mc, req.rng, "crude MC")
        if req.method != "auto":
            return req, first, None
        while True:
            n = len(first.out)
            n_plan = crude_runs_needed(int(first.out["collision"].sum()), n, req.target)
            # ceiling min(PILOT_SHARE * crude_limit, cap): compare's shared pilot stops earlier, at PILOT_SHARE *
            # min(crude_limit, cap - n) (1e5 runs, not 1e6, with the defaults); merging the two moves seeded
            # numbers (measured: the comment at the top of scenario_risk/compare.py)
            more = pilot_growth([n_plan], [min(self.crude_limit, req.cap - n)], n,
                                min(PILOT_SHARE * self.crude_limit, req.cap))
            if not more:
                break
            grown = self._runs(req.density, more, req.rng, "crude MC (pilot)")
            first = _Runs(np.concatenate([first.X, grown.X]), first.tries + grown.tries,
                          pd.concat([first.out, grown.out], ignore_index=True))
        return replace(req, budget=replace(req.budget, n_mc=len(first.out))), first, n_plan

    def _crude_answer(self, req: _Request, first: _Runs, crude: Estimate, n_plan: int,
                      stages: list[dict]) -> RiskEstimate:
        """method="auto" where crude MC affords the target: a fresh crude MC of n_plan runs (its size fixed by the
        first stage), extended while it misses the target (`planning.run_crude`); its Clopper-Pearson interval."""
        parts: list[_Runs] = []

        def draw(m: int) -> list[int]:
            parts.append(self._runs(req.density, m, req.rng, "crude MC (answer)"))
            return [int(parts[-1].out["collision"].sum())]

        n = run_crude(draw, n_plan, req.target, req.cap - req.budget.n_mc)
        X = np.concatenate([r.X for r in parts])
        out = pd.concat([r.out for r in parts], ignore_index=True)
        tries = sum(r.tries for r in parts)
        collided = out["collision"].to_numpy()
        k = int(collided.sum())
        lo, hi = crude_interval(k, n)
        p = k / n
        se = math.sqrt(p * (1 - p) / n)
        messages = []
        if k == 0:
            messages.append(f"no collision in {n} crude Monte Carlo runs: estimate 0, exact 95 % upper bound {hi:.3g}")
        stages.append({"stage": "mc", "runs": n, "tries": tries, "collisions": k, "final": True})
        boot = None
        if req.n_bootstrap:
            Xc = X[collided]
            boot = bootstrap_probabilities(req.data, req.refit, req.n_bootstrap, req.rng, self.valid, Xc,
                                           self._log_prob(req.density, Xc, "exposure density"),
                                           math.log(n / tries), n, self.progress)
        for m in messages:
            warnings.warn(m, RiskWarning, stacklevel=3)
        nan = np.full(len(X), np.nan)
        n_first = len(first.X)
        pilot = runs_frame("mc", first.X, first.out, np.full(n_first, np.nan), np.full(n_first, np.nan),
                           np.zeros(n_first))
        final = runs_frame("mc", X, out, nan, nan, np.zeros(len(X)))
        pilot["final"], final["final"] = False, True
        runs_df = pd.concat([pilot, final], ignore_index=True)
        runs_df["critical"] = False
        return RiskEstimate(
            probability=float(p), std_error=float(se), ci=(float(lo), float(hi)), method="auto",
            n_mc=req.budget.n_mc + n, n_critical=req.budget.n_critical, n_is=0, n_simulations=len(runs_df),
            tries_mc=first.tries + tries, tries_is=0, collisions_mc=crude.n_hits + k, collisions_is=0,
            ess=float(k), pareto_k=float("nan"), reliable=True, crude=crude, seed=req.seed,
            warnings=tuple(messages), stages=tuple(stages), bootstrap=boot,
            runs=name_columns(runs_df, self.param_names, self.scenario), importance_density=None,
            estimator="crude MC", n_final=n, rel_error=req.target, target_met=meets_target(k, (lo, hi), p, req.target),
            collisions_final=k, scenario=self.scenario, driver=self.driver,
        )

    # -- the importance-sampling answer -------------------------------------------------------------------------

    def _importance_answer(self, req: _Request, first: _Runs, crude: Estimate, stages: list[dict]) -> RiskEstimate:
        """After the crude MC: the importance density (method "paper": a KDE on the most critical crude runs;
        else the adaptive stages), the final importance-sampling stage, its interval and diagnostics."""
        n_mc = req.budget.n_mc
        log_p_mc = self._log_prob(req.density, first.X, "density at the crude-MC runs")
        log_zp = math.log(n_mc / first.tries)
        runs = [runs_frame("mc", first.X, first.out, log_p_mc, log_p_mc, np.zeros(n_mc))]
        if req.method == "paper":
            q, n_final = self._paper_proposal(req, first, runs, stages)
        else:
            q, n_final = self._adapt(req, first, log_p_mc, log_zp, runs, stages)
        shaping = stages[-1]["critical_collisions"]
        final = self._is_phase(req, q, n_final, log_zp, (1 - n_mc / first.tries) / n_mc, runs, stages)
        est, collided = final.est, final.runs.collided
        checked = check_importance_estimate(est, np.where(collided, np.exp(final.log_w), 0.0), crude, shaping,
                                            req.budget.n_critical)
        boot = None
        if req.n_bootstrap:
            boot = bootstrap_probabilities(req.data, req.refit, req.n_bootstrap, req.rng, self.valid,
                                           final.runs.X[collided], final.log_q[collided], final.log_zq,
                                           len(final.runs.X), self.progress)
        for m in checked.warnings:
            warnings.warn(m, RiskWarning, stacklevel=3)
        runs_df = pd.concat(runs, ignore_index=True)
        runs_df["critical"] = runs_df["critical"].fillna(False).astype(bool)
        runs_df["final"] = runs_df["stage"] == "is"
        lo, hi = checked.ci
        return RiskEstimate(
            probability=float(checked.probability), std_error=float(checked.std_error), ci=(float(lo), float(hi)),
            method=req.method, n_mc=n_mc, n_critical=req.budget.n_critical,
            n_is=int((runs_df["stage"] != "mc").sum()), n_simulations=len(runs_df), tries_mc=first.tries,
            tries_is=final.runs.tries, collisions_mc=crude.n_hits, collisions_is=est.n_hits, ess=est.ess,
            pareto_k=checked.pareto_k, reliable=checked.reliable, crude=crude, seed=req.seed,
            warnings=checked.warnings, stages=tuple(stages), bootstrap=boot,
            runs=name_columns(runs_df, self.param_names, self.scenario), importance_density=q,
            estimator="importance sampling", n_final=len(final.runs.X), rel_error=req.target,
            target_met=None if req.target is None else meets_target(est.n_hits, checked.ci, checked.probability,
                                                                    req.target),
            collisions_final=est.n_hits, scenario=self.scenario, driver=self.driver,
        )

    def _paper_proposal(self, req: _Request, first: _Runs, runs: list[pd.DataFrame],
                        stages: list[dict]) -> tuple[Density, int]:
        """method="paper": the importance density fitted on the n_critical most critical crude runs (collisions
        by impact speed, then smallest min TTC), and the n_is runs of the final stage."""
        n_critical = req.budget.n_critical
        order = sampling.criticality_order(first.out["collision"], first.out["min_ttc"], first.out["impact_speed"])
        critical = first.X[order[:n_critical]]
        runs[0]["critical"] = np.isin(np.arange(req.budget.n_mc), order[:n_critical])
        q = self.importance_density(critical)
        stages[-1]["critical_collisions"] = int(first.collided[order[:n_critical]].sum())
        return q, req.budget.n_is

    def _adapt(self, req: _Request, first: _Runs, log_p_mc: np.ndarray, log_zp: float, runs: list[pd.DataFrame],
               stages: list[dict]) -> tuple[Density, int]:
        """Cross-entropy-style stages; returns the final importance density and the runs left for it."""
        density, budget, options, rng = req.density, req.budget, req.options, req.rng
        n_stage = max(budget.n_critical, int(options.stage_fraction * budget.n_is))
        if options.max_stages * n_stage > budget.n_is // 2:
            n_stage = max(1, budget.n_is // (2 * max(options.max_stages, 1)))
        # pool of all runs so far, and the densities they were drawn from (truncated: log q - log Z_q)
        X_all, out_all, log_p_all = first.X, first.out, log_p_mc
        proposals: list[tuple[Density, float, int]] = [(density, log_zp, budget.n_mc)]
        used = 0
        for k in range(options.max_stages + 1):
            collided = out_all["collision"].to_numpy()
            final = (int(collided.sum()) >= budget.n_critical and _shaped_enough(collided, X_all, log_p_all,
                                                                                 proposals, budget.n_critical,
                                                                                 options)) or k == options.max_stages
            chosen = _critical_runs(collided, out_all["min_ttc"], X_all, log_p_all, proposals, budget.n_critical,
                                    options.final_factor, final, rng)
            q = defensive_mixture(density, X_all[chosen], options, self.importance_density,
                                  built_in=self.scenario is not None, final=final,
                                  main=_main_fitter(options, final, rng), reference=first.X)
            stages[-1]["critical_collisions"] = int(collided[chosen].sum())
            if final:
                break
            X, tries, out = self._draw_and_simulate(q, n_stage, rng, f"adaptation {k + 1}")
            used += n_stage
            log_q = np.asarray(q.log_prob(X), dtype=float)
            log_zq = math.log(n_stage / tries)
            log_p = np.asarray(density.log_prob(X), dtype=float)
            runs.append(runs_frame(f"stage{k + 1}", X, out, log_p, log_q, log_p - log_q + log_zq - log_zp))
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

    # -- the final importance-sampling stage ---------------------------------------------------------------------

    def _is_phase(self, req: _Request, q: Density, n_final: int, log_zp: float, rel_var_zp: float,
                  runs: list[pd.DataFrame], stages: list[dict]) -> _FinalStage:
        """The final stage of n_final runs from q (with a precision target: of the size a pilot from q plans),
        drawn again from q while it misses the target (`planning.more_runs_needed`). log_zp, rel_var_zp: the
        exposure density's log valid share and its squared relative error."""
        n_next = n_final if req.target is None else self._is_pilot(req, q, n_final, log_zp, runs, stages)
        n_used = sum(len(r) for r in runs)
        parts: list[tuple[_Runs, np.ndarray, np.ndarray]] = []
        for _ in range(MAX_EXTENSIONS):
            r = self._runs(q, n_next, req.rng, "importance sampling")
            parts.append((r, self._log_prob(req.density, r.X, "exposure density"),
                          self._log_prob(q, r.X, "importance density")))
            n_used += n_next
            runs_is = _Runs(np.concatenate([a[0].X for a in parts]), sum(a[0].tries for a in parts),
                            pd.concat([a[0].out for a in parts], ignore_index=True))
            log_p = np.concatenate([a[1] for a in parts])
            log_q = np.concatenate([a[2] for a in parts])
            n_is = len(runs_is.X)
            log_zq = math.log(n_is / runs_is.tries)
            rel_var_c = rel_var_zp + (1 - n_is / runs_is.tries) / n_is
            est = sampling.is_estimate(runs_is.collided, log_p, log_q, log_zq - log_zp, rel_var_c)
            n_next = more_runs_needed(est, n_is, req.target, req.cap - n_used)
            if n_next == 0:
                break
        log_w = sampling.log_weights(log_p, log_q, log_zq - log_zp)
        runs.append(runs_frame("is", runs_is.X, runs_is.out, log_p, log_q, log_w))
        stages.append({"stage": "is", "runs": n_is, "tries": runs_is.tries, "collisions": est.n_hits})
        return _FinalStage(runs_is, log_p, log_q, log_zq, log_w, est)

    def _is_pilot(self, req: _Request, q: Density, n_final: int, log_zp: float, runs: list[pd.DataFrame],
                  stages: list[dict]) -> int:
        """With a precision target: a pilot from q that sizes the final sample (`planning.planned_final_runs`),
        which is drawn afresh: its size is fixed before its draws, as in the crude answer (a final stage that also
        held the runs that sized it would stop early where those runs happen to understate the variance, and
        cover less). Returns the planned size."""
        n_pilot = min(n_final, max(FIRST_FINAL_RUNS, req.budget.n_is // 5))
        X, tries, out = self._draw_and_simulate(q, n_pilot, req.rng, "importance sampling (pilot)")
        lp, lq = self._log_prob(req.density, X, "exposure density"), self._log_prob(q, X, "importance density")
        log_c = math.log(n_pilot / tries) - log_zp
        pilot = sampling.is_estimate(out["collision"].to_numpy(), lp, lq, log_c)
        runs.append(runs_frame("pilot", X, out, lp, lq, sampling.log_weights(lp, lq, log_c)))
        stages.append({"stage": "pilot", "runs": n_pilot, "tries": tries, "collisions": pilot.n_hits})
        return planned_final_runs(pilot, n_pilot, req.target, n_final, req.cap - sum(len(r) for r in runs))


def _main_fitter(options: Adaptive, final: bool, rng: np.random.Generator) -> Callable | None:
    """What fits the main component of a stage's importance density in place of the KDE (None: the KDE):
    proposal "flow": the flow of the final density (`importance.flow_proposal`), its seed drawn from rng (the same
    estimate seed gives the same flow); "gaussian": the shrunk Gaussian of every stage (`gaussian_proposal`)."""
    if options.proposal == "flow" and final:
        seed = int(rng.integers(2**31 - 1))
        return lambda X, reference=None: flow_proposal(X, seed)
    if options.proposal == "gaussian":
        return gaussian_proposal
    return None


def _shaped_enough(collided: np.ndarray, X_all: np.ndarray, log_p_all: np.ndarray,
                   proposals: list[tuple[Density, float, int]], n_critical: int, options: Adaptive) -> bool:
    """Whether the collisions found so far may shape the final density: always, but for proposal "gaussian",
    whose stages go on until the collisions' weights p / q_mix have an effective sample size of at least
    GAUSSIAN_MIN_ESS_SHARE * n_critical."""
    if options.proposal != "gaussian":
        return True
    idx = np.flatnonzero(collided)
    log_w = log_p_all[idx] - log_deterministic_mixture(proposals, X_all[idx])
    return effective_size(log_w) >= GAUSSIAN_MIN_ESS_SHARE * n_critical


def _critical_runs(collided: np.ndarray, min_ttc, X_all: np.ndarray, log_p_all: np.ndarray,
                   proposals: list[tuple[Density, float, int]], n_critical: int, final_factor: int, final: bool,
                   rng: np.random.Generator) -> np.ndarray:
    """Indices of the pooled runs (X_all (n, d), outcomes collided and min_ttc [s], log p) that shape the next
    importance density. Once n_critical collisions are known (on the last stage: MIN_CRITICAL_COLLISIONS), p
    restricted to the failure set: up to final_factor * n_critical collisions drawn by their weight p / q_mix
    (q_mix: the deterministic mixture of the proposals drawn from so far); else the n_critical most critical runs
    (collisions first, then smallest min TTC)."""
    n_hits = int(collided.sum())
    if n_hits >= n_critical or (final and n_hits >= MIN_CRITICAL_COLLISIONS):
        idx_c = np.flatnonzero(collided)
        log_w = log_p_all[idx_c] - log_deterministic_mixture(proposals, X_all[idx_c])
        return idx_c[sampling.weighted_subset(log_w, final_factor * n_critical, rng)]
    order = sampling.criticality_order(collided, min_ttc)  # collisions tie: all of them
    return order[:n_critical]
