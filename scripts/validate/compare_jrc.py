"""The JRC reference code (ec-jrc/JRC-FSM) beside envs.rollout on random draws, for every scenario x driver.

The comparison lives in scenario_risk.validation.jrc; see its docstring for the options.
"""

from scenario_risk.validation.jrc import main

if __name__ == "__main__":
    raise SystemExit(main())
