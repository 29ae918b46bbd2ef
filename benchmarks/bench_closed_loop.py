"""Cost of the closed loop on oid1 (plant 50 Hz, control 2 Hz) and of one stack step.

Prints microseconds per plant step of the whole closed loop (the compiled chunk kernel that
``run_closed_loop`` runs, called once over the whole run, logging once per control period), of the open-loop plant alone (the baseline, same
process, same number of steps) and their ratio, and microseconds per control step of the
stack alone (kernel, no Python). Target: <= 3 us per plant step end to end.

Run: ``.venv/bin/python benchmarks/bench_closed_loop.py``, or
``.venv/bin/python benchmarks/bench_closed_loop.py --baseline OTHER_PYTHON [--rounds N]`` to
compare with another installation (e.g. the previous main in its own venv): both measured
in the same run, interleaved, each in a fresh process, and the ratios printed.
"""

from __future__ import annotations

import math
import os
import sys
import time

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".numba_cache"))

import numpy as np
from numba import njit

from hybridauv.stack.stack import ControlStack

try:  # this tree: the raw kernels are private, the laws a registry
    from hybridauv.control.laws import load_controller
    from hybridauv.simulation.closed_loop import _closed_loop_chunk as closed_loop_chunk, run_closed_loop
    from hybridauv.stack.stack import _stack_step_kernel as stack_step_kernel
except ImportError:  # an older installation measured as the baseline (--baseline)
    from hybridauv.control.config import load_controller
    from hybridauv.simulation.closed_loop import closed_loop_chunk, run_closed_loop
    from hybridauv.stack.stack import stack_step_kernel
from hybridauv.simulation.faults import no_faults
try:
    from hybridauv.simulation.open_loop import _simulate_constant_input
except ImportError:  # an older installation (--baseline)
    from hybridauv.simulation.open_loop import simulate_constant_input as _simulate_constant_input
from hybridauv.simulation.plant import build_plant
try:
    from hybridauv.vehicle.forms import load_vehicle
except ImportError:  # an older installation (--baseline)
    from hybridauv.vehicle.params import load_vehicle

H = 0.02
DURATION = 600.0
REPEATS = 7


@njit(cache=True)
def _stack_loop(ctrl, state, meas_table, refs, cmd, info, n, feedback):
    """n stack steps on a table of measurements (for the per-step cost)."""
    acc = 0.0
    for k in range(n):
        stack_step_kernel(ctrl, state, 0.5 * k, meas_table[k % meas_table.shape[0]], refs, cmd, info, feedback)
        acc += cmd[0]
    return acc


def best_of(fn, repeats=REPEATS):
    """Best CPU time of this thread over ``repeats`` calls, s: the kernels are single-threaded,
    and on a shared machine the thread's CPU time leaves out the time it waited for a core."""
    times = []
    for _ in range(repeats):
        t0 = time.thread_time()
        fn()
        times.append(time.thread_time() - t0)
    return min(times)


def main(quiet: bool = False) -> dict:
    """Measure and print (unless ``quiet``); returns {controller: (us closed loop per plant step,
    us stack per control step)}."""
    print_ = (lambda *a, **k: None) if quiet else print
    measured = {}
    vehicle = load_vehicle("oid1")
    plant = build_plant(vehicle)
    results = {}
    n_steps = int(round(DURATION / H))

    # Baseline: the open-loop plant alone, commands held, logging every 25 steps.
    x0 = np.zeros(12 + plant.n_act)
    x0[6] = 2.0
    cmd = np.array([800.0, 800.0, 0.0, 0.0, -0.09, -0.03, 0.0])
    out = np.empty((n_steps // 25 + 1, x0.shape[0]))
    cur = np.zeros(3)

    def open_loop():
        return _simulate_constant_input(plant, x0, cmd, cur, H, n_steps, 25, out)

    open_loop()
    us_open = best_of(open_loop) / n_steps * 1e6

    print_(f"oid1, plant h = {H} s (50 Hz), control 0.5 s (2 Hz), {DURATION:.0f} s = {n_steps} plant steps")
    print_(f"  baseline open-loop plant : {us_open:6.3f} us / plant step")
    for name in ("msc_oid1", "splane_oid1", "pid_oid1"):
        cfg = load_controller(name, vehicle=vehicle)
        stack = ControlStack(vehicle, cfg)
        spc = int(round(stack.period / H))
        n_control = n_steps // spc
        t = np.arange(n_control) * stack.period
        refs = np.column_stack([np.full(n_control, 2.0), np.where(t < 100, 0.0, math.radians(45)),
                                np.where(t < 100, 2.0, 7.0)])
        noise = np.zeros((n_control, 12))
        currents = np.zeros((n_control, 3))
        x0c = np.zeros(12 + plant.n_act)
        x0c[2], x0c[6] = 2.0, 2.0
        states = np.zeros((n_control + 1, x0c.shape[0]))
        cmds = np.zeros((n_control, plant.n_act))
        info = np.zeros((n_control, stack.info_size))
        slog = np.zeros((n_control, stack.state_size))
        fault_free = no_faults(n_control, plant.n_act)
        meas_log = np.zeros((n_control, 12))

        def run():
            # The chunk as run_closed_loop calls it (from Python: int64 arguments), over the
            # whole run: the very specialisation every run executes. Older trees' jitted
            # closed_loop_kernel passed literal constants and so timed a second copy of it.
            st = stack.reset()
            return closed_loop_chunk(plant, stack.arrays, x0c.copy(), st, refs, noise, currents, H, spc, spc,
                                     states, cmds, info, slog, 0, n_control, 1, fault_free, meas_log,
                                     np.zeros(12), np.zeros(plant.n_act))

        status = run()[0]
        # Interleave closed loop and baseline so that load from other processes hits both.
        t_closed, t_base = float("inf"), float("inf")
        for _ in range(REPEATS):
            t_closed = min(t_closed, best_of(run, 1))
            t_base = min(t_base, best_of(open_loop, 1))
        us_closed = t_closed / n_steps * 1e6
        us_base = t_base / n_steps * 1e6

        # Stack alone: measurements taken from the closed-loop run just made.
        meas = np.ascontiguousarray(states[:n_control, :12])
        st = stack.reset()
        c = np.zeros(plant.n_act)
        inf = np.zeros(stack.info_size)
        ref = np.array([2.0, 0.5, 5.0])
        fb = np.full(plant.n_act, np.nan)
        _stack_loop(stack.arrays, st, meas, ref, c, inf, 10, fb)
        n_stack = 20000
        # A fresh state per pass: the loop's clock restarts at 0, and a stack whose last step is
        # later than the new one holds its command (a held step costs a fraction of a real one).
        t_stack = best_of(lambda: _stack_loop(stack.arrays, stack.reset(), meas, ref, c, inf, n_stack, fb))
        us_stack = t_stack / n_stack * 1e6
        # End to end through the public wrapper (validation, stack build, log assembly).
        def wrapper():
            return run_closed_loop(vehicle, cfg, refs, DURATION, h=H, eta0=[0, 0, 2.0, 0, 0, 0],
                                   nu0=[2.0, 0, 0, 0, 0, 0], plant=plant)

        wrapper()
        us_wrapper = best_of(wrapper, 3) / n_steps * 1e6
        results[name] = max(us_closed, us_wrapper)
        measured[name] = (us_closed, us_stack)
        print_(f"  closed loop {name:12s}: {us_closed:6.3f} us / plant step  "
              f"(x{us_closed / us_base:4.2f} of the open-loop plant run beside it; status {status}); "
              f"stack {us_stack:6.2f} us / control step "
              f"= {us_stack / spc:5.3f} us / plant step; run_closed_loop() {us_wrapper:6.3f} us / plant step")
    worst = max(results.values())
    print_(f"  target <= 3 us / plant step end to end: worst {worst:.3f} us -> "
           f"{'met' if worst <= 3.0 else 'NOT met'}")
    return measured


def compare_with_baseline(baseline_python: str, rounds: int) -> None:
    """This tree against another installation, interleaved round by round, each measurement
    in a fresh process; the best of the rounds kept, the ratios printed (this / baseline)."""
    import json
    import subprocess

    here = os.path.abspath(__file__)
    cwd = os.path.dirname(os.path.dirname(here))
    best = {"this": {}, "baseline": {}}
    for r in range(rounds):
        for label, python in (("this", sys.executable), ("baseline", baseline_python)):
            env = dict(os.environ)
            if label == "baseline":  # its own cache, and never this tree on its path
                env.pop("PYTHONPATH", None)
                env["NUMBA_CACHE_DIR"] = os.path.join(os.path.dirname(os.path.dirname(python)), "..",
                                                      ".numba_cache_bench")
            out = subprocess.run([python, here, "--measure"], check=True, capture_output=True, text=True,
                                 env=env, cwd="/" if label == "baseline" else cwd).stdout
            for name, (closed, stack) in json.loads(out.strip().splitlines()[-1]).items():
                old = best[label].get(name, (float("inf"), float("inf")))
                best[label][name] = (min(old[0], closed), min(old[1], stack))
        print(f"round {r + 1}/{rounds} done", flush=True)
    print(f"best of {rounds} rounds, us (this tree / baseline = ratio):")
    for name in best["this"]:
        (c1, s1), (c0, s0) = best["this"][name], best["baseline"][name]
        print(f"  {name:12s} closed loop {c1:6.3f} / {c0:6.3f} = {c1 / c0:5.3f} per plant step;  "
              f"stack {s1:6.2f} / {s0:6.2f} = {s1 / s0:5.3f} per control step")


if __name__ == "__main__":
    import argparse
    import json

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", metavar="OTHER_PYTHON", help="compare with another installation's python")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(main(quiet=True)))
    elif args.baseline:
        compare_with_baseline(args.baseline, args.rounds)
    else:
        main()
