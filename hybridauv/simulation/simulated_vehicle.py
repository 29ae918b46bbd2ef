"""A simulated vehicle behind the runtime's :class:`~hybridauv.runtime.loop.VehicleInterface`.

Lets the onboard loop (the code that would run on the vehicle) be tested against the plant:
``read_measurement`` returns the plant state (plus optional noise), ``send_commands`` holds
the commands, ``advance(dt)`` integrates the plant with RK4 steps of ``h``.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import ConfigError, SimulationDiverged
from ..core.state import N_POSE_VELOCITY
from .plant import (STATUS_MESSAGES, STATUS_OK, build_plant, _check_state, checked_inputs, initial_state,
                    _make_workspace, _rk4_step)

__all__ = ["SimulatedVehicle"]


class SimulatedVehicle:
    """The plant of ``vehicle`` as a vehicle the runtime can drive."""

    def __init__(self, vehicle, h: float = 0.02, eta0=None, nu0=None, current_ned=(0.0, 0.0, 0.0),
                 noise_std=None, seed: int | None = None):
        self.vehicle = vehicle
        self.plant = build_plant(vehicle)
        self.h = float(h)
        # The kernel steps below take these arrays as they are: shapes checked once here.
        self.x, self.cmd, self.current = checked_inputs(self.plant, initial_state(self.plant, eta=eta0, nu=nu0),
                                                        np.zeros(self.plant.n_act), current_ned)
        self.t = 0.0
        self._names = [a.name for a in vehicle.actuators]
        self._ws = _make_workspace(self.x.shape[0])
        self._noise = None if noise_std is None else np.asarray(noise_std, dtype=float)
        self._rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))

    def read_measurement(self) -> np.ndarray:
        m = self.x[:N_POSE_VELOCITY].copy()
        if self._noise is not None:
            m += self._rng.standard_normal(N_POSE_VELOCITY) * self._noise
        return m

    def send_commands(self, commands: dict[str, float]) -> None:
        for name, value in commands.items():
            try:
                self.cmd[self._names.index(name)] = value
            except ValueError:
                raise ConfigError(f"vehicle '{self.vehicle.name}': no actuator '{name}' "
                                  f"(actuators: {self._names})") from None

    def advance(self, duration: float) -> None:
        """Integrate the plant for ``duration`` s (a multiple of h) with the held commands."""
        n = int(round(duration / self.h))
        if n < 1 or abs(n * self.h - duration) > 1e-9 * max(1.0, duration):
            raise ConfigError(f"advance({duration}): not a multiple of the plant step {self.h} s")
        for _ in range(n):
            _rk4_step(self.plant, self.x, self.cmd, self.current, self.h, self._ws, self.x)
            self.t += self.h
            status = _check_state(self.plant, self.x)
            if status != STATUS_OK:
                raise SimulationDiverged(f"{self.vehicle.name}: {STATUS_MESSAGES[status]} at t = {self.t:.2f} s",
                                         self.t, self.x.copy())
