"""sil tells the truth: what cannot be run is refused before a process starts; a run that
did not happen as asked is not a success; nothing outlives a killed sil."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner

from hybridauv.cli.main import main
from hybridauv.sil.readback import RecordedRun
from hybridauv.sil.recorder import Recorder
from hybridauv.sil.session import missed_periods, recording_problem
from hybridauv.runtime.messages import encode


def _sil(tmp_path, *args):
    return CliRunner().invoke(main, ["sil", "fig7_depth_sine", "--controller", "msc", "--out", str(tmp_path / "out"),
                                     *args])


def test_options_and_faults_are_refused_before_any_process_starts(tmp_path):
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    try:
        for args, words in ((["--formats", "bogus"], "bogus"), (["--foxglove", "--foxglove-port", "0"], "1..65535"),
                            (["--foxglove", "--foxglove-port", str(taken.getsockname()[1])], "cannot listen"),
                            (["--duration", "200000"], "GiB")):
            result = _sil(tmp_path, *args)
            assert result.exit_code == 2 and words in result.output, (args, result.output)
            assert "Traceback" not in result.output and not (tmp_path / "out").exists()
    finally:
        taken.close()
    result = CliRunner().invoke(main, ["sil", "fault_bow_plane_stuck", "--controller", "msc", "--out",
                                       str(tmp_path / "out")])
    assert result.exit_code == 2 and "[[faults]]" in result.output and not (tmp_path / "out").exists()


def _recorded(n_periods, period=0.5, misses=0):
    """A recorded run of ``n_periods`` commanded periods whose node counted ``misses``."""
    commands = [("command", 0.0, {"stamp": k * period, "mode": "control", "measurement_seq": -1, "actuators": []})
                for k in range(n_periods)]
    deadline = {"misses": misses, "jitter_ms": 0.0, "lateness_p50_ms": 0.0, "lateness_max_ms": 0.0,
                "compute_p99_ms": 0.0}
    status = ("status", 0.0, {"stamp": 0.0, "state": "control", "reference": [0.0] * 3, "eps": 0.0, "theta_d": 0.0,
                              "errors": [0.0] * 6, "demand": [0.0] * 6, "residual": [0.0] * 6,
                              "counters": {"malformed": 0}, "deadline": deadline})
    return RecordedRun.from_messages([*commands, status], [])


def test_a_run_whose_periods_were_mostly_missed_is_not_a_success():
    assert missed_periods(_recorded(240), 120.0, 0.5) == ""
    assert "only 1 of 240 control periods" in missed_periods(_recorded(1), 120.0, 0.5)  # sil --rate 1e6 said 0 m
    assert "missed their deadline" in missed_periods(_recorded(240, misses=100), 120.0, 0.5)


def test_a_damaged_recording_is_reported(tmp_path):
    rec = Recorder(tmp_path / "sil.mcap", "sil")
    for k in range(50):
        rec.receive("measurement", encode("measurement", {"seq": k, "stamp": 0.1 * k, "eta": [0.0] * 6,
                                                         "nu": [0.0] * 6}))
    rec.receive("measurement", encode("measurement", {"seq": 0, "stamp": 0.0, "eta": [0.0] * 6,
                                                     "nu": [0.0] * 6}).replace(b'"stamp":0.0', b'"stamp":1e12'))
    path = rec.close()
    assert rec.refused == 1  # an unrecordable stamp never reaches the writer
    assert recording_problem(path, rec) == ""
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    assert "cannot be read back" in recording_problem(path, rec) or "reads back" in recording_problem(path, rec)


def test_the_recorder_streams_its_memory_stays_bounded(tmp_path):
    """What the recorder holds does not grow with the messages it wrote (the old one kept
    every decoded message, ~3.5 kB each): a few bytes per 32 KiB chunk of index at most."""
    import tracemalloc

    rec = Recorder(tmp_path / "sil.mcap", "sil")
    feedback = [{"name": f"a{j}", "value": 1.0 + j, "unit": "rpm"} for j in range(7)]

    def feed(start, n):
        for k in range(start, start + n):
            rec.receive("measurement", encode("measurement", {"seq": k, "stamp": 0.1 * k, "eta": [0.1 * k] * 6,
                                                             "nu": [1.0] * 6, "actuator_feedback": feedback}))

    warm, traced = 2000, 6000  # tracemalloc makes every message ~10x slower: enough to tell 40 B from 3.5 kB
    feed(0, warm)  # the writer's buffers and the first chunks
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        feed(warm, traced)
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    path = rec.close()
    assert rec.written == 3 * (warm + traced)  # each measurement with its tf and pose
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        chunks = len(make_reader(f).get_summary().chunk_indexes)
    # what grows is MCAP's chunk index (kept for the file's summary): < 1 kB per 32 KiB chunk,
    # and < 40 bytes per measurement received, against ~3.5 kB before
    assert grown < 1024 * chunks and grown < 40 * traced, (grown, chunks)
    from hybridauv.sil.readback import read_recorded_run

    run = read_recorded_run(path, "sil", [f"a{j}" for j in range(7)])
    assert run.measurements.stamp.size == warm + traced and run.measurements.feedback[5, 6] == 7.0
    assert run.measurements.state[100, 2] == pytest.approx(10.0)


def _children(pid):
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def test_kill_9_of_sil_ends_its_nodes_and_leaves_a_readable_prefix(tmp_path):
    from mcap.stream_reader import StreamReader
    from mcap.records import Message

    out = tmp_path / "sil"
    sil = subprocess.Popen([sys.executable, "-m", "hybridauv.cli.main", "sil", "fig7_depth_sine", "--controller", "msc",
                            "--duration", "60", "--rate", "10", "--out", str(out)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    partial = out / "sil.mcap.partial"
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and not (partial.exists() and partial.stat().st_size > 100_000):
            time.sleep(0.2)
        children = _children(sil.pid)
        assert len(children) == 2 and partial.stat().st_size > 100_000
        sil.send_signal(signal.SIGKILL)
        sil.wait(30)
        end = time.monotonic() + 30
        alive = children
        while alive and time.monotonic() < end:
            time.sleep(0.1)
            alive = [p for p in children if os.path.exists(f"/proc/{p}") and
                     open(f"/proc/{p}/stat").read().split()[2] != "Z"]
        assert not alive  # they die with sil
    finally:
        if sil.poll() is None:
            sil.kill()
    with open(partial, "rb") as f:
        n = 0
        try:
            for record in StreamReader(f, skip_magic=False).records:
                n += isinstance(record, Message)
        except Exception:  # noqa: BLE001 - the unfinished chunk at the end
            pass
    assert n > 100


def test_a_period_without_a_status_holds_the_reference_in_force():
    """A skipped period (no command, no status recorded) holds the command and the reference
    in force; only the stack's internals are unknown (NaN): the metrics get finite references
    (a 3000 s run at --rate 40 ended in exit 70 with 'reference must be finite')."""
    from hybridauv.control.laws import load_controller
    from hybridauv.sil.session import sil_run_log
    from hybridauv.vehicle.forms import load_vehicle

    vehicle, cfg = load_vehicle("oid1"), load_controller("msc_oid1")
    names = [a.name for a in vehicle.actuators]
    period = cfg.controller.control_period
    messages = []
    deadline = {"misses": 1, "jitter_ms": 0.0, "lateness_p50_ms": 0.0, "lateness_max_ms": 0.0, "compute_p99_ms": 0.0}
    for k in (0, 1, 3):
        t = k * period
        messages.append(("measurement", t, {"seq": k, "stamp": t, "eta": [t, 0, 5.0, 0, 0, 0], "nu": [2.0] + [0] * 5}))
        messages.append(("command", t, {"stamp": t, "mode": "control", "measurement_seq": k,
                                        "actuators": [{"name": n, "value": float(k), "unit": "rad"} for n in names]}))
        messages.append(("status", t, {"stamp": t, "state": "control", "reference": [2.0, 0.0, 5.0 + k],
                                       "eps": 0.5, "theta_d": 0.0, "errors": [0.0] * 6, "demand": [0.0] * 6,
                                       "residual": [0.0] * 6, "counters": {"malformed": 0}, "deadline": deadline}))
    log = sil_run_log(RecordedRun.from_messages(messages, names), vehicle, cfg, "msc", 4 * period)
    assert list(log["z_d"]) == [5.0, 6.0, 6.0, 8.0]  # period 2 holds period 1's reference
    assert list(log[f"cmd_{names[0]}"]) == [0.0, 1.0, 1.0, 3.0] and np.isnan(log["eps"][2])
    assert log["x"][2] == pytest.approx(2 * period)  # the state interpolated between measurements


@pytest.mark.parametrize("child", ["vehicle-sim", "onboard"])
def test_a_child_killed_mid_run_is_the_cause_in_one_line_and_the_recording_is_kept(tmp_path, child):
    """kill -9 of either node during a sil run: exit 1 with the cause (it said "failed:" and
    the child's start banner), the recording and both logs kept, the other child stopped."""
    out = tmp_path / "sil"
    sil = subprocess.Popen([sys.executable, "-m", "hybridauv.cli.main", "sil", "fig7_depth_sine", "--controller", "msc",
                            "--duration", "120", "--rate", "5", "--out", str(out), "--no-progress"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    partial = out / "sil.mcap.partial"
    try:
        end = time.monotonic() + 90
        while time.monotonic() < end and not (partial.exists() and partial.stat().st_size > 40_000):
            time.sleep(0.2)  # the run has started: both nodes are up and recorded
        by_name = {open(f"/proc/{p}/cmdline").read().split("\0")[3]: p for p in _children(sil.pid)}
        os.kill(by_name[child], signal.SIGKILL)
        _, err = sil.communicate(timeout=60)
    finally:
        if sil.poll() is None:
            sil.kill()
    lines = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    assert sil.returncode == 1 and len(lines) == 1, err
    assert f"{child} was killed by SIGKILL (see {child}.log)" in lines[0], lines[0]
    assert "Traceback" not in err
    kept = {p.name for p in out.iterdir()}
    assert {"sil.mcap", "onboard.log", "vehicle-sim.log"} <= kept and not any(n.endswith(".partial") for n in kept)
    assert not _children(sil.pid)
