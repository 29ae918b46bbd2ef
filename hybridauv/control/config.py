"""Controller configuration files (TOML), validated on load.

A controller file names its law (``kind = "msc" | "splane" | "pid"``), the control period,
the switching function (eq. 2), the depth-to-pitch guidance (eq. 1), the actuators of each
DOF (the allocation) and one section of gains per controlled DOF: ``surge``, ``heave``,
``pitch``, ``yaw``. Every key, unit and rule is listed in ``docs/control.md``.

Units: controller outputs are percent of the DOF's force authority, ``force_scale`` (N for
surge and heave, N m for pitch and yaw); errors are SI (m, rad, m/s, rad/s) divided by the
DOF's ``error_scale`` / ``rate_scale`` (1 = raw SI).

Rules checked on load (each failure is a :class:`~hybridauv.core.errors.ConfigError`
naming the file, the key, the value and the rule): non-negative gains, positive scales,
``u1 < u2``, at least one actuator for each controlled DOF. Rules that need the vehicle
(actuator names exist; each listed actuator can act on its DOF) are checked by
:func:`check_against_vehicle`, called by :func:`load_controller` when a vehicle is given
and by :class:`~hybridauv.stack.stack.ControlStack`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field, PrivateAttr, model_validator

from ..core.config import FrozenModel, builtin_names, read_toml, resolve_data_file, validate_mapping
from ..core.errors import ConfigError

NonNeg = Annotated[float, Field(ge=0.0)]
Pos = Annotated[float, Field(gt=0.0)]

#: Controlled DOFs: section name -> index in the 6-DOF generalised force (X, Y, Z, K, M, N).
CONTROLLED_DOFS = {"surge": 0, "heave": 2, "pitch": 4, "yaw": 5}


class ControllerInfo(FrozenModel):
    """``[controller]``: the law and the loop timing."""

    description: str = ""
    control_period: Pos = 0.5  # s
    reference_speed: Pos = 3.6  # m/s, u_ref of the normalised speed u_n = u / u_ref (D4)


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

    @model_validator(mode="after")
    def _every_dof_actuated(self) -> "Allocation":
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


class MscDof(DofBase):
    """Heave, pitch or yaw of the MSC: f = G_hat + Ks exp(alpha u_n^2) h(k1 e + k2 e_dot)."""

    ks: NonNeg  # %
    k1: NonNeg
    k2: NonNeg
    g_hat: float = 0.0  # %
    alpha: NonNeg = 0.0


class SplaneDof(DofBase):
    """S-plane (eq. 3) with the bounded adaptive offset (D3): f = ks h(s) percent of the
    authority + ks dOmega percent of force_scale."""

    ks: NonNeg = 100.0  # %: output gain (100 = Omega is the fraction of full authority)
    k1: NonNeg
    k2: NonNeg
    offset_rate: NonNeg = 0.0  # 1/s
    offset_band: NonNeg = 1.0  # normalised |e_n| below which dOmega adapts
    offset_max: NonNeg = 0.5  # normalised bound on |dOmega|


class PidDof(DofBase):
    """PID with anti-windup; f = kp e + ki int e + kd e_dot percent (normalised e)."""

    kp: NonNeg
    ki: NonNeg = 0.0
    kd: NonNeg = 0.0
    integral_limit: NonNeg = 100.0  # %, bound on |ki int e|
    integral_band: Annotated[float, Field(gt=0.0, allow_inf_nan=True)] = math.inf  # error units (after error_scale): integrate only while |e| <= band


class ControllerBase(FrozenModel):
    controller: ControllerInfo = ControllerInfo()
    switching: Switching = Switching()
    guidance: Guidance = Guidance()
    allocation: Allocation
    _source: str = PrivateAttr(default="<controller>")

    @property
    def source(self) -> str:
        """The file this configuration was read from (for error messages)."""
        return self._source

    def dof(self, name: str) -> DofBase:
        return getattr(self, name)


class MscConfig(ControllerBase):
    """Modified S-plane controller (eq. 4-6, 17)."""

    kind: Literal["msc"]
    surge: AccumulatedSurge
    heave: MscDof
    pitch: MscDof
    yaw: MscDof


class SplaneConfig(ControllerBase):
    """Plain S-plane controller on every DOF (eq. 3)."""

    kind: Literal["splane"]
    surge: AccumulatedSurge
    heave: SplaneDof
    pitch: SplaneDof
    yaw: SplaneDof


class PidConfig(ControllerBase):
    """PID baseline with anti-windup on every DOF."""

    kind: Literal["pid"]
    surge: PidDof
    heave: PidDof
    pitch: PidDof
    yaw: PidDof


ControllerConfig = Union[MscConfig, SplaneConfig, PidConfig]
_KINDS = {"msc": MscConfig, "splane": SplaneConfig, "pid": PidConfig}


def builtin_controllers() -> list[str]:
    """Names of the controller files shipped with hybridauv (``msc_oid1``, ...)."""
    return builtin_names("hybridauv.control")


def controller_path(name_or_path: str | Path) -> Path:
    """A built-in controller name (``msc_oid1``) or a path to a TOML file."""
    return resolve_data_file("controller", "hybridauv.control", name_or_path)


def controller_from_mapping(data: dict, source: str = "<controller>") -> ControllerConfig:
    """Validate a controller mapping (as read from TOML); ``source`` names it in errors."""
    kind = data.get("kind")
    if kind not in _KINDS:
        raise ConfigError(f"{source}: kind = {kind!r}: must be one of {sorted(_KINDS)}")
    cfg = validate_mapping(_KINDS[kind], data, source)
    cfg._source = source
    return cfg


def load_controller(name_or_path: str | Path, vehicle=None) -> ControllerConfig:
    """Load and validate a controller file; with ``vehicle``, also check it against the vehicle."""
    path = controller_path(name_or_path)
    cfg = controller_from_mapping(read_toml(path), str(path))
    if vehicle is not None:
        check_against_vehicle(cfg, vehicle)
    return cfg


def check_against_vehicle(cfg: ControllerConfig, vehicle, check_speed: float | None = None) -> None:
    """Rules that need the vehicle; raises :class:`ConfigError` naming the key.

    * every actuator named in ``[allocation]`` exists in the vehicle, and a surface is
      listed under ``surfaces``, a propeller or tunnel thruster under ``thrusters``;
    * each listed actuator can act on its DOF: its effectiveness on that DOF at
      ``check_speed`` (default: the vehicle's cruise speed, straight ahead) is non-zero;
    * a split DOF whose thruster group (or surface group) is empty is allowed: that group's
      share then goes to the other group (see the allocation docs).
    """
    from ..actuators.models import SURFACE, actuator_effectiveness, build_actuators

    act = build_actuators(vehicle)
    names = [a.name for a in vehicle.actuators]
    speed = vehicle.vehicle.cruise_speed if check_speed is None else check_speed
    nu_r = np.zeros(6)
    nu_r[0] = speed
    b = np.zeros(6)
    for dof, idx in CONTROLLED_DOFS.items():
        group = getattr(cfg.allocation, dof)
        for side in ("thrusters", "surfaces"):
            for name in getattr(group, side):
                key = f"allocation.{dof}.{side}"
                if name not in names:
                    raise ConfigError(f"{cfg.source}: {key} = {name!r}: vehicle '{vehicle.name}' has "
                                      f"no such actuator (actuators: {names})")
                j = names.index(name)
                is_surface = int(act.kind[j]) == SURFACE
                if is_surface != (side == "surfaces"):
                    raise ConfigError(f"{cfg.source}: {key} = {name!r}: a "
                                      f"{'control surface' if is_surface else 'thruster'} must be "
                                      f"listed under '{'surfaces' if is_surface else 'thrusters'}'")
                actuator_effectiveness(act, j, nu_r, b)
                scale = cfg.dof(dof).force_scale
                lo, hi = act.cmd_min[j], act.cmd_max[j]
                reach = abs(b[idx]) * max(abs(lo), abs(hi))
                if not reach > 1e-6 * scale:
                    raise ConfigError(
                        f"{cfg.source}: {key} = {name!r}: actuator cannot act on {dof} "
                        f"(effectiveness {b[idx]:.3g} at u = {speed} m/s; rule: every "
                        f"listed actuator must produce force in its DOF)")
    if isinstance(cfg, MscConfig):
        _check_speed_gain(cfg, vehicle.envelope.max_speed)


#: Largest exponent alpha u_n^2 of the MSC's speed gain exp(alpha u_n^2) (eq. 4) within the
#: vehicle's speed envelope: beyond ~709 the gain overflows to infinity, the law's output
#: becomes NaN where h(s) = 0, and every command would be held (invalid) for the run.
MAX_SPEED_GAIN_EXPONENT = 600.0


def _check_speed_gain(cfg: "MscConfig", max_speed: float) -> None:
    """exp(alpha (u / u_ref)^2) of eq. 4 stays finite up to the envelope speed ``max_speed``."""
    u_n = max_speed / cfg.controller.reference_speed
    for dof in ("heave", "pitch", "yaw"):
        alpha = cfg.dof(dof).alpha
        if alpha * u_n * u_n > MAX_SPEED_GAIN_EXPONENT:
            raise ConfigError(
                f"{cfg.source}: {dof}.alpha = {alpha:g}: the speed gain exp(alpha (u/u_ref)^2) overflows within "
                f"the vehicle's speed envelope (u <= {max_speed:g} m/s, u_ref = controller.reference_speed "
                f"{cfg.controller.reference_speed:g} m/s); rule: alpha <= "
                f"{MAX_SPEED_GAIN_EXPONENT / (u_n * u_n):.4g}")
