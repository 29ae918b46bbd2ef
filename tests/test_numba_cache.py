"""Numba's on-disk cache shared by processes that compile at once (core/kernels.py): pytest-xdist
workers, reproduce's forked workers and Dask workers all write into one
``NUMBA_CACHE_DIR``. Real processes, real files."""

from __future__ import annotations

import fcntl
import importlib
import subprocess
import sys
import time

from numba.core.caching import IndexDataCacheFile

importlib.import_module("hybridauv.core.kernels")  # installs the serialised save in this process too

SAVER = """
import sys
{patch}
from numba.core.caching import IndexDataCacheFile
cache = IndexDataCacheFile(sys.argv[1], "f", "stamp")
who, count = sys.argv[2], int(sys.argv[3])
print("ready", flush=True)
sys.stdin.readline()  # go
for i in range(count):
    cache.save((who, i), (who, i, "machine code of " + who + str(i)))
print("saved", flush=True)
"""


def _saver(folder, who: str, count: int, patched: bool = True) -> subprocess.Popen:
    code = SAVER.format(patch="import hybridauv.core.kernels" if patched else "")
    proc = subprocess.Popen([sys.executable, "-c", code, str(folder), who, str(count)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    return proc


def _concurrent_saves(folder, count: int, patched: bool) -> dict:
    """Two processes save ``count`` signatures each of one function at once; what each key loads."""
    procs = [_saver(folder, who, count, patched) for who in ("a", "b")]
    for proc in procs:
        proc.stdin.write("go\n")
        proc.stdin.flush()
    for proc in procs:
        out, _ = proc.communicate(timeout=120)
        assert proc.returncode == 0 and out.strip() == "saved"
    cache = IndexDataCacheFile(str(folder), "f", "stamp")
    return {(who, i): cache.load((who, i)) for who in ("a", "b") for i in range(count)}


def test_two_processes_saving_signatures_of_one_function_at_once_keep_every_one(tmp_path):
    loaded = _concurrent_saves(tmp_path, 300, patched=True)
    wrong = {key: got for key, got in loaded.items() if got != (*key, f"machine code of {key[0]}{key[1]}")}
    assert not wrong, f"{len(wrong)} of {len(loaded)} signatures lost or loading another's code"


def test_without_the_lock_numbas_own_save_loses_or_mixes_signatures(tmp_path):
    """The race the lock removes is real here (so the test above can fail): Numba's unlocked
    save, the same two processes, loses signatures or maps one to another's data file."""
    for attempt in range(5):  # a race: almost always on the first attempt
        folder = tmp_path / str(attempt)
        folder.mkdir()
        loaded = _concurrent_saves(folder, 300, patched=False)
        if any(got != (*key, f"machine code of {key[0]}{key[1]}") for key, got in loaded.items()):
            return
    raise AssertionError("five runs of unlocked concurrent saves kept every signature: the race did not show")


def test_a_save_waits_while_another_process_holds_the_index_lock(tmp_path):
    index = tmp_path / "f.nbi"
    with open(str(index) + ".lock", "ab") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        proc = _saver(tmp_path, "a", 1)
        proc.stdin.write("go\n")
        proc.stdin.flush()
        time.sleep(1.0)  # an unlocked save takes milliseconds
        assert proc.poll() is None and not index.exists()
    out, _ = proc.communicate(timeout=60)
    assert out.strip() == "saved"
    assert IndexDataCacheFile(str(tmp_path), "f", "stamp").load(("a", 0)) == ("a", 0, "machine code of a0")
