"""What a node says while it runs: a status line about once a second, a line per mode change.

:class:`NodeReport` (the onboard node) and :class:`SimulatorReport` (``vehicle-sim``) are
fed the messages their own session sees (what the node publishes and receives: Zenoh
delivers a session's publications to its own subscribers) and write through
:mod:`logging` (logger ``hybridauv.onboard`` / ``hybridauv.vehicle_sim``): the CLI's
``--log-level`` and ``--quiet`` choose what reaches the terminal.

* INFO, at most once per ``interval`` s of wall time: ``t``, mode, health, depth, speed
  and heading (with their references on the onboard node);
* WARNING on every mode change to ``hold``, ``safe`` or ``shutdown``, INFO on a change to
  ``control`` or ``resuming``, each with its reason (from the status flags);
* the simulator: the mode of the commands it accepts (a refused command is counted, not
  reported as applied: ``vehicle-sim`` feeds its report from
  :attr:`~hybridauv.simulation.vehicle_node.VehicleSimulator.on_accepted`), and when the
  onboard node shuts down (the watchdog's lines say when it loses its controller).
"""

from __future__ import annotations

import logging
import time

__all__ = ["STATUS_INTERVAL", "mode_reason", "NodeReport", "SimulatorReport", "configure_logging"]

#: s of wall time between two status lines.
STATUS_INTERVAL = 1.0

_LEVEL_OF_MODE = {"control": logging.INFO, "resuming": logging.INFO, "hold": logging.WARNING,
                  "safe": logging.WARNING, "shutdown": logging.WARNING, "waiting": logging.INFO}


def mode_reason(status: dict, timeout_periods: int | None = None, resume_periods: int | None = None) -> str:
    """Why the node is in the mode of ``status`` (from its flags), in words."""
    flags, mode = status["flags"], status["state"]
    if mode == "safe":
        if flags["reference_missing"]:
            return "no reference received yet (a node without a goal does not move)"
        if flags["measurement_timeout"]:
            n = f"{timeout_periods} " if timeout_periods else ""
            return f"no valid measurement for {n}periods (measurement timeout)"
        return "safe action"
    if mode == "hold":
        return "no fresh measurement this period: last command held"
    if mode == "resuming":
        n = f" over {resume_periods} periods" if resume_periods else ""
        return f"measurements again: blending back from the safe command{n}"
    if mode == "shutdown":
        return "stop requested (SIGINT/SIGTERM): safe command sent"
    if mode == "control":
        return "fresh measurements and a reference"
    return "waiting for the simulated clock"


class NodeReport:
    """The onboard node's lines (module doc); ``feed(kind, msg)`` with decoded messages."""

    def __init__(self, node_id: str, logger: logging.Logger | None = None, interval: float = STATUS_INTERVAL,
                 timeout_periods: int | None = None, resume_periods: int | None = None, clock=time.monotonic):
        self.node_id = node_id
        self.logger = logger or logging.getLogger("hybridauv.onboard")
        self.interval = interval
        self.timeout_periods, self.resume_periods = timeout_periods, resume_periods
        self._clock = clock
        self._last_line = -float("inf")
        self._mode: str | None = None
        self._measurement: dict | None = None

    def feed(self, kind: str, msg: dict) -> None:
        if kind == "measurement":
            self._measurement = msg
        elif kind == "status":
            self._status(msg)

    def _status(self, status: dict) -> None:
        mode = status["state"]
        if mode != self._mode:
            self.logger.log(_LEVEL_OF_MODE.get(mode, logging.INFO), "onboard %s: t = %.2f s: mode %s -> %s: %s",
                            self.node_id, status["stamp"], self._mode or "start", mode,
                            mode_reason(status, self.timeout_periods, self.resume_periods))
            self._mode = mode
        now = self._clock()
        if now - self._last_line >= self.interval and mode != "waiting":
            self._last_line = now
            u_d, psi_d, z_d = status["reference"]
            m = self._measurement
            state = ("no measurement yet" if m is None else
                     f"depth {m['eta'][2]:.2f} m (ref {z_d:.2f}), speed {m['nu'][0]:.2f} m/s (ref {u_d:.2f}), "
                     f"heading {m['eta'][5]:.3f} rad (ref {psi_d:.3f})")
            self.logger.info("onboard %s: t = %.2f s, mode %s, health %s; %s", self.node_id, status["stamp"], mode,
                             status["health"], state)


class SimulatorReport:
    """``vehicle-sim``'s lines (module doc); ``feed(kind, msg)`` with decoded messages."""

    def __init__(self, node_id: str, logger: logging.Logger | None = None, interval: float = STATUS_INTERVAL,
                 clock=time.monotonic):
        self.node_id = node_id
        self.logger = logger or logging.getLogger("hybridauv.vehicle_sim")
        self.interval = interval
        self._clock = clock
        self._last_line = -float("inf")
        self._mode: str | None = None
        self._command_t: float | None = None

    def feed(self, kind: str, msg: dict) -> None:
        if kind == "command":
            self._command_t = msg["stamp"]
            if msg["mode"] != self._mode:
                level = _LEVEL_OF_MODE.get(msg["mode"], logging.INFO)
                what = {"shutdown": f"the onboard node {msg['node']} shut down: its safe command "
                                    f"'{msg['safe_action']}' is applied until the next command",
                        "safe": f"the onboard node {msg['node']} commands its safe action '{msg['safe_action']}'"}
                self.logger.log(level, "vehicle-sim %s: t = %.2f s: commands in mode %s%s", self.node_id, msg["stamp"],
                                msg["mode"], f": {what[msg['mode']]}" if msg["mode"] in what else "")
                self._mode = msg["mode"]
        elif kind == "measurement":
            now = self._clock()
            if now - self._last_line >= self.interval:
                self._last_line = now
                last = "no command yet" if self._command_t is None else \
                    f"last command ({self._mode}) of t = {self._command_t:.2f} s"
                self.logger.info("vehicle-sim %s: t = %.2f s, depth %.2f m, speed %.2f m/s, heading %.3f rad; %s",
                                 self.node_id, msg["stamp"], msg["eta"][2], msg["nu"][0], msg["eta"][5], last)


def configure_logging(level: str, quiet: bool) -> None:
    """The CLI's logging: ``level`` (debug, info, warning, error), WARNING if ``quiet``; one
    line per record on stderr, wall-clock time first."""
    handler = logging.StreamHandler()
    handler.setFormatter(logging.Formatter("%(asctime)s.%(msecs)03d %(levelname)s %(message)s", "%H:%M:%S"))
    root = logging.getLogger("hybridauv")
    root.handlers[:] = [handler]
    root.setLevel(logging.WARNING if quiet else getattr(logging, level.upper()))
    root.propagate = False
