"""Figures of the rates: expected collisions per 10^6 km by driver and scenario with their intervals (beside the
published human rate), and the weighted distribution of impact speeds of each driver's collisions."""

from __future__ import annotations

import numpy as np


KINDS = ("collision", "injury")
KIND_LABELS = {"collision": "collisions", "injury": "injury collisions"}
KIND_COLOURS = {"collision": "tab:red", "injury": "tab:purple"}


VARIANTS = ("smoothed", "plain", "bias-aware")
VARIANT_WORDS = {"smoothed": "smoothed (default)", "plain": "plain KDE", "bias-aware": "bias-aware"}
VARIANT_MARKERS = {"smoothed": "D", "plain": "o", "bias-aware": "o"}


def rate_columns(drivers: list[str], variants) -> list[tuple[int, str, str, str]]:
    """The markers of the rates figure, one tick each: (x, driver, kind, variant), variant among VARIANTS (those
    given, in that order); the drivers' groups one slot apart."""
    variants = [v for v in VARIANTS if v in variants]
    per_driver = len(KINDS) * len(variants)
    return [(i * (per_driver + 1) + j * len(variants) + k, d, kind, variant)
            for i, d in enumerate(drivers) for j, kind in enumerate(KINDS) for k, variant in enumerate(variants)]


def _point(t) -> tuple[float, float, float, list]:
    """(expected, low, high, scenario terms) of a Total, or of a smoothed total's dict (its propagated interval)."""
    if isinstance(t, dict):
        return t["expected"], t["ci_low"], t["ci_high"], []
    lo, hi = t.ci()
    return t.expected, lo, hi, list(t.terms)


def plot_rates(tot: dict, human, tot_bias: dict | None = None, tot_smoothed: dict | None = None):
    """tot: {(driver, kind, unit): Total}, the plain KDE's totals; human: ExposureRate per km; tot_bias: the
    bias-aware totals (hollow markers); tot_smoothed: the default smoothed totals, {(driver, kind, unit): dict with
    expected, ci_low, ci_high} (the propagated interval; diamonds, first in each group). Every marker has its own x
    tick naming its driver, kind and variant; with several scenario types, small crosses beside a plain marker are
    each type's share. Returns a matplotlib Figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    drivers = list(dict.fromkeys(d for d, _, _ in tot))
    given = {"plain": tot, "bias-aware": tot_bias, "smoothed": tot_smoothed}
    columns = rate_columns(drivers, [v for v in VARIANTS if given[v]])
    fig, ax = plt.subplots(figsize=(max(8.0, 0.62 * len(columns) + 2.0), 5.0))
    labelled = set()
    for x, d, kind, variant in columns:
        mu, lo, hi, terms = _point(given[variant][(d, kind, "km")])
        colour = KIND_COLOURS[kind]
        if variant == "plain" and len(terms) > 1:
            for k, term in enumerate(terms):  # each scenario type: a small cross beside the total
                part = f"one scenario type's part of the {KIND_LABELS[kind]}"
                ax.plot(x + 0.12 * (k + 1), term.expected * 1e6, "x", color=colour, alpha=0.6,
                        label=None if part in labelled else part)
                labelled.add(part)
        lo, hi, mu = lo * 1e6, hi * 1e6, mu * 1e6
        label = f"{KIND_LABELS[kind]}, {VARIANT_WORDS[variant]}"
        y = mu if mu > 0 else hi * 1e-3  # no collision: a downward triangle (the log axis has no 0), bar to the bound
        ax.errorbar([x], [y], yerr=[[y - lo if mu > 0 else 0], [hi - y]],
                    fmt=VARIANT_MARKERS[variant] if mu > 0 else "v", color=colour,
                    capsize=3 if variant == "bias-aware" else 4,
                    mfc="white" if variant == "bias-aware" else colour,
                    label=None if label in labelled else label)
        labelled.add(label)
    lo, hi = human.garwood()
    ax.axhspan(lo * 1e6, hi * 1e6, color="0.6", alpha=0.4)
    ax.axhline(human.rate * 1e6, color="0.3", ls="--",
               label="human: police-recorded injury crashes,\nGerman Autobahnen 2020 (Destatis)")
    ax.set_yscale("log")
    ax.set_xticks([c[0] for c in columns],
                  ["\n".join([d, *KIND_LABELS[kind].split(), VARIANT_WORDS[variant].split(" (")[0]])
                   for _, d, kind, variant in columns], fontsize=8)
    ax.set_xlim(-0.7, columns[-1][0] + 0.7)
    scen_names = ", ".join(dict.fromkeys(term.scenario for t in tot.values() for term in t.terms))
    ax.set_ylabel("expected per 10^6 vehicle-km")
    ax.set_title(f"Expected collisions per 10^6 km ({scen_names}), 95 % intervals")
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def plot_impact_speeds(results):
    """Weighted histograms of the collisions' impact speeds [m/s], one per driver and scenario."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    speeds = [np.abs(r.impact_speed) for r in results if len(r.impact_speed)]
    top = max((float(np.quantile(s, 0.999)) for s in speeds), default=1.0)
    bins = np.linspace(0, max(top, 1.0), 41)
    for r in results:
        if len(r.impact_speed) == 0:
            continue
        w = r.weight / r.weight.sum()
        ax.hist(np.abs(r.impact_speed), bins=bins, weights=w, histtype="step", lw=1.6,
                label=f"{r.driver}, {r.scenario} (P = {r.estimates['collision'].probability:.3g})")
    ax.set_xlabel("impact (closing) speed [m/s]")
    ax.set_ylabel("share of collisions (weighted)")
    ax.set_title("Impact speeds of the collisions, weighted by the exposure density")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
