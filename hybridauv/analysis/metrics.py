"""Tracking, step-response and actuator-activity metrics on sampled signals.

All functions take plain numpy arrays: a time vector ``t`` of shape (n,) in s, strictly
increasing and finite, and signals of shape (n,) in the unit of the quantity they carry
(m, m/s, rad, rpm, N, ...). They are pure functions (no state, no side effects) written
with vectorised numpy; none of them sits in a simulation loop.

Conventions
-----------
* Tracking error is ``error = reference - response`` (the control error). For angles
  (``angle=True``) it is wrapped into (-pi, pi] by :func:`angle_error`.
* A positive lag means the response lags (comes later than) the reference.
* Bad input raises :class:`ValueError` with a message naming the argument, the bad value
  and the rule it breaks.

These metrics turn the paper's qualitative claims (section 3: "tracks faster", "lags",
"oscillates", "settles faster") into numbers; the paper itself gives no metric
definitions, so the definitions here are the conventional control-engineering ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

import numpy as np

from ..core.frames import wrap_to_pi

__all__ = [
    "LagResult",
    "StepMetrics",
    "METRIC_UNITS",
    "iae",
    "rms",
    "max_abs",
    "sinusoid_lag",
    "step_metrics",
    "oscillation_power",
    "high_pass",
    "oscillation_rms",
    "direction_rms",
    "periodic_rms",
    "reversal_count",
    "total_variation",
    "squared_integral",
    "angle_error",
    "tracking_metrics",
]

#: Relative tolerance on the sample interval for data to count as uniformly sampled.
UNIFORM_SAMPLING_RTOL = 1e-6


# --------------------------------------------------------------------------- validation
def _as_time(t) -> np.ndarray:
    """Validate a time vector: 1-D, at least 2 samples, finite, strictly increasing."""
    arr = np.asarray(t, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"t must be a 1-D array of times in s, got shape {arr.shape}")
    if arr.size < 2:
        raise ValueError(f"t must have at least 2 samples, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        k = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueError(f"t must be finite, got t[{k}] = {float(arr[k])!r}")
    dt = np.diff(arr)
    if np.any(dt <= 0.0):
        k = int(np.flatnonzero(dt <= 0.0)[0])
        raise ValueError(
            "t must be strictly increasing, got "
            f"t[{k}] = {float(arr[k])!r} followed by t[{k + 1}] = {float(arr[k + 1])!r}"
        )
    return arr


def _as_signal(x, name: str, n: int | None = None) -> np.ndarray:
    """Validate a signal: 1-D, finite, non-empty, and of length ``n`` when given."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if n is not None and arr.size != n:
        raise ValueError(
            f"{name} must have the same length as t ({n} samples), got {arr.size}"
        )
    if not np.all(np.isfinite(arr)):
        k = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueError(f"{name} must be finite, got {name}[{k}] = {float(arr[k])!r}")
    return arr


def _as_finite_scalar(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _as_positive(value, name: str) -> float:
    v = _as_finite_scalar(value, name)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def _window_from(t: np.ndarray, x: np.ndarray, t_start: float | None):
    """Restrict ``(t, x)`` to ``t >= t_start``, inserting an interpolated sample at t_start.

    Returns the restricted time and signal arrays (at least 2 samples).
    """
    if t_start is None:
        return t, x
    ts = _as_finite_scalar(t_start, "t_start")
    if ts <= t[0]:
        return t, x
    if ts >= t[-1]:
        raise ValueError(
            f"t_start must be before the last sample t[-1] = {t[-1]!r}, got {t_start!r}"
        )
    k = int(np.searchsorted(t, ts, side="left"))  # first index with t[k] >= ts
    if t[k] == ts:
        return t[k:], x[k:]
    x0 = np.interp(ts, t, x)
    return np.concatenate(([ts], t[k:])), np.concatenate(([x0], x[k:]))


def _check_uniform(t: np.ndarray) -> float:
    """Return the sample interval of uniformly sampled ``t`` (s); raise otherwise."""
    dt = np.diff(t)
    dt_mean = (t[-1] - t[0]) / (t.size - 1)
    worst = float(np.max(np.abs(dt - dt_mean)))
    if worst > UNIFORM_SAMPLING_RTOL * dt_mean:
        k = int(np.argmax(np.abs(dt - dt_mean)))
        raise ValueError(
            "t must be uniformly sampled for an FFT: mean interval "
            f"{dt_mean!r} s but t[{k + 1}] - t[{k}] = {dt[k]!r} s (relative deviation "
            f"{worst / dt_mean:.3g} > {UNIFORM_SAMPLING_RTOL:g}); resample onto a "
            "uniform grid first"
        )
    return dt_mean


# --------------------------------------------------------------------------- basic errors
def angle_error(a, b):
    """Wrapped angle difference ``a - b`` in (-pi, pi].

    Parameters
    ----------
    a, b : float or array_like
        Angles, rad (any frame, both in the same one). Broadcast against each other.

    Returns
    -------
    float or numpy.ndarray
        ``a - b`` reduced modulo 2*pi into (-pi, pi], rad. A difference of exactly
        +-pi maps to +pi.
    """
    w = wrap_to_pi(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64))
    if np.ndim(w) == 0:
        return float(w)
    return w


def iae(t, error, *, t_start: float | None = None) -> float:
    """Integral of the absolute error, by the trapezoidal rule.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing.
    error : array_like, shape (n,)
        Error signal, in the unit of the tracked quantity (e.g. m, m/s, rad).
    t_start : float, optional
        Integrate only over ``[t_start, t[-1]]``, s (to skip an initial transient). The
        error at ``t_start`` is linearly interpolated. Default: from ``t[0]``.

    Returns
    -------
    float
        ``int |error| dt``, in (error unit) * s; >= 0.

    Notes
    -----
    The trapezoidal rule is applied to ``|error|`` sample by sample; when the error
    changes sign between two samples the area is slightly overestimated (by at most the
    triangle that the zero crossing cuts off).
    """
    t = _as_time(t)
    e = _as_signal(error, "error", t.size)
    tw, ew = _window_from(t, e, t_start)
    return float(np.trapezoid(np.abs(ew), tw))


def rms(error, t=None, *, t_start: float | None = None) -> float:
    """Root-mean-square of an error signal.

    Parameters
    ----------
    error : array_like, shape (n,)
        Error signal, in the unit of the tracked quantity.
    t : array_like, shape (n,), optional
        Sample times, s. Without ``t`` the RMS is over the samples,
        ``sqrt(mean(error**2))``. With ``t`` it is time weighted,
        ``sqrt(int error**2 dt / T)`` (trapezoidal rule), which is right for
        non-uniform sampling.
    t_start : float, optional
        Use only ``t >= t_start`` (s); requires ``t``.

    Returns
    -------
    float
        RMS error, in the error's unit; >= 0.
    """
    if t is None:
        if t_start is not None:
            raise ValueError("t_start needs the time vector t, but t was not given")
        e = _as_signal(error, "error")
        return float(np.sqrt(np.mean(e * e)))
    t = _as_time(t)
    e = _as_signal(error, "error", t.size)
    tw, ew = _window_from(t, e, t_start)
    return float(np.sqrt(np.trapezoid(ew * ew, tw) / (tw[-1] - tw[0])))


def max_abs(error, t=None, *, t_start: float | None = None) -> float:
    """Largest absolute error.

    Parameters
    ----------
    error : array_like, shape (n,)
        Error signal, in the unit of the tracked quantity.
    t : array_like, shape (n,), optional
        Sample times, s; needed only with ``t_start``.
    t_start : float, optional
        Use only ``t >= t_start`` (s; the value at ``t_start`` is interpolated).

    Returns
    -------
    float
        ``max |error|``, in the error's unit; >= 0.
    """
    if t is None:
        if t_start is not None:
            raise ValueError("t_start needs the time vector t, but t was not given")
        e = _as_signal(error, "error")
        return float(np.max(np.abs(e)))
    t = _as_time(t)
    e = _as_signal(error, "error", t.size)
    _, ew = _window_from(t, e, t_start)
    return float(np.max(np.abs(ew)))


# --------------------------------------------------------------------------- sinusoid lag
@dataclass(frozen=True)
class LagResult:
    """Fundamental-frequency comparison of a response with a sinusoidal reference.

    Attributes
    ----------
    lag : float
        Time lag of the response behind the reference, s, in (-period/2, period/2];
        positive = the response comes later.
    amplitude_ratio : float
        Response amplitude / reference amplitude at the fundamental, dimensionless.
    phase_difference : float
        Reference phase minus response phase, rad, in (-pi, pi]
        (``lag = phase_difference / omega``).
    reference_amplitude : float
        Fitted amplitude of the reference's fundamental, in the signal's unit.
    response_amplitude : float
        Fitted amplitude of the response's fundamental, in the signal's unit.
    response_fit_fraction : float
        Fraction (0..1) of the response's variance about its mean that the fitted
        fundamental explains; small values mean the lag is not meaningful.
    """

    lag: float
    amplitude_ratio: float
    phase_difference: float
    reference_amplitude: float
    response_amplitude: float
    response_fit_fraction: float


def _fit_fundamental(t: np.ndarray, x: np.ndarray, omega: float):
    """Least-squares fit ``x ~ c + a sin(omega t) + b cos(omega t)``.

    Returns amplitude ``A``, phase ``phi`` (``x ~ c + A sin(omega t + phi)``) and the
    fraction of the variance of ``x`` about its mean explained by the sinusoid.
    """
    # Centre time to keep the design matrix well conditioned; shift the phase back.
    t0 = t[0]
    arg = omega * (t - t0)
    design = np.column_stack((np.ones_like(t), np.sin(arg), np.cos(arg)))
    coef, *_ = np.linalg.lstsq(design, x, rcond=None)
    a, b = coef[1], coef[2]
    amplitude = float(np.hypot(a, b))
    phase = float(np.arctan2(b, a) - omega * t0)
    var = float(np.sum((x - np.mean(x)) ** 2))
    resid = x - design @ coef
    explained = 1.0 - float(np.sum(resid * resid)) / var if var > 0.0 else 0.0
    return amplitude, phase, min(max(explained, 0.0), 1.0)


def sinusoid_lag(t, reference, response, period: float) -> LagResult:
    """Lag and amplitude ratio of a response behind a sinusoidal reference.

    Both signals are fitted by least squares with an offset plus the fundamental
    ``a sin(2 pi t / period) + b cos(2 pi t / period)``; the lag is the phase difference
    divided by the angular frequency, wrapped into (-period/2, period/2].

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing; must span at least one period.
    reference : array_like, shape (n,)
        Sinusoidal reference (e.g. speed, m/s; depth, m; heading, rad, unwrapped).
    response : array_like, shape (n,)
        Measured response, same unit as the reference.
    period : float
        Known period of the reference, s.

    Returns
    -------
    LagResult
        Lag (s, positive = response lags), amplitude ratio and fit details.

    Raises
    ------
    ValueError
        On invalid arrays, a non-positive period, a record shorter than one period, or
        a reference with no component at the fundamental.

    Notes
    -----
    A lag is defined only modulo the period; a response lagging by more than half a
    period is reported as leading. The fit uses the whole record, so a start-up
    transient biases it: pass data after the transient (see ``tracking_metrics``'s
    ``t_start``).
    """
    t = _as_time(t)
    ref = _as_signal(reference, "reference", t.size)
    res = _as_signal(response, "response", t.size)
    period = _as_positive(period, "period")
    span = t[-1] - t[0]
    if span < period * (1.0 - 1e-9):
        raise ValueError(
            f"t must span at least one period ({period!r} s) for a lag fit, got a span "
            f"of {span!r} s"
        )
    omega = 2.0 * np.pi / period
    a_ref, p_ref, _ = _fit_fundamental(t, ref, omega)
    a_res, p_res, fit_res = _fit_fundamental(t, res, omega)
    scale = max(float(np.max(np.abs(ref))), 1e-300)
    if a_ref <= 1e-12 * scale:
        raise ValueError(
            "reference has no component at the fundamental frequency 1/period = "
            f"{1.0 / period!r} Hz (fitted amplitude {a_ref!r}); is it a sinusoid of "
            "that period?"
        )
    dphi = angle_error(p_ref, p_res)
    return LagResult(
        lag=float(dphi / omega),
        amplitude_ratio=a_res / a_ref,
        phase_difference=float(dphi),
        reference_amplitude=a_ref,
        response_amplitude=a_res,
        response_fit_fraction=fit_res,
    )


# --------------------------------------------------------------------------- step metrics
@dataclass(frozen=True)
class StepMetrics:
    """Step-response characteristics.

    Attributes
    ----------
    overshoot : float
        Largest excursion beyond the target, as a fraction of the step size
        ``|target - initial|``, >= 0 (0.1 = 10 %).
    settling_time : float
        Time after the step (s) from which the response stays within
        ``band * |step|`` of the target until the end of the record; NaN if the last
        sample is outside the band.
    rise_time : float
        Time (s) from the first 10 % to the first 90 % crossing of the step; NaN if the
        response never reaches 90 %.
    steady_state_error : float
        Mean of ``target - response`` over the last 10 % of the record (by time), in the
        signal's unit, signed.
    """

    overshoot: float
    settling_time: float
    rise_time: float
    steady_state_error: float


def _first_crossing(t: np.ndarray, y: np.ndarray, level: float) -> float:
    """First time a normalised response ``y`` reaches ``level`` (linear interpolation)."""
    idx = np.flatnonzero(y >= level)
    if idx.size == 0:
        return math.nan
    k = int(idx[0])
    if k == 0:
        return float(t[0])
    y0, y1 = y[k - 1], y[k]
    frac = (level - y0) / (y1 - y0)
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def step_metrics(
    t, response, initial: float, target: float, band: float = 0.05,
    *, t_step: float | None = None,
) -> StepMetrics:
    """Overshoot, settling time, rise time and steady-state error of a step response.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing.
    response : array_like, shape (n,)
        Response to a step from ``initial`` to ``target`` (e.g. depth, m).
    initial : float
        Value before the step, in the response's unit.
    target : float
        Commanded value after the step, in the response's unit; must differ from
        ``initial``.
    band : float, default 0.05
        Settling band as a fraction of ``|target - initial|`` (0 < band < 1).
    t_step : float, optional
        Time the step is applied, s; only samples at ``t >= t_step`` are used and the
        times are measured from it. Default ``t[0]``.

    Returns
    -------
    StepMetrics
        Overshoot (fraction), settling time (s), rise time (s), steady-state error.

    Notes
    -----
    The settling instant is interpolated linearly between the last sample outside the
    band and the next sample (inside it), so it lies within one sample interval before
    the first sample of the final in-band stretch. Works for steps in either direction:
    everything is computed on the normalised response ``(response - initial) / step``.
    """
    t = _as_time(t)
    y = _as_signal(response, "response", t.size)
    initial = _as_finite_scalar(initial, "initial")
    target = _as_finite_scalar(target, "target")
    band = _as_finite_scalar(band, "band")
    if not 0.0 < band < 1.0:
        raise ValueError(f"band must be in (0, 1) (a fraction of the step), got {band!r}")
    step = target - initial
    if step == 0.0:
        raise ValueError(f"target must differ from initial for a step, both are {target!r}")
    t0 = float(t[0]) if t_step is None else _as_finite_scalar(t_step, "t_step")
    mask = t >= t0
    if np.count_nonzero(mask) < 2:
        raise ValueError(
            f"t_step = {t_step!r} leaves fewer than 2 samples (t[-1] = {t[-1]!r})"
        )
    t, y = t[mask], y[mask]
    yn = (y - initial) / step  # 0 at initial, 1 at target

    overshoot = max(0.0, float(np.max(yn)) - 1.0)

    outside = np.abs(yn - 1.0) > band
    if outside[-1]:
        settling = math.nan
    elif not np.any(outside):
        settling = 0.0 if t[0] == t0 else float(t[0] - t0)
    else:
        k = int(np.flatnonzero(outside)[-1])  # last sample outside; k + 1 is inside
        d0 = abs(yn[k] - 1.0) - band  # > 0
        d1 = abs(yn[k + 1] - 1.0) - band  # <= 0
        frac = d0 / (d0 - d1) if d0 != d1 else 1.0
        settling = float(t[k] + frac * (t[k + 1] - t[k]) - t0)

    t10 = _first_crossing(t, yn, 0.1)
    t90 = _first_crossing(t, yn, 0.9)
    rise = t90 - t10 if math.isfinite(t90) and math.isfinite(t10) else math.nan

    tail = t >= t[-1] - 0.1 * (t[-1] - t[0])
    sse = float(np.mean(target - y[tail]))
    return StepMetrics(
        overshoot=overshoot, settling_time=settling, rise_time=rise, steady_state_error=sse
    )


# --------------------------------------------------------------------------- oscillation
def oscillation_power(t, error, frequency: float, *, window: str = "rect") -> float:
    """Fraction of an error signal's power above a frequency.

    The mean is removed, the one-sided power spectrum is computed by FFT, and the power
    in bins strictly above ``frequency`` is divided by the total (non-DC) power.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s; must be uniformly sampled (relative jitter <= 1e-6).
    error : array_like, shape (n,)
        Signal to analyse (e.g. depth error, m).
    frequency : float
        Cut-off frequency, Hz, >= 0.
    window : {"rect", "hann"}, default "rect"
        Taper applied before the FFT. ``"hann"`` reduces leakage of a strong
        low-frequency component (not periodic in the record) into high bins.

    Returns
    -------
    float
        Power fraction in [0, 1], dimensionless; 0.0 for a constant signal.

    Raises
    ------
    ValueError
        If ``t`` is not uniformly sampled, or on other invalid input.
    """
    t = _as_time(t)
    e = _as_signal(error, "error", t.size)
    frequency = _as_finite_scalar(frequency, "frequency")
    if frequency < 0.0:
        raise ValueError(f"frequency must be >= 0 Hz, got {frequency!r}")
    if window not in ("rect", "hann"):
        raise ValueError(f"window must be 'rect' or 'hann', got {window!r}")
    dt = _check_uniform(t)
    x = e - np.mean(e)
    # A constant signal (up to rounding of the mean) has no oscillation.
    if float(np.sqrt(np.mean(x * x))) <= 1e-12 * float(np.max(np.abs(e))):
        return 0.0
    if window == "hann":
        x = x * np.hanning(x.size)
    n = x.size
    spec = np.fft.rfft(x)
    power = spec.real ** 2 + spec.imag ** 2
    # One-sided weights (Parseval): interior bins count twice, DC and Nyquist once.
    weight = np.full(power.size, 2.0)
    weight[0] = 0.0  # mean removed; DC excluded from the total
    if n % 2 == 0:
        weight[-1] = 1.0
    power = power * weight
    total = float(np.sum(power))
    if total <= 0.0:
        return 0.0
    freqs = np.fft.rfftfreq(n, d=dt)
    return float(np.sum(power[freqs > frequency]) / total)


#: Degree of the polynomial :func:`high_pass` removes with the slow Fourier terms.
HIGH_PASS_POLYNOMIAL_DEGREE = 3


#: Largest least-squares basis of :func:`high_pass` in one fit, entries (32 MB of float64).
HIGH_PASS_MAX_BASIS = 4_000_000
#: Fewest samples of a segment when a long record is fitted in segments.
HIGH_PASS_MIN_SEGMENT = 2000


def high_pass(t, signal, frequency: float) -> np.ndarray:
    """A signal's content above ``frequency``: the signal minus its least-squares slow part.

    The slow part is fitted over the record ``[t0, t1]`` (length ``T``) on a cubic polynomial
    in time plus the record's Fourier terms ``cos, sin(2 pi k (t - t0) / T)`` for every
    ``k`` with ``k / T <= frequency``. The Fourier terms take the slow periodic content;
    the polynomial takes what a record-periodic basis cannot (a trend, a transient, a slow
    sinusoid whose ends do not meet), which a plain FFT would smear into every bin as an
    end-to-end jump. Content at ``1.5 x frequency`` is kept to ~90 %, at ``2 x`` to ~98 %;
    at or below ``frequency`` it is removed (to ~0.5 % of a slow sinusoid's amplitude).

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing.
    signal : array_like, shape (n,)
        Signal, any unit (e.g. a depth error, m).
    frequency : float
        Cut-off, Hz, >= 0.

    Returns
    -------
    numpy.ndarray, shape (n,)
        The high-passed signal, in the signal's unit. Records of no more samples than
        fitted terms return zeros (nothing is left above the fit).
    """
    t = _as_time(t)
    x = _as_signal(signal, "signal", t.size)
    frequency = _as_finite_scalar(frequency, "frequency")
    if frequency < 0.0:
        raise ValueError(f"frequency must be >= 0 Hz, got {frequency!r}")
    # The basis has (samples x Fourier terms) entries, both growing with the record: a long
    # record (a 24 h mission) is fitted in consecutive segments, each with its own basis of
    # at most HIGH_PASS_MAX_BASIS entries (segments stay many cut-off periods long).
    n_terms = HIGH_PASS_POLYNOMIAL_DEGREE + 1 + 2 * int(frequency * (t[-1] - t[0]) * t.size / (t.size - 1))
    if t.size * n_terms > HIGH_PASS_MAX_BASIS and t.size >= 4 * HIGH_PASS_MIN_SEGMENT:
        pieces = int(min(t.size // HIGH_PASS_MIN_SEGMENT, math.ceil(math.sqrt(t.size * n_terms / HIGH_PASS_MAX_BASIS))))
        bounds = np.linspace(0, t.size, pieces + 1).astype(int)
        return np.concatenate([high_pass(t[a:b], x[a:b], frequency) for a, b in zip(bounds[:-1], bounds[1:])])
    span = (t[-1] - t[0]) * t.size / (t.size - 1)  # the record's period, s
    s = (t - t[0]) / span
    n_fourier = int(math.floor(frequency * span + 1e-9))
    columns = [s ** d for d in range(HIGH_PASS_POLYNOMIAL_DEGREE + 1)]
    for k in range(1, n_fourier + 1):
        columns += [np.cos(2.0 * np.pi * k * s), np.sin(2.0 * np.pi * k * s)]
    if len(columns) >= t.size:
        return np.zeros_like(x)
    basis = np.column_stack(columns)
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return x - basis @ coef


def oscillation_rms(t, error, frequency: float) -> float:
    """RMS of an error's content above ``frequency``: how large an oscillation is.

    Unlike :func:`oscillation_power` (a share of the error's power, blind to its size), this
    is in the error's own unit: a 2 mm ripple on a 2 cm error and a 2 m ripple on a 2 m
    error have the same power fraction, but oscillation RMS 2 mm and 2 m.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing.
    error : array_like, shape (n,)
        Error signal, in the DOF's SI unit (m, m/s, rad).
    frequency : float
        Cut-off, Hz, >= 0 (see :func:`high_pass`).

    Returns
    -------
    float
        ``sqrt(mean(high_pass(error)**2))``, in the error's unit; >= 0. A sinusoid of
        amplitude ``a`` above the cut-off gives ``a / sqrt(2)``; one below it gives ~0.
    """
    hp = high_pass(t, error, frequency)
    return float(np.sqrt(np.mean(hp * hp)))


#: Harmonics of an excitation period that :func:`periodic_rms` counts (1 = the fundamental).
FORCED_HARMONICS = 3


def periodic_rms(t, error, period: float, harmonics: int = FORCED_HARMONICS) -> float:
    """RMS of the part of an error that repeats with ``period``: a forced oscillation's size.

    The error is fitted by least squares on a constant, a linear drift and
    ``sin, cos(2 pi k t / period)`` for ``k = 1 .. harmonics``; the RMS of the fitted
    periodic terms is returned (the constant and the drift are not counted). This is the
    oscillation that a periodic excitation elsewhere forces on a DOF held constant (the
    depth under a sinusoidal speed, Fig. 6(b)); it is measured at the frequencies where it
    is, so a record of two periods is enough, where a high-pass would have to separate it
    from a slow settling at the same frequency.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing.
    error : array_like, shape (n,)
        Error signal, in the DOF's SI unit.
    period : float
        Period of the excitation, s, > 0.
    harmonics : int, default 3
        Number of harmonics fitted, >= 1.

    Returns
    -------
    float
        RMS of the fitted periodic part, in the error's unit; a sinusoid of amplitude ``a``
        at the period (or a harmonic) gives ``a / sqrt(2)``.
    """
    t = _as_time(t)
    e = _as_signal(error, "error", t.size)
    period = _as_positive(period, "period")
    if int(harmonics) != harmonics or harmonics < 1:
        raise ValueError(f"harmonics must be an integer >= 1, got {harmonics!r}")
    tc = t - 0.5 * (t[0] + t[-1])
    columns = [np.ones_like(t), tc / max(float(np.max(np.abs(tc))), 1e-300)]
    for k in range(1, int(harmonics) + 1):
        arg = 2.0 * np.pi * k * tc / period
        columns += [np.sin(arg), np.cos(arg)]
    if len(columns) >= t.size:
        raise ValueError(f"{t.size} samples cannot fit {len(columns)} terms: give a longer record")
    basis = np.column_stack(columns)
    coef, *_ = np.linalg.lstsq(basis, e, rcond=None)
    periodic = basis[:, 2:] @ coef[2:]
    return float(np.sqrt(np.mean(periodic * periodic)))


def direction_rms(t, reference, error, direction: int) -> float:
    """RMS of the error over the samples where the reference rises (+1) or falls (-1).

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing.
    reference : array_like, shape (n,)
        Reference signal (e.g. a speed sinusoid, m/s).
    error : array_like, shape (n,)
        Error signal, same unit.
    direction : {1, -1}
        1: samples where the reference's slope (central difference) is > 0; -1: < 0.

    Returns
    -------
    float
        RMS of those samples, in the error's unit; NaN if the reference never moves that
        way. Separates e.g. the speed error of the decline from that of the rise (the
        paper blames its Fig. 4 lag on the weaker reverse thrust).
    """
    t = _as_time(t)
    ref = _as_signal(reference, "reference", t.size)
    e = _as_signal(error, "error", t.size)
    if direction not in (1, -1):
        raise ValueError(f"direction must be 1 (rising) or -1 (falling), got {direction!r}")
    slope = np.gradient(ref, t)
    scale = float(np.max(np.abs(slope))) if slope.size else 0.0
    sel = direction * slope > 1e-9 * max(scale, 1e-300)
    if not np.any(sel):
        return math.nan
    return float(np.sqrt(np.mean(e[sel] ** 2)))


# --------------------------------------------------------------------------- actuators
def reversal_count(signal, deadband: float = 0.0) -> int:
    """Number of direction reversals of a command signal, with hysteresis.

    A reversal is counted when the signal, after moving in one direction, moves back by
    more than ``deadband`` from its running extreme. Smaller wiggles are ignored, so
    quantisation noise does not count as chattering.

    Parameters
    ----------
    signal : array_like, shape (n,)
        Command signal (e.g. propeller rpm, rudder angle rad, thruster force N).
    deadband : float, default 0.0
        Hysteresis width, in the signal's unit, >= 0. With 0 every sign change of the
        non-zero increments counts.

    Returns
    -------
    int
        Number of reversals (>= 0); a measure of chattering.
    """
    x = _as_signal(signal, "signal")
    deadband = _as_finite_scalar(deadband, "deadband")
    if deadband < 0.0:
        raise ValueError(f"deadband must be >= 0, got {deadband!r}")
    if x.size < 3:
        return 0
    # Reduce to turning points (vectorised): drop zero increments, keep the samples
    # where the increment changes sign, plus both ends.
    keep = np.concatenate(([True], np.diff(x) != 0.0))
    x = x[keep]
    if x.size < 3:
        return 0
    s = np.sign(np.diff(x))
    turning = np.flatnonzero(s[1:] != s[:-1]) + 1
    pts = np.concatenate(([x[0]], x[turning], [x[-1]]))
    if deadband == 0.0:
        return int(turning.size)
    # Hysteresis over the (few) turning points.
    count = 0
    direction = 0
    lo = hi = pts[0]
    extreme = pts[0]
    for v in pts[1:]:
        if direction == 0:
            lo, hi = min(lo, v), max(hi, v)
            if v - lo > deadband:
                direction, extreme = 1, v
            elif hi - v > deadband:
                direction, extreme = -1, v
        elif direction > 0:
            if v > extreme:
                extreme = v
            elif extreme - v > deadband:
                count += 1
                direction, extreme = -1, v
        else:
            if v < extreme:
                extreme = v
            elif v - extreme > deadband:
                count += 1
                direction, extreme = 1, v
    return count


def total_variation(signal) -> float:
    """Total variation ``sum |x[k+1] - x[k]|`` of a sampled signal.

    Parameters
    ----------
    signal : array_like, shape (n,)
        Command or response signal, any unit.

    Returns
    -------
    float
        Total variation, in the signal's unit; >= 0.
    """
    x = _as_signal(signal, "signal")
    return float(np.sum(np.abs(np.diff(x))))


def squared_integral(t, signal) -> float:
    """Integral of the squared signal over time, by the trapezoidal rule.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing.
    signal : array_like, shape (n,)
        Actuator command or state (e.g. thrust N, rpm, rudder angle rad).

    Returns
    -------
    float
        ``int signal**2 dt``, in (signal unit)**2 * s; >= 0. A proxy for actuator
        effort, not a physical energy (that is :mod:`hybridauv.analysis.energy`).
    """
    t = _as_time(t)
    x = _as_signal(signal, "signal", t.size)
    return float(np.trapezoid(x * x, t))


# --------------------------------------------------------------------------- summary
#: Unit of each key of :func:`tracking_metrics`, as a template on the signal's unit
#: ``{u}`` (e.g. ``METRIC_UNITS["iae"].format(u="m")`` -> ``"m s"``).
METRIC_UNITS: Mapping[str, str] = MappingProxyType({
    "iae": "{u} s",
    "iae_distance": "{u} m",  # IAE x speed (the speed sweep)
    "rms_error": "{u}",
    "max_abs_error": "{u}",
    "lag": "s",
    "amplitude_ratio": "1",
    "oscillation_fraction": "1",
    "oscillation_rms": "{u}",
    "rms_error_rising": "{u}",
    "rms_error_falling": "{u}",
    "overshoot": "1",
    "settling_time": "s",
    "rise_time": "s",
    "steady_state_error": "{u}",
})


def tracking_metrics(
    t,
    reference,
    response,
    *,
    angle: bool = False,
    period: float | None = None,
    step: tuple[float, float] | None = None,
    t_start: float | None = None,
    band: float = 0.05,
) -> dict[str, float]:
    """All applicable tracking metrics of one degree of freedom, for tabulation.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s, strictly increasing (uniform if ``period`` is given).
    reference : array_like, shape (n,)
        Reference signal (e.g. depth, m; speed, m/s; heading, rad).
    response : array_like, shape (n,)
        Measured response, same unit.
    angle : bool, default False
        The signals are angles, rad: the error is wrapped into (-pi, pi], and the lag fit
        and step metrics use the unwrapped signals.
    period : float, optional
        Period of a sinusoidal reference, s. Adds ``lag`` (s), ``amplitude_ratio`` and
        ``oscillation_fraction`` (power fraction of the error above twice the
        reference frequency, i.e. above ``2 / period`` Hz), ``oscillation_rms`` (RMS of
        the error above that frequency, in the error's unit) and ``rms_error_rising`` /
        ``rms_error_falling`` (RMS error while the reference rises / falls).
    step : (float, float), optional
        ``(initial, target)`` of a step reference. Adds ``overshoot``,
        ``settling_time``, ``rise_time`` and ``steady_state_error`` (see
        :func:`step_metrics`, step applied at ``t[0]``).
    t_start : float, optional
        Skip the initial transient: error metrics, lag and oscillation use only
        ``t >= t_start`` (s). Step metrics always use the whole record.
    band : float, default 0.05
        Settling band for the step metrics (fraction of the step).

    Returns
    -------
    dict of str to float
        Keys ``iae``, ``rms_error``, ``max_abs_error`` always; the others as above. Units
        are in :data:`METRIC_UNITS`. The error is ``reference - response``.
    """
    t = _as_time(t)
    ref = _as_signal(reference, "reference", t.size)
    res = _as_signal(response, "response", t.size)
    if angle:
        error = angle_error(ref, res)
        ref_c, res_c = np.unwrap(ref), np.unwrap(res)
    else:
        error = ref - res
        ref_c, res_c = ref, res

    out: dict[str, float] = {
        "iae": iae(t, error, t_start=t_start),
        "rms_error": rms(error, t, t_start=t_start),
        "max_abs_error": max_abs(error, t, t_start=t_start),
    }
    if period is not None:
        period = _as_positive(period, "period")
        if t_start is not None and t_start > t[0]:
            m = t >= t_start
            tl, rl, yl, el = t[m], ref_c[m], res_c[m], error[m]
        else:
            tl, rl, yl, el = t, ref_c, res_c, error
        lag = sinusoid_lag(tl, rl, yl, period)
        out["lag"] = lag.lag
        out["amplitude_ratio"] = lag.amplitude_ratio
        out["oscillation_fraction"] = oscillation_power(tl, el, 2.0 / period)
        out["oscillation_rms"] = oscillation_rms(tl, el, 2.0 / period)
        out["rms_error_rising"] = direction_rms(tl, rl, el, 1)
        out["rms_error_falling"] = direction_rms(tl, rl, el, -1)
    if step is not None:
        try:
            initial, target = step
        except (TypeError, ValueError):
            raise ValueError(f"step must be a pair (initial, target), got {step!r}") from None
        sm = step_metrics(t, res_c, initial, target, band=band)
        out["overshoot"] = sm.overshoot
        out["settling_time"] = sm.settling_time
        out["rise_time"] = sm.rise_time
        out["steady_state_error"] = sm.steady_state_error
    return out
