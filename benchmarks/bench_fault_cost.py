"""Cost of the plant step and of the control stack step, this tree against another installation.

Usage:
    python benchmarks/bench_fault_cost.py --baseline OTHER_PYTHON [--rounds N]

Issue 11 asks that the plant step and the stack step stay within 10 % of the code before
the fault work (main at bff6138). OTHER_PYTHON is the python of that installation in its
own venv, e.g.::

    git -C /work/main worktree add /work/wt/base-bff6138 bff6138
    (cd /work/wt/base-bff6138 && make .venv/.installed)
    .venv/bin/python benchmarks/bench_fault_cost.py --baseline /work/wt/base-bff6138/.venv/bin/python

Both installations are measured in the same run, interleaved round by round: each round
runs one fresh process per installation (in random order within the round), each process
measures everything it can, and the best of the rounds is kept. Times are CPU time of the
measuring process (on a shared machine wall time mostly measures the others).

Measured, all on oid1 (plant 50 Hz, control 2 Hz):

- **plant step**: us per logged RK4 step of a 200 s open-loop run
  (``bench_plant.plant_step_us``);
- **closed loop**: us per plant step of a 600 s fig. 7 closed loop (MSC, speed 2 m/s, depth
  sinusoid 5-10 m over 300 s), ``run_closed_loop`` end to end: today's (unaware) stack in
  both installations, the fault-aware stack fault-free in this tree;
- **stack step**: us per control step of the stack kernel alone (``stack_step_kernel`` in a
  compiled loop), replaying recorded inputs: the measurement, references and actuator
  feedback of a fault-free fig. 7 run (``free``), and of the same run with the bow plane
  stuck at 150 s from the step its fault is flagged on (``fault``). The tables are
  recorded once by this tree (its fault-aware stack in the loop) and replayed by both
  installations, so both see the same inputs; each installation uses its own shipped
  controller files (msc, splane, pid for oid1). Variants: ``unaware`` (today's stack,
  both installations), ``aware`` (fault-aware stack, this tree; on ``free`` nothing is
  flagged, on ``fault`` the bow plane is: both are checked).

The ratio printed is this tree over the baseline on the same quantity (for ``aware``:
over the baseline's unaware stack on the same table, the stack a user of the baseline
ran). Between bff6138 and this tree other work landed too (authority-scaled demands, the
surge law kernel, ...): the ratios measure everything since the baseline, not the fault
work alone.
"""

from __future__ import annotations

import inspect
import json
import math
import os
import random
import subprocess
import sys
import tempfile
import time

import numpy as np
from numba import njit

import bench_plant

LAWS = ("msc", "splane", "pid")
VEHICLE = "oid1"
DURATION = 600.0  # s, fig. 7 length (two depth periods)
FAULT_START = 150.0  # s, the bow plane sticks (fault_bow_plane_stuck)
STACK_REPEATS = 30
CLOSED_LOOP_REPEATS = 5


def _fig7_references(n_control: int, period: float) -> np.ndarray:
    """(n_control, 3) u_d = 2 m/s, psi_d = 0, z_d = 7.5 - 2.5 cos(2 pi t / 300 s) m (fig. 7)."""
    t = np.arange(n_control) * period
    return np.column_stack([np.full(n_control, 2.0), np.zeros(n_control), 7.5 - 2.5 * np.cos(2 * math.pi * t / 300.0)])


def _stack_api():
    """(ControlStack, stack_step_kernel, takes_feedback) of the installation imported."""
    try:
        from hybridauv.stack.stack import ControlStack, _stack_step_kernel as stack_step_kernel
    except ImportError:
        pass
    else:
        return ControlStack, stack_step_kernel, True
    try:
        from hybridauv.stack.stack import ControlStack, stack_step_kernel
    except ImportError:  # before the stack was its own stage
        from hybridauv.allocation.stack import ControlStack, stack_step_kernel
    takes_feedback = "feedback" in inspect.signature(stack_step_kernel.py_func).parameters
    return ControlStack, stack_step_kernel, takes_feedback


# ----------------------------------------------------------------------------- recording
def record_tables(folder: str) -> dict[str, str]:
    """Record the replay tables with this tree (module doc); {law: path of its .npz}."""
    from hybridauv.control.laws import load_controller
    from hybridauv.simulation.closed_loop import run_closed_loop
    from hybridauv.simulation.faults import StuckFault
    from hybridauv.vehicle.forms import load_vehicle

    vehicle = load_vehicle(VEHICLE)
    names = [a.name for a in vehicle.actuators]
    paths = {}
    for law in LAWS:
        cfg = load_controller(f"{law}_{VEHICLE}", vehicle=vehicle)
        n_control = int(round(DURATION / cfg.controller.control_period))
        refs = _fig7_references(n_control, cfg.controller.control_period)
        tables = {}
        for what, faults in (("free", ()), ("fault", (StuckFault(kind="stuck", actuator="bow_plane",
                                                                 start=FAULT_START),))):
            log = run_closed_loop(vehicle, cfg, refs, DURATION, eta0=[0, 0, 5.0, 0, 0, 0], nu0=[2.0, 0, 0, 0, 0, 0],
                                  faults=faults, fault_tolerant=True)
            channels = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
            meas_cols = [f"meas_{c}" for c in channels] if faults else list(channels)
            tables[f"{what}_meas"] = np.column_stack([log[c][:n_control] for c in meas_cols])
            tables[f"{what}_feedback"] = np.column_stack([log[a][:n_control] for a in names])
            health = np.column_stack([log[f"health_{a}"][:n_control] for a in names])
            if what == "free":
                if np.any(health != 1.0):
                    raise RuntimeError(f"{law}: the fault-free recording flagged an actuator")
            else:
                flagged = np.flatnonzero(health[:, names.index("bow_plane")] == 0.0)
                if not flagged.size:
                    raise RuntimeError(f"{law}: the stuck bow plane was never flagged")
                tables["fault_first_flagged"] = np.array(int(flagged[0]))
        tables["references"] = refs
        tables["period"] = np.array(cfg.controller.control_period)
        paths[law] = os.path.join(folder, f"{law}.npz")
        np.savez(paths[law], **tables)
    return paths


# ----------------------------------------------------------------------------- measuring
@njit
def _replay_with_feedback(kernel, ctrl, state, meas, refs, feedback, period, k0, k1, cmd, info):
    for k in range(k0, k1):
        kernel(ctrl, state, k * period, meas[k], refs[k], cmd, info, feedback[k])
    return cmd[0]


@njit
def _replay(kernel, ctrl, state, meas, refs, feedback, period, k0, k1, cmd, info):
    for k in range(k0, k1):
        kernel(ctrl, state, k * period, meas[k], refs[k], cmd, info)
    return cmd[0]


def _best_cpu(fn, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def stack_step_us(table_path: str, law: str, what: str, aware: bool) -> float:
    """Best CPU us per control step of the stack kernel replaying one table (module doc)."""
    from hybridauv.control.laws import load_controller
    from hybridauv.vehicle.forms import load_vehicle

    ControlStack, kernel, takes_feedback = _stack_api()
    vehicle = load_vehicle(VEHICLE)
    cfg = load_controller(f"{law}_{VEHICLE}", vehicle=vehicle)
    stack = ControlStack(vehicle, cfg, fault_tolerant=True) if aware else ControlStack(vehicle, cfg)
    tab = np.load(table_path)
    meas = np.ascontiguousarray(tab[f"{what}_meas"])
    feedback = np.ascontiguousarray(tab[f"{what}_feedback"])
    refs = np.ascontiguousarray(tab["references"])
    period = float(tab["period"])
    n = meas.shape[0]
    replay = _replay_with_feedback if takes_feedback else _replay
    cmd, info = np.zeros(stack.n_act), np.zeros(stack.info_size)
    start = stack.reset()
    k0 = int(tab["fault_first_flagged"]) if what == "fault" else 0
    if k0:  # the state at the step the fault is flagged on, by the same replay
        replay(kernel, stack.arrays, start, meas, refs, feedback, period, 0, k0, cmd, info)
    work = start.copy()

    def run():
        work[:] = start
        replay(kernel, stack.arrays, work, meas, refs, feedback, period, k0, n, cmd, info)

    run()  # compile
    if aware:  # the replay is in the condition it is named after
        d = stack.decode_info(info)
        flagged = [a for a, h in zip(stack.actuator_names, d["health"]) if h != 1.0]
        want = ["bow_plane"] if what == "fault" else []
        if flagged != want:
            raise RuntimeError(f"{law} aware replay of '{what}': flagged {flagged}, expected {want}")
    return _best_cpu(run, STACK_REPEATS) / (n - k0) * 1e6


def closed_loop_us(aware: bool) -> float:
    """Best CPU us per plant step of the 600 s fig. 7 closed loop under MSC (module doc)."""
    from hybridauv.control.laws import load_controller
    from hybridauv.simulation.closed_loop import run_closed_loop
    from hybridauv.simulation.plant import build_plant
    from hybridauv.vehicle.forms import load_vehicle

    ControlStack = _stack_api()[0]
    vehicle = load_vehicle(VEHICLE)
    plant = build_plant(vehicle)
    cfg = load_controller(f"msc_{VEHICLE}", vehicle=vehicle)
    stack = ControlStack(vehicle, cfg, fault_tolerant=True) if aware else ControlStack(vehicle, cfg)
    h = 0.02
    refs = _fig7_references(int(round(DURATION / stack.period)), stack.period)

    def run():
        run_closed_loop(vehicle, cfg, refs, DURATION, h=h, eta0=[0, 0, 5.0, 0, 0, 0], nu0=[2.0, 0, 0, 0, 0, 0],
                        plant=plant, stack=stack)

    run()
    return _best_cpu(run, CLOSED_LOOP_REPEATS) / (DURATION / h) * 1e6


def measure_all(tables: dict[str, str]) -> dict[str, float]:
    """Everything this installation can run: {quantity: us}."""
    aware_too = _stack_api()[2]  # the fault-aware stack exists where the kernel reads feedback
    out = {"plant": bench_plant.plant_step_us(VEHICLE), "closed_loop unaware": closed_loop_us(False)}
    if aware_too:
        out["closed_loop aware"] = closed_loop_us(True)
    for law in LAWS:
        for what in ("free", "fault"):
            out[f"stack {law} {what} unaware"] = stack_step_us(tables[law], law, what, False)
            if aware_too:
                out[f"stack {law} {what} aware"] = stack_step_us(tables[law], law, what, True)
    return out


# ----------------------------------------------------------------------------- comparing
def compare_with_baseline(baseline_python: str, rounds: int) -> None:
    here = os.path.abspath(__file__)
    folder = tempfile.mkdtemp(prefix="hybridauv-fault-cost-")
    tables = record_tables(folder)
    arg = json.dumps(tables)
    # Its own compile cache: the two installations' kernels must not meet.
    base_env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tempfile.gettempdir(), "hybridauv-baseline-cache"))
    installs = {"new": ([sys.executable, here, "--measure", arg], None, dict(os.environ)),
                "base": ([baseline_python, here, "--measure", arg], tempfile.gettempdir(), base_env)}
    best = {"new": {}, "base": {}}
    packages = {}
    order = random.Random(0)
    for _ in range(rounds):
        keys = list(installs)
        order.shuffle(keys)
        for key in keys:
            argv, cwd, env = installs[key]
            done = subprocess.run(argv, check=True, capture_output=True, text=True, cwd=cwd, env=env)
            result = json.loads(done.stdout.strip().splitlines()[-1])
            packages[key] = result.pop("_package")
            for name, us in result.items():
                best[key][name] = min(best[key].get(name, math.inf), us)
    new, base = best["new"], best["base"]
    if packages["new"] == packages["base"]:
        raise SystemExit(f"both installations import hybridauv from {packages['new']}: nothing to compare")
    print(f"{VEHICLE}, CPU us, best of {rounds} interleaved rounds; this tree {packages['new']}, "
          f"baseline {packages['base']}")

    def line(label, name, base_name):
        ratio = f"ratio {new[name] / base[base_name]:5.3f}" if base_name in base else ""
        b = f"baseline {base[base_name]:7.3f}" if base_name in base else " " * 16
        print(f"  {label:44s} this tree {new[name]:7.3f}   {b}   {ratio}")

    line("plant step (open loop, logged)", "plant", "plant")
    line("closed loop per plant step, unaware", "closed_loop unaware", "closed_loop unaware")
    line("closed loop per plant step, aware (no fault)", "closed_loop aware", "closed_loop unaware")
    for law in LAWS:
        line(f"stack step {law}, no fault, unaware", f"stack {law} free unaware", f"stack {law} free unaware")
        line(f"stack step {law}, no fault, aware", f"stack {law} free aware", f"stack {law} free unaware")
        line(f"stack step {law}, bow plane stuck, unaware", f"stack {law} fault unaware",
             f"stack {law} fault unaware")
        line(f"stack step {law}, bow plane stuck, aware", f"stack {law} fault aware", f"stack {law} fault unaware")
    print("  (aware rows: ratio to the baseline's unaware stack on the same inputs)")


if __name__ == "__main__":
    args = sys.argv[1:]
    if args[:1] == ["--measure"]:
        import hybridauv

        result = measure_all(json.loads(args[1]))
        print(json.dumps({**result, "_package": os.path.dirname(hybridauv.__file__)}))
    elif args[:1] == ["--baseline"] and len(args) >= 2:
        rounds = int(args[3]) if args[2:3] == ["--rounds"] else 5
        compare_with_baseline(args[1], rounds)
    else:
        print(__doc__)
        sys.exit(2)
