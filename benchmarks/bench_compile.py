"""Cold compile time: ``warmup()`` (every hot kernel a first run compiles) from an empty Numba cache.

Usage:
    python benchmarks/bench_compile.py [--baseline OTHER_PYTHON] [--rounds N] [--profile]

Each round runs, in a fresh process with its own empty ``NUMBA_CACHE_DIR`` (a temporary
folder, removed after), ``hybridauv.simulation.warmup.warmup()`` and prints its wall time
(the kernels compiled from nothing; imports not included) and that process's CPU time, then
the same again on the now full cache (warm: what every later run pays). ``--baseline``: the
same for another installation (e.g. the previous main, in its own venv or a wrapper that sets
its PYTHONPATH), interleaved round by round, and the ratio of the best cold times printed:
the machine is shared, so only a ratio measured in one run means anything.

``--profile``: one more cold ``warmup()`` of this tree, with where its compile time goes: each
kernel's own compile time (Numba's ``numba:compile`` events; a kernel's callees compiled
inside it are counted as theirs, not its), summed per kernel over its specialisations, the
largest first, and how many specialisations each has.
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


PROFILED = """
import time
from collections import defaultdict
from numba.core import event
from hybridauv.simulation.warmup import warmup

own, count, stack = defaultdict(float), defaultdict(int), []

class Listener(event.Listener):
    def on_start(self, ev):
        stack.append([time.perf_counter(), 0.0])
    def on_end(self, ev):
        start, inner = stack.pop()
        spent = time.perf_counter() - start
        fn = ev.data["dispatcher"].py_func
        name = (fn.__module__ or "(numba)").replace("hybridauv.", "") + "." + fn.__name__
        own[name] += spent - inner
        count[name] += 1
        if stack:
            stack[-1][1] += spent

t0 = time.perf_counter()
with event.install_listener("numba:compile", Listener()):
    warmup()
print(f"total {time.perf_counter() - t0:.1f}")
for name, t in sorted(own.items(), key=lambda kv: -kv[1]):
    print(f"{t:.2f} {count[name]} {name}")
"""


def run_child(python: str, cache: str, code: str) -> str:
    """The stdout of ``code`` run by a fresh ``python`` on the Numba cache folder ``cache``;
    exits with the child's last error line if it fails."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, OPENBLAS_NUM_THREADS="1")
    # Run outside any source tree: "-c" puts the working folder first on sys.path.
    proc = subprocess.run([python, "-c", code], env=env, capture_output=True, text=True,
                          cwd=tempfile.gettempdir())
    if proc.returncode != 0:
        sys.exit(f"{python}: warmup failed ({proc.returncode}): {proc.stderr.strip().splitlines()[-1:]}")
    return proc.stdout


def profile_warmup(python: str, cache: str, top: int = 20) -> None:
    """Print where a cold ``warmup()`` of ``python`` spends its compile time (module doc)."""
    lines = run_child(python, cache, PROFILED).strip().splitlines()
    total = float(lines[0].split()[1])
    rows = [line.split(maxsplit=2) for line in lines[1:]]
    compiled = sum(float(t) for t, _, _ in rows)
    print(f"\nprofile of a cold warmup(): {total:.1f} s wall, of it {compiled:.1f} s in compiles of "
          f"{len(rows)} kernels ({sum(int(n) for _, n, _ in rows)} specialisations); each kernel's own time:")
    for t, n, name in rows[:top]:
        print(f"  {float(t):7.2f} s {100 * float(t) / total:5.1f} %  x{n:<3} {name}")
    rest = sum(float(t) for t, _, _ in rows[top:])
    print(f"  {rest:7.2f} s {100 * rest / total:5.1f} %       the other {max(len(rows) - top, 0)} kernels")


def timed_warmup(python: str, cache: str) -> tuple[float, float]:
    """(wall s, CPU s) of ``warmup()`` in a fresh process of ``python`` on the cache folder ``cache``."""
    wall, cpu = (float(v) for v in run_child(python, cache, CHILD).split()[-2:])
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--baseline", default=None, metavar="OTHER_PYTHON")
    ap.add_argument("--profile", action="store_true", help="then where this tree's cold compile time goes")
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
    if args.rounds:
        print(f"\nbest cold of {args.rounds}: " + ", ".join(f"{n} {b:.1f} s wall ({best_cpu[n]:.1f} s CPU)"
                                                          for n, b in best.items()))
    if args.baseline and args.rounds:
        print(f"this tree / baseline (cold): wall {best['this tree'] / best['baseline']:.2f}, "
              f"CPU {best_cpu['this tree'] / best_cpu['baseline']:.2f}")
    if args.profile:
        with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
            profile_warmup(sys.executable, cache)


if __name__ == "__main__":
    main()
