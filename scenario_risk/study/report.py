"""The study's Markdown report: figures, the summary, the paper's numbers and findings computed from this run.

Every number in the findings comes from the tables passed in; the paper's numbers are quoted as the paper's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from scenario_risk.study.figures import ALPHA, FIGURES

__all__ = ["PAPER", "findings", "render", "write_report"]

PAPER = {
    "loglik_test": {"kde": (-11.49, -10.92), "nf": (-11.54, -10.70),
                    "finding": "NF better than KDE above about 30 % of the data"},
    "loglik_front": {"kde": (-15.7, -12.5), "nf": (-19.4, -12.4),
                     "finding": "KDE significantly better at <= 40 % of the data (Mann-Whitney U), similar above"},
    "probability": {"kde": None, "nf": None,
                    "finding": "KDE's estimate about 40 times NF's; both decrease with more data; with all data "
                               "the KDE's IQR almost zero, the NF's not"},
}
"""The 2025 paper's values on highD (nats; at 10 % and 92 % of the data) and its findings."""


def _pct(f: float) -> str:
    return f"{100 * f:.0f} %"


def _metric(summary: pd.DataFrame, metric: str) -> pd.DataFrame:
    return summary[summary["metric"] == metric].sort_values("fraction").reset_index(drop=True)


def _where(s: pd.DataFrame, mask: np.ndarray) -> str:
    fr = s["fraction"].to_numpy()
    if not mask.any():
        return "at none of the fractions"
    if mask.all():
        return f"at every fraction ({_pct(fr[0])} to {_pct(fr[-1])})"
    idx = np.flatnonzero(mask)
    if np.all(mask[idx[0]:]):
        return f"from {_pct(fr[idx[0]])} of the data on (not below)"
    if np.all(mask[: idx[-1] + 1]):
        return f"up to {_pct(fr[idx[-1]])} of the data (not above)"
    return "at " + ", ".join(_pct(f) for f in fr[idx]) + f" ({mask.sum()} of {mask.size} fractions)"


def findings(summary: pd.DataFrame, table: pd.DataFrame) -> list[str]:
    """Findings of this run, as sentences with this run's numbers."""
    out = []
    both = {"kde", "nf"} <= set(table["estimator"])
    if not both:
        return ["Only one estimator was run; no comparison."]
    # 1. the bulk
    s = _metric(summary, "loglik_test")
    nf_better = (s["nf_median"] > s["kde_median"]).to_numpy()
    sig = (s["p_value"] < ALPHA).to_numpy()
    out.append(
        f"**Held-out log-likelihood (bulk).** NF's median is higher than KDE's {_where(s, nf_better)}; "
        f"significantly (U test p < {ALPHA}) with NF ahead {_where(s, nf_better & sig)}, with KDE ahead "
        f"{_where(s, ~nf_better & sig)}. Medians at {_pct(s['fraction'].iloc[0])}: KDE {s['kde_median'].iloc[0]:.2f}, "
        f"NF {s['nf_median'].iloc[0]:.2f}; at {_pct(s['fraction'].iloc[-1])}: KDE {s['kde_median'].iloc[-1]:.2f}, "
        f"NF {s['nf_median'].iloc[-1]:.2f} nats. Paper: {PAPER['loglik_test']['finding']}.")
    if np.isfinite(s["truth_median"]).all():
        gap_k = (s["truth_median"] - s["kde_median"]).to_numpy()
        gap_n = (s["truth_median"] - s["nf_median"]).to_numpy()
        out.append(
            f"**Against the truth (bulk).** The true density scores {s['truth_median'].iloc[0]:.2f} to "
            f"{s['truth_median'].iloc[-1]:.2f} nats on the same test sets; the shortfall (an estimate of the KL "
            f"divergence from the truth) goes from {gap_k[0]:.3f} to {gap_k[-1]:.3f} nats for KDE and from "
            f"{gap_n[0]:.3f} to {gap_n[-1]:.3f} nats for NF.")
    # 2. the Pareto front
    s = _metric(summary, "loglik_front")
    kde_better = (s["kde_median"] > s["nf_median"]).to_numpy()
    sig = (s["p_value"] < ALPHA).to_numpy()
    out.append(
        f"**Pareto-front test points (tails).** KDE's median is higher than NF's {_where(s, kde_better)}; "
        f"significantly with KDE ahead {_where(s, kde_better & sig)}, with NF ahead {_where(s, ~kde_better & sig)}. "
        f"Medians at {_pct(s['fraction'].iloc[0])}: KDE {s['kde_median'].iloc[0]:.2f}, NF {s['nf_median'].iloc[0]:.2f}; "
        f"at {_pct(s['fraction'].iloc[-1])}: KDE {s['kde_median'].iloc[-1]:.2f}, NF {s['nf_median'].iloc[-1]:.2f} "
        f"nats" + (f"; truth {s['truth_median'].iloc[0]:.2f} and {s['truth_median'].iloc[-1]:.2f}"
                   if np.isfinite(s["truth_median"]).all() else "")
        + f". Paper: {PAPER['loglik_front']['finding']}.")
    # 3. risk
    s = _metric(summary, "probability")
    ratio = (s["kde_median"] / s["nf_median"]).to_numpy()
    finite = np.isfinite(ratio)
    text = "**Collision probability.** "
    if finite.any():
        text += (f"KDE's median over NF's median: {np.nanmin(ratio[finite]):.2g} to {np.nanmax(ratio[finite]):.2g} "
                 f"(median over fractions {np.median(ratio[finite]):.2g}). ")
    text += (f"Medians at {_pct(s['fraction'].iloc[0])}: KDE {s['kde_median'].iloc[0]:.3g}, NF {s['nf_median'].iloc[0]:.3g}; "
             f"at {_pct(s['fraction'].iloc[-1])}: KDE {s['kde_median'].iloc[-1]:.3g} (IQR {s['kde_q25'].iloc[-1]:.3g} to "
             f"{s['kde_q75'].iloc[-1]:.3g}), NF {s['nf_median'].iloc[-1]:.3g} (IQR {s['nf_q25'].iloc[-1]:.3g} to "
             f"{s['nf_q75'].iloc[-1]:.3g}).")
    truth = s["truth_median"].to_numpy()
    if np.isfinite(truth).all():
        rk, rn = s["kde_median"].to_numpy() / truth, s["nf_median"].to_numpy() / truth
        text += (f" The true probability is {truth[0]:.3g}; KDE's median is {rk.min():.2g} to {rk.max():.2g} times it, "
                 f"NF's {rn.min():.2g} to {rn.max():.2g} times it.")
    text += f" Paper: {PAPER['probability']['finding']}."
    out.append(text)
    unrel = table.groupby("estimator")["reliable"].apply(lambda r: 1 - r.mean())
    out.append("**Risk diagnostics.** Share of risk estimates the Assessor flagged as not reliable: "
               + ", ".join(f"{e.upper()} {100 * v:.0f} %" for e, v in unrel.items()) + ".")
    return out


def _table(summary: pd.DataFrame, metric: str, fmt: str) -> str:
    s = _metric(summary, metric)
    has_truth = np.isfinite(s["truth_median"]).any()
    head = "| fraction | KDE median [IQR] | NF median [IQR] |" + (" truth |" if has_truth else "") + " p (U test) |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for _, r in s.iterrows():
        cells = [_pct(r["fraction"]) if r["fraction"] >= 0.1 else f"{100 * r['fraction']:.1f} %"]
        for e in ("kde", "nf"):
            cells.append(f"{r[f'{e}_median']:{fmt}} [{r[f'{e}_q25']:{fmt}}, {r[f'{e}_q75']:{fmt}}]")
        if has_truth:
            cells.append(f"{r['truth_median']:{fmt}}")
        cells.append(f"{r['p_value']:.2g}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _paper_table(summary: pd.DataFrame) -> str:
    lines = ["| metric | paper KDE (10 % / 92 %) | paper NF (10 % / 92 %) | this run KDE (first / last fraction) "
             "| this run NF (first / last fraction) |", "|---|---|---|---|---|"]
    for metric, name in (("loglik_test", "test log-likelihood [nats]"),
                         ("loglik_front", "Pareto-front log-likelihood [nats]")):
        s = _metric(summary, metric)
        p = PAPER[metric]
        lines.append(f"| {name} | {p['kde'][0]} / {p['kde'][1]} | {p['nf'][0]} / {p['nf'][1]} | "
                     f"{s['kde_median'].iloc[0]:.2f} / {s['kde_median'].iloc[-1]:.2f} | "
                     f"{s['nf_median'].iloc[0]:.2f} / {s['nf_median'].iloc[-1]:.2f} |")
    s = _metric(summary, "probability")
    lines.append(f"| collision probability | KDE about 40 x NF | | {s['kde_median'].iloc[0]:.3g} / "
                 f"{s['kde_median'].iloc[-1]:.3g} | {s['nf_median'].iloc[0]:.3g} / {s['nf_median'].iloc[-1]:.3g} |")
    return "\n".join(lines)


def render(summary: pd.DataFrame, table: pd.DataFrame, identity: dict, wall_s: float | None = None,
           call: str = "") -> str:
    """The report as Markdown (figures referenced by their PNG names in the same folder)."""
    p = identity["preset"]
    fr = table["fraction"].unique()
    n_units = table[["fraction_index", "repetition"]].drop_duplicates().shape[0]
    total = len(p["fractions"]) * p["repetitions"]
    lines = [
        f"# Comparison study: KDE against the normalizing flow (preset `{p['name']}`)",
        "",
    ]
    if n_units < total:
        reps = table.groupby("fraction_index")["repetition"].nunique()
        lines += [f"**Partial study: {n_units} of {total} units** ({reps.min()} to {reps.max()} repetitions per "
                  "fraction so far); rerun the same command to complete it.", ""]
    lines += [
        f"Data: {identity['data']['name'] or 'given table'} ({identity['data']['rows']} rows"
        + (", drawn from a known density: the truth is shown" if identity["truth"]["known_density"] else "")
        + f"). {len(fr)} fractions from {_pct(fr.min())} to {_pct(fr.max())}, {p['repetitions']} repetitions each "
        f"({n_units} units, {len(table)} rows); risk: "
        f"method `{p['method']}`, N_MC = {p['n_mc']}, N_C = {p['n_critical']}, N_IS = {p['n_is']}; flow protocol: "
        + ("the study's exact one" if not p["flow"] else "the study's with " + ", ".join(
            f"{k} = {v}" for k, v in p["flow"].items()))
        + f"; study seed {p['seed']}.",
        "",
    ]
    if wall_s is not None:
        lines += [f"Wall time of this call: {wall_s:.0f} s{f' ({call})' if call else ''}.", ""]
    t = table.groupby("estimator")[["fit_s", "loglik_s", "risk_s"]].sum()
    lines += ["Compute per estimator, summed over units [s]: " + "; ".join(
        f"{e.upper()} fit {r.fit_s:.0f}, log-likelihoods {r.loglik_s:.0f}, risk {r.risk_s:.0f}"
        for e, r in t.iterrows()) + ".", ""]
    lines += ["## Findings (this run)", ""] + [f"- {f}" for f in findings(summary, table)] + [""]
    lines += ["## Side by side with the paper (highD data; this run's data may differ)", "", _paper_table(summary), ""]
    titles = {"loglik_test": "Held-out log-likelihood", "loglik_front": "Log-likelihood on the Pareto fronts",
              "probability": "Collision probability"}
    for metric, (stem, _, _) in FIGURES.items():
        fmt = ".3g" if metric == "probability" else ".3f"
        lines += [f"## {titles[metric]}", "", f"![{titles[metric]}]({stem}.png)", "",
                  "Median line and IQR band over the repetitions; KDE red, NF blue, truth black; triangles: "
                  f"U test p < {ALPHA}; last column: two-sided U-test p-value KDE vs NF. Paper: {PAPER[metric]['finding']}.", "", _table(summary, metric, fmt), ""]
    return "\n".join(lines)


def write_report(summary: pd.DataFrame, table: pd.DataFrame, identity: dict, out: str | Path,
                 wall_s: float | None = None, call: str = "") -> Path:
    path = Path(out) / "report.md"
    path.write_text(render(summary, table, identity, wall_s, call))
    return path
