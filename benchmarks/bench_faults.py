"""Cost of fault injection and of the fault-aware stack, against baselines run in this process.

Prints, on oid1 (plant 50 Hz, control 2 Hz), each a best-of over interleaved repeats:

- the plant step with fault injection active (an actuator at efficiency 0.5, another held)
  vs the fault-free plant step of the same closed-loop kernel (ratio);
- the fault-aware stack step (detector + fault-tolerant distribution) vs today's stack
  step, on the same measurements, unsaturated (fig. 7) and with a stuck plane (ratio), and
  the detector's step alone;
- the fault-tolerant distribution alone vs the plain one on the same demands (ratio).

The plant and stack of the code before the fault work (another installation) are compared
by ``benchmarks/bench_fault_cost.py --baseline OTHER_PYTHON``; see docs/faults.md ("Cost")
for the figures.

Run: ``.venv/bin/python benchmarks/bench_faults.py``
"""

from __future__ import annotations

import math
import os
import time

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".numba_cache"))

import numpy as np
from numba import njit

from hybridauv.allocation.distribution import _allocate_kernel
from hybridauv.allocation.tolerant import _allocate_tolerant_kernel
from hybridauv.control.laws import load_controller
from hybridauv.detection.monitor import _detector_step_kernel
from hybridauv.simulation.closed_loop import _closed_loop_kernel as closed_loop_kernel
from hybridauv.simulation.faults import ACT_HOLD_VALUE, no_faults
from hybridauv.simulation.plant import build_plant
from hybridauv.stack.stack import ControlStack, _stack_step_kernel as stack_step_kernel
from hybridauv.vehicle.forms import load_vehicle

H = 0.02
DURATION = 600.0
REPEATS = 7


@njit(cache=True)
def _stack_loop(ctrl, start, meas_table, fb_table, refs, cmd, info, n):
    """n stack steps from the state ``start`` (copied: every call replays the same steps; a
    state carried over would see time run backwards and hold every step)."""
    state = start.copy()
    acc = 0.0
    for k in range(n):
        m = k % meas_table.shape[0]
        stack_step_kernel(ctrl, state, 0.5 * k, meas_table[m], refs[m], cmd, info, fb_table[m])
        acc += cmd[0]
    return acc


@njit(cache=True)
def _detector_loop(det, start, meas_table, fb_table, period, n_act):
    """The detector alone over a run's measurements and feedback (commands = feedback)."""
    state = start.copy()
    health, stuck, channels = np.ones(n_act), np.full(n_act, np.nan), np.zeros(12)
    for k in range(meas_table.shape[0]):
        _detector_step_kernel(det, state, period * k, fb_table[k], fb_table[k], meas_table[k], health, stuck,
                             channels)
    return health[0]


@njit(cache=True)
def _alloc_loop(ctrl, nus, demands, eps, health, stuck, tolerant, n):
    s = ctrl.settings
    n_act = s.n_act
    e, r, a, unc = np.zeros(n_act), np.zeros(6), np.zeros(6), np.zeros(6)
    acc = 0.0
    for k in range(n):
        m = k % nus.shape[0]
        if tolerant:
            _allocate_tolerant_kernel(s.act, s.thr_mask, s.srf_mask, s.force_scale,
                                     s.regularisation, s.max_iterations, nus[m], demands[m], eps[m],
                                     health, stuck, s.thr_priority, s.srf_priority, e, r, a, unc)
        else:
            _allocate_kernel(s.act, s.thr_mask, s.srf_mask, s.force_scale, s.regularisation,
                            s.max_iterations, nus[m], demands[m], eps[m], e, r, a)
        acc += e[0]
    return acc


def interleaved(fns, repeats=REPEATS):
    best = [math.inf] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return best


def main() -> None:
    vehicle = load_vehicle("oid1")
    plant = build_plant(vehicle)
    cfg = load_controller("msc_oid1", vehicle)
    n = plant.n_act
    unaware, aware = ControlStack(vehicle, cfg), ControlStack(vehicle, cfg, fault_tolerant=True)
    spc = int(round(unaware.period / H))
    n_control = int(round(DURATION / unaware.period))
    t = np.arange(n_control) * unaware.period
    refs = np.column_stack([np.full(n_control, 2.0), np.zeros(n_control), 7.5 - 2.5 * np.cos(2 * math.pi * t / 300)])
    x0 = np.zeros(12 + n)
    x0[2], x0[6] = 5.0, 2.0
    names = [a.name for a in vehicle.actuators]
    faulty = no_faults(n_control, n)
    faulty.act_efficiency[:, names.index("propeller_port")] = 0.5
    faulty.act_mode[n_control // 4:, names.index("bow_plane")] = ACT_HOLD_VALUE
    bufs = {}

    def closed(stack, faults):
        key = (id(stack), id(faults))
        if key not in bufs:
            bufs[key] = (np.zeros((n_control + 1, x0.size)), np.zeros((n_control, n)),
                         np.zeros((n_control, stack.info_size)), np.zeros((n_control, stack.state_size)),
                         np.zeros((n_control, 12)))
        b = bufs[key]
        return closed_loop_kernel(plant, stack.arrays, x0, stack.reset(), refs, np.zeros((n_control, 12)),
                                  np.zeros((n_control, 3)), H, spc, spc, b[0], b[1], b[2], b[3],
                                  faults, b[4])

    free = no_faults(n_control, n)
    for s in (unaware, aware):
        for f in (free, faulty):
            closed(s, f)
    steps = n_control * spc
    t_free, t_faulty = interleaved([lambda: closed(unaware, free), lambda: closed(unaware, faulty)])
    print(f"oid1, {DURATION:.0f} s, plant {H} s, control {unaware.period} s ({steps} plant steps)")
    print(f"  closed loop, today's stack, fault-free     : {t_free / steps * 1e6:6.3f} us / plant step")
    print(f"  closed loop, today's stack, faults injected: {t_faulty / steps * 1e6:6.3f} us / plant step "
          f"(x{t_faulty / t_free:4.2f} of fault-free)")
    t_a, t_af = interleaved([lambda: closed(aware, free), lambda: closed(aware, faulty)])
    print(f"  closed loop, aware stack, fault-free       : {t_a / steps * 1e6:6.3f} us / plant step "
          f"(x{t_a / t_free:4.2f} of today's stack)")
    print(f"  closed loop, aware stack, faults injected  : {t_af / steps * 1e6:6.3f} us / plant step "
          f"(x{t_af / t_faulty:4.2f} of today's stack with the same faults)")

    # Stack steps alone, on the measurements and feedback of the runs just made.
    for what, faults in (("fault-free", free), ("stuck plane + weak propeller", faulty)):
        closed(aware, faults)
        states = bufs[(id(aware), id(faults))][0]
        meas = np.ascontiguousarray(states[:n_control, :12])
        fb = np.ascontiguousarray(states[:n_control, 12:])
        cmd = np.zeros(n)
        runs = {}
        for label, stack in (("today", unaware), ("aware", aware)):
            st = stack.reset()
            info = np.zeros(stack.info_size)
            _stack_loop(stack.arrays, st, meas, fb, refs, cmd, info, 10)
            runs[label] = (lambda s=stack, st=st, info=info: _stack_loop(s.arrays, st, meas, fb, refs, cmd, info,
                                                                      n_control))
        t_today, t_aware = interleaved([runs["today"], runs["aware"]])
        print(f"  stack step ({what:28s}): today {t_today / n_control * 1e6:6.2f} us, aware "
              f"{t_aware / n_control * 1e6:6.2f} us (x{t_aware / t_today:4.2f})")
        if what == "fault-free":
            det_start = aware.detector.reset()
            _detector_loop(aware.arrays.settings.det, det_start, meas, fb, aware.period, n)
            (t_det,) = interleaved([lambda: _detector_loop(aware.arrays.settings.det, det_start, meas, fb, aware.period, n)])
            print(f"  detector step alone (fault-free)          : {t_det / n_control * 1e6:6.2f} us")

    # The distributions alone, on random demands across the speed range.
    rng = np.random.default_rng(0)
    m = 2000
    nus = np.zeros((m, 6))
    nus[:, 0] = rng.uniform(0.0, 3.0, m)
    demands = rng.normal(0.0, 1.0, (m, 6)) * aware.arrays.settings.force_scale
    from hybridauv.allocation.switching import switching_weight

    eps = switching_weight(nus[:, 0])
    health, stuck = np.ones(n), np.full(n, np.nan)
    ctrl = aware.arrays
    _alloc_loop(ctrl, nus, demands, eps, health, stuck, False, 10)
    _alloc_loop(ctrl, nus, demands, eps, health, stuck, True, 10)
    t_plain, t_tol = interleaved([lambda: _alloc_loop(ctrl, nus, demands, eps, health, stuck, False, m),
                                  lambda: _alloc_loop(ctrl, nus, demands, eps, health, stuck, True, m)])
    print(f"  distribution, random demands (often saturated): plain {t_plain / m * 1e6:6.2f} us, "
          f"fault-tolerant {t_tol / m * 1e6:6.2f} us (x{t_tol / t_plain:4.2f})")


if __name__ == "__main__":
    main()
