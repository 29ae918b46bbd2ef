"""The onboard node's logic: messages in, one control step per period, command and status out.

Plain code with no transport and no clock of its own: :class:`OnboardNode` is given the
received payloads (with the node time they arrived) and is ticked with the period's start
time; :mod:`hybridauv.runtime.node` drives it from a clock over Zenoh. The control stack is
used only through its public API (``reset``, ``step``).

Safety behaviour (``docs/onboard.md``):

* a measurement is *fresh* for a period if it arrived less than ``stale_after`` (default
  one period) before the period started and is newer (``stamp``) than the last one used;
  anything else is not used (counted as ``stale``);
* a period without a fresh measurement holds the last command (the stack's own hold);
* ``timeout_periods`` consecutive periods without one (default 3 = 1.5 s at 2 Hz) ->
  the vehicle's declared safe action (``[safe_action]`` of the vehicle file) and the
  ``measurement_timeout`` flag, until measurements resume;
* on resumption the stack restarts (``reset``: no derivative across the gap, no integral
  wound up before it) and its commands are blended from the safe command over
  ``resume_periods`` periods (bumpless return);
* a message that cannot be used (bad JSON, another schema version, wrong fields or
  sizes, non-finite numbers, unknown actuators, too large, numbers beyond the schema's
  range) is counted by reason and dropped; the node never raises on input;
* a measurement or reference outside the vehicle's plausibility envelope
  (:mod:`hybridauv.vehicle.envelope`: depth, speed, rates, angles) is refused the same
  way (reason ``envelope``, flag ``implausible``): a refused measurement is a missing
  one (hold, then the safe action), a refused reference leaves the last valid one;
* no reference received yet -> the safe action (a node with no goal does not move).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from ..stack.stack import DOF_LABELS
from ..core.errors import ConfigError
from ..vehicle.envelope import PlausibilityEnvelope
from .messages import MALFORMED_REASONS, MessageError, decode

__all__ = ["IMPLAUSIBLE_REASONS", "MODE_CONTROL", "MODE_HOLD", "MODE_RESUMING", "MODE_SAFE",
           "MODE_SHUTDOWN", "SafetySettings", "safe_command_vector", "check_actuator_values", "OnboardNode"]

#: Refusal reasons that raise the ``implausible`` flag (values, not form).
IMPLAUSIBLE_REASONS = ("envelope", "out_of_range", "non_finite", "too_large")
#: Control periods the vehicle may go on naming another instance in ``commanded_by`` after
#: this node's first command before the node calls itself a second node (a restarted node
#: waits for the vehicle to hand over: vehicle-sim's watchdog, 2 s = 4 periods by default).
SECOND_NODE_PERIODS = 6

#: Command modes (the ``mode`` of a command message).
MODE_CONTROL, MODE_HOLD, MODE_RESUMING, MODE_SAFE, MODE_SHUTDOWN = "control", "hold", "resuming", "safe", "shutdown"


@dataclass(frozen=True)
class SafetySettings:
    """Safety parameters of the onboard node (see the module doc).

    Parameters
    ----------
    timeout_periods : int
        Consecutive control periods without a fresh measurement before the safe action.
    resume_periods : int
        Periods over which commands are blended from the safe command back to control.
    stale_after : float or None
        s of node time; a measurement older than this when a period starts is not used
        (None: one control period).
    """

    timeout_periods: int = 3
    resume_periods: int = 4
    stale_after: float | None = None

    def __post_init__(self) -> None:
        if self.timeout_periods < 1:
            raise ConfigError(f"timeout_periods {self.timeout_periods}: must be >= 1")
        if self.resume_periods < 0:
            raise ConfigError(f"resume_periods {self.resume_periods}: must be >= 0")
        if self.stale_after is not None and not self.stale_after > 0:
            raise ConfigError(f"stale_after {self.stale_after}: must be > 0 s")


def safe_command_vector(vehicle, stack) -> np.ndarray:
    """The vehicle's safe action as a command vector (n_act,), checked against the limits."""
    action = vehicle.safe_action
    cmd = np.zeros(stack.n_act)
    lo, hi = stack.arrays.settings.act.cmd_min, stack.arrays.settings.act.cmd_max
    for name, value in action.commands.items():
        j = vehicle.actuator_index(name)
        if not lo[j] <= value <= hi[j]:
            raise ConfigError(f"vehicle '{vehicle.name}': safe_action.commands.{name} = {value}: outside the "
                              f"actuator's limits [{lo[j]:g}, {hi[j]:g}] {stack.command_units[j]}")
        cmd[j] = value
    return cmd


def check_actuator_values(items, names, units, kind: str) -> None:
    """``{name, value, unit}`` entries name actuators of the vehicle, in their units."""
    for item in items:
        if item["name"] not in names:
            raise MessageError("unknown_actuator", f"{kind} refused: no actuator '{item['name']}'; "
                                                   f"actuators are {names}")
        unit = units[names.index(item["name"])]
        if item["unit"] != unit:
            raise MessageError("shape", f"{kind} refused: {item['name']} in {item['unit']}, expected {unit}")


@dataclass
class _Received:
    """A decoded measurement with the node time it arrived."""

    seq: int
    stamp: float
    arrived: float
    state: np.ndarray  # (12,) [eta, nu]
    feedback: np.ndarray  # (n_act,) actuator feedback in the stack's order, NaN where not sent


class OnboardNode:
    """The control stack as an onboard node (module doc).

    Parameters
    ----------
    node_id : str
        Name of the node (the ``<id>`` of its topics).
    vehicle : Vehicle
        The nominal vehicle (actuator names and units, the safe action).
    stack : ControlStack
    safety : SafetySettings
    reference : callable, optional
        ``reference(t) -> (u_d, psi_d, z_d)`` (m/s, rad, m) at node time t: a timed
        reference given at start. If None, the node uses the last valid ``reference``
        message.
    start : (stack state, commands), optional
        The stack's state and the last command at the first period (a scenario's start,
        :func:`hybridauv.scenarios.runner.start_state`: cruising at trim); a reset stack
        and zero commands if None.
    """

    def __init__(self, node_id: str, vehicle, stack, safety: SafetySettings = SafetySettings(),
                 reference=None, start=None):
        self.node_id = node_id
        self.vehicle = vehicle
        self.stack = stack
        self.safety = safety
        self.period = stack.period
        self.stale_after = safety.stale_after or self.period
        self.safe_command = safe_command_vector(vehicle, stack)
        self.safe_action = vehicle.safe_action.name
        self._names = list(stack.actuator_names)
        self._units = list(stack.command_units)
        self._timed_reference = reference
        self.envelope = PlausibilityEnvelope.of(vehicle)
        #: id of this run of the node (in every command): another instance on the topics is
        #: a second node with the same id
        self.instance = f"{os.getpid()}-{time.monotonic_ns()}"
        self.other_instances: set[str] = set()
        self._first_command_at: float | None = None  # node time of this node's first command, s
        self._followed_other_since: float | None = None  # node time the vehicle began naming another instance
        #: ``log(line)`` for what an operator must know (set by the CLI)
        self.log = lambda line: None
        self._implausible = self._clock_refused = False
        self.state = stack.reset() if start is None else np.array(start[0], dtype=np.float64)
        self.counters = {"measurements": 0, "references": 0, "stale": 0}
        #: latest reported actuator states by name (rpm, N, rad), from ``actuator_feedback``
        self.actuator_feedback: dict[str, float] = {}
        self.malformed = dict.fromkeys(MALFORMED_REASONS, 0)
        self.last_error = ""
        self._schema_mismatch = False
        self._refused_this_period = False
        self._measurement: _Received | None = None
        self._used_stamp = -np.inf
        self._used_seq = -1
        self._reference: np.ndarray | None = None
        self._missing = 0  # consecutive periods without a fresh measurement
        self._resume_left = 0  # periods of blending left after a timeout
        self._last_command = np.zeros(stack.n_act) if start is None else np.array(start[1], dtype=np.float64)
        self._command_seq = 0
        self._status_seq = 0
        self.mode = MODE_HOLD
        self._info: dict | None = None

    # ---------------------------------------------------------------- inputs ----
    def receive(self, kind: str, payload: bytes, arrived: float) -> bool:
        """A payload of ``kind`` ("measurement" or "reference") arrived at node time ``arrived``.

        Returns True if it was accepted; a refused message is counted and dropped.
        """
        try:
            return self.accept(kind, decode(kind, payload), arrived)
        except MessageError as err:
            self.refuse(err)
            return False

    def accept(self, kind: str, msg: dict, arrived: float) -> bool:
        """A decoded message of ``kind``; checked against the vehicle's envelope first."""
        try:
            if kind == "measurement":
                self._accept_measurement(msg, arrived)
            else:
                ref = (msg["u_d"], msg["psi_d"], msg["z_d"])
                problem = self.envelope.reference_problem(*ref)
                if problem:
                    raise MessageError("envelope", f"reference refused: {problem}")
                self._reference = np.array(ref, dtype=np.float64)
                self.counters["references"] += 1
            return True
        except MessageError as err:
            self.refuse(err)
            return False

    def refuse(self, err: MessageError, count: int = 1) -> None:
        """Count ``count`` refused messages (of any topic the node reads) and keep the reason."""
        self.malformed[err.reason] += count
        self.last_error = str(err)
        self._refused_this_period = True
        if err.reason == "schema_version":
            self._schema_mismatch = True
        if err.reason in IMPLAUSIBLE_REASONS:
            self._implausible = True
        if err.reason == "clock":
            self._clock_refused = True

    def superseded(self, count: int) -> None:
        """``count`` valid measurements or references were replaced by newer ones before a
        period used them (a flood): counted, as stale."""
        self.counters["stale"] += count

    def heard_command(self, msg: dict) -> None:
        """A command on this node's own topic: from another instance, a second node."""
        other = str(msg.get("instance"))
        if other != self.instance and other not in self.other_instances:
            self.other_instances.add(other)
            self.log(f"onboard {self.node_id}: another onboard node with this id commands the vehicle "
                     f"(instance {other}; this one is {self.instance}): stop one of them")

    def _check_followed(self, follows: str, arrived: float) -> None:
        """The vehicle says (``commanded_by``) which instance it follows: another one for more
        than SECOND_NODE_PERIODS after this node's first command means a second node with
        this id commands it, and this one is refused (said once, ``duplicate_node``). The two
        nodes need not hear each other."""
        if not follows or follows == self.instance or self._first_command_at is None:
            self._followed_other_since = None
            return
        if self._followed_other_since is None:
            self._followed_other_since = arrived
        if arrived - self._followed_other_since > SECOND_NODE_PERIODS * self.period \
                and follows not in self.other_instances:
            self.other_instances.add(follows)
            self.log(f"onboard {self.node_id}: the vehicle follows another onboard node with this id (instance "
                     f"{follows}; this one is {self.instance}): this node's commands are refused; stop one of them")

    def _accept_measurement(self, msg: dict, arrived: float) -> None:
        feedback = msg.get("actuator_feedback", ())
        check_actuator_values(feedback, self._names, self._units, "measurement")
        problem = self.envelope.measurement_problem(msg["eta"] + msg["nu"])
        if problem:
            raise MessageError("envelope", f"measurement refused: {problem}")
        self.actuator_feedback.update({item["name"]: float(item["value"]) for item in feedback})
        state = np.array(msg["eta"] + msg["nu"], dtype=np.float64)
        sent = {f["name"]: float(f["value"]) for f in msg.get("actuator_feedback", ())}
        feedback = np.array([sent.get(n, np.nan) for n in self._names], dtype=np.float64)
        self._measurement = _Received(int(msg["seq"]), float(msg["stamp"]), float(arrived), state, feedback)
        self.counters["measurements"] += 1
        self._check_followed(msg.get("commanded_by", ""), float(arrived))

    # ----------------------------------------------------------------- period ----
    def _fresh_measurement(self, t: float) -> _Received | None:
        m = self._measurement
        if m is None or m.seq == self._used_seq and m.stamp == self._used_stamp:
            return None
        if self.mode == MODE_SAFE and m.stamp <= self._used_stamp:
            self._used_stamp = -np.inf  # timed out: a restarted source may start its clock again
        if t - m.arrived > self.stale_after or m.stamp <= self._used_stamp:
            self.counters["stale"] += 1
            self._measurement = None
            return None
        return m

    def _reference_at(self, t: float) -> np.ndarray | None:
        if self._timed_reference is not None:
            return np.asarray(self._timed_reference(t), dtype=np.float64)
        return self._reference

    def tick(self, t: float) -> dict:
        """Run the period starting at node time ``t``; returns the command message (a dict)."""
        m = self._fresh_measurement(t)
        ref = self._reference_at(t)
        self._missing = 0 if m is not None else self._missing + 1
        timed_out = self._missing >= self.safety.timeout_periods
        self._info = None
        if ref is None or timed_out:
            mode, cmd = MODE_SAFE, self.safe_command.copy()
            self._resume_left = self.safety.resume_periods
            self.state = self.stack.reset()
        elif m is None:
            # the stack counts the hold; the node repeats what it sent (a blended command
            # while resuming, not the stack's own)
            _, self.state, self._info = self.stack.step(self.state, t, None, ref)
            mode, cmd = MODE_HOLD, self._last_command.copy()
        else:
            # the actuator feedback reaches a fault-aware stack's detector (today's ignores it)
            cmd, self.state, self._info = self.stack.step(self.state, t, m.state, ref, feedback=m.feedback)
            self._used_stamp, self._used_seq = m.stamp, m.seq
            if self._resume_left > 0:
                mode = MODE_RESUMING
                done = self.safety.resume_periods - self._resume_left + 1
                weight = done / (self.safety.resume_periods + 1)
                cmd = self.safe_command + weight * (cmd - self.safe_command)
                self._resume_left -= 1
            else:
                mode = MODE_CONTROL
        self.mode = mode
        self._last_command = np.asarray(cmd, dtype=np.float64)
        if self._first_command_at is None:
            self._first_command_at = t
        return self._command_message(t, mode, m.seq if m is not None and mode != MODE_SAFE else -1)

    def shutdown_command(self, t: float) -> dict:
        """The safe command sent once when the node stops (SIGINT/SIGTERM)."""
        self.mode = MODE_SHUTDOWN
        self._last_command = self.safe_command.copy()
        return self._command_message(t, MODE_SHUTDOWN, -1)

    def _command_message(self, t: float, mode: str, measurement_seq: int) -> dict:
        msg = {
            "seq": self._command_seq, "stamp": float(t), "node": self.node_id, "mode": mode,
            "safe_action": self.safe_action if mode in (MODE_SAFE, MODE_SHUTDOWN) else "",
            "measurement_seq": int(measurement_seq), "instance": self.instance,
            "actuators": [{"name": n, "value": float(v), "unit": u}
                          for n, v, u in zip(self._names, self._last_command, self._units)],
        }
        self._command_seq += 1
        return msg

    def status_message(self, t: float, deadline: dict, state: str | None = None) -> dict:
        """The status after the last period (``state`` overrides the mode, e.g. "waiting")."""
        info = self._info
        ref = self._reference_at(t) if state != "waiting" else None
        zeros6 = [0.0] * 6
        timed_out = self._missing >= self.safety.timeout_periods
        safe = self.mode in (MODE_SAFE, MODE_SHUTDOWN)
        degraded = (self.mode in (MODE_HOLD, MODE_RESUMING) or self._refused_this_period
                    or bool(self.other_instances))
        msg = {
            "seq": self._status_seq, "stamp": float(t), "node": self.node_id,
            "state": state or self.mode,
            "health": "safe" if safe else ("degraded" if degraded else "ok"),
            "flags": {
                "measurement_timeout": bool(timed_out),
                "measurement_missing": self._missing > 0,
                "reference_missing": ref is None,
                "residual": bool(info and info["residual_flag"]),
                "output_limited": bool(info and info["output_limited"]),
                "schema_mismatch": self._schema_mismatch,
                "implausible": self._implausible,
                "clock_refused": self._clock_refused,
                "duplicate_node": bool(self.other_instances),
            },
            "reference": [float(v) for v in ref] if ref is not None else [0.0, 0.0, 0.0],
            "eps": float(info["eps"]) if info else 0.0,
            "theta_d": float(info["theta_d"]) if info else 0.0,
            "errors": [float(info[f"e_{d}"]) for d in DOF_LABELS] if info else zeros6,
            "demand": [float(v) for v in info["demand"]] if info else zeros6,
            "residual": [float(v) for v in info["residual"]] if info else zeros6,
            "counters": {**self.counters, "malformed": sum(self.malformed.values())},
            "malformed": dict(self.malformed),
            "last_error": self.last_error,
            "deadline": deadline,
        }
        self._status_seq += 1
        self._refused_this_period = self._implausible = self._clock_refused = False
        return msg
