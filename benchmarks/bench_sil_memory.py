"""Peak memory of `hybridauv sil` against the simulated duration: the recorder streams.

Usage: python benchmarks/bench_sil_memory.py [--rate R] [--python OTHER_PYTHON] [DURATION ...]
       (default: --rate 50, durations 60 600)

Each duration runs ``hybridauv sil fig7_depth_sine --controller msc --duration D --rate R``
in its own child process, through a small wrapper that runs the command in its own
interpreter and reads that interpreter's ``ru_maxrss``: sil's own peak (the recorder and
the comparison), not its two node processes'. Prints the peak, its ratio to the first
duration's, what the 1 GiB rule counts for the run (``sil_memory_bytes``), the size of
``sil.mcap`` and the wall time. ``--python`` runs another installation's interpreter (for
a before/after: it imports its own ``hybridauv``).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

WRAPPER = """
import resource, sys
from hybridauv.cli.main import main
try:
    main(sys.argv[1:], standalone_mode=False)
    code = 0
except SystemExit as exit_:
    code = exit_.code
sys.__stdout__.write(f"@@ {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss} {code}\\n")
"""


def peak_rss(python: str, duration: float, rate: float, out: Path) -> tuple[float, str, float]:
    t0 = time.perf_counter()
    res = subprocess.run([python, "-c", WRAPPER, "sil", "fig7_depth_sine", "--controller", "msc", "--duration",
                          f"{duration:g}", "--rate", f"{rate:g}", "--out", str(out)],
                         capture_output=True, text=True, cwd=out.parent)
    wall = time.perf_counter() - t0
    line = next((ln for ln in res.stdout.splitlines() if ln.startswith("@@ ")), None)
    if line is None:
        return float("nan"), (res.stderr.strip().splitlines() or ["no output"])[-1], wall
    _, kb, code = line.split()
    error = "" if code in ("0", "None") else (res.stderr.strip().splitlines() or [f"exit {code}"])[-1]
    return int(kb) / 1024.0, error, wall


def counted_mb(duration: float) -> float:
    """What the 1 GiB rule counts for the run (this tree's estimate), MB."""
    from hybridauv.scenarios.schema import load_scenario

    try:
        from hybridauv.sil.session import sil_memory_bytes, sil_plan
    except ImportError:  # an installation before the streaming recorder
        return float("nan")

    sc = load_scenario("fig7_depth_sine").with_duration(duration).with_controllers(["msc"])
    vehicle, variant, cfg, duration = sil_plan(sc, 1.0)
    return sil_memory_bytes(sc, vehicle, variant, cfg, duration) / 2**20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("durations", nargs="*", type=float, default=[60.0, 600.0])
    parser.add_argument("--rate", type=float, default=50.0)
    parser.add_argument("--python", default=sys.executable)
    args = parser.parse_args()
    print(f"peak RSS of the sil process (`hybridauv sil fig7_depth_sine --controller msc --rate {args.rate:g}`), "
          f"{args.python}")
    base = None
    with tempfile.TemporaryDirectory() as tmp:
        for d in args.durations:
            out = Path(tmp) / f"sil{d:g}"
            mb, error, wall = peak_rss(args.python, d, args.rate, out)
            base = base or mb
            mcap = out / "sil.mcap"
            size = mcap.stat().st_size / 2**20 if mcap.exists() else float("nan")
            print(f"  {d:>8g} s: peak {mb:7.1f} MB  x{mb / base:5.2f} of the {args.durations[0]:g} s run;  "
                  f"counted {counted_mb(d):7.1f} MB;  sil.mcap {size:7.1f} MB;  wall {wall:6.1f} s"
                  f"{';  ' + error[:120] if error else ''}")


if __name__ == "__main__":
    main()
