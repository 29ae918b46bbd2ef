"""Peak memory of long runs: the peak RSS of ``hybridauv run`` processes, vs a 600 s run.

Usage: python benchmarks/bench_memory.py [DURATION ...]   (default 600 86400 100000)

Each duration runs ``hybridauv run fig7_depth_sine --controller msc --duration D`` (PNG
figure) in its own child process; the peak RSS is the child's ``ru_maxrss`` (read by a
small wrapper process, so each figure is one run's alone). Prints the peak, the ratio to
the first (baseline) duration, the log the run checked against the memory limit, and the
wall time. A duration whose log exceeds the limit is refused up front: that line shows
the refusal and its (small) peak.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hybridauv.core.checks import LOG_MEMORY_LIMIT
from hybridauv.simulation.closed_loop import closed_loop_log_bytes

WRAPPER = """
import resource, subprocess, sys
rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
sys.stdout.write(f"{resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss} {rc.returncode}\\n")
sys.stdout.write(rc.stderr.strip().splitlines()[-1] if rc.returncode and rc.stderr.strip() else "")
"""

CLI = Path(sys.executable).with_name("hybridauv")


def peak_rss(duration: float, out: Path) -> tuple[float, int, str, float]:
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", WRAPPER, str(CLI), "run", "fig7_depth_sine", "--controller", "msc",
                          "--duration", f"{duration:g}", "--out", str(out), "--formats", "png"],
                         capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    first, _, rest = res.stdout.partition("\n")
    kb, rc = first.split()
    return int(kb) / 1024.0, int(rc), rest, wall


def main(durations: list[float]) -> None:
    from hybridauv.vehicle.forms import load_vehicle

    from hybridauv.control.laws import load_controller
    from hybridauv.stack.stack import stack_layout_for

    n_act = len(load_vehicle("oid1").actuators)
    layout = stack_layout_for(load_controller("msc_oid1"), n_act)
    print(f"peak RSS of `hybridauv run fig7_depth_sine --controller msc` (log limit "
          f"{LOG_MEMORY_LIMIT / 2**30:g} GiB)")
    base = None
    with tempfile.TemporaryDirectory() as tmp:
        for d in durations:
            log_mb = closed_loop_log_bytes(int(round(d / 0.5)), 25, 25, 12 + n_act, layout) / 2**20
            mb, rc, err, wall = peak_rss(d, Path(tmp) / f"run{d:g}")
            base = base or mb
            status = "ok" if rc == 0 else f"exit {rc}: {err[:100]}"
            print(f"  {d:>10g} s: peak {mb:8.1f} MB  x{mb / base:5.2f} of the {durations[0]:g} s run;  "
                  f"log arrays {log_mb:8.1f} MB;  wall {wall:6.1f} s;  {status}")


if __name__ == "__main__":
    main([float(a) for a in sys.argv[1:]] or [600.0, 86400.0, 100000.0, 1e9])
