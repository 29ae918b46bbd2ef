"""sil tells the truth: what cannot be run is refused before a process starts; a run that
did not happen as asked is not a success; nothing outlives a killed sil."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from click.testing import CliRunner

from hybridauv.cli.main import main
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
                            (["--duration", "100000"], "GiB")):
            result = _sil(tmp_path, *args)
            assert result.exit_code == 2 and words in result.output, (args, result.output)
            assert "Traceback" not in result.output and not (tmp_path / "out").exists()
    finally:
        taken.close()
    result = CliRunner().invoke(main, ["sil", "fault_bow_plane_stuck", "--controller", "msc", "--out",
                                       str(tmp_path / "out")])
    assert result.exit_code == 2 and "[[faults]]" in result.output and not (tmp_path / "out").exists()


def _messages(n_periods, period=0.5, misses=0):
    commands = [(0.0, {"stamp": k * period, "mode": "control"}) for k in range(n_periods)]
    status = [(0.0, {"state": "control", "deadline": {"misses": misses}})]
    return {"command": commands, "status": status}


def test_a_run_whose_periods_were_mostly_missed_is_not_a_success():
    assert missed_periods(_messages(240), 120.0, 0.5) == ""
    assert "only 1 of 240 control periods" in missed_periods(_messages(1), 120.0, 0.5)  # sil --rate 1e6 said 0 m
    assert "missed their deadline" in missed_periods(_messages(240, misses=100), 120.0, 0.5)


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
        sil.wait(10)
        end = time.monotonic() + 10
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
