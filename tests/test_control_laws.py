"""Pure control laws: eq. 1 (guidance), eq. 3 (S-plane + adaptive offset), eq. 4-6/17 (MSC), PID."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridauv.control.laws.msc import msc_output
from hybridauv.control.laws.pid import pid_output
from hybridauv.control.laws.splane import splane_offset_update, splane_output
from hybridauv.control.shapes import depth_to_pitch, s_curve, surge_accumulate

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


def test_depth_to_pitch_points_nose_down_toward_a_deeper_target():
    # NED: target deeper (z_d - z > 0) with the paper's mu = -0.025 -> nose down (theta < 0).
    assert depth_to_pitch(5.0, 2.0) == pytest.approx(-0.025 * 5.0 / math.sqrt(2.0))
    assert depth_to_pitch(5.0, 2.0) < 0.0
    assert depth_to_pitch(-5.0, 2.0) > 0.0
    assert depth_to_pitch(0.0, 2.0) == 0.0


def test_depth_to_pitch_saturates_and_guards_low_speed():
    lim = math.radians(10.0)
    assert depth_to_pitch(1e3, 2.0, max_pitch=lim) == pytest.approx(-lim)
    assert depth_to_pitch(-1e3, 2.0, max_pitch=lim) == pytest.approx(lim)
    # At and below min_speed the root uses min_speed: finite, and equal for u = 0 and astern.
    a = depth_to_pitch(1.0, 0.0, min_speed=0.25)
    assert a == pytest.approx(-0.025 / 0.5)
    assert depth_to_pitch(1.0, -3.0, min_speed=0.25) == a
    with pytest.raises(ValueError):
        depth_to_pitch(1.0, 1.0, max_pitch=0.0)


@given(finite, finite)
def test_depth_to_pitch_is_bounded(dz, u):
    th = depth_to_pitch(dz, u, max_pitch=0.3)
    assert math.isfinite(th) and abs(th) <= 0.3


def test_s_curve_is_increasing_the_converging_sign_of_eq6():
    # Printed eq. 6: h(x) = 2 / (1 + exp(x)) - 1 decreases; the stack uses its negative.
    xs = np.linspace(-10, 10, 201)
    h = np.array([s_curve(x) for x in xs])
    printed = 2.0 / (1.0 + np.exp(xs)) - 1.0
    np.testing.assert_allclose(h, -printed, atol=1e-12)
    assert np.all(np.diff(h) > 0) and s_curve(0.0) == 0.0
    assert abs(s_curve(1e6)) <= 1.0


def test_splane_output_eq3():
    k1, k2, e, ed, off = 2.0, 1.5, 0.3, -0.1, 0.05
    expect = 2.0 / (1.0 + math.exp(-k1 * e - k2 * ed)) - 1.0 + off
    assert splane_output(e, ed, k1, k2, off) == pytest.approx(expect)
    with pytest.raises(ValueError):
        splane_output(0.1, 0.1, -1.0, 1.0)


def test_offset_law_integrates_errors_in_its_band_and_is_bounded():
    # Error inside the band: integrates rate * e * dt (the law takes no error rate: a moving
    # reference is never steady, and a weight change during it must still be learnt).
    assert splane_offset_update(0.1, 0.2, 0.3, 0.5, 0.5, 0.25, 1.0) == pytest.approx(0.1 + 0.5 * 0.2 * 0.5)
    # A large error (outside the band, where the surface saturates): frozen.
    assert splane_offset_update(0.1, 0.9, 0.3, 0.5, 0.5, 0.25, 1.0) == 0.1
    # Anti-windup: output saturated in the direction of the update -> frozen.
    assert splane_offset_update(0.1, 0.2, 1.0, 0.5, 0.5, 0.25, 1.0) == 0.1
    assert splane_offset_update(0.1, -0.2, 1.0, 0.5, 0.5, 0.25, 1.0) < 0.1
    # Bounded.
    off = 0.0
    for _ in range(10_000):
        off = splane_offset_update(off, 0.2, 0.0, 5.0, 0.5, 0.25, 0.4)
    assert off == pytest.approx(0.4)


def test_integral_gate_holds_the_offset_and_the_integral_while_the_error_closes_fast():
    """The gate (conditional integration, D3): with T_g = 10 s, an error of 0.2 closing at
    0.05 /s (it would vanish in 4 s by the feedback alone) does not integrate, one closing at
    0.01 /s (20 s) or growing does; the S-plane's offset and the PID's integral the same."""
    args = (0.1, 0.2, 0.3, 0.5, 0.5, 0.25, 1.0)
    assert splane_offset_update(*args, e_dot_n=-0.05, gate_time=10.0) == 0.1
    assert splane_offset_update(*args, e_dot_n=-0.01, gate_time=10.0) == pytest.approx(0.15)
    assert splane_offset_update(*args, e_dot_n=0.05, gate_time=10.0) == pytest.approx(0.15)
    assert splane_offset_update(*args, e_dot_n=-0.05) == pytest.approx(0.15)  # no gate
    for rate, grows in ((-0.05, False), (-0.01, True), (0.05, True)):
        _, i = pid_output(0.2, rate, 1.0, 1.0, 2.0, 0.0, 0.5, integral_gate=10.0)
        assert i == (pytest.approx(1.2) if grows else 1.0)
    # the same on the other side of the target
    assert splane_offset_update(0.1, -0.2, 0.3, 0.5, 0.5, 0.25, 1.0, e_dot_n=0.05, gate_time=10.0) == 0.1
    with pytest.raises(ValueError):
        splane_offset_update(*args, gate_time=-1.0)


def test_msc_output_eq4_and_speed_compensation():
    s, g, ks, a, un = 0.7, 31.0, 100.0, 0.8, 0.5
    assert msc_output(s, g, ks, a, un) == pytest.approx(g + ks * math.exp(a * un * un) * math.tanh(s / 2))
    # The speed factor raises the gain with speed; alpha = 0 removes it.
    assert msc_output(0.5, 0.0, 100, 5.0, 0.8) > msc_output(0.5, 0.0, 100, 5.0, 0.2)
    assert msc_output(0.5, 0.0, 100, 0.0, 0.8) == msc_output(0.5, 0.0, 100, 0.0, 0.2)
    # A positive error (s > 0) asks for a positive force: the sign converges.
    assert msc_output(1.0, 0.0, 100, 0.8, 0.3) > 0.0
    with pytest.raises(ValueError):
        msc_output(0.1, 0.0, -1.0, 0.8, 0.3)


def test_surge_accumulation_sums_and_stays_bounded():
    f = 0.0
    for _ in range(4):
        f = surge_accumulate(f, 100.0, 0.5, 0.5, 10.0)
    assert f == pytest.approx(4 * 100 * 0.5 * 0.5 / 10.0)
    for _ in range(10_000):
        f = surge_accumulate(f, 100.0, 1.0, 0.5, 10.0, -60.0, 80.0)
    assert f == 80.0
    for _ in range(10_000):
        f = surge_accumulate(f, 100.0, -1.0, 0.5, 10.0, -60.0, 80.0)
    assert f == -60.0


def test_pid_anti_windup():
    # Unsaturated: P + I + D with the integral term (ki int e) updated first.
    f, i = pid_output(1.0, 0.5, 0.0, 10.0, 2.0, 4.0, 0.5)
    assert i == pytest.approx(2.0 * 0.5) and f == pytest.approx(10 + 2 * 0.5 + 4 * 0.5)
    # Bumpless retuning: the stored term is ki int e, so a new ki changes no output now.
    f_a, _ = pid_output(0.0, 0.0, i, 10.0, 2.0, 4.0, 0.5)
    f_b, _ = pid_output(0.0, 0.0, i, 10.0, 7.0, 4.0, 0.5)
    assert f_a == f_b == pytest.approx(i)
    # P + D saturated in the direction of the error: bounded to the output range as the
    # S-plane's Ks h(s) is, and the integral does not grow (it adds to the bounded part).
    f, i2 = pid_output(100.0, 0.0, 3.0, 10.0, 2.0, 0.0, 0.5, -100.0, 100.0)
    assert f == 103.0 and i2 == 3.0
    f, i2 = pid_output(-100.0, -50.0, 3.0, 10.0, 2.0, 4.0, 0.5, -100.0, 100.0)
    assert f == -97.0 and i2 == 3.0
    # Outside the integration band: frozen.
    _, i3 = pid_output(2.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.5, integral_band=1.0)
    assert i3 == 1.0
    # Integral contribution bounded by integral_limit.
    i = 0.0
    for _ in range(10_000):
        _, i = pid_output(0.5, 0.0, i, 0.0, 2.0, 0.0, 0.5, -1e9, 1e9, integral_limit=30.0)
    assert i == pytest.approx(30.0)


@settings(max_examples=200, deadline=None)
@given(finite, finite, st.floats(-1e3, 1e3), st.floats(0, 1e3), st.floats(0, 1e3), st.floats(0, 1e3))
def test_pid_output_is_finite_and_limited(e, ed, integral, kp, ki, kd):
    f, i = pid_output(e, ed, integral, kp, ki, kd, 0.5, -150.0, 150.0, 100.0)
    assert math.isfinite(f) and math.isfinite(i) and abs(f - i) <= 150.0 * (1 + 1e-12)
