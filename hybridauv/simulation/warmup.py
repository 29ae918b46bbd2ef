"""Compile (or load from the cache) every hot kernel once, before timed or parallel work; and
say so while a first run compiles.

Numba compiles a kernel the first time it is called with new argument types, and keeps the
machine code in its cache (``NUMBA_CACHE_DIR``, ``make`` sets ``.numba_cache``): later runs load
it in a fraction of a second. A first run on a fresh machine or after a source change compiles
instead, for about :data:`FIRST_RUN_COMPILE_SECONDS` in all. :func:`compile_notices` (the CLI
wraps every command in it) announces that at the first compile, prints a line as each kernel
is ready, and turns Ctrl-C during a compile into one line and exit 130 (Numba's compiler does
not survive a KeyboardInterrupt raised inside it: it would end in a traceback, or be
swallowed). Nothing half-written is left: Numba writes its cache files under a temporary name
and renames them.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from contextlib import contextmanager
from typing import Callable

import numpy as np

from ..core.errors import ExitCode
from ..core.interrupts import handler_below

__all__ = ["warmup", "warm_part", "warmup_parts", "cache_is_cold", "compile_in_processes",
           "FIRST_RUN_COMPILE_SECONDS", "compile_notices"]

#: Rough compile time of a first run's kernels (a closed loop under one law, its metrics), s:
#: measured cold on the 2-core reference machine (docs/architecture.md, "First run").
FIRST_RUN_COMPILE_SECONDS = 60


def warmup(vehicle_name: str = "oid1", processes: int = 1, write: Callable[[str], None] | None = None) -> None:
    """Run a short open-loop run and, under every built-in law, a two-control-period closed
    loop on ``vehicle_name``, alone and as a lane of the batched kernel (the studies' path).

    ``processes`` > 1 and a cold cache (:func:`cache_is_cold`): first compile those parts
    (:func:`warmup_parts`) in that many child processes at once, each into the shared cache
    (``core/kernels.py`` makes concurrent saves safe), then load them here. The parts are
    independent kernels, so on free cores this shortens the wall time of a first run, not its
    CPU time (docs/architecture.md, "Measured (issue 20)"). ``write`` gets a line as each
    part is compiled (None: quiet).
    """
    if processes > 1 and cache_is_cold():
        compile_in_processes(vehicle_name, processes, write)
    for part in warmup_parts():
        warm_part(part, vehicle_name)


#: The part of :func:`warmup` that is not a law's: the open-loop run's kernels.
OPEN_LOOP_PART = "open_loop"


def warmup_parts() -> tuple[str, ...]:
    """The parts of :func:`warmup`, each an independent set of kernels: per built-in law (its
    ``KIND``) its closed loop and batched lane kernel, then the open loop. In this order the
    largest comes first, so :func:`compile_in_processes` ends about together on two processes
    (cold, measured part by part: splane 53 s, msc 27 s, pid 26 s, open loop 12 s)."""
    from ..control.laws import LAW_MODULES

    return (*(law.KIND for law in LAW_MODULES), OPEN_LOOP_PART)


def warm_part(part: str, vehicle_name: str = "oid1") -> None:
    """Compile (or load) one part of :func:`warmup` (an entry of :func:`warmup_parts`)."""
    from ..control.laws import load_controller
    from ..vehicle.forms import load_vehicle
    from .batched import run_lane_list
    from .closed_loop import prepare_run, run_closed_loop
    from .open_loop import run_open_loop

    vehicle = load_vehicle(vehicle_name)
    if part == OPEN_LOOP_PART:
        run_open_loop(vehicle, {}, 0.2)
        return
    cfg = load_controller(f"{part}_{vehicle_name}", vehicle)
    reference, duration = np.array([1.0, 0.0, 1.0]), 2 * cfg.controller.control_period
    run_closed_loop(vehicle, cfg, reference, duration)
    run_lane_list([prepare_run(vehicle, cfg, reference, duration)])


def cache_is_cold() -> bool:
    """True if the closed-loop kernel has no fresh entry in Numba's cache (an empty cache,
    or one written by other sources): a first run would compile."""
    from .closed_loop import _closed_loop_chunk

    try:
        return not _closed_loop_chunk._cache._cache_file._load_index()
    except (AttributeError, OSError, EOFError):  # Numba's private layout changed: say warm, warm up serially
        return False


def compile_in_processes(vehicle_name: str, processes: int, write: Callable[[str], None] | None = None) -> None:
    """Compile the parts of :func:`warmup` in up to ``processes`` fresh Python processes at
    once (each :func:`warm_part`, its own stderr kept for its error), into the shared cache."""
    import subprocess
    import tempfile

    pending, running, t0 = list(warmup_parts()), {}, time.perf_counter()
    if write:
        write(f"compiling kernels: first run only, {len(pending)} parts in {processes} processes")
    try:
        while pending or running:
            while pending and len(running) < processes:
                part = pending.pop(0)
                err = tempfile.TemporaryFile()  # not a pipe: a chatty child never blocks on it
                running[part] = (err, subprocess.Popen(
                    [sys.executable, "-c", f"from hybridauv.simulation.warmup import warm_part; "
                                           f"warm_part({part!r}, {vehicle_name!r})"],
                    stdout=subprocess.DEVNULL, stderr=err))
            time.sleep(0.1)
            for part, (err_file, proc) in list(running.items()):
                if proc.poll() is None:
                    continue
                err_file.seek(0)
                err = err_file.read().decode(errors="replace").strip().splitlines()
                err_file.close()
                del running[part]
                if proc.returncode != 0:  # the serial warm-up after this will say what fails
                    if write:
                        write(f"compiling kernels: {part} failed in its process ({err[-1] if err else proc.returncode})")
                elif write:
                    write(f"compiling kernels: {part} ready, {time.perf_counter() - t0:.0f} s")
    finally:
        for err_file, proc in running.values():
            proc.kill()
            proc.wait()
            err_file.close()


#: A signal this soon after a compile ended still counts as during the compile (s): a first
#: run compiles kernel after kernel with a little Python between them, where Numba would
#: swallow the KeyboardInterrupt of a plain Ctrl-C.
COMPILE_GAP_SECONDS = 2.0


class _CompileNotice:
    """A Numba ``numba:compile`` listener: the first compile's announcement, a line per kernel
    compiled (nested compiles, a kernel's callees, count with it), and in the main thread a
    SIGINT guard over each compile.

    During a compile, or within :data:`COMPILE_GAP_SECONDS` of one, Ctrl-C is one line and
    exit 130 where the handler below would raise KeyboardInterrupt (Python's) or only record
    it (a run's loop, :func:`~hybridauv.core.interrupts.sigint_flag`: it would act after the
    compile); a command's own handler (a node's start-up) is called instead. The guard stays
    over Python's handler between compiles (a KeyboardInterrupt landing in Numba's own code
    there is swallowed) and gives any other handler back when the compile ends.
    """

    def __init__(self, write: Callable[[str], None]):
        self.write = write
        self.depth = 0
        self.first = None
        self.done = 0
        self.last_end = -math.inf
        self.below = None  # the handler the guard replaced (while it is installed)
        self.unders = []  # the handlers below earlier guards
        self.pushed = False

    def on_start(self, event) -> None:
        if self.depth == 0:
            if self.first is None:
                self.first = time.perf_counter()
                self.write(f"compiling kernels: first run only, about {FIRST_RUN_COMPILE_SECONDS} s "
                           f"(cached for later runs; Ctrl-C stops)")
            self._guard()
        self.depth += 1

    def on_end(self, event) -> None:
        self.depth -= 1
        if self.depth == 0:
            self.done += 1
            self.last_end = time.perf_counter()
            name = getattr(event.data.get("dispatcher"), "py_func", None)
            name = getattr(name, "__name__", "kernel").strip("_")
            self.write(f"compiling kernels: {self.done} ready ({name}), {self.last_end - self.first:.0f} s")
            self._unguard()

    def _guard(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        current = signal.getsignal(signal.SIGINT)
        if current != self._on_signal:
            self.unders.append(self.below)
            self.below = current
            signal.signal(signal.SIGINT, self._on_signal)
            self.pushed = True

    def _unguard(self) -> None:
        if not self.pushed:
            return
        self.pushed = False
        under = self.unders.pop()
        if handler_below(self.below) is signal.default_int_handler:
            return  # stays over Python's handler (class doc)
        if signal.getsignal(signal.SIGINT) == self._on_signal:
            signal.signal(signal.SIGINT, self.below)
        self.below = under

    def release(self) -> None:
        """Give SIGINT back to the handler below the guard (the command has ended)."""
        if threading.current_thread() is threading.main_thread() and \
                signal.getsignal(signal.SIGINT) == self._on_signal and self.below is not None:
            signal.signal(signal.SIGINT, self.below)

    def _on_signal(self, signum, frame) -> None:
        below = self.below
        compiling = self.depth > 0 or time.perf_counter() - self.last_end < COMPILE_GAP_SECONDS
        raises_or_records = (handler_below(below) is signal.default_int_handler or not callable(below)
                             or getattr(below, "records_only", False))
        if compiling and raises_or_records:
            self.write("interrupted while compiling kernels (nothing written; the next run compiles again)")
            sys.stderr.flush()
            sys.stdout.flush()
            os._exit(int(ExitCode.INTERRUPTED))
        if callable(below):
            below(signum, frame)
        else:
            raise KeyboardInterrupt


@contextmanager
def compile_notices(write: Callable[[str], None] = lambda line: print(line, file=sys.stderr, flush=True)):
    """Announce compiles inside the block (module doc); ``write`` gets one line at a time."""
    from numba.core import event

    class Listener(event.Listener):
        def on_start(self, ev):
            notice.on_start(ev)

        def on_end(self, ev):
            notice.on_end(ev)

    notice = _CompileNotice(write)
    listener = Listener()
    event.register("numba:compile", listener)
    try:
        yield notice
    finally:
        event.unregister("numba:compile", listener)
        notice.release()
