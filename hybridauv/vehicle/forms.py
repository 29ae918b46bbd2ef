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
``HAS_MATRICES``    M, C(nu), D(nu) exist as matrices (the eq. 16 margin)
``PERTURBABLE``     Monte Carlo perturbations apply to its keys
==================  ===================================================================

:data:`FORM_MODULES` lists them; adding a form is one module plus one entry there. The
plant calls :func:`hydrodynamic_forces`, which picks the form's kernel from the type of
the arrays when Numba compiles the plant, so a compiled step contains one form's code only.
"""

from __future__ import annotations

from types import ModuleType
from typing import Annotated, Union

from numba.extending import overload
from pydantic import Field

from . import coefficients, dynamics, torpedo

#: Every form module (one entry per form).
FORM_MODULES: tuple[ModuleType, ...] = (dynamics, coefficients, torpedo)

#: The form a file without a ``form`` key is in.
DEFAULT_FORM = dynamics.FORM

#: Any validated vehicle, discriminated by its ``form`` key.
AnyVehicle = Annotated[Union[tuple(m.Schema for m in FORM_MODULES)], Field(discriminator="form")]

_BY_KEY = {m.FORM: m for m in FORM_MODULES}
_BY_SCHEMA = {m.Schema: m for m in FORM_MODULES}
_BY_ARRAYS = {m.HydroArrays: m for m in FORM_MODULES}

VEHICLE_FORMS = tuple(_BY_KEY)


def form_keys() -> tuple[str, ...]:
    """The ``form`` keys a vehicle file may have."""
    return VEHICLE_FORMS


def schema_of(form: str):
    """The schema of a ``form`` key (KeyError for an unknown key)."""
    return _BY_KEY[form].Schema


def form_module(vehicle) -> ModuleType:
    """The module of a validated vehicle's form."""
    return _BY_SCHEMA[type(vehicle)]


def has_matrices(vehicle) -> bool:
    """True if the vehicle's form states M, C(nu) and D(nu) as matrices."""
    return form_module(vehicle).HAS_MATRICES


def is_perturbable(vehicle) -> bool:
    """True if Monte Carlo perturbations apply to the vehicle's form."""
    return form_module(vehicle).PERTURBABLE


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
    z, f : scratch, (MAX_TABLE_VARIABLES,) and (6,) float64
    out : (6,) float64, added to
    """
    _BY_ARRAYS[type(hydro)].forces(hydro, nu, nu_r, states, terms, z, f, out)


@overload(hydrodynamic_forces, jit_options={"_nrt": False}, inline="always")
def _hydrodynamic_forces(hydro, nu, nu_r, states, terms, z, f, out):
    kernel = _BY_ARRAYS[hydro.instance_class].forces
    return lambda hydro, nu, nu_r, states, terms, z, f, out: kernel(hydro, nu, nu_r, states, terms, z, f, out)
