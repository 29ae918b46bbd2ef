"""Driving an :class:`~hybridauv.runtime.onboard.OnboardNode` from a clock over a link.

:func:`run_onboard` is the node's main loop: it waits for each period's start on the
node's clock (absolute schedule, see :mod:`hybridauv.runtime.clock`), hands the node what
arrived since the last period, publishes the command and then the status, and keeps the
deadline statistics. Received payloads are queued by the transport's threads and handed
over on the loop's thread, so the node itself is single-threaded.

When ``stop`` is set (the CLI sets it on SIGINT/SIGTERM) the loop ends within 50 ms and
the node's safe command is published once.
"""

from __future__ import annotations

import queue
import threading
import time

from .clock import DeadlineStats, PeriodicSchedule, SimClock
from .messages import MessageError, decode, encode
from .onboard import OnboardNode

#: Longest wait between checks of ``stop`` (s, wall clock).
POLL = 0.05
#: Status interval while waiting for a simulated clock to start (s, wall clock).
WAITING_STATUS_INTERVAL = 0.2


def warm_up(node: OnboardNode) -> None:
    """One period of a throwaway twin of ``node`` (same stack and vehicle), messages encoded:
    the node's first real period pays no first-call costs (kernel load, lazy imports)."""
    twin = OnboardNode(node.node_id, node.vehicle, node.stack, node.safety, reference=lambda t: (0.0, 0.0, 0.0))
    twin.receive("measurement", encode("measurement", {"seq": 0, "stamp": 0.0, "eta": [0.0] * 6,
                                                        "nu": [0.0] * 6}), 0.0)
    encode("command", twin.tick(0.0))
    encode("status", twin.status_message(0.0, DeadlineStats(deadline=node.period).summary()))


def run_onboard(node: OnboardNode, link, clock, stop: threading.Event, phase: float = 0.0,
                max_periods: int | None = None) -> DeadlineStats:
    """Run ``node`` until ``stop`` is set (or ``max_periods`` periods); returns the statistics.

    Parameters
    ----------
    node : OnboardNode
    link : :class:`~hybridauv.runtime.transport.Link` (or anything with ``publish`` and
        ``subscribe``)
    clock : WallClock or SimClock
    stop : threading.Event
    phase : float
        s, offset of the periods from the clock's zero (``0 <= phase < period``).
    """
    schedule = PeriodicSchedule(node.period, phase)
    stats = DeadlineStats(deadline=node.period)
    inbox: queue.SimpleQueue = queue.SimpleQueue()

    def enqueue(kind):
        return lambda payload: inbox.put((kind, payload, clock.now()))

    link.subscribe("measurement", enqueue("measurement"))
    link.subscribe("reference", enqueue("reference"))
    if isinstance(clock, SimClock):
        def on_clock(payload):
            try:
                msg = decode("clock", payload)
            except MessageError as err:
                inbox.put(("refused", err, 0.0))
                return
            clock.update(msg["stamp"], msg["rate"], msg["epoch"])

        link.subscribe("clock", on_clock)

    def drain():
        while True:
            try:
                kind, payload, arrived = inbox.get_nowait()
            except queue.Empty:
                return
            if kind == "refused":
                node.refuse(payload)
            else:
                node.receive(kind, payload, arrived)

    def wait(seconds):
        if isinstance(clock, SimClock):
            clock.wake.wait(min(seconds, POLL))
            clock.wake.clear()
        else:
            stop.wait(min(seconds, POLL))

    while not stop.is_set() and not clock.started:
        drain()
        link.publish("status", node.status_message(0.0, stats.summary(), state="waiting"))
        clock.wake.wait(WAITING_STATUS_INTERVAL)  # a SimClock: the first clock message ends the wait

    epoch = clock.epoch
    k = schedule.first_at_or_after(clock.first_stamp())
    periods = 0
    while not stop.is_set() and (max_periods is None or periods < max_periods):
        start = schedule.start(k)
        while not stop.is_set() and clock.epoch == epoch and not clock.due(start):
            wait(clock.wall_until(start))
        if stop.is_set():
            break
        if clock.epoch != epoch:  # a restarted simulator: its time starts again
            epoch = clock.epoch
            k = schedule.first_at_or_after(clock.first_stamp())
            continue
        started, wall_start = clock.now(), time.monotonic()
        drain()
        link.publish("command", node.tick(start))
        sent, wall_sent = clock.deadline_time(), time.monotonic()
        stats.record(start, started, sent, clock.rate, wall_start, wall_sent)
        link.publish("status", node.status_message(start, stats.summary()))
        periods += 1
        k += 1
        behind = schedule.first_at_or_after(clock.now()) - 1 - k
        if behind > 0:  # more than a whole period late: those periods are lost
            stats.skipped(behind)
            k += behind
    t_stop = clock.now()
    drain()
    link.publish("command", node.shutdown_command(t_stop))
    link.publish("status", node.status_message(t_stop, stats.summary()))
    return stats
