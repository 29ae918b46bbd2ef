"""The control laws behind one interface, and the registry that lists them.

A *law* is one module exporting the same names (the contract; ``tests/test_laws.py``
checks every registered law against it):

=========================  ================================================================
``KIND``                   the controller file's ``kind`` key
``SUMMARY``                one line for the CLI's help and the docs
``Config``                 the validated controller (pydantic, frozen, unknown keys refused):
                           :class:`~hybridauv.control.config.ControllerBase` + ``kind`` +
                           its four DOF sections (``surge``, ``heave``, ``pitch``, ``yaw``)
``Gains``                  its kernel arrays (a NamedTuple of (6,) arrays and floats)
``gains(cfg)``             -> Gains
``step``                   kernel ``step(g, e_n, ed_n, u_n, dt, limit, mem, fb, static,
                           mem_out, internals)``: per controlled DOF, the feedback part
                           ``fb`` (% of the DOF's authority at the current speed), the static
                           part ``static`` (% of force_scale), the new memory ``mem_out``
                           and the logged ``internals`` (len(INTERNALS) x 6, flat)
``trim_memory``            kernel ``trim_memory(g, trim_pct, mem_out)``: the memories that make
                           the output at zero error equal the trim force (bumpless start)
``INTERNALS``              ((name prefix, unit), ...) of the logged internals
``TUNED``                  ``section.key`` gains a tuning study searches by default
``GAIN_KEYS``              the DOF-section keys that are gains
``check_vehicle(cfg, v)``  the law's own rules against a vehicle (ConfigError)
``design_section(d)``      the gain procedure's DOF section from
                           :class:`~hybridauv.control.config.DesignInputs`
``design_description``     ``(vehicle_name, design_speed) -> str``
=========================  ================================================================

:data:`LAW_MODULES` lists the built-in laws. A law from outside the package (a user's own)
is registered by :func:`register_law`, or, for every process and command at once, by an
entry point of the group ``hybridauv.laws`` in the user's package metadata
(``[project.entry-points."hybridauv.laws"] mylaw = "mypackage.mylaw"``), loaded when this
module is first imported; one that fails to load is skipped with a warning naming it. The stack calls :func:`law_step` and
:func:`law_trim_memory`, which pick the law's kernel from the type of its gains when Numba
compiles the stack, so a compiled stack contains one law's code only.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from types import ModuleType

import numpy as np
from numba.extending import overload

from ...core.config import builtin_names, read_toml, resolve_data_file, validate_mapping
from ...core.errors import ConfigError
from ...core.state import CONTROLLED_DOFS
from . import msc, pid, splane

__all__ = ["LAW_MODULES", "register_law", "law_kinds", "law_module", "builtin_controllers",
           "controller_path", "controller_from_mapping", "load_controller", "check_against_vehicle",
           "law_step", "law_trim_memory", "CONTRACT", "ENTRY_POINT_GROUP"]

#: The built-in laws, in the order the paper's comparisons list them.
LAW_MODULES: tuple[ModuleType, ...] = (splane, msc, pid)

#: The names every law module exports (the contract above).
CONTRACT = ("KIND", "SUMMARY", "Config", "Gains", "gains", "step", "trim_memory", "INTERNALS", "TUNED",
            "GAIN_KEYS", "check_vehicle", "design_section", "design_description")

_BY_KIND: dict[str, ModuleType] = {}
_BY_GAINS: dict[type, ModuleType] = {}


def register_law(module: ModuleType) -> ModuleType:
    """Add a law module to the registry (its ``KIND`` must be new); returns it.

    Raises TypeError naming the missing contract names. A registered law takes part in
    everything that loops the registry: controller files of its kind, the stack, the
    gain procedure (``design``), tuning, the scenario's default variants.
    """
    missing = [n for n in CONTRACT if not hasattr(module, n)]
    if missing:
        raise TypeError(f"law module {module.__name__} lacks {missing} (the contract: hybridauv.control.laws)")
    kind = module.KIND
    if _BY_KIND.get(kind, module) is not module:
        raise ValueError(f"a law of kind {kind!r} is already registered ({_BY_KIND[kind].__name__})")
    _BY_KIND[kind] = module
    _BY_GAINS[module.Gains] = module
    return module


#: The entry-point group of laws from other packages.
ENTRY_POINT_GROUP = "hybridauv.laws"


def _register_entry_points() -> None:
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            register_law(ep.load())
        except Exception as exc:  # a broken plug-in must not break every command
            warnings.warn(f"law plug-in {ep.name!r} ({ep.value}, entry point group {ENTRY_POINT_GROUP!r}) "
                          f"not registered: {type(exc).__name__}: {exc}", stacklevel=2)


for _m in LAW_MODULES:
    register_law(_m)
_register_entry_points()


def law_kinds() -> tuple[str, ...]:
    """The ``kind`` keys of every registered law (built-in first)."""
    return tuple(_BY_KIND)


def law_module(kind_or_config) -> ModuleType:
    """The law module of a ``kind`` key or of a validated configuration (KeyError if unknown)."""
    kind = kind_or_config if isinstance(kind_or_config, str) else kind_or_config.kind
    return _BY_KIND[kind]


def builtin_controllers() -> list[str]:
    """Names of the controller files shipped with hybridauv (``msc_oid1``, ...)."""
    return builtin_names("hybridauv.control")


def controller_path(name_or_path: str | Path) -> Path:
    """A built-in controller name (``msc_oid1``) or a path to a TOML file."""
    return resolve_data_file("controller", "hybridauv.control", name_or_path)


def controller_from_mapping(data: dict, source: str = "<controller>"):
    """Validate a controller mapping (as read from TOML); ``source`` names it in errors."""
    kind = data.get("kind")
    if kind not in _BY_KIND:
        raise ConfigError(f"{source}: kind = {kind!r}: must be one of {sorted(_BY_KIND)}")
    cfg = validate_mapping(_BY_KIND[kind].Config, data, source)
    cfg._source = source
    return cfg


def load_controller(name_or_path: str | Path, vehicle=None):
    """Load and validate a controller file; with ``vehicle``, also check it against the vehicle."""
    path = controller_path(name_or_path)
    cfg = controller_from_mapping(read_toml(path), str(path))
    if vehicle is not None:
        check_against_vehicle(cfg, vehicle)
    return cfg


def check_against_vehicle(cfg, vehicle, check_speed: float | None = None) -> None:
    """Rules that need the vehicle; raises :class:`ConfigError` naming the key.

    * every actuator named in ``[allocation]`` exists in the vehicle, and a surface is
      listed under ``surfaces``, a propeller or tunnel thruster under ``thrusters``;
    * each listed actuator can act on its DOF: its effectiveness on that DOF at
      ``check_speed`` (default: the vehicle's cruise speed, straight ahead) is non-zero;
    * a split DOF whose thruster group (or surface group) is empty is allowed: that group's
      share then goes to the other group (see the allocation docs);
    * the law's own rules (its module's ``check_vehicle``).

    A configuration already checked against this very vehicle object is not checked again
    (a run loads, validates and builds the stack from the same two objects).
    """
    if getattr(cfg, "_checked_vehicle", None) is vehicle and check_speed is None:
        return
    from ...actuators.models import SURFACE, _actuator_effectiveness, build_actuators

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
                _actuator_effectiveness(act, j, nu_r, b)
                scale = cfg.dof(dof).force_scale
                lo, hi = act.cmd_min[j], act.cmd_max[j]
                reach = abs(b[idx]) * max(abs(lo), abs(hi))
                if not reach > 1e-6 * scale:
                    raise ConfigError(
                        f"{cfg.source}: {key} = {name!r}: actuator cannot act on {dof} "
                        f"(effectiveness {b[idx]:.3g} at u = {speed} m/s; rule: every "
                        f"listed actuator must produce force in its DOF)")
    law_module(cfg).check_vehicle(cfg, vehicle)
    if check_speed is None:
        cfg._checked_vehicle = vehicle


# --------------------------------------------------------------------------- generic kernels
def law_step(g, e_n, ed_n, u_n, dt, limit, mem, fb, static, mem_out, internals):
    """One step of the law whose gains are ``g`` (the law module's ``step``; module doc).

    Parameters
    ----------
    g : the law's Gains
    e_n, ed_n : (6,) float64, normalised errors and error rates
    u_n : float, normalised speed u / u_ref
    dt : float, s
    limit : (6,) float64, output limits, %
    mem : (6,) float64, memories before the step
    fb, static, mem_out : (6,) float64, written: feedback %, static %, memories after
    internals : (len(INTERNALS) * 6,) float64, written
    """
    _BY_GAINS[type(g)].step(g, e_n, ed_n, u_n, dt, limit, mem, fb, static, mem_out, internals)


def law_trim_memory(g, trim_pct, mem_out):
    """The memories at trim of the law whose gains are ``g`` (``trim_pct`` (6,) %)."""
    _BY_GAINS[type(g)].trim_memory(g, trim_pct, mem_out)


@overload(law_step, inline="always")
def _law_step(g, e_n, ed_n, u_n, dt, limit, mem, fb, static, mem_out, internals):
    kernel = _BY_GAINS[g.instance_class].step
    return lambda g, e_n, ed_n, u_n, dt, limit, mem, fb, static, mem_out, internals: kernel(
        g, e_n, ed_n, u_n, dt, limit, mem, fb, static, mem_out, internals)


@overload(law_trim_memory, inline="always")
def _law_trim_memory(g, trim_pct, mem_out):
    kernel = _BY_GAINS[g.instance_class].trim_memory
    return lambda g, trim_pct, mem_out: kernel(g, trim_pct, mem_out)
