"""Peak memory of many lanes: the Monte Carlo rows of N runs of 600 s through the batched kernel.

Usage: python benchmarks/bench_lanes_memory.py [N ...]   (default 32 1000)

Each N runs ``simulate_runs`` (hybridauv/studies/montecarlo.py: the runs as lanes of the
batched kernel, each lane's log turned into its row and sampled trajectories as its call
ends) on fig7_depth_sine under the MSC with a perturbed plant, 600 s per run, in its own child
process, and reports the child's peak RSS (``ru_maxrss``), its wall time and plant steps/s,
beside what keeping every lane's full log would take (``closed_loop_log_bytes`` x N). The
first N is the baseline: a peak that stays near it as N grows is memory bounded by one kernel
call's lanes, not by the number of runs.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".numba_cache"))

SCENARIO = "fig7_depth_sine"
VARY = ["mass=normal(0, 0.5%)", "buoyancy=normal(0, 50)", "damping.scale=uniform(-10%, 10%)",
        "current.speed=uniform(0, 0.2)", "current.direction=uniform(-180deg, 180deg)"]
DURATION = 600.0

CHILD = """
import resource, sys, time
from hybridauv.simulation.warmup import warmup
from hybridauv.studies.montecarlo import make_study, run_seeds, simulate_runs
n = int(sys.argv[1])
warmup()
study = make_study(%r, 0, %r, ["msc"], duration=%r)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
rows, traj = simulate_runs(study, range(n), run_seeds(0, n))
wall = time.perf_counter() - t0
steps = sum(r["plant_steps"] for r in rows)
bad = sum(r["status"] not in ("ok", "saturated", "lost") for r in rows)
print(before, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, wall, steps, bad, len(rows))
""" % (SCENARIO, VARY, DURATION)


def full_log_bytes(n: int) -> int:
    """What N lanes' full logs would hold at once (the scalar path keeps one at a time)."""
    from hybridauv.stack.stack import stack_layout_for
    from hybridauv.core.state import N_POSE_VELOCITY
    from hybridauv.simulation.closed_loop import closed_loop_log_bytes
    from hybridauv.studies.montecarlo import make_study

    study = make_study(SCENARIO, 0, VARY, ["msc"], duration=DURATION)
    entry = study.controllers[0]
    spc = int(round(entry.config.controller.control_period / study.plant_step))
    n_act = len(study.vehicle.actuators)
    return n * closed_loop_log_bytes(entry.n_control, spc, spc, N_POSE_VELOCITY + n_act,
                                     stack_layout_for(entry.config, n_act), False)


def main() -> None:
    counts = [int(a) for a in sys.argv[1:]] or [32, 1000]
    print(f"{SCENARIO} / msc, {DURATION:g} s per run, perturbed ({', '.join(VARY)}); load average "
          f"{os.getloadavg()[0]:.2f}")
    base = None
    for n in counts:
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-c", CHILD, str(n)], capture_output=True, text=True, check=True)
        before, peak, wall, steps, bad, rows = res.stdout.split()
        peak_mb, before_mb = int(peak) / 1024, int(before) / 1024
        base = base or peak_mb
        print(f"  {n:5d} lanes: peak RSS {peak_mb:7.0f} MB (x{peak_mb / base:.2f} of the first; {before_mb:.0f} MB "
              f"after warm-up, before the runs); full logs of every lane would be {full_log_bytes(n) / 2**20:,.0f} MB; "
              f"{float(wall):.1f} s for the runs ({int(steps) / float(wall):,.0f} plant steps/s, {bad} failed of "
              f"{rows}); child {time.perf_counter() - t0:.1f} s in all")


if __name__ == "__main__":
    main()
