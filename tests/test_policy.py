"""`--policy module:attribute`: load_policy's errors, and a user's IDM file driving `scenario-risk assess`."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from scenario_risk.errors import InputError
from scenario_risk.policy import load_policy

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["--density", "kde", "--n-mc", "2000", "--n-critical", "50", "--n-is", "2000", "--method", "adaptive", "--bootstrap", "0", "--quiet",
         "--json"]

IDM_FILE = textwrap.dedent('''
    import numpy as np

    class IDM:
        """Intelligent Driver Model on the cut-in observation; a batched policy."""
        def __init__(self, v0=33.0, T=1.5, s0=2.0, a=1.5, b=3.0):
            self.v0, self.T, self.s0, self.a, self.b = v0, T, s0, a, b

        def act(self, obs):
            gap, lateral_gap, dx, v, v_other = obs[:, 0], obs[:, 1], obs[:, 2], obs[:, 3], obs[:, 4]
            ahead = (dx > 0) & (lateral_gap < 1.0)
            s_star = self.s0 + np.maximum(0.0, v * self.T + v * (v - v_other) / (2 * np.sqrt(self.a * self.b)))
            interaction = np.where(ahead, (s_star / np.maximum(gap, 0.1)) ** 2, 0.0)
            return (self.a * (1 - (v / self.v0) ** 4 - interaction))[:, None]

    idm = IDM()

    def make_idm():
        return IDM(v0=30.0)

    def needs_args(v0):
        return IDM(v0)

    class NoAct:
        pass

    class WrongShape:
        def act(self, obs):
            return np.zeros((obs.shape[0], 3))
    ''')


@pytest.fixture()
def policy_dir(tmp_path, monkeypatch):
    (tmp_path / "mypolicy.py").write_text(IDM_FILE)
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    sys.modules.pop("mypolicy", None)


def test_object_class_and_factory_all_load(policy_dir):
    from envs.fsm import FSM

    assert type(load_policy("mypolicy:IDM")).__name__ == "IDM"
    assert load_policy("mypolicy:idm") is sys.modules["mypolicy"].idm
    assert load_policy("mypolicy:make_idm").v0 == 30.0
    assert isinstance(load_policy("envs.fsm:FSM"), FSM)
    assert type(load_policy(str(policy_dir / "mypolicy.py") + ":IDM")).__name__ == "IDM"


@pytest.mark.parametrize("spec, needle", [
    ("mypolicy", "expected module:attribute"),
    ("mypolicy:IDM:x", "expected module:attribute"),
    ("no_such_module_xyz:IDM", "no module named 'no_such_module_xyz'"),
    ("mypolicy:Nope", "has no attribute 'Nope'"),
    ("mypolicy:NoAct", "has no act(obs) method"),
    ("mypolicy:needs_args", "needs arguments"),
    ("mypolicy:WrongShape", "returned shape (2, 3)"),
    ("numpy:pi", "has no act(obs) method"),
])  # fmt: skip
def test_each_mistake_gets_its_own_message(policy_dir, spec, needle):
    with pytest.raises(InputError) as info:
        load_policy(spec)
    assert needle in str(info.value) and "\n" not in str(info.value)


def _assess(args, cwd, subprocess_run=False, budget=SMALL):
    """`scenario-risk assess` in folder cwd: as a user runs it (subprocess_run) or in this process (quicker);
    budget: the options before args (default the small test budget)."""
    if subprocess_run:
        env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
        return subprocess.run([sys.executable, "-m", "scenario_risk", "assess", *budget, *args], capture_output=True,
                              text=True, cwd=cwd, env=env)
    import contextlib
    import io
    import os
    import types

    from scenario_risk.cli import main

    out, err, here = io.StringIO(), io.StringIO(), os.getcwd()
    sys.modules.pop("mypolicy", None)
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(["assess", *budget, *args])
    finally:
        os.chdir(here)
        sys.modules.pop("mypolicy", None)
    return types.SimpleNamespace(returncode=rc, stdout=out.getvalue(), stderr=err.getvalue())


def test_assess_with_a_users_idm_file_equals_the_python_api(policy_dir):
    proc = _assess(["--policy", "mypolicy:IDM"], policy_dir, subprocess_run=True)  # as a user runs it
    assert proc.returncode == 0, proc.stderr
    cli = json.loads(proc.stdout)
    assert cli["policy"] == "mypolicy:IDM" and "true_probability" not in cli  # the world's true P is the FSM's

    from scenario_risk import KDE, Assessor
    from scenario_risk.data import bundled

    IDM = load_policy("mypolicy:IDM").__class__
    est = Assessor(policy=IDM()).estimate(KDE().fit(bundled().to_numpy()), n_mc=2000, n_critical=50, n_is=2000,
                                          method="adaptive", seed=0)
    assert cli["probability"] == est.probability and cli["collisions_is"] == est.collisions_is


def test_the_fsm_named_as_a_policy_gives_the_default_estimate_exactly(tmp_path):
    named = _assess(["--policy", "envs.fsm:FSM"], tmp_path)
    default = _assess([], tmp_path)
    assert named.returncode == 0 and default.returncode == 0, named.stderr + default.stderr
    a, b = json.loads(named.stdout), json.loads(default.stdout)
    assert a["probability"] == b["probability"] and a["std_error"] == b["std_error"]


def test_bad_policy_on_the_command_line_is_one_line_exit_2(policy_dir):
    proc = _assess(["--policy", "mypolicy:Nope"], policy_dir, subprocess_run=True)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("scenario-risk assess: error: --policy")
    assert proc.stdout == ""


def test_the_readme_idm_example_runs_as_written(tmp_path):
    import re

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"```python\n# mypolicy.py\n(.*?)```", text, re.S)
    assert block, "README lost its mypolicy.py example"
    (tmp_path / "mypolicy.py").write_text(block.group(1))
    proc = _assess(["--policy", "mypolicy:IDM"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["policy"] == "mypolicy:IDM" and 0 < summary["probability"] < 1


@pytest.mark.slow  # 132 627 runs of a Python policy through the vector env: about a minute
def test_the_documented_idm_figure_is_what_the_command_prints(tmp_path):
    """docs/controller.md quotes `assess --density kde --policy mypolicy:IDM` (raw output kept in docs/benchmarks):
    the same call today gives the same P to the printed digits (the bootstrap, left out here, re-weights the same
    runs and does not move P)."""
    import re

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    (tmp_path / "mypolicy.py").write_text(re.search(r"```python\n# mypolicy.py\n(.*?)```", text, re.S).group(1))
    quoted = re.search(r"P\(collision\) per cut-in = ([0-9.]+)",
                       (ROOT / "docs/benchmarks/readme_policy_idm.txt").read_text(encoding="utf-8")).group(1)
    assert f"`P(collision) per cut-in = {quoted}`" in (ROOT / "docs/controller.md").read_text(encoding="utf-8")
    proc = _assess(["--density", "kde", "--policy", "mypolicy:IDM"], tmp_path,
                   budget=["--bootstrap", "0", "--quiet", "--json"])
    assert proc.returncode == 0, proc.stderr
    assert f"{json.loads(proc.stdout)['probability']:.{len(quoted) - 2}f}" == quoted


def test_the_policy_check_uses_the_scenarios_own_observation():
    """check_policy calls the policy on the scenario's observation: 8 columns in lead braking, 7 in the cut-in."""
    from scenario_risk.errors import InputError
    from scenario_risk.policy import check_policy

    class EightColumns:
        def act(self, obs):
            assert obs.shape[1] == 8
            return np.zeros((len(obs), 1))

    check_policy(EightColumns(), "eight", scenario="lead-braking")
    check_policy(EightColumns(), "eight", scenario="cut-out")
    with pytest.raises(InputError, match=r"shape \(2, 7\)"):
        check_policy(EightColumns(), "eight", scenario="cut-in")


BOOM_FILE = textwrap.dedent('''
    import numpy as np

    class Boom:
        """Brakes gently, then fails on its 12th step of every batch."""
        def reset(self, n):
            self.calls = 0

        def act(self, obs):
            self.calls += 1
            if self.calls == 12:
                raise RuntimeError("sensor fault\\nsecond line")
            return np.full((len(obs), 1), -1.0)

    class NaNs:
        def act(self, obs):
            return np.full((len(obs), 1), np.nan if obs[0, 3] < 29.95 else -1.0)
    ''')


def test_a_guarded_policy_names_itself_and_the_step_and_keeps_the_cause():
    import pickle

    import envs
    from envs.fsm import FSM
    from scenario_risk.errors import PolicyError
    from scenario_risk.policy import GuardedPolicy

    namespace: dict = {}
    exec(BOOM_FILE, namespace)
    guarded = GuardedPolicy(namespace["Boom"](), "brake:Boom")
    X = np.array([[30.0, 20.0, 0.8, 12.0], [25.0, 25.0, 1.0, 30.0]])
    with pytest.raises(PolicyError) as info:
        envs.rollout(X, controller=guarded)
    assert str(info.value) == "--policy brake:Boom raised at step 12: RuntimeError: sensor fault"
    assert isinstance(info.value.__cause__, RuntimeError)
    with pytest.raises(PolicyError, match="^--policy p:NaNs returned non-finite accelerations at step 2$"):
        envs.rollout(X, controller=GuardedPolicy(namespace["NaNs"](), "p:NaNs"), scenario="cut-in")
    # the oracle: the FSM guarded is the FSM (same early termination, same outcomes), and it pickles (Dask)
    fsm = GuardedPolicy(FSM(), "envs.fsm:FSM")
    assert fsm.never_accelerates and pickle.loads(pickle.dumps(fsm)).spec == "envs.fsm:FSM"
    for scenario in ("cut-in", "lead-braking"):
        Y = np.array([[30.0, 20.0, 0.8, 12.0], [25.0, 12.0, 6.0, 25.0]]) if scenario == "cut-in" else \
            np.array([[25.0, 12.0, 6.0, 25.0], [30.0, 40.0, 2.0, 30.0]])
        plain, wrapped = envs.rollout(Y, controller=FSM(), scenario=scenario), envs.rollout(Y, controller=fsm,
                                                                                          scenario=scenario)
        for key in plain:
            np.testing.assert_array_equal(plain[key], wrapped[key])


@pytest.mark.parametrize("command", [["assess", *SMALL], ["compare", "--scenario", "cut-in", "--drivers",
                                                          "fsm,cc_human", "--quiet"]])
def test_a_policy_raising_mid_run_is_one_line_and_traceback_shows_it_whole(tmp_path, command):
    (tmp_path / "brake.py").write_text(BOOM_FILE)
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "PYTHONDONTWRITEBYTECODE": "1"}
    argv = [sys.executable, "-m", "scenario_risk", *command, "--policy", "brake:Boom", "--out", str(tmp_path / "out")]
    proc = subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path, env=env)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"scenario-risk {command[0]}: error: --policy brake:Boom raised at step 12: RuntimeError: sensor fault "
        "(--traceback shows where)"]
    assert proc.stdout == "" and sorted(p.name for p in tmp_path.iterdir()) == ["brake.py"]  # nothing written
    proc = subprocess.run([*argv, "--traceback"], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert proc.returncode == 1 and proc.stderr.startswith("Traceback"), proc.stderr
    assert 'brake.py", line 12, in act' in proc.stderr and "RuntimeError: sensor fault" in proc.stderr
    assert proc.stderr.strip().endswith("PolicyError: --policy brake:Boom raised at step 12: RuntimeError: sensor "
                                        "fault")
