"""The one-time notice before the simulation kernels compile: when it shows, and that it sees a cold cache."""

from __future__ import annotations

import io
import os
import subprocess
import sys

import numpy as np
import pytest

import envs
from envs import compile_notice


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_warm_kernels_need_no_notice():
    envs.rollout(np.array([[30.0, 20.0, 0.8, 12.0]]))
    assert compile_notice.uncompiled() == []


def test_notice_only_on_a_terminal_not_quiet_and_once(monkeypatch):
    monkeypatch.setattr(compile_notice, "_shown", False)
    monkeypatch.setattr(compile_notice, "uncompiled", lambda modules=None: ["envs.kernel.rollout_batch"])
    assert not compile_notice.notify_compile(stream=io.StringIO())  # not a terminal: silent
    assert not compile_notice.notify_compile(quiet=True, stream=_Terminal())
    term = _Terminal()
    assert compile_notice.notify_compile(stream=term) and "compiling the simulation kernels" in term.getvalue()
    assert not compile_notice.notify_compile(stream=_Terminal())  # once per process
    monkeypatch.setattr(compile_notice, "_shown", False)
    monkeypatch.setattr(compile_notice, "uncompiled", lambda modules=None: [])
    assert not compile_notice.notify_compile(stream=_Terminal())  # nothing to compile: nothing to say


def test_an_empty_disk_cache_is_seen_as_cold(tmp_path):
    code = "from envs.compile_notice import uncompiled; print(len(uncompiled()))"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert int(out.stdout) > 5  # every kernel function is missing from an empty cache


@pytest.mark.slow
def test_after_one_compile_a_new_process_finds_the_cache_warm(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    run = "import numpy as np, envs; envs.rollout(np.array([[30.0, 20.0, 0.8, 12.0]]))"
    subprocess.run([sys.executable, "-c", run], env=env, check=True)
    code = "from envs.compile_notice import uncompiled; print(uncompiled())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == "[]"
