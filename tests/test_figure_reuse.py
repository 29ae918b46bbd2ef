"""A figure drawn on a reused blank layout is the figure a fresh one gives, pixel for pixel
(what a reproduction's worker does for every experiment after its first), and the PNG it
writes has the pixels ``savefig`` would write."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib import rc_context
from matplotlib.figure import Figure
from PIL import Image

from hybridauv.analysis.figures import (_SAVE_STYLE, FigureLayouts, experiment_figure, margin_figure,
                                        plot_experiment, plot_stability_margin, save_figure)
from hybridauv.scenarios.runner import run_scenario
from hybridauv.scenarios.schema import load_scenario


def _pixels(path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB"))


@pytest.fixture(scope="module")
def two_experiments():
    """Two experiments of the same layout (two response panels, one variant) that differ in
    everything else: panels (depth, inverted, vs speed and heading), bands, the shaded
    metrics_start, durations and titles."""
    depth = load_scenario("fig7_depth_sine")
    heading = load_scenario("fig4_speed_sine_heading")
    return ((depth, run_scenario(depth, duration=20.0, labels=["msc"])),
            (heading, run_scenario(heading, duration=60.0, labels=["splane"])))


@pytest.mark.parametrize("order", [(0, 1), (1, 0)])
def test_a_reused_layout_draws_the_fresh_figure(tmp_path, two_experiments, order):
    first, second = (two_experiments[k] for k in order)
    layouts = FigureLayouts()
    plot_experiment(*first, tmp_path / "first", ("png",), layouts=layouts)
    used = layouts.experiment(2, 1)  # the first's figure, cleared: the second is drawn on it
    (reused,) = plot_experiment(*second, tmp_path / "reused", ("png",), unhealthy=1, layouts=layouts)
    fresh_fig = experiment_figure(*second, unhealthy=1)
    (fresh,) = save_figure(fresh_fig, tmp_path / "fresh", ("png",))
    a, b = _pixels(reused), _pixels(fresh)
    assert a.shape == b.shape and np.array_equal(a, b), f"{np.sum(np.any(a != b, axis=-1))} pixels differ"
    # the figure reused holds the second experiment's artists, and only them
    assert len(used.fig.axes) == len(fresh_fig.axes)
    for mine, theirs in zip(used.fig.axes, fresh_fig.axes):
        assert len(mine.lines) == len(theirs.lines) and len(mine.collections) == len(theirs.collections)
        for x, y in zip(mine.lines, theirs.lines):
            assert np.array_equal(x.get_xydata(), y.get_xydata()) and x.get_label() == y.get_label()
        assert mine.get_ylim() == theirs.get_ylim() and mine.get_xlim() == theirs.get_xlim()
        assert ([t.get_text() for t in mine.get_legend().get_texts()] if mine.get_legend() else None) == \
               ([t.get_text() for t in theirs.get_legend().get_texts()] if theirs.get_legend() else None)
    log = second[1][0].log
    assert np.array_equal(used.actuators[0].lines[0].get_xdata(), log.t)


def test_a_reused_margin_figure_draws_the_fresh_one(tmp_path):
    t = np.linspace(0.0, 50.0, 501)

    def margins(scale):
        return {f"run{k}": {"t": t, "margin": scale * np.sin(t / (k + 1)),
                            **{f"margin_{d}": scale * np.cos(t / (j + 2)) for j, d in enumerate(("heave", "pitch", "yaw"))}}
                for k in range(2)}

    layouts = FigureLayouts()
    plot_stability_margin(margins(5.0), "a wide one", tmp_path / "first", layouts=layouts)
    (reused,) = plot_stability_margin(margins(0.3), "a narrow one", tmp_path / "reused", layouts=layouts)
    (fresh,) = save_figure(margin_figure(margins(0.3), "a narrow one"), tmp_path / "fresh")
    assert np.array_equal(_pixels(reused), _pixels(fresh))


def test_the_png_is_savefigs_picture_rgb_where_opaque(tmp_path):
    fig = Figure(figsize=(4, 3))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot([0, 1, 2], [0, 1, 0.5], label="a line")
    ax.fill_between([0, 2], [0, 0], [1, 1], alpha=0.3)
    ax.legend()
    with rc_context(_SAVE_STYLE):
        fig.savefig(tmp_path / "reference.png", dpi=100)
    (ours,) = save_figure(fig, tmp_path / "ours")
    ours_img, ref_img = Image.open(ours), Image.open(tmp_path / "reference.png")
    assert ours_img.mode == "RGB" and ref_img.mode == "RGBA"
    assert np.array_equal(np.asarray(ours_img), np.asarray(ref_img)[..., :3])
    assert np.allclose(ours_img.info["dpi"], (100, 100), atol=0.01)  # the resolution is stated, as savefig's
    Image.open(ours).verify()  # every chunk's CRC checked by Pillow
    fig.patch.set_alpha(0.0)  # a see-through figure keeps its alpha channel
    (clear,) = save_figure(fig, tmp_path / "clear")
    with rc_context(_SAVE_STYLE):
        fig.savefig(tmp_path / "clear_reference.png", dpi=100)
    img = Image.open(clear)
    assert img.mode == "RGBA" and np.asarray(img)[..., 3].min() < 255
    assert np.array_equal(np.asarray(img), np.asarray(Image.open(tmp_path / "clear_reference.png")))
