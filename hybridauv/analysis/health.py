"""Health checks of a closed-loop run: does the run say it failed?

A run can complete (no divergence) and still be useless: a limit cycle, an actuator pinned at
its limit, a command chattering, a response that never settles or settles off its reference,
a vehicle above the surface or below its depth limit. :func:`run_health` measures each of
these from the run's log alone (the state, the reference columns ``u_d``, ``psi_d``, ``z_d``
and the commands ``cmd_<actuator>``), so every kind of run (``run``, ``compare``,
``reproduce``, ``montecarlo``, ``sil``, the speed sweep) is checked the same way.

Every threshold is a field of :class:`HealthLimits` (one place; ``docs/health.md`` gives
each with its reason). The checks are array operations over the log (a few ms per run).

The "tail" of a run is its last :attr:`HealthLimits.tail_fraction` (at least
:attr:`HealthLimits.tail_min` s, at most the whole run). Per reference DOF (speed m/s,
heading rad, depth m), with e = reference - response:

- ``limit_cycle``: in the tail, e minus its straight-line fit (a DOF whose reference is
  constant there) or minus its moving average over :attr:`HealthLimits.cycle_max_period` s
  (a DOF whose reference varies there) swings by more than the DOF's band on each side
  and crosses its mean at least ``2 x min_cycles`` times;
- ``not_settled``: the reference is constant in the tail and the straight-line fit of e
  changes by more than the band across it (still converging, or drifting; not judged over a
  limit cycle, whose fitted line means nothing);
- ``steady_bias``: the reference is constant in the tail and the mean of e there is beyond
  the band.

The bands: depth :attr:`HealthLimits.depth_band` m, heading :attr:`HealthLimits.heading_band`
rad, speed :attr:`HealthLimits.speed_band` x |u_d| (at least :attr:`HealthLimits.speed_band_min`).
Per actuator (its command limits from the vehicle):

- ``at_limit``: the command within :attr:`HealthLimits.limit_margin` of its range from a
  limit for more than :attr:`HealthLimits.max_at_limit` of the run;
- ``reversals``: more than :attr:`HealthLimits.max_reversals_per_minute` direction
  reversals per minute of the command (hysteresis :attr:`HealthLimits.reversal_deadband`
  of its range; the ``command_reversals`` metric counts 1 % reversals).

And of the whole run: ``above_surface`` (z < -:attr:`HealthLimits.surface_tolerance` at any
sample) and ``below_depth_limit`` (z beyond :attr:`HealthLimits.depth_limit_share` of the
vehicle's ``envelope.max_depth``; at max_depth itself the run stops as diverged).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..core.config import FrozenModel

__all__ = ["HealthLimits", "LIMITS", "HealthFailure", "RunHealth", "run_health", "result_health",
           "unhealthy_count", "warning_lines", "health_section", "unhealthy_title"]


class HealthLimits(FrozenModel):
    """Every threshold of the health checks (SI; fractions are of 1). See docs/health.md."""

    #: the tail: the last share of the run where "sustained", "settled" and "bias" are judged
    tail_fraction: float = 0.25
    #: s, the shortest tail (a short run is judged over this, or the whole run)
    tail_min: float = 30.0
    #: m, depth band (issue 18's depth spec: steady error <= 0.1 m)
    depth_band: float = 0.1
    #: rad, heading band (1 deg, issue 18's heading spec)
    heading_band: float = math.radians(1.0)
    #: speed band, share of |u_d| (issue 18's speed spec: 2 %)
    speed_band: float = 0.02
    #: m/s, the smallest speed band (a reference near 0 m/s)
    speed_band_min: float = 0.02
    #: oscillation cycles in the tail that make a limit cycle "sustained"
    min_cycles: int = 3
    #: s, the slowest oscillation told apart from a varying reference's own motion
    cycle_max_period: float = 30.0
    #: share of the command range next to a limit that counts as "at the limit"
    limit_margin: float = 0.01
    #: the most of a run a command may spend at a limit
    max_at_limit: float = 0.5
    #: share of the command range a reversal must exceed to count (sensor noise makes 1 % reversals
    #: at 40-70 per minute in fig2_switching; a tenth of the range is a swing, not jitter)
    reversal_deadband: float = 0.1
    #: most command reversals per minute (one every 3 s); a control period of 0.5 s allows 120
    max_reversals_per_minute: float = 20.0
    #: m, how far above the surface (z < 0) the centre may rise before the run is unhealthy
    surface_tolerance: float = 0.05
    #: the deepest a run may go, as a share of the vehicle's ``envelope.max_depth`` (where the
    #: simulation stops as diverged): the last tenth of a depth rating is a margin, not a workspace
    depth_limit_share: float = 0.9


#: The limits every command uses unless given others.
LIMITS = HealthLimits()

#: reference DOF -> (response signal, reference signal, is an angle)
_DOFS = {"speed": ("u", "u_d", False), "heading": ("psi", "psi_d", True), "depth": ("z", "z_d", False)}
_UNIT = {"speed": "m/s", "heading": "deg", "depth": "m"}


@dataclass(frozen=True)
class HealthFailure:
    """One failed check: ``check`` (name), ``subject`` (a DOF, an actuator or "vehicle"),
    the measured ``value``, the ``limit`` it broke (both in ``unit``) and a sentence."""

    check: str
    subject: str
    value: float
    limit: float
    unit: str
    message: str

    @property
    def key(self) -> str:
        return f"{self.check}({self.subject})"


@dataclass(frozen=True)
class RunHealth:
    """The health of one run: its label and its failed checks (none: healthy)."""

    label: str
    failures: tuple[HealthFailure, ...] = ()
    #: why the checks were not made (a diverged or interrupted run, a log too short)
    skipped: str = ""

    @property
    def healthy(self) -> bool:
        return not self.failures

    @property
    def summary(self) -> str:
        """``ok``, ``not checked`` or the failed checks, e.g. ``limit_cycle(heading);at_limit(rudder)``."""
        if self.skipped:
            return "not checked"
        return ";".join(f.key for f in self.failures) if self.failures else "ok"

    def as_dict(self) -> dict:
        return {"healthy": self.healthy, "skipped": self.skipped or None,
                "failures": [asdict(f) for f in self.failures]}


def _tail(t: np.ndarray, limits: HealthLimits) -> np.ndarray:
    span = float(t[-1] - t[0])
    length = min(span, max(limits.tail_fraction * span, limits.tail_min))
    return t >= t[-1] - length


def _band(dof: str, ref: np.ndarray, limits: HealthLimits) -> float:
    if dof == "depth":
        return limits.depth_band
    if dof == "heading":
        return limits.heading_band
    return max(limits.speed_band * float(np.max(np.abs(ref))), limits.speed_band_min)


def _moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over ``n`` samples (shrinking at the ends)."""
    if n <= 1 or x.size < 3:
        return x.copy()
    c = np.concatenate(([0.0], np.cumsum(x)))
    i = np.arange(x.size)
    lo = np.clip(i - n // 2, 0, x.size)
    hi = np.clip(i + n // 2 + 1, 0, x.size)
    return (c[hi] - c[lo]) / (hi - lo)


def _crossings(x: np.ndarray, hysteresis: float) -> int:
    """Sign changes of ``x`` (about 0), each counted once ``x`` passes +-``hysteresis``."""
    side = np.where(x > hysteresis, 1, np.where(x < -hysteresis, -1, 0))
    side = side[side != 0]
    return int(np.count_nonzero(side[1:] != side[:-1])) if side.size > 1 else 0


def _dof_failures(dof: str, t: np.ndarray, ref: np.ndarray, resp: np.ndarray, angle: bool,
                  tail: np.ndarray, limits: HealthLimits) -> list[HealthFailure]:
    err = np.angle(np.exp(1j * (ref - resp))) if angle else ref - resp
    band = _band(dof, ref, limits)
    shown = math.degrees if angle else float
    unit = _UNIT[dof]
    tt, e, r = t[tail], err[tail], ref[tail]
    if tt.size < 8:
        return []
    if angle:
        r = np.unwrap(r)
    constant = float(np.ptp(r)) <= 1e-9 * max(1.0, float(np.max(np.abs(r))))
    out = []
    if constant:
        slope, intercept = np.polyfit(tt - tt[0], e, 1)
        trend = slope * (tt - tt[0]) + intercept
        residual = e - trend
    else:
        dt = float(np.median(np.diff(t)))
        n = max(1, int(round(limits.cycle_max_period / dt)))
        residual = err - _moving_average(err, n)
        residual = residual[tail]
    amplitude = 0.5 * float(np.ptp(residual))
    crossings = _crossings(residual - residual.mean(), 0.5 * band)
    cycling = amplitude > band and crossings >= 2 * limits.min_cycles
    if cycling:
        cycles = crossings / 2
        period = float(tt[-1] - tt[0]) / cycles
        out.append(HealthFailure("limit_cycle", dof, shown(amplitude), shown(band), unit,
                                 f"sustained oscillation in {dof}: +-{shown(amplitude):.3g} {unit} "
                                 f"(band {shown(band):.3g}), {cycles:.0f} cycles of ~{period:.3g} s "
                                 f"in the last {tt[-1] - tt[0]:.0f} s"))
    if constant:
        change = abs(float(trend[-1] - trend[0]))
        if change > band and not cycling:  # the straight line through a few cycles is no trend
            out.append(HealthFailure("not_settled", dof, shown(change), shown(band), unit,
                                     f"{dof} not settled by the end: the error still changes by "
                                     f"{shown(change):.3g} {unit} over the last {tt[-1] - tt[0]:.0f} s "
                                     f"(band {shown(band):.3g}); final error {shown(float(e[-1])):.3g} {unit}"))
        bias = float(np.mean(e))
        if abs(bias) > band:
            out.append(HealthFailure("steady_bias", dof, shown(bias), shown(band), unit,
                                     f"steady {dof} bias: mean error {shown(bias):.3g} {unit} over the last "
                                     f"{tt[-1] - tt[0]:.0f} s (band {shown(band):.3g})"))
    return out


def _actuator_failures(name: str, cmd: np.ndarray, lo: float, hi: float, minutes: float,
                       limits: HealthLimits) -> list[HealthFailure]:
    from .metrics import reversal_count

    span = hi - lo
    if not span > 0.0:
        return []
    out = []
    margin = limits.limit_margin * span
    share = float(np.mean((cmd >= hi - margin) | (cmd <= lo + margin)))
    if share > limits.max_at_limit:
        out.append(HealthFailure("at_limit", name, 100.0 * share, 100.0 * limits.max_at_limit, "%",
                                 f"{name} at a command limit {100 * share:.1f} % of the run "
                                 f"(most {100 * limits.max_at_limit:.0f} %)"))
    if minutes > 0.0:
        rate = reversal_count(cmd, limits.reversal_deadband * span) / minutes
        if rate > limits.max_reversals_per_minute:
            out.append(HealthFailure("reversals", name, rate, limits.max_reversals_per_minute, "1/min",
                                     f"{name} command chatters: {rate:.3g} reversals per minute "
                                     f"(most {limits.max_reversals_per_minute:g})"))
    return out


def run_health(label: str, log, dof_actuators: dict | None, command_limits: dict | None,
               max_depth: float | None = None, stopped: str | None = None,
               limits: HealthLimits = LIMITS) -> RunHealth:
    """The health of one run from its log (module doc).

    ``dof_actuators``: reference DOF -> actuators serving it (a DOF without any is not
    checked); ``command_limits``: actuator -> (min, max) command; ``max_depth``: m, the
    vehicle's depth limit (None: not checked); ``stopped``: why the run did not complete
    (a diverged or interrupted run is not checked: its error says what happened).
    """
    if stopped:
        return RunHealth(label, (), f"the run did not complete ({stopped})")
    t = log.t
    if len(t) < 8 or t[-1] <= t[0]:
        return RunHealth(label, (), "the log is too short to judge")
    tail = _tail(t, limits)
    failures: list[HealthFailure] = []
    served = dof_actuators or {}
    for dof, (resp, ref, angle) in _DOFS.items():
        if dof_actuators is not None and not served.get(dof):
            continue
        if resp in log.signals and ref in log.signals:
            failures += _dof_failures(dof, t, log[ref], log[resp], angle, tail, limits)
    minutes = float(t[-1] - t[0]) / 60.0
    for name, (lo, hi) in (command_limits or {}).items():
        key = f"cmd_{name}"
        if key in log.signals:
            failures += _actuator_failures(name, log[key], lo, hi, minutes, limits)
    z = log["z"]
    above = z < -limits.surface_tolerance
    if above.any():
        failures.append(HealthFailure("above_surface", "vehicle", float(-np.min(z)), limits.surface_tolerance, "m",
                                      f"above the surface {100 * float(np.mean(above)):.0f} % of the run (up to "
                                      f"{-float(np.min(z)):.3g} m above; tolerance {limits.surface_tolerance:g} m)"))
    deepest = limits.depth_limit_share * max_depth if max_depth is not None else math.inf
    if float(np.max(z)) > deepest:
        failures.append(HealthFailure("below_depth_limit", "vehicle", float(np.max(z)), deepest, "m",
                                      f"below the vehicle's depth limit: z up to {float(np.max(z)):.4g} m "
                                      f"(limit {deepest:.4g} m = {100 * limits.depth_limit_share:.0f} % of "
                                      f"envelope.max_depth {max_depth:g} m)"))
    return RunHealth(label, tuple(failures))


def result_health(result, max_depth: float | None, limits: HealthLimits = LIMITS) -> RunHealth:
    """:func:`run_health` of a :class:`~hybridauv.scenarios.runner.RunResult`."""
    return run_health(result.label, result.log, result.dof_actuators, result.command_limits, max_depth,
                      result.stopped, limits)


def unhealthy_count(health) -> int:
    """Number of runs in ``health`` (RunHealth items) that failed a check."""
    return sum(1 for h in health if not h.healthy)


def warning_lines(prefix: str, health) -> list[str]:
    """One terminal line per failed check: ``warning: PREFIX/LABEL: message``."""
    head = f"{prefix}/" if prefix else ""
    return [f"warning: {head}{h.label}: {f.message}" for h in health for f in h.failures]


def health_section(health) -> str:
    """The Markdown ``Health`` part of a report: every failed check, or that all passed."""
    health = list(health)
    if not health:
        return ""
    bad = [h for h in health if not h.healthy]
    lines = ["Health (checks and thresholds: docs/health.md):", ""]
    if not bad:
        checked = [h.label for h in health if not h.skipped]
        lines.append(f"- every run passed the health checks ({', '.join(checked) or 'none checked'})")
    for h in health:
        if h.skipped:
            lines.append(f"- {h.label}: not checked ({h.skipped})")
        for f in h.failures:
            lines.append(f"- **{h.label} unhealthy**: {f.message}")
    return "\n".join(lines) + "\n"


def unhealthy_title(n: int) -> str:
    """`` with N unhealthy runs`` (empty when none), for a report's or figure's title."""
    return f" with {n} unhealthy run{'s' if n != 1 else ''}" if n else ""
