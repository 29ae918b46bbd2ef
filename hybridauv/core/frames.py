"""Kinematics: rotation matrices and the Euler-angle transformation J(eta).

ZYX (yaw-pitch-roll) Euler angles, NED earth frame, body frame x fwd / y stbd / z down
(Fossen 2021, eq. 2.18, 2.29, 2.41). The attitude transformation T(Theta) is singular at
theta = +-pi/2: :data:`PITCH_SINGULARITY_MARGIN` names the guard.
"""

from __future__ import annotations

import math

import numpy as np
from numba import vectorize

from .kernels import hot_kernel

__all__ = ["PITCH_SINGULARITY_MARGIN", "rotation", "attitude_transform", "wrap_to_pi"]

#: |theta| may not come closer than this to pi/2 (rad): the simulator stops there.
PITCH_SINGULARITY_MARGIN = math.radians(5.0)


@hot_kernel
def _rotation_matrix(phi, theta, psi, out):
    """Body-to-NED rotation R(Theta) (Fossen 2021, eq. 2.18), written into ``out`` (3,3)."""
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    out[0, 0] = cpsi * cth
    out[0, 1] = -spsi * cphi + cpsi * sth * sphi
    out[0, 2] = spsi * sphi + cpsi * cphi * sth
    out[1, 0] = spsi * cth
    out[1, 1] = cpsi * cphi + sphi * sth * spsi
    out[1, 2] = -cpsi * sphi + sth * spsi * cphi
    out[2, 0] = -sth
    out[2, 1] = cth * sphi
    out[2, 2] = cth * cphi


@hot_kernel
def _eta_dot(eta, nu, out):
    """_eta_dot = J(eta) nu (Fossen 2021, eq. 2.40); ``out`` (6,).

    Parameters
    ----------
    eta : (6,) float64, NED position (m) and ZYX Euler angles (rad)
    nu : (6,) float64, body-frame linear (m/s) and angular (rad/s) velocity
    """
    _eta_dot_trig(math.cos(eta[3]), math.sin(eta[3]), math.cos(eta[4]), math.sin(eta[4]),
                 math.cos(eta[5]), math.sin(eta[5]), nu, out)


@hot_kernel
def _eta_dot_trig(cphi, sphi, cth, sth, cpsi, spsi, nu, out):
    """:func:`_eta_dot` from the cosines and sines of (phi, theta, psi), for callers that have them."""
    u, v, w, p, q, r = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    out[0] = cpsi * cth * u + (-spsi * cphi + cpsi * sth * sphi) * v + (spsi * sphi + cpsi * cphi * sth) * w
    out[1] = spsi * cth * u + (cpsi * cphi + sphi * sth * spsi) * v + (-cpsi * sphi + sth * spsi * cphi) * w
    out[2] = -sth * u + cth * sphi * v + cth * cphi * w
    # T(Theta) has 1/cos(theta): the caller stops runs near the singularity; the floor only
    # keeps the arithmetic finite on the step that crosses the guard.
    if abs(cth) < 1e-9:
        cth = 1e-9 if cth >= 0.0 else -1e-9
    out[3] = p + (sphi * sth / cth) * q + (cphi * sth / cth) * r
    out[4] = cphi * q - sphi * r
    out[5] = (sphi / cth) * q + (cphi / cth) * r


def rotation(eta: np.ndarray) -> np.ndarray:
    """R(Theta) (3,3) for an ``eta`` (6,) (Python wrapper of :func:`_rotation_matrix`)."""
    eta = np.asarray(eta, dtype=np.float64)
    out = np.empty((3, 3))
    _rotation_matrix(eta[3], eta[4], eta[5], out)
    return out


def attitude_transform(eta: np.ndarray) -> np.ndarray:
    """T(Theta) (3,3) mapping body rates to Euler-angle rates (Fossen 2021, eq. 2.29)."""
    phi, theta = float(eta[3]), float(eta[4])
    if abs(math.cos(theta)) < math.sin(PITCH_SINGULARITY_MARGIN):
        raise ValueError(f"theta = {theta} rad is at the Euler-angle singularity (|theta| = pi/2)")
    sphi, cphi, tth, cth = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    return np.array([[1.0, sphi * tth, cphi * tth], [0.0, cphi, -sphi], [0.0, sphi / cth, cphi / cth]])


@vectorize(["float64(float64)"], cache=True)
def wrap_to_pi(angle):
    """An angle (rad) reduced modulo 2 pi into (-pi, pi] (+-pi gives +pi).

    A NumPy ufunc: takes a scalar or an array, and is callable from jitted code.
    """
    two_pi = 2.0 * math.pi
    w = angle - two_pi * math.floor((angle + math.pi) / two_pi)
    if w <= -math.pi:
        w += two_pi
    return w
