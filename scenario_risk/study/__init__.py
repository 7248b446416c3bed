"""The comparison study: KDE against the normalizing flow over a sweep of data fractions.

    from scenario_risk.study import get_preset, run_study
    run = run_study(get_preset("quick"), X, "study-quick", world=SyntheticWorld())

Modules: presets (the study designs), units (one split, both estimators, all metrics), metrics (Pareto fronts,
log-likelihoods, U test), runner (local processes or Dask, resumable), results (files and tables), figures,
report.
"""

from __future__ import annotations

from scenario_risk.study.presets import PRESETS, Preset, get_preset
from scenario_risk.study.runner import StudyRun, run_study

__all__ = ["PRESETS", "Preset", "StudyRun", "get_preset", "run_study"]
