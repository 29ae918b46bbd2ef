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

import os
import signal
import sys
import threading
import time
from contextlib import contextmanager
from typing import Callable

import numpy as np

__all__ = ["warmup", "FIRST_RUN_COMPILE_SECONDS", "INTERRUPTED_COMPILE_EXIT", "compile_notices"]

#: Rough compile time of a first run's kernels (a closed loop under one law, its metrics), s:
#: measured cold on the 2-core reference machine (docs/architecture.md, "First run").
FIRST_RUN_COMPILE_SECONDS = 60
#: Exit code of a command interrupted while compiling (docs/errors.md: interrupted).
INTERRUPTED_COMPILE_EXIT = 130


def warmup(vehicle_name: str = "oid1") -> None:
    """Run a two-control-period closed loop and a short open-loop run on ``vehicle_name``."""
    from ..control.laws import LAW_MODULES, load_controller
    from ..vehicle.forms import load_vehicle
    from .closed_loop import run_closed_loop
    from .open_loop import run_open_loop

    vehicle = load_vehicle(vehicle_name)
    run_open_loop(vehicle, {}, 0.2)
    for law in LAW_MODULES:  # the built-in laws, whose files ship for every built-in vehicle
        cfg = load_controller(f"{law.KIND}_{vehicle_name}", vehicle)
        run_closed_loop(vehicle, cfg, np.array([1.0, 0.0, 1.0]), 2 * cfg.controller.control_period)


class _CompileNotice:
    """A Numba ``numba:compile`` listener: the first compile's announcement, a line per kernel
    compiled (nested compiles, a kernel's callees, count with it), and while a compile runs
    in the main thread, SIGINT (and the CLI's SIGTERM) -> one line, exit 130."""

    def __init__(self, write: Callable[[str], None]):
        self.write = write
        self.depth = 0
        self.first = None
        self.done = 0
        self.saved = {}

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
            name = getattr(event.data.get("dispatcher"), "py_func", None)
            name = getattr(name, "__name__", "kernel").strip("_")
            self.write(f"compiling kernels: {self.done} ready ({name}), {time.perf_counter() - self.first:.0f} s")
            self._release()

    def _guard(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        from ..core.interrupts import stop_on_sigterm

        signals = [signal.SIGINT]
        if signal.getsignal(signal.SIGTERM) is stop_on_sigterm:
            signals.append(signal.SIGTERM)
        self.saved = {sig: signal.signal(sig, self._interrupted) for sig in signals}

    def _release(self) -> None:
        for sig, handler in self.saved.items():
            signal.signal(sig, handler)
        self.saved = {}

    def _interrupted(self, signum, frame) -> None:
        self.write("interrupted while compiling kernels (nothing written; the next run compiles again)")
        sys.stderr.flush()
        sys.stdout.flush()
        os._exit(INTERRUPTED_COMPILE_EXIT)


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
        notice._release()
