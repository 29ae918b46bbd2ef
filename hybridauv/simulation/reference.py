"""A plain-numpy statement of the plant, built from the validated vehicle, for cross-checks.

Independent of the kernels: it reads the pydantic vehicle (its keys, in their units),
never the packed arrays of :func:`~hybridauv.simulation.plant.build_plant`, so a packing
slip (a wrong column, a missed conversion) shows as a disagreement. Slow and readable:
vectors and explicit matrices, ``numpy.linalg.solve`` for eq. 7:

    M nu_dot = -C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r - g(eta) + tau_act - M_A [omega x v_c; 0]

Stated for the matrix form (Fossen 2021: eq. 3.44, 3.57, 6.43, 4.6, 6.130) and the torpedo
form (MSS ``remus100.m``, see docs/vehicles.md). The coefficient form's independent
statement is the published equations themselves (``tests/test_nps_auv2.py``).
The benchmark uses it as the baseline a user would write first.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.frames import attitude_transform, rotation
from ..core.state import ACTUATORS_START, ETA_START, NU_START
from ..vehicle.rigid_body import skew
from ..vehicle.actuator_schema import ControlSurface, LinearFin, Propeller, TunnelThruster
from ..vehicle.forms import form_module
from ..vehicle.params import Vehicle

__all__ = ["actuator_tau", "plant_rhs_reference", "rk4_step_reference"]

#: Oswald efficiency of a control surface's induced drag (the actuator model's constant).
_OSWALD = 0.7


def _rigid_body(mass, r_g, inertia_cg):
    """(M_RB, I_o): Newton-Euler about CO with the parallel-axis theorem, I_o = I_g + m (|r|^2 1 - r r^T)."""
    r = np.asarray(r_g, dtype=float)
    I_o = np.asarray(inertia_cg, dtype=float) + mass * (r @ r * np.eye(3) - np.outer(r, r))
    M = np.zeros((6, 6))
    M[:3, :3] = mass * np.eye(3)
    M[:3, 3:] = -mass * skew(r)
    M[3:, :3] = mass * skew(r)
    M[3:, 3:] = I_o
    return M, I_o


def _rigid_body_coriolis(mass, r_g, I_o, nu) -> np.ndarray:
    """C_RB(nu) nu: [m (w x v + w x (w x r_g)); m r_g x (w x v) + w x (I_o w)]."""
    v, w = nu[:3], nu[3:]
    r = np.asarray(r_g, dtype=float)
    return np.concatenate([mass * (np.cross(w, v) + np.cross(w, np.cross(w, r))),
                           mass * np.cross(r, np.cross(w, v)) + np.cross(w, I_o @ w)])


def _restoring_tau(W, B, r_g, r_b, R) -> np.ndarray:
    """-g(eta): weight at r_g, buoyancy at r_b, both along NED down, in the body frame."""
    down = R.T @ np.array([0.0, 0.0, 1.0])
    return np.concatenate([(W - B) * down, np.cross(r_g, W * down) + np.cross(r_b, -B * down)])


def _lift_coefficient(alpha, cl_alpha, stall):
    a = abs(alpha)
    cl = cl_alpha * a if a <= stall else (cl_alpha * stall * (2 - a / stall) if a <= 2 * stall else 0.0)
    return math.copysign(cl, alpha)


def _at(position, force, moment=np.zeros(3)) -> np.ndarray:
    r = np.asarray(position, dtype=float)
    return np.concatenate([force, np.cross(r, force) + moment])


def _propeller(a: Propeller, rho, state, nu_r):
    d = np.asarray(a.direction, dtype=float)
    if a.inflow == "speed":
        u_a = np.linalg.norm(nu_r[:3])
    else:
        u_a = (nu_r[:3] + np.cross(nu_r[3:], a.position)) @ d
    n, va = state / 60.0, (1 - a.wake_fraction) * u_a
    if n >= 0:
        T = rho * a.diameter**4 * (a.kt0 * n * n + a.kt_slope * va * n / a.diameter)
        Q = rho * a.diameter**5 * (a.kq0 * n * n + a.kq_slope * va * n / a.diameter)
    else:
        T = -a.reverse_factor * rho * a.diameter**4 * a.kt0 * n * n
        Q = -a.reverse_factor * rho * a.diameter**5 * a.kq0 * n * n
    return _at(a.position, (1 - a.thrust_deduction) * T * d, -a.torque_sign * Q * d)


def _tunnel(a: TunnelThruster, rho, state, nu_r):
    return _at(a.position, state * math.exp(-a.speed_loss * nu_r[0] ** 2) * np.asarray(a.direction, dtype=float))


def _surface(a: ControlSurface, rho, state, nu_r):
    d = np.asarray(a.lift_direction, dtype=float)
    v_local = nu_r[:3] + np.cross(nu_r[3:], a.position)
    ux, vn = v_local[0], v_local[1:] @ d[1:]
    U2 = ux * ux + vn * vn
    if U2 < 1e-12:
        return np.zeros(6)
    U = math.sqrt(U2)
    alpha = state - math.atan2(vn, abs(ux))
    cl = _lift_coefficient(alpha, a.cl_alpha, math.radians(a.stall_angle_deg))
    cd = a.cd0 + cl * cl / (math.pi * _OSWALD * a.aspect_ratio)
    q = 0.5 * rho * a.area * U2
    axial = q * (-cl * vn / U - cd * abs(ux) / U) * (1.0 if ux >= 0 else -1.0)
    normal = q * (cl * abs(ux) / U - cd * vn / U)
    return _at(a.position, np.array([axial, 0.0, 0.0]) + normal * np.array([0.0, d[1], d[2]]))


def _linear_fin(a: LinearFin, rho, state, nu_r):
    d = np.asarray(a.lift_direction, dtype=float)
    q = 0.5 * rho * (nu_r[0] ** 2 + (nu_r[:3] @ d) ** 2) * a.area * a.lift_slope
    return _at(a.position, q * state * d - np.array([q * state * state, 0.0, 0.0]))


_ACTUATOR_TAU = {Propeller: _propeller, TunnelThruster: _tunnel, ControlSurface: _surface, LinearFin: _linear_fin}


def actuator_tau(vehicle, states, nu_r) -> np.ndarray:
    """Generalised force (6,) of every actuator at its state (rpm, N, rad), N and N m."""
    rho = vehicle.environment.rho
    return sum((_ACTUATOR_TAU[type(a)](a, rho, float(s), nu_r) for a, s in zip(vehicle.actuators, states)),
               np.zeros(6))


def _matrix_model(v: Vehicle, nu, nu_r, R):
    """(M, M_A, tau without the actuators and the current term) of a matrix-form vehicle."""
    env, rb, am, dmp = v.environment, v.rigid_body, v.added_mass, v.damping
    M_RB, I_o = _rigid_body(rb.mass, rb.r_g, rb.inertia_cg)
    M_A = am.as_array()
    a, b = M_A[:3] @ nu_r, M_A[3:] @ nu_r
    a_moment = a - (1.0 - am.munk_moment_factor) * M_A[:3, :3] @ nu_r[:3]
    vr, w = nu_r[:3], nu_r[3:]
    tau = -_rigid_body_coriolis(rb.mass, rb.r_g, I_o, nu)
    tau -= np.concatenate([np.cross(w, a), np.cross(vr, a_moment) + np.cross(w, b)])
    tau -= dmp.linear_array() @ nu_r + np.asarray(dmp.quadratic) * np.abs(nu_r) * nu_r
    if dmp.crossflow is not None:
        cf = dmp.crossflow
        edges = np.linspace(cf.x_aft, cf.x_fore, cf.strips + 1)
        for x, dx in zip(0.5 * (edges[1:] + edges[:-1]), np.diff(edges)):
            local = np.array([nu_r[1] + x * nu_r[5], nu_r[2] - x * nu_r[4]])
            f = -0.5 * env.rho * cf.cd * cf.diameter * dx * np.linalg.norm(local) * local
            tau += _at((x, 0.0, 0.0), np.array([0.0, f[0], f[1]]))
    if dmp.hull_lift is not None:
        hl = dmp.hull_lift
        f = -0.5 * env.rho * hl.area * hl.cl_alpha * abs(nu_r[0]) * nu_r[1:3]
        tau += _at((hl.x_cp, 0.0, 0.0), np.array([0.0, f[0], f[1]]))
    W, B = rb.mass * env.g, env.rho * env.g * rb.displaced_volume
    tau += _restoring_tau(W, B, rb.r_g, rb.r_b, R)
    return M_RB + M_A, M_A, tau


def _interp(xs, ys, x):
    return float(np.interp(x, xs, ys))  # np.interp holds the end values, as MSS's guards do


def _torpedo_model(v, nu, nu_r, R):
    """(M, M_A, tau without the actuators and the current term) of a torpedo-form vehicle."""
    env, hull, dmp, ld, cf = v.environment, v.hull, v.damping, v.lift_drag, v.crossflow
    a_ax, b_ax = hull.spheroid_scale * hull.length / 2, hull.spheroid_scale * hull.diameter / 2

    def spheroid(rho):
        m = 4 / 3 * math.pi * rho * a_ax * b_ax**2
        return m, 2 / 5 * m * b_ax**2, 1 / 5 * m * (a_ax**2 + b_ax**2)

    m, ix, iy = spheroid(hull.rigid_body_density)
    M_RB, I_o = _rigid_body(m, hull.r_g, np.diag([ix, iy, iy]))
    mf, ixf, iyf = spheroid(hull.added_mass_density)
    e = math.sqrt(1 - (b_ax / a_ax) ** 2)
    L_e = math.log((1 + e) / (1 - e))
    alpha0 = 2 * (1 - e * e) / e**3 * (L_e / 2 - e)
    beta0 = 1 / e**2 - (1 - e * e) / (2 * e**3) * L_e
    k_rot = e**4 * (beta0 - alpha0) / ((2 - e * e) * (2 * e * e - (2 - e * e) * (beta0 - alpha0)))
    M_A = np.diag([mf * alpha0 / (2 - alpha0), mf * beta0 / (2 - beta0), mf * beta0 / (2 - beta0),
                   hull.roll_added_inertia_ratio * ixf, k_rot * iyf, k_rot * iyf])
    # C_A = m2c(M_A, nu_r), the listed entries zeroed, applied to nu_r.
    C_A = np.zeros((6, 6))
    C_A[:3, 3:] = -skew(M_A[:3] @ nu_r)
    C_A[3:, :3] = -skew(M_A[:3] @ nu_r)
    C_A[3:, 3:] = -skew(M_A[3:] @ nu_r)
    for i, j in hull.coriolis_zeroed:
        C_A[i - 1, j - 1] = 0.0
    M = M_RB + M_A
    W = m * env.g
    lever = hull.r_g[2] - hull.r_b[2]
    D = np.diag([M[0, 0] / dmp.surge_time_constant, M[1, 1] / dmp.sway_time_constant,
                 M[2, 2] / dmp.sway_time_constant,
                 2 * dmp.roll_damping_ratio * math.sqrt(W * lever / M[3, 3]) * M[3, 3],
                 2 * dmp.pitch_damping_ratio * math.sqrt(W * lever / M[4, 4]) * M[4, 4],
                 M[5, 5] / dmp.yaw_time_constant])
    ug2 = nu[0] + nu[1] ** 2
    D[0, 0] *= math.exp(-dmp.surge_fade_rate * math.sqrt(ug2)) if ug2 > 0 else 1.0
    tau = -_rigid_body_coriolis(m, hull.r_g, I_o, nu) - C_A @ nu_r - D @ nu_r
    # Hull lift and drag (forceLiftDrag).
    S = ld.planform_ratio * hull.length * hull.diameter
    AR = hull.diameter**2 / S
    alpha = math.atan2(nu_r[2], nu_r[0])
    CL = math.pi * AR / (1 + math.sqrt(1 + (AR / 2) ** 2)) * alpha
    CD = ld.drag_coefficient * math.pi * b_ax**2 / S + CL**2 / (math.pi * ld.oswald_efficiency * AR)
    q = 0.5 * env.rho * (nu_r[:3] @ nu_r[:3]) * S
    rot = np.array([[math.cos(alpha), -math.sin(alpha)], [math.sin(alpha), math.cos(alpha)]])
    tau[[0, 2]] += rot @ np.array([-q * CD, -q * CL])
    # Cross-flow of a cylinder (crossFlowDrag 'cylinder').
    Re = math.hypot(nu_r[1], nu_r[2]) * hull.length / cf.kinematic_viscosity
    kappa_table = cf.kappa_subcritical if Re < cf.critical_reynolds else cf.kappa_supercritical
    Cd = _interp(cf.cd_reynolds, cf.cd_values, Re) * _interp(cf.kappa_aspect, kappa_table, hull.length / hull.diameter)
    dx = hull.length / cf.strips
    for k in range(cf.strips + 1):
        x = -hull.length / 2 + k * dx
        c = 0.5 * cf.density * hull.diameter * Cd * dx
        Yh = -c * abs(nu_r[1] + x * nu_r[5]) * (nu_r[1] + x * nu_r[5])
        Zh = -c * abs(nu_r[2] + x * nu_r[4]) * (nu_r[2] + x * nu_r[4])
        tau += np.array([0.0, Yh, Zh, 0.0, x * Zh, x * Yh])
    tau += _restoring_tau(W, hull.buoyancy_ratio * W, hull.r_g, hull.r_b, R)
    return M, M_A, tau


#: The statement of each form it states, by the form's key (hybridauv.vehicle.forms).
_MODELS = {"matrix": _matrix_model, "torpedo": _torpedo_model}


def plant_rhs_reference(vehicle, x, cmd, current_ned) -> np.ndarray:
    """x_dot of the plant (x = [eta, nu, actuator states]) from the validated ``vehicle``.

    Parameters
    ----------
    vehicle : a matrix- or torpedo-form vehicle (ValueError for another form)
    x : (12 + n_act,) float64, state (m, rad, m/s, rad/s, actuator units)
    cmd : (n_act,) float64, actuator commands (clamped to the actuators' limits)
    current_ned : (3,) float64, ocean current in NED, m/s
    """
    model = _MODELS.get(form_module(vehicle).FORM)
    if model is None:
        raise ValueError(f"the numpy reference states the matrix and torpedo forms; vehicle '{vehicle.name}' "
                         f"is in {vehicle.form} form")
    x = np.asarray(x, dtype=float)
    eta, nu, states = x[ETA_START:NU_START], x[NU_START:ACTUATORS_START], x[ACTUATORS_START:]
    R = rotation(eta)
    vc = R.T @ np.asarray(current_ned, dtype=float)
    nu_r = nu - np.concatenate([vc, np.zeros(3)])
    M, M_A, tau = model(vehicle, nu, nu_r, R)
    tau += actuator_tau(vehicle, states, nu_r)
    tau -= M_A[:, :3] @ np.cross(nu[3:], vc)
    nu_dot = np.linalg.solve(M, tau)
    _eta_dot = np.concatenate([R @ nu[:3], attitude_transform(eta) @ nu[3:]])
    return np.concatenate([_eta_dot, nu_dot, _actuator_rates(vehicle, states, cmd)])


def _limits(a) -> tuple[float, float]:
    """(command limit, rate limit) of an actuator in its command units (per s)."""
    if isinstance(a, Propeller):
        return a.rpm_limit, a.rpm_rate_limit
    if isinstance(a, TunnelThruster):
        return a.max_thrust, a.thrust_rate_limit
    return math.radians(a.angle_limit_deg), math.radians(a.rate_limit_deg_s)


def _actuator_rates(vehicle, states, cmd) -> np.ndarray:
    rates = np.zeros(len(vehicle.actuators))
    for j, a in enumerate(vehicle.actuators):
        limit, rate = _limits(a)
        if a.time_constant > 0:
            rates[j] = np.clip((np.clip(cmd[j], -limit, limit) - states[j]) / a.time_constant, -rate, rate)
    return rates


def rk4_step_reference(vehicle, x, cmd, current_ned, h) -> np.ndarray:
    """One RK4 step with the numpy right-hand side (instantaneous actuators take the command)."""
    x = np.array(x, dtype=float)
    for j, a in enumerate(vehicle.actuators):
        if a.time_constant <= 0:
            limit = _limits(a)[0]
            x[ACTUATORS_START + j] = np.clip(cmd[j], -limit, limit)
    k1 = plant_rhs_reference(vehicle, x, cmd, current_ned)
    k2 = plant_rhs_reference(vehicle, x + 0.5 * h * k1, cmd, current_ned)
    k3 = plant_rhs_reference(vehicle, x + 0.5 * h * k2, cmd, current_ned)
    k4 = plant_rhs_reference(vehicle, x + h * k3, cmd, current_ned)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
