"""Standard open-loop manoeuvres: turning circle and horizontal zig-zag (ITTC style)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..vehicle.params import Vehicle
from .open_loop import DEFAULT_PLANT_STEP, finish_open_loop, prepare_open_loop, run_chunked, run_open_loop
from .plant import STATUS_OK, build_plant, _check_state, _make_workspace, _rk4_step

__all__ = ["turning_circle", "zigzag"]


def turning_circle(vehicle: Vehicle, rudder: float, commands: dict[str, float], speed: float,
                   duration: float = 300.0, rudder_name: str = "rudder", h: float = DEFAULT_PLANT_STEP,
                   sample_dt: float = 0.1):
    """Constant rudder ``rudder`` (rad) with the other ``commands`` held, from surge ``speed``."""
    cmds = dict(commands)
    cmds[rudder_name] = rudder
    return run_open_loop(vehicle, cmds, duration, speed=speed, h=h, sample_dt=sample_dt)


@njit(cache=True)
def _zigzag_chunk(x, k_start, k_end, out, row, plant, c, rudder_index, rudder_angle, switch_heading, psi0,
                  direction, h, every):
    """Plant steps ``k_start .. k_end - 1`` of a zig-zag; ``x``, the commands ``c`` and the
    rudder ``direction`` (1,) carry the manoeuvre between chunks (c starts with the rudder at
    +rudder_angle, direction at +1). Returns (status, steps done, rows written)."""
    ws = _make_workspace(x.shape[0])
    # Heading change counted positive in the sense the first rudder turns the vehicle.
    sense = math.copysign(1.0, rudder_angle) * _turn_sign(plant, rudder_index)
    for k in range(k_start, k_end):
        _rk4_step(plant, x, c, np.zeros(3), h, ws, x)
        status = _check_state(plant, x)
        if status != STATUS_OK:
            return status, k, row
        turned = (x[5] - psi0) * sense
        if direction[0] > 0.0 and turned >= switch_heading:
            direction[0] = -1.0
            c[rudder_index] = -rudder_angle
        elif direction[0] < 0.0 and turned <= -switch_heading:
            direction[0] = 1.0
            c[rudder_index] = rudder_angle
        if k % every == 0:
            out[row, :] = x
            row += 1
    return STATUS_OK, k_end - 1, row


@njit(cache=True)
def _turn_sign(plant, j):
    """+1 if a positive deflection of surface ``j`` yaws the vehicle to starboard (N > 0)."""
    pos = plant.act.position[j]
    d = plant.act.direction[j]
    n_moment = pos[0] * d[1] - pos[1] * d[0]
    return 1.0 if n_moment >= 0.0 else -1.0


def zigzag(vehicle: Vehicle, rudder: float, switch_heading: float, commands: dict[str, float], speed: float,
           duration: float = 200.0, rudder_name: str = "rudder", h: float = DEFAULT_PLANT_STEP,
           sample_dt: float = 0.1):
    """Horizontal zig-zag: rudder +-``rudder`` (rad), reversed when the heading change
    reaches +-``switch_heading`` (rad); e.g. 20/20 with both in rad."""
    plant = build_plant(vehicle)
    j = vehicle.actuator_index(rudder_name)
    cmd, x0, out, n_steps, every = prepare_open_loop(vehicle, plant, commands, duration, speed, h, sample_dt)
    c = cmd.copy()
    c[j] = rudder
    direction = np.ones(1)

    def chunk(x, k0, k1, out, row):
        return _zigzag_chunk(x, k0, k1, out, row, plant, c, j, rudder, switch_heading, float(x0[5]), direction,
                             h, every)

    status, rows, interrupted = run_chunked(chunk, x0, n_steps, out)
    return finish_open_loop(vehicle, out, rows, sample_dt, status, "zig-zag", interrupted)
