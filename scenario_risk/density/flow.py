"""The study's normalizing flow (a masked autoregressive flow) as an estimator: `NormalizingFlow` (fit, log_prob,
sample), and `fit_flows`, which fits many at once, as many independent members of one batched training run.

The parts: flow_model (the settings, the parameters and the torch math of the density and its inverse),
flow_training (the members, the batched torch trainer and the early-stopping protocol), flow_numba_trainer with
flow_kernels (the generated CPU trainer, the default on the CPU up to d = COMPILED_MAX_D), flow_loop_trainer (the
same CPU training as dimension-generic loops, compiled once for every d; the default above), flow_eval (the compiled
sampler).

Sampling on the CPU runs a compiled sequential inverse (one conditioner per layer instead of torch's d fixed-point
passes): flow_eval's generated code up to d = COMPILED_MAX_D, flow_inverse_loops' generic loops above (its compile
does not grow with d). `_flow_sample` stays as their oracle (and the path on other devices): the same base draws
give the same samples to float64 rounding (tests: at most 1e-12 of the largest coordinate, measured <= 1e-15).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from scenario_risk.density import flow_eval, flow_inverse_loops
from scenario_risk.density.base import Density, as_generator, check_count, check_query
from scenario_risk.density.flow_model import _BN_EPS, FlowSettings, _bn_weight, _flat, _flow_log_prob, _flow_sample
from scenario_risk.density.flow_training import COMPILED_MAX_D, FittedFlow, train_flows
from scenario_risk.errors import InputError

__all__ = ["NormalizingFlow", "FlowSettings", "fit_flows"]

_EVAL_CHUNK = 1 << 13  # query rows per evaluation chunk: bounded memory; 8192 rows stay in cache (faster)


def fit_flows(
    datasets: Sequence[np.ndarray],
    seeds: Sequence[int],
    *,
    settings: FlowSettings | None = None,
    device: str | torch.device = "cpu",
    max_members: int | None = None,
    trainer: str = "auto",
    progress: bool = False,
) -> list[NormalizingFlow]:
    """Fit one normalizing flow per data set, all in one batched training run.

    Every data set gets ``settings.n_init`` independent members (K = n_init x len(datasets) in all), each with
    its own initialisation, permutations, dropout noise, early stopping (patience on its own validation
    log-likelihood) and best parameters; a data set's 80/20 split is shared by its members, and the member best
    on validation is returned. Data sets may differ in size (rows are padded and masked) but share d.

    Args:
        datasets: data sets, each (n_k, d) with n_k >= max(5, d + 2), finite, no constant column.
        seeds: one int per data set: the split, the initialisations and the permutations derive from it.
        settings: architecture and protocol (default: the study's).
        device: torch device for training and evaluation ("cpu", "cuda", ...).
        max_members: train at most this many members per batched run (memory bound; rounded down to whole data
            sets); None: all in one run.
        trainer: "torch" (one batched torch model on ``device``), "numba" (a fused per-member CPU kernel with a
            hand-derived backward pass, members in parallel threads, no padding), "loops" (the same CPU training as
            "numba", dropout masks included, written as dimension-generic loops: compiled once for every d,
            flow_loop_trainer; equal to "numba" to rounding), or "auto". All run the same model, split,
            initialisation and protocol; only torch's dropout noise stream differs. "auto": on the CPU numba up to
            d = COMPILED_MAX_D and loops above it (both measured much faster than torch: no per-operation
            overhead, members in parallel; the generated code is the faster one but takes too long to compile
            above d = 4, flow_training.COMPILED_MAX_D), torch on other devices.
        progress: a progress bar on stderr while training (only on a terminal): members trained, and the
            iteration the running ones have reached.

    Returns: fitted `NormalizingFlow` objects in the order of ``datasets``. The same (datasets, seeds, settings,
    max_members, device) gives the same models.
    """
    settings = FlowSettings() if settings is None else settings
    fitted = train_flows(datasets, seeds, settings=settings, device=device, max_members=max_members, trainer=trainer,
                         progress=progress)
    return [NormalizingFlow._from_state(settings, f) for f in fitted]


class NormalizingFlow(Density):
    """The study's masked autoregressive flow (see the module docstring), fitted with the study's protocol.

    Args (stored verbatim; the defaults are the study's): seed (split, initialisations, permutations, dropout),
    device (torch device for training and evaluation), n_layers, hidden_factor, n_blocks, dropout, bn_momentum,
    val_fraction, lr, max_iter, patience, n_init, dtype (training precision; evaluation is float64).

    Learned state: ``d_``, ``val_log_likelihood_`` (mean validation log-likelihood of the chosen member [nats]),
    ``init_val_log_likelihoods_`` (n_init,), ``n_iter_`` (iterations run), ``best_iter_``, ``init_n_iter_``
    (n_init,) iterations run by every initialisation. The estimator conventions (get_params, set_params, clone,
    score) are those of `scenario_risk.density.base.Estimator`.
    To fit many flows in one batched run use `fit_flows`.
    """

    def __init__(
        self,
        seed: int = 0,
        device: str = "cpu",
        *,
        n_layers: int = 4,
        hidden_factor: int = 2,
        n_blocks: int = 2,
        dropout: float = 0.2,
        bn_momentum: float = 0.05,
        val_fraction: float = 0.2,
        lr: float = 1e-3,
        max_iter: int = 5000,
        patience: int = 100,
        n_init: int = 4,
        dtype: str = "float32",
    ) -> None:
        self.seed = seed
        self.device = device
        self.n_layers = n_layers
        self.hidden_factor = hidden_factor
        self.n_blocks = n_blocks
        self.dropout = dropout
        self.bn_momentum = bn_momentum
        self.val_fraction = val_fraction
        self.lr = lr
        self.max_iter = max_iter
        self.patience = patience
        self.n_init = n_init
        self.dtype = dtype

    def settings(self) -> FlowSettings:
        """The validated architecture and protocol of this estimator."""
        return FlowSettings(**{name: getattr(self, name) for name in FlowSettings.__dataclass_fields__})

    def fit(self, X: np.ndarray, progress: bool = False) -> NormalizingFlow:
        """Fit on samples X (n, d); returns self. progress: a progress bar on stderr (only on a terminal)."""
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise InputError(f"NormalizingFlow seed: expected an int, got {self.seed!r}")
        (fitted,) = fit_flows([X], [self.seed], settings=self.settings(), device=self.device, progress=progress)
        self.__dict__.update({k: v for k, v in fitted.__dict__.items() if k.endswith("_")})
        return self

    @classmethod
    def _from_state(cls, settings: FlowSettings, fitted: FittedFlow) -> NormalizingFlow:
        """A fitted estimator with the constructor parameters of settings and the learned state of fitted."""
        flow = cls(seed=fitted.seed, device=str(fitted.device),
                   **{k: getattr(settings, k) for k in settings.__dataclass_fields__})
        flow.params_, flow.running_ = fitted.params, fitted.running
        flow.d_ = fitted.d
        flow.degrees_ = fitted.degrees
        flow.val_log_likelihood_ = fitted.val_log_likelihood
        flow.init_val_log_likelihoods_ = fitted.init_val_log_likelihoods
        flow.init_n_iter_ = fitted.init_n_iter
        flow.n_iter_, flow.best_iter_ = fitted.n_iter, fitted.best_iter
        return flow

    def _check_fitted(self) -> None:
        if not hasattr(self, "params_"):
            raise InputError("NormalizingFlow: call fit(X) before log_prob or sample")

    def log_prob(self, X: np.ndarray) -> np.ndarray:
        """Log-density [nats] at X (m, d), evaluation mode, float64; shape (m,)."""
        self._check_fitted()
        X = check_query(X, self.d_)
        if not X.flags.writeable:  # torch cannot share a read-only buffer (pandas copy-on-write arrays are)
            X = X.copy()
        out = np.empty(X.shape[0])
        with torch.no_grad():
            for s in range(0, X.shape[0], _EVAL_CHUNK):
                x = torch.as_tensor(X[None, s : s + _EVAL_CHUNK], dtype=torch.float64, device=self.running_.device)
                lp, _ = _flow_log_prob(self.params_, self.running_, x)
                out[s : s + _EVAL_CHUNK] = lp[0].cpu().numpy()
        return out

    def sample(self, n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """n draws (n, d): standard-normal base draws from rng pushed through the inverse flow.

        On the CPU up to d = COMPILED_MAX_D the generated compiled inverse (flow_eval) runs, above it the
        dimension-generic compiled loops (flow_inverse_loops: one compile for every shape); both equal the torch
        inverse `_flow_sample` (kept as the tests' oracle, and the path on other devices) to float64 rounding."""
        self._check_fitted()
        n = check_count(n)
        z = as_generator(rng).standard_normal((n, self.d_))
        if self.running_.device.type == "cpu":
            if self.d_ <= COMPILED_MAX_D:
                return flow_eval.sample_from_base(self._eval_state(), z)
            return flow_inverse_loops.sample_from_base(self._loops_state(), z)
        return self._sample_torch(z)

    def _sample_torch(self, z: np.ndarray) -> np.ndarray:
        """The torch inverse at base draws z (n, d), chunked."""
        n = z.shape[0]
        out = np.empty((n, self.d_))
        with torch.no_grad():
            for s in range(0, n, _EVAL_CHUNK):
                zt = torch.as_tensor(z[None, s : s + _EVAL_CHUNK], dtype=torch.float64, device=self.running_.device)
                out[s : s + _EVAL_CHUNK] = _flow_sample(self.params_, self.running_, zt)[0].cpu().numpy()
        return out

    def _loops_state(self) -> tuple:
        """flow_inverse_loops' arguments for the fitted parameters (built once per fit, kept with them)."""
        cached = self.__dict__.get("_loops_cache")
        if cached is not None and cached[0] is self.params_:
            return cached[1]
        with torch.no_grad():
            layers = [{k: v[0].cpu().numpy() for k, v in p.items()} for p in self.params_]
            bn_w = torch.cat([_bn_weight(p).reshape(1, -1) for p in self.params_]).cpu().numpy()
            mean, var = self.running_[0, :, 0, 0], self.running_[0, :, 1, 0]  # (L, d) each
            sd = torch.sqrt(var + _BN_EPS).cpu().numpy()
            mean = mean.cpu().numpy()
        state = flow_inverse_loops.inverse_state(layers, bn_w, sd, mean, np.asarray(self.degrees_))
        self._loops_cache = (self.params_, state)
        return state

    def _eval_state(self) -> tuple:
        """The compiled kernels' arguments for the fitted parameters (built once per fit, kept with them)."""
        cached = self.__dict__.get("_eval_cache")
        if cached is not None and cached[0] is self.params_:
            return cached[1]
        with torch.no_grad():
            theta = torch.cat([t.reshape(-1) for t in _flat(self.params_)]).cpu().numpy()
            bn_w = torch.cat([_bn_weight(p).reshape(1, -1) for p in self.params_]).cpu().numpy()
            bn_b = torch.cat([p["bn_b"].reshape(1, -1) for p in self.params_]).cpu().numpy()
            mean, var = self.running_[0, :, 0, 0], self.running_[0, :, 1, 0]  # (L, d) each
            sd = torch.sqrt(var + _BN_EPS).cpu().numpy()
            mean = mean.cpu().numpy()
        n_blocks = sum(1 for k in self.params_[0] if k.startswith("w") and k.endswith("a"))
        H = self.params_[0]["w_in"].shape[-1]
        state = flow_eval.eval_state(theta, bn_w, bn_b, sd, mean, np.asarray(self.degrees_), H, n_blocks)
        self._eval_cache = (self.params_, state)
        return state
