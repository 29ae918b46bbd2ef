"""Worker processes forked from this one: they inherit the loaded (compiled) kernels, so a
job starts at once, which a fresh interpreter (spawn) would take seconds to match.

Why not ``multiprocessing.Pool``: its workers end through the interpreter's shutdown, and a
child forked from a process with other threads can block there forever on a lock one of
those threads held at the fork (seen under pytest); and it cannot kill a worker that does
not answer SIGTERM. Here a worker serves jobs over its own pipe and leaves with
``os._exit``; stopping sends SIGTERM (a job unwinds, removing the temporary file of a write
in progress), then SIGKILL to a worker still there after a grace period.

Workers ignore SIGINT (the parent owns Ctrl-C and stops them) and die with their parent,
even by SIGKILL (``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
from multiprocessing.connection import wait

from ..core.interrupts import die_with_parent

__all__ = ["STOP_GRACE_S", "WorkerDied", "ForkedWorkers"]

#: s: how long a worker has to end after SIGTERM before it is killed.
STOP_GRACE_S = 1.0


class WorkerDied(RuntimeError):
    """A worker process ended without handing back its job's result."""


def _exit_on_sigterm(signum, frame):
    raise SystemExit(128 + signum)


def _serve(conn, parent_pid: int, fn) -> None:
    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    code = 0
    try:
        while True:
            task = conn.recv()
            if task is None:
                break
            index, item = task
            try:
                conn.send((index, True, fn(item)))
            except Exception as err:  # handed back; the parent raises it
                conn.send((index, False, err))
    except SystemExit as stop:
        code = stop.code if isinstance(stop.code, int) else 1
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        code = 1
    finally:
        os._exit(code)  # no interpreter shutdown in a forked child (see the module doc)


class ForkedWorkers:
    """``workers`` forked processes running ``fn`` on items; use as a context manager
    (leaving it stops every worker)."""

    def __init__(self, fn, workers: int):
        ctx = mp.get_context("fork")
        self._conns, self._procs = [], []
        for _ in range(workers):
            parent_end, child_end = ctx.Pipe()
            proc = ctx.Process(target=_serve, args=(child_end, os.getpid(), fn), daemon=True)
            proc.start()
            child_end.close()
            self._conns.append(parent_end)
            self._procs.append(proc)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    def results(self, items):
        """``(index, fn(item))`` for each of ``items``, as they finish. Items are handed out
        in the given order, one per idle worker. An exception in ``fn`` is raised here."""
        queue = list(enumerate(items))[::-1]
        busy = {}  # connection -> its worker process
        for conn, proc in zip(self._conns, self._procs):
            if queue:
                conn.send(queue.pop())
                busy[conn] = proc
        while busy:
            sentinels = {proc.sentinel: conn for conn, proc in busy.items()}
            for ready in wait(list(busy) + list(sentinels)):
                conn = sentinels.get(ready, ready)
                if conn not in busy:
                    continue  # its result came in this round already
                if ready in sentinels and conn.poll():
                    continue  # ended after sending: its pipe is read below
                try:
                    if ready in sentinels:
                        raise EOFError
                    index, ok, value = conn.recv()
                except EOFError:  # the worker is gone without its result
                    proc = busy[conn]
                    proc.join(STOP_GRACE_S)
                    raise WorkerDied(f"a worker process ended (exit code {proc.exitcode}) during its job") from None
                proc = busy.pop(conn)
                if not ok:
                    raise value
                if queue:
                    conn.send(queue.pop())
                    busy[conn] = proc
                yield index, value

    def stop(self) -> None:
        """SIGTERM to every worker, SIGKILL to those still alive after the grace period."""
        for proc in self._procs:
            if proc.is_alive():
                proc.terminate()
        for proc in self._procs:
            proc.join(STOP_GRACE_S)
            if proc.is_alive():
                proc.kill()
                proc.join()
        for conn in self._conns:
            conn.close()
