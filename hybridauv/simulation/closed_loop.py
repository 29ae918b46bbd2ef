"""Closed-loop runs: the plant at ``h`` (50 Hz default) and the control stack every period.

One kernel (:func:`_closed_loop_chunk`) does the run: at each control instant
t_k = k T it forms the measurement (plant [eta, nu] + the noise row k), runs one stack step
with the reference row k, holds the commands for T / h RK4 steps of the plant, and logs
into preallocated arrays. A non-finite state or one outside the vehicle envelope stops the
run with a status code and the plant-step index, and :func:`run_closed_loop` raises
:class:`~hybridauv.core.errors.SimulationDiverged` carrying the log truncated there.

Inputs are plain: a vehicle, a controller configuration, a reference table
(n_control, 3) of (u_d m/s, psi_d rad, z_d m), an optional noise table (n_control, 12)
added to the measured [eta, nu], and a current (3,) NED in m/s.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from ..core.state import ACTUATORS_START, DOF_LABELS, N_MEAS, N_REF, REFERENCE_NAMES, REFERENCE_UNITS
from ..stack.layout import StackLayout
from ..stack.stack import ControlStack, _stack_step_kernel
from ..core.checks import check_log_memory, positive_number, whole_steps
from ..core.errors import ConfigError, RunInterrupted, SimulationDiverged
from ..core.interrupts import CHUNK_PLANT_STEPS, sigint_flag
from .log import STATE_COLUMNS, STATE_UNITS, SimulationLog
from .faults import (
    ACT_HOLD_HERE,
    ACT_HOLD_VALUE,
    MEAS_DROPOUT,
    MEAS_FROZEN,
    FaultTables,
    fault_tables,
    no_faults,
)
from .plant import STATUS_MESSAGES, STATUS_OK, build_plant, _check_state, initial_state, _make_workspace, _rk4_step

__all__ = ["DEFAULT_PLANT_STEP", "closed_loop_log_bytes", "log_signal_count", "check_run_memory",
           "reference_table", "current_table", "run_closed_loop", "PreparedRun", "prepare_run", "run_outcome",
           "eq16_margin_of_log"]

#: Default plant step (s): 50 Hz.
DEFAULT_PLANT_STEP = 0.02


@njit(cache=True)
def _control_instant(ctrl, x, stack_state, k, t, noise, reference, faults, meas, held, cmd, info,
                     plant_cmd, efficiency, meas_log, commands_log, info_log, stack_log):
    """Control instant ``k`` (t s) of :func:`_closed_loop_chunk`: the measurement (plant
    [eta, nu] + noise, through the measurement faults), one stack step, the log rows, and
    what the plant's actuators receive (``plant_cmd``, through the actuator faults, with their
    force factors in ``efficiency``). ``meas``, ``held``, ``cmd``, ``info`` carry over.

    Its own kernel so that the chunk's plant loop keeps few live values: inlined there, the
    live set grows with the law's types and LLVM's spills around the RK4 call made the S-plane
    closed loop 30 % slower than the MSC's (``benchmarks/bench_closed_loop.py``).
    """
    for i in range(N_MEAS):
        mode = faults.meas_mode[k, i]
        if mode == MEAS_DROPOUT:
            meas[i] = np.nan
        elif mode != MEAS_FROZEN or k == 0:
            meas[i] = x[i] + noise[k, i] + faults.meas_offset[k, i]
    # The actuator feedback is the plant's actuator state (what an encoder / tachometer
    # reads): a stuck or dead actuator shows in it, a lost surface or a degraded one not.
    _stack_step_kernel(ctrl, stack_state, t, meas, reference, cmd, info, x[ACTUATORS_START:])
    meas_log[k, :] = meas
    commands_log[k, :] = cmd
    info_log[k, :] = info
    stack_log[k, :] = stack_state
    for j in range(cmd.shape[0]):
        mode = faults.act_mode[k, j]
        if mode == ACT_HOLD_HERE:
            if k == 0 or faults.act_mode[k - 1, j] != ACT_HOLD_HERE:
                held[j] = x[ACTUATORS_START + j]
            plant_cmd[j] = held[j]
        elif mode == ACT_HOLD_VALUE:
            plant_cmd[j] = faults.act_value[k, j]
        else:
            plant_cmd[j] = cmd[j]
        efficiency[j] = faults.act_efficiency[k, j]


@njit(cache=True)
def _closed_loop_chunk(plant, ctrl, x, stack_state, references, noise, current_ned, h,
                      steps_per_control, log_every, states_log, commands_log, info_log,
                      stack_log, k_start, k_end, row, faults, meas_log, meas, held):
    """Control steps ``k_start .. k_end - 1`` of the closed loop (module doc), logged into the
    preallocated arrays; ``x``, ``stack_state``, ``meas`` and ``held`` carry the run from one
    chunk to the next.

    Parameters
    ----------
    plant : PlantArrays (the true vehicle)
    ctrl : ControlArrays (the stack, built on the nominal vehicle)
    x : (n_x,) plant state at t = k_start T (modified: ends as the state at the chunk's end)
    stack_state : (n_s,) stack state (modified: ends as the state after the chunk)
    references : (n_control, 3) (u_d, psi_d, z_d) per control step
    noise : (n_control, 12) measurement noise per control step (added to [eta, nu])
    current_ned : (n_control, 3) m/s, NED, held over each control period
    h : float, plant step, s
    steps_per_control : int, plant steps per control period
    log_every : int, plant steps between state-log rows (divides steps_per_control)
    states_log : (n_control * steps_per_control // log_every + 1, n_x); row 0 = x0
    commands_log : (n_control, n_act); info_log : (n_control, n_info);
    stack_log : (n_control, n_s) stack state after each control step
    k_start, k_end : int, the control steps of this chunk
    row : int, the next state-log row to write
    faults : FaultTables (:mod:`hybridauv.simulation.faults`), per control step: what the
        plant's actuators do instead of their command, their force factors, and the
        measurement channels' faults (:func:`~hybridauv.simulation.faults.no_faults`: none)
    meas_log : (n_control, 12) the measurement the stack received at each control step
    meas : (12,) the last measurement delivered (a frozen channel repeats it; modified)
    held : (n_act,) positions of actuators stuck where they were (modified)

    Returns
    -------
    (status, bad_step, n_control_done, n_rows)
        status STATUS_OK or a plant divergence code; bad_step the plant-step index of the
        first bad state (-1 if none); the number of control steps and state rows written
        since the start of the run.
    """
    n_act = ctrl.settings.n_act
    ws = _make_workspace(x.shape[0])
    cmd = np.zeros(n_act)
    plant_cmd = np.zeros(n_act)
    info = np.empty(info_log.shape[1])
    step = k_start * steps_per_control
    period = steps_per_control * h
    for k in range(k_start, k_end):
        _control_instant(ctrl, x, stack_state, k, k * period, noise, references[k], faults, meas, held, cmd,
                         info, plant_cmd, ws.efficiency, meas_log, commands_log, info_log, stack_log)
        for _ in range(steps_per_control):
            _rk4_step(plant, x, plant_cmd, current_ned[k], h, ws, x)
            step += 1
            status = _check_state(plant, x)
            if status != STATUS_OK:
                return status, step, k + 1, row
            if step % log_every == 0:
                states_log[row, :] = x
                row += 1
    return STATUS_OK, -1, k_end, row


def _closed_loop_kernel(plant, ctrl, x0, stack_state, references, noise, current_ned, h,
                        steps_per_control, log_every, states_log, commands_log, info_log,
                        stack_log, faults, meas_log):
    """The whole closed loop as one :func:`_closed_loop_chunk` call (benchmarks of the kernel
    alone, where nothing needs to interrupt the run; :func:`run_closed_loop` runs chunks so
    that Ctrl-C acts between them).

    ``x0`` is not modified; ``states_log[0]`` is set to it. Returns as the chunk does.
    A plain Python door on purpose: a jitted caller passing the constants 0 and 1 as
    ``k_start`` and ``row`` would make Numba compile a literal-specialised second copy of the
    chunk that no run uses (and that LLVM lays out differently: it measured up to 15 %
    slower), so the benchmark would time other code than the runs execute.
    """
    x = np.array(x0, dtype=np.float64)
    states_log[0, :] = x
    return _closed_loop_chunk(plant, ctrl, x, stack_state, references, noise, current_ned, float(h),
                              int(steps_per_control), int(log_every), states_log, commands_log, info_log,
                              stack_log, 0, int(references.shape[0]), 1, faults, meas_log, np.zeros(N_MEAS),
                              np.zeros(ctrl.settings.n_act))


def closed_loop_log_bytes(n_control: int, steps_per_control: int, log_every: int, n_x: int,
                          layout: StackLayout, faults: bool = False) -> int:
    """Bytes a run needs: its input tables, the kernel's log arrays and the named log (float64).

    ``n_x``: the plant state's length; ``layout``: the stack's (:func:`hybridauv.stack.stack.stack_layout_for`);
    ``faults``: the run injects faults (their tables and the logged measurement count too).
    Inputs: references, noise and current, (N_REF + N_MEAS + 3) per control step, plus the
    fault tables (4 per actuator and 2 per channel). The named log (:func:`_make_log`) holds
    one (n_rows,) array per state column, actuator, command, reference and stack internal
    (and, with faults, per actuator efficiency, stuck flag and measured channel), built while
    the kernel's arrays still exist.
    """
    n_rows = n_control * steps_per_control // log_every + 1
    inputs = n_control * (N_REF + N_MEAS + 3 + ((4 * layout.n_act + 2 * N_MEAS) if faults else 0))
    kernel = n_rows * n_x + n_control * (layout.n_act + layout.info_size + layout.state_size + N_MEAS)
    signals = n_rows * log_signal_count(n_x, layout, faults)
    return 8 * (inputs + kernel + signals)


def log_signal_count(n_x: int, layout: StackLayout, faults: bool = False) -> int:
    """The named log's signals (:func:`_make_log`): the state columns, one command per actuator,
    the references, the stack's info, and with faults an efficiency and a stuck flag per
    actuator and the measurement the stack received per channel."""
    return n_x + layout.n_act + N_REF + layout.info_size + ((2 * layout.n_act + N_MEAS) if faults else 0)


def check_run_memory(what: str, n_control: int, steps_per_control: int, log_every: int, n_x: int,
                     layout: StackLayout, faults: bool = False) -> None:
    """Refuse (ConfigError) a run whose arrays exceed the log memory limit, before any is made."""
    check_log_memory(closed_loop_log_bytes(n_control, steps_per_control, log_every, n_x, layout, faults),
                     f"{what}: {n_control} control steps, a log row every {log_every} plant steps")


def reference_table(references, n_control: int) -> np.ndarray:
    """A (n_control, 3) float64 table from a (3,) constant or a (n, 3) table (n >= n_control)."""
    ref = np.asarray(references, dtype=np.float64)
    if ref.ndim == 1:
        if ref.shape != (3,):
            raise ConfigError(f"references: a constant reference needs 3 values (u_d, psi_d, z_d); got {ref.shape}")
        return np.tile(ref, (n_control, 1))
    if ref.ndim != 2 or ref.shape[1] != 3 or ref.shape[0] < n_control:
        raise ConfigError(f"references: need a table of shape (>= {n_control}, 3) = (u_d, psi_d, z_d) "
                          f"per control step; got {ref.shape}")
    return np.ascontiguousarray(ref[:n_control])


def current_table(current_ned, n_control: int) -> np.ndarray:
    """A (n_control, 3) current table from a (3,) constant or a (>= n_control, 3) table."""
    cur = np.asarray(current_ned, dtype=np.float64)
    if cur.shape == (3,):
        return np.tile(cur, (n_control, 1))
    if cur.ndim != 2 or cur.shape[1] != 3 or cur.shape[0] < n_control:
        raise ConfigError(f"current_ned: need 3 values (north, east, down m/s) or a table of shape "
                          f"(>= {n_control}, 3); got {cur.shape}")
    if not np.all(np.isfinite(cur)):
        raise ConfigError("current_ned: values must be finite")
    return np.ascontiguousarray(cur[:n_control])


def run_closed_loop(vehicle, controller_config, references, duration: float, *,
                    h: float = DEFAULT_PLANT_STEP, noise=None, current_ned=(0.0, 0.0, 0.0),
                    eta0=None, nu0=None, actuators0=None, nominal_vehicle=None,
                    log_every: int | str = "control", plant=None, stack: ControlStack | None = None,
                    stack_state=None, faults=(), fault_seed: int = 0,
                    fault_tolerant: bool = False, advanced=None) -> SimulationLog:
    """Simulate the vehicle under the control stack.

    Parameters
    ----------
    vehicle : Vehicle
        The true plant.
    controller_config : a law's Config (any ControllerBase)
        A validated controller (``load_controller("msc_oid1")``).
    references : (3,) or (n, 3) array_like
        (u_d m/s, psi_d rad, z_d m), constant or one row per control step (row k applies
        from t = k T; n >= duration / T).
    duration : float
        s; a whole number of control periods.
    h : float
        Plant step, s (the control period must be a multiple of it).
    noise : (n_control, 12) array_like, optional
        Measurement noise added to [eta, nu] at each control step (SI; zero if None).
    current_ned : (3,) or (n, 3) array_like
        Ocean current, m/s, NED: constant, or one row per control step (a slowly varying
        current, held over each control period).
    eta0, nu0, actuators0 : array_like, optional
        Initial pose (6,), velocity (6,) and actuator states (n_act,); zero if None.
    nominal_vehicle : Vehicle, optional
        The vehicle the stack believes in (default: ``vehicle``).
    log_every : int or "control" or "plant"
        Plant steps between logged states ("control": once per control period).
        Controller signals are logged per control step and held (zero-order) on the
        state rows.
    plant, stack : optional prebuilt :class:`PlantArrays` / :class:`ControlStack`.
    stack_state : optional initial stack state (default ``stack.reset()``).
    faults : sequence of faults or FaultTables, optional
        Injected faults (:mod:`hybridauv.simulation.faults`), on the plant (``vehicle``)
        and its measurement; ``fault_seed`` seeds their noise bursts.
    fault_tolerant : bool
        Build the stack fault-aware (detection on the actuator feedback, fault-tolerant
        distribution); ignored when ``stack`` is given.
    advanced : callable, optional
        Called after every chunk (~0.1 s of wall time) with the simulated seconds it advanced
        (a progress bar's update).

    Returns
    -------
    SimulationLog
        Columns: the 12 state columns, the actuator states (by name), ``cmd_<actuator>``,
        the references ``u_d, psi_d, z_d``, then the stack internals (``eps``,
        ``theta_d``, ``demand_Z``, ``residual_N``, ``s_M``, ``h_Z``, ``memory_X``, ...).
        With faults, ``efficiency_<actuator>`` (force factor), ``stuck_<actuator>`` (1 while
        the actuator does not follow its command: stuck, or a dead drive) and the measurement
        the stack received, ``meas_<x..r>``, per control step.
        ``log.meta`` holds the final stack state and the run's settings.

    Raises
    ------
    SimulationDiverged
        With the log truncated at the last good sample.
    RunInterrupted
        SIGINT arrived (checked between chunks of ~0.1 s): with the log up to there.
    ConfigError
        A duration that is not a whole number (>= 1) of control periods, a control period
        that is not a whole number of plant steps, or a log larger than
        :data:`hybridauv.core.checks.LOG_MEMORY_LIMIT` (refused before allocating it).
    """
    run = prepare_run(vehicle, controller_config, references, duration, h=h, noise=noise,
                      current_ned=current_ned, eta0=eta0, nu0=nu0, actuators0=actuators0,
                      nominal_vehicle=nominal_vehicle, log_every=log_every, plant=plant, stack=stack,
                      stack_state=stack_state, faults=faults, fault_seed=fault_seed,
                      fault_tolerant=fault_tolerant)
    stack, n_control, spc = run.stack, run.n_control, run.steps_per_control
    x, state = run.x0.copy(), run.stack_state.copy()
    states_log = np.zeros((run.n_rows, x.shape[0]))
    commands_log = np.zeros((n_control, run.plant.n_act))
    info_log = np.zeros((n_control, stack.info_size))
    stack_log = np.zeros((n_control, stack.state_size))
    meas_log = np.zeros((n_control, N_MEAS))
    meas_carry, held = np.zeros(N_MEAS), np.zeros(run.plant.n_act)
    states_log[0, :] = x
    chunk = max(1, CHUNK_PLANT_STEPS // spc)
    status, bad_step, n_done, rows = STATUS_OK, -1, 0, 1
    before = 0
    with sigint_flag() as interrupted:
        while n_done < n_control and status == STATUS_OK and not interrupted:
            status, bad_step, n_done, rows = _closed_loop_chunk(
                run.plant, stack.arrays, x, state, run.references, run.noise, run.current, run.h, spc,
                run.log_every, states_log, commands_log, info_log, stack_log, n_done,
                min(n_control, n_done + chunk), rows, run.faults, meas_log, meas_carry, held)
            if advanced is not None:
                advanced((n_done - before) * run.period)
                before = n_done
    log, diverged = run_outcome(run, status, bad_step, n_done, rows, states_log, commands_log, info_log,
                                stack_log, meas_log, state)
    del states_log, commands_log, info_log, stack_log
    if interrupted and status == STATUS_OK and n_done < n_control:
        t_stop = n_done * run.period
        raise RunInterrupted(f"{vehicle.name} under {stack.config.kind}: run interrupted at t = {t_stop:.2f} s "
                             f"of {n_control * run.period:g} s", t_stop, log)
    interrupted.pass_on()  # the run finished in its last chunk: the caller still stops
    if diverged is not None:
        raise diverged
    return log


class PreparedRun(NamedTuple):
    """A closed-loop run's inputs, checked and kernel-ready (:func:`prepare_run`)."""

    vehicle: object  # the true plant's Vehicle
    plant: object  # its PlantArrays
    stack: ControlStack
    h: float  # plant step, s
    steps_per_control: int
    log_every: int  # plant steps between state-log rows
    n_control: int
    references: np.ndarray  # (n_control, N_REF)
    noise: np.ndarray  # (n_control, N_MEAS)
    current: np.ndarray  # (n_control, 3) m/s NED
    x0: np.ndarray  # (n_x,) initial plant state
    stack_state: np.ndarray  # (state_size,) initial stack state
    faults: FaultTables
    logs_faults: bool  # the log carries the fault signals (the run was given faults)

    @property
    def period(self) -> float:
        """Control period, s."""
        return self.stack.period

    @property
    def n_rows(self) -> int:
        """State-log rows of the whole run (row 0 = x0)."""
        return self.n_control * self.steps_per_control // self.log_every + 1


def prepare_run(vehicle, controller_config, references, duration: float, *,
                h: float = DEFAULT_PLANT_STEP, noise=None, current_ned=(0.0, 0.0, 0.0),
                eta0=None, nu0=None, actuators0=None, nominal_vehicle=None,
                log_every: int | str = "control", plant=None, stack: ControlStack | None = None,
                stack_state=None, faults=(), fault_seed: int = 0,
                fault_tolerant: bool = False) -> PreparedRun:
    """Check and tabulate the inputs of a run (the parameters of :func:`run_closed_loop`),
    refusing (ConfigError) what it refuses, before anything is allocated for the logs."""
    plant = plant or build_plant(vehicle)
    stack = stack or ControlStack(nominal_vehicle or vehicle, controller_config, fault_tolerant)
    if stack.n_act != plant.n_act:
        raise ConfigError(f"nominal vehicle has {stack.n_act} actuators, plant has {plant.n_act}")
    period = stack.period
    h = positive_number(h, "plant step h")
    spc = whole_steps(period, h, f"controller.control_period of {stack.config.source}",
                      "plant step")
    if log_every == "control":
        every = spc
    elif log_every == "plant":
        every = 1
    else:
        every = int(log_every)
    if every < 1 or spc % every != 0:
        raise ConfigError(f"log_every ({log_every}) must divide the {spc} plant steps of a control period")
    n_control = whole_steps(duration, period, "duration",
                            f"controller.control_period of {stack.config.source}")
    check_run_memory(f"{vehicle.name} under {stack.config.kind}, {n_control * period:g} s", n_control, spc, every,
                     ACTUATORS_START + plant.n_act, stack.layout, bool(faults))
    refs = reference_table(references, n_control)
    if noise is None:
        noise_tab = np.zeros((n_control, N_MEAS))
    else:
        noise_tab = np.asarray(noise, dtype=np.float64)
        if noise_tab.ndim != 2 or noise_tab.shape[1] != N_MEAS or noise_tab.shape[0] < n_control:
            raise ConfigError(f"noise: need shape (>= {n_control}, {N_MEAS}); got {noise_tab.shape}")
        noise_tab = np.ascontiguousarray(noise_tab[:n_control])
    x = initial_state(plant, eta=eta0, nu=nu0, actuators=actuators0)
    state = stack.reset() if stack_state is None else np.array(stack_state, dtype=np.float64)
    current_tab = current_table(current_ned, n_control)
    if isinstance(faults, FaultTables):
        fault_tab = faults
        if fault_tab.act_mode.shape[0] < n_control or fault_tab.act_mode.shape[1] != plant.n_act:
            raise ConfigError(f"faults: tables of shape {fault_tab.act_mode.shape}, need (>= {n_control}, "
                              f"{plant.n_act})")
        fault_tab = FaultTables(*(np.ascontiguousarray(a[:n_control]) for a in fault_tab))
    elif faults:
        fault_tab = fault_tables(faults, vehicle, n_control, period, fault_seed)
    else:
        fault_tab = no_faults(n_control, plant.n_act)
    return PreparedRun(vehicle, plant, stack, float(h), spc, every, n_control, refs, noise_tab, current_tab, x,
                       state, fault_tab, isinstance(faults, FaultTables) or bool(faults))


def run_outcome(run: PreparedRun, status: int, bad_step: int, n_done: int, rows: int, states_log, commands_log,
                info_log, stack_log, meas_log, final_state) -> tuple[SimulationLog, SimulationDiverged | None]:
    """The named log of a run's kernel arrays, truncated where the kernel stopped, and the
    :class:`SimulationDiverged` to raise if it stopped on a bad state (None otherwise)."""
    stack = run.stack
    log = _make_log(run.vehicle, stack, states_log[:rows], commands_log[:n_done], info_log[:n_done],
                    run.references[:n_done], run.h * run.log_every, run.period, final_state, stack_log[:n_done],
                    run.faults if run.logs_faults else None, meas_log[:n_done])
    if status == STATUS_OK:
        return log, None
    t_bad = bad_step * run.h
    return log, SimulationDiverged(
        f"{run.vehicle.name} under {stack.config.kind}: run stopped at t = {t_bad:.2f} s "
        f"(plant step {bad_step}): {STATUS_MESSAGES[status]}", t_bad, None, log)


def _make_log(vehicle, stack, states, commands, info, refs, sample_dt, period, final_state,
              stack_log, fault_tab=None, meas_log=None) -> SimulationLog:
    rows = states.shape[0]
    t = np.arange(rows) * sample_dt
    if commands.shape[0] == 0:
        idx = np.zeros(rows, dtype=np.int64)
    else:
        idx = np.minimum((np.floor(t / period + 1e-9)).astype(np.int64), commands.shape[0] - 1)
    signals, units = {}, {}
    for i, (c, u) in enumerate(zip(STATE_COLUMNS, STATE_UNITS)):
        signals[c], units[c] = states[:, i].copy(), u
    names = stack.actuator_names
    for j, (a, u) in enumerate(zip(names, stack.command_units)):
        signals[a], units[a] = states[:, ACTUATORS_START + j].copy(), u
    for j, (a, u) in enumerate(zip(names, stack.command_units)):
        signals[f"cmd_{a}"] = commands[idx, j] if commands.shape[0] else np.zeros(rows)
        units[f"cmd_{a}"] = u
    for i, (c, u) in enumerate(zip(REFERENCE_NAMES, REFERENCE_UNITS)):
        signals[c] = refs[idx, i] if refs.shape[0] else np.zeros(rows)
        units[c] = u
    for i, (c, u) in enumerate(zip(stack.info_names, stack.info_units)):
        signals[c] = info[idx, i] if info.shape[0] else np.zeros(rows)
        units[c] = u
    if fault_tab is not None:
        n = max(commands.shape[0], 1)
        for j, a in enumerate(names):
            signals[f"efficiency_{a}"] = fault_tab.act_efficiency[:n][idx, j].copy()
            units[f"efficiency_{a}"] = "1"
            signals[f"stuck_{a}"] = (fault_tab.act_mode[:n][idx, j] != 0).astype(np.float64)
            units[f"stuck_{a}"] = "1"
        for i, (c, u) in enumerate(zip(STATE_COLUMNS, STATE_UNITS)):
            signals[f"meas_{c}"] = meas_log[idx, i] if meas_log.shape[0] else np.zeros(rows)
            units[f"meas_{c}"] = u
    meta = {"vehicle": vehicle.name, "controller": stack.config.kind,
            "controller_source": stack.config.source, "control_period": period,
            "sample_dt": sample_dt, "final_stack_state": final_state.copy(),
            "stack_states": stack_log}
    return SimulationLog(t, signals, units, meta)


def eq16_margin_of_log(log: SimulationLog, vehicle, msc_config) -> dict:
    """Eq. 16 margin along a closed-loop log (see :func:`hybridauv.control.margin.eq16_margin`).

    ``vehicle`` is the true vehicle of the run; ``msc_config`` the MSC configuration it ran.
    Returns the margin arrays plus ``t``.
    """
    from ..control.margin import eq16_margin

    eta = np.column_stack([log[c] for c in STATE_COLUMNS[:6]])
    nu = np.column_stack([log[c] for c in STATE_COLUMNS[6:]])
    errors = np.column_stack([log[f"e_{d}"] for d in DOF_LABELS])
    out = eq16_margin(vehicle, msc_config, log.t, eta, nu, errors)
    out["t"] = log.t.copy()
    return out
