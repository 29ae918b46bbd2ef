"""The onboard node and the simulator as real processes over Zenoh on 127.0.0.1.

Every wait is bounded (a hang fails fast); the simulator runs at 20x real time.
"""

from __future__ import annotations

import base64
import csv
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest
import zenoh

from hybridauv.runtime.messages import MessageError, decode, encode, topic
from hybridauv.runtime.report import STATUS_INTERVAL
from hybridauv.runtime.transport import Link, free_tcp_port, open_session

RATE = 20.0
PERIOD = 0.5
TIMEOUT_PERIODS = 3
WAIT = 30.0  # s, the longest any step may take (start-up included)


def _ep(port):
    return f"tcp/127.0.0.1:{port}"


def _hybridauv(*args):
    return subprocess.Popen([sys.executable, "-m", "hybridauv.cli.main", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


class Observer:
    """A third Zenoh session recording what the nodes publish."""

    def __init__(self, node_id, *ports):
        self.link = Link(open_session(connect=[_ep(p) for p in ports]), node_id)
        self.lock = threading.Lock()
        self.seen: list[tuple[str, dict]] = []
        self.link.subscribe_all(self._on)

    def _on(self, kind, payload):
        try:
            msg = decode(kind, payload)
        except (MessageError, KeyError):
            return
        with self.lock:
            self.seen.append((kind, msg))

    def of(self, kind):
        with self.lock:
            return [m for k, m in self.seen if k == kind]

    def wait_for(self, what, predicate, timeout=WAIT):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            found = [m for m in self.of(what) if predicate(m)]
            if found:
                return found[0]
            time.sleep(0.01)
        raise AssertionError(f"no {what} message as expected within {timeout} s")

    def close(self):
        self.link.close()


def _stop(proc):
    if proc.poll() is None:
        proc.kill()
    proc.wait(WAIT)


def _foxglove_channels(port: int, timeout: float) -> list[str]:
    """Topics a Foxglove WebSocket server on 127.0.0.1:port advertises (a minimal client)."""
    end = time.monotonic() + timeout
    while True:
        try:
            sock = socket.create_connection(("127.0.0.1", port), timeout=timeout)
            break
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.05)
    with sock:
        key = base64.b64encode(os.urandom(16)).decode()
        sock.sendall(f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                     f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                     f"Sec-WebSocket-Protocol: foxglove.sdk.v1, foxglove.websocket.v1\r\n\r\n".encode())
        data = b""
        while b"\r\n\r\n" not in data:
            data += sock.recv(4096)
        head, data = data.split(b"\r\n\r\n", 1)
        assert b" 101 " in head.split(b"\r\n")[0]

        def need(n):
            nonlocal data
            while len(data) < n:
                data += sock.recv(65536)

        while True:  # text frames until "advertise"
            need(2)
            opcode, size, at = data[0] & 0x0F, data[1] & 0x7F, 2
            if size >= 126:
                width = 2 if size == 126 else 8
                need(2 + width)
                size, at = int.from_bytes(data[2:2 + width], "big"), 2 + width
            need(at + size)
            body, data = data[at:at + size], data[at + size:]
            if opcode == 1 and json.loads(body).get("op") == "advertise":
                return [c["topic"] for c in json.loads(body)["channels"]]


def test_sil_matches_the_in_process_run(tmp_path):
    out = tmp_path / "sil"
    port = free_tcp_port()
    run = subprocess.Popen([sys.executable, "-m", "hybridauv.cli.main", "sil", "fig7_depth_sine", "--controller",
                            "msc", "--duration", "15", "--rate", str(RATE / 2), "--out", str(out), "--foxglove",
                            "--foxglove-port", str(port), "--rosbag"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True)
    try:
        live = _foxglove_channels(port, timeout=WAIT)  # the live view, while the run goes on
        output, _ = run.communicate(timeout=120)
    finally:
        _stop(run)
    assert run.returncode == 0, output
    assert {f"hybridauv/sil/{k}" for k in ("measurement", "command", "status", "clock")} <= set(live)
    diffs = {r["dof"]: float(r["max_abs_diff"]) for r in csv.DictReader(open(out / "sil_vs_inprocess.csv"))}
    # one start for both runs (the trim): no start-up transient on either side
    assert diffs["z"] <= 0.05 and diffs["u"] <= 0.02 and diffs["x"] <= 0.1 and diffs["theta"] <= 0.01
    assert diffs["propeller_port"] <= 20.0 and {"bow_plane", "rudder"} <= set(diffs)  # actuator states too
    assert "largest differences from the in-process run: " in output and " rpm" in output
    timing = json.loads((out / "timing.json").read_text())
    # the machine running the tests is shared: at half the usual rate (50 ms of wall time a
    # period) and one late (or skipped) period is tolerated here
    # (the benchmark and the 120 s run of the issue report the count; docs/onboard.md), and
    # timing.json counts a skipped one as missing
    assert timing["deadline_misses"] <= 1 and timing["periods"] >= 29
    assert timing["periods"] + timing["periods_missing"] == 30
    assert timing["modes"]["control"] >= 28 and 0 < timing["latency_p50_ms"] <= timing["latency_p99_ms"]
    for name in ("sil.mcap", "msc_sil.csv", "msc_sil.parquet", "msc_inprocess.csv", "figure.png"):
        assert (out / name).stat().st_size > 0
    from mcap.reader import make_reader

    umask = os.umask(0o022)
    os.umask(umask)
    assert (out / "sil.mcap").stat().st_mode & 0o777 == 0o666 & ~umask  # as every other file
    with open(out / "sil.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        first = {}
        for schema, channel, message in reader.iter_messages():
            if channel.topic not in first:
                first[channel.topic] = (schema.name, json.loads(message.data), message)
    encodings = {s.encoding for s in summary.schemas.values()}
    counts = {c.topic: summary.statistics.channel_message_counts[i] for i, c in summary.channels.items()}
    assert encodings == {"jsonschema"} and counts["hybridauv/sil/measurement"] >= 150
    # log_time is simulated time: the timeline spans the run's 15 s, not its wall time
    assert summary.statistics.message_start_time == 0 and summary.statistics.message_end_time >= 14.9e9
    _, meas, msg = first["hybridauv/sil/measurement"]
    assert msg.log_time == round(meas["stamp"] * 1e9) and msg.publish_time > 1.7e18  # wall ns since 1970
    assert counts["hybridauv/sil/reference"] >= 28  # the reference in use, from the node's status
    assert first["hybridauv/sil/reference"][1]["z_d"] == 5.0
    assert first["hybridauv/sil/pose"][0] == "foxglove.PoseInFrame" and counts["hybridauv/sil/pose"] >= 150
    assert first["hybridauv/sil/tf"][0] == "foxglove.FrameTransform"
    assert first["hybridauv/sil/tf"][1]["translation"]["z"] == -5.0  # ENU: 5 m deep is z = -5
    info = metadata["hybridauv"]
    assert (info["scenario"], info["controller"], info["vehicle"], info["rate"]) == ("fig7_depth_sine", "msc",
                                                                                     "oid1", str(RATE / 2))
    from hybridauv.core.provenance import source_fingerprint

    assert info["source_fingerprint"] == source_fingerprint() and info["hybridauv_version"]
    assert "hybridauv/sil/measurement.eta[2]" in (out / "foxglove_layout.json").read_text()
    # --rosbag: the bag, every message decoded by rosbags with the types the bag carries
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([out / "rosbag"], default_typestore=get_typestore(Stores.EMPTY)) as bag:
        decoded = [bag.deserialize(raw, conn.msgtype) for conn, _, raw in bag.messages()]
        assert len(decoded) == bag.message_count and "/hybridauv/sil/odometry" in {c.topic for c in bag.connections}


def test_killed_simulator_gives_the_safe_command_and_a_restart_resumes():
    p_onboard, p_live = free_tcp_port(), free_tcp_port()
    onboard = _hybridauv("onboard", "--controller", "msc", "--scenario", "fig7_depth_sine", "--id", "k",
                         "--clock", "sim", "--listen", _ep(p_onboard), "--timeout-periods", str(TIMEOUT_PERIODS),
                         "--foxglove", "--foxglove-port", str(p_live))
    sim_args = ("vehicle-sim", "--scenario", "fig7_depth_sine", "--rate", str(RATE), "--id", "k",
                "--connect", _ep(p_onboard))
    obs = Observer("k", p_onboard)
    sim = _hybridauv(*sim_args)
    try:
        # Control for longer than the node's status-line interval in wall time (the simulator
        # runs at most RATE x real time), so a status line in control is printed before the kill.
        in_control = 3.0 + RATE * (STATUS_INTERVAL + 0.5)
        obs.wait_for("command", lambda m: m["mode"] == "control" and m["stamp"] >= in_control)
        # the node's own live view: what it sends and receives, and the pose
        live = _foxglove_channels(p_live, timeout=WAIT)
        assert {f"hybridauv/k/{k}" for k in ("measurement", "command", "status", "pose", "tf")} <= set(live)
        sim.send_signal(signal.SIGKILL)
        sim.wait(WAIT)
        safe = obs.wait_for("command", lambda m: m["mode"] == "safe")
        # the last period controlled from a measurement came after (or at) the last
        # measurement before the kill, so this bounds the delay from the kill itself
        last = max(m["stamp"] for m in obs.of("command") if m["mode"] == "control" and m["seq"] < safe["seq"])
        assert safe["stamp"] - last <= (TIMEOUT_PERIODS + 1) * PERIOD + 1e-9
        assert safe["safe_action"] == "surface"
        values = {a["name"]: a["value"] for a in safe["actuators"]}
        assert values["propeller_port"] == 0.0 and values["bow_plane"] > 0.0 > values["stern_plane"]
        status = obs.wait_for("status", lambda m: m["flags"]["measurement_timeout"])
        assert status["health"] == "safe" and onboard.poll() is None
        n_before = max(m["seq"] for m in obs.of("command"))
        sim = _hybridauv(*sim_args)  # the restarted simulator's time starts again at 0
        resumed = obs.wait_for("command", lambda m: m["mode"] == "control" and m["seq"] > n_before)
        modes = [m["mode"] for m in obs.of("command") if n_before <= m["seq"] <= resumed["seq"]]
        assert "resuming" in modes  # blended back, not a jump
        # SIGTERM: the safe command once, then exit
        onboard.send_signal(signal.SIGTERM)
        assert onboard.wait(WAIT) == 0
        said = onboard.stdout.read()
        # one line per mode change, with its reason, and the status lines in between
        assert "-> safe: no valid measurement for 3 periods (measurement timeout)" in said, said
        assert "mode control -> hold: no fresh measurement" in said
        assert "mode safe -> resuming: measurements again" in said and "mode resuming -> control" in said
        assert "mode control -> shutdown: stop requested" in said
        assert " mode control, health ok; depth " in said and " m (ref 5.00), speed " in said
        final = obs.wait_for("command", lambda m: m["mode"] == "shutdown")
        assert {a["name"]: a["value"] for a in final["actuators"]} == values
        assert len([m for m in obs.of("command") if m["mode"] == "shutdown"]) == 1
    finally:
        _stop(sim)
        _stop(onboard)
        obs.close()


@pytest.fixture(scope="module")
def wall_node():
    port = free_tcp_port()
    proc = _hybridauv("onboard", "--vehicle", "oid1", "--controller", "msc", "--id", "m", "--listen", _ep(port))
    obs = Observer("m", port)
    try:
        obs.wait_for("status", lambda m: True)
        yield proc, obs
    finally:
        _stop(proc)
        obs.close()


def test_a_flood_of_malformed_messages_is_counted_and_survived(wall_node):
    proc, obs = wall_node
    good = {"seq": 0, "stamp": 0.0, "eta": [0.0] * 6, "nu": [0.0] * 6}
    bad = [b"{oops", b"[]", json.dumps({**good, "eta": [0.0] * 5, "schema_version": 1}).encode(),
           json.dumps({**good, "schema_version": 1}).replace("0.0]", "NaN]", 1).encode(),
           json.dumps({**good, "schema_version": 1, "extra": 1}).encode()]
    for i in range(1000):
        obs.link.publish_raw("measurement", bad[i % len(bad)])
    status = obs.wait_for("status", lambda m: m["counters"]["malformed"] >= 1000)
    assert status["counters"]["malformed"] == 1000 and status["counters"]["measurements"] == 0
    assert status["malformed"]["bad_json"] == 400 and status["malformed"]["non_finite"] == 200
    n = len(obs.of("status"))
    obs.wait_for("status", lambda m: m["seq"] > status["seq"] + 1)  # still running, still publishing
    assert proc.poll() is None and len(obs.of("status")) > n
    encode("measurement", good)  # (the good message itself is valid)


def test_another_schema_version_is_refused_with_a_clear_status(wall_node):
    proc, obs = wall_node
    payload = json.dumps({"schema_version": 2, "seq": 0, "stamp": 0.0, "eta": [0.0] * 6, "nu": [0.0] * 6})
    obs.link.publish_raw("measurement", payload.encode())
    status = obs.wait_for("status", lambda m: m["flags"]["schema_mismatch"])
    assert status["malformed"]["schema_version"] == 1
    assert "schema_version 2" in status["last_error"] and "speaks 1" in status["last_error"]
    assert proc.poll() is None


def test_hostile_numbers_and_a_flood_cost_no_control_period(wall_node):
    """A 400-digit integer (exit 70 before), values far outside the envelope, a 10 MB
    payload and 10 000 good measurements at once: the node keeps its periods."""
    proc, obs = wall_node
    raw = '{"schema_version":1,"seq":0,"stamp":0,"eta":[0,0,%s,0,0,0],"nu":[0,0,0,0,0,0]}'
    before = obs.of("status")[-1]
    obs.link.publish_raw("measurement", (raw % ("9" * 400)).encode())
    obs.link.publish_raw("measurement", (raw % "1e300").encode())
    obs.link.publish_raw("measurement", (raw % "5e5").encode())  # deeper than the 300 m envelope
    # sent to block until it is out: Zenoh's default congestion control may drop 10 MB on a loaded machine
    blocking = obs.link.session.declare_publisher(topic(obs.link.node_id, "measurement"),
                                                  congestion_control=zenoh.CongestionControl.BLOCK)
    blocking.put(b"[" * 10_000_000)
    refused = obs.wait_for("status", lambda m: m["malformed"]["too_large"] >= 1)
    assert refused["malformed"]["out_of_range"] - before["malformed"]["out_of_range"] == 2
    assert refused["malformed"]["envelope"] - before["malformed"]["envelope"] == 1  # the latest is checked
    assert refused["flags"]["implausible"] or any(m["flags"]["implausible"] for m in obs.of("status"))
    flood_start = time.monotonic()
    for k in range(10_000):
        blocking.put(encode("measurement", {"seq": k, "stamp": 1e-4 * k, "eta": [0.0] * 6, "nu": [0.0] * 6}))
    flood_end = time.monotonic()
    blocking.undeclare()
    obs.wait_for("status", lambda m: m["counters"]["measurements"] + m["counters"]["stale"] >= 10_000)
    time.sleep(1.0)
    statuses = [m for m in obs.of("status") if m["seq"] > before["seq"]]
    stamps = [m["stamp"] for m in statuses]
    assert max(b - a for a, b in zip(stamps, stamps[1:])) <= PERIOD + 1e-9  # no period lost
    assert statuses[-1]["deadline"]["misses"] == before["deadline"]["misses"]
    assert proc.poll() is None and flood_end - flood_start < 30


def test_the_simulator_says_its_controller_shut_down_and_stops_by_itself():
    """The onboard node at the default log level (status lines), the simulator with --quiet
    (warnings only): the node's stop, the watchdog, then --stop-after ends the run (exit 1)."""
    p_onboard = free_tcp_port()
    onboard = _hybridauv("onboard", "--controller", "msc", "--scenario", "fig7_depth_sine", "--id", "q",
                         "--clock", "sim", "--listen", _ep(p_onboard))
    sim = _hybridauv("vehicle-sim", "--scenario", "fig7_depth_sine", "--controller", "msc", "--rate", str(RATE),
                     "--id", "q", "--connect", _ep(p_onboard), "--stop-after", "4", "--quiet")
    obs = Observer("q", p_onboard)
    try:
        # 1.5 wall seconds under control, so the node has said at least one status line
        # (STATUS_INTERVAL 1 s of wall time; 4 s simulated at 20x are only 0.2 s)
        obs.wait_for("command", lambda m: m["mode"] == "control" and m["stamp"] >= 4.0 + 1.5 * RATE)
        onboard.send_signal(signal.SIGTERM)
        assert onboard.wait(WAIT) == 0
        said_sim, _ = sim.communicate(timeout=WAIT)  # it stops by itself: 4 s simulated, 0.2 s at 20x
    finally:
        _stop(sim)
        _stop(onboard)
        obs.close()
    assert sim.returncode == 1, said_sim
    assert "commands in mode shutdown: the onboard node q shut down" in said_sim
    assert "safe action 'surface' applied (watchdog 2 s)" in said_sim
    assert "stopping (--stop-after 4 s)" in said_sim and "the run ended under the watchdog" in said_sim
    assert "INFO" not in said_sim and " depth " not in said_sim  # --quiet: no status lines
    said = onboard.stdout.read()
    assert said.count(" mode control, health ok; depth ") >= 1 and "INFO onboard q:" in said


_SIM_STATUS = re.compile(r"^(\d\d):(\d\d):(\d\d\.\d{3}) INFO vehicle-sim oid1: t = [\d.]+ s, depth \d+\.\d\d m, "
                         r"speed \d+\.\d\d m/s, heading -?\d+\.\d{3} rad; last command \(control\)", re.M)
_NODE_STATUS = re.compile(r"^(\d\d):(\d\d):(\d\d\.\d{3}) INFO onboard oid1: t = [\d.]+ s, mode control, health ok; "
                          r"depth \d+\.\d\d m \(ref \d+\.\d\d\), speed \d+\.\d\d m/s \(ref \d+\.\d\d\), "
                          r"heading -?\d+\.\d{3} rad \(ref -?\d+\.\d{3}\)", re.M)


def test_the_readme_bench_shows_the_vehicle_state_on_both_terminals():
    """The README's two-terminal bench as a user runs it (real time, wall clock on the node,
    every option at its default but the endpoint: a free port instead of 7447): both
    terminals print the vehicle's state (depth, speed, heading; the node with its
    references) about once a second, and each stops on Ctrl-C with exit 0."""
    port = free_tcp_port()
    sim = _hybridauv("vehicle-sim", "--scenario", "fig7_depth_sine", "--controller", "msc", "--connect", _ep(port))
    onboard = _hybridauv("onboard", "--controller", "msc", "--scenario", "fig7_depth_sine", "--listen", _ep(port))
    obs = Observer("oid1", port)  # --id defaults to the vehicle
    try:
        # after the start-up (imports, the kernels from the numba cache; on a loaded machine the
        # node may start in its safe mode and resume), 3.5 s of real time under control: each
        # terminal has said its state in control at least twice (a status line a wall second)
        first = obs.wait_for("command", lambda m: m["mode"] == "control", timeout=2 * WAIT)
        obs.wait_for("command", lambda m: m["mode"] == "control" and m["stamp"] >= first["stamp"] + 3.5)
        sim.send_signal(signal.SIGINT)
        said_sim, _ = sim.communicate(timeout=WAIT)
        onboard.send_signal(signal.SIGINT)
        said_node, _ = onboard.communicate(timeout=WAIT)
    finally:
        _stop(sim)
        _stop(onboard)
        obs.close()
    assert sim.returncode == 0 and onboard.returncode == 0, (said_sim, said_node)
    for said, pattern in ((said_sim, _SIM_STATUS), (said_node, _NODE_STATUS)):
        times = [int(h) * 3600 + int(m) * 60 + float(s) for h, m, s in pattern.findall(said)]
        assert len(times) >= 2, said  # the state, several times
        gaps = [b - a for a, b in zip(times, times[1:])]
        assert all(0.5 <= g <= 3.0 for g in gaps), (gaps, said)  # about once a second (a loaded machine: <= 3 s)
    assert "stopped at t = " in said_sim and "stopped after " in said_node and "Traceback" not in said_sim + said_node


#: The ROS 2 topics and types of node "w" on a ROS 2 wire (hybridauv/runtime/ros2.py).
_ROS_TOPICS = {"/hybridauv/w/odometry": "nav_msgs/msg/Odometry", "/hybridauv/w/pose": "geometry_msgs/msg/PoseStamped",
               "/hybridauv/w/twist": "geometry_msgs/msg/TwistStamped", "/tf": "tf2_msgs/msg/TFMessage",
               "/hybridauv/w/actuator_states": "hybridauv_msgs/msg/ActuatorState",
               "/hybridauv/w/command": "hybridauv_msgs/msg/ActuatorCommand",
               "/hybridauv/w/status": "hybridauv_msgs/msg/NodeStatus",
               "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
               "/hybridauv/w/clock": "hybridauv_msgs/msg/SimClock", "/clock": "rosgraph_msgs/msg/Clock"}
_DOMAIN = 7  # a domain id other than the default, so that the keys show it is used


def _wire_key(wire: str, topic_name: str, typename: str) -> str:
    """The Zenoh key of a ROS 2 topic, as each bridge documents it (not our code's function)."""
    if wire == "ros2":  # zenoh-bridge-ros2dds: the topic name without its leading slash
        return topic_name[1:]
    package, _, name = typename.split("/")  # rmw_zenoh_cpp: domain/topic/DDS type/RIHS01 hash
    from hybridauv.runtime.ros2 import typestore

    return f"{_DOMAIN}/{topic_name[1:]}/{package}::msg::dds_::{name}_/{typestore().hash_rihs01(typename)}"


@pytest.mark.parametrize("wire", ["ros2", "rmw-zenoh"])
def test_both_nodes_over_a_ros_2_wire_every_sample_decodes_with_rosbags(wire):
    """--wire ros2 / rmw-zenoh: the nodes talk CDR on the keys zenoh-bridge-ros2dds /
    rmw_zenoh_cpp use; a third session (this process) subscribes to each exact key and decodes
    every sample with rosbags' CDR deserializer, with the shipped .msg definitions and ROS 2
    Jazzy's standard types. On rmw-zenoh every sample carries rmw_zenoh's attachment
    (sequence numbers counting up by one per publisher, wall-clock source time) and the graph
    has a liveliness token for both nodes and every publisher."""
    from pathlib import Path

    import xxhash
    import zenoh
    import zenoh.ext
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    import hybridauv.runtime

    store = get_typestore(Stores.ROS2_JAZZY)
    msg_dir = Path(hybridauv.runtime.__file__).parent / "msg"
    for path in sorted(msg_dir.glob("*.msg")):
        store.register(get_types_from_msg(path.read_text(), f"hybridauv_msgs/msg/{path.stem}"))
    types = {_wire_key(wire, t, typ): typ for t, typ in _ROS_TOPICS.items()}
    lock, decoded, attachments, failed = threading.Lock(), {}, {}, []

    def on_sample(sample):
        key = str(sample.key_expr)
        try:
            msg = store.deserialize_cdr(sample.payload.to_bytes(), types[key])
            extra = sample.attachment
            if wire == "rmw-zenoh":  # what zenoh-cpp's Deserializer reads for (int64, int64, array<uint8, 16>)
                extra = zenoh.ext.z_deserialize(tuple[zenoh.ext.Int64, zenoh.ext.Int64, list[zenoh.ext.UInt8]], extra)
        except Exception as err:  # noqa: BLE001 - any failure is the finding
            with lock:
                failed.append((key, repr(err)))
            return
        with lock:
            decoded.setdefault(key, []).append(msg)
            attachments.setdefault(key, []).append((extra, time.time_ns()))

    p_onboard, p_obs = free_tcp_port(), free_tcp_port()
    onboard = _hybridauv("onboard", "--controller", "msc", "--scenario", "fig7_depth_sine", "--id", "w",
                         "--clock", "sim", "--listen", _ep(p_onboard), "--wire", wire, "--ros-domain-id", str(_DOMAIN))
    session = open_session(listen=[_ep(p_obs)], connect=[_ep(p_onboard)])  # the simulator connects here too
    subscribers = [session.declare_subscriber(k, on_sample) for k in types]
    tokens = []  # the graph as a ROS node sees it: every liveliness token declared, with those already there
    subscribers.append(session.liveliness().declare_subscriber(
        f"@ros2_lv/{_DOMAIN}/**", lambda sample: tokens.append(str(sample.key_expr)) if sample.kind == zenoh.SampleKind.PUT else None,
        history=True))
    status_key = _wire_key(wire, "/hybridauv/w/status", _ROS_TOPICS["/hybridauv/w/status"])
    sim = None
    try:
        end = time.monotonic() + 2 * WAIT
        while status_key not in decoded:  # the node is up and this session connected
            assert time.monotonic() < end and not failed, failed[:3]
            time.sleep(0.05)
        sim = _hybridauv("vehicle-sim", "--scenario", "fig7_depth_sine", "--controller", "msc", "--rate", str(RATE),
                         "--id", "w", "--connect", _ep(p_onboard), "--connect", _ep(p_obs), "--wire", wire,
                         "--ros-domain-id", str(_DOMAIN), "--duration", "6")
        odometry_key = _wire_key(wire, "/hybridauv/w/odometry", _ROS_TOPICS["/hybridauv/w/odometry"])
        said_sim, _ = sim.communicate(timeout=2 * WAIT + 30)  # 6 s simulated: the run is over
        # the last samples may still be on their way or being decoded on a loaded machine:
        # wait until the simulator's odometry count has been still for a second
        n, still_since, end = -1, time.monotonic(), time.monotonic() + WAIT
        while time.monotonic() - still_since < 1.0 and time.monotonic() < end:
            with lock:
                now_n = len(decoded.get(odometry_key, []))
            if now_n != n:
                n, still_since = now_n, time.monotonic()
            time.sleep(0.05)
    finally:
        if sim is not None:
            _stop(sim)
        _stop(onboard)
        for s in subscribers:
            s.undeclare()
        session.close()
    assert sim.returncode == 0, said_sim
    assert not failed, failed[:3]
    assert set(decoded) == set(types), set(types) - set(decoded)
    key = {t: _wire_key(wire, t, typ) for t, typ in _ROS_TOPICS.items()}
    commands = decoded[key["/hybridauv/w/command"]]
    assert sum(c.mode == "control" for c in commands) >= 10  # the loop closed over CDR
    assert {a.name: a.value for a in commands[0].actuators}["propeller_port"] > 700.0
    odometry = decoded[key["/hybridauv/w/odometry"]]
    assert len(odometry) >= 55 and odometry[0].pose.pose.position.z == -5.0  # ENU: 5 m deep is z = -5
    assert odometry[0].header.frame_id == "map" and odometry[0].child_frame_id == "base_link"
    assert any(s.health == "ok" and s.state == "control" for s in decoded[key["/hybridauv/w/status"]])
    assert f"wire {wire}" in said_sim and "0 refused" in said_sim
    if wire == "ros2":
        assert all(extra is None for samples in attachments.values() for extra, _ in samples)
        return
    assert f"(ROS domain {_DOMAIN})" in said_sim
    gids = set()
    for k, samples in attachments.items():  # one publisher per key (the simulator's or the node's)
        seqs = [seq for (seq, _, _), _ in samples]
        assert seqs[0] >= 1 and all(b > a for a, b in zip(seqs, seqs[1:])), (k, seqs[:10])
        assert all(abs(received - stamp) < 10e9 for (_, stamp, _), received in samples)  # wall time, ns
        gids |= {bytes(g) for (_, _, g), _ in samples}
    assert len(gids) == len(types)  # a GID per publisher
    parts = [t.split("/") for t in tokens]
    assert {(p[5], p[7], p[8]) for p in parts if len(p) == 9} == {("NN", "%hybridauv%w", "onboard"),
                                                                  ("NN", "%hybridauv%w", "vehicle_sim")}
    published = {(p[9].replace("%", "/"), p[10], p[11]): "/".join(p) for p in parts if len(p) == 13 and p[5] == "MP"}
    for t, typ in _ROS_TOPICS.items():  # every data key is a publisher of the graph, its GID its token's XXH3-128
        package, _, name = typ.split("/")
        token = published.get((t, f"{package}::msg::dds_::{name}_", key[t].rsplit("/", 1)[1]))
        assert token is not None, (t, published)
        assert {bytes(g) for (_, _, g), _ in attachments[key[t]]} == {
            xxhash.xxh3_128_intdigest(token.encode()).to_bytes(16, "little")}, t
    assert all(p[0] == "@ros2_lv" and p[1] == str(_DOMAIN) and all(p) for p in parts)
