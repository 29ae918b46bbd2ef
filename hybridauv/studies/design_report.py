"""What ``hybridauv design`` shows of its own checks: the DOF x speed table, the report
(``design_report.md``) and the figure of the step responses across speed.

One table row per law, response DOF (depth, heading, speed) and checked speed: the
sampled loop's omega_n T and phase margin (depth: the heave loop where heave has actuators,
else the pitch loop the guidance drives; heading: yaw; speed: surge) and, over the step
sizes simulated there, the largest overshoot, the settling time against its limit (the
worst ratio), the largest steady error against its limit, and pass/fail of every check of
that cell (:mod:`hybridauv.studies.design_check`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..analysis.figures import save_figure
from ..core.files import atomic_write_text
from .design_check import DesignCheck, DesignSpecs, SPECS

__all__ = ["TableCell", "design_table_cells", "design_table", "plot_design_steps", "design_report_text",
           "write_design_report", "REPORT_NAME", "FIGURE_NAME"]

REPORT_NAME = "design_report.md"
FIGURE_NAME = "design_steps"
_RESPONSES = ("depth", "heading", "speed")
_UNITS = {"depth": "m", "heading": "deg", "speed": "m/s"}


@dataclass(frozen=True)
class TableCell:
    """One row of the table (module doc)."""

    law: str
    dof: str
    speed: float
    omega_n_t: float
    phase_margin_deg: float
    overshoot_pct: float
    settling_time: float
    settling_limit: float
    steady_error: float
    steady_limit: float
    passed: bool
    reason: str


def _loop_dof(check: DesignCheck, law: str, response: str) -> str:
    if response == "speed":
        return "surge"
    if response == "heading":
        return "yaw"
    has_heave = any(r.law == law and r.dof == "heave" for r in check.loops)
    return "heave" if has_heave else "pitch"


def design_table_cells(check: DesignCheck) -> list[TableCell]:
    """The table's rows, in the order law, DOF, speed."""
    cells = []
    laws = list(dict.fromkeys([r.law for r in check.loops] + [r.law for r in check.steps]))
    for law in laws:
        for response in _RESPONSES:
            loop_dof = _loop_dof(check, law, response)
            for u in check.speeds:
                loops = [r for r in check.loops if r.law == law and r.speed == u and
                         (r.dof == loop_dof or (response == "depth" and r.dof in ("heave", "pitch")))]
                steps = [r for r in check.steps if r.law == law and r.speed == u and r.dof == response]
                main = next((r for r in loops if r.dof == loop_dof), None)
                if main is None and not steps:
                    continue
                settle = max(steps, key=lambda r: (r.settling_time / r.settling_limit
                                                   if math.isfinite(r.settling_time) else math.inf), default=None)
                steady = max(steps, key=lambda r: abs(r.steady_error) / r.steady_limit, default=None)
                failed = [r for r in loops + steps if not r.passed]
                reason = "; ".join(f"{r.dof} {r.step:g}: {r.reason}" if hasattr(r, "step") else f"{r.dof} loop: "
                                   f"{r.reason}" for r in failed)
                cells.append(TableCell(
                    law, response, u, main.omega_n_t if main else math.nan,
                    main.phase_margin_deg if main else math.nan,
                    100.0 * max((r.overshoot for r in steps), default=math.nan),
                    settle.settling_time if settle else math.nan, settle.settling_limit if settle else math.nan,
                    steady.steady_error if steady else math.nan, steady.steady_limit if steady else math.nan,
                    not failed, reason))
    return cells


def _fmt(x: float, spec: str = ".3g") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def design_table(check: DesignCheck, markdown: bool = False) -> str:
    """The DOF x speed table as text (aligned columns) or as a Markdown table."""
    head = ["law", "DOF", "u m/s", "wn T", "PM deg", "overshoot %", "settling s (limit)", "steady error (limit)",
            "pass"]
    rows = []
    for c in design_table_cells(check):
        settle = ("not settled" if not math.isfinite(c.settling_time) and math.isfinite(c.settling_limit)
                  else f"{_fmt(c.settling_time, '.1f')} ({_fmt(c.settling_limit, '.0f')})")
        rows.append([c.law, c.dof, f"{c.speed:.3g}", _fmt(c.omega_n_t, ".2f"), _fmt(c.phase_margin_deg, ".0f"),
                     _fmt(c.overshoot_pct, ".1f"), settle,
                     f"{_fmt(c.steady_error, '.2g')} ({_fmt(c.steady_limit, '.2g')} {_UNITS[c.dof]})",
                     "pass" if c.passed else "FAIL"])
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines) + "\n"
    widths = [max(len(h), *(len(r[k]) for r in rows)) if rows else len(h) for k, h in enumerate(head)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths))]
    lines += ["  ".join(v.ljust(w) for v, w in zip(r, widths)) for r in rows]
    return "\n".join(lines) + "\n"


def plot_design_steps(check: DesignCheck, path: Path, formats=("png",)) -> list[Path]:
    """One panel per law and response DOF: the largest step at every checked speed, as a
    share of the step (1 = the target), against time."""
    laws = list(dict.fromkeys(r.law for r in check.steps))
    if not laws:
        return []
    fig = Figure(figsize=(4.2 * len(laws), 8.5))
    axes = np.atleast_2d(fig.subplots(len(_RESPONSES), len(laws), squeeze=False))
    for col, law in enumerate(laws):
        for row, response in enumerate(_RESPONSES):
            ax = axes[row, col]
            steps = [r for r in check.steps if r.law == law and r.dof == response]
            if not steps:
                ax.set_visible(False)
                continue
            largest = max(abs(r.step) for r in steps)
            for r in steps:
                # the largest step of each speed (a speed step's size is its own at each speed)
                if (response != "speed" and abs(r.step) != largest) or r.t is None:
                    continue
                scale = r.step if response != "heading" else math.radians(r.step)
                y0 = r.response[0]
                ax.plot(r.t, (r.response - y0) / scale, label=f"{r.speed:.3g} m/s" + ("" if r.passed else " FAIL"))
            ax.axhline(1.0, color="k", lw=0.6)
            ax.axhline(1.0 + SPECS.max_overshoot, color="grey", lw=0.6, ls="--")
            size = "+-20 %" if response == "speed" else f"{largest:g} {_UNITS[response]}"
            ax.set_title(f"{law}: {response} step {size}", fontsize=9)
            ax.set_xlabel("t [s]")
            ax.set_ylabel("response / step")
            ax.legend(fontsize=7)
    fig.suptitle(f"{check.vehicle}: step responses from trim across the speed envelope "
                 f"({'all pass' if check.passed else f'{len(check.failures)} failed checks'})")
    fig.tight_layout()
    return save_figure(fig, path, formats)


def design_report_text(check: DesignCheck, command: str, notes: list[str], files: list[str],
                       specs: DesignSpecs = SPECS) -> str:
    """The Markdown of ``design_report.md``."""
    verdict = "every check passed" if check.passed else f"{len(check.failures)} checks FAILED"
    lines = [f"# Gain design of {check.vehicle}: {verdict}", "",
             f"Made by `{command}` (the procedure of docs/control.md, \"Gains\" and \"Checks\").", "",
             "Controllers: " + ", ".join(f"`{f}`" for f in files) + ".", "",
             f"Checked speeds: {', '.join(f'{u:.3g}' for u in check.speeds)} m/s (the lower edge of the switching "
             f"band, the design speed, {100 * specs.top_share:.0f} % of the speed at full thrust, and between).", "",
             "## Specs", "",
             "- no failed health check (docs/health.md: no sustained oscillation, no actuator at a limit most of "
             "the run or chattering, settled, no steady bias, below the surface)",
             f"- overshoot <= {100 * specs.max_overshoot:.0f} % of the step; settling into "
             f"{100 * specs.settling_band:.0f} % of the step within {specs.settling_factor:g} x the vehicle's own "
             f"time for it (its bang-bang minimum time on full authority, delayed by its loop's small lags T_sigma = "
             f"actuator lag + half the control period, plus its approach time constant: the hull's own, at least "
             f"4 control periods and 2 T_sigma)",
             f"- steady error <= {100 * specs.health.speed_band:.0f} % of the speed reference, "
             f"{specs.health.depth_band:g} m in depth, {math.degrees(specs.health.heading_band):g} deg in heading",
             f"- a 10 m depth step commands >= {100 * specs.pitch_share:.0f} % of the guidance's pitch limit where "
             f"the planes hold the depth",
             f"- sampled small-signal loop (control period and actuator lags): stable, gain margin >= "
             f"{specs.gain_margin_db:g} dB, phase margin >= {specs.phase_margin_deg:g} deg "
             f"(pitch, the guidance's inner loop: {specs.inner_phase_margin_deg:g} deg)", "",
             "## Constants the procedure chose, and why", ""]
    lines += [f"- {n}" for n in notes] or ["- none: every rule's constant met the checks"]
    lines += ["", "## DOF x speed", "", design_table(check, markdown=True),
              f"![step responses]({FIGURE_NAME}.png)", ""]
    if check.failures:
        lines += ["## Failed checks", ""]
        for f in check.failures:
            what = f"{f.dof} step {f.step:g}" if hasattr(f, "step") else f"{f.dof} loop"
            lines.append(f"- {f.law}, {what} at {f.speed:.3g} m/s: {f.reason}")
        lines.append("")
    return "\n".join(lines)


def write_design_report(folder: Path, check: DesignCheck, command: str, notes: list[str],
                        files: list[str]) -> list[Path]:
    """Write ``design_report.md`` and the step figure into ``folder`` (atomically)."""
    folder = Path(folder)
    written = plot_design_steps(check, folder / FIGURE_NAME)
    written.append(atomic_write_text(folder / REPORT_NAME, design_report_text(check, command, notes, files)))
    return written
