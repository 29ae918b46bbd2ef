"""Timing of the onboard node in the loop: latency percentiles and jitter, 1x and 20x.

Runs ``hybridauv sil fig7_depth_sine --controller msc`` twice, as a user would (both
nodes as processes over Zenoh on loopback): at real time (the vehicle's 2 Hz, the
baseline) and at 20x real time (a 25 ms period of wall time), and prints, from each
run's ``timing.json``: measurement -> command latency p50/p99/max (ms, wall, seen by the
recorder), the node's period jitter and deadline misses, the depth difference from the
in-process run, and the 20x figures as ratios of the 1x ones.

Run: ``.venv/bin/python benchmarks/bench_onboard.py [--duration-1x 30] [--duration-20x 120]``
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".numba_cache"))


def sil(rate: float, duration: float, out: Path) -> dict:
    subprocess.run([sys.executable, "-m", "hybridauv.cli.main", "sil", "fig7_depth_sine", "--controller", "msc",
                    "--duration", str(duration), "--rate", str(rate), "--out", str(out)], check=True,
                   timeout=120 + 3 * duration / rate)
    timing = json.loads((out / "timing.json").read_text())
    rows = {r["dof"]: float(r["max_abs_diff"]) for r in csv.DictReader(open(out / "sil_vs_inprocess.csv"))}
    timing["depth_diff_m"] = rows["z"]
    return timing


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration-1x", type=float, default=30.0, help="s simulated at 1x (= s of wall time)")
    ap.add_argument("--duration-20x", type=float, default=120.0, help="s simulated at 20x")
    args = ap.parse_args()
    keys = ("latency_p50_ms", "latency_p99_ms", "latency_max_ms", "period_jitter_ms", "command_interval_jitter_ms",
            "deadline_misses", "depth_diff_m")
    with tempfile.TemporaryDirectory(prefix="bench-onboard-") as tmp:
        base = sil(1.0, args.duration_1x, Path(tmp) / "x1")
        fast = sil(20.0, args.duration_20x, Path(tmp) / "x20")
    print(f"{'':28s} {'1x (2 Hz)':>12s} {'20x':>12s} {'20x / 1x':>10s}")
    for k in keys:
        a, b = base[k], fast[k]
        ratio = f"{b / a:10.2f}" if isinstance(a, float) and a > 0 else f"{'-':>10s}"
        print(f"{k:28s} {a:12.4g} {b:12.4g} {ratio}")
    print(f"periods: 1x {base['periods']}, 20x {fast['periods']}")


if __name__ == "__main__":
    main()
