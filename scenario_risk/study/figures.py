"""The study's three figures, in the style of the paper: median line, IQR band, log-scaled fraction axis.

KDE red, NF blue, the truth (where the density is known) black. Fractions where the Mann-Whitney U test
separates the two estimators (p < 0.05) are marked with a small black triangle at the bottom.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from scenario_risk.study.results import METRICS

__all__ = ["FIGURES", "plot_metric", "write_figures"]

COLORS = {"kde": "tab:red", "nf": "tab:blue"}
LABELS = {"kde": "KDE", "nf": "NF"}
FIGURES = {
    "loglik_test": ("fig_loglik_test", "Mean log-likelihood of the test set [nats]", False),
    "loglik_front": ("fig_loglik_front", "Mean log-likelihood, Pareto-front test points [nats]", False),
    "probability": ("fig_risk", "Estimated collision probability", True),
}
"""metric -> (file stem, y label, log y axis)."""

ALPHA = 0.05


def plot_metric(summary: pd.DataFrame, metric: str, ax=None):
    """Draw one metric of a summary table (see results.summarize) on `ax`; returns the axes."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.2))
    s = summary[summary["metric"] == metric].sort_values("fraction")
    x = s["fraction"].to_numpy()
    for est in ("kde", "nf"):
        med = s[f"{est}_median"].to_numpy(dtype=float)
        if not np.isfinite(med).any():
            continue
        ax.fill_between(x, s[f"{est}_q25"], s[f"{est}_q75"], color=COLORS[est], alpha=0.25, linewidth=0,
                        label=f"{LABELS[est]} IQR")
        ax.plot(x, med, color=COLORS[est], marker="o", markersize=3, linewidth=1.5, label=f"{LABELS[est]} median")
    truth = s["truth_median"].to_numpy(dtype=float)
    if np.isfinite(truth).any():
        ax.plot(x, truth, color="black", linewidth=1.5, label="truth" if metric == "probability"
                else "truth (true density)")
    _, ylabel, logy = FIGURES[metric]
    if logy:
        ax.set_yscale("log")
    sig = s["p_value"].to_numpy(dtype=float) < ALPHA
    if sig.any():
        ax.plot(x[sig], np.full(sig.sum(), 0.03), transform=ax.get_xaxis_transform(), linestyle="none",
                marker="^", color="black", markersize=4, label=f"U test p < {ALPHA}")
    ax.set_xscale("log")
    ticks = [t for t in (0.1, 0.15, 0.2, 0.3, 0.4, 0.6, 0.9) if x.min() * 0.95 <= t <= x.max() * 1.05]
    ax.xaxis.set_major_locator(FixedLocator(ticks or list(x)))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{100 * v:.0f} %"))
    ax.set_xlabel("Fraction of the data used for fitting")
    ax.set_ylabel(ylabel)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return ax


def write_figures(summary: pd.DataFrame, out: str | Path, title: str = "") -> dict[str, list[Path]]:
    """Write the three figures as PNG and PDF into `out`; returns metric -> [png, pdf]."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for metric in METRICS:
        stem = FIGURES[metric][0]
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        plot_metric(summary, metric, ax)
        if title:
            ax.set_title(title, fontsize=9)
        fig.tight_layout()
        paths[metric] = [out / f"{stem}.png", out / f"{stem}.pdf"]
        fig.savefig(paths[metric][0], dpi=150)
        fig.savefig(paths[metric][1])
        plt.close(fig)
    return paths
