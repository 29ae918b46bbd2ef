"""Energy the actuators draw during a run, from the actuator models and the logged states.

The paper's reason for switching between thrusters and control surfaces is "to save energy
and ensure efficiency" (section 1.2): a tunnel thruster's jet is swept away at speed while
a control surface gains authority with speed. These functions turn a run log into the
energy each kind of actuator used, so that claim can be measured.

Models
------
* **Propeller** (physical model, :mod:`hybridauv.actuators.models`): shaft power
  ``P = Q(n, V_a) * 2 pi n`` with the model's own torque ``Q = rho D^5 K_Q(J) |n| n``
  (reverse: ``reverse_factor`` times the bollard value), ``n`` the logged shaft speed
  (rev/s) and ``V_a`` the axial inflow at the propeller (body velocity plus ``omega x r``).
  Power that the water would put back into the shaft (windmilling, ``Q n < 0``) is not
  recovered: ``P = max(Q 2 pi n, 0)``. A coefficient-form vehicle's table propeller has
  no torque model: its energy is NaN.
* **Tunnel thruster**: ideal actuator-disk (momentum-theory) power of the static thrust
  ``T`` it is producing (its logged state), divided by a figure of merit:
  ``P = |T|^(3/2) / (FM sqrt(2 rho A))``. The paper gives no tunnel size, so every tunnel
  is sized by one disk loading, ``A = T_max / DISK_LOADING``: 5000 N/m^2, a 0.25 m tunnel
  for OID-I's 25 kgf thrusters (0.77 kW at full thrust with FM = 0.5). At forward speed the
  thruster still turns and draws this power while the hull feels only ``T exp(-c u^2)``:
  that loss is what the switching avoids.
* **Control surfaces**: servo power is neglected; a deflected surface's drag is paid for by
  the propellers and appears in their energy.

Energies are integrated over the log's samples by the trapezoidal rule, in J.
"""

from __future__ import annotations

import math

import numpy as np

from ..actuators.models import (
    FORCE_PHYSICAL,
    PROPELLER,
    TUNNEL_THRUSTER,
    ActuatorArrays,
    T_MAX_THRUST,
    _propeller_torque,
)
from ..core.kernels import hot_kernel
from ..scenarios.schema import ENERGY_METRIC_NAMES

#: Static thrust per unit tunnel area at full thrust, N/m^2 (sizes every tunnel thruster).
DISK_LOADING = 5000.0
#: Figure of merit of a tunnel thruster: ideal (momentum) power / shaft power.
FIGURE_OF_MERIT = 0.5

#: The metric names of a run's energy (declared with the scenario schema's metric names).
ENERGY_METRICS = ENERGY_METRIC_NAMES


def propeller_power(act: ActuatorArrays, j: int, rpm, advance_speed) -> np.ndarray:
    """Shaft power of physical propeller ``j`` at each sample, W (>= 0; see module doc).

    Parameters
    ----------
    act : ActuatorArrays
        The vehicle's actuators (:func:`hybridauv.actuators.models.build_actuators`).
    j : int
        Index of a physical-model propeller.
    rpm : array_like, shape (n,)
        Shaft speed, rpm (the actuator's logged state).
    advance_speed : array_like, shape (n,)
        Axial inflow at the propeller, m/s.
    """
    if act.kind[j] != PROPELLER or act.force_model[j] != FORCE_PHYSICAL:
        raise ValueError(f"actuator {j} is not a physical-model propeller")
    rpm = np.ascontiguousarray(rpm, dtype=np.float64)
    va = np.ascontiguousarray(np.broadcast_to(np.asarray(advance_speed, dtype=np.float64), rpm.shape))
    torque = np.empty(rpm.shape[0])
    _propeller_torques(np.ascontiguousarray(act.par[j]), float(act.rho), rpm, va, torque)
    return np.maximum(torque * (2.0 * math.pi / 60.0) * rpm, 0.0)


@hot_kernel
def _propeller_torques(par, rho, rpm, advance_speed, out):
    """``out[i]``: the plant's own propeller torque (N m) at sample i, one kernel call for
    the whole log (a Python call per sample cost ~2 us each, ~0.4 s per reproduce)."""
    for i in range(rpm.shape[0]):
        out[i] = _propeller_torque(par, rho, rpm[i], advance_speed[i])


def tunnel_power(act: ActuatorArrays, j: int, thrust) -> np.ndarray:
    """Shaft power of tunnel thruster ``j`` producing static ``thrust`` (N), W (see module doc)."""
    if act.kind[j] != TUNNEL_THRUSTER:
        raise ValueError(f"actuator {j} is not a tunnel thruster")
    area = act.par[j, T_MAX_THRUST] / DISK_LOADING  # m^2
    t = np.abs(np.asarray(thrust, dtype=np.float64))
    return t * np.sqrt(t) / (FIGURE_OF_MERIT * math.sqrt(2.0 * act.rho * area))


def _advance_speed(act: ActuatorArrays, j: int, log) -> np.ndarray:
    """Axial inflow at actuator ``j``: (v + omega x r) . thrust axis, m/s."""
    pos, d = act.position[j], act.direction[j]
    u, v, w, p, q, r = (log[c] for c in ("u", "v", "w", "p", "q", "r"))
    ux = u + q * pos[2] - r * pos[1]
    uy = v + r * pos[0] - p * pos[2]
    uz = w + p * pos[1] - q * pos[0]
    return ux * d[0] + uy * d[1] + uz * d[2]


def run_energy(act: ActuatorArrays, names: tuple[str, ...], log) -> dict[str, float]:
    """Energy of a run by kind of actuator, J.

    Parameters
    ----------
    act : ActuatorArrays
        The vehicle's actuators.
    names : tuple of str
        Actuator names in the order of ``act`` (their states are logged under these names).
    log : SimulationLog
        The run's log (state columns and actuator states).

    Returns
    -------
    dict
        ``propeller_energy`` (main propellers), ``thruster_energy`` (tunnel thrusters) and
        ``actuator_energy`` (their sum), J; NaN where a model is missing (table propeller).
        0.0 for a kind the vehicle does not have.
    """
    t = log.t
    prop, tunnel = 0.0, 0.0
    if len(log) < 2:
        return dict.fromkeys(ENERGY_METRICS, math.nan)
    for j, name in enumerate(names):
        if act.kind[j] == PROPELLER:
            if act.force_model[j] != FORCE_PHYSICAL:
                prop = math.nan
                continue
            power = propeller_power(act, j, log[name], _advance_speed(act, j, log))
            prop += float(np.trapezoid(power, t))
        elif act.kind[j] == TUNNEL_THRUSTER:
            tunnel += float(np.trapezoid(tunnel_power(act, j, log[name]), t))
    return {"propeller_energy": prop, "thruster_energy": tunnel, "actuator_energy": prop + tunnel}


def tunnel_diameter(act: ActuatorArrays, j: int) -> float:
    """The tunnel diameter the energy model assumes for thruster ``j``, m."""
    return math.sqrt(4.0 * act.par[j, T_MAX_THRUST] / (DISK_LOADING * math.pi))


__all__ = ["DISK_LOADING", "FIGURE_OF_MERIT", "ENERGY_METRICS", "propeller_power", "tunnel_power",
           "run_energy", "tunnel_diameter"]
