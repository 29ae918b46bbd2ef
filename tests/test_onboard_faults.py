"""Faults of the processes themselves, on real processes over Zenoh on 127.0.0.1: a second
node with the same id, a node killed or hung up, the simulator's watchdog, an endpoint
nobody listens on. Every wait is bounded."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time

from hybridauv.runtime.transport import free_tcp_port, open_session, report_unreachable

from test_onboard_processes import WAIT, Observer, _ep, _stop

RATE = 10.0


def _start(*args):
    return subprocess.Popen([sys.executable, "-m", "hybridauv.cli.main", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def _onboard(port):
    return _start("onboard", "--controller", "msc", "--scenario", "fig7_depth_sine", "--id", "d", "--clock", "sim",
                  "--listen", _ep(port))


def test_second_node_is_refused_then_takes_over_and_the_watchdog_ends_the_run_in_error():
    p_a, p_b = free_tcp_port(), free_tcp_port()
    node_a = _onboard(p_a)
    sim = _start("vehicle-sim", "--scenario", "fig7_depth_sine", "--rate", str(RATE), "--id", "d",
                 "--connect", _ep(p_a), "--connect", _ep(p_b))
    node_b = None
    obs = Observer("d", p_a, p_b)
    try:
        first = obs.wait_for("command", lambda m: m["mode"] == "control")
        node_b = _onboard(p_b)
        second = obs.wait_for("command", lambda m: m["instance"] != first["instance"])
        # B hears no command of A (they are not connected): the vehicle's commanded_by tells it
        obs.wait_for("status", lambda m: m["flags"]["duplicate_node"])
        node_a.send_signal(signal.SIGKILL)  # B takes over once A is silent
        node_a.wait(WAIT)
        time.sleep(1.5)  # 0.5 s of silence, then B's commands are followed
        node_b.send_signal(signal.SIGHUP)  # a closed terminal: handled as SIGTERM
        assert node_b.wait(WAIT) == 0
        obs.wait_for("command", lambda m: m["mode"] == "shutdown" and m["instance"] == second["instance"])
        time.sleep(2.0 / RATE + 1.0)  # the simulator's clock passes its 2 s watchdog (it publishes to nobody here)
        sim.send_signal(signal.SIGTERM)
        output, _ = sim.communicate(timeout=WAIT)
    finally:
        for proc in (sim, node_a, node_b):
            if proc is not None:
                _stop(proc)
        obs.close()
    said_b = node_b.stdout.read()
    assert sim.returncode == 1, output
    assert "a second onboard node with this id" in output and "its commands are refused" in output
    assert f"the vehicle follows another onboard node with this id (instance {first['instance']}" in said_b
    assert f"instance {second['instance']} takes over" in output
    assert "safe action 'surface' applied (watchdog 2 s)" in output
    assert "the run ended under the watchdog" in output and "Traceback" not in output


def test_an_unreachable_endpoint_is_logged_while_zenoh_retries():
    port = free_tcp_port()
    session = open_session(connect=[_ep(port)])
    lines, stop = [], threading.Event()
    worker = threading.Thread(target=report_unreachable, args=(session, [_ep(port)], lines.append, stop, 0.2, 0.4))
    worker.start()
    try:
        end = time.monotonic() + WAIT
        while len(lines) < 2 and time.monotonic() < end:
            time.sleep(0.05)
        listener = open_session(listen=[_ep(port)])
        time.sleep(2.0)  # Zenoh's retry connects; the reports stop
        n = len(lines)
        time.sleep(1.0)
        assert len(lines) == n
        listener.close()
    finally:
        stop.set()
        worker.join(5)
        session.close()
    assert lines[0].startswith(f"no peer reachable on ['{_ep(port)}'] after 0 s") or "after" in lines[0]
    assert all("still retrying" in line for line in lines)


def test_the_simulator_refuses_and_counts_hostile_commands_and_keeps_running():
    """vehicle-sim as a process (it logged a traceback on a 400-digit number and did not count
    it): every hostile command is refused, counted by reason in its stop line, and the
    vehicle keeps being simulated (measurements go on) and its status lines do not present a
    refused command as the one applied; Ctrl-C ends the run, under the watchdog (exit 1)."""
    import json

    import zenoh

    from hybridauv.runtime.messages import topic
    from hybridauv.runtime.transport import Link

    port = free_tcp_port()
    session = open_session(listen=[_ep(port)])
    link = Link(session, "h")
    measurements = []
    link.subscribe("measurement", measurements.append)
    sim = _start("vehicle-sim", "--vehicle", "oid1", "--rate", str(RATE), "--id", "h", "--connect", _ep(port),
                 "--wait-for-controller", "0", "--stop-after", "0")  # runs until the SIGINT, however loaded
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(iter(sim.stdout.readline, "")), daemon=True)
    reader.start()
    try:
        end = time.monotonic() + 2 * WAIT
        while not measurements and time.monotonic() < end:
            time.sleep(0.05)
        assert measurements, "no measurement from vehicle-sim"
        names = ["propeller_port", "propeller_starboard", "bow_thruster", "stern_thruster", "bow_plane",
                 "stern_plane", "rudder"]
        units = ["rpm", "rpm", "N", "N", "rad", "rad", "rad"]
        good = {"schema_version": 1, "seq": 0, "stamp": 0.0, "node": "h", "mode": "control", "safe_action": "",
                "measurement_seq": -1, "instance": "x",
                "actuators": [{"name": n, "value": 0.0, "unit": u} for n, u in zip(names, units)]}
        text = json.dumps(good)
        for payload in (text.replace('"seq": 0', '"seq": ' + "9" * 400),  # a 400-digit number
                        text.replace('"value": 0.0, "unit": "rpm"', '"value": 1e6, "unit": "rpm"', 1),  # 1e6 rpm
                        text[:-5]):  # not JSON
            link.publish_raw("command", payload.encode())
        # 10 MB: Zenoh's default congestion control may drop a message that size on a loaded
        # machine (then nothing arrives to refuse); this one is sent to block until it is out
        session.put(topic("h", "command"), b"x" * 10_000_000, congestion_control=zenoh.CongestionControl.BLOCK)
        # each refusal is logged as it happens (the 10 MB one can take seconds to arrive on a
        # loaded machine): wait for all four before the stop
        end = time.monotonic() + WAIT
        while sum("so far)" in line for line in lines) < 4 and time.monotonic() < end:
            time.sleep(0.05)
        n_seen = len(measurements)
        time.sleep(0.5)
        assert len(measurements) > n_seen and sim.poll() is None  # still simulating
        sim.send_signal(signal.SIGINT)
        sim.wait(timeout=WAIT)
        reader.join(timeout=WAIT)
        output = "".join(lines)
    finally:
        _stop(sim)
        link.close()
    assert sim.returncode == 1, output  # ended under the watchdog: no command was ever accepted
    assert "0 commands, 4 refused" in output, output
    assert "commands in mode" not in output and "last command" not in output  # a refused one is not reported
    for reason in ("out_of_range", "envelope", "bad_json", "too_large"):
        assert f"'{reason}': 1" in output, (reason, output)
        assert f"({reason}; 1 so far)" in output, (reason, output)  # said when it happened
    assert "Traceback" not in output


_STUCK_NODE = """
import ctypes, logging, os, signal, sys, time
from hybridauv.cli.onboard_commands import _stop_on_signals
logging.basicConfig(format="%(message)s")
with _stop_on_signals("onboard stuck", logging.getLogger("stuck")) as stop:
    os.kill(os.getpid(), signal.SIGINT)
    if sys.argv[1] == "gil":
        ctypes.PyDLL(None).sleep(60)  # a C call that keeps the GIL: no Python thread runs
    else:
        time.sleep(60)  # a call that does not return (the GIL free)
print("returned")
"""


def test_a_node_that_does_not_stop_is_ended_after_the_stop_deadline():
    """A node whose stop hangs (a Zenoh call that never returns, as once in CI) still ends
    after a SIGINT: STOP_DEADLINE s later with exit 130 and one line, or, if the hung call
    holds the GIL, by the fault handler 3 s later (exit 1, no traceback to the user)."""
    from hybridauv.cli.onboard_commands import STOP_DEADLINE

    for kind, code, said in (("free", 130, "not stopped 5 s after SIGINT"), ("gil", 1, "")):
        t0 = time.monotonic()
        proc = subprocess.run([sys.executable, "-c", _STUCK_NODE, kind], capture_output=True, text=True,
                              timeout=STOP_DEADLINE + WAIT)
        took = time.monotonic() - t0
        assert proc.returncode == code, (kind, proc.returncode, proc.stderr)
        assert said in proc.stderr and "returned" not in proc.stdout and "Traceback" not in proc.stderr, proc.stderr
        assert took >= STOP_DEADLINE, took  # a stopping node gets its STOP_DEADLINE


def test_a_node_stopped_while_it_compiles_leaves_at_once_without_a_traceback(tmp_path):
    """SIGTERM during the start-up (here: kernels compiled into an empty numba cache, what a
    first run or sil's start-up allowance meets) ends the node at once, exit 130, one line;
    it printed a traceback and an internal error (exit 70) before."""
    import os

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cold_cache")}
    proc = subprocess.Popen([sys.executable, "-m", "hybridauv.cli.main", "onboard", "--controller", "msc",
                             "--scenario", "fig7_depth_sine", "--listen", _ep(free_tcp_port())],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        time.sleep(6.0)  # past the imports, into the compilation (tens of seconds from an empty cache)
        assert proc.poll() is None, proc.communicate()
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=WAIT)
        elapsed = time.monotonic() - t0
    finally:
        _stop(proc)
    assert proc.returncode == 130 and elapsed < 2.0, (proc.returncode, elapsed, output)
    assert "onboard: interrupted during start-up (SIGTERM); nothing was sent" in output, output
    assert "Traceback" not in output and "internal error" not in output
