"""Throughput of Monte Carlo studies on oid1 (plant 50 Hz, control 2 Hz), in plant steps per second.

Measures, on the fig7_depth_sine scenario (600 s = 30,000 plant steps per run) under the MSC
with a perturbed plant (mass, buoyancy, damping, current):

1. the plain loop: ``run_closed_loop`` called in a loop in this process on the same
   perturbed runs (draws made beforehand; the baseline);
1b. the batched kernel (:mod:`hybridauv.simulation.batched`) on the same runs: the runs
   prepared as lanes (the plant built as the plain loop builds it) and advanced
   ``LANES_PER_CALL`` at a time, each lane's log handed over and dropped (target: >= 4x the
   plain loop's plant steps/s);
2. the study machinery in this process (``SerialExecutor``): perturbation draws, vehicle
   re-validation, plant build, the run, metrics, trajectory sampling, Parquet parts;
3. the same study on an embedded Dask ``LocalCluster`` of 1 and of 2 worker processes
   (cluster start-up and warm-up timed separately, not in the throughput);

and where the time of one run goes. Targets: >= 500,000 plant steps/s per core, and
2 workers >= 1.7 x 1 worker. The machine's own scaling is measured too (the plain loop on the
2 workers at once against 1, through ``client.run``, no study machinery): on a shared
2-vCPU machine it varies from minute to minute and bounds what 2 workers can reach. The
measurements are interleaved in rounds and each figure is the best round.

Run: ``.venv/bin/python benchmarks/bench_studies.py [--runs N]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".numba_cache"))
os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np

SCENARIO = "fig7_depth_sine"
VARY = ["mass=normal(0, 0.5%)", "buoyancy=normal(0, 50)", "damping.scale=uniform(-10%, 10%)",
        "current.speed=uniform(0, 0.2)", "current.direction=uniform(-180deg, 180deg)"]


def run_conditions(study, runs: int):
    """The draws of runs 0..runs-1 (what the study would simulate), made outside any timing."""
    from hybridauv.studies.montecarlo import run_seeds

    out = []
    for seed in run_seeds(study.seed, runs):
        rng = np.random.default_rng(int(seed))
        cond = study.perturbations.apply(study.vehicle, study.scenario, study.perturbations.draw(rng))
        noise = rng.standard_normal((study.controllers[0].n_control, 12)) * cond.noise_std
        out.append((cond, noise))
    return out


def plain_loop(study, conditions) -> tuple[float, int]:
    """The same runs as the study, by calling run_closed_loop in a loop: (seconds, plant steps)."""
    from hybridauv.stack.stack import ControlStack
    from hybridauv.core.errors import SimulationDiverged
    from hybridauv.simulation.closed_loop import run_closed_loop

    entry = study.controllers[0]
    stack = ControlStack(study.vehicle, entry.config)
    duration = entry.n_control * stack.period
    steps = 0
    t0 = time.perf_counter()
    for cond, noise in conditions:
        try:
            log = run_closed_loop(cond.vehicle, entry.config, entry.references, duration, h=study.plant_step,
                                  noise=noise, current_ned=cond.current_ned, eta0=cond.eta0, nu0=cond.nu0,
                                  nominal_vehicle=study.vehicle, stack=stack)
        except SimulationDiverged as err:
            log = err.log
        steps += int(round(log.t[-1] / study.plant_step))
    return time.perf_counter() - t0, steps


def batched_loop(study, conditions) -> tuple[float, int]:
    """The same runs as lanes of the batched kernel: (seconds, plant steps)."""
    from hybridauv.stack.stack import ControlStack
    from hybridauv.simulation.batched import run_lanes
    from hybridauv.simulation.closed_loop import prepare_run

    entry = study.controllers[0]
    stack = ControlStack(study.vehicle, entry.config)
    duration = entry.n_control * stack.period
    steps = [0]

    def lanes():
        for cond, noise in conditions:
            yield prepare_run(cond.vehicle, entry.config, entry.references, duration, h=study.plant_step,
                              noise=noise, current_ned=cond.current_ned, eta0=cond.eta0, nu0=cond.nu0,
                              nominal_vehicle=study.vehicle, stack=stack)

    def done(i, log, diverged):
        steps[0] += int(round(log.t[-1] / study.plant_step))

    t0 = time.perf_counter()
    run_lanes(lanes(), done)
    return time.perf_counter() - t0, steps[0]


def plain_loop_on_worker(runs: int) -> float:
    """The plain loop inside a worker process (for ``client.run``): plant steps/s."""
    from hybridauv.studies.montecarlo import make_study

    study = make_study(SCENARIO, 0, VARY, ["msc"])
    conditions = run_conditions(study, runs)
    plain_loop(study, conditions[:1])
    t, steps = plain_loop(study, conditions)
    return steps / t


def breakdown(study, runs: int = 20) -> dict[str, float]:
    """Mean ms per run of each piece of ``simulate_run``."""
    from hybridauv.stack.stack import ControlStack
    from hybridauv.simulation.closed_loop import run_closed_loop
    from hybridauv.simulation.plant import build_plant
    from hybridauv.core.errors import SimulationDiverged
    from hybridauv.studies.montecarlo import actuator_usage, run_metrics_row, run_seeds, sample_trajectory

    entry = study.controllers[0]
    stack = ControlStack(study.vehicle, entry.config)
    acc = {"draw + perturbed vehicle": 0.0, "build_plant": 0.0, "run_closed_loop": 0.0, "metrics": 0.0,
           "effort + saturation": 0.0, "trajectories": 0.0}
    for seed in run_seeds(1, runs):
        t = time.perf_counter()
        rng = np.random.default_rng(int(seed))
        cond = study.perturbations.apply(study.vehicle, study.scenario, study.perturbations.draw(rng))
        noise = rng.standard_normal((entry.n_control, 12)) * cond.noise_std
        t1 = time.perf_counter()
        plant = build_plant(cond.vehicle)
        t2 = time.perf_counter()
        try:
            log = run_closed_loop(cond.vehicle, entry.config, entry.references, entry.n_control * stack.period,
                                  h=study.plant_step, noise=noise, current_ned=cond.current_ned, eta0=cond.eta0,
                                  nu0=cond.nu0, nominal_vehicle=study.vehicle, plant=plant, stack=stack)
        except SimulationDiverged as err:
            log = err.log
        t3 = time.perf_counter()
        run_metrics_row(study, entry, log)
        t4 = time.perf_counter()
        actuator_usage(log, study.command_limits)
        t5 = time.perf_counter()
        for s in study.trajectory_signals:
            sample_trajectory(log, s, study.trajectory_times)
        t6 = time.perf_counter()
        for k, dt in zip(acc, (t1 - t, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5)):
            acc[k] += dt
    return {k: 1e3 * v / runs for k, v in acc.items()}


def kernel_only(study, repeats: int = 5) -> float:
    """Seconds per run of the closed-loop kernel alone (no wrapper, no log assembly)."""
    from hybridauv.stack.stack import ControlStack
    from hybridauv.simulation.closed_loop import _closed_loop_kernel as closed_loop_kernel
    from hybridauv.simulation.faults import no_faults
    from hybridauv.simulation.plant import build_plant

    entry = study.controllers[0]
    plant = build_plant(study.vehicle)
    stack = ControlStack(study.vehicle, entry.config)
    spc = int(round(stack.period / study.plant_step))
    n = entry.n_control
    x0 = np.zeros(12 + plant.n_act)
    x0[:6], x0[6:12] = study.scenario.initial.eta, study.scenario.initial.nu
    bufs = (np.zeros((n + 1, x0.size)), np.zeros((n, plant.n_act)), np.zeros((n, stack.info_size)),
            np.zeros((n, stack.state_size)))
    best = float("inf")
    for _ in range(repeats):
        st = stack.reset()
        t0 = time.perf_counter()
        closed_loop_kernel(plant, stack.arrays, x0, st, entry.references, np.zeros((n, 12)), np.zeros((n, 3)),
                           study.plant_step, spc, spc, *bufs, no_faults(n, plant.n_act), np.zeros((n, 12)))
        best = min(best, time.perf_counter() - t0)
    return best


def dask_study(study, runs: int, client, out: str):
    """The study on ``client``: (StudyRun, the tasks' compute seconds summed over the workers,
    each task's compute seconds, the parent's CPU seconds during the study)."""
    import resource

    from distributed import get_task_stream

    from hybridauv.studies.execution import DaskExecutor
    from hybridauv.studies.montecarlo import run_study

    cpu0 = resource.getrusage(resource.RUSAGE_SELF)
    with get_task_stream(client) as stream:
        res = run_study(study, runs, DaskExecutor(client), out, progress=False)
    cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    tasks = [sum(s["stop"] - s["start"] for s in t["startstops"] if s["action"] == "compute")
             for t in stream.data if str(t.get("key", "")).startswith("run_batch")]
    parent = (cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)
    return res, sum(tasks), tasks or [0.0], parent


def start_cluster(workers: int):
    """(cluster, client, start-up s, warm-up s) of an embedded LocalCluster."""
    from distributed import Client

    from hybridauv.studies.execution import WarmupPlugin, local_cluster

    t0 = time.perf_counter()
    cluster = local_cluster(workers)
    client = Client(cluster)
    t1 = time.perf_counter()
    client.register_plugin(WarmupPlugin())
    return cluster, client, t1 - t0, time.perf_counter() - t1


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=120, help="runs per measurement (600 s each)")
    parser.add_argument("--repeats", type=int, default=3, help="rounds; each figure is the best round")
    args = parser.parse_args()

    from hybridauv.simulation.warmup import warmup
    from hybridauv.studies.execution import SerialExecutor
    from hybridauv.studies.montecarlo import cpu_count, default_batch_size, make_study, run_study

    warmup()
    study = make_study(SCENARIO, 0, VARY, ["msc"])
    steps_run = study.plant_steps_per_run()
    print(f"oid1 / {SCENARIO} / msc: {study.duration:.0f} s per run = {steps_run} plant steps (h = "
          f"{study.plant_step} s, control {study.controllers[0].config.controller.control_period} s); "
          f"{args.runs} runs per measurement, best of {args.repeats} interleaved rounds; {cpu_count()} cores; "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"  perturbations: {', '.join(VARY)}")
    t_kernel = kernel_only(study)
    conditions = run_conditions(study, args.runs)
    plain_loop(study, conditions[:2])
    batched_loop(study, conditions[:2])
    clusters = {w: start_cluster(w) for w in (1, 2)}
    best, where = {}, {}

    def keep(key, rate):
        best[key] = max(best.get(key, 0.0), rate)

    try:
        with tempfile.TemporaryDirectory() as tmp:
            for k in range(args.repeats):  # interleaved: other load on the machine hits every figure alike
                t, steps = plain_loop(study, conditions)
                keep("plain", steps / t)
                t, steps = batched_loop(study, conditions)
                keep("batched", steps / t)
                res = run_study(study, args.runs, SerialExecutor(), os.path.join(tmp, f"s{k}"), progress=False)
                keep("serial", res.plant_steps / res.wall_time)
                for w, (_, client, _, _) in clusters.items():
                    res, busy, tasks, parent_cpu = dask_study(study, args.runs, client, os.path.join(tmp, f"d{w}{k}"))
                    rate = res.plant_steps / res.wall_time
                    if rate > best.get(f"dask{w}", 0.0):
                        where[w] = (res.wall_time, busy, tasks, parent_cpu)
                    keep(f"dask{w}", rate)
                    rates = client.run(plain_loop_on_worker, max(4, args.runs // w))
                    keep(f"raw{w}", sum(rates.values()))
    finally:
        for cluster, client, _, _ in clusters.values():
            client.close()
            cluster.close()
    parts = breakdown(study)
    total = sum(parts.values())
    print(f"  closed-loop kernel alone (nominal run) : {steps_run / t_kernel:10,.0f} plant steps/s "
          f"({1e6 * t_kernel / steps_run:.3f} us/step)")
    print(f"  plain loop of run_closed_loop          : {best['plain']:10,.0f} plant steps/s "
          f"({1e6 / best['plain']:.3f} us/step; the study's perturbed runs, drawn beforehand)")
    ratio = best["batched"] / best["plain"]
    print(f"  batched kernel, the same runs as lanes : {best['batched']:10,.0f} plant steps/s "
          f"(x{ratio:.2f} of the plain loop; target >= 4: {'met' if ratio >= 4 else 'NOT met'})")
    us_kernel, us_plain = 1e6 * t_kernel / steps_run, 1e6 / best["plain"]
    print(f"  profile: the closed-loop kernel alone takes {us_kernel:.3f} us of the plain loop's {us_plain:.3f} us "
          f"per plant step; a lane runs that same per-lane step (plant RK4 about 86 %, stack about 8 %: "
          f"benchmarks/bench_closed_loop.py), so lanes can only remove the Python around it: at most "
          f"x{us_plain / us_kernel:.2f} here")
    print(f"  study machinery in this process        : {best['serial']:10,.0f} plant steps/s "
          f"(overhead {100 * (best['plain'] / best['serial'] - 1):+.1f} % of the plain loop's time)")
    print("  one run, ms: " + ", ".join(f"{k} {v:.2f}" for k, v in parts.items()) + f" (total {total:.1f})")
    for w in (1, 2):
        _, _, t_start, t_warm = clusters[w]
        print(f"  Dask LocalCluster, {w} worker(s)        : {best[f'dask{w}']:10,.0f} plant steps/s aggregate = "
              f"{best[f'dask{w}'] / w:,.0f} per core ({default_batch_size(study, args.runs, w)} runs/task; start-up "
              f"{t_start:.1f} s + warm-up {t_warm:.1f} s not counted); plain loops on its workers: "
              f"{best[f'raw{w}']:,.0f}")
        wall, busy, tasks, parent_cpu = where[w]
        print(f"    where its wall time goes (best round): {wall:.2f} s wall; the tasks' "
              f"compute {busy:.2f} s in all on the workers ({len(tasks)} tasks, {min(tasks):.2f}-{max(tasks):.2f} s "
              f"each), the workers busy {100 * busy / (w * wall):.0f} % of the wall time; outside the tasks (store, "
              f"scatter, results, table) ~{wall - busy / w:.2f} s; the parent's CPU {parent_cpu:.2f} s")
    r1, r2 = best["dask1"], best["dask2"]
    per_core = min(r1, r2 / 2)
    print(f"  machine: plain loops on 2 workers at once / on 1: x{best['raw2'] / best['raw1']:.2f} "
          f"(the most 2 workers can give on this machine now)")
    print(f"  2 workers / 1 worker: x{r2 / r1:.2f} (target >= 1.7: {'met' if r2 / r1 >= 1.7 else 'NOT met'}); "
          f"per core, worst of 1 and 2 workers: {per_core:,.0f} plant steps/s (target >= 500,000: "
          f"{'met' if per_core >= 5e5 else 'NOT met'}); load average now {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
