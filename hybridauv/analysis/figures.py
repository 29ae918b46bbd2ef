"""Figures a user looks at: manoeuvre tracks and time histories (PNG/SVG, written atomically)."""

from __future__ import annotations

import struct
import threading
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
# The object-oriented API without pyplot: no GUI backend machinery, and half a second less
# start-up for every CLI command that draws.
from matplotlib import rc_context
from matplotlib.figure import Figure

from ..core.files import atomic_write
from ..core.state import CHANNELS
from ..simulation.log import SimulationLog

__all__ = ["FIGURE_DPI", "MIN_SPAN", "ClaimBand", "claim_bands", "VERDICT_COLOURS", "plot_robustness", "save_figure", "plot_maneuver", "plot_comparison",
           "plot_experiment", "experiment_figure", "FigureLayouts", "thread_layouts",
           "plot_stability_margin", "margin_figure"]

#: PNG resolution (the SVG is resolution-free). 100 dpi keeps a CLI manoeuvre's plot cheap.
FIGURE_DPI = 100


#: PNG compression level 1 of 9: the files are a fifth larger, the encoding several times faster.
_PNG_COMPRESSION = 1
#: SVG text as text, not as glyph outlines: editable in a drawing program, and half the drawing
#: time. Text unhinted: Agg renders glyph by glyph, and FreeType's hinting of each glyph was most
#: of a figure's text cost (text is most of a figure's drawing; profiled, docs/architecture.md).
_SAVE_STYLE = {"svg.fonttype": "none", "text.hinting": "no_hinting"}


def save_figure(fig, path: str | Path, formats=("png",)) -> list[Path]:
    """Save ``fig`` under ``path`` (suffix replaced per format), atomically; closes it."""
    path = Path(path)
    written = []
    with rc_context(_SAVE_STYLE):
        for fmt in formats:
            target = path.with_suffix("." + fmt)
            write = ((lambda tmp: _write_png(fig, tmp)) if fmt == "png"
                     else (lambda tmp, f=fmt: fig.savefig(tmp, format=f, dpi=FIGURE_DPI)))
            written.append(atomic_write(target, write))
    return written


def _write_png(fig, target) -> None:
    """``fig`` as a PNG at :data:`FIGURE_DPI`, RGB where the picture is opaque (every figure
    here has a white face), else RGBA: the pixels ``savefig`` would write, encoded here (rows
    unfiltered, zlib at :data:`_PNG_COMPRESSION`) in half the time Pillow's adaptive
    row filters take, and no larger on these mostly white pictures. A figure drawn again
    keeps its canvas and pixel buffer."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    fig.set_dpi(FIGURE_DPI)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    height, width = rgba.shape[:2]
    channels = 3 if rgba[..., 3].min() == 255 else 4
    rows = np.zeros((height, 1 + width * channels), np.uint8)  # each row: filter type 0, its pixels
    np.copyto(np.lib.stride_tricks.as_strided(rows[:, 1:], shape=(height, width, channels),
                                              strides=(rows.strides[0], channels, 1)), rgba[..., :channels])
    per_metre = round(FIGURE_DPI / 0.0254)
    header = struct.pack(">IIBBBBB", width, height, 8, 2 if channels == 3 else 6, 0, 0, 0)
    with open(target, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", header)
                + _png_chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1))
                + _png_chunk(b"IDAT", zlib.compress(rows, _PNG_COMPRESSION)) + _png_chunk(b"IEND", b""))


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def plot_maneuver(log: SimulationLog, title: str, path: str | Path, formats=("png",)) -> list[Path]:
    """Track (east vs north), heading, depth, speeds and actuator states of an open-loop run."""
    fig = Figure(figsize=(11, 8))
    axes = fig.subplots(2, 2)
    ax = axes[0, 0]
    ax.plot(log["y"], log["x"])
    ax.set_xlabel("east y [m]")
    ax.set_ylabel("north x [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("track")
    ax = axes[0, 1]
    ax.plot(log.t, np.degrees(np.unwrap(log["psi"])), label="psi")
    ax.plot(log.t, np.degrees(log["theta"]), label="theta")
    ax.plot(log.t, np.degrees(log["phi"]), label="phi")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("angle [deg]")
    ax.legend()
    ax = axes[1, 0]
    ax.plot(log.t, log["u"], label="u")
    ax.plot(log.t, log["v"], label="v")
    ax.plot(log.t, log["w"], label="w")
    ax2 = ax.twinx()
    ax2.plot(log.t, log["z"], "k--", label="depth z")
    ax2.invert_yaxis()
    ax2.set_ylabel("depth z [m]")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("speed [m/s]")
    ax.legend(loc="upper left")
    ax = axes[1, 1]
    for name, unit in log.units.items():
        if name in CHANNELS:
            continue
        values = log[name]
        if unit == "rad":
            ax.plot(log.t, np.degrees(values), label=f"{name} [deg]")
        else:
            scale = np.max(np.abs(values)) or 1.0
            ax.plot(log.t, values / scale, label=f"{name} [{scale:.4g} {unit}]")
    ax.set_xlabel("t [s]")
    ax.set_title("actuators")
    ax.legend(fontsize=8)
    fig.suptitle(title)
    # Fixed margins: tight_layout would measure every label (about 0.5 s of a CLI run).
    fig.subplots_adjust(left=0.07, right=0.93, bottom=0.07, top=0.92, wspace=0.3, hspace=0.3)
    return save_figure(fig, path, formats)


#: Panel of a reference DOF: (response, reference, label, scale to display, is angle).
_PANELS = {
    "speed": ("u", "u_d", "speed u [m/s]", 1.0),
    "heading": ("psi", "psi_d", "heading psi [deg]", 180.0 / np.pi),
    "depth": ("z", "z_d", "depth z [m]", 1.0),
}
_COLORS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown")
#: Line styles per variant: where two laws' lines overlap, both stay visible.
_STYLES = ("-", (0, (5, 2)), "-.", (0, (1, 1)), (0, (3, 1, 1, 1, 1, 1)), (0, (8, 3)))
#: Least span of a response panel's axis, in its displayed unit (m/s, deg, m): a +-2 mm/s
#: wiggle drawn on a 5 mm/s axis looks like an oscillation; on 0.2 m/s it is the flat line it is.
MIN_SPAN = {"speed": 0.2, "heading": 5.0, "depth": 1.0}


def _at_least_span(ax, span: float) -> None:
    """Widen the y-axis about its centre to at least ``span`` (an inverted axis stays inverted)."""
    lo, hi = ax.get_ylim()
    if abs(hi - lo) >= span:
        return
    mid, half = 0.5 * (lo + hi), 0.5 * span
    ax.set_ylim((mid + half, mid - half) if lo > hi else (mid - half, mid + half))


#: Metrics bounding the error between response and reference, in the DOF's unit: a threshold
#: on one is drawn as a band about the reference (a pointwise bound for max_abs_error, an RMS
#: level for the others: the label names the metric).
_ERROR_BOUNDS = ("max_abs_error", "rms_error", "rms_error_rising", "rms_error_falling", "oscillation_rms",
                 "steady_state_error")
#: Metrics that are a level of the response itself (drawn as a horizontal line).
_RESPONSE_LEVELS = ("response_min", "response_max")
#: Comparison metrics whose floor is the DOF's sensor floor per instant (the IAE's floor is
#: that floor held over the window, verdicts.absolute_floor): drawn as +-floor about the reference.
_FLOORED_COMPARISONS = _ERROR_BOUNDS + ("iae", "iae_distance")


@dataclass(frozen=True)
class ClaimBand:
    """A claim's threshold or tolerance on the panel of the quantity it judges (issue 19,
    figures that show what the claims measure). ``around_reference``: the band reference
    +- ``limit`` (an error bound or the indistinguishable floor); else a ``limit`` level of
    the response. ``limit`` in the DOF's SI unit (m, m/s, rad); ``label`` names the claims."""

    dof: str
    around_reference: bool
    limit: float
    label: str
    floor: bool = False  # the comparisons' indistinguishable floor (not a claim's threshold)


def claim_bands(scenario) -> list[ClaimBand]:
    """The bands of ``scenario``'s claims on its response panels: each threshold claim on an
    error bound or a response level (:data:`_ERROR_BOUNDS`, :data:`_RESPONSE_LEVELS`) at its
    own ``value`` (claims with the same metric, relation and value share one band, naming
    every variant), and per DOF with comparisons of an error measure the floor below which
    two runs are indistinguishable (:data:`~hybridauv.analysis.verdicts.UNIT_FLOORS`).
    Thresholds on a time, a count or an energy have no band on a response panel."""
    from .report import DOF_SIGNALS
    from .verdicts import RELATION_SYMBOLS, UNIT_FLOORS

    panels = scenario.scenario.panels
    grouped: dict[tuple, list[str]] = {}
    compared: dict[str, int] = {}
    for c in scenario.claims:
        if c.dof not in panels:
            continue
        if c.value is None:
            if c.metric in _FLOORED_COMPARISONS:
                compared[c.dof] = compared.get(c.dof, 0) + 1 + len(c.also)
            continue
        if c.metric in _ERROR_BOUNDS or c.metric in _RESPONSE_LEVELS:
            key = (c.dof, c.metric in _ERROR_BOUNDS, c.metric, c.relation, c.value)
            grouped.setdefault(key, []).append(c.variant)
    bands = []
    for (dof, around, metric, relation, value), variants in grouped.items():
        scale, unit = _PANELS[dof][3], _DISPLAY_UNIT[dof]
        where = "reference +- " if around else ""
        bands.append(ClaimBand(dof, around, value, f"claim: {metric} {RELATION_SYMBOLS[relation]} {where}"
                                                     f"{value * scale:g} {unit} ({', '.join(variants)})"))
    for dof, n in compared.items():
        scale, unit = _PANELS[dof][3], _DISPLAY_UNIT[dof]
        floor = UNIT_FLOORS[DOF_SIGNALS[dof][3]]
        bands.append(ClaimBand(dof, True, floor, f"indistinguishable within +-{floor * scale:.3g} {unit} "
                                                 f"({n} comparison{'s' * (n > 1)})", floor=True))
    return bands


#: DOF -> the unit its panel shows (the factor from SI is _PANELS' scale).
_DISPLAY_UNIT = {"speed": "m/s", "heading": "deg", "depth": "m"}
#: Band colours: a claim's threshold, the comparisons' floor.
_BAND_COLOUR, _FLOOR_COLOUR = "tab:olive", "tab:cyan"


def _draw_bands(ax, bands: list[ClaimBand], t, reference, scale: float) -> None:
    """Each band on ``ax`` behind the lines (``reference`` in the panel's unit, ``scale``:
    SI to it); the axis spans the bands too: a threshold is seen whole."""
    for k, band in enumerate(bands):
        colour = _FLOOR_COLOUR if band.floor else _BAND_COLOUR
        width = band.limit * scale
        if band.around_reference:
            ax.fill_between(t, reference - width, reference + width, color=colour, alpha=0.3 if band.floor else 0.18,
                            lw=0, zorder=0, label=band.label)
        else:
            ax.plot(t[[0, -1]], [width, width], color=colour, lw=1.0, ls=(0, (6, 2, 1, 2)), zorder=1,
                    label=band.label)


def plot_comparison(run: dict, recording: dict, title: str, path: str | Path, formats=("png",)) -> list[Path]:
    """A run over a recorded trajectory (:mod:`hybridauv.analysis.comparison`): both tracks on
    the same axes (east vs north), depth (or heading) of both against time, and the position
    error against time in its own panel."""
    from .comparison import position_errors

    t, at, ref, error = position_errors(run, recording)
    fig = Figure(figsize=(11, 8))
    track, other, err = fig.add_subplot(1, 2, 1), fig.add_subplot(2, 2, 2), fig.add_subplot(2, 2, 4)
    track.plot(run["y"], run["x"], lw=3, alpha=0.6, label="run")
    track.plot(ref["y"], ref["x"], "k--", label="reference")  # on top: visible where they agree
    track.set_xlabel("east y [m]")
    track.set_ylabel("north x [m]")
    track.set_aspect("equal", adjustable="datalim")
    track.set_title("track")
    track.legend()
    if "z" in ref:
        other.plot(run["t"], run["z"], lw=3, alpha=0.6, label="run")
        other.plot(t, ref["z"], "k--", label="reference")
        other.invert_yaxis()
        other.set_ylabel("depth z [m]")
    elif "psi" in ref:
        other.plot(run["t"], np.degrees(np.unwrap(run["psi"])), lw=3, alpha=0.6, label="run")
        other.plot(t, np.degrees(np.unwrap(ref["psi"])), "k--", label="reference")
        other.set_ylabel("heading psi [deg]")
    else:
        other.plot(run["t"], run["y"], lw=3, alpha=0.6, label="run")
        other.plot(t, ref["y"], "k--", label="reference")
        other.set_ylabel("east y [m]")
    other.set_xlabel("t [s]")
    other.legend()
    err.plot(t, error, "r")
    err.set_xlabel("t [s]")
    err.set_ylabel(f"{'3-D' if 'z' in ref else 'horizontal'} position error [m]")
    err.set_title(f"largest {error.max():.3g} m at t = {t[int(np.argmax(error))]:.2f} s")
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path, formats)


def plot_experiment(scenario, results, path: str | Path, formats=("png", "svg"), unhealthy: int = 0,
                    layouts: FigureLayouts | None = None) -> list[Path]:
    """:func:`experiment_figure` saved under ``path`` in each of ``formats``, drawn on a blank
    layout reused from ``layouts`` (default: this thread's, :func:`thread_layouts`): the
    files are the same as a fresh figure's, pixel for pixel."""
    layout = (layouts or thread_layouts()).experiment(len(scenario.scenario.panels), len(results))
    _draw_experiment(layout, scenario, results, unhealthy)
    return save_figure(layout.fig, path, formats)


def experiment_figure(scenario, results, unhealthy: int = 0) -> Figure:
    """``unhealthy``: the number of runs that failed a health check (said in the title). The
    paper's layout: panels (a) and (b) with the reference and every variant, then one
    actuator-activity panel per variant (propellers, tunnel thrusters, planes, rudder, eps),
    each actuator as a fraction of its command limit (surfaces solid, thrusters dotted). On
    the response panels: each claim's threshold and the comparisons' floor
    (:func:`claim_bands`), and the time before ``metrics_start`` shaded (drawn, not judged).
    A new figure (the caller's to keep); :func:`plot_experiment` draws on a reused one."""
    layout = _ExperimentLayout(len(scenario.scenario.panels), len(results))
    _draw_experiment(layout, scenario, results, unhealthy)
    return layout.fig


class _ExperimentLayout:
    """The blank figure of an experiment with ``n_panels`` response panels and ``n_var``
    variants: the axes, their fixed limits, labels, grids and margins. Creating the axes and
    their ticks is a third of a figure's cost (profiled); a reused layout pays it once."""

    def __init__(self, n_panels: int, n_var: int):
        height = 4.2 + 2.4 * n_var
        self.fig = fig = Figure(figsize=(13, height))
        grid = fig.add_gridspec(1 + n_var, 2, height_ratios=[2.0] + [1.0] * n_var)
        self.response = [fig.add_subplot(grid[0, k]) for k in range(n_panels)]
        for ax in self.response:
            ax.set_xlabel("t [s]")
            ax.grid(alpha=0.3)
        # One time axis for the actuator panels, labelled once at the bottom.
        self.actuators = []
        for i in range(n_var):
            ax = fig.add_subplot(grid[1 + i, :], sharex=self.actuators[0] if self.actuators else None)
            ax.set_ylabel("fraction of limit")
            ax.set_ylim(-1.1, 1.1)
            ax.grid(alpha=0.3)
            if i == n_var - 1:
                ax.set_xlabel("t [s]")
            else:
                ax.tick_params(labelbottom=False)
            self.actuators.append(ax)
        # Fixed margins in inches (tight_layout measures every label: a third of the figure's cost
        # in a reproduction with many variants).
        fig.subplots_adjust(left=0.06, right=0.94, bottom=0.45 / height, top=1.0 - 0.85 / height,
                            hspace=0.55, wspace=0.18)

    def clear(self) -> None:
        """Back to blank: what a drawing added is removed, autoscaling and the colour cycle reset."""
        for ax in self.response:
            _clear_data(ax)
            ax.yaxis.set_inverted(False)
            ax.set_autoscale_on(True)
        for ax in self.actuators:
            _clear_data(ax)
            ax.set_autoscalex_on(True)


def _clear_data(ax) -> None:
    """Remove what was drawn on ``ax`` (lines, bands, spans, legend), reset its data limits
    and its colour cycle; its axes, ticks, labels and fixed limits stay."""
    for artist in (*ax.lines, *ax.collections, *ax.patches, *ax.texts):
        artist.remove()
    if ax.legend_ is not None:
        ax.legend_.remove()
    ax.relim()
    ax.set_prop_cycle(None)


class FigureLayouts:
    """Blank figures by layout, reused from one drawing to the next (:func:`plot_experiment`,
    :func:`plot_stability_margin`): each is cleared before it is drawn on, and a figure from
    here is saved at once, never handed to a caller. Not for sharing between threads."""

    def __init__(self):
        self._experiments: dict[tuple[int, int], _ExperimentLayout] = {}
        self._margin: _MarginLayout | None = None

    def experiment(self, n_panels: int, n_var: int) -> _ExperimentLayout:
        layout = self._experiments.get((n_panels, n_var))
        if layout is None:
            layout = self._experiments[(n_panels, n_var)] = _ExperimentLayout(n_panels, n_var)
        else:
            layout.clear()
        return layout

    def margin(self) -> _MarginLayout:
        if self._margin is None:
            self._margin = _MarginLayout()
        else:
            self._margin.clear()
        return self._margin


_THREAD = threading.local()


def thread_layouts() -> FigureLayouts:
    """This thread's :class:`FigureLayouts` (a reproduction's worker draws every experiment
    of its jobs on it)."""
    layouts = getattr(_THREAD, "layouts", None)
    if layouts is None:
        layouts = _THREAD.layouts = FigureLayouts()
    return layouts


def _draw_experiment(layout: _ExperimentLayout, scenario, results, unhealthy: int) -> None:
    """:func:`experiment_figure`'s drawing on a blank ``layout``."""
    panels = scenario.scenario.panels
    bands = claim_bands(scenario)
    metrics_start = scenario.scenario.metrics_start or 0.0
    fig = layout.fig
    for k, dof in enumerate(panels):
        ax = layout.response[k]
        resp, ref, label, scale = _PANELS[dof]
        first = results[0].log
        ref_values = np.unwrap(first[ref]) if dof == "heading" else first[ref]
        ax.plot(first.t, ref_values * scale, "k--", lw=1.2, label="reference")
        for i, r in enumerate(results):
            y = np.unwrap(r.log[resp]) if dof == "heading" else r.log[resp]
            ax.plot(r.log.t, y * scale, color=_COLORS[i % len(_COLORS)], lw=1.1, ls=_STYLES[i % len(_STYLES)],
                    label=r.label + (" (diverged)" if r.diverged else ""))
        _draw_bands(ax, [b for b in bands if b.dof == dof], first.t, ref_values * scale, scale)
        if dof == "depth":
            ax.invert_yaxis()
        _at_least_span(ax, MIN_SPAN[dof])
        if metrics_start > 0.0:  # what the metrics skip (e.g. Fig. 4(a)'s heading step at t = 0) stays visible
            ax.axvspan(first.t[0], metrics_start, color="0.93", zorder=0,
                       label=f"t < {metrics_start:g} s: not in the metrics")
        ax.set_ylabel(label)
        ax.set_title(f"({'ab'[k]}) {dof}", y=1.0)
        ax.legend(fontsize=8)
    for i, r in enumerate(results):
        # Every actuator as a fraction of its limit on one axis (saturation reads as +-1, and one
        # axis per panel instead of two halves the drawing). One legend, on the first panel
        # (every variant drives the same actuators, drawn in the same order and style).
        ax = layout.actuators[i]
        log = r.log
        for name, unit in log.units.items():
            if not name.startswith("cmd_"):
                continue
            actuator = name[4:]
            lo, hi = (r.command_limits or {}).get(actuator, (-1.0, 1.0))
            limit = max(abs(lo), abs(hi)) or 1.0
            shown = f"{np.degrees(limit):.3g} deg" if unit == "rad" else f"{limit:.4g} {unit}"
            ax.plot(log.t, log[actuator] / limit, lw=0.9, ls="-" if unit == "rad" else ":",
                    label=f"{actuator} [/{shown}]")
        if "eps" in log.signals:
            ax.plot(log.t, log["eps"], "k", lw=1.4, label="eps(u)")
        ax.set_title(f"actuators: {r.label}", fontsize=9, y=1.0)
        if i == 0:
            ax.legend(fontsize=7, ncol=5, loc="upper right")
    info = scenario.scenario
    if unhealthy:  # never "reproduced" over a run that failed its health checks
        from .health import unhealthy_title

        fig.suptitle(f"Fig. {info.figure}: {info.description}{unhealthy_title(unhealthy)}" if info.figure
                     else f"{info.description}{unhealthy_title(unhealthy)}")
    else:
        fig.suptitle(f"Fig. {info.figure} reproduced: {info.description}" if info.figure else info.description)


def plot_stability_margin(margins: dict[str, dict], title: str, path: str | Path, formats=("png",),
                          layouts: FigureLayouts | None = None) -> list[Path]:
    """:func:`margin_figure` saved under ``path``, drawn on a blank layout reused from
    ``layouts`` (default: this thread's): the same pixels as a fresh figure's."""
    layout = (layouts or thread_layouts()).margin()
    _draw_margin(layout, margins, title)
    return save_figure(layout.fig, path, formats)


def margin_figure(margins: dict[str, dict], title: str) -> Figure:
    """Eq. 16 margin over time per MSC run: the scalar margin and the per-DOF margins (a new
    figure, the caller's to keep)."""
    layout = _MarginLayout()
    _draw_margin(layout, margins, title)
    return layout.fig


def _draw_margin(layout: _MarginLayout, margins: dict[str, dict], title: str) -> None:
    ax = layout.ax
    for i, (label, m) in enumerate(margins.items()):
        color = _COLORS[i % len(_COLORS)]
        ax.plot(m["t"], m["margin"], color=color, lw=1.2, label=f"{label}: min Ks - ||r||")
        for dof, ls in (("heave", ":"), ("pitch", "--"), ("yaw", "-.")):
            ax.plot(m["t"], m[f"margin_{dof}"], color=color, lw=0.8, ls=ls, label=f"{label}: {dof}")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, ncol=4)


class _MarginLayout:
    """The blank figure of :func:`plot_stability_margin`."""

    def __init__(self):
        self.fig = Figure(figsize=(11, 3.6))
        self.ax = ax = self.fig.subplots()
        ax.set_xlabel("t [s]")
        ax.set_ylabel("eq. 16 margin [fraction of force scale]")
        ax.grid(alpha=0.3)
        self.fig.subplots_adjust(left=0.07, right=0.98, bottom=0.14, top=0.9)

    def clear(self) -> None:
        _clear_data(self.ax)
        self.ax.set_autoscale_on(True)


#: Verdict -> colour of the robustness figure (green / red / grey; white: not applicable).
VERDICT_COLOURS = {"confirmed": "#4daf4a", "contradicted": "#e41a1c", "indistinguishable": "#bdbdbd",
                   "not testable here": "#ffffff", "not evaluated": "#ffff99"}


def plot_robustness(rows: list[tuple[str, list[str]]], readings: list[str], path: str | Path,
                    formats=("png",), title: str = "Each claim under each reading of the paper") -> list[Path]:
    """Claims x readings, each cell coloured by the claim's verdict under that reading
    (:data:`VERDICT_COLOURS`; hatched where the reading does not apply). ``rows``: (claim
    label, verdict per reading, "" where it does not apply); ``readings``: the column names."""
    from matplotlib.patches import Patch

    n, m = len(rows), len(readings)
    fig = Figure(figsize=(4.0 + 1.3 * m, 1.2 + 0.22 * n))
    ax = fig.add_subplot(1, 1, 1)
    for i, (_, verdicts) in enumerate(rows):
        for j, v in enumerate(verdicts):
            ax.add_patch(_cell(j, n - 1 - i, VERDICT_COLOURS.get(v, "#ffffff"), hatch="" if v else "//"))
    ax.set_xlim(0, m)
    ax.set_ylim(0, n)
    ax.set_xticks(np.arange(m) + 0.5, readings, rotation=20, ha="right", fontsize=8)
    ax.set_yticks(np.arange(n) + 0.5, [label for label, _ in reversed(rows)], fontsize=6)
    ax.tick_params(length=0)
    handles = [Patch(facecolor=c, edgecolor="0.5", label=v) for v, c in VERDICT_COLOURS.items()]
    handles.append(Patch(facecolor="#ffffff", edgecolor="0.5", hatch="//", label="reading does not apply"))
    ax.legend(handles=handles, fontsize=7, loc="lower left", bbox_to_anchor=(1.01, 0.0))
    ax.set_title(title, fontsize=9)
    fig.subplots_adjust(left=min(0.6, 3.6 / fig.get_figwidth()), right=1.0 - 2.0 / fig.get_figwidth(),
                        bottom=0.9 / fig.get_figheight(), top=1.0 - 0.35 / fig.get_figheight())
    return save_figure(fig, path, formats)


def _cell(x: float, y: float, colour: str, hatch: str = ""):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), 1.0, 1.0, facecolor=colour, edgecolor="0.6", linewidth=0.5, hatch=hatch)
