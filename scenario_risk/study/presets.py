"""Study presets: which fractions, how many repetitions, the risk budget and the flow protocol.

A preset is the whole identity of a study: the same preset, data and seed give the same table, whichever
machine, scheduler or number of restarts produced it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from scenario_risk.errors import InputError

__all__ = ["Preset", "PRESETS", "get_preset", "paper_fractions", "ESTIMATORS", "DEFAULT_SCENARIO", "DEFAULT_DRIVER",
           "LEGACY_DEFAULTS"]

DEFAULT_SCENARIO = "cut-in"
DEFAULT_DRIVER = "fsm"
LEGACY_DEFAULTS = {"scenario": DEFAULT_SCENARIO, "driver": DEFAULT_DRIVER, "accurate_max_runs": 50_000_000,
                   "contenders": []}
"""Preset fields added after studies were first written, with the value every earlier study had (the cut-in with
the FSM, or driver None where it ran a policy; the accurate P's cap was accurate_probability's default, 5 x 10^7,
before it became a preset field; no contender beside the two densities): a manifest without them is read with these
(results.StudyFolder)."""

ESTIMATORS = ("kde", "nf")
"""The compared density estimators: Gaussian KDE with LOO bandwidth, the study's normalizing flow."""
CONTENDERS = ("smoothed", "empirical")
"""Answers from the data alone, scored against the truth beside the densities' risk (no density, no
log-likelihood): `assess`'s default smoothed estimate, and the data points simulated themselves."""

# Flow-protocol fields a preset may override (names of scenario_risk.density.flow.FlowSettings).
_FLOW_FIELDS = ("n_layers", "hidden_factor", "n_blocks", "dropout", "bn_momentum", "val_fraction", "lr",
                "max_iter", "patience", "n_init", "dtype")


def paper_fractions(n: int = 30) -> tuple[float, ...]:
    """The paper's fractions: logspace(-1, 0, n), i.e. 0.1 x 1.08264^k for n = 30, from 0.1 to 1.0.

    The log-likelihood metrics exist for the 29 below 1.0 (at 1.0 there is no test set); the risk for all 30."""
    return tuple(float(f) for f in np.logspace(-1.0, 0.0, n))


@dataclass(frozen=True)
class Preset:
    """One study configuration.

    fractions: shares of the data used for fitting (0 < f <= 1), in increasing order; at f = 1 every row fits
    and the unit scores the risk only (no test set); repetitions: random splits per fraction; n_mc, n_critical,
    n_is: the risk budget (crude MC runs, critical runs, IS runs); method: the
    Assessor's method; flow: overrides of the flow protocol (FlowSettings field -> value; empty: the study's
    exact protocol); flow_group: repetitions whose flows train together in one batched run (part of the
    identity: the batch shares one dropout stream); seed: the study seed every unit seed derives from;
    max_rows: use at most this many data rows (the first ones; None: all; the command says when it cuts);
    accurate_rel: the relative 95 % half-width of the accurate P (crude MC under the same fitted density, beside
    every paper-procedure estimate; None: not computed); accurate_max_runs: its crude-MC budget (below P of
    about 4268 (1 - P) / accurate_max_runs the target is out of reach: the row says target_met False); data: "given" (the --data table or the bundled set) or
    "tno" (the shipped 297 real TNO cut-ins); lateral_speed: a lateral speed [m/s] fixed for every cut-in, for
    3-column tables that have none (None: the table's own column); policy: the system under test as
    "module:attribute" of a batched policy (scenario_risk.policy.load_policy), stepped through the vector env
    (None: the built-in `driver` in the fused rollout); scenario: the R157 scenario whose events the data hold and
    the risk simulates ("cut-in" (default), "cut-out", "lead-braking"; envs.scenarios); driver: the built-in driver
    under test ("fsm" (default), "rss", "cc_human", "reg157"; envs.drivers), None exactly when a policy is the
    system under test (a preset given a policy drops its driver; one given neither gets the FSM).
    """

    name: str
    fractions: tuple[float, ...]
    repetitions: int
    n_mc: int = 10_000
    n_critical: int = 200
    n_is: int = 10_000
    method: str = "paper"
    flow: tuple[tuple[str, object], ...] = ()
    flow_group: int = 1
    seed: int = 0
    max_rows: int | None = None
    estimators: tuple[str, ...] = field(default=ESTIMATORS)
    contenders: tuple[str, ...] = field(default=CONTENDERS)
    accurate_rel: float | None = 0.03
    accurate_max_runs: int = 10_000_000
    data: str = "given"
    lateral_speed: float | None = None
    policy: str | None = None
    scenario: str = "cut-in"
    driver: str | None = "fsm"

    def __post_init__(self) -> None:
        # the system under test is one thing: a policy replaces the driver, and no policy means a driver
        if self.policy is not None and self.driver is not None:
            object.__setattr__(self, "driver", None)
        elif self.policy is None and self.driver is None:
            object.__setattr__(self, "driver", DEFAULT_DRIVER)
        f = np.asarray(self.fractions, dtype=float)
        if f.ndim != 1 or f.size == 0 or not np.all((f > 0) & (f <= 1)) or np.any(np.diff(f) <= 0):
            raise InputError(f"preset {self.name}: fractions must be increasing values in (0, 1], got {self.fractions}")
        for name in ("repetitions", "n_mc", "n_critical", "n_is", "flow_group", "accurate_max_runs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise InputError(f"preset {self.name}: {name} must be a positive integer, got {v!r}")
        if self.n_critical > self.n_mc:
            raise InputError(f"preset {self.name}: n_critical ({self.n_critical}) exceeds n_mc ({self.n_mc})")
        if self.method not in ("paper", "adaptive"):
            raise InputError(f"preset {self.name}: method must be 'paper' or 'adaptive', got {self.method!r}")
        for key, _ in self.flow:
            if key not in _FLOW_FIELDS:
                raise InputError(f"preset {self.name}: unknown flow setting {key!r} (known: {', '.join(_FLOW_FIELDS)})")
        bad = [e for e in self.estimators if e not in ESTIMATORS]
        if bad or not self.estimators:
            raise InputError(f"preset {self.name}: estimators must be among {ESTIMATORS}, got {self.estimators}")
        if any(c not in CONTENDERS for c in self.contenders):
            raise InputError(f"preset {self.name}: contenders must be among {CONTENDERS}, got {self.contenders}")
        if self.max_rows is not None and self.max_rows < 10:
            raise InputError(f"preset {self.name}: max_rows must be >= 10, got {self.max_rows}")
        if self.accurate_rel is not None and not 0.0 < self.accurate_rel < 1.0:
            raise InputError(f"preset {self.name}: accurate_rel must be in (0, 1), got {self.accurate_rel!r}")
        if self.data not in ("given", "tno"):
            raise InputError(f"preset {self.name}: data must be 'given' or 'tno', got {self.data!r}")
        if self.policy is not None and (not isinstance(self.policy, str) or self.policy.count(":") != 1):
            raise InputError(f"preset {self.name}: policy must be 'module:attribute', got {self.policy!r}")
        if self.lateral_speed is not None and not (np.isfinite(self.lateral_speed) and self.lateral_speed > 0):
            raise InputError(f"preset {self.name}: lateral_speed must be a positive speed [m/s], got "
                             f"{self.lateral_speed!r}")
        from envs.drivers import DRIVERS
        from envs.scenarios import SCENARIOS

        if self.scenario not in SCENARIOS:
            raise InputError(f"preset {self.name}: unknown scenario {self.scenario!r}; use one of "
                             f"{', '.join(SCENARIOS)}")
        if self.driver is not None and self.driver not in DRIVERS:
            raise InputError(f"preset {self.name}: unknown driver {self.driver!r}; use one of {', '.join(DRIVERS)}")
        if self.scenario != DEFAULT_SCENARIO and self.lateral_speed is not None:
            raise InputError(f"preset {self.name}: a fixed lateral speed is for the cut-in, not the {self.scenario} "
                             "scenario")
        if self.scenario != DEFAULT_SCENARIO and self.data == "tno":
            raise InputError(f"preset {self.name}: the shipped TNO data are cut-ins, not {self.scenario} events")
        if self.lateral_speed is not None and self.driver not in (DEFAULT_DRIVER, None):
            raise InputError(f"preset {self.name}: a study at a fixed lateral speed runs the built-in FSM only, not "
                             f"the {self.driver} driver")

    @property
    def n_units(self) -> int:
        """Units of work: fractions x repetitions (each unit fits and scores every estimator)."""
        return len(self.fractions) * self.repetitions

    def flow_settings(self):
        """The flow protocol as a FlowSettings (imports torch)."""
        from scenario_risk.density.flow import FlowSettings

        return FlowSettings(**dict(self.flow))

    def identity(self) -> dict:
        """JSON-ready description; a study folder holds results of exactly one identity."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["fractions"] = [float(x) for x in self.fractions]
        d["flow"] = {k: v for k, v in self.flow}
        d["estimators"] = list(self.estimators)
        d["contenders"] = list(self.contenders)
        return d

    def with_(self, **changes) -> "Preset":
        return replace(self, **changes)


_QUICK_FRACTIONS = tuple(paper_fractions()[i] for i in (0, 7, 14, 22, 29))  # 10 %, 18 %, 30 %, 59 %, 100 %

PRESETS: dict[str, Preset] = {
    # The paper's design: 30 x 50 units, the exact flow protocol, N_MC = N_IS = 10 000, N_C = 200; the flows of
    # ten repetitions go to one fit_flows call (one compiled-kernel load and one thread pool for 40 members).
    "paper": Preset(name="paper", fractions=paper_fractions(), repetitions=50, flow_group=10),
    # Minutes on two cores: five of the paper's fractions (the last one 100 %: risk only), four repetitions, the
    # exact flow protocol and the full risk budget.
    "quick": Preset(name="quick", fractions=_QUICK_FRACTIONS, repetitions=4, flow_group=2),
    # The same on the 297 real TNO cut-ins, which have no lateral speed: every cut-in gets 1.0 m/s (a 3.5 m lane
    # change in 3.5 s; change it with --lateral-speed); the densities are 3-D (ego, cut-in speed, gap).
    "real-quick": Preset(name="real-quick", fractions=_QUICK_FRACTIONS, repetitions=4, flow_group=2, data="tno",
                         lateral_speed=1.0),
    # Seconds: for tests and for trying the machinery.
    "smoke": Preset(
        name="smoke",
        fractions=(0.3, 0.6),
        repetitions=2,
        n_mc=400,
        n_critical=20,
        n_is=400,
        flow=(("n_init", 1), ("max_iter", 20), ("patience", 5)),
        max_rows=300,
        accurate_rel=0.3,
    ),
}


def get_preset(name: str) -> Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise InputError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}") from None
