"""The rigid body, shared by every vehicle form: skew, M_RB, C_RB(nu) nu and g(eta).

Fossen (2021), Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed.:
eq. 3.44 (M_RB about CO), 3.57 (C_RB, the form independent of linear velocity), 4.6
(g(eta)); the paper's eq. 8 (M) and 9 (C_RB + C_RB^T = 0). Body frame about CO, SI units.
A form module builds its :class:`RigidBodyArrays` with :func:`build_rigid_body`; the
plant applies these pieces for every form.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..core.errors import ConfigError
from ..core.kernels import hot_kernel

__all__ = ["RigidBodyArrays", "skew", "inertia_about_co", "rigid_body_mass_matrix",
           "MAX_WEIGHT_BUOYANCY_RATIO", "build_rigid_body", "coriolis_rigid_body_matrix"]


class RigidBodyArrays(NamedTuple):
    """Mass properties and hydrostatics of a vehicle as kernel-ready arrays (SI, about CO)."""

    M_RB: np.ndarray  # (6,6) rigid-body mass matrix, kg / kg m / kg m^2
    M_A: np.ndarray  # (6,6) added mass (kg ...); its current term is the plant's
    M_inv: np.ndarray  # (6,6) inverse of M_RB + M_A
    mass: float  # kg
    r_g: np.ndarray  # (3,) m, centre of gravity
    r_b: np.ndarray  # (3,) m, centre of buoyancy
    inertia_co: np.ndarray  # (3,3) kg m^2 about CO
    weight: float  # N
    buoyancy: float  # N


def skew(a) -> np.ndarray:
    """S(a) (3,3) with S(a) b = a x b (Fossen 2021, eq. 2.10)."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def inertia_about_co(mass: float, r_g, inertia_cg) -> np.ndarray:
    """Inertia dyadic about CO from the one about CG (parallel-axis theorem), kg m^2."""
    S = skew(np.asarray(r_g, dtype=float))
    return np.asarray(inertia_cg, dtype=float) - mass * S @ S


def rigid_body_mass_matrix(mass: float, r_g, inertia_co) -> np.ndarray:
    """M_RB about CO (Fossen 2021, eq. 3.44), kg and kg m^2; ``inertia_co`` about CO."""
    S = skew(np.asarray(r_g, dtype=float))
    M = np.zeros((6, 6))
    M[:3, :3] = mass * np.eye(3)
    M[:3, 3:] = -mass * S
    M[3:, :3] = mass * S
    M[3:, 3:] = np.asarray(inertia_co, dtype=float)
    return M


#: Largest ratio of weight to buoyancy (either way) of a vehicle: real AUVs are within a
#: few per cent of neutral; a factor 10 leaves room for deliberately heavy or light test
#: vehicles (half the buoyancy lost) and refuses a mass or volume off by orders of magnitude.
MAX_WEIGHT_BUOYANCY_RATIO = 10.0


def build_rigid_body(name: str, mass: float, r_g, r_b, inertia_co, weight: float, buoyancy: float,
                     M_A: np.ndarray) -> RigidBodyArrays:
    """:class:`RigidBodyArrays`; refuses an M = M_RB + M_A that is not positive definite, and
    a weight and buoyancy further apart than :data:`MAX_WEIGHT_BUOYANCY_RATIO` (a mass or a
    volume in the wrong unit: its runs can only sink or fly out of the water)."""
    ratio = float(weight) / float(buoyancy)
    if not 1.0 / MAX_WEIGHT_BUOYANCY_RATIO <= ratio <= MAX_WEIGHT_BUOYANCY_RATIO:
        raise ConfigError(f"vehicle '{name}': weight {weight:.4g} N (mass {mass:.4g} kg) and buoyancy {buoyancy:.4g} N "
                          f"differ by a factor {max(ratio, 1.0 / ratio):.3g}; they must be within a factor "
                          f"{MAX_WEIGHT_BUOYANCY_RATIO:g} of each other (an AUV is near neutral: check the units of "
                          f"the mass and of the displaced volume)")
    M_RB = rigid_body_mass_matrix(mass, r_g, inertia_co)
    M_A = np.asarray(M_A, dtype=float)
    M = M_RB + M_A
    eig = np.linalg.eigvalsh(0.5 * (M + M.T))
    if eig.min() <= 0.0:
        raise ConfigError(f"vehicle '{name}': M = M_RB + M_A is not positive definite (eigenvalues {eig.tolist()})")
    return RigidBodyArrays(M_RB=M_RB, M_A=M_A, M_inv=np.linalg.inv(M), mass=float(mass),
                           r_g=np.asarray(r_g, dtype=float), r_b=np.asarray(r_b, dtype=float),
                           inertia_co=M_RB[3:, 3:].copy(), weight=float(weight), buoyancy=float(buoyancy))


def coriolis_rigid_body_matrix(body: RigidBodyArrays, nu) -> np.ndarray:
    """C_RB(nu) (6,6) in the form independent of linear velocity (Fossen 2021, eq. 3.57)."""
    w = np.asarray(nu, dtype=float)[3:]
    m, rg = body.mass, body.r_g
    C = np.zeros((6, 6))
    C[:3, :3] = m * skew(w)
    C[:3, 3:] = -m * skew(w) @ skew(rg)
    C[3:, :3] = m * skew(rg) @ skew(w)
    C[3:, 3:] = -skew(body.inertia_co @ w)
    return C


@hot_kernel
def _cross3(a0, a1, a2, b0, b1, b2):
    """a x b of two 3-vectors given by components."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@hot_kernel
def _coriolis_rigid_body_times_nu(body, nu, out):
    """C_RB(nu) nu (Fossen 2021, eq. 3.57) into ``out`` (6,).

    out[:3] = m [w x v + w x (w x r_g)],  out[3:] = m r_g x (w x v) + w x (I_o w).
    """
    m = body.mass
    u, v, w, p, q, r = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    rg = body.r_g
    I = body.inertia_co
    wv0, wv1, wv2 = _cross3(p, q, r, u, v, w)
    wr0, wr1, wr2 = _cross3(p, q, r, rg[0], rg[1], rg[2])
    wwr0, wwr1, wwr2 = _cross3(p, q, r, wr0, wr1, wr2)
    out[0] = m * (wv0 + wwr0)
    out[1] = m * (wv1 + wwr1)
    out[2] = m * (wv2 + wwr2)
    a0, a1, a2 = _cross3(rg[0], rg[1], rg[2], wv0, wv1, wv2)
    Iw0 = I[0, 0] * p + I[0, 1] * q + I[0, 2] * r
    Iw1 = I[1, 0] * p + I[1, 1] * q + I[1, 2] * r
    Iw2 = I[2, 0] * p + I[2, 1] * q + I[2, 2] * r
    b0, b1, b2 = _cross3(p, q, r, Iw0, Iw1, Iw2)
    out[3] = m * a0 + b0
    out[4] = m * a1 + b1
    out[5] = m * a2 + b2


@hot_kernel
def _restoring_forces(body, eta, out):
    """g(eta): gravity and buoyancy in the body frame (Fossen 2021, eq. 4.6), into ``out``.

    Enters eq. 7 on the left-hand side (tau = ... + g).
    """
    W, B = body.weight, body.buoyancy
    rg, rb = body.r_g, body.r_b
    sphi, cphi = math.sin(eta[3]), math.cos(eta[3])
    sth, cth = math.sin(eta[4]), math.cos(eta[4])
    out[0] = (W - B) * sth
    out[1] = -(W - B) * cth * sphi
    out[2] = -(W - B) * cth * cphi
    out[3] = -(rg[1] * W - rb[1] * B) * cth * cphi + (rg[2] * W - rb[2] * B) * cth * sphi
    out[4] = (rg[2] * W - rb[2] * B) * sth + (rg[0] * W - rb[0] * B) * cth * cphi
    out[5] = -(rg[0] * W - rb[0] * B) * cth * sphi - (rg[1] * W - rb[1] * B) * sth
