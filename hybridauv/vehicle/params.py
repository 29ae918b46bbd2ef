"""Vehicle parameters: the schema of a vehicle data file (TOML), validated on load.

A vehicle file in *matrix form* gives the rigid body, added mass, damping and the
actuators (see ``docs/vehicles.md`` for every key). All values are SI, angles in rad
unless the key ends in ``_deg``. Body frame origin CO; ``r_g`` and ``r_b`` are relative
to it (m, body frame, z down). The actuators' schemas, shared by every form, are in
:mod:`hybridauv.vehicle.actuator_schema`.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from ..core.config import FrozenModel, Mat3, Mat6, NonNegative, Positive, Vec3, Vec6
from ..core.errors import ConfigError
from .actuator_schema import Actuator, check_actuator_list

__all__ = ["Environment", "RigidBody", "AddedMass", "StripSpan", "CrossFlow", "HullLift", "Damping",
           "Envelope", "VehicleInfo", "SafeAction", "check_safe_action", "VehicleLookup", "VehicleBase",
           "Vehicle"]



class Environment(FrozenModel):
    """Water and gravity."""

    rho: Positive = 1025.0  # kg/m^3
    g: Positive = 9.81  # m/s^2


class RigidBody(FrozenModel):
    """Mass properties (about CO unless stated).

    ``inertia_cg`` is the inertia dyadic about the centre of gravity (kg m^2, body axes);
    it is moved to CO by the parallel-axis theorem when M_RB is built.
    """

    mass: Positive  # kg, in air
    displaced_volume: Positive  # m^3; buoyancy B = rho g V
    r_g: Vec3  # m, centre of gravity relative to CO
    r_b: Vec3 = (0.0, 0.0, 0.0)  # m, centre of buoyancy relative to CO
    inertia_cg: Mat3  # kg m^2

    @field_validator("inertia_cg")
    @classmethod
    def _inertia_spd(cls, value: Mat3) -> Mat3:
        m = np.asarray(value, dtype=float)
        if not np.allclose(m, m.T, rtol=1e-9, atol=1e-9):
            raise ValueError("must be symmetric")
        eig = np.linalg.eigvalsh(m)
        if eig.min() <= 0.0:
            raise ValueError(f"must be positive definite (eigenvalues {eig.tolist()})")
        # Triangle inequality of principal moments: a physical body obeys it.
        a, b, c = sorted(eig)
        if a + b < c * (1 - 1e-9):
            raise ValueError(f"principal moments {eig.tolist()} violate the triangle inequality")
        return value


class AddedMass(FrozenModel):
    """Added-mass matrix M_A (6x6, kg / kg m / kg m^2), SNAME signs folded in.

    M_A = -[[X_udot, X_vdot, ...], ...]: positive diagonal for a real body. Give either the
    full ``matrix`` or the ``diagonal``.
    """

    matrix: Mat6 | None = None
    diagonal: Vec6 | None = None
    #: Scales the Munk moment v x (A11 v) in C_A(nu_r) nu_r. 1 = the full, physical C_A
    #: (skew-symmetric); MSS's REMUS 100 drops it (0), holding that hull lift cancels it.
    munk_moment_factor: Annotated[float, Field(ge=0.0, le=1.0)] = 1.0

    @model_validator(mode="after")
    def _one_of(self) -> "AddedMass":
        if (self.matrix is None) == (self.diagonal is None):
            raise ValueError("give exactly one of 'matrix' or 'diagonal'")
        m = self.as_array()
        if not np.allclose(m, m.T, atol=1e-9 * max(1.0, np.abs(m).max())):
            raise ValueError("added-mass matrix must be symmetric")
        if np.linalg.eigvalsh(m).min() < 0.0:
            raise ValueError("added-mass matrix must be positive semi-definite")
        return self

    def as_array(self) -> np.ndarray:
        if self.matrix is not None:
            return np.asarray(self.matrix, dtype=float)
        return np.diag(np.asarray(self.diagonal, dtype=float))


class StripSpan(FrozenModel):
    """The hull's extent along body x for strip integration (m): x_aft < x_fore."""

    x_aft: float  # m
    x_fore: float  # m

    @model_validator(mode="after")
    def _order(self):
        if self.x_aft >= self.x_fore:
            raise ValueError(f"x_aft ({self.x_aft}) must be less than x_fore ({self.x_fore})")
        return self


class CrossFlow(StripSpan):
    """Cross-flow drag by strip theory over a cylinder (Hoerner; Fossen 2021, eq. 6.130).

    The hull from ``x_aft`` to ``x_fore`` (m, body x) is cut into ``strips`` strips of
    diameter ``diameter``; each strip sees the local transverse velocity.
    """

    cd: NonNegative  # cross-flow drag coefficient of a cylinder
    diameter: Positive  # m
    strips: Annotated[int, Field(ge=2, le=200)] = 20


class HullLift(FrozenModel):
    """Lift of the hull at angle of attack / sideslip (Jorgensen slender-body form).

    Force 0.5 rho U^2 area cl_alpha * alpha normal to the flow, acting at body x = ``x_cp``.
    """

    area: Positive  # m^2, reference area
    cl_alpha: NonNegative  # 1/rad
    x_cp: float  # m, centre of pressure (body x)


class Damping(FrozenModel):
    """Viscous damping: tau_D = -(D_lin + diag(quadratic)|nu_r|) nu_r + cross-flow + hull lift."""

    linear: Mat6 | None = None  # N s/m ... ; positive = dissipative
    linear_diagonal: Vec6 | None = None
    quadratic: Vec6 = (0.0,) * 6  # N s^2/m^2 ...
    crossflow: CrossFlow | None = None
    hull_lift: HullLift | None = None

    @model_validator(mode="after")
    def _check(self) -> "Damping":
        if self.linear is not None and self.linear_diagonal is not None:
            raise ValueError("give at most one of 'linear' or 'linear_diagonal'")
        if any(q < 0.0 for q in self.quadratic):
            raise ValueError(f"quadratic damping {self.quadratic} must be >= 0")
        d = self.linear_array()
        if np.linalg.eigvalsh(0.5 * (d + d.T)).min() < -1e-9:
            raise ValueError("linear damping must be dissipative (symmetric part >= 0)")
        return self

    def linear_array(self) -> np.ndarray:
        if self.linear is not None:
            return np.asarray(self.linear, dtype=float)
        if self.linear_diagonal is not None:
            return np.diag(np.asarray(self.linear_diagonal, dtype=float))
        return np.zeros((6, 6))


class Envelope(FrozenModel):
    """Where a run is still meaningful; outside it the run stops with an error."""

    max_speed: Positive = 10.0  # m/s, |(u, v, w)|
    max_rate: Positive = 3.0  # rad/s, |(p, q, r)|
    max_depth: Positive = 1000.0  # m
    min_depth: float = -50.0  # m (z above the surface; a surfaced vehicle bobs)


class VehicleInfo(FrozenModel):
    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    description: str = ""
    length: Positive  # m
    diameter: Positive  # m
    cruise_speed: Positive  # m/s
    max_speed: Positive  # m/s, design maximum
    references: tuple[str, ...] = ()


class SafeAction(FrozenModel):
    """What the onboard node commands when it has lost its navigation (docs/onboard.md).

    ``commands`` maps actuator names to commands in the actuator's unit (rpm, N, rad); an
    actuator not listed is commanded to zero. The default stops every actuator.
    """

    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")] = "all_stop"
    description: str = "every actuator to zero"
    commands: dict[str, float] = {}


def check_safe_action(safe_action: SafeAction, actuators) -> None:
    """The safe action names only actuators of the vehicle (ValueError otherwise)."""
    names = [a.name for a in actuators]
    unknown = sorted(set(safe_action.commands) - set(names))
    if unknown:
        raise ValueError(f"safe_action.commands: no actuator {unknown}; actuators are {names}")
    bad = {k: v for k, v in safe_action.commands.items() if not math.isfinite(v)}
    if bad:
        raise ValueError(f"safe_action.commands: values must be finite, got {bad}")


class VehicleLookup:
    """Name and actuator look-up shared by every vehicle form (``vehicle``, ``actuators``)."""

    @property
    def name(self) -> str:
        return self.vehicle.name

    def actuator_index(self, name: str) -> int:
        for i, a in enumerate(self.actuators):
            if a.name == name:
                return i
        raise ConfigError(
            f"vehicle '{self.name}': no actuator named '{name}'; "
            f"actuators are {[a.name for a in self.actuators]}"
        )


class VehicleBase(VehicleLookup, FrozenModel):
    """What every vehicle file has: ``[vehicle]``, ``[environment]``, ``[envelope]``,
    ``[safe_action]`` and actuators (declared by each form, with unique names and unit
    directions; the safe action names only them)."""

    vehicle: VehicleInfo
    environment: Environment = Environment()
    envelope: Envelope = Envelope()
    safe_action: SafeAction = SafeAction()

    @model_validator(mode="after")
    def _actuators_valid(self):
        check_actuator_list(self.actuators)
        check_safe_action(self.safe_action, self.actuators)
        return self


class Vehicle(VehicleBase):
    """A vehicle in matrix form (Fossen 2021, eq. 7-10 of the paper)."""

    form: Literal["matrix"] = "matrix"  # file key (hybridauv.vehicle.forms); the default form
    rigid_body: RigidBody
    added_mass: AddedMass
    damping: Damping
    actuators: tuple[Actuator, ...]
