"""The first run's compile notices (hybridauv/simulation/warmup.py): what SIGINT does during a
compile, over each kind of handler below it (the real process test is in
test_errors_interrupts.py). Events are fed by hand; ``os._exit`` is replaced by an exception."""

from __future__ import annotations

import signal
import types

import pytest

from hybridauv.core.interrupts import sigint_flag
from hybridauv.simulation import warmup


class Exited(Exception):
    pass


@pytest.fixture
def notice(monkeypatch):
    def fake_exit(code):
        raise Exited(code)

    monkeypatch.setattr(warmup.os, "_exit", fake_exit)
    lines = []
    saved = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    yield warmup._CompileNotice(lines.append), lines
    signal.signal(signal.SIGINT, saved)


def _event():
    return types.SimpleNamespace(data={"dispatcher": types.SimpleNamespace(py_func=_event)})


def test_the_first_compile_is_announced_and_each_kernel_counted(notice):
    n, lines = notice
    n.on_start(_event())
    n.on_start(_event())  # a callee: counted with its caller
    n.on_end(_event())
    n.on_end(_event())
    assert lines[0].startswith("compiling kernels: first run only, about ")
    assert lines[1].startswith("compiling kernels: 1 ready (event)") and len(lines) == 2


def test_ctrl_c_during_a_compile_over_pythons_handler_exits_130_and_the_guard_stays(notice):
    n, lines = notice
    n.on_start(_event())
    with pytest.raises(Exited) as err:
        signal.getsignal(signal.SIGINT)(signal.SIGINT, None)
    assert err.value.args[0] == 130 and lines[-1].startswith("interrupted while compiling kernels")
    n.on_end(_event())
    assert signal.getsignal(signal.SIGINT) == n._on_signal  # between compiles too
    n.last_end -= warmup.COMPILE_GAP_SECONDS + 1.0  # long after: Ctrl-C as everywhere else
    with pytest.raises(KeyboardInterrupt):
        signal.getsignal(signal.SIGINT)(signal.SIGINT, None)


def test_a_compile_inside_a_runs_loop_stops_at_once_and_the_loop_gets_its_handler_back(notice):
    n, _ = notice
    with sigint_flag() as flag:
        recorder = signal.getsignal(signal.SIGINT)
        n.on_start(_event())
        assert signal.getsignal(signal.SIGINT) == n._on_signal
        with pytest.raises(Exited):  # the recorder would act only after the compile
            n._on_signal(signal.SIGINT, None)
        n.on_end(_event())
        assert signal.getsignal(signal.SIGINT) is recorder and not flag
    assert n.below is not recorder  # nothing stale below the guard once the loop has ended


def test_a_commands_own_handler_is_called_during_a_compile(notice):
    n, _ = notice
    calls = []
    signal.signal(signal.SIGINT, lambda signum, frame: calls.append(signum))
    n.on_start(_event())
    n._on_signal(signal.SIGINT, None)
    n.on_end(_event())
    assert calls == [signal.SIGINT]
