"""Your own controller for the ego: load a batched policy named `module:attribute` (the `--policy` option).

A batched policy has `act(obs) -> actions`: obs (n, 7) float64 (envs.observation.OBS_FIELDS), actions (n, 1) ego
accelerations [m/s^2] (clipped to [-10, 10] by the env), and optionally `reset(n)` before each batch of n runs.
The attribute may be such an object, or a class or zero-argument factory that returns one. The commands run it
wrapped in a `GuardedPolicy`, so that a failure mid-run is one line naming the policy and the step.
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
from typing import Any

from scenario_risk.errors import InputError, PolicyError


def load_policy(spec: str, *, check: bool = True, scenario: str = "cut-in") -> Any:
    """The batched policy named by spec = "module:attribute" (module importable, or a path "dir/file.py:attr").

    The current folder is searched first, as `python -m` does, so a file mypolicy.py beside you is found as
    "mypolicy:IDM". check: call the policy once on two observations of `scenario` and check its answer.

    Raises InputError naming what is wrong: the spec's form, a module that cannot be imported, a missing
    attribute, a factory that fails or needs arguments, an object without act(obs), or actions of the wrong shape.

    >>> load_policy("envs.fsm:FSM").__class__.__name__
    'FSM'
    """
    if not isinstance(spec, str) or spec.count(":") != 1 or not all(spec.split(":")):
        raise InputError(f"--policy {spec!r}: expected module:attribute, e.g. mypolicy:IDM or envs.fsm:FSM")
    module_name, attr = spec.split(":")
    module = _import(spec, module_name)
    target = module
    for part in attr.split("."):
        if not hasattr(target, part):
            public = sorted(n for n in vars(module) if not n.startswith("_"))
            raise InputError(f"--policy {spec!r}: module {module.__name__} has no attribute {attr!r}"
                             f" (it has: {', '.join(public[:12]) or 'nothing public'})")
        target = getattr(target, part)
    policy = _instantiate(spec, target)
    if not callable(getattr(policy, "act", None)):
        raise InputError(f"--policy {spec!r}: {type(policy).__name__} has no act(obs) method; a batched policy "
                         "needs act(obs (n, 7)) -> (n, 1) accelerations [m/s^2] and optionally reset(n)")
    if check:
        check_policy(policy, spec, scenario)
    return policy


def _import(spec: str, module_name: str):
    folder = os.getcwd()
    if module_name.endswith(".py") or os.sep in module_name:
        path = os.path.abspath(module_name)
        if not os.path.isfile(path):
            raise InputError(f"--policy {spec!r}: no such file {module_name}")
        folder, file = os.path.split(path)
        module_name = os.path.splitext(file)[0]
    sys.path.insert(0, folder)  # for the import only: the user's folder first, as `python -m` does
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            raise InputError(f"--policy {spec!r}: no module named {exc.name!r} (looked in {folder} and the "
                             "installed packages)") from None
        raise InputError(f"--policy {spec!r}: importing {module_name} failed: {exc}") from None
    except Exception as exc:  # the user's module raised while being imported
        raise InputError(f"--policy {spec!r}: importing {module_name} failed: "
                         f"{type(exc).__name__}: {exc}") from exc
    finally:
        sys.path.remove(folder)


def _instantiate(spec: str, target: Any) -> Any:
    if not (inspect.isclass(target) or (callable(target) and not hasattr(target, "act"))):
        return target
    try:
        inspect.signature(target).bind()
    except TypeError:
        raise InputError(f"--policy {spec!r}: {getattr(target, '__name__', target)} needs arguments; name an object,"
                         " a class or a factory that takes none") from None
    except ValueError:
        pass  # no signature to inspect (a builtin): just try
    try:
        return target()
    except Exception as exc:
        raise InputError(f"--policy {spec!r}: creating the policy failed: {type(exc).__name__}: {exc}") from exc


def check_policy(policy: Any, spec: str = "policy", scenario: str = "cut-in") -> None:
    """Call reset(2) and act on two observations of the scenario's first state; InputError unless (2, 1) finite."""
    import importlib

    import numpy as np

    import envs  # noqa: F401
    from envs.scenarios import get_scenario

    scenario_spec = get_scenario(scenario)
    module, cls = scenario_spec.vector_entry_point.split(":")
    venv = getattr(importlib.import_module(module), cls)(num_envs=2)
    obs, _ = venv.reset(options={"params": np.array(scenario_spec.check_params)})
    k = obs.shape[1]
    try:
        if hasattr(policy, "reset"):
            policy.reset(2)
        actions = policy.act(obs)
    except Exception as exc:
        raise InputError(f"--policy {spec!r}: act(obs) failed on observations of shape (2, {k}): "
                         f"{type(exc).__name__}: {exc}") from exc
    shape = np.shape(actions)
    if shape not in ((2, 1), (2,)):
        raise InputError(f"--policy {spec!r}: act(obs (2, {k})) returned shape {shape}; expected (2, 1) "
                         "accelerations [m/s^2]")
    try:
        finite = bool(np.isfinite(np.asarray(actions, dtype=float)).all())
    except (TypeError, ValueError):
        finite = False
    if not finite:
        raise InputError(f"--policy {spec!r}: act(obs) returned non-finite or non-numeric accelerations")


class GuardedPolicy:
    """A loaded batched policy that, when it fails mid-run, says so in one line: a PolicyError naming the policy
    (its spec) and the step, with the policy's own exception as the cause (`--traceback` shows it whole).

    The step counts act calls since the latest reset(n) (one per 0.1 s of the runs, from 1). Actions of the wrong
    shape or not finite are refused the same way. Everything else (never_accelerates, the FSM's early
    termination, attributes) is the wrapped policy's; the wrapper is picklable when the policy is.

    >>> guarded = GuardedPolicy(load_policy("envs.fsm:FSM"), "envs.fsm:FSM")
    >>> guarded.never_accelerates, guarded.policy.__class__.__name__
    (True, 'FSM')
    """

    def __init__(self, policy: Any, spec: str) -> None:
        self.policy = policy
        self.spec = spec
        self.step = 0

    @property
    def never_accelerates(self) -> bool:
        """Whether the wrapped policy never speeds up (the FSM, envs.drivers.Driver): early termination is safe."""
        from envs.fsm import FSM

        return isinstance(self.policy, FSM) or bool(getattr(self.policy, "never_accelerates", False))

    def reset(self, n: int) -> None:
        self.step = 0
        if hasattr(self.policy, "reset"):
            try:
                self.policy.reset(n)
            except Exception as exc:
                raise PolicyError(f"--policy {self.spec} raised in reset({n}): {_what(exc)}") from exc

    def act(self, obs):
        import numpy as np

        self.step += 1
        try:
            actions = self.policy.act(obs)
        except Exception as exc:
            raise PolicyError(f"--policy {self.spec} raised at step {self.step}: {_what(exc)}") from exc
        n = len(obs)
        try:
            values = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            values = None
        if values is None or values.shape not in ((n, 1), (n,)):
            shape = "non-numeric actions" if values is None else f"shape {values.shape}"
            raise PolicyError(f"--policy {self.spec} returned {shape} at step {self.step}; expected ({n}, 1) "
                              "accelerations [m/s^2]")
        if not np.isfinite(values).all():
            raise PolicyError(f"--policy {self.spec} returned non-finite accelerations at step {self.step}")
        return actions

    def __getattr__(self, name: str) -> Any:
        if name == "policy":  # not set yet (unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.policy, name)


def _what(exc: BaseException) -> str:
    """An exception in one line: its type and the first line of its message."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def guarded_policy(spec: str, *, check: bool = True, scenario: str = "cut-in") -> GuardedPolicy:
    """load_policy(spec, check=, scenario=) wrapped in a GuardedPolicy: what the commands run."""
    return GuardedPolicy(load_policy(spec, check=check, scenario=scenario), spec)
