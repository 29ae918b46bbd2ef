"""The stack's law kernels: one small kernel per law over its own gain arrays.

Every law sees the same inputs for each controlled DOF (surge X, heave Z, pitch M, yaw N):
the normalised error e_n and error rate e_dot_n, the normalised speed u_n, the period dt
and the DOF's memory (MSC/S-plane surge accumulator, S-plane adaptive offset, PID
integral), and writes the same outputs: the law output f (percent of the DOF's authority),
the new memory, and the internals logged in ``info`` (s, h(s), and the P, I, D terms).

* :func:`msc_law_kernel` - eq. 17: surge by output accumulation, heave/pitch/yaw
  f = G_hat + Ks exp(alpha u_n^2) h(s) (eq. 4);
* :func:`splane_law_kernel` - eq. 3: the same surface and surge accumulation, output
  Ks (h(s) + dOmega) with the bounded adaptive offset dOmega;
* :func:`pid_law_kernel` - PID, integral stored already multiplied by Ki (bumpless
  retuning, as simple-pid does).

:func:`law_step_kernel` is the one step interface: it picks the kernel by the integer law
code of the configuration (no string dispatch in the loop). The MSC and the S-plane share
:func:`surface_kernel` and :func:`surge_law_kernel`, so with the MSC's two modifications
off (alpha = 0, G_hat = 0) and the S-plane's offset off the two laws are the same
arithmetic (a test checks it to 1e-12 over a run).

Each law writes a feedback part (percent of the DOF's authority at the current speed) and
a static part (percent of the DOF's fixed force_scale): see the comment above the laws.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from ..control.config import CONTROLLED_DOFS, MscConfig, PidConfig, SplaneConfig
from ..control.laws import (
    pid_output_kernel,
    s_curve_kernel,
    splane_offset_update_kernel,
    surge_accumulate_kernel,
)

# Law codes.
LAW_SPLANE = 0
LAW_MSC = 1
LAW_PID = 2

#: Controlled DOF indices in the 6-DOF force vector (X, Z, M, N), surge first.
CONTROLLED_INDEX = np.array(sorted(CONTROLLED_DOFS.values()), dtype=np.int64)


class MscGains(NamedTuple):
    """MSC gains per DOF (6,) (zeros where a DOF is not controlled); eq. 4, 17."""

    ks: np.ndarray  # %
    k1: np.ndarray  # per normalised error
    k2: np.ndarray  # per normalised error rate
    g_hat: np.ndarray  # % (static term, heave/pitch/yaw)
    alpha: np.ndarray  # speed exponent (heave/pitch/yaw)
    accumulation_time: float  # s, surge


class SplaneGains(NamedTuple):
    """S-plane gains per DOF (6,); eq. 3 with the bounded adaptive offset (D3)."""

    ks: np.ndarray  # %
    k1: np.ndarray
    k2: np.ndarray
    offset_rate: np.ndarray  # 1/s
    offset_band: np.ndarray  # normalised
    offset_max: np.ndarray  # normalised
    accumulation_time: float  # s, surge (the MSC's accumulated law)


class PidGains(NamedTuple):
    """PID gains per DOF (6,); % per normalised error (x s, / s)."""

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    integral_limit: np.ndarray  # %, bound on the stored integral term
    integral_band: np.ndarray  # normalised error units


def _z6():
    return np.zeros(6)


def empty_msc() -> MscGains:
    return MscGains(_z6(), _z6(), _z6(), _z6(), _z6(), 1.0)


def empty_splane() -> SplaneGains:
    return SplaneGains(_z6(), _z6(), _z6(), _z6(), _z6(), _z6(), 1.0)


def empty_pid() -> PidGains:
    return PidGains(_z6(), _z6(), _z6(), _z6(), np.full(6, np.inf))


def msc_gains(cfg: MscConfig) -> MscGains:
    g = empty_msc()
    acc = 1.0
    for name, i in CONTROLLED_DOFS.items():
        d = cfg.dof(name)
        g.ks[i], g.k1[i], g.k2[i] = d.ks, d.k1, d.k2
        if name == "surge":
            acc = d.accumulation_time
        else:
            g.g_hat[i], g.alpha[i] = d.g_hat, d.alpha
    return g._replace(accumulation_time=float(acc))


def splane_gains(cfg: SplaneConfig) -> SplaneGains:
    g = empty_splane()
    for name, i in CONTROLLED_DOFS.items():
        d = cfg.dof(name)
        g.ks[i], g.k1[i], g.k2[i] = d.ks, d.k1, d.k2
        if name != "surge":
            g.offset_rate[i], g.offset_band[i], g.offset_max[i] = d.offset_rate, d.offset_band, d.offset_max
    return g._replace(accumulation_time=float(cfg.surge.accumulation_time))


def pid_gains(cfg: PidConfig) -> PidGains:
    g = empty_pid()
    for name, i in CONTROLLED_DOFS.items():
        d = cfg.dof(name)
        g.kp[i], g.ki[i], g.kd[i] = d.kp, d.ki, d.kd
        g.integral_limit[i], g.integral_band[i] = d.integral_limit, d.integral_band
    return g


@njit(cache=True)
def _clip(x, lo, hi):
    return lo if x < lo else (hi if x > hi else x)


# --------------------------------------------------------------------------- shared parts
@njit(cache=True)
def surface_kernel(k1, k2, e_n, e_dot_n):
    """Sliding variable s = k1 e_n + k2 e_dot_n (section 3's form of eq. 5) and h(s) (eq. 6, D6)."""
    s = k1 * e_n + k2 * e_dot_n
    return s, s_curve_kernel(s)


@njit(cache=True)
def surge_law_kernel(g, h, dt, limit, mem, fb, static, mem_out):
    """Surge (eq. 17, i = 1), one law for the MSC and the S-plane: the output accumulates
    Ks1 h(s1) dt / T_acc, bounded to +-limit percent; all of it is the static part."""
    static[0] = surge_accumulate_kernel(mem[0], g.ks[0], h, dt, g.accumulation_time, -limit[0], limit[0])
    fb[0] = 0.0
    mem_out[0] = static[0]


# --------------------------------------------------------------------------- the laws
# Every law writes two parts per DOF: ``fb``, the feedback part in percent of the DOF's
# authority at the current speed, and ``static``, the part that stands for a force (the
# MSC's G_hat, the S-plane's adaptive offset, the PID integral, the surge accumulator) in
# percent of the DOF's fixed force_scale (docs/control.md, "Authority").
@njit(cache=True)
def msc_law_kernel(g, e_n, ed_n, u_n, dt, limit, mem, fb, static, mem_out, s_out, h_out):
    """MSC (eq. 17) on the controlled DOFs; arrays (6,), written for those DOFs only.

    Surge: f_1 = clip(f_1 + Ks1 h(s1) dt / T_acc) (static part); heave/pitch/yaw: eq. 4,
    f = G_hat (static) + Ks exp(alpha u_n^2) h(s) (feedback).
    """
    for a in range(CONTROLLED_INDEX.shape[0]):
        i = CONTROLLED_INDEX[a]
        s, h = surface_kernel(g.k1[i], g.k2[i], e_n[i], ed_n[i])
        if i == 0:
            surge_law_kernel(g, h, dt, limit, mem, fb, static, mem_out)
        else:
            fb[i] = g.ks[i] * math.exp(g.alpha[i] * u_n * u_n) * h
            static[i] = g.g_hat[i]
            mem_out[i] = mem[i]
        s_out[i] = s
        h_out[i] = h


@njit(cache=True)
def splane_law_kernel(g, e_n, ed_n, u_n, dt, limit, mem, fb, static, mem_out, s_out, h_out):
    """S-plane (eq. 3) on the controlled DOFs: f = Ks h(s) (feedback) + Ks dOmega (static),
    dOmega the bounded adaptive offset (D3).

    Surge accumulates exactly as the MSC's (eq. 17, i = 1): that law has neither of the
    MSC's two modifications, so it is the S-plane's surge too.
    """
    for a in range(CONTROLLED_INDEX.shape[0]):
        i = CONTROLLED_INDEX[a]
        s, h = surface_kernel(g.k1[i], g.k2[i], e_n[i], ed_n[i])
        if i == 0:
            surge_law_kernel(g, h, dt, limit, mem, fb, static, mem_out)
        else:
            fb[i] = g.ks[i] * h
            static[i] = g.ks[i] * mem[i]
            mem_out[i] = splane_offset_update_kernel(mem[i], e_n[i], ed_n[i], h + mem[i], g.offset_rate[i],
                                                     dt, g.offset_band[i], g.offset_max[i])
        s_out[i] = s
        h_out[i] = h


@njit(cache=True)
def pid_law_kernel(g, e_n, ed_n, dt, limit, mem, fb, static, mem_out, p_out, i_out, d_out):
    """PID with anti-windup: P + D feedback, the integral term Ki int e (the memory, %) as
    the static part, so retuning Ki changes no output (bumpless).

    The integral runs only while |e_n| <= integral_band and the output is not saturated in
    the error's direction (conditional integration), bounded to +-integral_limit.
    """
    for a in range(CONTROLLED_INDEX.shape[0]):
        i = CONTROLLED_INDEX[a]
        f, mem_out[i] = pid_output_kernel(e_n[i], ed_n[i], mem[i], g.kp[i], g.ki[i], g.kd[i], dt,
                                          -limit[i], limit[i], g.integral_limit[i], g.integral_band[i])
        p_out[i] = g.kp[i] * e_n[i]
        i_out[i] = mem_out[i]
        d_out[i] = g.kd[i] * ed_n[i]
        static[i] = mem_out[i]
        fb[i] = f - mem_out[i]


@njit(cache=True)
def law_step_kernel(law, msc, splane, pid, e_n, ed_n, u_n, dt, limit, mem, fb, static, mem_out,
                    s_out, h_out, p_out, i_out, d_out):
    """The one step interface of the laws: the kernel of ``law`` (integer code LAW_*)."""
    if law == LAW_MSC:
        msc_law_kernel(msc, e_n, ed_n, u_n, dt, limit, mem, fb, static, mem_out, s_out, h_out)
    elif law == LAW_SPLANE:
        splane_law_kernel(splane, e_n, ed_n, u_n, dt, limit, mem, fb, static, mem_out, s_out, h_out)
    else:
        pid_law_kernel(pid, e_n, ed_n, dt, limit, mem, fb, static, mem_out, p_out, i_out, d_out)


@njit(cache=True)
def trim_memory_kernel(law, msc, splane, pid, trim_pct, mem_out):
    """Memories that make each law's output at zero error equal the trim force (bumpless
    start from trim; the same rule for every law).

    ``trim_pct`` (6,): the trim generalised force in percent of force_scale. Surge
    accumulator and PID integral term = trim; S-plane offset = trim / Ks; the MSC's
    heave, pitch and yaw have no memory (their static term is G_hat).
    """
    for a in range(CONTROLLED_INDEX.shape[0]):
        i = CONTROLLED_INDEX[a]
        if law == LAW_PID:
            lim = pid.integral_limit[i]
            mem_out[i] = _clip(trim_pct[i], -lim, lim)
        elif i == 0:
            mem_out[i] = _clip(trim_pct[i], -100.0, 100.0)
        elif law == LAW_SPLANE:
            ks = splane.ks[i]
            mem_out[i] = _clip(trim_pct[i] / ks, -splane.offset_max[i], splane.offset_max[i]) if ks > 0.0 else 0.0
        else:
            mem_out[i] = 0.0
