"""Cost of the health checks (hybridauv.analysis.health) against the work of the runs they judge.

For every experiment ``reproduce`` runs (the figure and fault scenarios), in this process:
the simulation of its variants (``run_scenario``), their metrics (``run_metrics``, what every
experiment computes anyway) and their health checks (``experiment_health``), each the best of
``--rounds``. Prints the totals and the ratio health / (simulation + metrics): the share of
an experiment's computation the checks add (the figures and files, which they do not touch,
come on top of the denominator in a real ``reproduce``).

Run: ``.venv/bin/python benchmarks/bench_health.py [--rounds 3]``
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".numba_cache"))

from hybridauv.analysis.outputs import experiment_health
from hybridauv.analysis.report import run_metrics
from hybridauv.scenarios.runner import run_scenario
from hybridauv.scenarios.schema import builtin_scenarios, load_scenario


def best(fn, rounds: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(rounds):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    names = [n for n in builtin_scenarios() if n.startswith(("fig", "fault_")) or n == "nps_auv2_saturated_planes"]
    run_scenario(load_scenario(names[0]))  # compile or load the kernels before timing
    totals = {"simulation": 0.0, "metrics": 0.0, "health": 0.0}
    runs = 0
    for name in names:
        sc = load_scenario(name)
        t_sim, results = best(lambda: run_scenario(sc), args.rounds)
        t_met, _ = best(lambda: run_metrics(sc, results), args.rounds)
        t_hea, health = best(lambda: experiment_health(sc, results), args.rounds)
        totals["simulation"] += t_sim
        totals["metrics"] += t_met
        totals["health"] += t_hea
        runs += len(results)
        print(f"{name}: {len(results)} runs, simulation {t_sim:.3f} s, metrics {t_met:.3f} s, health "
              f"{1e3 * t_hea:.1f} ms ({sum(not h.healthy for h in health)} unhealthy)", flush=True)
    work = totals["simulation"] + totals["metrics"]
    print(f"\n{runs} runs: simulation {totals['simulation']:.2f} s, metrics {totals['metrics']:.2f} s, "
          f"health {1e3 * totals['health']:.0f} ms ({1e3 * totals['health'] / runs:.2f} ms per run)")
    print(f"health / (simulation + metrics): {totals['health'] / work:.4f}")


if __name__ == "__main__":
    main()
