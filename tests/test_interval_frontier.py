"""The interval rules of scripts/investigations/interval_frontier.py (docs/world-validation.md's coverage frontier)
against brute-force binomial tail sums at whole k, and Clopper-Pearson against the default answer's interval."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.scripts import load_script
from scipy import stats

from scenario_risk.smoothed import effective_binomial_interval, effective_count


FRONTIER = load_script("investigations/interval_frontier.py")


@pytest.mark.parametrize("w", [1.0, 0.9, 0.75, 0.5])
@pytest.mark.parametrize("k, n", [(1, 40), (3, 40), (17, 40), (39, 40), (2, 2916)])
def test_weighted_bounds_solve_the_tail_equations_summed_term_by_term(w, k, n):
    low, high = FRONTIER.weighted_p(w)(float(k), float(n))
    pmf = lambda p: stats.binom.pmf(np.arange(n + 1), n, p)  # noqa: E731  every term, summed below
    at_low, at_high = pmf(low), pmf(high)
    # P(K > k) + w P(K = k) = 2.5 % at the lower bound; P(K < k) + w P(K = k) = 2.5 % at the upper one
    assert math.isclose(sum(at_low[k + 1:]) + w * at_low[k], 0.025, rel_tol=1e-7)
    assert math.isclose(sum(at_high[:k]) + w * at_high[k], 0.025, rel_tol=1e-7)
    cp_low, cp_high = FRONTIER.cp(float(k), float(n))
    assert cp_low <= low < high <= cp_high  # every w < 1 lies inside Clopper-Pearson's bounds


def test_cp_at_the_effective_count_is_the_default_answers_interval():
    # to rounding: the default computes its tail as 1 - 0.95, one ulp off the script's 0.05
    for p, se, n in [(0.002, 0.0007, 2916), (0.03, 0.004, 1000), (1e-5, 1e-4, 300), (0.0, 0.0, 300)]:
        ours, default = FRONTIER.cp(*effective_count(p, se, n)), effective_binomial_interval(p, se, n)
        assert all(math.isclose(a, b, rel_tol=1e-13, abs_tol=0.0) for a, b in zip(ours, default)), (ours, default)


def test_jeffreys_is_the_beta_half_quantiles():
    low, high = FRONTIER.jeffreys(3.0, 100.0)
    assert (low, high) == (stats.beta.ppf(0.025, 3.5, 97.5), stats.beta.ppf(0.975, 3.5, 97.5))
