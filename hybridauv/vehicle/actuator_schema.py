"""Actuator schemas: the ``[[actuators]]`` tables of a vehicle file, validated on load.

Every vehicle form lists its actuators with these kinds (a form may add its own, as the
coefficient form's table actuators). They are here, in the vehicle stage, because a
vehicle file holds them and every form's schema includes them; the actuator models that
turn them into kernel arrays (:mod:`hybridauv.actuators.models`) are the next stage.
All values SI, angles in rad unless the key ends in ``_deg``; positions in m, body frame,
relative to CO.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field, field_validator

from ..core.config import FrozenModel, NonNegative, Positive, Vec3

__all__ = ["ActuatorBase", "Propeller", "TunnelThruster", "SurfaceBase", "ControlSurface", "LinearFin",
           "Actuator", "check_actuator_list"]


class ActuatorBase(FrozenModel):
    """Common to every actuator: a name, a place on the hull, first-order dynamics."""

    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    position: Vec3  # m, body frame relative to CO
    time_constant: NonNegative = 0.1  # s; 0 = instantaneous
    description: str = ""


class Propeller(ActuatorBase):
    """Main propeller, command in rpm.

    Thrust T = rho D^4 K_T(J) |n| n with n = rpm/60 (1/s), advance ratio
    J = (1 - w) u_a / (n D) and K_T(J) = kt0 + kt_slope * J for forward thrust (n > 0).
    In reverse (n < 0) the thrust is ``reverse_factor`` times the bollard value,
    the weaker reverse thrust of a propeller designed for ahead running.
    Torque Q = rho D^5 K_Q(J) |n| n, reacted on the hull in roll with ``torque_sign``.
    """

    kind: Literal["propeller"]
    direction: Vec3 = (1.0, 0.0, 0.0)  # thrust axis for n > 0 (unit vector, body)
    diameter: Positive  # m
    kt0: Positive  # bollard thrust coefficient
    kt_slope: float = 0.0  # dK_T/dJ (negative: thrust falls with advance speed)
    kq0: NonNegative = 0.0
    kq_slope: float = 0.0
    wake_fraction: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.0
    thrust_deduction: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.0  # t: hull sees (1 - t) T
    reverse_factor: Annotated[float, Field(gt=0.0, le=1.0)] = 1.0
    torque_sign: Literal[-1, 0, 1] = 1
    #: The speed u_a in V_a = (1 - w) u_a: "axial" = the water's axial velocity at the
    #: propeller; "speed" = the vehicle's speed through the water |(u_r, v_r, w_r)| (MSS
    #: ``remus100.m``: V_a = 0.944 U).
    inflow: Literal["axial", "speed"] = "axial"
    rpm_limit: Positive  # rpm, |n| <= rpm_limit
    rpm_rate_limit: Positive = 1.0e6  # rpm/s


class TunnelThruster(ActuatorBase):
    """Tunnel (transverse) thruster, command = static thrust in N along ``direction``.

    Effective thrust falls with forward speed: T_eff = T * exp(-speed_loss * u^2)
    (``speed_loss`` in s^2/m^2; see docs/vehicles.md for its source).
    """

    kind: Literal["tunnel_thruster"]
    direction: Vec3  # unit vector, body frame
    max_thrust: Positive  # N
    speed_loss: NonNegative = 0.0  # s^2/m^2
    thrust_rate_limit: Positive = 1.0e6  # N/s


class SurfaceBase(ActuatorBase):
    """What every rudder or plane has: a lift direction normal to body x, and limits."""

    lift_direction: Vec3  # unit vector, force direction for positive deflection
    angle_limit_deg: Annotated[float, Field(gt=0.0, le=60.0)]
    rate_limit_deg_s: Positive = 1.0e6

    @field_validator("lift_direction")
    @classmethod
    def _normal_to_x(cls, value: Vec3) -> Vec3:
        if abs(value[0]) > 1e-9:
            raise ValueError("a lift direction must be normal to the body x axis (x component 0)")
        return value


class ControlSurface(SurfaceBase):
    """Rudder or diving plane, command = deflection in rad.

    Lift 0.5 rho A U_s^2 C_L(alpha) along ``lift_direction`` with the local angle of attack
    alpha = delta - atan2(v_n, u_s) (v_n: local flow along the lift direction), C_L linear
    up to ``stall_angle_deg`` and falling linearly to zero at twice that angle; drag
    0.5 rho A U_s^2 (cd0 + C_L^2 / (pi e AR)) against the local flow. No force at U_s = 0.
    """

    kind: Literal["surface"]
    area: Positive  # m^2 (all panels of the actuator together)
    cl_alpha: Positive  # 1/rad
    cd0: NonNegative = 0.0
    aspect_ratio: Positive = 2.0
    stall_angle_deg: Annotated[float, Field(gt=0.0, le=45.0)] = 25.0


class LinearFin(SurfaceBase):
    """Rudder or plane with lift linear in the deflection (MSS ``remus100.m``'s fins).

    Lift 1/2 rho U^2 A C_Ld delta along ``lift_direction`` and drag 1/2 rho U^2 A C_Ld delta^2
    against body x, at ``position``; U^2 = u_r^2 + (nu_r[:3] . lift_direction)^2 is the speed
    of CO in the fin's plane (MSS: U_rh for the rudder, U_rv for the stern planes).
    """

    kind: Literal["linear_fin"]
    area: Positive  # m^2 (all panels of the actuator together)
    lift_slope: Positive  # C_Ld, 1/rad


Actuator = Annotated[Union[Propeller, TunnelThruster, ControlSurface, LinearFin], Field(discriminator="kind")]


def check_actuator_list(actuators) -> None:
    """Unique names and unit direction vectors (ValueError otherwise, for validators)."""
    names = [a.name for a in actuators]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ValueError(f"actuator names must be unique; repeated: {sorted(dup)}")
    for a in actuators:
        d = getattr(a, "direction", None) or getattr(a, "lift_direction", None)
        if d is not None and not math.isclose(float(np.linalg.norm(d)), 1.0, rel_tol=1e-6):
            raise ValueError(f"actuator '{a.name}': direction {d} must be a unit vector")
