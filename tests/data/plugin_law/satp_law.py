"""A fourth control law from outside the package: saturated P with a trim feedforward.

f = clip(kp e, -saturation, saturation) (feedback, % of the DOF's authority) + the trim
force held from the start (static, % of force_scale). It exists to prove that a law is one
module: registered through the ``hybridauv.laws`` entry point (tests/test_laws.py), it runs
in ``run``, ``compare``, ``design`` and ``montecarlo`` with no change to the package.
"""

from __future__ import annotations

from typing import Annotated, Literal, NamedTuple

import numpy as np
from numba import njit
from pydantic import Field

from hybridauv.control.config import ControllerBase, DesignInputs, DofBase, NonNeg
from hybridauv.core.state import CONTROLLED_DOFS, CONTROLLED_INDEX

KIND = "satp"
SUMMARY = "saturated P with a trim feedforward (a test's fourth law)"


class Dof(DofBase):
    kp: NonNeg  # % per error unit
    saturation: Annotated[float, Field(gt=0.0, le=300.0)] = 100.0  # %


class Config(ControllerBase):
    kind: Literal["satp"]
    surge: Dof
    heave: Dof
    pitch: Dof
    yaw: Dof


class Gains(NamedTuple):
    kp: np.ndarray
    saturation: np.ndarray


def gains(cfg: Config) -> Gains:
    g = Gains(np.zeros(6), np.zeros(6))
    for name, i in CONTROLLED_DOFS.items():
        g.kp[i], g.saturation[i] = cfg.dof(name).kp, cfg.dof(name).saturation
    return g


INTERNALS = (("p", "%"),)
TUNED = tuple(f"{d}.kp" for d in CONTROLLED_DOFS)
GAIN_KEYS = ("kp", "saturation")


def check_vehicle(cfg: Config, vehicle) -> None:
    """No rule of its own."""


@njit(cache=True)
def step(g, e_n, ed_n, u_n, dt, limit, mem, fb, static, mem_out, internals):
    for a in range(CONTROLLED_INDEX.shape[0]):
        i = CONTROLLED_INDEX[a]
        p = g.kp[i] * e_n[i]
        sat = g.saturation[i]
        fb[i] = sat if p > sat else (-sat if p < -sat else p)
        static[i] = mem[i]
        mem_out[i] = mem[i]
        internals[i] = p


@njit(cache=True)
def trim_memory(g, trim_pct, mem_out):
    for a in range(CONTROLLED_INDEX.shape[0]):
        i = CONTROLLED_INDEX[a]
        mem_out[i] = min(100.0, max(-100.0, trim_pct[i]))


def design_description(vehicle_name: str, design_speed: float) -> str:
    return f"saturated P for {vehicle_name}: the S-plane surface's small-signal gain, saturated at 100 %"


def design_section(d: DesignInputs) -> dict:
    # h(s) ~ s / 2 near 0: the S-plane surface's proportional gain, Ks k1 / 2.
    return dict(d.base, kp=d.ks * d.k1 / 2.0, saturation=100.0)
