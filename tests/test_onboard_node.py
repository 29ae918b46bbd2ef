"""The onboard node's logic without transport: messages, schedule, safety behaviour."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridauv.stack.stack import ControlStack
from hybridauv.control.laws import load_controller
from hybridauv.runtime.clock import DeadlineStats, PeriodicSchedule, SimClock
from hybridauv.runtime.messages import SCHEMAS, SCHEMA_VERSION, MessageError, decode, encode
from hybridauv.runtime.onboard import OnboardNode, SafetySettings
from hybridauv.simulation.closed_loop import run_closed_loop
from hybridauv.simulation.vehicle_node import VehicleSimulator
from hybridauv.vehicle.forms import load_vehicle

REF = (2.0, 0.0, 5.0)
_VEHICLE = load_vehicle("oid1")
_OID1 = (_VEHICLE, load_controller("msc_oid1", _VEHICLE))


@pytest.fixture(scope="module")
def oid1():
    return _OID1


def _node(oid1, **safety):
    vehicle, cfg = oid1
    return OnboardNode("t", vehicle, ControlStack(vehicle, cfg), SafetySettings(**safety), reference=lambda t: REF)


def _measurement(seq, stamp, z=5.0, u=2.0):
    return encode("measurement", {"seq": seq, "stamp": stamp, "eta": [0, 0, z, 0, 0, 0], "nu": [u, 0, 0, 0, 0, 0]})


def test_messages_round_trip_and_every_field_is_documented():
    docs = (Path(__file__).parents[1] / "docs" / "onboard.md").read_text()
    for kind, schema in SCHEMAS.items():
        assert f"`{kind}`" in docs

        def fields(s):
            for name, sub in s.get("properties", {}).items():
                yield name
                yield from fields(sub)
                yield from fields(sub.get("items", {}))

        missing = [f for f in fields(schema) if f"`{f}`" not in docs]
        assert not missing, f"{kind}: fields not in docs/onboard.md: {missing}"
    msg = {"seq": 3, "stamp": 1.5, "eta": [0.0] * 6, "nu": [1.0] * 6}
    assert decode("measurement", encode("measurement", msg)) == {"schema_version": SCHEMA_VERSION, **msg}


@pytest.mark.parametrize("payload, reason", [
    (b"{not json", "bad_json"),
    (b"[1, 2]", "bad_json"),
    (b'{"schema_version": 2, "seq": 0, "stamp": 0, "eta": [0,0,0,0,0,0], "nu": [0,0,0,0,0,0]}', "schema_version"),
    (b'{"schema_version": 1, "seq": 0, "stamp": 0, "eta": [0,0,0,0,0], "nu": [0,0,0,0,0,0]}', "shape"),
    (b'{"schema_version": 1, "seq": 0, "stamp": 0, "eta": [0,0,0,0,0,0], "nu": [0,0,0,0,0,0], "x": 1}', "shape"),
    (b'{"schema_version": 1, "seq": 0, "stamp": 0, "eta": [0,0,NaN,0,0,0], "nu": [0,0,0,0,0,0]}', "non_finite"),
    (b'{"schema_version": 1, "seq": 0, "stamp": 0, "eta": [0,0,1e400,0,0,0], "nu": [0,0,0,0,0,0]}', "non_finite"),
    (b'{"schema_version": 1, "seq": 0, "stamp": 0, "eta": [0,0,"a",0,0,0], "nu": [0,0,0,0,0,0]}', "shape"),
])
def test_malformed_measurements_are_refused_with_a_reason(payload, reason):
    with pytest.raises(MessageError) as err:
        decode("measurement", payload)
    assert err.value.reason == reason


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=200) | st.text(max_size=200).map(str.encode)
       | st.recursive(st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=5),
                      lambda c: st.lists(c, max_size=8) | st.dictionaries(st.text(max_size=6), c, max_size=6),
                      max_leaves=30).map(lambda v: json.dumps(v).encode()))
def test_the_node_never_raises_on_input(payload):
    node = _node(_OID1)
    accepted = node.receive("measurement", payload, 0.0)
    assert accepted or sum(node.malformed.values()) == 1
    node.tick(0.0)


def test_schedule_is_absolute_and_the_sim_clock_freewheels():
    s = PeriodicSchedule(0.5, 0.1)
    assert s.start(1000) == pytest.approx(500.1)
    assert s.first_at_or_after(0.1) == 0 and s.first_at_or_after(0.11) == 1
    mono = [100.0]
    clock = SimClock(grace=0.25, monotonic=lambda: mono[0])
    assert not clock.due(0.0)
    clock.update(0.0, 20.0, "a")
    assert clock.due(0.0) and not clock.due(0.5)
    mono[0] += 0.5 / 20.0
    assert not clock.due(0.5)  # extrapolated to 0.5 but no message yet: wait the grace
    mono[0] += 0.25 / 20.0 + 1e-9
    assert clock.due(0.5)  # the simulator is silent: the node keeps time
    mono[0] += 0.5
    assert clock.update(0.0, 20.0, "b") and clock.first_stamp() == 0.0  # a restart
    stats = DeadlineStats(deadline=0.5)
    assert not stats.record(0.0, 0.01, 0.02, 1.0, 0.0, 0.01)
    assert stats.record(0.5, 0.6, 1.01, 1.0, 0.6, 1.01)
    assert stats.summary()["misses"] == 1 and stats.summary()["ticks"] == 2


def test_timeout_gives_the_safe_action_then_a_bumpless_return(oid1):
    vehicle, _ = oid1
    node = _node(oid1, timeout_periods=3, resume_periods=4)
    modes, sent = [], []
    t = 0.0
    for k in range(20):  # steady control first
        node.receive("measurement", _measurement(k, t), t)
        sent.append(np.array([a["value"] for a in node.tick(t)["actuators"]]))
        modes.append("control")
        t += 0.5
    for k in range(4):  # navigation lost
        c = node.tick(t)
        modes.append(c["mode"])
        sent.append(np.array([a["value"] for a in c["actuators"]]))
        t += 0.5
    assert modes[20:] == ["hold", "hold", "safe", "safe"]
    assert np.array_equal(sent[20], sent[19]) and np.array_equal(sent[21], sent[19])  # held
    safe = sent[22]
    assert safe[vehicle.actuator_index("bow_plane")] == pytest.approx(math.radians(15))
    assert safe[vehicle.actuator_index("stern_plane")] == pytest.approx(-math.radians(15))
    assert safe[vehicle.actuator_index("propeller_port")] == 0.0
    status = node.status_message(t, {"ticks": 0, "misses": 0, "lateness_p50_ms": 0.0, "lateness_max_ms": 0.0,
                                     "jitter_ms": 0.0, "compute_p99_ms": 0.0})
    assert status["flags"]["measurement_timeout"] and status["health"] == "safe"
    encode("status", status)
    # back: a restarted source (its stamps start again at 0) is accepted after the timeout
    resumed = []
    for k in range(8):
        node.receive("measurement", _measurement(k, 0.5 * k), t)
        c = node.tick(t)
        resumed.append((c["mode"], np.array([a["value"] for a in c["actuators"]])))
        t += 0.5
    assert [m for m, _ in resumed] == ["resuming"] * 4 + ["control"] * 4
    steps = [np.abs(b - a) for a, b in zip([safe] + [c for _, c in resumed], [c for _, c in resumed])]
    full = np.abs(resumed[-1][1] - safe) + 1e-9
    assert all(np.all(s <= 0.5 * full + 1e-6) for s in steps[:4])  # no jump to the full command


def test_stale_and_repeated_measurements_are_not_used(oid1):
    node = _node(oid1, timeout_periods=5)
    node.receive("measurement", _measurement(0, 0.0), 0.0)
    assert node.tick(0.0)["measurement_seq"] == 0
    assert node.tick(0.5)["mode"] == "hold"  # the same message again: not used twice
    node.receive("measurement", _measurement(1, 0.7), 0.7)
    assert node.tick(1.5)["mode"] == "hold"  # arrived 0.8 s before the period: older than one period
    node.receive("measurement", _measurement(2, 0.0), 1.9)
    assert node.tick(2.0)["mode"] == "hold"  # not newer than the last used
    assert node.counters["stale"] == 2


def test_simulator_node_reproduces_the_closed_loop_when_commands_arrive_at_once(oid1):
    """The plant node, stepped with the node's commands at each period: the in-process loop."""
    vehicle, cfg = oid1
    log = run_closed_loop(vehicle, cfg, REF, 30.0, nu0=[2.0, 0, 0, 0, 0, 0], eta0=[0, 0, 5.0, 0, 0, 0])
    sim = VehicleSimulator(vehicle, 0.02, eta0=[0, 0, 5.0, 0, 0, 0], nu0=[2.0, 0, 0, 0, 0, 0])
    node = _node(oid1)
    z = [sim.x[2]]
    for k in range(60):
        node.receive("measurement", encode("measurement", sim.measurement_message()), sim.t)
        assert sim.receive_command(encode("command", node.tick(sim.t)))
        for _ in range(25):
            sim.step()
        z.append(sim.x[2])
    assert np.allclose(z, log["z"], atol=1e-9)


def test_both_nodes_start_as_the_in_process_run_does():
    """The onboard node and the simulator node built from a scenario (as the CLI builds them)
    start from its trim, stack and actuators: stepped with commands at once, they reproduce
    the in-process run of the scenario, actuator states included (no start-up transient)."""
    from hybridauv.scenarios.runner import node_start, prepare, run_variant
    from hybridauv.scenarios.schema import load_scenario

    sc = load_scenario("fig7_depth_sine").with_duration(20.0)
    vehicle, configs, duration = prepare(sc)
    variant, cfg = next((v, c) for v, c in configs if v.label == "msc")
    reference = run_variant(sc, vehicle, variant, cfg, duration).log
    _, stack, start = node_start(sc, vehicle, "msc")
    assert start is not None and start[1][0] > 700.0  # the propellers at trim rpm, not at rest
    sim = VehicleSimulator(vehicle, sc.scenario.plant_step, sc.initial.eta, sc.initial.nu, actuators0=start[1])
    node = OnboardNode("t", vehicle, stack, reference=lambda t: sc.reference_table(np.array([t]))[0], start=start)
    names = [a.name for a in vehicle.actuators]
    rows = []
    for k in range(int(duration / stack.period)):
        rows.append(sim.x.copy())
        node.receive("measurement", encode("measurement", sim.measurement_message()), sim.t)
        assert sim.receive_command(encode("command", node.tick(sim.t)))
        for _ in range(int(round(stack.period / sim.h))):
            sim.step()
    rows = np.array(rows + [sim.x.copy()])
    for i, c in enumerate(("x", "z", "u", "w", "theta")):
        assert np.allclose(rows[:, (0, 2, 6, 8, 4)[i]], reference[c], atol=1e-8), c
    for j, n in enumerate(names):
        assert np.allclose(rows[:, 12 + j], reference[n], atol=1e-6 * max(1.0, np.abs(reference[n]).max())), n


def test_actuator_feedback_must_name_actuators_in_their_units(oid1):
    node = _node(oid1)
    base = {"seq": 0, "stamp": 0.0, "eta": [0.0] * 6, "nu": [2.0, 0, 0, 0, 0, 0]}
    ok = [{"name": "propeller_port", "value": 900.0, "unit": "rpm"}]
    assert node.receive("measurement", encode("measurement", {**base, "actuator_feedback": ok}), 0.0)
    assert node.actuator_feedback == {"propeller_port": 900.0}
    wrong_unit = [{"name": "propeller_port", "value": 900.0, "unit": "rad"}]
    unknown = [{"name": "jet", "value": 1.0, "unit": "N"}]
    assert not node.receive("measurement", encode("measurement", {**base, "actuator_feedback": wrong_unit}), 0.0)
    assert not node.receive("measurement", encode("measurement", {**base, "actuator_feedback": unknown}), 0.0)
    assert node.malformed["shape"] == 1 and node.malformed["unknown_actuator"] == 1
    assert "propeller_port in rad, expected rpm" in node.last_error or "jet" in node.last_error
    sim = VehicleSimulator(oid1[0])
    command = node.tick(0.0)
    assert sim.receive_command(encode("command", command))
    command["actuators"][0]["unit"] = "N"
    assert not sim.receive_command(encode("command", command)) and sim.malformed["shape"] == 1


def test_without_a_reference_the_node_holds_the_safe_action(oid1):
    vehicle, cfg = oid1
    node = OnboardNode("t", vehicle, ControlStack(vehicle, cfg))  # follows the reference topic
    node.receive("measurement", _measurement(0, 0.0), 0.0)
    assert node.tick(0.0)["mode"] == "safe"
    assert node.status_message(0.0, {})["flags"]["reference_missing"]
    node.receive("reference", encode("reference", {"seq": 0, "stamp": 0.0, "u_d": 2.0, "psi_d": 0.0, "z_d": 5.0}), 0.1)
    node.receive("measurement", _measurement(1, 0.5), 0.5)
    assert node.tick(0.5)["mode"] == "resuming"
    assert node.status_message(0.5, {})["reference"] == [2.0, 0.0, 5.0]


@pytest.mark.parametrize("args, words", [
    (["sil", "fig7_depth_sine", "--controller", "msc", "--rate", "inf", "--out", "{tmp}"], "--rate inf"),
    (["sil", "fig7_depth_sine", "--controller", "msc", "--rate", "1e6", "--out", "{tmp}"], "(0, 100]"),
    (["vehicle-sim", "--vehicle", "oid1", "--rate", "1000"], "(0, 100]"),
    (["vehicle-sim", "--vehicle", "oid1", "--wait-for-controller", "nan"], "--wait-for-controller nan"),
    (["vehicle-sim", "--vehicle", "oid1", "--seed", "-1"], "--seed -1"),
    (["vehicle-sim", "--vehicle", "oid1", "--watchdog", "0"], "--watchdog 0"),
    (["sil", "fig7_depth_sine", "--controller", "msc", "--duration", "0.3", "--out", "{tmp}"], "whole number"),
    (["sil", "fig7_depth_sine", "--controller", "msc", "--duration", "nan", "--out", "{tmp}"], "--duration"),
    (["onboard", "--vehicle", "oid1", "--controller", "msc", "--id", "a/b"], "letters, digits"),
    (["onboard", "--vehicle", "oid1", "--controller", "msc", "--timeout-periods", "0"], "timeout_periods 0"),
    (["onboard", "--vehicle", "oid1", "--controller", "msc", "--listen", "127.0.0.1:7447"], "PROTOCOL/ADDRESS"),
    (["vehicle-sim", "--vehicle", "oid1", "--rate", "0"], "--rate 0"),
    (["vehicle-sim", "--scenario", "fig2_switching", "--vehicle", "remus100"], "is for vehicle"),
])
def test_bad_node_options_are_refused_before_anything_starts(tmp_path, args, words):
    from click.testing import CliRunner

    from hybridauv.cli.main import main

    result = CliRunner().invoke(main, [a.replace("{tmp}", str(tmp_path / "out")) for a in args])
    assert result.exit_code == 2 and words in result.output, result.output
    assert "Traceback" not in result.output and not (tmp_path / "out").exists()


class _LoopbackLink:
    """A link that keeps what the node publishes, with the monotonic time it was sent."""

    def __init__(self):
        self.sent = []

    def publish(self, kind, message):
        self.sent.append((kind, message, __import__("time").monotonic()))

    def subscribe(self, kind, callback, **_):
        pass


def test_the_main_loop_keeps_an_absolute_schedule_and_sends_the_safe_command_on_stop(oid1):
    import threading

    from hybridauv.runtime.clock import WallClock
    from hybridauv.runtime.node import run_onboard, warm_up

    vehicle, cfg = oid1
    period = 0.05
    fast = cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"control_period": period})})
    node = OnboardNode("t", vehicle, ControlStack(vehicle, fast), reference=lambda t: REF)
    warm_up(node)
    link, stop = _LoopbackLink(), threading.Event()
    stats = run_onboard(node, link, WallClock(), stop, max_periods=40)
    commands = [(m, at) for kind, m, at in link.sent if kind == "command"]
    k_float = np.array([m["stamp"] for m, _ in commands[:-1]]) / period
    k = np.round(k_float)
    assert np.allclose(k_float, k) and np.all(np.diff(k) >= 1)  # period k starts at k T
    assert stats.misses >= int(np.sum(np.diff(k) - 1))  # a skipped period is a miss
    # no drift: a command leaves at (its period's start + a delay) and the delay does not grow
    # with the periods, as it would with sleep(T) after the work
    delay = np.array([at for _, at in commands[:-1]]) - k * period
    assert abs(np.median(delay[-10:]) - np.median(delay[:10])) < 0.005
    assert commands[-1][0]["mode"] == "shutdown" and stats.ticks == 40
