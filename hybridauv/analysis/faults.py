"""What a fault did, measured from the logs: detection, tracking after it, the unmet demand.

For a scenario that injects faults or compares fault tolerance (``<law>_aware`` vs
``<law>_unaware`` variants), per run:

- ``detection_time`` (s): first control instant at or after a fault's start at which the
  aware stack's detector reports the faulty actuator unusable (``health_<a>`` < 1), minus
  the start; NaN if never (a fault its feedback cannot show, or the unaware stack, which
  has no detector). ``false_alarms`` (count): actuators reported unusable that carry no
  injected fault, or a faulty one reported before its fault starts.
- ``true_residual_rms_<DOF>`` (N or N m), after the first fault: RMS of the demand minus
  the force the actuators really gave, linearised as the stack linearises it
  (:func:`~hybridauv.allocation.distribution._effectiveness_matrix` at the true velocity,
  each actuator's effort from its true state, times its injected efficiency). The stack's
  own ``residual_*`` is what it believes; an unaware stack believes a stuck plane obeys.
- ``wrong_sign_pitch_steps`` (count): control steps whose true pitch moment has the
  opposite sign of the demand (both beyond 0.1 % of the pitch force scale; the actuators'
  lag counts here too); ``wrong_sign_pitch_allocated``: the same for the moment the
  stack's distribution itself allotted (its ``achieved_M``: the Z/M weakness shows here).
- ``max_abs_pitch`` (rad) after the first fault: what holding depth cost in attitude;
  ``force_scale_<DOF>`` (N, N m): the controller's, to judge the residuals by.

Tracking errors after the fault are the ordinary metrics with ``metrics_start`` at the
fault time (the scenario files set it). :func:`fault_section` writes the report's
paragraph: aware vs unaware per law, and a verdict from the numbers.
"""

from __future__ import annotations

import math

import numpy as np

from ..actuators.models import build_actuators, _command_to_effort
from ..allocation.distribution import CONTROLLED, _effectiveness_matrix
from ..core.kernels import hot_kernel
from ..simulation.faults import ACTUATOR_FAULTS, first_fault_time
from .report import DOF_SIGNALS, MetricRow

__all__ = ["DOF_LABELS", "VERDICT_MARGIN", "RESIDUAL_SHARE", "UNAFFECTED", "compares_faults",
           "true_forces", "run_fault_metrics", "FAULT_UNITS", "fault_rows", "fault_section"]

DOF_LABELS = ("X", "Y", "Z", "K", "M", "N")
#: A run is "better" / "worse" than another when its error differs by more than this fraction.
VERDICT_MARGIN = 0.1
#: Share of a DOF's force scale above which a true residual counts as demand nobody gave.
RESIDUAL_SHARE = 0.1
#: RMS errors below which a DOF counts as unaffected (both runs): m/s, rad, m.
UNAFFECTED = {"speed": 0.01, "heading": 0.005, "depth": 0.02}


def compares_faults(scenario) -> bool:
    """True when the scenario injects faults or compares fault-aware against unaware variants."""
    return bool(scenario.faults) or scenario.compares_fault_tolerance


def _control_rows(log) -> np.ndarray:
    """Indices of the log rows at control instants (one per control step)."""
    period = log.meta["control_period"]
    every = max(int(round(period / log.meta["sample_dt"])), 1)
    return np.arange(0, len(log.t) - 1, every)


def true_forces(log, vehicle) -> np.ndarray:
    """(n, 6) linearised force the actuators really gave at each control instant (module doc)."""
    act = build_actuators(vehicle)
    names = [a.name for a in vehicle.actuators]
    n_act = len(names)
    rows = _control_rows(log)
    nu = np.column_stack([log[c] for c in ("u", "v", "w", "p", "q", "r")])[rows]
    states = np.column_stack([log[a] for a in names])[rows]
    eff = (np.column_stack([log[f"efficiency_{a}"] for a in names])[rows]
           if f"efficiency_{names[0]}" in log.signals else np.ones((rows.size, n_act)))
    B, efforts = np.zeros((rows.size, 6, n_act)), np.zeros((rows.size, n_act))
    _effectiveness_and_efforts(act, np.ascontiguousarray(nu), np.ascontiguousarray(states), B, efforts,
                               np.zeros(n_act), np.zeros(n_act))
    applied = efforts * eff
    out = np.zeros((rows.size, 6))
    for k in range(rows.size):  # numpy's product, as the stack's distribution checks it
        out[k] = B[k] @ applied[k]
    return out


@hot_kernel
def _effectiveness_and_efforts(act, nu, states, B_out, efforts_out, lo, hi):
    """Per control instant k: ``B_out[k]`` the effectiveness matrix at ``nu[k]`` and
    ``efforts_out[k, j]`` actuator j's effort at its state ``states[k, j]``, in one kernel
    call (a Python call per instant and actuator cost ~0.3 s per reproduce)."""
    for k in range(nu.shape[0]):
        _effectiveness_matrix(act, nu[k], B_out[k], lo, hi)
        for j in range(states.shape[1]):
            efforts_out[k, j] = _command_to_effort(act, j, nu[k], states[k, j])


def run_fault_metrics(scenario, result, vehicle) -> dict[str, float]:
    """The module doc's measures for one run."""
    log = result.log
    t_fault = first_fault_time(scenario.faults)
    start = t_fault if t_fault is not None else 0.0
    rows = _control_rows(log)
    t = log.t[rows]
    after = t >= start
    out: dict[str, float] = {}
    names = [a.name for a in vehicle.actuators]
    faulty = {f.actuator: f.start for f in scenario.faults if isinstance(f, ACTUATOR_FAULTS)}
    aware = f"health_{names[0]}" in log.signals
    if aware:
        bad = {a: log[f"health_{a}"][rows] < 1.0 for a in names}
        alarms = 0
        for a in names:
            if a in faulty:
                alarms += int(np.any(bad[a] & (t < faulty[a] - 1e-9)))
            else:
                alarms += int(np.any(bad[a]))
        out["false_alarms"] = float(alarms)
        times = [float(t[np.argmax(bad[a] & (t >= s - 1e-9))] - s) if np.any(bad[a] & (t >= s - 1e-9))
                 else math.nan for a, s in faulty.items()]
        out["detection_time"] = max(times) if times and not any(math.isnan(x) for x in times) else math.nan
    forces = true_forces(log, vehicle)
    demand = np.column_stack([log[f"demand_{d}"] for d in DOF_LABELS])[rows]
    cfg = result.config
    for i in CONTROLLED:
        d = DOF_LABELS[i]
        res = demand[after, i] - forces[after, i]
        out[f"true_residual_rms_{d}"] = float(np.sqrt(np.mean(res ** 2))) if res.size else math.nan
    for name, d in (("surge", "X"), ("heave", "Z"), ("pitch", "M"), ("yaw", "N")):
        out[f"force_scale_{d}"] = float(cfg.dof(name).force_scale) if cfg is not None else math.nan
    scale_m = cfg.pitch.force_scale if cfg is not None else 1.0
    tol = 1e-3 * scale_m
    wrong = (demand[:, 4] * forces[:, 4] < 0) & (np.abs(demand[:, 4]) > tol) & (np.abs(forces[:, 4]) > tol)
    out["wrong_sign_pitch_steps"] = float(np.sum(wrong))
    allocated = log["achieved_M"][rows]
    wrong = (demand[:, 4] * allocated < 0) & (np.abs(demand[:, 4]) > tol) & (np.abs(allocated) > tol)
    out["wrong_sign_pitch_allocated"] = float(np.sum(wrong))
    theta = log["theta"][log.t >= start]
    out["max_abs_pitch"] = float(np.max(np.abs(theta))) if theta.size else math.nan
    return out


FAULT_UNITS = {"false_alarms": "count", "detection_time": "s", "wrong_sign_pitch_steps": "count",
               "wrong_sign_pitch_allocated": "count",
               "max_abs_pitch": "rad", "force_scale_X": "N", "force_scale_Z": "N"}


def fault_rows(scenario, results, vehicle) -> list[MetricRow]:
    """Metric rows (dof "faults") of every run of a fault scenario."""
    rows = []
    for r in results:
        for name, value in run_fault_metrics(scenario, r, vehicle).items():
            unit = FAULT_UNITS.get(name, "N m" if name[-1] in "KMN" else "N")
            rows.append(MetricRow(scenario.name, r.label, r.controller, "faults", name, float(value), unit))
    return rows


def _value(rows, variant, dof, metric):
    for r in rows:
        if r.variant == variant and r.dof == dof and r.metric == metric:
            return r.value
    return None


def _fmt(v, unit=""):
    if v is None or not math.isfinite(v):
        return "n/a"
    return f"{v:.3g}{(' ' + unit) if unit else ''}"


def fault_section(scenario, rows: list[MetricRow], diverged: dict[str, str]) -> str:
    """The report's fault paragraph of one experiment (module doc)."""
    labels = list(dict.fromkeys(r.variant for r in rows))
    pairs = [(lab[:-6], lab, f"{lab[:-6]}_unaware") for lab in labels
             if lab.endswith("_aware") and f"{lab[:-6]}_unaware" in labels]
    t_fault = first_fault_time(scenario.faults)
    dofs = tuple(dict.fromkeys(scenario.scenario.panels))
    faults = "; ".join(f"{f.kind} {getattr(f, 'actuator', None) or getattr(f, 'channel', '')} from "
                       f"{f.start:g} s" for f in scenario.faults) or "none injected"
    parts = ["### Fault tolerance", "",
             f"Faults: {faults}. Errors count from {scenario.scenario.metrics_start:g} s. `aware`: detection on "
             "the actuator feedback and the fault-tolerant distribution; `unaware`: today's stack. The true "
             "residual is the demand minus what the actuators really gave (module `hybridauv.analysis.faults`).",
             ""]
    err_heads = " | ".join(f"{d} RMS error aware / unaware" for d in dofs)
    head = (f"| law | detection time | false alarms | {err_heads} | true residual RMS Z, M, N aware | unaware | "
            "wrong-sign pitch steps, allotted (true) aware / unaware | max pitch aware / unaware | verdict |")
    parts += [head, "|---|---|---|" + "---|" * len(dofs) + "---|---|---|---|---|"]
    for law, a, u in pairs:
        errs = " | ".join(f"{_fmt(_value(rows, a, d, 'rms_error'), DOF_SIGNALS[d][3])} / "
                          f"{_fmt(_value(rows, u, d, 'rms_error'), DOF_SIGNALS[d][3])}" for d in dofs)
        res = {v: [_value(rows, v, "faults", f"true_residual_rms_{d}") for d in ("Z", "M", "N")] for v in (a, u)}
        verdict = _verdict(rows, a, u, dofs, diverged)
        pitch = [_value(rows, v, "faults", "max_abs_pitch") for v in (a, u)]
        parts.append(
            f"| {law} | {_fmt(_value(rows, a, 'faults', 'detection_time'), 's')} | "
            f"{_fmt(_value(rows, a, 'faults', 'false_alarms'))} | {errs} | "
            f"{', '.join(_fmt(x) for x in res[a])} | {', '.join(_fmt(x) for x in res[u])} | "
            f"{_fmt(_value(rows, a, 'faults', 'wrong_sign_pitch_allocated'))} "
            f"({_fmt(_value(rows, a, 'faults', 'wrong_sign_pitch_steps'))}) / "
            f"{_fmt(_value(rows, u, 'faults', 'wrong_sign_pitch_allocated'))} "
            f"({_fmt(_value(rows, u, 'faults', 'wrong_sign_pitch_steps'))}) | "
            f"{' / '.join(_fmt(math.degrees(p) if p is not None and math.isfinite(p) else None, 'deg') for p in pitch)} | "
            f"{verdict} |")
    if t_fault is None:
        parts += ["", "No fault is injected here: the aware variant differs by its distribution only."]
    return "\n".join(parts + [""])


def _verdict(rows, aware, unaware, dofs, diverged) -> str:
    """A sentence from the numbers: per DOF, does redistribution help, and if not, why."""
    if unaware in diverged and aware not in diverged:
        return "helps: the unaware run diverged, the aware one did not"
    if aware in diverged:
        return "the aware run diverged"
    res = [_value(rows, aware, "faults", f"true_residual_rms_{d}") or 0.0 for d in ("Z", "M", "N")]
    why = ("the demand exceeds what the remaining actuators give (aware true residual above "
           f"{100 * RESIDUAL_SHARE:.0f} % of a force scale)" if _large_residual(rows, aware, res) else
           "the unaware stack's own feedback already compensates: the fault leaves it enough authority")
    out, unhelped = [], False
    for dof in dofs:
        ea, eu = _value(rows, aware, dof, "rms_error"), _value(rows, unaware, dof, "rms_error")
        if ea is None or eu is None or not (math.isfinite(ea) and math.isfinite(eu)):
            out.append(f"{dof}: not measurable")
        elif max(ea, eu) < UNAFFECTED[dof]:
            out.append(f"{dof}: unaffected (both below {UNAFFECTED[dof]:g} {DOF_SIGNALS[dof][3]})")
        elif ea < (1.0 - VERDICT_MARGIN) * eu:
            out.append(f"{dof}: helps, error x{eu / max(ea, 1e-300):.2g} smaller")
        elif ea > (1.0 + VERDICT_MARGIN) * eu:
            out.append(f"{dof}: worse, error x{ea / max(eu, 1e-300):.2g} larger")
            unhelped = True
        else:
            out.append(f"{dof}: no clear difference (within {100 * VERDICT_MARGIN:.0f} %)")
            unhelped = True
    return "; ".join(out) + (f"; where it does not help: {why}" if unhelped else "")


def _large_residual(rows, aware, res) -> bool:
    scales = [_value(rows, aware, "faults", f"force_scale_{d}") for d in ("Z", "M", "N")]
    return any(s is not None and math.isfinite(s) and v > RESIDUAL_SHARE * s for v, s in zip(res, scales))
