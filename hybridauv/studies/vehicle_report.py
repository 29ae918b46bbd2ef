"""What a vehicle file gives: its derived quantities (``hybridauv vehicles FILE``).

A user's own vehicle is checked before any run: the file is validated on load, then the
quantities a control engineer reads first are derived from the same plant the simulation
uses (SI): mass, displaced volume, net buoyancy B - W, CG - CB, the steady speed at full
thrust (every propeller at its rpm limit, level and straight), and the authority of each
controlled DOF (the most force or moment its actuators give, with eq. 2's switching weight)
against speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..actuators.models import build_actuators
from ..allocation.distribution import allocation_masks
from ..control.config import Allocation
from ..simulation.plant import build_plant
from .design import DOF_INDEX, PAPER, _actuator_groups, _authority
# the full-thrust speed is also the top of the design's checked envelope: defined there
from .design_check import SPEED_BISECTIONS, full_thrust_speed, surge_acceleration

__all__ = ["SPEED_BISECTIONS", "VehicleSummary", "surge_acceleration", "full_thrust_speed",
           "vehicle_summary", "summary_lines"]

@dataclass(frozen=True)
class VehicleSummary:
    """Derived quantities of a vehicle (SI; ``authority``: speed -> DOF -> N or N m)."""

    name: str
    form: str
    mass: float  # kg
    displaced_volume: float  # m^3
    net_buoyancy: float  # N, B - W (> 0: floats up)
    cg_minus_cb: tuple[float, float, float]  # m, body axes (z > 0: CG below CB, stable)
    full_thrust_speed: float  # m/s (nan: the vehicle has no propeller)
    cruise_speed: float
    max_speed: float
    max_depth: float
    authority: dict
    allocation: dict


def vehicle_summary(vehicle, speeds=None) -> VehicleSummary:
    """The derived quantities of ``vehicle``; authority at ``speeds`` (default: at rest, the
    switching band's edges, cruise, design maximum and full-thrust speed)."""
    plant = build_plant(vehicle)
    body = plant.body
    env = vehicle.environment
    top = full_thrust_speed(vehicle, plant)
    if speeds is None:
        speeds = [0.0, PAPER["u1"], PAPER["u2"], vehicle.vehicle.cruise_speed, vehicle.vehicle.max_speed]
        speeds += [top] if np.isfinite(top) else []
    speeds = sorted({round(float(s), 3) for s in speeds})
    groups = _actuator_groups(vehicle)
    thr, srf = allocation_masks(vehicle, Allocation(**groups))
    act = build_actuators(vehicle)
    authority = {}
    for s in speeds:
        a = _authority(act, thr, srf, s, PAPER["u1"], PAPER["u2"])
        authority[s] = {dof: float(a[i]) for dof, i in DOF_INDEX.items()}
    return VehicleSummary(
        name=vehicle.name, form=getattr(vehicle, "form", "matrix"), mass=float(body.mass),
        displaced_volume=float(body.buoyancy / (env.rho * env.g)), net_buoyancy=float(body.buoyancy - body.weight),
        cg_minus_cb=tuple(float(v) for v in body.r_g - body.r_b), full_thrust_speed=float(top),
        cruise_speed=float(vehicle.vehicle.cruise_speed), max_speed=float(vehicle.vehicle.max_speed),
        max_depth=float(vehicle.envelope.max_depth), authority=authority,
        allocation={d: sorted(g["thrusters"] + g["surfaces"]) for d, g in groups.items()})


def summary_lines(s: VehicleSummary, source: str) -> list[str]:
    """The summary as the lines ``hybridauv vehicles FILE`` prints."""
    dx, dy, dz = s.cg_minus_cb
    lines = [f"{source}: vehicle '{s.name}' ({s.form} form) is valid",
             f"  mass                 {s.mass:.4g} kg",
             f"  displaced volume     {s.displaced_volume:.4g} m^3",
             f"  net buoyancy B - W   {s.net_buoyancy:+.4g} N ({'floats up' if s.net_buoyancy > 0 else 'sinks' if s.net_buoyancy < 0 else 'neutral'})",
             f"  CG - CB              [{dx:+.4g}, {dy:+.4g}, {dz:+.4g}] m (body axes; z > 0: CG below CB)",
             f"  speed at full thrust {s.full_thrust_speed:.3f} m/s (cruise {s.cruise_speed:g}, design maximum "
             f"{s.max_speed:g} m/s)",
             f"  depth limit          {s.max_depth:g} m (envelope.max_depth)",
             "  actuators per DOF    " + "; ".join(f"{d}: {', '.join(a) or '-'}" for d, a in s.allocation.items()),
             "  authority against speed (N for surge and heave, N m for pitch and yaw):",
             "    speed [m/s] |      surge |      heave |      pitch |        yaw"]
    for speed, a in s.authority.items():
        lines.append(f"    {speed:11.3f} | " + " | ".join(f"{a[d]:10.4g}" for d in ("surge", "heave", "pitch", "yaw")))
    return lines
