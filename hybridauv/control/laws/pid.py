"""The PID baseline with anti-windup, on the stack's interface.

f = clip(kp e + kd e_dot, -limit, limit) + I percent, I = Ki int e dt stored already
multiplied by Ki (simple-pid's habit: retuning Ki changes no output at the instant of the
change). P and D are feedback (% of the DOF's authority at the current speed), bounded to
the DOF's ``output_limit`` as the S-plane's Ks h(s) is bounded to Ks (issue 18: every law
reaches the same output range; an unbounded P + D demanded 957 % of OID-I's pitch authority
in Fig. 6 and flew the vehicle out of the water); I is the static part (% of force_scale).
Conditional integration (only while |e| <= integral_band and the bounded P + D is not
saturated in the error's direction), bounded to |I| <= integral_limit.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, NamedTuple

import numpy as np
from numba import njit
from pydantic import Field

from ...core.state import CONTROLLED_DOFS, CONTROLLED_INDEX, N_DOF
from ..config import ControllerBase, DesignInputs, DofBase, NonNeg
from ..shapes import _clip
from .splane import _integral_gate_open

__all__ = ["KIND", "SUMMARY", "Dof", "Config", "Gains", "gains", "INTERNALS", "TUNED", "GAIN_KEYS",
           "check_vehicle", "design_section", "design_description", "pid_output"]

KIND = "pid"
SUMMARY = "PID with anti-windup (conditional integration, bounded integral term)"


class Dof(DofBase):
    """PID with anti-windup; f = kp e + ki int e + kd e_dot percent (normalised e)."""

    kp: NonNeg
    ki: NonNeg = 0.0
    kd: NonNeg = 0.0
    integral_limit: NonNeg = 100.0  # %, bound on |ki int e|
    integral_band: Annotated[float, Field(gt=0.0, allow_inf_nan=True)] = math.inf  # error units (after error_scale): integrate only while |e| <= band
    #: s: integrate only while the error extrapolated this far ahead, e + T_g e_dot, keeps
    #: the error's sign (0: no gate; the S-plane offset's rule, docs/control.md "integral gate")
    integral_gate_time: NonNeg = 0.0


class Config(ControllerBase):
    """PID baseline with anti-windup on every DOF."""

    kind: Literal["pid"]
    surge: Dof
    heave: Dof
    pitch: Dof
    yaw: Dof


class Gains(NamedTuple):
    """PID gains per DOF (6,); % per normalised error (x s, / s)."""

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    integral_limit: np.ndarray  # %, bound on the stored integral term
    integral_band: np.ndarray  # normalised error units
    integral_gate: np.ndarray  # gate time in normalised units, T_g rate_scale / error_scale (s)


def gains(cfg: Config) -> Gains:
    """The kernel arrays of a validated PID configuration."""
    g = Gains(np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6), np.full(6, np.inf), np.zeros(6))
    for name, i in CONTROLLED_DOFS.items():
        d = cfg.dof(name)
        g.kp[i], g.ki[i], g.kd[i] = d.kp, d.ki, d.kd
        g.integral_limit[i], g.integral_band[i] = d.integral_limit, d.integral_band
        g.integral_gate[i] = d.integral_gate_time * d.rate_scale / d.error_scale
    return g


INTERNALS = (("pid_p", "%"), ("pid_i", "%"), ("pid_d", "%"))
TUNED = tuple(f"{d}.{k}" for d in CONTROLLED_DOFS for k in ("kp", "ki", "kd"))
GAIN_KEYS = ("kp", "ki", "kd")


def check_vehicle(cfg: Config, vehicle) -> None:
    """The PID has no rule of its own against the vehicle."""


@njit(cache=True)
def _pid_kernel(e, e_dot, integral, kp, ki, kd, dt, f_min, f_max, integral_limit, integral_band, integral_gate):
    """PID with anti-windup; returns (f, new_integral), percent (module doc).

    f = clip(kp e + kd e_dot, f_min, f_max) + new_integral: the proportional and derivative
    terms are bounded to the output range, the integral to +-integral_limit.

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
        Bounds of the P + D part, %.
    integral_limit : float
        Bound on the integral term |I|, %.
    integral_band : float
        The integral only runs while |e| <= integral_band (error units; inf = always).
    integral_gate : float
        Gate time T_g (s, normalised units; 0 = no gate): the integral only runs while
        e (e + T_g e_dot) >= 0 (the S-plane offset's gate, :func:`~hybridauv.control.laws.splane._integral_gate_open`).
    """
    pd = kp * e + kd * e_dot
    new_integral = integral
    if abs(e) <= integral_band and _integral_gate_open(e, e_dot, integral_gate) and \
            not ((pd >= f_max and e > 0.0) or (pd <= f_min and e < 0.0)):
        new_integral = integral + ki * e * dt
        if new_integral > integral_limit:
            new_integral = integral_limit
        elif new_integral < -integral_limit:
            new_integral = -integral_limit
    if pd > f_max:
        pd = f_max
    elif pd < f_min:
        pd = f_min
    return pd + new_integral, new_integral


def pid_output(e: float, e_dot: float, integral: float, kp: float, ki: float, kd: float,
               dt: float, f_min: float = -100.0, f_max: float = 100.0,
               integral_limit: float = 100.0, integral_band: float = math.inf,
               integral_gate: float = 0.0) -> tuple[float, float]:
    """PID with anti-windup (conditional integration + bounded integral term) and the P + D
    part bounded to [f_min, f_max]; returns (f %, new integral term %). ``integral`` is
    ki x int e dt (module doc)."""
    if min(kp, ki, kd) < 0.0 or dt <= 0.0 or f_min >= f_max or integral_limit < 0.0 or integral_band < 0.0 \
            or integral_gate < 0.0:
        raise ValueError("PID needs kp, ki, kd >= 0, dt > 0, f_min < f_max, integral_limit >= 0, "
                         "integral_band >= 0, integral_gate >= 0")
    return _pid_kernel(float(e), float(e_dot), float(integral), float(kp), float(ki), float(kd), float(dt),
                       float(f_min), float(f_max), float(integral_limit), float(integral_band), float(integral_gate))


@njit(cache=True)
def _step(g, e_n, ed_n, u_n, dt, limit, mem, fb, static, mem_out, internals):
    """PID on the controlled DOFs: P + D feedback, the integral term (the memory, %) as the
    static part. ``internals`` (18,): the P, I and D terms, %."""
    for a in range(CONTROLLED_INDEX.shape[0]):
        i = CONTROLLED_INDEX[a]
        f, mem_out[i] = _pid_kernel(e_n[i], ed_n[i], mem[i], g.kp[i], g.ki[i], g.kd[i], dt,
                                    -limit[i], limit[i], g.integral_limit[i], g.integral_band[i],
                                    g.integral_gate[i])
        internals[i] = g.kp[i] * e_n[i]
        internals[N_DOF + i] = mem_out[i]
        internals[2 * N_DOF + i] = g.kd[i] * ed_n[i]
        static[i] = mem_out[i]
        fb[i] = f - mem_out[i]


@njit(cache=True)
def _trim_memory(g, trim_pct, mem_out):
    """Memories at trim: every integral term = the trim force (within +-integral_limit)."""
    for a in range(CONTROLLED_INDEX.shape[0]):
        i = CONTROLLED_INDEX[a]
        lim = g.integral_limit[i]
        mem_out[i] = _clip(trim_pct[i], -lim, lim)


step = _step
trim_memory = _trim_memory


def design_description(vehicle_name: str, design_speed: float) -> str:
    """The ``[controller] description`` of the designed file (design speed in m/s)."""
    return f"PID for {vehicle_name}: the S-plane surface linearised at e = 0, the same integral"


def design_section(d: DesignInputs) -> dict:
    """The S-plane surface linearised at e = 0 (h(s) ~ s / 2), with the same integral; surge:
    the accumulated law linearised at the design speed (a PI on the speed error)."""
    if d.dof == "surge":
        k_acc = d.ks / (2.0 * d.accumulation_time)
        kp = k_acc * d.k2 / d.base["rate_scale"] * (d.force_scale / d.authority)
        # no band (the accumulator has none): with one, a P too weak to bring the error into
        # it leaves a steady speed error (REMUS 100, 0.165 m/s after a 0.48 m/s step down)
        return dict(d.base, kp=kp, ki=k_acc * d.k1, kd=0.0, integral_limit=100.0, integral_band=math.inf,
                    output_limit=100.0)
    return dict(d.base, kp=d.ks * d.k1 / 2.0, ki=d.ks * d.integral_rate, kd=d.ks * d.k2 / 2.0,
                integral_limit=100.0, integral_band=d.integral_band, integral_gate_time=d.integral_gate_time,
                output_limit=d.ks)
