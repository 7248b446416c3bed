"""Validations of the risk estimators against known answers: the coverage of their intervals over many seeds.

    analytic.py   analytic problems (Gaussian and Student-t exposures, linear and corner failure sets, exact P)
    cutin.py      the FSM cut-in under exposures whose P is known (the synthetic world) or measured by a large
                  crude Monte Carlo (the bundled KDE, heavy-tailed exposures)

Run them as `python scripts/validate/validate_estimators.py ...` and `python scripts/validate/validate_cutin.py ...`; the tests use
their problems and helpers.
"""
