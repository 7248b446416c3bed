"""Comparing a regenerated bundled table with the bundled file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

# numpy's vectorised math takes CPU-specific code paths (AVX-512 among them) that may differ by a unit in the last
# place: on an AMD EPYC without AVX-512 (numpy 2.4.6) 2-5 % of the values regenerated from the bundled files'
# commands are one ulp off the files written by an earlier machine, and a profile coefficient computed from such values is off
# by up to 2e-16 of its column's largest magnitude. Byte for byte holds on a machine like the writer's.
MAX_ULP = 4


def assert_regenerated(out: Path, bundled: Path) -> None:
    """The table at `out` is the bundled one: the same bytes, or the same header, shape and integer columns and every
    float within MAX_ULP units in the last place of its column's largest magnitude."""
    if out.read_bytes() == bundled.read_bytes():
        return
    a, b = pd.read_csv(out), pd.read_csv(bundled)
    assert list(a.columns) == list(b.columns) and a.shape == b.shape
    assert out.read_text().splitlines()[0] == bundled.read_text().splitlines()[0]
    for c in a.columns:
        x, y = a[c].to_numpy(), b[c].to_numpy()
        if x.dtype.kind == "f" or y.dtype.kind == "f":
            x, y = x.astype(float), y.astype(float)
            np.testing.assert_allclose(x, y, rtol=0, atol=MAX_ULP * np.finfo(float).eps * np.abs(y).max(), err_msg=c)
        else:
            assert np.array_equal(x, y), c
