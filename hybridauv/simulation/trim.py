"""Steady trim of the nominal vehicle: the generalised force that holds an initial condition.

A scenario starts, by default, from the trim of its initial condition (docs/scenarios.md,
``start``): the vehicle has been cruising under control before the experiment. The trim
force is found on the *nominal* model, the same way for every law, by a fixed-point
iteration through the stack's own thrust distribution and the full plant model:

    tau <- tau - M nu_dot(x, commands(tau)),   x = the initial condition with the
    actuators at the commands of tau,

in the controlled DOFs (surge, heave, pitch, yaw), until |nu_dot| < ``tol``. So the trim
holds everything the allocation's linear model leaves out (surface drag, the propeller's
advance-speed law, the rudder's side force): straight-and-level at the trim has no initial
transient (test: speed within 0.01 m/s over 60 s).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import ConfigError
from ..core.state import ACTUATORS_START, CONTROLLED_INDEX, NU_START
from .plant import build_plant, initial_state, _make_workspace, _plant_rhs

__all__ = ["trim_force", "trimmed_start"]

_CONTROLLED = tuple(int(i) for i in CONTROLLED_INDEX)


def trim_force(stack, eta, nu, *, plant=None, iterations: int = 60, tol: float = 1e-7,
               strict: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(tau (6,) N / N m, commands (n_act,)) that hold the nominal vehicle at (eta, nu).

    Parameters
    ----------
    stack : ControlStack
        The stack (its nominal vehicle, its thrust distribution).
    eta, nu : (6,) array_like
        Initial pose (NED, rad) and body velocity (m/s, rad/s); nu should be a steady
        straight-line motion (v = w = p = q = r = 0 is the usual case).
    plant : PlantArrays, optional
        The nominal plant (default: built from ``stack.vehicle``).
    iterations, tol : int, float
        Iteration cap and tolerance on |nu_dot| (m/s^2, rad/s^2).
    strict : bool
        No trim (the actuators cannot hold the condition): raise (True), or return the
        closest the actuators come, each DOF's force bounded by its authority there (False:
        a start "as close to trim as the vehicle can be", e.g. thrusters only at speed).

    Raises
    ------
    ConfigError
        With ``strict``, if no trim is found: names the DOF.
    """
    plant = plant or build_plant(stack.vehicle)
    eta = np.asarray(eta, dtype=np.float64)
    nu = np.asarray(nu, dtype=np.float64)
    meas = np.concatenate([eta, nu])
    M = np.linalg.inv(plant.body.M_inv)
    ws = _make_workspace(ACTUATORS_START + plant.n_act)
    tau = np.zeros(6)
    xdot = np.zeros(ACTUATORS_START + plant.n_act)
    zero_current = np.zeros(3)
    for _ in range(iterations):
        cmd = stack.allocate(meas, tau)
        x = initial_state(plant, eta=eta, nu=nu, actuators=cmd)
        _plant_rhs(plant, x, cmd, zero_current, ws, xdot)
        nu_dot = xdot[NU_START:ACTUATORS_START]
        step = M @ nu_dot
        if np.max(np.abs(nu_dot[list(_CONTROLLED)])) < tol:
            return tau, cmd
        for i in _CONTROLLED:
            tau[i] -= step[i]
    if not strict:
        bound = stack.authority(meas)
        return np.clip(tau, -bound, bound), stack.allocate(meas, np.clip(tau, -bound, bound))
    worst = max(_CONTROLLED, key=lambda i: abs(nu_dot[i]))
    name = {0: "surge", 2: "heave", 4: "pitch", 5: "yaw"}[worst]
    raise ConfigError(f"{stack.vehicle.name}: no steady trim at u = {nu[0]:.3g} m/s, depth {eta[2]:.3g} m: "
                      f"the actuators cannot hold {name} (residual acceleration {nu_dot[worst]:.3g})")


def trimmed_start(stack, eta0, nu0, reference0, *, plant=None) -> tuple[np.ndarray, np.ndarray]:
    """(stack state, actuator states) of a start from steady trim (docs/scenarios.md, ``start``).

    The trim force of the *nominal* model at (eta0, nu0) (:func:`trim_force`) sets the law's
    memories bumplessly (:meth:`ControlStack.trim_state`, the same rule for every law); the
    actuators start at the commands the law gives there, as after cruising under control.
    ``reference0`` (3,): the references at t = 0. ``plant``: the nominal plant (optional).
    Where no exact trim exists the closest one is used (:func:`trim_force`, strict=False).
    """
    eta0 = np.zeros(6) if eta0 is None else np.asarray(eta0, dtype=np.float64)
    nu0 = np.zeros(6) if nu0 is None else np.asarray(nu0, dtype=np.float64)
    tau, _ = trim_force(stack, eta0, nu0, plant=plant, strict=False)
    return stack.trim_state(0.0, np.concatenate([eta0, nu0]), reference0, tau)
