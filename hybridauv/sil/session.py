"""``hybridauv sil``: both nodes as OS processes over Zenoh on loopback, recorded, compared.

Topology (explicit endpoints on 127.0.0.1, free ports picked at start, no scouting)::

    recorder (this process)  listens R
    onboard                  listens O, connects R
    vehicle-sim              connects O and R

The recorder is up first, the onboard node next (on the simulated clock), and the
simulator waits for the onboard node's status before its clock starts, so every message
from t = 0 is recorded. When the simulator has run the duration, the onboard node gets
SIGTERM (and sends its safe command); then the run is analysed:

* ``sil.mcap``: every message (:mod:`hybridauv.sil.recorder`);
* ``<label>_sil.csv/.parquet`` and ``<label>_inprocess.csv/.parquet``, the figure,
  metrics and report, as ``hybridauv run`` writes them (both runs in one figure);
* ``sil_vs_inprocess.csv`` (``dof,max_abs_diff,unit``): the recorded states against the
  in-process closed loop on the same scenario, at the in-process samples;
* ``timing.json``: measurement -> command latency seen by the recorder (the measurement's
  arrival to the arrival of the command computed from it), the onboard node's own deadline
  statistics, and the spread of the command intervals seen by the recorder;
* ``onboard.log``, ``vehicle-sim.log``: the two processes' messages.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..stack.stack import DOF_LABELS
from ..analysis.outputs import Timings, write_experiment
from ..core.checks import check_log_memory
from ..core.errors import ConfigError, ExitCode
from ..core.files import atomic_write_text
from ..core.interrupts import DIE_WITH_ENV
from ..runtime.transport import Link, free_tcp_port, open_session
from ..scenarios.runner import RunResult, prepare, run_log_bytes, run_variant
from ..simulation.vehicle_node import check_rate
from ..simulation.log import STATE_COLUMNS, STATE_UNITS, SimulationLog
from .channels import layout_for
from .readback import COMMAND_MODES, RecordedRun, read_recorded_run, recorded_run_bytes
from .recorder import Recorder

__all__ = ["SIL_ID", "STARTUP_ALLOWANCE", "STOP_ALLOWANCE", "MIN_PERIODS_SHARE", "MAX_MISSES_SHARE",
           "sil_memory_bytes", "SilResult", "sil_plan", "run_sil", "recording_metadata",
           "recording_problem", "missed_periods", "sil_run_log", "state_columns",
           "largest_differences", "state_differences", "timing_summary"]

#: The vehicle id of a SIL run's topics.
SIL_ID = "sil"
#: s (wall) allowed for both processes to start (imports, numba cache load).
STARTUP_ALLOWANCE = 60.0
#: s (wall) the onboard node has to exit after SIGTERM.
STOP_ALLOWANCE = 10.0
#: Share of the control periods that must have run for a SIL run to count.
MIN_PERIODS_SHARE = 0.9
#: Share of the periods that may miss their deadline in a run that counts.
MAX_MISSES_SHARE = 0.1
@dataclass
class SilResult:
    files: list[Path]
    timing: dict
    max_depth_diff: float
    differences: dict = field(default_factory=dict)
    #: the largest difference per unit: (column, value, unit)
    largest: list = field(default_factory=list)
    error: str = ""
    exit_code: int = 0
    #: the health checks of the SIL and the in-process run (hybridauv.analysis.health)
    health: list = field(default_factory=list)


def _endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def _node_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "hybridauv.cli.main", *args]


def _stop_processes(procs: dict[str, subprocess.Popen], allowance: float) -> dict[str, int]:
    """SIGTERM to every process still running, then wait for all (SIGKILL after ``allowance`` s)."""
    for proc in procs.values():
        if proc.poll() is None:
            proc.terminate()
    end = time.monotonic() + allowance
    for proc in procs.values():
        try:
            proc.wait(max(0.0, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return {name: proc.returncode for name, proc in procs.items()}


def _last_line(path: Path) -> str:
    """The line of a log that says what went wrong: its last ``error:`` line, else its last line."""
    try:
        lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
    except OSError:
        return ""
    errors = [ln for ln in lines if ln.startswith("error:")]
    return (errors or lines or [""])[-1]


def _cause(name: str, returncode: int | None, log: Path) -> str:
    """One line: how a child ended (a signal, or its log's error)."""
    if returncode is not None and returncode < 0:
        try:
            how = signal.Signals(-returncode).name
        except ValueError:
            how = f"signal {-returncode}"
        return f"{name} was killed by {how} (see {log.name})"
    return f"{name} exited with {returncode}: {_last_line(log)}"


def sil_plan(scenario, rate: float):
    """Check a SIL run before anything starts: (vehicle, variant, controller config, duration)."""
    check_rate(rate)
    duration = scenario.scenario.duration
    if not (duration > 0 and math.isfinite(duration)):
        raise ConfigError(f"--duration {duration}: must be a finite number > 0 s")
    if scenario.faults:
        raise ConfigError(f"sil: scenario '{scenario.name}' has [[faults]]; vehicle-sim cannot inject faults, so the "
                          f"run would not be the scenario: use 'hybridauv run' for it, or a scenario without faults")
    vehicle, configs, duration = prepare(scenario)
    variant, cfg = configs[0]
    period = cfg.controller.control_period
    periods = duration / period if math.isfinite(duration) else math.nan
    if not (duration > 0 and abs(periods - round(periods)) < 1e-9 * max(1.0, periods) and round(periods) >= 1):
        raise ConfigError(f"--duration {duration}: must be a whole number (>= 1) of control periods of "
                          f"{period:g} s, so that the SIL and in-process runs cover the same periods")
    check_log_memory(sil_memory_bytes(scenario, vehicle, variant, cfg, duration),
                     f"sil {scenario.name}: {duration:g} s (the recording read back, the SIL and in-process logs)")
    return vehicle, variant, cfg, duration


def run_sil(scenario, scenario_arg: str, controller: str, rate: float, out: Path, stop: threading.Event,
            foxglove: int | None = None, formats=("png",), progress=None, simulated=None) -> SilResult:
    """Run ``scenario`` (one variant: ``controller``) in the loop and write ``out`` (module doc).

    ``scenario_arg`` is the name or path the nodes load the scenario from; ``foxglove`` a
    port for the live view on 127.0.0.1 (None: no live view); ``progress`` is called with
    a line of text at each stage, ``simulated`` about 10 times a second (wall) with the
    simulated time recorded so far, s.
    """
    say = progress or (lambda text: None)
    advanced = simulated or (lambda t: None)
    vehicle, variant, cfg, duration = sil_plan(scenario, rate)
    out.mkdir(parents=True, exist_ok=True)
    layout = atomic_write_text(out / "foxglove_layout.json", layout_for(SIL_ID))

    p_rec, p_onboard = free_tcp_port(), free_tcp_port()
    recorder = Recorder(out / "sil.mcap", SIL_ID, live_port=foxglove,
                        metadata=recording_metadata(scenario, controller, vehicle, cfg, rate, duration))
    link = Link(open_session(listen=[_endpoint(p_rec)]), SIL_ID)
    link.subscribe_all(recorder.receive)
    logs = {"onboard": out / "onboard.log", "vehicle-sim": out / "vehicle-sim.log"}
    env = {**os.environ, "PYTHONUNBUFFERED": "1", DIE_WITH_ENV: str(os.getpid())}  # a kill -9 of sil ends them
    procs: dict[str, subprocess.Popen] = {}
    error, code = "", 0
    try:
        with open(logs["onboard"], "w") as log_onboard, open(logs["vehicle-sim"], "w") as log_sim:
            procs["onboard"] = subprocess.Popen(
                _node_command("onboard", "--controller", controller, "--scenario", scenario_arg, "--id", SIL_ID,
                              "--clock", "sim", "--listen", _endpoint(p_onboard), "--connect", _endpoint(p_rec)),
                stdout=log_onboard, stderr=subprocess.STDOUT, env=env)
            procs["vehicle-sim"] = subprocess.Popen(
                _node_command("vehicle-sim", "--scenario", scenario_arg, "--controller", controller,
                              "--rate", repr(rate), "--duration",
                              repr(duration), "--id", SIL_ID, "--connect", _endpoint(p_onboard), "--connect",
                              _endpoint(p_rec), "--wait-for-controller", repr(STARTUP_ALLOWANCE)),
                stdout=log_sim, stderr=subprocess.STDOUT, env=env)
            say(f"sil {scenario.name}: {duration:g} s at {rate:g}x real time "
                f"(~{duration / rate:.0f} s wall after start-up)")
            allowed = STARTUP_ALLOWANCE + 2.0 * duration / rate + 10.0
            limit = time.monotonic() + allowed
            sim = procs["vehicle-sim"]
            while sim.poll() is None and not stop.is_set():
                if procs["onboard"].poll() is not None:
                    error = f"the onboard node ended early: {_cause('onboard', procs['onboard'].returncode, logs['onboard'])}"
                    code = ExitCode.INCOMPLETE
                    break
                if time.monotonic() > limit:
                    error, code = f"vehicle-sim did not finish within {allowed:.0f} s", ExitCode.INCOMPLETE
                    break
                advanced(min(recorder.latest_stamp, duration))
                stop.wait(0.1)
            if stop.is_set():
                error, code = "interrupted", ExitCode.INTERRUPTED
            elif not error and sim.returncode != 0:
                error = _cause("vehicle-sim", sim.returncode, logs["vehicle-sim"])
                code = sim.returncode if sim.returncode > 0 else ExitCode.INCOMPLETE
    finally:
        rc = _stop_processes(procs, STOP_ALLOWANCE)
        time.sleep(0.2)  # the onboard node's last messages (the safe command) are on their way
        link.close()
        files = [recorder.close(), layout]
    if not error and rc.get("onboard") not in (0, None):
        error, code = _cause("the onboard node", rc["onboard"], logs["onboard"]), ExitCode.INCOMPLETE
    if not error:
        error = recording_problem(files[0], recorder)
        code = ExitCode.INCOMPLETE if error else code
    if error:
        return SilResult(files + list(logs.values()), {}, float("nan"), error=error, exit_code=code)
    say(f"sil {scenario.name}: recorded {recorder.written} messages; comparing")
    run = read_recorded_run(files[0], SIL_ID, [a.name for a in vehicle.actuators]).within(duration)
    missed = missed_periods(run, duration, cfg.controller.control_period)
    if missed:
        return SilResult(files + list(logs.values()), {}, float("nan"), error=missed, exit_code=ExitCode.INCOMPLETE)
    sil_log = sil_run_log(run, vehicle, cfg, variant.label, duration)
    inprocess = run_variant(scenario, vehicle, variant, cfg, duration)
    columns = state_columns(vehicle, sil_log)
    diffs = state_differences(sil_log, inprocess.log, columns)
    files.append(atomic_write_text(out / "sil_vs_inprocess.csv", "dof,max_abs_diff,unit\n" + "".join(
        f"{c},{diffs[c]!r},{u}\n" for c, u in columns)))
    timing = timing_summary(run, rate, cfg.controller.control_period, duration)
    files.append(atomic_write_text(out / "timing.json", json.dumps(_json_safe(timing), indent=1) + "\n"))
    results = [RunResult(scenario.name, f"{variant.label}_sil", cfg.kind, sil_log, None,
                         inprocess.dof_actuators, inprocess.command_limits, cfg),
               RunResult(scenario.name, f"{variant.label}_inprocess", cfg.kind, inprocess.log, inprocess.diverged,
                         inprocess.dof_actuators, inprocess.command_limits, cfg)]
    output = write_experiment(scenario, results, out, Timings(), formats)
    files += output.files
    files += list(logs.values())
    return SilResult(files, timing, diffs["z"], diffs, largest_differences(diffs, columns), error, code,
                     output.health)


def sil_memory_bytes(scenario, vehicle, variant, cfg, duration: float) -> float:
    """Bytes a SIL run holds at its peak, the comparison: the recording read back
    (:func:`hybridauv.sil.readback.recorded_run_bytes`), the SIL log at the control periods
    and the in-process run (:func:`hybridauv.scenarios.runner.run_log_bytes`). The recorder
    itself streams to the file and keeps nothing."""
    period = cfg.controller.control_period
    n_act = len(vehicle.actuators)
    sil_log_signals = len(STATE_COLUMNS) + 2 * n_act + 3 + 2 + 3 * len(DOF_LABELS) + 1
    return (recorded_run_bytes(duration, n_act, period) + 8.0 * sil_log_signals * duration / period
            + run_log_bytes(scenario, vehicle, variant, cfg))


def recording_metadata(scenario, controller: str, vehicle, cfg, rate: float, duration: float) -> dict:
    """What the ``hybridauv`` metadata record of ``sil.mcap`` says about the run."""
    from .. import __version__
    from ..core.provenance import source_fingerprint
    from .channels import BODY_FRAME, WORLD_FRAME

    return {"scenario": scenario.name, "controller": controller, "controller_kind": cfg.kind,
            "vehicle": vehicle.name, "hybridauv_version": __version__, "source_fingerprint": source_fingerprint(),
            "rate": repr(float(rate)), "duration_s": repr(float(duration)),
            "control_period_s": repr(float(cfg.controller.control_period)),
            "log_time": "simulated time (stamp); publish_time: recorder receipt, wall clock ns since UNIX epoch",
            "frames": f"{WORLD_FRAME}: ENU earth frame; {BODY_FRAME}: FLU body frame (REP-103/105)"}


def recording_problem(path: Path, recorder) -> str:
    """Why the finished MCAP is not the whole recording ("" if it is): every message the
    recorder kept must read back."""
    from mcap.reader import make_reader

    kept = recorder.written
    try:
        with open(path, "rb") as f:
            read = sum(1 for _ in make_reader(f).iter_messages())
    except Exception as err:  # noqa: BLE001 - whatever the damage, it is reported
        return f"the recording {path.name} cannot be read back: {err}"
    if read != kept:
        return f"the recording {path.name} reads back {read} of the {kept} messages recorded"
    return ""


def missed_periods(run: RecordedRun, duration: float, period: float) -> str:
    """Why the recorded run does not stand for the asked one ("" if it does): fewer than
    MIN_PERIODS_SHARE of its control periods commanded, or more than MAX_MISSES_SHARE of
    them late."""
    expected = int(round(duration / period))
    commands = run.commands
    periods = np.unique(np.rint(commands.stamp[~commands.is_mode("shutdown")] / period)).size
    running = run.statuses.misses[run.statuses.running()]
    misses = int(running[-1]) if running.size else 0
    if periods < MIN_PERIODS_SHARE * expected or misses > MAX_MISSES_SHARE * expected:
        return (f"only {periods} of {expected} control periods were commanded and {misses} missed their deadline: "
                f"this machine could not keep the rate (try a lower --rate)")
    return ""


def _last_match(keys: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """For each of ``wanted``: the index of the last equal entry of ``keys`` (-1: none)."""
    order = np.argsort(keys, kind="stable")
    ordered = keys[order]
    at = np.searchsorted(ordered, wanted, side="right") - 1
    found = (at >= 0) & (ordered[np.clip(at, 0, None)] == wanted) if ordered.size else np.zeros(wanted.shape, bool)
    return np.where(found, order[np.clip(at, 0, None)] if ordered.size else -1, -1)


def _held(values: np.ndarray) -> np.ndarray:
    """``values`` with each NaN (a period with no status) replaced by the last value before it
    (the first one after it at the start): the reference a node holds is the one in force."""
    valid = np.isfinite(values)
    if valid.all() or not valid.any():
        return values
    last = np.maximum.accumulate(np.where(valid, np.arange(values.size), -1))
    return values[np.where(last >= 0, last, np.flatnonzero(valid)[0])]


def sil_run_log(run: RecordedRun, vehicle, cfg, label: str, duration: float | None = None) -> SimulationLog:
    """The recorded run as a log sampled at the control periods (columns as ``run`` logs them).

    States and actuator states are the measurements at the period's start (linear
    interpolation between measurement stamps if none falls on it); commands, references
    and the stack's internals come from the period's command and status messages. With
    ``duration``, the samples are every period of [0, duration) (as the in-process log): a
    period with no recorded command (skipped by a late node, or lost) holds the command in
    force, as the vehicle does, and the reference in force; its internals are NaN.
    """
    meas, commands, statuses = run.measurements, run.commands, run.statuses
    m_order = np.argsort(meas.stamp, kind="stable")
    c_rows = np.flatnonzero(~commands.is_mode("shutdown"))
    c_rows = c_rows[np.argsort(commands.stamp[c_rows], kind="stable")]
    if not m_order.size or not c_rows.size:
        raise ConfigError("sil: no measurement or no command was recorded (see onboard.log and vehicle-sim.log)")
    t_meas, states, feedback = meas.stamp[m_order], meas.state[m_order], meas.feedback[m_order]
    t = commands.stamp[c_rows]
    if duration is not None:
        period = cfg.controller.control_period
        grid = np.arange(int(round(duration / period))) * period
        held = np.clip(np.searchsorted(t, grid + 1e-9, side="right") - 1, 0, None)
        c_rows, t = c_rows[held], grid
    c_stamp = commands.stamp[c_rows]
    signals, units = {}, {}
    for i, (c, u) in enumerate(zip(STATE_COLUMNS, STATE_UNITS)):
        signals[c], units[c] = np.interp(t, t_meas, states[:, i]), u
    names = [a.name for a in vehicle.actuators]
    for j, n in enumerate(names):
        signals[n], units[n] = np.interp(t, t_meas, feedback[:, j]), commands.units[j]
    for j, n in enumerate(names):
        signals[f"cmd_{n}"], units[f"cmd_{n}"] = commands.values[c_rows, j].copy(), commands.units[j]
    running = np.flatnonzero(statuses.running())
    # the period's status: the (last) status of the command's stamp, if the command is the period's own
    row = _last_match(statuses.stamp[running], c_stamp)
    row = np.where((row >= 0) & (np.abs(c_stamp - t) < 1e-9), running[np.clip(row, 0, None)] if running.size else -1,
                   -1)

    def status_of(values: np.ndarray) -> np.ndarray:
        return np.where(row >= 0, values[np.clip(row, 0, None)], np.nan) if values.size else np.full(t.shape, np.nan)

    for i, (c, u) in enumerate(zip(("u_d", "psi_d", "z_d"), ("m/s", "rad", "m"))):
        signals[c], units[c] = _held(status_of(statuses.reference[:, i])), u
    signals["eps"], units["eps"] = status_of(statuses.eps), "1"
    signals["theta_d"], units["theta_d"] = status_of(statuses.theta_d), "rad"
    force = ("N", "N", "N", "N m", "N m", "N m")
    error_units = ("m/s", "m", "m", "rad", "rad", "rad")
    for values, prefix, dof_units in ((statuses.errors, "e", error_units), (statuses.demand, "demand", force),
                                      (statuses.residual, "residual", force)):
        for i, d in enumerate(DOF_LABELS):
            signals[f"{prefix}_{d}"], units[f"{prefix}_{d}"] = status_of(values[:, i]), dof_units[i]
    signals["mode_control"] = (commands.mode[c_rows] == COMMAND_MODES.index("control")).astype(float)
    units["mode_control"] = "1"
    meta = {"vehicle": vehicle.name, "controller": cfg.kind, "control_period": cfg.controller.control_period,
            "variant": label, "sil": True}
    return SimulationLog(t, signals, units, meta)


def state_columns(vehicle, log: SimulationLog) -> list[tuple[str, str]]:
    """(column, unit) of every plant state: [eta, nu] and the actuator states (rpm, N, rad)."""
    return list(zip(STATE_COLUMNS, STATE_UNITS)) + [(a.name, log.units[a.name]) for a in vehicle.actuators]


def largest_differences(diffs: dict[str, float], columns) -> list[tuple[str, float, str]]:
    """The largest difference of each unit (m, rad, m/s, rad/s, rpm, N): (column, value, unit)."""
    largest: dict[str, tuple[str, float, str]] = {}
    for c, u in columns:
        if diffs[c] > 0 and (u not in largest or diffs[c] > largest[u][1]):
            largest[u] = (c, diffs[c], u)
    return list(largest.values())


def state_differences(sil: SimulationLog, inprocess: SimulationLog, columns=None) -> dict[str, float]:
    """max |SIL - in-process| per state column (``columns``: (name, unit); default [eta, nu]),
    at the in-process samples both runs cover. Angles are compared modulo 2 pi.
    """
    keep = inprocess.t <= sil.t[-1] + 1e-9
    out = {}
    for c, u in columns or zip(STATE_COLUMNS, STATE_UNITS):
        d = np.interp(inprocess.t[keep], sil.t, sil[c]) - inprocess[c][keep]
        if u == "rad":
            d = (d + np.pi) % (2.0 * np.pi) - np.pi
        out[c] = float(np.max(np.abs(d))) if d.size else float("nan")
    return out


def _json_safe(value):
    """NaN (nothing measured) as null: JSON has no NaN."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def timing_summary(run: RecordedRun, rate: float, period: float, duration: float | None = None) -> dict:
    """timing.json (module doc). Latencies and intervals in ms of wall-clock time;
    ``periods_missing``: periods of [0, duration) with no recorded command."""
    meas, statuses = run.measurements, run.statuses
    c = np.flatnonzero(~run.commands.is_mode("shutdown"))
    c_arrival, c_stamp, c_mode = run.commands.arrival[c], run.commands.stamp[c], run.commands.mode[c]
    used = _last_match(meas.seq, run.commands.measurement_seq[c])
    latency = (c_arrival[used >= 0] - meas.arrival[used[used >= 0]]) * 1e3
    intervals = np.diff(c_arrival) * 1e3
    running = np.flatnonzero(statuses.running())
    final = running[-1] if running.size else None

    def last(values: np.ndarray, missing=float("nan")):
        return float(values[final]) if final is not None else missing

    def pct(a, q):
        return float(np.percentile(a, q)) if a.size else float("nan")

    return {
        "rate": rate,
        "control_period_s": period,
        "periods": int(c.size),
        "periods_missing": (int(np.setdiff1d(np.arange(int(round(duration / period))),
                                             np.rint(c_stamp / period).astype(np.int64)).size)
                            if duration is not None else -1),
        "latency_p50_ms": pct(latency, 50),
        "latency_p99_ms": pct(latency, 99),
        "latency_max_ms": float(latency.max()) if latency.size else float("nan"),
        "period_jitter_ms": last(statuses.jitter_ms),
        "command_interval_mean_ms": float(intervals.mean()) if intervals.size else float("nan"),
        "command_interval_jitter_ms": float(intervals.std()) if intervals.size > 1 else float("nan"),
        "deadline_misses": int(last(statuses.misses, -1)),
        "lateness_p50_ms": last(statuses.lateness_p50_ms),
        "lateness_max_ms": last(statuses.lateness_max_ms),
        "compute_p99_ms": last(statuses.compute_p99_ms),
        "modes": {mode: int(np.count_nonzero(c_mode == COMMAND_MODES.index(mode)))
                  for mode in ("control", "hold", "resuming", "safe")},
        "malformed_at_onboard": int(last(statuses.malformed, -1)),
        "measurements_recorded": int(meas.stamp.size),
    }
