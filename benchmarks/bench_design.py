"""Cost of `hybridauv design VEHICLE`, this tree against another installation (the envelope's
step checks as lanes of the batched kernel against run by run).

Usage:
    python benchmarks/bench_design.py --baseline OTHER_PYTHON [--rounds N] [VEHICLE ...]

Each vehicle (default: oid1 remus100_matrix) is designed and checked by each installation in a
fresh process (``python -m hybridauv.cli.main design VEHICLE --out TMP --accept-failures``),
interleaved round by round, after one untimed run per installation and vehicle that fills its
Numba cache (``NUMBA_CACHE_DIR``: one folder per installation, under the system's temporary
folder, kept between runs of this script). Printed per run: wall time and the process's CPU
time (user + system) and the load average; at the end the best rounds' ratios (this tree /
baseline) of wall and CPU. The written controllers and design_report.md (and the printed
DOF x speed table) of both installations are compared byte for byte: they must be the same.
``OTHER_PYTHON`` may be a wrapper script that sets PYTHONPATH to another tree.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

KEPT = ("*.toml", "design_report.md")


def timed_design(python: str, vehicle: str, cache: str, out: Path) -> tuple[float, float, str]:
    """(wall s, CPU s, stdout) of one `design` command in a fresh process."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, OPENBLAS_NUM_THREADS="1")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([python, "-m", "hybridauv.cli.main", "design", vehicle, "--out", str(out),
                           "--accept-failures"], env=env, capture_output=True, text=True, cwd=tempfile.gettempdir())
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.exit(f"{python} design {vehicle}: exit {proc.returncode}: {proc.stderr.strip().splitlines()[-1:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, proc.stdout


def outputs(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for pattern in KEPT for p in sorted(folder.glob(pattern))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("vehicles", nargs="*", default=["oid1", "remus100_matrix"])
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--baseline", required=True, metavar="OTHER_PYTHON")
    args = ap.parse_args()
    installs = {"this tree": sys.executable, "baseline": args.baseline}
    caches = {name: str(Path(tempfile.gettempdir()) / f"bench_design_cache_{k}") for k, name in enumerate(installs)}
    best = {(v, name): (float("inf"), float("inf")) for v in args.vehicles for name in installs}
    with tempfile.TemporaryDirectory(prefix="bench-design-") as tmp:
        seen: dict[str, dict] = {}
        for v in args.vehicles:
            for name, python in installs.items():  # untimed: the cache filled, the kernels loaded
                timed_design(python, v, caches[name], Path(tmp) / f"warm_{v}_{len(seen)}")
        for k in range(args.rounds):
            for v in args.vehicles:
                for name, python in installs.items():
                    out = Path(tmp) / f"{name.replace(' ', '_')}_{v}_{k}"
                    wall, cpu, stdout = timed_design(python, v, caches[name], out)
                    w, c = best[(v, name)]
                    best[(v, name)] = (min(w, wall), min(c, cpu))
                    print(f"round {k + 1} {v} {name}: {wall:.1f} s wall, {cpu:.1f} s CPU "
                          f"(load {os.getloadavg()[0]:.2f})", flush=True)
                    files = {**outputs(out), "stdout": stdout.replace(str(out), "OUT").encode()}
                    if v in seen and files != seen[v]:
                        differ = sorted(n for n in set(files) | set(seen[v]) if files.get(n) != seen[v].get(n))
                        sys.exit(f"{v}: the outputs differ between installations or rounds: {differ}")
                    seen[v] = files
    print()
    for v in args.vehicles:
        (tw, tc), (bw, bc) = best[(v, "this tree")], best[(v, "baseline")]
        print(f"{v}: best of {args.rounds}: this tree {tw:.1f} s wall / {tc:.1f} s CPU, baseline {bw:.1f} s / "
              f"{bc:.1f} s; this tree / baseline: wall {tw / bw:.2f}, CPU {tc / bc:.2f}; outputs the same")


if __name__ == "__main__":
    main()
