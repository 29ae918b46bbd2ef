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
from contextlib import contextmanager, nullcontext
from typing import Callable

import numpy as np

from ..core.errors import ExitCode
from ..core.interrupts import handler_below

__all__ = ["warmup", "FIRST_RUN_COMPILE_SECONDS", "compile_notices"]

#: Rough compile time of a first run's kernels (every law's closed loop, alone and as lanes, and
#: the open loop: what :func:`warmup` compiles), s: 86-104 s cold on the 2-core reference
#: machine, 94 s in a first `make reproduce` (docs/architecture.md, "Issue 20's targets: where
#: they stand").
FIRST_RUN_COMPILE_SECONDS = 90


def warmup(vehicle_name: str = "oid1", write: Callable[[str], None] | None = None) -> None:
    """Run, under every built-in law, a two-control-period closed loop on ``vehicle_name``,
    alone and as a lane of the batched kernel (the studies' path), then a short open-loop run.

    ``write``: the compile's lines (:func:`compile_notices`) go to it; None: quiet. One
    process: compiling the parts in several processes at once was measured no faster on two
    cores (each process compiles the shared plant and stack itself: docs/architecture.md,
    "Measured (issue 20)").
    """
    from ..control.laws import LAW_MODULES
    from ..vehicle.forms import load_vehicle
    from .open_loop import run_open_loop

    with compile_notices(write) if write is not None else nullcontext():
        vehicle = load_vehicle(vehicle_name)
        for law in LAW_MODULES:
            _warm_law(law.KIND, vehicle)
        run_open_loop(vehicle, {}, 0.2)


def _warm_law(kind: str, vehicle) -> None:
    """A two-control-period closed loop under the law ``kind``, alone and as a lane."""
    from ..control.laws import load_controller
    from .batched import run_lane_list
    from .closed_loop import prepare_run, run_closed_loop

    cfg = load_controller(f"{kind}_{vehicle.name}", vehicle)
    reference, duration = np.array([1.0, 0.0, 1.0]), 2 * cfg.controller.control_period
    run_closed_loop(vehicle, cfg, reference, duration)
    run_lane_list([prepare_run(vehicle, cfg, reference, duration)])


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
            self.write("interrupted while compiling kernels (no file half-written; the next run compiles again)")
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
