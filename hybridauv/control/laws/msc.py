"""The Modified S-plane controller, MSC (eq. 4-6, 17).

Surge (eq. 17, i = 1): the S-plane with bounded output accumulation,
f_1 = clip(f_1 + Ks1 h(s1) dt / T_acc) (:func:`hybridauv.control.shapes.surge_accumulate`).
Heave, pitch and yaw (eq. 4): f = G_hat + Ks exp(alpha u_n^2) h(s), s = k1 e + k2 e_dot
(eq. 5), h the S curve (eq. 6, sign D6), u_n = u / u_ref (D4). G_hat is the static part
(a force, % of force_scale); the rest is feedback (% of the DOF's authority at the current
speed, docs/control.md "Authority").
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

import numpy as np
from numba import njit

from ...core.errors import ConfigError
from ...core.state import CONTROLLED_DOFS, CONTROLLED_INDEX
from ..config import AccumulatedSurge, ControllerBase, DesignInputs, DofBase, NonNeg, surface_section
from ..shapes import _accumulated_surge_kernel, _clip, _s_curve_kernel, _surface_kernel

__all__ = ["KIND", "SUMMARY", "Dof", "Config", "Gains", "gains", "INTERNALS", "TUNED", "GAIN_KEYS",
           "check_vehicle", "design_section", "design_description", "msc_output",
           "MAX_SPEED_GAIN_EXPONENT"]

KIND = "msc"
SUMMARY = "Modified S-plane (eq. 4-6, 17): Ks exp(alpha u_n^2) h(s) + G_hat"


class Dof(DofBase):
    """Heave, pitch or yaw of the MSC: f = G_hat + Ks exp(alpha u_n^2) h(k1 e + k2 e_dot)."""

    ks: NonNeg  # %
    k1: NonNeg
    k2: NonNeg
    g_hat: float = 0.0  # %
    alpha: NonNeg = 0.0


class Config(ControllerBase):
    """Modified S-plane controller (eq. 4-6, 17)."""

    kind: Literal["msc"]
    surge: AccumulatedSurge
    heave: Dof
    pitch: Dof
    yaw: Dof


class Gains(NamedTuple):
    """MSC gains per DOF (6,) (zeros where a DOF is not controlled); eq. 4, 17."""

    ks: np.ndarray  # %
    k1: np.ndarray  # per normalised error
    k2: np.ndarray  # per normalised error rate
    g_hat: np.ndarray  # % (static term, heave/pitch/yaw)
    alpha: np.ndarray  # speed exponent (heave/pitch/yaw)
    accumulation_time: float  # s, surge


def gains(cfg: Config) -> Gains:
    """The kernel arrays of a validated MSC configuration."""
    g = Gains(*(np.zeros(6) for _ in range(5)), accumulation_time=float(cfg.surge.accumulation_time))
    for name, i in CONTROLLED_DOFS.items():
        d = cfg.dof(name)
        g.ks[i], g.k1[i], g.k2[i] = d.ks, d.k1, d.k2
        if name != "surge":
            g.g_hat[i], g.alpha[i] = d.g_hat, d.alpha
    return g


#: Internals logged per DOF (name prefix, unit): the sliding variable and h(s).
INTERNALS = (("s", "1"), ("h", "1"))
#: Gains a tuning study searches by default (section.key; zero-valued ones are skipped).
TUNED = tuple(f"{d}.{k}" for d in CONTROLLED_DOFS for k in ("ks", "k1", "k2"))
#: Keys of the DOF sections that are gains (others, such as force_scale, are not searched).
GAIN_KEYS = ("ks", "k1", "k2", "g_hat", "alpha", "accumulation_time")

#: Largest exponent alpha u_n^2 of the MSC's speed gain exp(alpha u_n^2) (eq. 4) within the
#: vehicle's speed envelope: beyond ~709 the gain overflows to infinity, the law's output
#: becomes NaN where h(s) = 0, and every command would be held (invalid) for the run.
MAX_SPEED_GAIN_EXPONENT = 600.0


def check_vehicle(cfg: Config, vehicle) -> None:
    """exp(alpha (u / u_ref)^2) of eq. 4 stays finite up to the vehicle's envelope speed."""
    max_speed = vehicle.envelope.max_speed
    u_n = max_speed / cfg.controller.reference_speed
    for dof in ("heave", "pitch", "yaw"):
        alpha = cfg.dof(dof).alpha
        if alpha * u_n * u_n > MAX_SPEED_GAIN_EXPONENT:
            raise ConfigError(
                f"{cfg.source}: {dof}.alpha = {alpha:g}: the speed gain exp(alpha (u/u_ref)^2) overflows within "
                f"the vehicle's speed envelope (u <= {max_speed:g} m/s, u_ref = controller.reference_speed "
                f"{cfg.controller.reference_speed:g} m/s); rule: alpha <= "
                f"{MAX_SPEED_GAIN_EXPONENT / (u_n * u_n):.4g}")


# --------------------------------------------------------------------------- eq. 4
@njit(cache=True)
def _feedback_kernel(ks, alpha, u_n, h):
    """The feedback part of eq. 4, Ks exp(alpha u_n^2) h(s), % of the DOF's authority."""
    return ks * math.exp(alpha * u_n * u_n) * h


def msc_output(s: float, g_hat: float, ks: float, alpha: float, u_n: float) -> float:
    """MSC output f_i of eq. 4 / 17 (i = 2..6), percent: G_hat + Ks exp(alpha u_n^2) h(s).

    Parameters
    ----------
    s : float
        Sliding variable k1 e + k2 e_dot (eq. 5), dimensionless.
    g_hat : float
        Estimated static force (residual buoyancy / restoring moment), %.
    ks : float
        Gain, %, >= 0.
    alpha : float
        Speed-compensation exponent, dimensionless, >= 0.
    u_n : float
        Normalised forward speed u / u_ref (D4), dimensionless.
    """
    if ks < 0.0 or alpha < 0.0:
        raise ValueError(f"MSC needs Ks >= 0 and alpha >= 0 (Ks={ks}, alpha={alpha})")
    return float(g_hat) + _feedback_kernel(float(ks), float(alpha), float(u_n), _s_curve_kernel(float(s)))


@njit(cache=True)
def _step(g, e_n, ed_n, u_n, dt, limit, mem, fb, static, mem_out, internals):
    """MSC (eq. 17) on the controlled DOFs; arrays (6,), written for those DOFs only.

    Surge: f_1 = clip(f_1 + Ks1 h(s1) dt / T_acc) (static part); heave/pitch/yaw: eq. 4,
    f = G_hat (static) + Ks exp(alpha u_n^2) h(s) (feedback). ``internals`` (12,): s, h.
    """
    for a in range(CONTROLLED_INDEX.shape[0]):
        i = CONTROLLED_INDEX[a]
        s, h = _surface_kernel(g.k1[i], g.k2[i], e_n[i], ed_n[i])
        if i == 0:
            _accumulated_surge_kernel(g.ks[0], g.accumulation_time, h, dt, limit, mem, fb, static, mem_out)
        else:
            fb[i] = _feedback_kernel(g.ks[i], g.alpha[i], u_n, h)
            static[i] = g.g_hat[i]
            mem_out[i] = mem[i]
        internals[i] = s
        internals[6 + i] = h


@njit(cache=True)
def _trim_memory(g, trim_pct, mem_out):
    """Memories at trim: the surge accumulator = the trim force (% of force_scale, within
    +-100 %); heave, pitch and yaw have no memory (their static term is G_hat)."""
    for a in range(CONTROLLED_INDEX.shape[0]):
        i = CONTROLLED_INDEX[a]
        mem_out[i] = _clip(trim_pct[i], -100.0, 100.0) if i == 0 else 0.0


def design_section(d: DesignInputs) -> dict:
    """The gain procedure's section for one DOF: the surfaces, alpha and G_hat as derived."""
    return surface_section(d, alpha=d.alpha, g_hat=d.g_hat)


def design_description(vehicle_name: str, design_speed: float) -> str:
    """The designed file's ``[controller] description``: the paper's gains and the design speed u* (m/s)."""
    return f"MSC (eq. 4-6, 17) for {vehicle_name}: the paper's gains, the rest by the gain procedure at u* = " \
           f"{design_speed:.4g} m/s"


step = _step
trim_memory = _trim_memory
