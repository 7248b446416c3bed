"""The dimension-generic compiled inverse (flow_inverse_loops) against its oracles: the torch fixed-point inverse
`_flow_sample` on briefly fitted flows at d = 9, 12, 20 and other shapes, the generated inverse (flow_eval) at
d = 3, 4, and a round trip through the torch forward pass (x -> z recovers the base draws).

Tolerances: max |loops - oracle| <= 1e-12 x max |x| per flow (measured at most 8.2e-16 against torch, 3.2e-16
against flow_eval: the orders of the MADE sums differ); round trip |f(x) - z| <= 1e-10 x max |z| (measured at most
1.3e-15; looser: the forward pass is a second computation with its own rounding, and batch norm rescales)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from scenario_risk.density import FlowSettings, NormalizingFlow, fit_flows
from scenario_risk.density import flow_eval, flow_inverse_loops
from scenario_risk.density.flow_model import _conditioner

torch.set_num_threads(1)

REL_TOL = 1e-12


def _data(d: int, n: int, seed: int) -> np.ndarray:
    """A skewed, correlated sample (n, d): a flow fitted to it is far from the identity."""
    rng = np.random.default_rng(seed)
    Z = rng.normal(size=(n, d))
    Z[:, 0] = np.exp(0.7 * Z[:, 0])
    return Z @ rng.normal(size=(d, d)) + np.arange(d) * 3.0


def _brief(**kw) -> FlowSettings:
    return FlowSettings(n_init=1, max_iter=20, patience=5, **kw)


# (d, settings): the study's architecture at d = 9, 12, 20 and other shapes (layers, width, blocks)
_CASES = [
    (9, _brief()),
    (12, _brief()),
    (20, _brief()),
    (12, _brief(n_layers=3, hidden_factor=3, n_blocks=1)),
    (10, _brief(n_layers=5, hidden_factor=1, n_blocks=3)),
    (3, _brief()),
    (4, _brief(n_layers=3, hidden_factor=3, n_blocks=3)),
    (1, _brief()),
]
_IDS = [f"d{d}-L{s.n_layers}-H{s.hidden_factor}d-B{s.n_blocks}" for d, s in _CASES]


@pytest.fixture(scope="module")
def flows() -> list[NormalizingFlow]:
    return [fit_flows([_data(d, 200, i)], [i], settings=s, trainer="torch")[0] for i, (d, s) in enumerate(_CASES)]


def _forward(flow: NormalizingFlow, X: np.ndarray) -> np.ndarray:
    """z = f(x) through the torch math (flow_model's conditioner, batch norm in evaluation mode)."""
    n_blocks = sum(1 for k in flow.params_[0] if k.startswith("w") and k.endswith("a"))
    x = torch.as_tensor(X[None], dtype=torch.float64)
    with torch.no_grad():
        for layer, p in enumerate(flow.params_):
            a, shift = _conditioner(p, x, None, n_blocks)
            y = (torch.sigmoid(a) + 1e-3) * x + shift
            mean, var = flow.running_[:, layer, 0], flow.running_[:, layer, 1]
            w = torch.nn.functional.softplus(p["bn_w"]) + 1e-5
            x = (y - mean) / torch.sqrt(var + 1e-5) * w + p["bn_b"]
    return x[0].numpy()


@pytest.mark.parametrize("case", range(len(_CASES)), ids=_IDS)
def test_loops_equal_the_torch_inverse(flows, case: int) -> None:
    flow = flows[case]
    z = np.random.default_rng(case).standard_normal((300, flow.d_))  # several tiles, the last one partial
    got = flow_inverse_loops.sample_from_base(flow._loops_state(), z)
    ref = flow._sample_torch(z)
    assert np.isfinite(got).all()
    assert np.abs(got - ref).max() <= REL_TOL * np.abs(ref).max()


@pytest.mark.parametrize("case", [i for i, (d, _) in enumerate(_CASES) if d <= 4], ids=lambda i: _IDS[i])
def test_loops_equal_the_generated_inverse(flows, case: int) -> None:
    flow = flows[case]
    z = np.random.default_rng(100 + case).standard_normal((300, flow.d_))
    got = flow_inverse_loops.sample_from_base(flow._loops_state(), z)
    ref = flow_eval.sample_from_base(flow._eval_state(), z)
    assert np.abs(got - ref).max() <= REL_TOL * np.abs(ref).max()


@pytest.mark.parametrize("case", [0, 2, 4], ids=lambda i: _IDS[i])
def test_forward_pass_recovers_the_base_draws(flows, case: int) -> None:
    flow = flows[case]
    z = np.random.default_rng(200 + case).standard_normal((300, flow.d_))
    x = flow_inverse_loops.sample_from_base(flow._loops_state(), z)
    assert np.abs(_forward(flow, x) - z).max() <= 1e-10 * np.abs(z).max()


def test_sample_at_d12_takes_the_loops(flows, monkeypatch) -> None:
    flow = flows[1]
    assert flow.d_ == 12
    ref = flow._sample_torch(np.random.default_rng(7).standard_normal((500, 12)))  # sample's only rng call
    monkeypatch.setattr(flow_eval, "sample_from_base", None)  # the generated path must not run at d = 12
    got = flow.sample(500, 7)
    assert np.abs(got - ref).max() <= REL_TOL * np.abs(ref).max()
    assert flow._loops_cache[0] is flow.params_


def test_results_do_not_depend_on_the_tile(flows) -> None:
    flow = flows[2]
    z = np.random.default_rng(9).standard_normal((200, flow.d_))
    whole = flow_inverse_loops.sample_from_base(flow._loops_state(), z)
    one = np.vstack([flow_inverse_loops.sample_from_base(flow._loops_state(), z[i : i + 1]) for i in (0, 77, 199)])
    assert np.array_equal(one, whole[[0, 77, 199]])
