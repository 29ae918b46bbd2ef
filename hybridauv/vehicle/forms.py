"""The vehicle forms behind one kernel interface, and the one generic force function.

A *form* is how a vehicle file states its hydrodynamics. Each form is one module exporting
the same names:

==================  ===================================================================
``FORM``            the file's ``form`` key
``Schema``          the validated vehicle (pydantic, frozen, unknown keys refused)
``HydroArrays``     the kernel arrays of its hydrodynamics (a NamedTuple)
``build(vehicle)``  -> (:class:`~hybridauv.vehicle.rigid_body.RigidBodyArrays`, HydroArrays)
``forces``          hot kernel ``forces(hydro, nu, nu_r, states, terms, z, f, out)`` adding
                    the form's hydrodynamic forces (all but C_RB nu, g and the actuators)
``PERTURBABLE``     Monte Carlo perturbations apply to its keys
``SCRATCH_SIZE``    length of the scratch array ``z`` its ``forces`` kernel uses
==================  ===================================================================

and, optionally, ``matrices(vehicle)`` -> (RigidBodyArrays, HydroArrays, damping) when M,
C(nu) and D(nu) exist as matrices (eq. 16's margin; ``damping(hydro, nu_r, out)`` the
viscous forces), and ``table_actuator(vehicle, j)``: for an actuator whose force is the form's
own (a coefficient table's surface or propeller), ``(kind, par)`` with kind
``"surface"`` or ``"propeller"`` and its parameter row for the actuator kernels (see
:func:`table_actuator`); None for the usual kinds.

:data:`FORM_MODULES` lists them; adding a form is one module plus one entry there. The
plant calls :func:`hydrodynamic_forces`, which picks the form's kernel from the type of
the arrays when Numba compiles the plant, so a compiled step contains one form's code only.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from types import ModuleType

from numba.extending import overload

from ..core.config import builtin_names, read_toml, read_toml_bytes, resolve_data_file, validate_mapping
from ..core.errors import ConfigError
from . import coefficients, dynamics, torpedo

__all__ = ["FORM_MODULES", "DEFAULT_FORM", "VEHICLE_FORMS", "SCRATCH_SIZE", "form_keys", "schema_of",
           "builtin_vehicles", "vehicle_path", "load_vehicle", "form_module", "has_matrices", "matrices",
           "is_perturbable", "table_actuator", "build_form", "hydrodynamic_forces"]

#: Every form module (one entry per form).
FORM_MODULES: tuple[ModuleType, ...] = (dynamics, coefficients, torpedo)

#: The form a file without a ``form`` key is in.
DEFAULT_FORM = dynamics.FORM

_BY_KEY = {m.FORM: m for m in FORM_MODULES}
_BY_SCHEMA = {m.Schema: m for m in FORM_MODULES}
_BY_ARRAYS = {m.HydroArrays: m for m in FORM_MODULES}

VEHICLE_FORMS = tuple(_BY_KEY)

#: Length of the plant's scratch array ``z``: the largest any form uses (so one plant
#: workspace serves every form).
SCRATCH_SIZE = max(m.SCRATCH_SIZE for m in FORM_MODULES)


def form_keys() -> tuple[str, ...]:
    """The ``form`` keys a vehicle file may have."""
    return VEHICLE_FORMS


def schema_of(form: str):
    """The schema of a ``form`` key (KeyError for an unknown key)."""
    return _BY_KEY[form].Schema


def builtin_vehicles() -> list[str]:
    """Names of the vehicle files shipped with hybridauv."""
    return builtin_names("hybridauv.vehicle")


def vehicle_path(name_or_path: str | Path) -> Path:
    """A built-in vehicle name (``oid1``) or a path to a TOML file."""
    return resolve_data_file("vehicle", "hybridauv.vehicle", name_or_path)


#: How many validated vehicles :func:`load_vehicle` keeps (a study loads a handful of files).
LOADED_VEHICLES_KEPT = 32


def load_vehicle(name_or_path: str | Path):
    """Load and validate a vehicle data file (a built-in name or a path).

    The file's top-level ``form`` key chooses the schema: ``"matrix"`` (the default) gives a
    :class:`~hybridauv.vehicle.params.Vehicle`, ``"coefficients"`` a
    :class:`~hybridauv.vehicle.coefficients.CoefficientVehicle`, ``"torpedo"`` a
    :class:`~hybridauv.vehicle.torpedo.TorpedoVehicle`.

    The validated vehicle (frozen) is kept per path and file content: loading the same bytes
    again returns it without parsing and validating them again (``reproduce`` loaded the
    same vehicle files ~120 times, ~10 ms each); a changed file is read afresh.
    """
    path = vehicle_path(name_or_path)
    try:
        content = path.read_bytes()
    except OSError:
        return _validated_vehicle(path, None)  # read_toml says why
    return _kept_vehicle(str(path), content)


@lru_cache(maxsize=LOADED_VEHICLES_KEPT)
def _kept_vehicle(path: str, content: bytes):
    return _validated_vehicle(Path(path), content)


def _validated_vehicle(path: Path, content: bytes | None):
    data = read_toml(path) if content is None else read_toml_bytes(path, content)
    form = data.get("form", DEFAULT_FORM)
    if form not in form_keys():
        raise ConfigError(f"{path}: form = {form!r}: must be one of {list(form_keys())}")
    return validate_mapping(schema_of(form), data, str(path))


def form_module(vehicle) -> ModuleType:
    """The module of a validated vehicle's form."""
    return _BY_SCHEMA[type(vehicle)]


def has_matrices(vehicle) -> bool:
    """True if the vehicle's form states M, C(nu) and D(nu) as matrices (:func:`matrices`)."""
    return hasattr(form_module(vehicle), "matrices")


def matrices(vehicle):
    """(RigidBodyArrays, HydroArrays, damping) of a vehicle whose form states M, C(nu) and
    D(nu) as matrices (``damping(hydro, nu_r, out)``: its viscous forces); None otherwise."""
    hook = getattr(form_module(vehicle), "matrices", None)
    return None if hook is None else hook(vehicle)


def is_perturbable(vehicle) -> bool:
    """True if Monte Carlo perturbations apply to the vehicle's form."""
    return form_module(vehicle).PERTURBABLE


def table_actuator(vehicle, j: int):
    """(kind, par) of actuator ``j`` when its force is the vehicle form's own (a table
    actuator: kind ``"surface"`` or ``"propeller"``, par its parameter row), else None."""
    hook = getattr(form_module(vehicle), "table_actuator", None)
    return None if hook is None else hook(vehicle, j)


def build_form(vehicle):
    """(RigidBodyArrays, HydroArrays) of a validated vehicle of any form."""
    return form_module(vehicle).build(vehicle)


def hydrodynamic_forces(hydro, nu, nu_r, states, terms, z, f, out):
    """Add the hydrodynamic forces of ``hydro``'s form into ``out`` (6,), N and N m.

    Parameters
    ----------
    hydro : the form's HydroArrays
    nu, nu_r : (6,) float64, velocity and velocity relative to the water (body; m/s, rad/s)
    states : (n_act,) float64, actuator states
    terms : int, bit set of :mod:`hybridauv.vehicle.terms`
    z, f : scratch, (SCRATCH_SIZE,) and (6,) float64
    out : (6,) float64, added to
    """
    _BY_ARRAYS[type(hydro)].forces(hydro, nu, nu_r, states, terms, z, f, out)


@overload(hydrodynamic_forces, jit_options={"_nrt": False}, inline="always")
def _hydrodynamic_forces(hydro, nu, nu_r, states, terms, z, f, out):
    kernel = _BY_ARRAYS[hydro.instance_class].forces
    return lambda hydro, nu, nu_r, states, terms, z, f, out: kernel(hydro, nu, nu_r, states, terms, z, f, out)
