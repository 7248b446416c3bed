"""Figures of an assessment: where the simulated runs lie, where the collisions are, how the weights spread."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

# At most this many crude-MC runs drawn as the grey background of the parameter planes.
MAX_BACKGROUND_POINTS = 20_000
# Parameter planes of the cut-in that show the collisions best: closing speed (ego_speed - cutin_speed, derived)
# against the gap, and the lateral speed against the ego speed.
CUT_IN_PLANES = (("distance", "closing_speed"), ("lateral_speed", "ego_speed"))
# Share of each panel's data range left free beyond the outermost point drawn, so that no marker is clipped.
MARGIN = 0.05


def scenario_of(runs: pd.DataFrame, scenario=None):
    """The scenario spec (envs.scenarios.Scenario) whose labels and units name a runs table's axes, or None.

    scenario: a spec or a registered name; default the one the Assessor recorded (runs.attrs["scenario"]), else
    the first registered scenario that has every parameter column (a runs table from elsewhere, or a reduced
    cut-in such as scenario_risk.fixed_lateral_speed's), else None (a user's simulator: the column names)."""
    from envs.scenarios import SCENARIOS, Scenario, get_scenario

    if isinstance(scenario, Scenario):
        return scenario
    name = scenario if scenario is not None else runs.attrs.get("scenario")
    if name is not None:
        return get_scenario(name)
    params = set(_param_columns(runs))
    return next((s for s in SCENARIOS.values() if params and params <= set(s.param_names)), None)


def axis_labels(spec) -> dict[str, str]:
    """{column: axis label with its unit} of a scenario's parameters (its spec's words and units), with the cut-in's
    derived closing speed; {} for None."""
    if spec is None:
        return {}
    labels = {name: spec.axis_label(name) for name in spec.param_names}
    if "cutin_speed" in spec.param_names:
        labels["closing_speed"] = (f"closing speed = ego speed - speed of the {spec.struck} [m/s]\n"
                                   "(> 0: the ego is faster)")
    return labels


def _limits(background: pd.Series, shown: pd.Series) -> tuple[float, float]:
    """Axis limits that hold the bulk of the background (0.2 % to 99.8 %: a few far-out draws do not squash the
    panel) and every point in `shown` (the collisions), with MARGIN of the range free on either side."""
    parts = [v for v in (background.quantile(0.002), background.quantile(0.998), shown.min(), shown.max())
             if np.isfinite(v)]
    lo, hi = min(parts), max(parts)
    pad = MARGIN * (hi - lo) if hi > lo else max(abs(lo), 1.0) * MARGIN
    return lo - pad, hi + pad


def impact_speed_bins(speeds: np.ndarray, n_bins: int) -> np.ndarray:
    """Histogram edges [m/s] of about n_bins equal bins, 0 always an edge: non-negative impact speeds start at 0,
    and no bin mixes negative (the other vehicle the faster) and positive ones.

    >>> impact_speed_bins(np.array([0.4, 3.0, 9.5]), 4)[[0, -1]].tolist()
    [0.0, 10.0]
    """
    speeds = np.asarray(speeds, dtype=float)
    lo, hi = min(0.0, float(speeds.min())), max(0.0, float(speeds.max()))
    raw = max(hi - lo, 1e-9) / n_bins
    decade = 10 ** np.floor(np.log10(raw))
    width = decade * next(m for m in (1, 2, 2.5, 5, 10) if m * decade >= raw)  # a round width: edges easy to read
    return width * np.arange(np.floor(lo / width), np.ceil(hi / width) + 1)


def _planes(runs: pd.DataFrame, planes: Sequence[tuple[str, str]] | None) -> list[tuple[str, str]]:
    if planes is not None:
        return [tuple(p) for p in planes]
    if all(c in runs for p in CUT_IN_PLANES for c in p):
        return [tuple(p) for p in CUT_IN_PLANES]
    params = _param_columns(runs)
    if len(params) < 2:
        raise ValueError("runs have fewer than two parameter columns to plot")
    return [(params[0], params[1])] + ([(params[2], params[3])] if len(params) >= 4 else [])


def _param_columns(runs: pd.DataFrame) -> list[str]:
    """The parameter columns of a runs table: those between `stage` and the first outcome column."""
    cols = list(runs.columns)
    start = cols.index("stage") + 1 if "stage" in cols else 0
    end = cols.index("collision") if "collision" in cols else len(cols)
    return [c for c in cols[start:end] if c not in ("closing_speed",)]


def weight_cap(est) -> float | None:
    """The largest importance weight the final stage's density allows, read from the estimate, or None.

    A defensive mixture q = ... + a_p p bounds every weight p_V / q_V by (Z_q / Z_p) / a_p. The share a_p is found
    as the weight of the mixture component whose log-density equals the runs' log p, and Z_q / Z_p from the runs'
    own weights (w q / p is that constant on every IS run). None where the density has no such component.
    """
    from scenario_risk.sampling import Mixture

    q = getattr(est, "importance_density", None)
    runs = getattr(est, "runs", None)
    if not isinstance(q, Mixture) or runs is None or "stage" not in runs:
        return None
    is_ = runs[runs["stage"] == "is"]
    if is_.empty or not {"log_p", "log_q", "weight"} <= set(is_.columns):
        return None
    X = is_[_param_columns(runs)].to_numpy(dtype=float)[:16]
    log_p = is_["log_p"].to_numpy(dtype=float)[:16]
    share = None
    for component, a in zip(q.components, q.weights):
        try:
            lp = np.asarray(component.log_prob(X), dtype=float)
        except Exception:  # a component that cannot evaluate these columns is not p
            continue
        if lp.shape == log_p.shape and np.allclose(lp, log_p, rtol=1e-12, atol=1e-12):
            share = float(a)
    if not share:
        return None
    positive = is_["weight"].to_numpy(dtype=float) > 0
    if not positive.any():
        return None
    row = is_[positive].iloc[0]
    z_ratio = float(row["weight"]) * float(np.exp(row["log_q"] - row["log_p"]))
    return z_ratio / share


def plot_assessment(runs: pd.DataFrame, planes: Sequence[tuple[str, str]] | None = None, title: str = "",
                    weight_cap: float | None = None, scenario=None):
    """Figure: crude-MC and IS runs in two parameter planes (collisions marked) and the importance weights (or,
    for crude Monte Carlo alone, the impact speeds of the final stage's collisions, those the estimate counts).

    runs: `RiskEstimate.runs` (stage, parameters, collision, min_ttc, weight, ...). weight_cap: the bound on the
    weights (see `weight_cap`), drawn on the histogram when given. scenario: whose words and units label the axes
    (a name or spec; default `scenario_of(runs)`). The crude-MC collisions are drawn last and largest, so that the
    many importance-sampling collisions never hide them; every collision that carries weight lies inside the
    panels; the legend sits below them. Returns a matplotlib Figure (Agg canvas; save it with fig.savefig).
    """
    from matplotlib.figure import Figure

    if "ego_speed" in runs and "cutin_speed" in runs and "closing_speed" not in runs:
        runs = runs.assign(closing_speed=runs["ego_speed"] - runs["cutin_speed"])
    spec = scenario_of(runs, scenario)
    labels = axis_labels(spec)
    planes = _planes(runs, planes)
    fig = Figure(figsize=(5.4 * (len(planes) + 1), 5.6), layout="constrained")
    axes = fig.subplots(1, len(planes) + 1)
    mc = runs[runs["stage"] == "mc"]
    ad = runs[~runs["stage"].isin(["mc", "pilot", "is"])]  # the pilot (drawn from the final q, sizing it) is left out
    is_ = runs[runs["stage"] == "is"]
    hits = {name: frame[frame["collision"]] for name, frame in (("mc", mc), ("ad", ad), ("is", is_))}
    # crude MC alone (method auto): a first stage sizes the final one, and the estimate counts the final one only
    final_mc = "final" in mc and mc["final"].astype(bool).any()
    counted = hits["mc"][hits["mc"]["final"].astype(bool)] if final_mc else hits["mc"]
    # hundreds of thousands of crude runs (method auto) would only grey the planes and slow the figure: draw a
    # fixed random subset of them (every collision is still drawn) and say so in the legend
    mc_shown = mc.sample(MAX_BACKGROUND_POINTS, random_state=0) if len(mc) > MAX_BACKGROUND_POINTS else mc
    for ax, (xc, yc) in zip(axes, planes):
        _draw_plane(ax, xc, yc, mc_shown, ad, is_, hits, labels)
    handles = _legend_handles(mc, mc_shown, ad, is_, hits, counted)
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    _weights_panel(axes[-1], hits, is_, counted, weight_cap, spec)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def _draw_plane(ax, xc: str, yc: str, mc_shown, ad, is_, hits: dict, labels: dict) -> None:
    """One parameter plane (xc, yc) of plot_assessment: the runs of each stage, their collisions on top (crude MC's
    last and largest), framed on the exposure's runs and the collisions that carry weight."""
    ax.scatter(mc_shown[xc], mc_shown[yc], s=2, c="0.65", alpha=0.5, lw=0, rasterized=True, zorder=1)
    if len(ad):
        ax.scatter(ad[xc], ad[yc], s=2, c="tab:green", alpha=0.3, lw=0, rasterized=True, zorder=1)
    ax.scatter(is_[xc], is_[yc], s=2, c="tab:blue", alpha=0.3, lw=0, rasterized=True, zorder=1)
    ax.scatter(hits["is"][xc], hits["is"][yc], s=6, marker="x", c="tab:red", lw=0.5, alpha=0.25, rasterized=True,
               zorder=2)
    if len(hits["ad"]):
        ax.scatter(hits["ad"][xc], hits["ad"][yc], s=6, marker="x", c="tab:orange", lw=0.5, alpha=0.5,
                   rasterized=True, zorder=3)
    big = len(hits["mc"]) <= 300  # a few: large diamonds; many (crude MC only): smaller, still on top
    ax.scatter(hits["mc"][xc], hits["mc"][yc], s=34 if big else 10, marker="D", c="k", edgecolors="white",
               lw=0.8 if big else 0.3, zorder=5, rasterized=not big)
    # the importance density's heavy-tailed (Cauchy) share draws a few runs far out, where p is ~0: frame
    # the exposure's runs and the collisions that carry weight, not those
    shown = pd.concat([h[[xc, yc]] for h in _weighty(hits).values()])
    if len(mc_shown) or len(shown):
        background = mc_shown if len(mc_shown) else shown
        ax.set_xlim(*_limits(background[xc], shown[xc]))
        ax.set_ylim(*_limits(background[yc], shown[yc]))
    ax.set_xlabel(labels.get(xc, xc))
    ax.set_ylabel(labels.get(yc, yc))
    ax.grid(alpha=0.25, lw=0.5)


def _legend_handles(mc, mc_shown, ad, is_, hits: dict, counted) -> list:
    """plot_assessment's legend: each stage's runs and collisions with their counts."""
    from matplotlib.lines import Line2D

    sampled = f", {len(mc_shown)} shown" if len(mc_shown) < len(mc) else ""
    final = (f"; {len(counted)} in the final stage, which the estimate counts" if len(counted) < len(hits["mc"])
             else "")
    handles = [
        Line2D([], [], ls="", marker="o", ms=4, color="0.65",
               label=f"crude MC runs, drawn from the exposure ({len(mc)}{sampled})"),
        Line2D([], [], ls="", marker="D", ms=6, color="k", mec="white",
               label=f"crude MC collisions ({len(hits['mc'])}{final})"),
    ]
    if len(is_):
        handles[1:1] = [Line2D([], [], ls="", marker="o", ms=4, color="tab:blue",
                               label=f"importance-sampling runs ({len(is_)})")]
        handles.append(Line2D([], [], ls="", marker="x", ms=6, color="tab:red",
                              label=f"importance-sampling collisions ({len(hits['is'])})"))
    if len(ad):
        handles.insert(1, Line2D([], [], ls="", marker="o", ms=4, color="tab:green",
                                 label=f"adaptation runs, shaping the importance density ({len(ad)})"))
        handles.append(Line2D([], [], ls="", marker="x", ms=6, color="tab:orange",
                              label=f"adaptation collisions ({len(hits['ad'])})"))
    return handles


def _weights_panel(ax, hits: dict, is_, counted, weight_cap: float | None, spec) -> None:
    """plot_assessment's last panel: the importance weights of the IS collisions (the weight cap dashed), or for
    crude Monte Carlo alone the impact speeds of the collisions the estimate counts."""
    w = hits["is"]["weight"].to_numpy()
    w = w[w > 0]
    if w.size:
        # weights more than 12 orders of magnitude below the largest add nothing to P: they stack at the left edge
        logw = np.maximum(np.log10(w), np.log10(w.max()) - 12)
        ax.hist(logw, bins=min(60, max(10, w.size // 20)), color="tab:red", alpha=0.8)
        share = np.sort(w)[::-1].cumsum() / w.sum()
        top = int(np.searchsorted(share, 0.5)) + 1
        zero = len(hits["is"]) - w.size  # weights that underflow to 0 (far in p's tail): counted, not drawn
        ax.set_title(f"weights of the {len(hits['is'])} importance-sampling collisions"
                     + (f"\n({zero} of weight 0 not drawn)" if zero else "")
                     + f";\nthe {top} largest carry half of P", fontsize=9)
        ax.set_xlabel("log10 importance weight p / q\n(a run with weight w counts as w crude-MC runs)")
        ax.set_ylabel("collisions")
        if weight_cap is not None and np.isfinite(weight_cap) and weight_cap > 0:
            cap = np.log10(weight_cap)
            ax.axvline(cap, color="k", ls="--", lw=1)
            ax.text(0.02, 0.97, f"dashed line: the weight cap {weight_cap:.3g}\n(the defensive share of p in q\n"
                    "bounds every weight p / q)", transform=ax.transAxes, ha="left", va="top", fontsize=8)
    elif len(is_):
        ax.text(0.5, 0.5, "no collision in the importance-sampling stage", ha="center", va="center",
                transform=ax.transAxes)
        ax.set_axis_off()
    elif len(counted) and "impact_speed" in counted:
        _impact_speeds(ax, counted["impact_speed"].to_numpy(dtype=float), len(counted) < len(hits["mc"]),
                       "other vehicle" if spec is None else spec.struck)
    else:
        ax.text(0.5, 0.5, "no collision", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()


def _impact_speeds(ax, speeds: np.ndarray, final_only: bool, struck: str) -> None:
    """The crude-MC-only panel: a histogram of the collisions' impact speeds [m/s] (n,), bins from 0 (or below,
    where the struck vehicle was the faster), the count in the title as the estimate's text gives it."""
    ax.hist(speeds, bins=impact_speed_bins(speeds, min(40, max(8, len(speeds) // 20))), color="k", alpha=0.75)
    which = " of the final stage (the estimate's)" if final_only else ""
    below = int((speeds < 0).sum())
    ax.set_title(f"crude MC only, every run counts once: impact speeds\nof the {len(speeds)} collisions{which}"
                 + (f";\n{below} below 0: the {struck} was the faster" if below else ""), fontsize=9)
    if below:
        ax.axvline(0.0, color="0.4", lw=0.8)
    ax.set_xlabel(f"impact speed = ego speed - speed of the\n{struck} at the first contact [m/s]")
    ax.set_ylabel("collisions")


def _weighty(hits: dict) -> dict:
    """The collisions of each stage whose weight is at least 1e-6 of that stage's largest (all when unweighted)."""
    out = {}
    for name, h in hits.items():
        if len(h) and "weight" in h and h["weight"].max() > 0:
            out[name] = h[h["weight"] >= 1e-6 * h["weight"].max()]
        else:
            out[name] = h
    return out


def assessment_title(est, density: str, true_probability: float | None = None, policy: str | None = None) -> str:
    """Two lines: P per cut-in with its 95 % interval and whether it is reliable; what produced it, and the true P
    when known."""
    lo, hi = est.ci
    verdict = "interval reliable" if est.reliable else "interval NOT reliable (see the warnings)"
    first = (f"P(collision) per cut-in = {est.probability:.3g}, 95 % interval [{lo:.3g}, {hi:.3g}]; {verdict}")
    second = (f"system under test: {policy or 'FSM'}; exposure density: {density}; method {est.method}; "
              f"{est.n_simulations} simulations")
    if true_probability is not None:
        second += f"; the synthetic world's true P: {true_probability:.3g} (P above is under the fitted density)"
    return first + "\n" + second


def plot_comparison(table: pd.DataFrame, reference: str, title: str = ""):
    """Figure of a driver comparison (`scenario_risk.compare.Comparison.table`): left, P(collision) per driver with
    its 95 % interval on a log axis; right, the ratio to the reference with its 95 % interval (log axis) and a line
    at 1, each bar coloured by the R157 answer (at least as safe: yes, no, undecided).
    Returns a matplotlib Figure (Agg canvas; save it with fig.savefig)."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    colours = {"yes": "tab:green", "no": "tab:red", "undecided": "tab:orange", "reference": "0.3"}
    fig = Figure(figsize=(11, 0.55 * len(table) + 2.6), layout="constrained")
    ax_p, ax_r = fig.subplots(1, 2)
    y = np.arange(len(table))[::-1]
    for yi, r in zip(y, table.itertuples(index=False)):
        c = colours.get(r.verdict, "0.3")
        lo = max(r.ci_low, r.probability * 1e-3) if r.probability > 0 else r.ci_low
        ax_p.errorbar([max(r.probability, 1e-300)], [yi], xerr=[[r.probability - lo], [r.ci_high - r.probability]],
                      fmt="o", color=c, capsize=4)
        if r.driver != reference and np.isfinite(r.ratio_high) and r.ratio > 0:
            ax_r.errorbar([r.ratio], [yi], xerr=[[r.ratio - r.ratio_low], [r.ratio_high - r.ratio]], fmt="o",
                          color=c, capsize=4)
        elif r.driver == reference:
            ax_r.plot([1.0], [yi], "o", color=c)
    from matplotlib.ticker import NullFormatter

    for ax in (ax_p, ax_r):
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())  # labelled decades only: minor labels overlap
        ax.set_yticks(y, [str(d) for d in table["driver"]])
        ax.set_ylim(-0.6, len(table) - 0.4)
        ax.grid(True, axis="x", which="both", alpha=0.3)
    p_lo = [v for v in table["ci_low"] if v > 0] or [float(table["probability"].min()) or 1e-9]
    ax_p.set_xlim(min(p_lo) / 2, float(table["ci_high"].max()) * 2)
    finite = [v for v in list(table["ratio_low"]) + list(table["ratio_high"]) if np.isfinite(v) and v > 0]
    ax_r.set_xlim(min(finite + [1.0]) / 2, max(finite + [1.0]) * 2)
    ax_p.set_xlabel("P(collision) per event, 95 % interval (log scale)")
    ax_r.axvline(1.0, color="k", lw=1)
    ax_r.set_xlabel(f"ratio P(driver) / P({reference}), 95 % interval (log scale)")
    handles = [Line2D([], [], marker="o", ls="", color=colours[k], label=label) for k, label in (
        ("yes", f"at least as safe as {reference} (upper bound <= 1)"), ("no", "less safe (lower bound > 1)"),
        ("undecided", "undecided (interval holds 1)"), ("reference", "the reference"))]
    fig.legend(handles=handles, loc="outside lower center", ncols=2, frameon=False)
    if title:
        fig.suptitle(title)
    return fig


def plot_smoothing(est, title: str = "", truth: float | None = None):
    """P against the squared smoothing bandwidth: the plain answers at h1 and h2, the line through them to h = 0
    (the smoothed estimate with its interval) and the empirical estimate at h = 0 with its exact interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h1, h2 = est.bandwidths
    fig, ax = plt.subplots(figsize=(7.0, 5.6))
    x = np.array([0.0, h1**2, h2**2])
    ax.plot(x, [est.probability, *est.plain], "-", color="tab:blue", lw=1.2,
            label="linear in h^2 through the two bandwidths")
    ax.plot(x[1:], est.plain, "o", color="tab:blue", label="P at bandwidth h (log-space KDE of the data)")
    lo, hi = est.ci
    ax.errorbar([0.0], [est.probability], yerr=[[est.probability - lo], [hi - est.probability]], fmt="s",
                color="tab:blue", capsize=5, label=f"smoothed estimate at h = 0, 95 % [{lo:.3g}, {hi:.3g}]")
    if est.empirical is not None:
        e = est.empirical
        elo, ehi = e.ci
        ax.errorbar([-0.004 * h2**2 * 10], [e.probability], yerr=[[e.probability - elo], [ehi - e.probability]],
                    fmt="D", color="tab:orange", capsize=5,
                    label=f"empirical: {e.collisions} of {e.n} collide, exact 95 % [{elo:.3g}, {ehi:.3g}]")
    if truth is not None:
        ax.axhline(truth, color="k", ls="--", lw=1, label=f"true P of the world {truth:.3g}")
    ax.set_xlabel("squared smoothing bandwidth h^2 (scaled log units)")
    ax.set_ylabel("P(collision) per event")
    ax.set_ylim(bottom=0)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    fig.tight_layout()
    return fig
