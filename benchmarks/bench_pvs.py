"""Cost per plant step of a REMUS 100 closed loop: Fossen's PythonVehicleSimulator against hybridauv.

Measures, in one process, interleaved round by round, the best of the rounds kept:

1. PythonVehicleSimulator (PVS, github.com/cybergalactic/PythonVehicleSimulator; not a
   dependency of hybridauv: its location is the ``--pvs`` option): its ``remus100`` vehicle
   under its own depth and heading autopilot (``'depthHeadingAutopilot'``, the mode its
   ``main.py`` runs for this vehicle, with that file's setpoints: z_d = 30 m, psi_d = 50 deg,
   1525 rpm, a 0.5 m/s current setting towards 170 deg), integrated by its own ``simulate`` loop (its
   forward Euler step) at its own sample time, 0.02 s; the same functions without that loop's
   log (autopilot, ``dynamics``, ``attitudeEuler`` called in turn) as a second figure;
2. hybridauv's closed loop on ``remus100`` (the torpedo form, MSS's remus100.m) through
   ``run_closed_loop``: RK4 at its default plant step (0.02 s, 50 Hz), the control stack at
   2 Hz, the same setpoints (2.5 m/s, the speed PVS's 1525 rpm gives; 50 deg; 30 m) and
   current, the same simulated duration, from rest as PVS starts; under ``msc_remus100`` (the
   headline: the project's law) and ``pid_remus100`` (the nearest in kind to PVS's PID depth
   loop). Each is called once before the timing so that Numba's compile is not counted.

Time is this process's CPU time (``time.process_time``): on the shared 2-core machine wall
time mostly measures the other jobs. Printed: microseconds per plant step of each loop, and
the ratio PVS / hybridauv, which only means something when both are measured in the same run.
No target: the figure documents issue 20's comparison.

Usage:
    git --git-dir=$(fetched PVS git dir) archive HEAD | tar -x -C /tmp/pvs
    python benchmarks/bench_pvs.py --pvs /tmp/pvs/src [--rounds N] [--duration S]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".numba_cache"))
os.environ.setdefault("MPLBACKEND", "Agg")  # PVS's lib package imports its plotting module

import numpy as np

SAMPLE_TIME = 0.02  # s: PVS main.py's sampleTime, and hybridauv's default plant step
DEPTH_SETPOINT = 30.0  # m (PVS main.py, remus100)
HEADING_SETPOINT_DEG = 50.0  # deg (PVS main.py)
PROPELLER_RPM = 1525.0  # rpm (PVS main.py): REMUS 100's 2.5 m/s
SPEED_SETPOINT = 2.5  # m/s: hybridauv's reference for the speed PVS's rpm gives
CURRENT_SPEED = 0.5  # m/s (PVS main.py)
CURRENT_DIRECTION_DEG = 170.0  # deg (PVS main.py)
CONTROLLERS = ("msc_remus100", "pid_remus100")


def import_pvs(pvs_src: str):
    """PVS's remus100 class, simulate loop and attitudeEuler from the folder holding the
    ``python_vehicle_simulator`` package; exits with one line if it is not there."""
    if not os.path.isdir(os.path.join(pvs_src, "python_vehicle_simulator")):
        sys.exit(f"bench_pvs: no python_vehicle_simulator package in {pvs_src!r} "
                 "(--pvs takes PythonVehicleSimulator's src folder)")
    sys.path.insert(0, os.path.abspath(pvs_src))
    try:
        # Only the modules the loop needs (the vehicles package would import every vehicle).
        from python_vehicle_simulator.vehicles.remus100 import remus100
        from python_vehicle_simulator.lib.mainLoop import simulate
        from python_vehicle_simulator.lib.gnc import attitudeEuler
    except ImportError as err:
        sys.exit(f"bench_pvs: cannot import PythonVehicleSimulator from {pvs_src!r}: {err}")
    return remus100, simulate, attitudeEuler


def pvs_vehicle(remus100):
    """A fresh PVS remus100 under its depth/heading autopilot (its integrators live in it)."""
    return remus100("depthHeadingAutopilot", DEPTH_SETPOINT, HEADING_SETPOINT_DEG, PROPELLER_RPM,
                    CURRENT_SPEED, CURRENT_DIRECTION_DEG)


def cpu_seconds(fn) -> float:
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pvs", required=True, metavar="SRC",
                        help="PythonVehicleSimulator's src folder (holds python_vehicle_simulator/)")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds, best kept (default 5)")
    parser.add_argument("--duration", type=float, default=200.0,
                        help="simulated s per run (default 200: PVS main.py's N = 10000 samples)")
    args = parser.parse_args()

    remus100, simulate, attitudeEuler = import_pvs(args.pvs)

    from hybridauv.control.laws import load_controller
    from hybridauv.simulation.closed_loop import run_closed_loop
    from hybridauv.simulation.plant import build_plant
    from hybridauv.vehicle.forms import load_vehicle

    n_steps = int(round(args.duration / SAMPLE_TIME))
    # PVS's simulate runs samples 0..N, each one autopilot call and one Euler step.
    n_pvs_steps = n_steps + 1

    def pvs_simulate():
        return simulate(n_steps, SAMPLE_TIME, pvs_vehicle(remus100))

    def pvs_steps_unlogged():
        # PVS's own functions in the order its simulate calls them, without its log
        # (simulate grows its log by np.vstack every sample: a cost that grows with N).
        vehicle = pvs_vehicle(remus100)
        eta = np.zeros(6)
        nu, u_actual = vehicle.nu, vehicle.u_actual
        for _ in range(n_pvs_steps):
            u_control = vehicle.depthHeadingAutopilot(eta, nu, SAMPLE_TIME)
            nu, u_actual = vehicle.dynamics(eta, nu, u_actual, u_control, SAMPLE_TIME)
            eta = attitudeEuler(eta, nu, SAMPLE_TIME)
        return eta

    vehicle = load_vehicle("remus100")
    plant = build_plant(vehicle)
    # PVS's remus100 takes the current's body components as V_c (cos, sin)(beta_c - psi): the
    # NED vector V_c (cos beta_c, sin beta_c), the direction it flows towards, as given here.
    beta = math.radians(CURRENT_DIRECTION_DEG)
    current_ned = (CURRENT_SPEED * math.cos(beta), CURRENT_SPEED * math.sin(beta), 0.0)
    references = (SPEED_SETPOINT, math.radians(HEADING_SETPOINT_DEG), DEPTH_SETPOINT)
    hybrid_runs = {}
    for name in CONTROLLERS:
        cfg = load_controller(name, vehicle)

        def run(cfg=cfg):
            return run_closed_loop(vehicle, cfg, references, args.duration, current_ned=current_ned,
                                   plant=plant)
        hybrid_runs[name] = run

    # Warm-up: Numba compiles (or loads from its cache) on the first call; not timed.
    final = {}
    for name, run in hybrid_runs.items():
        log = run()
        final[name] = (log.t[-1], log["z"][-1], math.degrees(log["psi"][-1]))
    _, sim_data = pvs_simulate()
    pvs_final = (sim_data[-1, 2], math.degrees(sim_data[-1, 5]))
    pvs_steps_unlogged()

    best = {key: float("inf") for key in ("pvs", "pvs_unlogged", *CONTROLLERS)}
    wall0 = time.perf_counter()
    for r in range(args.rounds):
        # Interleaved: load from other processes hits every loop alike.
        best["pvs"] = min(best["pvs"], cpu_seconds(pvs_simulate))
        best["pvs_unlogged"] = min(best["pvs_unlogged"], cpu_seconds(pvs_steps_unlogged))
        for name, run in hybrid_runs.items():
            best[name] = min(best[name], cpu_seconds(run))
        print(f"round {r + 1}/{args.rounds} done", flush=True)
    wall = time.perf_counter() - wall0

    us_pvs = best["pvs"] / n_pvs_steps * 1e6
    us_pvs_unlogged = best["pvs_unlogged"] / n_pvs_steps * 1e6
    load = os.getloadavg()
    print(f"REMUS 100 closed loop, {args.duration:g} s simulated, step {SAMPLE_TIME} s (50 Hz), "
          f"best of {args.rounds} interleaved rounds, CPU time (process_time); "
          f"{wall:.1f} s wall; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"  PVS simulate() (Euler, log every step) : {us_pvs:9.2f} us / plant step "
          f"({n_pvs_steps} steps; final z {pvs_final[0]:.2f} m, psi {pvs_final[1]:.1f} deg)")
    print(f"  PVS step functions, no log            : {us_pvs_unlogged:9.2f} us / plant step")
    for name in CONTROLLERS:
        us = best[name] / n_steps * 1e6
        t_end, z_end, psi_end = final[name]
        print(f"  hybridauv run_closed_loop {name:12s}: {us:9.3f} us / plant step "
              f"({n_steps} steps, RK4; final z {z_end:.2f} m, psi {psi_end:.1f} deg at t {t_end:g} s)  "
              f"PVS / hybridauv = {us_pvs / us:6.1f}x (simulate), {us_pvs_unlogged / us:6.1f}x (no log)")
    print("  differs: PVS forward Euler (1 derivative evaluation per step), its autopilot every step "
          "(50 Hz), logs all 16 signals every step by np.vstack; hybridauv RK4 (4 evaluations per "
          "step), its stack every 25 steps (2 Hz), logs once per control period (2 Hz)")


if __name__ == "__main__":
    main()
