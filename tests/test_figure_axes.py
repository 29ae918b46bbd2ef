"""Figures that show what the claims measure: least axis spans, the robustness figure."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from hybridauv.analysis.figures import MIN_SPAN, _at_least_span, plot_robustness


def test_a_millimetre_wiggle_is_drawn_on_a_sensor_sized_axis():
    ax = Figure().add_subplot(1, 1, 1)
    t = np.linspace(0, 100, 200)
    ax.plot(t, 2.0 + 0.002 * np.sin(t))  # +-2 mm/s about 2 m/s
    _at_least_span(ax, MIN_SPAN["speed"])
    lo, hi = ax.get_ylim()
    assert hi - lo >= MIN_SPAN["speed"] - 1e-12 and lo < 2.0 < hi
    ax.invert_yaxis()  # depth: down is down, and stays so
    _at_least_span(ax, 1.0)
    lo, hi = ax.get_ylim()
    assert lo > hi and lo - hi >= 1.0 - 1e-12
    wide = Figure().add_subplot(1, 1, 1)
    wide.plot(t, 5.0 * np.sin(t))
    before = wide.get_ylim()
    _at_least_span(wide, 1.0)
    assert wide.get_ylim() == before  # a wide axis is left alone


def test_the_robustness_figure_has_a_cell_per_claim_and_reading(tmp_path):
    rows = [("fig7: the MSC tracks better", ["confirmed", "indistinguishable", ""]),
            ("fig4: lag > 2 s", ["contradicted", "contradicted", "contradicted"])]
    (png,) = plot_robustness(rows, ["nominal", "start: reset", "S-plane gain: equal"], tmp_path / "r", ("png",))
    assert png.is_file() and png.stat().st_size > 5_000
