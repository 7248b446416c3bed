"""Coverage of the risk estimators on the cut-in itself: the FSM under a known exposure density.

The validation lives in scenario_risk.validation.cutin; see its docstring for the commands.
"""

from scenario_risk.validation.cutin import main

if __name__ == "__main__":
    raise SystemExit(main())
