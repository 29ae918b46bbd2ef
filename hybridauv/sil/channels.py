"""The channels of a recording and of a live view: one definition for both.

:class:`ChannelSet` lists the channels of a vehicle's topics (topic, schema name, JSON
Schema) and turns each received message into what is written on them:

* the message itself on its topic (``hybridauv/<id>/<kind>``, our JSON Schemas);
* for a ``measurement``: the vehicle's pose in Foxglove's well-known schemas,
  ``foxglove.FrameTransform`` on ``hybridauv/<id>/tf`` (``map`` -> ``base_link``) and
  ``foxglove.PoseInFrame`` on ``hybridauv/<id>/pose`` (in ``map``), ENU/FLU as the 3D panel
  and ROS (REP-103/105) expect (:mod:`hybridauv.runtime.ros_frames`);
* for a ``status``, while no ``reference`` message came on the wire (a node following a
  scenario's timed references publishes none): the reference in use, as a ``reference``
  message of the status's stamp, so the channel plots depth against its reference.

The MCAP recorder (:mod:`hybridauv.sil.recorder`) and the live Foxglove server
(:class:`LiveView`, of ``sil``, ``onboard`` and ``vehicle-sim``) both use it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ..runtime.messages import KINDS, SCHEMAS, encode, topic
from ..runtime.ros_frames import BODY_FRAME, WORLD_FRAME, ned_frd_to_enu_flu

__all__ = ["LAYOUT", "FOXGLOVE_SCHEMAS", "ChannelDef", "stamp_time", "layout_for", "ChannelSet", "LiveView"]

#: The Foxglove layout shipped with the package (for vehicle id ``sil``; :func:`layout_for`):
#: depth, heading and speed against their references, actuator commands, mode and health,
#: the vehicle in the 3D panel.
LAYOUT = Path(__file__).resolve().parent / "data" / "foxglove_layout.json"

_TIME = {"type": "object", "title": "time", "properties": {"sec": {"type": "integer", "minimum": 0},
                                                            "nsec": {"type": "integer", "minimum": 0}}}
_VECTOR3 = {"type": "object", "properties": {c: {"type": "number"} for c in "xyz"}}
_QUATERNION = {"type": "object", "properties": {c: {"type": "number"} for c in "xyzw"}}

#: Foxglove's well-known schemas (as JSON Schema; the schema name is what Foxglove matches).
FOXGLOVE_SCHEMAS = {
    "tf": {
        "title": "foxglove.FrameTransform", "type": "object",
        "description": "A transform between two reference frames in 3D space",
        "properties": {"timestamp": _TIME, "parent_frame_id": {"type": "string"},
                       "child_frame_id": {"type": "string"}, "translation": _VECTOR3, "rotation": _QUATERNION},
    },
    "pose": {
        "title": "foxglove.PoseInFrame", "type": "object",
        "description": "A timestamped pose for an object or reference frame in 3D space",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"},
                       "pose": {"type": "object", "properties": {"position": _VECTOR3, "orientation": _QUATERNION}}},
    },
}


@dataclass(frozen=True)
class ChannelDef:
    topic: str
    schema: dict

    @property
    def schema_name(self) -> str:
        return self.schema["title"]

    @property
    def schema_bytes(self) -> bytes:
        return json.dumps(self.schema).encode()


def stamp_time(stamp: float) -> dict:
    """A stamp (s) as Foxglove's ``time`` ({sec, nsec})."""
    ns = max(0, int(round(stamp * 1e9)))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def layout_for(node_id: str) -> str:
    """The shipped Foxglove layout (:data:`LAYOUT`) with the topics of vehicle ``node_id``."""
    return LAYOUT.read_text().replace(topic("sil", ""), topic(node_id, ""))


class ChannelSet:
    """The channels of vehicle ``node_id`` and the messages written on them (module doc)."""

    def __init__(self, node_id: str):
        self.node_id = node_id
        self.channels = {k: ChannelDef(topic(node_id, k), SCHEMAS[k]) for k in KINDS}
        self.channels.update({k: ChannelDef(topic(node_id, k), s) for k, s in FOXGLOVE_SCHEMAS.items()})
        self._wire_reference = False

    def outputs(self, kind: str, msg: dict, payload: bytes) -> list[tuple[str, bytes, float]]:
        """(channel key, payload, stamp s) to write for a received, decoded message."""
        out = [(kind, payload, msg["stamp"])]
        if kind == "reference":
            self._wire_reference = True
        elif kind == "measurement":
            out += self._pose(msg)
        elif kind == "status" and not self._wire_reference and msg["state"] != "waiting" \
                and not msg["flags"]["reference_missing"]:
            u_d, psi_d, z_d = msg["reference"]
            out.append(("reference", encode("reference", {"seq": msg["seq"], "stamp": msg["stamp"], "u_d": u_d,
                                                          "psi_d": psi_d, "z_d": z_d}), msg["stamp"]))
        return out

    @staticmethod
    def _pose(msg: dict) -> list[tuple[str, bytes, float]]:
        position, q, _, _ = ned_frd_to_enu_flu(msg["eta"], msg["nu"])
        t = stamp_time(msg["stamp"])
        xyz = dict(zip("xyz", map(float, position)))
        quat = dict(zip("xyzw", map(float, q)))
        tf = {"timestamp": t, "parent_frame_id": WORLD_FRAME, "child_frame_id": BODY_FRAME,
              "translation": xyz, "rotation": quat}
        pose = {"timestamp": t, "frame_id": WORLD_FRAME, "pose": {"position": xyz, "orientation": quat}}
        return [(k, json.dumps(v, separators=(",", ":")).encode(), msg["stamp"]) for k, v in (("tf", tf), ("pose", pose))]


class LiveView:
    """The channels of a :class:`ChannelSet` over the Foxglove WebSocket protocol on
    127.0.0.1:``port`` (optional ``foxglove-sdk``)."""

    def __init__(self, channels: ChannelSet, port: int):
        try:
            import foxglove
        except ImportError:
            from ..core.errors import ConfigError

            raise ConfigError("--foxglove needs the optional foxglove-sdk: pip install 'hybridauv[foxglove]'") from None
        self.set = channels
        self._server = foxglove.start_server(host="127.0.0.1", port=port)
        self._channels = {k: foxglove.Channel(c.topic, schema=foxglove.Schema(name=c.schema_name, encoding="jsonschema",
                                                                               data=c.schema_bytes),
                                              message_encoding="json")
                          for k, c in channels.channels.items()}

    def log(self, key: str, payload: bytes, stamp: float) -> None:
        self._channels[key].log(payload, log_time=max(0, int(round(stamp * 1e9))))

    def receive(self, kind: str, payload: bytes) -> None:
        """A message seen on the wire (any thread): decoded, written with what derives from it."""
        from ..runtime.messages import MessageError, decode

        try:
            msg = decode(kind, payload)
        except (MessageError, KeyError):
            return
        for key, data, stamp in self.set.outputs(kind, msg, payload):
            self.log(key, data, stamp)

    def stop(self) -> None:
        self._server.stop()
