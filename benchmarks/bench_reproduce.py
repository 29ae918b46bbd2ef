"""Wall time of a warm ``hybridauv reproduce`` (the main job), against its 15 s budget.

Usage:
    python benchmarks/bench_reproduce.py [--rounds N] [--formats png,svg] [--baseline OTHER_PYTHON ...]

Each round runs the whole command in a fresh process into a fresh folder, after one
untimed run that fills the compile cache (so every timed round is "warm"). Printed per
round: the process's wall time (imports included), its CPU time with its workers', and the
breakdown the command writes to ``timings.json`` (process time of the experiment workers,
summed), then the experiments' wall time and the parent's outside them. The best round is
compared with the 15 s budget of issue 13.

``--baseline OTHER_PYTHON``: the same command of another installation of hybridauv (e.g.
the commit before a change, in its own venv) is run in the same rounds, interleaved, and
the ratio of the best rounds printed: this machine is noisy, so only a ratio measured in
one run means anything. Repeatable: each baseline (e.g. the previous main and the tree
before a change) runs in the same rounds, in the order given, after this tree's run.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BUDGET_S = 15.0


def timed_run(python: str, formats: str | None, folder: Path) -> tuple[float, dict]:
    cmd = [python, "-m", "hybridauv.cli.main", "reproduce", "--out", str(folder)]
    if formats:
        cmd += ["--formats", formats]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    # Run outside any source tree: "-m" puts the working folder first on sys.path, which would
    # make every installation run the tree the benchmark was started from.
    proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=folder.parent)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr.strip().splitlines()[-1:]}")
    timings = json.loads((folder / "timings.json").read_text())
    # CPU time of the command and its workers (they are waited for): on a machine shared with
    # other work it varies much less than the wall time, so it is printed beside it.
    timings["cpu"] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, timings


def _slug(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name)


def breakdown(t: dict, wall: float) -> str:
    """The workers' summed process time by kind, then the wall time of the experiments (the
    forked workers) and of the parent outside them (interpreter start, imports, checks,
    kernel load, the top-level report)."""
    parts = [f"CPU {t['cpu']:.1f} s in all"] if "cpu" in t else []
    parts += [f"{k} {t[k]:.1f}" for k in ("simulation", "second_reading", "figures", "metrics", "files") if k in t]
    extra = t.get("extra", {})
    if "experiments" in extra:
        parts.append(f"| wall: experiments {extra['experiments']:.1f}, parent outside them "
                     f"{wall - extra['experiments']:.1f}")
    return ", ".join(parts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--formats", default=None, help="passed to reproduce (default: its own default)")
    ap.add_argument("--baseline", action="append", default=[], metavar="OTHER_PYTHON",
                    help="another installation's python (repeatable)")
    args = ap.parse_args()
    installs = {"this tree": sys.executable}
    for k, python in enumerate(args.baseline):
        installs["baseline" if len(args.baseline) == 1 else f"baseline {k + 1} ({python})"] = python
    best = {name: float("inf") for name in installs}
    best_cpu = dict(best)
    with tempfile.TemporaryDirectory() as tmp:
        for name, python in installs.items():
            timed_run(python, args.formats, Path(tmp) / f"warm-{_slug(name)}")  # fill the compile cache
        for k in range(args.rounds):
            for name, python in installs.items():
                folder = Path(tmp) / f"{_slug(name)}-{k}"
                wall, t = timed_run(python, args.formats, folder)
                best[name] = min(best[name], wall)
                best_cpu[name] = min(best_cpu[name], t["cpu"])
                print(f"round {k + 1} {name}: {wall:.1f} s wall ({breakdown(t, wall)}; load {os.getloadavg()[0]:.2f})",
                      flush=True)
    print(f"\nbest of {args.rounds}: " + ", ".join(f"{n} {b:.1f} s" for n, b in best.items()))
    print(f"best CPU of {args.rounds}: " + ", ".join(f"{n} {b:.1f} s" for n, b in best_cpu.items()))
    print(f"this tree / budget ({BUDGET_S:g} s): {best['this tree'] / BUDGET_S:.2f}")
    for name in installs:
        if name != "this tree":
            print(f"this tree / {name}: {best['this tree'] / best[name]:.2f} wall, "
                  f"{best_cpu['this tree'] / best_cpu[name]:.2f} CPU")


if __name__ == "__main__":
    main()
