"""scenario-risk: collision risk of an automated driving system in cut-in scenarios.

Exposure densities (KDE, normalizing flow) fitted on scenario data, crude Monte Carlo and importance sampling
over a batched simulation of the cut-in with the Fuzzy Safety Model as the system under test.
"""

from __future__ import annotations

__version__ = "0.1.0"

import importlib

# Public names, imported on first use so that `import scenario_risk` stays light (no torch until a flow is used).
_EXPORTS = {
    "KDE": "scenario_risk.density",
    "NormalizingFlow": "scenario_risk.density",
    "Assessor": "scenario_risk.assessor",
    "RiskEstimate": "scenario_risk.assessor",
}

__all__ = ["Assessor", "KDE", "NormalizingFlow", "RiskEstimate"]  # = sorted(_EXPORTS), a test


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'scenario_risk' has no attribute {name!r}")
