"""The plant as a node: ``hybridauv vehicle-sim``.

:class:`VehicleSimulator` is the plain part: the plant state, the latest command (held,
zero-order, between commands; the actuator dynamics are the plant's), one RK4 step at a
time, and the messages it publishes. :func:`run_vehicle_sim` paces it at ``rate`` x real
time on the monotonic clock and talks over a link:

* every sensor period (default 0.1 s of simulated time) a ``measurement`` (the plant's
  [eta, nu] plus the seeded noise, and the actuator states as ``actuator_feedback``);
* every clock period (default 0.1 s) a ``clock`` message, always after the measurement
  of the same instant, so a node on simulated time sees the measurement of a period's
  start before the period starts;
* each plant step [t, t + h] is integrated when the wall clock reaches t + h, with the
  last command received by then.

Commands are checked before use: schema, actuator names and units, and each value inside
its actuator's limits (reason ``envelope``); a refused one is counted by reason and logged
(the first of each reason, then at most every 5 s). The first onboard node heard commands the
vehicle; commands of another node instance with the same id are refused (reason
``second_node``) and reported, until the first has been silent for the watchdog time.

**Watchdog.** When no command has been accepted for ``watchdog`` s of simulated time
(default 2 s = 4 control periods of 0.5 s) the simulator applies the vehicle's safe
action (``[safe_action]`` of the vehicle file) and says so; a fresh command ends it. A
run that ends with the watchdog on ended without a controller (``vehicle-sim`` exits 1).
With ``stop_after``, a simulator without a command for that long stops by itself.
"""

from __future__ import annotations

import math
import os
import threading
import time

import numpy as np

from ..actuators.models import command_units
from ..core.errors import ConfigError, SimulationDiverged
from ..core.state import ACTUATORS_START, N_MEAS
from ..runtime.messages import MALFORMED_REASONS, MAX_MESSAGE_BYTES, MessageError, decode
from ..runtime.onboard import check_actuator_values
from .plant import STATUS_MESSAGES, STATUS_OK, build_plant, _check_state, initial_state, _make_workspace, _rk4_step

__all__ = ["VehicleSimulator", "DEFAULT_WATCHDOG", "check_rate", "run_vehicle_sim"]


class VehicleSimulator:
    """The plant of ``vehicle`` stepped one plant step at a time (module doc).

    Parameters
    ----------
    vehicle : Vehicle
    h : float
        Plant step, s.
    eta0, nu0 : (6,) array_like, optional
        Initial pose (m, rad; NED) and velocity (m/s, rad/s; body); zero if None.
    actuators0 : (n_act,) array_like, optional
        Initial actuator states (rpm, N, rad), also the command held until the first one
        arrives; at rest (zero) if None. A scenario's start gives them
        (:func:`hybridauv.scenarios.runner.start_state`: the trim the in-process run starts from).
    current : callable, optional
        ``current(t) -> (3,)`` ocean current (m/s, NED) at simulated time t, held over a
        sensor period; none if None.
    noise_std : (12,) array_like, optional
        Standard deviation of the noise added to the measured [eta, nu] (SI).
    seed : int, optional
        Seed of the noise.
    log : callable, optional
        ``log(line)`` for what an operator must know (a second node, the watchdog).
    """

    def __init__(self, vehicle, h: float = 0.02, eta0=None, nu0=None, current=None, noise_std=None,
                 seed: int | None = None, log=None, actuators0=None):
        self.vehicle = vehicle
        self.plant = build_plant(vehicle)
        self.h = float(h)
        self.x = initial_state(self.plant, eta=eta0, nu=nu0, actuators=actuators0)
        self.step_index = 0
        self.cmd = self.x[ACTUATORS_START:].copy()
        self.names = [a.name for a in vehicle.actuators]
        self._current_of = current
        self.current = np.zeros(3) if current is None else np.asarray(current(0.0), dtype=float)
        self._noise = None if noise_std is None or not np.any(noise_std) else np.asarray(noise_std, dtype=float)
        self._rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
        self._ws = _make_workspace(self.x.shape[0])
        self._lock = threading.Lock()
        self._pending: np.ndarray | None = None
        self.commands_received = 0
        self.malformed = dict.fromkeys((*MALFORMED_REASONS, "second_node"), 0)
        self.last_error = ""
        self._refusal_logged_at: dict[str, float] = {}  # reason -> monotonic s of its last log line
        self._seq = 0
        self.units = command_units(self.plant.act)
        self._log = log or (lambda line: None)
        #: called with each accepted command (decoded; on the receiving thread): what the
        #: simulator applies, not every command on the wire (a refused one is only counted)
        self.on_accepted = lambda msg: None
        self.instance = ""  # the node instance commanding the vehicle
        self._instance_at = -math.inf  # monotonic time of its last accepted command, s
        self.other_instances: set[str] = set()
        #: silence (wall s) after which another node instance may take over; run_vehicle_sim
        #: sets it from the watchdog time
        self.takeover_after = 2.0
        self.last_command_t = 0.0  # simulated time of the last accepted command, s
        self.watchdog_on = False
        self.safe_command = np.zeros(self.plant.n_act)
        for name, value in vehicle.safe_action.commands.items():
            self.safe_command[vehicle.actuator_index(name)] = value

    @property
    def t(self) -> float:
        """Simulated time, s."""
        return self.step_index * self.h

    def receive_command(self, payload: bytes) -> bool:
        """A ``command`` payload arrived (any thread); it applies from the next plant step."""
        try:
            msg = decode("command", payload)
            check_actuator_values(msg["actuators"], self.names, self.units, "command")
            cmd = self.cmd.copy() if self._pending is None else self._pending.copy()
            lo, hi = self.plant.act.cmd_min, self.plant.act.cmd_max
            for item in msg["actuators"]:
                j = self.names.index(item["name"])
                if not lo[j] <= item["value"] <= hi[j]:
                    raise MessageError("envelope", f"command refused: {item['name']} = {item['value']:g} "
                                                   f"{item['unit']}, outside the actuator's limits "
                                                   f"[{lo[j]:g}, {hi[j]:g}]")
                cmd[j] = item["value"]
            self._check_instance(msg)
        except MessageError as err:
            self.refuse(err.reason, str(err))
            return False
        with self._lock:
            self._pending = cmd
            self.commands_received += 1
            self.last_command_t = self.t
        self.on_accepted(msg)
        return True

    def refuse(self, reason: str, why: str) -> None:
        """Count a refused command under ``reason`` and say so: the first of each reason at
        once, later ones at most every REFUSAL_LOG_INTERVAL s (wall) per reason, with the count,
        so that a flood does not flood the log (a second node is logged by its own line)."""
        now = time.monotonic()
        with self._lock:
            self.malformed[reason] += 1
            self.last_error = why
            n = self.malformed[reason]
            last = self._refusal_logged_at.get(reason, -math.inf)
            due = reason != "second_node" and now - last >= REFUSAL_LOG_INTERVAL
            if due:
                self._refusal_logged_at[reason] = now
        if due:
            self._log(f"vehicle-sim: {why} ({reason}; {n} so far)")

    def _check_instance(self, msg: dict) -> None:
        """One node commands the vehicle: another instance is refused while it is heard."""
        now = time.monotonic()
        instance = msg["instance"]
        if instance != self.instance:
            if now - self._instance_at < self.takeover_after:
                if instance not in self.other_instances:
                    self.other_instances.add(instance)
                    self._log(f"vehicle-sim {msg['node']}: a second onboard node with this id (instance {instance}) "
                              f"commands the vehicle while instance {self.instance} does: its commands are refused")
                raise MessageError("second_node", f"command refused: instance {instance}, the vehicle follows "
                                                  f"{self.instance}")
            if self.instance:
                self._log(f"vehicle-sim {msg['node']}: onboard node instance {instance} takes over from "
                          f"{self.instance} (silent {now - self._instance_at:.1f} s)")
            self.instance = instance
        self._instance_at = now

    def watch(self, watchdog: float) -> None:
        """The watchdog (module doc): the safe action after ``watchdog`` s (simulated) without
        an accepted command, logged when it starts and when commands come back."""
        with self._lock:
            silent = self.t - self.last_command_t
            if silent >= watchdog - 1e-9 and not self.watchdog_on and self._pending is None:
                self.watchdog_on = True
                self.cmd = self.safe_command.copy()
                self._log(f"vehicle-sim: no command for {silent:.2f} s at t = {self.t:.2f} s: safe action "
                          f"'{self.vehicle.safe_action.name}' applied (watchdog {watchdog:g} s)")
            elif self.watchdog_on and silent < watchdog - 1e-9:
                self.watchdog_on = False
                self._log(f"vehicle-sim: commands again at t = {self.t:.2f} s: watchdog off")

    def step(self) -> None:
        """One plant step with the latest command; raises SimulationDiverged out of the envelope."""
        with self._lock:
            if self._pending is not None:
                self.cmd, self._pending = self._pending, None
        _rk4_step(self.plant, self.x, self.cmd, self.current, self.h, self._ws, self.x)
        self.step_index += 1
        status = _check_state(self.plant, self.x)
        if status != STATUS_OK:
            raise SimulationDiverged(f"{self.vehicle.name}: {STATUS_MESSAGES[status]} at t = {self.t:.2f} s",
                                     self.t, self.x.copy())

    def update_current(self) -> None:
        if self._current_of is not None:
            self.current = np.asarray(self._current_of(self.t), dtype=float)

    def measurement_message(self) -> dict:
        m = self.x[:N_MEAS].copy()
        if self._noise is not None:
            m += self._rng.standard_normal(N_MEAS) * self._noise
        msg = {"seq": self._seq, "stamp": self.t, "eta": [float(v) for v in m[:6]],
               "nu": [float(v) for v in m[6:]],
               "actuator_feedback": [{"name": n, "value": float(v), "unit": u}
                                     for n, v, u in zip(self.names, self.x[ACTUATORS_START:], self.units)],
               "commanded_by": self.instance}  # a refused second node learns it is one
        self._seq += 1
        return msg


def _steps(period: float, h: float, what: str) -> int:
    if not (period > 0 and math.isfinite(period)):
        raise ConfigError(f"{what} {period} s: must be a finite number > 0")
    n = int(round(period / h))
    if n < 1 or abs(n * h - period) > 1e-9 * max(1.0, period):
        raise ConfigError(f"{what} {period} s must be a multiple of the plant step {h} s")
    return n


#: Wall s between two log lines of refused commands of one reason.
REFUSAL_LOG_INTERVAL = 5.0

#: Default watchdog, s of simulated time (4 control periods of 0.5 s).
DEFAULT_WATCHDOG = 2.0


def check_rate(rate: float, option: str = "--rate") -> float:
    """A simulated-time rate in (0, MAX_RATE] (ConfigError otherwise)."""
    from ..runtime.messages import MAX_RATE

    if not (rate > 0 and math.isfinite(rate) and rate <= MAX_RATE):
        raise ConfigError(f"{option} {rate}: must be a number in (0, {MAX_RATE:g}] (simulated s per wall s; "
                          f"above {MAX_RATE:g}x a 0.5 s control period lasts under 5 ms of wall time)")
    return float(rate)


def run_vehicle_sim(sim: VehicleSimulator, link, rate: float, stop: threading.Event, duration: float | None = None,
                    sensor_period: float = 0.1, clock_period: float = 0.1,
                    wait_for_controller: float | None = 30.0, watchdog: float = DEFAULT_WATCHDOG,
                    stop_after: float | None = None) -> float:
    """Run ``sim`` at ``rate`` x real time until ``stop`` or ``duration`` s simulated.

    ``wait_for_controller`` (s, wall): first wait for a ``status`` message of the onboard
    node (so that it is subscribed before the simulated clock starts); None: start at once.
    ``watchdog``: s of simulated time without an accepted command before the safe action;
    ``stop_after`` (s, simulated; None: never): without one for that long, stop (logged).
    Returns the simulated time reached.
    """
    check_rate(rate)
    if not (watchdog > 0 and math.isfinite(watchdog)):
        raise ConfigError(f"--watchdog {watchdog}: must be a finite number > 0 s (simulated)")
    sensor_every = _steps(sensor_period, sim.h, "sensor period")
    clock_every = _steps(clock_period, sim.h, "clock period")
    n_steps = None if duration is None else _steps(duration, sim.h, "duration")
    sim.takeover_after = max(0.5, watchdog / rate)

    def too_large(size):
        sim.refuse("too_large", f"command refused: {size} bytes, at most {MAX_MESSAGE_BYTES}")

    link.subscribe("command", sim.receive_command, too_large=too_large)
    if wait_for_controller is not None:
        heard = threading.Event()
        link.subscribe("status", lambda payload: heard.set())
        deadline = time.monotonic() + wait_for_controller
        while not heard.is_set() and not stop.is_set():
            if time.monotonic() > deadline:
                from .warmup import FIRST_RUN_COMPILE_SECONDS

                raise ConfigError(f"no onboard node answered on hybridauv/{link.node_id}/status within "
                                  f"{wait_for_controller:g} s (is it running, on a connected endpoint? A node's "
                                  f"first run compiles its kernels before it listens, about "
                                  f"{FIRST_RUN_COMPILE_SECONDS} s: give --wait-for-controller "
                                  f"{2 * FIRST_RUN_COMPILE_SECONDS})")
            heard.wait(0.05)
    epoch = f"{os.getpid()}-{time.monotonic_ns()}"

    def publish_clock():
        link.publish("clock", {"seq": sim.step_index // clock_every, "stamp": sim.t, "rate": float(rate),
                               "epoch": epoch})

    link.publish("measurement", sim.measurement_message())
    publish_clock()
    wall0 = time.monotonic()
    while not stop.is_set() and (n_steps is None or sim.step_index < n_steps):
        target = wall0 + (sim.step_index + 1) * sim.h / rate
        delay = target - time.monotonic()
        if delay > 0 and stop.wait(delay):
            break
        sim.watch(watchdog)
        if stop_after is not None and sim.t - sim.last_command_t >= stop_after - 1e-9:
            sim._log(f"vehicle-sim {link.node_id}: no command for {sim.t - sim.last_command_t:.2f} s at "
                     f"t = {sim.t:.2f} s: stopping (--stop-after {stop_after:g} s)")
            break
        sim.step()
        if sim.step_index % sensor_every == 0:
            sim.update_current()
            link.publish("measurement", sim.measurement_message())
        if sim.step_index % clock_every == 0:
            publish_clock()
    return sim.t
