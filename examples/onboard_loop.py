"""The onboard control loop, as it would run on a vehicle, here driving the simulated OID-I.

On hardware, replace SimulatedVehicle by a driver with the same two methods
(read_measurement, send_commands) and call loop.tick(t, reference) from the vehicle's
2 Hz scheduler.

    python examples/onboard_loop.py
"""

import math

from hybridauv.stack.stack import ControlStack
from hybridauv.control.laws import load_controller
from hybridauv.runtime.loop import ControlLoop
from hybridauv.simulation.simulated_vehicle import SimulatedVehicle
from hybridauv.vehicle.forms import load_vehicle

vehicle = load_vehicle("oid1")
stack = ControlStack(vehicle, load_controller("msc_oid1", vehicle))
boat = SimulatedVehicle(vehicle, eta0=[0, 0, 0, 0, 0, 0], nu0=[2.0, 0, 0, 0, 0, 0])
loop = ControlLoop(stack, boat)
period = stack.period
for k in range(int(200 / period)):
    t = k * period
    reference = (2.0, math.radians(30.0), 5.0)  # u_d m/s, psi_d rad, z_d m
    commands = loop.tick(t, reference)
    boat.advance(period)
    if k % 40 == 0:
        x = boat.x
        print(f"t = {t:5.1f} s  depth {x[2]:5.2f} m  heading {math.degrees(x[5]):5.1f} deg  "
              f"speed {x[6]:4.2f} m/s  rudder {math.degrees(commands['rudder']):5.1f} deg")
