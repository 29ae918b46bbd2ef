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

from ..vehicle.dynamics import build_matrix, coriolis_matrix, damping_forces
from ..vehicle.forms import has_matrices
from ..vehicle.rigid_body import restoring_forces
from .config import MscConfig

_ROWS = {"heave": 2, "pitch": 4, "yaw": 5}


def _damping_jacobian(hydro, nu: np.ndarray, step: float = 1e-5) -> np.ndarray:
    """D(nu) = -d(viscous force)/d(nu), 6x6, by central differences."""
    D = np.zeros((6, 6))
    fp, fm = np.zeros(6), np.zeros(6)
    for j in range(6):
        a, b = nu.copy(), nu.copy()
        a[j] += step
        b[j] -= step
        damping_forces(hydro, a, fp)
        damping_forces(hydro, b, fm)
        D[:, j] = -(fp - fm) / (2.0 * step)
    return D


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
    if not has_matrices(vehicle):
        raise ValueError(f"vehicle '{vehicle.name}': eq. 16 is evaluated for matrix-form vehicles only "
                         "(it needs M, C(nu) and D(nu) as matrices)")
    t = np.asarray(t, dtype=float)
    eta = np.asarray(eta, dtype=float)
    nu = np.asarray(nu, dtype=float)
    errors = np.asarray(errors, dtype=float)
    n = t.shape[0]
    body, hydro = build_matrix(vehicle)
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
    out = {f"margin_{k}": np.zeros(n) for k in _ROWS}
    bound = np.zeros(n)
    g = np.zeros(6)
    ks_min = min(getattr(msc, k).ks / 100.0 for k in _ROWS)
    for k in range(n):
        C = coriolis_matrix(body, hydro, nu[k])
        D = _damping_jacobian(hydro, nu[k].copy())
        restoring_forces(body, eta[k], g)
        r = M @ y_dot[k] + (C + D) @ y[k] + (g - g_hat)
        un2 = (nu[k, 0] / u_ref) ** 2
        sq = 0.0
        for name, i in _ROWS.items():
            d = getattr(msc, name)
            r_hat = abs(r[i]) / (d.force_scale * np.exp(d.alpha * un2))
            out[f"margin_{name}"][k] = d.ks / 100.0 - r_hat
            sq += r_hat * r_hat
        bound[k] = np.sqrt(sq)
    out["bound"] = bound
    out["margin"] = ks_min - bound
    out["ks_min"] = np.full(n, ks_min)
    return out
