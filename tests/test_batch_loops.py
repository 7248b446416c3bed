"""The scenario kernels' batch loops are written once (envs.scenarios.common.batch_loops) and stay in numba's disk
cache: the key numba gives a cached closure (the pickle of its cells) is the same in every process
(docs/benchmarks/batch_loops_cache.txt), and it changes with the kernel's source."""

from __future__ import annotations

import subprocess
import sys

from envs.scenarios import SCENARIOS

LOOPS = ("rollout_batch", "reset_batch", "step_batch")

CELL_HASHES = """
import hashlib
from numba.core.serialize import dumps
from envs.scenarios import SCENARIOS
for name, spec in SCENARIOS.items():
    for loop in {loops!r}:
        f = getattr(spec.kernel, loop).py_func
        print(name, loop, hashlib.sha256(dumps(tuple(c.cell_contents for c in f.__closure__))).hexdigest())
"""


def test_every_kernel_has_the_one_set_of_batch_loops():
    for name, spec in SCENARIOS.items():
        for loop in LOOPS:
            f = getattr(spec.kernel, loop)
            assert f.py_func.__qualname__ == f"batch_loops.<locals>.{loop}", (name, loop)
            assert f.py_func.__module__ == "envs.scenarios.common"


def test_the_loops_cache_key_is_the_same_in_every_process():
    """A closure over a dispatcher would pickle with a uuid of its process: a cache miss in every process."""
    code = CELL_HASHES.format(loops=LOOPS)
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
            for _ in range(2)]
    assert runs[0] == runs[1]
    assert len(runs[0].splitlines()) == len(SCENARIOS) * len(LOOPS)
    keys = {line.split()[0]: line.split()[2] for line in runs[0].splitlines() if " rollout_batch " in line}
    profile = {keys[f"lead-braking-k{K}"] for K in (4, 8, 16)}  # one kernel module, one key
    assert len(profile) == 1
    assert len(set(keys.values())) == len(SCENARIOS) - 2  # every other kernel its own (its module, its source)
