"""Forked worker processes (the reproduction's and the sensitivity study's): results by
index, errors raised in the parent, a dead worker named, a stubborn one killed."""

from __future__ import annotations

import os
import signal
import time

import pytest

from hybridauv.studies.forked import STOP_GRACE_S, ForkedWorkers, WorkerDied


def square_with_pid(x):
    return x * x, os.getpid()


def test_every_item_once_by_index_on_several_processes():
    with ForkedWorkers(square_with_pid, 2) as pool:
        got = dict(pool.results(range(20)))
    assert {k: v[0] for k, v in got.items()} == {k: k * k for k in range(20)}
    assert len({pid for _, pid in got.values()}) == 2 and os.getpid() not in {pid for _, pid in got.values()}


def fail_on_three(x):
    if x == 3:
        raise ValueError(f"bad item {x}")
    return x


def test_an_error_in_a_job_is_raised_in_the_parent():
    with pytest.raises(ValueError, match="bad item 3"):
        with ForkedWorkers(fail_on_three, 2) as pool:
            list(pool.results(range(6)))


def die_on_two(x):
    if x == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    return x


def test_a_worker_that_dies_is_an_error_not_a_hang():
    with pytest.raises(WorkerDied, match="exit code -9"):
        with ForkedWorkers(die_on_two, 2) as pool:
            list(pool.results(range(4)))


def ignore_sigterm_and_sleep(x):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    time.sleep(60)
    return x


def test_stop_kills_a_worker_that_ignores_sigterm():
    pool = ForkedWorkers(ignore_sigterm_and_sleep, 1)
    pool._conns[0].send((0, 0))  # a job that never ends
    time.sleep(0.5)
    t0 = time.monotonic()
    pool.stop()
    assert time.monotonic() - t0 < STOP_GRACE_S + 2.0
    assert not pool._procs[0].is_alive()
