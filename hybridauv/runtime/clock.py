"""Clocks and the periodic schedule of the onboard node.

The schedule is absolute: period k starts at ``phase + k * period`` on the node's clock,
so sleeping late in one period never shifts the next (no drift). A node's clock is either

* :class:`WallClock`: the monotonic clock of the machine (a vehicle, or a bench at 1x);
* :class:`SimClock`: the simulated time published by ``hybridauv vehicle-sim`` on the
  ``clock`` topic. Between clock messages it extrapolates at the published rate, so
  timeouts still run if the simulator dies (the clock "freewheels"); a new ``epoch`` (a
  restarted simulator) re-bases it.

A clock message is believed only if a simulator could have sent it: within an epoch the
time never goes back and never jumps further than ``rate x`` (wall time since the last
message + :data:`CLOCK_SLACK`); a new epoch is taken only after the current one has been
silent for :data:`EPOCH_SILENCE` s of wall time, and an epoch once left is never taken
again (a forged or second simulator cannot shift, stop or rewind the node's time). The
rate itself is bounded by the schema (:data:`hybridauv.runtime.messages.MAX_RATE`).

Every clock takes its monotonic source as an argument, so tests drive it by hand.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from .messages import MessageError

__all__ = ["CLOCK_SLACK", "EPOCH_SILENCE", "WallClock", "SimClock", "PeriodicSchedule", "DeadlineStats"]

#: s of wall time added to the elapsed time when judging a clock jump (messages bunch up
#: on a loaded machine or after a simulator's catch-up).
CLOCK_SLACK = 1.0
#: s of wall time the current epoch must have been silent before another one is taken.
EPOCH_SILENCE = 0.5


class WallClock:
    """Node time = monotonic seconds since the clock was made; ``rate`` 1."""

    def __init__(self, monotonic=time.monotonic):
        self._monotonic = monotonic
        self._t0 = monotonic()
        self.epoch = "wall"
        self.wake = threading.Event()  # never set: waits on it are plain sleeps

    @property
    def started(self) -> bool:
        return True

    @property
    def rate(self) -> float:
        return 1.0

    def now(self) -> float:
        return self._monotonic() - self._t0

    def first_stamp(self) -> float:
        """Node time from which periods are scheduled (now, for a wall clock)."""
        return self.now()

    def deadline_time(self) -> float:
        """The time a command's deadline is judged on (now, for a wall clock)."""
        return self.now()

    def due(self, t: float) -> bool:
        """Has node time ``t`` come?"""
        return self.now() >= t

    def wall_until(self, t: float) -> float:
        """Wall-clock seconds until node time ``t`` (0 if past)."""
        return max(0.0, t - self.now())


class SimClock:
    """Simulated time, following ``clock`` messages (see the module doc).

    Parameters
    ----------
    grace : float
        s of node time. A period is due when a clock message reports its start time, or,
        without one, when the extrapolated time has passed it by ``grace`` (the simulator
        is silent: the node keeps its periods, and its timeouts, on the last known rate).
    """

    def __init__(self, grace: float, monotonic=time.monotonic):
        self._monotonic = monotonic
        self.grace = float(grace)
        self._lock = threading.Lock()
        self._stamp = -math.inf  # last reported simulated time, s
        self._at = 0.0  # monotonic time it arrived, s
        self._rate = 1.0
        self.epoch = ""
        self._first = 0.0
        self._retired: set[str] = set()  # epochs left: never taken again
        self.wake = threading.Event()  # set on every clock message

    @property
    def started(self) -> bool:
        return self._stamp > -math.inf

    @property
    def rate(self) -> float:
        return self._rate

    def first_stamp(self) -> float:
        """The first simulated time reported in the current epoch, s: no period from it on
        is skipped, however late the node noticed the clock start."""
        with self._lock:
            return self._first

    def deadline_time(self) -> float:
        """The simulator's last reported time, s.

        A command is late when the simulated world has passed its deadline: when the
        simulator has reported a time beyond it. A silent simulator (the node
        freewheeling) makes no command late.
        """
        with self._lock:
            return self._stamp if self.started else 0.0

    def update(self, stamp: float, rate: float, epoch: str) -> bool:
        """A clock message arrived; returns True if it starts a new epoch.

        Raises MessageError (reason ``clock``) for a message the module doc refuses; the
        clock is then unchanged.
        """
        stamp, rate = float(stamp), float(rate)
        with self._lock:
            now = self._monotonic()
            new_epoch = epoch != self.epoch
            if new_epoch and self.started:
                silent = now - self._at
                if epoch in self._retired:
                    raise MessageError("clock", f"clock refused: epoch '{epoch}' was left before")
                if silent < EPOCH_SILENCE:
                    raise MessageError("clock", f"clock refused: epoch '{epoch}' while epoch '{self.epoch}' is "
                                                f"running (silent {silent:.2f} s < {EPOCH_SILENCE:g} s): "
                                                f"a second simulator?")
                self._retired.add(self.epoch)
            elif not new_epoch:
                if stamp < self._stamp:
                    raise MessageError("clock", f"clock refused: stamp {stamp:g} s before the last {self._stamp:g} s")
                allowed = max(self._rate, rate) * (now - self._at + CLOCK_SLACK)
                if stamp - self._stamp > allowed:
                    raise MessageError("clock", f"clock refused: a jump of {stamp - self._stamp:g} s, more than "
                                                f"rate x elapsed allows ({allowed:g} s)")
            if new_epoch:
                self._first = stamp
            self._stamp, self._at, self._rate, self.epoch = stamp, now, rate, epoch
        self.wake.set()
        return new_epoch

    def _extrapolated(self) -> float:
        return self._stamp + self._rate * (self._monotonic() - self._at)

    def now(self) -> float:
        with self._lock:
            if not self.started:
                return 0.0
            return max(self._stamp, self._extrapolated())

    def due(self, t: float) -> bool:
        with self._lock:
            return self.started and (self._stamp >= t or self._extrapolated() >= t + self.grace)

    def wall_until(self, t: float) -> float:
        with self._lock:
            if not self.started or self._rate <= 0.0:
                return math.inf
            return max(0.0, (t + self.grace - self._extrapolated()) / self._rate)


@dataclass(frozen=True)
class PeriodicSchedule:
    """Period k starts at ``phase + k * period`` (s, node time)."""

    period: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        if not (self.period > 0.0 and math.isfinite(self.period)):
            raise ValueError(f"period {self.period}: must be > 0 s")
        if not (0.0 <= self.phase < self.period):
            raise ValueError(f"phase {self.phase}: must be in [0, period)")

    def start(self, k: int) -> float:
        return self.phase + k * self.period

    def first_at_or_after(self, t: float) -> int:
        """Index of the first period starting at or after node time ``t``."""
        return max(0, math.ceil((t - self.phase) / self.period - 1e-9))


@dataclass
class DeadlineStats:
    """Deadline bookkeeping of the periods run (kept for the last ``capacity`` periods).

    A period misses its deadline when its command is sent more than ``deadline`` s after
    the period's scheduled start (on the clock's ``deadline_time``: for a simulated clock,
    the time the simulator has reported), or when it is skipped because the node fell a
    whole period behind. Lateness and compute times are kept in wall-clock ms.
    """

    deadline: float
    capacity: int = 4096
    ticks: int = 0
    misses: int = 0
    lateness_ms: np.ndarray = field(init=False)
    compute_ms: np.ndarray = field(init=False)
    start_wall: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.lateness_ms = np.zeros(self.capacity)
        self.compute_ms = np.zeros(self.capacity)
        self.start_wall = np.zeros(self.capacity)

    def record(self, scheduled: float, started: float, sent: float, rate: float, wall_start: float,
               wall_sent: float) -> bool:
        """One period: node times ``scheduled``/``started``/``sent`` (s) and wall times (s).

        Returns True if the period missed its deadline.
        """
        i = self.ticks % self.capacity
        self.lateness_ms[i] = (started - scheduled) / rate * 1e3 if rate > 0 else 0.0
        self.compute_ms[i] = (wall_sent - wall_start) * 1e3
        self.start_wall[i] = wall_start
        self.ticks += 1
        missed = sent - scheduled > self.deadline
        self.misses += int(missed)
        return missed

    def skipped(self, n: int) -> None:
        self.misses += n

    def _window(self, a: np.ndarray) -> np.ndarray:
        n = min(self.ticks, self.capacity)
        if self.ticks <= self.capacity:
            return a[:n]
        i = self.ticks % self.capacity
        return np.concatenate([a[i:], a[:i]])

    def summary(self) -> dict:
        late, comp = self._window(self.lateness_ms), self._window(self.compute_ms)
        starts = self._window(self.start_wall)
        intervals = np.diff(starts) * 1e3
        return {
            "ticks": self.ticks,
            "misses": self.misses,
            "lateness_p50_ms": float(np.median(late)) if late.size else 0.0,
            "lateness_max_ms": float(late.max()) if late.size else 0.0,
            "jitter_ms": float(intervals.std()) if intervals.size > 1 else 0.0,
            "compute_p99_ms": float(np.percentile(comp, 99)) if comp.size else 0.0,
        }
