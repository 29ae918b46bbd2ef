"""Driving an :class:`~hybridauv.runtime.onboard.OnboardNode` from a clock over a link.

:func:`run_onboard` is the node's main loop: it waits for each period's start on the
node's clock (absolute schedule, see :mod:`hybridauv.runtime.clock`), hands the node what
arrived since the last period, publishes the command and then the status, and keeps the
deadline statistics. Received payloads are decoded on the transport's threads into an
:class:`Inbox` and handed over on the loop's thread, so the node itself is
single-threaded. The inbox keeps only the latest valid measurement and reference (the
ones replaced are counted as stale) and counts refusals by reason, so a flood of any size
costs a period one message: it never delays a command.

When ``stop`` is set (the CLI sets it on SIGINT/SIGTERM) the loop ends within 50 ms and
the node's safe command is published once.
"""

from __future__ import annotations

import threading
import time

from .clock import DeadlineStats, PeriodicSchedule, SimClock
from .messages import MAX_MESSAGE_BYTES, MessageError, decode, encode
from .onboard import OnboardNode

__all__ = ["POLL", "WAITING_STATUS_INTERVAL", "warm_up", "Inbox", "run_onboard"]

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


class Inbox:
    """What arrived since the last period (module doc); ``put`` from any thread, ``hand_over``
    on the loop's thread."""

    def __init__(self):
        self._lock = threading.Lock()
        self._latest: dict[str, tuple[dict, float]] = {}
        self._superseded = 0
        self._refused: dict[str, list] = {}  # reason -> [count, last error]
        self._commands: list[dict] = []

    def put(self, kind: str, payload: bytes, arrived: float) -> None:
        try:
            msg = decode(kind, payload)
        except MessageError as err:
            self.refused(err)
            return
        with self._lock:
            if kind == "command":
                if len(self._commands) < 16:
                    self._commands.append(msg)
                return
            self._superseded += kind in self._latest
            self._latest[kind] = (msg, arrived)

    def refused(self, err: MessageError) -> None:
        with self._lock:
            entry = self._refused.setdefault(err.reason, [0, err])
            entry[0] += 1
            entry[1] = err

    def hand_over(self, node: OnboardNode) -> None:
        """Give ``node`` what arrived: refusals counted, the latest messages accepted."""
        with self._lock:
            latest, self._latest = self._latest, {}
            superseded, self._superseded = self._superseded, 0
            refused, self._refused = self._refused, {}
            commands, self._commands = self._commands, []
        for count, err in refused.values():
            node.refuse(err, count)
        node.superseded(superseded)
        for msg in commands:
            node.heard_command(msg)
        for kind in ("reference", "measurement"):
            if kind in latest:
                node.accept(kind, *latest[kind])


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
    inbox = Inbox()

    def enqueue(kind):
        return lambda payload: inbox.put(kind, payload, clock.now())

    def too_large(kind):
        return lambda size: inbox.refused(MessageError("too_large", f"{kind} refused: {size} bytes, at most "
                                                                    f"{MAX_MESSAGE_BYTES}"))

    for kind in ("measurement", "reference", "command"):  # command: another node with this id
        link.subscribe(kind, enqueue(kind), too_large=too_large(kind))
    if isinstance(clock, SimClock):
        def on_clock(payload):
            try:
                msg = decode("clock", payload)
                clock.update(msg["stamp"], msg["rate"], msg["epoch"])
            except MessageError as err:
                inbox.refused(err)

        link.subscribe("clock", on_clock, too_large=too_large("clock"))

    def drain():
        inbox.hand_over(node)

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
