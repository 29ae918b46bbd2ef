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
from ..analysis.report import ClaimResult, MetricRow, claims_table, judge_claim
from ..analysis.verdicts import RELATIVE_TOLERANCE, UNIT_FLOORS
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
           "SETTLED_FROM", "RUNS", "RECORD_DOF", "BALLAST_ERROR", "RUN_METRICS", "ballasted", "VEHICLE", "UNITS", "CLAIM_METRICS", "MATCHED_READING", "SweepRecord", "design_speed",
           "matched_records", "controllers_with", "run_one", "run_sweep", "sweep_bands", "sweep_claims", "sweep_csv",
           "plot_sweep", "write_sweep"]

NAME = "speed_sweep"
#: m/s: 0.65 is inside the 0.5-0.8 m/s switching band; 3.0 is 83 % of oid1's 3.6 m/s top.
SPEEDS = (0.65, 1.0, 1.5, 2.0, 2.5, 3.0)
DEPTH = 5.0  # m, the depth the runs start at
DEPTH_STEP = 2.0  # m, deeper
HEADING_STEP = math.radians(30.0)
STEP_TIME = 5.0  # s
#: The runs at each speed: a depth step, a heading step, and a depth hold of a vehicle whose
#: ballast differs from the controllers' model (the paper's argument is about residual
#: buoyancy, which G_hat and the adaptive offset are there for); the hold's records are depth's.
RUNS = ("depth", "heading", "ballast")
RECORD_DOF = {"depth": "depth", "heading": "heading", "ballast": "depth"}
#: The ballast error: the true vehicle has lost this share of the nominal net buoyancy
#: (oid1: 152 N -> 76 N, ~7.6 kg of water taken on); the controllers and the trim start keep
#: the nominal model, so the hold starts off its true trim.
BALLAST_ERROR = 0.5
DURATION = {"depth": 200.0, "heading": 150.0, "ballast": 200.0}  # s
SETTLED_FROM = {"depth": 150.0, "heading": 100.0, "ballast": 150.0}  # s: "after settling" window
VEHICLE = "oid1"
#: claim relation -> how a claim's text says it
RELATION_WORDS = {"greater": "larger than", "at_most": "no larger than"}
UNITS = {"iae": {"depth": "m s", "heading": "rad s"}, "iae_distance": {"depth": "m m", "heading": "rad m"},
         "overshoot": {"depth": "1", "heading": "1"},
         "settling_time": {"depth": "s", "heading": "s"}, "settled_error": {"depth": "m", "heading": "rad"},
         "steady_state_error": {"depth": "m"}}
#: The metrics of each run.
RUN_METRICS = {"depth": ("iae", "iae_distance", "overshoot", "settling_time", "settled_error"),
               "heading": ("iae", "iae_distance", "overshoot", "settling_time", "settled_error"),
               "ballast": ("steady_state_error",)}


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
    elif dof == "heading":
        refs[after, 1] = HEADING_STEP
    return refs  # ballast: a hold


def ballasted(vehicle, error: float = BALLAST_ERROR):
    """``vehicle`` with ``error`` of its net buoyancy lost (displaced volume reduced; mass,
    inertia and centres unchanged)."""
    body, env = vehicle.rigid_body, vehicle.environment
    net = env.rho * env.g * body.displaced_volume - body.mass * env.g  # N, B - W
    volume = body.displaced_volume - error * net / (env.rho * env.g)
    return vehicle.model_copy(update={"rigid_body": body.model_copy(update={"displaced_volume": volume})})


def _prepare(vehicle, plant, stack: ControlStack, speed: float, dof: str, true_plant=None) -> PreparedRun:
    """The run ``dof`` (:data:`RUNS`) at ``speed`` from steady trim of the nominal ``plant``,
    as a lane of the batched kernel; ``true_plant``: the plant flown (default ``plant``)."""
    period = stack.period
    n = int(round(DURATION[dof] / period))
    refs = _references(speed, dof, n, period)
    eta0, nu0 = [0, 0, DEPTH, 0, 0, 0], [speed, 0, 0, 0, 0, 0]
    state, act0 = trimmed_start(stack, eta0, nu0, refs[0], plant=plant)
    return prepare_run(vehicle, stack.config, refs, n * period, eta0=eta0, nu0=nu0, actuators0=act0,
                       plant=true_plant or plant, stack=stack, stack_state=state)


def _metrics(vehicle, law: str, cfg, speed: float, dof: str, log, diverged) -> tuple[dict[str, float], object]:
    """The step's metrics (NaN where the run diverged) and its health checks (label
    ``law@speed/dof``, :mod:`hybridauv.analysis.health`)."""
    label = f"{law}@{speed:g}/{dof}"
    if diverged is not None:
        return {m: math.nan for m in RUN_METRICS[dof]}, run_health(label, log, None, None, stopped=str(diverged))
    checks = run_health(label, log, dof_actuators(cfg), command_limits(vehicle), float(vehicle.envelope.max_depth))
    t = log.t
    if dof == "ballast":
        err = log["z_d"] - log["z"]
        return {"steady_state_error": float(np.abs(err[t >= SETTLED_FROM[dof]]).max())}, checks
    if dof == "depth":
        y, target, initial = log["z"], DEPTH + DEPTH_STEP, DEPTH
        err = log["z_d"] - y
    else:
        y, target, initial = np.unwrap(log["psi"]), HEADING_STEP, 0.0
        err = angle_error(log["psi_d"], log["psi"])
    sm = step_metrics(t, y, initial, target, t_step=STEP_TIME)
    late = t >= SETTLED_FROM[dof]
    value = iae(t, err, t_start=STEP_TIME)
    return ({"iae": value, "iae_distance": value * speed, "overshoot": sm.overshoot,
             "settling_time": sm.settling_time, "settled_error": float(np.abs(err[late]).max())}, checks)


def run_one(vehicle, plant, law: str, speed: float, dof: str, health: list | None = None) -> dict[str, float]:
    """Metrics of one step at one speed under one law (NaN where the run diverged); the run's
    health checks (hybridauv.analysis.health, label ``law@speed/dof``) appended to ``health``."""
    stack = ControlStack(vehicle, resolve_controller(law, vehicle))
    true_plant = build_plant(ballasted(vehicle)) if dof == "ballast" else None
    (log, diverged), = run_lane_list([_prepare(vehicle, plant, stack, speed, dof, true_plant)])
    metrics, checks = _metrics(vehicle, law, stack.config, speed, dof, log, diverged)
    if health is not None:
        health.append(checks)
    return metrics


def run_sweep(vehicle_name: str = VEHICLE, speeds=SPEEDS, laws=None, health: list | None = None,
              matched_gain: bool = False, configs: dict | None = None, vehicle=None) -> list[SweepRecord]:
    """Every (speed, law, DOF) run of the sweep, as long-format records (and each run's
    health checks appended to ``health``); ``laws``: kinds, default every registered law.
    ``matched_gain``: the reading "S-plane gain: equal small-signal gain"
    (hybridauv.studies.readings): at each speed the S-plane has the MSC's gain there.
    ``configs``: law -> the controller to fly (default: the shipped one; the sensitivity
    study gives its re-designed ones). ``vehicle``: fly this vehicle instead of
    ``vehicle_name``'s (the robustness study's sampled ones, with their own ``configs``).

    The speeds of one (law, DOF) are the lanes of one batched kernel call
    (:mod:`hybridauv.simulation.batched`); records and checks come in (speed, law, DOF) order.
    """
    from .readings import matched_splane

    laws = law_kinds() if laws is None else laws
    speeds = tuple(speeds)
    vehicle = load_vehicle(vehicle_name) if vehicle is None else vehicle
    plant = build_plant(vehicle)
    true_plants = {"ballast": build_plant(ballasted(vehicle))}
    results = {}
    configs = configs or {}

    def controller(law):
        return configs[law] if law in configs else resolve_controller(law, vehicle)

    for law in laws:
        cfg = controller(law)
        if matched_gain and law == "splane":
            msc = controller("msc")
            stacks = [ControlStack(vehicle, matched_splane(cfg, msc, speed)) for speed in speeds]
        else:
            stacks = [ControlStack(vehicle, cfg)] * len(speeds)
        for dof in RUNS:
            def done(i, log, diverged, law=law, dof=dof, stacks=stacks):
                results[(speeds[i], law, dof)] = _metrics(vehicle, law, stacks[i].config, speeds[i], dof, log,
                                                          diverged)

            run_lanes((_prepare(vehicle, plant, st, speed, dof, true_plants.get(dof))
                       for st, speed in zip(stacks, speeds)), done)
    out = []
    for speed in speeds:
        for law in laws:
            for dof in RUNS:
                metrics, checks = results[(speed, law, dof)]
                if health is not None:
                    health.append(checks)
                kept = RECORD_DOF[dof]
                for metric, value in metrics.items():
                    out.append(SweepRecord(float(speed), law, kept, metric, float(value), UNITS[metric][kept]))
    return out


def _table(records, dof: str, metric: str) -> dict[str, dict[float, float]]:
    tab: dict[str, dict[float, float]] = {}
    for r in records:
        if r.dof == dof and r.metric == metric:
            tab.setdefault(r.controller, {})[r.speed] = r.value
    return tab


#: The measures of a step the sweep's claims judge: IAE (time-based), overshoot, and the IAE
#: per distance travelled (IAE x speed: a heading step at 3 m/s turns ~4x faster than at
#: 0.65 m/s for the same law, so a time-based measure improves with speed by itself).
CLAIM_METRICS = ("iae", "overshoot", "iae_distance")


def _floor(dof: str, metric: str, speed: float) -> float:
    """The absolute floor of a difference in ``metric`` (hybridauv.analysis.verdicts): the
    sensor-level floor of the DOF (1 cm, 0.5 deg) held over the step's window (IAE), over the
    distance travelled at ``speed`` in it (IAE per distance) or relative to the step (overshoot)."""
    base = UNIT_FLOORS["m" if dof == "depth" else "rad"]
    window = DURATION[dof] - STEP_TIME
    if metric == "overshoot":
        return base / (DEPTH_STEP if dof == "depth" else HEADING_STEP)
    if metric == "iae_distance":
        return base * window * speed
    return base * window


def _rows(records) -> list[MetricRow]:
    return [MetricRow(NAME, f"{r.controller}@{r.speed:g}", r.controller, r.dof, r.metric, r.value, r.unit)
            for r in records]


def design_speed(vehicle_name: str = VEHICLE) -> float:
    """u*, the speed the shipped controllers were designed at (the vehicle's cruise speed,
    hybridauv.studies.design), m/s."""
    return float(load_vehicle(vehicle_name).vehicle.cruise_speed)


def _reference_and_above(speeds, u_design: float) -> tuple[float, list[float]]:
    """The sweep's speed nearest the design speed (the reference of the one-sided claims)
    and the speeds above the design speed."""
    ref = min(speeds, key=lambda v: abs(v - u_design))
    return ref, [v for v in speeds if v > u_design and v != ref]


#: The law each one-sided claim judges, and the side of its band it must end on.
_ONE_SIDED = (("splane", "greater"), ("msc", "at_most"))


def sweep_bands(records, u_design: float) -> list[tuple[str, str, str, float, float, float]]:
    """The bands the one-sided claims (:func:`sweep_claims` 1-2) judge against: per DOF,
    measure and law, (dof, metric, law, reference speed, low, high), the law's value at the
    reference speed +- the tolerance (max of the floor and RELATIVE_TOLERANCE of the value).
    Above the design speed the S-plane's claim needs its value above ``high``, the MSC's at
    most ``high``."""
    speeds = sorted({r.speed for r in records if r.controller in ("msc", "splane")})
    if not speeds:
        return []
    ref, above = _reference_and_above(speeds, u_design)
    if not above:
        return []
    out = []
    for dof in ("depth", "heading"):
        for metric in ("overshoot", "iae_distance"):
            tab = _table(records, dof, metric)
            for law, _ in _ONE_SIDED:
                value = tab.get(law, {}).get(ref)
                if value is None or not math.isfinite(value):
                    continue
                tol = max(_floor(dof, metric, ref), RELATIVE_TOLERANCE * abs(value))
                out.append((dof, metric, law, ref, value - tol, value + tol))
    return out


def sweep_claims(records, u_design: float | None = None) -> list[ClaimResult]:
    """The paper's argument as claims on the sweep (hybridauv.analysis.verdicts; a run that
    diverged: not evaluated). The paper's is one-sided: a fixed-gain law tuned at one speed
    works there and degrades as the speed moves away; the MSC's exp(alpha u^2) and G_hat keep it.

    ``u_design``: the controllers' design speed (default :func:`design_speed`); the sweep's
    speed nearest it is the reference, the speeds above it are "above the design speed".
    Per DOF and per measure (overshoot; IAE per distance):

    1. the S-plane degrades above the design speed: its measure there is larger than at the
       reference speed, by more than the tolerance (at every speed above);
    2. the MSC holds: its measure there is at most its own at the reference (within it);

    and at every speed, (3) the MSC's IAE is smaller than the S-plane's, (4) its overshoot
    too. All with the tolerance and floors of the claims of the figures.
    """
    u_design = design_speed() if u_design is None else float(u_design)
    rows = _rows(records)
    speeds = sorted({r.speed for r in records if r.controller in ("msc", "splane")})
    out = []
    if not speeds:
        return out
    ref, above = _reference_and_above(speeds, u_design)
    for dof in ("depth", "heading"):
        for metric in ("overshoot", "iae_distance"):
            what = "overshoot" if metric == "overshoot" else "IAE per distance travelled"
            for (law, relation), says in zip(_ONE_SIDED, ("the fixed-gain S-plane's {dof} step degrades",
                                                         "the MSC holds its {dof} step")):
                pairs = [(f"{law}@{v:g}", f"{law}@{ref:g}") for v in above]
                if not pairs:
                    continue
                text = (f"Above the design speed ({u_design:.3g} m/s) {says.format(dof=dof)}: {what} at "
                        f"{', '.join(f'{v:g}' for v in above)} m/s {RELATION_WORDS[relation]} at {ref:g} m/s")
                claim = Claim(text=text, dof=dof, metric=metric, variant=pairs[0][0], relation=relation,
                              other=pairs[0][1], also=tuple(pairs[1:]), panel="central argument")
                out.append(judge_claim(NAME, claim, rows, _floor(dof, metric, ref)))
        for metric, what in (("iae", "IAE"), ("overshoot", "overshoot")):
            pairs = [(f"msc@{v:g}", f"splane@{v:g}") for v in speeds]
            claim = Claim(text=f"The MSC's {dof} step is better than the S-plane's at every speed ({what})",
                          dof=dof, metric=metric, variant=pairs[0][0], relation="less", other=pairs[0][1],
                          also=tuple(pairs[1:]), panel="central argument")
            out.append(judge_claim(NAME, claim, rows, _floor(dof, metric, min(speeds))))
    pairs = [(f"msc@{v:g}", f"splane@{v:g}") for v in speeds]
    if any(r.metric == "steady_state_error" for r in records):
        claim = Claim(text=f"With a ballast error ({BALLAST_ERROR:.0%} of the net buoyancy lost) the MSC holds the "
                           f"depth better than the S-plane at every speed (depth error after settling)",
                      dof="depth", metric="steady_state_error", variant=pairs[0][0], relation="less",
                      other=pairs[0][1], also=tuple(pairs[1:]), panel="central argument")
        out.append(judge_claim(NAME, claim, rows, UNIT_FLOORS["m"]))
    return out


def sweep_csv(records) -> str:
    """The sweep's records as CSV text (speed, controller, dof, metric, value, unit)."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["speed", "controller", "dof", "metric", "value", "unit"])
    for r in records:
        w.writerow([repr(r.speed), r.controller, r.dof, r.metric, repr(r.value), r.unit])
    return buf.getvalue()


#: What the sweep figure draws: the measures the claims judge (the settling time is in sweep.csv).
PLOTTED = ("iae", "iae_distance", "overshoot", "steady_state_error")
#: Line styles per law: the laws' lines overlap where they tie, and must stay visible.
_STYLES = {"msc": ("-", "o"), "splane": ("--", "s"), "pid": (":", "^")}


def plot_sweep(records, path: Path, formats=("png",), u_design: float | None = None) -> list[Path]:
    """The measures the sweep's claims judge vs speed per law, depth and heading; the design
    speed marked; on the overshoot and IAE-per-distance panels each law's tolerance band about
    its value at the reference speed (:func:`sweep_bands`): above the design speed the
    S-plane's "degrades" needs its points above its band, the MSC's "holds" its points not
    above its band."""
    u_design = design_speed() if u_design is None else u_design
    fig = Figure(figsize=(15, 8))
    axes = fig.subplots(2, len(PLOTTED))
    bands = sweep_bands(records, u_design)
    for row, dof in enumerate(("depth", "heading")):
        for col, metric in enumerate(PLOTTED):
            ax = axes[row, col]
            colours = {}
            for law, values in sorted(_table(records, dof, metric).items()):
                sp = sorted(values)
                style, marker = _STYLES.get(law, ("-.", "x"))
                (line,) = ax.plot(sp, [values[v] for v in sp], linestyle=style, marker=marker, label=law)
                colours[law] = line.get_color()
            top = max((r.speed for r in records), default=u_design)
            for b_dof, b_metric, law, ref, lo, hi in bands:
                if (b_dof, b_metric) == (dof, metric):  # the one-sided claims' band, from the reference on
                    ax.fill_between([ref, top], [lo, lo], [hi, hi], color=colours.get(law, "0.5"), alpha=0.15,
                                    lw=0, zorder=0, label=f"{law} at {ref:g} m/s +- tolerance")
            ax.set_xlabel("speed [m/s]")
            ax.set_ylabel(f"{metric} [{UNITS[metric].get(dof, '')}]")
            ax.set_title(f"{dof} step: {metric}")
            ax.axvspan(0.5, 0.8, color="0.9", zorder=0)
            ax.axvline(u_design, color="0.4", linestyle=":", linewidth=1.0)
            if ax.lines and metric in ("iae", "iae_distance"):
                ax.set_yscale("log")
            if metric == "steady_state_error":
                ax.set_title(f"depth hold, {BALLAST_ERROR:.0%} of the net buoyancy lost", fontsize=9)
                ax.set_visible(bool(ax.lines))
    axes[0, 0].legend(fontsize=8)  # one legend per kind: every panel draws the laws in the same order
    axes[0, PLOTTED.index("overshoot")].legend(fontsize=7)
    fig.suptitle(f"speed_sweep: gains designed at u* = {u_design:.3g} m/s (dotted; switching band shaded)")
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.08, top=0.92, wspace=0.35, hspace=0.35)
    return save_figure(fig, path, formats)


def _section(records, claims, figure: str, health=(), readings=()) -> str:
    lines = [f"## {NAME}: performance against speed{unhealthy_title(unhealthy_count(health))}", "",
             f"Depth step {DEPTH:g} -> {DEPTH + DEPTH_STEP:g} m and heading step 0 -> "
             f"{math.degrees(HEADING_STEP):g} deg at t = {STEP_TIME:g} s, from trim, oid1, the shipped "
             f"controllers (designed at the cruise speed u* = {design_speed():.3g} m/s). The paper's argument is "
             f"one-sided: the fixed-gain law degrades away from its design speed, the MSC holds; judged by "
             f"overshoot and by the IAE per distance travelled (IAE x speed), with the tolerance and floors of "
             f"the figures' claims. At each speed a depth hold of a vehicle that lost {BALLAST_ERROR:.0%} of its net "
             f"buoyancy (the controllers and the trim start keep the nominal model) measures the residual-buoyancy "
             f"argument itself. Data: `{NAME}/sweep.csv`.", "",
             f"![sweep]({figure})", ""]
    if health:
        lines += [health_section(health)]
    for dof in ("depth", "heading"):
        for metric in CLAIM_METRICS + ("steady_state_error",):
            tab = _table(records, dof, metric)
            speeds = sorted({v for d in tab.values() for v in d})
            if not speeds:
                continue
            what = (f"depth error after settling of the hold with {BALLAST_ERROR:.0%} of the net buoyancy lost"
                    if metric == "steady_state_error" else f"{metric} of the {dof} step")
            lines += [f"{what} [{UNITS[metric][dof]}]:", "",
                      "| law | " + " | ".join(f"{v:g} m/s" for v in speeds) + " |",
                      "|---|" + "---|" * len(speeds)]
            for law in sorted(tab):
                lines.append(f"| {law} | " + " | ".join(f"{tab[law].get(v, math.nan):.4g}" for v in speeds) + " |")
            lines.append("")
    lines += [claims_table(claims, readings)]
    if readings:
        lines += ["", f"Under \"{MATCHED_READING[0]}\" the S-plane has, at each speed, the MSC's small-signal gain "
                      f"there (Ks x exp(alpha u_n^2), hybridauv.studies.readings): data `{NAME}/sweep_matched_gain.csv`."]
    if any(name == FORCE_READING[0] for name, _, _ in readings):
        lines += ["", f"Under \"{FORCE_READING[0]}\" every law flies with its feedback in fixed force units (its "
                      f"authority at u*, D19), every constant as designed: data "
                      f"`{NAME}/sweep_force_units.csv`."]
    return "\n".join(lines) + "\n"


#: The reading of the paper the sweep is also judged under (hybridauv.studies.readings);
#: the start axis does not apply: the sweep measures steps from steady trim by design.
MATCHED_READING = ("S-plane gain: equal small-signal gain", "S-plane gain")


#: The feedback-units reading (hybridauv.studies.readings, D19): every law flown with its
#: feedback in fixed force units (:func:`~hybridauv.studies.readings.force_units_controller`).
FORCE_READING = ("feedback units: force", "feedback units")


def force_records(vehicle_name: str = VEHICLE, speeds=SPEEDS, health: list | None = None,
                  configs: dict | None = None) -> list[SweepRecord]:
    """The sweep under :data:`FORCE_READING`: every law run again with its feedback in force
    units (``configs``: law -> the authority-units controller to convert; default the shipped)."""
    from .readings import force_units_controller

    vehicle = load_vehicle(vehicle_name)
    configs = configs or {}
    forced = {law: force_units_controller(configs.get(law) or resolve_controller(law, vehicle)) for law in law_kinds()}
    return run_sweep(vehicle_name, speeds, health=health, configs=forced)


def controllers_with(overrides=(), vehicle_name: str = VEHICLE) -> dict:
    """law -> the sweep's shipped controller with each ``LAW.SECTION.KEY=VALUE`` of
    ``overrides`` applied (e.g. ``msc.yaw.alpha=5``: the printed alpha6; the value is read
    as TOML), each validated as a controller file is and checked against the vehicle. A law,
    section or key that does not exist, or a value the file's rules refuse, is a one-line
    :class:`~hybridauv.core.errors.ConfigError` naming it."""
    import tomllib

    from ..control.laws import check_against_vehicle, controller_from_mapping
    from ..core.errors import ConfigError

    vehicle = load_vehicle(vehicle_name)
    configs = {law: resolve_controller(law, vehicle) for law in law_kinds()}
    changed: dict[str, list[str]] = {}
    data = {law: cfg.model_dump() for law, cfg in configs.items()}
    for item in overrides:
        target, sep, text = item.partition("=")
        path = target.strip().split(".")
        if not sep or len(path) < 3 or not text.strip():
            raise ConfigError(f"--set {item!r}: give LAW.SECTION.KEY=VALUE (e.g. msc.yaw.alpha=5)")
        law, *keys = path
        if law not in data:
            raise ConfigError(f"--set {item}: no law '{law}' (laws: {', '.join(sorted(data))})")
        node = data[law]
        for depth, key in enumerate(keys):
            if not isinstance(node, dict) or key not in node:
                where = f"[{'.'.join(keys[:depth])}]" if depth else "the file"
                known = sorted(node) if isinstance(node, dict) else []
                raise ConfigError(f"--set {item}: {law} has no key '{key}' in {where} (keys: {', '.join(known)})")
            if depth < len(keys) - 1:
                node = node[key]
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        node[keys[-1]] = value
        changed.setdefault(law, []).append(f"{'.'.join(keys)} = {text.strip()}")
    out = {}
    for law, cfg in configs.items():
        if law not in changed:
            out[law] = cfg
            continue
        new = controller_from_mapping(data[law], f"{cfg.source} with --set {', '.join(changed[law])}")
        check_against_vehicle(new, vehicle)
        out[law] = new
    return out


def matched_records(records, vehicle_name: str = VEHICLE, health: list | None = None) -> list[SweepRecord]:
    """The sweep under :data:`MATCHED_READING`: the S-plane run again with the MSC's gain at
    each speed, every other law's records kept."""
    fresh = run_sweep(vehicle_name, sorted({r.speed for r in records}), ["splane"], health, matched_gain=True)
    return [r for r in records if r.controller != "splane"] + fresh


def write_sweep(out: Path, records=None, formats=("png",), relative_to: Path | None = None,
                health: list | None = None, matched=None, forced=None) -> ExperimentOutput:
    """Run (unless ``records`` are given) and write the sweep into ``out / speed_sweep``;
    ``health``: the runs' health checks (computed with the runs when they are run here);
    ``matched``: the records under :data:`MATCHED_READING` (:func:`matched_records`; None:
    the sweep is judged on the nominal reading only); ``forced``: the records under
    :data:`FORCE_READING` (:func:`force_records`; None: not judged under it)."""
    if records is None:
        health = []
        records = run_sweep(health=health)
    health = list(health or [])
    folder = Path(out) / NAME
    folder.mkdir(parents=True, exist_ok=True)
    files = [atomic_write_text(folder / "sweep.csv", sweep_csv(records))]
    files += plot_sweep(records, folder / "sweep", formats)
    claims = sweep_claims(records)
    readings = []
    if matched is not None:
        files.append(atomic_write_text(folder / "sweep_matched_gain.csv", sweep_csv(matched)))
        readings.append((*MATCHED_READING, sweep_claims(matched)))
    if forced is not None:
        files.append(atomic_write_text(folder / "sweep_force_units.csv", sweep_csv(forced)))
        readings.append((*FORCE_READING, sweep_claims(forced)))
    figure = str((folder / "sweep.png").relative_to(relative_to)) if relative_to else "sweep.png"
    rows = _rows(records)
    return ExperimentOutput(NAME, rows, claims, files, _section(records, claims, figure, health, readings),
                            readings=readings, health=health)
