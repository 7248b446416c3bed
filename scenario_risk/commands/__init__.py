"""Sub-commands of `scenario-risk`, one module each (see `scenario_risk.cli`)."""
