"""--scheduler at something that is not a Dask scheduler: a clear error within 5 s, exit 4
(issue 9, item 5). The server is a real HTTP server process on 127.0.0.1."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import pytest
from click.testing import CliRunner

from hybridauv.cli.main import main
from hybridauv.core.errors import ClusterUnreachable, ExitCode
from hybridauv.studies.execution import DEFAULT_CONNECT_TIMEOUT, connect


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def http_server():
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 10
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                if time.monotonic() > end:
                    raise
                time.sleep(0.05)
        yield f"tcp://127.0.0.1:{port}"
    finally:
        proc.kill()
        proc.wait()


def test_an_http_server_is_not_a_scheduler_and_is_named_within_5_s(http_server):
    t0 = time.monotonic()
    with pytest.raises(ClusterUnreachable, match="--scheduler .*Dask"):
        connect(http_server)
    assert time.monotonic() - t0 < DEFAULT_CONNECT_TIMEOUT + 1.0


def test_cli_exit_code_4_for_a_non_dask_scheduler(http_server, tmp_path):
    t0 = time.monotonic()
    r = CliRunner().invoke(main, ["montecarlo", "fig7_depth_sine", "--runs", "2", "--duration", "10",
                                  "--controllers", "msc", "--scheduler", http_server, "--out", str(tmp_path / "mc"),
                                  "--no-progress"])
    assert r.exit_code == ExitCode.UNREACHABLE_CLUSTER, r.output
    assert time.monotonic() - t0 < DEFAULT_CONNECT_TIMEOUT + 5.0
    assert r.stderr.strip().splitlines()[-1].startswith(f"error: --scheduler {http_server}")
    assert "Traceback" not in r.output
