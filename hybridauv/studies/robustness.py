"""``hybridauv robustness``: every claim judged on sampled vehicles, under the gain
procedure's constants and under the readings of the paper (issue 19: the vehicle axis, the
constants axis, and the reading axes readings.toml marks ``robustness = true``: feedback
units, start, S-plane gain).

One *setting* is one way of making the experiments: the nominal (the scenarios' vehicle,
the shipped controllers), each such reading's other value on the nominal vehicle
(:func:`hybridauv.studies.readings.apply_reading`; its axis is the axis' title, so a label
says "depends on feedback units"), each constant of the sensitivity study x0.5 / x2
(:func:`hybridauv.studies.sensitivity.sensitivity_settings`: the derived constants, the
integral band among them, and the fitted alpha and rate normalisation), and each vehicle
drawn from OID-I's family (:mod:`hybridauv.studies.vehicle_family`) with its controllers
re-designed for it by the gain procedure (:func:`hybridauv.studies.design.design_mappings`:
the rules and the sampled small-signal loop fits; the envelope's simulated checks of
``hybridauv design`` are not run). Each setting is one task on the executor (the embedded
Dask cluster or ``--scheduler``, :mod:`hybridauv.studies.execution`): it runs the figure
experiments (and the speed sweep) and judges every claim
(:func:`~hybridauv.studies.sensitivity.claim_verdicts`).

Per claim: the nominal verdict, the verdict on each setting, the *share of sampled vehicles
where it holds* (confirmed, over the vehicles that gave it a verdict on the paper: confirmed,
contradicted or indistinguishable; a vehicle where it is "not evaluated" (a run stopped, the
task failed) or "not testable here" is counted apart, in ``robustness_claims.csv``; none for a
claim not testable nominally), and one label over every setting (a setting that could not
evaluate the claim flips nothing; the label says how many and why) (:func:`~hybridauv.analysis.verdicts.robustness_label`, with
the axes ``vehicle`` and each constant's name). :func:`write_robustness` writes
``robustness.csv`` (scenario, claim, setting, verdict), ``robustness_claims.csv`` (one row
per claim), ``vehicles.csv`` (each drawn vehicle's values), ``robustness.json`` (the source
fingerprint, seed, count, wall time, shares), ``robustness.md`` and ``robustness.png``
(claims x settings coloured by verdict), each atomically.
"""

from __future__ import annotations

import csv
import io
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..analysis.verdicts import (CONFIRMED, NOT_TESTABLE, PAPER_VERDICTS, VERDICTS, NOT_EVALUATED, label_kind,
                                 robustness_label)
from ..core.files import atomic_write_text
from ..core.provenance import source_fingerprint
from .sensitivity import DesignSetting, claim_verdicts, provenance_note, sensitivity_settings
from .readings import Reading, robustness_readings
from .vehicle_family import FAMILY_FILE, VehicleFamily, calibrated_inputs, draw_family, load_family, sampled_vehicle

__all__ = ["NOMINAL", "VEHICLE_AXIS", "PROVENANCE", "SHIPPED", "COMMAND", "RobustnessTask", "RobustnessRow",
           "RobustnessResult", "TaskFailed", "robustness_tasks", "run_robustness", "robustness_rows", "robustness_section",
           "write_robustness", "figure_rows", "stored_robustness_section"]

NOMINAL = "nominal"
VEHICLE_AXIS = "vehicle"
PROVENANCE = "robustness.json"
#: The study as last measured by the project, shown by ``reproduce`` when its output folder
#: holds no study of its own (``hybridauv robustness --vehicles 64 --out`` this folder).
SHIPPED = Path(__file__).resolve().parent / "data" / "robustness"
COMMAND = "hybridauv robustness --vehicles 64 --out hybridauv/studies/data/robustness"


@dataclass(frozen=True)
class RobustnessTask:
    """One setting: ``label``, its ``axis`` (None for the nominal), the design ``setting``
    (None: the shipped controllers), the drawn ``values`` of a sampled vehicle (None: the
    scenarios' own vehicle) and the ``reading`` of the paper (None: the nominal one)."""

    label: str
    axis: str | None
    setting: DesignSetting | None = None
    values: dict | None = None
    reading: Reading | None = None


def robustness_tasks(vehicles: int, seed: int, family: VehicleFamily, constants: bool = True,
                     readings: bool = True) -> list[RobustnessTask]:
    """The nominal, each reading of the paper readings.toml marks for the study
    (``readings``, :func:`~hybridauv.studies.readings.robustness_readings`; its axis is the
    axis' title, e.g. "feedback units"), each sensitivity constant's settings
    (``constants``), then the ``vehicles`` drawn vehicles of ``seed``. The readings and the
    constants are judged on the nominal vehicle."""
    tasks = [RobustnessTask(NOMINAL, None)]
    if readings:
        tasks += [RobustnessTask(r.name, r.title, reading=r) for r in robustness_readings()]
    if constants:
        tasks += [RobustnessTask(label, label.rsplit(" x", 1)[0], setting)
                  for label, setting in sensitivity_settings()[1:]]
    tasks += [RobustnessTask(f"{VEHICLE_AXIS} {k}", VEHICLE_AXIS, None, values)
              for k, values in enumerate(draw_family(family, vehicles, seed))]
    return tasks


@dataclass(frozen=True)
class _Shared:
    """What every task needs (sent to each worker once): the experiments, whether to run
    the sweep, whether to calibrate the drawn vehicles' surge drag."""

    scenarios: tuple
    sweep: bool
    calibrate: bool


@dataclass(frozen=True)
class TaskFailed:
    """A task whose design or runs raised: the one-line reason (returned, not raised, so
    that the worker logs no traceback)."""

    message: str


def _judge_task(shared: _Shared, task: RobustnessTask) -> tuple[dict, dict] | TaskFailed:
    """One task on a worker: ((scenario, claim) -> verdict, (scenario, claim) -> why a claim
    was not evaluated), or why the task could not be judged."""
    try:
        vehicle = None if task.values is None else sampled_vehicle(task.values, shared.calibrate, task.label)
        why: dict = {}
        verdicts = claim_verdicts(list(shared.scenarios), task.setting, shared.sweep, vehicle, task.reading, why)
        return verdicts, why
    except Exception as err:  # a design or a vehicle the checks refuse: recorded, the study goes on
        return TaskFailed(f"{type(err).__name__}: {err}".splitlines()[0])


@dataclass(frozen=True)
class RobustnessRow:
    scenario: str
    claim: str
    nominal: str
    label: str
    share: float | None  # of the sampled vehicles where the claim holds; None: none testable
    verdicts: dict  # setting label -> verdict
    why: dict = field(default_factory=dict)  # setting label -> why it is "not evaluated" there


@dataclass
class RobustnessResult:
    rows: list
    tasks: list
    seed: int
    family_file: str
    duration: float | None
    wall_seconds: float
    executor: str
    failed: dict = field(default_factory=dict)  # setting label -> error message
    cd_surge: dict = field(default_factory=dict)  # vehicle label -> calibrated C_d


def robustness_rows(verdicts: dict[str, dict], tasks: list[RobustnessTask], why: dict[str, dict] | None = None,
                    failed: dict[str, str] | None = None) -> list[RobustnessRow]:
    """Per claim of the nominal setting: its verdict on each setting (a failed or missing
    setting: "not evaluated"), the share of vehicles where it holds and its label (a setting
    that could not evaluate it flips nothing: the label says how many and why,
    :func:`~hybridauv.analysis.verdicts.robustness_label`). ``why``: setting -> (scenario,
    claim) -> why a claim was not evaluated there; ``failed``: setting -> why its task failed."""
    nominal = verdicts[NOMINAL]
    why, failed = why or {}, failed or {}
    rows = []
    vehicles = [t for t in tasks if t.axis == VEHICLE_AXIS]
    others = [t for t in tasks if t.axis is not None]
    for key, verdict in nominal.items():
        per = {t.label: verdicts.get(t.label, {}).get(key, NOT_EVALUATED) for t in others}
        reasons = {t.label: (why.get(t.label, {}).get(key) or
                             (f"the setting failed: {failed[t.label]}" if t.label in failed else "no result"))
                   for t in others if per[t.label] == NOT_EVALUATED}
        on_vehicles = [per[t.label] for t in vehicles if per[t.label] in PAPER_VERDICTS]
        testable = on_vehicles and verdict != NOT_TESTABLE
        share = sum(v == CONFIRMED for v in on_vehicles) / len(on_vehicles) if testable else None
        label = robustness_label(verdict, [(t.axis, per[t.label], reasons.get(t.label, ""), t.label) for t in others],
                                 "settings")
        rows.append(RobustnessRow(key[0], key[1], verdict, label, share, per, reasons))
    return rows


def run_robustness(executor, scenarios, vehicles: int, seed: int, family_file: Path = FAMILY_FILE,
                   sweep: bool = True, constants: bool = True, duration: float | None = None,
                   progress=None, readings: bool = True) -> RobustnessResult:
    """Every task (:func:`robustness_tasks`) on ``executor``; ``progress(label)`` as each ends.
    A task that fails (a design that raises, a lost worker) is recorded in ``failed`` and its
    verdicts are "not evaluated"; a failed nominal is an error."""
    t0 = time.perf_counter()
    family = load_family(family_file)
    tasks = robustness_tasks(vehicles, seed, family, constants, readings)
    verdicts, failed, why = {}, {}, {}
    shared = _Shared(tuple(scenarios), sweep, family.calibrate_surge_drag)
    for (task,), out in executor.map_unordered(_judge_task, shared, [(t,) for t in tasks]):
        if isinstance(out, (BaseException, TaskFailed)):
            failed[task.label] = out.message if isinstance(out, TaskFailed) else \
                f"{type(out).__name__}: {out}".splitlines()[0]
        else:
            verdicts[task.label], why[task.label] = out
        if progress is not None:
            progress(task.label)
    if NOMINAL not in verdicts:
        raise RuntimeError(f"the nominal setting failed: {failed.get(NOMINAL)}")
    cd = {t.label: calibrated_inputs(t.values, family.calibrate_surge_drag).cd_surge
          for t in tasks if t.values is not None}
    return RobustnessResult(robustness_rows(verdicts, tasks, why, failed), tasks, seed, str(family_file), duration,
                            time.perf_counter() - t0, getattr(executor, "description", ""), failed, cd)


def _share_text(share: float | None) -> str:
    return "-" if share is None else f"{100.0 * share:.0f} %"


def robustness_section(result: RobustnessResult) -> str:
    """Markdown: the label counts, then per claim its label, nominal verdict, share of
    vehicles where it holds and the constants that change it."""
    rows = result.rows
    n_veh = sum(t.axis == VEHICLE_AXIS for t in result.tasks)
    n_const = sum(t.axis not in (None, VEHICLE_AXIS) and t.reading is None for t in result.tasks)
    labels: dict[str, int] = {}
    for r in rows:  # counted without the note on the settings that could not evaluate a claim
        labels[label_kind(r.label)] = labels.get(label_kind(r.label), 0) + 1
    counts = ", ".join(f"{n} {lab}" for lab, n in sorted(labels.items(), key=lambda kv: -kv[1]))
    cds = sorted(result.cd_surge.values())
    n_read = sum(t.reading is not None for t in result.tasks)
    lines = ["## Robustness of the verdicts: sampled vehicles and the gain procedure's constants", "",
             f"{n_veh} vehicles drawn from OID-I's family (`{Path(result.family_file).name}`, seed {result.seed}; "
             f"every decided quantity of docs/vehicles.md within its range, controllers re-designed for each) and "
             f"{n_const} constant settings (x0.5, x2)"
             + (f", {n_read} readings of the paper ({', '.join(t.label for t in result.tasks if t.reading)}; "
                f"nominal vehicle)" if n_read else "") + f", `hybridauv robustness`. Labels: {counts}."]
    if cds:
        lines.append(f"Calibrated surge drag coefficients of the vehicles: {cds[0]:.3g} to {cds[-1]:.3g} "
                     f"(nominal 0.13).")
    if result.failed:
        lines.append("Failed settings (their verdicts \"not evaluated\"): "
                     + "; ".join(f"{k}: {v}" for k, v in sorted(result.failed.items())))
    lines += ["", "| experiment | claim | label | nominal | holds on vehicles | changed by constants or readings |",
              "|---|---|---|---|---|---|"]
    for r in rows:
        changed = [f"{k}: {v}" for k, v in r.verdicts.items()
                   if not k.startswith(VEHICLE_AXIS + " ") and v != r.nominal]
        lines.append(f"| {r.scenario} | {r.claim} | {r.label} | {r.nominal} | {_share_text(r.share)} | "
                     f"{'; '.join(changed) or 'none'} |")
    return "\n".join(lines) + "\n"


def _csv(header, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def figure_rows(result: RobustnessResult) -> tuple[list[tuple[str, list[str]]], list[str]]:
    """The study's claims x settings figure (:func:`~hybridauv.analysis.figures.plot_robustness`):
    per claim (its experiment, its text and the share of vehicles where it holds) the verdict
    nominally, under each reading and under each constant; the vehicles are in the share
    (one column each would not fit)."""
    columns = [t for t in result.tasks if t.axis is not None and t.axis != VEHICLE_AXIS]
    rows = []
    for r in result.rows:
        share = "" if r.share is None else f" [holds on {_share_text(r.share)} of vehicles]"
        rows.append((f"{r.scenario}: {r.claim[:70]}{share}", [r.nominal] + [r.verdicts[t.label] for t in columns]))
    return rows, [NOMINAL] + [t.label for t in columns]


def write_robustness(out: Path, result: RobustnessResult, formats=("png",)) -> list[Path]:
    """The study's files in ``out`` (module doc), each written atomically; ``robustness.png``
    (claims x settings, :func:`figure_rows`) in each of ``formats`` (none: no figure)."""
    from ..analysis.figures import plot_robustness

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    long = [(r.scenario, r.claim, NOMINAL, r.nominal, "") for r in result.rows]
    long += [(r.scenario, r.claim, k, v, r.why.get(k, "")) for r in result.rows for k, v in r.verdicts.items()]
    vehicles = [t for t in result.tasks if t.axis == VEHICLE_AXIS]

    def count(r, verdict):
        return sum(r.verdicts[t.label] == verdict for t in vehicles)

    claims = [(r.scenario, r.claim, r.label, r.nominal, "" if r.share is None else f"{r.share:.6g}",
               *(count(r, v) for v in VERDICTS)) for r in result.rows]
    names = [q for q in (vehicles[0].values if vehicles else {})]
    vehicle_rows = [(t.label, *(f"{t.values[q]:.8g}" for q in names), f"{result.cd_surge[t.label]:.8g}")
                    for t in vehicles]
    provenance = {"fingerprint": source_fingerprint(), "written": time.strftime("%Y-%m-%d", time.gmtime()),
                  "duration": result.duration, "seed": result.seed, "vehicles": len(vehicles),
                  "settings": [t.label for t in result.tasks], "family": Path(result.family_file).name,
                  "wall_seconds": round(result.wall_seconds, 1), "executor": result.executor,
                  "failed": result.failed,
                  "shares": {f"{r.scenario}: {r.claim}": r.share for r in result.rows}}
    return [atomic_write_text(out / "robustness.md", robustness_section(result)),
            atomic_write_text(out / "robustness.csv", _csv(("scenario", "claim", "setting", "verdict", "why_not_evaluated"), long)),
            atomic_write_text(out / "robustness_claims.csv",
                              _csv(("scenario", "claim", "label", "nominal", "vehicle_share",
                                    *(f"vehicles_{v.replace(' ', '_')}" for v in VERDICTS)), claims)),
            atomic_write_text(out / "vehicles.csv", _csv(("vehicle", *names, "cd_surge"), vehicle_rows)),
            atomic_write_text(out / PROVENANCE, json.dumps(provenance, indent=1) + "\n"),
            *(plot_robustness(*figure_rows(result), out / "robustness", formats,
                              title="Each claim under each setting of the robustness study")
              if formats and result.rows else [])]


def stored_robustness_section(*folders: Path) -> str:
    """The report's robustness section from the first of ``folders`` that holds a written
    study, with where and on which version it was measured; else one that says so."""
    for folder in folders:
        table, meta = Path(folder) / "robustness.md", Path(folder) / PROVENANCE
        if table.is_file() and meta.is_file():
            provenance = json.loads(meta.read_text())
            note = provenance_note(Path(folder), provenance, "hybridauv robustness",
                                   f"`{COMMAND}` (about {_minutes(provenance)} on 2 cores)")
            return table.read_text() + "\n" + note + "\n"
    return ("## Robustness of the verdicts: sampled vehicles and the gain procedure's constants\n\n"
            "No stored study found. `hybridauv robustness --vehicles 64 --out OUT/robustness` judges every claim "
            "on 64 vehicles drawn from OID-I's family and under each constant of the gain procedure x0.5 and x2; "
            "a later `reproduce` into the same folder includes its table here.\n")


def _minutes(provenance: dict) -> str:
    wall = provenance.get("wall_seconds")
    return "twenty minutes" if not wall else f"{wall / 60.0:.0f} minutes"
