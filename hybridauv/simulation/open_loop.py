"""Open-loop runs: constant actuator commands, fixed-step RK4, preallocated log."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..core.errors import ConfigError, SimulationDiverged
from ..vehicle.params import Vehicle
from ..core.state import ACTUATORS_START, N_POSE_VELOCITY
from .log import STATE_COLUMNS, STATE_UNITS, SimulationLog
from .plant import (
    STATUS_MESSAGES,
    STATUS_OK,
    PlantArrays,
    build_plant,
    check_state,
    initial_state,
    make_workspace,
    rk4_step,
)

#: Default plant step (s): 50 Hz.
DEFAULT_PLANT_STEP = 0.02


@njit(cache=True)
def simulate_constant_input(plant, x0, cmd, current_ned, h, n_steps, sample_every, out):
    """Integrate ``n_steps`` RK4 steps with ``cmd`` held; log every ``sample_every`` steps.

    ``out`` (n_samples, n_state) is preallocated; row 0 is x0. Returns (status, rows written).
    """
    ws = make_workspace(x0.shape[0])
    x = x0.copy()
    out[0, :] = x
    row = 1
    for k in range(1, n_steps + 1):
        rk4_step(plant, x, cmd, current_ned, h, ws, x)
        status = check_state(plant, x)
        if status != STATUS_OK:
            return status, row
        if k % sample_every == 0:
            out[row, :] = x
            row += 1
    return STATUS_OK, row


def _steps(duration: float, h: float, sample_dt: float) -> tuple[int, int]:
    if h <= 0 or duration <= 0:
        raise ConfigError(f"duration ({duration}) and plant step ({h}) must be > 0")
    n_steps = int(round(duration / h))
    every = int(round(sample_dt / h))
    if every < 1 or abs(every * h - sample_dt) > 1e-9 * max(1.0, sample_dt):
        raise ConfigError(f"sample interval {sample_dt} s must be a multiple of the plant step {h} s")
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
    status, rows = simulate_constant_input(plant, x0, cmd, np.asarray(current_ned, dtype=float),
                                           h, n_steps, every, out)
    return finish_open_loop(vehicle, out, rows, sample_dt, status, "run")


def prepare_open_loop(vehicle: Vehicle, plant: PlantArrays, commands: dict[str, float], duration: float,
                      speed: float, h: float, sample_dt: float, eta0=None):
    """Clamped command vector, initial state (actuators at their set values), log buffer.

    Returns (cmd, x0, out, n_steps, sample_every).
    """
    cmd = np.zeros(plant.n_act)
    for name, value in commands.items():
        cmd[vehicle.actuator_index(name)] = value
    cmd = np.clip(cmd, plant.act.cmd_min, plant.act.cmd_max)
    n_steps, every = _steps(duration, h, sample_dt)
    x0 = initial_state(plant, eta=eta0, nu=[speed, 0.0, 0.0, 0.0, 0.0, 0.0], actuators=cmd)
    out = np.empty((n_steps // every + 1, x0.shape[0]))
    return cmd, x0, out, n_steps, every


def finish_open_loop(vehicle: Vehicle, out: np.ndarray, rows: int, sample_dt: float, status: int,
                     what: str) -> SimulationLog:
    """The log of ``rows`` samples; a diverged run raises with the time, the state and the log."""
    log = _make_log(vehicle, out, rows, sample_dt)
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
    unit_of = {0: "rpm", 1: "N", 2: "rad"}
    from ..actuators.models import build_actuators  # local: only for kinds

    kinds = build_actuators(vehicle).kind
    for j, a in enumerate(vehicle.actuators):
        signals[a.name] = out[:rows, ACTUATORS_START + j].copy()
        units[a.name] = unit_of[int(kinds[j])]
    return SimulationLog(t, signals, units, {"vehicle": vehicle.name})
