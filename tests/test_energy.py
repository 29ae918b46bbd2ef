"""Actuator energy from the thrust/torque models (hybridauv.analysis.energy)."""

import math

import numpy as np
import pytest

from hybridauv.actuators.models import build_actuators
from hybridauv.analysis.energy import (
    DISK_LOADING,
    FIGURE_OF_MERIT,
    propeller_power,
    run_energy,
    tunnel_diameter,
    tunnel_power,
)
from hybridauv.simulation.log import STATE_COLUMNS, SimulationLog
from hybridauv.vehicle.forms import load_vehicle


@pytest.fixture(scope="module")
def oid1():
    vehicle = load_vehicle("oid1")
    return vehicle, build_actuators(vehicle)


def _index(vehicle, name):
    return [a.name for a in vehicle.actuators].index(name)


def test_propeller_bollard_power_is_q_omega(oid1):
    vehicle, act = oid1
    j = _index(vehicle, "propeller_port")
    spec = vehicle.actuators[j]
    n = spec.rpm_limit / 60.0  # rev/s
    # Bollard (no inflow): Q = rho D^5 K_Q0 n^2, P = 2 pi n Q.
    expected = 2.0 * math.pi * n * vehicle.environment.rho * spec.diameter ** 5 * spec.kq0 * n * n
    assert propeller_power(act, j, [spec.rpm_limit], [0.0])[0] == pytest.approx(expected, rel=1e-12)
    # Astern: the model's reverse_factor on the bollard torque, still power drawn (> 0).
    astern = propeller_power(act, j, [-spec.rpm_limit], [0.0])[0]
    assert astern == pytest.approx(spec.reverse_factor * expected, rel=1e-12)
    # Inflow unloads an ahead-turning propeller; the water driving it gives nothing back.
    assert propeller_power(act, j, [spec.rpm_limit], [2.0])[0] < expected
    assert propeller_power(act, j, [100.0], [3.5])[0] == 0.0


def test_tunnel_power_is_momentum_theory(oid1):
    vehicle, act = oid1
    j = _index(vehicle, "bow_thruster")
    t_max = vehicle.actuators[j].max_thrust
    area = math.pi * tunnel_diameter(act, j) ** 2 / 4.0
    assert t_max / area == pytest.approx(DISK_LOADING, rel=1e-12)
    assert tunnel_diameter(act, j) == pytest.approx(0.25, abs=0.005)  # OID-I's 25 kgf thrusters
    induced = math.sqrt(t_max / (2.0 * vehicle.environment.rho * area))  # m/s through the disk
    full = tunnel_power(act, j, [t_max, -t_max, 0.0])
    assert full[0] == pytest.approx(t_max * induced / FIGURE_OF_MERIT, rel=1e-12)
    assert full[1] == full[0] and full[2] == 0.0
    # Power grows as thrust^1.5: half the thrust costs 2^-1.5 of the power.
    assert tunnel_power(act, j, [0.5 * t_max])[0] == pytest.approx(full[0] / 2 ** 1.5, rel=1e-12)


def test_run_energy_integrates_the_logged_states(oid1):
    vehicle, act = oid1
    t = np.arange(0.0, 100.5, 0.5)
    signals = {c: np.zeros_like(t) for c in STATE_COLUMNS}
    names = tuple(a.name for a in vehicle.actuators)
    for a in names:
        signals[a] = np.zeros_like(t)
    signals["propeller_port"][:] = 600.0
    signals["bow_thruster"][:] = 100.0
    signals["stern_thruster"][:] = -100.0
    log = SimulationLog(t, signals, {k: "" for k in signals})
    out = run_energy(act, names, log)
    jp, jb = _index(vehicle, "propeller_port"), _index(vehicle, "bow_thruster")
    assert out["propeller_energy"] == pytest.approx(100.0 * propeller_power(act, jp, [600.0], [0.0])[0])
    assert out["thruster_energy"] == pytest.approx(2 * 100.0 * tunnel_power(act, jb, [100.0])[0])
    assert out["actuator_energy"] == pytest.approx(out["propeller_energy"] + out["thruster_energy"])
