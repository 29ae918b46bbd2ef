"""Cost of the plausibility-envelope check in ``ControlStack.step``, in this process.

``ControlStack.step`` screens every measurement and reference against the vehicle's envelope
(:meth:`hybridauv.vehicle.envelope.PlausibilityEnvelope.screened`) before its kernel runs.
This times, interleaved over ``--rounds`` and best of each:

* ``step``: ``stack.step`` as shipped (with the check);
* ``step without the check``: the same stack with its ``envelope`` swapped, in this script
  only, for one whose ``screened`` returns its inputs as arrays (what the step did before);
* ``screened``: the check alone on the same inputs.

Each over a fig. 7-like trajectory (depth and heading changing, every input plausible, so
the whole check runs), per controller. Prints us per call and the ratio step / step without
the check (the check's share of a step: ``screened`` / ``step``).

Run: ``.venv/bin/python benchmarks/bench_envelope.py [--rounds 5] [--steps 2000]``
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".numba_cache"))

import numpy as np

from hybridauv.control.laws import law_kinds, load_controller
from hybridauv.stack.stack import ControlStack
from hybridauv.vehicle.forms import load_vehicle


class _Unchecked:
    """An envelope that screens nothing (the inputs as float64 arrays)."""

    @staticmethod
    def screened(measurement, reference):
        return np.array(measurement, dtype=np.float64), np.array(reference, dtype=np.float64)


def _inputs(n: int, period: float):
    t = np.arange(n) * period
    meas = np.zeros((n, 12))
    meas[:, 0] = 2.0 * t
    meas[:, 2] = 5.0 + 2.0 * np.sin(2 * np.pi * t / 60.0)
    meas[:, 5] = 0.3 * np.sin(2 * np.pi * t / 90.0)
    meas[:, 6] = 2.0
    meas[:, 8] = 0.05 * np.cos(2 * np.pi * t / 60.0)
    ref = np.column_stack([np.full(n, 2.0), np.full(n, 0.2), 5.0 + 2.5 * np.sin(2 * np.pi * t / 60.0)])
    return t, meas, ref


def _time_steps(stack, t, meas, ref) -> float:
    state = stack.reset()
    t0 = time.perf_counter()
    for k in range(t.size):
        _, state, _ = stack.step(state, t[k], meas[k], ref[k])
    return (time.perf_counter() - t0) / t.size


def _time_screen(envelope, meas, ref) -> float:
    t0 = time.perf_counter()
    for k in range(meas.shape[0]):
        envelope.screened(meas[k], ref[k])
    return (time.perf_counter() - t0) / meas.shape[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()
    vehicle = load_vehicle("oid1")
    print(f"ControlStack.step on oid1, {args.steps} steps, best of {args.rounds} interleaved rounds (us per call)")
    for kind in law_kinds():
        cfg = load_controller(f"{kind}_oid1")
        checked = ControlStack(vehicle, cfg)
        unchecked = ControlStack(vehicle, cfg)
        unchecked.envelope = _Unchecked()
        t, meas, ref = _inputs(args.steps, cfg.controller.control_period)
        _time_steps(checked, t[:50], meas[:50], ref[:50])  # compile or load the kernels
        _time_steps(unchecked, t[:50], meas[:50], ref[:50])
        with_check, without, screen = [], [], []
        for _ in range(args.rounds):
            with_check.append(_time_steps(checked, t, meas, ref))
            without.append(_time_steps(unchecked, t, meas, ref))
            screen.append(_time_screen(checked.envelope, meas, ref))
        a, b, c = min(with_check) * 1e6, min(without) * 1e6, min(screen) * 1e6
        print(f"  {kind:>7}: step {a:6.2f}, step without the check {b:6.2f}, screened alone {c:5.2f}; "
              f"ratio step / step without the check {a / b:.3f}; screened / step {c / a:.3f}")


if __name__ == "__main__":
    main()
