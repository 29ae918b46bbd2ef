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
        obs.wait_for("status", lambda m: m["flags"]["duplicate_node"], timeout=10)
        node_a.send_signal(signal.SIGKILL)  # B takes over once A is silent
        node_a.wait(10)
        time.sleep(1.5)  # 0.5 s of silence, then B's commands are followed
        node_b.send_signal(signal.SIGHUP)  # a closed terminal: handled as SIGTERM
        assert node_b.wait(10) == 0
        shutdown = obs.wait_for("command", lambda m: m["mode"] == "shutdown" and m["instance"] == second["instance"],
                                timeout=5)
        time.sleep(2.0 / RATE + 1.0)  # the simulator's clock passes its 2 s watchdog (it publishes to nobody here)
        sim.send_signal(signal.SIGTERM)
        output, _ = sim.communicate(timeout=10)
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
