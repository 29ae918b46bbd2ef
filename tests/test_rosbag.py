"""A recording as a ROS 2 bag: read back with rosbags (types from the bag itself) and with
mcap-ros2-support's decoder; frames REP-103/105, stamps and values as recorded."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from hybridauv.runtime.clock import DeadlineStats
from hybridauv.runtime.messages import encode
from hybridauv.runtime.onboard import OnboardNode
from hybridauv.scenarios.runner import node_start
from hybridauv.scenarios.schema import load_scenario
from hybridauv.sil.recorder import Recorder
from hybridauv.sil.rosbag import export_rosbag
from hybridauv.simulation.vehicle_node import VehicleSimulator
from hybridauv.vehicle.forms import load_vehicle

SECONDS = 5.0


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A real recording: both nodes' logic stepped in process, every message through the recorder."""
    out = tmp_path_factory.mktemp("rec")
    sc = load_scenario("fig7_depth_sine")
    vehicle = load_vehicle(sc.scenario.vehicle)
    _, stack, start = node_start(sc, vehicle, "msc")
    sim = VehicleSimulator(vehicle, 0.02, sc.initial.eta, sc.initial.nu, actuators0=start[1])
    node = OnboardNode("r", vehicle, stack, reference=lambda t: sc.reference_table(np.array([t]))[0], start=start)
    rec = Recorder(out / "r.mcap", "r", metadata={"scenario": sc.name})
    for _ in range(int(SECONDS / 0.5)):
        meas = sim.measurement_message()
        rec.receive("measurement", encode("measurement", meas))
        rec.receive("clock", encode("clock", {"seq": 0, "stamp": sim.t, "rate": 1.0, "epoch": "e"}))
        node.receive("measurement", encode("measurement", meas), sim.t)
        command = encode("command", node.tick(sim.t))
        rec.receive("command", command)
        rec.receive("status", encode("status", node.status_message(sim.t, DeadlineStats(deadline=0.5).summary())))
        sim.receive_command(command)
        for _ in range(25):
            sim.step()
    return rec.close()


def test_the_bag_reads_back_with_rosbags_and_mcap_ros2(recording, tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag, n = export_rosbag(recording, tmp_path / "bag")
    expected = int(SECONDS / 0.5)
    topics = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.EMPTY)) as reader:  # types from the bag only
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            topics.setdefault(conn.topic, []).append((t, conn.msgtype, msg))
    assert sum(len(v) for v in topics.values()) == n
    types = {k: v[0][1] for k, v in topics.items()}
    assert types == {"/hybridauv/r/odometry": "nav_msgs/msg/Odometry", "/hybridauv/r/pose": "geometry_msgs/msg/PoseStamped",
                     "/hybridauv/r/twist": "geometry_msgs/msg/TwistStamped", "/tf": "tf2_msgs/msg/TFMessage",
                     "/hybridauv/r/actuator_states": "hybridauv_msgs/msg/ActuatorState",
                     "/hybridauv/r/command": "hybridauv_msgs/msg/ActuatorCommand",
                     "/hybridauv/r/status": "hybridauv_msgs/msg/NodeStatus",
                     "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray", "/clock": "rosgraph_msgs/msg/Clock",
                     "/hybridauv/r/clock": "hybridauv_msgs/msg/SimClock",
                     "/hybridauv/r/reference": "hybridauv_msgs/msg/Reference"}
    assert all(len(v) == expected for v in topics.values())
    t, _, odom = topics["/hybridauv/r/odometry"][0]
    assert t == 0 and odom.header.frame_id == "map" and odom.child_frame_id == "base_link"
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    # fig7 starts 5 m deep heading north at 2 m/s: ENU z = -5, yaw +90 deg, FLU x velocity 2
    assert (p.x, p.y, p.z) == (0.0, 0.0, -5.0) and math.isclose(odom.twist.twist.linear.x, 2.0)
    assert np.allclose([q.x, q.y, q.z, q.w], [0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)])
    t, _, late = topics["/hybridauv/r/odometry"][-1]
    assert t == 4_500_000_000 and late.header.stamp.sec == 4 and late.header.stamp.nanosec == 500_000_000
    assert late.pose.pose.position.y > 8.0  # went ~9 m north in 4.5 s
    _, _, cmd = topics["/hybridauv/r/command"][0]
    assert cmd.mode == "control" and cmd.actuators[0].name == "propeller_port" and cmd.actuators[0].unit == "rpm"
    assert cmd.actuators[0].value > 700.0
    _, _, diag = topics["/diagnostics"][0]
    assert diag.status[0].level == 0 and diag.status[0].name == "hybridauv/r"
    _, _, ref = topics["/hybridauv/r/reference"][0]
    assert (ref.surge_speed, ref.depth) == (2.0, 5.0)

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (file,) = bag.glob("*.mcap")
    with open(file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        decoded = list(reader.iter_decoded_messages())
    assert len(decoded) == n
    status = next(d for _, c, _, d in decoded if c.topic == "/hybridauv/r/status")
    assert status.state == "control" and status.health == "ok" and len(status.errors) == 6


def test_export_refuses_what_is_not_a_recording(tmp_path):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not an mcap file")
    proc = subprocess.run([sys.executable, "-m", "hybridauv.cli.main", "export-rosbag", str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "x.mcap" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / "rosbag").exists()


def test_every_status_flag_has_a_node_status_field():
    from hybridauv.runtime.messages import SCHEMAS
    from hybridauv.runtime.ros2 import MSG_PACKAGE, typestore

    fields = typestore().types[f"{MSG_PACKAGE}/msg/NodeStatus"].__dataclass_fields__
    assert {f"flag_{k}" for k in SCHEMAS["status"]["properties"]["flags"]["properties"]} <= set(fields)


def test_messages_come_back_from_ros_2_as_they_went(recording):
    """from_ros(convert(m)) is m (seq aside, which ROS messages do not carry): the --wire ros2
    boundary loses nothing the nodes use."""
    from mcap.reader import make_reader

    from hybridauv.runtime.messages import KINDS, decode
    from hybridauv.runtime.ros2 import WIRE_INPUTS, RosMessages, from_ros, ros_topic

    ros = RosMessages("r")
    seen = set()
    with open(recording, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            kind = channel.topic.rsplit("/", 1)[1]
            if kind not in KINDS:
                continue
            original = decode(kind, message.data)
            out = {topic: (typ, ros.deserialize(typ, ros.serialize(typ, m))) for topic, typ, m in ros.convert(kind, original)}
            name, typ = WIRE_INPUTS[kind]
            feedback = out.get(ros_topic("r", "actuator_states"), (None, None))[1]
            back = decode(kind, encode(kind, from_ros(kind, out[ros_topic("r", name)][1], feedback)))
            for key in original:  # commanded_by (vehicle-sim's) is not on the ROS 2 wire (docs/onboard.md)
                if key not in ("seq", "schema_version", "commanded_by"):
                    assert np.allclose(back[key], original[key], atol=1e-9) if key in ("eta", "nu") else \
                        back[key] == original[key], (kind, key)
            seen.add(kind)
    assert seen == set(KINDS)
