"""Figures of merit of standard manoeuvres (turning circle, zig-zag)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TurningCircle", "fitted_circle_radius", "turning_circle_metrics", "ZigZag", "zigzag_metrics"]


@dataclass(frozen=True)
class TurningCircle:
    """Turning-circle figures (m, s, rad/s)."""

    tactical_diameter: float  # m: lateral offset when the heading has changed by 180 deg
    steady_diameter: float  # m: diameter of the circle fitted to the last full turn
    steady_turn_rate: float  # rad/s: mean r over the last full turn
    steady_speed: float  # m/s: mean total speed over the last full turn
    advance: float  # m: forward travel at 90 deg heading change
    time_to_180: float  # s


def fitted_circle_radius(x, y) -> float:
    """Radius (m) of the least-squares circle through the points (x, y) (m).

    Algebraic fit x^2 + y^2 + D x + E y + F = 0 (Kasa); NaN for fewer than 3 points.
    """
    xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if xs.size < 3:
        return float("nan")
    A = np.column_stack([xs, ys, np.ones_like(xs)])
    (Dc, Ec, Fc), *_ = np.linalg.lstsq(A, -(xs**2 + ys**2), rcond=None)
    return float(np.sqrt(Dc**2 / 4 + Ec**2 / 4 - Fc))


def turning_circle_metrics(t, x, y, psi, u, v, r) -> TurningCircle:
    """Figures from a turning-circle log (NED, psi unwrapped, starting at psi = 0)."""
    t, x, y, psi, u, v, r = (np.asarray(a, dtype=float) for a in (t, x, y, psi, u, v, r))
    dpsi = np.abs(np.unwrap(psi) - psi[0])
    nan = float("nan")

    def at(angle):
        idx = np.nonzero(dpsi >= angle)[0]
        return int(idx[0]) if idx.size else None

    i90, i180 = at(np.pi / 2), at(np.pi)
    advance = float(x[i90] - x[0]) if i90 is not None else nan
    tactical = float(abs(y[i180] - y[0])) if i180 is not None else nan
    t180 = float(t[i180] - t[0]) if i180 is not None else nan
    # Last full turn: samples where the heading is within 2 pi of the final heading.
    last = np.nonzero(dpsi >= dpsi[-1] - 2 * np.pi)[0]
    if dpsi[-1] >= 2 * np.pi + np.pi and last.size > 10:
        steady_d = 2.0 * fitted_circle_radius(x[last], y[last])
        rate = float(np.mean(r[last]))
        speed = float(np.mean(np.hypot(u[last], v[last])))
    else:
        steady_d = rate = speed = nan
    return TurningCircle(tactical, steady_d, rate, speed, advance, t180)


@dataclass(frozen=True)
class ZigZag:
    """Zig-zag figures (rad, s)."""

    first_overshoot: float  # rad: heading beyond the switch angle after the first rudder reversal
    second_overshoot: float  # rad
    period: float  # s: time between the 1st and 3rd heading extrema


def zigzag_metrics(t, psi, switch_heading: float) -> ZigZag:
    """Overshoot angles of a zig-zag log (psi unwrapped, starting at 0)."""
    t = np.asarray(t, dtype=float)
    p = np.unwrap(np.asarray(psi, dtype=float)) - float(psi[0])
    dp = np.diff(p)
    ext = np.nonzero(np.sign(dp[1:]) != np.sign(dp[:-1]))[0] + 1
    ext = [i for i in ext if abs(p[i]) > 0.5 * switch_heading]
    over = [abs(p[i]) - switch_heading for i in ext]
    nan = float("nan")
    return ZigZag(over[0] if len(over) > 0 else nan, over[1] if len(over) > 1 else nan,
                  float(t[ext[2]] - t[ext[0]]) if len(ext) > 2 else nan)
