"""Running the control stack on a vehicle: navigation in, actuator commands out.

The loop knows nothing of the simulator. A vehicle is anything with the two methods of
:class:`VehicleInterface` (a driver for real hardware, or
:class:`hybridauv.simulation.simulated_vehicle.SimulatedVehicle`). Time is passed in, never read from
a clock inside the controller: the caller's scheduler owns the period (0.5 s by default).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..stack.stack import ControlStack

__all__ = ["VehicleInterface", "ControlLoop"]


class VehicleInterface(Protocol):
    """What the loop needs from a vehicle."""

    def read_measurement(self) -> np.ndarray | None:
        """Navigation [x, y, z, phi, theta, psi, u, v, w, p, q, r] (NED, body; SI), or None
        when the navigation solution is not available."""

    def send_commands(self, commands: dict[str, float]) -> None:
        """Actuator commands by name (rpm, N, rad), always finite and within limits."""


@dataclass
class ControlLoop:
    """The control stack with its state, stepped once per control period.

    ``tick`` reads the vehicle, steps the stack and sends the commands; the stack's state is
    kept here (``reset`` starts afresh). ``history`` keeps the last ``history_length``
    (t, commands, info) tuples for inspection.
    """

    stack: ControlStack
    vehicle: VehicleInterface
    history_length: int = 0
    state: np.ndarray = field(init=False)
    history: list = field(init=False, default_factory=list)

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.state = self.stack.reset()
        self.history = []

    def tick(self, t: float, reference) -> dict[str, float]:
        """One control period at time ``t`` (s) toward ``reference`` (u_d m/s, psi_d rad, z_d m)."""
        measurement = self.vehicle.read_measurement()
        commands, self.state, info = self.stack.step(self.state, t, measurement, reference)
        named = dict(zip(self.stack.actuator_names, (float(c) for c in commands)))
        self.vehicle.send_commands(named)
        if self.history_length:
            self.history.append((t, named, info))
            del self.history[:-self.history_length]
        return named
