"""``--wire ros2``: the nodes' messages as ROS 2 messages (CDR) on the Zenoh keys that
``zenoh-bridge-ros2dds`` maps to ROS 2 topics.

The bridge maps a ROS 2 topic ``/a/b`` to the Zenoh key ``a/b`` and carries the DDS
payload as it is: CDR with its 4-byte encapsulation header. :class:`Ros2Link` has the
interface of :class:`~hybridauv.runtime.transport.Link` (the nodes do not know which wire
they are on) and converts at the boundary (:mod:`hybridauv.runtime.ros2`): what a node
publishes goes out as the ROS 2 messages of its kind (``/hybridauv/<id>/odometry``, ...,
``/tf``, ``/clock``, ``/diagnostics``); what it reads comes from the ROS 2 topic of its kind
(:data:`~hybridauv.runtime.ros2.WIRE_INPUTS`) and is handed over as our JSON message,
checked as any other. A sample that is not a CDR message of the expected type is handed
over as it came, so the node refuses and counts it (reason ``bad_json``).
"""

from __future__ import annotations

from .messages import MAX_MESSAGE_BYTES, SCHEMAS, MessageError, decode, encode
from .ros2 import MSG_PACKAGE, WIRE_INPUTS, RosMessages, from_ros, ros_topic
from .transport import Link

__all__ = ["ros2_key", "Ros2Link"]


def ros2_key(ros_topic_name: str) -> str:
    """The Zenoh key zenoh-bridge-ros2dds uses for a ROS 2 topic (no leading slash)."""
    return ros_topic_name.lstrip("/")


class Ros2Link(Link):
    """Publishers and subscribers of one node's topics on the ROS 2 wire (module doc); its
    ``publish`` and ``close`` are :class:`Link`'s."""

    def __init__(self, session, node_id: str):
        super().__init__(session, node_id)
        self.ros = RosMessages(node_id)
        self._feedback = None  # the latest ActuatorState (joined to the odometry of its stamp)
        self.warm_up()

    def warm_up(self) -> None:
        """Convert, serialise and read back one message of each kind: rosbags generates a
        type's (de)serialiser on first use, which must not fall in the first control periods."""
        for kind, (name, _) in WIRE_INPUTS.items():
            for topic_name, typename, msg in self.ros.convert(kind, _example(SCHEMAS[kind])):
                back = self.ros.deserialize(typename, self.ros.serialize(typename, msg))
                if topic_name == ros_topic(self.node_id, name):
                    from_ros(kind, back)

    def publish_raw(self, kind: str, payload: bytes) -> None:
        """Our message as its ROS 2 messages; a payload that is not a valid message of ``kind``
        goes out as it is on the kind's ROS 2 key (what a faulty sender would put there)."""
        try:
            outputs = [(ros2_key(t), self.ros.serialize(typ, m)) for t, typ, m in self.ros.convert(kind, decode(kind, payload))]
        except MessageError:
            outputs = [(ros2_key(ros_topic(self.node_id, WIRE_INPUTS[kind][0])), payload)]
        for key, data in outputs:
            with self._lock:
                pub = self._publishers.get(key)
                if pub is None:
                    pub = self._publishers[key] = self.session.declare_publisher(key)
            pub.put(data)

    def _key(self, kind: str) -> str:
        return ros2_key(ros_topic(self.node_id, WIRE_INPUTS[kind][0]))

    def _incoming(self, kind: str, data: bytes) -> bytes:
        """The ROS 2 message as our JSON message (the sample as it came if it is not one)."""
        typename = WIRE_INPUTS[kind][1]
        try:
            msg = self.ros.deserialize(typename, data)
            feedback = self._feedback if kind == "measurement" else None
            if feedback is not None and feedback.header.stamp != msg.header.stamp:
                feedback = None
            return encode(kind, from_ros(kind, msg, feedback))
        except Exception:  # noqa: BLE001 - any failure to read it: not a CDR message of this type
            return data

    def subscribe(self, kind: str, callback, too_large=None, max_bytes: int = MAX_MESSAGE_BYTES) -> None:
        if kind == "measurement":
            def on_feedback(sample):
                try:
                    self._feedback = self.ros.deserialize(f"{MSG_PACKAGE}/msg/ActuatorState", sample.payload.to_bytes())
                except Exception:  # noqa: BLE001 - a bad one is ignored: the odometry goes without
                    self._feedback = None

            self._subscribers.append(self.session.declare_subscriber(
                ros2_key(ros_topic(self.node_id, "actuator_states")), on_feedback))
        super().subscribe(kind, callback, too_large, max_bytes)

    def subscribe_all(self, callback, too_large=None, max_bytes: int = MAX_MESSAGE_BYTES) -> None:
        """``callback(kind, payload_bytes)`` for every kind, read from its ROS 2 topic."""
        for kind in WIRE_INPUTS:
            self.subscribe(kind, lambda payload, k=kind: callback(k, payload),
                           None if too_large is None else (lambda size, k=kind: too_large(k, size)), max_bytes)


def _example(schema: dict):
    """A message of ``schema`` with every field present: zeros, empty strings, first enum
    values, arrays at their size (one item where any size goes)."""
    if "const" in schema:
        return schema["const"]
    if "enum" in schema:
        return schema["enum"][0]
    kind = schema.get("type")
    if kind == "object":
        return {k: _example(v) for k, v in schema.get("properties", {}).items() if k != "schema_version"}
    if kind == "array":
        return [_example(schema["items"]) for _ in range(max(1, schema.get("minItems", 1)))]
    return {"string": "", "boolean": False, "integer": 0, "number": 0.0}.get(kind, 0.0)
