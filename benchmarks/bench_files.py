"""Cost of writing a folder of small files atomically: one by one against one write batch.

Usage:
    python benchmarks/bench_files.py [--files N] [--rounds R]

``core/files.py``'s :func:`atomic_write_text` fsyncs each file and its folder; inside
:func:`write_batch` the files are fsynced together in threads and each folder once
(``reproduce`` writes each experiment's folder in one batch). Each round writes N small
files both ways into fresh folders of one temporary directory, interleaved; printed: the
best round of each and their ratio (this machine is noisy: only the ratio in one run means
anything).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from hybridauv.core.files import atomic_write_text, write_batch


def write_folder(folder: Path, n: int) -> None:
    for k in range(n):
        atomic_write_text(folder / f"{k}.csv", f"t,z\n{k},0.5\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    best = {"one by one": float("inf"), "write_batch": float("inf")}
    with tempfile.TemporaryDirectory(dir=".") as tmp:
        for r in range(args.rounds):
            t0 = time.perf_counter()
            write_folder(Path(tmp) / f"single{r}", args.files)
            best["one by one"] = min(best["one by one"], time.perf_counter() - t0)
            t0 = time.perf_counter()
            with write_batch():
                write_folder(Path(tmp) / f"batch{r}", args.files)
            best["write_batch"] = min(best["write_batch"], time.perf_counter() - t0)
    print(f"{args.files} files, best of {args.rounds}: "
          + ", ".join(f"{name} {1e3 * s:.1f} ms" for name, s in best.items()))
    print(f"write_batch / one by one: {best['write_batch'] / best['one by one']:.2f}")


if __name__ == "__main__":
    main()
