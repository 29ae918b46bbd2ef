"""Threshold bands: each claim's threshold, and the floor below which two runs are not told
apart, drawn on the panel of the quantity the claim judges (issue 19, item 4)."""

from __future__ import annotations

import numpy as np
from matplotlib.collections import PolyCollection

from hybridauv.analysis.figures import claim_bands, experiment_figure
from hybridauv.analysis.verdicts import UNIT_FLOORS
from hybridauv.scenarios.runner import run_scenario
from hybridauv.scenarios.schema import load_scenario


def test_each_band_has_the_claims_own_threshold():
    sc = load_scenario("fig1_switching_energy")
    bands = claim_bands(sc)
    thresholds = [b for b in bands if not b.floor]
    # The three "thrusters alone cannot do the task" claims (RMS depth error > 2.5 m) share one band.
    (band,) = thresholds
    values = {c.value for c in sc.claims if c.value is not None and c.metric == "rms_error"}
    assert values == {band.limit} and band.dof == "depth" and band.around_reference
    for label in ("msc_thrusters", "splane_thrusters", "pid_thrusters", "2.5 m"):
        assert label in band.label
    (floor,) = [b for b in bands if b.floor]
    assert floor.dof == "depth" and floor.limit == UNIT_FLOORS["m"]


def test_a_response_level_is_a_line_and_a_time_threshold_has_no_band():
    sc = load_scenario("fig4_speed_sine_heading")
    bands = claim_bands(sc)
    levels = [b for b in bands if not b.around_reference]
    assert [b.limit for b in levels] == [1.05]  # "minimum speed above 1.05 m/s", both laws
    assert "msc" in levels[0].label and "splane" in levels[0].label
    assert not any("lag" in b.label for b in bands)  # lag > 2 s is a time: not on a response axis
    assert all(b.dof in sc.scenario.panels for b in bands)


def test_the_figure_draws_the_bands_about_the_reference():
    sc = load_scenario("fig7_depth_sine")
    results = run_scenario(sc, duration=20.0, labels=["msc"])
    fig = experiment_figure(sc, results)
    panels = fig.axes[:2]
    for ax, dof in zip(panels, sc.scenario.panels):
        expected = [b for b in claim_bands(sc) if b.dof == dof and b.around_reference]
        fills = [c for c in ax.collections if isinstance(c, PolyCollection) and c.get_label() != "_nolegend_"]
        drawn = {c.get_label(): c for c in fills}
        assert {b.label for b in expected} <= set(drawn), (dof, [c.get_label() for c in fills])
        scale = 1.0 if dof != "heading" else 180 / np.pi
        ref = results[0].log["z_d" if dof == "depth" else "u_d"] * scale
        for band in expected:  # the band's vertices reach reference +- the claim's own limit
            ys = np.concatenate([p.vertices[:, 1] for p in drawn[band.label].get_paths()])
            assert np.isclose(ys.max(), ref.max() + band.limit * scale)
            assert np.isclose(ys.min(), ref.min() - band.limit * scale)
        lo, hi = sorted(ax.get_ylim())
        assert hi - lo >= 2 * max(b.limit for b in expected) * scale  # the whole threshold is in view
    assert panels[0].yaxis_inverted()  # depth down, bands or not


def test_the_time_the_metrics_skip_is_shaded_not_hidden():
    sc = load_scenario("fig4_speed_sine_heading")  # metrics from 50 s: the heading step at t = 0
    results = run_scenario(sc, duration=60.0, labels=["msc"])
    fig = experiment_figure(sc, results)
    heading = fig.axes[sc.scenario.panels.index("heading")]
    spans = [p for p in heading.patches if "not in the metrics" in p.get_label()]
    assert len(spans) == 1
    span = spans[0]  # a Rectangle (matplotlib >= 3.9) or a Polygon
    xs = (np.array([span.get_x(), span.get_x() + span.get_width()]) if hasattr(span, "get_width")
          else np.asarray(span.get_xy())[:, 0])
    assert np.isclose(xs.min(), 0.0) and np.isclose(xs.max(), sc.scenario.metrics_start)
    assert heading.get_xlim()[0] <= 0.0  # the step itself is on the axis
