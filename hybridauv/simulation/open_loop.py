"""Open-loop runs: constant actuator commands, fixed-step RK4, preallocated log."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..core.checks import check_log_memory, positive_number, whole_steps
from ..core.errors import RunInterrupted, SimulationDiverged
from ..core.interrupts import CHUNK_PLANT_STEPS, sigint_flag
from ..vehicle.params import Vehicle
from ..core.state import ACTUATORS_START, N_POSE_VELOCITY
from .log import STATE_COLUMNS, STATE_UNITS, SimulationLog
from .plant import (
    STATUS_MESSAGES,
    STATUS_OK,
    PlantArrays,
    build_plant,
    _check_state,
    initial_state,
    _make_workspace,
    _rk4_step,
)

__all__ = ["DEFAULT_PLANT_STEP", "run_chunked", "run_open_loop", "prepare_open_loop", "finish_open_loop"]

#: Default plant step (s): 50 Hz.
DEFAULT_PLANT_STEP = 0.02


@njit(cache=True)
def _simulate_constant_input(plant, x0, cmd, current_ned, h, n_steps, sample_every, out):
    """Integrate ``n_steps`` RK4 steps with ``cmd`` held; log every ``sample_every`` steps.

    ``out`` (n_samples, n_state) is preallocated; row 0 is x0. Returns (status, rows written).
    """
    x = x0.copy()
    out[0, :] = x
    status, _, row = _constant_input_chunk(plant, x, cmd, current_ned, h, 1, n_steps + 1, sample_every, out, 1)
    return status, row


@njit(cache=True)
def _constant_input_chunk(plant, x, cmd, current_ned, h, k_start, k_end, sample_every, out, row):
    """Plant steps ``k_start .. k_end - 1`` (1-based) of :func:`_simulate_constant_input`;
    ``x`` carries the state between chunks. Returns (status, steps done, rows written)."""
    ws = _make_workspace(x.shape[0])
    for k in range(k_start, k_end):
        _rk4_step(plant, x, cmd, current_ned, h, ws, x)
        status = _check_state(plant, x)
        if status != STATUS_OK:
            return status, k, row
        if k % sample_every == 0:
            out[row, :] = x
            row += 1
    return STATUS_OK, k_end - 1, row


def run_chunked(chunk_kernel, x0, n_steps: int, out, *args):
    """Run ``chunk_kernel(x, k_start, k_end, out, row, *args)`` over plant steps 1..n_steps
    in chunks, stopping between chunks on Ctrl-C (:mod:`hybridauv.core.interrupts`).

    Returns (status, rows written, interrupted).
    """
    x = x0.copy()
    out[0, :] = x
    status, done, row = STATUS_OK, 0, 1
    with sigint_flag() as interrupted:
        while done < n_steps and status == STATUS_OK and not interrupted:
            status, done, row = chunk_kernel(x, done + 1, min(n_steps, done + CHUNK_PLANT_STEPS) + 1, out, row, *args)
    return status, row, bool(interrupted) and status == STATUS_OK and done < n_steps


def _steps(duration: float, h: float, sample_dt: float, n_x: int = 0) -> tuple[int, int]:
    h = positive_number(h, "plant step")
    n_steps = whole_steps(duration, h, "duration", "plant step")
    every = whole_steps(sample_dt, h, "sample interval", "plant step")
    check_log_memory(8.0 * (n_steps // every + 1) * n_x * 2, f"{duration:g} s logged every {sample_dt:g} s")
    return n_steps, every


def run_open_loop(
    vehicle: Vehicle,
    commands: dict[str, float],
    duration: float,
    speed: float = 0.0,
    h: float = DEFAULT_PLANT_STEP,
    sample_dt: float = 0.1,
    current_ned=(0.0, 0.0, 0.0),
    eta0=None,
    plant: PlantArrays | None = None,
) -> SimulationLog:
    """Constant actuator commands from t = 0 (actuators start at their set values).

    Parameters
    ----------
    vehicle : Vehicle
    commands : actuator name -> command (rpm, N or rad); unnamed actuators stay at 0
    duration : s
    speed : initial surge speed u (m/s), all else zero
    h : plant step, s
    sample_dt : log interval, s (a multiple of h)
    current_ned : (3,) ocean current, m/s, NED
    """
    plant = plant or build_plant(vehicle)
    cmd, x0, out, n_steps, every = prepare_open_loop(vehicle, plant, commands, duration, speed, h, sample_dt, eta0)
    current = np.asarray(current_ned, dtype=float)

    def chunk(x, k0, k1, out, row):
        return _constant_input_chunk(plant, x, cmd, current, h, k0, k1, every, out, row)

    status, rows, interrupted = run_chunked(chunk, x0, n_steps, out)
    return finish_open_loop(vehicle, out, rows, sample_dt, status, "run", interrupted)


def prepare_open_loop(vehicle: Vehicle, plant: PlantArrays, commands: dict[str, float], duration: float,
                      speed: float, h: float, sample_dt: float, eta0=None):
    """Clamped command vector, initial state (actuators at their set values), log buffer.

    Returns (cmd, x0, out, n_steps, sample_every).
    """
    cmd = np.zeros(plant.n_act)
    for name, value in commands.items():
        cmd[vehicle.actuator_index(name)] = value
    cmd = np.clip(cmd, plant.act.cmd_min, plant.act.cmd_max)
    n_steps, every = _steps(duration, h, sample_dt, ACTUATORS_START + plant.n_act)
    x0 = initial_state(plant, eta=eta0, nu=[speed, 0.0, 0.0, 0.0, 0.0, 0.0], actuators=cmd)
    out = np.empty((n_steps // every + 1, x0.shape[0]))
    return cmd, x0, out, n_steps, every


def finish_open_loop(vehicle: Vehicle, out: np.ndarray, rows: int, sample_dt: float, status: int,
                     what: str, interrupted: bool = False) -> SimulationLog:
    """The log of ``rows`` samples; a diverged run raises with the time, the state and the log;
    an interrupted one raises :class:`RunInterrupted` with the log so far."""
    log = _make_log(vehicle, out, rows, sample_dt)
    if interrupted:
        raise RunInterrupted(f"{vehicle.name}: {what} interrupted at t = {log.t[-1]:.2f} s", float(log.t[-1]), log)
    if status != STATUS_OK:
        t_bad = rows * sample_dt
        raise SimulationDiverged(
            f"{vehicle.name}: {what} stopped near t = {t_bad:.2f} s: {STATUS_MESSAGES[status]} "
            f"(last logged state at t = {log.t[-1]:.2f} s: "
            + ", ".join(f"{c}={v:.4g}" for c, v in zip(STATE_COLUMNS, out[rows - 1, :N_POSE_VELOCITY])) + ")",
            t_bad, out[rows - 1].copy(), log)
    return log

def _make_log(vehicle: Vehicle, out: np.ndarray, rows: int, sample_dt: float) -> SimulationLog:
    t = np.arange(rows) * sample_dt
    signals = {c: out[:rows, i].copy() for i, c in enumerate(STATE_COLUMNS)}
    units = dict(zip(STATE_COLUMNS, STATE_UNITS))
    from ..actuators.models import build_actuators, command_units  # local: only for the units

    for j, (a, unit) in enumerate(zip(vehicle.actuators, command_units(build_actuators(vehicle)))):
        signals[a.name] = out[:rows, ACTUATORS_START + j].copy()
        units[a.name] = unit
    return SimulationLog(t, signals, units, {"vehicle": vehicle.name})
