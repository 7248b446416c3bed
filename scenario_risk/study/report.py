"""The study's Markdown report: figures, the summary, the paper's numbers and findings computed from this run.

Every number in the findings comes from the tables passed in; the paper's numbers are quoted as the paper's.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from scenario_risk.study.figures import ALPHA, FIGURES
from scenario_risk.study.metrics import holds_truth, with_truth
from scenario_risk.study.scenario import describe, event_name, extremes

__all__ = ["PAPER", "findings", "headline", "holm", "min_u_test_p", "render", "terms", "write_report"]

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
    return f"{100 * f:.0f} %" if f >= 0.1 else f"{100 * f:.1f} %"


def _metric(summary: pd.DataFrame, metric: str) -> pd.DataFrame:
    """The summary rows of one metric that have values (the log-likelihoods have none at fraction 1)."""
    s = summary[summary["metric"] == metric].sort_values("fraction").reset_index(drop=True)
    has = np.isfinite(s[["kde_median", "nf_median"]].to_numpy(dtype=float)).any(axis=1)
    return s[has].reset_index(drop=True)


def _where(s: pd.DataFrame, mask: np.ndarray) -> str:
    """Where a condition holds, as data fractions, with the count of fractions it holds at."""
    fr = s["fraction"].to_numpy()
    k, n = int(mask.sum()), mask.size
    if k == 0:
        return f"at none of the {n} fractions"
    if k == n:
        return f"at all {n} fractions ({_pct(fr[0])} to {_pct(fr[-1])} of the data)"
    idx = np.flatnonzero(mask)
    if np.all(mask[idx[0]:]):
        return f"from {_pct(fr[idx[0]])} of the data on ({k} of the {n} fractions)"
    if np.all(mask[: idx[-1] + 1]):
        return f"up to {_pct(fr[idx[-1]])} of the data ({k} of the {n} fractions)"
    word = "fraction" if k == 1 else "fractions"
    return f"at the data {word} " + ", ".join(_pct(f) for f in fr[idx]) + f" ({k} of the {n} fractions)"


def min_u_test_p(n_a: int, n_b: int) -> float:
    """The smallest two-sided p-value the exact Mann-Whitney U test can give with samples of n_a and n_b:
    2 / C(n_a + n_b, n_a), reached when every value of one sample lies above every value of the other."""
    return min(1.0, 2.0 / math.comb(n_a + n_b, n_a))


def holm(p: np.ndarray, alpha: float = ALPHA) -> np.ndarray:
    """Holm's step-down rejections (family-wise error <= alpha) for p-values p (NaN: never rejected)."""
    p = np.asarray(p, dtype=float)
    out = np.zeros(p.size, dtype=bool)
    ok = np.flatnonzero(np.isfinite(p))
    m = ok.size
    for rank, i in enumerate(ok[np.argsort(p[ok], kind="stable")]):
        if p[i] > alpha / (m - rank):
            break
        out[i] = True
    return out


def _ratio_range(r: np.ndarray) -> str:
    r = r[np.isfinite(r)]
    if not r.size:
        return "n/a"
    return f"{np.min(r):.2g} to {np.max(r):.2g} (median {np.median(r):.2g})"


def _risk_frame(summary: pd.DataFrame) -> pd.DataFrame:
    """Per fraction: paper-P and accurate-P medians per estimator and the truth, side by side."""
    paper = summary[summary["metric"] == "probability"].set_index("fraction")
    acc = summary[summary["metric"] == "accurate_probability"].set_index("fraction").reindex(paper.index)
    out = pd.DataFrame(index=paper.index)
    for e in ("kde", "nf"):
        out[f"{e}_paper"], out[f"{e}_accurate"] = paper[f"{e}_median"], acc[f"{e}_median"]
    out["truth"] = paper["truth_median"]
    return out.sort_index()


def headline(summary: pd.DataFrame, table: pd.DataFrame, event: str = "cut-in") -> str:
    """The finding in one engineering sentence, from this run's numbers; event: what one row is ('cut-in',
    'lead-braking event', scenario.event_name)."""
    r = _risk_frame(summary)
    truth = r["truth"].to_numpy(dtype=float)
    med = lambda a: float(np.nanmedian(a)) if np.isfinite(a).any() else math.nan  # noqa: E731
    est_k = med(r["kde_paper"] / r["kde_accurate"])
    est_n = med(r["nf_paper"] / r["nf_accurate"])
    if np.isfinite(truth).all() and np.isfinite(r[["kde_accurate", "nf_accurate"]].to_numpy(dtype=float)).any():
        den_k, den_n = med(r["kde_accurate"] / truth), med(r["nf_accurate"] / truth)
        off = lambda x: abs(math.log(x)) if math.isfinite(x) and x > 0 else math.inf  # noqa: E731  factor off 1
        closer = "NF" if off(den_n) < off(den_k) else "KDE"
        big = "density" if max(off(den_k), off(den_n)) > max(off(est_k), off(est_n)) else "estimator"
        return (f"Under its own fitted density the collision probability per {event} is {den_k:.2g} x the true one "
                f"for the KDE and {den_n:.2g} x for the NF (median over fractions), so the {closer} is the closer "
                f"exposure model; the paper's one-stage estimator then multiplies these by {est_k:.2g} (KDE) and "
                f"{est_n:.2g} (NF), so the {big} error is the larger one.")
    if np.isfinite(truth).all():  # the truth, but no accurate P: the paper procedure against the truth
        return (f"The paper procedure's collision probability per {event} is {med(r['kde_paper'] / truth):.2g} x the "
                f"true one with the KDE and {med(r['nf_paper'] / truth):.2g} x with the NF (median over fractions); "
                "without the accurate P this run cannot say how much of that is the density and how much the "
                "estimator.")
    kn = med(r["kde_accurate"] / r["nf_accurate"])
    if not math.isfinite(kn):
        kn = med(r["kde_paper"] / r["nf_paper"])
        return (f"With no truth known, the KDE's collision probability per {event} is {kn:.2g} x the NF's "
                "(paper procedure, median over fractions).")
    return (f"With no truth known, the KDE's collision probability per {event} is {kn:.2g} x the NF's (accurate P "
            f"under each fitted density, median over fractions), and the paper's one-stage estimator reports "
            f"{est_k:.2g} x (KDE) and {est_n:.2g} x (NF) the accurate P of the density it was given.")


def findings(summary: pd.DataFrame, table: pd.DataFrame, event: str = "cut-in") -> list[str]:
    """Findings of this run, as sentences with this run's numbers (event: as in `headline`)."""
    if not {"kde", "nf"} <= set(table["estimator"]):
        return ["Only one estimator was run; no comparison."]
    return (_likelihood_findings(summary) + _risk_findings(summary, table, event) + _all_data_findings(summary, table)
            + _diagnostics_findings(table))


def _likelihood_findings(summary: pd.DataFrame) -> list[str]:
    """The held-out (bulk) and Pareto-front log-likelihood, against each other, the truth and the paper."""
    out = []
    # 1. the bulk
    s = _metric(summary, "loglik_test")
    if len(s):
        nf_better = (s["nf_median"] > s["kde_median"]).to_numpy()
        sig = (s["p_value"] < ALPHA).to_numpy()
        out.append(
            f"**Held-out log-likelihood (bulk).** NF's median is higher than KDE's {_where(s, nf_better)}; "
            f"significantly (U test p < {ALPHA}, uncorrected) with NF ahead {_where(s, nf_better & sig)}, with KDE "
            f"ahead {_where(s, ~nf_better & sig)}; after Holm's correction for the {len(s)} tests "
            f"{int(holm(s['p_value']).sum())} remain. Medians at {_pct(s['fraction'].iloc[0])}: KDE "
            f"{s['kde_median'].iloc[0]:.2f}, NF {s['nf_median'].iloc[0]:.2f}; at {_pct(s['fraction'].iloc[-1])}: KDE "
            f"{s['kde_median'].iloc[-1]:.2f}, NF {s['nf_median'].iloc[-1]:.2f} nats. Paper: "
            f"{PAPER['loglik_test']['finding']}.")
        if np.isfinite(s["truth_median"]).all():
            gap_k = (s["truth_median"] - s["kde_median"]).to_numpy()
            gap_n = (s["truth_median"] - s["nf_median"]).to_numpy()
            out.append(
                f"**Against the truth (bulk).** The true density scores {s['truth_median'].iloc[0]:.2f} to "
                f"{s['truth_median'].iloc[-1]:.2f} nats on the same test sets (an estimate of minus the world's "
                "entropy, -E log p); the shortfall of an estimator (an estimate of the KL divergence of the fit from "
                f"the truth) goes from {gap_k[0]:.3f} to {gap_k[-1]:.3f} nats for "
                f"KDE and from {gap_n[0]:.3f} to {gap_n[-1]:.3f} nats for NF.")
    # 2. the Pareto front
    s = _metric(summary, "loglik_front")
    if len(s):
        kde_better = (s["kde_median"] > s["nf_median"]).to_numpy()
        sig = (s["p_value"] < ALPHA).to_numpy()
        out.append(
            f"**Pareto-front test points (tails).** KDE's median is higher than NF's {_where(s, kde_better)}; "
            f"significantly (uncorrected) with KDE ahead {_where(s, kde_better & sig)}, with NF ahead "
            f"{_where(s, ~kde_better & sig)}; after Holm {int(holm(s['p_value']).sum())} of {len(s)} remain. "
            f"Medians at {_pct(s['fraction'].iloc[0])}: KDE {s['kde_median'].iloc[0]:.2f}, NF "
            f"{s['nf_median'].iloc[0]:.2f}; at {_pct(s['fraction'].iloc[-1])}: KDE {s['kde_median'].iloc[-1]:.2f}, "
            f"NF {s['nf_median'].iloc[-1]:.2f} nats"
            + (f"; truth {s['truth_median'].iloc[0]:.2f} and {s['truth_median'].iloc[-1]:.2f}"
               if np.isfinite(s["truth_median"]).all() else "")
            + f". Paper: {PAPER['loglik_front']['finding']}.")
    return out


def _risk_findings(summary: pd.DataFrame, table: pd.DataFrame, event: str) -> list[str]:
    """The collision probability: the paper procedure, the accurate P under the same densities, the truth."""
    out = []
    # 3. risk: the paper procedure, the accurate P under the same density, the truth
    r = _risk_frame(summary)
    s = summary[summary["metric"] == "probability"].sort_values("fraction").reset_index(drop=True)
    text = (f"**Collision probability per {event}.** Paper procedure, KDE's median over NF's: "
            f"{_ratio_range((r['kde_paper'] / r['nf_paper']).to_numpy(dtype=float))}")
    if np.isfinite(r[["kde_accurate", "nf_accurate"]].to_numpy(dtype=float)).any():
        text += (f"; accurate P under the same densities: "
                 f"{_ratio_range((r['kde_accurate'] / r['nf_accurate']).to_numpy(dtype=float))}")
    text += (f". Medians at {_pct(s['fraction'].iloc[0])}: KDE {s['kde_median'].iloc[0]:.3g}, NF "
             f"{s['nf_median'].iloc[0]:.3g}; at {_pct(s['fraction'].iloc[-1])}: KDE {s['kde_median'].iloc[-1]:.3g}, "
             f"NF {s['nf_median'].iloc[-1]:.3g}. Paper: {PAPER['probability']['finding']}.")
    out.append(text)
    if np.isfinite(r[["kde_accurate", "nf_accurate"]].to_numpy(dtype=float)).any():
        text = ("**Estimator error** (paper-procedure median over accurate-P median, same densities): KDE "
                f"{_ratio_range((r['kde_paper'] / r['kde_accurate']).to_numpy(dtype=float))}, NF "
                f"{_ratio_range((r['nf_paper'] / r['nf_accurate']).to_numpy(dtype=float))}.")
        cover = []
        for e in ("kde", "nf"):
            g = table[table["estimator"] == e]
            inside = (g["ci_low"] <= g["accurate_probability"]) & (g["accurate_probability"] <= g["ci_high"])
            ok = np.isfinite(g["accurate_probability"])
            if ok.any():
                cover.append(f"{e.upper()} {100 * inside[ok].mean():.0f} %")
        if cover:
            text += (" Share of the paper procedure's 95 % intervals that contain the accurate P of their own "
                     "density: " + ", ".join(cover) + ".")
        out.append(text)
        truth = r["truth"].to_numpy(dtype=float)
        if np.isfinite(truth).all():
            out.append(
                f"**Density error** (accurate-P median over the true P {truth[0]:.3g}): KDE "
                f"{_ratio_range(r['kde_accurate'].to_numpy(dtype=float) / truth)}, NF "
                f"{_ratio_range(r['nf_accurate'].to_numpy(dtype=float) / truth)}; the paper procedure against the "
                f"truth: KDE {_ratio_range(r['kde_paper'].to_numpy(dtype=float) / truth)}, NF "
                f"{_ratio_range(r['nf_paper'].to_numpy(dtype=float) / truth)}.")
    return out


def _all_data_findings(summary: pd.DataFrame, table: pd.DataFrame) -> list[str]:
    """The spread of the answers with all data (100 %): the KDE's is simulation noise alone."""
    out = []
    s = summary[summary["metric"] == "probability"].sort_values("fraction").reset_index(drop=True)
    full = s[s["fraction"] >= 1.0]
    if len(full):
        f1 = full.iloc[0]
        g = table[(table["fraction"] >= 1.0) & (table["estimator"] == "kde")]
        bw = g["kde_bandwidth"].nunique()
        rel = lambda e: (f1[f"{e}_q75"] - f1[f"{e}_q25"]) / f1[f"{e}_median"]  # noqa: E731
        acc1 = summary[(summary["metric"] == "accurate_probability") & (summary["fraction"] >= 1.0)]
        text = (f"**All data (100 %).** The KDE is the same fit in all {len(g)} repetitions ({bw} distinct "
                f"bandwidth{'s' if bw != 1 else ''}), so its spread is simulation noise alone: paper-P IQR "
                f"{f1['kde_q25']:.3g} to {f1['kde_q75']:.3g}, {100 * rel('kde'):.0f} % of the median (median reported "
                f"standard error {f1['kde_se_median']:.2g}); the NF refits from a new initialisation each time: IQR "
                f"{f1['nf_q25']:.3g} to {f1['nf_q75']:.3g}, {100 * rel('nf'):.0f} % of its median")
        if len(acc1) and np.isfinite(acc1.iloc[0][["kde_median", "nf_median"]].to_numpy(dtype=float)).all():
            a = acc1.iloc[0]
            text += (f"; accurate P IQR: KDE {a['kde_q25']:.3g} to {a['kde_q75']:.3g}, NF {a['nf_q25']:.3g} to "
                     f"{a['nf_q75']:.3g}")
        text += (". Paper: with all data the KDE's IQR is almost zero, the NF's not"
                 + (f" (with {len(g)} repetitions an IQR is a rough measure)." if len(g) < 10 else "."))
        out.append(text)
    return out


def _diagnostics_findings(table: pd.DataFrame) -> list[str]:
    """The Assessor's reliability flags, and the accurate P's that stopped short of their target."""
    out = []
    unrel = table.groupby("estimator")["reliable"].apply(lambda r_: 1 - r_.mean())
    out.append("**Risk diagnostics.** Share of paper-procedure estimates the Assessor flagged as not reliable: "
               + ", ".join(f"{e.upper()} {100 * v:.0f} %" for e, v in unrel.items()) + ".")
    if "accurate_target_met" in table and np.isfinite(table["accurate_probability"]).any():
        missed = table[~table["accurate_target_met"].astype(bool)]
        if len(missed):
            where = ", ".join(f"{e.upper()} at {_pct(f)}: {len(g)}"
                              for (e, f), g in missed.groupby(["estimator", "fraction"]))
            out.append(f"**Accurate P short of its target** in {len(missed)} of {len(table)} rows ({where}): their "
                       f"crude MC stopped at its cap of {int(missed['accurate_runs'].max())} runs with "
                       f"{int((missed['accurate_probability'] * missed['accurate_runs']).round().sum())} collisions in "
                       "all, so their P is known less well (marked * in the risk table; their exact intervals are in "
                       "results.parquet).")
    return out


def terms(summary: pd.DataFrame, table: pd.DataFrame, identity: dict) -> list[str]:
    """What the report's terms and tests mean, with this run's numbers."""
    p = identity["preset"]
    reps = table.groupby(["fraction_index", "estimator"])["repetition"].nunique()
    r = int(reps.min()) if len(reps) else p["repetitions"]
    pmin = min_u_test_p(r, r)
    k = len(_metric(summary, "loglik_test")) or len(p["fractions"])
    rel = p.get("accurate_rel")
    out = [
        "**Pareto-front test points.** The test points that no other test point exceeds in every parameter, "
        "together with those that no other test point undercuts in every parameter (the upper and the lower Pareto "
        f"front of the test set): {extremes(p.get('scenario', 'cut-in'))}, where the densities' tails "
        "decide. Their mean log-likelihood scores the tails as the held-out mean scores the bulk.",
        "**Log-likelihoods.** The mean held-out log-likelihood of a density is minus the cross-entropy of the test "
        "data under it [nats]; under the true density it estimates minus the world's entropy (-E log p). Higher is "
        "better; the gap to the truth estimates the KL divergence of the fit from the world.",
        f"**U tests.** Per fraction a two-sided Mann-Whitney U test compares the {r} KDE values with the {r} NF "
        f"values. With {r} repetitions per estimator the smallest p-value the exact test can give is 2 / C({2 * r}, "
        f"{r}) = {pmin:.2g}" + (f", above {ALPHA}: no fraction can come out significant with so few repetitions"
                                if pmin >= ALPHA else
                                f": it is reached when all {r} values of one estimator lie above all {r} of the "
                                f"other, so a 'significant' fraction here means exactly that, however far apart they "
                                "are" if pmin > ALPHA / 100 else "")
        + f". Each figure tests {k} fractions: with no real difference about {ALPHA * k:.1f} of them would come out "
        f"below {ALPHA} by chance, so the findings also count the fractions that survive Holm's correction "
        f"(family-wise error {ALPHA} per metric).",
    ]
    if rel is not None:
        out.append(
            f"**Paper P, accurate P, true P.** Paper P: the estimate of the study's procedure (crude MC, then one "
            f"importance-sampling stage from a KDE of the {p['n_critical']} most critical runs), with its reported "
            f"standard error. Accurate P: the collision probability under the same fitted density by crude Monte "
            f"Carlo, run in chunks until the exact (Clopper-Pearson) 95 % interval's half-width is at most "
            f"{100 * rel:.0f} % of P. True P: the world's (only where the data come from a known density). Density "
            "error = accurate P / true P; estimator error = paper P / accurate P.")
    return out


def _table(summary: pd.DataFrame, metric: str, fmt: str) -> str:
    s = _metric(summary, metric)
    has_truth = np.isfinite(s["truth_median"]).any()
    head = "| fraction | KDE median [IQR] | NF median [IQR] |" + (" truth |" if has_truth else "") + " p (U test) |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for _, r in s.iterrows():
        cells = [_pct(r["fraction"])]
        for e in ("kde", "nf"):
            cells.append(f"{r[f'{e}_median']:{fmt}} [{r[f'{e}_q25']:{fmt}}, {r[f'{e}_q75']:{fmt}}]")
        if has_truth:
            cells.append(f"{r['truth_median']:{fmt}}")
        cells.append(f"{r['p_value']:.2g}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _risk_table(summary: pd.DataFrame, table: pd.DataFrame) -> str:
    """Per fraction: paper P median [IQR] (median reported SE) and accurate P (median SE) per estimator, truth."""
    s = summary[summary["metric"] == "probability"].sort_values("fraction").reset_index(drop=True)
    a = summary[summary["metric"] == "accurate_probability"].set_index("fraction")
    has_acc = np.isfinite(a[["kde_median", "nf_median"]].to_numpy(dtype=float)).any() if len(a) else False
    truth_se = table.groupby("fraction")["true_std_error"].median()
    has_truth = np.isfinite(s["truth_median"]).any()
    head = "| fraction |"
    for e in ("KDE", "NF"):
        head += f" {e} paper P median [IQR] (SE) |" + (f" {e} accurate P (SE) |" if has_acc else "")
    head += (" true P (SE) |" if has_truth else "") + " p (U test, paper P) |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for _, r in s.iterrows():
        cells = [_pct(r["fraction"])]
        for e in ("kde", "nf"):
            cells.append(f"{r[f'{e}_median']:.3g} [{r[f'{e}_q25']:.3g}, {r[f'{e}_q75']:.3g}] "
                         f"({r[f'{e}_se_median']:.2g})")
            if has_acc:
                ar = a.loc[r["fraction"]]
                g = table[(table["fraction"] == r["fraction"]) & (table["estimator"] == e)]
                short = "*" if "accurate_target_met" in g and not g["accurate_target_met"].astype(bool).all() else ""
                cells.append(f"{ar[f'{e}_median']:.3g}{short} ({ar[f'{e}_se_median']:.2g})")
        if has_truth:
            cells.append(f"{r['truth_median']:.3g} ({truth_se.get(r['fraction'], np.nan):.2g})")
        cells.append(f"{r['p_value']:.2g}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _paper_table(summary: pd.DataFrame) -> str:
    lines = ["| metric | paper KDE (10 % / 92 %) | paper NF (10 % / 92 %) | this run KDE (first / last fraction) "
             "| this run NF (first / last fraction) |", "|---|---|---|---|---|"]
    for metric, name in (("loglik_test", "test log-likelihood [nats]"),
                         ("loglik_front", "Pareto-front log-likelihood [nats]")):
        s = _metric(summary, metric)
        if not len(s):
            continue
        p = PAPER[metric]
        lines.append(f"| {name} | {p['kde'][0]} / {p['kde'][1]} | {p['nf'][0]} / {p['nf'][1]} | "
                     f"{s['kde_median'].iloc[0]:.2f} / {s['kde_median'].iloc[-1]:.2f} | "
                     f"{s['nf_median'].iloc[0]:.2f} / {s['nf_median'].iloc[-1]:.2f} |")
    s = _metric(summary, "probability")
    lines.append(f"| collision probability (paper procedure) | KDE about 40 x NF | | {s['kde_median'].iloc[0]:.3g} / "
                 f"{s['kde_median'].iloc[-1]:.3g} | {s['nf_median'].iloc[0]:.3g} / {s['nf_median'].iloc[-1]:.3g} |")
    return "\n".join(lines)


def _system_words(preset: dict) -> str:
    """The system under test as the report names it: 'the FSM', 'the rss driver', 'the policy `m:A` (...)'."""
    if preset.get("policy"):
        return f"the policy `{preset['policy']}` (the vector env)"
    driver = preset.get("driver") or "fsm"
    return "the FSM" if driver == "fsm" else f"the {driver} driver"


WORLD_ORDER = ("kde", "nf", "smoothed", "empirical")
WORLD_NAMES = {"kde": "KDE (paper procedure)", "nf": "NF (paper procedure)",
               "smoothed": "smoothed data (`assess`'s default)", "empirical": "empirical (k of n)"}


def world_table(table: pd.DataFrame) -> str | None:
    """Every contender's P against the world's true P (where the study's data come from a known world): per
    estimator, over all units and at the largest fraction, the median P / true P, the share of units whose 95 %
    interval holds the truth, and the median log-width of that interval (ln high / low). None without a truth."""
    t = with_truth(table)
    if t.empty:
        return None
    top = t["fraction"].max()
    lines = ["| estimator | units | median P / true P | covers the true P | median log-width | at "
             f"{_pct(top)} of the data: median P / true P | covers | median log-width |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]

    def cells(g: pd.DataFrame) -> str:
        r = g["probability"] / g["true_probability"]
        cover = holds_truth(g)
        lo = np.maximum(g["ci_low"].to_numpy(dtype=float), 1e-300)
        w = np.log(np.maximum(g["ci_high"].to_numpy(dtype=float), 1e-300) / lo)
        return f"{r.median():.3g} | {100 * cover.mean():.0f} % | {np.median(w):.2f}"

    for e in WORLD_ORDER:
        g = t[t["estimator"] == e]
        if g.empty:
            continue
        lines.append(f"| {WORLD_NAMES[e]} | {len(g)} | {cells(g)} | {cells(g[g['fraction'] == top])} |")
    return "\n".join(lines)


def world_by_fraction(table: pd.DataFrame) -> str | None:
    """Per fraction and contender: median P / true P and, in brackets, the share of units whose 95 % interval holds
    the truth (the numbers behind fig_world). None without a truth or without the contenders."""
    t = with_truth(table)
    present = [e for e in WORLD_ORDER if (t["estimator"] == e).any()]
    if t.empty or not {"smoothed", "empirical"} & set(present):
        return None
    lines = ["| fraction | " + " | ".join(WORLD_NAMES[e] for e in present) + " |",
             "|---|" + "---:|" * len(present)]
    for f, g in t.groupby("fraction", sort=True):
        cells = []
        for e in present:
            h = g[g["estimator"] == e]
            r = (h["probability"] / h["true_probability"]).median()
            cover = holds_truth(h).mean()
            cells.append(f"{r:.2f} ({100 * cover:.0f} %)" if len(h) else "")
        lines.append(f"| {_pct(f)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render(summary: pd.DataFrame, table: pd.DataFrame, identity: dict, wall_s: float | None = None,
           call: str = "") -> str:
    """The report as Markdown (figures referenced by their PNG names in the same folder)."""
    full = table
    table = table[table["estimator"].isin(("kde", "nf"))]  # the densities; the contenders are in world_table
    p = identity["preset"]
    fr = table["fraction"].unique()
    n_units = table[["fraction_index", "repetition"]].drop_duplicates().shape[0]
    total = len(p["fractions"]) * p["repetitions"]
    from envs.scenarios import DEFAULT_SCENARIO
    from scenario_risk.data.spec import scenario_data

    scenario = p.get("scenario", DEFAULT_SCENARIO)
    spec = scenario_data(scenario)
    event = event_name(scenario)
    system = _system_words(p)
    lines = [f"# Comparison study: KDE against the normalizing flow (preset `{p['name']}`"
             + ("" if spec.is_default else f", {scenario}") + ")", ""]
    if {"kde", "nf"} <= set(table["estimator"]):
        lines += [f"**In one sentence.** {headline(summary, table, event)}", ""]
    if n_units < total:
        reps = table.groupby("fraction_index")["repetition"].nunique()
        lines += [f"**Partial study: {n_units} of {total} units** ({reps.min()} to {reps.max()} repetitions per "
                  "fraction so far); rerun the same command to complete it.", ""]
    data = identity["data"]
    lines += [f"Scenario: {describe(scenario)}; system under test: {system}.", ""]
    lines += [
        f"Data: {data['name'] or 'given table'} ({data['rows']} rows"
        + (f", the first {data['rows']} of {data['rows_in_file']} in the file (the preset's max_rows)"
           if data.get("rows_in_file", data["rows"]) > data["rows"] else "")
        + (", drawn from a known density: the truth is shown" if identity["truth"]["known_density"] else "")
        + ")" + (f"; {data['lateral_speed']}" if data.get("lateral_speed") else "")
        + f". {len(fr)} fractions from {_pct(fr.min())} to {_pct(fr.max())}, {p['repetitions']} repetitions each "
        f"({n_units} units, {len(table)} rows)" + ("; the log-likelihoods need a test set, so they stop below 100 %"
                                                  if fr.max() >= 1.0 else "")
        + f"; risk of {system}: "
        f"method `{p['method']}`, N_MC = {p['n_mc']}, N_C = {p['n_critical']}, N_IS = {p['n_is']}"
        + (f", accurate P to {100 * p['accurate_rel']:.0f} %" if p.get("accurate_rel") else "")
        + "; flow protocol: "
        + ("the study's exact one" if not p["flow"] else "the study's with " + ", ".join(
            f"{k} = {v}" for k, v in p["flow"].items()))
        + f"; study seed {p['seed']}.",
        "",
    ]
    if wall_s is not None:
        lines += [f"Wall time of this call: {wall_s:.0f} s{f' ({call})' if call else ''}.", ""]
    cols = [c for c in ("fit_s", "loglik_s", "risk_s", "accurate_s", "accurate_sample_s") if c in table]
    t = table.groupby("estimator")[cols].sum()
    lines += ["Compute per estimator, summed over units [s]: " + "; ".join(
        f"{e.upper()} fit {r.fit_s:.0f}, log-likelihoods {r.loglik_s:.0f}, risk (paper procedure) {r.risk_s:.0f}"
        + (f", accurate P {r.accurate_s:.0f} (of which drawing from the density {r.accurate_sample_s:.0f})"
           if "accurate_s" in r and np.isfinite(r.accurate_s) else "")
        for e, r in t.iterrows()) + ".", ""]
    lines += ["## Findings (this run)", ""] + [f"- {f}" for f in findings(summary, table, event)] + [""]
    lines += ["## Terms and tests", ""] + [f"- {f}" for f in terms(summary, table, identity)] + [""]
    lines += ["## Side by side with the paper (highD data; this run's data may differ)" if spec.paper_data else
              f"## Side by side with the paper (its highD cut-ins; this run's {event}s are another scenario, so "
              "only the direction of each finding compares)", "", _paper_table(summary), ""]
    world = world_table(full) if "true_probability" in full else None
    if world is not None:
        lines += ["## Against the world's true P: every answer", "",
                  "The data come from a world whose true P is known. The KDE and NF rows are the paper procedure's P "
                  "with its simulation interval under the fitted density (which holds neither the data's "
                  "uncertainty nor the density's bias); smoothed (`scenario-risk assess`'s default) and empirical "
                  "(the data points simulated themselves) answer from the same fit part of each split, with "
                  "intervals that hold the data's uncertainty.", "", world, ""]
        per_fraction = world_by_fraction(full)
        if per_fraction is not None:
            lines += ["![Every answer against the world's true P](fig_world.png)", "",
                      "Per fraction of the data: median P / true P over the repetitions and, in brackets, the share "
                      "of them whose 95 % interval holds the true P.", "", per_fraction, ""]
    titles = {"loglik_test": "Held-out log-likelihood", "loglik_front": "Log-likelihood on the Pareto fronts",
              "probability": f"Collision probability per {event}"}
    for metric, (stem, _, _) in FIGURES.items():
        lines += [f"## {titles[metric]}", "", f"![{titles[metric]}]({stem}.png)", ""]
        if metric == "probability":
            lines += ["Solid: the paper procedure's median and IQR band over the repetitions; dashed: the accurate P "
                      "under the same fitted densities; KDE red, NF blue, truth black; triangles: U test p < "
                      f"{ALPHA} (paper P, uncorrected). Table: medians [IQR] over the repetitions, in parentheses the "
                      f"median standard error of one estimate. Paper: {PAPER[metric]['finding']}.", "",
                      _risk_table(summary, table), ""]
        else:
            lines += ["Median line and IQR band over the repetitions; KDE red, NF blue, truth black; triangles: "
                      f"U test p < {ALPHA} (uncorrected); last column: two-sided U-test p-value KDE vs NF. Paper: "
                      f"{PAPER[metric]['finding']}.", "", _table(summary, metric, ".3f"), ""]
    return "\n".join(lines)


def write_report(summary: pd.DataFrame, table: pd.DataFrame, identity: dict, out: str | Path,
                 wall_s: float | None = None, call: str = "") -> Path:
    path = Path(out) / "report.md"
    path.write_text(render(summary, table, identity, wall_s, call))
    return path
