"""The data side of a scenario as one folder: scenario_risk/data/scenarios/<name>/ holds its `DATA`
(scenario_risk.data.scenario_data.ScenarioData) in __init__, its extraction rule (rule.py) and its exposure world
(world.py); the registry scenario_risk.data.spec.SCENARIO_DATA imports `DATA`. The cut-out is there; the other
scenarios' rules and worlds are still modules of scenario_risk/data/. Bundled samples stay in
scenario_risk/data/bundled/ (package data, one folder for every shipped file).
"""
