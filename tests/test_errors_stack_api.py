"""The onboard API ``ControlStack.step`` on hostile input (issue 9, item 8): commands always
finite and inside the limits, bad time flagged, wrong shapes and complex values refused,
tiny and huge time steps flagged rather than integrated silently."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridauv.control.laws import load_controller
from hybridauv.stack.stack import MAX_DT_PERIODS, MIN_DT_FRACTION, S_CMD, ControlStack
from hybridauv.vehicle.forms import load_vehicle

CONTROLLERS = ("msc_oid1", "splane_oid1", "pid_oid1")
REF = (2.0, 0.2, 7.0)


@pytest.fixture(scope="module")
def stacks():
    v = load_vehicle("oid1")
    return {n: ControlStack(v, load_controller(n)) for n in CONTROLLERS}


@pytest.fixture(scope="module")
def limits(stacks):
    act = stacks["msc_oid1"].arrays.settings.act
    return act.cmd_min.copy(), act.cmd_max.copy()


def meas(z=5.0, u=2.0):
    m = np.zeros(12)
    m[2], m[6] = z, u
    return m


def inside(cmd, limits):
    lo, hi = limits
    return bool(np.all(np.isfinite(cmd)) and np.all(cmd >= lo) and np.all(cmd <= hi))


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("last", [np.nan, np.inf, -np.inf, 1e9, -1e9])
def test_a_held_command_is_finite_and_inside_the_limits_whatever_the_state(stacks, limits, name, last):
    s = stacks[name]
    state = s.reset()
    state[S_CMD:S_CMD + s.n_act] = last
    cmd, new_state, info = s.step(state, 0.0, None, REF)  # a missing measurement: hold
    assert info["held"] and info["measurement_invalid"]
    assert inside(cmd, limits)
    assert inside(new_state[S_CMD:S_CMD + s.n_act], limits)


@pytest.mark.parametrize("t", [np.nan, np.inf, -np.inf])
def test_a_non_finite_time_is_flagged_and_held(stacks, limits, t):
    s = stacks["msc_oid1"]
    cmd0, state, _ = s.step(s.reset(), 0.0, meas(), REF)
    cmd, state2, info = s.step(state, t, meas(), REF)
    assert info["time_invalid"] and info["held"]
    np.testing.assert_array_equal(cmd, cmd0)
    assert state2[0:3].tolist() == state[0:3].tolist()  # no history taken from a bad time


@pytest.mark.parametrize("bad", [np.zeros((3, 4)), np.zeros(13), np.zeros((12, 1)), np.zeros(11)])
def test_a_wrong_shaped_measurement_is_refused_not_flattened(stacks, bad):
    with pytest.raises(ValueError, match="measurement has shape"):
        stacks["pid_oid1"].step(stacks["pid_oid1"].reset(), 0.0, bad, REF)


def test_complex_measurement_reference_and_time_are_refused(stacks):
    s = stacks["msc_oid1"]
    with pytest.raises(ValueError, match="measurement is complex"):
        s.step(s.reset(), 0.0, meas() + 1e-3j, REF)
    with pytest.raises(ValueError, match="reference is complex"):
        s.step(s.reset(), 0.0, meas(), np.array(REF) + 0j)
    with pytest.raises(TypeError, match="real number"):
        s.step(s.reset(), 1.0 + 2.0j, meas(), REF)
    with pytest.raises(ValueError, match="reference has shape"):
        s.step(s.reset(), 0.0, meas(), np.zeros((3, 1)))


@pytest.mark.parametrize("name", CONTROLLERS)
def test_a_tiny_time_step_is_held_not_differentiated(stacks, limits, name):
    s = stacks[name]
    cmd0, state, _ = s.step(s.reset(), 0.0, meas(u=2.0), REF)
    cmd, state2, info = s.step(state, 1e-9, meas(u=2.1), REF)  # 0.1 m/s in 1 ns: a 1e8 m/s^2 "rate"
    assert info["dt_too_short"] and info["held"]
    np.testing.assert_array_equal(cmd, cmd0)
    np.testing.assert_array_equal(state2[1:3], state[1:3])
    period = s.period
    _, _, ok = s.step(state, MIN_DT_FRACTION * period * 1.01, meas(u=2.1), REF)
    assert not ok["held"] and not ok["dt_fallback"]


@pytest.mark.parametrize("name", CONTROLLERS)
def test_a_time_jump_runs_with_the_nominal_period_and_says_so(stacks, name):
    s = stacks[name]
    _, state, _ = s.step(s.reset(), 0.0, meas(), REF)
    jump = (MAX_DT_PERIODS + 14) * s.period  # 12 s at 0.5 s: a navigation dropout
    _, _, info = s.step(state, jump, meas(), REF)
    assert info["dt_fallback"] and not info["held"]
    assert info["dt"] == s.period
    _, _, normal = s.step(state, s.period, meas(), REF)
    assert not normal["dt_fallback"] and normal["dt"] == pytest.approx(s.period)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.just(1e300)), min_size=12, max_size=12),
       st.floats(allow_nan=True, allow_infinity=True),
       st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=3, max_size=3))
def test_commands_always_finite_and_inside_the_limits(stacks, limits, m, t, ref):
    s = stacks["msc_oid1"]
    _, state, _ = s.step(s.reset(), 0.0, meas(), REF)
    cmd, state2, _ = s.step(state, t, np.array(m), np.array(ref))
    assert inside(cmd, limits)
    assert inside(state2[S_CMD:S_CMD + s.n_act], limits)
