"""The study across dimensions in numbers: the per-cell summary, the crossover answer, the Markdown report.

Pure functions of the tidy table (dims.run_dims) apart from `write_report`; every number in the report comes from
the table passed in.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from scenario_risk.study.figures import ALPHA
from scenario_risk.study.metrics import mann_whitney
from scenario_risk.study.report import holm, min_u_test_p

__all__ = ["LIKELIHOODS", "RISK", "summarize_dims", "winners", "crossover", "render", "write_report"]

LIKELIHOODS = {"loglik_test": "held-out log-likelihood", "loglik_front": "Pareto-front log-likelihood"}
"""Likelihood metrics (higher is better) -> words; the truth of `m` is `true_m`."""
RISK = "abs_log_ratio"
"""The risk metric (lower is better): |log(P / true P)| of the P under the fitted density."""
ANSWERS = ("kde", "nf", "smoothed", "empirical")
NAMES = {"kde": "KDE", "nf": "NF", "smoothed": "smoothed", "empirical": "empirical"}


def _q(v: np.ndarray) -> tuple[float, float, float]:
    v = np.asarray(v, dtype=float)
    v = v[~np.isnan(v)]
    return tuple(float(x) for x in np.quantile(v, [0.25, 0.5, 0.75])) if v.size else (math.nan,) * 3


def _finite_ranks(v: pd.Series) -> np.ndarray:
    """Values for the U test: +inf (P = 0 against a positive truth) kept as the largest, by a finite stand-in."""
    return np.nan_to_num(v.to_numpy(dtype=float), nan=np.nan, posinf=1e300)


def _paired(diff: pd.Series, larger_is_better: bool) -> dict:
    """The paired view of NF - KDE over the repetitions (same data set, same test draws): in how many the NF is
    ahead, and the exact two-sided Wilcoxon signed-rank p-value (NaN with fewer than 2 pairs or all zero)."""
    from scipy import stats

    v = _finite_ranks(diff)
    v = v[~np.isnan(v)] if larger_is_better else -v[~np.isnan(v)]
    p = math.nan
    if v.size >= 2 and np.any(v != 0):
        p = float(stats.wilcoxon(np.clip(v, -1e300, 1e300), alternative="two-sided").pvalue)
    return {"pairs": int(v.size), "nf_ahead": int(np.sum(v > 0)), "p_paired": p}


def summarize_dims(table: pd.DataFrame) -> pd.DataFrame:
    """One row per (d, n, metric) for the likelihoods and the risk: KDE and NF medians and IQRs, the paired
    difference NF - KDE per repetition (median, IQR), the truth, the two-sided Mann-Whitney U p-value KDE vs NF,
    the repetitions, and Holm's rejection over the cells of that metric; for the risk also every answer's median
    P / true P, its IQR and its coverage of the true P."""
    rows = []
    for (d, n), g in table.groupby(["d", "n"], sort=True):
        kde, nf = (g[g["estimator"] == e].set_index("repetition") for e in ("kde", "nf"))
        for metric in (*LIKELIHOODS, RISK):
            row = {"d": int(d), "n": int(n), "metric": metric, "repetitions": int(min(len(kde), len(nf)))}
            for est, rows_ in (("kde", kde), ("nf", nf)):
                q = _q(rows_[metric])
                row.update({f"{est}_q25": q[0], f"{est}_median": q[1], f"{est}_q75": q[2]})
            paired = (nf[metric] - kde[metric]).dropna()
            q = _q(paired.replace([np.inf, -np.inf], np.nan))
            row.update({"diff_q25": q[0], "diff_median": q[1], "diff_q75": q[2]})
            if metric in LIKELIHOODS:
                row["truth_median"] = float(np.median(g[f"true_{metric}"].drop_duplicates()))
                row["nf_better"] = bool(row["nf_median"] > row["kde_median"])
            else:
                row["truth_median"] = float(g["true_probability"].iloc[0])
                row["nf_better"] = bool(row["nf_median"] < row["kde_median"])
                for est in ANSWERS:
                    e = g[g["estimator"] == est]
                    q = _q(e["ratio"])
                    row.update({f"{est}_ratio_q25": q[0], f"{est}_ratio_median": q[1], f"{est}_ratio_q75": q[2],
                                f"{est}_covers": float(e["holds_truth"].mean()) if len(e) else math.nan,
                                f"{est}_units": int(len(e))})
            row.update(_paired(paired, larger_is_better=metric in LIKELIHOODS))
            row["p_value"] = mann_whitney(_finite_ranks(kde[metric]), _finite_ranks(nf[metric]))
            row["min_p"] = min_u_test_p(len(kde), len(nf)) if len(kde) and len(nf) else math.nan
            rows.append(row)
    out = pd.DataFrame(rows)
    out["holm"] = False
    for metric, g in out.groupby("metric"):
        out.loc[g.index, "holm"] = holm(g["p_value"].to_numpy(dtype=float))
    return out


def winners(summary: pd.DataFrame, metric: str, paired: bool = False) -> pd.DataFrame:
    """A (d x n) table of who wins a metric: 'NF' or 'KDE' where the U test separates them (p < 0.05), with '**'
    where it survives Holm's correction over the cells, '(NF)' or '(KDE)' where only the median is ahead (not
    separated); '' where the cell has no result. paired: each cell adds 'k/R', the repetitions in which the NF is
    ahead of the KDE on the same data and test draws."""
    s = summary[summary["metric"] == metric]
    cell = {}
    for _, r in s.iterrows():
        who = "NF" if r["nf_better"] else "KDE"
        word = (who + ("**" if r["holm"] else "")) if r["p_value"] < ALPHA else f"({who})"
        cell[(r["d"], r["n"])] = f"{word} {r['nf_ahead']}/{r['pairs']}" if paired else word
    ds, ns = sorted(s["d"].unique()), sorted(s["n"].unique())
    return pd.DataFrame([[cell.get((d, n), "") for n in ns] for d in ds], index=pd.Index(ds, name="d"),
                        columns=pd.Index(ns, name="n"))


def _from_on(words: list[tuple[int, str]]) -> int | None:
    """The first key from which on every word is an NF win (p < 0.05); None where the last one is not."""
    first = None
    for key, word in reversed(words):
        if not word.startswith("NF"):
            break
        first = key
    return first


def crossover(summary: pd.DataFrame, metric: str) -> dict[int, int | None]:
    """Per n: the smallest d of the run from which on the NF beats the KDE (p < 0.05, uncorrected) at every larger
    d run at that n; None where the NF does not win at the largest d run."""
    w = winners(summary, metric)
    return {int(n): _from_on([(int(d), w.loc[d, n]) for d in w.index if w.loc[d, n] != ""]) for n in w.columns}


def crossover_n(summary: pd.DataFrame, metric: str) -> dict[int, int | None]:
    """Per d: the smallest n of the run from which on the NF beats the KDE (p < 0.05, uncorrected) at every larger
    n run at that d; None where the NF does not win at the largest n run."""
    w = winners(summary, metric)
    return {int(d): _from_on([(int(n), w.loc[d, n]) for n in w.columns if w.loc[d, n] != ""]) for d in w.index}


def _fmt(x: float, spec: str = ".2f") -> str:
    return "n/a" if not np.isfinite(x) else format(x, spec)


def _crossover_words(summary: pd.DataFrame, metric: str, words: str) -> str:
    """Per n, where the NF and where the KDE is ahead (p < 0.05), then the crossover in n per d, in words."""
    w = winners(summary, metric)
    s = summary[summary["metric"] == metric]
    parts = []
    for n in w.columns:
        col = {int(d): w.loc[d, n] for d in w.index if w.loc[d, n] != ""}
        nf = [d for d, x in col.items() if x.startswith("NF")]
        kde = [d for d, x in col.items() if x.startswith("KDE")]
        tie = [d for d, x in col.items() if x.startswith("(")]
        said = [f"NF at d = {', '.join(map(str, nf))}" if nf else "",
                f"KDE at d = {', '.join(map(str, kde))}" if kde else "",
                f"not separated at d = {', '.join(map(str, tie))}" if tie else ""]
        parts.append(f"n = {n}: " + ", ".join(x for x in said if x))
    cn = crossover_n(summary, metric)
    cross = "; ".join(f"d = {d}: " + (f"from n = {n} on" if n is not None else "not at the largest n run")
                      for d, n in cn.items())
    reps = s["repetitions"]
    every = s[(s["pairs"] >= 5) & (s["nf_ahead"] == s["pairs"])].sort_values(["n", "d"])
    none = s[(s["pairs"] >= 5) & (s["nf_ahead"] == 0)].sort_values(["n", "d"])
    cells = lambda g: ", ".join(f"(d {d}, n {n})" for d, n in zip(g["d"], g["n"])) or "none"  # noqa: E731
    return (f"On {words}, ahead with U test p < {ALPHA} ({reps.min()} to {reps.max()} repetitions a cell): "
            + "; ".join(parts) + f". The NF beats the KDE at every larger n run: {cross}. Paired (same data, same "
            f"test draws), the NF is ahead in every repetition (of at least 5) at {cells(every)}; the KDE in every "
            f"one at {cells(none)}.")


def _cell_table(summary: pd.DataFrame, metric: str) -> str:
    s = summary[summary["metric"] == metric].sort_values(["n", "d"])
    like = metric in LIKELIHOODS
    head = ("| n | d | reps | KDE median [IQR] | NF median [IQR] | NF - KDE, paired median [IQR] | truth | p | Holm "
            "| NF ahead | paired p |"
            if like else
            "| n | d | reps | KDE abs log(P / true P) median | NF median | NF - KDE paired median | p | Holm | NF ahead "
            "| paired p |")
    lines = [head, "|" + "---:|" * (head.count("|") - 1)]
    for _, r in s.iterrows():
        p = f"{r['p_value']:.2g}" + (" (min)" if np.isclose(r["p_value"], r["min_p"]) else "")
        holm_word = "yes" if r["holm"] else "no"
        pair = f"{r['nf_ahead']} of {r['pairs']} | {_fmt(r['p_paired'], '.2g')} |"
        if like:
            lines.append(f"| {r['n']} | {r['d']} | {r['repetitions']} | {_fmt(r['kde_median'])} "
                         f"[{_fmt(r['kde_q25'])}, {_fmt(r['kde_q75'])}] | {_fmt(r['nf_median'])} "
                         f"[{_fmt(r['nf_q25'])}, {_fmt(r['nf_q75'])}] | {_fmt(r['diff_median'], '+.2f')} "
                         f"[{_fmt(r['diff_q25'], '+.2f')}, {_fmt(r['diff_q75'], '+.2f')}] | "
                         f"{_fmt(r['truth_median'])} | {p} | {holm_word} | {pair}")
        else:
            lines.append(f"| {r['n']} | {r['d']} | {r['repetitions']} | {_fmt(r['kde_median'], '.3f')} | "
                         f"{_fmt(r['nf_median'], '.3f')} | {_fmt(r['diff_median'], '+.3f')} | {p} | {holm_word} | "
                         f"{pair}")
    return "\n".join(lines)


def _risk_table(summary: pd.DataFrame) -> str:
    s = summary[summary["metric"] == RISK].sort_values(["n", "d"])
    head = "| n | d | true P | " + " | ".join(f"{NAMES[e]} P / true P [IQR], covers" for e in ANSWERS) + " |"
    lines = [head, "|" + "---:|" * (head.count("|") - 1)]
    for _, r in s.iterrows():
        cells = [f"{_fmt(r[f'{e}_ratio_median'])} [{_fmt(r[f'{e}_ratio_q25'])}, {_fmt(r[f'{e}_ratio_q75'])}], "
                 f"{_fmt(100 * r[f'{e}_covers'], '.0f')} %" for e in ANSWERS]
        lines.append(f"| {r['n']} | {r['d']} | {r['truth_median']:.4g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _markdown(frame: pd.DataFrame, skip: set) -> str:
    """A winners table; cells out of the design 'not run', cells of it without a result yet 'pending'."""
    head = "| d \\ n | " + " | ".join(str(c) for c in frame.columns) + " |"
    lines = [head, "|" + "---:|" * (len(frame.columns) + 1)]
    lines += [f"| {d} | " + " | ".join(frame.loc[d, c] or ("not run" if (d, c) in skip else "pending")
                                       for c in frame.columns) + " |" for d in frame.index]
    return "\n".join(lines)


def _costs(table: pd.DataFrame) -> str:
    t = table[table["estimator"].isin(("kde", "nf", "smoothed"))]
    g = t.groupby(["d", "n", "estimator"])[["fit_s", "risk_s"]].median().unstack("estimator")
    lines = ["| d | n | KDE fit [s] | NF fit [s] | KDE risk [s] | NF risk [s] | smoothed [s] |",
             "|---:|---:|---:|---:|---:|---:|---:|"]
    for (d, n), r in g.iterrows():
        lines.append(f"| {d} | {n} | {r[('fit_s', 'kde')]:.1f} | {r[('fit_s', 'nf')]:.1f} | "
                     f"{r[('risk_s', 'kde')]:.1f} | {r[('risk_s', 'nf')]:.1f} | {r[('risk_s', 'smoothed')]:.1f} |")
    return "\n".join(lines)


def render(summary: pd.DataFrame, table: pd.DataFrame, identity: dict, call: str = "",
           wall_s: float | None = None, total: int | None = None) -> str:
    """The report in Markdown. total: the design's units (None: not said)."""
    p = identity["preset"]
    done = table.groupby(["d", "n", "repetition"]).ngroups
    partial = "" if total is None or done == total else f" (partial: {done} of {total} units)"
    skip = {(int(d), int(n)) for d, n in p["skip"]}
    skipped = ", ".join(f"d = {d}, n = {n}" for d, n in sorted(skip)) or "none"
    fewer = ", ".join(f"d = {d}, n = {n}: {r}" for (d, n), r in p["fewer"]) or "none"
    lines = [
        f"# KDE against the normalizing flow across dimensions: {p['scenario']} family, driver {p['driver']}"
        f"{partial}",
        "",
        "## The answer",
        "",
        "- " + _crossover_words(summary, "loglik_test", "the held-out log-likelihood"),
        "- " + _crossover_words(summary, "loglik_front", "the Pareto-front log-likelihood"),
        "- " + _crossover_words(summary, RISK, "the risk (|log(P / true P)| of the P under the fitted density)"),
        "",
        f"Who wins each cell (U test p < {ALPHA}, two-sided; `**`: also after Holm's correction over the cells of "
        "that metric; in brackets: only the median ahead, not separated; then k/R: the repetitions of the cell in "
        "which the NF is ahead of the KDE on the same data set and test draws, the paired view):",
        "",
        "Held-out log-likelihood:",
        "",
        _markdown(winners(summary, "loglik_test", paired=True), skip),
        "",
        "Pareto-front log-likelihood:",
        "",
        _markdown(winners(summary, "loglik_front", paired=True), skip),
        "",
        "Risk, |log(P / true P)|:",
        "",
        _markdown(winners(summary, RISK, paired=True), skip),
        "",
        f"With R repetitions per estimator the exact U test cannot go below 2 / C(2R, R): "
        f"{min_u_test_p(5, 5):.4f} for 5, {min_u_test_p(6, 6):.4f} for 6; `(min)` in the tables marks a cell at "
        "that floor (every repetition of one estimator above every one of the other). The U test is the paper's "
        "comparison and ignores that both estimators of a repetition saw the same data and the same test draws; "
        "the paired columns use it (NF ahead in k of R repetitions; the exact Wilcoxon signed-rank test, whose "
        "floor is 2 / 2^R: 0.031 for 6 pairs, 0.0625 for 5). A test set's mean log-likelihood swings with its "
        "farthest draws (heavy-tailed speed drops), which moves both estimators of a repetition together: that "
        "common noise is what the unpaired test cannot remove.",
        "",
        "## Design",
        "",
        f"- Dimensions d = {', '.join(map(str, p['dims']))} (scenarios "
        + ", ".join(f"{d}: {s}" for d, s in sorted(_scenarios(table).items())) + f"); sizes n = "
        f"{', '.join(map(str, p['sizes']))}; {p['repetitions']} repetitions per cell; fewer: {fewer}; not run: "
        f"{skipped}.",
        "- Per unit: a fresh data set of n events drawn from the world of that d, the KDE (Gaussian, leave-one-out "
        "bandwidth) and the flow (the study's protocol"
        + (f", overrides {p['flow']}" if p["flow"] else "") + ") fitted on it; "
        f"{p['n_test']} fresh world draws as test set (mean log-likelihood; the Pareto front: test points no other "
        "test point exceeds, or undercuts, in every parameter); the truth: the world's own log-density on the same "
        "draws. Data and test draws depend on (seed, n, repetition) only, so a repetition's d = 4 data are the first "
        "four columns of its d = 20 data (common random numbers across d).",
        f"- Risk: P under each fitted density, `Assessor(scenario, driver).estimate(density, method='auto', "
        f"rel_error={p['rel_error']})` (cap {p['max_simulations']} runs), against the world's stored true P of "
        f"that d; the smoothed (`assess`'s default) and empirical answers from the same data set. "
        "`covers`: the share of units whose 95 % interval holds the true P (for the densities the interval is the "
        "simulation's only, not the density's error).",
        f"- Study seed {p['seed']}; {done} units. {call}"
        + (f" Wall time {wall_s:.0f} s." if wall_s is not None else ""),
        "",
        "## Held-out log-likelihood [nats]",
        "",
        _cell_table(summary, "loglik_test"),
        "",
        "## Pareto-front log-likelihood [nats]",
        "",
        _pareto_note(table),
        "",
        _cell_table(summary, "loglik_front"),
        "",
        "## Risk against the world's true P",
        "",
        "![P / true P against d](fig_dims_risk.png)",
        "",
        _risk_table(summary),
        "",
        "U test of |log(P / true P)|, KDE against NF:",
        "",
        _cell_table(summary, RISK),
        "",
        "## Figures",
        "",
        "![Log-likelihood shortfall from the truth against d](fig_dims_loglik.png)",
        "",
        "![NF - KDE against d](fig_dims_gap.png)",
        "",
        "## Unit costs (medians, wall time per unit on the machine of the run)",
        "",
        _costs(table),
        "",
    ]
    return "\n".join(lines)


def _scenarios(table: pd.DataFrame) -> dict[int, str]:
    return dict(table[["d", "scenario"]].drop_duplicates().itertuples(index=False, name=None))


def _pareto_note(table: pd.DataFrame) -> str:
    share = (table.drop_duplicates(["d", "n", "repetition"]).assign(s=lambda t: t["n_front"] / t["n_test"])
             .groupby("d")["s"].median())
    return ("Share of the test points on the two Pareto fronts (median): "
            + ", ".join(f"{100 * v:.0f} % at d = {d}" for d, v in share.items())
            + ". In many dimensions almost no point dominates another, so the front is most of the test set and "
            "this metric approaches the held-out one.")


def write_report(summary: pd.DataFrame, table: pd.DataFrame, identity: dict, out: str | Path, call: str = "",
                 wall_s: float | None = None, total: int | None = None) -> Path:
    path = Path(out) / "report.md"
    tmp = path.with_name(".report.md.tmp")
    tmp.write_text(render(summary, table, identity, call=call, wall_s=wall_s, total=total))
    tmp.replace(path)
    return path
