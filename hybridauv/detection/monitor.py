"""Onboard fault detection from what a vehicle really has: commands, actuator feedback,
navigation.

Three sources, each with a stated rule (thresholds in the controller file's
``[detection]``, :class:`hybridauv.control.config.Detection`):

- **Actuators: commanded vs fed-back position / rpm.** The detector runs the nominal
  actuator model (first-order lag with rate limit, the model the stack itself assumes:
  :func:`~hybridauv.actuators.models._actuator_rates`) on the commands it sent, in closed
  form over each control period, and compares it with the feedback. A mismatch above
  ``actuator_threshold`` (fraction of the command range) that persists for
  ``actuator_persistence`` s flags the actuator: it does not do what it is told (a stuck
  plane; a dead propeller or thruster, whose rpm / thrust runs down). A flagged actuator
  is reported unusable and *stuck at its fed-back position* (the allocation cancels the
  force of that position as a known disturbance; a dead drive at 0 gives none). The flag
  latches (:meth:`Detector.clear` resets it). Stated detection time: a stuck actuator is
  flagged by the first control instant (within one period) at which the nominal model
  has been further than the threshold from the stuck position for
  ``actuator_persistence`` s without a break; it cannot be flagged while its commands
  stay near where it stuck (then nothing shows it, and nothing needs it). Missing feedback (NaN) is no evidence either
  way: the timer holds. The test cannot see a fault that leaves the feedback normal (a
  lost plane that still turns, a fouled propeller): those need a declaration.
- **Measurement plausibility.** A channel that repeats exactly the same value for
  ``freeze_steps`` control steps after it has been seen to change is *frozen* (a live
  sensor with any noise never repeats; a channel that never moved, like the sway speed
  of a noise-free straight run, is not judged). A channel whose step change departs from
  what the other channels predict by more than its ``jump_*`` threshold is *jumping*:
  positions against the kinematics of the measured velocities (eq. 7's J(eta) nu),
  attitude against the measured rates, velocities and rates against a bound on what the
  vehicle's acceleration could change in one period. A missing channel (NaN) is flagged
  *missing* at once. Frozen and jumping flags latch.
- **Declared faults** (a status message, an API call): :meth:`Detector.declare`.

The detector's state is an explicit float64 vector (layout ``D_*`` per actuator and
``C_*`` per channel) returned by :meth:`Detector.reset` and by every step; its kernel
:func:`_detector_step_kernel` is pure apart from writing that state and its outputs.
Actuator feedback has the shape of the onboard measurement message's optional actuator
feedback: one value per actuator in command units (rpm, N, rad), NaN when not sent.
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

import numpy as np
from numba import njit

from ..actuators.models import ActuatorArrays, build_actuators
from ..control.config import Detection as DetectionConfig
from ..core.state import CHANNELS, N_MEAS, NU_START

__all__ = ["D_MODEL", "D_TIMER", "D_FLAG", "D_T_DETECT", "D_DECLARED", "D_DECLARED_VALUE",
           "D_LAST_FEEDBACK", "N_ACT_STATE", "C_PREV", "C_REPEATS", "C_ALIVE", "C_FLAGS", "C_T_DETECT",
           "N_CH_STATE", "H_HAS_PREV", "H_T_PREV", "H_PREV_NU", "N_HEADER", "DECLARED_NONE",
           "DECLARED_LOST", "DECLARED_STUCK", "DECLARED_DEGRADED", "CHANNEL_MISSING", "CHANNEL_FROZEN",
           "CHANNEL_JUMP", "DetectorArrays", "build_detector", "state_size", "Detector"]

# Per-actuator state block (n_act blocks of N_ACT_STATE).
D_MODEL = 0  # nominal model's position (command units)
D_TIMER = 1  # s the mismatch has persisted
D_FLAG = 2  # 1 when flagged by the mismatch test
D_T_DETECT = 3  # s, time of the flag (NaN before)
D_DECLARED = 4  # DECLARED_* code of an external declaration
D_DECLARED_VALUE = 5  # its stuck position or efficiency
D_LAST_FEEDBACK = 6  # last finite feedback (command units; NaN before)
N_ACT_STATE = 7

# Per-channel state block (12 blocks of N_CH_STATE), after the actuator blocks.
C_PREV = 0  # last value (NaN before)
C_REPEATS = 1  # consecutive exact repeats
C_ALIVE = 2  # 1 once the channel has changed
C_FLAGS = 3  # latched CHANNEL_* bits
C_T_DETECT = 4  # s, time of the first flag (NaN before)
N_CH_STATE = 5

# Header of the state vector.
H_HAS_PREV = 0
H_T_PREV = 1
H_PREV_NU = 2  # (6,) last measured velocities (for the kinematic prediction)
N_HEADER = 8

DECLARED_NONE = 0
DECLARED_LOST = 1
DECLARED_STUCK = 2  # at D_DECLARED_VALUE (NaN: at its last feedback)
DECLARED_DEGRADED = 3  # D_DECLARED_VALUE = known efficiency

CHANNEL_MISSING = 1
CHANNEL_FROZEN = 2
CHANNEL_JUMP = 4



class DetectorArrays(NamedTuple):
    """Kernel-ready detector parameters (build with :func:`build_detector`)."""

    threshold: np.ndarray  # (n_act,) command units
    persistence: float  # s
    time_constant: np.ndarray  # (n_act,) s
    rate_limit: np.ndarray  # (n_act,) command units / s
    cmd_min: np.ndarray  # (n_act,)
    cmd_max: np.ndarray  # (n_act,)
    freeze_steps: int
    jump: np.ndarray  # (12,) SI
    n_act: int
    period: float  # s, the control period ``decay`` is for (0: none)
    decay: np.ndarray  # (n_act,) exp(-period / time_constant) (NaN where time_constant <= 0 or no period)


def build_detector(vehicle, config: DetectionConfig = DetectionConfig(), period: float = 0.0) -> DetectorArrays:
    """Detector arrays for the nominal ``vehicle``'s actuators.

    ``period`` (s, optional): the control period the detector will mostly run at; the
    nominal lag model's decay over one such period is computed once here (the same number
    ``math.exp`` gives in the step, which then only computes it for other intervals).
    """
    act: ActuatorArrays = build_actuators(vehicle)
    span = act.cmd_max - act.cmd_min
    jump = np.array([config.jump_position] * 3 + [math.radians(config.jump_attitude_deg)] * 3
                    + [config.jump_velocity] * 3 + [math.radians(config.jump_rate_deg)] * 3)
    period = float(period)
    decay = np.array([math.exp(-period / tc) if (tc > 0.0 and period > 0.0) else math.nan
                      for tc in act.time_constant])
    return DetectorArrays(config.actuator_threshold * span, float(config.actuator_persistence),
                          act.time_constant.copy(), act.rate_limit.copy(), act.cmd_min.copy(),
                          act.cmd_max.copy(), int(config.freeze_steps), jump, int(span.shape[0]), period, decay)


def state_size(n_act: int) -> int:
    """Length of the detector's state for ``n_act`` actuators."""
    return N_HEADER + N_ACT_STATE * n_act + N_CH_STATE * N_MEAS


@njit(cache=True)
def _lag_advance(a, command, time_constant, rate_limit, dt, decay_dt=math.nan):
    """Position after ``dt`` s of a_dot = clip((command - a) / T, -rate, rate) (exact).

    Linear at the rate limit while |command - a| > rate T, then exponential.
    ``decay_dt``: exp(-dt / T) if the caller has it (NaN: computed here).
    """
    if time_constant <= 0.0:
        return command
    e = command - a
    band = rate_limit * time_constant
    if abs(e) > band:
        t_lin = (abs(e) - band) / rate_limit
        step = rate_limit if e > 0.0 else -rate_limit
        if t_lin >= dt:
            return a + step * dt
        a = a + step * t_lin
        dt -= t_lin
        e = command - a
        decay_dt = math.nan  # the exponential part is shorter than dt
    if not math.isfinite(decay_dt):
        decay_dt = math.exp(-dt / time_constant)
    return command - e * decay_dt


@njit(cache=True)
def _detector_reset_kernel(n_act, state):
    for i in range(state.shape[0]):
        state[i] = 0.0
    for j in range(n_act):
        b = N_HEADER + N_ACT_STATE * j
        state[b + D_MODEL] = math.nan
        state[b + D_T_DETECT] = math.nan
        state[b + D_DECLARED_VALUE] = math.nan
        state[b + D_LAST_FEEDBACK] = math.nan
    c0 = N_HEADER + N_ACT_STATE * n_act
    for i in range(N_MEAS):
        state[c0 + N_CH_STATE * i + C_PREV] = math.nan
        state[c0 + N_CH_STATE * i + C_T_DETECT] = math.nan


@njit(cache=True)
def _predicted_changes(meas, prev_nu, dt, out):
    """Changes of x, y, z, phi, theta, psi over dt predicted from the velocities (the mean
    of the two ends) through the kinematics J(eta) nu (eq. 7); velocities and rates: 0
    (bounded by their jump thresholds alone)."""
    phi, theta, psi = meas[3], meas[4], meas[5]
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    if abs(cth) < 1e-6:
        cth = 1e-6
    u = 0.5 * (meas[6] + prev_nu[0])
    v = 0.5 * (meas[7] + prev_nu[1])
    w = 0.5 * (meas[8] + prev_nu[2])
    p = 0.5 * (meas[9] + prev_nu[3])
    q = 0.5 * (meas[10] + prev_nu[4])
    r = 0.5 * (meas[11] + prev_nu[5])
    out[0] = dt * (cpsi * cth * u + (-spsi * cphi + cpsi * sth * sphi) * v + (spsi * sphi + cpsi * cphi * sth) * w)
    out[1] = dt * (spsi * cth * u + (cpsi * cphi + sphi * sth * spsi) * v + (-cpsi * sphi + sth * spsi * cphi) * w)
    out[2] = dt * (-sth * u + cth * sphi * v + cth * cphi * w)
    out[3] = dt * (p + sphi * sth / cth * q + cphi * sth / cth * r)
    out[4] = dt * (cphi * q - sphi * r)
    out[5] = dt * ((sphi * q + cphi * r) / cth)
    for i in range(NU_START, N_MEAS):
        out[i] = 0.0


@njit(cache=True)
def _detector_step_kernel(det, state, t, commands_sent, feedback, meas, health_out, stuck_out,
                         channel_out):
    """One detection step at time ``t`` (module doc); ``state`` is updated in place.

    Parameters
    ----------
    det : DetectorArrays
    state : (state_size(n_act),) float64
    t : float, s
    commands_sent : (n_act,) commands in force over the last period (rpm, N, rad)
    feedback : (n_act,) fed-back actuator positions (rpm, N, rad), NaN where not sent
    meas : (12,) measured [eta, nu] (SI), NaN where missing
    health_out : (n_act,) 1 usable, 0 not (flagged, declared lost or stuck), or a declared
        efficiency
    stuck_out : (n_act,) stuck position (command units) of a flagged or declared-stuck
        actuator, NaN otherwise
    channel_out : (12,) CHANNEL_* bits of each measured channel
    """
    n = det.n_act
    first = state[H_HAS_PREV] == 0.0
    dt = t - state[H_T_PREV]
    if first or dt <= 0.0:
        dt = 0.0
    for j in range(n):
        b = N_HEADER + N_ACT_STATE * j
        fb = feedback[j]
        if math.isfinite(fb):
            state[b + D_LAST_FEEDBACK] = fb
        model = state[b + D_MODEL]
        if not math.isfinite(model):
            model = fb  # the model starts at the first feedback
        elif dt > 0.0:
            c = min(max(commands_sent[j], det.cmd_min[j]), det.cmd_max[j])
            model = _lag_advance(model, c, det.time_constant[j], det.rate_limit[j], dt,
                                det.decay[j] if dt == det.period else math.nan)
        state[b + D_MODEL] = model
        if math.isfinite(fb) and math.isfinite(model) and state[b + D_FLAG] == 0.0:
            if abs(fb - model) > det.threshold[j]:
                state[b + D_TIMER] += dt
                if state[b + D_TIMER] >= det.persistence:
                    state[b + D_FLAG] = 1.0
                    state[b + D_T_DETECT] = t
            else:
                state[b + D_TIMER] = 0.0
        declared = int(state[b + D_DECLARED])
        last = state[b + D_LAST_FEEDBACK]
        health_out[j] = 1.0
        stuck_out[j] = math.nan
        if declared == DECLARED_LOST:
            health_out[j] = 0.0
        elif declared == DECLARED_STUCK:
            health_out[j] = 0.0
            v = state[b + D_DECLARED_VALUE]
            stuck_out[j] = v if math.isfinite(v) else last
        elif declared == DECLARED_DEGRADED:
            health_out[j] = state[b + D_DECLARED_VALUE]
        if state[b + D_FLAG] > 0.0 and declared != DECLARED_LOST:
            health_out[j] = 0.0
            if declared != DECLARED_STUCK:
                stuck_out[j] = last  # where the feedback says it is
    c0 = N_HEADER + N_ACT_STATE * n
    # The predicted changes go into channel_out first (no temporary array: this runs every
    # control step); channel i's prediction is read before its bits overwrite it.
    predict = state[H_HAS_PREV] > 0.0 and dt > 0.0
    if predict:
        _predicted_changes(meas, state[H_PREV_NU:H_PREV_NU + 6], dt, channel_out)
    for i in range(N_MEAS):
        b = c0 + N_CH_STATE * i
        expected_change = channel_out[i]
        flags = int(state[b + C_FLAGS])
        x = meas[i]
        prev = state[b + C_PREV]
        if not math.isfinite(x):
            channel_out[i] = float(flags | CHANNEL_MISSING)
            if not math.isfinite(state[b + C_T_DETECT]):
                state[b + C_T_DETECT] = t
            continue
        if math.isfinite(prev) and dt > 0.0:
            if x == prev:
                state[b + C_REPEATS] += 1.0
                if state[b + C_ALIVE] > 0.0 and state[b + C_REPEATS] >= det.freeze_steps:
                    flags |= CHANNEL_FROZEN
            else:
                state[b + C_REPEATS] = 0.0
                state[b + C_ALIVE] = 1.0
            change = x - prev
            if i == 5 or i == 3:  # heading and roll wrap
                change = change - 2.0 * math.pi * math.floor((change + math.pi) / (2.0 * math.pi))
            if predict and abs(change - expected_change) > det.jump[i]:
                flags |= CHANNEL_JUMP
        if flags != 0 and not math.isfinite(state[b + C_T_DETECT]):
            state[b + C_T_DETECT] = t
        state[b + C_FLAGS] = float(flags)
        state[b + C_PREV] = x
        channel_out[i] = float(flags)
    nu_ok = True
    for i in range(NU_START, N_MEAS):
        if not math.isfinite(meas[i]):
            nu_ok = False
    if nu_ok:
        for i in range(6):
            state[H_PREV_NU + i] = meas[6 + i]
    state[H_HAS_PREV] = 1.0
    state[H_T_PREV] = t


class Detector:
    """Fault detection for one vehicle (module doc).

    Parameters
    ----------
    vehicle : Vehicle
        The nominal vehicle (its actuators' limits, lags and rate limits).
    config : DetectionConfig, optional
        Thresholds (defaults: the class defaults).
    """

    def __init__(self, vehicle, config: DetectionConfig | None = None):
        self.config = config or DetectionConfig()
        self.arrays = build_detector(vehicle, self.config)
        self.actuator_names = [a.name for a in vehicle.actuators]

    @property
    def state_size(self) -> int:
        return state_size(self.arrays.n_act)

    def reset(self) -> np.ndarray:
        """A fresh detector state: nothing flagged, nothing declared."""
        state = np.zeros(self.state_size)
        _detector_reset_kernel(self.arrays.n_act, state)
        return state

    def _index(self, actuator: str) -> int:
        try:
            return self.actuator_names.index(actuator)
        except ValueError:
            raise ValueError(f"no actuator '{actuator}' (actuators: {', '.join(self.actuator_names)})") from None

    def declare(self, state: np.ndarray, actuator: str, kind: Literal["loss", "stuck", "degraded"],
                value: float | None = None) -> np.ndarray:
        """A new state with an externally declared fault (a status message, an operator).

        ``kind`` "loss" (no force; the injected fault's word, :mod:`hybridauv.simulation.faults`), "stuck" (at ``value`` in command units, or at its last
        feedback if None) or "degraded" (``value`` = known efficiency, 0..1).
        """
        code = {"loss": DECLARED_LOST, "stuck": DECLARED_STUCK, "degraded": DECLARED_DEGRADED}.get(kind)
        if code is None:
            raise ValueError(f"kind '{kind}': one of loss, stuck, degraded")
        if kind == "degraded" and (value is None or not 0.0 <= value < 1.0):
            raise ValueError(f"a degraded declaration needs value = efficiency in [0, 1), got {value!r}")
        new = np.array(state, dtype=np.float64, copy=True)
        b = N_HEADER + N_ACT_STATE * self._index(actuator)
        new[b + D_DECLARED] = float(code)
        new[b + D_DECLARED_VALUE] = math.nan if value is None else float(value)
        return new

    def clear(self, state: np.ndarray, actuator: str) -> np.ndarray:
        """A new state with ``actuator``'s flag and declaration cleared (repaired)."""
        new = np.array(state, dtype=np.float64, copy=True)
        b = N_HEADER + N_ACT_STATE * self._index(actuator)
        new[b + D_FLAG] = 0.0
        new[b + D_TIMER] = 0.0
        new[b + D_T_DETECT] = math.nan
        new[b + D_DECLARED] = float(DECLARED_NONE)
        new[b + D_DECLARED_VALUE] = math.nan
        new[b + D_MODEL] = new[b + D_LAST_FEEDBACK]
        return new

    def step(self, state, t: float, commands_sent, feedback, measurement):
        """One detection step; returns (new state, dict of health, stuck, channel flags)."""
        n = self.arrays.n_act
        new = np.array(state, dtype=np.float64, copy=True)
        if new.shape != (self.state_size,):
            raise ValueError(f"state has shape {new.shape}, expected ({self.state_size},)")
        cmd = np.ascontiguousarray(commands_sent, dtype=np.float64).reshape(-1)
        fb = (np.full(n, np.nan) if feedback is None
              else np.ascontiguousarray(feedback, dtype=np.float64).reshape(-1))
        meas = (np.full(N_MEAS, np.nan) if measurement is None
                else np.ascontiguousarray(measurement, dtype=np.float64).reshape(-1))
        for name, a, size in (("commands_sent", cmd, n), ("feedback", fb, n), ("measurement", meas, N_MEAS)):
            if a.shape != (size,):
                raise ValueError(f"{name} has shape {a.shape}, expected ({size},)")
        health, stuck, channels = np.ones(n), np.full(n, np.nan), np.zeros(N_MEAS)
        _detector_step_kernel(self.arrays, new, float(t), cmd, fb, meas, health, stuck, channels)
        return new, self.decode(new, health, stuck, channels)

    def decode(self, state, health, stuck, channels) -> dict:
        """Outputs by name: ``health``/``stuck`` per actuator, ``channels`` bits, detection times."""
        n = self.arrays.n_act
        c0 = N_HEADER + N_ACT_STATE * n
        return {
            "health": dict(zip(self.actuator_names, (float(h) for h in health))),
            "stuck": dict(zip(self.actuator_names, (float(s) for s in stuck))),
            "flagged": [a for j, a in enumerate(self.actuator_names)
                        if state[N_HEADER + N_ACT_STATE * j + D_FLAG] > 0.0],
            "detected_at": {a: float(state[N_HEADER + N_ACT_STATE * j + D_T_DETECT])
                            for j, a in enumerate(self.actuator_names)},
            "channels": {c: int(channels[i]) for i, c in enumerate(CHANNELS)},
            "channel_detected_at": {c: float(state[c0 + N_CH_STATE * i + C_T_DETECT])
                                    for i, c in enumerate(CHANNELS)},
        }
