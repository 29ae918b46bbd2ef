"""Vehicle coefficients from hull geometry, and the two built-in vehicle data files.

Plain functions that turn a hull shape (a prolate spheroid, or a cylinder with
semi-elliptic nose and tail) into the numbers a vehicle file in matrix form needs:
displaced volume, rigid-body inertia, spheroid added mass by Lamb's k-factors, linear
damping from time constants and damping ratios, surge quadratic drag, Hoerner cross-flow
drag coefficient and hull lift slope. The method is the one Fossen (2021, Handbook of
Marine Craft Hydrodynamics and Motion Control, 2nd ed., Wiley; sections 8.4.2 and 6.x)
uses for the REMUS 100 model of the MSS toolbox.

The module also holds the *design* of two shipped vehicles (``remus100_matrix`` and
``oid1``): every value with a comment giving its source, rendered to TOML by
:func:`render_toml`. The files in ``hybridauv/vehicle/data/`` are generated with::

    python -m hybridauv.vehicle.geometry oid1 --write hybridauv/vehicle/data/oid1.toml
    python -m hybridauv.vehicle.geometry remus100_matrix --write hybridauv/vehicle/data/remus100_matrix.toml

and ``tests/test_vehicle_data.py`` checks that the files equal what this module computes,
so neither can be edited without the other. Conventions: SI, body axes x forward,
y starboard, z down (SNAME); angles in rad unless a key ends in ``_deg``.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.config import toml_value
from .rigid_body import inertia_about_co, rigid_body_mass_matrix
from .spheroid import lamb_k_factors

__all__ = ["HullShape", "spheroid_hull", "hull_volume", "hull_centroid", "hull_planform_area",
           "diameter_for_volume", "solid_inertia", "rigid_body_mass_matrix_cg",
           "equivalent_spheroid_diameter", "spheroid_added_mass", "linear_damping_from_time_constants",
           "speed_averaged_time_constant", "surge_quadratic_drag", "ittc_friction_coefficient",
           "bare_hull_drag_coefficient", "hoerner_crossflow_cd", "hull_lift_slope", "fin_lift_slope",
           "SurgeModel", "straight_line_eigenvalues", "Entry", "Table", "VehicleDesign", "render_toml",
           "design_values", "G", "KGF", "RemusInputs", "remus100_design", "OidInputs", "oid1_hull",
           "oid1_displaced_volume", "froude_time_scale", "oid1_design", "surge_model_from_file",
           "oid1_surge_model", "DESIGNS", "summary", "main"]

# --------------------------------------------------------------------------------------
# Hull shape
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HullShape:
    """Axisymmetric hull: semi-elliptic tail, cylindrical mid-body, semi-elliptic nose.

    The hull coordinate ``s`` runs from the tail tip (s = 0) to the nose tip (s = L).
    A prolate spheroid is the special case ``nose_length = tail_length = length / 2``.

    Attributes
    ----------
    length : float
        Overall length L, m.
    diameter : float
        Maximum (mid-body) diameter D, m.
    nose_length : float
        Length of the semi-elliptic nose, m (its semi-axes are nose_length and D/2).
    tail_length : float
        Length of the semi-elliptic tail, m.
    """

    length: float
    diameter: float
    nose_length: float
    tail_length: float

    def __post_init__(self) -> None:
        if min(self.length, self.diameter, self.nose_length, self.tail_length) <= 0.0:
            raise ValueError(f"hull dimensions must be positive: {self}")
        if self.nose_length + self.tail_length > self.length * (1.0 + 1e-12):
            raise ValueError(f"nose + tail longer than the hull: {self}")

    @property
    def radius(self) -> float:
        """Mid-body radius D/2, m."""
        return 0.5 * self.diameter

    @property
    def midbody_length(self) -> float:
        """Length of the cylindrical part, m."""
        return max(0.0, self.length - self.nose_length - self.tail_length)


def spheroid_hull(length: float, diameter: float) -> HullShape:
    """A prolate spheroid of the given length and diameter (m) as a :class:`HullShape`."""
    return HullShape(length, diameter, 0.5 * length, 0.5 * length)


def _segments(hull: HullShape) -> list[tuple[float, float, float, float]]:
    """(s0, s1, centre, semi-axis) of each segment; semi-axis 0 marks the cylinder.

    On an elliptic segment r(s)^2 = R^2 (1 - ((s - centre)/semi_axis)^2).
    """
    segs = [(0.0, hull.tail_length, hull.tail_length, hull.tail_length)]
    if hull.midbody_length > 0.0:
        segs.append((hull.tail_length, hull.length - hull.nose_length, 0.0, 0.0))
    s_nose = hull.length - hull.nose_length
    segs.append((s_nose, hull.length, s_nose, hull.nose_length))
    return segs


def _hull_integral(hull: HullShape, integrand) -> float:
    """Integral over s of ``integrand(s, r2)`` (r2 = local radius squared).

    Gauss-Legendre with 6 nodes per segment: exact for the polynomial integrands
    (degree <= 6 in s) used here, since r^2 is quadratic in s on every segment.
    """
    nodes, weights = np.polynomial.legendre.leggauss(6)
    total = 0.0
    r2max = hull.radius**2
    for s0, s1, centre, semi in _segments(hull):
        half = 0.5 * (s1 - s0)
        s = 0.5 * (s0 + s1) + half * nodes
        if semi == 0.0:
            r2 = np.full_like(s, r2max)
        else:
            r2 = r2max * (1.0 - ((s - centre) / semi) ** 2)
        total += half * float(np.sum(weights * integrand(s, r2)))
    return total


def hull_volume(hull: HullShape) -> float:
    """Displaced volume of the closed hull, m^3.

    V = pi R^2 (L_mid + 2/3 (L_nose + L_tail)); for a spheroid V = pi/6 L D^2.
    """
    return _hull_integral(hull, lambda s, r2: math.pi * r2)


def hull_centroid(hull: HullShape) -> float:
    """Hull coordinate s (m from the tail tip) of the volume centroid (centre of buoyancy)."""
    return _hull_integral(hull, lambda s, r2: math.pi * r2 * s) / hull_volume(hull)


def hull_planform_area(hull: HullShape) -> float:
    """Projected (planform) area of the hull seen from above, m^2: integral of 2 r(s) ds."""
    # 2 r(s) is not polynomial on the elliptic ends; integrate the ellipse exactly.
    ends = 0.25 * math.pi * hull.diameter * (hull.nose_length + hull.tail_length)
    return ends + hull.diameter * hull.midbody_length


def diameter_for_volume(
    length: float, volume: float, nose_length: float, tail_length: float
) -> float:
    """Mid-body diameter (m) that gives ``volume`` (m^3) for the given end lengths (m)."""
    mid = length - nose_length - tail_length
    if mid < 0.0:
        raise ValueError("nose_length + tail_length exceeds length")
    return 2.0 * math.sqrt(volume / (math.pi * (mid + 2.0 / 3.0 * (nose_length + tail_length))))


def solid_inertia(hull: HullShape, mass: float) -> tuple[float, float, float]:
    """Principal moments (kg m^2) of a uniform solid of the hull's shape about its centroid.

    Thin-disc integration: I_x = int 1/2 r^2 dm, I_y = I_z = int (r^2/4 + (s - s_c)^2) dm,
    dm = (mass/V) pi r^2 ds. For a spheroid this gives I_x = 2/5 m b^2 and
    I_y = 1/5 m (a^2 + b^2), the values Fossen (2021, sec. 8.4.2) uses for REMUS 100.

    Parameters
    ----------
    hull : HullShape
    mass : float
        Mass of the solid, kg.

    Returns
    -------
    (I_x, I_y, I_z) : tuple of float
        kg m^2, body axes through the centroid.
    """
    vol = hull_volume(hull)
    sc = hull_centroid(hull)
    density = mass / vol
    ix = _hull_integral(hull, lambda s, r2: density * math.pi * r2 * 0.5 * r2)
    iy = _hull_integral(hull, lambda s, r2: density * math.pi * r2 * (0.25 * r2 + (s - sc) ** 2))
    return ix, iy, iy


# --------------------------------------------------------------------------------------
# Mass matrices
# --------------------------------------------------------------------------------------


def rigid_body_mass_matrix_cg(mass: float, r_g, inertia_cg) -> np.ndarray:
    """M_RB about CO (6x6) from mass (kg), CG position r_g (m) and inertia about CG (kg m^2).

    Fossen (2021), eq. 3.44 with the parallel-axis theorem (eq. 3.37), by
    :mod:`hybridauv.vehicle.rigid_body`.
    """
    return rigid_body_mass_matrix(mass, r_g, inertia_about_co(mass, r_g, inertia_cg))


def equivalent_spheroid_diameter(length: float, volume: float) -> float:
    """Diameter (m) of the prolate spheroid of the given length (m) and volume (m^3)."""
    return math.sqrt(6.0 * volume / (math.pi * length))


def spheroid_added_mass(
    length: float, volume: float, rho: float, roll_ratio: float = 0.3
) -> tuple[float, float, float, float, float, float]:
    """Diagonal added mass of the spheroid of the given length and volume (Imlay 1961).

    M_A = diag(k1 m_f, k2 m_f, k2 m_f, r44 I_x,f, k' I_y,f, k' I_y,f), where m_f = rho V
    is the displaced mass and I_x,f = 2/5 m_f b^2, I_y,f = 1/5 m_f (a^2 + b^2) the moments
    of the displaced fluid as a uniform spheroid (Fossen 2021, sec. 8.4.2). A body of
    revolution has no potential roll added mass; ``roll_ratio`` (r44 = 0.3 in Fossen's
    REMUS model) is an empirical allowance for the appendages.

    A hull that is not a spheroid is represented by its *equivalent spheroid*: same length,
    same displaced volume (diameter :func:`equivalent_spheroid_diameter`).

    Parameters
    ----------
    length : float
        m.
    volume : float
        Displaced volume, m^3.
    rho : float
        Water density, kg/m^3.
    roll_ratio : float
        r44, dimensionless.

    Returns
    -------
    tuple of 6 float
        kg, kg, kg, kg m^2, kg m^2, kg m^2.
    """
    deq = equivalent_spheroid_diameter(length, volume)
    a, b = 0.5 * length, 0.5 * deq
    k1, k2, kp = lamb_k_factors(length, deq)
    mf = rho * volume
    ixf = 0.4 * mf * b**2
    iyf = 0.2 * mf * (a**2 + b**2)
    return (k1 * mf, k2 * mf, k2 * mf, roll_ratio * ixf, kp * iyf, kp * iyf)


# --------------------------------------------------------------------------------------
# Damping
# --------------------------------------------------------------------------------------


def linear_damping_from_time_constants(
    mass_matrix,
    restoring_roll: float,
    restoring_pitch: float,
    t_surge: float,
    t_sway: float,
    t_heave: float,
    zeta_roll: float,
    zeta_pitch: float,
    t_yaw: float,
) -> tuple[float, float, float, float, float, float]:
    """Diagonal linear damping from time constants and damping ratios (Fossen 2021, sec. 6.4).

    D = diag(M11/T1, M22/T2, M33/T3, 2 zeta4 w4 M44, 2 zeta5 w5 M55, M66/T6) with the
    roll and pitch natural frequencies w4 = sqrt(G44/M44), w5 = sqrt(G55/M55), where
    M = M_RB + M_A about CO and G44, G55 the restoring stiffnesses (N m/rad), e.g.
    G44 = G55 = z_g W - z_b B. This is Fossen's construction for REMUS 100 (MSS
    ``Dmtrx``).

    Parameters
    ----------
    mass_matrix : array_like, 6x6
        M_RB + M_A about CO.
    restoring_roll, restoring_pitch : float
        N m/rad, > 0 for a bottom-heavy vehicle.
    t_surge, t_sway, t_heave, t_yaw : float
        Time constants, s.
    zeta_roll, zeta_pitch : float
        Relative damping ratios, dimensionless.

    Returns
    -------
    tuple of 6 float
        N s/m (surge, sway, heave), N m s/rad (roll, pitch, yaw).
    """
    m = np.asarray(mass_matrix, dtype=float)
    w4 = math.sqrt(restoring_roll / m[3, 3])
    w5 = math.sqrt(restoring_pitch / m[4, 4])
    return (
        m[0, 0] / t_surge,
        m[1, 1] / t_sway,
        m[2, 2] / t_heave,
        2.0 * zeta_roll * w4 * m[3, 3],
        2.0 * zeta_pitch * w5 * m[4, 4],
        m[5, 5] / t_yaw,
    )


def speed_averaged_time_constant(t_low_speed: float, fade_rate: float, max_speed: float) -> float:
    """Constant time constant equivalent to a linear damping that fades as exp(-k U).

    Fossen's REMUS 100 (MSS ``remus100``) multiplies the surge and sway linear damping by
    exp(-3 U_r) so it vanishes where quadratic drag takes over. A constant linear damping
    cannot fade, so we use its mean over 0 <= U <= U_max:
    D_eq = D_0 * (1 - exp(-k U_max)) / (k U_max), i.e. T_eq = T_0 k U_max / (1 - exp(-k U_max)).

    Parameters
    ----------
    t_low_speed : float
        Time constant at U = 0, s.
    fade_rate : float
        k, s/m.
    max_speed : float
        U_max, m/s.

    Returns
    -------
    float
        s.
    """
    x = fade_rate * max_speed
    return t_low_speed * x / (1.0 - math.exp(-x))


def surge_quadratic_drag(rho: float, cd: float, diameter: float) -> float:
    """Quadratic surge drag coefficient X_|u|u magnitude, N s^2/m^2.

    X = -1/2 rho C_d A_f |u| u with the frontal area A_f = pi D^2/4 (Fossen 2021, sec.
    8.4.2: REMUS 100 with C_d = 0.42 from Allen et al. 2000).
    """
    return 0.5 * rho * cd * 0.25 * math.pi * diameter**2


def ittc_friction_coefficient(reynolds: float) -> float:
    """ITTC-1957 friction line C_F = 0.075 / (log10 Re - 2)^2."""
    return 0.075 / (math.log10(reynolds) - 2.0) ** 2


def bare_hull_drag_coefficient(
    hull: HullShape, speed: float, kinematic_viscosity: float = 1.19e-6
) -> float:
    """Bare-hull drag coefficient on frontal area of a streamlined body of revolution.

    C_d = C_F (S_wet / A_f) (1 + 1.5 (D/L)^1.5 + 7 (D/L)^3)   (Hoerner 1965, ch. 6),
    C_F from the ITTC-1957 line at Re = U L / nu. The wetted area is approximated by
    pi D L times the ratio planform / (L D). Used only to check that a calibrated total
    C_d (with appendages) is plausible.
    """
    re = speed * hull.length / kinematic_viscosity
    cf = ittc_friction_coefficient(re)
    s_wet = math.pi * hull_planform_area(hull)  # perimeter pi*D(s) integrated = pi*planform
    a_f = 0.25 * math.pi * hull.diameter**2
    dl = hull.diameter / hull.length
    return cf * s_wet / a_f * (1.0 + 1.5 * dl**1.5 + 7.0 * dl**3)


# Hoerner's two-dimensional cross-flow drag coefficient of a ship section as a function
# of B/(2T) (Hoerner 1965, Fluid-Dynamic Drag), as digitised in Fossen (2021, fig. 6.x)
# and the MSS toolbox; rounded here to three decimals.
_HOERNER_B2T = (0.011, 0.177, 0.353, 0.452, 0.473, 0.493, 0.493, 0.558, 0.646, 0.834,
                0.988, 1.308, 1.639, 1.860, 2.313, 2.600, 3.009, 3.451, 3.738, 4.003)
_HOERNER_CD = (1.966, 1.966, 1.898, 1.787, 1.584, 1.279, 1.211, 1.084, 0.999, 0.880,
               0.828, 0.760, 0.691, 0.657, 0.631, 0.596, 0.587, 0.586, 0.560, 0.559)


def hoerner_crossflow_cd(beam: float, draft: float) -> float:
    """2-D cross-flow drag coefficient from Hoerner's curve at B/(2T) (dimensionless).

    For a deeply submerged circular hull Fossen's MSS model calls it with B = T = D,
    B/(2T) = 0.5, which gives C_d ~ 1.2, the sub-critical drag coefficient of a circular
    cylinder in cross flow.
    """
    return float(np.interp(beam / (2.0 * draft), _HOERNER_B2T, _HOERNER_CD))


def hull_lift_slope(diameter: float, planform_area: float) -> float:
    """Lift-curve slope (1/rad) of the hull as a very-low-aspect-ratio wing.

    C_L_alpha = pi AR / (1 + sqrt(1 + (AR/2)^2)) with AR = D^2 / S_planform (Fossen 2021,
    sec. 8.4.2, after Beard and McLain 2012), force 1/2 rho U^2 S C_L_alpha alpha.
    """
    ar = diameter**2 / planform_area
    return math.pi * ar / (1.0 + math.sqrt(1.0 + (ar / 2.0) ** 2))


def fin_lift_slope(aspect_ratio: float) -> float:
    """Lift-curve slope (1/rad) of a low-aspect-ratio fin (Helmbold's equation).

    C_L_alpha = 2 pi AR / (2 + sqrt(AR^2 + 4)) (Helmbold 1942; Whicker and Fehlner 1958
    recommend it for the all-movable control surfaces of submerged bodies). ``aspect_ratio``
    is the effective one (twice the geometric one for a fin mounted on the hull, which
    acts as a reflection plane).
    """
    return 2.0 * math.pi * aspect_ratio / (2.0 + math.sqrt(aspect_ratio**2 + 4.0))


# --------------------------------------------------------------------------------------
# Propulsion: the steady surge balance of the params.py propeller model
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SurgeModel:
    """What the steady straight-line surge balance needs (all propellers identical).

    Thrust of one propeller (params.py ``Propeller``): T = rho D^4 K_T(J) n^2 for n > 0,
    J = (1 - w) u / (n D), K_T = kt0 + kt_slope J; the hull receives (1 - t) T.
    Drag: d_lin u + d_quad u^2.
    """

    rho: float
    count: int
    diameter: float
    kt0: float
    kt_slope: float
    wake_fraction: float
    rpm_limit: float
    d_lin: float
    d_quad: float
    thrust_deduction: float = 0.0

    def thrust(self, u: float, rpm: float) -> float:
        """Total forward thrust (N) at surge speed u (m/s) and propeller speed rpm > 0."""
        n = rpm / 60.0
        j = (1.0 - self.wake_fraction) * u / (n * self.diameter)
        kt = max(0.0, self.kt0 + self.kt_slope * j)
        return (1.0 - self.thrust_deduction) * self.count * self.rho * self.diameter**4 * kt * n * n

    def drag(self, u: float) -> float:
        """Surge resistance (N) at u >= 0 (m/s)."""
        return self.d_lin * u + self.d_quad * u * u

    def steady_speed(self, rpm: float) -> float:
        """Speed (m/s) where thrust(u, rpm) = drag(u), solved in closed form.

        With K_T linear in J the thrust is linear in u: T = c0 - c1 u, so the balance
        d_quad u^2 + (d_lin + c1) u - c0 = 0 has one positive root.
        """
        n = rpm / 60.0
        k = (1.0 - self.thrust_deduction) * self.count * self.rho
        c0 = k * self.diameter**4 * self.kt0 * n * n
        c1 = -k * self.diameter**3 * self.kt_slope * (1.0 - self.wake_fraction) * n
        b = self.d_lin + c1
        a = self.d_quad
        return (-b + math.sqrt(b * b + 4.0 * a * c0)) / (2.0 * a)

    def rpm_for_speed(self, u: float) -> float:
        """Propeller speed (rpm) that holds the steady speed u (m/s)."""
        # rho D^4 N (kt0 n^2 + kt_slope (1-w) u n / D) = drag(u): quadratic in n.
        k = (1.0 - self.thrust_deduction) * self.count * self.rho * self.diameter**4
        a = k * self.kt0
        b = k * self.kt_slope * (1.0 - self.wake_fraction) * u / self.diameter
        c = -self.drag(u)
        n = (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
        return 60.0 * n


def straight_line_eigenvalues(vehicle, u0: float, munk_factor: float = 1.0):
    """Eigenvalues (1/s) of the linearised sway-yaw and heave-pitch motion at speed u0.

    A design check, not the simulation model: linearisation of the params.py models about
    straight flight at surge speed ``u0`` (m/s), all control surfaces at zero deflection.
    Terms kept: M = M_RB + M_A (diagonal inertia about CO, r_g on the z axis), the
    Coriolis/centripetal terms m u0 r, X_udot-type terms A11 u0, the Munk moments
    (A22 - A11) u0 v and (A33 - A11) u0 w scaled by ``munk_factor`` (1 = full C_A,
    0 = the MSS REMUS choice of dropping them), linear damping, hull lift at x_cp, and
    the lift of every control surface opposing its local transverse flow (v + x r,
    w - x q), slope 1/2 rho u0 A C_L_alpha. Cross-flow drag is quadratic and has zero
    slope at v = w = 0. Restoring pitch moment -z_g W theta (r_b = 0).

    Parameters
    ----------
    vehicle : hybridauv.vehicle.params.Vehicle
    u0 : float
        m/s, > 0.
    munk_factor : float

    Returns
    -------
    (yaw, pitch) : tuple of numpy.ndarray
        Eigenvalues of the (v, r) and (w, q, theta) subsystems, 1/s.
    """
    rb = vehicle.rigid_body
    rho = vehicle.environment.rho
    mass = rb.mass
    m_total = rigid_body_mass_matrix_cg(mass, rb.r_g, rb.inertia_cg) + vehicle.added_mass.as_array()
    add = vehicle.added_mass.as_array()
    dlin = vehicle.damping.linear_array()
    hl = vehicle.damping.hull_lift
    k_hull = 0.5 * rho * u0 * hl.area * hl.cl_alpha if hl is not None else 0.0
    x_hull = hl.x_cp if hl is not None else 0.0

    f = np.zeros((2, 2))  # rows (Y, N), columns (v, r)
    f[0, 0] = -dlin[1, 1] - k_hull
    f[0, 1] = -(mass + add[0, 0]) * u0
    f[1, 0] = -munk_factor * (add[1, 1] - add[0, 0]) * u0 - k_hull * x_hull
    f[1, 1] = -dlin[5, 5]
    h = np.zeros((3, 3))  # rows (Z, M, theta_dot), columns (w, q, theta)
    h[0, 0] = -dlin[2, 2] - k_hull
    h[0, 1] = (mass + add[0, 0]) * u0
    h[1, 0] = munk_factor * (add[2, 2] - add[0, 0]) * u0 + k_hull * x_hull
    h[1, 1] = -dlin[4, 4]
    h[1, 2] = -rb.r_g[2] * mass * vehicle.environment.g + rb.r_b[2] * rho * vehicle.environment.g * rb.displaced_volume
    h[2, 1] = 1.0
    for a in vehicle.actuators:
        if a.kind != "surface":
            continue
        x = a.position[0]
        k = 0.5 * rho * u0 * a.area * a.cl_alpha
        if abs(a.lift_direction[1]) > 0.5:  # acts in the horizontal plane
            f += -k * np.array([[1.0, x], [x, x * x]])
        if abs(a.lift_direction[2]) > 0.5:  # vertical plane; local flow w - x q
            h[:2, :2] += -k * np.array([[1.0, -x], [-x, x * x]])
    m_yaw = m_total[np.ix_([1, 5], [1, 5])]
    m_pitch = np.eye(3)
    m_pitch[:2, :2] = m_total[np.ix_([2, 4], [2, 4])]
    return (
        np.linalg.eigvals(np.linalg.solve(m_yaw, f)),
        np.linalg.eigvals(np.linalg.solve(m_pitch, h)),
    )


# --------------------------------------------------------------------------------------
# Vehicle designs: values + comments, rendered to TOML
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Entry:
    """One ``key = value  # comment`` line of a vehicle file."""

    key: str
    value: Any
    comment: str = ""


@dataclass(frozen=True)
class Table:
    """A TOML table (``[header]``) or one element of an array of tables (``[[header]]``)."""

    header: str
    entries: tuple[Entry, ...]
    array: bool = False
    comment: str = ""


@dataclass(frozen=True)
class VehicleDesign:
    """A vehicle file as data: a title comment and its tables in order."""

    title: str
    tables: tuple[Table, ...]
    notes: tuple[str, ...] = field(default=())


def render_toml(design: VehicleDesign) -> str:
    """The vehicle file text (TOML with a comment per value) of a design."""
    out = [f"# {line}" if line else "#" for line in design.title.splitlines()]
    out.append("#")
    out.append("# GENERATED by hybridauv.vehicle.geometry -- do not edit by hand; change the")
    out.append("# design in geometry.py and regenerate (tests/test_vehicle_data.py checks this).")
    for note in design.notes:
        out.append(f"# {note}")
    for table in design.tables:
        out.append("")
        if table.comment:
            out.extend(f"# {c}" for c in table.comment.splitlines())
        out.append(f"[[{table.header}]]" if table.array else f"[{table.header}]")
        for e in table.entries:
            text = f"{e.key} = {toml_value(e.value)}"
            if e.comment:
                if "\n" in text:
                    out.append(f"# {e.comment}")
                    out.append(text)
                else:
                    out.append(f"{text}  # {e.comment}")
            else:
                out.append(text)
    return "\n".join(out) + "\n"


def design_values(design: VehicleDesign) -> dict[str, Any]:
    """The nested mapping a TOML parser returns for ``render_toml(design)``."""
    root: dict[str, Any] = {}
    for table in design.tables:
        keys = table.header.split(".")
        body = {e.key: _plain(e.value) for e in table.entries}
        node = root
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        if table.array:
            node.setdefault(keys[-1], []).append(body)
        else:
            node.setdefault(keys[-1], {}).update(body)
    return root


def _plain(v: Any) -> Any:
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    return v


def _vec(v) -> tuple[float, ...]:
    return tuple(float(x) for x in v)


def _diag3(d) -> tuple[tuple[float, float, float], ...]:
    return tuple(tuple(float(d[i]) if i == j else 0.0 for j in range(3)) for i in range(3))


G = 9.81  # m/s^2, as in Fossen's REMUS model (PythonVehicleSimulator)
KGF = 9.80665  # N per kilogram-force


# ---------------------------------------------------------------------- REMUS 100 ----


@dataclass(frozen=True)
class RemusInputs:
    """Published REMUS 100 parameters (Fossen 2021 sec. 8.4.2; MSS ``remus100.m``, 2024)."""

    rho: float = 1026.0  # kg/m^3 (MSS)
    length: float = 1.6  # m
    diameter: float = 0.19  # m
    z_g: float = 0.02  # m, CG below CB = CO
    cd_surge: float = 0.42  # Allen et al. (2000)
    planform_fraction: float = 0.7  # S = 0.7 L D (MSS)
    roll_ratio: float = 0.3  # r44
    t_surge0: float = 20.0  # s, low-speed
    t_sway0: float = 20.0  # s, low-speed
    fade_rate: float = 3.0  # s/m, MSS exp(-3 U_r)
    zeta_roll: float = 0.3
    zeta_pitch: float = 0.8
    t_yaw: float = 1.0  # s (MSS 2024 calibration; earlier PythonVehicleSimulator: 5 s)
    max_speed: float = 2.5  # m/s at 1525 rpm
    # propeller (Allen et al. 2000; Wageningen B3-71.8 P/D 1 values from MSS)
    prop_diameter: float = 0.14
    thrust_deduction: float = 0.1
    wake_fraction: float = 0.056  # V_a = 0.944 U
    ja_max: float = 0.6632
    kt_0: float = 0.4566
    kq_0: float = 0.0700
    kt_max: float = 0.1798
    kq_max: float = 0.0312
    torque_scale: float = 0.1  # MSS scales the roll moment by 1/10 "to match exp. results"
    rpm_limit: float = 1525.0
    prop_time_constant: float = 1.0  # s (PythonVehicleSimulator T_n)
    # fins: two panels each, S_fin = 0.00665 m^2 (MSS 2024)
    fin_area: float = 0.00665
    cl_delta_rudder: float = 0.5
    cl_delta_stern: float = 0.7
    fin_limit_deg: float = 30.0
    fin_time_constant: float = 0.1  # s (PythonVehicleSimulator T_delta)


def remus100_design(p: RemusInputs = RemusInputs()) -> VehicleDesign:
    """REMUS 100 as parameterised by Fossen (2021) / MSS ``remus100``, in our schema."""
    hull = spheroid_hull(p.length, p.diameter)
    vol = hull_volume(hull)
    mass = p.rho * vol  # neutrally buoyant spheroid (MSS: m = 4/3 pi rho a b^2)
    inertia = solid_inertia(hull, mass)
    r_g = (0.0, 0.0, p.z_g)
    madd = spheroid_added_mass(p.length, vol, p.rho, p.roll_ratio)
    m_total = rigid_body_mass_matrix_cg(mass, r_g, np.diag(inertia)) + np.diag(madd)
    weight = mass * G
    restoring = weight * p.z_g
    t_surge = speed_averaged_time_constant(p.t_surge0, p.fade_rate, p.max_speed)
    t_sway = speed_averaged_time_constant(p.t_sway0, p.fade_rate, p.max_speed)
    d_lin = linear_damping_from_time_constants(
        m_total, restoring, restoring, t_surge, t_sway, p.t_sway0, p.zeta_roll, p.zeta_pitch, p.t_yaw
    )
    x_uu = surge_quadratic_drag(p.rho, p.cd_surge, p.diameter)
    planform = p.planform_fraction * p.length * p.diameter
    a = 0.5 * p.length
    k1, k2, kp = lamb_k_factors(p.length, p.diameter)
    kt_slope_raw = (p.kt_max - p.kt_0) / p.ja_max
    kq_slope_raw = (p.kq_max - p.kq_0) / p.ja_max

    tables = (
        Table("vehicle", (
            Entry("name", "remus100_matrix"),
            Entry("description", "REMUS 100 parameters in the matrix form (an approximation; the published MSS model is remus100)"),
            Entry("length", p.length, "m, Fossen (2021) sec. 8.4.2"),
            Entry("diameter", p.diameter, "m, Fossen (2021) sec. 8.4.2"),
            Entry("cruise_speed", 1.5, "m/s, typical REMUS 100 survey speed (assumption)"),
            Entry("max_speed", p.max_speed, "m/s at 1525 rpm (MSS remus100)"),
            Entry("references", (
                "T. I. Fossen (2021), Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed., Wiley, sec. 8.4.2",
                "MSS toolbox remus100.m and PythonVehicleSimulator remus100.py (github.com/cybergalactic)",
                "B. Allen, W. S. Vorus, T. Prestero (2000), Propulsion system performance enhancements on REMUS AUVs, OCEANS 2000",
                "C. A. Imlay (1961), The complete expressions for added mass of a rigid body moving in an ideal fluid, DTMB 1528",
            )),
        )),
        Table("environment", (
            Entry("rho", p.rho, "kg/m^3, MSS remus100"),
            Entry("g", G, "m/s^2"),
        )),
        Table("rigid_body", (
            Entry("mass", mass, "kg = rho * pi/6 L D^2, neutrally buoyant spheroid (MSS; the text quotes 31.9 kg)"),
            Entry("displaced_volume", vol, "m^3, spheroid pi/6 L D^2"),
            Entry("r_g", r_g, "m, CG 2 cm below CO (MSS r_bg)"),
            Entry("r_b", (0.0, 0.0, 0.0), "m, CB at CO (MSS r_bb)"),
            Entry("inertia_cg", _diag3(inertia),
                  "kg m^2, uniform spheroid: Ix = 2/5 m b^2, Iy = Iz = 1/5 m (a^2 + b^2) (Fossen 2021 sec. 8.4.2)"),
        ), comment="Mass properties: a uniform prolate spheroid, L = 1.6 m, D = 0.19 m."),
        Table("added_mass", (
            Entry("diagonal", _vec(madd),
                  f"kg, kg, kg, kg m^2 x3: Lamb k1 = {k1:.5f}, k2 = {k2:.5f}, k' = {kp:.5f}; "
                  "roll 0.3 Ix (Imlay 1961; Fossen 2021 sec. 8.4.2)"),
            Entry("munk_moment_factor", 0.0,
                  "MSS remus100 drops the Munk moment from C_A (hull lift is taken to cancel it); "
                  "kept in full it makes the linearised REMUS unstable in yaw and pitch"),
        )),
        Table("damping", (
            Entry("linear_diagonal", _vec(d_lin),
                  f"N s/m x3, N m s x3: Fossen time constants T_surge = T_sway = 20 s faded by exp(-3U) in MSS "
                  f"-> speed-averaged {t_surge:.1f} s here; T_heave = 20 s; zeta_roll 0.3, zeta_pitch 0.8; T_yaw = 1 s"),
            Entry("quadratic", (x_uu, 0.0, 0.0, 0.0, 0.0, 0.0),
                  "N s^2/m^2: surge 1/2 rho Cd pi D^2/4 with Cd = 0.42 (Allen et al. 2000); others by cross-flow"),
        )),
        Table("damping.crossflow", (
            Entry("cd", hoerner_crossflow_cd(p.diameter, p.diameter),
                  "Hoerner 2-D curve at B/(2T) = 0.5 (MSS crossFlowDrag(L, D, D))"),
            Entry("diameter", p.diameter, "m"),
            Entry("x_aft", -a, "m, tail"),
            Entry("x_fore", a, "m, nose"),
            Entry("strips", 20, "MSS uses 20 strips"),
        )),
        Table("damping.hull_lift", (
            Entry("area", planform, "m^2, S = 0.7 L D (MSS)"),
            Entry("cl_alpha", hull_lift_slope(p.diameter, planform),
                  "1/rad, pi AR/(1 + sqrt(1 + (AR/2)^2)), AR = D^2/S (MSS forceLiftDrag)"),
            Entry("x_cp", 0.0, "m, MSS applies hull lift at CO (no moment)"),
        )),
        Table("envelope", (
            Entry("max_speed", 5.0, "m/s, twice the design maximum"),
            Entry("max_rate", 3.0, "rad/s"),
            Entry("max_depth", 100.0, "m, REMUS 100 depth rating"),
        )),
        Table("actuators", (
            Entry("name", "rudder"),
            Entry("kind", "surface"),
            Entry("description", "tail rudder (upper + lower fin); positive deflection -> positive yaw moment (MSS sign)"),
            Entry("position", (-a, 0.0, 0.0), "m, x_r = -L/2 (MSS)"),
            Entry("lift_direction", (0.0, -1.0, 0.0), "MSS: Y_r = -1/2 rho U^2 A CL delta_r, N = x_r Y_r > 0"),
            Entry("area", 2.0 * p.fin_area, "m^2, 2 x S_fin, S_fin = 0.00665 m^2 (MSS 2024)"),
            Entry("cl_alpha", p.cl_delta_rudder, "1/rad, CL_delta_r (MSS)"),
            Entry("cd0", 0.0, "MSS models fin drag as CL_delta delta^2 only"),
            Entry("aspect_ratio", 2.0, "not given by MSS; assumption"),
            Entry("stall_angle_deg", p.fin_limit_deg, "MSS lift is linear up to the limit"),
            Entry("angle_limit_deg", p.fin_limit_deg, "deg (early PythonVehicleSimulator 30 deg; later 15 deg; MSS .m 2024: 20 deg)"),
            Entry("time_constant", p.fin_time_constant, "s (PythonVehicleSimulator T_delta)"),
        ), array=True, comment="Actuators. Positions relative to CO (= CB, mid-length), body axes."),
        Table("actuators", (
            Entry("name", "stern_plane"),
            Entry("kind", "surface"),
            Entry("description", "stern planes (port + starboard); positive deflection -> upward force at the tail, nose-down"),
            Entry("position", (-a, 0.0, 0.0), "m, x_s = -L/2 (MSS)"),
            Entry("lift_direction", (0.0, 0.0, -1.0), "Z_s = -1/2 rho U^2 A CL delta_s (MSS); moment from r x F"),
            Entry("area", 2.0 * p.fin_area, "m^2, 2 x S_fin (MSS 2024)"),
            Entry("cl_alpha", p.cl_delta_stern, "1/rad, CL_delta_s (MSS)"),
            Entry("cd0", 0.0, "see rudder"),
            Entry("aspect_ratio", 2.0, "assumption"),
            Entry("stall_angle_deg", p.fin_limit_deg, "linear up to the limit, as MSS"),
            Entry("angle_limit_deg", p.fin_limit_deg, "deg"),
            Entry("time_constant", p.fin_time_constant, "s"),
        ), array=True),
        Table("actuators", (
            Entry("name", "propeller"),
            Entry("kind", "propeller"),
            Entry("description", "single 3-blade propeller, command in rpm (CLI alias: propeller_rpm)"),
            Entry("position", (-a, 0.0, 0.0), "m, at the tail"),
            Entry("direction", (1.0, 0.0, 0.0)),
            Entry("diameter", p.prop_diameter, "m, 5.5 in (Allen et al. 2000; MSS)"),
            Entry("kt0", p.kt_0, "K_T0 = 0.4566, Wageningen B3-71.8, P/D = 1 (MSS)"),
            Entry("kt_slope", kt_slope_raw, "(K_T,max - K_T0)/J_a,max = (0.1798 - 0.4566)/0.6632 (MSS)"),
            Entry("kq0", p.torque_scale * p.kq_0, "K_Q0 = 0.0700 times MSS roll-moment scale 1/10"),
            Entry("kq_slope", p.torque_scale * kq_slope_raw, "(K_Q,max - K_Q0)/J_a,max / 10"),
            Entry("wake_fraction", p.wake_fraction, "V_a = 0.944 U (Allen et al. 2000)"),
            Entry("thrust_deduction", p.thrust_deduction, "t = 0.1 (MSS t_prop)"),
            Entry("reverse_factor", 1.0, "MSS: reverse thrust rho D^4 K_T0 |n| n, same bollard value"),
            Entry("torque_sign", -1, "hull roll moment = -torque_sign Q: MSS adds +K_prop to K"),
            Entry("rpm_limit", p.rpm_limit, "rpm (MSS)"),
            Entry("time_constant", p.prop_time_constant, "s (PythonVehicleSimulator T_n)"),
        ), array=True),
    )
    return VehicleDesign(
        title="REMUS 100 (Hydroid / WHOI) parameters in matrix form, built by the geometry method.",
        tables=tables,
        notes=(
            "NOT the published model: MSS remus100.m is the vehicle 'remus100' (torpedo form).",
            "This file approximates it in the matrix form: linear surge/sway damping is constant",
            "(speed-averaged, not faded by exp(-3U)), the Munk moment is not switched off here,",
            "and hull lift, cross-flow and propeller follow the matrix form's own models.",
        ),
    )


# --------------------------------------------------------------------------- OID-I ----


@dataclass(frozen=True)
class OidInputs:
    """Design decisions for OID-I (paper: L ~ 7.8 m, 6600 kg, 5 kn cruise, 7 kn max).

    Each value is explained in ``docs/vehicles.md``.
    """

    rho: float = 1025.0  # kg/m^3, sea water
    length: float = 7.8  # m (paper)
    mass: float = 6600.0  # kg in air (paper)
    nose_length: float = 1.0  # m, semi-elliptic nose (assumption)
    tail_length: float = 2.0  # m, semi-elliptic tail (assumption)
    net_buoyancy: float = 152.0  # N, B - W (31 % of 2 x 25 kgf heave authority)
    z_g: float = 0.05  # m, CG below CB (assumption, bottom-heavy)
    cruise_speed: float = 5.0 * 0.514444  # m/s (5 kn)
    max_speed: float = 7.0 * 0.514444  # m/s (7 kn)
    roll_ratio: float = 0.3  # r44, as REMUS
    # Time constants: REMUS values Froude-scaled by sqrt(L/L_remus); speeds likewise.
    remus_length: float = 1.6
    t_surge_remus: float = 20.0
    t_sway_remus: float = 20.0
    t_yaw_remus: float = 1.0
    fade_rate_remus: float = 3.0
    zeta_roll: float = 0.3
    zeta_pitch: float = 0.8
    cd_surge: float = 0.13  # total (hull + appendages) on frontal area, calibrated to 7 kn
    # Propellers: 110 kgf bollard EACH (two of them, 220 kgf in total)
    prop_bollard_kgf: float = 110.0
    prop_diameter: float = 0.26  # m, ducted
    prop_rpm_limit: float = 1350.0  # rpm
    prop_zero_thrust_j: float = 1.0  # J where K_T reaches 0 (ducted, P/D ~ 1)
    prop_kq_over_kt: float = 0.13  # K_Q0 / K_T0 (ducted propeller, P/D ~ 1)
    prop_wake_fraction: float = 0.1
    prop_thrust_deduction: float = 0.05
    prop_reverse_factor: float = 0.6
    prop_lateral_offset: float = 0.45  # m, |y| of each propeller axis
    prop_from_tail: float = 0.25  # m, axial position forward of the tail tip
    prop_time_constant: float = 1.0  # s
    prop_rpm_rate: float = 450.0  # rpm/s (0 -> full in 3 s)
    # Tunnel thrusters
    tunnel_kgf: float = 25.0
    tunnel_from_ends: float = 1.3  # m, tunnel axis from the nose / tail tip
    tunnel_speed_loss: float = 1.0  # s^2/m^2, c in exp(-c u^2)
    tunnel_time_constant: float = 0.3  # s
    tunnel_rate: float = 500.0  # N/s
    # Control surfaces (per actuator: area of all panels together)
    bow_plane_area: float = 0.15  # m^2 (2 x 0.3 m span x 0.25 m chord)
    bow_plane_ar: float = 2.4  # effective AR = 2 x geometric (hull as reflection plane)
    bow_plane_from_nose: float = 1.1  # m
    stern_plane_area: float = 0.45  # m^2 (2 x 0.50 m span x 0.45 m chord)
    stern_plane_ar: float = 2.2
    stern_plane_from_tail: float = 0.6  # m
    rudder_area: float = 0.40  # m^2 (upper + lower blade, 2 x 0.50 m x 0.40 m)
    rudder_ar: float = 2.5
    rudder_from_tail: float = 0.6  # m
    surface_cd0: float = 0.01
    surface_limit_deg: float = 30.0
    surface_stall_deg: float = 32.0
    surface_rate_deg_s: float = 15.0
    surface_time_constant: float = 0.2
    safe_plane_deg: float = 15.0  # deg, planes nose-up in the safe action (half the limit)


def oid1_hull(p: OidInputs = OidInputs()) -> HullShape:
    """OID-I hull: diameter from the displaced volume (W + net buoyancy) at 7.8 m."""
    vol = oid1_displaced_volume(p)
    d = diameter_for_volume(p.length, vol, p.nose_length, p.tail_length)
    return HullShape(p.length, d, p.nose_length, p.tail_length)


def oid1_displaced_volume(p: OidInputs = OidInputs()) -> float:
    """Displaced volume (m^3) so that B - W = net_buoyancy."""
    return (p.mass * G + p.net_buoyancy) / (p.rho * G)


def froude_time_scale(p: OidInputs = OidInputs()) -> float:
    """sqrt(L_oid / L_remus): Froude scaling of times (and speeds) from REMUS to OID-I."""
    return math.sqrt(p.length / p.remus_length)


def oid1_design(p: OidInputs = OidInputs()) -> VehicleDesign:
    """OID-I built by the REMUS method from the paper's figures and documented choices."""
    hull = oid1_hull(p)
    vol = hull_volume(hull)
    s_cb = hull_centroid(hull)  # CO = CB
    x_nose = p.length - s_cb
    x_tail = -s_cb
    inertia = solid_inertia(hull, p.mass)
    r_g = (0.0, 0.0, p.z_g)
    madd = spheroid_added_mass(p.length, vol, p.rho, p.roll_ratio)
    deq = equivalent_spheroid_diameter(p.length, vol)
    k1, k2, kp = lamb_k_factors(p.length, deq)
    m_total = rigid_body_mass_matrix_cg(p.mass, r_g, np.diag(inertia)) + np.diag(madd)
    weight = p.mass * G
    restoring = weight * p.z_g  # z_b = 0
    ts = froude_time_scale(p)
    fade = p.fade_rate_remus / ts  # exp(-3 U) with U Froude-scaled
    t_surge = speed_averaged_time_constant(p.t_surge_remus * ts, fade, p.max_speed)
    t_sway = speed_averaged_time_constant(p.t_sway_remus * ts, fade, p.max_speed)
    t_heave = p.t_sway_remus * ts
    t_yaw = p.t_yaw_remus * ts
    d_lin = linear_damping_from_time_constants(
        m_total, restoring, restoring, t_surge, t_sway, t_heave, p.zeta_roll, p.zeta_pitch, t_yaw
    )
    x_uu = surge_quadratic_drag(p.rho, p.cd_surge, hull.diameter)
    planform = hull_planform_area(hull)
    # Propeller: kt0 from the bollard thrust at the rpm limit.
    bollard = p.prop_bollard_kgf * KGF
    n_max = p.prop_rpm_limit / 60.0
    kt0 = bollard / (p.rho * p.prop_diameter**4 * n_max**2)
    kt_slope = -kt0 / p.prop_zero_thrust_j
    kq0 = p.prop_kq_over_kt * kt0
    kq_slope = -kq0 * 0.6 / p.prop_zero_thrust_j  # K_Q falls slower than K_T
    x_prop = x_tail + p.prop_from_tail
    # Cross-flow: constant-diameter strips over the full length with the diameter that
    # gives the hull's planform area.
    d_cf = planform / p.length
    tunnel = p.tunnel_kgf * KGF
    x_bow_t = x_nose - p.tunnel_from_ends
    x_stern_t = x_tail + p.tunnel_from_ends
    cd_bare = bare_hull_drag_coefficient(hull, p.max_speed)

    def surface(name, desc, x, lift_dir, area, ar, comment_area):
        return Table("actuators", (
            Entry("name", name),
            Entry("kind", "surface"),
            Entry("description", desc),
            Entry("position", (x, 0.0, 0.0), "m, centre of pressure of the pair (assumption)"),
            Entry("lift_direction", lift_dir, "force direction for positive deflection"),
            Entry("area", area, comment_area),
            Entry("cl_alpha", fin_lift_slope(ar), f"1/rad, Helmbold with effective AR {ar}"),
            Entry("cd0", p.surface_cd0, "section profile drag (NACA 00xx, assumption)"),
            Entry("aspect_ratio", ar, "effective (hull acts as reflection plane)"),
            Entry("stall_angle_deg", p.surface_stall_deg, "deg, low-AR all-movable surface (assumption)"),
            Entry("angle_limit_deg", p.surface_limit_deg, "deg (assumption, usual AUV limit)"),
            Entry("rate_limit_deg_s", p.surface_rate_deg_s, "deg/s, electromechanical servo (assumption)"),
            Entry("time_constant", p.surface_time_constant, "s"),
        ), array=True)

    def propeller(name, y, torque_sign):
        side = "port" if y < 0 else "starboard"
        return Table("actuators", (
            Entry("name", name),
            Entry("kind", "propeller"),
            Entry("description", f"{side} aft ducted main propeller, command in rpm"),
            Entry("position", (x_prop, y, 0.0), "m; lateral offset gives yaw moment from differential thrust"),
            Entry("direction", (1.0, 0.0, 0.0)),
            Entry("diameter", p.prop_diameter, "m, ducted (assumption)"),
            Entry("kt0", kt0, f"bollard {p.prop_bollard_kgf:g} kgf at {p.prop_rpm_limit:g} rpm: T/(rho D^4 n^2)"),
            Entry("kt_slope", kt_slope, f"K_T = 0 at J = {p.prop_zero_thrust_j:g} (ducted, P/D ~ 1)"),
            Entry("kq0", kq0, f"K_Q0 = {p.prop_kq_over_kt:g} K_T0 (assumption)"),
            Entry("kq_slope", kq_slope, "assumption"),
            Entry("wake_fraction", p.prop_wake_fraction, "off-centreline propellers on the tail cone (assumption)"),
            Entry("thrust_deduction", p.prop_thrust_deduction,
                  "half the centreline REMUS value: propellers off the centreline (assumption)"),
            Entry("reverse_factor", p.prop_reverse_factor,
                  "accelerating duct + ahead-cambered blades: weaker astern (paper, Fig. 4 discussion)"),
            Entry("torque_sign", torque_sign, "counter-rotating pair: roll torques cancel"),
            Entry("rpm_limit", p.prop_rpm_limit, "rpm (assumption)"),
            Entry("rpm_rate_limit", p.prop_rpm_rate, "rpm/s (assumption)"),
            Entry("time_constant", p.prop_time_constant, "s, motor + propeller (as REMUS)"),
        ), array=True)

    def thruster(name, x, where):
        return Table("actuators", (
            Entry("name", name),
            Entry("kind", "tunnel_thruster"),
            Entry("description", f"{where} vertical tunnel thruster (heave and trim at low speed)"),
            Entry("position", (x, 0.0, 0.0), f"m, {p.tunnel_from_ends:g} m from the {where} tip (assumption)"),
            Entry("direction", (0.0, 0.0, 1.0), "positive command pushes down (+z)"),
            Entry("max_thrust", tunnel, f"N = {p.tunnel_kgf:g} kgf (paper)"),
            Entry("speed_loss", p.tunnel_speed_loss,
                  "s^2/m^2; exp(-c u^2): 37 % at 1 m/s, 2 % at 2 m/s (docs/vehicles.md)"),
            Entry("thrust_rate_limit", p.tunnel_rate, "N/s (assumption)"),
            Entry("time_constant", p.tunnel_time_constant, "s (assumption)"),
        ), array=True)

    tables = (
        Table("vehicle", (
            Entry("name", "oid1"),
            Entry("description", "OID-I (Harbin Engineering University), model built by the REMUS 100 method"),
            Entry("length", p.length, "m (paper)"),
            Entry("diameter", hull.diameter, "m, from the displaced volume at 7.8 m (docs/vehicles.md)"),
            Entry("cruise_speed", p.cruise_speed, "m/s = 5 kn (paper)"),
            Entry("max_speed", p.max_speed, "m/s = 7 kn (paper)"),
            Entry("references", (
                "Research on Motion Control of AUV with Hybrid Actuators (the paper): L, mass, speeds, actuators",
                "T. I. Fossen (2021), Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed., Wiley",
                "S. F. Hoerner (1965), Fluid-Dynamic Drag",
                "docs/vehicles.md: every assumption",
            )),
        )),
        Table("environment", (
            Entry("rho", p.rho, "kg/m^3, sea water"),
            Entry("g", G, "m/s^2"),
        )),
        Table("rigid_body", (
            Entry("mass", p.mass, "kg in air (paper)"),
            Entry("displaced_volume", vol, f"m^3: B - W = {p.net_buoyancy:g} N (slightly buoyant)"),
            Entry("r_g", r_g, "m, CG below CB (bottom-heavy, assumption)"),
            Entry("r_b", (0.0, 0.0, 0.0), "m, CO at the centre of buoyancy"),
            Entry("inertia_cg", _diag3(inertia), "kg m^2, uniform solid of the hull shape (REMUS method)"),
        ), comment=(
            f"Hull: semi-elliptic nose {p.nose_length:g} m, cylinder {hull.midbody_length:.3f} m, "
            f"semi-elliptic tail {p.tail_length:g} m, D = {hull.diameter:.4f} m.\n"
            f"CO = CB, {s_cb:.4f} m forward of the tail tip; nose tip at x = {x_nose:.4f} m, "
            f"tail tip at x = {x_tail:.4f} m."
        )),
        Table("added_mass", (
            Entry("diagonal", _vec(madd),
                  f"equivalent spheroid L = {p.length:g} m, D_eq = {deq:.4f} m: k1 = {k1:.5f}, k2 = {k2:.5f}, "
                  f"k' = {kp:.5f}; roll 0.3 I_x,f"),
        )),
        Table("damping", (
            Entry("linear_diagonal", _vec(d_lin),
                  f"REMUS time constants x sqrt(L ratio) = {ts:.4f}: T_surge = T_sway = {t_surge:.1f} s "
                  f"(speed-averaged), T_heave = {t_heave:.2f} s, T_yaw = {t_yaw:.3f} s; zeta 0.3 / 0.8"),
            Entry("quadratic", (x_uu, 0.0, 0.0, 0.0, 0.0, 0.0),
                  f"surge 1/2 rho Cd pi D^2/4, Cd = {p.cd_surge:g} (bare hull {cd_bare:.3f} + appendages; calibrated to 7 kn)"),
        )),
        Table("damping.crossflow", (
            Entry("cd", hoerner_crossflow_cd(hull.diameter, hull.diameter), "Hoerner at B/(2T) = 0.5, as REMUS"),
            Entry("diameter", d_cf, "m, planform area / length (constant-diameter strips)"),
            Entry("x_aft", x_tail, "m, tail tip"),
            Entry("x_fore", x_nose, "m, nose tip"),
            Entry("strips", 20, "as REMUS (MSS); 40 strips change the 20 deg turning diameter by 0.06 % (docs/vehicles.md)"),
        )),
        Table("damping.hull_lift", (
            Entry("area", planform, "m^2, hull planform area"),
            Entry("cl_alpha", hull_lift_slope(hull.diameter, planform), "1/rad, as REMUS (AR = D^2/S)"),
            Entry("x_cp", 0.0, "m, at CO as in MSS"),
        )),
        Table("envelope", (
            Entry("max_speed", 6.0, "m/s, well above 7 kn"),
            Entry("max_rate", 1.0, "rad/s"),
            Entry("max_depth", 300.0, "m (assumption; the paper's runs stay above 15 m)"),
        )),
        propeller("propeller_port", -p.prop_lateral_offset, 1),
        propeller("propeller_starboard", p.prop_lateral_offset, -1),
        thruster("bow_thruster", x_bow_t, "bow"),
        thruster("stern_thruster", x_stern_t, "stern"),
        surface("bow_plane", "bow plane pair; positive deflection -> upward force at the bow (nose-up)",
                x_nose - p.bow_plane_from_nose, (0.0, 0.0, -1.0), p.bow_plane_area,
                p.bow_plane_ar, "m^2, both panels (2 x 0.30 m span x 0.25 m chord, assumption)"),
        surface("stern_plane", "stern plane pair; positive deflection -> upward force at the tail (nose-down)",
                x_tail + p.stern_plane_from_tail, (0.0, 0.0, -1.0), p.stern_plane_area,
                p.stern_plane_ar, "m^2, both panels (2 x 0.50 m x 0.45 m), sized for straight-line stability"),
        surface("rudder", "rudder aft; positive deflection -> force to port at the tail, positive yaw moment",
                x_tail + p.rudder_from_tail, (0.0, -1.0, 0.0), p.rudder_area,
                p.rudder_ar, "m^2, upper + lower blade (2 x 0.50 m x 0.40 m), sized for straight-line stability"),
        Table("safe_action", (
            Entry("name", "surface"),
            Entry("description", "propellers and tunnel thrusters to zero, planes nose-up, rudder centred: "
                                 "OID-I is buoyant and rises while it coasts"),
        ), comment="What the onboard node commands when it has lost its navigation (docs/onboard.md)."),
        Table("safe_action.commands", (
            Entry("bow_plane", math.radians(p.safe_plane_deg), f"rad = {p.safe_plane_deg:g} deg, nose-up"),
            Entry("stern_plane", -math.radians(p.safe_plane_deg), f"rad = -{p.safe_plane_deg:g} deg, nose-up"),
        )),
    )
    return VehicleDesign(
        title="OID-I (Harbin Engineering University) in matrix form, built from the paper's figures\n"
              "by the method Fossen (2021) uses for REMUS 100 (hybridauv.vehicle.geometry).",
        tables=tables,
        notes=("See docs/vehicles.md for the reason behind every assumed value.",),
    )


def _surge_model_from_values(d: dict[str, Any], prop_prefix: str) -> SurgeModel:
    props = [a for a in d["actuators"] if a["kind"] == "propeller" and a["name"].startswith(prop_prefix)]
    p0 = props[0]
    return SurgeModel(
        rho=d["environment"]["rho"],
        count=len(props),
        diameter=p0["diameter"],
        kt0=p0["kt0"],
        kt_slope=p0["kt_slope"],
        wake_fraction=p0["wake_fraction"],
        thrust_deduction=p0.get("thrust_deduction", 0.0),
        rpm_limit=p0["rpm_limit"],
        d_lin=d["damping"]["linear_diagonal"][0],
        d_quad=d["damping"]["quadratic"][0],
    )


def surge_model_from_file(values: dict[str, Any], prop_prefix: str = "propeller") -> SurgeModel:
    """:class:`SurgeModel` from a parsed vehicle file (all propellers named ``prop_prefix*``)."""
    return _surge_model_from_values(values, prop_prefix)


def oid1_surge_model(p: OidInputs = OidInputs()) -> SurgeModel:
    """Surge balance data of OID-I computed from the design (for checks)."""
    return _surge_model_from_values(design_values(oid1_design(p)), "propeller")


DESIGNS = {"remus100_matrix": remus100_design, "oid1": oid1_design}


def summary(name: str) -> str:
    """Human-readable key figures of a built-in design (surge balance etc.)."""
    design = DESIGNS[name]()
    d = design_values(design)
    sm = _surge_model_from_values(d, "propeller")
    rb = d["rigid_body"]
    env = d["environment"]
    u_max = sm.steady_speed(sm.rpm_limit)
    u_cruise = d["vehicle"]["cruise_speed"]
    bollard = sm.thrust(0.0, sm.rpm_limit)
    lines = [
        f"{name}: L = {d['vehicle']['length']:.3f} m, D = {d['vehicle']['diameter']:.4f} m",
        f"  mass {rb['mass']:.2f} kg, V {rb['displaced_volume']:.5f} m^3, "
        f"B - W = {env['rho'] * env['g'] * rb['displaced_volume'] - rb['mass'] * env['g']:.2f} N",
        f"  added mass {['%.4g' % v for v in d['added_mass']['diagonal']]}",
        f"  linear damping {['%.4g' % v for v in d['damping']['linear_diagonal']]}",
        f"  bollard thrust (all propellers) {bollard:.1f} N",
        f"  full-thrust steady speed {u_max:.3f} m/s",
        f"  cruise {u_cruise:.3f} m/s: drag {sm.drag(u_cruise):.1f} N = "
        f"{sm.drag(u_cruise) / sm.thrust(u_cruise, sm.rpm_limit):.3f} of the thrust available at that "
        f"speed, {sm.drag(u_cruise) / bollard:.3f} of bollard, rpm {sm.rpm_for_speed(u_cruise):.1f} "
        f"({sm.rpm_for_speed(u_cruise) / sm.rpm_limit:.3f} of the limit)",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m hybridauv.vehicle.geometry NAME [--write PATH] [--summary]``."""
    parser = argparse.ArgumentParser(description="Print or write a built-in vehicle file.")
    parser.add_argument("name", choices=sorted(DESIGNS))
    parser.add_argument("--write", type=Path, default=None, help="write the TOML here")
    parser.add_argument("--summary", action="store_true", help="print key figures instead")
    args = parser.parse_args(argv)
    if args.summary:
        print(summary(args.name))
        return 0
    text = render_toml(DESIGNS[args.name]())
    if args.write is None:
        sys.stdout.write(text)
    else:
        args.write.write_text(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
