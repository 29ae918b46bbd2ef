"""Cold compile time: ``warmup()`` (every hot kernel a first run compiles) from an empty Numba cache.

Usage:
    python benchmarks/bench_compile.py [--baseline OTHER_PYTHON] [--rounds N]

Each round runs, in a fresh process with its own empty ``NUMBA_CACHE_DIR`` (a temporary
folder, removed after), ``hybridauv.simulation.warmup.warmup()`` and prints its wall time
(the kernels compiled from nothing; imports not included) and that process's CPU time, then
the same again on the now full cache (warm: what every later run pays). ``--baseline``: the
same for another installation (e.g. the previous main, in its own venv or a wrapper that sets
its PYTHONPATH), interleaved round by round, and the ratio of the best cold times printed:
the machine is shared, so only a ratio measured in one run means anything.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

CHILD = """
import time, resource
from hybridauv.simulation.warmup import warmup
t0 = time.perf_counter()
warmup()
wall = time.perf_counter() - t0
cpu = sum(ru.ru_utime + ru.ru_stime for ru in (resource.getrusage(resource.RUSAGE_SELF),
                                               resource.getrusage(resource.RUSAGE_CHILDREN)))
print(f"{wall:.3f} {cpu:.3f}")
"""


def timed_warmup(python: str, cache: str) -> tuple[float, float]:
    """(wall s, CPU s) of ``warmup()`` in a fresh process of ``python`` on the cache folder ``cache``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, OPENBLAS_NUM_THREADS="1")
    # Run outside any source tree: "-c" puts the working folder first on sys.path.
    proc = subprocess.run([python, "-c", CHILD], env=env, capture_output=True, text=True,
                          cwd=tempfile.gettempdir())
    if proc.returncode != 0:
        sys.exit(f"{python}: warmup failed ({proc.returncode}): {proc.stderr.strip().splitlines()[-1:]}")
    wall, cpu = (float(v) for v in proc.stdout.split()[-2:])
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--baseline", default=None, metavar="OTHER_PYTHON")
    args = ap.parse_args()
    installs = {"this tree": sys.executable}
    if args.baseline:
        installs["baseline"] = args.baseline
    best = {name: float("inf") for name in installs}
    best_cpu = dict(best)
    for k in range(args.rounds):
        for name, python in installs.items():
            with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
                cold, cold_cpu = timed_warmup(python, cache)
                warm, _ = timed_warmup(python, cache)
            best[name], best_cpu[name] = min(best[name], cold), min(best_cpu[name], cold_cpu)
            print(f"round {k + 1} {name}: cold {cold:.1f} s wall ({cold_cpu:.1f} s CPU), warm {warm:.2f} s "
                  f"(load {os.getloadavg()[0]:.2f})", flush=True)
    print(f"\nbest cold of {args.rounds}: " + ", ".join(f"{n} {b:.1f} s wall ({best_cpu[n]:.1f} s CPU)"
                                                      for n, b in best.items()))
    if args.baseline:
        print(f"this tree / baseline (cold): wall {best['this tree'] / best['baseline']:.2f}, "
              f"CPU {best_cpu['this tree'] / best_cpu['baseline']:.2f}")


if __name__ == "__main__":
    main()
