"""The reproduction's jobs: each built-in experiment simulated and written by one process.

``reproduce`` is mostly CPU work that does not share state between experiments: simulate a
scenario's variants (and the variants each other reading of the paper changes,
:mod:`hybridauv.studies.readings`), then draw and write its folder. Each
experiment is therefore one job, and the jobs run on a pool of forked processes (the
compiled kernels are loaded once in the parent, before the fork). Jobs with claims are
handed out first, then those without (the fault experiments), each longest first, so the
last one to finish is a short one (a longest-processing-time schedule) and what needs every
claim (the robustness figure) is drawn in the parent while the workers run the jobs without
claims; the outputs come back in the order the experiments were listed. Experiments
that can share runs (the same vehicle, references, start, noise, current and faults, and a
variant flown alike: fig7's three variants are fig1's switched ones) are one job on one
worker with one :class:`~hybridauv.scenarios.runner.RunMemo`, so such a run is simulated once.

Ctrl-C: the parent stops the workers at once (:mod:`hybridauv.studies.forked`: they ignore
SIGINT and end on SIGTERM, removing the temporary file of a write in progress), so nothing
is half-written and no worker prints a traceback.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from ..analysis.outputs import ExperimentOutput, Timings, write_experiment
from ..scenarios.schema import builtin_scenarios
from .forked import ForkedWorkers

__all__ = ["reproduced_scenarios", "SECONDS_PER_PLANT_STEP", "SECONDS_PER_FIGURE_PANEL", "JobInterrupted",
           "ExperimentJob", "SweepJob", "JobGroup", "shared_run_groups", "run_jobs"]

def reproduced_scenarios() -> list[str]:
    """The built-in scenarios ``reproduce`` runs, in order: the paper's figures (``fig*``),
    then the fault-tolerance experiments (``fault_*``, not in the paper) and the saturated
    planes of nps_auv2."""
    names = builtin_scenarios()
    return ([n for n in names if n.startswith("fig")]
            + [n for n in names if n.startswith("fault_") or n == "nps_auv2_saturated_planes"])


#: Rough costs used only to order the jobs (longest first): seconds per simulated plant step
#: (the closed loop with logging, measured on this project's machines) and per variant's figure
#: panel. A wrong constant makes the schedule less even, never the results different.
SECONDS_PER_PLANT_STEP = 2.5e-6
SECONDS_PER_FIGURE_PANEL = 0.25


class JobInterrupted(Exception):
    """A job's run was stopped by SIGINT (an ``Exception``, so the pool hands it back)."""


@dataclass(frozen=True)
class ExperimentJob:
    """Simulate every variant of ``scenario`` (and under each of its ``readings``,
    hybridauv.studies.readings.reading_judges) and write ``folder``."""

    scenario: object
    folder: Path
    readings: tuple = ()
    #: runner.prepare(scenario) as the parent checked it (None: checked in the job)
    prepared: tuple | None = None

    @property
    def has_claims(self) -> bool:
        """Its output may carry claims (the robustness figure waits for it)."""
        return bool(self.scenario.claims)

    def estimated_seconds(self) -> float:
        info = self.scenario.scenario
        steps = len(self.scenario.variants) * info.duration / info.plant_step
        readings = 1 + (len(self.readings) if self.scenario.claims else 0)
        return (steps * readings * SECONDS_PER_PLANT_STEP
                + len(self.scenario.variants) * SECONDS_PER_FIGURE_PANEL)

    def run(self, formats, relative_to, memo=None) -> tuple[ExperimentOutput, Timings, list[tuple[str, str]]]:
        """``memo``: the worker's :class:`~hybridauv.scenarios.runner.RunMemo` (runs of the
        experiments before this one in its :class:`JobGroup`), None: a fresh one."""
        from ..scenarios.runner import RunMemo, run_scenario

        memo = RunMemo() if memo is None else memo
        timings = Timings()
        t0 = time.perf_counter()
        results = run_scenario(self.scenario, memo=memo, prepared=self.prepared)
        timings.simulation += time.perf_counter() - t0
        stopped = [r.interrupted for r in results if r.interrupted]
        if stopped:
            raise JobInterrupted(f"{stopped[0]}; nothing written")
        readings = tuple((name, axis, judge.using(memo)) for name, axis, judge in self.readings)
        output = write_experiment(self.scenario, results, self.folder, timings, formats, relative_to, readings)
        diverged = [(r.label, r.diverged) for r in results if r.diverged]
        return output, timings, diverged


@dataclass(frozen=True)
class SweepJob:
    """Run and write the speed sweep (:mod:`hybridauv.studies.sweep`) into ``out``."""

    out: Path
    has_claims = True  # the sweep's claims

    def estimated_seconds(self) -> float:
        from ..simulation.closed_loop import DEFAULT_PLANT_STEP
        from ..control.laws import law_kinds
        from .sweep import DURATION, SPEEDS

        # + the S-plane under the matched-gain reading, + every law under the force units
        runs = len(SPEEDS) * (2 * len(law_kinds()) + 1)
        steps = runs * sum(DURATION.values()) / DEFAULT_PLANT_STEP
        return steps * SECONDS_PER_PLANT_STEP + SECONDS_PER_FIGURE_PANEL

    def run(self, formats, relative_to, memo=None) -> tuple[ExperimentOutput, Timings, list[tuple[str, str]]]:
        """``memo``: unused (the sweep's runs are its own: steps from trim at each speed)."""
        from .sweep import force_records, matched_records, run_sweep, write_sweep

        timings = Timings()
        t0 = time.perf_counter()
        health: list = []
        records = run_sweep(health=health)
        timings.simulation += time.perf_counter() - t0
        t0 = time.perf_counter()
        matched = matched_records(records)
        forced = force_records()
        timings.second_reading += time.perf_counter() - t0
        t0 = time.perf_counter()
        output = write_sweep(self.out, records, formats, relative_to, health, matched, forced)
        timings.figures += time.perf_counter() - t0
        return output, timings, []


#: What the runs of a scenario depend on besides its variants (runner.run_key has the exact
#: key): the scenario table without what only names, describes, draws or judges it.
_NOT_IN_RUNS = {"name", "description", "figure", "notes", "panels", "metrics_start", "oscillation_cutoff_hz"}


def _runs_signature(scenario) -> str:
    data = scenario.model_dump(mode="json", exclude={"variants", "claims"})
    data["scenario"] = {k: v for k, v in data["scenario"].items() if k not in _NOT_IN_RUNS}
    return json.dumps(data, sort_keys=True)


def _flown(variant) -> tuple:
    return variant.controller, variant.switching_mode, variant.switching_speed, variant.start, variant.fault_tolerant


def shared_run_groups(jobs) -> list[list[int]]:
    """Indices of ``jobs`` in groups that may share runs: experiments with the same
    :func:`_runs_signature` and at least one variant flown alike (controller, switching,
    start, fault tolerance) are one group, in listed order; every other job is its own.
    A scheduling choice only: which runs are really the same is decided run by run by
    :func:`~hybridauv.scenarios.runner.run_key`."""
    groups: list[tuple[str | None, set, list[int]]] = []
    for i, job in enumerate(jobs):
        scenario = getattr(job, "scenario", None)
        signature = _runs_signature(scenario) if scenario is not None else None
        flown = {_flown(v) for v in scenario.variants} if scenario is not None else set()
        for sig, seen, members in groups:
            if signature is not None and sig == signature and seen & flown:
                members.append(i)
                seen |= flown
                break
        else:
            groups.append((signature, flown, [i]))
    return [members for _, _, members in groups]


@dataclass(frozen=True)
class JobGroup:
    """Jobs run one after another on one worker with one
    :class:`~hybridauv.scenarios.runner.RunMemo` (:func:`shared_run_groups`)."""

    jobs: tuple

    @property
    def has_claims(self) -> bool:
        return any(job.has_claims for job in self.jobs)

    def estimated_seconds(self) -> float:
        return sum(job.estimated_seconds() for job in self.jobs)  # shared runs counted twice: an order only

    def run(self, formats, relative_to) -> list[tuple[ExperimentOutput, Timings, list[tuple[str, str]]]]:
        from ..scenarios.runner import RunMemo

        memo = RunMemo()
        return [job.run(formats, relative_to, memo) for job in self.jobs]


def _run_job(args):
    job, formats, relative_to = args
    try:
        return job.run(formats, relative_to)
    except KeyboardInterrupt as err:  # a run's own SIGINT flag: hand it back, never a traceback
        raise JobInterrupted(str(err)) from None


class JobsDone(NamedTuple):
    """What :func:`run_jobs` gives back."""

    outputs: list  # ExperimentOutput per job, in the order of the jobs
    diverged: list  # (experiment, variant, message) per run that diverged
    claims: Any  # what ``claims_done`` returned (None if it was not given or no job has claims)


def run_jobs(jobs, timings: Timings, formats=("png", "svg"), relative_to: Path | None = None,
             workers: int = 2, progress=None, claims_done=None) -> JobsDone:
    """Run ``jobs`` (those with claims first, then the others, each longest first; those that
    may share runs as one group, :func:`shared_run_groups`) on ``workers`` forked processes.

    ``timings`` adds up the jobs' own timings (process time, summed over the workers).
    ``progress(name)`` is called in the parent as each job finishes. ``claims_done(outputs)``
    is called in the parent once, when every job with claims has finished, with their outputs
    in the order of ``jobs``: what needs every claim (the robustness figure) is made there
    while the workers run the jobs without claims (the next job is handed out before it is
    called); what it returns is :attr:`JobsDone.claims`.
    """
    members = shared_run_groups(jobs)
    groups = [JobGroup(tuple(jobs[i] for i in group)) for group in members]
    order = sorted(range(len(groups)), key=lambda g: (not groups[g].has_claims, -groups[g].estimated_seconds()))
    tasks = [(groups[g], formats, relative_to) for g in order]
    done: dict[int, tuple] = {}
    with_claims = {i for group in members for i in group if jobs[i].has_claims}
    reported, claims = False, None

    def finished(k, results):
        nonlocal reported, claims
        for i, result in zip(members[order[k]], results):
            done[i] = result
            if progress is not None:
                progress(result[0].scenario)
        if claims_done is not None and with_claims and with_claims <= set(done) and not reported:
            reported = True
            claims = claims_done([done[i][0] for i in sorted(with_claims)])

    if workers <= 1 or len(groups) <= 1:
        for k, task in enumerate(tasks):
            finished(k, _run_job(task))
    else:
        try:
            with ForkedWorkers(_run_job, workers) as pool:
                for k, result in pool.results(tasks):
                    finished(k, result)
        except JobInterrupted as err:
            raise KeyboardInterrupt(str(err)) from None
    outputs, diverged = [], []
    for i in range(len(jobs)):
        output, t, div = done[i]
        outputs.append(output)
        diverged += [(output.scenario, label, message) for label, message in div]
        timings.simulation += t.simulation
        timings.figures += t.figures
        timings.files += t.files
        timings.metrics += t.metrics
        timings.second_reading += t.second_reading
    return JobsDone(outputs, diverged, claims)
