"""OID-I's vehicle family: the quantities ``docs/vehicles.md`` decides, each within a
documented plausible range, and vehicles drawn from them (issue 19, the vehicle axis).

The family is data (``studies/data/oid1_family.toml``, :func:`load_family`): per quantity
(a field of :class:`hybridauv.vehicle.geometry.OidInputs`) its nominal value (checked
against OidInputs), ``low``, ``high``, unit, distribution (uniform or log-uniform), the item
of ``docs/vehicles.md`` that decides it and the source of the range. :func:`draw_inputs`
draws vehicle ``k`` of a seed from its own stream (``numpy.random.SeedSequence([seed, k])``:
the first 8 vehicles of a 64-vehicle draw are the 8 of an 8-vehicle one). :func:`sampled_vehicle`
builds the validated vehicle: every derived quantity (diameter from the displaced volume,
inertia, added mass, damping, propeller coefficients, ...) recomputed by
:func:`~hybridauv.vehicle.geometry.oid1_design`, and, with ``calibrate_surge_drag``, the
surge drag coefficient re-calibrated so that full thrust gives the nominal model's top
speed (the paper's 7 kn check, docs/vehicles.md item 10).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from ..core.config import FrozenModel, read_toml, validate_mapping
from ..core.errors import ConfigError
from ..vehicle import geometry
from ..vehicle.geometry import OidInputs, design_values, oid1_design, surge_model_from_file
from ..vehicle.params import Vehicle

__all__ = ["FAMILY_FILE", "FamilyQuantity", "VehicleFamily", "load_family", "draw_inputs", "draw_family",
           "calibrated_inputs", "sampled_vehicle", "SampledVehicle"]

FAMILY_FILE = Path(__file__).resolve().parent / "data" / "oid1_family.toml"
_INPUT_FIELDS = {f.name: f for f in fields(OidInputs)}


class FamilyQuantity(FrozenModel):
    """One decided quantity: ``name`` (an OidInputs field), its nominal value, the range
    [``low``, ``high``] in ``unit``, how it is drawn, the docs/vehicles.md ``item`` and the
    ``source`` of the range."""

    name: str
    nominal: float
    low: float
    high: float
    unit: str
    distribution: Literal["uniform", "log_uniform"] = "uniform"
    item: Annotated[int, Field(ge=1)]
    source: Annotated[str, Field(min_length=1)]

    @model_validator(mode="after")
    def _consistent(self) -> "FamilyQuantity":
        if self.name not in _INPUT_FIELDS or _INPUT_FIELDS[self.name].type not in ("float", float):
            raise ValueError(f"'{self.name}' is not a number of the OID-I design (hybridauv.vehicle.geometry.OidInputs)")
        if not self.low < self.high or not self.low <= self.nominal <= self.high:
            raise ValueError(f"'{self.name}': need low < high and low <= nominal <= high "
                             f"(low {self.low:g}, nominal {self.nominal:g}, high {self.high:g})")
        if self.distribution == "log_uniform" and self.low <= 0.0:
            raise ValueError(f"'{self.name}': a log-uniform range needs low > 0 (low {self.low:g})")
        default = getattr(OidInputs(), self.name)
        if not math.isclose(self.nominal, default, rel_tol=1e-12, abs_tol=0.0):
            raise ValueError(f"'{self.name}': nominal {self.nominal:g} is not the OID-I design's {default:g} "
                             "(hybridauv.vehicle.geometry.OidInputs)")
        return self


class VehicleFamily(FrozenModel):
    """The family file: the vehicle it varies and its quantities (each named once)."""

    vehicle: Literal["oid1"]
    calibrate_surge_drag: bool = True
    quantity: tuple[FamilyQuantity, ...]

    @model_validator(mode="after")
    def _distinct(self) -> "VehicleFamily":
        names = [q.name for q in self.quantity]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"quantities named more than once: {twice}")
        if not names:
            raise ValueError("no quantity to vary")
        return self


def load_family(path: str | Path = FAMILY_FILE) -> VehicleFamily:
    """The validated family file (unknown keys, a name that is not an OID-I design input, a
    nominal value that is not the design's, an empty range: a :class:`ConfigError`)."""
    try:
        return validate_mapping(VehicleFamily, read_toml(path), str(path))
    except ConfigError as err:  # one line: the first error (the file's others follow once it is fixed)
        raise ConfigError(str(err).splitlines()[0]) from None


def draw_inputs(family: VehicleFamily, seed: int, index: int) -> dict[str, float]:
    """Vehicle ``index`` of ``seed``: one value per quantity, from its own stream."""
    if index < 0:
        raise ConfigError(f"vehicle index {index}: must be >= 0")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))
    u = rng.random(len(family.quantity))
    out = {}
    for q, x in zip(family.quantity, u):
        if q.distribution == "log_uniform":
            value = math.exp(math.log(q.low) + x * (math.log(q.high) - math.log(q.low)))
        else:
            value = q.low + x * (q.high - q.low)
        out[q.name] = float(min(max(value, q.low), q.high))
    return out


def draw_family(family: VehicleFamily, n: int, seed: int) -> list[dict[str, float]]:
    """The first ``n`` vehicles of ``seed`` (:func:`draw_inputs`)."""
    if n < 1:
        raise ConfigError(f"--vehicles {n}: must be >= 1")
    return [draw_inputs(family, seed, k) for k in range(n)]


def calibrated_inputs(values: dict[str, float], calibrate: bool = True) -> OidInputs:
    """The OID-I design inputs with ``values``; with ``calibrate`` the surge drag coefficient
    such that full thrust (both propellers at the rpm limit) gives the nominal model's steady
    top speed (X_uu is linear in C_d: one exact step)."""
    p = replace(OidInputs(), **values)
    if not calibrate:
        return p
    target = geometry.oid1_surge_model().steady_speed(OidInputs().prop_rpm_limit)
    model = surge_model_from_file(design_values(oid1_design(p)))
    needed = (model.thrust(target, p.prop_rpm_limit) - model.d_lin * target) / target**2
    if not needed > 0.0:
        raise ConfigError(f"vehicle {values}: full thrust cannot reach {target:.3g} m/s even without quadratic drag")
    return replace(p, cd_surge=p.cd_surge * needed / model.d_quad)


@dataclass(frozen=True)
class SampledVehicle:
    """One drawn vehicle: its index, the drawn values and the calibrated C_d."""

    index: int
    values: dict
    cd_surge: float

    @property
    def label(self) -> str:
        return f"vehicle {self.index}"


def sampled_vehicle(values: dict[str, float], calibrate: bool = True, label: str = "sampled oid1") -> Vehicle:
    """The validated matrix-form vehicle of ``values`` (:func:`calibrated_inputs`)."""
    p = calibrated_inputs(values, calibrate)
    return validate_mapping(Vehicle, design_values(oid1_design(p)), label)
