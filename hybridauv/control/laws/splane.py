"""The S-plane controller (eq. 3) with the bounded adaptive offset (D3).

Heave, pitch and yaw: f = Ks (h(s) + dOmega), s = k1 e + k2 e_dot (eq. 5), h the S curve;
Ks h(s) is feedback (% of the DOF's authority at the current speed) and Ks dOmega the
static part (% of force_scale). The paper gives no law for dOmega; ours (D3) integrates
the normalised error inside a band and freezes while the output is saturated. Surge
accumulates exactly as the MSC's (eq. 17, i = 1): that law has neither of the MSC's two
modifications, so it is the S-plane's surge too. With the MSC's modifications off
(alpha = 0, G_hat = 0) and the offset off, the MSC and the S-plane are the same arithmetic.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import numpy as np
from numba import njit

from ...core.state import CONTROLLED_DOFS, CONTROLLED_INDEX
from ..config import AccumulatedSurge, ControllerBase, DesignInputs, DofBase, NonNeg, surface_section
from ..shapes import _accumulated_surge_kernel, _clip, _surface_kernel

__all__ = ["KIND", "SUMMARY", "Dof", "Config", "Gains", "gains", "INTERNALS", "TUNED", "GAIN_KEYS",
           "check_vehicle", "design_section", "design_description", "splane_output", "splane_offset_update"]

KIND = "splane"
SUMMARY = "S-plane (eq. 3): Ks (h(s) + dOmega) with a bounded adaptive offset"


class Dof(DofBase):
    """S-plane (eq. 3) with the bounded adaptive offset (D3): f = ks h(s) percent of the
    authority + ks dOmega percent of force_scale."""

    ks: NonNeg = 100.0  # %: output gain (100 = Omega is the fraction of full authority)
    k1: NonNeg
    k2: NonNeg
    offset_rate: NonNeg = 0.0  # 1/s
    offset_band: NonNeg = 1.0  # normalised |e_n| below which dOmega adapts
    offset_max: NonNeg = 0.5  # normalised bound on |dOmega|
    #: s: dOmega adapts only while the error extrapolated this far ahead, e + T_g e_dot, keeps
    #: the error's sign (0: no gate; D3, docs/control.md "integral gate")
    offset_gate_time: NonNeg = 0.0


class Config(ControllerBase):
    """Plain S-plane controller on every DOF (eq. 3)."""

    kind: Literal["splane"]
    surge: AccumulatedSurge
    heave: Dof
    pitch: Dof
    yaw: Dof


class Gains(NamedTuple):
    """S-plane gains per DOF (6,); eq. 3 with the bounded adaptive offset (D3)."""

    ks: np.ndarray  # %
    k1: np.ndarray
    k2: np.ndarray
    offset_rate: np.ndarray  # 1/s
    offset_band: np.ndarray  # normalised
    offset_max: np.ndarray  # normalised
    offset_gate: np.ndarray  # gate time in normalised units, T_g rate_scale / error_scale (s)
    accumulation_time: float  # s, surge (the MSC's accumulated law)


def gains(cfg: Config) -> Gains:
    """The kernel arrays of a validated S-plane configuration."""
    g = Gains(*(np.zeros(6) for _ in range(7)), accumulation_time=float(cfg.surge.accumulation_time))
    for name, i in CONTROLLED_DOFS.items():
        d = cfg.dof(name)
        g.ks[i], g.k1[i], g.k2[i] = d.ks, d.k1, d.k2
        if name != "surge":
            g.offset_rate[i], g.offset_band[i], g.offset_max[i] = d.offset_rate, d.offset_band, d.offset_max
            g.offset_gate[i] = d.offset_gate_time * d.rate_scale / d.error_scale
    return g


INTERNALS = (("s", "1"), ("h", "1"))
TUNED = tuple(f"{d}.{k}" for d in CONTROLLED_DOFS for k in ("k1", "k2"))
GAIN_KEYS = ("ks", "k1", "k2", "offset_rate", "accumulation_time")


def check_vehicle(cfg: Config, vehicle) -> None:
    """The S-plane has no rule of its own against the vehicle."""


# --------------------------------------------------------------------------- eq. 3
def splane_output(e_n: float, e_dot_n: float, k1: float, k2: float, offset: float = 0.0) -> float:
    """S-plane controller output Omega of eq. 3 (normalised force, 1 = full authority):
    Omega = 2 / (1 + exp(-k1 e_n - k2 e_dot_n)) - 1 + dOmega.

    Parameters
    ----------
    e_n, e_dot_n : float
        Normalised error and error rate (error / error_scale, rate / rate_scale).
    k1, k2 : float
        Non-negative gains.
    offset : float
        Adaptive offset dOmega (see :func:`splane_offset_update`).
    """
    if k1 < 0.0 or k2 < 0.0:
        raise ValueError(f"S-plane gains must be >= 0 (k1={k1}, k2={k2})")
    _, h = _surface_kernel(float(k1), float(k2), float(e_n), float(e_dot_n))
    return h + float(offset)


@njit(cache=True)
def _integral_gate_open(e_n, ed_n, gate):
    """True while the error extrapolated ``gate`` ahead, e + T_g e_dot, keeps the error's
    sign (conditional integration, D3): the integral stays out while the feedback alone
    is closing the error faster than |e| / T_g (a transient the loop removes by itself:
    integrating it winds the integral up and the response overshoots), and learns while
    the error is steady, growing or closing slower (a static force only the integral
    removes). ``gate`` = T_g in normalised units (T_g rate_scale / error_scale); 0: open."""
    return e_n * (e_n + gate * ed_n) >= 0.0


@njit(cache=True)
def _offset_update_kernel(offset, e_n, ed_n, omega, rate, dt, band, offset_max, gate):
    """Bounded adaptive-offset law for dOmega of eq. 3 (the paper gives none; D3).

    dOmega <- clip(dOmega + rate * e_n * dt, -offset_max, offset_max), applied only while
    the error is inside the band where the surface is near-linear (|e_n| <= band:
    conditional integration, the PID's rule) and not closing by the feedback alone faster
    than |e| / T_g (:func:`_integral_gate_open`: the integral does not wind up on a
    step's approach), and frozen when the output is saturated (|Omega| >= 1) in the
    direction the update would push (anti-windup). The error rate only closes the gate
    while the error shrinks fast: a disturbance that appears while the reference moves (a
    weight change during a depth sinusoid) is learnt too.

    Parameters
    ----------
    offset : float
        Current dOmega, normalised.
    e_n, ed_n : float
        Normalised error and error rate.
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
    gate : float
        Gate time T_g in normalised units (s; 0: no gate).
    """
    if abs(e_n) > band or not _integral_gate_open(e_n, ed_n, gate):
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


def splane_offset_update(offset: float, e_n: float, omega: float, rate: float, dt: float, band: float,
                         offset_max: float, e_dot_n: float = 0.0, gate_time: float = 0.0) -> float:
    """One step of the bounded adaptive-offset law of eq. 3 (see the kernel for the rule;
    ``e_dot_n`` the normalised error rate, ``gate_time`` T_g in normalised units, s)."""
    if rate < 0.0 or dt <= 0.0 or band < 0.0 or offset_max < 0.0 or gate_time < 0.0:
        raise ValueError("rate, band, offset_max, gate_time must be >= 0 and dt > 0")
    return _offset_update_kernel(float(offset), float(e_n), float(e_dot_n), float(omega), float(rate), float(dt),
                                 float(band), float(offset_max), float(gate_time))


@njit(cache=True)
def _step(g, e_n, ed_n, u_n, dt, limit, mem, fb, static, mem_out, internals):
    """S-plane (eq. 3) on the controlled DOFs: f = Ks h(s) (feedback) + Ks dOmega (static),
    dOmega the bounded adaptive offset (D3); surge as the MSC's (eq. 17, i = 1).
    ``internals`` (12,): s, h."""
    for a in range(CONTROLLED_INDEX.shape[0]):
        i = CONTROLLED_INDEX[a]
        s, h = _surface_kernel(g.k1[i], g.k2[i], e_n[i], ed_n[i])
        if i == 0:
            _accumulated_surge_kernel(g.ks[0], g.accumulation_time, h, dt, limit, mem, fb, static, mem_out)
        else:
            fb[i] = g.ks[i] * h
            static[i] = g.ks[i] * mem[i]
            mem_out[i] = _offset_update_kernel(mem[i], e_n[i], ed_n[i], h + mem[i], g.offset_rate[i], dt,
                                               g.offset_band[i], g.offset_max[i], g.offset_gate[i])
        internals[i] = s
        internals[6 + i] = h


@njit(cache=True)
def _trim_memory(g, trim_pct, mem_out):
    """Memories at trim: surge accumulator = trim (within +-100 %); offset = trim / Ks
    (within +-offset_max; 0 where Ks = 0)."""
    for a in range(CONTROLLED_INDEX.shape[0]):
        i = CONTROLLED_INDEX[a]
        if i == 0:
            mem_out[i] = _clip(trim_pct[i], -100.0, 100.0)
        else:
            ks = g.ks[i]
            mem_out[i] = _clip(trim_pct[i] / ks, -g.offset_max[i], g.offset_max[i]) if ks > 0.0 else 0.0


step = _step
trim_memory = _trim_memory


def design_description(vehicle_name: str, design_speed: float) -> str:
    """The ``[controller] description`` of the designed file (design speed in m/s)."""
    return (f"S-plane (eq. 3) for {vehicle_name}: the MSC's surfaces without its two modifications "
            f"(adaptive offset instead of G_hat, no speed factor)")


def design_section(d: DesignInputs) -> dict:
    """The MSC's surfaces without alpha and G_hat; the offset integrates as the PID does."""
    return surface_section(d, offset_rate=d.integral_rate, offset_band=d.integral_band, offset_max=1.0,
                           offset_gate_time=d.integral_gate_time)
