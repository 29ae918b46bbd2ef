"""Perturbations of a run for Monte Carlo studies: which parameter, by which distribution.

A perturbation names one parameter of the plant or of the run's conditions, a
distribution (``normal`` or ``uniform``) and whether its numbers are *relative*
(fractions of the nominal value: value = nominal * (1 + d)) or *absolute* (offsets in the
parameter's SI unit: value = nominal + d). The controller never sees a perturbation: it
keeps the nominal vehicle.

Two ways to write one (both documented in ``docs/studies.md``):

* the short grammar of ``--vary``::

      NAME=normal(MEAN, STD[, TRUNCATE])      NAME=uniform(LOW, HIGH)

  numbers with a ``%`` suffix are relative (``mass=normal(0, 3%)``), numbers without it
  absolute in SI (``current.speed=uniform(0, 0.4)``); angle parameters accept a ``deg``
  suffix (``current.direction=uniform(-180deg, 180deg)``). ``TRUNCATE`` (in standard
  deviations, default 3) bounds a normal draw to mean +- TRUNCATE * STD;
* a TOML file of ``[[vary]]`` tables with keys ``parameter``, ``distribution``,
  ``mean``/``std``/``truncate`` or ``low``/``high`` (``*_deg`` for angles) and
  ``relative`` (true: the numbers are fractions, 0.03 = 3 %).

Every perturbation is checked before any run: the name must be known (see
:data:`PARAMETERS`), the vehicle must have the parameter, a relative perturbation needs a
non-zero nominal, and the whole support of the distribution (a normal is always
truncated) must keep the value physical (mass, buoyancy, inertia > 0, added mass, damping,
noise and current speed >= 0). Parameters that constrain each other (the inertia
moments: triangle inequality; the added-mass and damping matrices: positive
semi-definite) are checked at every corner of their joint support by the vehicle's own
validation. A violation is a :class:`~hybridauv.core.errors.ConfigError` naming the
spec, the value reached and the rule.
"""

from __future__ import annotations

import difflib
import itertools
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Callable, Literal

import numpy as np
from pydantic import Field, ValidationError, model_validator

from ..core.config import FrozenModel, format_validation_error, read_toml, validate_mapping
from ..vehicle.forms import is_perturbable
from ..core.errors import ConfigError

__all__ = ["DOF_NAMES", "MAX_REJECTIONS", "MIN_TRUNCATE", "Conditions", "NOISE_KEYS", "ParameterInfo",
           "VARIED_FAULTS", "FAULT_FIELDS", "FAULT_CHOICES", "parse_option", "PARAMETERS",
           "parameter_table", "Pos", "Perturbation", "parse_vary", "load_vary_file", "parse_vary_options",
           "PerturbationSet", "check_perturbations"]

#: DOF names in the order of the 6-DOF vectors (used in parameter names).
DOF_NAMES = ("surge", "sway", "heave", "roll", "pitch", "yaw")
#: Most draws a truncated normal may reject before the spec is declared unusable.
MAX_REJECTIONS = 10_000
#: Smallest truncation accepted, in standard deviations (acceptance >= 38 %).
MIN_TRUNCATE = 0.5


# --------------------------------------------------------------------------- conditions
@dataclass(frozen=True)
class Conditions:
    """What one run is made of, besides the controller.

    Attributes
    ----------
    vehicle : Vehicle
        The plant (perturbed or nominal).
    current_ned : (3,) numpy.ndarray
        Ocean current, m/s, NED.
    eta0, nu0 : (6,) numpy.ndarray
        Initial pose (m, rad; NED) and velocity (m/s, rad/s; body).
    noise_std : (12,) numpy.ndarray
        Standard deviation of the sensor noise on [eta, nu] (m, rad, m/s, rad/s).
    values : dict
        The realised value of each perturbed parameter, by name.
    """

    vehicle: object
    current_ned: np.ndarray
    eta0: np.ndarray
    nu0: np.ndarray
    noise_std: np.ndarray
    values: dict
    faults: tuple = ()  # the scenario's injected faults, with their perturbed times / magnitudes


def _thaw(obj):
    """A model dump with tuples turned into lists (so it can be edited in place)."""
    if isinstance(obj, dict):
        return {k: _thaw(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_thaw(v) for v in obj]
    return obj


NOISE_KEYS = ("position", "depth", "attitude", "velocity", "rate")


def _noise_vector(noise: dict) -> np.ndarray:
    return np.array([noise["position"], noise["position"], noise["depth"], *([noise["attitude"]] * 3),
                     *([noise["velocity"]] * 3), *([noise["rate"]] * 3)], dtype=np.float64)


class _State:
    """The editable form of a run's conditions while perturbations are applied."""

    def __init__(self, vehicle, scenario, need_vehicle: bool):
        self.vehicle_model = vehicle
        self.vehicle = _thaw(vehicle.model_dump()) if need_vehicle else None
        c = np.asarray(scenario.current.velocity_ned, dtype=float)
        self.current_speed = float(math.hypot(c[0], c[1]))
        self.current_direction = float(math.atan2(c[1], c[0])) if self.current_speed > 0 else 0.0
        self.current_down = float(c[2])
        self.eta0 = [float(v) for v in scenario.initial.eta]
        self.nu0 = [float(v) for v in scenario.initial.nu]
        self.noise = {k: float(getattr(scenario.noise, k)) for k in NOISE_KEYS}
        self.faults = [f.model_dump() for f in getattr(scenario, "faults", ())]

    def conditions(self, values: dict) -> Conditions:
        if self.vehicle is None:
            vehicle = self.vehicle_model
        else:
            vehicle = type(self.vehicle_model).model_validate(self.vehicle)
        cur = np.array([self.current_speed * math.cos(self.current_direction),
                        self.current_speed * math.sin(self.current_direction), self.current_down])
        return Conditions(vehicle, cur, np.array(self.eta0), np.array(self.nu0), _noise_vector(self.noise),
                          dict(values), self.fault_models())

    def fault_models(self) -> tuple:
        """The faults as validated models (pydantic ValidationError if a draw broke one)."""
        from pydantic import TypeAdapter

        from ..simulation.faults import Fault

        adapter = TypeAdapter(Fault)
        return tuple(adapter.validate_python(f) for f in self.faults)


# --------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class ParameterInfo:
    """A parameter that can be perturbed.

    ``lower`` is the physical bound (the value must stay >= it, or > it when ``strict``);
    ``block`` groups parameters whose validity is checked jointly (at the corners of
    their support); ``vehicle`` marks a parameter of the (matrix-form) vehicle file.
    """

    name: str
    unit: str
    description: str
    get: Callable[[_State], float | None]
    set: Callable[[_State, float], None]
    lower: float | None = None
    strict: bool = False
    angle: bool = False
    vehicle: bool = False
    block: str = ""
    discrete: bool = False  # drawn by choice(...) among named options (get/set take the option text)


def _vget(*path):
    def get(s: _State):
        node = s.vehicle
        for p in path:
            node = node[p]
        return float(node)
    return get


def _vset(*path):
    def set_(s: _State, value: float):
        node = s.vehicle
        for p in path[:-1]:
            node = node[p]
        node[path[-1]] = float(value)
    return set_


def _buoyancy_get(s: _State):
    env = s.vehicle["environment"]
    return env["rho"] * env["g"] * s.vehicle["rigid_body"]["displaced_volume"]


def _buoyancy_set(s: _State, value: float):
    env = s.vehicle["environment"]
    s.vehicle["rigid_body"]["displaced_volume"] = value / (env["rho"] * env["g"])


def _added_get(i):
    def get(s: _State):
        a = s.vehicle["added_mass"]
        return a["diagonal"][i] if a.get("diagonal") is not None else a["matrix"][i][i]
    return get


def _added_set(i):
    def set_(s: _State, value: float):
        a = s.vehicle["added_mass"]
        if a.get("diagonal") is not None:
            a["diagonal"][i] = value
        else:
            a["matrix"][i][i] = value
    return set_


def _scale_matrix(node, key, factor):
    if node.get(key) is None:
        return
    v = node[key]
    node[key] = [[x * factor for x in row] for row in v] if isinstance(v[0], list) else [x * factor for x in v]


def _inertia_scale_set(s: _State, factor: float):
    _scale_matrix(s.vehicle["rigid_body"], "inertia_cg", factor)


def _added_scale_set(s: _State, factor: float):
    # the value is the factor applied on top of the current matrix (nominal factor 1)
    _scale_matrix(s.vehicle["added_mass"], "matrix", factor)
    _scale_matrix(s.vehicle["added_mass"], "diagonal", factor)


def _lin_get(i):
    def get(s: _State):
        d = s.vehicle["damping"]
        if d.get("linear") is not None:
            return d["linear"][i][i]
        if d.get("linear_diagonal") is not None:
            return d["linear_diagonal"][i]
        return 0.0
    return get


def _lin_set(i):
    def set_(s: _State, value: float):
        d = s.vehicle["damping"]
        if d.get("linear") is not None:
            d["linear"][i][i] = value
        else:
            if d.get("linear_diagonal") is None:
                d["linear_diagonal"] = [0.0] * 6
            d["linear_diagonal"][i] = value
    return set_


def _damping_scale_set(s: _State, factor: float):
    d = s.vehicle["damping"]
    _scale_matrix(d, "linear", factor)
    _scale_matrix(d, "linear_diagonal", factor)
    d["quadratic"] = [q * factor for q in d["quadratic"]]
    if d.get("crossflow") is not None:
        d["crossflow"]["cd"] *= factor


def _optional_get(section, key):
    def get(s: _State):
        node = s.vehicle["damping"].get(section)
        return None if node is None else float(node[key])
    return get


def _attr(name, index=None):
    def get(s: _State):
        obj = getattr(s, name)
        return float(obj if index is None else obj[index])

    def set_(s: _State, value: float):
        if index is None:
            setattr(s, name, float(value))
        else:
            getattr(s, name)[index] = float(value)
    return get, set_


def _noise(key):
    return (lambda s: s.noise[key]), (lambda s, v: s.noise.__setitem__(key, float(v)))


#: Faults of a scenario whose times and magnitudes can be drawn (``faults.0`` .. ``faults.3``).
VARIED_FAULTS = 4
#: Fault fields that can be drawn: (field, unit, description, lower bound).
FAULT_FIELDS = (("start", "s", "start time", 0.0), ("end", "s", "end time", 0.0),
                ("efficiency", "1", "force factor of a degraded actuator", 0.0),
                ("position", "rpm, N or rad", "position of a stuck actuator", None),
                ("bias", "SI", "bias of a measurement channel", None),
                ("std", "SI", "standard deviation of a noise burst", 0.0))


def _fault_getter(i: int, key: str, convert):
    """Getter of key ``key`` of the scenario's fault ``i`` (None if there is no such fault or key)."""
    def get(s: _State):
        if i >= len(s.faults):
            return None
        value = s.faults[i].get(key)
        return None if value is None else convert(value)
    return get


def _fault_field(i: int, key: str):
    def set_(s: _State, value: float):
        s.faults[i][key] = float(value)
    return _fault_getter(i, key, float), set_


#: Fault keys drawn among named options: (key, description).
FAULT_CHOICES = (("kind", "kind of the scenario's fault {i} ([[faults]] entry {n}): stuck, loss, degraded "
                          "(an actuator fault) or bias, freeze, dropout, noise (a channel fault)"),
                 ("actuator", "actuator of the scenario's fault {i} ([[faults]] entry {n}), by name"),
                 ("channel", "measured channel of the scenario's fault {i} ([[faults]] entry {n}): x y z phi "
                             "theta psi u v w p q r"))


def parse_option(text: str) -> tuple[str, dict[str, float]]:
    """A choice option ``NAME`` or ``NAME(KEY=NUMBER, ...)`` as (name, {key: value}) (ValueError
    naming the text if it is neither)."""
    m = _OPTION.match(text)
    if not m:
        raise ValueError(f"option '{text}' is not NAME or NAME(KEY=NUMBER, ...)")
    fields = {}
    if m.group(2) is not None and m.group(2).strip():
        for item in m.group(2).split(","):
            key, eq, number = item.partition("=")
            key = key.strip()
            if not eq or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", key):
                raise ValueError(f"option '{text}': '{item.strip()}' is not KEY=NUMBER")
            if key in fields:
                raise ValueError(f"option '{text}': '{key}' is given twice")
            try:
                fields[key] = float(number)
            except ValueError:
                raise ValueError(f"option '{text}': {key} = '{number.strip()}' is not a number (SI)") from None
            if not math.isfinite(fields[key]):
                raise ValueError(f"option '{text}': {key} = {number.strip()} is not finite")
    return m.group(1), fields


def _fault_choice(i: int, key: str):
    def set_(s: _State, option: str):
        name, fields = parse_option(option)
        if key != "kind":
            s.faults[i][key] = name
            return
        # A fault of the drawn kind: the entry's times and target, its magnitude from the
        # option, else from the entry when the entry has that key.
        from ..simulation.faults import COMMON_FAULT_KEYS, kind_fields

        own = kind_fields(name)
        old = s.faults[i]
        new = {k: v for k, v in old.items() if k in COMMON_FAULT_KEYS or (k in own and v is not None)}
        new.update(fields)
        new["kind"] = name
        s.faults[i] = new
    return _fault_getter(i, key, str), set_


def _build_parameters() -> dict[str, ParameterInfo]:
    P: list[ParameterInfo] = []
    rb = "rigid_body"
    P.append(ParameterInfo("mass", "kg", "mass in air (inertia and r_g unchanged: ballast at the CG)",
                           _vget(rb, "mass"), _vset(rb, "mass"), 0.0, True, vehicle=True))
    P.append(ParameterInfo("buoyancy", "N", "buoyancy rho g V (changes the displaced volume)",
                           _buoyancy_get, _buoyancy_set, 0.0, True, vehicle=True))
    for vec, what in (("r_g", "centre of gravity"), ("r_b", "centre of buoyancy")):
        for i, axis in enumerate("xyz"):
            P.append(ParameterInfo(f"{vec}.{axis}", "m", f"{what}, body {axis}, relative to CO",
                                   _vget(rb, vec, i), _vset(rb, vec, i), vehicle=True))
    for i, axis in enumerate(("xx", "yy", "zz")):
        P.append(ParameterInfo(f"inertia.{axis}", "kg m^2", f"moment of inertia I_{axis} about the CG (diagonal entry)",
                               _vget(rb, "inertia_cg", i, i), _vset(rb, "inertia_cg", i, i), 0.0, True,
                               vehicle=True, block="inertia"))
    P.append(ParameterInfo("inertia.scale", "1", "factor on the whole inertia dyadic (nominal 1; keeps "
                           "the triangle inequality a slender hull sits on)", lambda s: 1.0,
                           _inertia_scale_set, 0.0, True, vehicle=True, block="inertia"))
    for i, dof in enumerate(DOF_NAMES):
        P.append(ParameterInfo(f"added_mass.{dof}", "kg" if i < 3 else "kg m^2", f"diagonal added mass, {dof}",
                               _added_get(i), _added_set(i), 0.0, False, vehicle=True, block="added_mass"))
    P.append(ParameterInfo("added_mass.scale", "1", "factor on the whole added-mass matrix (nominal 1)",
                           lambda s: 1.0, _added_scale_set, 0.0, False, vehicle=True, block="added_mass"))
    for i, dof in enumerate(DOF_NAMES):
        P.append(ParameterInfo(f"damping.linear.{dof}", "N s/m" if i < 3 else "N m s/rad", f"diagonal linear damping, {dof}",
                               _lin_get(i), _lin_set(i), 0.0, False, vehicle=True, block="damping"))
        P.append(ParameterInfo(f"damping.quadratic.{dof}", "N s^2/m^2" if i < 3 else "N m s^2/rad^2",
                               f"quadratic damping, {dof}", _vget("damping", "quadratic", i),
                               _vset("damping", "quadratic", i), 0.0, False, vehicle=True, block="damping"))
    P.append(ParameterInfo("damping.scale", "1",
                           "factor on linear, quadratic and cross-flow damping together (nominal 1)",
                           lambda s: 1.0, _damping_scale_set, 0.0, False, vehicle=True, block="damping"))
    P.append(ParameterInfo("damping.crossflow.cd", "1", "cross-flow drag coefficient",
                           _optional_get("crossflow", "cd"), _vset("damping", "crossflow", "cd"), 0.0,
                           vehicle=True, block="damping"))
    P.append(ParameterInfo("damping.hull_lift.cl_alpha", "1/rad", "hull lift slope",
                           _optional_get("hull_lift", "cl_alpha"), _vset("damping", "hull_lift", "cl_alpha"),
                           0.0, vehicle=True))
    g, s = _attr("current_speed")
    P.append(ParameterInfo("current.speed", "m/s", "horizontal current speed", g, s, 0.0))
    g, s = _attr("current_direction")
    P.append(ParameterInfo("current.direction", "rad",
                           "direction the current flows toward, from north to east", g, s, angle=True))
    g, s = _attr("current_down")
    P.append(ParameterInfo("current.down", "m/s", "vertical current (positive down)", g, s))
    for key, unit, angle in (("position", "m", False), ("depth", "m", False), ("attitude", "rad", True),
                             ("velocity", "m/s", False), ("rate", "rad/s", True)):
        g, s = _noise(key)
        P.append(ParameterInfo(f"noise.{key}", unit, f"sensor noise standard deviation, {key}", g, s, 0.0,
                               angle=angle))
    for i, (name, unit, angle) in enumerate((("x", "m", False), ("y", "m", False), ("z", "m", False),
                                             ("phi", "rad", True), ("theta", "rad", True),
                                             ("psi", "rad", True))):
        g, s = _attr("eta0", i)
        P.append(ParameterInfo(f"initial.{name}", unit, f"initial {name} (earth frame)", g, s, angle=angle))
    for i, (name, unit, angle) in enumerate((("u", "m/s", False), ("v", "m/s", False), ("w", "m/s", False),
                                             ("p", "rad/s", True), ("q", "rad/s", True),
                                             ("r", "rad/s", True))):
        g, s = _attr("nu0", i)
        P.append(ParameterInfo(f"initial.{name}", unit, f"initial {name} (body frame)", g, s, angle=angle))
    for i in range(VARIED_FAULTS):
        for key, unit, what, lower in FAULT_FIELDS:
            g, s = _fault_field(i, key)
            P.append(ParameterInfo(f"faults.{i}.{key}", unit, f"{what} of the scenario's fault {i} ([[faults]] "
                                   f"entry {i + 1})", g, s, lower, block="faults"))
        for key, what in FAULT_CHOICES:
            g, s = _fault_choice(i, key)
            P.append(ParameterInfo(f"faults.{i}.{key}", "-", what.format(i=i, n=i + 1), g, s, block="faults",
                                   discrete=True))
    return {p.name: p for p in P}


#: Every parameter that can be perturbed, by name.
PARAMETERS: dict[str, ParameterInfo] = _build_parameters()


def parameter_table() -> str:
    """A plain-text list of the parameters (name, unit, bound, description)."""
    lines = []
    for p in PARAMETERS.values():
        bound = "" if p.lower is None else f" (must stay {'>' if p.strict else '>='} {p.lower:g})"
        if p.discrete:
            bound = " (choice(...) only)"
        lines.append(f"{p.name:28s} [{p.unit}]{bound}: {p.description}")
    return "\n".join(lines)


def _unknown(name: str, where: str) -> ConfigError:
    close = difflib.get_close_matches(name, list(PARAMETERS), n=3, cutoff=0.6)
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    return ConfigError(f"{where}: unknown parameter '{name}'{hint} (rule: one of the names listed "
                       f"in docs/studies.md or by `hybridauv montecarlo --list-parameters`)")


# --------------------------------------------------------------------------- models
Pos = Annotated[float, Field(gt=0.0)]


class Perturbation(FrozenModel):
    """One perturbed parameter (see module doc). Relative numbers are fractions."""

    parameter: str
    distribution: Literal["normal", "uniform", "choice"]
    options: tuple[str, ...] | None = None  # choice: the named options, each drawn with equal probability
    mean: float | None = None
    std: Pos | None = None
    truncate: Annotated[float, Field(ge=MIN_TRUNCATE)] = 3.0
    low: float | None = None
    high: float | None = None
    relative: bool = False
    source: str = ""  # where it was written (the --vary text or file), for messages

    @model_validator(mode="after")
    def _check(self) -> "Perturbation":
        info = PARAMETERS.get(self.parameter)
        if info is not None and info.discrete != (self.distribution == "choice"):
            if info.discrete:
                raise ValueError(f"{self.parameter} is drawn among named options: give "
                                 f"{self.parameter}=choice(A, B, ...) (TOML: distribution = 'choice', options = [...])")
            raise ValueError(f"choice(...) draws among named options; {self.parameter} is a number "
                             f"({info.unit}): use normal or uniform")
        if self.distribution == "choice":
            if self.options is None or len(self.options) < 2:
                raise ValueError("a choice needs at least two options (one option is not a draw: set it in "
                                 "the scenario)")
            if len(set(self.options)) != len(self.options):
                raise ValueError(f"options {list(self.options)} repeat an option")
            for option in self.options:
                parse_option(option)
            if (self.mean, self.std, self.low, self.high) != (None, None, None, None) or self.relative:
                raise ValueError("a choice takes 'options' only (not mean/std/low/high/relative)")
            return self
        if self.options is not None:
            raise ValueError(f"'options' belong to a choice, not to a {self.distribution} distribution")
        if self.distribution == "normal":
            if self.std is None:
                raise ValueError("a normal distribution needs 'std' (> 0)")
            if self.low is not None or self.high is not None:
                raise ValueError("a normal distribution takes 'mean', 'std', 'truncate' (not 'low'/'high')")
        else:
            if self.low is None or self.high is None:
                raise ValueError("a uniform distribution needs 'low' and 'high'")
            if self.mean is not None or self.std is not None:
                raise ValueError("a uniform distribution takes 'low' and 'high' (not 'mean'/'std')")
            if not self.high > self.low:
                raise ValueError(f"high ({self.high}) must exceed low ({self.low})")
        return self

    @property
    def info(self) -> ParameterInfo:
        return PARAMETERS[self.parameter]

    def support(self) -> tuple[float, float]:
        """The interval every draw d falls in (a normal is truncated; a choice: option indices)."""
        if self.distribution == "choice":
            return 0.0, float(len(self.options) - 1)
        if self.distribution == "normal":
            mean = self.mean or 0.0
            return mean - self.truncate * self.std, mean + self.truncate * self.std
        return float(self.low), float(self.high)

    def corners(self) -> tuple[float, ...]:
        """The draws at which the support is checked: its two ends, or every option of a choice."""
        if self.distribution == "choice":
            return tuple(float(k) for k in range(len(self.options)))
        return self.support()

    def sample(self, rng: np.random.Generator) -> float:
        """One draw d (fraction if relative, SI offset if absolute; a choice: the option's index)."""
        if self.distribution == "choice":
            return float(rng.integers(len(self.options)))
        if self.distribution == "uniform":
            return float(rng.uniform(self.low, self.high))
        mean = self.mean or 0.0
        for _ in range(MAX_REJECTIONS):
            z = rng.standard_normal()
            if abs(z) <= self.truncate:
                return float(mean + self.std * z)
        raise RuntimeError(f"{self.label()}: no draw inside the truncation after {MAX_REJECTIONS} tries")

    def value(self, nominal: float, d: float) -> float:
        return nominal * (1.0 + d) if self.relative else nominal + d

    def option(self, d: float) -> str:
        """The option of a choice drawn as index ``d``."""
        return self.options[int(d)]

    def label(self) -> str:
        """The perturbation in the short grammar (relative numbers as %)."""
        if self.distribution == "choice":
            return f"{self.parameter}=choice({', '.join(self.options)})"
        angle = PARAMETERS[self.parameter].angle

        def num(x):
            if self.relative:
                return f"{100 * x:g}%"
            return f"{math.degrees(x):g}deg" if angle else f"{x:g}"
        if self.distribution == "normal":
            args = f"{num(self.mean or 0.0)}, {num(self.std)}"
            if self.truncate != 3.0:
                args += f", {self.truncate:g}"
        else:
            args = f"{num(self.low)}, {num(self.high)}"
        return f"{self.parameter}={self.distribution}({args})"


_SPEC = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_.]*)\s*=\s*(normal|uniform|choice)\s*\((.*)\)\s*$")
_OPTION = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:\((.*)\))?\s*$")
_NUMBER = re.compile(r"^([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*(%|deg)?$")


def _split_top_level(text: str) -> list[str]:
    """``text`` split at the commas outside parentheses."""
    parts, depth, start = [], 0, 0
    for k, c in enumerate(text):
        depth += (c == "(") - (c == ")")
        if c == "," and depth == 0:
            parts.append(text[start:k].strip())
            start = k + 1
    parts.append(text[start:].strip())
    return parts


def parse_vary(text: str) -> Perturbation:
    """One perturbation from the short grammar (module doc); errors name the text."""
    where = f"--vary '{text}'"
    m = _SPEC.match(text)
    if not m:
        raise ConfigError(f"{where}: expected NAME=normal(MEAN, STD[, TRUNCATE]), NAME=uniform(LOW, HIGH) or "
                          f"NAME=choice(A, B, ...) (e.g. mass=normal(0, 3%), current.speed=uniform(0, 0.4), "
                          f"faults.0.kind=choice(stuck, loss)) or a TOML file")
    name, dist, args = m.group(1), m.group(2), [a.strip() for a in m.group(3).split(",")]
    if name not in PARAMETERS:
        raise _unknown(name, where)
    info = PARAMETERS[name]
    if dist == "choice" or info.discrete:
        options = tuple(_split_top_level(m.group(3))) if dist == "choice" else None
        if options is not None and info.discrete:
            for option in options:
                if not _OPTION.match(option):
                    raise ConfigError(f"{where}: option '{option}' is not NAME or NAME(KEY=NUMBER, ...) "
                                      f"(e.g. faults.0.kind=choice(stuck, loss, degraded(efficiency=0.5)))")
        return validate_mapping(Perturbation, {"parameter": name, "distribution": dist, "options": options,
                                               "source": where}, where)
    nargs = (2, 3) if dist == "normal" else (2,)
    if len(args) not in nargs:
        want = "(MEAN, STD[, TRUNCATE])" if dist == "normal" else "(LOW, HIGH)"
        raise ConfigError(f"{where}: {dist} takes {want}; got {len(args)} argument(s)")
    values, suffixes = [], []
    for i, a in enumerate(args):
        nm = _NUMBER.match(a)
        if not nm:
            raise ConfigError(f"{where}: '{a}' is not a number (optionally with a '%' or 'deg' suffix)")
        x, suffix = float(nm.group(1)), nm.group(2)
        if dist == "normal" and i == 2:
            if suffix:
                raise ConfigError(f"{where}: TRUNCATE '{a}' is a count of standard deviations (no suffix)")
            values.append(x)
            continue
        if suffix == "deg":
            if not info.angle:
                raise ConfigError(f"{where}: '{a}': 'deg' is accepted only for angle parameters "
                                  f"({name} is in {info.unit})")
            x = math.radians(x)
        values.append(x)
        suffixes.append(suffix)
    relative_marks = {s == "%" for s, v in zip(suffixes, values) if v != 0.0 or s == "%"}
    if relative_marks == {True, False}:
        raise ConfigError(f"{where}: mix of relative ('%') and absolute numbers; give all with '%' "
                          f"(fractions of the nominal value) or none (offsets in {info.unit})")
    relative = relative_marks == {True}
    if relative:
        values = [v / 100.0 if i < 2 else v for i, v in enumerate(values)]
    data = {"parameter": name, "distribution": dist, "relative": relative, "source": where}
    if dist == "normal":
        data.update(mean=values[0], std=values[1])
        if len(values) == 3:
            data["truncate"] = values[2]
    else:
        data.update(low=values[0], high=values[1])
    return validate_mapping(Perturbation, data, where)


def load_vary_file(path: str | Path) -> list[Perturbation]:
    """The ``[[vary]]`` tables of a TOML file (module doc)."""
    path = Path(path)
    data = read_toml(path)
    if set(data) - {"vary"} or not isinstance(data.get("vary"), list) or not data["vary"]:
        raise ConfigError(f"{path}: expected one or more [[vary]] tables and nothing else "
                          f"(keys found: {sorted(data)})")
    out = []
    for i, entry in enumerate(data["vary"]):
        where = f"{path}: vary.{i}"
        if not isinstance(entry, dict):
            raise ConfigError(f"{where}: must be a table")
        entry = dict(entry)
        name = entry.get("parameter")
        if not isinstance(name, str):
            raise ConfigError(f"{where}.parameter: required (a parameter name, e.g. 'mass')")
        if name not in PARAMETERS:
            raise _unknown(name, f"{where}.parameter")
        for key in [k for k in entry if k.endswith("_deg")]:
            base = key[:-4]
            if base not in ("mean", "std", "low", "high"):
                raise ConfigError(f"{where}.{key}: degrees are accepted for mean, std, low, high only")
            if not PARAMETERS[name].angle:
                raise ConfigError(f"{where}.{key}: '{name}' is not an angle ({PARAMETERS[name].unit}); "
                                  f"give '{base}' in SI")
            if base in entry:
                raise ConfigError(f"{where}: give '{base}' or '{key}', not both")
            if entry.get("relative"):
                raise ConfigError(f"{where}.{key}: a relative perturbation takes fractions, not degrees")
            value = entry.pop(key)
            if not isinstance(value, (int, float)):
                raise ConfigError(f"{where}.{key} = {value!r}: must be a number")
            entry[base] = math.radians(value)
        entry.setdefault("source", f"{path} [[vary]] #{i + 1}")
        out.append(validate_mapping(Perturbation, entry, where))
    return out


def parse_vary_options(items) -> list[Perturbation]:
    """``--vary`` values: each a spec in the short grammar or a TOML file of [[vary]] tables."""
    out: list[Perturbation] = []
    for item in items:
        text = str(item)
        if text.endswith(".toml") or (("=" not in text) and Path(text).exists()):
            out.extend(load_vary_file(text))
        else:
            out.append(parse_vary(text))
    return out


def _draw_text(p: Perturbation, d: float) -> str:
    return f"{p.parameter} = {p.option(d)}" if p.distribution == "choice" else f"{p.parameter} draw {d:+.4g}"


def _check_faults_at(cond: Conditions, vehicle, group, corner) -> None:
    """The vehicle's fault rules (actuators, ranges, overlaps) at one corner of the support."""
    from ..simulation.faults import check_faults

    try:
        check_faults(cond.faults, vehicle, "faults")
    except ConfigError as err:
        where = ", ".join(p.source or p.label() for p in group)
        at = ", ".join(_draw_text(p, d) for p, d in zip(group, corner))
        raise ConfigError(f"{where}: at the edge of the distribution ({at}) a fault is not valid: {err}; "
                          f"narrow the distribution or change the options") from None


# --------------------------------------------------------------------------- the set
@dataclass(frozen=True)
class PerturbationSet:
    """The perturbations of a study, checked against its vehicle and scenario.

    Build with :func:`check_perturbations`; :meth:`draw` then :meth:`apply` give one run's
    :class:`Conditions`.
    """

    items: tuple[Perturbation, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.parameter for p in self.items)

    @property
    def needs_vehicle(self) -> bool:
        return any(p.info.vehicle for p in self.items)

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """One draw of every perturbation, in order (fractions or SI offsets)."""
        return np.array([p.sample(rng) for p in self.items], dtype=np.float64)

    def apply(self, vehicle, scenario, draws) -> Conditions:
        """The conditions of a run: nominal ``vehicle`` and ``scenario`` perturbed by ``draws``.

        Perturbations apply in the order given (a ``*.scale`` factor multiplies what the
        earlier entries left).
        """
        state = _State(vehicle, scenario, self.needs_vehicle)
        values = {}
        # Choices first (a fault's drawn kind decides which magnitudes it has), then the
        # numbers; a magnitude the drawn kind does not have is not applied (value NaN).
        pairs = sorted(zip(self.items, draws), key=lambda pd: pd[0].distribution != "choice")
        for p, d in pairs:
            info = p.info
            if p.distribution == "choice":
                value = p.option(float(d))
                info.set(state, value)
            else:
                nominal = info.get(state)
                if nominal is None and info.block == "faults":
                    values[p.parameter] = math.nan
                    continue
                value = p.value(nominal, float(d))
                info.set(state, value)
            values[p.parameter] = value
        return state.conditions({p.parameter: values[p.parameter] for p in self.items})

    def nominal(self, vehicle, scenario) -> Conditions:
        """The unperturbed conditions."""
        return PerturbationSet(()).apply(vehicle, scenario, [])

    def describe(self) -> list[str]:
        return [p.label() for p in self.items]

    def in_newtons(self, vehicle, scenario) -> list[str]:
        """The perturbations of the vertical force balance (``mass``, ``buoyancy``) stated in
        newtons, beside the vehicle's net buoyancy B - W (a 1 % mass change of OID-I is
        647 N of weight against its 152 N net buoyancy): a normal's 1 sigma and support, a
        uniform's range, of the weight or buoyancy change."""
        if not any(p.parameter in ("mass", "buoyancy") and p.distribution != "choice" for p in self.items):
            return []
        state = _State(vehicle, scenario, True)
        g = float(state.vehicle["environment"]["g"])
        net = _buoyancy_get(state) - g * float(vehicle.rigid_body.mass)
        out = []
        for p in self.items:
            if p.parameter not in ("mass", "buoyancy") or p.distribution == "choice":
                continue
            nominal = p.info.get(state)
            per_unit = g if p.parameter == "mass" else 1.0  # N of weight per kg; N per N
            scale = nominal * per_unit if p.relative else per_unit
            lo, hi = p.support()
            what = "weight" if p.parameter == "mass" else "buoyancy"
            spread = f"1 sigma {abs(p.std) * scale:.4g} N, " if p.distribution == "normal" else ""
            out.append(f"`{p.label()}`: {spread}{what} change {lo * scale:+.4g} N to {hi * scale:+.4g} N "
                       f"(net buoyancy B - W = {net:.4g} N)")
        return out


def check_perturbations(items, vehicle, scenario) -> PerturbationSet:
    """Validate perturbations against the vehicle and scenario (module doc); before any run."""
    items = tuple(items)
    seen = {}
    for p in items:
        if p.parameter in seen:
            raise ConfigError(f"{p.source or p.parameter}: parameter '{p.parameter}' is perturbed twice "
                              f"(also by {seen[p.parameter]}); give it once")
        seen[p.parameter] = p.source or p.label()
    perturbable = is_perturbable(vehicle)
    if any(p.info.vehicle for p in items) and not perturbable:
        names = [p.parameter for p in items if p.info.vehicle]
        raise ConfigError(f"--vary {names}: vehicle '{vehicle.name}' is in {vehicle.form} form; vehicle "
                          f"parameters can be perturbed only on matrix-form vehicles (current, noise and "
                          f"initial.* work on every vehicle)")
    varying = [p.parameter for p in items if p.parameter.startswith("current.")]
    if varying and getattr(scenario.current, "table", None) is not None:
        raise ConfigError(f"--vary {varying}: scenario '{scenario.name}' gives its current as a table over time; "
                          f"current.* perturbations need a constant current (current.velocity_ned)")
    state = _State(vehicle, scenario, perturbable)
    for p in items:
        if p.distribution == "choice":
            _check_choice(p, state, vehicle, scenario)
    for p in items:
        where = p.source or p.label()
        info = p.info
        if p.distribution == "choice":
            continue
        nominal = info.get(state)
        if nominal is None and info.block == "faults" and _drawn_kind_has(items, info.name):
            continue  # a drawn kind brings it (checked at every corner below)
        if nominal is None and info.block == "faults":
            raise ConfigError(f"{where}: scenario '{scenario.name}' has no {info.name} (its [[faults]] "
                              f"entry is missing or has no such key); remove this perturbation")
        if nominal is None:
            raise ConfigError(f"{where}: vehicle '{vehicle.name}' has no {info.name} "
                              f"(its file has no such section); remove this perturbation")
        lo, hi = p.support()
        if p.relative and nominal == 0.0:
            raise ConfigError(f"{where}: the nominal {info.name} is 0, so a relative perturbation would do "
                              f"nothing (rule: relative needs a non-zero nominal); give absolute numbers "
                              f"(no '%') in {info.unit}")
        if p.relative and (1.0 + lo) < 0.0:
            trunc = " (normal truncated at mean +- truncate * std)" if p.distribution == "normal" else ""
            raise ConfigError(f"{where}: draws reach a factor 1 + ({lo:g}) < 0 on the nominal {info.name}"
                              f"{trunc}: the sign would flip (rule: relative draws must stay above -100 %)")
        if info.lower is not None:
            reach = min(p.value(nominal, lo), p.value(nominal, hi))
            bad = reach <= info.lower if info.strict else reach < info.lower
            if bad:
                trunc = " (truncated at mean +- truncate * std)" if p.distribution == "normal" else ""
                raise ConfigError(
                    f"{where}: draws reach {info.name} = {reach:.6g} {info.unit}{trunc}, from nominal "
                    f"{nominal:.6g} (rule: {info.name} must stay {'>' if info.strict else '>='} "
                    f"{info.lower:g}); narrow the distribution"
                    f"{' or lower its truncation (third argument)' if p.distribution == 'normal' else ''}")
    _check_blocks(items, vehicle, scenario)
    return PerturbationSet(items)


def _fault_index(name: str) -> tuple[int, str]:
    """(i, key) of a ``faults.<i>.<key>`` parameter name."""
    _, i, key = name.split(".")
    return int(i), key


def _drawn_kind_has(items, name: str) -> bool:
    """True if a kind choice of the same fault has an option giving key ``name``'s field."""
    i, key = _fault_index(name)
    for p in items:
        if p.distribution == "choice" and p.parameter == f"faults.{i}.kind":
            if any(key in parse_option(o)[1] for o in p.options):
                return True
    return False


def _check_choice(p: Perturbation, state: _State, vehicle, scenario) -> None:
    """The options of a choice against the scenario's fault and the vehicle (ConfigError naming
    the spec, the option and what is allowed)."""
    from ..simulation.faults import CHANNELS, FAULT_KINDS, acts_on_actuator, kind_fields

    where = p.source or p.label()
    i, key = _fault_index(p.parameter)
    if i >= len(state.faults):
        raise ConfigError(f"{where}: scenario '{scenario.name}' has no fault {i} (its [[faults]] has "
                          f"{len(state.faults)} entries); remove this perturbation")
    entry = state.faults[i]
    on_actuator = acts_on_actuator(entry["kind"])
    target = entry.get("actuator") if on_actuator else entry.get("channel")
    family = ("actuator" if on_actuator else "channel",
              tuple(k for k in FAULT_KINDS if acts_on_actuator(k) == on_actuator))
    if key == "kind":
        for option in p.options:
            name, fields = parse_option(option)
            if name not in FAULT_KINDS:
                close = difflib.get_close_matches(name, FAULT_KINDS, n=1)
                hint = f"; did you mean '{close[0]}'?" if close else ""
                raise ConfigError(f"{where}: option '{option}': unknown fault kind '{name}'{hint} (kinds: "
                                  f"{', '.join(FAULT_KINDS)})")
            if acts_on_actuator(name) != on_actuator:
                raise ConfigError(f"{where}: option '{option}': fault {i} acts on {family[0]} '{target}', so its "
                                  f"kind must be one of {', '.join(family[1])} (a drawn kind acts on the entry's "
                                  f"{family[0]})")
            own = kind_fields(name)
            for field in fields:
                if field not in own:
                    takes = ", ".join(own) if own else "no value"
                    raise ConfigError(f"{where}: option '{option}': '{field}' is not a field of a {name} fault "
                                      f"(a {name} fault takes {takes})")
            for field, required in own.items():
                if required and field not in fields and entry.get(field) is None:
                    raise ConfigError(f"{where}: option '{option}': a {name} fault needs {field}, and fault {i} "
                                      f"('{entry['kind']}') has none: give it in the option, e.g. "
                                      f"{name}({field}=...)")
        return
    names = [a.name for a in vehicle.actuators] if key == "actuator" else list(CHANNELS)
    want_actuator = key == "actuator"
    if want_actuator != on_actuator:
        raise ConfigError(f"{where}: fault {i} is a {entry['kind']} fault on {family[0]} '{target}': draw its "
                          f"faults.{i}.{'actuator' if on_actuator else 'channel'}, not its {key}")
    for option in p.options:
        name, fields = parse_option(option)
        if fields:
            raise ConfigError(f"{where}: option '{option}': {key} options are names only")
        if name not in names:
            what = f"vehicle '{vehicle.name}' has no actuator" if want_actuator else "no measured channel"
            raise ConfigError(f"{where}: option '{option}': {what} '{name}' (allowed: {', '.join(names)})")


def _check_blocks(items, vehicle, scenario) -> None:
    """Every corner of the joint support of each block, validated by the vehicle schema."""
    blocks: dict[str, list[int]] = {}
    for i, p in enumerate(items):
        if p.info.block:
            blocks.setdefault(p.info.block, []).append(i)
    for block, idx in blocks.items():
        if len(idx) > 12:  # 4096 corners: check the members one at a time instead
            groups = [[i] for i in idx]
        else:
            groups = [idx]
        for group in groups:
            for corner in itertools.product(*[items[i].corners() for i in group]):
                sub = PerturbationSet(tuple(items[i] for i in group))
                try:
                    cond = sub.apply(vehicle, scenario, corner)
                    if block == "faults":
                        _check_faults_at(cond, vehicle, [items[i] for i in group], corner)
                except ValidationError as err:
                    if block == "faults":  # from the fault models (start < end, efficiency < 1, ...)
                        where = ", ".join(items[i].source or items[i].label() for i in group)
                        at = ", ".join(_draw_text(items[i], c) for i, c in zip(group, corner))
                        reason = "; ".join(format_validation_error("fault", err).splitlines())
                        raise ConfigError(f"{where}: at the edge of the distribution ({at}) a fault is not "
                                          f"valid: {reason}; narrow the distribution or change the options") from None
                    # from the vehicle schema
                    where = ", ".join(items[i].source or items[i].label() for i in group)
                    reason = "; ".join(format_validation_error("vehicle", err).splitlines())
                    at = ", ".join(f"{items[i].parameter} draw {c:+.4g}" for i, c in zip(group, corner))
                    raise ConfigError(f"{where}: at the edge of the distribution ({at}) the vehicle is not "
                                      f"physical: {reason} (rule: every draw must give a valid vehicle); "
                                      f"narrow the distribution") from None
