"""Scenario files (TOML): vehicle, controllers, references over time, initial state,
current, sensor noise, timing. Validated on load; every key is listed in
``docs/scenarios.md``.

References are per DOF (``speed`` m/s, ``heading`` rad, ``depth`` m). Each is one of:

- ``constant``: ``value``;
- ``step``: ``initial``, ``final``, ``time`` (s);
- ``ramp``: ``initial``, ``final``, ``start`` and ``end`` (s), linear in between;
- ``sinusoid``: ``minimum``, ``maximum``, ``period`` (s), ``start_at`` = "maximum" |
  "minimum" | "mean_rising" (where in the cycle t = 0 falls).

Heading values may be given in degrees by suffixing the key with ``_deg``
(``value_deg``, ``minimum_deg``...).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field, model_validator

from ..control.laws import law_kinds
from ..core.config import FrozenModel, builtin_names, read_toml, resolve_data_file, validate_mapping
from ..core.errors import ConfigError
from ..simulation.faults import ANGLE_CHANNELS, Fault

__all__ = ["Pos", "NonNeg", "Constant", "Step", "Ramp", "Sinusoid", "Reference", "ANGLE_KEYS",
           "References", "StartMode", "Initial", "Current", "Noise", "Variant", "METRIC_NAMES",
           "ENERGY_METRIC_NAMES", "Claim", "ScenarioInfo", "Scenario", "FAULT_ANGLE_KEYS",
           "builtin_scenarios", "scenario_path", "load_scenario"]

Pos = Annotated[float, Field(gt=0.0)]
NonNeg = Annotated[float, Field(ge=0.0)]


class _Reference(FrozenModel):
    def values(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


class Constant(_Reference):
    kind: Literal["constant"]
    value: float

    def values(self, t):
        return np.full_like(t, self.value, dtype=float)


class Step(_Reference):
    kind: Literal["step"]
    initial: float
    final: float
    time: NonNeg = 0.0  # s

    def values(self, t):
        return np.where(t < self.time, self.initial, self.final).astype(float)


class Ramp(_Reference):
    kind: Literal["ramp"]
    initial: float
    final: float
    start: NonNeg  # s
    end: Pos  # s

    @model_validator(mode="after")
    def _order(self) -> "Ramp":
        if self.end <= self.start:
            raise ValueError(f"end ({self.end}) must be after start ({self.start})")
        return self

    def values(self, t):
        frac = np.clip((t - self.start) / (self.end - self.start), 0.0, 1.0)
        return self.initial + (self.final - self.initial) * frac


class Sinusoid(_Reference):
    """Between ``minimum`` and ``maximum`` with ``period``.

    The paper gives "maximum and amplitude"; its Fig. 4 text ("did not reach the base line of
    1 m/s" for maximum 2, amplitude 1) shows the amplitude is the peak-to-peak range, so the
    files state minimum and maximum explicitly.
    """

    kind: Literal["sinusoid"]
    minimum: float
    maximum: float
    period: Pos  # s
    start_at: Literal["maximum", "minimum", "mean_rising"] = "maximum"

    @model_validator(mode="after")
    def _order(self) -> "Sinusoid":
        if self.maximum <= self.minimum:
            raise ValueError(f"maximum ({self.maximum}) must exceed minimum ({self.minimum})")
        return self

    @property
    def frequency(self) -> float:
        return 1.0 / self.period

    def values(self, t):
        mean = 0.5 * (self.maximum + self.minimum)
        half = 0.5 * (self.maximum - self.minimum)
        phase = {"maximum": 0.5 * math.pi, "minimum": -0.5 * math.pi, "mean_rising": 0.0}[self.start_at]
        return mean + half * np.sin(2.0 * math.pi * t / self.period + phase)


Reference = Annotated[Union[Constant, Step, Ramp, Sinusoid], Field(discriminator="kind")]
ANGLE_KEYS = ("value", "initial", "final", "minimum", "maximum")


class References(FrozenModel):
    speed: Reference  # m/s
    heading: Reference  # rad
    depth: Reference  # m


StartMode = Literal["trim", "reset"]


class Initial(FrozenModel):
    """Initial condition; ``start``: "trim" (default) starts from the steady trim of this
    condition on the nominal model (memories and actuators as after cruising under control,
    the same rule for every law), "reset" from a reset stack with the actuators at rest."""

    eta: tuple[float, float, float, float, float, float] = (0.0,) * 6  # m, rad
    nu: tuple[float, float, float, float, float, float] = (0.0,) * 6  # m/s, rad/s
    start: StartMode = "trim"


class Current(FrozenModel):
    """Ocean current in the earth frame: constant ``velocity_ned`` (m/s), or a slowly varying
    ``table`` of rows [t (s), north, east, down (m/s)], linearly interpolated (held after
    its last row)."""

    velocity_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s
    table: tuple[tuple[float, float, float, float], ...] | None = None

    @model_validator(mode="after")
    def _table(self) -> "Current":
        if self.table is not None:
            if self.velocity_ned != (0.0, 0.0, 0.0):
                raise ValueError("give 'velocity_ned' or 'table', not both")
            times = [row[0] for row in self.table]
            if len(times) < 1 or any(b <= a for a, b in zip(times, times[1:])):
                raise ValueError(f"table times {times} must be strictly increasing")
        return self

    def values(self, t: np.ndarray) -> np.ndarray:
        """(n, 3) current at times ``t`` (s)."""
        if self.table is None:
            return np.tile(np.asarray(self.velocity_ned, dtype=float), (len(t), 1))
        tab = np.asarray(self.table, dtype=float)
        return np.column_stack([np.interp(t, tab[:, 0], tab[:, i]) for i in (1, 2, 3)])


class Noise(FrozenModel):
    """Gaussian sensor noise, standard deviations (seeded by ``scenario.seed``)."""

    position: NonNeg = 0.0  # m (x, y)
    depth: NonNeg = 0.0  # m
    attitude: NonNeg = 0.0  # rad (phi, theta, psi)
    velocity: NonNeg = 0.0  # m/s (u, v, w)
    rate: NonNeg = 0.0  # rad/s (p, q, r)

    def std_vector(self) -> np.ndarray:
        """Per-component std of the 12 measured quantities [eta, nu]."""
        return np.array([self.position, self.position, self.depth, *([self.attitude] * 3),
                         *([self.velocity] * 3), *([self.rate] * 3)])


class Variant(FrozenModel):
    """One run of a scenario: a controller file and optional overrides."""

    label: Annotated[str, Field(pattern=r"^[A-Za-z0-9_\-]+$")]
    controller: str  # built-in controller name (e.g. "msc") or a TOML path
    switching_mode: Literal["smooth", "hard"] | None = None
    start: StartMode | None = None  # None: the scenario's initial.start
    #: m/s, the hard switch's speed (default: the controller's). A speed the run never
    #: reaches gives the thrusters everything: the "thrusters only" vehicle.
    switching_speed: Pos | None = None
    #: the fault-aware stack (detection + fault-tolerant distribution); false: today's stack
    fault_tolerant: bool = False

    @model_validator(mode="after")
    def _speed_needs_hard(self) -> "Variant":
        if self.switching_speed is not None and self.switching_mode != "hard":
            raise ValueError("switching_speed applies to a hard switch: give switching_mode = \"hard\"")
        return self


METRIC_NAMES = ("iae", "rms_error", "max_abs_error", "lag", "amplitude_ratio", "oscillation_fraction",
                "oscillation_rms", "rms_error_rising", "rms_error_falling",
                "overshoot", "settling_time", "rise_time", "steady_state_error", "response_min",
                "response_max", "command_reversals", "command_variation",
                "iae_distance",  # IAE x speed: the speed sweep's speed-normalised measure (sweep only)
                "propeller_energy", "thruster_energy", "actuator_energy")
#: Metrics of a whole run (claims on them take dof = "all"); the same names as
#: :func:`hybridauv.analysis.energy.run_energy` returns.


ENERGY_METRIC_NAMES = METRIC_NAMES[-3:]


class Claim(FrozenModel):
    """A claim of the paper, made measurable: ``metric`` of ``dof`` for ``variant`` is
    ``relation`` (less / greater) than ``other_metric`` (default: the same metric) of
    ``other`` (a variant label, which may be ``variant`` itself) or than ``value``. Every
    listed variant pair in ``also`` is checked the same way. ``panel`` names the paper's
    panel the remark is about (e.g. "4(a)"); ``dof = "all"`` takes the run's energy.

    ``basis = "our tuning"`` marks a threshold (``value``) that we chose on a quantity our
    own controller tuning sets (the paper prints no number, e.g. "lags by several seconds"
    read as lag > 2 s): its verdict describes our controllers, not the paper's laws, and the
    report counts it apart (hybridauv.analysis.verdicts)."""

    text: str
    dof: Literal["speed", "heading", "depth", "all"]
    metric: Literal[METRIC_NAMES]  # type: ignore[valid-type]
    variant: str
    #: "at_most" / "at_least": "holds" claims (no worse than): a difference within the
    #: tolerance confirms them (hybridauv.analysis.verdicts.compare)
    relation: Literal["less", "greater", "at_most", "at_least"]
    other: str | None = None
    other_metric: Literal[METRIC_NAMES] | None = None  # type: ignore[valid-type]
    value: float | None = None
    also: tuple[tuple[str, str], ...] = ()  # further (variant, other) pairs
    panel: str = ""
    basis: Literal["paper", "our tuning"] = "paper"

    @model_validator(mode="after")
    def _target(self) -> "Claim":
        if (self.other is None) == (self.value is None):
            raise ValueError("give exactly one of 'other' (a variant label) or 'value'")
        if self.basis == "our tuning" and self.value is None:
            raise ValueError("basis = \"our tuning\" marks a threshold: give 'value'")
        if self.other_metric is not None and self.other is None:
            raise ValueError("'other_metric' compares with a variant: give 'other' too")
        energy = self.metric in ENERGY_METRIC_NAMES
        if energy != (self.dof == "all"):
            raise ValueError(f"metric '{self.metric}' with dof '{self.dof}': the energy metrics "
                             f"({', '.join(ENERGY_METRIC_NAMES)}) belong to dof 'all', the others to a DOF")
        if not self.text.strip():
            raise ValueError("text must say what the paper claims")
        return self

    @property
    def compared_metric(self) -> str:
        return self.other_metric or self.metric


class ScenarioInfo(FrozenModel):
    name: Annotated[str, Field(pattern=r"^[a-z0-9_]+$")]
    description: str = ""
    figure: str = ""  # the paper's figure it reproduces
    vehicle: str  # built-in vehicle name or TOML path
    duration: Pos  # s
    plant_step: Pos = 0.02  # s
    control_period: Pos | None = None  # s; default: the controller file's
    sample_dt: Pos | None = None  # s, log interval; default: the control period
    seed: Annotated[int, Field(ge=0)] = 0
    metrics_start: NonNeg = 0.0  # s: error, lag and oscillation metrics skip t < metrics_start
    oscillation_cutoff_hz: Pos = 0.02  # Hz: oscillation = error power above this (non-sinusoidal refs)
    notes: tuple[str, ...] = ()  # choices made where the paper is silent
    panels: tuple[Literal["speed", "heading", "depth"], Literal["speed", "heading", "depth"]] = ("speed", "depth")


class Scenario(FrozenModel):
    scenario: ScenarioInfo
    references: References
    #: Default: one variant per registered law (hybridauv.control.laws), by its kind.
    variants: tuple[Variant, ...] = Field(
        default_factory=lambda: tuple(Variant(label=k, controller=k) for k in law_kinds()))
    initial: Initial = Initial()
    current: Current = Current()
    noise: Noise = Noise()
    faults: tuple[Fault, ...] = ()  # injected faults (hybridauv.simulation.faults)
    claims: tuple[Claim, ...] = ()


    @model_validator(mode="after")
    def _check(self) -> "Scenario":
        labels = [v.label for v in self.variants]
        if len(set(labels)) != len(labels):
            raise ValueError(f"variant labels must be unique: {labels}")
        if not self.variants:
            raise ValueError("at least one variant is needed")
        for i, c in enumerate(self.claims):
            for name in (c.variant, c.other, *[x for pair in c.also for x in pair]):
                if name is not None and name not in labels:
                    raise ValueError(f"claims.{i}: variant '{name}' is not one of {labels}")
        info = self.scenario
        ratio = info.duration / info.plant_step
        if abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(f"duration {info.duration} s is not a multiple of plant_step {info.plant_step} s")
        if info.control_period is not None:
            r = info.control_period / info.plant_step
            if abs(r - round(r)) > 1e-6 or round(r) < 1:
                raise ValueError(f"control_period {info.control_period} s is not a multiple of "
                                 f"plant_step {info.plant_step} s")
        if info.metrics_start >= info.duration:
            raise ValueError(f"scenario.metrics_start ({info.metrics_start} s) must be before the end of the run "
                             f"(duration {info.duration} s)")
        for i, f in enumerate(self.faults):  # a shorter --duration (a quick look) may end before one
            if f.start >= info.duration:
                raise ValueError(f"faults.{i}.start = {f.start:g} s: at or after the end of the run (duration "
                                 f"{info.duration:g} s), so it would never act")
        self._check_depth_below_surface()
        return self

    def _check_depth_below_surface(self) -> None:
        """A depth reference above the surface (z_d < 0, NED) would fly the vehicle out of the water."""
        depth = self.references.depth
        t = np.linspace(0.0, self.scenario.duration, 2001)
        if isinstance(depth, Step):
            t = np.append(t, depth.time)
        lowest = float(np.min(depth.values(t)))
        if lowest < 0.0:
            raise ValueError(f"references.depth: the depth reference reaches {lowest:g} m, above the surface "
                             f"(NED: depth z >= 0 m, down positive)")

    @property
    def name(self) -> str:
        return self.scenario.name

    @property
    def compares_fault_tolerance(self) -> bool:
        """True when the scenario runs fault-aware variants (each law aware and unaware)."""
        return any(v.fault_tolerant for v in self.variants)

    def controller_variants(self, labelled) -> tuple[Variant, ...]:
        """Variants for ``labelled`` [(label, controller)]: one each, or, in a scenario that
        compares fault tolerance, ``<label>_aware`` and ``<label>_unaware`` for each."""
        if not self.compares_fault_tolerance:
            return tuple(Variant(label=lab, controller=c) for lab, c in labelled)
        return tuple(Variant(label=f"{lab}_{kind}", controller=c, fault_tolerant=kind == "aware")
                     for lab, c in labelled for kind in ("aware", "unaware"))

    def with_controllers(self, controllers: list[str] | None) -> "Scenario":
        """The same scenario, its variants replaced by one per named controller (a built-in
        name like ``msc``, or a TOML file, labelled by its stem made label-safe); two, aware
        and unaware, in a scenario that compares fault tolerance. None or empty: unchanged."""
        if not controllers:
            return self
        import re

        def label(c: str) -> str:
            return re.sub(r"[^A-Za-z0-9_\-]", "_", Path(c).stem if c.endswith(".toml") else c)

        return self.model_copy(update={"variants": self.controller_variants([(label(c), c) for c in controllers])})

    def with_duration(self, duration: float | None) -> "Scenario":
        """The same scenario run for ``duration`` s (None: unchanged), e.g. a quick look.

        A NaN, infinite, non-positive duration or one that is not a whole number of plant
        steps is a :class:`ConfigError` naming ``--duration``. A duration that ends before
        ``metrics_start`` is allowed (a quick look): its metrics cover the whole run
        (:func:`hybridauv.analysis.report.dof_metrics`), and the CLI says so.
        """
        if duration is None:
            return self
        from ..core.checks import positive_number, whole_steps

        duration = positive_number(duration, "--duration")
        info = self.scenario
        whole_steps(duration, info.plant_step, "--duration", f"scenario.plant_step of '{self.name}'")
        return self.model_copy(update={"scenario": info.model_copy(update={"duration": duration})})

    def to_toml(self, header=()) -> str:
        """The scenario as a TOML file that :func:`load_scenario` reads back to an equal one
        (angles in rad, paths as loaded: absolute)."""
        from ..core.config import toml_document

        return toml_document(self.model_dump(exclude_none=True), header)

    def with_vehicle(self, vehicle: str | Path) -> "Scenario":
        """The same references, initial state, current, noise and variants on ``vehicle`` (a
        built-in name or a TOML file, checked here; faults checked against it)."""
        from ..vehicle.forms import load_vehicle, vehicle_path

        vehicle_path(vehicle)  # a built-in name or an existing file, else a clear error
        given = Path(vehicle)
        name = str(given.resolve()) if given.suffix == ".toml" or given.exists() else str(vehicle)
        loaded = load_vehicle(name)
        if self.faults:
            from ..simulation.faults import check_faults

            check_faults(self.faults, loaded, f"--vehicle {vehicle}: the faults of scenario '{self.name}'")
        return self.model_copy(update={"scenario": self.scenario.model_copy(update={"vehicle": name})})

    def reference_table(self, t: np.ndarray) -> np.ndarray:
        """(n, 3) references (u_d m/s, psi_d rad, z_d m) at times ``t``."""
        r = self.references
        return np.column_stack([r.speed.values(t), r.heading.values(t), r.depth.values(t)])


def _degrees_to_radians(table: dict, key: str, where: str) -> None:
    """Replace ``table[key]`` (degrees, key ending in ``_deg``) by its base key in rad."""
    base = key[:-4]
    if base in table:
        raise ConfigError(f"{where}: give '{base}' or '{key}', not both")
    value = table.pop(key)
    if not isinstance(value, (int, float)):
        raise ConfigError(f"{where}.{key} = {value!r}: must be a number")
    table[base] = math.radians(value)


def _convert_degrees(data: dict, source: str) -> dict:
    """``*_deg`` keys of the heading reference -> rad (only there: angles elsewhere are rad)."""
    refs = data.get("references")
    if not isinstance(refs, dict):
        return data
    for dof, ref in refs.items():
        if not isinstance(ref, dict):
            continue
        for key in list(ref):
            if key.endswith("_deg"):
                base = key[:-4]
                if dof != "heading" or base not in ANGLE_KEYS:
                    raise ConfigError(f"{source}: references.{dof}.{key}: degrees are accepted only for "
                                      f"heading values ({', '.join(k + '_deg' for k in ANGLE_KEYS)})")
                _degrees_to_radians(ref, key, f"{source}: references.{dof}")
    return data


#: Fault keys that take degrees with a ``_deg`` suffix (surfaces' positions, angle channels).
FAULT_ANGLE_KEYS = ("position", "bias", "std")


def _convert_fault_degrees(data: dict, source: str) -> dict:
    """``position_deg`` of a stuck surface, ``bias_deg`` / ``std_deg`` of an angle channel -> rad."""
    faults = data.get("faults")
    if not isinstance(faults, list):
        return data
    for i, f in enumerate(faults):
        if not isinstance(f, dict):
            continue
        for key in [k for k in f if k.endswith("_deg")]:
            base = key[:-4]
            where = f"{source}: faults.{i}.{key}"
            angular = (base == "position" and "actuator" in f) or (
                base in ("bias", "std") and f.get("channel") in ANGLE_CHANNELS)
            if base not in FAULT_ANGLE_KEYS or not angular:
                raise ConfigError(f"{where}: degrees are accepted only for a surface's position and for the "
                                  f"bias / std of an angle channel ({', '.join(ANGLE_CHANNELS)})")
            _degrees_to_radians(f, key, f"{source}: faults.{i}")
    return data


def _paths_beside(data: dict, folder: Path) -> None:
    """A relative path in a scenario file (``scenario.vehicle``, a variant's ``controller``)
    names a file relative to the scenario file's folder, so a scenario and its own vehicle
    and controller files travel together wherever the command is run from. A value without
    ``.toml`` is a built-in name and stays as it is."""
    def beside(value):
        if isinstance(value, str) and value.endswith(".toml") and not Path(value).is_absolute():
            return str(folder.resolve() / value)
        return value

    info = data.get("scenario")
    if isinstance(info, dict) and "vehicle" in info:
        info["vehicle"] = beside(info["vehicle"])
    for v in data.get("variants", []) if isinstance(data.get("variants"), list) else []:
        if isinstance(v, dict) and "controller" in v:
            v["controller"] = beside(v["controller"])


def builtin_scenarios() -> list[str]:
    """Names of the scenario files shipped with hybridauv (``fig7_depth_sine``, ...)."""
    return builtin_names("hybridauv.scenarios")


def scenario_path(name_or_path: str | Path) -> Path:
    """A built-in scenario name (``fig7_depth_sine``) or a path to a TOML file."""
    return resolve_data_file("scenario", "hybridauv.scenarios", name_or_path)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario (built-in name or path); the vehicle must exist."""
    from ..vehicle.forms import vehicle_path

    path = scenario_path(name_or_path)
    data = _convert_fault_degrees(_convert_degrees(read_toml(path), str(path)), str(path))
    _paths_beside(data, Path(path).parent)
    scenario = validate_mapping(Scenario, data, str(path))
    try:
        vehicle_path(scenario.scenario.vehicle)
    except ConfigError as err:
        raise ConfigError(f"{path}: scenario.vehicle = {scenario.scenario.vehicle!r}: {err}") from None
    if scenario.faults:
        from ..simulation.faults import check_faults
        from ..vehicle.forms import load_vehicle

        check_faults(scenario.faults, load_vehicle(scenario.scenario.vehicle), f"{path}: faults")
    return scenario
