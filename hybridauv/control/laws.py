"""Pure control laws of the paper: guidance (eq. 1), S-plane (eq. 3), MSC (eq. 4-6, 17), PID.

Every law is a numba kernel on float64 scalars (``*_kernel``) plus a thin, validating
Python wrapper with the plain name. No law keeps state: accumulators and adaptive offsets
are passed in and the updated value is returned (the stack stores them, see
:mod:`hybridauv.stack.stack`).

Units. Controller outputs are in **percent of a DOF's force authority** (the unit the
paper's Ks and G_hat read naturally in): f [N or N m] = f [%] / 100 * force_scale, with
``force_scale`` per DOF from the controller file. Errors are e = reference - measured in
SI (m, rad, m/s); a controller file may normalise them by per-DOF scales.

Sign conventions (NED, z down, theta nose-up positive; ``docs/control.md`` D1, D6):

* eq. 1 is read as theta_d = mu (z_d - z) / sqrt(u) with mu = -0.025: a target deeper
  than the vehicle (z_d > z) gives theta_d < 0, nose down, which dives when moving ahead.
* eq. 6 as printed, h(x) = 2/(1 + exp(x)) - 1, *decreases*; with s = k1 e + k2 e_dot it
  would push away from the target, and the paper's own Lyapunov step (eq. 14-15) needs
  s^T h(s) >= 0. The stack uses h(x) = 2/(1 + exp(-x)) - 1 (= tanh(x/2)), i.e. eq. 6 with
  the sign that drives the error to zero; :func:`s_curve` is that function.
"""

from __future__ import annotations

import math

from numba import njit


# --------------------------------------------------------------------------- S curve
@njit(cache=True)
def s_curve_kernel(x):
    """2 / (1 + exp(-x)) - 1 = tanh(x / 2), in (-1, 1), increasing (eq. 3 and eq. 6, see D6)."""
    return math.tanh(0.5 * x)


def s_curve(x: float) -> float:
    """The S function of eq. 3 (and of eq. 6 with the converging sign), dimensionless.

    Parameters
    ----------
    x : float
        Argument (k1 e + k2 e_dot), dimensionless.
    """
    return s_curve_kernel(float(x))


# --------------------------------------------------------------------------- eq. 1
@njit(cache=True)
def depth_to_pitch_kernel(depth_error, u, mu, max_pitch, min_speed):
    """Desired pitch from the depth error (eq. 1), rad.

    theta_d = mu * (z_d - z) / sqrt(max(u, min_speed)), saturated to +-max_pitch.

    Parameters
    ----------
    depth_error : float
        z_d - z, m (NED: positive = the target is deeper).
    u : float
        Forward speed, m/s.
    mu : float
        Gain, rad sqrt(m/s) / m (paper: -0.025; negative = nose down to go deeper).
    max_pitch : float
        Saturation |theta_d| <= max_pitch, rad.
    min_speed : float
        Low-speed guard, m/s: the speed under the root never goes below it (so the
        formula stays finite at u -> 0 and astern).
    """
    if not (math.isfinite(depth_error) and math.isfinite(u)):
        return 0.0
    speed = u if u > min_speed else min_speed
    theta = mu * depth_error / math.sqrt(speed)
    if theta > max_pitch:
        return max_pitch
    if theta < -max_pitch:
        return -max_pitch
    return theta


def depth_to_pitch(depth_error: float, u: float, mu: float = -0.025,
                   max_pitch: float = math.radians(15.0), min_speed: float = 0.25) -> float:
    """Desired pitch angle theta_d (rad) for a depth error (m) at forward speed u (m/s), eq. 1.

    A positive ``depth_error`` (target deeper, NED) with the paper's mu = -0.025 gives a
    negative (nose-down) theta_d. ``max_pitch`` (rad) saturates the result and
    ``min_speed`` (m/s) guards the square root at low or negative speed.
    """
    if max_pitch <= 0.0 or min_speed <= 0.0:
        raise ValueError(f"max_pitch ({max_pitch}) and min_speed ({min_speed}) must be > 0")
    return depth_to_pitch_kernel(float(depth_error), float(u), float(mu), float(max_pitch),
                                 float(min_speed))


# --------------------------------------------------------------------------- eq. 3
@njit(cache=True)
def splane_output_kernel(e_n, e_dot_n, k1, k2, offset):
    """S-plane output Omega (eq. 3), normalised force (1 = the DOF's full authority).

    Omega = 2 / (1 + exp(-k1 e_n - k2 e_dot_n)) - 1 + dOmega.

    Parameters
    ----------
    e_n, e_dot_n : float
        Error and error rate, normalised (dimensionless, in [-1, 1]).
    k1, k2 : float
        Gains, dimensionless, >= 0.
    offset : float
        Adaptive offset dOmega, normalised.
    """
    return s_curve_kernel(k1 * e_n + k2 * e_dot_n) + offset


@njit(cache=True)
def splane_offset_update_kernel(offset, e_n, e_dot_n, omega, rate, dt, band, offset_max):
    """Bounded adaptive-offset law for dOmega of eq. 3 (the paper gives none; D3).

    dOmega <- clip(dOmega + rate * e_n * dt, -offset_max, offset_max), applied only while
    the error is inside the band where the surface is near-linear (|e_n| <= band:
    conditional integration, the PID's rule) and frozen when the output is saturated
    (|Omega| >= 1) in the direction the update would push (anti-windup). The error rate is
    not gated: a disturbance that appears while the reference moves (a weight change
    during a depth sinusoid) must be learnt too, and a moving reference is never steady.

    Parameters
    ----------
    offset : float
        Current dOmega, normalised.
    e_n, e_dot_n : float
        Normalised error and error rate (the rate is not used by the rule; kept for the
        stable signature).
    omega : float
        Current S-plane output Omega (before the update), normalised.
    rate : float
        Adaptation rate, 1/s (normalised offset per normalised error per second).
    dt : float
        Control period, s.
    band : float
        Band on |e_n| inside which dOmega adapts (normalised).
    offset_max : float
        Bound |dOmega| <= offset_max (normalised).
    """
    if abs(e_n) > band:
        return offset
    step = rate * e_n * dt
    if (omega >= 1.0 and step > 0.0) or (omega <= -1.0 and step < 0.0):
        return offset
    new = offset + step
    if new > offset_max:
        return offset_max
    if new < -offset_max:
        return -offset_max
    return new


def splane_output(e_n: float, e_dot_n: float, k1: float, k2: float, offset: float = 0.0) -> float:
    """S-plane controller output Omega of eq. 3 (normalised force, 1 = full authority).

    Parameters
    ----------
    e_n, e_dot_n : float
        Normalised error and error rate (error / error_scale, rate / rate_scale,
        clipped to [-1, 1] by the stack).
    k1, k2 : float
        Non-negative gains.
    offset : float
        Adaptive offset dOmega (see :func:`splane_offset_update`).
    """
    if k1 < 0.0 or k2 < 0.0:
        raise ValueError(f"S-plane gains must be >= 0 (k1={k1}, k2={k2})")
    return splane_output_kernel(float(e_n), float(e_dot_n), float(k1), float(k2), float(offset))


def splane_offset_update(offset: float, e_n: float, e_dot_n: float, omega: float, rate: float,
                         dt: float, band: float, offset_max: float) -> float:
    """One step of the bounded adaptive-offset law of eq. 3 (see the kernel for the rule)."""
    if rate < 0.0 or dt <= 0.0 or band < 0.0 or offset_max < 0.0:
        raise ValueError("rate, band, offset_max must be >= 0 and dt > 0")
    return splane_offset_update_kernel(float(offset), float(e_n), float(e_dot_n), float(omega),
                                       float(rate), float(dt), float(band), float(offset_max))


# --------------------------------------------------------------------------- eq. 4-6, 17
@njit(cache=True)
def msc_output_kernel(s, g_hat, ks, alpha, u_n):
    """Modified S-plane output of eq. 4 / eq. 17 (i = 2..6), percent of authority.

    f = G_hat + Ks exp(alpha u_n^2) h(s), h = :func:`s_curve_kernel` (eq. 6, sign D6).

    Parameters
    ----------
    s : float
        Sliding variable k1 e + k2 e_dot (eq. 5 in the form of section 3), dimensionless.
    g_hat : float
        Estimated static force (residual buoyancy / restoring moment), %.
    ks : float
        Gain, %, >= 0.
    alpha : float
        Speed-compensation exponent, dimensionless, >= 0.
    u_n : float
        Normalised forward speed u / u_ref (D4), dimensionless.
    """
    return g_hat + ks * math.exp(alpha * u_n * u_n) * s_curve_kernel(s)


@njit(cache=True)
def surge_accumulate_kernel(f_prev, ks, h, dt, accumulation_time, f_min, f_max):
    """Surge by S-plane with output accumulation (eq. 17, i = 1), percent, bounded.

    f_1(k) = clip(f_1(k-1) + Ks1 h(s1) dt / T_acc, f_min, f_max): the "sum" of eq. 17 read
    as an incremental controller; a saturated h sweeps Ks1 percent in ``accumulation_time``
    seconds. The clip is the anti-windup.

    Parameters
    ----------
    f_prev : float
        Previous output, %.
    ks : float
        Ks1, %.
    h : float
        h(s1), in (-1, 1).
    dt, accumulation_time : float
        Control period and accumulation time, s.
    f_min, f_max : float
        Output bounds, %.
    """
    f = f_prev + ks * h * dt / accumulation_time
    if f > f_max:
        return f_max
    if f < f_min:
        return f_min
    return f


def msc_output(s: float, g_hat: float, ks: float, alpha: float, u_n: float) -> float:
    """MSC output f_i of eq. 4 / 17 (percent of the DOF's authority); Ks, alpha >= 0."""
    if ks < 0.0 or alpha < 0.0:
        raise ValueError(f"MSC needs Ks >= 0 and alpha >= 0 (Ks={ks}, alpha={alpha})")
    return msc_output_kernel(float(s), float(g_hat), float(ks), float(alpha), float(u_n))


def surge_accumulate(f_prev: float, ks: float, h: float, dt: float, accumulation_time: float,
                     f_min: float = -100.0, f_max: float = 100.0) -> float:
    """Surge output accumulation of eq. 17 (i = 1), bounded to [f_min, f_max] percent."""
    if dt <= 0.0 or accumulation_time <= 0.0 or f_min >= f_max:
        raise ValueError("need dt > 0, accumulation_time > 0 and f_min < f_max")
    return surge_accumulate_kernel(float(f_prev), float(ks), float(h), float(dt),
                                   float(accumulation_time), float(f_min), float(f_max))


# --------------------------------------------------------------------------- PID
@njit(cache=True)
def pid_output_kernel(e, e_dot, integral, kp, ki, kd, dt, f_min, f_max, integral_limit, integral_band):
    """PID with anti-windup on the stack's interface; returns (f, new_integral).

    f = clip(kp e + I + kd e_dot, f_min, f_max) percent, where I = int ki e dt is the
    integral *term*, stored already multiplied by ki (simple-pid's habit): retuning ki
    changes no output at the instant of the change (bumpless). I is updated by conditional
    integration (only while |e| <= integral_band, and not when the output with the old I
    is saturated in the direction of the error) and bounded to |I| <= integral_limit.

    Parameters
    ----------
    e, e_dot : float
        (Normalised) error and error rate.
    integral : float
        Integral term so far, % (ki x int e dt).
    kp, ki, kd : float
        Gains, % per error unit, % per (error unit x s), % per (error unit / s).
    dt : float
        Control period, s.
    f_min, f_max : float
        Output bounds, %.
    integral_limit : float
        Bound on the integral term |I|, %.
    integral_band : float
        The integral only runs while |e| <= integral_band (error units; inf = always).
    """
    raw = kp * e + integral + kd * e_dot
    new_integral = integral
    if abs(e) <= integral_band and not ((raw >= f_max and e > 0.0) or (raw <= f_min and e < 0.0)):
        new_integral = integral + ki * e * dt
        if new_integral > integral_limit:
            new_integral = integral_limit
        elif new_integral < -integral_limit:
            new_integral = -integral_limit
    f = kp * e + new_integral + kd * e_dot
    if f > f_max:
        f = f_max
    elif f < f_min:
        f = f_min
    return f, new_integral


def pid_output(e: float, e_dot: float, integral: float, kp: float, ki: float, kd: float,
               dt: float, f_min: float = -100.0, f_max: float = 100.0,
               integral_limit: float = 100.0, integral_band: float = math.inf) -> tuple[float, float]:
    """PID with anti-windup (conditional integration + bounded integral term); returns
    (f %, new integral term %). ``integral`` is ki x int e dt (see the kernel)."""
    if min(kp, ki, kd) < 0.0 or dt <= 0.0 or f_min >= f_max or integral_limit < 0.0 or integral_band < 0.0:
        raise ValueError("PID needs kp, ki, kd >= 0, dt > 0, f_min < f_max, integral_limit >= 0, "
                         "integral_band >= 0")
    return pid_output_kernel(float(e), float(e_dot), float(integral), float(kp), float(ki),
                             float(kd), float(dt), float(f_min), float(f_max),
                             float(integral_limit), float(integral_band))
