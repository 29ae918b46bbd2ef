"""Rigid-body and hydrodynamic model of a vehicle in matrix form (paper eq. 7-10).

    M nu_dot + C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r + g(eta) = tau        (eq. 7)

with M = M_RB + M_A symmetric positive definite (eq. 8 in its general, non-diagonal form),
C_RB and C_A in their skew-symmetric forms (eq. 9, 10: C + C^T = 0), damping made of
linear, quadratic, strip-theory cross-flow and hull-lift terms, and restoring forces from
weight and buoyancy. References: Fossen (2021), Handbook of Marine Craft Hydrodynamics
and Motion Control, 2nd ed., eq. 3.44 (M_RB), 3.57 (C_RB), 6.43 (C_A), 4.6 (g), 6.130
(cross-flow).

This is the matrix form's module (schema :class:`~hybridauv.vehicle.params.Vehicle`): it
builds :class:`MatrixHydro` with :func:`build_matrix` and its kernel :func:`_matrix_forces`
adds -C_A nu_r - D nu_r; the rigid body (M_RB, C_RB, g) is
:mod:`hybridauv.vehicle.rigid_body`'s.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..core.kernels import hot_kernel
from .params import Vehicle
from .rigid_body import (
    RigidBodyArrays,
    build_rigid_body,
    coriolis_rigid_body_matrix,
    _cross3,
    inertia_about_co,
    skew,
)
from .terms import TERM_DAMPING

__all__ = ["FORM", "PERTURBABLE", "SCRATCH_SIZE", "Schema", "MatrixHydro", "HydroArrays", "build_matrix",
           "matrices", "coriolis_added_mass_matrix", "coriolis_matrix"]

#: The file's ``form`` key of this form (a file without the key is in this form).
FORM = "matrix"
#: Capability flag: the Monte Carlo perturbations are defined on this form's keys. M, C(nu)
#: and D(nu) exist as matrices (eq. 16's margin): :func:`matrices`.
PERTURBABLE = True
#: Length of the scratch array ``z`` its force kernel uses (none).
SCRATCH_SIZE = 0
Schema = Vehicle


class MatrixHydro(NamedTuple):
    """Hydrodynamic arrays of the matrix form (SI; body frame about CO)."""

    M_A: np.ndarray  # (6,6) added mass
    munk_factor: float  # scale of the Munk moment v x (A11 v) (1 = full C_A)
    D_lin: np.ndarray  # (6,6)
    D_quad: np.ndarray  # (6,)
    strip_x: np.ndarray  # (n,) m, cross-flow strip centres
    strip_coef: np.ndarray  # (n,) kg/m: 0.5 rho cd D dx
    lift_coef: float  # kg/m: 0.5 rho S cl_alpha
    lift_x: float  # m, hull-lift centre of pressure


HydroArrays = MatrixHydro


def build_matrix(vehicle: Vehicle) -> tuple[RigidBodyArrays, MatrixHydro]:
    """Rigid-body and hydrodynamic arrays of a validated matrix-form vehicle."""
    env, rb, dmp = vehicle.environment, vehicle.rigid_body, vehicle.damping
    M_A = vehicle.added_mass.as_array()
    body = build_rigid_body(vehicle.name, rb.mass, rb.r_g, rb.r_b, inertia_about_co(rb.mass, rb.r_g, rb.inertia_cg),
                            rb.mass * env.g, env.rho * env.g * rb.displaced_volume, M_A)
    if dmp.crossflow is not None:
        cf = dmp.crossflow
        edges = np.linspace(cf.x_aft, cf.x_fore, cf.strips + 1)
        dx = np.diff(edges)
        strip_x = 0.5 * (edges[1:] + edges[:-1])
        strip_coef = 0.5 * env.rho * cf.cd * cf.diameter * dx
    else:
        strip_x = np.zeros(0)
        strip_coef = np.zeros(0)
    if dmp.hull_lift is not None:
        lift_coef = 0.5 * env.rho * dmp.hull_lift.area * dmp.hull_lift.cl_alpha
        lift_x = dmp.hull_lift.x_cp
    else:
        lift_coef, lift_x = 0.0, 0.0
    hydro = MatrixHydro(M_A=M_A, munk_factor=float(vehicle.added_mass.munk_moment_factor), D_lin=dmp.linear_array(),
                        D_quad=np.asarray(dmp.quadratic, dtype=float), strip_x=strip_x, strip_coef=strip_coef,
                        lift_coef=float(lift_coef), lift_x=float(lift_x))
    return body, hydro


build = build_matrix


def matrices(vehicle: Vehicle):
    """The form's matrices capability (eq. 16's margin, :mod:`hybridauv.vehicle.forms`):
    (RigidBodyArrays, MatrixHydro, damping) with ``damping(hydro, nu_r, out)`` the viscous
    forces, :func:`_damping_forces` (defined below)."""
    body, hydro = build_matrix(vehicle)
    return body, hydro, _damping_forces


@hot_kernel
def _added_mass_momentum(M_A, nu_r):
    """(a, b) = (M_A[:3] nu_r, M_A[3:] nu_r) as six components: the fluid's momentum."""
    a0 = a1 = a2 = b0 = b1 = b2 = 0.0
    for j in range(6):
        a0 += M_A[0, j] * nu_r[j]
        a1 += M_A[1, j] * nu_r[j]
        a2 += M_A[2, j] * nu_r[j]
        b0 += M_A[3, j] * nu_r[j]
        b1 += M_A[4, j] * nu_r[j]
        b2 += M_A[5, j] * nu_r[j]
    return a0, a1, a2, b0, b1, b2


@hot_kernel
def _coriolis_added_mass_times_nu(M_A, munk_factor, nu_r, out):
    """C_A(nu_r) nu_r (Fossen 2021, eq. 6.43), with the Munk moment scaled by ``munk_factor``.

    With a = A11 v + A12 w and b = A21 v + A22 w:  out[:3] = w x a,
    out[3:] = v x a + w x b - (1 - munk_factor) v x (A11 v).
    """
    a0, a1, a2, b0, b1, b2 = _added_mass_momentum(M_A, nu_r)
    u, v, w, p, q, r = nu_r[0], nu_r[1], nu_r[2], nu_r[3], nu_r[4], nu_r[5]
    c0, c1, c2 = _cross3(p, q, r, a0, a1, a2)
    out[0], out[1], out[2] = c0, c1, c2
    k = 1.0 - munk_factor
    if k != 0.0:
        # Remove part of the Munk moment: a -> a - k A11 v in the moment rows only.
        a0 -= k * (M_A[0, 0] * u + M_A[0, 1] * v + M_A[0, 2] * w)
        a1 -= k * (M_A[1, 0] * u + M_A[1, 1] * v + M_A[1, 2] * w)
        a2 -= k * (M_A[2, 0] * u + M_A[2, 1] * v + M_A[2, 2] * w)
    d0, d1, d2 = _cross3(u, v, w, a0, a1, a2)
    e0, e1, e2 = _cross3(p, q, r, b0, b1, b2)
    out[3], out[4], out[5] = d0 + e0, d1 + e1, d2 + e2


@hot_kernel
def _damping_forces(hydro, nu_r, out):
    """Viscous forces (they are -D(nu_r) nu_r of eq. 7), N and N m, written into ``out``.

    Linear and quadratic damping, cross-flow drag by strip theory (Fossen 2021, eq. 6.130,
    with the combined transverse speed of an axisymmetric strip) and linearised slender-body
    hull lift Z = -1/2 rho S C_La |u| w, Y = -1/2 rho S C_La |u| v at x_cp.
    """
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += hydro.D_lin[i, j] * nu_r[j]
        out[i] = -acc - hydro.D_quad[i] * abs(nu_r[i]) * nu_r[i]
    u, v, w, q, r = nu_r[0], nu_r[1], nu_r[2], nu_r[4], nu_r[5]
    # Local accumulators: the compiler cannot prove ``out`` does not alias the strip arrays.
    Y = Z = Mm = N = 0.0
    xs, cs = hydro.strip_x, hydro.strip_coef
    for k in range(xs.shape[0]):
        x = xs[k]
        vn = v + x * r
        wn = w - x * q
        c = cs[k] * math.sqrt(vn * vn + wn * wn)
        Y -= c * vn
        Z -= c * wn
        Mm += x * c * wn
        N -= x * c * vn
    if hydro.lift_coef > 0.0:
        fy = -hydro.lift_coef * abs(u) * v
        fz = -hydro.lift_coef * abs(u) * w
        Y += fy
        Z += fz
        Mm -= hydro.lift_x * fz
        N += hydro.lift_x * fy
    out[1] += Y
    out[2] += Z
    out[4] += Mm
    out[5] += N


def coriolis_added_mass_matrix(hydro: MatrixHydro, nu_r) -> np.ndarray:
    """C_A(nu_r) (6,6) of the matrix form (Fossen 2021, eq. 6.43; the paper's eq. 10), with the
    Munk moment scaled by ``munk_factor``; skew-symmetric when it is kept in full."""
    nu_r = np.asarray(nu_r, dtype=float)
    a = hydro.M_A[:3] @ nu_r
    b = hydro.M_A[3:] @ nu_r
    a_moment = a - (1.0 - hydro.munk_factor) * hydro.M_A[:3, :3] @ nu_r[:3]
    C_A = np.zeros((6, 6))
    C_A[:3, 3:] = -skew(a)
    C_A[3:, :3] = -skew(a_moment)
    C_A[3:, 3:] = -skew(b)
    return C_A


def coriolis_matrix(body: RigidBodyArrays, hydro: MatrixHydro, nu, nu_r=None) -> np.ndarray:
    """C(nu) = C_RB(nu) + C_A(nu_r) as a 6x6 matrix (eq. 9-10; for tests and eq. 16)."""
    nu = np.asarray(nu, dtype=float)
    nu_r = nu if nu_r is None else np.asarray(nu_r, dtype=float)
    return coriolis_rigid_body_matrix(body, nu) + coriolis_added_mass_matrix(hydro, nu_r)


@hot_kernel
def _matrix_forces(hydro, nu, nu_r, states, terms, z, f, out):
    """The matrix form's hydrodynamic forces, added to ``out`` (form-kernel interface).

    -C_A(nu_r) nu_r always; the damping of :func:`_damping_forces` with TERM_DAMPING.
    ``states`` and ``z`` are unused (the interface of every form).
    """
    _coriolis_added_mass_times_nu(hydro.M_A, hydro.munk_factor, nu_r, f)
    for i in range(6):
        out[i] -= f[i]
    if terms & TERM_DAMPING:
        _damping_forces(hydro, nu_r, f)
        for i in range(6):
            out[i] += f[i]


forces = _matrix_forces
