"""A SIL run read back from its recording: the columns the comparison and the timing need.

The recorder (:mod:`hybridauv.sil.recorder`) keeps nothing of what it writes, so its memory
stays bounded however long the run. After the run the finished ``sil.mcap`` is read once,
message by message, into float64 columns (:class:`RecordedRun`): a decoded message is
dropped as soon as its numbers are copied, so the analysis holds
:func:`recorded_run_bytes` bytes (~2.5 kB per simulated second of fig. 7), where the decoded
messages took ~84 kB.

A message's arrival is the recorder's receipt time, its MCAP ``publish_time`` (a
monotonic clock: see the recorder's doc); its simulated time is its ``stamp``.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Iterable

import numpy as np

from ..core.state import N_MEAS
from ..runtime.messages import SCHEMAS, topic

__all__ = ["COMMAND_MODES", "STATUS_STATES", "RECORDED_KINDS", "Measurements", "Commands", "Statuses",
           "RecordedRun", "recorded_run_bytes", "read_recorded_run"]

#: A command's ``mode``, coded by its index here.
COMMAND_MODES = tuple(SCHEMAS["command"]["properties"]["mode"]["enum"])
#: A status's ``state``, coded by its index here.
STATUS_STATES = tuple(SCHEMAS["status"]["properties"]["state"]["enum"])
#: The topics the analysis reads (the clock, references and derived channels are not needed).
RECORDED_KINDS = ("measurement", "command", "status")
_DEADLINE = ("misses", "jitter_ms", "lateness_p50_ms", "lateness_max_ms", "compute_p99_ms")


@dataclass(frozen=True)
class Measurements:
    """One row per recorded measurement: ``stamp`` (s simulated), ``seq``, ``arrival`` (s,
    recorder's monotonic clock), ``state`` (n, 12) = [eta, nu] (m, rad, m/s, rad/s) and
    ``feedback`` (n, n_act) in the vehicle's actuator order (rpm, N, rad; NaN if not reported)."""

    stamp: np.ndarray
    seq: np.ndarray
    arrival: np.ndarray
    state: np.ndarray
    feedback: np.ndarray


@dataclass(frozen=True)
class Commands:
    """One row per recorded command: ``stamp``, ``arrival`` (as :class:`Measurements`),
    ``measurement_seq`` (-1: none), ``mode`` (index in :data:`COMMAND_MODES`) and ``values``
    (n, n_act) in the message's actuator order, of ``units``."""

    stamp: np.ndarray
    arrival: np.ndarray
    measurement_seq: np.ndarray
    mode: np.ndarray
    values: np.ndarray
    units: tuple[str, ...]

    def is_mode(self, name: str) -> np.ndarray:
        return self.mode == COMMAND_MODES.index(name)


@dataclass(frozen=True)
class Statuses:
    """One row per recorded status: ``stamp``, ``state`` (index in :data:`STATUS_STATES`),
    ``reference`` (n, 3), ``eps``, ``theta_d``, ``errors``/``demand``/``residual`` (n, 6),
    the deadline statistics since the node started (``misses``, ``jitter_ms``,
    ``lateness_p50_ms``, ``lateness_max_ms``, ``compute_p99_ms``) and ``malformed`` (refused
    messages since start), in the message's units."""

    stamp: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    eps: np.ndarray
    theta_d: np.ndarray
    errors: np.ndarray
    demand: np.ndarray
    residual: np.ndarray
    misses: np.ndarray
    jitter_ms: np.ndarray
    lateness_p50_ms: np.ndarray
    lateness_max_ms: np.ndarray
    compute_p99_ms: np.ndarray
    malformed: np.ndarray

    def running(self) -> np.ndarray:
        """The rows of a node past its start (a clock arrived): ``state`` not ``waiting``."""
        return self.state != STATUS_STATES.index("waiting")


def _rows(table, keep: np.ndarray):
    """``table`` with only the rows ``keep`` (a mask)."""
    return replace(table, **{f.name: getattr(table, f.name)[keep] for f in fields(table)
                             if isinstance(getattr(table, f.name), np.ndarray)})


@dataclass(frozen=True)
class RecordedRun:
    """The measurements, commands and statuses of a recording, in the order they arrived."""

    measurements: Measurements
    commands: Commands
    statuses: Statuses

    def within(self, duration: float) -> "RecordedRun":
        """The messages of the run's periods (stamps before ``duration``), as the in-process
        run has them; after the simulator stops, the onboard node's timeout and shutdown follow."""
        end = duration - 1e-9
        return RecordedRun(_rows(self.measurements, self.measurements.stamp < end),
                           _rows(self.commands, self.commands.stamp < end),
                           _rows(self.statuses, self.statuses.stamp < end))

    @classmethod
    def from_messages(cls, messages: Iterable[tuple[str, float, dict]], actuator_names) -> "RecordedRun":
        """Columns from ``(kind, arrival s, decoded message)``, in arrival order; each message
        is dropped once copied. ``actuator_names``: the vehicle's, in its order."""
        names = list(actuator_names)
        n_act = len(names)
        cols = {k: array("d") for k in ("m_stamp", "m_seq", "m_arrival", "m_state", "m_feedback", "c_stamp",
                                        "c_arrival", "c_mseq", "c_mode", "c_values", "s_stamp", "s_state",
                                        "s_reference", "s_eps", "s_theta_d", "s_errors", "s_demand",
                                        "s_residual", "s_malformed", *(f"s_{k}" for k in _DEADLINE))}
        units: tuple[str, ...] = ()
        nan_feedback = [np.nan] * n_act
        for kind, arrival, m in messages:
            if kind == "measurement":
                cols["m_stamp"].append(m["stamp"])
                cols["m_seq"].append(m["seq"])
                cols["m_arrival"].append(arrival)
                cols["m_state"].extend(m["eta"])
                cols["m_state"].extend(m["nu"])
                reported = {f["name"]: f["value"] for f in m.get("actuator_feedback", ())}
                cols["m_feedback"].extend([reported.get(n, np.nan) for n in names] if reported else nan_feedback)
            elif kind == "command":
                values = [a["value"] for a in m["actuators"]]
                if len(values) != n_act:  # a command for another vehicle: the comparison cannot use it
                    continue
                if not units:
                    units = tuple(a["unit"] for a in m["actuators"])
                cols["c_stamp"].append(m["stamp"])
                cols["c_arrival"].append(arrival)
                cols["c_mseq"].append(m["measurement_seq"])
                cols["c_mode"].append(COMMAND_MODES.index(m["mode"]))
                cols["c_values"].extend(values)
            elif kind == "status":
                cols["s_stamp"].append(m["stamp"])
                cols["s_state"].append(STATUS_STATES.index(m["state"]))
                cols["s_reference"].extend(m["reference"])
                cols["s_eps"].append(m["eps"])
                cols["s_theta_d"].append(m["theta_d"])
                for key in ("errors", "demand", "residual"):
                    cols[f"s_{key}"].extend(m[key])
                cols["s_malformed"].append(m["counters"]["malformed"])
                for key in _DEADLINE:
                    cols[f"s_{key}"].append(m["deadline"][key])
        a = {k: np.frombuffer(v, dtype=np.float64) if len(v) else np.zeros(0) for k, v in cols.items()}

        def table(key, width):
            rows = a[key[0] + "_stamp"].size
            return a[key].reshape(rows, width)

        return cls(
            Measurements(a["m_stamp"], a["m_seq"].astype(np.int64), a["m_arrival"], table("m_state", N_MEAS),
                         table("m_feedback", n_act)),
            Commands(a["c_stamp"], a["c_arrival"], a["c_mseq"].astype(np.int64), a["c_mode"].astype(np.int8),
                     table("c_values", n_act), units),
            Statuses(a["s_stamp"], a["s_state"].astype(np.int8), table("s_reference", 3), a["s_eps"],
                     a["s_theta_d"], table("s_errors", 6), table("s_demand", 6), table("s_residual", 6),
                     *(a[f"s_{k}"] for k in _DEADLINE), a["s_malformed"]))


def recorded_run_bytes(duration: float, n_act: int, control_period: float, sensor_period: float = 0.1) -> float:
    """Bytes of a :class:`RecordedRun` of ``duration`` s simulated (float64 columns; while
    the columns grow, ``array`` keeps up to 1/8 more): a measurement every
    ``sensor_period``, a command and a status every control period."""
    per_measurement = 3 + N_MEAS + n_act
    per_command = 4 + n_act
    per_status = 2 + 3 + 2 + 3 * 6 + 1 + len(_DEADLINE)
    per_second = per_measurement / sensor_period + (per_command + per_status) / control_period
    return 8.0 * 1.125 * per_second * duration


def read_recorded_run(path: Path, node_id: str, actuator_names) -> RecordedRun:
    """The :class:`RecordedRun` of vehicle ``node_id``'s topics in the MCAP file ``path``."""
    import json

    from mcap.reader import make_reader

    kinds = {topic(node_id, k): k for k in RECORDED_KINDS}
    with open(path, "rb") as f:
        reader = make_reader(f)
        messages = ((kinds[channel.topic], message.publish_time * 1e-9, json.loads(message.data))
                    for _, channel, message in reader.iter_messages(topics=list(kinds), log_time_order=False))
        return RecordedRun.from_messages(messages, actuator_names)
