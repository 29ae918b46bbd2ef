"""Closed-loop runs: the plant at ``h`` (50 Hz default) and the control stack every period.

One kernel (:func:`closed_loop_kernel`) does the whole run: at each control instant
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

import numpy as np
from numba import njit

from ..stack.stack import (
    DOF_LABELS,
    ControlStack,
    stack_step_kernel,
)
from ..core.errors import ConfigError, SimulationDiverged
from .log import STATE_COLUMNS, STATE_UNITS, SimulationLog
from .plant import STATUS_MESSAGES, STATUS_OK, build_plant, check_state, initial_state, make_workspace, rk4_step

#: Default plant step (s): 50 Hz.
DEFAULT_PLANT_STEP = 0.02


@njit(cache=True)
def closed_loop_kernel(plant, ctrl, x0, stack_state, references, noise, current_ned, h,
                       steps_per_control, log_every, states_log, commands_log, info_log,
                       stack_log):
    """Run the closed loop (module doc) and log into the preallocated arrays.

    Parameters
    ----------
    plant : PlantArrays (the true vehicle)
    ctrl : ControlArrays (the stack, built on the nominal vehicle)
    x0 : (n_x,) initial plant state
    stack_state : (n_s,) initial stack state (modified: ends as the final state)
    references : (n_control, 3) (u_d, psi_d, z_d) per control step
    noise : (n_control, 12) measurement noise per control step (added to [eta, nu])
    current_ned : (n_control, 3) m/s, NED, held over each control period
    h : float, plant step, s
    steps_per_control : int, plant steps per control period
    log_every : int, plant steps between state-log rows (divides steps_per_control)
    states_log : (n_control * steps_per_control // log_every + 1, n_x); row 0 = x0
    commands_log : (n_control, n_act); info_log : (n_control, n_info);
    stack_log : (n_control, n_s) stack state after each control step

    Returns
    -------
    (status, bad_step, n_control_done, n_rows)
        status STATUS_OK or a plant divergence code; bad_step the plant-step index of the
        first bad state (-1 if none); the number of control steps and state rows written.
    """
    n_control = references.shape[0]
    ws = make_workspace(x0.shape[0])
    x = x0.copy()
    meas = np.empty(12)
    cmd = np.zeros(ctrl.n_act)
    info = np.empty(info_log.shape[1])
    states_log[0, :] = x
    row = 1
    step = 0
    period = steps_per_control * h
    for k in range(n_control):
        for i in range(12):
            meas[i] = x[i] + noise[k, i]
        stack_step_kernel(ctrl, stack_state, k * period, meas, references[k], cmd, info)
        commands_log[k, :] = cmd
        info_log[k, :] = info
        stack_log[k, :] = stack_state
        for _ in range(steps_per_control):
            rk4_step(plant, x, cmd, current_ned[k], h, ws, x)
            step += 1
            status = check_state(plant, x)
            if status != STATUS_OK:
                return status, step, k + 1, row
            if step % log_every == 0:
                states_log[row, :] = x
                row += 1
    return STATUS_OK, -1, n_control, row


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
                    stack_state=None) -> SimulationLog:
    """Simulate the vehicle under the control stack.

    Parameters
    ----------
    vehicle : Vehicle
        The true plant.
    controller_config : ControllerConfig
        A validated controller (``load_controller("msc_oid1")``).
    references : (3,) or (n, 3) array_like
        (u_d m/s, psi_d rad, z_d m), constant or one row per control step (row k applies
        from t = k T; n >= duration / T).
    duration : float
        s; rounded to a whole number of control periods.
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

    Returns
    -------
    SimulationLog
        Columns: the 12 state columns, the actuator states (by name), ``cmd_<actuator>``,
        the references ``u_d, psi_d, z_d``, then the stack internals (``eps``,
        ``theta_d``, ``demand_Z``, ``residual_N``, ``s_M``, ``h_Z``, ``memory_X``, ...).
        ``log.meta`` holds the final stack state and the run's settings.

    Raises
    ------
    SimulationDiverged
        With the log truncated at the last good sample.
    """
    plant = plant or build_plant(vehicle)
    stack = stack or ControlStack(nominal_vehicle or vehicle, controller_config)
    if stack.n_act != plant.n_act:
        raise ConfigError(f"nominal vehicle has {stack.n_act} actuators, plant has {plant.n_act}")
    period = stack.period
    if h <= 0 or duration <= 0:
        raise ConfigError(f"duration ({duration}) and plant step h ({h}) must be > 0")
    spc = int(round(period / h))
    if spc < 1 or abs(spc * h - period) > 1e-9 * period:
        raise ConfigError(f"control period {period} s must be a multiple of the plant step {h} s")
    if log_every == "control":
        every = spc
    elif log_every == "plant":
        every = 1
    else:
        every = int(log_every)
    if every < 1 or spc % every != 0:
        raise ConfigError(f"log_every ({log_every}) must divide the {spc} plant steps of a control period")
    n_control = int(round(duration / period))
    if n_control < 1:
        raise ConfigError(f"duration {duration} s is shorter than one control period ({period} s)")
    refs = reference_table(references, n_control)
    if noise is None:
        noise_tab = np.zeros((n_control, 12))
    else:
        noise_tab = np.asarray(noise, dtype=np.float64)
        if noise_tab.ndim != 2 or noise_tab.shape[1] != 12 or noise_tab.shape[0] < n_control:
            raise ConfigError(f"noise: need shape (>= {n_control}, 12); got {noise_tab.shape}")
        noise_tab = np.ascontiguousarray(noise_tab[:n_control])
    x0 = initial_state(plant, eta=eta0, nu=nu0, actuators=actuators0)
    n_x = x0.shape[0]
    state = stack.reset() if stack_state is None else np.array(stack_state, dtype=np.float64)
    n_rows = n_control * spc // every + 1
    states_log = np.zeros((n_rows, n_x))
    commands_log = np.zeros((n_control, plant.n_act))
    info_log = np.zeros((n_control, stack.info_size))
    stack_log = np.zeros((n_control, stack.state_size))
    current_tab = current_table(current_ned, n_control)
    status, bad_step, n_done, rows = closed_loop_kernel(
        plant, stack.arrays, x0, state, refs, noise_tab, current_tab,
        float(h), spc, every, states_log, commands_log, info_log, stack_log)
    log = _make_log(vehicle, stack, states_log[:rows], commands_log[:n_done], info_log[:n_done],
                    refs[:n_done], h * every, period, state, stack_log[:n_done])
    if status != STATUS_OK:
        t_bad = bad_step * h
        raise SimulationDiverged(
            f"{vehicle.name} under {stack.config.kind}: run stopped at t = {t_bad:.2f} s "
            f"(plant step {bad_step}): {STATUS_MESSAGES[status]}", t_bad, None, log)
    return log


def _make_log(vehicle, stack, states, commands, info, refs, sample_dt, period, final_state,
              stack_log) -> SimulationLog:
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
        signals[a], units[a] = states[:, 12 + j].copy(), u
    for j, (a, u) in enumerate(zip(names, stack.command_units)):
        signals[f"cmd_{a}"] = commands[idx, j] if commands.shape[0] else np.zeros(rows)
        units[f"cmd_{a}"] = u
    for i, (c, u) in enumerate(zip(("u_d", "psi_d", "z_d"), ("m/s", "rad", "m"))):
        signals[c] = refs[idx, i] if refs.shape[0] else np.zeros(rows)
        units[c] = u
    for i, (c, u) in enumerate(zip(stack.info_names, stack.info_units)):
        signals[c] = info[idx, i] if info.shape[0] else np.zeros(rows)
        units[c] = u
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
