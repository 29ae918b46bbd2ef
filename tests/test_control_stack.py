"""The control stack object: explicit state, NaN handling, finite bounded commands."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridauv.stack.stack import S_MEMORY, ControlStack
from hybridauv.control.laws import load_controller
from hybridauv.vehicle.forms import load_vehicle

CONTROLLERS = ("msc_oid1", "splane_oid1", "pid_oid1")


@pytest.fixture(scope="module")
def stacks():
    v = load_vehicle("oid1")
    return {n: ControlStack(v, load_controller(n)) for n in CONTROLLERS}


def _meas(z=5.0, u=2.0, psi=0.0, theta=0.0):
    m = np.zeros(12)
    m[2], m[4], m[5], m[6] = z, theta, psi, u
    return m


@pytest.mark.parametrize("name", CONTROLLERS)
def test_step_is_pure_in_its_state(stacks, name):
    s = stacks[name]
    st0 = s.reset()
    assert st0.shape == (s.state_size,) and not st0.any()
    keep = st0.copy()
    c1, st1, info1 = s.step(st0, 0.0, _meas(), (2.0, 0.3, 7.0))
    np.testing.assert_array_equal(st0, keep)  # input state not modified
    c2, st2, info2 = s.step(st0, 0.0, _meas(), (2.0, 0.3, 7.0))
    np.testing.assert_array_equal(c1, c2)
    np.testing.assert_array_equal(st1, st2)
    internals = [f"{prefix}_{d}" for prefix, _ in s.law.INTERNALS for d in ("Z", "N")]
    for key in ("eps", "theta_d", "memory_X", "demand_M", "residual_Z", "f_pct_N", *internals):
        assert key in info1
    assert info1["eps"] == 1.0 and info1["theta_d"] < 0.0  # deeper target, nose down


@pytest.mark.parametrize("name", CONTROLLERS)
def test_errors_push_the_right_way(stacks, name):
    s = stacks[name]
    st0 = s.reset()
    # Deeper target at speed: downward force demand (Z > 0) and nose-down moment (M < 0).
    _, _, info = s.step(st0, 0.0, _meas(z=5.0), (2.0, 0.0, 8.0))
    assert info["demand_Z"] > 0.0 and info["demand_M"] < 0.0
    # Heading to starboard (psi_d > psi): positive yaw moment; too slow: forward force.
    _, _, info = s.step(st0, 0.0, _meas(u=1.5), (2.0, 0.5, 5.0))
    assert info["demand_N"] > 0.0 and info["demand_X"] > 0.0


@pytest.mark.parametrize("name", CONTROLLERS)
def test_nan_or_missing_measurement_holds_the_last_command(stacks, name):
    s = stacks[name]
    st = s.reset()
    cmd, st, info = s.step(st, 0.0, _meas(), (2.0, 0.3, 7.0))
    assert not info["held"]
    nan_u, inf_x = _meas(), _meas()
    nan_u[6], inf_x[0] = np.nan, np.inf
    for bad in (None, np.full(12, np.nan), nan_u, inf_x):
        c2, st2, info2 = s.step(st, 0.5, bad, (2.0, 0.3, 7.0))
        np.testing.assert_array_equal(c2, cmd)
        assert info2["measurement_invalid"] and info2["held"]
        np.testing.assert_array_equal(st2[S_MEMORY:S_MEMORY + 6], st[S_MEMORY:S_MEMORY + 6])
    c3, _, info3 = s.step(st, 0.5, _meas(), (2.0, float("nan"), 7.0))
    np.testing.assert_array_equal(c3, cmd)
    assert info3["reference_invalid"]
    # A fresh stack with a bad first measurement holds the reset command: all zero.
    c4, _, _ = s.step(s.reset(), 0.0, None, (2.0, 0.0, 5.0))
    assert np.all(c4 == 0.0)


def test_bad_shapes_raise(stacks):
    s = stacks["msc_oid1"]
    with pytest.raises(ValueError):
        s.step(s.reset(), 0.0, np.zeros(11), (2.0, 0.0, 5.0))
    with pytest.raises(ValueError):
        s.step(s.reset(), 0.0, np.zeros(12), (2.0, 0.0))
    with pytest.raises(ValueError):
        s.step(np.zeros(3), 0.0, np.zeros(12), (2.0, 0.0, 5.0))


pos = st.floats(-1e4, 1e4, allow_nan=False)
ang = st.floats(-20.0, 20.0, allow_nan=False)
vel = st.floats(-10.0, 10.0, allow_nan=False)
rate = st.floats(-3.0, 3.0, allow_nan=False)
any_finite = st.floats(allow_nan=False, allow_infinity=False)
measurement = st.tuples(pos, pos, pos, ang, st.floats(-1.4, 1.4), ang, vel, vel, vel, rate, rate, rate)
reference = st.tuples(st.floats(-5, 5), ang, st.floats(-100, 1000))


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(CONTROLLERS), st.lists(st.tuples(measurement, reference), min_size=1, max_size=6))
def test_finite_inputs_give_finite_commands_inside_limits(stacks, name, seq):
    s = stacks[name]
    lo, hi = s.arrays.settings.act.cmd_min, s.arrays.settings.act.cmd_max
    state = s.reset()
    for k, (m, r) in enumerate(seq):
        cmd, state, info = s.step(state, 0.5 * k, np.array(m), np.array(r))
        assert np.all(np.isfinite(cmd)) and np.all(cmd >= lo) and np.all(cmd <= hi)
        assert np.all(np.isfinite(state))


@settings(max_examples=100, deadline=None)
@given(st.sampled_from(CONTROLLERS), st.lists(any_finite, min_size=12, max_size=12),
       st.lists(any_finite, min_size=3, max_size=3))
def test_even_absurd_finite_inputs_never_give_a_nan_command(stacks, name, m, r):
    s = stacks[name]
    state = s.reset()
    cmd, state, info = s.step(state, 0.0, np.array(m), np.array(r))
    cmd, state, info = s.step(state, 0.5, np.array(m), np.array(r))
    assert np.all(np.isfinite(cmd))
    assert np.all(cmd >= s.arrays.settings.act.cmd_min) and np.all(cmd <= s.arrays.settings.act.cmd_max)
    assert np.all(np.isfinite(state))


def test_heading_error_is_wrapped(stacks):
    s = stacks["msc_oid1"]
    _, _, a = s.step(s.reset(), 0.0, _meas(psi=math.radians(179)), (2.0, math.radians(-179), 5.0))
    assert a["e_N"] == pytest.approx(math.radians(2.0))


def test_pid_terms_are_logged_and_sum_to_the_output(stacks):
    s = stacks["pid_oid1"]
    st = s.reset()
    for k in range(6):
        _, st, info = s.step(st, 0.5 * k, _meas(z=5.0 - 0.01 * k, u=1.9), (2.0, 0.05, 5.2))
    for k, d in enumerate(("X", "Z", "M", "N")):
        i = (0, 2, 4, 5)[k]
        assert info[f"pid_i_{d}"] == info[f"memory_{d}"]  # the integral term is the memory (%)
        # P + D in % of the DOF's authority at this speed, I in % of its force_scale.
        feedback = (info[f"pid_p_{d}"] + info[f"pid_d_{d}"]) / 100 * info[f"authority_{d}"]
        static = info[f"pid_i_{d}"] / 100 * s.arrays.settings.force_scale[i]
        assert info[f"demand_{d}"] == pytest.approx(feedback + static)  # small errors: no limit
    assert info["pid_i_Z"] > 0.0  # a persistent deeper-target error integrates downward force
