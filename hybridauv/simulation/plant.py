"""The plant: hull (eq. 7-10) + actuators + kinematics, and the RK4 step.

State ``x = [eta(6), nu(6), a(n_act)]``; ocean current ``current_ned`` (3,) m/s, constant
over a step, enters through nu_r = nu - [R^T v_c; 0]. For a current constant in the earth
frame, d/dt (R^T v_c) = -omega x (R^T v_c), so M_A nu_r_dot = M_A nu_dot + M_A [omega x v_c^b; 0]
(kept, so a current does not create spurious energy).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from ..actuators.models import ActuatorArrays, _actuator_forces, _actuator_rates, build_actuators
from ..core.frames import PITCH_SINGULARITY_MARGIN, _eta_dot_trig
from ..core.kernels import hot_kernel
from ..core.state import ACTUATORS_START, ETA_START, NU_START  # noqa: F401 (the state layout, re-exported)
from ..vehicle.forms import SCRATCH_SIZE, build_form, hydrodynamic_forces
from ..vehicle.rigid_body import RigidBodyArrays, _coriolis_rigid_body_times_nu, _restoring_forces
from ..vehicle.terms import TERM_ACTUATORS, TERM_ALL, TERM_DAMPING, TERM_RESTORING  # noqa: F401 (TERM_ALL, TERM_DAMPING re-exported)

__all__ = ["STATUS_OK", "STATUS_NONFINITE", "STATUS_SPEED", "STATUS_RATE", "STATUS_DEPTH", "STATUS_PITCH",
           "STATUS_MESSAGES", "PlantArrays", "build_plant", "Workspace", "checked_inputs",
           "plant_derivative", "plant_step", "initial_state"]

# Divergence status codes returned by kernels.
STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_SPEED = 2
STATUS_RATE = 3
STATUS_DEPTH = 4
STATUS_PITCH = 5
STATUS_MESSAGES = {
    STATUS_NONFINITE: "non-finite state",
    STATUS_SPEED: "speed outside the vehicle envelope",
    STATUS_RATE: "angular rate outside the vehicle envelope",
    STATUS_DEPTH: "depth outside the vehicle envelope",
    STATUS_PITCH: "pitch at the Euler-angle singularity",
}


class PlantArrays(NamedTuple):
    """Everything the plant kernels need, as arrays (build with :func:`build_plant`)."""

    body: RigidBodyArrays
    hydro: NamedTuple  # the vehicle form's HydroArrays (hybridauv.vehicle.forms)
    act: ActuatorArrays
    n_act: int
    terms: int  # bit set of TERM_*
    max_speed: float
    max_rate: float
    max_depth: float
    min_depth: float


def build_plant(vehicle, terms: int = TERM_ALL) -> PlantArrays:
    """Kernel-ready arrays for a validated vehicle of any form."""
    env = vehicle.envelope
    body, hydro = build_form(vehicle)
    return PlantArrays(
        body=body,
        hydro=hydro,
        act=build_actuators(vehicle),
        n_act=len(vehicle.actuators),
        terms=int(terms),
        max_speed=float(env.max_speed),
        max_rate=float(env.max_rate),
        max_depth=float(env.max_depth),
        min_depth=float(env.min_depth),
    )


class Workspace(NamedTuple):
    """Scratch arrays so that the hot loop allocates nothing, and the actuators' force factors.

    ``efficiency`` (n_act,) is the force factor of each actuator (1 healthy; an injected
    fault lowers it, :mod:`hybridauv.simulation.faults`): a fresh workspace is all ones, and
    only the closed loop of a run with faults writes it, at its control instants.
    """

    nu_r: np.ndarray
    tau: np.ndarray
    f: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    k3: np.ndarray
    k4: np.ndarray
    xs: np.ndarray
    z: np.ndarray  # (SCRATCH_SIZE,) scratch of the form's force kernel (a coefficient table's variables)
    efficiency: np.ndarray  # (n_act,) actuator force factors, 1 = healthy


@njit(cache=True)
def _make_workspace(n_state):
    return Workspace(np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(n_state), np.zeros(n_state),
                     np.zeros(n_state), np.zeros(n_state), np.zeros(n_state), np.zeros(SCRATCH_SIZE),
                     np.ones(n_state - ACTUATORS_START))


@hot_kernel
def _plant_rhs(plant, x, cmd, current_ned, ws, out):
    """x_dot of the plant (eq. 7 solved for nu_dot, kinematics, actuator lags) into ``out``.

    tau = -C_RB(nu) nu + (the form's hydrodynamic forces) - M_A [omega x v_c^b; 0] - g(eta)
    + tau_actuators; nu_dot = M^-1 tau.
    """
    body = plant.body
    eta = x[ETA_START:NU_START]
    nu = x[NU_START:ACTUATORS_START]
    states = x[ACTUATORS_START:]
    # Current in the body frame: v_c^b = R^T v_c^n.
    cphi, sphi = math.cos(eta[3]), math.sin(eta[3])
    cth, sth = math.cos(eta[4]), math.sin(eta[4])
    cpsi, spsi = math.cos(eta[5]), math.sin(eta[5])
    cn, ce, cd = current_ned[0], current_ned[1], current_ned[2]
    vcx = cpsi * cth * cn + spsi * cth * ce - sth * cd
    vcy = (-spsi * cphi + cpsi * sth * sphi) * cn + (cpsi * cphi + sphi * sth * spsi) * ce + cth * sphi * cd
    vcz = (spsi * sphi + cpsi * cphi * sth) * cn + (-cpsi * sphi + sth * spsi * cphi) * ce + cth * cphi * cd
    nu_r = ws.nu_r
    nu_r[0] = nu[0] - vcx
    nu_r[1] = nu[1] - vcy
    nu_r[2] = nu[2] - vcz
    nu_r[3] = nu[3]
    nu_r[4] = nu[4]
    nu_r[5] = nu[5]
    tau = ws.tau
    f = ws.f
    _coriolis_rigid_body_times_nu(body, nu, f)
    for i in range(6):
        tau[i] = -f[i]
    hydrodynamic_forces(plant.hydro, nu, nu_r, states, plant.terms, ws.z, f, tau)
    # M_A [omega x v_c^b; 0]: the added-mass reaction to the current turning with the body.
    p, q, r = nu[3], nu[4], nu[5]
    wx0 = q * vcz - r * vcy
    wx1 = r * vcx - p * vcz
    wx2 = p * vcy - q * vcx
    for i in range(6):
        tau[i] -= body.M_A[i, 0] * wx0 + body.M_A[i, 1] * wx1 + body.M_A[i, 2] * wx2
    if plant.terms & TERM_RESTORING:
        _restoring_forces(body, eta, f)
        for i in range(6):
            tau[i] -= f[i]
    if plant.terms & TERM_ACTUATORS:
        _actuator_forces(plant.act, states, nu_r, f, ws.efficiency)
        for i in range(6):
            tau[i] += f[i]
    _eta_dot_trig(cphi, sphi, cth, sth, cpsi, spsi, nu, out[ETA_START:NU_START])
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += body.M_inv[i, j] * tau[j]
        out[NU_START + i] = acc
    _actuator_rates(plant.act, states, cmd, out[ACTUATORS_START:])


@hot_kernel
def _rk4_step(plant, x, cmd, current_ned, h, ws, x_out):
    """One classical RK4 step of length ``h`` (s) with ``cmd`` and the current held.

    Actuators with zero time constant take their (clamped) command at the start of the step.
    ``x_out`` may alias ``x``.
    """
    n = x.shape[0]
    act = plant.act
    xs = ws.xs
    for i in range(n):
        xs[i] = x[i]
    for j in range(plant.n_act):
        if act.time_constant[j] <= 0.0:
            xs[ACTUATORS_START + j] = min(max(cmd[j], act.cmd_min[j]), act.cmd_max[j])
    k1, k2, k3, k4 = ws.k1, ws.k2, ws.k3, ws.k4
    _plant_rhs(plant, xs, cmd, current_ned, ws, k1)
    for i in range(n):
        x_out[i] = xs[i] + 0.5 * h * k1[i]
    _plant_rhs(plant, x_out, cmd, current_ned, ws, k2)
    for i in range(n):
        x_out[i] = xs[i] + 0.5 * h * k2[i]
    _plant_rhs(plant, x_out, cmd, current_ned, ws, k3)
    for i in range(n):
        x_out[i] = xs[i] + h * k3[i]
    _plant_rhs(plant, x_out, cmd, current_ned, ws, k4)
    for i in range(n):
        x_out[i] = xs[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@hot_kernel
def _check_state(plant, x):
    """STATUS_OK, or the code of the first envelope rule the state breaks."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return STATUS_NONFINITE
    u, v, w = x[NU_START], x[NU_START + 1], x[NU_START + 2]
    p, q, r = x[NU_START + 3], x[NU_START + 4], x[NU_START + 5]
    if math.sqrt(u * u + v * v + w * w) > plant.max_speed:
        return STATUS_SPEED
    if math.sqrt(p * p + q * q + r * r) > plant.max_rate:
        return STATUS_RATE
    depth = x[ETA_START + 2]
    if depth > plant.max_depth or depth < plant.min_depth:
        return STATUS_DEPTH
    if abs(x[ETA_START + 4]) > 0.5 * math.pi - PITCH_SINGULARITY_MARGIN:
        return STATUS_PITCH
    return STATUS_OK


def _checked(name: str, value, length: int) -> np.ndarray:
    a = np.ascontiguousarray(value, dtype=np.float64)
    if a.shape != (length,):
        raise ValueError(f"{name} must have shape ({length},), got {a.shape}")
    return a


def checked_inputs(plant: PlantArrays, x, cmd, current_ned=(0.0, 0.0, 0.0)):
    """(x, cmd, current_ned) as contiguous float64 arrays of the plant's shapes.

    The kernels do not check bounds: a wrong-length array would be read past its end.
    Raises ValueError naming the argument and both shapes.
    """
    return (_checked("x (state: eta, nu, actuator states)", x, ACTUATORS_START + plant.n_act),
            _checked("cmd (one command per actuator)", cmd, plant.n_act),
            _checked("current_ned", current_ned, 3))


def plant_derivative(plant: PlantArrays, x, cmd, current_ned=(0.0, 0.0, 0.0)) -> np.ndarray:
    """x_dot (ACTUATORS_START + n_act,) of the plant at state ``x`` with commands ``cmd`` (checked door of
    :func:`_plant_rhs`).

    Parameters
    ----------
    plant : PlantArrays
    x : (12 + n_act,) float64, [eta (m, rad), nu (m/s, rad/s), actuator states (rpm, N, rad)]
    cmd : (n_act,) float64, actuator commands (clamped to the limits by the lags)
    current_ned : (3,) float64, ocean current in NED, m/s
    """
    x, cmd, current_ned = checked_inputs(plant, x, cmd, current_ned)
    out = np.empty_like(x)
    _plant_rhs(plant, x, cmd, current_ned, _make_workspace(x.shape[0]), out)
    return out


def plant_step(plant: PlantArrays, x, cmd, current_ned=(0.0, 0.0, 0.0), h: float = 0.02) -> np.ndarray:
    """The state after one RK4 step of ``h`` s (checked door of :func:`_rk4_step`); ``x`` unchanged."""
    x, cmd, current_ned = checked_inputs(plant, x, cmd, current_ned)
    if not h > 0.0:
        raise ValueError(f"h must be > 0, got {h}")
    out = np.empty_like(x)
    _rk4_step(plant, x, cmd, current_ned, float(h), _make_workspace(x.shape[0]), out)
    return out


def initial_state(plant: PlantArrays, eta=None, nu=None, actuators=None) -> np.ndarray:
    """A plant state vector from parts (zeros where not given)."""
    x = np.zeros(ACTUATORS_START + plant.n_act)
    if eta is not None:
        x[ETA_START:NU_START] = eta
    if nu is not None:
        x[NU_START:ACTUATORS_START] = nu
    if actuators is not None:
        x[ACTUATORS_START:] = actuators
    return x
