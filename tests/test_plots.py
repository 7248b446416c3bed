"""assessment.png: readable names with units from the scenario's spec, the crude-MC collisions on top and none
clipped, the legend outside the data, the weight cap, the counts the text gives."""

from __future__ import annotations

import numpy as np
import pytest

from envs.scenarios import get_scenario
from scenario_risk.assessor import Adaptive, Assessor
from scenario_risk.plots import assessment_title, axis_labels, plot_assessment, weight_cap


@pytest.fixture(scope="module")
def estimate():
    from scenario_risk import KDE
    from scenario_risk.data import bundled

    return Assessor().estimate(KDE().fit(bundled().to_numpy()), n_mc=3000, n_critical=60, n_is=3000, seed=1,
                               method="adaptive")


def test_weight_cap_is_the_defensive_bound_and_holds(estimate):
    stage = next(s for s in estimate.stages if s["stage"] == "is")
    z_ratio = (stage["runs"] / stage["tries"]) / (estimate.n_mc / estimate.tries_mc)
    cap = weight_cap(estimate)
    assert cap == pytest.approx(z_ratio / Assessor().default_options.p_share, rel=1e-12)
    is_ = estimate.runs[estimate.runs["stage"] == "is"]
    assert is_["weight"].max() <= cap * (1 + 1e-12)


def test_weight_cap_follows_another_p_share():
    from scenario_risk import KDE
    from scenario_risk.data import bundled

    options = Adaptive(kde_share=0.75, wide_share=0.15, p_share=0.10)
    est = Assessor().estimate(KDE().fit(bundled().to_numpy()), n_mc=2000, n_critical=50, n_is=2000, seed=2,
                              method="adaptive", options=options)
    stage = next(s for s in est.stages if s["stage"] == "is")
    z_ratio = (stage["runs"] / stage["tries"]) / (est.n_mc / est.tries_mc)
    assert weight_cap(est) == pytest.approx(z_ratio / 0.10, rel=1e-12)


def test_the_paper_method_has_no_cap(estimate):
    from scenario_risk import KDE
    from scenario_risk.data import bundled

    est = Assessor().estimate(KDE().fit(bundled().to_numpy()), method="paper", n_mc=2000, n_critical=50,
                              n_is=2000, seed=0)
    assert weight_cap(est) is None


def test_figure_names_axes_in_words_marks_the_cap_and_draws_mc_collisions_on_top(estimate):
    cap = weight_cap(estimate)
    fig = plot_assessment(estimate.runs, title=assessment_title(estimate, "KDE", 0.00191), weight_cap=cap)
    axes = fig.axes
    labels = axis_labels(get_scenario("cut-in"))
    for ax in axes[:2]:
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            assert label in labels.values() and "_" not in label and "[" in label
        # the crude-MC collisions (diamonds) are drawn above everything else
        z = {c.get_zorder(): c for c in ax.collections}
        top = z[max(z)]
        assert len(top.get_offsets()) == estimate.collisions_mc
    assert not any(ax.get_legend() for ax in axes) and len(fig.legends) == 1  # one legend, outside the panels
    hist = axes[-1]
    assert any(np.allclose(line.get_xdata(), np.log10(cap)) for line in hist.get_lines())
    title = fig._suptitle.get_text()
    assert "per cut-in" in title and "95 % interval" in title and "reliable" in title and "0.00191" in title


def test_the_legend_lies_outside_every_panel(estimate):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = plot_assessment(estimate.runs, weight_cap=weight_cap(estimate))
    FigureCanvasAgg(fig).draw()
    renderer = fig.canvas.get_renderer()
    legend = fig.legends[0].get_window_extent(renderer)
    for ax in fig.axes:
        assert not legend.overlaps(ax.get_window_extent(renderer))


def test_crude_monte_carlo_alone_shows_impact_speeds_and_no_weights(estimate):
    runs = estimate.runs[estimate.runs["stage"] == "mc"]
    fig = plot_assessment(runs, title="t")
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert not any("importance" in t for t in labels) and any("crude MC collisions" in t for t in labels)
    hist = fig.axes[-1]
    assert "impact speed" in hist.get_xlabel() and "every run counts once" in hist.get_title()
    assert sum(p.get_height() for p in hist.patches) == runs["collision"].sum()


def test_the_weight_histogram_counts_the_collisions_the_text_reports(estimate):
    hist = plot_assessment(estimate.runs).axes[-1]
    assert f"weights of the {estimate.collisions_is} importance-sampling collisions" in hist.get_title()
    assert f"importance sampling: {estimate.collisions_is} collisions in the final" in estimate.summary()


def test_the_cut_ins_axes_name_the_cut_in_vehicle_with_units(estimate):
    fig = plot_assessment(estimate.runs)
    (gap, closing), (lateral, ego) = [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes[:2]]
    assert gap == "initial gap: cut-in's rear to ego's front [m]" and "cut-in vehicle [m/s]" in closing
    assert lateral == "lateral speed of the cut-in vehicle [m/s]" and ego == "initial ego speed [m/s]"


@pytest.fixture(scope="module")
def crude():
    """The cut-in's crude-MC answer (method auto): a first stage of 2000 runs sizes the final one."""
    from scenario_risk import KDE
    from scenario_risk.data import bundled

    est = Assessor().estimate(KDE().fit(bundled().to_numpy()), n_mc=2000, seed=3, rel_error=0.2)
    assert est.estimator == "crude MC"
    return est


def test_collisions_at_the_edge_of_the_exposure_are_not_clipped(crude):
    # the collisions lie where the exposure thins out (high closing and lateral speeds): every one inside its panel
    runs = crude.runs
    hits = runs[runs["collision"]].assign(closing_speed=lambda r: r["ego_speed"] - r["cutin_speed"])
    fig = plot_assessment(runs)
    for ax, (xc, yc) in zip(fig.axes[:2], (("distance", "closing_speed"), ("lateral_speed", "ego_speed"))):
        for col, (lo, hi) in ((xc, ax.get_xlim()), (yc, ax.get_ylim())):
            margin = 0.03 * (hi - lo)
            assert lo + margin < hits[col].min() and hits[col].max() < hi - margin, col


def test_the_crude_answers_histogram_counts_the_final_stage_as_the_text_does(crude):
    hist = plot_assessment(crude.runs).axes[-1]
    assert f"{crude.collisions_final} collisions of the final stage" in hist.get_title()
    assert f"crude Monte Carlo: {crude.collisions_final} collisions in {crude.n_final} runs" in crude.summary()
    assert sum(p.get_height() for p in hist.patches) == crude.collisions_final < int(crude.runs["collision"].sum())


def test_signed_impact_speeds_have_0_as_a_bin_edge_and_the_negative_ones_said(crude):
    # some cut-in collisions have the cut-in vehicle the faster (the ego braked below its speed): impact speed < 0
    runs = crude.runs
    speeds = runs.loc[runs["collision"] & runs["final"], "impact_speed"]
    below = int((speeds < 0).sum())
    assert below > 0
    hist = plot_assessment(runs).axes[-1]
    edges = {round(p.get_x(), 9) for p in hist.patches} | {round(p.get_x() + p.get_width(), 9) for p in hist.patches}
    assert 0.0 in edges and min(edges) < 0  # no bin straddles 0
    assert f"{below} below 0: the cut-in vehicle was the faster" in hist.get_title()



@pytest.fixture(scope="module")
def lead_braking_crude():
    """A crude-MC answer of the lead braking (method auto on its bundled data): two crude stages, the final one
    counted."""
    import warnings

    from scenario_risk import KDE, Assessor
    from scenario_risk.commands.common import load_parameters

    X = load_parameters(None, "assess", "lead-braking")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return Assessor(scenario="lead-braking").estimate(KDE().fit(X), n_mc=2000, seed=3, rel_error=0.2)


def test_lead_braking_axes_carry_the_specs_words_and_units(lead_braking_crude):
    import pandas as pd

    est = lead_braking_crude
    assert est.estimator == "crude MC" and est.runs.attrs["scenario"] == "lead-braking"
    spec = get_scenario("lead-braking")
    fig = plot_assessment(est.runs.copy(), title="t")  # as `assess --out` calls it: no scenario= given
    planes = fig.axes[:2]
    labels = [lab for ax in planes for lab in (ax.get_xlabel(), ax.get_ylabel())]
    assert labels == [spec.axis_label(n) for n in spec.param_names]
    assert all("[" in lab and "]" in lab for lab in labels)
    hist = fig.axes[-1]
    assert "lead vehicle" in hist.get_xlabel() and "cut-in" not in hist.get_xlabel()
    # the same labels when the scenario is given, or found from the columns of a table without attrs
    bare = pd.DataFrame(est.runs)
    bare.attrs = {}
    for fig in (plot_assessment(est.runs, scenario="lead-braking"), plot_assessment(bare)):
        assert [lab for ax in fig.axes[:2] for lab in (ax.get_xlabel(), ax.get_ylabel())] == labels


def test_the_legend_draws_both_crude_stages_and_says_which_one_counts(lead_braking_crude):
    est = lead_braking_crude
    all_hits = int(est.runs["collision"].sum())
    assert all_hits > est.collisions_final  # the first stage's collisions are drawn, not counted
    fig = plot_assessment(est.runs)
    legend = " ".join(t.get_text() for t in fig.legends[0].get_texts())
    assert f"crude MC collisions ({all_hits}; {est.collisions_final} in the final stage" in legend
    assert sum(p.get_height() for p in fig.axes[-1].patches) == est.collisions_final


def test_non_negative_impact_speeds_are_binned_from_zero(lead_braking_crude):
    from scenario_risk.plots import impact_speed_bins

    runs = lead_braking_crude.runs
    counted = runs[runs["collision"] & runs["final"]]
    assert (counted["impact_speed"] >= 0).all()  # the lead is struck from behind
    hist = plot_assessment(runs).axes[-1]
    assert min(p.get_x() for p in hist.patches) == 0.0
    edges = impact_speed_bins(np.array([-0.6, -0.1, 0.2, 17.4]), 40)
    assert 0.0 in edges and edges[0] <= -0.6 and edges[-1] >= 17.4  # signed speeds: no bin straddles 0
    assert impact_speed_bins(np.array([0.3, 5.0]), 10)[0] == 0.0

