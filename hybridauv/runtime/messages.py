"""The onboard node's messages: JSON on the wire, one JSON Schema per message, versioned.

Each message kind is written once, as a JSON Schema (draft 2020-12) in :data:`SCHEMAS`.
The same schema is

* checked on every message received (:func:`decode`) and sent (:func:`encode`), by the
  small interpreter :func:`schema_errors` (the subset of JSON Schema these schemas use:
  ``type``, ``const``, ``enum``, ``minimum``, ``properties``, ``required``,
  ``additionalProperties: false``, ``items``, ``minItems``, ``maxItems``);
* attached to the MCAP channels of a recording, so Foxglove plots every field;
* listed in ``docs/onboard.md`` (a test checks that every field is documented there).

Every message carries ``schema_version``; a node refuses a message of another version
(:class:`MessageError` with ``reason == "schema_version"``). Numbers must be finite: JSON
has no NaN or infinity, and a literal that overflows a float (``1e400``) is refused too.

Hostile input is bounded before it costs anything: a payload longer than
:data:`MAX_MESSAGE_BYTES` is refused unparsed (``too_large``); an integer literal of more
than :data:`MAX_INTEGER_DIGITS` digits is refused while parsing (a 400-digit number is
not converted), and any number beyond +-:data:`MAX_NUMBER` is refused (``out_of_range``); a
``stamp`` must lie in [0, :data:`MAX_STAMP`] s and a clock's ``rate`` in [0,
:data:`MAX_RATE`] (``out_of_range``); arrays have at most :data:`MAX_ACTUATORS` entries.
Whether the values can describe the vehicle is the receiver's check
(:mod:`hybridauv.vehicle.envelope`, reason ``envelope``).

Units are SI with the SNAME/NED conventions of the package: ``eta`` = [x, y, z, phi,
theta, psi] (m, rad; earth frame NED, ZYX Euler angles), ``nu`` = [u, v, w, p, q, r]
(m/s, rad/s; body frame). Times (``stamp``) are seconds on the sender's clock: the
simulated clock when a ``clock`` topic drives the node, the sender's monotonic clock
otherwise.
"""

from __future__ import annotations

import json
import math
from typing import Any

__all__ = ["SCHEMA_VERSION", "MALFORMED_REASONS", "MAX_MESSAGE_BYTES", "MAX_INTEGER_DIGITS", "MAX_NUMBER",
           "MAX_STAMP", "MAX_RATE", "MAX_ACTUATORS", "SCHEMAS", "KINDS", "MessageError", "topic",
           "schema_errors", "decode", "encode"]

#: The version every message of this package carries (and the only one it accepts).
SCHEMA_VERSION = 1

#: Why a received message was refused (the keys of the node's ``malformed`` counters).
MALFORMED_REASONS = ("bad_json", "schema_version", "shape", "non_finite", "unknown_actuator", "too_large",
                     "out_of_range", "envelope", "clock")

#: Longest payload parsed, bytes (a measurement of 8 actuators is ~700 bytes, a status ~1.5 k).
MAX_MESSAGE_BYTES = 65536
#: Most digits of a JSON integer literal (a seq counter at 1 kHz needs 13 in 300 years).
MAX_INTEGER_DIGITS = 15
#: Largest magnitude of any number in a message.
MAX_NUMBER = 1.0e12
#: s, latest stamp (31 years of a sender's clock; keeps MCAP's ns timestamps in 64 bits).
MAX_STAMP = 1.0e9
#: Largest simulated-time rate of a clock message (simulated s per wall s).
MAX_RATE = 100.0
#: Most entries of an actuator list.
MAX_ACTUATORS = 64

_DRAFT = "https://json-schema.org/draft/2020-12/schema"


def _number(description: str, minimum: float | None = None, maximum: float | None = None) -> dict:
    bounds = {k: v for k, v in (("minimum", minimum), ("maximum", maximum)) if v is not None}
    return {"type": "number", **bounds, "description": description}


def _vector(n: int, description: str) -> dict:
    return {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n,
            "description": description}


def _message(kind: str, description: str, properties: dict, required: tuple[str, ...]) -> dict:
    head = {
        "schema_version": {"const": SCHEMA_VERSION, "description": "version of this schema"},
        "seq": {"type": "integer", "minimum": 0, "description": "sender's message counter"},
        "stamp": _number("s, sender's clock (simulated time under a clock topic)", 0.0, MAX_STAMP),
    }
    return {
        "$schema": _DRAFT,
        "$id": f"https://hybridauv.invalid/schemas/{kind}/{SCHEMA_VERSION}",
        "title": f"hybridauv.{kind}",
        "description": description,
        "type": "object",
        "properties": {**head, **properties},
        "required": ["schema_version", "seq", "stamp", *required],
        "additionalProperties": False,
    }


_ACTUATOR_VALUE = {
    "type": "object",
    "properties": {
        "name": {"type": "string", "description": "actuator name, as in the vehicle file"},
        "value": _number("rpm (propeller), N (tunnel thruster) or rad (control surface)"),
        "unit": {"enum": ["rpm", "N", "rad"], "description": "unit of value"},
    },
    "required": ["name", "value", "unit"],
    "additionalProperties": False,
}

_SIX = "X, Y, Z (N) and K, M, N (N m), body frame"

SCHEMAS: dict[str, dict] = {
    "measurement": _message(
        "measurement", "Navigation solution of the vehicle (and its actuators where it reports them).",
        {
            "eta": _vector(6, "[x, y, z, phi, theta, psi]: m, rad; earth frame NED, ZYX Euler angles"),
            "nu": _vector(6, "[u, v, w, p, q, r]: m/s, rad/s; body frame"),
            "actuator_feedback": {"type": "array", "items": _ACTUATOR_VALUE, "maxItems": MAX_ACTUATORS,
                                  "description": "measured actuator states (optional)"},
            "commanded_by": {"type": "string",
                             "description": "instance of the onboard node whose commands the vehicle follows "
                                            "(optional; empty before the first command)"},
        },
        ("eta", "nu")),
    "reference": _message(
        "reference", "Set-point of the controller.",
        {
            "u_d": _number("desired surge speed, m/s"),
            "psi_d": _number("desired heading, rad (NED, from north, clockwise)"),
            "z_d": _number("desired depth, m (down positive)"),
        },
        ("u_d", "psi_d", "z_d")),
    "command": _message(
        "command", "Actuator commands of one control period.",
        {
            "node": {"type": "string", "description": "id of the onboard node"},
            "mode": {"enum": ["control", "hold", "resuming", "safe", "shutdown"],
                     "description": "what produced the command"},
            "safe_action": {"type": "string", "description": "name of the vehicle's safe action "
                                                              "(empty unless mode is safe or shutdown)"},
            "measurement_seq": {"type": "integer", "minimum": -1,
                                "description": "seq of the measurement used (-1: none)"},
            "actuators": {"type": "array", "items": _ACTUATOR_VALUE, "maxItems": MAX_ACTUATORS,
                          "description": "one entry per actuator of the vehicle"},
            "instance": {"type": "string", "description": "id of this run of the node (changes on restart): "
                                                          "two instances on one vehicle are two nodes"},
        },
        ("node", "mode", "safe_action", "measurement_seq", "actuators", "instance")),
    "status": _message(
        "status", "Health and internals of the onboard node, every control period.",
        {
            "node": {"type": "string", "description": "id of the onboard node"},
            "state": {"enum": ["waiting", "control", "hold", "resuming", "safe", "shutdown"],
                      "description": "mode of the last command (waiting: no clock yet)"},
            "health": {"enum": ["ok", "degraded", "safe"],
                       "description": "ok; degraded (holding, or input refused this period); safe"},
            "flags": {
                "type": "object",
                "properties": {f: {"type": "boolean", "description": d} for f, d in (
                    ("measurement_timeout", "no valid measurement for timeout_periods periods"),
                    ("measurement_missing", "no fresh measurement this period (command held)"),
                    ("reference_missing", "no reference received yet"),
                    ("residual", "a demand was not met by the actuators"),
                    ("output_limited", "a control law hit its output limit"),
                    ("schema_mismatch", "a message of another schema_version was refused"),
                    ("implausible", "an input outside the vehicle's envelope or the schema's range was "
                                    "refused this period"),
                    ("clock_refused", "a clock message was refused this period (a jump, an old or "
                                      "competing epoch)"),
                    ("duplicate_node", "another node with this id commands the vehicle"),
                )},
                "required": ["measurement_timeout", "measurement_missing", "reference_missing",
                             "residual", "output_limited", "schema_mismatch", "implausible", "clock_refused",
                             "duplicate_node"],
                "additionalProperties": False,
                "description": "condition flags",
            },
            "reference": _vector(3, "(u_d m/s, psi_d rad, z_d m) in use"),
            "eps": _number("surface share eps(u) of the thrust distribution (eq. 2), 1"),
            "theta_d": _number("desired pitch from the depth guidance (eq. 1), rad"),
            "errors": _vector(6, "control errors per DOF: speed m/s, -, depth m, -, pitch rad, heading rad"),
            "demand": _vector(6, f"generalised force demand, {_SIX}"),
            "residual": _vector(6, f"demand the actuators could not meet, {_SIX}"),
            "counters": {
                "type": "object",
                "properties": {k: {"type": "integer", "minimum": 0, "description": d} for k, d in (
                    ("measurements", "valid measurements received"),
                    ("references", "valid references received"),
                    ("stale", "valid messages not used: too old, not newer than the last, or replaced "
                              "by a newer one before a period started"),
                    ("malformed", "messages refused (sum of the malformed counters)"),
                )},
                "required": ["measurements", "references", "stale", "malformed"],
                "additionalProperties": False,
                "description": "message counters since start",
            },
            "malformed": {
                "type": "object",
                "properties": {r: {"type": "integer", "minimum": 0, "description": f"refused: {r}"}
                               for r in MALFORMED_REASONS},
                "required": list(MALFORMED_REASONS),
                "additionalProperties": False,
                "description": "refused messages by reason",
            },
            "last_error": {"type": "string", "description": "why the last message was refused (empty if none)"},
            "deadline": {
                "type": "object",
                "properties": {k: d for k, d in (
                    ("ticks", {"type": "integer", "minimum": 0, "description": "control periods run"}),
                    ("misses", {"type": "integer", "minimum": 0,
                                "description": "periods whose command was late, or skipped"}),
                    ("lateness_p50_ms", _number("median start delay of a period, ms wall clock")),
                    ("lateness_max_ms", _number("largest start delay of a period, ms wall clock")),
                    ("jitter_ms", _number("standard deviation of the period, ms wall clock")),
                    ("compute_p99_ms", _number("99th percentile of the time from period start to "
                                               "command sent, ms wall clock")),
                )},
                "required": ["ticks", "misses", "lateness_p50_ms", "lateness_max_ms", "jitter_ms",
                             "compute_p99_ms"],
                "additionalProperties": False,
                "description": "deadline statistics since start",
            },
        },
        ("node", "state", "health", "flags", "reference", "eps", "theta_d", "errors", "demand",
         "residual", "counters", "malformed", "last_error", "deadline")),
    "clock": _message(
        "clock", "Simulated time of a vehicle simulator (stamp = simulated time).",
        {
            "rate": _number("simulated seconds per wall-clock second", 0.0, MAX_RATE),
            "epoch": {"type": "string", "description": "id of this run of the simulator (changes on restart)"},
        },
        ("rate", "epoch")),
}

#: Message kinds, in the order of the docs.
KINDS = tuple(SCHEMAS)


class MessageError(ValueError):
    """A message was refused; ``reason`` is one of :data:`MALFORMED_REASONS`."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def topic(node_id: str, kind: str) -> str:
    """The Zenoh key of a message kind for a vehicle: ``hybridauv/<id>/<kind>``."""
    return f"hybridauv/{node_id}/{kind}"


_TYPES = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "boolean": lambda v: isinstance(v, bool),
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
}


def schema_errors(value: Any, schema: dict, path: str = "", ranges: bool = True) -> list[str]:
    """Where ``value`` breaks ``schema`` (empty if it conforms); the subset in the module doc.

    ``ranges=False`` skips ``minimum`` and ``maximum`` (the shape alone).
    """
    where = path or "message"
    if "const" in schema and value != schema["const"]:
        return [f"{where} = {value!r}: must be {schema['const']!r}"]
    if "enum" in schema and value not in schema["enum"]:
        return [f"{where} = {value!r}: must be one of {schema['enum']}"]
    kind = schema.get("type")
    if kind is not None and not _TYPES[kind](value):
        return [f"{where}: must be {'an' if kind[0] in 'aeiou' else 'a'} {kind}, got {type(value).__name__}"]
    if ranges and "minimum" in schema and value < schema["minimum"]:
        return [f"{where} = {value!r}: must be >= {schema['minimum']}"]
    if ranges and "maximum" in schema and value > schema["maximum"]:
        return [f"{where} = {value!r}: must be <= {schema['maximum']:g}"]
    if ranges and kind in ("number", "integer") and abs(value) > MAX_NUMBER:
        return [f"{where} = {value:g}: beyond +-{MAX_NUMBER:g}"]
    errors: list[str] = []
    if kind == "object":
        props = schema.get("properties", {})
        errors += [f"{where}: missing '{k}'" for k in schema.get("required", ()) if k not in value]
        if schema.get("additionalProperties") is False:
            errors += [f"{where}: unknown field '{k}'" for k in value if k not in props]
        for k, v in value.items():
            if k in props:
                errors += schema_errors(v, props[k], f"{path}.{k}" if path else k, ranges)
    elif kind == "array":
        n = len(value)
        if n < schema.get("minItems", 0) or n > schema.get("maxItems", n):
            lo, hi = schema.get("minItems", 0), schema.get("maxItems")
            size = f"{lo}" if lo == hi else f"{lo}..{hi if hi is not None else ''}"
            errors.append(f"{where}: {n} items, expected {size}")
        elif "items" in schema:
            for i, v in enumerate(value):
                errors += schema_errors(v, schema["items"], f"{where}[{i}]", ranges)
    return errors


def _refuse_constant(name: str):
    raise MessageError("non_finite", f"non-finite number {name} (JSON has none)")


def _bounded_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INTEGER_DIGITS:
        raise MessageError("out_of_range", f"an integer of {len(text.lstrip('-'))} digits (at most "
                                           f"{MAX_INTEGER_DIGITS}; numbers are within +-{MAX_NUMBER:g})")
    value = int(text)
    if abs(value) > MAX_NUMBER:
        raise MessageError("out_of_range", f"number {value} beyond +-{MAX_NUMBER:g}")
    return value


def _bounded_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise MessageError("non_finite", f"number {text[:40]} overflows a float")
    return value


def _all_finite(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_all_finite(v) for v in value.values())
    if isinstance(value, list):
        return all(_all_finite(v) for v in value)
    return True


def decode(kind: str, payload: bytes | str) -> dict:
    """Parse and check one received message of ``kind``.

    Raises
    ------
    MessageError
        ``bad_json`` (not JSON, not an object), ``schema_version`` (another version),
        ``shape`` (missing/unknown fields, wrong types or sizes), ``non_finite``,
        ``too_large`` (more than MAX_MESSAGE_BYTES, not parsed), ``out_of_range`` (a
        number beyond the schema's range).
    """
    if len(payload) > MAX_MESSAGE_BYTES:
        raise MessageError("too_large", f"{kind} refused: {len(payload)} bytes, at most {MAX_MESSAGE_BYTES}")
    try:
        data = json.loads(payload, parse_constant=_refuse_constant, parse_int=_bounded_int,
                          parse_float=_bounded_float)
    except MessageError as err:
        raise MessageError(err.reason, f"{kind} refused: {err}") from None
    except (ValueError, TypeError, RecursionError) as err:
        raise MessageError("bad_json", f"{kind}: not JSON ({err})") from None
    if not isinstance(data, dict):
        raise MessageError("bad_json", f"{kind}: expected a JSON object, got {type(data).__name__}")
    version = data.get("schema_version")
    if version != SCHEMA_VERSION:
        raise MessageError("schema_version", f"{kind} refused: schema_version {version!r}, this node "
                                             f"speaks {SCHEMA_VERSION}")
    for reason, ranges in (("shape", False), ("out_of_range", True)):
        errors = schema_errors(data, SCHEMAS[kind], ranges=ranges)
        if errors:
            more = f" (+{len(errors) - 3} more)" if len(errors) > 3 else ""
            raise MessageError(reason, f"{kind} refused: " + "; ".join(errors[:3]) + more)
    if not _all_finite(data):
        raise MessageError("non_finite", f"{kind} refused: a number is not finite")
    return data


def encode(kind: str, message: dict) -> bytes:
    """The wire form of ``message`` (its ``schema_version`` filled in), checked first.

    Raises ``ValueError`` if the message breaks its schema: a bug of the sender.
    """
    data = {"schema_version": SCHEMA_VERSION, **message}
    errors = schema_errors(data, SCHEMAS[kind])
    if errors:
        raise ValueError(f"{kind}: " + "; ".join(errors))
    return json.dumps(data, allow_nan=False, separators=(",", ":")).encode()
