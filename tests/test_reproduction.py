"""The reproduction's job runner: same numbers on one process or two, outputs in order;
CSV logs print the digits of %.9g."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridauv.analysis.outputs import ExperimentOutput, Timings
from hybridauv.scenarios.schema import load_scenario
from hybridauv.simulation.log import SimulationLog, nine_significant_digits
from hybridauv.simulation.warmup import warmup
from hybridauv.studies.readings import reading_judges
from hybridauv.studies.reproduction import ExperimentJob, run_jobs

# Short versions of experiments of different sizes (6 and 3 variants, one with a second
# reading): the longest-first schedule runs them out of the listed order.
NAMES = ("fig7_depth_sine", "fig2_switching", "fig5_heading_sine")


def _jobs(out):
    jobs = []
    for name in NAMES:
        sc = load_scenario(name).with_duration(30.0)
        jobs.append(ExperimentJob(sc, out / name, reading_judges() if name == "fig7_depth_sine" else ()))
    return jobs


def _numbers(outputs):
    return [(o.scenario, [(r.variant, r.dof, r.metric, r.value) for r in o.rows],
             [(c.claim.text, c.verdict) for c in o.claims]) for o in outputs]


def test_two_processes_give_the_numbers_of_one_in_the_listed_order(tmp_path):
    warmup()
    serial = run_jobs(_jobs(tmp_path / "one"), Timings(), ("png",), workers=1).outputs
    timings = Timings()
    parallel, diverged, _ = run_jobs(_jobs(tmp_path / "two"), timings, ("png",), workers=2)
    assert [o.scenario for o in parallel] == list(NAMES)
    assert diverged == []
    a, b = _numbers(serial), _numbers(parallel)
    for (name, rows_a, claims_a), (_, rows_b, claims_b) in zip(a, b):
        assert claims_a == claims_b, name
        assert len(rows_a) == len(rows_b) > 0
        for ra, rb in zip(rows_a, rows_b):
            assert ra[:3] == rb[:3]
            assert ra[3] == rb[3] or (math.isnan(ra[3]) and math.isnan(rb[3])), (name, ra, rb)
    assert parallel[0].readings and not parallel[1].readings
    # The workers' own timings come back to the parent.
    assert timings.simulation > 0 and timings.figures > 0 and timings.second_reading > 0
    for name in NAMES:
        assert (tmp_path / "two" / name / "figure.png").is_file()
        assert not list((tmp_path / "two" / name).glob(".*.tmp"))


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False))
def test_rounding_gives_the_value_of_nine_significant_digits(x):
    y = float(nine_significant_digits(np.array([x]))[0])
    if x == 0.0 or not 1e-14 <= abs(x) < 1e31:
        assert y == x  # passed unchanged (exact)
    else:
        assert y == float(f"{x:.9g}")
        digits = repr(y).split("e")[0].replace("-", "").replace(".", "").strip("0")
        assert len(digits) <= 9, repr(y)


def test_csv_log_reads_back_to_nine_digits(tmp_path):
    rng = np.random.default_rng(3)
    t = np.arange(50) * 0.5
    signals = {"x": rng.standard_normal(50) * 1e3, "v": rng.standard_normal(50) * 1e-17,
               "flag": np.r_[np.nan, np.inf, -np.inf, np.zeros(47)]}
    log = SimulationLog(t, signals, {"x": "m", "v": "m/s", "flag": "1"})
    path = log.write_csv(tmp_path / "log.csv")
    lines = path.read_text().splitlines()
    assert lines[0] == "t,x,v,flag" and len(lines) == 51
    back = np.genfromtxt(path, delimiter=",", names=True)
    np.testing.assert_array_equal(back["t"], t)
    np.testing.assert_array_equal(back["x"], [float(f"{v:.9g}") for v in signals["x"]])
    np.testing.assert_array_equal(back["v"], signals["v"])  # round-off noise of a zero: kept exact
    assert np.isnan(back["flag"][0]) and back["flag"][1] == np.inf and back["flag"][2] == -np.inf


def test_reproduce_command_writes_the_whole_report(tmp_path):
    """The main job end to end on short runs: exit 0, every experiment's folder, the sweep, the
    sensitivity and robustness sections with their provenance, and the timings."""
    import json
    import subprocess
    import sys

    out = tmp_path / "results"
    proc = subprocess.run([sys.executable, "-m", "hybridauv.cli.main", "reproduce", "--duration", "30",
                           "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = (out / "report.md").read_text()
    for name in ("fig2_switching", "fig7_depth_sine", "fault_bow_plane_stuck", "speed_sweep"):
        assert (out / name / ("sweep.png" if name == "speed_sweep" else "figure.png")).is_file(), name
    assert "## Sensitivity of the verdicts to the derived constants" in report
    assert "Measured by `hybridauv sensitivity`" in report
    # the robustness study: the shipped one with its fingerprint, or how to run it
    assert "## Robustness of the verdicts: sampled vehicles" in report
    assert "Measured by `hybridauv robustness`" in report or "No stored study found" in report
    assert "## Where the time went" in report and "Traceback" not in proc.stderr
    timings = json.loads((out / "timings.json").read_text())
    assert timings["simulation"] > 0 and timings["extra"]["experiments"] > 0
    assert not list(out.rglob("*.svg"))  # PNG unless asked for
    assert (out / "robustness.png").is_file() and "![robustness](robustness.png)" in report  # drawn early


@dataclass(frozen=True)
class _Job:
    """A job of ``seconds`` (its estimate), with or without claims, that writes nothing."""

    name: str
    claims: bool
    seconds: float

    @property
    def has_claims(self) -> bool:
        return self.claims

    def estimated_seconds(self) -> float:
        return self.seconds

    def run(self, formats, relative_to, memo=None):
        return ExperimentOutput(self.name, [], [], [], ""), Timings(), []


@pytest.mark.parametrize("workers", [1, 2])
def test_what_needs_every_claim_is_called_once_when_the_jobs_with_claims_are_done(workers):
    jobs = [_Job("a", False, 9.0), _Job("b", True, 1.0), _Job("c", True, 5.0), _Job("d", False, 2.0)]
    finished, called = [], []
    def claims_done(judged):
        called.append(([o.scenario for o in judged], list(finished)))
        return "drawn"

    outputs, _, claims = run_jobs(jobs, Timings(), (), workers=workers, progress=finished.append,
                                  claims_done=claims_done)
    assert [o.scenario for o in outputs] == ["a", "b", "c", "d"]
    assert len(called) == 1 and claims == "drawn"
    judged, seen = called[0]
    assert judged == ["b", "c"] and {"b", "c"} <= set(seen)
    if workers == 1:  # the jobs with claims first (longest first), then the others
        assert finished == ["c", "b", "a", "d"] and seen == ["c", "b"]


# ----------------------------------------------------------------------------- runs reused
def _same_log(a, b) -> bool:
    return (np.array_equal(a.log.t, b.log.t) and a.log.signals.keys() == b.log.signals.keys()
            and all(np.array_equal(a.log.signals[k], b.log.signals[k], equal_nan=True) for k in a.log.signals))


def _verdicts(scenario, results):
    from hybridauv.analysis.outputs import run_configs
    from hybridauv.analysis.report import evaluate_claims, run_metrics

    rows = run_metrics(scenario, results)
    return rows, [(c.claim.text, c.verdict, c.evidence) for c in
                  evaluate_claims(scenario, rows, {r.label: r.stopped for r in results if r.stopped}, run_configs(results))]


def test_a_reused_run_is_the_run_it_replaces_and_gives_its_verdicts():
    """fig7's variants are fig1's switched ones: with a memo they are not run again, and
    logs, metadata, metrics and every reading's verdicts equal those of running them."""
    from hybridauv.scenarios.runner import RunMemo, run_scenario
    from hybridauv.studies.readings import judge_reading, readings_of

    fig1 = load_scenario("fig1_switching_energy").with_duration(30.0)
    fig7 = load_scenario("fig7_depth_sine").with_duration(30.0)
    memo = RunMemo()
    fig1_results = run_scenario(fig1, memo=memo)
    fresh, reused = run_scenario(fig7), run_scenario(fig7, memo=memo)
    assert memo.reused == len(fig7.variants) == 3
    for a, b in zip(fresh, reused):
        assert (a.scenario, a.label, a.config) == (b.scenario, b.label, b.config) == ("fig7_depth_sine", a.label, a.config)
        assert _same_log(a, b)
        assert {k: v for k, v in a.log.meta.items() if not isinstance(v, np.ndarray)} == \
            {k: v for k, v in b.log.meta.items() if not isinstance(v, np.ndarray)}
    assert all(r.log.meta["scenario"] == "fig1_switching_energy" for r in fig1_results)  # its own copy
    rows, verdicts = _verdicts(fig7, fresh)
    assert (rows, verdicts) == _verdicts(fig7, reused)
    # Each reading: fig1's re-runs under it (memo) serve fig7's, with the same verdicts.
    for reading in readings_of():
        judge_reading(fig1, reading, fig1_results, _verdicts(fig1, fig1_results)[0], memo=memo)
        before = memo.reused
        plain = judge_reading(fig7, reading, fresh, rows)
        memoised = judge_reading(fig7, reading, reused, rows, memo=memo)
        assert (plain is None) == (memoised is None), reading
        if plain is not None:
            assert [(c.claim.text, c.verdict, c.evidence) for c in plain[1]] == \
                [(c.claim.text, c.verdict, c.evidence) for c in memoised[1]], reading
            assert plain[0] == memoised[0], reading
            if reading.axis != "splane_gain":  # fig1 has no matched-gain S-plane run to give
                assert memo.reused > before, reading


def test_a_reading_that_changes_a_run_is_not_reused(monkeypatch):
    """With the nominal runs in the memo, every reading's re-runs are new runs (their key
    differs), and their logs differ from the nominal ones."""
    import hybridauv.scenarios.runner as runner
    from hybridauv.studies.readings import APPLY, judge_reading, readings_of

    fig5 = load_scenario("fig5_heading_sine").with_duration(30.0)
    memo = runner.RunMemo()
    nominal = runner.run_scenario(fig5, memo=memo)
    rows = _verdicts(fig5, nominal)[0]
    by_label = {r.label: r for r in nominal}
    ran, plain_run_variants = [], runner.run_variants

    def recorded(batch, m=None):  # what the reading runs, recorded
        out = plain_run_variants(batch, m)
        ran.extend(out)
        return out

    monkeypatch.setattr(runner, "run_variants", recorded)
    for reading in readings_of():
        applied = APPLY[reading.axis](fig5, reading.value, {r.label: r.config for r in nominal})
        assert applied is not None, reading
        ran.clear()
        judge_reading(fig5, reading, nominal, rows, memo=memo)
        assert memo.reused == 0, reading  # no nominal run given for a changed one
        assert {r.label for r in ran} == set(applied[1]), reading
        for r in ran:
            assert not _same_log(r, by_label[r.label]), (reading, r.label)


def test_jobs_that_share_runs_are_grouped_exactly_where_their_runs_coincide():
    """shared_run_groups (the schedule) puts two reproduced experiments in one group exactly
    when some of their runs have the same run_key (the memo's exact test)."""
    from pathlib import Path

    from hybridauv.scenarios.runner import _run_arguments, prepare, run_key
    from hybridauv.simulation.plant import build_plant
    from hybridauv.studies.reproduction import reproduced_scenarios, shared_run_groups

    scenarios = [load_scenario(n) for n in reproduced_scenarios()]
    keys = []
    for sc in scenarios:
        vehicle, configs, duration = prepare(sc)
        plant = build_plant(vehicle)
        keys.append({run_key(*_run_arguments(sc, vehicle, v, cfg, duration, plant), v.fault_tolerant)
                     for v, cfg in configs})
    groups = shared_run_groups([ExperimentJob(sc, Path("unused")) for sc in scenarios])
    assert sorted(i for g in groups for i in g) == list(range(len(scenarios)))
    group_of = {i: k for k, g in enumerate(groups) for i in g}
    for i in range(len(scenarios)):
        for j in range(i + 1, len(scenarios)):
            assert (group_of[i] == group_of[j]) == bool(keys[i] & keys[j]), (scenarios[i].name, scenarios[j].name)
    assert any(len(g) > 1 for g in groups)  # fig7's variants are fig1's switched ones
