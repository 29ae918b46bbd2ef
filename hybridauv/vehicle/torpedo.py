"""Vehicles in the *torpedo form*: the slender-AUV model of Fossen's MSS ``remus100.m``.

A form for a torpedo-shaped AUV described the way MSS describes REMUS 100 (T. I. Fossen,
MSS toolbox ``CRAFT/AUV/models/remus100.m``, revision 2025-06-09; Fossen 2021, ch. 8;
read for its equations, no code reused). The file gives the physical parameters; this
module builds every term from them as that model does:

- rigid body: a prolate spheroid with semi-axes a = s L/2, b = s D/2 (``spheroid_scale``
  s) of density ``rigid_body_density``: m = 4/3 pi rho a b^2, I_x = 2/5 m b^2,
  I_y = I_z = 1/5 m (a^2 + b^2) about CG, moved to CO (Fossen 2021, eq. 3.44); W = m g,
  B = ``buoyancy_ratio`` W;
- added mass: Lamb's k-factors of the spheroid (Imlay 1961; Fossen 2021 sec. 8.4.2) at
  ``added_mass_density``, roll A44 = ``roll_added_inertia_ratio`` I_x;
- C_A(nu_r) of that diagonal M_A (Fossen 2021, eq. 6.43) with the listed entries
  ``coriolis_zeroed`` set to zero (MSS removes the Munk moment this way), applied to nu_r;
- linear damping D = diag(M11/T1, M22/T2, M33/T2, 2 zeta4 w4 M44, 2 zeta5 w5 M55, M66/T6)
  with w4,5 = sqrt(W (z_g - z_b) / M44,55); D11 faded by exp(-c U_g) with MSS's
  U_g = sqrt(u + v^2) (its exponent-1 typo; taken as 0 where u + v^2 < 0, where MSS's value
  is complex);
- hull lift and drag (MSS ``forceLiftDrag``): alpha = atan2(w_r, u_r), C_L = C_La alpha with
  C_La = pi AR / (1 + sqrt(1 + (AR/2)^2)), AR = D^2 / S, S = ``planform_ratio`` L D,
  C_D = C_D0 + C_L^2 / (pi e AR), C_D0 = Cd pi b^2 / S; drag and lift rotated from the flow
  axes into x and z;
- cross-flow drag (MSS ``crossFlowDrag(..., 'cylinder')``): ``strips`` + 1 points
  x = -L/2 .. L/2 spaced L/strips, each weighted L/strips; one 2-D coefficient
  Cd(Re) kappa(L/D, Re) with Re = sqrt(v_r^2 + w_r^2) L / nu (the tables of the file;
  kappa from the subcritical table below ``critical_reynolds``, the supercritical one
  above); Y = -sum c |v + x r| (v + x r), Z = -sum c |w + x q| (w + x q),
  M = -sum c x |w + x q| (w + x q), N = -sum c x |v + x r| (v + x r), c = rho/2 D Cd dx.

Actuators are the usual actuator kinds (``linear_fin`` and ``propeller`` with
``inflow = "speed"`` reproduce MSS's fins and propeller). Kernel arrays:
:class:`TorpedoHydro`, built by :func:`build_torpedo`.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, NamedTuple

import numpy as np
from pydantic import Field, field_validator, model_validator

from ..core.config import FrozenModel, NonNegative, Positive, Vec3
from ..core.kernels import hot_kernel
from .actuator_schema import Actuator
from .dynamics import _added_mass_momentum
from .params import VehicleBase
from .rigid_body import RigidBodyArrays, build_rigid_body, inertia_about_co
from .spheroid import lamb_k_factors
from .terms import TERM_DAMPING

__all__ = ["FORM", "PERTURBABLE", "SCRATCH_SIZE", "TorpedoHull", "TorpedoDamping", "TorpedoLiftDrag",
           "TorpedoCrossFlow", "TorpedoVehicle", "Schema", "TorpedoHydro", "HydroArrays",
           "spheroid_semi_axes", "spheroid_mass_inertia", "spheroid_added_mass", "build_torpedo"]

#: The file's ``form`` key of this form.
FORM = "torpedo"
#: Capability flag: Monte Carlo perturbations are defined on the matrix form's keys. No
#: ``matrices`` (eq. 16's margin needs M, C(nu), D(nu) as matrices of the matrix form).
PERTURBABLE = False
#: Length of the scratch array ``z`` its force kernel uses (none).
SCRATCH_SIZE = 0


class TorpedoHull(FrozenModel):
    """Hull of a torpedo-form vehicle: the spheroid and what its added mass keeps."""

    length: Positive  # m, L
    diameter: Positive  # m, D
    spheroid_scale: Positive = 1.0  # a = s L/2, b = s D/2 (MSS: 1.0096, so that m = 31.9 kg)
    rigid_body_density: Positive  # kg/m^3, density of the spheroid giving m
    added_mass_density: Positive  # kg/m^3, density in the added-mass formulas
    r_g: Vec3  # m, CG relative to CO
    r_b: Vec3 = (0.0, 0.0, 0.0)  # m, CB relative to CO
    buoyancy_ratio: Positive = 1.0  # B / W
    roll_added_inertia_ratio: NonNegative = 0.0  # A44 / I_x
    #: 1-based (row, column) entries of C_A(nu_r) set to zero.
    coriolis_zeroed: tuple[tuple[int, int], ...] = ()

    @field_validator("coriolis_zeroed")
    @classmethod
    def _entries(cls, value):
        for i, j in value:
            if not (1 <= i <= 6 and 1 <= j <= 6):
                raise ValueError(f"entry ({i}, {j}): rows and columns are 1..6")
        return value

    @model_validator(mode="after")
    def _slender(self):
        if self.length <= self.diameter:
            raise ValueError(f"length ({self.length}) must exceed the diameter ({self.diameter}): a prolate spheroid")
        return self


class TorpedoDamping(FrozenModel):
    """Linear damping from time constants and damping ratios (MSS ``Dmtrx``), and its fade."""

    surge_time_constant: Positive  # s, T1
    sway_time_constant: Positive  # s, T2 (heave uses it too)
    yaw_time_constant: Positive  # s, T6
    roll_damping_ratio: NonNegative  # zeta4
    pitch_damping_ratio: NonNegative  # zeta5
    surge_fade_rate: NonNegative = 0.0  # s/m: D11 exp(-c U_g)


class TorpedoLiftDrag(FrozenModel):
    """Hull lift and drag (MSS ``forceLiftDrag``)."""

    planform_ratio: Positive  # S = ratio L D
    drag_coefficient: NonNegative  # Cd on the frontal area pi b^2
    oswald_efficiency: Positive  # e of the induced drag


class TorpedoCrossFlow(FrozenModel):
    """Cross-flow drag of a cylinder by strips (MSS ``crossFlowDrag``, 'cylinder' model)."""

    density: Positive  # kg/m^3
    strips: Annotated[int, Field(ge=2, le=400)] = 20
    kinematic_viscosity: Positive = 1.0e-6  # m^2/s
    critical_reynolds: Positive = 2.0e5  # kappa table switch
    cd_reynolds: tuple[float, ...]  # Re of the 2-D cylinder drag table (increasing)
    cd_values: tuple[float, ...]  # 2-D drag coefficient at those Re
    kappa_aspect: tuple[float, ...]  # L/D of the finite-length factor tables (increasing)
    kappa_subcritical: tuple[float, ...]
    kappa_supercritical: tuple[float, ...]

    @model_validator(mode="after")
    def _tables(self):
        for xs, ys, what in ((self.cd_reynolds, self.cd_values, "cd_values"),
                             (self.kappa_aspect, self.kappa_subcritical, "kappa_subcritical"),
                             (self.kappa_aspect, self.kappa_supercritical, "kappa_supercritical")):
            if len(xs) != len(ys) or len(xs) < 2:
                raise ValueError(f"{what}: needs as many values ({len(ys)}) as abscissae ({len(xs)}), at least 2")
            if any(b <= a for a, b in zip(xs, xs[1:])):
                raise ValueError(f"the abscissae of {what} must increase")
        return self


class TorpedoVehicle(VehicleBase):
    """A vehicle in torpedo form (file key ``form = "torpedo"``)."""

    form: Literal["torpedo"]
    hull: TorpedoHull
    damping: TorpedoDamping
    lift_drag: TorpedoLiftDrag
    crossflow: TorpedoCrossFlow
    actuators: tuple[Actuator, ...]


Schema = TorpedoVehicle


class TorpedoHydro(NamedTuple):
    """Kernel arrays of the torpedo form (SI)."""

    M_A: np.ndarray  # (6,6) added mass
    coriolis_keep: np.ndarray  # (6,6) 1 = entry of C_A kept, 0 = zeroed
    D_lin: np.ndarray  # (6,) linear damping diagonal
    surge_fade_rate: float  # s/m
    lift_q_area: float  # rho/2 S, kg/m
    lift_slope: float  # C_La, 1/rad
    drag_zero: float  # C_D0
    induced_drag: float  # 1 / (pi e AR)
    strip_x: np.ndarray  # (n,) m
    strip_coef: np.ndarray  # (n,) kg/m: rho/2 D dx (times Cd kappa at run time)
    reynolds_per_speed: float  # s/m: L / nu
    critical_reynolds: float
    cd_reynolds: np.ndarray  # (k,)
    cd_values: np.ndarray  # (k,)
    kappa_subcritical: float  # at this vehicle's L/D
    kappa_supercritical: float


HydroArrays = TorpedoHydro


def spheroid_semi_axes(hull: TorpedoHull) -> tuple[float, float]:
    """(a, b), m."""
    return hull.spheroid_scale * hull.length / 2.0, hull.spheroid_scale * hull.diameter / 2.0


def spheroid_mass_inertia(a: float, b: float, rho: float) -> tuple[float, np.ndarray]:
    """Mass (kg) and inertia about CG (kg m^2) of a uniform prolate spheroid."""
    m = 4.0 / 3.0 * math.pi * rho * a * b * b
    ix, iy = 0.4 * m * b * b, 0.2 * m * (a * a + b * b)
    return m, np.diag([ix, iy, iy])


def spheroid_added_mass(a: float, b: float, rho: float, roll_ratio: float) -> np.ndarray:
    """Diagonal M_A (6,6) of a prolate spheroid by Lamb's k-factors (Imlay 1961).

    diag(k1 m, k2 m, k2 m, r44 I_x, k' I_y, k' I_y) with m, I_x, I_y of the spheroid of
    fluid at ``rho`` (MSS ``imlay61.m``; Fossen 2021 sec. 8.4.2).
    """
    m, inertia = spheroid_mass_inertia(a, b, rho)
    k1, k2, k_rot = lamb_k_factors(2.0 * a, 2.0 * b)
    ix, iy = inertia[0, 0], inertia[1, 1]
    return np.diag([m * k1, m * k2, m * k2, roll_ratio * ix, k_rot * iy, k_rot * iy])


def build_torpedo(vehicle: TorpedoVehicle) -> tuple[RigidBodyArrays, TorpedoHydro]:
    """Rigid-body and kernel arrays of a validated torpedo-form vehicle."""
    env, hull, dmp, ld, cf = vehicle.environment, vehicle.hull, vehicle.damping, vehicle.lift_drag, vehicle.crossflow
    a, b = spheroid_semi_axes(hull)
    mass, inertia_cg = spheroid_mass_inertia(a, b, hull.rigid_body_density)
    M_A = spheroid_added_mass(a, b, hull.added_mass_density, hull.roll_added_inertia_ratio)
    weight = mass * env.g
    body = build_rigid_body(vehicle.name, mass, hull.r_g, hull.r_b, inertia_about_co(mass, hull.r_g, inertia_cg),
                            weight, hull.buoyancy_ratio * weight, M_A)
    M = body.M_RB + M_A
    lever = hull.r_g[2] - hull.r_b[2]
    w4 = math.sqrt(max(weight * lever / M[3, 3], 0.0))
    w5 = math.sqrt(max(weight * lever / M[4, 4], 0.0))
    D_lin = np.array([M[0, 0] / dmp.surge_time_constant, M[1, 1] / dmp.sway_time_constant,
                      M[2, 2] / dmp.sway_time_constant, 2.0 * dmp.roll_damping_ratio * w4 * M[3, 3],
                      2.0 * dmp.pitch_damping_ratio * w5 * M[4, 4], M[5, 5] / dmp.yaw_time_constant])
    keep = np.ones((6, 6))
    for i, j in hull.coriolis_zeroed:
        keep[i - 1, j - 1] = 0.0
    S = ld.planform_ratio * hull.length * hull.diameter
    aspect = hull.diameter**2 / S
    dx = hull.length / cf.strips
    strip_x = -hull.length / 2.0 + dx * np.arange(cf.strips + 1)
    ratio = hull.length / hull.diameter
    kappa = [float(np.interp(ratio, cf.kappa_aspect, t)) for t in (cf.kappa_subcritical, cf.kappa_supercritical)]
    hydro = TorpedoHydro(
        M_A=M_A,
        coriolis_keep=keep,
        D_lin=D_lin,
        surge_fade_rate=float(dmp.surge_fade_rate),
        lift_q_area=0.5 * env.rho * S,
        lift_slope=math.pi * aspect / (1.0 + math.sqrt(1.0 + (aspect / 2.0) ** 2)),
        drag_zero=ld.drag_coefficient * math.pi * b * b / S,
        induced_drag=1.0 / (math.pi * ld.oswald_efficiency * aspect),
        strip_x=strip_x,
        strip_coef=np.full(strip_x.shape, 0.5 * cf.density * hull.diameter * dx),
        reynolds_per_speed=hull.length / cf.kinematic_viscosity,
        critical_reynolds=float(cf.critical_reynolds),
        cd_reynolds=np.asarray(cf.cd_reynolds, dtype=float),
        cd_values=np.asarray(cf.cd_values, dtype=float),
        kappa_subcritical=kappa[0],
        kappa_supercritical=kappa[1],
    )
    return body, hydro


build = build_torpedo


@hot_kernel
def _interp_clamped(xs, ys, x):
    """Linear interpolation in a table, held at the end values outside it."""
    n = xs.shape[0]
    if x <= xs[0]:
        return ys[0]
    if x >= xs[n - 1]:
        return ys[n - 1]
    k = 1
    while xs[k] < x:
        k += 1
    t = (x - xs[k - 1]) / (xs[k] - xs[k - 1])
    return ys[k - 1] + t * (ys[k] - ys[k - 1])


@hot_kernel
def _neg_skew_entry(c0, c1, c2, i, j):
    """Entry (i, j) of -S(c)."""
    if i == j:
        return 0.0
    if i == 0:
        return c2 if j == 1 else -c1
    if i == 1:
        return -c2 if j == 0 else c0
    return c1 if j == 0 else -c0


@hot_kernel
def _coriolis_added_mass_kept(hydro, nu_r, out):
    """Subtract (keep o C_A(nu_r)) nu_r from ``out`` (Fossen 2021, eq. 6.43; MSS ``m2c``).

    C_A = [[0, -S(a)], [-S(a), -S(b)]], a = M_A[:3] nu_r, b = M_A[3:] nu_r.
    """
    keep = hydro.coriolis_keep
    a0, a1, a2, b0, b1, b2 = _added_mass_momentum(hydro.M_A, nu_r)
    for i in range(6):
        acc = 0.0
        for j in range(6):
            if keep[i, j] == 0.0 or (i < 3 and j < 3):
                continue
            if i >= 3 and j >= 3:
                c = _neg_skew_entry(b0, b1, b2, i - 3, j - 3)
            elif i < 3:
                c = _neg_skew_entry(a0, a1, a2, i, j - 3)
            else:
                c = _neg_skew_entry(a0, a1, a2, i - 3, j)
            acc += c * nu_r[j]
        out[i] -= acc


@hot_kernel
def _torpedo_damping(hydro, nu, nu_r, out):
    """Linear damping (faded surge), hull lift/drag and cylinder cross-flow, added to ``out``."""
    ug2 = nu[0] + nu[1] * nu[1]  # MSS's U_g^2 (sic: u to the first power)
    fade = math.exp(-hydro.surge_fade_rate * math.sqrt(ug2)) if ug2 > 0.0 else 1.0
    out[0] -= hydro.D_lin[0] * fade * nu_r[0]
    for i in range(1, 6):
        out[i] -= hydro.D_lin[i] * nu_r[i]
    u, v, w, q, r = nu_r[0], nu_r[1], nu_r[2], nu_r[4], nu_r[5]
    # Hull lift and drag in the flow axes of the x-z plane, rotated into the body.
    alpha = math.atan2(w, u)
    qs = hydro.lift_q_area * (u * u + v * v + w * w)
    cl = hydro.lift_slope * alpha
    f_drag = qs * (hydro.drag_zero + cl * cl * hydro.induced_drag)
    f_lift = qs * cl
    ca, sa = math.cos(alpha), math.sin(alpha)
    out[0] += -ca * f_drag + sa * f_lift
    out[2] += -sa * f_drag - ca * f_lift
    # Cross-flow: one coefficient from the Reynolds number of the whole cross flow.
    re = math.sqrt(v * v + w * w) * hydro.reynolds_per_speed
    kappa = hydro.kappa_subcritical if re < hydro.critical_reynolds else hydro.kappa_supercritical
    cd = _interp_clamped(hydro.cd_reynolds, hydro.cd_values, re) * kappa
    Y = Z = Mm = N = 0.0
    for k in range(hydro.strip_x.shape[0]):
        x = hydro.strip_x[k]
        c = hydro.strip_coef[k] * cd
        vh = v + x * r
        wv = w + x * q  # MSS's strip velocity (its sign of x q, the model as published)
        fh = c * abs(vh) * vh
        fv = c * abs(wv) * wv
        Y -= fh
        Z -= fv
        Mm -= x * fv
        N -= x * fh
    out[1] += Y
    out[2] += Z
    out[4] += Mm
    out[5] += N


@hot_kernel
def _torpedo_forces(hydro, nu, nu_r, states, terms, z, f, out):
    """The torpedo form's hydrodynamic forces, added to ``out`` (form-kernel interface).

    -(keep o C_A(nu_r)) nu_r always; the dissipative terms when ``terms`` has TERM_DAMPING.
    """
    _coriolis_added_mass_kept(hydro, nu_r, out)
    if terms & TERM_DAMPING:
        _torpedo_damping(hydro, nu, nu_r, out)


forces = _torpedo_forces
