"""A flow member for the trainers' one-step oracle tests: the study's masks and initialisation, moved away from
the near-identity start so that every path matters."""

from __future__ import annotations

import numpy as np
import torch

from scenario_risk.density import flow_model as M
from scenario_risk.density.flow_model import FlowSettings


def random_member(d: int, seed: int):
    """(layout, params (float64), flat mask of the trainable entries, input degrees) of one member in d dims."""
    layout = M._Layout(d, FlowSettings())
    rng = np.random.default_rng(seed)
    masks, degrees = M._member_masks(layout, rng)
    params = M._member_init(layout, masks, torch.Generator().manual_seed(seed))
    gen = torch.Generator().manual_seed(seed + 1)
    for layer, p in enumerate(params):
        for k, v in p.items():
            v += 0.3 * torch.randn(v.shape, dtype=torch.float64, generator=gen)
            if k in masks[layer]:
                v *= torch.from_numpy(masks[layer][k])
    flat_mask = np.concatenate(
        [masks[l].get(k, np.ones(s)).reshape(-1) for l in range(layout.L) for k, s in layout.shapes.items()]
    )
    return layout, params, flat_mask, degrees
