"""The MSC's force-balance condition (eq. 16), evaluated along a run.

The paper calls eq. 16 sufficient for stability; with the bounded h(s) = tanh(s/2) the step
from eq. 14 to eq. 15 (s^T h(s) >= ||s||) fails near s = 0, so a positive margin gives at
best ultimate boundedness, not convergence (docs/control.md, "What eq. 16 guarantees").

Eq. 16 asks lambda_min(Ks) >= || M y_dot + (C + D) y + G_tilde || / exp(alpha u^2) for
V_dot < 0 (eq. 11-15). With the section-3 surface s = k1 e + k2 e_dot and constant
references (e_dot = -nu in the controlled DOF), s = k2 (y - nu) with y = (k1 / k2) e: eq. 5
with A = diag(k1 / k2). Here the right-hand side is computed with the **true** model
(the plant's M, C(nu), D(nu) and g(eta)) along a run, and G_tilde = g(eta) - G_hat.

Units. Ks (percent of force_scale) is mixed N / N m across DOFs, so the margin is given
in normalised units (fraction of each DOF's force_scale):

* per DOF i in (heave, pitch, yaw): ``Ks_i / 100 - |r_i| / (force_scale_i exp(alpha_i u_n^2))``;
* scalar (the paper's form): ``min_i Ks_i / 100 - || r_hat ||``, r_hat_i as above.

r = M y_dot + (C(nu) + D(nu)) y + G_tilde, restricted to the controlled rows; D(nu) is
the Jacobian of the viscous forces at nu ("Taylor expansion ... at a speed", section 2.3).
Surge (eq. 17, i = 1, accumulating) is outside eq. 16 and not evaluated.
"""

from __future__ import annotations

import numpy as np

from ..vehicle.forms import matrices
from ..vehicle.rigid_body import _restoring_forces
from .laws.msc import Config as MscConfig

__all__ = ["eq16_margin"]

_ROWS = {"heave": 2, "pitch": 4, "yaw": 5}


def _damping_times(_damping_forces, hydro, nu: np.ndarray, y: np.ndarray, step: float = 1e-5) -> np.ndarray:
    """D(nu) y for every row (n, 6): the directional derivative of the viscous forces
    (D(nu) = -d(viscous force)/d(nu)) along y, by a central difference of size ``step``
    (in nu's units) along y's direction."""
    out = np.zeros_like(y)
    fp, fm = np.zeros(6), np.zeros(6)
    for k in range(y.shape[0]):
        size = np.abs(y[k]).max()
        if size == 0.0:
            continue
        h = step / size
        _damping_forces(hydro, nu[k] + h * y[k], fp)
        _damping_forces(hydro, nu[k] - h * y[k], fm)
        out[k] = -(fp - fm) / (2.0 * h)
    return out


def _coriolis_times(body, hydro, nu: np.ndarray, y: np.ndarray) -> np.ndarray:
    """C(nu) y = C_RB(nu) y + C_A(nu) y for every row (n, 6), the matrices of
    :func:`~hybridauv.vehicle.dynamics.coriolis_matrix` applied without forming them."""
    w, y1, y2 = nu[:, 3:], y[:, :3], y[:, 3:]
    m, rg = body.mass, np.broadcast_to(body.r_g, y1.shape)
    out = np.empty_like(y)
    # C_RB (Fossen 2021, eq. 3.57): [m S(w), -m S(w) S(rg); m S(rg) S(w), -S(I w)]
    out[:, :3] = m * np.cross(w, y1) - m * np.cross(w, np.cross(rg, y2))
    out[:, 3:] = m * np.cross(rg, np.cross(w, y1)) - np.cross(w @ body.inertia_co.T, y2)
    # C_A (eq. 6.43, Munk moment scaled): [0, -S(a); -S(a_m), -S(b)]
    M_A = hydro.M_A
    a = nu @ M_A[:3].T
    b = nu @ M_A[3:].T
    a_moment = a - (1.0 - hydro.munk_factor) * nu[:, :3] @ M_A[:3, :3].T
    out[:, :3] -= np.cross(a, y2)
    out[:, 3:] -= np.cross(a_moment, y1) + np.cross(b, y2)
    return out


def eq16_margin(vehicle, msc: MscConfig, t, eta, nu, errors) -> dict[str, np.ndarray]:
    """Margin of eq. 16 over time (normalised units, see the module doc).

    Parameters
    ----------
    vehicle : Vehicle
        The true vehicle (its M, C, D, g are used).
    msc : MscConfig
        The MSC configuration that ran (Ks, k1, k2, alpha, G_hat, force scales, u_ref).
    t : (n,) s
    eta, nu : (n, 6) plant pose and velocity (NED / body, SI)
    errors : (n, 6) controller errors e (SI; columns 2, 4, 5 = depth, pitch, heading)

    Returns
    -------
    dict
        ``margin`` (n,) scalar margin; ``margin_heave``, ``margin_pitch``, ``margin_yaw``
        (n,); ``bound`` (n,) = || r_hat ||; ``ks_min`` = min Ks_i / 100.
        Positive = eq. 16's force balance holds at that instant.
    """
    model = matrices(vehicle)
    if model is None:
        raise ValueError(f"vehicle '{vehicle.name}': eq. 16 is evaluated for matrix-form vehicles only "
                         "(it needs M, C(nu) and D(nu) as matrices)")
    t = np.asarray(t, dtype=float)
    eta = np.asarray(eta, dtype=float)
    nu = np.asarray(nu, dtype=float)
    errors = np.asarray(errors, dtype=float)
    n = t.shape[0]
    body, hydro, _damping_forces = model
    M = body.M_RB + body.M_A
    u_ref = msc.controller.reference_speed
    y = np.zeros((n, 6))
    for name, i in _ROWS.items():
        d = getattr(msc, name)
        ratio = d.k1 / d.k2 if d.k2 > 0 else 0.0
        y[:, i] = ratio * errors[:, i] / d.error_scale
    y_dot = np.gradient(y, t, axis=0) if n > 1 else np.zeros_like(y)
    g_hat = np.zeros(6)
    for name, i in _ROWS.items():
        d = getattr(msc, name)
        g_hat[i] = d.g_hat / 100.0 * d.force_scale
    g = np.zeros((n, 6))
    for k in range(n):
        _restoring_forces(body, eta[k], g[k])
    r = y_dot @ M.T + _coriolis_times(body, hydro, nu, y) + _damping_times(_damping_forces, hydro, nu, y) + (g - g_hat)
    un2 = (nu[:, 0] / u_ref) ** 2
    ks_min = min(getattr(msc, k).ks / 100.0 for k in _ROWS)
    out = {}
    sq = np.zeros(n)
    for name, i in _ROWS.items():
        d = getattr(msc, name)
        r_hat = np.abs(r[:, i]) / (d.force_scale * np.exp(d.alpha * un2))
        out[f"margin_{name}"] = d.ks / 100.0 - r_hat
        sq += r_hat * r_hat
    bound = np.sqrt(sq)
    out["bound"] = bound
    out["margin"] = ks_min - bound
    out["ks_min"] = np.full(n, ks_min)
    return out
