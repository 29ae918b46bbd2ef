"""Known-answer and property tests of hybridauv.analysis.metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridauv.analysis import metrics as m

PERIOD = 300.0  # s, the paper's sinusoid period
T_GRID = np.arange(0.0, 600.0 + 0.25, 0.5)  # s, two periods at the 0.5 s control period


def _sine(t, amplitude=1.0, delay=0.0, offset=0.0, period=PERIOD):
    return offset + amplitude * np.sin(2.0 * np.pi * (t - delay) / period)


def _second_order_step(t, zeta, wn):
    """Unit-step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), 0 < zeta < 1."""
    wd = wn * math.sqrt(1.0 - zeta**2)
    phi = math.acos(zeta)
    return 1.0 - np.exp(-zeta * wn * t) * np.sin(wd * t + phi) / math.sqrt(1.0 - zeta**2)


# ---------------------------------------------------------------- sinusoid lag
def test_lag_of_sinusoid_delayed_7s():
    ref = _sine(T_GRID, amplitude=1.0, offset=1.0)
    res = _sine(T_GRID, amplitude=1.0, offset=1.0, delay=7.0)
    out = m.sinusoid_lag(T_GRID, ref, res, PERIOD)
    assert abs(out.lag - 7.0) < 0.05
    assert abs(out.amplitude_ratio - 1.0) < 1e-6
    assert out.response_fit_fraction > 0.999


def test_lead_gives_negative_lag():
    ref = _sine(T_GRID)
    res = _sine(T_GRID, delay=-12.0)
    assert m.sinusoid_lag(T_GRID, ref, res, PERIOD).lag == pytest.approx(-12.0, abs=0.05)


def test_amplitude_ratio_of_scaled_sinusoid():
    ref = _sine(T_GRID, amplitude=5.0, offset=10.0)
    res = _sine(T_GRID, amplitude=3.5, offset=9.0, delay=20.0)
    out = m.sinusoid_lag(T_GRID, ref, res, PERIOD)
    assert out.amplitude_ratio == pytest.approx(0.7, rel=1e-6)
    assert out.reference_amplitude == pytest.approx(5.0, rel=1e-6)
    assert out.lag == pytest.approx(20.0, abs=0.05)


def test_lag_with_noise_and_harmonic():
    rng = np.random.default_rng(1)
    ref = _sine(T_GRID)
    res = (_sine(T_GRID, amplitude=0.8, delay=15.0)
           + 0.1 * np.sin(2 * np.pi * 5 * T_GRID / PERIOD)
           + 0.02 * rng.standard_normal(T_GRID.size))
    out = m.sinusoid_lag(T_GRID, ref, res, PERIOD)
    assert out.lag == pytest.approx(15.0, abs=0.5)
    assert out.amplitude_ratio == pytest.approx(0.8, rel=0.02)


def test_lag_rejects_short_record_and_flat_reference():
    t = np.arange(0.0, 100.0, 0.5)
    with pytest.raises(ValueError, match="span at least one period"):
        m.sinusoid_lag(t, _sine(t), _sine(t), PERIOD)
    with pytest.raises(ValueError, match="no component at the fundamental"):
        m.sinusoid_lag(T_GRID, np.full(T_GRID.size, 2.0), _sine(T_GRID), PERIOD)
    with pytest.raises(ValueError, match="period must be > 0"):
        m.sinusoid_lag(T_GRID, _sine(T_GRID), _sine(T_GRID), -1.0)


@settings(max_examples=40, deadline=None)
@given(
    delay=st.floats(-0.45 * PERIOD, 0.45 * PERIOD),
    scale=st.floats(0.01, 100.0),
    offset=st.floats(-50.0, 50.0),
)
def test_lag_recovered_and_invariant_to_amplitude_scaling(delay, scale, offset):
    ref = _sine(T_GRID, amplitude=2.0)
    res = _sine(T_GRID, amplitude=1.3, delay=delay)
    base = m.sinusoid_lag(T_GRID, ref, res, PERIOD)
    scaled = m.sinusoid_lag(T_GRID, ref, scale * res + offset, PERIOD)
    assert base.lag == pytest.approx(delay, abs=0.05)
    assert scaled.lag == pytest.approx(base.lag, abs=1e-6)
    assert scaled.amplitude_ratio == pytest.approx(scale * base.amplitude_ratio, rel=1e-9)
    assert -PERIOD / 2 < base.lag <= PERIOD / 2


# ---------------------------------------------------------------- step metrics
@pytest.mark.parametrize("zeta", [0.2, 0.4, 0.6])
def test_second_order_overshoot_and_settling(zeta):
    wn = 0.3  # rad/s
    t = np.arange(0.0, 120.0, 0.01)
    initial, target = 2.0, 7.0  # e.g. a depth step 2 m -> 7 m
    y = initial + (target - initial) * _second_order_step(t, zeta, wn)
    out = m.step_metrics(t, y, initial, target, band=0.05)

    expected = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta**2))
    assert out.overshoot == pytest.approx(expected, rel=0.01)

    # Settling per the definition: inside the band from settling_time on, outside just
    # before it (within one sample).
    tol = 0.05 * abs(target - initial)
    ts = out.settling_time
    assert 0.0 < ts < t[-1]
    assert np.all(np.abs(y[t >= ts] - target) <= tol + 1e-12)
    before = (t < ts) & (t >= ts - 0.01 - 1e-9)
    assert np.any(np.abs(y[before] - target) > tol)
    # Envelope bound: the envelope enters the band at ln(1/(band*sqrt(1-z^2)))/(z wn),
    # after which the response cannot leave it.
    t_env = math.log(1.0 / (0.05 * math.sqrt(1.0 - zeta**2))) / (zeta * wn)
    assert ts <= t_env + 1e-9
    assert abs(out.steady_state_error) < 1e-3


def test_second_order_settling_matches_dense_sampling():
    zeta, wn = 0.3, 0.5
    coarse = np.arange(0.0, 80.0, 0.05)
    dense = np.arange(0.0, 80.0, 0.001)
    s_c = m.step_metrics(coarse, _second_order_step(coarse, zeta, wn), 0.0, 1.0)
    s_d = m.step_metrics(dense, _second_order_step(dense, zeta, wn), 0.0, 1.0)
    assert s_c.settling_time == pytest.approx(s_d.settling_time, abs=0.01)
    assert s_c.rise_time == pytest.approx(s_d.rise_time, abs=0.01)


def test_first_order_step_known_times():
    tau = 4.0
    t = np.arange(0.0, 100.0, 0.01)
    y = 3.0 - 2.0 * (1.0 - np.exp(-t / tau))  # downward step 3 -> 1
    out = m.step_metrics(t, y, 3.0, 1.0, band=0.05)
    assert out.overshoot == 0.0
    assert out.rise_time == pytest.approx(tau * math.log(9.0), abs=1e-3)
    assert out.settling_time == pytest.approx(tau * math.log(20.0), abs=1e-3)
    assert out.steady_state_error == pytest.approx(0.0, abs=1e-6)


def test_step_never_settles_and_steady_state_error():
    t = np.arange(0.0, 50.0, 0.1)
    y = 0.8 * (1.0 - np.exp(-t))  # stalls at 80 % of a unit step
    out = m.step_metrics(t, y, 0.0, 1.0)
    assert math.isnan(out.settling_time)
    assert math.isnan(out.rise_time)
    assert out.steady_state_error == pytest.approx(0.2, abs=1e-6)


def test_step_time_offset():
    t = np.arange(0.0, 100.0, 0.01)
    y = np.where(t < 10.0, 0.0, 1.0 - np.exp(-(t - 10.0) / 2.0))
    out = m.step_metrics(t, y, 0.0, 1.0, t_step=10.0)
    assert out.settling_time == pytest.approx(2.0 * math.log(20.0), abs=1e-3)


def test_step_rejects_bad_input():
    t = np.arange(0.0, 10.0, 0.1)
    with pytest.raises(ValueError, match="target must differ from initial"):
        m.step_metrics(t, t, 1.0, 1.0)
    with pytest.raises(ValueError, match="band must be in"):
        m.step_metrics(t, t, 0.0, 1.0, band=0.0)


# ---------------------------------------------------------------- IAE / RMS / max
def test_iae_rms_max_of_constant_error():
    t = np.linspace(0.0, 40.0, 81)
    e = np.full(t.size, -0.25)
    assert m.iae(t, e) == pytest.approx(10.0, rel=1e-12)
    assert m.rms(e) == pytest.approx(0.25)
    assert m.rms(e, t) == pytest.approx(0.25)
    assert m.max_abs(e) == pytest.approx(0.25)
    # t_start between samples: interpolated, so exactly 0.25 * (40 - 10.2)
    assert m.iae(t, e, t_start=10.2) == pytest.approx(0.25 * 29.8, rel=1e-12)


def test_t_start_skips_transient():
    t = np.linspace(0.0, 100.0, 1001)
    e = np.where(t < 20.0, 5.0, 0.1)
    assert m.max_abs(e, t, t_start=30.0) == pytest.approx(0.1)
    assert m.iae(t, e, t_start=30.0) == pytest.approx(7.0)
    assert m.rms(e, t, t_start=30.0) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="t_start needs the time vector"):
        m.rms(e, t_start=3.0)


def test_iae_of_sinusoid():
    t = np.linspace(0.0, 300.0, 30001)
    e = 2.0 * np.sin(2.0 * np.pi * t / 100.0)
    # mean |sin| = 2/pi over whole periods
    assert m.iae(t, e) == pytest.approx(2.0 * 300.0 * 2.0 / np.pi, rel=1e-4)
    assert m.rms(e) == pytest.approx(2.0 / math.sqrt(2.0), rel=1e-3)


_errors = st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=60)


@settings(max_examples=60, deadline=None)
@given(e=_errors, k=st.floats(-1e2, 1e2))
def test_iae_nonnegative_and_scales_linearly(e, k):
    e = np.asarray(e)
    t = np.cumsum(np.linspace(0.1, 1.0, e.size))
    base = m.iae(t, e)
    assert base >= 0.0
    assert m.iae(t, k * e) == pytest.approx(abs(k) * base, rel=1e-9, abs=1e-9)
    assert m.rms(k * e) == pytest.approx(abs(k) * m.rms(e), rel=1e-9, abs=1e-12)
    assert m.max_abs(e) >= m.rms(e) - 1e-9


# ---------------------------------------------------------------- oscillation power
def test_oscillation_power_known_fraction():
    t = np.arange(0.0, 600.0, 0.5)  # 1200 samples, whole periods of both tones
    low = 3.0 * np.sin(2 * np.pi * t / 300.0)  # 1/300 Hz
    high = 1.0 * np.cos(2 * np.pi * t / 20.0)  # 1/20 Hz
    e = 4.0 + low + high
    expected = 1.0 / (9.0 + 1.0)  # power ~ amplitude^2
    frac = m.oscillation_power(t, e, 2.0 / 300.0)
    assert frac == pytest.approx(expected, rel=1e-9)
    assert m.oscillation_power(t, e, 2.0 / 300.0, window="hann") == pytest.approx(
        expected, rel=1e-3)
    assert m.oscillation_power(t, e, 0.1) == pytest.approx(0.0, abs=1e-12)
    assert m.oscillation_power(t, np.full(t.size, 3.0), 0.01) == 0.0


def test_oscillation_power_rejects_nonuniform():
    t = np.array([0.0, 0.5, 1.0, 1.6, 2.0, 2.5])
    with pytest.raises(ValueError, match="uniformly sampled"):
        m.oscillation_power(t, np.sin(t), 0.1)


@settings(max_examples=40, deadline=None)
@given(e=st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=64),
       f=st.floats(0.0, 2.0))
def test_oscillation_power_is_a_fraction(e, f):
    t = np.arange(len(e)) * 0.25
    frac = m.oscillation_power(t, np.asarray(e), f)
    assert 0.0 <= frac <= 1.0 + 1e-12


# ---------------------------------------------------------------- oscillation RMS
def test_oscillation_rms_known_ripple_on_a_slow_error():
    # A 0.5 m error at the reference frequency (below the cut-off) carrying a 2 cm ripple
    # whose period (17.3 s) does not fit the record a whole number of times.
    t = np.arange(0.0, 600.0, 0.5)
    slow = 0.5 * np.sin(2 * np.pi * t / 300.0 + 0.3)
    ripple = 0.02 * np.sin(2 * np.pi * t / 17.3 + 1.0)
    cutoff = 2.0 / 300.0
    assert m.oscillation_rms(t, 3.0 + slow + ripple, cutoff) == pytest.approx(0.02 / math.sqrt(2), rel=0.03)
    assert m.oscillation_rms(t, 3.0 + slow, cutoff) < 1e-3 * 0.5
    # A slow sinusoid whose ends do not meet (1.33 cycles) plus a drift: ~0.5 % leaks.
    odd = 0.5 * np.sin(2 * np.pi * t / 450.0 + 0.3) + 0.2 * t / 600.0
    assert m.oscillation_rms(t, odd, 2.0 / 450.0) < 0.01 * 0.5
    hp = m.high_pass(t, slow + ripple, cutoff)
    mid = (t > 60) & (t < 540)  # away from the ends, the high-pass returns the ripple itself
    assert np.max(np.abs(hp[mid] - ripple[mid])) < 0.1 * 0.02


def test_oscillation_rms_ripple_after_a_transient():
    # A descent-like decaying error (5 m, 30 s) with a 1 cm, 10 s ripple: the record's
    # ends do not meet, and the transient must not count as oscillation.
    t = np.arange(0.0, 600.0, 0.5)
    ripple = 0.01 * np.sin(2 * np.pi * t / 10.0)
    e = 5.0 * np.exp(-t / 120.0) + ripple
    assert m.oscillation_rms(t, e, 0.02) == pytest.approx(0.01 / math.sqrt(2), rel=0.1)


def test_oscillation_rms_measures_size_the_power_fraction_does_not():
    t = np.arange(0.0, 600.0, 0.5)
    e = 0.1 * np.sin(2 * np.pi * t / 300.0) + 0.01 * np.sin(2 * np.pi * t / 12.0)
    f = 2.0 / 300.0
    assert m.oscillation_power(t, 100.0 * e, f) == pytest.approx(m.oscillation_power(t, e, f), rel=1e-9)
    assert m.oscillation_rms(t, 100.0 * e, f) == pytest.approx(100.0 * m.oscillation_rms(t, e, f), rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(e=st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=64), f=st.floats(0.0, 2.0))
def test_oscillation_rms_bounded_by_the_rms_about_the_mean(e, f):
    t = np.arange(len(e)) * 0.25
    x = np.asarray(e)
    osc = m.oscillation_rms(t, x, f)
    assert 0.0 <= osc <= m.rms(x - np.mean(x)) * (1 + 1e-9) + 1e-9


def test_periodic_rms_measures_a_forced_oscillation():
    # Depth under a 300 s speed sinusoid: a 3 cm wobble at the period and a 1 cm second
    # harmonic, on a settling drift and an offset; plus a 17.3 s ripple it must not count.
    t = np.arange(150.0, 600.0, 0.5)
    forced = 0.03 * np.sin(2 * np.pi * t / 300.0 + 0.4) + 0.01 * np.cos(2 * np.pi * t / 150.0)
    e = 0.2 + 0.0004 * t + forced
    expected = math.sqrt(np.mean(forced ** 2))  # 1.5 periods: not exactly the whole-period a / sqrt(2)
    assert m.periodic_rms(t, e, 300.0) == pytest.approx(expected, rel=1e-9)
    ripple = 0.02 * np.sin(2 * np.pi * t / 17.3)
    assert m.periodic_rms(t, e + ripple, 300.0) == pytest.approx(expected, rel=0.05)
    assert m.periodic_rms(t, 0.2 + 0.0004 * t, 300.0) < 1e-12
    with pytest.raises(ValueError, match="harmonics must be an integer"):
        m.periodic_rms(t, e, 300.0, harmonics=0)


def test_direction_rms_separates_rise_and_fall():
    t = np.arange(0.0, 600.0, 0.5)
    ref = np.sin(2 * np.pi * t / 300.0)
    falling = np.gradient(ref, t) < 0
    e = np.where(falling, 0.3, -0.1)
    assert m.direction_rms(t, ref, e, -1) == pytest.approx(0.3)
    assert m.direction_rms(t, ref, e, 1) == pytest.approx(0.1)
    assert math.isnan(m.direction_rms(t, np.ones_like(t), e, 1))
    with pytest.raises(ValueError, match="direction must be 1"):
        m.direction_rms(t, ref, e, 0)


# ---------------------------------------------------------------- actuator activity
def test_reversal_count_zigzag():
    zigzag = np.array([0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0])  # 5 reversals
    assert m.reversal_count(zigzag, 0.0) == 5
    assert m.reversal_count(zigzag, 0.5) == 5
    assert m.reversal_count(zigzag, 1.0) == 0  # moves not larger than the deadband
    # A move back by exactly the deadband is not a reversal (strict inequality).
    assert m.reversal_count(np.array([0.0, 2.0, 1.0, 3.0]), 1.0) == 0
    assert m.reversal_count(np.array([0.0, 2.0, 0.9, 3.0]), 1.0) == 2
    ramp = np.arange(0.0, 10.0, 1.0)
    assert m.reversal_count(ramp) == 0
    assert m.reversal_count(np.repeat(ramp, 3)) == 0  # flat steps are not reversals
    assert m.reversal_count(np.array([0.0, 1.0, 1.0, 0.5, 0.5, 2.0])) == 2
    # Chatter on a slow ramp: steps of +0.5 / -0.3 alternate. Every interior sample is
    # a reversal without a deadband; none with a deadband wider than the 0.3 m backs.
    k = np.arange(20)
    chatter = 0.1 * k + 0.2 * (-1.0) ** k
    assert m.reversal_count(chatter, 0.0) == 18
    assert m.reversal_count(chatter, 0.35) == 0
    assert m.reversal_count(chatter, 0.25) == 18


def test_reversal_count_hysteresis_accumulates_slow_return():
    # Falls by 0.3 three times (0.9 in total) after a rise: one reversal at deadband 0.5.
    x = np.array([0.0, 2.0, 1.7, 1.8, 1.5, 1.6, 1.1, 3.0])
    assert m.reversal_count(x, 0.5) == 2
    assert m.reversal_count(x, 0.0) == 6


@settings(max_examples=60, deadline=None)
@given(x=st.lists(st.floats(-100, 100), min_size=1, max_size=80),
       d1=st.floats(0.0, 50.0), d2=st.floats(0.0, 50.0))
def test_reversal_count_monotone_in_deadband(x, d1, d2):
    x = np.asarray(x)
    lo, hi = min(d1, d2), max(d1, d2)
    assert m.reversal_count(x, hi) <= m.reversal_count(x, lo)
    assert m.reversal_count(np.sort(x), lo) == 0
    assert m.reversal_count(x, 0.0) <= max(x.size - 2, 0)


def test_total_variation_and_squared_integral():
    x = np.array([0.0, 2.0, -1.0, -1.0, 3.0])
    assert m.total_variation(x) == pytest.approx(9.0)
    t = np.linspace(0.0, 10.0, 101)
    assert m.squared_integral(t, np.full(t.size, 3.0)) == pytest.approx(90.0)
    assert m.squared_integral(t, t) == pytest.approx(1000.0 / 3.0, rel=1e-3)


# ---------------------------------------------------------------- angles
def test_angle_error_wraps():
    assert m.angle_error(math.radians(350), math.radians(10)) == pytest.approx(
        math.radians(-20))
    assert m.angle_error(math.radians(10), math.radians(350)) == pytest.approx(
        math.radians(20))
    assert m.angle_error(math.pi, 0.0) == pytest.approx(math.pi)
    assert m.angle_error(-math.pi, 0.0) == pytest.approx(math.pi)
    assert m.angle_error(0.0, 0.0) == 0.0
    # Just above pi (the float after pi is above the real pi): the result is in (-pi, pi],
    # at the -pi end; congruent to the input.
    r = m.angle_error(np.nextafter(math.pi, 4.0), 0.0)
    assert -math.pi < r <= math.pi and abs(abs(r) - math.pi) < 1e-12
    out = m.angle_error(np.array([0.0, 3 * math.pi, -7.0]), 0.0)
    assert out == pytest.approx([0.0, math.pi, -7.0 + 2 * math.pi])


@settings(max_examples=100, deadline=None)
@given(a=st.floats(-1e3, 1e3), b=st.floats(-1e3, 1e3))
def test_angle_error_range_and_congruence(a, b):
    d = m.angle_error(a, b)
    assert -math.pi < d <= math.pi
    k = (a - b - d) / (2 * math.pi)
    assert abs(k - round(k)) < 1e-9


# ---------------------------------------------------------------- validation
def test_validation_messages():
    t = np.array([0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="same length as t"):
        m.iae(t, [1.0, 2.0])
    with pytest.raises(ValueError, match="strictly increasing"):
        m.iae([0.0, 1.0, 1.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"error must be finite, got error\[1\] = nan"):
        m.iae(t, [1.0, np.nan, 3.0])
    with pytest.raises(ValueError, match="t must be finite"):
        m.squared_integral([0.0, np.inf, 3.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="1-D"):
        m.rms(np.ones((2, 2)))
    with pytest.raises(ValueError, match="deadband must be >= 0"):
        m.reversal_count([0.0, 1.0, 0.0], -1.0)


# ---------------------------------------------------------------- summary
def test_tracking_metrics_sinusoid():
    ref = _sine(T_GRID, amplitude=1.0, offset=1.0)  # speed 0..2 m/s
    res = _sine(T_GRID, amplitude=0.8, offset=1.0, delay=10.0)
    out = m.tracking_metrics(T_GRID, ref, res, period=PERIOD)
    assert set(out) == {"iae", "rms_error", "max_abs_error", "lag", "amplitude_ratio",
                        "oscillation_fraction", "oscillation_rms", "rms_error_rising", "rms_error_falling"}
    assert set(out) <= set(m.METRIC_UNITS)
    assert out["lag"] == pytest.approx(10.0, abs=0.05)
    assert out["amplitude_ratio"] == pytest.approx(0.8, rel=1e-6)
    # The error is itself a 1/300 Hz sinusoid; only leakage (1201 samples, not whole
    # periods) puts power above 2/300 Hz.
    assert out["oscillation_fraction"] < 1e-4
    assert all(isinstance(v, float) for v in out.values())


def test_tracking_metrics_heading_step_with_wrap():
    t = np.arange(0.0, 200.0, 0.5)
    target = math.radians(45.0)
    psi = target * (1.0 - np.exp(-t / 10.0))
    ref = np.full(t.size, target)
    # Shift both by a multiple of 2 pi and wrap: errors must not jump by 2 pi.
    wrap = np.mod(psi + 3.0, 2 * np.pi) - np.pi
    ref_w = np.mod(ref + 3.0, 2 * np.pi) - np.pi
    out = m.tracking_metrics(t, ref_w, wrap, angle=True)
    plain = m.tracking_metrics(t, ref, psi)
    assert out["iae"] == pytest.approx(plain["iae"], rel=1e-9)
    assert out["max_abs_error"] == pytest.approx(target, rel=1e-9)
    stepped = m.tracking_metrics(t, ref, psi, angle=True, step=(0.0, target))
    assert stepped["settling_time"] == pytest.approx(10.0 * math.log(20.0), abs=0.05)
    assert stepped["overshoot"] == 0.0
