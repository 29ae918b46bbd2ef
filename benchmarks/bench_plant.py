"""Plant speed: microseconds per RK4 step, end to end with logging, vs a numpy baseline.

Usage:
    python benchmarks/bench_plant.py [VEHICLE]   (default remus100)
    python benchmarks/bench_plant.py --baseline OTHER_PYTHON [--rounds N] [VEHICLE ...]

The second form compares the plant step of this tree with another installation of
hybridauv (e.g. the commit before a change, installed in its own venv: OTHER_PYTHON is that
venv's python). Both are measured in the same run, interleaved round by round (each round
one fresh process per installation and vehicle, best of the rounds kept), and the ratio
printed. VEHICLE may be a built-in name or ``NAME=PATH_FOR_THE_BASELINE`` when the
baseline knows the vehicle under another file (default vehicles: oid1, nps_auv2,
remus100_matrix (the baseline's remus100 file) and remus100, this tree's torpedo form).

The first form prints, all measured in this process:
- jitted open-loop run of 10,000 plant steps (200 s at 50 Hz) logged every step;
- the plain-numpy statement of the same step (hybridauv.simulation.reference) and the ratio;
- cost at 10k / 20k / 40k steps (linear growth: the per-step cost stays flat);
- the CLI's whole process for a 200 s manoeuvre, cold (empty compile cache) and warm.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from hybridauv.simulation.open_loop import run_open_loop
from hybridauv.simulation.plant import build_plant
from hybridauv.simulation.reference import rk4_step_reference
try:
    from hybridauv.vehicle.forms import load_vehicle
except ImportError:  # --baseline: an installation from before load_vehicle moved to vehicle/forms.py
    from hybridauv.vehicle.params import load_vehicle


def best_of(fn, repeat=5, clock=time.perf_counter):
    best = float("inf")
    for _ in range(repeat):
        t0 = clock()
        fn()
        best = min(best, clock() - t0)
    return best


def _constant_turn(name: str):
    """(vehicle, plant, settings, run(steps)) of a 50 Hz constant-rudder run at 80 % rpm, compiled."""
    vehicle = load_vehicle(name)
    plant = build_plant(vehicle)
    settings = {a.name: 0.0 for a in vehicle.actuators}
    rudder = next((a.name for a in vehicle.actuators if "rudder" in a.name), None)
    if rudder:
        settings[rudder] = 0.15
    for a, k in zip(vehicle.actuators, plant.act.kind):
        if k == 0:
            settings[a.name] = 0.8 * a.rpm_limit
    h = 0.02
    run = lambda steps: run_open_loop(vehicle, settings, steps * h, speed=1.5, h=h, sample_dt=h, plant=plant)
    run(100)  # compile / load cache
    return vehicle, plant, settings, run


def main(name: str = "remus100") -> None:
    vehicle, plant, settings, run = _constant_turn(name)
    h = 0.02
    t_jit = best_of(lambda: run(10_000)) / 10_000
    # numpy baseline on fewer steps (it is slow), same per-step quantity.
    x = np.zeros(12 + plant.n_act)
    x[6] = 1.5
    cmd = np.zeros(plant.n_act)
    for a, v in settings.items():
        cmd[vehicle.actuator_index(a)] = v
    x[12:] = cmd
    n_ref = 300
    log = np.empty((n_ref, x.shape[0]))

    def ref():
        y = x.copy()
        for k in range(n_ref):
            y = rk4_step_reference(vehicle, y, cmd, np.zeros(3), h)
            log[k] = y

    print(f"vehicle {name}: RK4 step, 50 Hz, logged every step")
    print(f"  jitted kernel       : {t_jit * 1e6:8.3f} us/step")
    try:
        t_ref = best_of(ref, 3) / n_ref
    except ValueError as err:  # a form the numpy statement does not cover
        print(f"  numpy reference     : ({err})")
    else:
        print(f"  numpy reference     : {t_ref * 1e6:8.1f} us/step")
        print(f"  speed-up            : {t_ref / t_jit:8.0f} x   (target: <= 2 us/step)")
    for steps in (10_000, 20_000, 40_000):
        print(f"  {steps:6d} steps       : {best_of(lambda: run(steps), 3) / steps * 1e6:8.3f} us/step")
    # Whole CLI process for a 200 s manoeuvre.
    cmd_line = [sys.executable, "-m", "hybridauv.cli.main", "maneuver", name, "--duration", "200",
                "--speed", "1.5", "--set", "propeller_rpm=1000", "--out", os.path.join(tempfile.mkdtemp(), "m.csv")]
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        t0 = time.perf_counter()
        subprocess.run(cmd_line, check=True, env=env, capture_output=True)
        cold = time.perf_counter() - t0
        warm = min(best_of(lambda: subprocess.run(cmd_line, check=True, env=env, capture_output=True), 3), 1e9)
    base = best_of(lambda: subprocess.run([sys.executable, "-c", "import numpy, numba, matplotlib.figure"],
                                          check=True, capture_output=True), 3)
    print(f"  CLI 200 s manoeuvre : cold cache {cold:6.2f} s, warm cache {warm:6.2f} s "
          f"(bare 'import numpy, numba, matplotlib.figure' {base:5.2f} s; target warm < 2 s)")


def plant_step_us(name: str, steps: int = 10_000, repeat: int = 5) -> float:
    """Best CPU microseconds per logged 50 Hz RK4 step of a 200 s constant-input run of ``name``.

    Uses only the API common to every installation compared (load_vehicle, build_plant,
    run_open_loop with plant=).
    """
    run = _constant_turn(name)[3]
    # CPU time of this process: on a shared machine, wall time mostly measures the others.
    return best_of(lambda: run(steps), repeat, time.process_time) / steps * 1e6


def compare_with_baseline(baseline_python: str, names: list[str], rounds: int = 5) -> None:
    """This tree against ``baseline_python``'s installation, same run, interleaved rounds."""
    here = os.path.abspath(__file__)
    specs = [n.split("=", 1) if "=" in n else (n, n) for n in names]
    best_new = {n: float("inf") for n, _ in specs}
    best_old = {n: float("inf") for n, _ in specs}
    for _ in range(rounds):
        for name, old_name in specs:
            new = subprocess.run([sys.executable, here, "--measure", name], check=True, capture_output=True, text=True)
            best_new[name] = min(best_new[name], float(new.stdout.split()[-1]))
            if old_name != "-":
                # Its own compile cache: the two installations' kernels must not meet.
                env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tempfile.gettempdir(), "hybridauv-baseline-cache"))
                old = subprocess.run([baseline_python, here, "--measure", old_name], check=True,
                                     capture_output=True, text=True, cwd=tempfile.gettempdir(), env=env)
                best_old[name] = min(best_old[name], float(old.stdout.split()[-1]))
    print(f"plant step, CPU us per logged 50 Hz RK4 step (best of {rounds} interleaved rounds; "
          f"baseline {baseline_python})")
    for name, old_name in specs:
        if old_name == "-":
            print(f"  {name:16s} this tree {best_new[name]:7.3f}   (no baseline: a new form)")
        else:
            print(f"  {name:16s} this tree {best_new[name]:7.3f}   baseline {best_old[name]:7.3f} ({old_name})"
                  f"   ratio {best_new[name] / best_old[name]:5.3f}")


if __name__ == "__main__":
    args = sys.argv[1:]
    if args[:1] == ["--measure"]:
        print(f"{plant_step_us(args[1]):.6f}")
    elif args[:1] == ["--baseline"]:
        rest = args[2:]
        rounds = 5
        if rest[:1] == ["--rounds"]:
            rounds, rest = int(rest[1]), rest[2:]
        compare_with_baseline(args[1], rest or ["oid1", "nps_auv2", "remus100_matrix=remus100", "remus100=-"], rounds)
    else:
        main(*args)
