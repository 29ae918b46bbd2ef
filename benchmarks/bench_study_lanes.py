"""Cost of one setting of the sensitivity / robustness study's figure experiments, this tree
against another installation (the runs as lanes of the batched kernel against run by run).

Usage:
    python benchmarks/bench_study_lanes.py --baseline OTHER_PYTHON [--rounds N]

One setting (``studies.sensitivity.claim_verdicts`` with the shipped controllers, the ten
figure experiments of 600 s, 42 runs, no speed sweep and no design: the part the lanes
change) is judged in a fresh process per installation and round, interleaved, after one
untimed call that loads the kernels. Printed per round: the call's CPU time and wall time,
and the time in the simulation (``run_variant`` / ``run_variants``) and in the metrics
(``run_metrics``) from a profile of a second call; the best rounds' CPU ratio at the end.
The verdicts of both installations are compared (they must be the same).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

CHILD = """
import cProfile, json, pstats, resource, time
from hybridauv.scenarios.schema import builtin_scenarios, load_scenario
from hybridauv.simulation.warmup import warmup
from hybridauv.studies.sensitivity import claim_verdicts
scenarios = [load_scenario(n) for n in builtin_scenarios() if n.startswith("fig")]
warmup()
claim_verdicts(scenarios[:1], None)  # the trim and lane kernels loaded
def cpu():
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime
c0, t0 = cpu(), time.perf_counter()
verdicts = claim_verdicts(scenarios, None)
c1, t1 = cpu(), time.perf_counter()
prof = cProfile.Profile()
prof.enable()
claim_verdicts(scenarios, None)
prof.disable()
parts = {"simulation": 0.0, "metrics": 0.0}
for (path, line, name), row in pstats.Stats(prof).stats.items():
    if path.endswith("runner.py") and name in ("run_variant", "run_variants"):
        parts["simulation"] += row[3]
    if path.endswith("report.py") and name == "run_metrics":
        parts["metrics"] += row[3]
print(json.dumps({"cpu": c1 - c0, "wall": t1 - t0, **parts,
                  "verdicts": sorted(f"{k[0]}|{k[1]}|{v}" for k, v in verdicts.items())}))
"""


def timed(python: str) -> dict:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run([python, "-c", CHILD], env=env, capture_output=True, text=True, cwd=tempfile.gettempdir())
    if proc.returncode != 0:
        sys.exit(f"{python} failed ({proc.returncode}): {proc.stderr.strip().splitlines()[-1:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--baseline", required=True, metavar="OTHER_PYTHON")
    args = ap.parse_args()
    installs = {"this tree": sys.executable, "baseline": args.baseline}
    best = {name: float("inf") for name in installs}
    verdicts = {}
    for k in range(args.rounds):
        for name, python in installs.items():
            out = timed(python)
            best[name] = min(best[name], out["cpu"])
            verdicts[name] = out["verdicts"]
            print(f"round {k + 1} {name}: {out['cpu']:.1f} s CPU, {out['wall']:.1f} s wall (profiled: simulation "
                  f"{out['simulation']:.1f} s, metrics {out['metrics']:.1f} s; load {os.getloadavg()[0]:.2f})",
                  flush=True)
    print(f"\nbest CPU of {args.rounds}: " + ", ".join(f"{n} {b:.1f} s" for n, b in best.items()))
    print(f"this tree / baseline: {best['this tree'] / best['baseline']:.2f}")
    print("verdicts: " + ("the same" if verdicts["this tree"] == verdicts["baseline"] else "DIFFERENT"))


if __name__ == "__main__":
    main()
