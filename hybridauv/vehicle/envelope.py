"""The vehicle's plausibility envelope: one check used at every door.

A value that cannot describe this vehicle is refused where it enters: a measurement or
a reference received by the onboard node, a command received by ``vehicle-sim``, a
reference given to :meth:`hybridauv.stack.stack.ControlStack.step`, the references of a
scenario file. The limits are the vehicle file's ``[envelope]`` (``max_speed``,
``max_rate``, ``max_depth``, ``min_depth``: outside them a simulated run stops as
diverged) plus bounds no real state reaches:

* ``|phi|``, ``|psi|`` <= :data:`MAX_ANGLE` rad (an unwrapped heading may count many turns,
  but 1e20 rad has no direction left: its float spacing is larger than 2 pi);
* ``|theta|`` <= pi/2 (ZYX Euler angles);
* ``|x|``, ``|y|`` <= :data:`MAX_POSITION` m.

Each check returns ``""`` (plausible) or one sentence naming the value and the limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["MAX_ANGLE", "MAX_POSITION", "PlausibilityEnvelope"]

#: rad, bound on |phi| and |psi| (measured) and |psi_d| (reference): ~1600 turns.
MAX_ANGLE = 1.0e4
#: m, bound on |x| and |y| (earth frame): ten times the Earth's circumference.
MAX_POSITION = 4.0e8

_ETA = ("x", "y", "z", "phi", "theta", "psi")


@dataclass(frozen=True)
class PlausibilityEnvelope:
    """Limits of a vehicle's state and references (module doc). SI units."""

    vehicle: str
    max_speed: float  # m/s, |(u, v, w)| and |u_d|
    max_rate: float  # rad/s, |(p, q, r)|
    max_depth: float  # m, z and z_d (down positive)
    min_depth: float  # m, z and z_d above the surface (negative)

    @classmethod
    def of(cls, vehicle) -> "PlausibilityEnvelope":
        env = vehicle.envelope
        return cls(vehicle.name, float(env.max_speed), float(env.max_rate), float(env.max_depth),
                   float(env.min_depth))

    def measurement_problem(self, state) -> str:
        """Why the measured ``[x, y, z, phi, theta, psi, u, v, w, p, q, r]`` is implausible ("" if not)."""
        s = [float(v) for v in state]
        bad = next((i for i, v in enumerate(s) if not math.isfinite(v)), None)
        if bad is not None:
            return f"measured {(_ETA + ('u', 'v', 'w', 'p', 'q', 'r'))[bad]} = {s[bad]!r} is not finite"
        x, y, z, phi, theta, psi, u, v, w, p, q, r = s
        if max(abs(x), abs(y)) > MAX_POSITION:
            return f"measured position ({x:g}, {y:g}) m: |x|, |y| must be <= {MAX_POSITION:g} m"
        if not self.min_depth <= z <= self.max_depth:
            return self._depth("measured z", z)
        for name, a in (("phi", phi), ("psi", psi)):
            if abs(a) > MAX_ANGLE:
                return f"measured {name} = {a:g} rad: |{name}| must be <= {MAX_ANGLE:g} rad"
        if abs(theta) > 0.5 * math.pi:
            return f"measured theta = {theta:g} rad: |theta| must be <= pi/2 rad"
        speed = math.sqrt(u * u + v * v + w * w)
        if speed > self.max_speed:
            return (f"measured speed |(u, v, w)| = {speed:g} m/s: above the envelope's max_speed "
                    f"{self.max_speed:g} m/s of '{self.vehicle}'")
        rate = math.sqrt(p * p + q * q + r * r)
        if rate > self.max_rate:
            return (f"measured rate |(p, q, r)| = {rate:g} rad/s: above the envelope's max_rate "
                    f"{self.max_rate:g} rad/s of '{self.vehicle}'")
        return ""

    def reference_problem(self, u_d: float, psi_d: float, z_d: float) -> str:
        """Why the reference (u_d m/s, psi_d rad, z_d m) cannot be meant for this vehicle ("" if not)."""
        u_d, psi_d, z_d = float(u_d), float(psi_d), float(z_d)
        for name, value in (("u_d", u_d), ("psi_d", psi_d), ("z_d", z_d)):
            if not math.isfinite(value):
                return f"reference {name} = {value!r} is not finite"
        if abs(u_d) > self.max_speed:
            return (f"reference u_d = {u_d:g} m/s: |u_d| must be <= the envelope's max_speed {self.max_speed:g} m/s "
                    f"of '{self.vehicle}'")
        if abs(psi_d) > MAX_ANGLE:
            return f"reference psi_d = {psi_d:g} rad: |psi_d| must be <= {MAX_ANGLE:g} rad"
        if not self.min_depth <= z_d <= self.max_depth:
            return self._depth("reference z_d", z_d)
        return ""

    def _depth(self, what: str, z: float) -> str:
        return (f"{what} = {z:g} m: outside the envelope of '{self.vehicle}' [min_depth {self.min_depth:g}, "
                f"max_depth {self.max_depth:g}] m (down positive)")

    def screened(self, measurement, reference):
        """(measurement, reference) as float64 arrays, each all NaN if implausible: a
        control stack then holds its command and flags ``measurement_invalid`` /
        ``reference_invalid`` as for a non-finite input."""
        meas = np.array(measurement, dtype=np.float64)
        ref = np.array(reference, dtype=np.float64)
        # on Python floats: numpy's isfinite/all on 12 values cost more than the whole check
        # (benchmarks/bench_envelope.py)
        m, r = meas.tolist(), ref.tolist()
        if all(map(math.isfinite, m)) and self.measurement_problem(m):
            meas[:] = np.nan
        if all(map(math.isfinite, r)) and self.reference_problem(*r):
            ref[:] = np.nan
        return meas, ref

    def reference_table_problem(self, t, table) -> str:
        """Why a reference table (n, 3) of (u_d, psi_d, z_d) at times ``t`` (s) cannot be
        meant ("" if it can): the first implausible row, with its time."""
        table = np.asarray(table, dtype=np.float64)
        for k, row in enumerate(table):
            problem = self.reference_problem(*row)
            if problem:
                return f"at t = {float(t[k]):g} s: {problem}"
        return ""
