"""Monte Carlo robustness studies: many closed-loop runs of one scenario under perturbations.

A study is a scenario, the controllers to compare, a set of perturbations
(:mod:`hybridauv.studies.perturbation`) and a root seed. Run ``i`` draws its perturbations
and its sensor noise from its own generator, seeded by the ``i``-th child of
``SeedSequence(seed).spawn`` (recorded as ``run_seed``); every controller of the study
flies run ``i`` under the same draw and the same noise (common random numbers, so the
controllers are compared pairwise). The plant is the perturbed vehicle; the controller
keeps the nominal one. A run's numbers therefore depend on its seed alone, never on
which worker computed it or in which batch, so the same root seed gives the same table
whatever the number of workers.

Each (run, controller) gives one row: the realised parameter values (``vary.<name>``),
the status (``ok``, ``saturated``: some actuator command at its limit for at least
``saturation_threshold`` of the run, ``lost``: the run completed but lost tracking, an
error beyond the study's ``lost_bounds`` after ``metrics_start``, or left the water,
``diverged``: the plant left the vehicle's
envelope, ``error``: anything else that stopped it), the metrics of every DOF
(``depth_iae``, ``speed_rms_error``, ... as defined in :mod:`hybridauv.analysis.report`,
NaN for a diverged run), the actuator effort (``effort_variation``: total command travel
in actuator ranges; ``effort_mean_square``: mean of (command / limit)^2) and
``saturation_fraction``. A failed run is recorded with its seed, never dropped, and never
stops the study.

Runs are batched (:func:`run_batch`, one Dask task per batch), and a batch's runs of one
controller advance together as the lanes of one kernel (:mod:`hybridauv.simulation.batched`),
each lane the scalar run to the bit; a lane's log becomes its row and sampled trajectories
as soon as its kernel call ends (memory bounded by one call's lanes, not by the batch). Each finished batch is
written to ``OUT/parts`` as one Parquet file of rows plus one ``.npz`` of sampled
trajectories; a study started again with ``resume=True`` reads them and runs only the
missing runs.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.state import CHANNELS, N_MEAS, N_POSE_VELOCITY
from ..stack.stack import ControlStack, stack_layout_for
from ..analysis.report import DOF_SIGNALS, dof_metrics
from ..control.config import ControllerBase
from ..core.errors import ConfigError
from ..scenarios.runner import RunResult, control_timing, dof_actuators, start_state, variant_controller
from ..analysis.health import run_health
from ..scenarios.schema import Scenario, Variant, load_scenario
from ..simulation.batched import LANES_PER_CALL, run_lanes
from ..simulation.closed_loop import check_run_memory, prepare_run
from ..core.files import atomic_write
from ..simulation.plant import build_plant
from ..vehicle.forms import load_vehicle
from .perturbation import PerturbationSet, check_perturbations, parse_vary_options

__all__ = ["RUN_OK", "RUN_SATURATED", "RUN_DIVERGED", "RUN_ERROR", "RUN_LOST", "COMPLETED",
           "LOST_SHARE", "LOST_FLOORS", "task_lost_bounds", "DEFAULT_SATURATION_THRESHOLD", "health_counts", "unhealthy_runs",
           "MAX_TRAJECTORY_SAMPLES", "DOF_TRAJECTORY", "KEY_COLUMNS", "StudyController", "MonteCarloStudy",
           "run_seeds", "make_study", "BatchObjects", "make_batch_objects", "actuator_usage",
           "run_metrics_row", "lost_tracking", "sample_trajectory", "simulate_run", "simulate_runs", "BatchResult",
           "run_batch", "STUDY_FILE", "PARTS", "OUTPUT_FILES", "StudyStore", "plan_batches",
           "default_batch_size", "StudyRun", "run_study", "nominal_rows", "cpu_count"]

#: A run's status in a study's table (plant.STATUS_* are the kernels' divergence codes).
RUN_OK = "ok"
RUN_SATURATED = "saturated"
RUN_DIVERGED = "diverged"
RUN_ERROR = "error"
RUN_LOST = "lost"
#: Statuses of runs that flew the whole duration (their metrics are summarised).
COMPLETED = (RUN_OK, RUN_SATURATED, RUN_LOST)  # ran to the end: their metrics count
#: Tracking lost, relative to the task (issue 19): |error| after metrics_start beyond this
#: share of the task's excursion in the DOF (the range its reference spans over the metrics
#: window: fig7's depth sine 5-10 m gives 2.5 m, where a fixed 5 m was the whole range) ...
LOST_SHARE = 0.5
#: ... and at least these (SI: m, rad, m/s), the bound of a held DOF (a constant reference):
#: 2 m of depth (about two hull diameters), 10 deg of heading, 0.25 m/s of speed (10 % of the
#: 2.57 m/s cruise).
LOST_FLOORS = (("depth", 2.0), ("heading", math.radians(10.0)), ("speed", 0.25))
#: Default fraction of the run with a command at its limit that marks it "saturated".
DEFAULT_SATURATION_THRESHOLD = 0.2
def health_counts(table, labels) -> dict[str, dict[str, int]]:
    """Controller -> {failed health check (e.g. ``limit_cycle(heading)``): number of runs},
    over the completed runs (the ``health`` column; docs/health.md)."""
    out: dict[str, dict[str, int]] = {lab: {} for lab in labels}
    if not len(table) or "health" not in table.columns:
        return out
    for lab, cell in zip(table["controller"], table["health"]):
        if not isinstance(cell, str) or cell in ("ok", "not checked"):
            continue
        for check in cell.split(";"):
            out.setdefault(lab, {})[check] = out.setdefault(lab, {}).get(check, 0) + 1
    return out


def unhealthy_runs(table) -> int:
    """Number of completed runs with a failed health check."""
    if not len(table) or "health" not in table.columns:
        return 0
    return int(sum(1 for c in table["health"] if isinstance(c, str) and c not in ("ok", "not checked")))


#: Most samples kept per trajectory (for the envelope figure).
MAX_TRAJECTORY_SAMPLES = 601
#: Log signal of each reference DOF (trajectory envelopes).
DOF_TRAJECTORY = {"speed": "u", "heading": "psi", "depth": "z"}
#: Columns every row has, in this order, before the parameters and the metrics.
KEY_COLUMNS = ("run", "run_seed", "controller", "status", "message", "t_end", "plant_steps")


@dataclass(frozen=True)
class StudyController:
    """One controller of a study, with what its runs need precomputed."""

    label: str
    config: ControllerBase
    references: np.ndarray  # (n_control, 3) u_d, psi_d, z_d per control step
    log_every: int | str
    current: np.ndarray | None = None  # (n_control, 3) m/s NED if the scenario's current varies
    variant: Variant | None = None  # the scenario's variant (its start mode, its fault awareness)

    @property
    def n_control(self) -> int:
        return int(self.references.shape[0])


@dataclass(frozen=True)
class MonteCarloStudy:
    """Everything that defines a study's numbers (not how many runs, nor where they run)."""

    scenario: Scenario
    vehicle: object  # the nominal vehicle (the controllers' model; perturbed for the plant)
    controllers: tuple[StudyController, ...]
    perturbations: PerturbationSet
    seed: int
    duration: float  # s
    saturation_threshold: float = DEFAULT_SATURATION_THRESHOLD
    trajectory_signals: tuple[str, ...] = ("z", "u")
    trajectory_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    command_limits: dict = field(default_factory=dict)  # actuator -> (min, max)
    lost_bounds: tuple = LOST_FLOORS  # ((dof, SI bound), ...): task_lost_bounds unless given

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(c.label for c in self.controllers)

    @property
    def plant_step(self) -> float:
        return self.scenario.scenario.plant_step

    def fingerprint(self) -> dict:
        """A JSON-able description; two studies with equal fingerprints give equal tables."""
        vehicle_json = json.dumps(self.vehicle.model_dump(mode="json"), sort_keys=True)
        return {
            "scenario": self.scenario.model_dump(mode="json"),
            "vehicle": self.vehicle.name,
            "vehicle_sha256": hashlib.sha256(vehicle_json.encode()).hexdigest(),
            "controllers": {c.label: c.config.model_dump(mode="json") for c in self.controllers},
            "perturbations": [p.model_dump(mode="json", exclude={"source"}) for p in self.perturbations.items],
            "seed": self.seed,
            "duration": self.duration,
            "saturation_threshold": self.saturation_threshold,
            "lost_bounds": [list(b) for b in self.lost_bounds],
            "trajectory_signals": list(self.trajectory_signals),
            "trajectory_samples": int(self.trajectory_times.shape[0]),
        }

    def plant_steps_per_run(self) -> int:
        """Plant steps of one run of every controller (for throughput figures)."""
        return sum(c.n_control * int(round(c.config.controller.control_period / self.plant_step))
                   for c in self.controllers)


def run_seeds(seed: int, runs: int, start: int = 0) -> np.ndarray:
    """The seed of each run: one child of ``SeedSequence(seed)`` per run, as a uint64.

    Child ``i`` is the same whatever ``runs`` is, so a study can be extended or resumed.
    """
    if seed < 0:
        raise ConfigError(f"--seed {seed}: must be >= 0")
    children = np.random.SeedSequence(seed).spawn(start + runs)[start:]
    return np.array([c.generate_state(1, np.uint64)[0] for c in children], dtype=np.uint64)


def _label(name: str) -> str:
    base = Path(name).stem if name.endswith(".toml") else name
    return "".join(ch if (ch.isalnum() or ch in "_-") else "_" for ch in base) or "controller"


def make_study(scenario, seed: int, vary=(), controllers=None, duration: float | None = None,
               saturation_threshold: float = DEFAULT_SATURATION_THRESHOLD,
               trajectory_signals=None, lost_bounds=None) -> MonteCarloStudy:
    """Validate everything a study needs, before any run.

    Parameters
    ----------
    scenario : str, Path or Scenario
        A built-in scenario name, a scenario file, or a loaded scenario.
    seed : int
        Root seed (>= 0).
    vary : iterable of str or Perturbation
        ``--vary`` specs (short grammar or TOML files) or parsed perturbations.
    controllers : list of str, optional
        Controllers to compare (built-in kinds like ``msc`` or files); default: the
        scenario's variants.
    duration : float, optional
        s; default the scenario's.
    saturation_threshold : float
        Fraction (0, 1] of the run with a command at its limit that marks it saturated.
    trajectory_signals : list of str, optional
        Log signals kept for the envelopes (default: those of the scenario's panels).
    lost_bounds : dict, optional
        DOF -> |error| (SI) beyond which a completed run is lost; the DOFs not given get
        :func:`task_lost_bounds` of the scenario.
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if controllers:
        labels = [_label(c) for c in controllers]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"--controllers {list(controllers)}: two controllers have the same label {labels}")
        # the scenario's claims name its own variants; a study does not check them
        sc = sc.model_copy(update={"variants": sc.controller_variants(list(zip(labels, controllers))),
                                   "claims": ()})
    if not (0.0 < saturation_threshold <= 1.0):
        raise ConfigError(f"saturation threshold {saturation_threshold}: must be in (0, 1]")
    vehicle = load_vehicle(sc.scenario.vehicle)
    sc = sc.with_duration(duration)
    duration = float(sc.scenario.duration)
    entries = []
    for v in sc.variants:
        cfg = variant_controller(sc, v, vehicle)
        period, _ = control_timing(sc, cfg)
        n_control = int(round(duration / period))
        if n_control < 2:
            raise ConfigError(f"--duration {duration} s: shorter than two control periods ({period} s)")
        every = _log_every(sc)
        spc = int(round(period / sc.scenario.plant_step))
        n_act = len(vehicle.actuators)
        check_run_memory(f"scenario '{sc.name}', {v.label}, {duration:g} s", n_control, spc,
                         spc if every == "control" else every, N_POSE_VELOCITY + n_act,
                         stack_layout_for(cfg, n_act, v.fault_tolerant), bool(sc.faults))
        refs = sc.reference_table(np.arange(n_control) * period)
        every = _log_every(sc)
        current = None
        if sc.current.table is not None:
            current = np.ascontiguousarray(sc.current.values(np.arange(n_control) * period))
        entries.append(StudyController(v.label, cfg, np.ascontiguousarray(refs), every, current, v))
    items = parse_vary_options([x for x in vary if isinstance(x, str)])
    items += [x for x in vary if not isinstance(x, str)]
    perturbations = check_perturbations(items, vehicle, sc)
    if trajectory_signals is None:
        trajectory_signals = tuple(DOF_TRAJECTORY[p] for p in dict.fromkeys(sc.scenario.panels))
    known = set(CHANNELS)
    bad = [s for s in trajectory_signals if s not in known]
    if bad:
        raise ConfigError(f"trajectory signals {bad}: must be state signals {sorted(known)}")
    n_traj = min(MAX_TRAJECTORY_SAMPLES, min(e.n_control for e in entries) + 1)
    times = np.linspace(0.0, min(e.n_control * e.config.controller.control_period for e in entries), n_traj)
    from ..actuators.models import build_actuators

    act = build_actuators(vehicle)
    limits = {a.name: (float(act.cmd_min[j]), float(act.cmd_max[j])) for j, a in enumerate(vehicle.actuators)}
    bounds = task_lost_bounds(sc)
    for dof, bound in dict(lost_bounds or {}).items():
        if dof not in bounds or not bound > 0.0:
            raise ConfigError(f"lost bound {dof}={bound}: give speed, heading or depth with a bound > 0 "
                              f"(SI: m/s, rad, m)")
        bounds[dof] = float(bound)
    return MonteCarloStudy(sc, vehicle, tuple(entries), perturbations, int(seed), duration,
                           float(saturation_threshold), tuple(trajectory_signals), times, limits,
                           tuple(bounds.items()))


def _log_every(sc: Scenario):
    if sc.scenario.sample_dt is None:
        return "control"
    return int(round(sc.scenario.sample_dt / sc.scenario.plant_step))


# --------------------------------------------------------------------------- one run
@dataclass
class BatchObjects:
    """Per-process objects reused across the runs of a batch (stacks on the nominal vehicle)."""

    stacks: list
    nominal_plant: object = None  # PlantArrays of the nominal vehicle (the trim's model)


def make_batch_objects(study: MonteCarloStudy) -> BatchObjects:
    """The stacks (one per controller of the study) and the nominal plant a batch of runs reuses."""
    return BatchObjects([ControlStack(study.vehicle, c.config, c.variant is not None and c.variant.fault_tolerant)
                      for c in study.controllers], build_plant(study.vehicle))


def actuator_usage(log, limits: dict) -> dict[str, float]:
    """Saturation fraction and effort of a run's commands (see module doc)."""
    names = [k[4:] for k in log.signals if k.startswith("cmd_")]
    if len(log) < 2 or not names:
        return {"saturation_fraction": math.nan, "effort_variation": math.nan, "effort_mean_square": math.nan}
    at_limit = np.zeros(len(log), dtype=bool)
    variation, square = 0.0, 0.0
    for a in names:
        lo, hi = limits[a]
        span = hi - lo
        cmd = log[f"cmd_{a}"]
        tol = 1e-6 * span
        at_limit |= (cmd >= hi - tol) | (cmd <= lo + tol)
        variation += float(np.sum(np.abs(np.diff(cmd)))) / span
        square += float(np.mean((cmd / max(abs(lo), abs(hi))) ** 2))
    return {"saturation_fraction": float(np.mean(at_limit)), "effort_variation": variation,
            "effort_mean_square": square / len(names)}


def run_metrics_row(study: MonteCarloStudy, entry: StudyController, log) -> dict[str, float]:
    """Metrics of every DOF of a completed run, as ``{dof}_{metric}`` columns."""
    result = RunResult(study.scenario.name, entry.label, entry.config.kind, log, None,
                       dof_actuators(entry.config), study.command_limits)
    out = {}
    for dof in DOF_SIGNALS:
        for name, value in dof_metrics(study.scenario, result, dof).items():
            out[f"{dof}_{name}"] = float(value)
    return out


def task_lost_bounds(scenario: Scenario) -> dict[str, float]:
    """DOF -> the |error| (SI) beyond which a run lost the task: :data:`LOST_SHARE` of the
    range the DOF's reference spans over the metrics window (the whole run if the window
    starts after its end), at least the DOF's :data:`LOST_FLOORS`."""
    info = scenario.scenario
    start = info.metrics_start if info.metrics_start < info.duration else 0.0
    refs = scenario.reference_table(np.linspace(start, info.duration, 2001))
    spans = {"speed": np.ptp(refs[:, 0]), "heading": np.ptp(np.unwrap(refs[:, 1])), "depth": np.ptp(refs[:, 2])}
    return {dof: max(floor, LOST_SHARE * float(spans[dof])) for dof, floor in LOST_FLOORS}


def lost_tracking(study: MonteCarloStudy, log) -> str | None:
    """Why a completed run lost tracking (None if it did not): the vehicle left the water
    (z < -diameter), or a DOF's |error| exceeded its bound after ``metrics_start``."""
    diameter = getattr(study.vehicle.vehicle, "diameter", 0.0)
    if float(np.min(log["z"])) < -diameter:
        return f"left the water (z = {float(np.min(log['z'])):.2f} m)"
    late = log.t >= study.scenario.scenario.metrics_start
    errors = {"depth": log["z_d"] - log["z"], "speed": log["u_d"] - log["u"],
              "heading": np.angle(np.exp(1j * (log["psi_d"] - log["psi"])))}
    for dof, bound in study.lost_bounds:
        worst = float(np.max(np.abs(errors[dof][late]))) if late.any() else 0.0
        if worst > bound:
            return f"lost {dof} tracking: |error| up to {worst:.3g} > {bound:.3g} (SI)"
    return None


def sample_trajectory(log, signal: str, times: np.ndarray) -> np.ndarray:
    """``signal`` of ``log`` at ``times`` (linear interpolation; NaN after the log ends).

    Angles are unwrapped first, so a heading envelope has no 2 pi jumps.
    """
    if len(log) == 0:
        return np.full(times.shape, np.nan)
    y = log[signal]
    if signal in ("phi", "theta", "psi"):
        y = np.unwrap(y)
    out = np.interp(times, log.t, y)
    out[times > log.t[-1] + 1e-9] = np.nan
    return out


@dataclass(frozen=True)
class _RunDraw:
    """One run's perturbed conditions, shared by every controller of the study."""

    base: dict  # run, run_seed
    values: dict  # vary.<name> -> realised value
    cond: object  # perturbation.Conditions
    noise: np.ndarray  # (n_control of the longest controller, N_MEAS)
    plant: object  # PlantArrays of the perturbed vehicle


def _draw_run(study: MonteCarloStudy, run: int, run_seed: int) -> _RunDraw | list[dict]:
    """The run's draw, or its rows (one per controller) if the plant refuses the draw."""
    rng = np.random.default_rng(int(run_seed))
    base = {"run": int(run), "run_seed": int(run_seed)}
    try:
        draws = study.perturbations.draw(rng)
        cond = study.perturbations.apply(study.vehicle, study.scenario, draws)
        n_noise = max(c.n_control for c in study.controllers)
        noise = rng.standard_normal((n_noise, N_MEAS)) * cond.noise_std
        plant = build_plant(cond.vehicle)
    except Exception as err:  # a draw the checks let through but the plant refuses
        return [{**base, "controller": c.label, "status": RUN_ERROR, "message": f"perturbation: {err}"[:500],
                 "health": "not checked", "t_end": 0.0, "plant_steps": 0} for c in study.controllers]
    values = {f"vary.{k}": v if isinstance(v, str) else float(v) for k, v in cond.values.items()}  # choice: the option
    return _RunDraw(base, values, cond, noise, plant)


def _prepare_lane(study: MonteCarloStudy, entry: StudyController, stack, draw: _RunDraw, reused: BatchObjects):
    """The run of ``draw`` under ``entry`` as a lane of the batched kernel."""
    cond = draw.cond
    # Trim of the *nominal* model at the (perturbed) initial condition: a perturbed
    # plant then starts off its own trim, as a real vehicle whose model is wrong.
    stack_state, actuators0 = start_state(study.scenario, entry.variant or Variant(
        label=entry.label, controller=entry.label), stack, entry.references[0],
        reused.nominal_plant, eta0=cond.eta0, nu0=cond.nu0)
    return prepare_run(cond.vehicle, entry.config, entry.references, entry.n_control * stack.period,
                       h=study.plant_step, noise=draw.noise[:entry.n_control],
                       current_ned=cond.current_ned if entry.current is None else entry.current,
                       eta0=cond.eta0, nu0=cond.nu0, actuators0=actuators0, nominal_vehicle=study.vehicle,
                       log_every=entry.log_every, plant=draw.plant, stack=stack, stack_state=stack_state,
                       faults=cond.faults, fault_seed=int(draw.base["run_seed"]))


def _run_row(study: MonteCarloStudy, entry: StudyController, draw: _RunDraw, log, status: str = RUN_OK,
             message: str | None = None) -> tuple[dict, dict]:
    """A (run, controller)'s row and sampled trajectories (signal -> (n_samples,)) from its log
    (None if it never ran); ``status``/``message`` say how the run ended."""
    h = study.plant_step
    spc = int(round(entry.config.controller.control_period / h))
    row = {**draw.base, "controller": entry.label, "status": status, "message": message, "health": "not checked"}
    traj = {s: np.full(study.trajectory_times.shape[0], np.nan) for s in study.trajectory_signals}
    t_end = float(log.t[-1]) if log is not None and len(log) else 0.0
    row["t_end"] = t_end
    row["plant_steps"] = int(round(t_end / h)) if row["status"] != RUN_OK else entry.n_control * spc
    row.update(draw.values)
    if log is not None and len(log):
        row.update(actuator_usage(log, study.command_limits))
        for s in study.trajectory_signals:
            traj[s] = sample_trajectory(log, s, study.trajectory_times)
    if row["status"] == RUN_OK:
        try:
            row.update(run_metrics_row(study, entry, log))
        except Exception as err:
            row["status"], row["message"] = RUN_ERROR, f"metrics: {type(err).__name__}: {err}"[:500]
        lost = lost_tracking(study, log)
        if row["status"] == RUN_OK and lost:
            row["status"], row["message"] = RUN_LOST, lost
        row["health"] = run_health(entry.label, log, dof_actuators(entry.config), study.command_limits,
                                   float(study.vehicle.envelope.max_depth)).summary
        if row["status"] == RUN_OK and row.get("saturation_fraction", 0.0) >= study.saturation_threshold:
            row["status"] = RUN_SATURATED
            row["message"] = (f"a command at its limit for {100 * row['saturation_fraction']:.0f} % of the run "
                              f"(threshold {100 * study.saturation_threshold:.0f} %)")
    return row, traj


def simulate_runs(study: MonteCarloStudy, runs, seeds, reused: BatchObjects | None = None,
                  lanes_per_call: int = LANES_PER_CALL) -> tuple[list[dict], dict[str, np.ndarray]]:
    """Runs ``runs`` (seeds ``seeds``) of the study under every controller, as lanes of the
    batched kernel (:mod:`hybridauv.simulation.batched`: one call per controller and group
    of ``lanes_per_call`` runs); each lane's log becomes its row and sampled trajectories
    as soon as its call ends, so memory is bounded by one group's logs.

    Returns
    -------
    rows : list of dict
        One row per (run, controller), ordered by run then controller (see module doc).
    trajectories : dict of str to (len(rows), n_samples) numpy.ndarray
    """
    reused = reused or make_batch_objects(study)
    jobs = [(int(r), int(s)) for r, s in zip(runs, seeds)]
    n_c = len(study.controllers)
    done: dict[tuple[int, int], tuple[dict, dict]] = {}
    empty = {s: np.full(study.trajectory_times.shape[0], np.nan) for s in study.trajectory_signals}
    for first in range(0, len(jobs), lanes_per_call):
        group = jobs[first:first + lanes_per_call]
        draws = [_draw_run(study, run, seed) for run, seed in group]
        for c, (entry, stack) in enumerate(zip(study.controllers, reused.stacks)):
            lanes, where = [], []
            for k, draw in enumerate(draws):
                if isinstance(draw, list):  # the draw was refused: its rows are made
                    done[(first + k, c)] = (draw[c], empty)
                    continue
                try:
                    lanes.append(_prepare_lane(study, entry, stack, draw, reused))
                    where.append(k)
                except Exception as err:
                    done[(first + k, c)] = _run_row(study, entry, draw, None, RUN_ERROR,
                                                   f"{type(err).__name__}: {err}"[:500])

            def finish(j, log, diverged, entry=entry, c=c, where=where):
                k = where[j]
                status, message = (RUN_OK, None) if diverged is None else (RUN_DIVERGED, str(diverged)[:500])
                done[(first + k, c)] = _run_row(study, entry, draws[k], log, status, message)

            run_lanes(lanes, finish, lanes_per_call)
    keys = [(k, c) for k in range(len(jobs)) for c in range(n_c)]
    rows = [done[key][0] for key in keys]
    n_t = study.trajectory_times.shape[0]
    traj = {s: (np.stack([done[key][1][s] for key in keys]) if keys else np.zeros((0, n_t)))
            for s in study.trajectory_signals}
    return rows, traj


def simulate_run(study: MonteCarloStudy, run: int, run_seed: int, reused: BatchObjects | None = None):
    """Run ``run`` of the study under every controller (:func:`simulate_runs` of one run).

    Returns
    -------
    rows : list of dict
        One row per controller (see module doc).
    trajectories : dict of str to (n_controllers, n_samples) numpy.ndarray
    """
    return simulate_runs(study, [run], [run_seed], reused)


@dataclass(frozen=True)
class BatchResult:
    """The rows of a batch of runs (a pandas DataFrame) and their sampled trajectories."""

    runs: tuple[int, ...]
    table: object  # pandas.DataFrame, rows ordered by run then controller
    trajectories: dict  # signal -> (n_rows, n_samples)
    plant_steps: int


def run_batch(study: MonteCarloStudy, runs, seeds) -> BatchResult:
    """Run a batch (the body of one Dask task: its runs are lanes of the batched kernel,
    :func:`simulate_runs`); never raises for a failed run."""
    import pandas as pd

    rows, arrays = simulate_runs(study, runs, seeds)
    table = _typed(pd.DataFrame(rows))
    steps = int(table["plant_steps"].sum()) if len(table) else 0
    return BatchResult(tuple(int(r) for r in runs), table, arrays, steps)


# --------------------------------------------------------------------------- storage
STUDY_FILE = "study.json"
PARTS = "parts"
#: Files a study writes at the top of its folder (removed by ``overwrite``).
OUTPUT_FILES = ("runs.parquet", "runs.csv", "summary.csv", "summary.md", "envelope.csv", "metrics.png",
                "envelope.png", "metrics.svg", "envelope.svg")


class StudyStore:
    """The folder of a study: ``study.json``, ``parts/`` (one pair of files per batch) and outputs."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.parts = self.folder / PARTS

    def check(self, study: MonteCarloStudy, resume: bool, overwrite: bool) -> None:
        """Refuse a folder that holds another study (or any study, without resume/overwrite)."""
        if resume and overwrite:
            raise ConfigError("give --resume (continue the study in --out) or --overwrite (start again), not both")
        meta = self.folder / STUDY_FILE
        fp = study.fingerprint()
        if meta.exists() and not resume and not overwrite:
            raise ConfigError(f"{self.folder}: already holds a study ({STUDY_FILE}); use --resume to continue "
                              f"it, --overwrite to start again, or another --out")
        if resume and not meta.exists() and any(self.parts.glob("part-*")):
            raise ConfigError(f"{self.folder}: --resume: {PARTS}/ holds runs but there is no {STUDY_FILE} to check "
                              f"them against this study (scenario, controllers, --vary, --seed, --duration): they "
                              f"could be another study's; use --overwrite to start again, or another --out")
        if meta.exists() and resume:
            try:
                old = json.loads(meta.read_text())
            except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
                raise ConfigError(f"{meta}: damaged ({type(err).__name__}); the study cannot be resumed: use "
                                  f"--overwrite to start again, or another --out") from None
            old_fp = old.get("fingerprint", {})
            if old_fp != json.loads(json.dumps(fp)):
                diff = sorted(k for k in set(old_fp) | set(fp) if old_fp.get(k) != json.loads(json.dumps(fp.get(k))))
                raise ConfigError(f"{self.folder}: --resume: the folder holds a different study (differs in "
                                  f"{diff}); resume with the same scenario, controllers, --vary, --seed, "
                                  f"--duration, or use another --out")

    def prepare(self, study: MonteCarloStudy, resume: bool, overwrite: bool) -> None:
        """Create the folder, or check it holds the same study (resume), or clear it (overwrite)."""
        self.check(study, resume, overwrite)
        meta = self.folder / STUDY_FILE
        fp = study.fingerprint()
        if overwrite and self.folder.exists():
            if self.parts.exists():
                shutil.rmtree(self.parts)
            for name in OUTPUT_FILES + (STUDY_FILE,):
                p = self.folder / name
                if p.exists():
                    p.unlink()
        self.parts.mkdir(parents=True, exist_ok=True)
        text = json.dumps({"fingerprint": fp, "perturbations": study.perturbations.describe(),
                           "controllers": list(study.labels)}, indent=1, sort_keys=True)
        atomic_write(meta, lambda tmp: Path(tmp).write_text(text))

    def discard_damaged_parts(self) -> list[str]:
        """Remove parts whose rows or trajectories cannot be read (a truncated or corrupt file),
        with their pair, and trajectories without rows; their runs are then computed again.

        Returns one message per discarded part, naming the file and what was wrong.
        """
        import pyarrow.parquet as pq

        messages = []
        for p in sorted(self.parts.glob("part-*.parquet")):
            npz = p.with_name(p.name[:-len(".parquet")] + ".traj.npz")
            try:
                runs = pq.read_table(p).column("run").to_numpy()
                bad = None
            except Exception as err:  # pyarrow raises ArrowInvalid, OSError, KeyError...
                bad, runs = f"{p.name}: {type(err).__name__}", None
            if bad is None:
                try:
                    with np.load(npz) as data:
                        stored = {k: data[k] for k in data.files}  # reads (and checks) every array
                    if not np.array_equal(np.sort(stored["run"]), np.sort(runs)):
                        bad = f"{npz.name}: its runs differ from {p.name}"
                except Exception as err:  # BadZipFile, EOFError, ValueError, KeyError, missing file...
                    bad = f"{npz.name}: {type(err).__name__}"
            if bad is not None:
                p.unlink(missing_ok=True)
                npz.unlink(missing_ok=True)
                messages.append(f"damaged part {bad}; removed, its runs are computed again")
        for npz in sorted(self.parts.glob("part-*.traj.npz")):
            if not npz.with_name(npz.name[:-len(".traj.npz")] + ".parquet").exists():
                npz.unlink()
        return messages

    def completed_runs(self) -> set[int]:
        """Runs with a written part (a part counts once its row file exists)."""
        import pyarrow.parquet as pq

        done: set[int] = set()
        for p in sorted(self.parts.glob("part-*.parquet")):
            col = pq.read_table(p, columns=["run"]).column("run").to_numpy()
            done.update(int(r) for r in col)
        return done

    def write_batch(self, batch: BatchResult) -> Path:
        """Trajectories first, then the rows (whose file marks the batch as done); atomic."""
        first = min(batch.runs)
        stem = f"part-{first:09d}-{len(batch.runs):06d}"
        traj_path = self.parts / f"{stem}.traj.npz"
        arrays = {f"signal_{k}": v for k, v in batch.trajectories.items()}
        arrays["run"] = batch.table["run"].to_numpy(dtype=np.int64)
        arrays["controller"] = batch.table["controller"].to_numpy(dtype=str)

        def write_npz(tmp):
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)

        atomic_write(traj_path, write_npz)
        path = self.parts / f"{stem}.parquet"
        table = batch.table
        atomic_write(path, lambda tmp: table.to_parquet(tmp, index=False))
        return path

    def read_table(self, study: MonteCarloStudy, runs: int):
        """All rows of runs 0..runs-1, sorted by run then controller (the study's order)."""
        import pandas as pd

        frames = [pd.read_parquet(p) for p in sorted(self.parts.glob("part-*.parquet"))]
        if not frames:
            return pd.DataFrame(columns=list(KEY_COLUMNS))
        table = pd.concat([_typed(f) for f in frames], ignore_index=True)
        table = table[table["run"] < runs]
        order = {lab: i for i, lab in enumerate(study.labels)}
        table = table.assign(_c=table["controller"].map(order)).sort_values(["run", "_c"], kind="stable")
        table = table.drop_duplicates(["run", "controller"]).drop(columns="_c").reset_index(drop=True)
        return _order_columns(table)

    def read_trajectories(self, study: MonteCarloStudy, table) -> dict[str, np.ndarray]:
        """Trajectories aligned with ``table``'s rows: signal -> (n_rows, n_samples)."""
        n_t = study.trajectory_times.shape[0]
        out = {s: np.full((len(table), n_t), np.nan) for s in study.trajectory_signals}
        index = {(int(r), c): i for i, (r, c) in enumerate(zip(table["run"], table["controller"]))}
        for p in sorted(self.parts.glob("part-*.parquet")):
            npz = p.with_name(p.name[:-len(".parquet")] + ".traj.npz")
            if not npz.exists():
                continue
            with np.load(npz) as data:
                rows = [index.get((int(r), str(c))) for r, c in zip(data["run"], data["controller"])]
                for s in study.trajectory_signals:
                    key = f"signal_{s}"
                    if key not in data:
                        continue
                    arr = data[key]
                    for k, i in enumerate(rows):
                        if i is not None:
                            out[s][i] = arr[k]
        return out


def _typed(table):
    """Fixed dtypes for the key columns (a part of small seeds would otherwise be int64, one of
    large seeds uint64, and their concatenation float64)."""
    if len(table):
        table = table.astype({"run": np.int64, "run_seed": np.uint64, "plant_steps": np.int64,
                              "t_end": np.float64})
        table["message"] = table["message"].astype(object)
    return table


def _order_columns(table):
    first = [c for c in KEY_COLUMNS if c in table.columns]
    vary = sorted(c for c in table.columns if c.startswith("vary."))
    usage = [c for c in ("saturation_fraction", "effort_variation", "effort_mean_square") if c in table.columns]
    rest = [c for c in table.columns if c not in first and c not in vary and c not in usage]
    return table[first + vary + usage + rest]


def plan_batches(missing: list[int], batch_size: int) -> list[list[int]]:
    """Consecutive chunks of the missing runs."""
    return [missing[i:i + batch_size] for i in range(0, len(missing), batch_size)]


def default_batch_size(study: MonteCarloStudy, n_missing: int, n_workers: int,
                       seconds_per_plant_step: float = 2e-6, max_task_seconds: float = 10.0) -> int:
    """Enough tasks to keep every worker busy (>= 2 per worker: fewer, longer tasks cost the
    scheduler and the client less on a machine whose cores the workers fill), each at most
    ~10 s long."""
    per_run = max(study.plant_steps_per_run() * seconds_per_plant_step, 1e-6)
    cap = max(1, int(max_task_seconds / per_run))
    want = max(1, math.ceil(n_missing / (2 * max(1, n_workers))))
    return int(max(1, min(cap, want)))


@dataclass
class StudyRun:
    """What :func:`run_study` did: the table, the folder and the bookkeeping."""

    table: object
    folder: Path
    runs_done_before: int
    runs_run: int
    failed_batches: list = field(default_factory=list)  # (runs, error message)
    wall_time: float = 0.0
    plant_steps: int = 0


def run_study(study: MonteCarloStudy, runs: int, executor, out: str | Path, *, resume: bool = False,
              overwrite: bool = False, batch_size: int | None = None, progress: bool = True) -> StudyRun:
    """Run (or resume) ``runs`` runs of ``study`` on ``executor``, streaming batches to ``out``.

    ``executor`` is one of :mod:`hybridauv.studies.execution` (serial or Dask). A batch
    whose task fails (a lost worker, after Dask's retries) is reported in
    ``failed_batches`` and left for a later ``resume``; its runs are not in the table.
    """
    from tqdm import tqdm

    if runs < 1:
        raise ConfigError(f"--runs {runs}: must be >= 1")
    store = StudyStore(out)
    store.prepare(study, resume, overwrite)
    t0 = time.perf_counter()
    if resume:
        for message in store.discard_damaged_parts():
            sys.stderr.write(f"{out}: {message}\n")
    done = {r for r in store.completed_runs() if r < runs} if resume else set()
    missing = [r for r in range(runs) if r not in done]
    seeds = run_seeds(study.seed, runs)
    size = batch_size or default_batch_size(study, len(missing), executor.n_workers)
    batches = plan_batches(missing, size)
    failures = 0
    result = StudyRun(None, store.folder, len(done), 0)
    bar = tqdm(total=runs, initial=len(done), desc=f"montecarlo {study.scenario.name}", unit="run",
               disable=not progress, dynamic_ncols=True, file=None)
    try:
        jobs = [(b, [int(seeds[r]) for r in b]) for b in batches]
        for job, outcome in executor.map_unordered(run_batch, study, jobs):
            b = job[0]
            if isinstance(outcome, BaseException):
                result.failed_batches.append((list(b), f"{type(outcome).__name__}: {outcome}"))
                bar.write(f"batch of runs {b[0]}..{b[-1]} failed: {type(outcome).__name__}: {outcome} "
                          f"(left for --resume)")
                continue
            store.write_batch(outcome)
            bad = int((~outcome.table["status"].isin(COMPLETED)).sum())
            failures += bad
            result.runs_run += len(b)
            result.plant_steps += outcome.plant_steps
            bar.update(len(b))
            bar.set_postfix(failed=failures, refresh=False)
    finally:
        bar.close()
    result.table = store.read_table(study, runs)
    result.wall_time = time.perf_counter() - t0
    return result


def nominal_rows(study: MonteCarloStudy):
    """The unperturbed, noise-free run of every controller (``run`` = -1): reference lines."""
    import pandas as pd

    quiet = study.scenario.model_copy(update={"noise": type(study.scenario.noise)()})
    nominal = MonteCarloStudy(quiet, study.vehicle, study.controllers, PerturbationSet(()), study.seed,
                              study.duration, study.saturation_threshold, study.trajectory_signals,
                              study.trajectory_times, study.command_limits, study.lost_bounds)
    rows, traj = simulate_run(nominal, -1, 0)
    return pd.DataFrame(rows), traj


def cpu_count() -> int:
    """Cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1
