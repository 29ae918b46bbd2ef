"""Running a scenario: one closed-loop run per variant, on the same references and noise."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from ..actuators.models import command_limits
from ..control.config import ControllerBase
from ..control.laws import builtin_controllers, law_kinds, load_controller
from ..core.checks import whole_steps
from ..core.errors import ConfigError, RunInterrupted, SimulationDiverged
from ..simulation.closed_loop import check_run_memory, closed_loop_log_bytes, run_closed_loop
from ..simulation.log import SimulationLog
from ..simulation.plant import build_plant
from ..simulation.trim import trimmed_start
from ..core.state import N_MEAS, N_POSE_VELOCITY
from ..stack.stack import ControlStack, stack_layout_for
from ..vehicle.forms import load_vehicle
from ..vehicle.params import Vehicle
from .schema import Scenario, Variant

__all__ = ["RunResult", "resolve_controller", "variant_controller", "control_timing", "sensor_noise",
           "check_references_in_envelope", "prepare", "run_log_bytes", "run_variant", "run_variants", "start_state", "node_start",
           "dof_actuators", "run_scenario", "run_key", "RunMemo"]


@dataclass(frozen=True)
class RunResult:
    """One variant's run: its log (complete, or up to the divergence) and its status."""

    scenario: str
    label: str
    controller: str
    log: SimulationLog
    diverged: str | None = None  # the divergence message, None if the run completed
    #: reference DOF (speed / heading / depth) -> the actuators that serve it
    dof_actuators: dict | None = None
    #: actuator -> (command min, command max)
    command_limits: dict | None = None
    #: the controller configuration that ran (with the scenario's overrides)
    config: ControllerBase | None = None
    #: the interruption message if Ctrl-C stopped the run (its log is kept up to there)
    interrupted: str | None = None

    @property
    def stopped(self) -> str | None:
        """Why the run did not complete (divergence or interruption), None if it did."""
        return self.diverged or self.interrupted


def resolve_controller(name: str, vehicle: Vehicle) -> ControllerBase:
    """``msc`` + vehicle ``oid1`` -> the built-in ``msc_oid1``; a path or full name as given."""
    candidate = f"{name}_{vehicle.name}"
    if candidate in builtin_controllers():
        return load_controller(candidate, vehicle)
    if name in law_kinds():
        raise ConfigError(f"controller '{name}': no built-in {name} controller for vehicle '{vehicle.name}' "
                          f"(built-ins: {builtin_controllers()}); design one with `hybridauv design VEHICLE_FILE "
                          f"--out DIR` and give --controller DIR/{name}_{vehicle.name}.toml")
    return load_controller(name, vehicle)


def variant_controller(scenario: Scenario, variant: Variant, vehicle: Vehicle) -> ControllerBase:
    """The variant's controller with the scenario's overrides (control period, switching)."""
    cfg = resolve_controller(variant.controller, vehicle)
    updates = {}
    if variant.switching_mode is not None:
        switching = {"mode": variant.switching_mode}
        if variant.switching_speed is not None:
            switching["u_switch"] = variant.switching_speed
        updates["switching"] = cfg.switching.model_copy(update=switching)
    if scenario.scenario.control_period is not None:
        updates["controller"] = cfg.controller.model_copy(
            update={"control_period": scenario.scenario.control_period})
    if updates:
        source = cfg.source
        cfg = type(cfg).model_validate({**cfg.model_dump(), **{k: v.model_dump() for k, v in updates.items()}})
        cfg._source = source
    return cfg


def control_timing(scenario: Scenario, cfg: ControllerBase) -> tuple[float, int]:
    """(control period s, number of control steps) of a scenario under ``cfg``."""
    period = cfg.controller.control_period
    h = scenario.scenario.plant_step
    ratio = period / h
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        raise ConfigError(f"scenario '{scenario.name}': control period {period} s is not a multiple of "
                          f"plant_step {h} s")
    n_control = whole_steps(scenario.scenario.duration, period, f"scenario '{scenario.name}': duration",
                            f"controller.control_period of {cfg.source}")
    return period, n_control


def sensor_noise(scenario: Scenario, n_control: int) -> np.ndarray:
    """Seeded Gaussian measurement noise (n_control, 12); identical for every variant, so
    controllers are compared on the same draws."""
    std = scenario.noise.std_vector()
    if not np.any(std):
        return np.zeros((n_control, N_MEAS))
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(scenario.scenario.seed)))
    return rng.standard_normal((n_control, N_MEAS)) * std


def check_references_in_envelope(scenario: Scenario, vehicle: Vehicle) -> None:
    """The scenario's references stay inside the vehicle's plausibility envelope (depth,
    speed, heading bounds of :mod:`hybridauv.vehicle.envelope`), ConfigError otherwise."""
    from ..vehicle.envelope import PlausibilityEnvelope

    t = np.linspace(0.0, scenario.scenario.duration, 2001)
    problem = PlausibilityEnvelope.of(vehicle).reference_table_problem(t, scenario.reference_table(t))
    if problem:
        raise ConfigError(f"scenario '{scenario.name}': references {problem} (the vehicle file's [envelope])")


def prepare(scenario: Scenario, duration: float | None = None):
    """Validate everything a scenario needs before any run starts.

    Returns (vehicle, [(variant, controller config)], duration).
    """
    from ..simulation.faults import check_faults

    scenario = scenario.with_duration(duration)
    vehicle = load_vehicle(scenario.scenario.vehicle)
    check_faults(scenario.faults, vehicle, f"scenario '{scenario.name}': faults")
    check_references_in_envelope(scenario, vehicle)
    configs = []
    for v in scenario.variants:
        cfg = variant_controller(scenario, v, vehicle)
        period, n_control = control_timing(scenario, cfg)
        every = _log_every(scenario, cfg)
        spc = int(round(period / scenario.scenario.plant_step))
        if every != "control" and spc % every:
            h = scenario.scenario.plant_step
            allowed = ", ".join(f"{k * h:g}" for k in range(1, spc + 1) if spc % k == 0)
            raise ConfigError(f"scenario '{scenario.name}': scenario.sample_dt = {scenario.scenario.sample_dt:g} s "
                              f"must divide the control period {period:g} s of {v.label} (allowed: {allowed} s)")
        check_run_memory(f"scenario '{scenario.name}', {v.label}, {scenario.scenario.duration:g} s",
                         *_log_arrays(scenario, vehicle, v, cfg))
        configs.append((v, cfg))
    return vehicle, configs, scenario.scenario.duration


def _log_arrays(scenario: Scenario, vehicle: Vehicle, variant: Variant, cfg: ControllerBase) -> tuple:
    """The arguments of :func:`closed_loop_log_bytes` for one variant's run (after :func:`prepare`)."""
    _, n_control = control_timing(scenario, cfg)
    every = _log_every(scenario, cfg)
    spc = int(round(cfg.controller.control_period / scenario.scenario.plant_step))
    n_act = len(vehicle.actuators)
    return (n_control, spc, spc if every == "control" else every, N_POSE_VELOCITY + n_act,
            stack_layout_for(cfg, n_act, variant.fault_tolerant), bool(scenario.faults))


def run_log_bytes(scenario: Scenario, vehicle: Vehicle, variant: Variant, cfg: ControllerBase) -> int:
    """Bytes the in-process run of ``variant`` holds (its log and tables; :func:`closed_loop_log_bytes`)."""
    return closed_loop_log_bytes(*_log_arrays(scenario, vehicle, variant, cfg))


def _run_arguments(scenario: Scenario, vehicle: Vehicle, variant: Variant, cfg: ControllerBase,
                   duration: float, plant=None) -> tuple[tuple, dict]:
    """The (positional, keyword) arguments of :func:`run_closed_loop` (and of
    :func:`~hybridauv.simulation.closed_loop.prepare_run`) for one variant's run."""
    period, _ = control_timing(scenario, cfg)
    n_control = int(round(duration / period))
    t_control = np.arange(n_control) * period
    refs = scenario.reference_table(t_control)
    stack = ControlStack(vehicle, cfg, variant.fault_tolerant)
    stack_state, actuators0 = start_state(scenario, variant, stack, refs[0], plant)
    return (vehicle, cfg, refs, n_control * period), dict(
        h=scenario.scenario.plant_step, noise=sensor_noise(scenario, n_control),
        current_ned=scenario.current.values(t_control), eta0=scenario.initial.eta, nu0=scenario.initial.nu,
        actuators0=actuators0, log_every=_log_every(scenario, cfg), plant=plant, stack=stack,
        stack_state=stack_state, faults=scenario.faults, fault_seed=scenario.scenario.seed)


def _result(scenario: Scenario, vehicle: Vehicle, variant: Variant, cfg: ControllerBase, log: SimulationLog,
            diverged: str | None = None, interrupted: str | None = None) -> RunResult:
    log.meta.update({"scenario": scenario.name, "variant": variant.label})
    return RunResult(scenario.name, variant.label, cfg.kind, log, diverged,
                     dof_actuators(cfg), command_limits(vehicle), cfg, interrupted)


def run_variant(scenario: Scenario, vehicle: Vehicle, variant: Variant, cfg: ControllerBase,
                duration: float, plant=None, advanced=None) -> RunResult:
    """One closed-loop run; a divergence is returned as a result (with its partial log).
    ``advanced``: called with the simulated seconds each chunk of the run advanced."""
    args, kwargs = _run_arguments(scenario, vehicle, variant, cfg, duration, plant)
    return _run_prepared(scenario, vehicle, variant, cfg, args, kwargs, advanced)


def _run_prepared(scenario, vehicle, variant, cfg, args, kwargs, advanced=None) -> RunResult:
    try:
        log = run_closed_loop(*args, **kwargs, advanced=advanced)
        diverged = interrupted = None
    except SimulationDiverged as err:
        log, diverged, interrupted = err.log, str(err), None
    except RunInterrupted as err:
        log, diverged, interrupted = err.log, None, str(err)
    return _result(scenario, vehicle, variant, cfg, log, diverged, interrupted)


def run_key(args: tuple, kwargs: dict, fault_tolerant: bool) -> str:
    """A digest of everything that defines a run (:func:`_run_arguments`' output): the
    vehicle and the controller as they are (every field), the fault-tolerant stack or not,
    the reference table, duration, plant step, noise, current, initial state, start
    (stack and actuator states), log interval, faults and their seed. Two runs with the
    same key give the same log to the bit; the scenario's name, the variant's label and
    what only the claims or figures read are not in it. The plant is the vehicle's nominal
    one (the runner's contract), so it is covered by the vehicle."""
    vehicle, cfg, refs, duration = args
    digest = hashlib.sha256()

    def add(tag: str, value) -> None:
        digest.update(tag.encode() + b"=")
        if value is None:
            digest.update(b"none")
        elif hasattr(value, "model_dump_json"):
            digest.update(type(value).__name__.encode() + value.model_dump_json().encode())
        elif isinstance(value, (tuple, list)) and value and hasattr(value[0], "model_dump_json"):
            for item in value:
                add("item", item)
        else:
            arr = np.asarray(value)
            digest.update(str(arr.dtype).encode() + str(arr.shape).encode() + np.ascontiguousarray(arr).tobytes())
        digest.update(b";")

    add("vehicle", vehicle)
    add("controller", cfg)
    add("fault_tolerant", bool(fault_tolerant))
    add("references", refs)
    add("duration", float(duration))
    for name in ("h", "noise", "current_ned", "eta0", "nu0", "actuators0", "stack_state", "fault_seed"):
        add(name, kwargs[name])
    add("log_every", str(kwargs["log_every"]))
    add("faults", tuple(kwargs["faults"]))
    return digest.hexdigest()


class RunMemo:
    """The runs of one process, kept by :func:`run_key`: a run asked for again (another
    scenario with the same vehicle, controller, references and start, e.g. fig7's variants
    are fig1's switched ones; or a reading that leaves a run as it was) is not simulated
    again but given the kept log (its own copy, with its own scenario and label in the
    metadata). Its verdicts are therefore those of re-running it. Interrupted runs are
    not kept. ``reused`` counts the runs given from the memo."""

    def __init__(self) -> None:
        self._kept: dict[str, RunResult] = {}
        self.reused = 0

    def get(self, key: str, scenario, vehicle, variant, cfg) -> RunResult | None:
        kept = self._kept.get(key)
        if kept is None:
            return None
        self.reused += 1
        log = kept.log
        meta = {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in log.meta.items()}
        meta["controller_source"] = cfg.source  # what this run's own log would say (not in the key)
        copy = SimulationLog(log.t.copy(), {k: v.copy() for k, v in log.signals.items()}, dict(log.units), meta)
        return _result(scenario, vehicle, variant, cfg, copy, kept.diverged)

    def keep(self, key: str, result: RunResult) -> None:
        if not result.interrupted:
            self._kept.setdefault(key, result)


def run_variants(runs, memo: RunMemo | None = None) -> list[RunResult]:
    """Many variants' runs as the lanes of the batched kernel
    (:func:`~hybridauv.simulation.batched.run_lanes`): ``runs`` is a sequence of
    (scenario, vehicle, variant, config, duration, nominal plant or None), the arguments of
    :func:`run_variant`; the results are in the same order and equal to its, run by run
    (a lane is the scalar run). Lanes of one kind (law, form, timing, sizes:
    :func:`~hybridauv.simulation.batched.lane_kind`) share one kernel call whatever their
    scenario. Ctrl-C raises :class:`RunInterrupted` (no partial results)."""
    from ..simulation.batched import lane_kind, run_lanes
    from ..simulation.closed_loop import prepare_run

    runs = list(runs)
    results: list[RunResult | None] = [None] * len(runs)
    lanes, lane_runs, keys, first = [], [], [None] * len(runs), {}
    for i, (scenario, vehicle, variant, cfg, duration, plant) in enumerate(runs):
        args, kwargs = _run_arguments(scenario, vehicle, variant, cfg, duration, plant)
        if memo is not None:
            keys[i] = run_key(args, kwargs, variant.fault_tolerant)
            results[i] = memo.get(keys[i], scenario, vehicle, variant, cfg)
            if results[i] is not None or keys[i] in first:  # kept, or the same run earlier in this call
                continue
            first[keys[i]] = i
        lanes.append(prepare_run(*args, **kwargs))
        lane_runs.append(i)
    kinds: dict[tuple, int] = {}
    order = sorted(range(len(lanes)), key=lambda j: kinds.setdefault(lane_kind(lanes[j]), len(kinds)))

    def finish(j: int, log: SimulationLog, diverged: SimulationDiverged | None) -> None:
        i = lane_runs[order[j]]
        scenario, vehicle, variant, cfg, _, _ = runs[i]
        results[i] = _result(scenario, vehicle, variant, cfg, log, None if diverged is None else str(diverged))
        if memo is not None:
            memo.keep(keys[i], results[i])

    run_lanes([lanes[j] for j in order], finish)
    for i, result in enumerate(results):
        if result is None:  # the same run as an earlier one of this call
            scenario, vehicle, variant, cfg, _, _ = runs[i]
            results[i] = memo.get(keys[i], scenario, vehicle, variant, cfg)
    return results


def start_state(scenario: Scenario, variant: Variant, stack: ControlStack, reference0, plant=None,
                eta0=None, nu0=None):
    """(stack state, actuator states) at t = 0 for the variant's start mode: "trim" (the
    nominal model's steady trim of the initial condition) or "reset" (None, None: a reset
    stack, actuators at rest). ``eta0``/``nu0`` override the scenario's initial condition
    (a study's perturbed one); ``plant`` is the *nominal* plant."""
    mode = variant.start or scenario.initial.start
    if mode == "reset":
        return None, None
    eta = scenario.initial.eta if eta0 is None else eta0
    nu = scenario.initial.nu if nu0 is None else nu0
    return trimmed_start(stack, eta, nu, reference0, plant=plant)


def node_start(scenario: Scenario | None, vehicle: Vehicle, controller: str):
    """(controller config, stack, start) of the onboard node and the simulator node: with a
    scenario, its variant of ``controller`` and the start its in-process run has
    (:func:`start_state`: the nominal trim of the initial condition, or None for a reset
    start, actuators at rest); ``start`` is (stack state, actuator states). Without a
    scenario: the controller as given, a reset start (None)."""
    if scenario is None:
        cfg = resolve_controller(controller, vehicle)
        return cfg, ControlStack(vehicle, cfg), None
    variant = Variant(label="node", controller=controller)
    cfg = variant_controller(scenario, variant, vehicle)
    stack = ControlStack(vehicle, cfg)
    state, actuators = start_state(scenario, variant, stack, scenario.reference_table(np.array([0.0]))[0])
    return cfg, stack, None if state is None else (state, actuators)


def dof_actuators(cfg: ControllerBase) -> dict[str, tuple[str, ...]]:
    """Actuators whose commands are counted for each reference DOF.

    Depth is held by heave and pitch together. An actuator that serves speed and heading
    (a main propeller giving yaw by differential thrust) counts for speed only: its command
    is dominated by the surge demand, and counting it for heading makes a constant heading
    look as busy as a varying speed.
    """
    def group(name):
        g = getattr(cfg.allocation, name)
        return tuple(g.thrusters) + tuple(g.surfaces)

    speed = group("surge")
    depth = tuple(dict.fromkeys(group("heave") + group("pitch")))
    heading = tuple(a for a in group("yaw") if a not in speed)
    return {"speed": speed, "heading": heading, "depth": depth}


def _log_every(scenario: Scenario, cfg: ControllerBase) -> int | str:
    if scenario.scenario.sample_dt is None:
        return "control"
    every = scenario.scenario.sample_dt / scenario.scenario.plant_step
    if abs(every - round(every)) > 1e-6:
        raise ConfigError(f"scenario '{scenario.name}': sample_dt {scenario.scenario.sample_dt} s is not a "
                          f"multiple of plant_step {scenario.scenario.plant_step} s")
    return int(round(every))


def run_scenario(scenario: Scenario, duration: float | None = None,
                 labels: list[str] | None = None, progress=None, advanced=None,
                 memo: RunMemo | None = None, prepared: tuple | None = None) -> list[RunResult]:
    """Every variant of ``scenario`` (or those in ``labels``); validated before any run.

    ``progress(scenario name, variant label)`` is called after each variant, ``advanced(s)``
    with the simulated seconds each chunk of a run advanced. ``memo``: runs already run in
    this process are taken from it, and the new ones kept in it (:class:`RunMemo`).
    ``prepared``: what :func:`prepare` gave for ``scenario`` and ``duration`` already (the
    caller checked it before any run: ``reproduce`` checks every scenario before forking its
    workers), so it is not checked twice.

    Ctrl-C during a run ends the scenario there: the interrupted run is the last result
    (``interrupted`` set, its log up to the interruption); later variants are not run.
    """
    vehicle, configs, duration = prepare(scenario, duration) if prepared is None else prepared
    if labels:
        unknown = sorted(set(labels) - {v.label for v, _ in configs})
        if unknown:
            raise ConfigError(f"scenario '{scenario.name}': no variant {unknown}; "
                              f"variants: {[v.label for v, _ in configs]}")
        configs = [(v, c) for v, c in configs if v.label in labels]
    plant = build_plant(vehicle)
    results = []
    for v, cfg in configs:
        args, kwargs = _run_arguments(scenario, vehicle, v, cfg, duration, plant)
        key = run_key(args, kwargs, v.fault_tolerant) if memo is not None else None
        kept = memo.get(key, scenario, vehicle, v, cfg) if memo is not None else None
        results.append(kept or _run_prepared(scenario, vehicle, v, cfg, args, kwargs, advanced))
        if memo is not None and kept is None:
            memo.keep(key, results[-1])
        if results[-1].interrupted:
            break
        if progress is not None:
            progress(scenario.name, v.label)
    return results
