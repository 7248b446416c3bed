"""Figures of an assessment: where the simulated runs lie, where the collisions are, how the weights spread."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

# Parameter planes of the cut-in that show the collisions best: closing speed (ego_speed - cutin_speed, derived)
# against the gap, and the lateral speed against the ego speed.
CUT_IN_PLANES = (("distance", "closing_speed"), ("lateral_speed", "ego_speed"))


_SPEEDS = ("ego_speed", "cutin_speed", "lateral_speed", "closing_speed")


def _planes(runs: pd.DataFrame, planes: Sequence[tuple[str, str]] | None) -> list[tuple[str, str]]:
    if planes is not None:
        return [tuple(p) for p in planes]
    if all(c in runs for p in CUT_IN_PLANES for c in p):
        return [tuple(p) for p in CUT_IN_PLANES]
    params = [c for c in runs.columns if isinstance(c, str) and c.startswith("x") and c[1:].isdigit()]
    if len(params) < 2:
        raise ValueError("runs have fewer than two parameter columns to plot")
    return [(params[0], params[1])] + ([(params[2], params[3])] if len(params) >= 4 else [])


def plot_assessment(runs: pd.DataFrame, planes: Sequence[tuple[str, str]] | None = None, title: str = ""):
    """Figure: crude-MC and IS runs in two parameter planes (collisions marked) and the importance weights.

    runs: `RiskEstimate.runs` (stage, parameters, collision, min_ttc, weight, ...). Returns a matplotlib Figure
    (Agg canvas; save it with fig.savefig).
    """
    from matplotlib.figure import Figure

    if "ego_speed" in runs and "cutin_speed" in runs and "closing_speed" not in runs:
        runs = runs.assign(closing_speed=runs["ego_speed"] - runs["cutin_speed"])
    planes = _planes(runs, planes)
    fig = Figure(figsize=(5.2 * (len(planes) + 1), 4.6), layout="constrained")
    axes = fig.subplots(1, len(planes) + 1)
    mc = runs[runs["stage"] == "mc"]
    ad = runs[~runs["stage"].isin(["mc", "is"])]
    is_ = runs[runs["stage"] == "is"]
    for ax, (xc, yc) in zip(axes, planes):
        ax.scatter(mc[xc], mc[yc], s=2, c="0.7", alpha=0.5, lw=0, label=f"crude MC ({len(mc)})", rasterized=True)
        if len(ad):
            ax.scatter(ad[xc], ad[yc], s=2, c="tab:green", alpha=0.3, lw=0, label=f"adaptation ({len(ad)})",
                       rasterized=True)
        ax.scatter(is_[xc], is_[yc], s=2, c="tab:blue", alpha=0.35, lw=0, label=f"IS ({len(is_)})", rasterized=True)
        for frame, color, name, alpha in ((is_, "tab:red", "IS", 0.3), (ad, "tab:orange", "adaptation", 0.6),
                                          (mc, "k", "MC", 1.0)):
            hit = frame[frame["collision"]]
            if len(hit):
                ax.scatter(hit[xc], hit[yc], s=10, marker="x", c=color, lw=0.7, alpha=alpha,
                           label=f"{name} collisions ({len(hit)})", rasterized=True)
        ax.set_xlabel(xc + (" [m]" if xc == "distance" else " [m/s]" if xc in _SPEEDS else ""))
        ax.set_ylabel(yc + (" [m]" if yc == "distance" else " [m/s]" if yc in _SPEEDS else ""))
        ax.legend(loc="best", fontsize=7, markerscale=2)
    ax = axes[-1]
    w = is_.loc[is_["collision"], "weight"].to_numpy()
    w = w[w > 0]
    if w.size:
        logw = np.log10(w)
        ax.hist(logw, bins=min(60, max(10, w.size // 20)), color="tab:red", alpha=0.8)
        share = np.sort(w)[::-1].cumsum() / w.sum()
        top = int(np.searchsorted(share, 0.5)) + 1
        ax.set_title(f"IS weights of the {w.size} collisions\n{top} largest carry half the estimate", fontsize=9)
        ax.set_xlabel("log10 weight p/q")
        ax.set_ylabel("runs")
    else:
        ax.text(0.5, 0.5, "no collision in the IS stage", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
