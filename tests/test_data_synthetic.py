"""The synthetic cut-in world: exact density (normalised, matches its sampler), support, calibration, bundled set."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest
from scipy import integrate, stats
from helpers.tables import assert_regenerated

from envs.params import PARAM_NAMES, is_valid
from scenario_risk.cli import main
from scenario_risk.data import SyntheticWorld, bundled
from scenario_risk.data.bundled_set import BUNDLED_CSV, BUNDLED_META, BUNDLED_N, BUNDLED_SEED
from scenario_risk.data.scenarios.cut_in.world import from_latent, to_latent
from scenario_risk.data.two_piece import TwoPiece

WORLD = SyntheticWorld()

# data.md: statistics of the 297 TNO cut-ins, and lateral speeds of motorway lane changes
TARGETS = {
    "distance mean": 28.4, "distance sd": 12.9, "cutin_speed mean": 28.3, "cutin_speed sd": 6.0,
    "ego_speed mean": 26.2, "ego_speed sd": 4.4, "corr(cutin, ego)": 0.84, "corr(distance, ego)": 0.28,
    "ego-cutin p5": -7.4, "ego-cutin p25": -4.2, "ego-cutin p50": -2.2, "ego-cutin p75": 0.0, "ego-cutin p95": 2.9,
    "headway p5": 0.39, "headway p50": 1.03, "headway p95": 1.89, "lateral p50": 0.65,
}  # fmt: skip


def _proposal(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Broad independent log-Student-t proposal around the world (heavier tails than it), with log q."""
    loc = np.array([math.log(26.0), math.log(27.0), math.log(0.68), math.log(27.0)])
    scale = np.array([0.35, 0.45, 1.1, 0.9])
    T = stats.t.rvs(2.5, size=(n, 4), random_state=rng)
    L = loc + scale * T
    log_q = (stats.t.logpdf(T, 2.5) - np.log(scale)).sum(axis=1) - L.sum(axis=1)
    return np.exp(L), log_q


@pytest.mark.parametrize("df_left,df_right", [(math.inf, math.inf), (3.0, math.inf), (4.0, 8.0), (2.5, 1.5)])
def test_two_piece_integrates_to_one_and_entropy_is_exact(df_left, df_right):
    d = TwoPiece(0.7, 0.3, df_left, df_right)
    total, _ = integrate.quad(lambda x: math.exp(d.log_prob(np.array([x]), 0.2)[0]), -np.inf, np.inf, limit=200)
    assert total == pytest.approx(1.0, abs=1e-7)
    left = d.log_prob(np.array([0.2 - 1e-12]), 0.2)[0]
    right = d.log_prob(np.array([0.2]), 0.2)[0]
    assert left == pytest.approx(right, abs=1e-9)  # continuous at the mode
    if df_right > 2:
        x = d.sample(np.full(400_000, 0.2), np.random.default_rng(0))
        lp = d.log_prob(x, 0.2)
        assert -lp.mean() == pytest.approx(d.entropy, abs=4 * lp.std() / math.sqrt(len(lp)))


def test_log_prob_integrates_to_one_monte_carlo():
    rng = np.random.default_rng(1)
    X, log_q = _proposal(400_000, rng)
    w = np.exp(WORLD.log_prob(X) - log_q)
    est, se = w.mean(), w.std() / math.sqrt(len(w))
    print(f"\nint p dx = {est:.4f} +- {se:.4f} (importance sampling, 4e5 draws)")
    assert se < 0.01
    assert abs(est - 1.0) < 4 * se + 1e-3


def test_log_prob_integrates_to_one_on_a_grid_of_the_speed_margin():
    # the (ego_speed, cutin_speed) margin in closed form from the class chains, integrated on a fine grid
    e = np.linspace(0.01, 70.0, 1400)
    c = np.linspace(0.01, 110.0, 2200)
    E, C = np.meshgrid(e, c, indexing="ij")
    z, w = np.log(E).ravel(), np.log(C / E).ravel()
    dens = np.zeros_like(z)
    for p, cls in WORLD._classes:
        lp = cls.z.log_prob(z, cls.m_z) + cls.w.log_prob(w, cls.m_w + cls.b_wz * (z - math.log(26.0)))
        dens += p * np.exp(lp)
    dens = (dens / (E * C).ravel()).reshape(E.shape)
    total = integrate.trapezoid(integrate.trapezoid(dens, c, axis=1), e)
    print(f"\nint p(ego, cutin) on a grid = {total:.5f}")
    assert total == pytest.approx(1.0, abs=3e-3)  # the grid misses the far heavy tails only


def test_sampling_matches_log_prob_two_sample():
    """Draws of sample() against importance-reweighted proposal draws: weighted KS on margins and projections."""
    rng = np.random.default_rng(2)
    S = WORLD.sample(100_000, rng)
    X, log_q = _proposal(400_000, rng)
    w = np.exp(WORLD.log_prob(X) - log_q)
    w /= w.sum()
    n_eff = 1.0 / np.sum(w**2)
    crit = 1.95 * math.sqrt((len(S) + n_eff) / (len(S) * n_eff))  # KS at alpha = 0.001
    projections = {name: (lambda A, k=k: A[:, k]) for k, name in enumerate(PARAM_NAMES)}
    projections["ego - cutin"] = lambda A: A[:, 0] - A[:, 1]
    projections["headway"] = lambda A: A[:, 3] / A[:, 0]
    for name, f in projections.items():
        a, b = f(S), f(X)
        grid = np.quantile(a, np.linspace(0.001, 0.999, 999))
        F_s = np.searchsorted(np.sort(a), grid, side="right") / len(a)
        order = np.argsort(b)
        F_w = np.interp(grid, b[order], np.cumsum(w[order]))
        d = np.max(np.abs(F_s - F_w))
        assert d < crit, f"{name}: KS distance {d:.4f} >= {crit:.4f} (n_eff {n_eff:.0f})"


def test_support_is_inside_the_valid_set():
    X = WORLD.sample(200_000, 3)
    assert X.shape == (200_000, 4)
    assert is_valid(X).all()
    assert np.isfinite(WORLD.log_prob(X)).all()
    outside = np.array([[0.0, 20, 1, 10], [20, -1, 1, 10], [20, 20, 0, 10], [20, 20, 1, -5], [np.inf, 20, 1, 10]])
    assert np.all(WORLD.log_prob(outside) == -np.inf)
    assert np.isnan(WORLD.log_prob(np.array([[np.nan, 20, 1, 10]])))[0]


def test_latent_map_round_trips_and_sampling_is_seeded():
    X = WORLD.sample(1000, 4)
    Z, _ = to_latent(X)
    np.testing.assert_allclose(from_latent(Z), X, rtol=1e-12)
    np.testing.assert_array_equal(WORLD.sample(50, 7), WORLD.sample(50, np.random.default_rng(7)))


def _calibration(X: np.ndarray) -> dict[str, float]:
    e, c, lat, d = X.T
    diff = np.percentile(e - c, [5, 25, 50, 75, 95])
    thw = np.percentile(d / e, [5, 50, 95])
    return {
        "distance mean": d.mean(), "distance sd": d.std(), "cutin_speed mean": c.mean(), "cutin_speed sd": c.std(),
        "ego_speed mean": e.mean(), "ego_speed sd": e.std(), "corr(cutin, ego)": np.corrcoef(c, e)[0, 1],
        "corr(distance, ego)": np.corrcoef(d, e)[0, 1],
        **{f"ego-cutin p{p}": v for p, v in zip((5, 25, 50, 75, 95), diff)},
        **{f"headway p{p}": v for p, v in zip((5, 50, 95), thw)}, "lateral p50": np.median(lat),
    }  # fmt: skip


def test_calibration_statistics_against_data_md():
    stats_ = _calibration(WORLD.sample(1_000_000, 5))
    print("\nstatistic               world   data.md")
    for k, target in TARGETS.items():
        print(f"{k:22s} {stats_[k]:7.2f}   {target:7.2f}")
    for k in ("distance mean", "cutin_speed mean", "ego_speed mean", "distance sd", "ego_speed sd"):
        assert stats_[k] == pytest.approx(TARGETS[k], rel=0.1), k
    assert stats_["cutin_speed sd"] == pytest.approx(TARGETS["cutin_speed sd"], rel=0.15)
    assert abs(stats_["corr(cutin, ego)"] - 0.84) < 0.05
    assert abs(stats_["corr(distance, ego)"] - 0.28) < 0.08
    assert stats_["ego-cutin p75"] < 1.0  # most cut-ins faster than the ego
    assert 0.55 <= stats_["lateral p50"] <= 0.75


def test_bundled_file_is_regenerated(tmp_path):
    out = tmp_path / "cutins.csv"
    assert main(["data", "synthetic", "--n", str(BUNDLED_N), "--seed", str(BUNDLED_SEED), "--out", str(out)]) == 0
    assert_regenerated(out, BUNDLED_CSV)
    df = bundled()
    assert list(df.columns) == list(PARAM_NAMES) and len(df) == 2916


def test_metadata_matches_the_bundled_file_and_holds_the_true_risk():
    meta = json.loads(BUNDLED_META.read_text())
    assert meta["data"]["sha256"] == hashlib.sha256(BUNDLED_CSV.read_bytes()).hexdigest()
    risk = meta["true_risk"]
    assert risk["n_runs"] >= 10_000_000
    assert risk["std_error"] / risk["probability"] < 0.02
    assert 3e-4 < risk["probability"] < 1e-2
    assert WORLD.true_probability == risk["probability"] and WORLD.true_std_error == risk["std_error"]
    print(f"\nentropy {WORLD.entropy:.4f} +- {WORLD.entropy_std_error:.4f} nats; "
          f"P = {WORLD.true_probability:.4e} +- {WORLD.true_std_error:.1e}")  # fmt: skip
    assert f"{WORLD.entropy:.3f}" == "9.940" and WORLD.entropy_std_error < 6e-4  # as quoted: 9.940 +- 0.0005
    with pytest.raises(ValueError, match="default"):
        _ = SyntheticWorld(truck_weight=0.5).true_probability


def test_true_risk_command_small_run_agrees_with_stored_value(tmp_path):
    out = tmp_path / "meta.json"
    assert main(["data", "true-risk", "--n-runs", "200000", "--seed", "11", "--chunk", "50000", "--out", str(out)]) == 0
    risk = json.loads(out.read_text())["true_risk"]
    assert risk["n_runs"] == 200_000
    assert abs(risk["probability"] - WORLD.true_probability) < 4 * risk["std_error"]


def test_data_synthetic_refuses_a_missing_folder(tmp_path, capsys):
    out = tmp_path / "nope" / "x.csv"
    assert main(["data", "synthetic", "--n", "10", "--seed", "0", "--out", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not out.parent.exists()


@pytest.mark.slow
def test_true_risk_recomputed_with_other_draws():
    from scenario_risk.data.true_risk import crude_monte_carlo

    r = crude_monte_carlo(WORLD, 3_000_000, seed=99)
    se = math.hypot(r.std_error, WORLD.true_std_error)
    assert abs(r.probability - WORLD.true_probability) < 4 * se
    assert abs(r.entropy - WORLD.entropy) < 4 * math.hypot(r.entropy_std_error, WORLD.entropy_std_error)


def test_heavy_tailed_true_probabilities_are_found_again_from_fresh_draws():
    # the stored record (1e7 draws, seed 1) against 5e5 fresh draws (seed 99) of each preset, every driver
    import envs
    from scenario_risk import sampling
    from scenario_risk.data.heavy_tailed import PRESETS, LogStudentMixture
    from envs.scenarios import get_scenario

    valid = get_scenario("cut-in").is_valid
    for k, name in enumerate(PRESETS):
        world = LogStudentMixture.preset(name)
        X, _ = sampling.sample_valid(world, 500_000, np.random.default_rng([99, k]), valid)
        for d in ("fsm", "rss", "cc_human", "reg157"):
            p = float(envs.rollout(X, controller=d)["collision"].mean())
            se = np.hypot(np.sqrt(p * (1 - p) / len(X)), world.true_std_error_of(d))
            assert abs(p - world.true_probability_of(d)) < 4 * se, (name, d)
    with pytest.raises(ValueError, match="no true P stored"):
        LogStudentMixture.preset("log-t2").true_risk("idm")
