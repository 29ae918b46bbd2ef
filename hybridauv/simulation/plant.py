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

from ..core.kernels import hot_kernel

from ..actuators.models import ActuatorArrays, actuator_forces, actuator_rates, build_actuators
from ..core.frames import PITCH_SINGULARITY_MARGIN, eta_dot_trig
from ..vehicle.dynamics import (
    HullArrays,
    build_hull,
    coriolis_added_mass_times_nu,
    coriolis_rigid_body_times_nu,
    damping_forces,
    restoring_forces,
)
from ..vehicle.coefficients import (
    MAX_TABLE_VARIABLES,
    NO_TABLE,
    CoefficientArrays,
    CoefficientVehicle,
    build_coefficient_arrays,
    build_coefficient_hull,
    control_coefficient_forces_of,
    hull_coefficient_forces_of,
    table_variables_of,
)
from ..vehicle.params import Vehicle

# Integer switches of a plant: which force terms are on (for physics tests).
TERM_DAMPING = 1
TERM_RESTORING = 2
TERM_ACTUATORS = 4
TERM_ALL = TERM_DAMPING | TERM_RESTORING | TERM_ACTUATORS

# Vehicle forms (PlantArrays.form): how the hydrodynamic forces are computed.
#   FORM_MATRIX:       C_A(nu_r) nu_r + damping of the matrix form (hybridauv.vehicle.params)
#   FORM_COEFFICIENTS: the coefficient table + cross-flow (hybridauv.vehicle.coefficients);
#                      TERM_DAMPING switches the table's hull terms, TERM_ACTUATORS its
#                      control terms (those with a control angle or epsilon).
FORM_MATRIX = 0
FORM_COEFFICIENTS = 1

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

    hull: HullArrays
    act: ActuatorArrays
    n_act: int
    terms: int  # bit set of TERM_*
    max_speed: float
    max_rate: float
    max_depth: float
    min_depth: float
    form: int  # FORM_MATRIX or FORM_COEFFICIENTS
    coef: CoefficientArrays | None  # the coefficient table; None (NO_TABLE) for the matrix form


def build_plant(vehicle: Vehicle | CoefficientVehicle, terms: int = TERM_ALL) -> PlantArrays:
    """Kernel-ready arrays for a validated vehicle (matrix or coefficient form)."""
    env = vehicle.envelope
    n_act = len(vehicle.actuators)
    if isinstance(vehicle, CoefficientVehicle):
        hull, form, coef = build_coefficient_hull(vehicle), FORM_COEFFICIENTS, build_coefficient_arrays(vehicle)
    else:
        hull, form, coef = build_hull(vehicle), FORM_MATRIX, NO_TABLE
    return PlantArrays(
        hull=hull,
        act=build_actuators(vehicle),
        n_act=n_act,
        terms=int(terms),
        max_speed=float(env.max_speed),
        max_rate=float(env.max_rate),
        max_depth=float(env.max_depth),
        min_depth=float(env.min_depth),
        form=form,
        coef=coef,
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
    z: np.ndarray  # (MAX_TABLE_VARIABLES,) variables of a coefficient table
    efficiency: np.ndarray  # (n_act,) actuator force factors, 1 = healthy


@njit(cache=True)
def make_workspace(n_state):
    return Workspace(np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(n_state), np.zeros(n_state),
                     np.zeros(n_state), np.zeros(n_state), np.zeros(n_state), np.zeros(MAX_TABLE_VARIABLES),
                     np.ones(n_state - 12))


@hot_kernel
def plant_rhs(plant, x, cmd, current_ned, ws, out):
    """x_dot of the plant (eq. 7 solved for nu_dot, kinematics, actuator lags) into ``out``."""
    hull = plant.hull
    eta = x[0:6]
    nu = x[6:12]
    states = x[12:]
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
    coriolis_rigid_body_times_nu(hull, nu, f)
    for i in range(6):
        tau[i] = -f[i]
    table = plant.form == FORM_COEFFICIENTS
    if table:
        # The table holds the added-mass velocity couplings itself (no C_A term).
        table_variables_of(plant.coef, nu_r, states, ws.z)
    else:
        coriolis_added_mass_times_nu(hull.M_A, hull.munk_factor, nu_r, f)
        for i in range(6):
            tau[i] -= f[i]
    # M_A [omega x v_c^b; 0]: the added-mass reaction to the current turning with the body.
    p, q, r = nu[3], nu[4], nu[5]
    wx0 = q * vcz - r * vcy
    wx1 = r * vcx - p * vcz
    wx2 = p * vcy - q * vcx
    for i in range(6):
        tau[i] -= hull.M_A[i, 0] * wx0 + hull.M_A[i, 1] * wx1 + hull.M_A[i, 2] * wx2
    if plant.terms & TERM_DAMPING:
        if table:
            hull_coefficient_forces_of(plant.coef, ws.z, nu_r, tau)
        else:
            damping_forces(hull, nu_r, f)
            for i in range(6):
                tau[i] += f[i]
    if plant.terms & TERM_RESTORING:
        restoring_forces(hull, eta, f)
        for i in range(6):
            tau[i] -= f[i]
    if plant.terms & TERM_ACTUATORS:
        actuator_forces(plant.act, states, nu_r, f, ws.efficiency)
        for i in range(6):
            tau[i] += f[i]
        if table:
            control_coefficient_forces_of(plant.coef, ws.z, tau)
    eta_dot_trig(cphi, sphi, cth, sth, cpsi, spsi, nu, out[0:6])
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += hull.M_inv[i, j] * tau[j]
        out[6 + i] = acc
    actuator_rates(plant.act, states, cmd, out[12:])


@hot_kernel
def rk4_step(plant, x, cmd, current_ned, h, ws, x_out):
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
            xs[12 + j] = min(max(cmd[j], act.cmd_min[j]), act.cmd_max[j])
    k1, k2, k3, k4 = ws.k1, ws.k2, ws.k3, ws.k4
    plant_rhs(plant, xs, cmd, current_ned, ws, k1)
    for i in range(n):
        x_out[i] = xs[i] + 0.5 * h * k1[i]
    plant_rhs(plant, x_out, cmd, current_ned, ws, k2)
    for i in range(n):
        x_out[i] = xs[i] + 0.5 * h * k2[i]
    plant_rhs(plant, x_out, cmd, current_ned, ws, k3)
    for i in range(n):
        x_out[i] = xs[i] + h * k3[i]
    plant_rhs(plant, x_out, cmd, current_ned, ws, k4)
    for i in range(n):
        x_out[i] = xs[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@hot_kernel
def check_state(plant, x):
    """STATUS_OK, or the code of the first envelope rule the state breaks."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return STATUS_NONFINITE
    if math.sqrt(x[6] ** 2 + x[7] ** 2 + x[8] ** 2) > plant.max_speed:
        return STATUS_SPEED
    if math.sqrt(x[9] ** 2 + x[10] ** 2 + x[11] ** 2) > plant.max_rate:
        return STATUS_RATE
    if x[2] > plant.max_depth or x[2] < plant.min_depth:
        return STATUS_DEPTH
    if abs(x[4]) > 0.5 * math.pi - PITCH_SINGULARITY_MARGIN:
        return STATUS_PITCH
    return STATUS_OK


def initial_state(plant: PlantArrays, eta=None, nu=None, actuators=None) -> np.ndarray:
    """A plant state vector from parts (zeros where not given)."""
    x = np.zeros(12 + plant.n_act)
    if eta is not None:
        x[0:6] = eta
    if nu is not None:
        x[6:12] = nu
    if actuators is not None:
        x[12:] = actuators
    return x
