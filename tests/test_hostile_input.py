"""Hostile input at every door: the decoder, the node, the clock, the stack, scenario files.

Whatever arrives, the node keeps commanding and every command is finite and inside the
actuator limits; values that cannot describe the vehicle are refused by reason.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridauv.control.laws import load_controller
from hybridauv.core.errors import ConfigError
from hybridauv.runtime.clock import CLOCK_SLACK, EPOCH_SILENCE, SimClock
from hybridauv.runtime.messages import MAX_MESSAGE_BYTES, MessageError, decode, encode
from hybridauv.runtime.node import Inbox
from hybridauv.runtime.onboard import OnboardNode
from hybridauv.stack.stack import ControlStack
from hybridauv.vehicle.envelope import MAX_ANGLE, PlausibilityEnvelope
from hybridauv.vehicle.forms import load_vehicle

VEHICLE = load_vehicle("oid1")
CFG = load_controller("msc_oid1", VEHICLE)
STACK = ControlStack(VEHICLE, CFG)
LO, HI = STACK.arrays.settings.act.cmd_min, STACK.arrays.settings.act.cmd_max
ENV = VEHICLE.envelope


def _node():
    return OnboardNode("t", VEHICLE, STACK)


def _reference(u_d=2.0, psi_d=0.0, z_d=5.0, seq=0):
    return json.dumps({"schema_version": 1, "seq": seq, "stamp": 0.0, "u_d": u_d, "psi_d": psi_d,
                       "z_d": z_d}).encode()  # not encode(): it refuses to send what the node refuses


def _measurement(seq, stamp, eta=(0, 0, 5.0, 0, 0, 0), nu=(2.0, 0, 0, 0, 0, 0)):
    return json.dumps({"schema_version": 1, "seq": seq, "stamp": stamp, "eta": list(eta), "nu": list(nu)}).encode()


def _values(command):
    return np.array([a["value"] for a in command["actuators"]])


def _within_limits(command):
    v = _values(command)
    return bool(np.all(np.isfinite(v)) and np.all(v >= LO) and np.all(v <= HI))


def _raw(eta="[0,0,5,0,0,0]", nu="[2,0,0,0,0,0]", seq="0", stamp="0"):
    return (f'{{"schema_version":1,"seq":{seq},"stamp":{stamp},"eta":{eta},"nu":{nu}}}').encode()


@pytest.mark.parametrize("payload, reason", [
    (_raw(eta="[0,0," + "9" * 400 + ",0,0,0]"), "out_of_range"),  # exit 70 before
    (_raw(seq="1" + "0" * 400), "out_of_range"),
    (_raw(eta="[0,0,1e300,0,0,0]"), "out_of_range"),
    (_raw(stamp="1e12"), "out_of_range"),  # made 22 % of sil.mcap unreadable
    (_raw(stamp="-1"), "out_of_range"),
    (b" " * (MAX_MESSAGE_BYTES + 1), "too_large"),
    (_raw(eta="[" * 5000 + "]" * 5000), "bad_json"),
])
def test_hostile_literals_are_refused_before_any_conversion(payload, reason):
    with pytest.raises(MessageError) as err:
        decode("measurement", payload)
    assert err.value.reason == reason


@pytest.mark.parametrize("eta, nu, words", [
    ((0, 0, 1e9, 0, 0, 0), (2, 0, 0, 0, 0, 0), "measured z"),
    ((0, 0, 5, 0, 0, 1e11), (2, 0, 0, 0, 0, 0), "psi"),  # psi = 1e20 gave e_N = -4.2e19 rad
    ((0, 0, 5, 0, 2.0, 0), (2, 0, 0, 0, 0, 0), "theta"),
    ((0, 0, 5, 0, 0, 0), (-1e6, 0, 0, 0, 0, 0), "speed"),
    ((0, 0, 5, 0, 0, 0), (2, 0, 0, 0, 0, 50.0), "rate"),
])
def test_measurements_outside_the_envelope_are_refused_and_flagged(eta, nu, words):
    node = _node()
    node.receive("reference", _reference(), 0.0)
    assert not node.receive("measurement", _measurement(0, 0.0, eta, nu), 0.0)
    assert node.malformed["envelope"] == 1 and words in node.last_error
    command = node.tick(0.0)
    assert command["mode"] == "hold" and _within_limits(command)  # a missing measurement: hold
    status = node.status_message(0.0, {})
    assert status["flags"]["implausible"] and status["health"] == "degraded"
    assert not node.status_message(0.5, {})["flags"]["implausible"]  # per period


@pytest.mark.parametrize("ref, words", [
    ((2.0, 0.0, -1e4), "z_d"), ((2.0, 0.0, 1e6), "z_d"), ((1e300, 0.0, 5.0), "u_d"),
    ((2.0, 1e20, 5.0), "psi_d"), ((-50.0, 0.0, 5.0), "u_d"),
])
def test_references_outside_the_envelope_are_refused_by_the_node_and_the_stack(ref, words):
    node = _node()
    node.receive("reference", _reference(), 0.0)
    assert not node.receive("reference", _reference(*ref, seq=1), 0.0)
    assert node.malformed["envelope"] + node.malformed["out_of_range"] == 1 and words in node.last_error
    assert node.status_message(0.0, {})["flags"]["implausible"]
    node.receive("measurement", _measurement(0, 0.0), 0.0)
    assert node.status_message(0.0, {})["reference"] == [2.0, 0.0, 5.0]  # the last valid one kept
    _, _, info = STACK.step(STACK.reset(), 0.0, [0, 0, 5, 0, 0, 0, 2, 0, 0, 0, 0, 0], ref)
    assert info["reference_invalid"] and info["held"]


@settings(max_examples=150, deadline=None)
@given(st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True, allow_infinity=True),
                 st.floats(allow_nan=True, allow_infinity=True)),
       st.lists(st.floats(-1e3, 1e3), min_size=12, max_size=12))
def test_random_references_give_finite_commands_within_limits(ref, meas):
    env = PlausibilityEnvelope.of(VEHICLE)
    state = STACK.reset()
    for k in range(3):
        cmd, state, info = STACK.step(state, 0.5 * k, meas, ref)
        assert np.all(np.isfinite(cmd)) and np.all(cmd >= LO) and np.all(cmd <= HI)
        plausible = not env.reference_problem(*ref)
        assert info["reference_invalid"] == (not plausible) or info["measurement_invalid"]
        assert abs(info["e_N"]) <= math.pi + 1e-9


_JSON_LEAF = (st.none() | st.booleans() | st.text(max_size=4)
              | st.integers(min_value=-10 ** 500, max_value=10 ** 500)
              | st.floats(allow_nan=False, allow_infinity=False))


def _vector_of(leaf):
    return st.lists(leaf, min_size=6, max_size=6)


_HOSTILE = st.one_of(
    st.recursive(_JSON_LEAF, lambda c: st.lists(c, max_size=6) | st.dictionaries(st.text(max_size=6), c, max_size=5),
                 max_leaves=40).map(lambda v: json.dumps(v).encode()),
    # near-valid measurements: the right keys, any numbers of any size
    st.fixed_dictionaries({"schema_version": st.just(1), "seq": _JSON_LEAF, "stamp": _JSON_LEAF,
                           "eta": _vector_of(_JSON_LEAF) | st.lists(_JSON_LEAF, max_size=3000),
                           "nu": _vector_of(st.integers(-10 ** 30, 10 ** 30) | st.floats(-1e30, 1e30))})
    .map(lambda v: json.dumps(v).encode()),
    st.integers(1, 3000).map(lambda n: ("[" * n + "]" * n).encode()),  # deep nesting
)


@settings(max_examples=300, deadline=None)
@given(st.lists(_HOSTILE, min_size=1, max_size=4), st.sampled_from(["measurement", "reference"]))
def test_the_node_keeps_commanding_under_random_json(payloads, kind):
    node = _node()
    node.receive("reference", _reference(), 0.0)
    t = 0.0
    for k, payload in enumerate(payloads):
        node.receive("measurement", _measurement(k, t), t)
        accepted = node.receive(kind, payload, t)
        command = node.tick(t)
        assert _within_limits(command) and command["mode"] in ("control", "hold", "resuming", "safe")
        encode("command", command)
        encode("status", node.status_message(t, {"ticks": 0, "misses": 0, "lateness_p50_ms": 0.0,
                                                 "lateness_max_ms": 0.0, "jitter_ms": 0.0, "compute_p99_ms": 0.0}))
        assert accepted or node.last_error
        t += 0.5


def test_a_flood_costs_one_decode_per_kind_and_is_counted():
    node, inbox = _node(), Inbox()
    inbox.put("reference", _reference(), 0.0)
    for k in range(5000):
        inbox.put("measurement", _measurement(k, 0.001 * k), 0.0)
    inbox.put("measurement", b"{bad", 0.0)
    inbox.hand_over(node)
    assert node.counters["measurements"] == 1 and node.counters["stale"] == 4999
    assert node.malformed["bad_json"] == 1
    assert node.tick(0.0)["measurement_seq"] == 4999  # the latest one


def test_forged_clock_messages_cannot_stop_shift_or_rewind_the_sim_clock():
    mono = [10.0]
    clock = SimClock(grace=0.25, monotonic=lambda: mono[0])
    clock.update(0.0, 20.0, "sim")
    mono[0] += 0.1
    clock.update(2.0, 20.0, "sim")  # 0.1 s of wall at 20x
    for stamp, rate, epoch, words in ((1e15, 20.0, "sim", "jump"), (1.0, 20.0, "sim", "before"),
                                      (0.0, 20.0, "forged", "second simulator")):
        with pytest.raises(MessageError) as err:
            clock.update(stamp, rate, epoch)
        assert err.value.reason == "clock" and words in str(err.value)
    with pytest.raises(MessageError) as err:
        decode("clock", encode("clock", {"seq": 0, "stamp": 0.0, "rate": 50.0, "epoch": "x"}).replace(b"50.0",
                                                                                                         b"1e300"))
    assert err.value.reason == "out_of_range"
    assert clock.now() == pytest.approx(2.0) and clock.epoch == "sim" and clock.rate == 20.0
    mono[0] += 0.05
    clock.update(2.0 + 20.0 * (0.05 + CLOCK_SLACK) - 1e-6, 20.0, "sim")  # bunched but possible
    mono[0] += EPOCH_SILENCE
    assert clock.update(0.0, 20.0, "restarted")  # a silent simulator may be replaced
    mono[0] += EPOCH_SILENCE
    with pytest.raises(MessageError):
        clock.update(50.0, 20.0, "sim")  # an epoch once left is never taken again


def test_another_node_instance_on_the_command_topic_is_flagged():
    node, other = _node(), _node()
    other.receive("reference", _reference(), 0.0)
    node.heard_command(node.tick(0.0))  # its own command: not another node
    assert not node.status_message(0.0, {})["flags"]["duplicate_node"]
    node.heard_command(other.tick(0.0))
    status = node.status_message(0.0, {})
    assert status["flags"]["duplicate_node"] and status["health"] != "ok"


def test_a_node_the_vehicle_does_not_follow_learns_it_is_a_second_node():
    """The vehicle names the instance it follows (``commanded_by``): the node it refuses
    says so after SECOND_NODE_PERIODS, even when the two nodes do not hear each other; a
    restarted node handed over in time, and a node the vehicle follows, raise nothing."""
    from hybridauv.runtime.onboard import SECOND_NODE_PERIODS

    def measurement(seq, t, follows):
        return json.dumps({"schema_version": 1, "seq": seq, "stamp": t, "eta": [0, 0, 5.0, 0, 0, 0],
                           "nu": [2.0, 0, 0, 0, 0, 0], "commanded_by": follows}).encode()

    lines = []
    node = _node()
    node.log = lines.append
    node.receive("reference", _reference(), 0.0)
    period = node.period
    for k in range(SECOND_NODE_PERIODS + 3):  # a restart: the vehicle names the old instance for a while
        t = k * period
        node.receive("measurement", measurement(k, t, "old" if k < SECOND_NODE_PERIODS else node.instance), t)
        node.tick(t)
    assert not node.status_message(t, {})["flags"]["duplicate_node"] and not lines
    for k in range(SECOND_NODE_PERIODS + 3, 3 * SECOND_NODE_PERIODS):  # then it follows another one for good
        t = k * period
        node.receive("measurement", measurement(k, t, "other"), t)
        node.tick(t)
    status = node.status_message(t, {})
    assert status["flags"]["duplicate_node"] and status["health"] != "ok"
    assert len(lines) == 1 and "the vehicle follows another onboard node with this id (instance other" in lines[0]


def test_scenario_references_beyond_the_vehicle_envelope_are_refused_before_any_run(tmp_path):
    from hybridauv.scenarios.runner import prepare
    from hybridauv.scenarios.schema import load_scenario

    from hybridauv.scenarios.schema import scenario_path

    text = tmp_path / "deep.toml"
    src = scenario_path("fig7_depth_sine").read_text()
    assert "maximum = 10.0" in src
    text.write_text(src.replace("maximum = 10.0", "maximum = 6000.0"))
    deep = load_scenario(text)
    assert deep.references.depth.maximum == 6000.0
    with pytest.raises(ConfigError, match=r"z_d = .* outside the envelope of 'oid1'.*max_depth 300"):
        prepare(deep)
    assert MAX_ANGLE > 100 * 2 * math.pi and ENV.max_depth == 300.0
