"""Shapes shared by the control laws: the S curve (eq. 3, 6), the sliding surface (eq. 5),
the surge output accumulation (eq. 17, i = 1) and the depth-to-pitch guidance (eq. 1).

Every shape is a numba kernel on float64 scalars (``*_kernel``, what the stack runs) plus a
thin, validating Python wrapper with the plain name (what a user or a test calls; it calls
the same kernel). No shape keeps state: memories are passed in and returned.

Units. Law outputs are in **percent of a DOF's force authority**: f [N or N m] = f [%] / 100
* force scale. Errors are e = reference - measured in SI (m, rad, m/s); a controller file
may normalise them by per-DOF scales.

Sign conventions (NED, z down, theta nose-up positive; ``docs/control.md`` D1, D6):

* eq. 1 is read as theta_d = mu (z_d - z) / sqrt(u) with mu = -0.025: a target deeper
  than the vehicle (z_d > z) gives theta_d < 0, nose down, which dives when moving ahead.
* eq. 6 as printed, h(x) = 2/(1 + exp(x)) - 1, *decreases*; with s = k1 e + k2 e_dot it
  would push away from the target, and the paper's own Lyapunov step (eq. 14-15) needs
  s^T h(s) >= 0. The laws use h(x) = 2/(1 + exp(-x)) - 1 (= tanh(x/2)), i.e. eq. 6 with
  the sign that drives the error to zero; :func:`s_curve` is that function.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["s_curve", "depth_to_pitch", "surface", "surge_accumulate"]


@njit(cache=True)
def _clip(x, lo, hi):
    return lo if x < lo else (hi if x > hi else x)


# --------------------------------------------------------------------------- S curve
@njit(cache=True)
def _s_curve_kernel(x):
    """2 / (1 + exp(-x)) - 1 = tanh(x / 2), in (-1, 1), increasing (eq. 3 and eq. 6, see D6)."""
    return math.tanh(0.5 * x)


def s_curve(x: float) -> float:
    """The S function of eq. 3 (and of eq. 6 with the converging sign), dimensionless.

    Parameters
    ----------
    x : float
        Argument (k1 e + k2 e_dot), dimensionless.
    """
    return _s_curve_kernel(float(x))


# --------------------------------------------------------------------------- eq. 5
@njit(cache=True)
def _surface_kernel(k1, k2, e_n, e_dot_n):
    """Sliding variable s = k1 e_n + k2 e_dot_n (section 3's form of eq. 5) and h(s) (eq. 6, D6)."""
    s = k1 * e_n + k2 * e_dot_n
    return s, _s_curve_kernel(s)


def surface(k1: float, k2: float, e_n: float, e_dot_n: float) -> tuple[float, float]:
    """(s, h(s)) of the sliding surface s = k1 e + k2 e_dot (eq. 5; dimensionless, k1, k2 >= 0)."""
    if k1 < 0.0 or k2 < 0.0:
        raise ValueError(f"surface gains must be >= 0 (k1={k1}, k2={k2})")
    return _surface_kernel(float(k1), float(k2), float(e_n), float(e_dot_n))


# --------------------------------------------------------------------------- eq. 1
@njit(cache=True)
def _depth_to_pitch_kernel(depth_error, u, mu, max_pitch, min_speed):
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
    return _depth_to_pitch_kernel(float(depth_error), float(u), float(mu), float(max_pitch),
                                  float(min_speed))


# --------------------------------------------------------------------------- eq. 17, i = 1
@njit(cache=True)
def _surge_accumulate_kernel(f_prev, ks, h, dt, accumulation_time, f_min, f_max):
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


def surge_accumulate(f_prev: float, ks: float, h: float, dt: float, accumulation_time: float,
                     f_min: float = -100.0, f_max: float = 100.0) -> float:
    """Surge output accumulation of eq. 17 (i = 1), bounded to [f_min, f_max] percent."""
    if dt <= 0.0 or accumulation_time <= 0.0 or f_min >= f_max:
        raise ValueError("need dt > 0, accumulation_time > 0 and f_min < f_max")
    return _surge_accumulate_kernel(float(f_prev), float(ks), float(h), float(dt),
                                    float(accumulation_time), float(f_min), float(f_max))


@njit(cache=True)
def _accumulated_surge_kernel(ks, accumulation_time, h, dt, limit, mem, fb, static, mem_out):
    """Surge (eq. 17, i = 1) as a law writes it, for the MSC and the S-plane alike: the output
    accumulates Ks1 h(s1) dt / T_acc, bounded to +-limit[0] percent; all of it is the static
    part (a force in % of force_scale), none is feedback."""
    static[0] = _surge_accumulate_kernel(mem[0], ks, h, dt, accumulation_time, -limit[0], limit[0])
    fb[0] = 0.0
    mem_out[0] = static[0]
