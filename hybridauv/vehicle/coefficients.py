"""Vehicles in *coefficient form*: a table of nondimensional hydrodynamic coefficients.

The standard submarine-equation form (Gertler and Hagen 1967; Feldman 1979; as used by
Healey and Lienard 1993 for NPS AUV II): every hydrodynamic force and moment is a sum of

    coefficient' x monomial(u, v, w, p, q, r, |.|, control angles, epsilon) x rho/2 L^k

in the prime system (Fossen 2021, Appendix D), the rigid body is the usual 6-DOF rigid
body (its Coriolis terms are not part of the table), cross-flow drag is integrated by
strip theory and the restoring forces come from weight and buoyancy. The plant solves

    (M_RB + M_A) nu_dot + C_RB(nu) nu + g(eta) = tau_table(nu_r, delta, eps)
                                                 + tau_crossflow(nu_r) + tau_actuators

which is eq. 7 of the paper with the added-mass Coriolis and damping terms C_A, D of the
matrix form replaced by the table (a table contains its own velocity-coupling terms such
as X_vr, Z_q or the Munk moment M_uw). M_A comes from the acceleration coefficients.

Naming: a coefficient's name is its monomial (see :func:`parse_coefficient_name` and
``docs/vehicles.md``, section "Coefficient-form vehicles"): ``Yvw`` multiplies v w,
``Zdsn`` multiplies u^2 delta_s epsilon, ``Xu|u|`` multiplies u |u|. Terms of lower than
second order in the velocities are completed with u, so ``Yv`` multiplies u v and ``Zds``
u^2 delta_s, as in the published tables. The scale is rho/2 L^k with k = 2 for a force,
3 for a moment, plus 1 for each angular rate or linear acceleration, plus 2 for an angular
acceleration.

Kernels take a :class:`CoefficientArrays` built once by :func:`build_coefficient_arrays`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal, NamedTuple, Union

import numpy as np
from pydantic import Field, ValidationError, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from ..core.config import FrozenModel, Mat3, NonNegative, Positive, Vec3
from ..core.errors import ConfigError
from ..core.kernels import hot_kernel
from .actuator_schema import ActuatorBase, ControlSurface, LinearFin, Propeller, SurfaceBase, TunnelThruster
from .params import Environment, StripSpan, VehicleBase
from .rigid_body import RigidBodyArrays, build_rigid_body, inertia_about_co, rigid_body_mass_matrix
from .terms import TERM_ACTUATORS, TERM_DAMPING

__all__ = ["FORM", "PERTURBABLE", "EQUATIONS", "BASE_ORDER", "VELOCITIES", "Z_ABS", "Z_ONE", "Z_UEPS",
           "Z_SYMBOLS", "MAX_TABLE_VARIABLES", "MAX_SYMBOLS", "SCRATCH_SIZE", "MAX_FACTORS",
           "REQUIRED_COEFFICIENTS", "CoefficientRigidBody", "CoefficientCrossFlow", "PropellerModel",
           "Hydrodynamics", "TableSurface", "TablePropeller", "CoefficientActuator", "TableTerm",
           "CoefficientVehicle", "Schema", "parse_coefficient_name", "added_mass_matrix",
           "rigid_body_matrix", "surface_effectiveness_coefficients", "CoefficientArrays", "HydroArrays",
           "build_coefficient_arrays", "build_coefficients", "table_propeller_thrust_constant",
           "table_actuator", "coefficient_forces"]

#: The file's ``form`` key of this form.
FORM = "coefficients"
#: Capability flag: Monte Carlo perturbations are defined on the matrix form's keys only. No
#: ``matrices``: no M, C(nu), D(nu) matrices (eq. 16's margin needs them).
PERTURBABLE = False

# --------------------------------------------------------------------------- codes
#: Equations (rows of tau) by their SNAME letter.
EQUATIONS = "XYZKMN"
#: Base power of L in the scale rho/2 L^k: forces 2, moments 3.
BASE_ORDER = (2, 2, 2, 3, 3, 3)
#: Velocity tokens, in nu order.
VELOCITIES = ("u", "v", "w", "p", "q", "r")

# Layout of the kernel's variable vector z (see :func:`_table_variables`).
Z_ABS = 6  # z[6 + i] = |nu_r[i]|
Z_ONE = 12  # z[12] = 1 (pads short monomials)
Z_UEPS = 13  # z[13] = u * epsilon(n, u)
Z_SYMBOLS = 14  # z[14 + s] = control symbol s;  z[14 + S + s] = |symbol s|
#: Size of the scratch vector z in the plant workspace: at most 25 control symbols.
MAX_TABLE_VARIABLES = 64
MAX_SYMBOLS = (MAX_TABLE_VARIABLES - Z_SYMBOLS) // 2
#: Length of the scratch array ``z`` its force kernel uses: the table's variables.
SCRATCH_SIZE = MAX_TABLE_VARIABLES
#: Most factors a term may have (velocities, control symbols, epsilon together).
MAX_FACTORS = 6

#: Coefficients every table must state (explicit zeros are allowed: forgetting is not).
#: name -> (what it is, other spellings of the same monomial)
REQUIRED_COEFFICIENTS = {
    "Xudot": "surge added mass",
    "Yvdot": "sway added mass",
    "Zwdot": "heave added mass",
    "Kpdot": "roll added inertia",
    "Mqdot": "pitch added inertia",
    "Nrdot": "yaw added inertia",
    "Yv": "sway damping derivative (monomial u v)",
    "Zw": "heave damping derivative (monomial u w)",
    "Kp": "roll damping derivative (monomial u p)",
    "Mq": "pitch damping derivative (monomial u q)",
    "Nr": "yaw damping derivative (monomial u r)",
}


# --------------------------------------------------------------------------- schema
class CoefficientRigidBody(FrozenModel):
    """Mass properties of a coefficient-form vehicle.

    Give the mass as ``mass`` (kg) or ``weight`` (N, = m g), the buoyancy as
    ``displaced_volume`` (m^3) or ``buoyancy`` (N, = rho g V), and the inertia dyadic
    (kg m^2, body axes, products of inertia folded in: [[Ix, -Ixy, -Ixz], ...]) about the
    body origin CO (``inertia_co``, as submarine tables give it) or about the centre of
    gravity (``inertia_cg``).
    """

    mass: Positive | None = None  # kg
    weight: Positive | None = None  # N
    displaced_volume: Positive | None = None  # m^3
    buoyancy: Positive | None = None  # N
    r_g: Vec3  # m, CG relative to CO
    r_b: Vec3 = (0.0, 0.0, 0.0)  # m, CB relative to CO
    inertia_co: Mat3 | None = None  # kg m^2 about CO
    inertia_cg: Mat3 | None = None  # kg m^2 about CG
    #: "newton_euler": C_RB(nu) nu of the equations of motion. "mss_npsauv_2024": as MSS
    #: ``npsauv.m`` (rev. 2025-06-05) states it, with the whole heave row of C_RB nu and the
    #: (I_z - I_x) p r pitch term of opposite sign (docs/vehicles.md).
    coriolis_statement: Literal["newton_euler", "mss_npsauv_2024"] = "newton_euler"

    @model_validator(mode="after")
    def _check(self) -> "CoefficientRigidBody":
        if (self.mass is None) == (self.weight is None):
            raise ValueError("give exactly one of 'mass' (kg) or 'weight' (N)")
        if (self.displaced_volume is None) == (self.buoyancy is None):
            raise ValueError("give exactly one of 'displaced_volume' (m^3) or 'buoyancy' (N)")
        if (self.inertia_co is None) == (self.inertia_cg is None):
            raise ValueError("give exactly one of 'inertia_co' or 'inertia_cg'")
        m = np.asarray(self.inertia_co if self.inertia_co is not None else self.inertia_cg, dtype=float)
        if not np.allclose(m, m.T, rtol=1e-9, atol=1e-9):
            raise ValueError("the inertia dyadic must be symmetric")
        eig = np.linalg.eigvalsh(m)
        if eig.min() <= 0.0:
            raise ValueError(f"the inertia dyadic must be positive definite (eigenvalues {eig.tolist()})")
        return self

    def mass_kg(self, env: Environment) -> float:
        """Mass in kg."""
        return float(self.mass) if self.mass is not None else float(self.weight) / env.g

    def weight_n(self, env: Environment) -> float:
        """Weight W = m g, N."""
        return float(self.weight) if self.weight is not None else float(self.mass) * env.g

    def buoyancy_n(self, env: Environment) -> float:
        """Buoyancy B = rho g V, N."""
        if self.buoyancy is not None:
            return float(self.buoyancy)
        return env.rho * env.g * float(self.displaced_volume)

    def inertia_about_co(self, env: Environment) -> np.ndarray:
        """Inertia dyadic about CO (parallel-axis theorem if given about CG), kg m^2."""
        if self.inertia_co is not None:
            return np.asarray(self.inertia_co, dtype=float)
        return inertia_about_co(self.mass_kg(env), self.r_g, self.inertia_cg)


class CoefficientCrossFlow(StripSpan):
    """Cross-flow drag by strip theory over a hull of rectangular section.

    The hull from ``x_aft`` to ``x_fore`` is cut into ``strips`` equal strips (centres at
    the strip middles). A strip at x sees v_n = v + x r, w_n = w - x q, U_cf = |(v_n, w_n)|
    and feels (Y, Z) = -rho/2 dx (cd_y h v_n^2 + cd_z b w_n^2) (v_n, w_n) / U_cf, with
    h = ``height`` and b = ``width`` (Healey and Lienard 1993; Fossen 2021 eq. 6.130 for a
    circular section, which is the case cd_y h = cd_z b). Moments M = -x Z, N = x Y.
    """

    cd_y: NonNegative  # sway cross-flow drag coefficient
    cd_z: NonNegative  # heave cross-flow drag coefficient
    height: Positive  # m, projected height (seen by sway flow)
    width: Positive  # m, projected width (seen by heave flow)
    strips: Annotated[int, Field(ge=2, le=200)] = 10
    #: s in the pitch moment M = -x drag (s w - x q) / U_cf of a strip: 1 gives M = -x Z;
    #: MSS ``npsauv.m`` integrates (w + x q) there (s = -1).
    pitch_moment_w_sign: Literal[1, -1] = 1
    #: m/s added to U_cf in the denominator (MSS ``npsauv.m``: 1e-6).
    speed_floor: NonNegative = 0.0


class PropellerModel(FrozenModel):
    """The propeller of a coefficient-form vehicle and its epsilon(n, u) factor.

    Healey and Lienard (1993), as stated in the MSS ``npsauv`` model: with the shaft speed
    n in rad/s and ``prop`` = k n / u (k = ``advance_gain``, m/rad),

        X_prop  = rho/2 L^2 cd0 (|prop| prop - 1) u^2
        epsilon = -1 + sgn(n) sgn(u) (sqrt(C_t + 1) - 1) / (sqrt(C_t1 + 1) - 1)
        C_t = c L^2 |prop| prop / 2,  C_t1 = c L^2 / 2   (c = ``ct_gain``)

    epsilon is 0 at the self-propelled point prop = 1 (u = k n) and multiplies the table
    terms whose name ends in ``n``. Implemented for every sign of n and u as:
    thrust rho/2 L^2 cd0 k^2 n|n| (the propeller actuator), drag -rho/2 L^2 cd0 u|u| (added
    to the table's X_u|u|), and u epsilon = -u + sgn(n) (sqrt(a k^2 n^2 + u^2) - |u|) / g1
    with a = c L^2 / 2 and g1 = sqrt(a + 1) - 1, the published expressions for n, u > 0
    continued so that they stay finite at u = 0 and real for n u < 0.
    """

    kind: Literal["healey_lienard"] = "healey_lienard"
    actuator: str  # name of the table_propeller actuator whose state (rpm) is n
    cd0: NonNegative  # thrust/drag coefficient (prime system)
    advance_gain: Positive  # k, m/rad: prop = k n / u, n in rad/s
    ct_gain: Positive  # c in C_t = c L^2 |prop| prop / 2


class Hydrodynamics(FrozenModel):
    """The coefficient table and what completes it."""

    reference_length: Positive  # m, L of the prime system
    coefficients: dict[str, float]  # name -> nondimensional value (see the module doc)
    crossflow: CoefficientCrossFlow | None = None
    propeller: PropellerModel | None = None

    @field_validator("coefficients")
    @classmethod
    def _finite(cls, value: dict[str, float]) -> dict[str, float]:
        bad = {k: v for k, v in value.items() if not math.isfinite(v)}
        if bad:
            raise ValueError(f"coefficients must be finite: {bad}")
        return value


class TableSurface(SurfaceBase):
    """A rudder or plane whose forces are terms of the coefficient table.

    Its deflection (rad) enters the table through the control ``symbol`` (e.g. ``dr``,
    ``ds``): the symbol's value is the sum of ``symbol_weight`` x deflection over every
    table surface that names it (NPS AUV II: ``db2`` = delta_bp + delta_bs). ``position``
    and ``lift_direction`` are nominal (documentation, turn sense): the force is the table's,
    and the load check requires the table's force for a positive deflection to point along
    ``lift_direction``.
    """

    kind: Literal["table_surface"]
    symbol: Annotated[str, Field(pattern=r"^d[a-z0-9]+$")]
    symbol_weight: float = 1.0

    @field_validator("symbol_weight")
    @classmethod
    def _nonzero(cls, value: float) -> float:
        if value == 0.0 or not math.isfinite(value):
            raise ValueError("must be finite and non-zero")
        return value


class TablePropeller(ActuatorBase):
    """The propeller of :class:`PropellerModel`; command and state in rpm.

    Thrust T = rho/2 L^2 cd0 k^2 n|n| (n in rad/s) along ``direction`` at ``position``.
    """

    kind: Literal["table_propeller"]
    direction: Vec3 = (1.0, 0.0, 0.0)
    rpm_limit: Positive
    rpm_rate_limit: Positive = 1.0e6


CoefficientActuator = Annotated[
    Union[Propeller, TunnelThruster, ControlSurface, LinearFin, TableSurface, TablePropeller],
    Field(discriminator="kind"),
]


@dataclass(frozen=True)
class TableTerm:
    """One parsed coefficient: ``value`` (nondimensional) x monomial x rho/2 L^order.

    ``factors`` are codes into the kernel's variable vector z (see module constants);
    ``acceleration`` is the nu index of an acceleration coefficient (then ``factors`` is
    empty and the term is an entry of M_A), else -1.
    """

    name: str
    equation: int
    factors: tuple[int, ...]
    order: int
    value: float
    acceleration: int = -1

    @property
    def uses_controls(self) -> bool:
        """True if the term has a control symbol or the propeller factor."""
        return any(f >= Z_UEPS for f in self.factors)

    @property
    def key(self) -> tuple:
        """Identity of the monomial (two names with one key are the same term)."""
        return (self.equation, self.acceleration, tuple(sorted(self.factors)))


class CoefficientVehicle(VehicleBase):
    """A vehicle in coefficient form (file key ``form = "coefficients"``)."""

    form: Literal["coefficients"]
    rigid_body: CoefficientRigidBody
    hydrodynamics: Hydrodynamics
    actuators: tuple[CoefficientActuator, ...]

    @model_validator(mode="after")
    def _check(self) -> "CoefficientVehicle":
        errors = _check_propeller(self) + _parse_errors(self)
        if not errors:
            errors = _check_added_mass(self) + _check_surface_signs(self)
        if errors:
            raise ValidationError.from_exception_data("CoefficientVehicle", errors)
        return self

    def control_symbols(self) -> tuple[str, ...]:
        """The control symbols the table surfaces declare, sorted."""
        return tuple(sorted({a.symbol for a in self.actuators if isinstance(a, TableSurface)}))

    def table(self) -> list[TableTerm]:
        """The parsed coefficient table (the propeller model's drag included as X_u|u|)."""
        terms, errors = _parse_table(self)
        if errors:  # pragma: no cover - validation already refused these
            e = errors[0]
            raise ConfigError(f"vehicle '{self.name}': {'.'.join(map(str, e['loc']))}: {e['type'].message()}")
        return terms


Schema = CoefficientVehicle


# --------------------------------------------------------------------------- names
def _error(loc: tuple, value, rule: str) -> InitErrorDetails:
    return InitErrorDetails(type=PydanticCustomError("coefficient_table", "{rule}", {"rule": rule}),
                            loc=loc, input=value)


def _tokens(symbols: tuple[str, ...]) -> list[str]:
    toks = list(VELOCITIES) + [v + "dot" for v in VELOCITIES] + [f"|{v}|" for v in VELOCITIES]
    toks += ["n", "prop"] + list(symbols) + [f"|{s}|" for s in symbols]
    return toks


def _segmentations(text: str, tokens: list[str], limit: int = 2) -> list[list[str]]:
    """Every way (up to ``limit``) of writing ``text`` as a sequence of tokens."""
    if not text:
        return [[]]
    found: list[list[str]] = []
    for tok in tokens:
        if text.startswith(tok):
            for rest in _segmentations(text[len(tok):], tokens, limit):
                found.append([tok] + rest)
                if len(found) >= limit:
                    return found
    return found


def _longest_readable_prefix(text: str, tokens: list[str]) -> int:
    """Length of the longest prefix of ``text`` that is a sequence of tokens (0 if none)."""
    for i in range(len(text), 0, -1):
        if _segmentations(text[:i], tokens, 1):
            return i
    return 0


def parse_coefficient_name(name: str, value: float, symbols: tuple[str, ...] = (),
                           has_propeller: bool = False) -> TableTerm:
    """The term a coefficient name stands for; :class:`ValueError` says why not.

    Grammar: an equation letter (X Y Z K M N), then factors: ``u v w p q r``; an
    acceleration ``udot ... rdot`` (alone); ``|u| ... |r|``; the declared control symbols
    (``dr``, ``ds``, ...) and ``|sym|``; ``n`` (the propeller factor epsilon, once, on a
    term that contains u); ``prop`` (no factor: a constant x u^2). Terms below second
    order in the velocities are completed with u. Examples: ``Yv`` -> u v,
    ``Xqdsn`` -> u q delta_s epsilon, ``Kpdot`` -> roll added inertia.

    Parameters
    ----------
    name : str
    value : float, nondimensional coefficient
    symbols : declared control symbols
    has_propeller : whether the vehicle has a propeller model (for ``n``)
    """
    symbols = tuple(sorted(symbols))
    n_sym = len(symbols)
    if not name or name[0] not in EQUATIONS:
        raise ValueError(f"a coefficient name starts with one of {list(EQUATIONS)} (the equation)")
    eq = EQUATIONS.index(name[0])
    body = name[1:]
    tokens = sorted(_tokens(symbols), key=len, reverse=True)
    segs = _segmentations(body, tokens)
    if not body:
        raise ValueError("the name has no factors (write e.g. 'Nprop' for a constant x u^2)")
    if not segs:
        i = _longest_readable_prefix(body, tokens)
        known = ", ".join(list(VELOCITIES) + ["udot..rdot", "|u|..|r|", "n", "prop"] + list(symbols))
        raise ValueError(f"cannot read '{body[i:]}' in '{name}' (known factors: {known})")
    if len(segs) > 1:
        raise ValueError(f"'{name}' reads two ways: {' '.join(segs[0])} / {' '.join(segs[1])}")
    seg = segs[0]
    accel = [t for t in seg if t.endswith("dot")]
    if accel:
        if len(seg) != 1:
            raise ValueError(f"'{name}': an acceleration coefficient stands alone "
                             f"(the form has no {' x '.join(seg)} term)")
        j = VELOCITIES.index(accel[0][0])
        order = BASE_ORDER[eq] + (1 if j < 3 else 2)
        return TableTerm(name, eq, (), order, float(value), acceleration=j)
    if "prop" in seg:
        if name == "Xprop":
            raise ValueError("'Xprop' is the propeller model: give [hydrodynamics.propeller] cd0")
        if len(seg) != 1:
            raise ValueError(f"'{name}': 'prop' (a constant x u^2) stands alone")
        seg = []
    velocity = [t for t in seg if t.strip("|") in VELOCITIES]
    if len(velocity) > 2:
        raise ValueError(f"'{name}' is of order {len(velocity)} in the velocities; the form has "
                         "terms of order 2 (lower orders are completed with u)")
    n_eps = seg.count("n")
    if n_eps > 1:
        raise ValueError(f"'{name}': the propeller factor n (epsilon) appears at most once")
    if n_eps and not has_propeller:
        raise ValueError(f"'{name}' has the propeller factor n but the vehicle has no "
                         "[hydrodynamics.propeller] model")
    factors: list[int] = []
    order = BASE_ORDER[eq]
    for t in velocity:
        i = VELOCITIES.index(t.strip("|"))
        factors.append(i + (Z_ABS if t.startswith("|") else 0))
        order += 1 if i >= 3 else 0
    factors += [0] * (2 - len(velocity))  # completed with u
    if n_eps:
        if 0 not in factors:
            raise ValueError(f"'{name}': a term with the propeller factor n needs a factor u "
                             "(u epsilon is finite at u = 0, epsilon alone is not)")
        factors[factors.index(0)] = Z_UEPS
    for t in seg:
        if t in velocity or t == "n":
            continue
        s = symbols.index(t.strip("|"))
        factors.append(Z_SYMBOLS + s + (n_sym if t.startswith("|") else 0))
    if len(factors) > MAX_FACTORS:
        raise ValueError(f"'{name}' has {len(factors)} factors; at most {MAX_FACTORS}")
    return TableTerm(name, eq, tuple(factors), order, float(value))


def _parse_table(vehicle: CoefficientVehicle) -> tuple[list[TableTerm], list[InitErrorDetails]]:
    hyd = vehicle.hydrodynamics
    symbols = vehicle.control_symbols()
    terms: list[TableTerm] = []
    errors: list[InitErrorDetails] = []
    seen: dict[tuple, str] = {}
    base = ("hydrodynamics", "coefficients")
    if len(symbols) > MAX_SYMBOLS:
        errors.append(_error(("actuators",), list(symbols), f"at most {MAX_SYMBOLS} control symbols"))
        return terms, errors
    for name, value in hyd.coefficients.items():
        try:
            term = parse_coefficient_name(name, value, symbols, hyd.propeller is not None)
        except ValueError as err:
            errors.append(_error(base + (name,), value, str(err)))
            continue
        if term.key in seen:
            errors.append(_error(base + (name,), value,
                                 f"'{name}' and '{seen[term.key]}' are the same term; give it once"))
            continue
        seen[term.key] = name
        terms.append(term)
    if not errors:
        for req, what in REQUIRED_COEFFICIENTS.items():
            key = parse_coefficient_name(req, 0.0, symbols, True).key
            if key not in seen:
                errors.append(_error(base + (req,), "(not given)",
                                     f"required coefficient '{req}' ({what}) is missing; write "
                                     f"{req} = 0.0 if it is zero"))
    if hyd.propeller is not None and not errors:
        # The propeller model's drag -rho/2 L^2 cd0 u|u| is a table term.
        drag = TableTerm("propeller drag (cd0)", 0, (0, Z_ABS), 2, -hyd.propeller.cd0)
        terms.append(drag)
    return terms, errors


def _parse_errors(vehicle: CoefficientVehicle) -> list[InitErrorDetails]:
    return _parse_table(vehicle)[1]


def _check_propeller(vehicle: CoefficientVehicle) -> list[InitErrorDetails]:
    errors = []
    props = [a for a in vehicle.actuators if isinstance(a, TablePropeller)]
    model = vehicle.hydrodynamics.propeller
    if model is None:
        if props:
            errors.append(_error(("hydrodynamics", "propeller"), None,
                                 f"actuator '{props[0].name}' is a table_propeller: the vehicle needs "
                                 "a [hydrodynamics.propeller] model"))
        return errors
    if len(props) != 1 or props[0].name != model.actuator:
        names = [a.name for a in props]
        errors.append(_error(("hydrodynamics", "propeller", "actuator"), model.actuator,
                             f"must name the vehicle's one table_propeller actuator (table propellers: {names})"))
    return errors


def _dimensional(vehicle: CoefficientVehicle, order: int) -> float:
    return 0.5 * vehicle.environment.rho * vehicle.hydrodynamics.reference_length ** order


def added_mass_matrix(vehicle: CoefficientVehicle) -> np.ndarray:
    """M_A (6x6) from the acceleration coefficients: M_A[i, j] = -rho/2 L^k X'_{i, jdot}."""
    M_A = np.zeros((6, 6))
    for t in vehicle.table():
        if t.acceleration >= 0:
            M_A[t.equation, t.acceleration] = -t.value * _dimensional(vehicle, t.order)
    return M_A


def rigid_body_matrix(vehicle: CoefficientVehicle) -> np.ndarray:
    """M_RB about CO (Fossen 2021, eq. 3.44) with the inertia about CO."""
    env, rb = vehicle.environment, vehicle.rigid_body
    return rigid_body_mass_matrix(rb.mass_kg(env), rb.r_g, rb.inertia_about_co(env))


def _check_added_mass(vehicle: CoefficientVehicle) -> list[InitErrorDetails]:
    M = rigid_body_matrix(vehicle) + added_mass_matrix(vehicle)
    eig = np.linalg.eigvalsh(0.5 * (M + M.T))
    if eig.min() <= 0.0:
        return [_error(("hydrodynamics", "coefficients"), None,
                       f"M = M_RB + M_A is not positive definite (eigenvalues {eig.tolist()}); "
                       "check the signs of the acceleration coefficients (X_udot < 0 for a real body)")]
    return []


def surface_effectiveness_coefficients(vehicle: CoefficientVehicle, j: int) -> np.ndarray:
    """(12,) generalised force per rad of table surface ``j`` at straight flight.

    tau per rad = c[:6] u^2 + c[6:] u|u|, from the terms linear in the surface's symbol
    whose other factors are u or |u| only (epsilon = 0: the self-propelled condition).
    """
    a = vehicle.actuators[j]
    symbols = vehicle.control_symbols()
    code = Z_SYMBOLS + symbols.index(a.symbol)
    c = np.zeros(12)
    for t in vehicle.table():
        if t.acceleration >= 0 or t.factors.count(code) != 1:
            continue
        rest = list(t.factors)
        rest.remove(code)
        if sorted(rest) == [0, 0]:
            c[t.equation] += a.symbol_weight * t.value * _dimensional(vehicle, t.order)
        elif sorted(rest) == [0, Z_ABS]:
            c[6 + t.equation] += a.symbol_weight * t.value * _dimensional(vehicle, t.order)
    return c


def _check_surface_signs(vehicle: CoefficientVehicle) -> list[InitErrorDetails]:
    errors = []
    for j, a in enumerate(vehicle.actuators):
        if not isinstance(a, TableSurface):
            continue
        c = surface_effectiveness_coefficients(vehicle, j)
        b = c[:6] + c[6:]  # at u = 1 m/s
        along = float(np.dot(b[:3], a.lift_direction))
        if not np.any(b != 0.0):
            errors.append(_error(("actuators", j, "symbol"), a.symbol,
                                 f"table surface '{a.name}': no coefficient is linear in '{a.symbol}' "
                                 f"with u^2 (e.g. Z{a.symbol}): the surface would give no force"))
        elif not along > 0.0:
            errors.append(_error(("actuators", j, "lift_direction"), list(a.lift_direction),
                                 f"table surface '{a.name}': the table's force for a positive deflection "
                                 f"({b[:3].tolist()} N at 1 m/s) must point along lift_direction"))
    return errors


# --------------------------------------------------------------------------- kernels
class CoefficientArrays(NamedTuple):
    """A coefficient table as kernel-ready arrays (see :func:`build_coefficient_arrays`).

    Terms ``[0, n_hull)`` have no control or propeller factor (hydrodynamics of the hull);
    terms ``[n_hull, n)`` have one (control forces). ``term_value`` is dimensional
    (coefficient' x rho/2 L^k); ``term_factors`` index the variable vector z.
    """

    n_hull: int
    term_eq: np.ndarray  # (n,) int64
    term_value: np.ndarray  # (n,) float64
    term_factors: np.ndarray  # (n, F) int64
    n_symbols: int
    symbol_weights: np.ndarray  # (S, n_act) symbol s = sum_j w[s, j] a_j
    strip_x: np.ndarray  # (m,) m
    strip_cy: np.ndarray  # (m,) kg/m^2 x m: rho/2 cd_y h dx
    strip_cz: np.ndarray  # (m,) rho/2 cd_z b dx
    strip_pitch_w_sign: float  # s of the pitch moment's (s w - x q)
    strip_speed_floor: float  # m/s added to U_cf
    prop_index: int  # actuator index of the propeller (rpm), -1 if none
    prop_advance_gain: float  # k, m/rad
    prop_ct: float  # a = c L^2 / 2
    prop_g1: float  # sqrt(a + 1) - 1
    slip_mass: float  # kg: m when the MSS 2024 heave-row slip is reproduced, else 0
    slip_r_g: np.ndarray  # (3,) m
    slip_pitch_inertia: float  # kg m^2: 2 (I_z - I_x) of the MSS 2024 pitch slip, else 0


HydroArrays = CoefficientArrays


def build_coefficient_arrays(vehicle: CoefficientVehicle) -> CoefficientArrays:
    """Kernel arrays of a validated coefficient-form vehicle."""
    env, hyd = vehicle.environment, vehicle.hydrodynamics
    L = hyd.reference_length
    terms = [t for t in vehicle.table() if t.acceleration < 0 and t.value != 0.0]
    hull = [t for t in terms if not t.uses_controls]
    ctrl = [t for t in terms if t.uses_controls]
    ordered = hull + ctrl
    n = len(ordered)
    width = max([len(t.factors) for t in ordered] + [1])
    eq = np.array([t.equation for t in ordered], dtype=np.int64)
    value = np.array([t.value * _dimensional(vehicle, t.order) for t in ordered], dtype=float)
    factors = np.full((n, width), Z_ONE, dtype=np.int64)
    for i, t in enumerate(ordered):
        factors[i, : len(t.factors)] = t.factors
    symbols = vehicle.control_symbols()
    weights = np.zeros((len(symbols), len(vehicle.actuators)))
    for j, a in enumerate(vehicle.actuators):
        if isinstance(a, TableSurface):
            weights[symbols.index(a.symbol), j] += a.symbol_weight
    cf = hyd.crossflow
    if cf is not None:
        edges = np.linspace(cf.x_aft, cf.x_fore, cf.strips + 1)
        dx = np.diff(edges)
        strip_x = 0.5 * (edges[1:] + edges[:-1])
        strip_cy = 0.5 * env.rho * cf.cd_y * cf.height * dx
        strip_cz = 0.5 * env.rho * cf.cd_z * cf.width * dx
    else:
        strip_x = strip_cy = strip_cz = np.zeros(0)
    prop = hyd.propeller
    if prop is not None:
        a = prop.ct_gain * L**2 / 2.0
        prop_index = vehicle.actuator_index(prop.actuator)
        k, g1 = float(prop.advance_gain), math.sqrt(a + 1.0) - 1.0
    else:
        prop_index, k, a, g1 = -1, 0.0, 0.0, 1.0
    rb = vehicle.rigid_body
    slip = rb.coriolis_statement == "mss_npsauv_2024"
    inertia = rb.inertia_about_co(env)
    return CoefficientArrays(
        len(hull), eq, value, factors, len(symbols), weights, strip_x, strip_cy, strip_cz,
        float(cf.pitch_moment_w_sign) if cf is not None else 1.0, float(cf.speed_floor) if cf is not None else 0.0,
        int(prop_index), float(k), float(a), float(g1),
        rb.mass_kg(env) if slip else 0.0, np.asarray(rb.r_g, dtype=float),
        2.0 * (inertia[2, 2] - inertia[0, 0]) if slip else 0.0)


def build_coefficients(vehicle: CoefficientVehicle) -> tuple[RigidBodyArrays, CoefficientArrays]:
    """Rigid-body and table arrays of a validated coefficient-form vehicle.

    Mass matrices and restoring terms as every form; M_A from the acceleration coefficients.
    """
    env, rb = vehicle.environment, vehicle.rigid_body
    body = build_rigid_body(vehicle.name, rb.mass_kg(env), rb.r_g, rb.r_b, rb.inertia_about_co(env),
                            rb.weight_n(env), rb.buoyancy_n(env), added_mass_matrix(vehicle))
    return body, build_coefficient_arrays(vehicle)


build = build_coefficients


def table_propeller_thrust_constant(vehicle: CoefficientVehicle) -> float:
    """c_T (N s^2/rad^2) of T = c_T n|n|, n in rad/s: rho/2 L^2 cd0 k^2."""
    prop = vehicle.hydrodynamics.propeller
    return _dimensional(vehicle, 2) * prop.cd0 * prop.advance_gain**2


def table_actuator(vehicle: CoefficientVehicle, j: int) -> tuple[str, np.ndarray] | None:
    """The form's hook for its own actuators (:mod:`hybridauv.vehicle.forms`).

    ("surface", c (12,)) for a table surface (tau per rad = c[:6] u^2 + c[6:] u|u|,
    :func:`surface_effectiveness_coefficients`), ("propeller", (c_T,)) for the table
    propeller (T = c_T n|n|, :func:`table_propeller_thrust_constant`); None for an actuator
    of the usual kinds.
    """
    a = vehicle.actuators[j]
    if isinstance(a, TableSurface):
        return "surface", surface_effectiveness_coefficients(vehicle, j)
    if isinstance(a, TablePropeller):
        return "propeller", np.array([table_propeller_thrust_constant(vehicle)])
    return None


@hot_kernel
def _propeller_u_epsilon(coef, u, rpm):
    """u x epsilon(n, u) of the propeller model (finite at u = 0), m/s.

    u eps = -u + sgn(n) (sqrt(a k^2 n^2 + u^2) - |u|) / g1, n = rpm 2 pi / 60 (rad/s);
    equal to u times the published epsilon for n, u > 0 (see :class:`PropellerModel`).
    """
    n = rpm * (2.0 * math.pi / 60.0)
    kn = coef.prop_advance_gain * n
    root = math.sqrt(coef.prop_ct * kn * kn + u * u) - abs(u)
    if n > 0.0:
        return -u + root / coef.prop_g1
    if n < 0.0:
        return -u - root / coef.prop_g1
    return -u


@hot_kernel
def _table_variables(coef, nu_r, states, z):
    """Fill the variable vector z (see the Z_* layout) from nu_r (6,) and actuator states."""
    for i in range(6):
        z[i] = nu_r[i]
        z[Z_ABS + i] = abs(nu_r[i])
    z[Z_ONE] = 1.0
    if coef.prop_index >= 0:
        z[Z_UEPS] = _propeller_u_epsilon(coef, nu_r[0], states[coef.prop_index])
    else:
        z[Z_UEPS] = 0.0
    n_sym = coef.n_symbols
    for s in range(n_sym):
        acc = 0.0
        for j in range(states.shape[0]):
            acc += coef.symbol_weights[s, j] * states[j]
        z[Z_SYMBOLS + s] = acc
        z[Z_SYMBOLS + n_sym + s] = abs(acc)


@hot_kernel
def _table_terms(coef, z, first, last, out):
    """Add terms ``first..last-1`` of the table (value x product of z factors) into ``out``."""
    width = coef.term_factors.shape[1]
    for t in range(first, last):
        acc = coef.term_value[t]
        for k in range(width):
            acc *= z[coef.term_factors[t, k]]
        out[coef.term_eq[t]] += acc


@hot_kernel
def _crossflow_terms(coef, nu_r, out):
    """Add the strip-theory cross-flow drag (see :class:`CoefficientCrossFlow`) into ``out``."""
    v, w, q, r = nu_r[1], nu_r[2], nu_r[4], nu_r[5]
    s = coef.strip_pitch_w_sign
    floor = coef.strip_speed_floor
    for k in range(coef.strip_x.shape[0]):
        x = coef.strip_x[k]
        vn = v + x * r
        wn = w - x * q
        speed2 = vn * vn + wn * wn
        if speed2 <= 0.0:
            continue
        g = (coef.strip_cy[k] * vn * vn + coef.strip_cz[k] * wn * wn) / (math.sqrt(speed2) + floor)
        fy = -g * vn
        fz = -g * wn
        out[1] += fy
        out[2] += fz
        out[4] += x * g * (s * w - x * q)
        out[5] += x * fy


@hot_kernel
def _hull_coefficient_forces(coef, z, nu_r, out):
    """Hydrodynamic force of the hull (table terms without controls + cross-flow), added."""
    _table_terms(coef, z, 0, coef.n_hull, out)
    _crossflow_terms(coef, nu_r, out)


@hot_kernel
def _control_coefficient_forces(coef, z, out):
    """Forces of the table terms with a control symbol or the propeller factor, added."""
    _table_terms(coef, z, coef.n_hull, coef.term_eq.shape[0], out)


@hot_kernel
def _coriolis_statement_slip(coef, nu_r, out):
    """The MSS 2024 statement's sign slips (``coriolis_statement = "mss_npsauv_2024"``), added.

    Its heave row is +m [(w x v)_z + (w x (w x r_g))_z] where the equations of motion have
    the opposite sign, and its pitch row has -(I_z - I_x) p r for +(I_z - I_x) p r: twice
    each is added to the Newton-Euler C_RB nu of the plant. Zero for a correct statement.
    """
    m = coef.slip_mass
    if m == 0.0:
        return
    u, v, p, q, r = nu_r[0], nu_r[1], nu_r[3], nu_r[4], nu_r[5]
    rg = coef.slip_r_g
    out[2] += 2.0 * m * (p * v - q * u + rg[0] * p * r + rg[1] * q * r - rg[2] * (p * p + q * q))
    out[4] -= coef.slip_pitch_inertia * p * r


@hot_kernel
def _coefficient_forces_kernel(coef, nu, nu_r, states, terms, z, f, out):
    """The coefficient form's hydrodynamic forces, added to ``out`` (form-kernel interface).

    The table's hull terms and cross-flow with TERM_DAMPING, its control terms (a control
    angle or epsilon) with TERM_ACTUATORS, the statement slips always. ``z`` is scratch of
    :data:`MAX_TABLE_VARIABLES`.
    """
    _table_variables(coef, nu_r, states, z)
    if terms & TERM_DAMPING:
        _hull_coefficient_forces(coef, z, nu_r, out)
    if terms & TERM_ACTUATORS:
        _control_coefficient_forces(coef, z, out)
    _coriolis_statement_slip(coef, nu_r, out)


forces = _coefficient_forces_kernel


def coefficient_forces(coef: CoefficientArrays, nu_r, states, hull: bool = True,
                       controls: bool = True) -> np.ndarray:
    """Generalised force (6,) N and N m of the table (and cross-flow) at nu_r and states.

    Parameters
    ----------
    coef : CoefficientArrays
    nu_r : (6,) float64, relative velocity, body frame (m/s, rad/s)
    states : (n_act,) float64, actuator states (rad, rpm, N)
    hull, controls : which blocks of terms to include
    """
    nu_r = np.ascontiguousarray(nu_r, dtype=np.float64)
    states = np.ascontiguousarray(states, dtype=np.float64)
    n_act = coef.symbol_weights.shape[1]
    if nu_r.shape != (6,) or states.shape != (n_act,):
        raise ValueError(f"nu_r must have shape (6,) and states ({n_act},); got {nu_r.shape} and {states.shape}")
    z = np.zeros(MAX_TABLE_VARIABLES)
    out = np.zeros(6)
    _table_variables(coef, nu_r, states, z)
    if hull:
        _hull_coefficient_forces(coef, z, nu_r, out)
    if controls:
        _control_coefficient_forces(coef, z, out)
    return out
