"""Plausibility warnings: valid tables whose values are unlikely in SI units (km/h speeds, gaps in cm)."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

from envs.params import PARAM_NAMES
from scenario_risk.assessor import RiskWarning
from scenario_risk.data import bundled, load, tno
from scenario_risk.data.plausibility import RANGES, implausible, warn_implausible


def _si_table(n=500, seed=0):
    return bundled().to_numpy()[np.random.default_rng(seed).choice(2916, n, replace=False)]


def test_the_shipped_data_are_plausible():
    assert implausible(bundled()[list(PARAM_NAMES)].to_numpy()) == []
    t = tno()
    names = [c for c in PARAM_NAMES if c in t.columns]
    assert implausible(t[names].to_numpy(), names) == []


@pytest.mark.parametrize("column, factor, word", [("ego_speed", 3.6, "km/h"), ("cutin_speed", 3.6, "km/h"),
                                                  ("lateral_speed", 10.0, "km/h"), ("distance", 100.0, "cm"),
                                                  ("distance", 0.001, "km")])
def test_a_unit_slip_in_one_column_is_named(column, factor, word):
    X = _si_table()
    k = PARAM_NAMES.index(column)
    X[:, k] *= factor
    messages = implausible(X)
    assert len(messages) == 1 and messages[0].startswith(f"median {column} ") and word in messages[0]


def test_the_bounds_are_on_the_median_brute_force():
    # one row far out changes nothing; the median crossing the bound does
    X = _si_table(101)
    X[0, 0] = 500.0
    assert implausible(X) == []
    high = RANGES["ego_speed"].high
    X[:, 0] = np.linspace(high - 10, high + 10, 101) + 0.05  # median high + 0.05
    assert len(implausible(X)) == 1
    X[:, 0] -= 0.1  # median high - 0.05
    assert implausible(X) == []


def test_loader_warns_with_risk_warning_and_the_command_prints_one_line(tmp_path):
    df = bundled().copy()
    df["ego_speed"] *= 3.6
    df["cutin_speed"] *= 3.6
    path = tmp_path / "kmh.csv"
    df.to_csv(path, index=False)
    with pytest.warns(RiskWarning, match="looks like km/h"):
        load(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_ok = bundled()
        assert warn_implausible(load_ok[list(PARAM_NAMES)].to_numpy()) == []
    proc = subprocess.run([sys.executable, "-m", "scenario_risk", "assess", "--data", str(path), "--quiet",
                           "--density", "kde", "--n-mc", "1000", "--n-critical", "50", "--n-is", "1000", "--method", "adaptive",
                           "--bootstrap", "0", "--json"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if "warning" in ln]
    assert len(lines) == 2 and all(ln.startswith("scenario-risk assess: warning: ") for ln in lines)
    assert "ego_speed" in lines[0] and "cutin_speed" in lines[1] and "Traceback" not in proc.stderr
