"""Readings of the paper as declared axes, and the robustness label of each claim (issue 19).

A *reading* is one documented interpretation choice where the paper is silent or
ambiguous. Each axis, its values, its nominal value and the paper's text it interprets are
data (``studies/data/readings.toml``, :func:`reading_axes`); how a value changes an
experiment is one function per axis (:data:`APPLY`). ``reproduce`` judges every claim under
the nominal reading and under each other value of each axis, one axis at a time
(:func:`judge_reading`: only the variants the reading changes are run again), and gives
each claim one label over them (:func:`hybridauv.analysis.verdicts.robustness_label`).
"""

from __future__ import annotations

import math
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

from pydantic import Field, model_validator

from ..analysis.report import MetricRow, evaluate_claims, run_metrics
from ..core.config import FrozenModel
from ..core.errors import ConfigError

__all__ = ["READINGS_FILE", "ReadingAxis", "Reading", "reading_axes", "readings_of", "robustness_readings", "APPLY",
           "SWEEP_APPLY", "apply_reading", "sweep_arguments",
           "matched_splane", "force_units_controller", "scenario_speed", "judge_reading", "reading_judges"]

READINGS_FILE = Path(__file__).resolve().parent / "data" / "readings.toml"


class ReadingAxis(FrozenModel):
    """One interpretation choice: ``values`` (the first listed need not be the nominal),
    the ``nominal`` one the experiments are written with, the ``paper``'s text it reads."""

    name: Annotated[str, Field(pattern=r"^[a-z_]+$")]
    title: str
    nominal: str
    values: tuple[str, ...]
    paper: str
    #: ``hybridauv robustness`` also judges every claim under each non-nominal value (on the
    #: nominal vehicle, as the constants), so its label names this axis where it flips a claim.
    robustness: bool = False

    @model_validator(mode="after")
    def _nominal_is_a_value(self) -> "ReadingAxis":
        if self.nominal not in self.values or len(set(self.values)) != len(self.values) or len(self.values) < 2:
            raise ValueError(f"axis '{self.name}': values {list(self.values)} must be at least two distinct "
                             f"values including the nominal '{self.nominal}'")
        return self


class _ReadingsFile(FrozenModel):
    axis: tuple[ReadingAxis, ...]


@dataclass(frozen=True)
class Reading:
    """One non-nominal value of one axis."""

    axis: str
    title: str
    value: str

    @property
    def name(self) -> str:
        return f"{self.title}: {self.value}"


def reading_axes(path: Path = READINGS_FILE) -> tuple[ReadingAxis, ...]:
    """The declared axes (validated; unknown keys are errors; an axis without an
    implementation in :data:`APPLY` is refused)."""
    try:
        data = tomllib.loads(Path(path).read_text())
        axes = _ReadingsFile.model_validate(data).axis
    except (OSError, tomllib.TOMLDecodeError, ValueError) as err:
        if not hasattr(err, "errors"):
            raise ConfigError(f"{path}: {err}".splitlines()[0]) from None
        first = err.errors()[0]
        key = ".".join(str(k) for k in first["loc"])
        raise ConfigError(f"{path}: {key} = {first.get('input')!r}: {first['msg']}") from None
    for k, a in enumerate(axes):
        if a.name not in APPLY:
            raise ConfigError(f"{path}: axis '{a.name}' has no implementation (known: {sorted(APPLY)})")
        for value in a.values:
            if value not in IMPLEMENTED_VALUES[a.name]:
                raise ConfigError(f"{path}: axis.{k}.values = {value!r}: axis '{a.name}' implements "
                                  f"{list(IMPLEMENTED_VALUES[a.name])}")
    return axes


def readings_of(axes: tuple[ReadingAxis, ...] | None = None) -> list[Reading]:
    """Every non-nominal value of every axis, one reading each (one axis at a time)."""
    axes = reading_axes() if axes is None else axes
    return [Reading(a.name, a.title, v) for a in axes for v in a.values if v != a.nominal]


def robustness_readings(axes: tuple[ReadingAxis, ...] | None = None) -> list[Reading]:
    """The readings ``hybridauv robustness`` judges every claim under: those of the axes
    readings.toml marks ``robustness = true``."""
    axes = reading_axes() if axes is None else axes
    return readings_of(tuple(a for a in axes if a.robustness))


# ----------------------------------------------------------------------------- the axes
def _start(scenario, value: str, configs: dict):
    """Every variant from ``value`` (trim / reset); not applicable where a variant sets its
    own start (the scenario compares the starts itself) or the scenario already does."""
    if scenario.initial.start == value or any(v.start is not None for v in scenario.variants):
        return None
    other = scenario.model_copy(update={"initial": scenario.initial.model_copy(update={"start": value})})
    return other, dict(configs)


def scenario_speed(scenario) -> float:
    """The speed a scenario tests at: the mean of its speed reference over the run, m/s."""
    import numpy as np

    t = np.linspace(0.0, scenario.scenario.duration, 2001)
    return float(np.mean(scenario.reference_table(t)[:, 0]))


def matched_splane(splane, msc, speed: float):
    """The S-plane ``splane`` with the MSC's small-signal gain at ``speed``: per DOF with a
    speed factor in the MSC (heave, pitch, yaw), Ks x exp(alpha u_n^2) (eq. 4, u_n = speed /
    the MSC's reference speed), its offset's rate / that factor (the offset's integral gain
    Ks x offset_rate unchanged). Surge is one law for both already."""
    data = splane.model_dump()
    u_n = speed / msc.controller.reference_speed
    for dof in ("heave", "pitch", "yaw"):
        factor = math.exp(msc.dof(dof).alpha * u_n ** 2)
        data[dof]["ks"] = splane.dof(dof).ks * factor
        data[dof]["offset_rate"] = splane.dof(dof).offset_rate / factor
        data[dof]["output_limit"] = splane.dof(dof).output_limit
    cfg = type(splane).model_validate(data)
    cfg._source = f"{splane.source} (Ks matched to the MSC's gain at {speed:.3g} m/s)"
    return cfg


def _compared_pairs(scenario) -> set[tuple[str, str]]:
    """Every (variant, other) pair the scenario's claims compare."""
    return {(a, b) for c in scenario.claims for a, b in [(c.variant, c.other)] + list(c.also) if b is not None}


def _splane_gain(scenario, value: str, configs: dict):
    """Each S-plane variant that a claim compares with an MSC variant gets the gain of that
    MSC variant at the scenario's test speed (the control experiment is about those claims;
    the other variants' runs and verdicts are kept); not applicable without such a claim."""
    if value != "equal small-signal gain":
        return None
    speed = scenario_speed(scenario)
    kinds = {label: (cfg.kind if cfg is not None else None) for label, cfg in configs.items()}
    rerun = {}
    for a, b in _compared_pairs(scenario):
        for splane, msc in ((a, b), (b, a)):
            if kinds.get(splane) == "splane" and kinds.get(msc) == "msc" and splane not in rerun:
                rerun[splane] = matched_splane(configs[splane], configs[msc], speed)
    return (scenario, rerun) if rerun else None


def force_units_controller(cfg):
    """``cfg`` with its feedback in fixed force units (D19; eq. 4 as printed adds G_hat, a
    force, to Ks exp(alpha u^2) h(s)): 100 % = the DOF's authority at the design speed u*
    (``force_units_speed``, default the cruise speed), every constant kept. The gain
    procedure's constants mean the same loop at u* in both units; away from it the force
    units' feedback is A(u*) / A(u) times ours. (``hybridauv design --feedback-units force``
    re-derives the constants for these units; on oid1 its design fails its own checks,
    docs/control.md D19, so the reading does not fly it.) Already in force units: ``cfg``."""
    if cfg.controller.feedback_units == "force":
        return cfg
    out = cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"feedback_units": "force"})})
    out._source = f"{cfg.source} (feedback in force units, D19)"
    return out


def _feedback_units(scenario, value: str, configs: dict):
    """Every variant with a controller flown with its feedback in ``value`` units
    (:func:`force_units_controller`); not applicable where no variant has a controller."""
    if value != "force":
        return None
    rerun = {label: force_units_controller(cfg)
             for label, cfg in configs.items() if cfg is not None and cfg.controller.feedback_units != "force"}
    return (scenario, rerun) if rerun else None


#: axis name -> (scenario, value, {label: config that ran}) -> (scenario, {label: config
#: of each variant to run again}) or None where the reading does not apply.
APPLY = {"start": _start, "splane_gain": _splane_gain, "feedback_units": _feedback_units}
#: axis name -> the values its APPLY function knows (a value in readings.toml outside them is refused).
IMPLEMENTED_VALUES = {"start": ("trim", "reset"), "splane_gain": ("as designed", "equal small-signal gain"),
                      "feedback_units": ("authority", "force")}


def apply_reading(reading: Reading, scenario, configs: dict):
    """(scenario, {label: controller}) of ``scenario`` under ``reading``: every variant's
    controller, the ones it changes replaced; both unchanged where it does not apply."""
    applied = APPLY[reading.axis](scenario, reading.value, configs)
    if applied is None:
        return scenario, configs
    other, rerun = applied
    return other, {**configs, **rerun}


def _sweep_start(value: str, configs: dict) -> dict:
    return {"configs": configs}  # the sweep's steps start from steady trim by design: does not apply


def _sweep_splane_gain(value: str, configs: dict) -> dict:
    return {"configs": configs, "matched_gain": value == "equal small-signal gain"}


def _sweep_feedback_units(value: str, configs: dict) -> dict:
    if value != "force":
        return {"configs": configs}
    return {"configs": {law: force_units_controller(cfg) for law, cfg in configs.items()}}


#: axis name -> (value, {law: controller of the sweep}) -> run_sweep's arguments under it
#: (hybridauv.studies.sweep.run_sweep: ``configs``, ``matched_gain``).
SWEEP_APPLY = {"start": _sweep_start, "splane_gain": _sweep_splane_gain, "feedback_units": _sweep_feedback_units}


def sweep_arguments(reading: Reading, configs: dict) -> dict:
    """``run_sweep``'s keyword arguments for the sweep under ``reading`` (``configs``: every
    law's controller, law -> config, as the sweep flies it on the nominal reading)."""
    return SWEEP_APPLY[reading.axis](reading.value, dict(configs))


def judge_reading(scenario, reading: Reading, results, rows: list[MetricRow], timings=None, memo=None):
    """The claims of ``scenario`` under ``reading``: (rows, claims) with the variants it
    changes run again and the others' ``rows`` kept, or None where it does not apply.
    ``scenario`` is the one its ``results`` ran (a ``--duration`` override already applied by
    :meth:`~hybridauv.scenarios.schema.Scenario.with_duration`): the re-runs take its duration.
    ``timings.second_reading`` adds the time taken. ``memo``
    (:class:`~hybridauv.scenarios.runner.RunMemo`): a changed variant whose run is already
    in it (the same run in another experiment of this process) is taken from it."""
    from ..scenarios.runner import run_variants
    from ..simulation.plant import build_plant
    from ..vehicle.forms import load_vehicle

    t0 = time.perf_counter()
    configs = {r.label: r.config for r in results}
    applied = APPLY[reading.axis](scenario, reading.value, configs)
    if applied is None:
        return None
    other, rerun = applied
    # ``other`` is the checked scenario with its start or some controllers changed: nothing
    # runner.prepare checks (files, faults, references, timing, memory) differs, so it is not
    # checked again (~30 ms per reading and experiment).
    vehicle, duration = load_vehicle(other.scenario.vehicle), other.scenario.duration
    plant = build_plant(vehicle)
    fresh = run_variants([(other, vehicle, v, rerun[v.label], duration, plant)
                          for v in other.variants if v.label in rerun], memo)  # as lanes of the batched kernel
    kept = [r for r in rows if r.variant not in rerun]
    new_rows = kept + run_metrics(other, fresh)
    diverged = {r.label: r.stopped for r in results if r.stopped and r.label not in rerun}
    diverged.update({r.label: r.stopped for r in fresh if r.stopped})
    claims = evaluate_claims(other, new_rows, diverged, {**configs, **{r.label: r.config for r in fresh}})
    if timings is not None:
        timings.second_reading += time.perf_counter() - t0
    return new_rows, claims


def reading_judges(readings: list[Reading] | None = None) -> tuple:
    """(reading name, axis title, judge) per reading, for
    :func:`hybridauv.analysis.outputs.write_experiment`: ``judge(scenario, results, rows,
    timings)`` gives (rows, claims) or None (:func:`judge_reading`)."""
    readings = readings_of() if readings is None else readings
    return tuple((r.name, r.title, _Judge(r)) for r in readings)


@dataclass(frozen=True)
class _Judge:
    """A picklable judge of one reading (the reproduction's jobs run on forked workers);
    ``memo``: the worker's :class:`~hybridauv.scenarios.runner.RunMemo` (:meth:`using`)."""

    reading: Reading
    memo: object = None

    def using(self, memo) -> "_Judge":
        """This judge taking runs already run from ``memo``."""
        return _Judge(self.reading, memo)

    def __call__(self, scenario, results, rows, timings=None):
        return judge_reading(scenario, self.reading, results, rows, timings, self.memo)
