"""Actuator models, plant side (command in, generalised force out) and their inverses.

Three kinds, chosen by an integer code per actuator (no string dispatch in kernels):

- :data:`PROPELLER` (state: rpm). T = rho D^4 (kt0 n|n| + kt_slope V_a |n| / D) for n >= 0,
  i.e. K_T(J) = kt0 + kt_slope J with J = V_a / (n D) and V_a = (1 - w) u_a; in reverse
  T = reverse_factor * rho D^4 kt0 n|n| (a propeller designed for ahead running is weaker
  astern). The hull sees (1 - t) T along the thrust axis; the shaft torque
  Q = rho D^5 K_Q(J)|n|n reacts in roll.
- :data:`TUNNEL_THRUSTER` (state: static thrust, N). T_eff = T exp(-c u^2): the jet is
  swept away by the cross flow at forward speed.
- :data:`SURFACE` (state: deflection, rad). Lift 1/2 rho A U^2 C_L(alpha) normal to the
  local flow, alpha = delta - atan2(v_n, |u_s|); C_L linear to the stall angle, then falling
  to zero at twice it; induced + profile drag along the flow. No force at zero speed.

Every actuator follows a first-order lag with a rate limit:
a_dot = clip((clip(cmd) - a) / T, -rate, rate); T = 0 means instantaneous.

For allocation, :func:`_actuator_effectiveness` gives the generalised force per unit of
*effort* (N of thrust for propellers and tunnel thrusters, rad for surfaces) at the current
flow, with the effort limits there; :func:`_effort_to_command` inverts the effort to a
command (thrust -> rpm for a propeller) and :func:`_command_to_effort` is its forward map,
on the same inflow model as the plant (:func:`_propeller_inflow`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..core.kernels import hot_kernel
from ..vehicle.actuator_schema import ControlSurface, LinearFin, Propeller, TunnelThruster
from ..vehicle.forms import table_actuator
from ..vehicle.params import Vehicle

__all__ = ["PROPELLER", "TUNNEL_THRUSTER", "SURFACE", "COMMAND_UNITS", "EFFORT_UNITS", "P_DIAMETER",
           "P_KT0", "P_KT_SLOPE", "P_KQ0", "P_KQ_SLOPE", "P_WAKE", "P_REVERSE", "P_TORQUE_SIGN",
           "P_DEDUCTION", "P_INFLOW", "INFLOW_AXIAL", "INFLOW_SPEED", "T_MAX_THRUST", "T_SPEED_LOSS",
           "S_AREA", "S_CL_ALPHA", "S_CD0", "S_ASPECT", "S_STALL", "F_AREA", "F_LIFT_SLOPE", "N_PAR",
           "FORCE_PHYSICAL", "FORCE_TABLE", "FORCE_LINEAR_FIN", "TS_U2", "TS_UABSU", "TP_THRUST",
           "SURFACE_OSWALD_EFFICIENCY", "ActuatorArrays", "build_actuators", "command_units",
           "effort_units", "command_limits"]

PROPELLER = 0
TUNNEL_THRUSTER = 1
SURFACE = 2
#: Unit of the command (and state) of each kind, indexed by the kind code.
COMMAND_UNITS = ("rpm", "N", "rad")
#: Unit of the effort of each kind (what allocation solves for, :func:`_actuator_effectiveness`):
#: N of thrust, N, rad.
EFFORT_UNITS = ("N", "N", "rad")

# Column layout of ActuatorArrays.par (per kind).
P_DIAMETER, P_KT0, P_KT_SLOPE, P_KQ0, P_KQ_SLOPE, P_WAKE, P_REVERSE, P_TORQUE_SIGN, P_DEDUCTION, P_INFLOW = range(10)
#: P_INFLOW values: V_a from the axial flow at the propeller, or from the speed |nu_r[:3]|.
INFLOW_AXIAL, INFLOW_SPEED = 0.0, 1.0
T_MAX_THRUST, T_SPEED_LOSS = range(2)
S_AREA, S_CL_ALPHA, S_CD0, S_ASPECT, S_STALL = range(5)
F_AREA, F_LIFT_SLOPE = range(2)
N_PAR = 12

# How an actuator's force is computed (ActuatorArrays.force_model). An actuator whose
# force is its vehicle form's own (hybridauv.vehicle.forms.table_actuator: a coefficient
# table's surface, kind SURFACE, or propeller, kind PROPELLER) is FORCE_TABLE.
FORCE_PHYSICAL = 0
FORCE_TABLE = 1
#: A ``linear_fin`` (kind SURFACE): lift linear in delta, drag in delta^2 (MSS remus100.m).
FORCE_LINEAR_FIN = 2
# par columns of table actuators: a table surface's force per rad at straight flight is
# par[TS_U2 + i] u^2 + par[TS_UABSU + i] u|u| (i = X..N); a table propeller's thrust is
# par[TP_THRUST] n|n| with n in rad/s.
TS_U2 = 0
TS_UABSU = 6
TP_THRUST = 0

#: Kind codes of a form's own actuators (hybridauv.vehicle.forms.table_actuator).
_TABLE_KINDS = {"surface": SURFACE, "propeller": PROPELLER}

#: Oswald efficiency used for the induced drag of a control surface.
SURFACE_OSWALD_EFFICIENCY = 0.7


class ActuatorArrays(NamedTuple):
    """All actuators of a vehicle as kernel-ready arrays (n = number of actuators)."""

    kind: np.ndarray  # (n,) int64 kind code
    position: np.ndarray  # (n,3) m, body frame
    direction: np.ndarray  # (n,3) thrust axis or lift direction (unit)
    time_constant: np.ndarray  # (n,) s
    rate_limit: np.ndarray  # (n,) command units / s
    cmd_min: np.ndarray  # (n,) command units
    cmd_max: np.ndarray  # (n,)
    par: np.ndarray  # (n, N_PAR) kind-specific parameters
    rho: float  # kg/m^3
    force_model: np.ndarray  # (n,) int64, FORCE_PHYSICAL or FORCE_TABLE


def build_actuators(vehicle: Vehicle) -> ActuatorArrays:
    """Actuator arrays from a validated vehicle (degrees converted to rad here)."""
    n = len(vehicle.actuators)
    kind = np.zeros(n, dtype=np.int64)
    position = np.zeros((n, 3))
    direction = np.zeros((n, 3))
    tau = np.zeros(n)
    rate = np.zeros(n)
    lo = np.zeros(n)
    hi = np.zeros(n)
    par = np.zeros((n, N_PAR))
    model = np.zeros(n, dtype=np.int64)
    for j, a in enumerate(vehicle.actuators):
        position[j] = a.position
        tau[j] = a.time_constant
        table = table_actuator(vehicle, j)
        if table is not None:  # the form's own actuator: its force is the form's
            kind[j], model[j] = _TABLE_KINDS[table[0]], FORCE_TABLE
            par[j, :table[1].size] = table[1]
        elif isinstance(a, Propeller):
            kind[j] = PROPELLER
            par[j, :10] = (a.diameter, a.kt0, a.kt_slope, a.kq0, a.kq_slope, a.wake_fraction,
                           a.reverse_factor, a.torque_sign, a.thrust_deduction,
                           INFLOW_SPEED if a.inflow == "speed" else INFLOW_AXIAL)
        elif isinstance(a, TunnelThruster):
            kind[j] = TUNNEL_THRUSTER
            par[j, :2] = (a.max_thrust, a.speed_loss)
        elif isinstance(a, LinearFin):
            kind[j], model[j] = SURFACE, FORCE_LINEAR_FIN
            par[j, :2] = (a.area, a.lift_slope)
        elif isinstance(a, ControlSurface):
            kind[j] = SURFACE
            par[j, :5] = (a.area, a.cl_alpha, a.cd0, a.aspect_ratio, math.radians(a.stall_angle_deg))
        else:  # pragma: no cover - the schemas admit no other kind
            raise TypeError(f"unknown actuator type {type(a).__name__}")
        # Axis and limits by kind (a form's own actuators have the keys of their kind).
        if kind[j] == SURFACE:
            direction[j] = a.lift_direction
            lim = math.radians(a.angle_limit_deg)
            lo[j], hi[j], rate[j] = -lim, lim, math.radians(a.rate_limit_deg_s)
        elif kind[j] == PROPELLER:
            direction[j] = a.direction
            lo[j], hi[j], rate[j] = -a.rpm_limit, a.rpm_limit, a.rpm_rate_limit
        else:
            direction[j] = a.direction
            lo[j], hi[j], rate[j] = -a.max_thrust, a.max_thrust, a.thrust_rate_limit
    return ActuatorArrays(kind, position, direction, tau, rate, lo, hi, par, float(vehicle.environment.rho),
                          model)


def command_units(act: ActuatorArrays) -> list[str]:
    """Each actuator's command (and state) unit, in order: rpm, N or rad."""
    return [COMMAND_UNITS[int(k)] for k in act.kind]


def effort_units(act: ActuatorArrays) -> list[str]:
    """Each actuator's effort unit, in order: N (thrust) or rad."""
    return [EFFORT_UNITS[int(k)] for k in act.kind]


def command_limits(vehicle: Vehicle, act: ActuatorArrays | None = None) -> dict[str, tuple[float, float]]:
    """Actuator name -> (command min, command max) of ``vehicle``, in its command unit
    (:func:`command_units`); ``act`` its arrays if already built."""
    act = build_actuators(vehicle) if act is None else act
    return {a.name: (float(act.cmd_min[j]), float(act.cmd_max[j])) for j, a in enumerate(vehicle.actuators)}


@hot_kernel
def _table_propeller_thrust(par, rpm):
    """Thrust (N) of a table propeller: par[TP_THRUST] n|n|, n = rpm 2 pi / 60 rad/s."""
    n = rpm * (2.0 * math.pi / 60.0)
    return par[TP_THRUST] * n * abs(n)


@hot_kernel
def _local_velocity(nu_r, pos):
    """Velocity of the water relative to a point ``pos`` of the hull: v + w x r (body)."""
    p, q, r = nu_r[3], nu_r[4], nu_r[5]
    return (nu_r[0] + q * pos[2] - r * pos[1],
            nu_r[1] + r * pos[0] - p * pos[2],
            nu_r[2] + p * pos[1] - q * pos[0])


@hot_kernel
def _propeller_inflow(par, nu_r, pos, d):
    """The speed u_a (m/s) of V_a = (1 - w) u_a: the axial flow at the propeller, or |nu_r[:3]|."""
    if par[P_INFLOW] == INFLOW_SPEED:
        return math.sqrt(nu_r[0] * nu_r[0] + nu_r[1] * nu_r[1] + nu_r[2] * nu_r[2])
    ux, uy, uz = _local_velocity(nu_r, pos)
    return ux * d[0] + uy * d[1] + uz * d[2]


@hot_kernel
def _fin_plane_dynamic_pressure(rho, nu_r, d):
    """1/2 rho U^2 with U^2 = u_r^2 + (nu_r[:3] . d)^2, the flow of CO in a fin's plane (Pa)."""
    vn = nu_r[1] * d[1] + nu_r[2] * d[2]
    return 0.5 * rho * (nu_r[0] * nu_r[0] + vn * vn)


@hot_kernel
def _add_force(out, pos, f0, f1, f2):
    out[0] += f0
    out[1] += f1
    out[2] += f2
    out[3] += pos[1] * f2 - pos[2] * f1
    out[4] += pos[2] * f0 - pos[0] * f2
    out[5] += pos[0] * f1 - pos[1] * f0


@hot_kernel
def _propeller_load(par, rpm, advance_speed, k0, k_slope, scale):
    """scale (k0 n|n| + k_slope V_a |n| / D) ahead, reverse_factor x bollard astern.

    ``scale`` is rho D^4 (thrust) or rho D^5 (torque), computed by the caller with a literal
    power (a variable exponent costs a pow call per evaluation in the hot loop).
    """
    D = par[P_DIAMETER]
    n = rpm / 60.0
    va = (1.0 - par[P_WAKE]) * advance_speed
    if n >= 0.0:
        return scale * (k0 * n * n + k_slope * va * n / D)
    return -par[P_REVERSE] * scale * k0 * n * n


@hot_kernel
def _propeller_thrust(par, rho, rpm, advance_speed):
    """Propeller thrust (N) at ``rpm`` and axial inflow ``advance_speed`` (m/s) (see module doc)."""
    return _propeller_load(par, rpm, advance_speed, par[P_KT0], par[P_KT_SLOPE], rho * par[P_DIAMETER] ** 4)


@hot_kernel
def _propeller_torque(par, rho, rpm, advance_speed):
    """Propeller shaft torque (N m), same form as the thrust with K_Q."""
    return _propeller_load(par, rpm, advance_speed, par[P_KQ0], par[P_KQ_SLOPE], rho * par[P_DIAMETER] ** 5)


@hot_kernel
def _surface_lift_coefficient(alpha, cl_alpha, stall):
    """C_L(alpha): linear to ``stall`` (rad), then falling linearly to 0 at twice the stall."""
    a = abs(alpha)
    if a <= stall:
        cl = cl_alpha * a
    elif a <= 2.0 * stall:
        cl = cl_alpha * stall * (2.0 - a / stall)
    else:
        cl = 0.0
    return cl if alpha >= 0.0 else -cl


@hot_kernel
def _tunnel_thrust_factor(par, surge_speed):
    """Fraction of static thrust a tunnel thruster keeps at forward speed: exp(-c u^2)."""
    return math.exp(-par[T_SPEED_LOSS] * surge_speed * surge_speed)


@hot_kernel
def _actuator_forces(act, states, nu_r, out, efficiency=None):
    """Generalised force tau (6,) of all actuators at states ``states`` (n,), into ``out``.

    ``efficiency`` (n,), optional: each actuator's force factor (1 healthy, 0 no force: an
    injected fault, :mod:`hybridauv.simulation.faults`); omitted, every actuator is healthy.
    It does not reach a table surface, whose force is in the coefficient table.
    """
    for i in range(6):
        out[i] = 0.0
    rho = act.rho
    for j in range(act.kind.shape[0]):
        pos = act.position[j]
        d = act.direction[j]
        par = act.par[j]
        k = act.kind[j]
        gain = 1.0
        if efficiency is not None:
            gain = efficiency[j]
        model = act.force_model[j]
        if model == FORCE_TABLE:
            # Table actuators: a surface's force is in the coefficient table (added by the
            # vehicle form); a table propeller gives its thrust here.
            if k == PROPELLER:
                t = gain * _table_propeller_thrust(par, states[j])
                _add_force(out, pos, t * d[0], t * d[1], t * d[2])
            continue
        if model == FORCE_LINEAR_FIN:
            delta = states[j]
            qa = gain * _fin_plane_dynamic_pressure(rho, nu_r, d) * par[F_AREA] * par[F_LIFT_SLOPE]
            lift = qa * delta
            _add_force(out, pos, -qa * delta * delta, lift * d[1], lift * d[2])
            continue
        if k == PROPELLER:
            ua = _propeller_inflow(par, nu_r, pos, d)
            t = gain * (1.0 - par[P_DEDUCTION]) * _propeller_thrust(par, rho, states[j], ua)
            _add_force(out, pos, t * d[0], t * d[1], t * d[2])
            qk = -gain * par[P_TORQUE_SIGN] * _propeller_torque(par, rho, states[j], ua)
            out[3] += qk * d[0]
            out[4] += qk * d[1]
            out[5] += qk * d[2]
        elif k == TUNNEL_THRUSTER:
            t = gain * states[j] * _tunnel_thrust_factor(par, nu_r[0])
            _add_force(out, pos, t * d[0], t * d[1], t * d[2])
        else:
            ux, uy, uz = _local_velocity(nu_r, pos)
            # Flow seen by the surface: axial ux, normal vn (along the lift direction).
            vn = uy * d[1] + uz * d[2]
            speed2 = ux * ux + vn * vn
            if speed2 < 1e-12:
                continue
            speed = math.sqrt(speed2)
            alpha = states[j] - math.atan2(vn, abs(ux))
            cl = _surface_lift_coefficient(alpha, par[S_CL_ALPHA], par[S_STALL])
            cd = par[S_CD0] + cl * cl / (math.pi * SURFACE_OSWALD_EFFICIENCY * par[S_ASPECT])
            qa = gain * 0.5 * rho * par[S_AREA] * speed2
            # Unit vectors in the (x, n) plane: flow direction and its normal.
            fx_, fn_ = abs(ux) / speed, vn / speed
            lift_x, lift_n = -fn_, fx_
            f_axial = qa * (cl * lift_x - cd * fx_) * (1.0 if ux >= 0.0 else -1.0)
            f_normal = qa * (cl * lift_n - cd * fn_)
            _add_force(out, pos, f_axial, f_normal * d[1], f_normal * d[2])


@hot_kernel
def _actuator_rates(act, states, cmd, out):
    """First-order lag with rate limit: a_dot for every actuator, into ``out`` (n,)."""
    for j in range(act.kind.shape[0]):
        c = min(max(cmd[j], act.cmd_min[j]), act.cmd_max[j])
        T = act.time_constant[j]
        if T <= 0.0:
            out[j] = 0.0  # instantaneous actuators are set before the step
            continue
        rate = (c - states[j]) / T
        lim = act.rate_limit[j]
        out[j] = min(max(rate, -lim), lim)


@hot_kernel
def _actuator_effectiveness(act, j, nu_r, b_out):
    """Generalised force per unit effort of actuator ``j`` and its effort limits.

    Parameters
    ----------
    act : ActuatorArrays
    j : int, actuator index
    nu_r : (6,) float64, relative velocity (body; m/s, rad/s)
    b_out : (6,) float64, written: tau per N (thrusters) or per rad (surfaces)

    Returns
    -------
    (effort_min, effort_max) : N for propellers / tunnel thrusters, rad for surfaces.

    Notes
    -----
    A table surface (coefficient-form vehicle) answers dtau/d(delta) of its coefficient
    table at zero deflection in straight flight at u = nu_r[0], with epsilon = 0 (the
    self-propelled condition): par[TS_U2 + i] u^2 + par[TS_UABSU + i] u|u|. A table
    propeller answers its thrust axis (tau per N) and the thrust at its rpm limits.
    """
    for i in range(6):
        b_out[i] = 0.0
    pos = act.position[j]
    d = act.direction[j]
    par = act.par[j]
    k = act.kind[j]
    if act.force_model[j] == FORCE_LINEAR_FIN:
        g = _fin_plane_dynamic_pressure(act.rho, nu_r, d) * par[F_AREA] * par[F_LIFT_SLOPE]
        _add_force(b_out, pos, 0.0, g * d[1], g * d[2])
        return act.cmd_min[j], act.cmd_max[j]
    if act.force_model[j] == FORCE_TABLE:
        if k == PROPELLER:
            _add_force(b_out, pos, d[0], d[1], d[2])
            return _table_propeller_thrust(par, act.cmd_min[j]), _table_propeller_thrust(par, act.cmd_max[j])
        u = nu_r[0]
        for i in range(6):
            b_out[i] = par[TS_U2 + i] * u * u + par[TS_UABSU + i] * u * abs(u)
        return act.cmd_min[j], act.cmd_max[j]
    if k == PROPELLER:
        ua = _propeller_inflow(par, nu_r, pos, d)
        ded = 1.0 - par[P_DEDUCTION]
        _add_force(b_out, pos, ded * d[0], ded * d[1], ded * d[2])
        t_max = _propeller_thrust(par, act.rho, act.cmd_max[j], ua)
        t_min = _propeller_thrust(par, act.rho, act.cmd_min[j], ua)
        return min(t_min, 0.0), max(t_max, 0.0)
    if k == TUNNEL_THRUSTER:
        f = _tunnel_thrust_factor(par, nu_r[0])
        _add_force(b_out, pos, f * d[0], f * d[1], f * d[2])
        return act.cmd_min[j], act.cmd_max[j]
    ux, uy, uz = _local_velocity(nu_r, pos)
    vn = uy * d[1] + uz * d[2]  # lift directions are normal to the body x axis
    # dF/d(delta) at small angle: 1/2 rho A U^2 C_La along the lift direction.
    g = 0.5 * act.rho * par[S_AREA] * (ux * ux + vn * vn) * par[S_CL_ALPHA]
    _add_force(b_out, pos, g * d[0], g * d[1], g * d[2])
    return act.cmd_min[j], act.cmd_max[j]


@hot_kernel
def _effort_to_command(act, j, nu_r, effort):
    """Invert an effort (N or rad) into actuator ``j``'s command (rpm, N or rad), clamped."""
    k = act.kind[j]
    if k == PROPELLER and act.force_model[j] == FORCE_TABLE:
        # Table propeller: T = c n|n|  ->  n = sgn(T) sqrt(|T| / c), rad/s -> rpm.
        c_t = act.par[j, TP_THRUST]
        n = math.copysign(math.sqrt(abs(effort) / c_t), effort) if c_t > 0.0 else 0.0
        cmd = n * (60.0 / (2.0 * math.pi))
    elif k == PROPELLER:
        par = act.par[j]
        ua = _propeller_inflow(par, nu_r, act.position[j], act.direction[j])
        D = par[P_DIAMETER]
        c = act.rho * D ** 4
        if effort >= 0.0:
            a = par[P_KT0]
            b = par[P_KT_SLOPE] * (1.0 - par[P_WAKE]) * ua / D
            disc = b * b + 4.0 * a * effort / c
            n = (-b + math.sqrt(max(disc, 0.0))) / (2.0 * a)
            n = max(n, 0.0)
        else:
            n = -math.sqrt(-effort / (c * par[P_REVERSE] * par[P_KT0]))
        cmd = 60.0 * n
    else:
        cmd = effort
    return min(max(cmd, act.cmd_min[j]), act.cmd_max[j])


@hot_kernel
def _command_to_effort(act, j, nu_r, command):
    """Actuator ``j``'s effort (N of thrust, or rad) at ``command`` (rpm, N or rad).

    The forward map of :func:`_effort_to_command`, on the plant's own models: a propeller's
    thrust T before the deduction (the hull sees (1 - t) T, in :func:`_actuator_effectiveness`)
    at the inflow :func:`_propeller_inflow` gives (its ``inflow`` mode honoured), a table
    propeller's c n|n|; a tunnel thruster's effort is its static thrust (N) and a surface's
    its deflection (rad), as commanded.
    """
    if act.kind[j] == PROPELLER:
        par = act.par[j]
        if act.force_model[j] == FORCE_TABLE:
            return _table_propeller_thrust(par, command)
        ua = _propeller_inflow(par, nu_r, act.position[j], act.direction[j])
        return _propeller_thrust(par, act.rho, command, ua)
    return command
