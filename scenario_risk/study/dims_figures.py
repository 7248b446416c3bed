"""The figures of the study across dimensions: d on the x axis, one line or panel per data-set size n.

fig_dims_loglik: per n, the shortfall of the KDE (red) and the NF (blue) from the truth's held-out log-likelihood
(an estimate of KL(world || fit) [nats]), median and IQR, log y; filled markers where the U test separates them.
fig_dims_gap: the paired difference NF - KDE per repetition (held-out and Pareto front), median and IQR, one line
per n; above 0 the flow is ahead. fig_dims_risk: per n, every answer's P / true P (median, IQR; log y; the truth
at 1). Colours and labels as the fraction study's (figures.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from scenario_risk.study.dims_report import LIKELIHOODS
from scenario_risk.study.figures import ALPHA, COLORS, LABELS, WORLD_STYLE

__all__ = ["write_dims_figures"]

RISK_LABELS = {"kde": "KDE (P under the fit)", "nf": "NF (P under the fit)"}
"""The densities' risk here is Assessor.estimate's ('auto', to rel_error), not the paper's procedure."""


def _axes(n_panels: int, height: float = 3.4):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, n_panels, figsize=(3.3 * n_panels + 1.6, height), squeeze=False, sharey=True)
    return fig, axes[0]


def _d_axis(ax, ds) -> None:
    ax.set_xticks(list(ds))
    ax.set_xlabel("parameters d")
    ax.grid(True, alpha=0.3)


def _loglik(table: pd.DataFrame, summary: pd.DataFrame):
    ns = sorted(table["n"].unique())
    fig, axes = _axes(len(ns))
    for ax, n in zip(axes, ns):
        t = table[(table["n"] == n) & table["estimator"].isin(("kde", "nf"))]
        s = summary[(summary["metric"] == "loglik_test") & (summary["n"] == n)].sort_values("d")
        for est in ("kde", "nf"):
            g = t[t["estimator"] == est]
            short = (g["true_loglik_test"] - g["loglik_test"]).groupby(g["d"]).quantile([0.25, 0.5, 0.75]).unstack()
            ax.fill_between(short.index, short[0.25], short[0.75], color=COLORS[est], alpha=0.2, lw=0)
            ax.plot(short.index, short[0.5], color=COLORS[est], marker="o", ms=3, label=LABELS[est])
            sig = s[s["p_value"] < ALPHA]
            ok = short.reindex(sig["d"])[0.5]
            ax.plot(ok.index, ok.to_numpy(), ls="none", marker="o", ms=7, mfc="none", color=COLORS[est])
        ax.set_yscale("log")
        ax.set_title(f"n = {n}", fontsize=9)
        _d_axis(ax, sorted(t["d"].unique()))
    axes[0].set_ylabel("truth - fit, held-out log-lik. [nats]")
    axes[-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False,
                    title=f"ring: U test p < {ALPHA}", title_fontsize=7)
    return fig


def _gap(summary: pd.DataFrame):
    import matplotlib.pyplot as plt

    fig, axes = _axes(len(LIKELIHOODS), height=3.6)
    cmap = plt.get_cmap("viridis")
    ns = sorted(summary["n"].unique())
    for ax, (metric, words) in zip(axes, LIKELIHOODS.items()):
        for i, n in enumerate(ns):
            s = summary[(summary["metric"] == metric) & (summary["n"] == n)].sort_values("d")
            color = cmap(i / max(1, len(ns) - 1) * 0.9)
            ax.fill_between(s["d"], s["diff_q25"], s["diff_q75"], color=color, alpha=0.15, lw=0)
            ax.plot(s["d"], s["diff_median"], color=color, marker="o", ms=3, label=f"n = {n}")
            sig = s[s["p_value"] < ALPHA]
            ax.plot(sig["d"], sig["diff_median"], ls="none", marker="o", ms=7, mfc="none", color=color)
        ax.axhline(0.0, color="k", lw=1)
        ax.set_yscale("symlog", linthresh=0.1)
        ax.set_title(f"{words}: NF - KDE", fontsize=9)
        _d_axis(ax, sorted(summary["d"].unique()))
    axes[0].set_ylabel("paired difference [nats] (> 0: NF ahead)")
    axes[-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False,
                    title=f"ring: U test p < {ALPHA}", title_fontsize=7)
    return fig


def _risk(table: pd.DataFrame):
    ns = sorted(table["n"].unique())
    fig, axes = _axes(len(ns))
    for ax, n in zip(axes, ns):
        t = table[table["n"] == n]
        for est, (label, color) in WORLD_STYLE.items():
            label = RISK_LABELS.get(est, label)
            g = t[t["estimator"] == est]
            if g.empty:
                continue
            r = g["ratio"].where(g["ratio"] > 0, np.nan)  # an empirical k = 0 has no place on a log axis
            q = r.groupby(g["d"]).quantile([0.25, 0.5, 0.75]).unstack()
            ax.fill_between(q.index, q[0.25], q[0.75], color=color, alpha=0.15, lw=0)
            ax.plot(q.index, q[0.5], color=color, marker="o", ms=3, label=label)
        ax.axhline(1.0, color="k", lw=1)
        ax.set_yscale("log")
        ax.set_title(f"n = {n}", fontsize=9)
        _d_axis(ax, sorted(t["d"].unique()))
    axes[0].set_ylabel("P / true P (median, IQR)")
    axes[-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    return fig


def write_dims_figures(table: pd.DataFrame, summary: pd.DataFrame, out: str | Path, title: str = "") -> list[Path]:
    """fig_dims_loglik, fig_dims_gap, fig_dims_risk as PNG and PDF into `out`; returns the paths."""
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for stem, fig in (("fig_dims_loglik", _loglik(table, summary)), ("fig_dims_gap", _gap(summary)),
                      ("fig_dims_risk", _risk(table))):
        if title:
            fig.suptitle(title, fontsize=9)
        fig.tight_layout()
        for ext in ("png", "pdf"):
            path = out / f"{stem}.{ext}"
            fig.savefig(path, dpi=150, bbox_inches="tight")
            paths.append(path)
        plt.close(fig)
    return paths
