"""Injected faults: what breaks on the plant side, and when.

A fault acts on the *plant* or on the measurement between plant and controller, never on
the controller's knowledge (a controller learns of a fault only through what it measures,
or through a declaration: :mod:`hybridauv.detection`).

Actuator faults (``actuator`` = a name of the vehicle's actuators):

- ``stuck``: the actuator stops following its command and stays at ``position`` (command
  units: rpm, N, rad), or, without ``position``, where it is when the fault starts. A
  stuck actuator keeps giving the force of its stuck position.
- ``loss``: the actuator gives no force. A propeller or tunnel thruster whose drive died
  also stops turning (its state runs down to 0 through its own lag, so its rpm / thrust
  feedback disagrees with the command); a lost surface (a plane gone) still moves with its
  servo, so nothing in its feedback shows the loss.
- ``degraded``: the actuator gives ``efficiency`` (0..1) of its force (fouled propeller,
  damaged plane); its feedback is normal.

Measurement faults (``channel`` = one of ``x y z phi theta psi u v w p q r``):

- ``bias``: a constant ``bias`` (SI) added;
- ``freeze``: the channel repeats its last value from before the fault;
- ``dropout``: the channel is missing (NaN: the stack holds its last command);
- ``noise``: extra zero-mean Gaussian noise of standard deviation ``std`` (seeded).

Every fault has a ``start`` (s) and an optional ``end`` (s, exclusive). Faults switch at
control instants: a fault is active over control period k when ``start <= k T < end``
(the plant runs a whole period under the same fault state). Two faults on the same
actuator or channel may not overlap in time.

:func:`fault_tables` turns a list of faults into per-control-step arrays
(:class:`FaultTables`) that the closed-loop kernel reads; nothing is decided in the loop
by a string.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, NamedTuple, Union

import numpy as np
from pydantic import Field, model_validator

from ..core.config import FrozenModel
from ..core.errors import ConfigError
from ..core.state import CHANNELS, N_MEAS

__all__ = ["ANGLE_CHANNELS", "ACT_FREE", "ACT_HOLD_HERE", "ACT_HOLD_VALUE", "MEAS_NORMAL", "MEAS_FROZEN",
           "MEAS_DROPOUT", "NonNeg", "Pos", "StuckFault", "LossFault", "DegradedFault", "BiasFault",
           "FreezeFault", "DropoutFault", "NoiseFault", "Fault", "ACTUATOR_FAULTS", "FAULT_MODELS",
           "FAULT_KINDS", "COMMON_FAULT_KEYS", "kind_fields", "acts_on_actuator", "FaultTables",
           "no_faults", "check_faults", "fault_tables", "first_fault_time"]

#: Channels that are angles or angular rates (``bias_deg`` / ``std_deg`` accepted).
ANGLE_CHANNELS = ("phi", "theta", "psi", "p", "q", "r")

# Actuator modes of FaultTables.act_mode.
ACT_FREE = 0  # follows its command
ACT_HOLD_HERE = 1  # stuck where it is when the fault starts
ACT_HOLD_VALUE = 2  # driven to act_value and kept there (stuck at a position, dead drive: 0)

# Channel modes of FaultTables.meas_mode.
MEAS_NORMAL = 0
MEAS_FROZEN = 1
MEAS_DROPOUT = 2

NonNeg = Annotated[float, Field(ge=0.0)]
Pos = Annotated[float, Field(gt=0.0)]


class _Timed(FrozenModel):
    start: NonNeg  # s
    end: Pos | None = None  # s, exclusive; None: to the end of the run

    @model_validator(mode="after")
    def _order(self):
        if self.end is not None and self.end <= self.start:
            raise ValueError(f"end ({self.end}) must be after start ({self.start})")
        return self

    def active(self, t: np.ndarray) -> np.ndarray:
        """Boolean mask of the times ``t`` (s) at which the fault is active."""
        on = t >= self.start - 1e-9
        if self.end is not None:
            on &= t < self.end - 1e-9
        return on

    @property
    def target(self) -> str:  # pragma: no cover - overridden
        raise NotImplementedError


class _ActuatorFault(_Timed):
    actuator: str

    @property
    def target(self) -> str:
        return self.actuator


class StuckFault(_ActuatorFault):
    """Stuck at ``position`` (rpm, N or rad), or where it is at ``start`` if not given."""

    kind: Literal["stuck"]
    position: float | None = None


class LossFault(_ActuatorFault):
    """No force; a dead propeller / tunnel thruster also runs down to 0 (module doc)."""

    kind: Literal["loss"]


class DegradedFault(_ActuatorFault):
    """``efficiency`` (0..1) of the nominal force."""

    kind: Literal["degraded"]
    efficiency: Annotated[float, Field(ge=0.0, lt=1.0)]


class _ChannelFault(_Timed):
    channel: Literal[CHANNELS]  # type: ignore[valid-type]

    @property
    def target(self) -> str:
        return self.channel


class BiasFault(_ChannelFault):
    kind: Literal["bias"]
    bias: float  # SI (m, rad, m/s, rad/s)


class FreezeFault(_ChannelFault):
    kind: Literal["freeze"]


class DropoutFault(_ChannelFault):
    kind: Literal["dropout"]


class NoiseFault(_ChannelFault):
    kind: Literal["noise"]
    std: Pos  # SI


Fault = Annotated[Union[StuckFault, LossFault, DegradedFault, BiasFault, FreezeFault, DropoutFault, NoiseFault],
                  Field(discriminator="kind")]
ACTUATOR_FAULTS = (StuckFault, LossFault, DegradedFault)
#: The model of each fault kind (a lookup for building a fault of a drawn kind).
FAULT_MODELS = {"stuck": StuckFault, "loss": LossFault, "degraded": DegradedFault, "bias": BiasFault,
                "freeze": FreezeFault, "dropout": DropoutFault, "noise": NoiseFault}
FAULT_KINDS = tuple(FAULT_MODELS)
#: Keys every fault of a family has (the rest of a model's fields are its kind's magnitudes).
COMMON_FAULT_KEYS = ("kind", "start", "end", "actuator", "channel")


def kind_fields(kind: str) -> dict[str, bool]:
    """The magnitude keys of fault ``kind`` (e.g. degraded: efficiency), each with whether it
    is required."""
    model = FAULT_MODELS[kind]
    return {name: f.is_required() for name, f in model.model_fields.items() if name not in COMMON_FAULT_KEYS}


def acts_on_actuator(kind: str) -> bool:
    """True for the actuator kinds (stuck, loss, degraded), False for the channel kinds."""
    return FAULT_MODELS[kind] in ACTUATOR_FAULTS


class FaultTables(NamedTuple):
    """Faults as per-control-step arrays for the closed-loop kernel (n = control steps).

    act_mode : (n, n_act) int64, ACT_* per actuator
    act_value : (n, n_act) float64, the held command of ACT_HOLD_VALUE (rpm, N, rad)
    act_efficiency : (n, n_act) float64, force factor (1 healthy, 0 no force)
    meas_mode : (n, 12) int64, MEAS_* per channel
    meas_offset : (n, 12) float64, added to the measurement (bias + burst noise; SI)
    """

    act_mode: np.ndarray
    act_value: np.ndarray
    act_efficiency: np.ndarray
    meas_mode: np.ndarray
    meas_offset: np.ndarray


def no_faults(n_control: int, n_act: int) -> FaultTables:
    """Tables of a fault-free run."""
    return FaultTables(np.zeros((n_control, n_act), dtype=np.int64), np.zeros((n_control, n_act)),
                       np.ones((n_control, n_act)), np.zeros((n_control, N_MEAS), dtype=np.int64),
                       np.zeros((n_control, N_MEAS)))


def check_faults(faults, vehicle, where: str = "faults") -> None:
    """Refuse faults the vehicle cannot have (ConfigError naming the fault, value and rule).

    Actuators must exist; a stuck position must be within the actuator's command limits;
    ``loss``/``degraded`` act on the force of physical actuators only (a coefficient-form
    vehicle's table surfaces take their force from the coefficient table); two faults on
    one actuator or channel must not overlap in time.
    """
    from ..actuators.models import FORCE_TABLE, SURFACE, build_actuators

    names = [a.name for a in vehicle.actuators]
    act = build_actuators(vehicle)
    for i, f in enumerate(faults):
        here = f"{where}.{i}"
        if isinstance(f, ACTUATOR_FAULTS):
            if f.actuator not in names:
                raise ConfigError(f"{here}.actuator = {f.actuator!r}: vehicle '{vehicle.name}' has no such "
                                  f"actuator (actuators: {', '.join(names)})")
            j = names.index(f.actuator)
            if isinstance(f, StuckFault) and f.position is not None:
                lo, hi = float(act.cmd_min[j]), float(act.cmd_max[j])
                if not lo <= f.position <= hi:
                    raise ConfigError(f"{here}.position = {f.position!r}: outside the command range of "
                                      f"'{f.actuator}' [{lo:g}, {hi:g}]")
            if (isinstance(f, (LossFault, DegradedFault)) and act.kind[j] == SURFACE
                    and act.force_model[j] == FORCE_TABLE):
                raise ConfigError(f"{here}.kind = {f.kind!r}: '{f.actuator}' is a table surface (its force is "
                                  f"in the coefficient table, which has no efficiency factor); only 'stuck' "
                                  f"is available for it")
    for i, a in enumerate(faults):
        for k in range(i + 1, len(faults)):
            b = faults[k]
            if a.target != b.target or isinstance(a, ACTUATOR_FAULTS) != isinstance(b, ACTUATOR_FAULTS):
                continue
            a_end = math.inf if a.end is None else a.end
            b_end = math.inf if b.end is None else b.end
            if a.start < b_end and b.start < a_end:
                raise ConfigError(f"{where}.{i} and {where}.{k}: both act on '{a.target}' from "
                                  f"{max(a.start, b.start):g} s (rule: faults on one actuator or channel "
                                  f"must not overlap in time)")


def fault_tables(faults, vehicle, n_control: int, period: float, seed: int = 0) -> FaultTables:
    """Per-control-step tables of ``faults`` (checked with :func:`check_faults` first).

    ``seed`` seeds the noise bursts (its own stream, so a burst does not change the
    scenario's ordinary sensor noise).
    """
    from ..actuators.models import PROPELLER, TUNNEL_THRUSTER, build_actuators

    faults = tuple(faults)
    check_faults(faults, vehicle)
    names = [a.name for a in vehicle.actuators]
    kinds = build_actuators(vehicle).kind
    tab = no_faults(n_control, len(names))
    t = np.arange(n_control) * period
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), 0xFA017])))
    for f in faults:
        on = f.active(t)
        if isinstance(f, ACTUATOR_FAULTS):
            j = names.index(f.actuator)
            if isinstance(f, StuckFault):
                if f.position is None:
                    tab.act_mode[on, j] = ACT_HOLD_HERE
                else:
                    tab.act_mode[on, j] = ACT_HOLD_VALUE
                    tab.act_value[on, j] = f.position
            elif isinstance(f, LossFault):
                tab.act_efficiency[on, j] = 0.0
                if kinds[j] in (PROPELLER, TUNNEL_THRUSTER):
                    tab.act_mode[on, j] = ACT_HOLD_VALUE
                    tab.act_value[on, j] = 0.0
            else:
                tab.act_efficiency[on, j] = f.efficiency
        else:
            i = CHANNELS.index(f.channel)
            if isinstance(f, BiasFault):
                tab.meas_offset[on, i] += f.bias
            elif isinstance(f, FreezeFault):
                tab.meas_mode[on, i] = MEAS_FROZEN
            elif isinstance(f, DropoutFault):
                tab.meas_mode[on, i] = MEAS_DROPOUT
            else:
                tab.meas_offset[on, i] += rng.standard_normal(int(on.sum())) * f.std
    return tab


def first_fault_time(faults) -> float | None:
    """Start of the earliest fault, s (None without faults)."""
    return min((f.start for f in faults), default=None)
