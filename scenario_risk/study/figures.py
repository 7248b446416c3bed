"""The study's three figures, in the style of the paper: median line, IQR band, log-scaled fraction axis.

KDE red, NF blue, the truth (where the density is known) black. Fractions where the Mann-Whitney U test
separates the two estimators (p < 0.05, uncorrected) are marked with a small black triangle at the bottom. The
risk figure shows, per estimator, the paper-procedure estimate (solid line, IQR band) and the accurate P under the
same fitted densities (dashed): the gap between them is the estimator's error, the gap from the dashed line to the
truth the density's. Legends sit outside the axes, so that no data hide behind them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from scenario_risk.study.metrics import holds_truth, with_truth


__all__ = ["FIGURES", "plot_metric", "write_figures", "plot_world", "write_world_figure"]

COLORS = {"kde": "tab:red", "nf": "tab:blue"}
LABELS = {"kde": "KDE", "nf": "NF"}
FIGURES = {
    "loglik_test": ("fig_loglik_test", "Mean log-likelihood of the test set [nats]", False),
    "loglik_front": ("fig_loglik_front", "Mean log-likelihood, Pareto-front test points [nats]", False),
    "probability": ("fig_risk", "Collision probability per cut-in", True),
}
"""metric -> (file stem, y label, log y axis); the risk figure also draws `accurate_probability`."""

ALPHA = 0.05


def plot_metric(summary: pd.DataFrame, metric: str, ax=None, event: str = "cut-in"):
    """Draw one metric of a summary table (see results.summarize) on `ax`; returns the axes. event: what one row of
    the data is, for the risk's axis label ('cut-in', 'lead-braking event': scenario.event_name)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.2))
    s = summary[summary["metric"] == metric].sort_values("fraction")
    s = s[np.isfinite(s[["kde_median", "nf_median"]].to_numpy(dtype=float)).any(axis=1)]  # e.g. no test set at 1.0
    x = s["fraction"].to_numpy()
    risk = metric == "probability"
    acc = summary[summary["metric"] == "accurate_probability"].set_index("fraction") if risk else None
    for est in ("kde", "nf"):
        med = s[f"{est}_median"].to_numpy(dtype=float)
        if not np.isfinite(med).any():
            continue
        what = "paper procedure" if risk else "median"
        ax.fill_between(x, s[f"{est}_q25"], s[f"{est}_q75"], color=COLORS[est], alpha=0.25, linewidth=0,
                        label=f"{LABELS[est]} IQR")
        ax.plot(x, med, color=COLORS[est], marker="o", markersize=3, linewidth=1.5, label=f"{LABELS[est]} {what}")
        if acc is not None and f"{est}_median" in acc and np.isfinite(acc[f"{est}_median"]).any():
            a = acc.reindex(x)[f"{est}_median"].to_numpy(dtype=float)
            ax.plot(x, a, color=COLORS[est], linestyle="--", marker="s", markersize=3, linewidth=1.2,
                    label=f"{LABELS[est]} accurate P, same density")
    truth = s["truth_median"].to_numpy(dtype=float)
    if np.isfinite(truth).any():
        ax.plot(x, truth, color="black", linewidth=1.5, label="truth" if metric == "probability"
                else "truth (true density)")
    _, ylabel, logy = FIGURES[metric]
    if risk:
        ylabel = f"Collision probability per {event}"
    if logy:
        ax.set_yscale("log")
    sig = s["p_value"].to_numpy(dtype=float) < ALPHA
    if sig.any():
        ax.plot(x[sig], np.full(sig.sum(), 0.03), transform=ax.get_xaxis_transform(), linestyle="none",
                marker="^", color="black", markersize=4, label=f"U test p < {ALPHA}")
    ax.set_xscale("log")
    ticks = [t for t in (0.1, 0.15, 0.2, 0.3, 0.4, 0.6, 1.0) if x.min() * 0.95 <= t <= x.max() * 1.05]
    ax.xaxis.set_major_locator(FixedLocator(ticks or list(x)))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{100 * v:.0f} %"))
    ax.set_xlabel("Fraction of the data used for fitting")
    ax.set_ylabel(ylabel)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, frameon=False)
    return ax


def write_figures(summary: pd.DataFrame, out: str | Path, title: str = "",
                  event: str = "cut-in") -> dict[str, list[Path]]:
    """Write the three figures as PNG and PDF into `out`; returns metric -> [png, pdf]. title: above each plot
    (the command names the scenario, the system under test, the preset and the data there); event: as in
    plot_metric."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for metric, (stem, _, _) in FIGURES.items():
        fig, ax = plt.subplots(figsize=(8.6, 4.2))
        plot_metric(summary, metric, ax, event=event)
        if title:
            ax.set_title(title, fontsize=9)
        fig.tight_layout()
        paths[metric] = [out / f"{stem}.png", out / f"{stem}.pdf"]
        fig.savefig(paths[metric][0], dpi=150, bbox_inches="tight")  # "tight": the legend beside the axes too
        fig.savefig(paths[metric][1], bbox_inches="tight")
        plt.close(fig)
    return paths


WORLD_STYLE = {"kde": ("KDE (paper procedure)", "tab:red"), "nf": ("NF (paper procedure)", "tab:blue"),
               "smoothed": ("smoothed data (assess's default)", "tab:green"),
               "empirical": ("empirical (k of n)", "tab:gray")}


def plot_world(table: pd.DataFrame, axes=None):
    """Every contender against the world's true P, per fraction of the data: left, the median of P / true P with
    its IQR band (the truth at 1); right, the share of repetitions whose 95 % interval holds the truth
    (the 95 % line dashed). table: the study's tidy table, rows with a finite true_probability."""
    import matplotlib.pyplot as plt

    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    t = with_truth(table)
    for est, (label, color) in WORLD_STYLE.items():
        g = t[t["estimator"] == est]
        if g.empty:
            continue
        ratio = (g["probability"] / g["true_probability"]).groupby(g["fraction"])
        q = ratio.quantile([0.25, 0.5, 0.75]).unstack()
        axes[0].plot(q.index, q[0.5], color=color, label=label)
        axes[0].fill_between(q.index, q[0.25], q[0.75], color=color, alpha=0.15, lw=0)
        share = 100 * holds_truth(g).groupby(g["fraction"]).mean()
        axes[1].plot(share.index, share.to_numpy(), color=color, marker=".", label=label)
    axes[0].axhline(1.0, color="k", lw=1)
    highest = [np.nanmax(np.asarray(line.get_ydata(), dtype=float)) for line in axes[0].get_lines()]
    top = max(2.0, 1.1 * float(max(highest)))
    axes[0].set_ylim(0, top)  # linear: an empirical k = 0 (P = 0) is a point on the axis, not off a log scale
    axes[0].set_ylabel("P / true P (median, IQR band)")
    axes[1].axhline(95.0, color="k", lw=1, ls="--")
    axes[1].set_ylim(-3, 103)
    axes[1].set_ylabel("95 % intervals holding the true P [%]")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("fraction of the data used for fitting")
        ax.grid(True, which="both", alpha=0.3)
    axes[1].legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=8, frameon=False)
    return axes


def write_world_figure(table: pd.DataFrame, out: str | Path, title: str = "") -> list[Path] | None:
    """fig_world.png / .pdf into `out` where the table has a truth and the contenders; None (nothing written)
    otherwise."""
    t = with_truth(table) if "true_probability" in table else table
    if t.empty or not t["estimator"].isin(("smoothed", "empirical")).any():
        return None
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    plot_world(t, axes)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    out = Path(out)
    paths = [out / "fig_world.png", out / "fig_world.pdf"]
    fig.savefig(paths[0], dpi=150, bbox_inches="tight")
    fig.savefig(paths[1], bbox_inches="tight")
    plt.close(fig)
    return paths
