import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")  # pygame without a window (highway-env skips "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")


def random_cutins(rng: np.random.Generator, n: int) -> np.ndarray:
    """A mixed set of valid cut-ins (n, 4): collisions, near misses, harmless ones."""
    ego = rng.uniform(8.0, 40.0, n)
    cut = np.clip(ego + rng.normal(-3.0, 6.0, n), 0.0, None)
    lat = rng.uniform(0.15, 2.5, n)
    dist = rng.uniform(0.5, 60.0, n)
    return np.column_stack([ego, cut, lat, dist])


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
