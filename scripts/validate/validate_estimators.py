"""Analytic validation of the risk estimators: coverage of the 95 % interval over many seeds, at known P.

The validation lives in scenario_risk.validation.analytic; see its docstring for the commands.
"""

from scenario_risk.validation.analytic import main

if __name__ == "__main__":
    raise SystemExit(main())
