"""Ctrl-C between the chunks of a jitted loop.

A Numba kernel never returns to the interpreter while it runs, so Python's SIGINT handler
(which raises ``KeyboardInterrupt``) cannot act inside it. Long loops therefore run in
chunks of bounded wall time; :func:`sigint_flag` replaces the handler during the loop by
one that only records the signal, and the loop checks the flag between chunks and stops
with its log so far. Recording (rather than raising) means the interrupt can never land
between a kernel's return and the bookkeeping of what it wrote.
"""

from __future__ import annotations

import os
import signal
import threading
from contextlib import contextmanager

__all__ = ["CHUNK_PLANT_STEPS", "InterruptFlag", "stop_on_sigterm", "sigint_flag", "die_with_parent",
           "DIE_WITH_ENV", "die_with_parent_if_asked", "NotInFinalisers", "deliver_deferred", "handler_below"]

#: Plant steps per chunk of a jitted loop: ~0.1 s of wall time at ~500k steps/s, so a
#: Ctrl-C is acted on within a fraction of a second.
CHUNK_PLANT_STEPS = 50_000


class InterruptFlag:
    """Set when SIGINT (or the CLI's SIGTERM) arrived during a :func:`sigint_flag` block."""

    def __init__(self) -> None:
        self.raised = False
        self.signum = signal.SIGINT

    def __bool__(self) -> bool:
        return self.raised

    def pass_on(self) -> None:
        """Deliver the recorded signal again, to the handlers restored after the block: a
        loop that finished anyway must not swallow it (a study's next run would start)."""
        if self.raised:
            signal.raise_signal(self.signum)


def stop_on_sigterm(signum, frame):
    """The command line's SIGTERM handler: stop as Ctrl-C does. SIGTERM is what a job
    scheduler or a process manager sends; without this it would kill the process with
    nothing kept. Inside a :func:`sigint_flag` block it is recorded like SIGINT."""
    raise KeyboardInterrupt("terminated (SIGTERM)")


class NotInFinalisers:
    """A signal handler that is never lost in a finaliser.

    Python ignores an exception raised in a ``__del__`` (it prints "Exception ignored in"
    and goes on), and a signal's handler runs in whatever Python code the main thread is
    executing when the signal arrives. A handler that stops the process by raising
    (KeyboardInterrupt, SystemExit) therefore loses the signal when it lands in a
    finaliser: a Dask ``Future``'s ``__del__`` runs after every result of a study's loop,
    and a Ctrl-C to ``tune`` once went unheeded for 20 min that way. Wrapped in this, the
    handler is called at once anywhere else; inside a ``__del__`` the signal is only
    recorded, and :func:`deliver_deferred`, which the studies' loops call between steps,
    calls the handler then, in ordinary code.
    """

    def __init__(self, handler):
        self.handler = handler

    def __call__(self, signum, frame):
        if _in_finaliser(frame):
            _DEFERRED.append((self.handler, signum))
            return
        self.handler(signum, frame)


# Signals and their handlers belong to the process, so does the record of the signals a
# finaliser deferred (main thread only: only it runs Python's signal handlers).
_DEFERRED: list = []


def _in_finaliser(frame) -> bool:
    while frame is not None:
        if frame.f_code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def deliver_deferred() -> None:
    """Call the handler of every signal :class:`NotInFinalisers` deferred (it raises as the
    handler does: KeyboardInterrupt for Ctrl-C); nothing if none was, or off the main thread."""
    if threading.current_thread() is not threading.main_thread():
        return
    while _DEFERRED:
        handler, signum = _DEFERRED.pop(0)
        handler(signum, None)


def handler_below(handler):
    """The handler a :class:`NotInFinalisers` wraps (``handler`` itself if it wraps none)."""
    return handler.handler if isinstance(handler, NotInFinalisers) else handler


@contextmanager
def sigint_flag():
    """Record SIGINT in the yielded :class:`InterruptFlag` instead of raising.

    SIGTERM is recorded too where the process stops on it as on Ctrl-C
    (:func:`stop_on_sigterm`, the CLI); elsewhere (a library user, a worker that ends on
    SIGTERM) its handler is left alone. Only the main thread can own signal handlers:
    elsewhere (a Dask worker thread) the flag stays unset and the block runs as it is. The
    previous handlers are restored on exit.
    """
    flag = InterruptFlag()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def record(signum, frame):
        flag.raised, flag.signum = True, signum

    record.records_only = True  # acted on between chunks: a compile's guard stops at once instead (warmup.py)

    signals = [signal.SIGINT]
    if handler_below(signal.getsignal(signal.SIGTERM)) is stop_on_sigterm:
        signals.append(signal.SIGTERM)
    previous = {sig: signal.signal(sig, record) for sig in signals}
    try:
        yield flag
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def die_with_parent(parent_pid: int) -> None:
    """End this process when its parent dies (even by SIGKILL).

    Linux delivers SIGKILL to this process when the parent exits (``PR_SET_PDEATHSIG``);
    if the parent is already gone, it exits at once. Elsewhere: no-op.
    """
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        return
    if os.getppid() != parent_pid:
        os._exit(1)


#: Environment variable naming the pid a node process must die with (set by ``sil``).
DIE_WITH_ENV = "HYBRIDAUV_DIE_WITH"


def die_with_parent_if_asked() -> None:
    """:func:`die_with_parent` of the pid in :data:`DIE_WITH_ENV`, if set (``sil``'s children:
    a ``kill -9`` of ``sil`` leaves no node running)."""
    pid = os.environ.get(DIE_WITH_ENV, "")
    if pid.isdigit():
        die_with_parent(int(pid))
