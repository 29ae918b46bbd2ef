"""``hybridauv onboard``, ``vehicle-sim`` and ``sil``: the controller as a node over Zenoh.

Registered on the main group by :func:`register`; see ``docs/onboard.md``.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import re
import signal
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import click

from ..control.laws import law_kinds
from ..core.errors import ConfigError, ExitCode
from ..core.interrupts import die_with_parent_if_asked
from .options import default_out, formats_option, out_option, progress_option

__all__ = ["DEFAULT_ENDPOINT", "onboard_cmd", "vehicle_sim_cmd", "sil_cmd", "export_rosbag_cmd", "register"]

#: The default endpoint of the two-terminal bench: the onboard node listens, the
#: simulator connects.
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


#: s a node may take to stop after a stop signal (its safe command sent, its Zenoh session
#: closed); past it the process exits at once (exit 130), saying so: a Ctrl-C always ends it.
STOP_DEADLINE = 5.0


@contextlib.contextmanager
def _stop_on_signals(name: str | None = None, logger: logging.Logger | None = None):
    """An event set by SIGINT, SIGTERM or SIGHUP (a closed terminal: handled as SIGTERM; the
    loops check it at least every 50 ms); the previous handlers are restored on leaving.

    With a ``name`` (a node), the stop is bounded: a second signal, or STOP_DEADLINE s
    without the process gone, exits at once with exit 130 and one line. (A Zenoh call that
    never returns, e.g. a session close while a large message is in flight on a loaded
    machine, once held a node past a CI test's 30 s.) Should that call also hold the GIL, the
    interpreter's fault handler, which needs no GIL, ends the process 3 s later (exit 1)."""
    stop = threading.Event()

    def on_signal(signum, frame):
        if stop.is_set() and name is not None:
            logger.error(f"{name}: {signal.Signals(signum).name} again while stopping: exiting now")
            _exit_now(ExitCode.INTERRUPTED)
        stop.set()
        if name is not None:
            _bound_the_stop(name, signal.Signals(signum).name, logger)

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _bound_the_stop(name: str, signame: str, logger: logging.Logger) -> None:
    """Arm the STOP_DEADLINE of :func:`_stop_on_signals` (daemon timer + fault handler)."""
    import faulthandler

    def leave():
        logger.error(f"{name}: not stopped {STOP_DEADLINE:g} s after {signame} (a Zenoh call did not return): "
                     f"exiting now")
        _exit_now(ExitCode.INTERRUPTED)

    timer = threading.Timer(STOP_DEADLINE, leave)
    timer.daemon = True
    timer.start()
    # the fault handler's watchdog thread writes its thread dump to the null device, not to the user
    faulthandler.dump_traceback_later(STOP_DEADLINE + 3.0, exit=True, file=open(os.devnull, "w"))  # noqa: SIM115


@contextlib.contextmanager
def _start_up(logger: logging.Logger, name: str):
    """While a node starts (files read, kernels compiled or loaded from the numba cache),
    SIGINT, SIGTERM or SIGHUP end it at once with one line and exit 130 (interrupted, as any
    command during a compile): it has sent nothing yet. (The CLI's SIGTERM handler raises
    KeyboardInterrupt, which inside numba's compiler left a traceback in the log and an
    internal error, exit 70.) A compile's own SIGINT guard (``compile_notices``) says the same."""
    def leave(signum, frame):
        logger.warning(f"{name}: interrupted during start-up ({signal.Signals(signum).name}); nothing was sent")
        sys.stderr.flush()
        os._exit(int(ExitCode.INTERRUPTED))

    previous = {sig: signal.signal(sig, leave) for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _watch_peers(session, connect, name: str, stop, logger: logging.Logger) -> None:
    """Log (a warning, in the node's line format) an unreachable --connect endpoint while
    Zenoh retries it (a daemon thread)."""
    from ..runtime.transport import report_unreachable

    threading.Thread(target=report_unreachable, daemon=True,
                     args=(session, connect, lambda line: logger.warning(f"{name}: {line}"), stop)).start()


#: s a node waits for its Zenoh session to close before it leaves it behind
CLOSE_TIMEOUT = 2.0


def _close_link(link, name: str, logger: logging.Logger) -> None:
    """Close a node's link within CLOSE_TIMEOUT s (a warning if Zenoh did not finish)."""
    if not link.close(timeout=CLOSE_TIMEOUT):
        logger.warning(f"{name}: the Zenoh session did not close within {CLOSE_TIMEOUT:g} s; left to the exit")


def _exit_now(code: int) -> None:
    """Exit at once, files closed and streams flushed: the interpreter's teardown (numba,
    matplotlib, Zenoh threads) takes over a second on a loaded machine, and a stopped node
    or an interrupted run should be gone within 1-2 s of the signal."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _scenario_and_vehicle(scenario_name, vehicle_name):
    """The scenario (or None) and the vehicle: given, or the scenario's (they must agree)."""
    from ..scenarios.schema import load_scenario
    from ..vehicle.forms import load_vehicle

    sc = load_scenario(scenario_name) if scenario_name else None
    if vehicle_name is None:
        if sc is None:
            raise click.UsageError("give --vehicle (or --scenario, whose vehicle is used)")
        vehicle_name = sc.scenario.vehicle
    vehicle = load_vehicle(vehicle_name)
    if sc is not None and load_vehicle(sc.scenario.vehicle).name != vehicle.name:
        raise ConfigError(f"--vehicle {vehicle_name}: the scenario '{sc.name}' is for vehicle "
                          f"'{sc.scenario.vehicle}'")
    if sc is not None:
        from ..scenarios.runner import check_references_in_envelope

        check_references_in_envelope(sc, vehicle)
    return sc, vehicle


def _timed_reference(table_source):
    """``reference(t)`` from a scenario's references (one row per call)."""
    import numpy as np

    return lambda t: table_source.reference_table(np.array([float(t)]))[0]


def _endpoints(listen, connect, default_listen: bool):
    if not listen and not connect:
        return ((DEFAULT_ENDPOINT,), ()) if default_listen else ((), (DEFAULT_ENDPOINT,))
    return tuple(listen), tuple(connect)


def _check_id(ctx, param, value: str | None) -> str | None:
    if value is not None and not re.fullmatch(r"[A-Za-z0-9_\-]+", value):
        raise click.BadParameter(f"'{value}': letters, digits, '_' and '-' only (it is part of the Zenoh keys)")
    return value


def _id_option(f):
    return click.option("--id", "node_id", default=None, callback=_check_id,
                        help="vehicle id: the <id> of the topics hybridauv/<id>/... (default: the vehicle's name)")(f)


def _node_id(node_id: str | None, vehicle) -> str:
    """The --id given, or the vehicle's name made a key part (letters, digits, '_', '-')."""
    return node_id if node_id is not None else re.sub(r"[^A-Za-z0-9_\-]", "_", vehicle.name)


def _endpoint_options(f):
    f = click.option("--connect", multiple=True, metavar="ENDPOINT",
                     help="Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")(f)
    return click.option("--listen", multiple=True, metavar="ENDPOINT",
                        help="Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)")(f)


def _foxglove_options(f):
    f = click.option("--foxglove-port", type=int, default=8765, show_default=True,
                     help="port of the live view on 127.0.0.1")(f)
    return click.option("--foxglove", is_flag=True,
                        help="serve every message this process sees (and the vehicle's pose) live over the "
                             "Foxglove WebSocket protocol (optional foxglove-sdk)")(f)


def _start_live_view(link, node_id: str, port: int | None):
    """A Foxglove live view of everything ``link``'s session sees (its own messages too), or None."""
    if port is None:
        return None
    from ..sil.channels import ChannelSet, LiveView

    live = LiveView(ChannelSet(node_id), port)
    link.subscribe_all(live.receive)
    return live


def _json_link(session, node_id: str, node_name: str, domain_id: int):
    from ..runtime.transport import Link

    return Link(session, node_id)


def _ros2_link(session, node_id: str, node_name: str, domain_id: int):
    from ..runtime.ros2_transport import Ros2Link

    return Ros2Link(session, node_id)


def _rmw_zenoh_link(session, node_id: str, node_name: str, domain_id: int):
    from ..runtime.ros2_transport import RmwZenohLink

    return RmwZenohLink(session, node_id, node_name, domain_id)


@dataclass(frozen=True)
class _Wire:
    """One wire a node speaks: its link on a session (the ROS 2 wires import their codecs
    only when chosen) and whether its keys carry a ROS domain."""

    link: Callable
    has_domain: bool = False


#: The wires, by the name ``--wire`` takes (docs/onboard.md).
WIRES = {"json": _Wire(_json_link), "ros2": _Wire(_ros2_link), "rmw-zenoh": _Wire(_rmw_zenoh_link, has_domain=True)}


def _wire_option(f):
    f = click.option("--ros-domain-id", type=click.IntRange(0, 232), default=0, show_default=True,
                     envvar="ROS_DOMAIN_ID", help="ROS domain id of the rmw-zenoh wire's keys (or $ROS_DOMAIN_ID)")(f)
    return click.option("--wire", type=click.Choice(list(WIRES)), default="json",
                        show_default=True,
                        help="json: our JSON messages on hybridauv/<id>/<kind>; ros2: ROS 2 messages (CDR) on the "
                             "Zenoh keys zenoh-bridge-ros2dds maps to ROS 2 topics; rmw-zenoh: the same messages on "
                             "rmw_zenoh_cpp's keys <domain>/<topic>/<type>/<hash>, with its attachment and graph "
                             "tokens (docs/onboard.md)")(f)


def _open_link(listen, connect, node_id: str, wire: str, node_name: str, domain_id: int):
    """The node's link on a new session on ``wire`` (``node_name``: the ROS node it is in the
    ROS graph on the rmw-zenoh wire)."""
    from ..runtime.transport import open_session

    return WIRES[wire].link(open_session(listen, connect), node_id, node_name, domain_id)


def _wire_said(wire: str, domain_id: int) -> str:
    return f"wire {wire}" + (f" (ROS domain {domain_id})" if WIRES[wire].has_domain else "")


def _log_options(f):
    f = click.option("--quiet", is_flag=True, help="warnings and errors only (no status lines)")(f)
    return click.option("--log-level", type=click.Choice(["debug", "info", "warning", "error"]), default="info",
                        show_default=True, help="what reaches the terminal: info has a status line about once "
                                                "a second and a line per mode change")(f)


def _report(link, report, skip=()) -> None:
    """Feed ``report`` every message ``link``'s session sees (its own publications too),
    but those of the kinds in ``skip``."""
    from ..runtime.messages import MessageError, decode

    def on_message(kind, payload):
        if kind in skip:
            return
        try:
            report.feed(kind, decode(kind, payload))
        except (MessageError, KeyError):
            pass  # refused input is the node's to count and say

    link.subscribe_all(on_message)


@click.command("onboard")
@click.option("--vehicle", default=None, help="vehicle (built-in name or TOML); default: the scenario's")
@click.option("--controller", required=True, help=f"controller: a law's kind ({', '.join(law_kinds())}) or a TOML file")
@_id_option
@_endpoint_options
@click.option("--clock", type=click.Choice(["wall", "sim"]), default="wall", show_default=True,
              help="run on the machine's monotonic clock, or on the simulated clock of vehicle-sim")
@click.option("--scenario", default=None,
              help="take the references over time (and the control-period override) from this scenario; "
                   "without it the node follows the reference topic")
@click.option("--timeout-periods", type=int, default=3, show_default=True,
              help="periods without a valid measurement before the safe action")
@click.option("--resume-periods", type=int, default=4, show_default=True,
              help="periods of blending from the safe command back to control")
@click.option("--phase", type=float, default=0.0, show_default=True, help="s, offset of the periods")
@_foxglove_options
@_log_options
@_wire_option
def onboard_cmd(vehicle, controller, node_id, listen, connect, clock, scenario, timeout_periods,
                resume_periods, phase, foxglove, foxglove_port, log_level, quiet, wire, ros_domain_id):
    """The control stack as a node: measurement + reference in, command + status out.

    Without --listen/--connect it listens on tcp/127.0.0.1:7447. SIGINT/SIGTERM: the safe
    command is sent once, then the node exits.
    """
    from ..runtime.clock import SimClock, WallClock
    from ..runtime.node import run_onboard, warm_up
    from ..runtime.onboard import OnboardNode, SafetySettings
    from ..runtime.report import NodeReport, configure_logging
    from ..scenarios.runner import node_start

    configure_logging(log_level, quiet)
    logger = logging.getLogger("hybridauv.onboard")
    die_with_parent_if_asked()
    with _start_up(logger, "onboard"):
        sc, veh = _scenario_and_vehicle(scenario, vehicle)
        node_id = _node_id(node_id, veh)
        cfg, stack, start = node_start(sc, veh, controller)
        safety = SafetySettings(timeout_periods=timeout_periods, resume_periods=resume_periods)
        node = OnboardNode(node_id, veh, stack, safety, _timed_reference(sc) if sc is not None else None, start)
        node.log = logger.warning
        warm_up(node)
    if not 0.0 <= phase < stack.period:
        raise ConfigError(f"--phase {phase}: must be in [0, {stack.period}) s")
    listen, connect = _endpoints(listen, connect, default_listen=True)
    node_clock = SimClock(grace=0.75 * stack.period) if clock == "sim" else WallClock()
    with _stop_on_signals(f"onboard {node_id}", logger) as stop:
        link = _open_link(listen, connect, node_id, wire, "onboard", ros_domain_id)
        _watch_peers(link.session, connect, f"onboard {node_id}", stop, logger)
        live = _start_live_view(link, node_id, foxglove_port if foxglove else None)
        _report(link, NodeReport(node_id, logger, timeout_periods=timeout_periods, resume_periods=resume_periods))
        logger.info(f"onboard {node_id}: {veh.name} under {cfg.kind}, period {stack.period:g} s, {clock} clock, "
                    f"safe action '{node.safe_action}' after {timeout_periods} periods; listen {list(listen)} "
                    f"connect {list(connect)}, {_wire_said(wire, ros_domain_id)}")
        try:
            stats = run_onboard(node, link, node_clock, stop, phase=phase)
        finally:
            _close_link(link, f"onboard {node_id}", logger)
            if live is not None:
                live.stop()
    s = stats.summary()
    logger.info(f"onboard {node_id}: stopped after {s['ticks']} periods, {s['misses']} deadline misses; "
                f"safe command sent")
    _exit_now(0)


@click.command("vehicle-sim")
@click.option("--vehicle", default=None, help="vehicle (built-in name or TOML); default: the scenario's")
@click.option("--scenario", default=None, help="initial state, current, noise and plant step from this scenario")
@click.option("--controller", default=None,
              help="with --scenario: start as the in-process run of this controller does (its trim: "
                   "actuators at the trim commands); without it the actuators start at rest")
@click.option("--rate", type=float, default=1.0, show_default=True, help="simulated seconds per wall second")
@_id_option
@_endpoint_options
@click.option("--duration", type=float, default=None, help="stop after this many simulated seconds")
@click.option("--sensor-rate", type=float, default=10.0, show_default=True, help="measurements per simulated s")
@click.option("--clock-rate", type=float, default=10.0, show_default=True,
              help="clock messages per simulated s (a multiple of the plant step)")
@click.option("--plant-step", type=float, default=None, help="RK4 step, s (default: the scenario's, or 0.02)")
@click.option("--seed", type=int, default=None, help="noise seed (default: the scenario's)")
@click.option("--wait-for-controller", type=float, default=30.0, show_default=True,
              help="s to wait for the onboard node's status before starting (0: start at once)")
@click.option("--watchdog", type=float, default=2.0, show_default=True,
              help="s of simulated time without a command before the vehicle's safe action")
@click.option("--stop-after", type=float, default=30.0, show_default=True,
              help="s of simulated time without a command after which the simulator stops by itself (exit 1; "
                   "0: never); more than --watchdog")
@_foxglove_options
@_log_options
@_wire_option
def vehicle_sim_cmd(vehicle, scenario, controller, rate, node_id, listen, connect, duration, sensor_rate, clock_rate,
                    plant_step, seed, wait_for_controller, watchdog, stop_after, foxglove,
                    foxglove_port, log_level, quiet, wire, ros_domain_id):
    """The plant as a node: command in, measurement + simulated clock out, at RATE x real time.

    Without --listen/--connect it connects to tcp/127.0.0.1:7447. With no command for
    --watchdog s it applies the vehicle's safe action; a run that ends so exits 1.
    """
    import numpy as np

    from ..core.errors import SimulationDiverged
    from ..runtime.messages import encode
    from ..runtime.report import SimulatorReport, configure_logging
    from ..scenarios.runner import node_start
    from ..simulation.vehicle_node import VehicleSimulator, run_vehicle_sim

    from ..simulation.vehicle_node import check_rate

    configure_logging(log_level, quiet)
    logger = logging.getLogger("hybridauv.vehicle_sim")
    die_with_parent_if_asked()
    with _start_up(logger, "vehicle-sim"):
        sc, veh = _scenario_and_vehicle(scenario, vehicle)
        node_id = _node_id(node_id, veh)
        check_rate(rate)
        if not (stop_after == 0 or (stop_after > watchdog and math.isfinite(stop_after))):
            raise ConfigError(f"--stop-after {stop_after}: must be 0 (never) or a finite number of s > --watchdog "
                              f"({watchdog:g} s)")
        for name, value in (("--sensor-rate", sensor_rate), ("--clock-rate", clock_rate), ("--watchdog", watchdog)):
            if not (value > 0 and math.isfinite(value)):
                raise ConfigError(f"{name} {value}: must be a finite number > 0")
        if not (wait_for_controller >= 0 and math.isfinite(wait_for_controller)):
            raise ConfigError(f"--wait-for-controller {wait_for_controller}: must be a finite number >= 0 s "
                              f"(0: start at once)")
        if seed is not None and seed < 0:
            raise ConfigError(f"--seed {seed}: must be >= 0")
        if plant_step is not None and not (plant_step > 0 and math.isfinite(plant_step)):
            raise ConfigError(f"--plant-step {plant_step}: must be a finite number > 0 s")
        h = plant_step or (sc.scenario.plant_step if sc is not None else 0.02)
        say = logger.warning
        if controller is not None and sc is None:
            raise click.UsageError("--controller sets the start of a scenario: give --scenario too")
        start = node_start(sc, veh, controller)[2] if controller is not None else None
        if sc is not None:
            current = lambda t: sc.current.values(np.array([t]))[0]  # noqa: E731
            sim = VehicleSimulator(veh, h, sc.initial.eta, sc.initial.nu, current, sc.noise.std_vector(),
                                   sc.scenario.seed if seed is None else seed, log=say,
                                   actuators0=None if start is None else start[1])
        else:
            sim = VehicleSimulator(veh, h, seed=seed, log=say)
        at_start = ("actuators at rest" if start is None else
                    "actuators at trim (" + ", ".join(f"{n} {v:.4g} {u}" for n, v, u in
                                                       zip(sim.names, start[1], sim.units)) + ")")
        probe = VehicleSimulator(veh, h)  # compile (or load) the plant, encode once: before the clock starts
        probe.step()
        encode("measurement", probe.measurement_message())
    listen, connect = _endpoints(listen, connect, default_listen=False)
    with _stop_on_signals(f"vehicle-sim {node_id}", logger) as stop:
        link = _open_link(listen, connect, node_id, wire, "vehicle_sim", ros_domain_id)
        _watch_peers(link.session, connect, f"vehicle-sim {node_id}", stop, logger)
        live = _start_live_view(link, node_id, foxglove_port if foxglove else None)
        report = SimulatorReport(node_id, logger)
        _report(link, report, skip=("command",))  # a command is reported once the simulator accepts it
        sim.on_accepted = lambda msg: report.feed("command", msg)
        ends = f", stops after {stop_after:g} s without one" if stop_after else ""
        logger.info(f"vehicle-sim {node_id}: {veh.name} at {rate:g}x real time, plant step {h:g} s, {at_start}, "
                    f"watchdog {watchdog:g} s ('{veh.safe_action.name}'){ends}; listen {list(listen)} "
                    f"connect {list(connect)}, {_wire_said(wire, ros_domain_id)}")
        try:
            t_end = run_vehicle_sim(sim, link, rate, stop, duration, 1.0 / sensor_rate, 1.0 / clock_rate,
                                    wait_for_controller if wait_for_controller > 0 else None, watchdog,
                                    stop_after or None)
        except SimulationDiverged as err:
            raise SimulationDiverged(f"vehicle-sim {node_id}: {err}", err.time, err.state) from None
        finally:
            _close_link(link, f"vehicle-sim {node_id}", logger)
            if live is not None:
                live.stop()
        refused = {k: v for k, v in sim.malformed.items() if v}
        logger.info(f"vehicle-sim {node_id}: stopped at t = {t_end:.2f} s; {sim.commands_received} commands, "
                    f"{sum(refused.values())} refused {refused or ''}".rstrip())
        if sim.watchdog_on:
            click.echo(f"error: vehicle-sim {node_id}: the run ended under the watchdog: no command for "
                       f"{t_end - sim.last_command_t:.2f} s (the safe action was applied)", err=True)
            _exit_now(ExitCode.INCOMPLETE)
        if stop.is_set():
            _exit_now(0)


#: sil's progress bar: simulated seconds done of the run's, and the wall time left.
_SIMULATED_BAR = "{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} s simulated [{elapsed}<{remaining}]"


@click.command("sil")
@click.argument("scenario")
@click.option("--controller", required=True, help=f"controller: a law's kind ({', '.join(law_kinds())}) or a TOML file")
@click.option("--duration", type=float, default=None, help="s simulated (default: the scenario's)")
@click.option("--rate", type=float, default=1.0, show_default=True, help="simulated seconds per wall second")
@out_option("sil", "SCENARIO")
@_foxglove_options
@formats_option
@click.option("--rosbag", is_flag=True, help="also write the recording as a ROS 2 bag (rosbag2, MCAP, CDR) in OUT/rosbag")
@click.option("--strict", is_flag=True, default=False,
              help="exit 6 when a run fails a health check (docs/health.md)")
@click.option("--vehicle", default=None, metavar="FILE|NAME",
              help="run the scenario's references and initial state on this vehicle instead of the scenario's")
@progress_option
def sil_cmd(scenario, controller, duration, rate, out, foxglove, foxglove_port, formats, rosbag, strict, vehicle,
            progress):
    """Software in the loop: vehicle-sim and onboard as two processes over Zenoh on loopback.

    Writes sil.mcap, the run's data and figure, sil_vs_inprocess.csv and timing.json
    (and, with --rosbag, the ROS 2 bag rosbag/).
    """
    from ..scenarios.schema import load_scenario
    from ..sil.session import run_sil, sil_plan
    from .common import echo_health, exit_if_unhealthy

    from ..core.checks import check_formats, check_output_folder, lock_output_folder

    on_vehicle = load_scenario(scenario)
    if vehicle is not None:
        on_vehicle = on_vehicle.with_vehicle(vehicle)
    on_vehicle = on_vehicle.with_duration(duration)
    sc = on_vehicle.with_controllers([controller])
    _, _, _, simulated = sil_plan(sc, rate)  # everything checked before a process starts
    out = out or str(default_out("sil", sc.name))
    fmt = check_formats(formats)
    if foxglove:
        _check_foxglove(foxglove_port)
    lock_output_folder(check_output_folder(out))  # one sil per folder
    if vehicle is not None:  # the nodes read the scenario from a file: this one, on the given vehicle
        from ..core.files import atomic_write_text

        scenario = str(atomic_write_text(Path(out) / "sil_scenario.toml", on_vehicle.to_toml(
            (f"hybridauv sil: scenario '{sc.name}' on vehicle {vehicle} (--vehicle)",))).resolve())
    from tqdm import tqdm

    with _stop_on_signals() as stop, tqdm(total=simulated, desc=f"sil {sc.name}", unit="s", file=sys.stderr,
                                          disable=not progress, bar_format=_SIMULATED_BAR) as bar:
        result = run_sil(sc, scenario, controller, rate, Path(out), stop,
                         foxglove=foxglove_port if foxglove else None, formats=fmt,
                         progress=lambda text: tqdm.write(text, file=sys.stderr),
                         simulated=lambda t: bar.update(t - bar.n) if t > bar.n else None)
        bar.close()
        if result.error:  # the recording (and the processes' logs) are kept
            click.echo(f"error: {result.error}; kept {', '.join(p.name for p in result.files)} in {out}", err=True)
            if stop.is_set():
                _exit_now(result.exit_code)
            sys.exit(result.exit_code)
    if rosbag:
        from ..sil.rosbag import export_rosbag

        bag, n = export_rosbag(Path(out) / "sil.mcap", Path(out) / "rosbag")
        click.echo(f"sil {sc.name}: wrote the ROS 2 bag {bag} ({n} messages)", err=True)
    t = result.timing
    largest = ", ".join(f"{c} {v:.3g} {u}" for c, v, u in result.largest)
    click.echo(f"sil {sc.name}: largest differences from the in-process run: {largest} (every state in "
               f"sil_vs_inprocess.csv); latency p50 {t['latency_p50_ms']:.2f} ms, p99 {t['latency_p99_ms']:.2f} ms; "
               f"{t['deadline_misses']} deadline misses; wrote {len(result.files)} files to {out}")
    exit_if_unhealthy(echo_health(sc.name, result.health), strict, str(out))


@click.command("export-rosbag")
@click.argument("recording", type=click.Path(dir_okay=False))
@click.option("--out", type=click.Path(file_okay=False), default=None,
              help="the bag folder to write (default: 'rosbag' next to RECORDING)")
def export_rosbag_cmd(recording, out):
    """Write an MCAP recording of ``sil`` as a ROS 2 bag: rosbag2 folder, MCAP storage, CDR.

    Standard types (nav_msgs/Odometry, geometry_msgs/PoseStamped and TwistStamped, tf2_msgs/TFMessage,
    diagnostic_msgs/DiagnosticArray, rosgraph_msgs/Clock), hybridauv_msgs for the rest; ENU/FLU frames.
    """
    from ..sil.rosbag import export_rosbag

    bag, n = export_rosbag(Path(recording), Path(out) if out else Path(recording).parent / "rosbag")
    click.echo(f"export-rosbag: wrote {n} messages to {bag}")


def _check_foxglove(port: int) -> None:
    """The live view can start: foxglove-sdk installed, ``port`` valid and free on 127.0.0.1."""
    import importlib.util
    import socket

    if importlib.util.find_spec("foxglove") is None:
        raise ConfigError("--foxglove needs the optional foxglove-sdk: pip install 'hybridauv[foxglove]'")
    if not 1 <= port <= 65535:
        raise ConfigError(f"--foxglove-port {port}: must be a TCP port in 1..65535")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError as err:
            raise ConfigError(f"--foxglove-port {port}: cannot listen on 127.0.0.1:{port} "
                              f"({err.strerror or err}); give a free port") from None


def register(group: click.Group) -> None:
    """Add the node commands to the ``hybridauv`` group."""
    for command in (onboard_cmd, vehicle_sim_cmd, sil_cmd, export_rosbag_cmd):
        group.add_command(command)
