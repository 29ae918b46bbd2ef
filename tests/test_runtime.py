"""The onboard loop drives a vehicle exactly as the simulator's closed loop does."""

from __future__ import annotations

import math
import runpy
from pathlib import Path

import numpy as np
import pytest

from hybridauv.stack.stack import ControlStack
from hybridauv.control.laws import load_controller
from hybridauv.runtime.loop import ControlLoop
from hybridauv.simulation.closed_loop import run_closed_loop
from hybridauv.simulation.simulated_vehicle import SimulatedVehicle
from hybridauv.vehicle.forms import load_vehicle


@pytest.mark.parametrize("law", ["msc", "splane", "pid"])
def test_onboard_loop_reproduces_the_simulated_closed_loop(law):
    vehicle = load_vehicle("oid1")
    cfg = load_controller(f"{law}_oid1", vehicle)
    ref = (2.0, math.radians(30.0), 5.0)
    log = run_closed_loop(vehicle, cfg, ref, 60.0, nu0=[2.0, 0, 0, 0, 0, 0], log_every="control")
    boat = SimulatedVehicle(vehicle, nu0=[2.0, 0, 0, 0, 0, 0])
    loop = ControlLoop(ControlStack(vehicle, cfg), boat, history_length=5)
    z = [boat.x[2]]
    for k in range(120):
        loop.tick(k * 0.5, ref)
        boat.advance(0.5)
        z.append(boat.x[2])
    assert np.allclose(z, log["z"], atol=1e-9)
    assert len(loop.history) == 5 and loop.history[-1][0] == pytest.approx(59.5)


def test_lost_navigation_holds_the_last_command():
    vehicle = load_vehicle("oid1")

    class Flaky(SimulatedVehicle):
        lost = False

        def read_measurement(self):
            return None if self.lost else super().read_measurement()

    boat = Flaky(vehicle, nu0=[2.0, 0, 0, 0, 0, 0])
    loop = ControlLoop(ControlStack(vehicle, load_controller("msc_oid1", vehicle)), boat, history_length=2)
    for k in range(10):
        before = loop.tick(k * 0.5, (2.0, 0.3, 5.0))
        boat.advance(0.5)
    boat.lost = True
    held = loop.tick(5.0, (2.0, 0.3, 5.0))
    assert held == before and loop.history[-1][2]["measurement_invalid"]


def test_example_runs(capsys):
    runpy.run_path(str(Path(__file__).parents[1] / "examples" / "onboard_loop.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert out.count("t = ") == 10 and "nan" not in out
