"""``speed_sweep``: the paper's central argument, run. Depth and heading steps at speeds from
inside the switching band to the top speed, under MSC, S-plane and PID with the gains
designed at one speed (the shipped controllers, u* = the cruise speed).

The paper's MSC exists because "a fixed-gain S-plane degrades as speed changes" while the
MSC's exp(alpha u^2) and G_hat keep it working; none of the figure experiments changes
the operating speed enough to test it. Here each (speed, law) pair runs a depth step and a
heading step from steady trim at that speed (docs/scenarios.md, "Start"); the metrics are
written in long format (``sweep.csv``: speed, controller, dof, metric, value, unit), drawn
against speed per law (``sweep.png``), and turned into claims that the data confirm or
refute (:func:`sweep_claims`).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..analysis.figures import save_figure
from ..analysis.health import health_section, run_health, unhealthy_count, unhealthy_title
from ..analysis.metrics import angle_error, iae, step_metrics
from ..analysis.outputs import ExperimentOutput
from ..analysis.report import ClaimResult, MetricRow
from ..control.laws import law_kinds
from ..scenarios.runner import dof_actuators, resolve_controller
from ..scenarios.schema import Claim
from ..simulation.batched import run_lane_list, run_lanes
from ..simulation.closed_loop import PreparedRun, prepare_run
from ..actuators.models import command_limits
from ..core.files import atomic_write_text
from ..simulation.plant import build_plant
from ..simulation.trim import trimmed_start
from ..stack.stack import ControlStack
from ..vehicle.forms import load_vehicle

__all__ = ["NAME", "SPEEDS", "DEPTH", "DEPTH_STEP", "HEADING_STEP", "STEP_TIME", "DURATION",
           "SETTLED_FROM", "UNITS", "SweepRecord", "run_one", "run_sweep", "sweep_claims", "sweep_csv",
           "plot_sweep", "write_sweep"]

NAME = "speed_sweep"
#: m/s: 0.65 is inside the 0.5-0.8 m/s switching band; 3.0 is 83 % of oid1's 3.6 m/s top.
SPEEDS = (0.65, 1.0, 1.5, 2.0, 2.5, 3.0)
DEPTH = 5.0  # m, the depth the runs start at
DEPTH_STEP = 2.0  # m, deeper
HEADING_STEP = math.radians(30.0)
STEP_TIME = 5.0  # s
DURATION = {"depth": 200.0, "heading": 150.0}  # s
SETTLED_FROM = {"depth": 150.0, "heading": 100.0}  # s: "after settling" window for the residual error
UNITS = {"iae": {"depth": "m s", "heading": "rad s"}, "overshoot": {"depth": "1", "heading": "1"},
         "settling_time": {"depth": "s", "heading": "s"}, "settled_error": {"depth": "m", "heading": "rad"}}


@dataclass(frozen=True)
class SweepRecord:
    speed: float
    controller: str
    dof: str
    metric: str
    value: float
    unit: str


def _references(speed: float, dof: str, n: int, period: float) -> np.ndarray:
    t = np.arange(n) * period
    refs = np.tile([speed, 0.0, DEPTH], (n, 1))
    after = t >= STEP_TIME
    if dof == "depth":
        refs[after, 2] = DEPTH + DEPTH_STEP
    else:
        refs[after, 1] = HEADING_STEP
    return refs


def _prepare(vehicle, plant, stack: ControlStack, speed: float, dof: str) -> PreparedRun:
    """The step at ``speed`` of ``dof`` from steady trim, as a lane of the batched kernel."""
    period = stack.period
    n = int(round(DURATION[dof] / period))
    refs = _references(speed, dof, n, period)
    eta0, nu0 = [0, 0, DEPTH, 0, 0, 0], [speed, 0, 0, 0, 0, 0]
    state, act0 = trimmed_start(stack, eta0, nu0, refs[0], plant=plant)
    return prepare_run(vehicle, stack.config, refs, n * period, eta0=eta0, nu0=nu0, actuators0=act0,
                       plant=plant, stack=stack, stack_state=state)


def _metrics(vehicle, law: str, cfg, speed: float, dof: str, log, diverged) -> tuple[dict[str, float], object]:
    """The step's metrics (NaN where the run diverged) and its health checks (label
    ``law@speed/dof``, :mod:`hybridauv.analysis.health`)."""
    label = f"{law}@{speed:g}/{dof}"
    if diverged is not None:
        return {m: math.nan for m in UNITS}, run_health(label, log, None, None, stopped=str(diverged))
    checks = run_health(label, log, dof_actuators(cfg), command_limits(vehicle), float(vehicle.envelope.max_depth))
    t = log.t
    if dof == "depth":
        y, target, initial = log["z"], DEPTH + DEPTH_STEP, DEPTH
        err = log["z_d"] - y
    else:
        y, target, initial = np.unwrap(log["psi"]), HEADING_STEP, 0.0
        err = angle_error(log["psi_d"], log["psi"])
    sm = step_metrics(t, y, initial, target, t_step=STEP_TIME)
    late = t >= SETTLED_FROM[dof]
    return ({"iae": iae(t, err, t_start=STEP_TIME), "overshoot": sm.overshoot,
             "settling_time": sm.settling_time, "settled_error": float(np.abs(err[late]).max())}, checks)


def run_one(vehicle, plant, law: str, speed: float, dof: str, health: list | None = None) -> dict[str, float]:
    """Metrics of one step at one speed under one law (NaN where the run diverged); the run's
    health checks (hybridauv.analysis.health, label ``law@speed/dof``) appended to ``health``."""
    stack = ControlStack(vehicle, resolve_controller(law, vehicle))
    (log, diverged), = run_lane_list([_prepare(vehicle, plant, stack, speed, dof)])
    metrics, checks = _metrics(vehicle, law, stack.config, speed, dof, log, diverged)
    if health is not None:
        health.append(checks)
    return metrics


def run_sweep(vehicle_name: str = "oid1", speeds=SPEEDS, laws=None, health: list | None = None) -> list[SweepRecord]:
    """Every (speed, law, DOF) run of the sweep, as long-format records (and each run's
    health checks appended to ``health``); ``laws``: kinds, default every registered law.

    The speeds of one (law, DOF) are the lanes of one batched kernel call
    (:mod:`hybridauv.simulation.batched`); records and checks come in (speed, law, DOF) order.
    """
    laws = law_kinds() if laws is None else laws
    speeds = tuple(speeds)
    vehicle = load_vehicle(vehicle_name)
    plant = build_plant(vehicle)
    results = {}
    for law in laws:
        stack = ControlStack(vehicle, resolve_controller(law, vehicle))
        for dof in ("depth", "heading"):
            def done(i, log, diverged, law=law, dof=dof, stack=stack):
                results[(speeds[i], law, dof)] = _metrics(vehicle, law, stack.config, speeds[i], dof, log, diverged)

            run_lanes((_prepare(vehicle, plant, stack, speed, dof) for speed in speeds), done)
    out = []
    for speed in speeds:
        for law in laws:
            for dof in ("depth", "heading"):
                metrics, checks = results[(speed, law, dof)]
                if health is not None:
                    health.append(checks)
                for metric, value in metrics.items():
                    out.append(SweepRecord(float(speed), law, dof, metric, float(value), UNITS[metric][dof]))
    return out


def _table(records, dof: str, metric: str) -> dict[str, dict[float, float]]:
    tab: dict[str, dict[float, float]] = {}
    for r in records:
        if r.dof == dof and r.metric == metric:
            tab.setdefault(r.controller, {})[r.speed] = r.value
    return tab


def _claim(text: str, dof: str) -> Claim:
    return Claim(text=text, dof=dof, metric="iae", variant="msc", relation="less", other="splane",
                 panel="central argument")


def _verdict(oks: list[bool | None]) -> str:
    if any(v is None for v in oks):
        return "not evaluated"
    if all(oks):
        return "confirmed"
    return "partly confirmed" if any(oks) else "not confirmed"


def sweep_claims(records) -> list[ClaimResult]:
    """The paper's argument as claims on the sweep's IAE (a run that diverged: not evaluated).

    Per DOF: (1) the MSC holds its performance across speed: the spread of its IAE over the
    speeds (max / min) is smaller than the S-plane's; (2) the MSC tracks better than the
    S-plane at every speed (one comparison per speed: some = partly confirmed); (3) the
    S-plane degrades away from the design speed: its IAE at the lowest and at the highest
    speed both exceed its best IAE by 50 %.
    """
    out = []
    for dof in ("depth", "heading"):
        tab = _table(records, dof, "iae")
        m, s = tab.get("msc", {}), tab.get("splane", {})
        speeds = sorted(set(m) & set(s))
        finite = all(math.isfinite(m[v]) and math.isfinite(s[v]) for v in speeds) and speeds
        if finite:
            sm, ss = max(m.values()) / min(m.values()), max(s.values()) / min(s.values())
            ok = sm < ss
            ev = f"max/min IAE over {speeds[0]:g}-{speeds[-1]:g} m/s: msc {sm:.3g} {'<' if ok else 'not <'} splane {ss:.3g}"
        else:
            ok, ev = None, "a run diverged"
        out.append(ClaimResult(NAME, _claim(f"The MSC holds its {dof}-step performance across speed; the "
                                            f"S-plane's varies more (spread of the IAE over the speeds)", dof),
                               _verdict([ok]), ev))
        oks, evs = [], []
        for v in speeds:
            if not (math.isfinite(m[v]) and math.isfinite(s[v])):
                oks.append(None)
                evs.append(f"{v:g} m/s: diverged")
                continue
            oks.append(m[v] < s[v])
            evs.append(f"{v:g} m/s: msc {m[v]:.3g} {'<' if m[v] < s[v] else 'not <'} splane {s[v]:.3g}")
        out.append(ClaimResult(NAME, _claim(f"The MSC tracks the {dof} step better than the S-plane at every "
                                            f"speed (IAE)", dof), _verdict(oks), "; ".join(evs)))
        if finite:
            best = min(s.values())
            lo, hi = s[speeds[0]], s[speeds[-1]]
            ok = lo > 1.5 * best and hi > 1.5 * best
            ev = (f"splane IAE {lo:.3g} at {speeds[0]:g} m/s and {hi:.3g} at {speeds[-1]:g} m/s vs best "
                  f"{best:.3g}: {'both' if ok else 'not both'} > 1.5 x best")
        else:
            ok, ev = None, "a run diverged"
        out.append(ClaimResult(NAME, Claim(text=f"The fixed-gain S-plane degrades away from its design speed in "
                                                f"{dof} (IAE at the lowest and highest speed > 1.5 x its best)",
                                           dof=dof, metric="iae", variant="splane", relation="greater",
                                           value=1.5, panel="central argument"), _verdict([ok]), ev))
    return out


def sweep_csv(records) -> str:
    """The sweep's records as CSV text (speed, controller, dof, metric, value, unit)."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["speed", "controller", "dof", "metric", "value", "unit"])
    for r in records:
        w.writerow([repr(r.speed), r.controller, r.dof, r.metric, repr(r.value), r.unit])
    return buf.getvalue()


def plot_sweep(records, path: Path, formats=("png",)) -> list[Path]:
    """IAE, settled error and overshoot vs speed per law, depth and heading."""
    fig = Figure(figsize=(12, 8))
    axes = fig.subplots(2, 3)
    for row, dof in enumerate(("depth", "heading")):
        for col, metric in enumerate(("iae", "settled_error", "overshoot")):
            ax = axes[row, col]
            for law, values in sorted(_table(records, dof, metric).items()):
                sp = sorted(values)
                ax.plot(sp, [values[v] for v in sp], marker="o", label=law)
            ax.set_xlabel("speed [m/s]")
            ax.set_ylabel(f"{metric} [{UNITS[metric][dof]}]")
            ax.set_title(f"{dof} step: {metric}")
            ax.axvspan(0.5, 0.8, color="0.9", zorder=0)
            if ax.lines and metric == "iae":
                ax.set_yscale("log")
    axes[0, 0].legend(fontsize=8)  # one legend: every panel draws the laws in the same order
    fig.suptitle("speed_sweep: gains designed at one speed (switching band shaded)")
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.08, top=0.92, wspace=0.3, hspace=0.35)
    return save_figure(fig, path, formats)


def _section(records, claims, figure: str, health=()) -> str:
    lines = [f"## {NAME}: performance against speed{unhealthy_title(unhealthy_count(health))}", "",
             f"Depth step {DEPTH:g} -> {DEPTH + DEPTH_STEP:g} m and heading step 0 -> "
             f"{math.degrees(HEADING_STEP):g} deg at t = {STEP_TIME:g} s, from trim, oid1, the shipped "
             f"controllers (designed at the cruise speed). Data: `{NAME}/sweep.csv`.", "",
             f"![sweep]({figure})", ""]
    if health:
        lines += [health_section(health)]
    for dof in ("depth", "heading"):
        tab = _table(records, dof, "iae")
        speeds = sorted({v for d in tab.values() for v in d})
        lines += [f"IAE of the {dof} step [{UNITS['iae'][dof]}]:", "",
                  "| law | " + " | ".join(f"{v:g} m/s" for v in speeds) + " |",
                  "|---|" + "---|" * len(speeds)]
        for law in sorted(tab):
            lines.append(f"| {law} | " + " | ".join(f"{tab[law].get(v, math.nan):.4g}" for v in speeds) + " |")
        lines.append("")
    lines += ["| claim | verdict | measured |", "|---|---|---|"]
    lines += [f"| {c.claim.text} | {c.verdict} | {c.evidence} |" for c in claims]
    return "\n".join(lines) + "\n"


def write_sweep(out: Path, records=None, formats=("png",), relative_to: Path | None = None,
                health: list | None = None) -> ExperimentOutput:
    """Run (unless ``records`` are given) and write the sweep into ``out / speed_sweep``;
    ``health``: the runs' health checks (computed with the runs when they are run here)."""
    if records is None:
        health = []
        records = run_sweep(health=health)
    health = list(health or [])
    folder = Path(out) / NAME
    folder.mkdir(parents=True, exist_ok=True)
    files = [atomic_write_text(folder / "sweep.csv", sweep_csv(records))]
    files += plot_sweep(records, folder / "sweep", formats)
    claims = sweep_claims(records)
    figure = str((folder / "sweep.png").relative_to(relative_to)) if relative_to else "sweep.png"
    rows = [MetricRow(NAME, f"{r.controller}@{r.speed:g}", r.controller, r.dof, r.metric, r.value, r.unit)
            for r in records]
    return ExperimentOutput(NAME, rows, claims, files, _section(records, claims, figure, health), health=health)
