"""Metrics per run and DOF, the paper's claims checked against them, and the report.

Everything here is computed from run logs; nothing is written by hand. The metric
definitions are in :mod:`hybridauv.analysis.metrics`; this module decides which apply to a
DOF from the shape of its reference (sinusoid: lag, amplitude ratio, oscillation above
twice the reference frequency; step, or a constant the vehicle starts away from:
overshoot, settling and rise time; always: IAE, RMS and maximum error, the response's
range, and the reversals and total variation of the commands of the actuators serving
the DOF).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..scenarios.schema import Claim, Constant, Scenario, Sinusoid, Step
from . import metrics as m
from .energy import ENERGY_METRICS, run_energy
from .verdicts import (label_kind, CONFIRMED, CONTRADICTED, FAILS, HOLDS, INDISTINGUISHABLE, NOT_EVALUATED, NOT_TESTABLE, RELATION_SYMBOLS,
                       RELATIVE_TOLERANCE, absolute_floor, combine, compare, compare_threshold, identical_law_reason,
                       no_margin, robustness_label, tally,
                       verdict_counts)

__all__ = ["DOF_SIGNALS", "COMPARISON_TOLERANCE", "REVERSAL_DEADBAND", "MetricRow", "dof_metrics",
           "metric_unit", "RUN_DOF", "run_metrics", "CLAIM_KINDS", "ClaimResult", "claim_floor", "judge_claim", "evaluate_claims",
           "unit_of", "headline_counts", "verdict_cell", "claims_table", "label_counts", "reading_outcome",
           "claims_for_variants", "markdown_metrics_table", "EQ16_NOTE", "SUMMARY_METRICS",
           "second_reading_cell", "scenario_section", "report_markdown"]

#: reference DOF -> (response signal, reference signal, is an angle, unit)
DOF_SIGNALS = {
    "speed": ("u", "u_d", False, "m/s"),
    "heading": ("psi", "psi_d", True, "rad"),
    "depth": ("z", "z_d", False, "m"),
}
#: Relative difference below which two runs' metrics count as equal in a claim
#: (hybridauv.analysis.verdicts, where the absolute floors are too).
COMPARISON_TOLERANCE = RELATIVE_TOLERANCE
#: Command reversals smaller than this fraction of an actuator's range are ignored.
REVERSAL_DEADBAND = 0.01


@dataclass(frozen=True)
class MetricRow:
    scenario: str
    variant: str
    controller: str
    dof: str
    metric: str
    value: float
    unit: str


def _initial_value(scenario: Scenario, dof: str) -> float:
    idx = {"speed": 6, "heading": 5, "depth": 2}[dof]
    state = (*scenario.initial.eta, *scenario.initial.nu)
    return float(state[idx])


def _excitation_period(scenario: Scenario) -> float | None:
    """The period of the scenario's sinusoidal reference (the slowest if several), s."""
    periods = [r.period for r in (scenario.references.speed, scenario.references.heading,
                                  scenario.references.depth) if isinstance(r, Sinusoid)]
    return max(periods) if periods else None


def dof_metrics(scenario: Scenario, result, dof: str) -> dict[str, float]:
    """All applicable metrics of one DOF of one run (see module doc)."""
    log = result.log
    resp_name, ref_name, angle, _ = DOF_SIGNALS[dof]
    t, ref, resp = log.t, log[ref_name], log[resp_name]
    reference = getattr(scenario.references, dof)
    start = scenario.scenario.metrics_start or None
    if start is not None and start >= t[-1]:
        start = None  # a shortened run (tests, quick looks) keeps its whole record
    period, step = None, None
    if isinstance(reference, Sinusoid):
        period = reference.period
    elif isinstance(reference, Step):
        step = (reference.initial, reference.final)
    elif isinstance(reference, Constant):
        initial = _initial_value(scenario, dof)
        if abs(reference.value - initial) > 1e-9:
            step = (initial, reference.value)
    enough = period is None or (t[-1] - (start or 0.0)) >= period
    out = m.tracking_metrics(t, ref, resp, angle=angle, period=period if enough else None, t_start=start)
    t_step = reference.time if isinstance(reference, Step) else 0.0
    if step is not None and t_step < t[-2]:
        # Step metrics count from the step's own time (t = 0 for a constant the vehicle starts away from);
        # a run shortened to end before its step has none.
        sm = m.step_metrics(t, np.unwrap(resp) if angle else resp, step[0], step[1], t_step=t_step)
        out.update(overshoot=sm.overshoot, settling_time=sm.settling_time, rise_time=sm.rise_time,
                   steady_state_error=sm.steady_state_error)
    if period is None:
        err = m.angle_error(ref, resp) if angle else ref - resp
        sel = t >= (start or 0.0)
        cutoff = scenario.scenario.oscillation_cutoff_hz
        enough_samples = sel.sum() > 8
        out["oscillation_fraction"] = m.oscillation_power(t[sel], err[sel], cutoff) if enough_samples else math.nan
        excitation = _excitation_period(scenario)
        if not enough_samples:
            out["oscillation_rms"] = math.nan
        elif excitation is not None and t[sel][-1] - t[sel][0] >= excitation:
            # Held while another DOF follows a sinusoid: the oscillation the coupling forces is
            # at that sinusoid's frequency and harmonics, below any cut-off that would pass it.
            out["oscillation_rms"] = m.periodic_rms(t[sel], err[sel], excitation)
        else:
            out["oscillation_rms"] = m.oscillation_rms(t[sel], err[sel], cutoff)
    values = np.unwrap(resp) if angle else resp
    out["response_min"] = float(np.min(values[t >= (start or 0.0)]))
    out["response_max"] = float(np.max(values[t >= (start or 0.0)]))
    reversals, variation = 0, 0.0
    for name in (result.dof_actuators or {}).get(dof, ()):
        lo, hi = result.command_limits[name]
        cmd = log[f"cmd_{name}"]
        reversals += m.reversal_count(cmd, REVERSAL_DEADBAND * (hi - lo))
        variation += m.total_variation(cmd) / (hi - lo)
    out["command_reversals"] = float(reversals)
    out["command_variation"] = float(variation)
    return out


def metric_unit(metric: str, dof: str) -> str:
    """The unit of ``metric`` for ``dof`` (e.g. "m s" for a depth IAE, "J" for an energy)."""
    if metric in ENERGY_METRICS:
        return "J"
    base = DOF_SIGNALS[dof][3]
    if metric in ("response_min", "response_max"):
        return base
    if metric == "command_reversals":
        return "count"
    if metric == "command_variation":
        return "ranges"
    return m.METRIC_UNITS.get(metric, "1").format(u=base)


#: The DOF label of metrics that belong to a whole run (actuator energy).
RUN_DOF = "all"


def run_metrics(scenario: Scenario, results) -> list[MetricRow]:
    """Metric rows of every run of a scenario: every DOF, and the run's actuator energy."""
    from ..actuators.models import build_actuators
    from ..vehicle.forms import load_vehicle

    vehicle = load_vehicle(scenario.scenario.vehicle)
    act = build_actuators(vehicle)
    names = tuple(a.name for a in vehicle.actuators)
    rows = []
    for r in results:
        if len(r.log) < 2:  # diverged in its first control period: nothing to measure
            continue
        for dof in DOF_SIGNALS:
            for name, value in dof_metrics(scenario, r, dof).items():
                rows.append(MetricRow(scenario.name, r.label, r.controller, dof, name, float(value),
                                      metric_unit(name, dof)))
        for name, value in run_energy(act, names, r.log).items():
            rows.append(MetricRow(scenario.name, r.label, r.controller, RUN_DOF, name, float(value), "J"))
    return rows


#: What a claim measures (claims.csv's ``kind``): a comparison of two runs, a threshold the
#: paper's words give, or a threshold on a quantity our own tuning sets (Claim.basis).
CLAIM_KINDS = ("comparison", "threshold", "threshold on our tuning")


@dataclass(frozen=True)
class ClaimResult:
    scenario: str
    claim: Claim
    verdict: str  # one of hybridauv.analysis.verdicts.VERDICTS
    evidence: str  # the measured numbers
    reason: str = ""  # why a claim is "not testable here"
    flag: str = ""  # e.g. "no margin to fail: ..." (hybridauv.analysis.verdicts.no_margin)

    @property
    def kind(self) -> str:
        """One of :data:`CLAIM_KINDS`."""
        if self.claim.value is None:
            return "comparison"
        return "threshold on our tuning" if self.claim.basis == "our tuning" else "threshold"


def _lookup(rows, variant, dof, metric):
    for r in rows:
        if r.variant == variant and r.dof == dof and r.metric == metric:
            return r.value
    return None


def _metrics_window(scenario: Scenario) -> float:
    """The time the metrics integrate over (s): the run after metrics_start."""
    info = scenario.scenario
    start = info.metrics_start or 0.0
    return info.duration - start if start < info.duration else info.duration


def claim_floor(claim: Claim, window: float) -> float:
    """The absolute floor of a difference in ``claim``'s metric (verdicts.absolute_floor)."""
    base = "J" if claim.dof == RUN_DOF else DOF_SIGNALS[claim.dof][3]
    return absolute_floor(metric_unit(claim.metric, claim.dof), base, window)


def judge_claim(scenario: str, c: Claim, rows: list[MetricRow], floor: float,
                diverged: dict[str, str] | None = None) -> ClaimResult:
    """One claim judged on ``rows`` with the absolute ``floor`` of its metric
    (hybridauv.analysis.verdicts): every pair it compares, then one verdict."""
    diverged = diverged or {}
    verdicts, evidence, flags = [], [], []
    unit = unit_of(c)
    for a, b in [(c.variant, c.other)] + list(c.also):
        if a in diverged or (b is not None and b in diverged):
            evidence.append(f"{a if a in diverged else b} diverged")  # said loudly elsewhere (exit code)
            verdicts.append(NOT_EVALUATED)
            continue
        va = _lookup(rows, a, c.dof, c.metric)
        vb = c.value if b is None else _lookup(rows, b, c.dof, c.compared_metric)
        name_a = a if c.other_metric is None else f"{a} {c.metric}"
        name_b = "" if b is None else (b if c.other_metric is None else f"{b} {c.compared_metric}")
        if va is None or vb is None or not (math.isfinite(va) and math.isfinite(vb)):
            evidence.append(f"{name_a}: {va}, {name_b or 'value'}: {vb} (not measurable)")
            verdicts.append(NOT_EVALUATED)
            continue
        if b is None:  # a threshold is the claim's own tolerance (verdicts.compare_threshold)
            verdict = compare_threshold(va, vb, c.relation)
            if verdict == CONFIRMED and no_margin(va, vb, c.relation):
                flags.append(f"no margin to fail: {name_a} {va:.3g} against {vb:.3g}")
        else:
            verdict = compare(va, vb, c.relation, floor)
        verdicts.append(verdict)
        rel = RELATION_SYMBOLS[c.relation]
        shown = {CONFIRMED: rel, CONTRADICTED: "not " + rel}[verdict] if verdict != INDISTINGUISHABLE else "≈"
        evidence.append(f"{name_a} {va:.4g} {shown} {name_b} {vb:.4g}{unit}".replace("  ", " "))
    tolerance = (f"tolerance max({COMPARISON_TOLERANCE:.0%}, {floor:.3g}{unit})" if c.value is None
                 else f"tolerance {COMPARISON_TOLERANCE:.0%} of the threshold")
    text = "; ".join(evidence) + f" ({tolerance}" + (f"; {tally(verdicts)}" if len(verdicts) > 1 else "") + ")"
    return ClaimResult(scenario, c, combine(verdicts), text, flag="; ".join(flags))


def evaluate_claims(scenario: Scenario, rows: list[MetricRow], diverged: dict[str, str] | None = None,
                    configs: dict | None = None) -> list[ClaimResult]:
    """Judge each claim of the scenario on the measured metrics (:func:`judge_claim`).

    ``configs``: variant label -> the controller that ran; with it, a claim that compares
    variants flying the same law in its DOF is ``not testable here`` (its numbers are still
    shown)."""
    variants = {v.label: v for v in scenario.variants}
    window = _metrics_window(scenario)
    out = []
    for c in scenario.claims:
        judged = judge_claim(scenario.name, c, rows, claim_floor(c, window), diverged)
        reason = identical_law_reason(c, variants, configs) if configs else None
        if reason is not None and judged.verdict != NOT_EVALUATED:
            judged = ClaimResult(scenario.name, c, NOT_TESTABLE, judged.evidence, reason, judged.flag)
        out.append(judged)
    return out


def unit_of(claim: Claim) -> str:
    """" m s", " rad" ...: the claim metric's unit as shown after a number ("" if none)."""
    unit = metric_unit(claim.metric, claim.dof)
    return "" if unit in ("1", "count") else f" {unit}"


def claims_for_variants(scenario: Scenario, labels: set[str]) -> tuple[Claim, ...]:
    """The claims whose variants were all run."""
    keep = []
    for c in scenario.claims:
        names = {c.variant, *([c.other] if c.other else []), *[x for p in c.also for x in p]}
        if names <= labels:
            keep.append(c)
    return tuple(keep)


def markdown_metrics_table(rows: list[MetricRow], metrics: tuple[str, ...] | None = None) -> str:
    """Rows: variant x DOF; columns: metrics."""
    metrics = metrics or tuple(dict.fromkeys(r.metric for r in rows))
    keys = list(dict.fromkeys((r.variant, r.dof) for r in rows))
    head = "| variant | DOF | " + " | ".join(metrics) + " |"
    sep = "|---|---|" + "---|" * len(metrics)
    lines = [head, sep]
    for variant, dof in keys:
        cells = []
        for metric in metrics:
            v = _lookup(rows, variant, dof, metric)
            cells.append("" if v is None else (f"{v:.4g}" if math.isfinite(v) else "n/a"))
        lines.append(f"| {variant} | {dof} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: What the report says about eq. 16 (docs/control.md, "What eq. 16 guarantees").
EQ16_NOTE = """## A note on eq. 16

The paper presents eq. 16, lambda_min(Ks) >= ||M y_dot + (C + D) y + G_tilde|| / exp(alpha u^2),
as the condition for V_dot < 0 and concludes that s -> 0. Its step from eq. 14 to eq. 15
needs s^T h(s) >= ||s||, true for a sign function but false for the MSC's bounded
h(s) = tanh(s/2): |s_i| tanh(|s_i|/2) < |s_i| for every s_i != 0, and ~ s_i^2/2 near 0, so
nothing can be concluded near s = 0. What the argument gives is **ultimate boundedness**:
for any delta > 0, if lambda_min(Ks) exp(alpha u^2) tanh(delta/2) > ||r||, s enters and stays in a
ball of radius O(delta). Eq. 16 itself is the condition for the bounded force to balance the
residual r at all; with a steady residual the MSC settles at s* = 2 atanh(r / (Ks exp(alpha u^2)))
per DOF, a static error whenever G_hat differs from G. The eq. 16 margins below are therefore
diagnostics of that force balance, not stability certificates (docs/control.md)."""

SUMMARY_METRICS = ("iae", "rms_error", "max_abs_error", "lag", "amplitude_ratio", "overshoot", "settling_time",
                   "rise_time", "oscillation_rms", "response_min", "response_max", "command_reversals",
                   "command_variation")


def second_reading_cell(first: ClaimResult, second: ClaimResult | None) -> str:
    """A claim's verdict under a second reading: "same" when it agrees, else verdict and numbers;
    "does not apply" where the reading changes none of the claim's runs (readings.toml)."""
    if second is None:
        return "does not apply"
    if second.verdict == first.verdict:
        return "same"
    return f"**{second.verdict}**: {second.evidence}"


def scenario_section(scenario: Scenario, rows: list[MetricRow], claims: list[ClaimResult], figures: list[str],
                     diverged: dict[str, str], readings=(), health=()) -> str:
    """The Markdown section of one experiment (``second``: the claims under a second reading;
    ``health``: the runs' health checks, hybridauv.analysis.health)."""
    from .health import health_section, unhealthy_count, unhealthy_title

    info = scenario.scenario
    title = unhealthy_title(unhealthy_count(health))
    parts = [f"## Fig. {info.figure}: {info.description}{title}" if info.figure else
             f"## {info.description or scenario.name}{title}",
             "", f"Scenario `{scenario.name}`, vehicle `{info.vehicle}`, {info.duration:g} s, plant step "
             f"{info.plant_step:g} s.", ""]
    if info.notes:
        parts += ["Choices where the paper is silent:", ""] + [f"- {n}" for n in info.notes] + [""]
    for f in figures:
        parts += [f"![{scenario.name}]({f})", ""]
    for label, msg in diverged.items():
        parts += [f"**{label} diverged**: {msg}", ""]
    if health:
        parts += [health_section(health)]
    if claims:
        parts += [claims_table(claims, [(name, axis, theirs) for name, axis, theirs in readings]), ""]
    present = [k for k in SUMMARY_METRICS if any(r.metric == k for r in rows)]
    dof_rows = [r for r in rows if r.dof in DOF_SIGNALS]
    parts += ["Metrics (errors are reference - response; SI units: m, m/s, rad, s; all in metrics.csv):", "",
              markdown_metrics_table(dof_rows, tuple(present)), ""]
    energy = [r for r in rows if r.dof == RUN_DOF and r.metric in ENERGY_METRICS]
    if energy:
        parts += ["Actuator energy per run, kJ (propeller shaft power, tunnel thrusters by momentum "
                  "theory; models in `hybridauv/analysis/energy.py`):", "",
                  "| variant | propellers | tunnel thrusters | total |", "|---|---|---|---|"]
        for label in dict.fromkeys(r.variant for r in energy):
            v = {r.metric: r.value for r in energy if r.variant == label}
            parts.append(f"| {label} | " + " | ".join(
                f"{v[k] / 1e3:.4g}" if math.isfinite(v[k]) else "n/a" for k in ENERGY_METRICS) + " |")
        parts.append("")
    margin = [r for r in rows if r.metric.startswith("eq16_")]
    if margin:
        parts += ["Eq. 16 margin (the force-balance condition of the MSC's Lyapunov argument, evaluated "
                  "with the true model along the run; positive = it holds; with the bounded h it gives "
                  "ultimate boundedness at best, see the note on eq. 16; figure eq16_margin.png):", ""]
        for label in dict.fromkeys(r.variant for r in margin):
            v = {r.metric: r.value for r in margin if r.variant == label}
            parts.append(f"- {label}: holds {100 * v['eq16_holds_fraction']:.0f} % of the run, minimum margin "
                         f"{v['eq16_min_margin']:.3g}, final {v['eq16_final_margin']:.3g}")
        parts.append("")
    return "\n".join(parts)


def headline_counts(claims, labels: list[str] | None = None) -> str:
    """The report's headline: how many claims were checked and what they gave, the claims
    that test the paper's laws apart from those that cannot (identical laws) and from the
    thresholds on our own tuning; with ``labels`` (aligned), the robustness labels over
    the readings of the paper first."""
    labels = labels if labels is not None else [None] * len(claims)
    paper = [(c, lab) for c, lab in zip(claims, labels)
             if c.verdict != NOT_TESTABLE and c.kind != "threshold on our tuning"]
    same = [c for c in claims if c.verdict == NOT_TESTABLE]
    ours = [c for c in claims if c.verdict != NOT_TESTABLE and c.kind == "threshold on our tuning"]
    parts = [f"**Claims checked: {len(claims)}.**"]
    if any(lab is not None for _, lab in paper):
        parts.append(f"Over the readings of the paper, of the {len(paper)} that test the paper's laws: "
                     f"**{label_counts([lab for _, lab in paper])}**.")
    parts.append(f"Of the {len(paper)} that test the paper's laws, on the nominal reading: "
                 f"{verdict_counts(c.verdict for c, _ in paper) or 'none'}.")
    if same:
        parts.append(f"{len(same)} not testable here (the compared variants fly one and the same law in the "
                     f"claim's DOF; the reason is in the table).")
    if ours:
        parts.append(f"{len(ours)} thresholds on our own tuning (they describe our controllers, not the "
                     f"paper's laws): {verdict_counts(c.verdict for c in ours)}.")
    return " ".join(parts)


def verdict_cell(c: ClaimResult) -> str:
    """A claim's verdict as the report's tables show it (with why it is not testable, or
    that its threshold is on our tuning)."""
    if c.verdict == NOT_TESTABLE:
        return f"**{c.verdict}**: {c.reason}"
    flag = f" ({c.flag})" if c.flag else ""
    if c.kind == "threshold on our tuning":
        return f"**{c.verdict}** (threshold on our tuning){flag}"
    return f"**{c.verdict}**{flag}"


def claims_table(claims: list[ClaimResult], readings=(), experiment: bool = False) -> str:
    """Markdown: per claim its robustness label first, then its verdict and numbers on the
    nominal reading, then its verdict under each other reading ("same", or the verdict with
    its numbers). ``readings``: (name, axis title, results aligned with ``claims`` or a dict
    claim index -> result for a subset); ``experiment``: a first column naming it."""
    readings = [(name, axis, dict(enumerate(theirs)) if isinstance(theirs, list) else theirs)
                for name, axis, theirs in readings]
    head = (["experiment"] if experiment else []) + ["panel", "the paper's claim", "label", "verdict", "measured"]
    head += [name for name, _, _ in readings]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i, c in enumerate(claims):
        others = [(axis, theirs[i], name) for name, axis, theirs in readings if i in theirs]
        label = robustness_label(c.verdict, [reading_outcome(axis, o, name) for axis, o, name in others])
        cells = ([c.scenario] if experiment else []) + [c.claim.panel, c.claim.text, f"**{label}**", verdict_cell(c),
                                                        c.evidence]
        cells += [second_reading_cell(c, theirs.get(i)) for _, _, theirs in readings]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def reading_outcome(axis: str, judged: ClaimResult, name: str = "") -> tuple[str, str, str, str]:
    """(axis, verdict, why, reading name) of a claim under one reading, as
    :func:`~hybridauv.analysis.verdicts.robustness_label` takes it (why: the evidence of a
    claim the reading could not evaluate)."""
    return axis, judged.verdict, judged.evidence if judged.verdict == NOT_EVALUATED else "", name


def label_counts(labels: list[str]) -> str:
    """"12 holds under every reading, 3 depends on start": the labels of a list."""
    counts: dict[str, int] = {}
    for label in map(label_kind, labels):  # without the note on the readings that could not judge it
        counts[label] = counts.get(label, 0) + 1
    order = [HOLDS, FAILS]
    keys = [k for k in order if k in counts] + sorted(k for k in counts if k not in order)
    return ", ".join(f"{counts[k]} {k}" for k in keys)


def report_markdown(sections: list[str], claim_results: list[ClaimResult], header: str,
                    preamble: str = "", readings: list | None = None) -> str:
    """The whole report: every claim with its robustness label, its verdict and measured
    evidence, its verdict under each other reading; ``preamble`` (e.g. what eq. 16
    guarantees); then one section per experiment.

    ``readings``: per claim (aligned with ``claim_results``), a dict reading name ->
    (axis title, ClaimResult) of the other readings that apply to its experiment.
    """
    readings = readings or [{} for _ in claim_results]
    names = list(dict.fromkeys(n for r in readings for n in r))
    labels = [robustness_label(c.verdict, [reading_outcome(axis, o, name) for name, (axis, o) in r.items()])
              for c, r in zip(claim_results, readings)]
    lines = [header, "", headline_counts(claim_results, labels)]
    for name in names:
        pairs = [(c, r[name][1]) for c, r in zip(claim_results, readings) if name in r]
        differ = sum(1 for c, o in pairs if o.verdict != c.verdict)
        lines.append(f"Under the reading \"{name}\" ({len(pairs)} claims): "
                     f"{verdict_counts(o.verdict for _, o in pairs)}; {differ} verdicts differ from the nominal.")
    lines.append("")
    table = [(name, next(r[name][0] for r in readings if name in r),
              {i: r[name][1] for i, r in enumerate(readings) if name in r}) for name in names]
    lines.append(claims_table(claim_results, table, experiment=True))
    if preamble:
        lines += ["", preamble]
    return "\n".join(lines + [""] + sections)
