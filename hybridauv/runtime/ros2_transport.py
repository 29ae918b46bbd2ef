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

``--wire rmw-zenoh`` (:class:`RmwZenohLink`) carries the same messages on the keys of
``rmw_zenoh_cpp`` instead, with its attachment and liveliness tokens
(:mod:`hybridauv.runtime.rmw_zenoh`).
"""

from __future__ import annotations

import itertools
import threading
import time

from . import rmw_zenoh
from .messages import MAX_MESSAGE_BYTES, SCHEMAS, MessageError, decode, encode
from .ros2 import MSG_PACKAGE, WIRE_INPUTS, RosMessages, from_ros, ros_topic
from .transport import Link

__all__ = ["ros2_key", "Ros2Link", "RmwZenohLink"]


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
            outputs = [(t, typ, self.ros.serialize(typ, m)) for t, typ, m in self.ros.convert(kind, decode(kind, payload))]
        except MessageError:
            outputs = [(ros_topic(self.node_id, WIRE_INPUTS[kind][0]), WIRE_INPUTS[kind][1], payload)]
        for topic_name, typename, data in outputs:
            key = self._topic_key(topic_name, typename)
            with self._lock:
                pub = self._publishers.get(key)
                if pub is None:
                    pub = self._publishers[key] = self._declare_publisher(key, topic_name, typename)
            pub.put(data)

    def _topic_key(self, topic_name: str, typename: str) -> str:
        """The Zenoh key of a ROS 2 topic (of type ``typename``) on this wire."""
        return ros2_key(topic_name)

    def _declare_publisher(self, key: str, topic_name: str, typename: str):
        """A publisher on ``key`` (``put(data)``, ``undeclare()``) for the topic's messages."""
        return self.session.declare_publisher(key)

    def _key(self, kind: str) -> str:
        return self._topic_key(ros_topic(self.node_id, WIRE_INPUTS[kind][0]), WIRE_INPUTS[kind][1])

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
                self._topic_key(ros_topic(self.node_id, "actuator_states"), f"{MSG_PACKAGE}/msg/ActuatorState"),
                on_feedback))
        super().subscribe(kind, callback, too_large, max_bytes)

    def subscribe_all(self, callback, too_large=None, max_bytes: int = MAX_MESSAGE_BYTES) -> None:
        """``callback(kind, payload_bytes)`` for every kind, read from its ROS 2 topic."""
        for kind in WIRE_INPUTS:
            self.subscribe(kind, lambda payload, k=kind: callback(k, payload),
                           None if too_large is None else (lambda size, k=kind: too_large(k, size)), max_bytes)


class RmwZenohLink(Ros2Link):
    """The ROS 2 wire on rmw_zenoh_cpp's keys (:mod:`hybridauv.runtime.rmw_zenoh`): the same
    messages as :class:`Ros2Link`, on ``<domain>/<topic>/<type>/<hash>``, every sample with
    its attachment, and liveliness tokens for the node (``node_name`` in the namespace
    ``/hybridauv/<id>``), each publisher and each subscribed topic, so that the ROS graph
    lists them. Samples are read whatever their attachment."""

    def __init__(self, session, node_id: str, node_name: str, domain_id: int = 0):
        self.domain_id = domain_id
        self.node_name = node_name
        self.namespace = f"/hybridauv/{node_id}"
        self._zid = str(session.info.zid())
        self._numbers = itertools.count(1)  # entity numbers of this session (0 is the node)
        self._tokens = [session.liveliness().declare_token(
            rmw_zenoh.node_token(domain_id, self._zid, 0, self.namespace, node_name))]
        self._subscribed_topics = set()
        super().__init__(session, node_id)

    def warm_up(self) -> None:
        """As :meth:`Ros2Link.warm_up`, and every key (its type hash) computed once."""
        super().warm_up()
        for kind in WIRE_INPUTS:
            for topic_name, typename, _ in self.ros.convert(kind, _example(SCHEMAS[kind])):
                self._topic_key(topic_name, typename)

    def _topic_key(self, topic_name: str, typename: str) -> str:
        return rmw_zenoh.data_key(self.domain_id, topic_name, typename)

    def _entity_token(self, entity: str, topic_name: str, typename: str) -> str:
        return rmw_zenoh.entity_token(self.domain_id, self._zid, 0, next(self._numbers), entity, self.namespace,
                                      self.node_name, topic_name, typename)

    def _declare_publisher(self, key: str, topic_name: str, typename: str):
        token = self._entity_token("MP", topic_name, typename)
        return _RmwZenohPublisher(self.session.declare_publisher(key),
                                  self.session.liveliness().declare_token(token), rmw_zenoh.gid(token))

    def subscribe(self, kind: str, callback, too_large=None, max_bytes: int = MAX_MESSAGE_BYTES) -> None:
        super().subscribe(kind, callback, too_large, max_bytes)
        topics = [(ros_topic(self.node_id, WIRE_INPUTS[kind][0]), WIRE_INPUTS[kind][1])]
        if kind == "measurement":
            topics.append((ros_topic(self.node_id, "actuator_states"), f"{MSG_PACKAGE}/msg/ActuatorState"))
        with self._lock:
            for topic_name, typename in topics:
                if topic_name not in self._subscribed_topics:  # one subscription of the graph per topic
                    self._subscribed_topics.add(topic_name)
                    self._tokens.append(self.session.liveliness().declare_token(
                        self._entity_token("MS", topic_name, typename)))

    def _close(self) -> None:
        for token in self._tokens:
            token.undeclare()
        self._tokens.clear()
        super()._close()


class _RmwZenohPublisher:
    """A Zenoh publisher that puts rmw_zenoh's attachment on every sample, and its token."""

    def __init__(self, publisher, token, publisher_gid: bytes):
        self._publisher, self._token, self._gid = publisher, token, publisher_gid
        self._sequence = itertools.count(1)
        self._lock = threading.Lock()

    def put(self, data: bytes) -> None:
        with self._lock:  # sequence numbers in the order of the puts
            self._publisher.put(data, attachment=rmw_zenoh.attachment(next(self._sequence), time.time_ns(), self._gid))

    def undeclare(self) -> None:
        self._token.undeclare()
        self._publisher.undeclare()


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
