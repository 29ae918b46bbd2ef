"""The sections every controller file has, whatever its law (TOML, validated on load).

A controller file names its law (``kind``: one of :mod:`hybridauv.control.laws`), the
control period, the switching function (eq. 2), the depth-to-pitch guidance (eq. 1), the
actuators of each DOF (the allocation), the fault detection thresholds and one section of
gains per controlled DOF: ``surge``, ``heave``, ``pitch``, ``yaw``. The per-DOF sections
are the law's own (each law module's ``Config``), built on :class:`DofBase`. Every key,
unit and rule is listed in ``docs/control.md``.

Units: controller outputs are percent of the DOF's force authority, ``force_scale`` (N for
surge and heave, N m for pitch and yaw); errors are SI (m, rad, m/s, rad/s) divided by the
DOF's ``error_scale`` / ``rate_scale`` (1 = raw SI).

Rules checked on load (each failure is a :class:`~hybridauv.core.errors.ConfigError`
naming the file, the key, the value and the rule): non-negative gains, positive scales,
``u1 < u2``, at least one actuator for each controlled DOF. Rules that need the vehicle are
checked by :func:`hybridauv.control.laws.check_against_vehicle`.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, NamedTuple

from pydantic import Field, PrivateAttr, model_validator

from ..core.config import FrozenModel
from ..core.state import CONTROLLED_DOFS

NonNeg = Annotated[float, Field(ge=0.0)]
Pos = Annotated[float, Field(gt=0.0)]

__all__ = ["ControllerInfo", "Switching", "Guidance", "DofActuators", "Allocation", "DofBase",
           "AccumulatedSurge", "Detection", "DesignInputs", "accumulated_surge_section", "surface_section", "ControllerBase", "CONTROLLED_DOFS", "NonNeg", "Pos"]


class ControllerInfo(FrozenModel):
    """``[controller]``: the law and the loop timing."""

    description: str = ""
    control_period: Pos = 0.5  # s
    reference_speed: Pos = 3.6  # m/s, u_ref of the normalised speed u_n = u / u_ref (D4)
    #: What 100 % of a law's feedback part is (D19, docs/control.md "Units and authority"):
    #: "authority" = the DOF's authority at the current speed A_i(u) (ours); "force" = a
    #: fixed force, A_i(force_units_speed) straight ahead (eq. 4 as printed: G_hat, a force,
    #: plus Ks exp(alpha u^2) h(s) in the same fixed units). Both agree at that speed.
    feedback_units: Literal["authority", "force"] = "authority"
    #: m/s, the speed whose authority is the fixed force scale of ``feedback_units =
    #: "force"``; None: the vehicle's cruise speed (the gain procedure's design speed u*).
    force_units_speed: Pos | None = None


class Switching(FrozenModel):
    """``[switching]``: eps(u) of eq. 2 (surface share) or a hard switch."""

    mode: Literal["smooth", "hard"] = "smooth"
    u1: NonNeg = 0.5  # m/s
    u2: Pos = 0.8  # m/s
    u_switch: Pos | None = None  # m/s, hard-switch speed; default (u1 + u2) / 2

    @model_validator(mode="after")
    def _band(self) -> "Switching":
        if self.u1 >= self.u2:
            raise ValueError(f"u1 ({self.u1}) must be less than u2 ({self.u2}) (rule: 0 <= u1 < u2)")
        return self

    @property
    def switch_speed(self) -> float:
        return self.u_switch if self.u_switch is not None else 0.5 * (self.u1 + self.u2)


class Guidance(FrozenModel):
    """``[guidance]``: depth error -> desired pitch (eq. 1)."""

    mu: float = -0.025  # rad sqrt(m/s) / m; negative: nose down to go deeper (D1)
    max_pitch_deg: Annotated[float, Field(gt=0.0, le=45.0)] = 15.0
    min_speed: Pos = 0.25  # m/s, low-speed guard under the square root
    scale_by_switching: bool = True  # theta_d = eps(u) * eq. 1 (level trim at low speed)

    @property
    def max_pitch(self) -> float:
        return math.radians(self.max_pitch_deg)


class DofActuators(FrozenModel):
    """Actuators of one DOF: the thruster group and the surface group."""

    thrusters: tuple[str, ...] = ()
    surfaces: tuple[str, ...] = ()


class Allocation(FrozenModel):
    """``[allocation]``: which actuators serve which DOF, and the solver settings."""

    surge: DofActuators
    heave: DofActuators
    pitch: DofActuators
    yaw: DofActuators
    regularisation: Annotated[float, Field(gt=0.0, le=1.0)] = 1e-6
    max_iterations: Annotated[int, Field(ge=1, le=32)] = 10
    #: Order in which the fault-tolerant distribution serves saturated DOFs in each group
    #: (highest first; hybridauv.allocation.tolerant; the fault-aware stack only).
    #: Surfaces, at speed: pitch before heave (depth follows from the pitch attitude, and a
    #: plain compromise between saturated Z and M rows can give the wrong-sign pitch
    #: moment). Thrusters, at low speed: heave before pitch (the heave force holds the
    #: depth there; eq. 1's pitch target is scaled to 0), yaw before surge (a lone
    #: propeller's yaw moment is held before speed).
    surface_priority: tuple[Literal["heave", "pitch", "yaw"], ...] = ("pitch", "heave", "yaw")
    thruster_priority: tuple[Literal["surge", "heave", "pitch", "yaw"], ...] = ("heave", "pitch", "yaw", "surge")

    @model_validator(mode="after")
    def _every_dof_actuated(self) -> "Allocation":
        for key in ("surface_priority", "thruster_priority"):
            order = getattr(self, key)
            if len(set(order)) != len(order):
                raise ValueError(f"{key} {list(order)}: each DOF at most once")
        for dof in CONTROLLED_DOFS:
            a = getattr(self, dof)
            if not a.thrusters and not a.surfaces and dof != "heave":
                raise ValueError(
                    f"{dof}: no actuator (rule: every controlled DOF but heave needs at least one "
                    f"actuator in 'thrusters' or 'surfaces'; heave may be left to pitch, eq. 1)")
        if self.surge.surfaces:
            raise ValueError("surge.surfaces: surge is not split by eps(u); list surge actuators "
                             "under 'thrusters'")
        return self


class DofBase(FrozenModel):
    """Keys common to every DOF section."""

    force_scale: Pos  # N (surge, heave) or N m (pitch, yaw): the 100 % of this DOF
    error_scale: Pos = 1.0  # SI units of the error per normalised unit
    rate_scale: Pos = 1.0  # SI units of the error rate per normalised unit
    output_limit: Annotated[float, Field(gt=0.0, le=1000.0)] = 300.0  # %, |f| <= limit


class AccumulatedSurge(DofBase):
    """Surge of the MSC and of the S-plane: S-plane with bounded output accumulation
    (eq. 17, i = 1). The law has neither of the MSC's two modifications, so both use it."""

    ks: NonNeg  # %
    k1: NonNeg
    k2: NonNeg
    accumulation_time: Pos  # s: a saturated h sweeps ks percent in this time
    output_limit: Annotated[float, Field(gt=0.0, le=1000.0)] = 100.0


class Detection(FrozenModel):
    """``[detection]``: thresholds of the onboard fault detection (hybridauv.detection),
    used by the fault-aware stack."""

    actuator_threshold: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.03  # fraction of the command range
    actuator_persistence: Pos = 1.5  # s the mismatch must last
    freeze_steps: Annotated[int, Field(ge=2)] = 6  # exact repeats that make a live channel frozen
    jump_position: Pos = 1.0  # m, x y z against the kinematics
    jump_attitude_deg: Pos = 5.0  # deg, phi theta psi against the rates
    jump_velocity: Pos = 0.5  # m/s per control period, u v w
    jump_rate_deg: Pos = 5.0  # deg/s per control period, p q r


class DesignInputs(NamedTuple):
    """What the gain procedure (:mod:`hybridauv.studies.design`) hands a law for one DOF
    section: the same quantities for every law, derived from the nominal vehicle."""

    dof: str  # "surge", "heave", "pitch" or "yaw"
    base: dict  # force_scale (N, N m), error_scale, rate_scale: the keys of DofBase
    ks: float  # %, the surface's output gain
    k1: float  # per error unit
    k2: float  # per error-rate unit
    alpha: float  # the MSC's speed exponent (0 for surge)
    g_hat: float  # %, the static force of the nominal model at rest (0 for surge)
    accumulation_time: float  # s, surge's T_acc (eq. 17, i = 1; 0 for the other DOFs)
    integral_rate: float  # 1/s, the integral's rate on the normalised offset (0: no integral)
    integral_band: float  # error units: integrate only while |e| <= band (inf for surge)
    integral_gate_time: float  # s: integrate only while e (e + T_g e_dot) >= 0 (0: no gate)
    force_scale: float  # N or N m, the DOF's fixed 100 %
    authority: float  # N or N m, the DOF's authority at the design speed


def accumulated_surge_section(d: DesignInputs) -> dict:
    """The gain procedure's :class:`AccumulatedSurge` section (the MSC's and the S-plane's
    surge): the surface, T_acc and the +-100 % bound of eq. 17 (i = 1)."""
    return dict(d.base, ks=d.ks, k1=d.k1, k2=d.k2, accumulation_time=d.accumulation_time, output_limit=100.0)


def surface_section(d: DesignInputs, **law_keys) -> dict:
    """The gain procedure's section for a law built on the S surface (the MSC, the S-plane):
    surge accumulated (:func:`accumulated_surge_section`); heave, pitch and yaw the surface
    (Ks, k1, k2) bounded at Ks, plus the law's own ``law_keys``."""
    if d.dof == "surge":
        return accumulated_surge_section(d)
    return dict(d.base, ks=d.ks, k1=d.k1, k2=d.k2, output_limit=d.ks, **law_keys)


class ControllerBase(FrozenModel):
    """The common sections; a law's ``Config`` adds ``kind`` and its four DOF sections."""

    controller: ControllerInfo = ControllerInfo()
    switching: Switching = Switching()
    guidance: Guidance = Guidance()
    allocation: Allocation
    detection: Detection = Detection()
    _source: str = PrivateAttr(default="<controller>")
    _checked_vehicle: object = PrivateAttr(default=None)  # the vehicle it was last checked against

    @property
    def source(self) -> str:
        """The file this configuration was read from (for error messages)."""
        return self._source

    def dof(self, name: str) -> DofBase:
        return getattr(self, name)
