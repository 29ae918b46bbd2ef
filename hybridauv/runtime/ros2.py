"""Our messages as ROS 2 messages: standard types where ROS has one, ``hybridauv_msgs`` for the rest.

| ours | ROS 2 topic | type |
|---|---|---|
| measurement | ``/hybridauv/<id>/odometry`` | ``nav_msgs/msg/Odometry`` (``map`` -> ``base_link``) |
| measurement | ``/hybridauv/<id>/pose`` | ``geometry_msgs/msg/PoseStamped`` (``map``) |
| measurement | ``/hybridauv/<id>/twist`` | ``geometry_msgs/msg/TwistStamped`` (``base_link``) |
| measurement | ``/tf`` | ``tf2_msgs/msg/TFMessage`` (``map`` -> ``base_link``) |
| measurement (actuator_feedback) | ``/hybridauv/<id>/actuator_states`` | ``hybridauv_msgs/msg/ActuatorState`` |
| reference | ``/hybridauv/<id>/reference`` | ``hybridauv_msgs/msg/Reference`` |
| command | ``/hybridauv/<id>/command`` | ``hybridauv_msgs/msg/ActuatorCommand`` |
| status | ``/hybridauv/<id>/status`` | ``hybridauv_msgs/msg/NodeStatus`` |
| status | ``/diagnostics`` | ``diagnostic_msgs/msg/DiagnosticArray`` |
| clock | ``/clock`` | ``rosgraph_msgs/msg/Clock`` |
| clock | ``/hybridauv/<id>/clock`` | ``hybridauv_msgs/msg/SimClock`` (with the rate and epoch) |

Poses and velocities are converted to REP-103/105 (ENU ``map``, FLU ``base_link``,
quaternions) by :func:`hybridauv.runtime.ros_frames.ned_frd_to_enu_flu`, the only
conversion; ``header.stamp`` is the message's ``stamp``. The ``hybridauv_msgs`` definitions
are the ``.msg`` files in ``hybridauv/runtime/msg/`` (shipped with the package). Messages
are built and CDR-serialised with the ``rosbags`` type system (ROS 2 Jazzy definitions).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from .ros_frames import BODY_FRAME, WORLD_FRAME, ned_frd_to_enu_flu

__all__ = ["MSG_PACKAGE", "MSG_DIR", "DIAGNOSTIC_LEVEL", "typestore", "ros_topic", "RosMessages",
           "stamp_seq", "WIRE_INPUTS", "from_ros"]

#: The package of our message definitions and where their ``.msg`` files are.
MSG_PACKAGE = "hybridauv_msgs"
MSG_DIR = Path(__file__).resolve().parent / "msg"
#: DiagnosticStatus level of a node's health.
DIAGNOSTIC_LEVEL = {"ok": 0, "degraded": 1, "safe": 2}


@lru_cache(maxsize=1)
def typestore():
    """The rosbags type store: ROS 2 Jazzy's standard types and ``hybridauv_msgs``."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(MSG_DIR.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{MSG_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


def ros_topic(node_id: str, name: str) -> str:
    """The ROS 2 topic of ``name`` for the node ``node_id``: ``/hybridauv/<node_id>/<name>``."""
    return f"/hybridauv/{node_id}/{name}"


class RosMessages:
    """Builds the ROS 2 messages of our messages (module doc) for vehicle ``node_id``."""

    def __init__(self, node_id: str):
        self.node_id = node_id
        self.store = typestore()
        self._t = self.store.types

    def _msg(self, typename: str, /, **fields):
        return self._t[typename](**fields)

    def _header(self, stamp: float, frame: str = ""):
        ns = max(0, int(round(stamp * 1e9)))
        return self._msg("std_msgs/msg/Header", stamp=self._msg("builtin_interfaces/msg/Time", sec=ns // 10**9,
                                                                 nanosec=ns % 10**9), frame_id=frame)

    def _vector(self, v):
        return self._msg("geometry_msgs/msg/Vector3", x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def _values(self, items):
        return [self._msg(f"{MSG_PACKAGE}/msg/ActuatorValue", name=a["name"], value=float(a["value"]), unit=a["unit"])
                for a in items]

    def convert(self, kind: str, msg: dict) -> list[tuple[str, str, object]]:
        """(ROS topic, type name, message) for one of our decoded messages."""
        return getattr(self, f"_{kind}")(msg)

    def _measurement(self, m):
        position, q, linear, angular = ned_frd_to_enu_flu(m["eta"], m["nu"])
        point = self._msg("geometry_msgs/msg/Point", x=float(position[0]), y=float(position[1]), z=float(position[2]))
        orientation = self._msg("geometry_msgs/msg/Quaternion", x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                w=float(q[3]))
        pose = self._msg("geometry_msgs/msg/Pose", position=point, orientation=orientation)
        twist = self._msg("geometry_msgs/msg/Twist", linear=self._vector(linear), angular=self._vector(angular))
        zeros = np.zeros(36)  # covariance unknown (REP: a zero matrix)
        odometry = self._msg("nav_msgs/msg/Odometry", header=self._header(m["stamp"], WORLD_FRAME),
                             child_frame_id=BODY_FRAME,
                             pose=self._msg("geometry_msgs/msg/PoseWithCovariance", pose=pose, covariance=zeros),
                             twist=self._msg("geometry_msgs/msg/TwistWithCovariance", twist=twist, covariance=zeros))
        transform = self._msg("geometry_msgs/msg/TransformStamped", header=self._header(m["stamp"], WORLD_FRAME),
                              child_frame_id=BODY_FRAME,
                              transform=self._msg("geometry_msgs/msg/Transform", translation=self._vector(position),
                                                  rotation=orientation))
        out = [(ros_topic(self.node_id, "odometry"), "nav_msgs/msg/Odometry", odometry),
               (ros_topic(self.node_id, "pose"), "geometry_msgs/msg/PoseStamped",
                self._msg("geometry_msgs/msg/PoseStamped", header=self._header(m["stamp"], WORLD_FRAME), pose=pose)),
               (ros_topic(self.node_id, "twist"), "geometry_msgs/msg/TwistStamped",
                self._msg("geometry_msgs/msg/TwistStamped", header=self._header(m["stamp"], BODY_FRAME), twist=twist)),
               ("/tf", "tf2_msgs/msg/TFMessage", self._msg("tf2_msgs/msg/TFMessage", transforms=[transform]))]
        if m.get("actuator_feedback"):  # before the odometry: a reader joins it to the odometry of its stamp
            out.insert(0, (ros_topic(self.node_id, "actuator_states"), f"{MSG_PACKAGE}/msg/ActuatorState",
                        self._msg(f"{MSG_PACKAGE}/msg/ActuatorState", header=self._header(m["stamp"]),
                                  actuators=self._values(m["actuator_feedback"]))))
        return out

    def _reference(self, m):
        return [(ros_topic(self.node_id, "reference"), f"{MSG_PACKAGE}/msg/Reference",
                 self._msg(f"{MSG_PACKAGE}/msg/Reference", header=self._header(m["stamp"]), surge_speed=float(m["u_d"]),
                           heading=float(m["psi_d"]), depth=float(m["z_d"])))]

    def _command(self, m):
        return [(ros_topic(self.node_id, "command"), f"{MSG_PACKAGE}/msg/ActuatorCommand",
                 self._msg(f"{MSG_PACKAGE}/msg/ActuatorCommand", header=self._header(m["stamp"]), node=m["node"],
                           instance=str(m.get("instance", "")), mode=m["mode"], safe_action=m["safe_action"], measurement_seq=int(m["measurement_seq"]),
                           actuators=self._values(m["actuators"])))]

    def _status(self, m):
        c, d, flags = m["counters"], m["deadline"], m["flags"]
        status = self._msg(
            f"{MSG_PACKAGE}/msg/NodeStatus", header=self._header(m["stamp"]), node=m["node"], state=m["state"],
            health=m["health"], **self._flags(flags),
            reference=np.array(m["reference"], dtype=np.float64), eps=float(m["eps"]), theta_d=float(m["theta_d"]),
            errors=np.array(m["errors"], dtype=np.float64), demand=np.array(m["demand"], dtype=np.float64),
            residual=np.array(m["residual"], dtype=np.float64), measurements=c["measurements"],
            references=c["references"], stale=c["stale"], malformed=c["malformed"],
            malformed_reasons=list(m["malformed"]), malformed_counts=np.array(list(m["malformed"].values()),
                                                                              dtype=np.uint64),
            last_error=m["last_error"], deadline_ticks=d["ticks"], deadline_misses=d["misses"],
            lateness_p50_ms=float(d["lateness_p50_ms"]), lateness_max_ms=float(d["lateness_max_ms"]),
            jitter_ms=float(d["jitter_ms"]), compute_p99_ms=float(d["compute_p99_ms"]))
        values = [self._msg("diagnostic_msgs/msg/KeyValue", key=k, value=str(v).lower())
                  for k, v in flags.items()]
        values += [self._msg("diagnostic_msgs/msg/KeyValue", key=k, value=str(v)) for k, v in c.items()]
        diagnostic = self._msg("diagnostic_msgs/msg/DiagnosticStatus", level=DIAGNOSTIC_LEVEL[m["health"]],
                               name=f"hybridauv/{m['node']}", message=f"{m['state']}: {m['health']}"
                               + (f" ({m['last_error']})" if m["last_error"] else ""),
                               hardware_id=m["node"], values=values)
        return [(ros_topic(self.node_id, "status"), f"{MSG_PACKAGE}/msg/NodeStatus", status),
                ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray",
                 self._msg("diagnostic_msgs/msg/DiagnosticArray", header=self._header(m["stamp"]), status=[diagnostic]))]

    def _flags(self, flags: dict) -> dict:
        """The ``flag_*`` fields of NodeStatus from a status's flags (False where a flag is not sent)."""
        fields = self._t[f"{MSG_PACKAGE}/msg/NodeStatus"].__dataclass_fields__
        return {f: bool(flags.get(f[len("flag_"):], False)) for f in fields if f.startswith("flag_")}

    def _clock(self, m):
        stamp = self._header(m["stamp"]).stamp
        return [(ros_topic(self.node_id, "clock"), f"{MSG_PACKAGE}/msg/SimClock",
                 self._msg(f"{MSG_PACKAGE}/msg/SimClock", clock=stamp, rate=float(m["rate"]), epoch=m["epoch"])),
                ("/clock", "rosgraph_msgs/msg/Clock", self._msg("rosgraph_msgs/msg/Clock", clock=stamp))]

    def serialize(self, typename: str, message) -> bytes:
        """CDR (little endian), as ROS 2 puts it on the wire and in a bag."""
        return bytes(self.store.serialize_cdr(message, typename))

    def deserialize(self, typename: str, data: bytes):
        return self.store.deserialize_cdr(data, typename)


def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_seq(stamp: float) -> int:
    """The ``seq`` a message read from ROS 2 gets (ROS messages have none): its stamp in us,
    unique and increasing for one sender (a measurement's seq is what a command cites)."""
    return int(round(stamp * 1e6))


#: Per kind of ours: the ROS 2 topic name (under /hybridauv/<id>/) and type a node reads it from.
WIRE_INPUTS = {"measurement": ("odometry", "nav_msgs/msg/Odometry"),
               "reference": ("reference", f"{MSG_PACKAGE}/msg/Reference"),
               "command": ("command", f"{MSG_PACKAGE}/msg/ActuatorCommand"),
               "status": ("status", f"{MSG_PACKAGE}/msg/NodeStatus"),
               "clock": ("clock", f"{MSG_PACKAGE}/msg/SimClock")}


def from_ros(kind: str, msg, feedback=None) -> dict:
    """One of our messages (a dict, without schema_version) from its ROS 2 message (the
    inverse of :meth:`RosMessages.convert`; ``feedback``: an ActuatorState of the same stamp
    for a measurement's actuator_feedback)."""
    from .ros_frames import enu_flu_to_ned_frd

    stamp = _seconds(msg.clock if kind == "clock" else msg.header.stamp)
    out = {"seq": stamp_seq(stamp), "stamp": stamp}
    if kind == "measurement":
        p, q, v, w = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear, msg.twist.twist.angular
        eta, nu = enu_flu_to_ned_frd([p.x, p.y, p.z], [q.x, q.y, q.z, q.w], [v.x, v.y, v.z], [w.x, w.y, w.z])
        out.update(eta=[float(x) for x in eta], nu=[float(x) for x in nu])
        if feedback is not None:
            out["actuator_feedback"] = [{"name": a.name, "value": a.value, "unit": a.unit} for a in feedback.actuators]
    elif kind == "reference":
        out.update(u_d=msg.surge_speed, psi_d=msg.heading, z_d=msg.depth)
    elif kind == "command":
        out.update(node=msg.node, instance=msg.instance, mode=msg.mode, safe_action=msg.safe_action,
                   measurement_seq=int(msg.measurement_seq),
                   actuators=[{"name": a.name, "value": a.value, "unit": a.unit} for a in msg.actuators])
    elif kind == "clock":
        out.update(rate=msg.rate, epoch=msg.epoch)
    else:
        flags = {f[len("flag_"):]: bool(getattr(msg, f)) for f in msg.__dataclass_fields__ if f.startswith("flag_")}
        out.update(node=msg.node, state=msg.state, health=msg.health, flags=flags,
                   reference=[float(x) for x in msg.reference], eps=msg.eps, theta_d=msg.theta_d,
                   errors=[float(x) for x in msg.errors], demand=[float(x) for x in msg.demand],
                   residual=[float(x) for x in msg.residual],
                   counters={"measurements": int(msg.measurements), "references": int(msg.references),
                             "stale": int(msg.stale), "malformed": int(msg.malformed)},
                   malformed={r: int(n) for r, n in zip(msg.malformed_reasons, msg.malformed_counts)},
                   last_error=msg.last_error,
                   deadline={"ticks": int(msg.deadline_ticks), "misses": int(msg.deadline_misses),
                             "lateness_p50_ms": msg.lateness_p50_ms, "lateness_max_ms": msg.lateness_max_ms,
                             "jitter_ms": msg.jitter_ms, "compute_p99_ms": msg.compute_p99_ms})
    return out
