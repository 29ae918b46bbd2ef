"""Ctrl-C and SIGKILL, on real processes (issue 9, items 2 and 3).

* SIGINT during a long ``run`` stops its loop within 2 s (the jitted loop runs in
  chunks; the CLI says so at once), then the log so far is written whole; exit 130.
* SIGKILL of ``reproduce`` leaves none of its writer processes alive.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from hybridauv.core.errors import ExitCode
from hybridauv.simulation.warmup import warmup

CLI = [sys.executable, "-m", "hybridauv.cli.main"]


@pytest.fixture(scope="module", autouse=True)
def warm_cache():
    """Compile (or load) the kernels into the shared Numba cache, so the child only loads them
    (a child still compiling when the signal comes would stop before its loop: nothing to keep)."""
    from hybridauv.scenarios.runner import run_scenario
    from hybridauv.scenarios.schema import load_scenario

    warmup()
    run_scenario(load_scenario("fig7_depth_sine").with_duration(2.0), labels=["msc"])


def wait_for(predicate, timeout: float, what: str):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


class StderrLines:
    """A child's stderr lines, read by a thread as they come (a bare ``readline`` would block
    for ever on a child that never writes)."""

    def __init__(self, proc):
        self.lines: list[str] = []
        self.reader = threading.Thread(target=self._read, args=(proc.stderr,), daemon=True)
        self.reader.start()

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.append(line)

    def text(self) -> str:
        return "".join(self.lines)

    def wait(self, predicate, timeout: float) -> None:
        wait_for(lambda: any(predicate(line) for line in list(self.lines)), timeout,
                 f"a line on the child's stderr; it wrote:\n{self.text()}")


def interrupt_and_wait(proc, lines: StderrLines, sig=signal.SIGINT) -> float:
    """Send ``sig`` to ``proc``, wait (bounded) for it to end and for its stderr to be read;
    the seconds it took to end."""
    t0 = time.monotonic()
    proc.send_signal(sig)
    proc.wait(timeout=30)
    elapsed = time.monotonic() - t0
    lines.reader.join(timeout=10)
    return elapsed


def children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry.name))
    return out


def alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_a_signal_stops_a_24h_run_within_2_s_and_keeps_the_log(tmp_path, sig):
    """Ctrl-C, and SIGTERM (what a job scheduler or a process manager sends) the same way:
    exit 130, the log so far written whole, not a kill that keeps nothing."""
    # A child still loading its kernels when the signal comes stops before its loop, with
    # nothing to keep ("error: interrupted: ..."): on a loaded machine 2 s may not reach the
    # loop, so such a start is tried again with a longer wait (what is checked is the stop).
    for attempt, into_the_loop in enumerate((2.0, 6.0, 15.0)):
        out = tmp_path / f"out{attempt}"
        proc = subprocess.Popen(CLI + ["run", "fig7_depth_sine", "--controller", "msc", "--duration", "86400",
                                       "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            wait_for(out.exists, 60, "the output folder (checked before the run starts)")
            time.sleep(into_the_loop)
            assert proc.poll() is None, proc.communicate()
            t0 = time.monotonic()
            proc.send_signal(sig)
            first = proc.stderr.readline()  # said when the loop has stopped, before the log is written
            elapsed = time.monotonic() - t0
            _, rest = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        if "interrupted at t =" in first or not first.startswith("error: interrupted"):
            break
    err = first + rest
    assert proc.returncode == ExitCode.INTERRUPTED, err
    assert "interrupted at t =" in first and "writing the data so far" in first, err
    assert elapsed < 2.0, f"took {elapsed:.2f} s to stop the loop"
    assert "Traceback" not in err
    log = pd.read_csv(out / "msc.csv")
    assert 0.0 < log["t"].iloc[-1] < 86400.0
    assert not list(out.glob(".*.tmp"))


def test_sigkill_of_reproduce_takes_its_writer_processes_with_it(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen(CLI + ["reproduce", "--duration", "60", "--out", str(out), "--formats", "png,svg"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for(lambda: len(children(proc.pid)) >= 2, 120, "the 2 writer processes")
        workers = children(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        wait_for(lambda: not any(alive(w) for w in workers), 5, "the writers to die with their parent")
    finally:
        if proc.poll() is None:
            proc.kill()


def test_ctrl_c_stops_reproduce_and_its_workers_within_2_s(tmp_path):
    """Ctrl-C reaches the whole foreground process group (parent and workers), as a terminal
    sends it: exit 130 at once, one line, no worker traceback, no temporary file left."""
    out = tmp_path / "out"
    proc = subprocess.Popen(CLI + ["reproduce", "--duration", "120", "--out", str(out), "--formats", "png"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        wait_for(lambda: len(children(proc.pid)) >= 2, 120, "the 2 worker processes")
        workers = children(proc.pid)
        time.sleep(1.5)  # into the experiments
        assert proc.poll() is None, proc.communicate()
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == ExitCode.INTERRUPTED, err
    assert elapsed < 2.0, f"took {elapsed:.2f} s to stop"
    assert "Traceback" not in err and "interrupted" in err, err
    assert not any(alive(w) for w in workers)
    assert not list(out.rglob(".*.tmp"))


def test_sigterm_stops_reproduce_and_its_workers(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen(CLI + ["reproduce", "--duration", "120", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: len(children(proc.pid)) >= 2, 120, "the 2 worker processes")
        workers = children(proc.pid)
        time.sleep(1.5)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == ExitCode.INTERRUPTED, err
    assert "terminated (SIGTERM)" in err and "Traceback" not in err, err
    wait_for(lambda: not any(alive(w) for w in workers), 5, "the workers to end")
    assert not list(out.rglob(".*.tmp"))


@pytest.mark.parametrize("sig, workers", [(signal.SIGINT, "0"), (signal.SIGTERM, "0"), (signal.SIGINT, "1")],
                         ids=["ctrl-c", "sigterm", "ctrl-c-dask"])
def test_a_signal_stops_tune_within_2_s_and_keeps_the_finished_trials(tmp_path, sig, workers):
    """Without Dask each trial's runs are short (one chunk of the jitted loop): a signal that
    came during one was recorded and then swallowed when the run finished, so tune ran on.
    With Dask, Ctrl-C discarded every finished trial."""
    out = tmp_path / "tune"
    # PYTHONFAULTHANDLER: a child that lost the signal is sent SIGABRT and prints where it was.
    proc = subprocess.Popen(CLI + ["tune", "fig7_depth_sine", "--controller", "msc", "--budget", "100000",
                                   "--workers", workers, "--duration", "20", "--out", str(out), "--no-progress"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONFAULTHANDLER": "1"})
    lines = StderrLines(proc)
    try:
        lines.wait(lambda line: line.startswith("tuning "), 120)
        time.sleep(3.0 if workers == "0" else 8.0)  # some trials done (a Dask cluster first starts)
        assert proc.poll() is None, lines.text()
        t0 = time.monotonic()
        proc.send_signal(sig)
        # bounded: a signal that is lost must fail the test, not hang the suite (seen once in CI,
        # SIGTERM without Dask, at 2026-12-25 12:36 UTC; not reproduced in 13 runs under load)
        try:
            lines.wait(lambda line: "stopped; writing the" in line, 30)
        except AssertionError:
            proc.send_signal(signal.SIGABRT)
            proc.wait(timeout=30)
            lines.reader.join(timeout=10)
            raise AssertionError(f"the signal was lost; the child's stacks at SIGABRT:\n{lines.text()}") from None
        elapsed = time.monotonic() - t0
        proc.wait(timeout=60)
        lines.reader.join(timeout=10)
        err = lines.text()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == ExitCode.INTERRUPTED, err
    assert elapsed < 2.0, f"took {elapsed:.2f} s to stop"
    trials = pd.read_csv(out / "trials.csv")
    assert len(trials) >= 2 and f"kept the {len(trials)} finished trials of 100000" in err, err
    assert (out / "best_controller.toml").exists() and "Traceback" not in err


def test_ctrl_c_stops_a_montecarlo_on_dask_within_2_s_keeps_its_batches_and_resume_finishes_it(tmp_path):
    """The embedded cluster's close gave a worker in a task 4 s before killing it: Ctrl-C took
    4.2 s to stop ``montecarlo``. Now its workers are stopped at once; the finished batches stay
    on disk and the one line says how many and how to go on."""
    out = tmp_path / "mc"
    # Three tasks of ~6 s (4 runs of 12,000 s each): the signal lands in the third.
    args = ["montecarlo", "fig7_depth_sine", "--runs", "12", "--seed", "3", "--vary", "mass=normal(0, 0.5%)",
            "--controllers", "msc", "--duration", "12000", "--batch-size", "4", "--workers", "2", "--out", str(out)]
    proc = subprocess.Popen(CLI + args + ["--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    lines = StderrLines(proc)
    try:
        lines.wait(lambda line: "runs x 1 controllers" in line, 120)
        wait_for(lambda: len(list((out / "parts").glob("part-*.parquet"))) >= 2, 120, "two finished batches")
        time.sleep(1.0)
        assert proc.poll() is None, lines.text()
        elapsed = interrupt_and_wait(proc, lines)
        err = lines.text()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == ExitCode.INTERRUPTED, err
    assert elapsed < 2.0, f"took {elapsed:.2f} s to stop"
    last = err.strip().splitlines()[-1]
    kept = int(last.split("; ")[1].split(" of ")[0])
    assert last == f"error: interrupted; {kept} of 12 runs finished and kept in {out} (continue with --resume)", err
    assert kept == 8 and "Traceback" not in err, err
    resumed = subprocess.run(CLI + args + ["--resume", "--no-progress"], capture_output=True, text=True,
                             timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert "4 runs now, 8 from before" in resumed.stdout, resumed.stdout
    assert len(pd.read_csv(out / "runs.csv")) == 12


def test_ctrl_c_stops_the_sweep_within_2_s_and_says_nothing_was_written(tmp_path):
    """The sweep writes its files after its runs: a Ctrl-C during them ends it with one line that
    says so (it said only which run was interrupted)."""
    warm = subprocess.run(CLI + ["sweep", "--speeds", "1", "--out", str(tmp_path / "warm"), "--formats", "png"],
                          capture_output=True, text=True, timeout=300)  # the sweep's own kernels compiled
    assert warm.returncode in (0, ExitCode.UNHEALTHY), warm.stderr
    out = tmp_path / "sweep"
    speeds = ",".join(f"{0.7 + 0.05 * k:.2f}" for k in range(40))  # 0.7-2.65 m/s: a minute of runs
    proc = subprocess.Popen(CLI + ["sweep", "--speeds", speeds, "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines = StderrLines(proc)
    try:
        time.sleep(3.0)
        assert proc.poll() is None, lines.text()
        elapsed = interrupt_and_wait(proc, lines)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = lines.text()
    assert proc.returncode == ExitCode.INTERRUPTED and elapsed < 2.0, (elapsed, err)
    last = err.strip().splitlines()[-1]
    assert last.startswith("error: interrupted") and last.endswith("; nothing written"), err
    assert not out.exists() or not [p for p in out.rglob("*") if p.is_file() and not p.name.startswith(".")]


def test_a_first_run_says_it_compiles_and_ctrl_c_during_the_compile_exits_130(tmp_path):
    """An empty Numba cache (its own folder): the command says at once that it compiles, with
    a line per kernel ready; Ctrl-C during the compile is one line and exit 130, no traceback."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cold_cache")}
    proc = subprocess.Popen(CLI + ["run", "fig7_depth_sine", "--controller", "msc", "--duration", "20",
                                   "--out", str(tmp_path / "out")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    try:
        first = proc.stderr.readline()
        assert first.startswith("compiling kernels: first run only, about "), first + proc.communicate()[1]
        ready = proc.stderr.readline()
        assert ready.startswith("compiling kernels: 1 ready"), ready
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, rest = proc.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    lines = [line for line in rest.splitlines() if not line.startswith("compiling kernels: ")]
    assert proc.returncode == ExitCode.INTERRUPTED, rest
    assert lines == ["interrupted while compiling kernels (no file half-written; the next run compiles again)"], rest
    assert elapsed < 2.0, f"took {elapsed:.2f} s to stop"


class _SignalsInItsFinaliser:
    """An object whose ``__del__`` receives a Ctrl-C, as a Dask Future's does when the signal
    lands while a study's loop drops one."""

    def __del__(self):
        signal.raise_signal(signal.SIGINT)


def _ignored_in_finalisers(monkeypatch) -> list:
    seen = []
    monkeypatch.setattr(sys, "unraisablehook", lambda hook_args: seen.append(hook_args.exc_type))
    return seen


def test_python_drops_a_ctrl_c_that_lands_in_a_finaliser(monkeypatch):
    """The failure NotInFinalisers exists for, on Python's own handler: the KeyboardInterrupt
    raised inside ``__del__`` is printed and dropped, and the program goes on."""
    seen = _ignored_in_finalisers(monkeypatch)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        obj = _SignalsInItsFinaliser()
        del obj  # no exception reaches this frame
    finally:
        signal.signal(signal.SIGINT, previous)
    assert seen == [KeyboardInterrupt]


def test_a_ctrl_c_deferred_by_a_finaliser_stops_the_next_step_of_a_study(monkeypatch):
    """Wrapped (the CLI's handlers), the signal is kept, not dropped, and the executor's next
    step raises it: a study stops instead of running on (a ``tune`` once did for 20 min)."""
    from hybridauv.core.interrupts import NotInFinalisers, deliver_deferred
    from hybridauv.studies.execution import SerialExecutor

    seen = _ignored_in_finalisers(monkeypatch)
    calls = []

    def job(shared, n):
        calls.append(n)
        if n == 1:
            _SignalsInItsFinaliser()  # dropped at once: its __del__ gets the signal
        return n

    previous = signal.signal(signal.SIGINT, NotInFinalisers(signal.default_int_handler))
    try:
        with pytest.raises(KeyboardInterrupt):
            for _ in SerialExecutor().map_unordered(job, None, [(n,) for n in range(5)]):
                pass
        deliver_deferred()  # delivered once: nothing left
    finally:
        signal.signal(signal.SIGINT, previous)
    assert seen == [] and calls == [0, 1]
    # outside a finaliser the wrapped handler acts at once, as Python's does
    previous = signal.signal(signal.SIGINT, NotInFinalisers(signal.default_int_handler))
    try:
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, previous)
