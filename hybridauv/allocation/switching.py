"""Switching between thrusters and control surfaces as a function of forward speed (eq. 2).

The paper's switching function eps(u) is 0 up to ``u1``, a half sine period from ``u1`` to
``u2`` and 1 above ``u2``. Its text gives the thrusters the *low*-speed work and the
surfaces the *high*-speed work, so this project reads eps(u) as the **surface share** and
1 - eps(u) as the **thruster share** (the printed N_t = eps N would do the opposite; see
``docs/control.md``, decision D2).

A hard switch (the comparison of the paper's Fig. 2) is selectable by an integer code:
eps = 0 below ``u_switch`` and 1 at and above it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["SWITCH_SMOOTH", "SWITCH_HARD", "switching_weight", "switching_weight_slope",
           "hard_switching_weight"]

#: Smooth switching, eq. 2.
SWITCH_SMOOTH = 0
#: Hard switch at one speed (all-thruster below, all-surface at and above).
SWITCH_HARD = 1


@njit(cache=True)
def _switching_weight_kernel(u, u1, u2, mode, u_switch):
    """Surface share eps(u) in [0, 1] (eq. 2); the thruster share is 1 - eps(u).

    Parameters
    ----------
    u : float
        Forward speed through the water (surge, body frame), m/s. Negative speeds
        (astern) give eps = 0: surfaces are not trusted in reverse flow.
    u1, u2 : float
        Start and end of the transition band, m/s, ``0 <= u1 < u2``.
    mode : int
        :data:`SWITCH_SMOOTH` (eq. 2) or :data:`SWITCH_HARD`.
    u_switch : float
        Switching speed of the hard switch, m/s (ignored by the smooth mode).

    Returns
    -------
    float
        eps(u), dimensionless.
    """
    if not math.isfinite(u):
        return 0.0
    if mode == SWITCH_HARD:
        return 1.0 if u >= u_switch else 0.0
    if u <= u1:
        return 0.0
    if u > u2:
        return 1.0
    return 0.5 + 0.5 * math.sin(math.pi / (u2 - u1) * (u - 0.5 * (u1 + u2)))


@njit(cache=True)
def _switching_weight_slope_kernel(u, u1, u2):
    """d eps / du of the smooth switching function (eq. 2), 1/(m/s); zero outside (u1, u2)."""
    if u <= u1 or u >= u2:
        return 0.0
    k = math.pi / (u2 - u1)
    return 0.5 * k * math.cos(k * (u - 0.5 * (u1 + u2)))


def _check_band(u1: float, u2: float) -> None:
    if not (math.isfinite(u1) and math.isfinite(u2)) or u1 < 0.0 or u1 >= u2:
        raise ValueError(f"switching band needs 0 <= u1 < u2 (got u1={u1}, u2={u2})")


def switching_weight(u, u1: float = 0.5, u2: float = 0.8):
    """Surface share eps(u) of the smooth switching function (eq. 2).

    Parameters
    ----------
    u : float or array_like
        Forward speed, m/s.
    u1, u2 : float
        Transition band, m/s (paper: 0.5 and 0.8).

    Returns
    -------
    float or numpy.ndarray
        eps(u) in [0, 1]: 0 (thrusters only) for u <= u1, 1 (surfaces only) for u > u2,
        continuous with a continuous first derivative at both ends, non-decreasing.
    """
    _check_band(u1, u2)
    if np.ndim(u) == 0:
        return _switching_weight_kernel(float(u), float(u1), float(u2), SWITCH_SMOOTH, 0.0)
    arr = np.asarray(u, dtype=np.float64)
    out = np.empty_like(arr)
    flat, oflat = arr.ravel(), out.ravel()
    for i in range(flat.size):
        oflat[i] = _switching_weight_kernel(flat[i], u1, u2, SWITCH_SMOOTH, 0.0)
    return out


def switching_weight_slope(u, u1: float = 0.5, u2: float = 0.8):
    """d eps / du of eq. 2 (1/(m/s)), for checks of smoothness."""
    _check_band(u1, u2)
    if np.ndim(u) == 0:
        return _switching_weight_slope_kernel(float(u), float(u1), float(u2))
    arr = np.asarray(u, dtype=np.float64)
    return np.array([_switching_weight_slope_kernel(x, u1, u2) for x in arr.ravel()]).reshape(arr.shape)


def hard_switching_weight(u, u_switch: float = 0.65):
    """Hard switch: 0 below ``u_switch`` (m/s), 1 at and above (the Fig. 2 comparison)."""
    if np.ndim(u) == 0:
        return _switching_weight_kernel(float(u), 0.0, 1.0, SWITCH_HARD, float(u_switch))
    arr = np.asarray(u, dtype=np.float64)
    return np.where(arr >= u_switch, 1.0, 0.0)
