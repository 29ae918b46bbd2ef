"""The ``hybridauv`` command line.

Every error reaches the user as one line on stderr and an exit code of
:class:`~hybridauv.core.errors.ExitCode` (``docs/errors.md``); never a traceback.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
from pathlib import Path

import click

from ..core.checks import (
    check_formats,
    check_output_file,
    check_output_folder,
    lock_output_folder,
    distinct,
    finite_number,
    positive_number,
)
from ..core.errors import ClusterUnreachable, ConfigError, ExitCode, SimulationDiverged
from ..core.interrupts import NotInFinalisers, stop_on_sigterm
from ..control.laws import law_kinds
from .common import echo_health, exit_if_unhealthy
from .common import fail as _fail
from .options import default_out, formats_option, out_option, progress_option

#: The registered laws' kinds, for the options' help.
_KINDS = ", ".join(law_kinds())
_KINDS_SLASH = "_/".join(law_kinds())


def parse_value(text: str, what: str) -> float:
    """A finite number in SI (rad, rpm, N), or in degrees with a ``deg`` suffix."""
    s = text.strip().lower()
    try:
        value = math.radians(float(s[:-3])) if s.endswith("deg") else float(s)
    except ValueError:
        raise click.BadParameter(f"{what}: '{text}' is not a number (SI, or degrees with a 'deg' suffix)") from None
    if not math.isfinite(value):
        raise click.BadParameter(f"{what}: '{text}' must be a finite number")
    return value


def check_command(vehicle, name: str, value: float, what: str) -> float:
    """``value`` for actuator ``name``, refused outside its command limits (never clamped silently)."""
    from ..actuators.models import build_actuators, command_limits, command_units

    act = build_actuators(vehicle)
    lo, hi = command_limits(vehicle, act)[name]
    unit = command_units(act)[vehicle.actuator_index(name)]
    if not lo <= value <= hi:
        shown = (f"{value:g} rad ({math.degrees(value):g} deg); allowed {lo:g}..{hi:g} rad "
                 f"({math.degrees(lo):g}..{math.degrees(hi):g} deg)") if unit == "rad" else \
            f"{value:g} {unit}; allowed {lo:g}..{hi:g} {unit}"
        raise click.BadParameter(f"{what}: {shown} (the limits of '{name}' in vehicle '{vehicle.name}')")
    return value


def parse_settings(vehicle, settings: tuple[str, ...]) -> dict[str, float]:
    """NAME=VALUE pairs into actuator commands; ``propeller_rpm`` sets every propeller.

    Each value must be finite and inside its actuator's limits; an actuator set twice
    (directly or through ``propeller_rpm``) is refused.
    """
    from ..actuators.models import PROPELLER, build_actuators

    names = [a.name for a in vehicle.actuators]
    kinds = build_actuators(vehicle).kind
    out: dict[str, float] = {}
    for item in settings:
        if "=" not in item:
            raise click.BadParameter(f"--set '{item}': expected NAME=VALUE")
        name, value = (p.strip() for p in item.split("=", 1))
        number = parse_value(value, f"--set {name}")
        if name in names:
            targets = [name]
        elif name == "propeller_rpm" and any(k == PROPELLER for k in kinds):
            targets = [n for n, k in zip(names, kinds) if k == PROPELLER]
        else:
            raise click.BadParameter(f"--set {name}: vehicle '{vehicle.name}' has no actuator '{name}'; "
                                     f"actuators are {names} (or propeller_rpm for all propellers)")
        for target in targets:
            if target in out:
                raise click.BadParameter(f"--set {name}: '{target}' is set more than once")
            out[target] = check_command(vehicle, target, number, f"--set {item}")
    return out


class _Group(click.Group):
    """Turn every error into one clear line and its exit code (``docs/errors.md``), never a traceback."""

    def main(self, *args, standalone_mode: bool = True, **kwargs):
        """Bad options and arguments as one line too (click's own report is four), exit 2."""
        try:
            code = super().main(*args, standalone_mode=False, **kwargs)
        except click.ClickException as err:
            where = err.ctx.command_path if getattr(err, "ctx", None) is not None else "hybridauv"
            message = err.format_message().replace("\n", " ")
            if isinstance(err, click.UsageError):
                _fail(f"{where}: {message} (see {where} --help)", ExitCode.BAD_INPUT)
            _fail(f"{where}: {message}", ExitCode(err.exit_code) if err.exit_code in set(ExitCode) else
                  ExitCode.INTERNAL)
        except click.exceptions.Abort:
            _fail("interrupted", ExitCode.INTERRUPTED)
        if not standalone_mode:
            return code
        sys.exit(code if isinstance(code, int) else 0)

    def invoke(self, ctx):
        # SIGTERM stops a command as Ctrl-C does (exit 130, what was computed so far kept);
        # neither is lost when it lands in a finaliser (core/interrupts.py, NotInFinalisers).
        previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, NotInFinalisers(stop_on_sigterm))}
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            previous[signal.SIGINT] = signal.signal(signal.SIGINT, NotInFinalisers(signal.default_int_handler))
        from ..simulation.warmup import compile_notices

        try:
            with compile_notices(lambda line: click.echo(line, err=True)):  # a first run says it compiles
                return super().invoke(ctx)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except ClusterUnreachable as err:
            _fail(str(err), ExitCode.UNREACHABLE_CLUSTER)
        except ConfigError as err:
            _fail(str(err), ExitCode.BAD_INPUT)
        except SimulationDiverged as err:
            _fail(str(err), ExitCode.DIVERGED)
        except KeyboardInterrupt as err:
            _fail(f"interrupted{': ' + str(err) if str(err) else ''}", ExitCode.INTERRUPTED)
        except OSError as err:
            where = f" {err.filename}" if err.filename else ""
            _fail(f"cannot read or write{where}: {err.strerror or err}", ExitCode.OUTPUT_FAILED)
        except MemoryError:
            _fail("out of memory (shorten the run or log less often)", ExitCode.BAD_INPUT)
        except Exception as err:  # a bug: still one line, with what to report
            if os.environ.get("HYBRIDAUV_DEBUG"):
                raise
            _fail(f"internal error ({type(err).__name__}: {err}); please report it with the command line",
                  ExitCode.INTERNAL)
        finally:  # a command run in-process (a test, a notebook) leaves the handlers as it found them
            for sig, handler in previous.items():
                signal.signal(sig, handler)


@click.group(cls=_Group)
@click.version_option(package_name="hybridauv")
def main():
    """hybridauv: motion control of AUVs with hybrid actuators (SI units, NED)."""


@main.command("vehicles")
@click.argument("vehicle_files", nargs=-1, metavar="[FILE|NAME]...")
def vehicles_cmd(vehicle_files):
    """List the built-in vehicles; with FILE (a vehicle TOML file or a built-in name), validate
    it and print its derived quantities: mass, displaced volume, net buoyancy, CG - CB, the
    speed at full thrust and the authority of each DOF against speed."""
    from ..vehicle.forms import builtin_vehicles, load_vehicle

    if not vehicle_files:
        for name in builtin_vehicles():
            click.echo(name)
        return
    from ..studies.vehicle_report import summary_lines, vehicle_summary

    for item in vehicle_files:
        for line in summary_lines(vehicle_summary(load_vehicle(item)), item):
            click.echo(line)


@main.command("maneuver")
@click.argument("vehicle")
@click.option("--duration", type=float, default=200.0, show_default=True, help="s")
@click.option("--speed", type=float, default=0.0, show_default=True, help="initial surge speed u0, m/s")
@click.option("--set", "settings", multiple=True, metavar="NAME=VALUE",
              help="constant actuator setting (SI: rad, rpm, N; or e.g. 10deg)")
@click.option("--kind", type=click.Choice(["constant", "turning-circle", "zigzag"]), default="constant",
              show_default=True, help="constant settings, or a standard manoeuvre")
@click.option("--rudder", default=None, help="rudder angle for turning-circle/zigzag (rad or NNdeg)")
@click.option("--switch", "switch_heading", default="20deg", show_default=True,
              help="zig-zag heading change that reverses the rudder")
@click.option("--rudder-name", default="rudder", show_default=True,
              help="the actuator --rudder sets (turning-circle, zigzag)")
@click.option("--plant-step", type=float, default=0.02, show_default=True, help="RK4 step, s")
@click.option("--sample-dt", type=float, default=0.1, show_default=True, help="log interval, s")
@click.option("--out", type=click.Path(dir_okay=False), default=None,
              help="CSV file (a PNG plot is written beside it, and with --compare OUT_compare.png)")
@click.option("--plot/--no-plot", default=True, show_default=True,
              help="write the figures (with --compare and no --out: REF_compare.png next to the recording)")
@click.option("--compare", "compare_csv", type=click.Path(dir_okay=False), default=None,
              help="recorded trajectory (CSV with t,x,y[,z,phi,theta,psi,u,v,w,p,q,r]) to compare the run with")
@click.option("--mirror", is_flag=True, default=False,
              help="with --compare: mirror the recording (y, phi, psi, v, p, r negated), for the other rudder convention")
def maneuver_cmd(vehicle, duration, speed, settings, kind, rudder, switch_heading, rudder_name,
                 plant_step, sample_dt, out, plot, compare_csv, mirror):
    """Open-loop manoeuvre of VEHICLE (a built-in name or a TOML file).

    With --compare, the last line of the output is a one-line summary: the largest position
    error, its share of the recorded path and both fitted turn radii.
    """
    from ..analysis.comparison import compare_trajectories, describe, mirrored, read_trajectory_csv
    from ..analysis.maneuvers import turning_circle_metrics, zigzag_metrics
    from ..simulation.maneuvers import turning_circle, zigzag
    from ..simulation.open_loop import run_open_loop
    from ..vehicle.forms import load_vehicle

    duration = positive_number(duration, "--duration")
    speed = finite_number(speed, "--speed")
    plant_step = positive_number(plant_step, "--plant-step")
    sample_dt = positive_number(sample_dt, "--sample-dt")
    if mirror and not compare_csv:
        raise click.BadParameter("--mirror needs --compare")
    recording = read_trajectory_csv(compare_csv) if compare_csv else None
    veh = load_vehicle(vehicle)
    commands = parse_settings(veh, settings)
    if out:
        check_output_file(out)
    metrics: dict = {}
    if kind == "constant":
        log = run_open_loop(veh, commands, duration, speed=speed, h=plant_step, sample_dt=sample_dt)
    else:
        if rudder is None:
            raise click.BadParameter("--rudder is required for turning-circle and zigzag")
        if rudder_name not in [a.name for a in veh.actuators]:
            raise click.BadParameter(f"--rudder-name {rudder_name}: vehicle '{veh.name}' has no such actuator; "
                                     f"actuators are {[a.name for a in veh.actuators]}")
        from ..actuators.models import COMMAND_UNITS, build_actuators

        units = [COMMAND_UNITS[int(k)] for k in build_actuators(veh).kind]
        unit = units[veh.actuator_index(rudder_name)]
        if unit != "rad":
            surfaces = [a.name for a, u in zip(veh.actuators, units) if u == "rad"]
            raise click.BadParameter(f"--rudder-name {rudder_name}: a {kind} turns with a control surface (commanded "
                                     f"in rad); '{rudder_name}' is commanded in {unit}; surfaces are {surfaces}")
        if rudder_name in commands:
            raise click.BadParameter(f"--set {rudder_name}: the {kind} sets '{rudder_name}' from --rudder")
        angle = check_command(veh, rudder_name, parse_value(rudder, "--rudder"), f"--rudder {rudder}")
        if angle == 0.0:
            raise click.BadParameter(f"--rudder {rudder}: a {kind} needs a non-zero rudder angle")
        if kind == "turning-circle":
            log = turning_circle(veh, angle, commands, speed, duration, rudder_name, plant_step, sample_dt)
            m = turning_circle_metrics(log.t, log["x"], log["y"], log["psi"], log["u"], log["v"], log["r"])
            if math.isnan(m.tactical_diameter):
                turned = math.degrees(abs(float(log["psi"][-1] - log["psi"][0])))
                raise ConfigError(f"--duration {duration:g} s: too short for a turning circle: the heading "
                                  f"changed {turned:.0f} deg, a tactical diameter needs 180 deg")
        else:
            sw = parse_value(switch_heading, "--switch")
            if not 0.0 < sw < math.pi:
                raise click.BadParameter(f"--switch {switch_heading}: the heading change that reverses the rudder "
                                         f"must be in (0, 180) deg")
            log = zigzag(veh, angle, sw, commands, speed, duration, rudder_name, plant_step, sample_dt)
            m = zigzag_metrics(log.t, log["psi"], sw)
            if math.isnan(m.period):
                raise ConfigError(f"--duration {duration:g} s: the zig-zag reached fewer than 3 heading extrema "
                                  f"beyond half the switch angle; give a longer --duration (or a larger --rudder)")
        metrics = {k: float(v) for k, v in m.__dict__.items()}
        for k, v in metrics.items():
            if math.isnan(v):  # JSON has no NaN: null, and the reason on stderr
                click.echo(f"note: {k} not measurable in {duration:g} s (the run is too short for it)", err=True)
        metrics = {k: (None if math.isnan(v) else v) for k, v in metrics.items()}
    final = {c: float(log[c][-1]) for c in ("u", "v", "w", "p", "q", "r", "z", "theta")}
    click.echo(json.dumps({"vehicle": veh.name, "kind": kind, "metrics": metrics, "final": final}, indent=2))
    if out:
        path = log.write_csv(out)
        click.echo(f"wrote {path}")
        if plot:
            from ..analysis.figures import plot_maneuver

            for p in plot_maneuver(log, f"{veh.name}: {kind}", Path(out).with_suffix(".png")):
                click.echo(f"wrote {p}")
    if recording is not None:
        run = {"t": log.t, **{c: log[c] for c in recording if c != "t"}}
        reference = mirrored(recording) if mirror else recording
        comparison = compare_trajectories(run, reference)
        for line in describe(comparison):
            click.echo(line)
        if plot:  # next to --out, or else next to the recording
            from ..analysis.figures import plot_comparison

            beside = Path(out) if out else Path(compare_csv)
            name = beside.with_name(f"{beside.stem}_compare.png")
            title = f"{veh.name}: {kind} against {Path(compare_csv).name}{' (mirrored)' if mirror else ''}"
            for p in plot_comparison(run, reference, title, name):
                click.echo(f"wrote {p}")
        click.echo(comparison.summary())


#: ``--vehicle FILE``: the scenario's references and initial state applied to another vehicle.
vehicle_option = click.option("--vehicle", default=None, metavar="FILE|NAME",
                              help="run the scenario's references and initial state on this vehicle (a TOML "
                                   "file or a built-in name) instead of the scenario's")


def _with_vehicle(scenario, vehicle: str | None):
    """The scenario with ``vehicle`` in place of its own (None: unchanged); its controllers
    named by kind ('msc') then resolve to that vehicle's (``msc_<vehicle>``, else the kind's
    file checked against it), and its faults are checked against it."""
    if vehicle is None:
        return scenario
    return scenario.with_vehicle(vehicle)


def _echo_claims(output):
    for c in output.claims:
        click.echo(f"  [{c.verdict}] {c.claim.text}: {c.evidence}")


def _prepare_output(sc, out, formats: str) -> tuple[Path, tuple[str, ...]]:
    """Everything checked before the computation: the scenario's files, the formats, the folder."""
    from ..scenarios.runner import prepare

    fmt = check_formats(formats)
    prepare(sc)
    folder = check_output_folder(out)
    lock_output_folder(folder)  # a second run into the same folder refuses: one's files would be lost
    info = sc.scenario
    if 0.0 < info.metrics_start and info.duration <= info.metrics_start:
        click.echo(f"note: the run ({info.duration:g} s) ends before metrics_start ({info.metrics_start:g} s) of "
                   f"{sc.name}: its metrics cover the whole run", err=True)
    return folder, fmt


#: ``--strict``: an unhealthy run exits non-zero (docs/health.md, docs/errors.md).
strict_option = click.option("--strict", is_flag=True, default=False,
                             help=f"exit {int(ExitCode.UNHEALTHY)} when a run fails a health check "
                                  f"(oscillation, saturation, chatter, not settled, bias, out of the water; "
                                  f"docs/health.md)")


def _run_and_write(scenario, folder: Path, formats, strict: bool = False, progress: bool = False):
    """Run every variant of ``scenario``, write its experiment folder, and exit non-zero if a
    run diverged (exit 3, logs kept) or was interrupted (exit 130, its log so far kept), or,
    with ``strict``, if a run failed a health check (exit 6, everything written). ``progress``:
    a bar over the simulated seconds of every variant, with an ETA, when stderr is a terminal."""
    from tqdm import tqdm

    from ..analysis.outputs import Timings, write_experiment
    from ..scenarios.runner import run_scenario

    simulated = scenario.scenario.duration * len(scenario.variants)
    # On a terminal only (disable=None): scripts read a run's stderr line by line for its one
    # error line (e.g. "interrupted at t = ..."), which a bar's carriage returns would garble.
    with tqdm(total=simulated, desc=f"simulate {scenario.name}", unit="s", file=sys.stderr,
              disable=None if progress else True,
              bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s simulated [{elapsed}<{remaining}]") as bar:
        results = run_scenario(scenario, advanced=bar.update)
    interrupted = [r for r in results if r.interrupted]
    if interrupted:  # said at once: writing a long log takes a while (Ctrl-C again skips it)
        click.echo(f"{interrupted[0].interrupted}: writing the data so far to {folder} (no figures; "
                   f"Ctrl-C again to skip)", err=True)
    output = write_experiment(scenario, results, folder, Timings(), () if interrupted else formats)
    if interrupted:
        _fail(f"{interrupted[0].interrupted}; the data so far is in {folder} ({len(output.files)} files)",
              ExitCode.INTERRUPTED)
    _echo_claims(output)
    unhealthy = echo_health(scenario.name, output.health)
    click.echo(f"wrote {len(output.files)} files to {folder}"
               + (f" ({unhealthy} unhealthy run{'s' if unhealthy != 1 else ''})" if unhealthy else ""))
    diverged = [r for r in results if r.diverged]
    for r in diverged[:-1]:
        click.echo(f"error: {r.label}: {r.diverged} (log kept: {folder / r.label}.csv)", err=True)
    if diverged:
        r = diverged[-1]
        _fail(f"{r.label}: {r.diverged} (log kept: {folder / r.label}.csv)", ExitCode.DIVERGED)
    exit_if_unhealthy(unhealthy, strict, str(folder))
    return output


@main.command("design")
@click.argument("vehicle")
@out_option("design", "VEHICLE", f"folder for {_KINDS_SLASH}_<vehicle>.toml (one per law) and design_report.md")
@click.option("--speed", type=float, default=None,
              help="design speed u*, m/s (default: the vehicle's cruise speed)")
@click.option("--accept-failures", is_flag=True,
              help="exit 0 even when a design fails one of its checks (a warning line names it)")
@click.option("--feedback-units", type=click.Choice(["authority", "force"]), default="authority", show_default=True,
              help="100 % of the feedback: the DOF's authority at the current speed, or a fixed force "
                   "(its authority at u*; the reading 'feedback units: force', docs/control.md D19)")
def design_cmd(vehicle, out, speed, accept_failures, feedback_units):
    """Apply the gain procedure (docs/control.md, "Gains") to VEHICLE (a built-in name or a
    TOML file): writes MSC, S-plane and PID controllers that `run --controller FILE` takes,
    checks each across the speed envelope (small-signal loop and simulated steps from trim),
    prints the DOF x speed table and writes design_report.md with a figure beside them.
    Exits 7 naming the law, DOF and speed when a check fails (docs/errors.md)."""
    from ..studies.design import design, design_command, vehicle_facts, write_design
    from ..studies.design_check import check_design
    from ..studies.design_report import REPORT_NAME, design_table, write_design_report
    from ..vehicle.forms import load_vehicle

    veh = load_vehicle(vehicle)
    folder = check_output_folder(out or default_out("design", veh.name))  # before the design: exit 2 at once
    notes: list[str] = []
    configs = design(veh, speed, notes=notes, feedback_units=feedback_units)
    paths = write_design(veh, folder, speed, notes, configs, feedback_units)
    for path in paths:
        click.echo(f"wrote {path}")
    for note in notes:
        click.echo(f"chose {note}")
    try:
        check = check_design(veh, configs, vehicle_facts(veh, speed).check_speeds)
    except KeyboardInterrupt:  # the controllers are on disk already: say what they are
        _fail(f"interrupted during the envelope checks; the controllers in {folder} are written but not "
              f"checked (no {REPORT_NAME})", ExitCode.INTERRUPTED)
    click.echo(design_table(check), nl=False)
    write_design_report(folder, check, design_command(veh.name, speed, feedback_units), notes,
                        [p.name for p in paths])
    click.echo(f"wrote {folder / REPORT_NAME}")
    if not check.passed:
        line = check.first_failure_line()
        if not accept_failures:
            _fail(f"{line}; --accept-failures keeps the controllers and exits 0", ExitCode.DESIGN_FAILED)
        click.echo(f"warning: {line}", err=True)


@main.command("sensitivity")
@out_option("sensitivity")
@click.option("--duration", type=float, default=None, help="override every scenario's duration, s")
@progress_option
def sensitivity_cmd(out, duration, progress):
    """Every claim of the figure experiments judged again with each derived constant of the
    gain procedure x0.5 and x2: sensitivity.md, sensitivity.csv, and sensitivity.json (the
    version of the code and data it ran on; `reproduce --out DIR` shows DIR/sensitivity)."""
    from tqdm import tqdm

    from ..studies.sensitivity import sensitivity_settings, sensitivity_table, write_sensitivity

    from ..simulation.warmup import warmup

    out = check_output_folder(out or default_out("sensitivity"))  # before the 25 s of work: exit 2 at once

    warmup()  # before the fork: the workers inherit the loaded kernels
    with tqdm(total=len(sensitivity_settings()), desc="sensitivity", unit="setting", file=sys.stderr,
              disable=not progress) as bar:
        def judged(label):
            bar.set_postfix_str(f"judged with {label}")
            bar.update(1)

        rows = sensitivity_table(duration=duration, progress=judged, workers=min(2, os.cpu_count() or 1))
    for path in write_sensitivity(Path(out), rows, duration):
        click.echo(f"wrote {path}")


@main.command("robustness")
@click.option("--vehicles", type=int, default=64, show_default=True,
              help="vehicles drawn from OID-I's family (hybridauv/studies/data/oid1_family.toml)")
@click.option("--seed", type=int, default=0, show_default=True, help="root seed; vehicle k uses the stream (seed, k)")
@click.option("--experiments", default=None, metavar="NAMES",
              help="comma-separated figure experiments (default: every fig* one, and then the speed sweep too)")
@click.option("--duration", type=float, default=None, help="override every experiment's duration, s (no sweep)")
@click.option("--constants/--no-constants", default=True, show_default=True,
              help="also judge every claim under each constant of the gain procedure x0.5 and x2")
@click.option("--readings/--no-readings", default=True, show_default=True,
              help="also judge every claim under each reading of the paper that "
                   "hybridauv/studies/data/readings.toml marks robustness = true")
@click.option("--workers", type=int, default=None,
              help="worker processes of the embedded Dask cluster (default: one per core; 0: no Dask)")
@click.option("--scheduler", default=None, metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:port)")
@out_option("robustness")
@progress_option
def robustness_cmd(vehicles, seed, experiments, duration, constants, readings, workers, scheduler, out, progress):
    """Every claim of the figure experiments (and the speed sweep) judged on VEHICLES vehicles
    drawn from OID-I's family, each with its controllers re-designed by the gain procedure,
    under each constant of the procedure x0.5 and x2, and under each reading of the paper
    readings.toml marks for it (feedback units, start, S-plane gain): each claim's share of
    vehicles where it holds and its label. Writes robustness.md, robustness.png (claims x settings),
    robustness.csv, robustness_claims.csv,
    vehicles.csv and robustness.json (the version of the code and data it ran on)."""
    from tqdm import tqdm

    from ..scenarios.runner import prepare
    from ..scenarios.schema import builtin_scenarios, load_scenario
    from ..studies.execution import open_executor
    from ..studies.robustness import robustness_tasks, run_robustness, write_robustness
    from ..studies.vehicle_family import load_family

    if vehicles < 1:
        raise ConfigError(f"--vehicles {vehicles}: must be >= 1")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"--duration {duration:g}: must be a positive number of seconds")
    figures = [n for n in builtin_scenarios() if n.startswith("fig")]
    names = figures
    if experiments is not None:
        names = distinct([n.strip() for n in experiments.split(",") if n.strip()], "--experiments")
        unknown = [n for n in names if n not in figures]
        if unknown or not names:
            raise ConfigError(f"--experiments {experiments}: {', '.join(unknown) or 'none given'} "
                              f"not among the figure experiments ({', '.join(figures)})")
    scenarios = [load_scenario(n).with_duration(duration) for n in names]
    for sc in scenarios:  # every file checked before the cluster starts
        prepare(sc)
    sweep = experiments is None and duration is None
    n_tasks = len(robustness_tasks(vehicles, seed, load_family(), constants, readings))
    folder = check_output_folder(out or default_out("robustness"))
    def stop_now(signum, frame):
        # Nothing is written before the study ends, so there is nothing to keep: exit at once
        # (cancelling the cluster's futures one by one and closing it takes seconds; its
        # worker processes end with this one).
        what = "terminated (SIGTERM)" if signum == signal.SIGTERM else "interrupted"
        _fail(f"{what}; nothing written", ExitCode.INTERRUPTED)

    previous = {sig: signal.signal(sig, NotInFinalisers(stop_now)) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        with open_executor(workers, scheduler) as executor:
            click.echo(f"robustness: {n_tasks} settings ({vehicles} vehicles) x {len(scenarios)} experiments"
                       f"{' + the speed sweep' if sweep else ''} on {executor.description}", err=True)
            with tqdm(total=n_tasks, desc="robustness", unit="setting", file=sys.stderr,
                      disable=not progress) as bar:
                def judged(label):
                    bar.set_postfix_str(label)
                    bar.update(1)

                result = run_robustness(executor, scenarios, vehicles, seed, sweep=sweep, constants=constants,
                                        duration=duration, progress=judged, readings=readings)
    except KeyboardInterrupt as err:  # in-process (--workers 0): the run's loop stopped between chunks
        _fail(f"interrupted{': ' + str(err) if str(err) else ''}; nothing written", ExitCode.INTERRUPTED)
    finally:  # the files below are written atomically under the usual handlers
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    for path in write_robustness(folder, result):
        click.echo(f"wrote {path}")
    for label, message in sorted(result.failed.items()):
        click.echo(f"warning: {label} failed: {message}", err=True)
    click.echo(f"{len(result.rows)} claims, {n_tasks} settings in {result.wall_seconds:.1f} s")


@main.command("sweep")
@click.option("--reading", default=None, metavar="READING",
              help='judge under this reading of the paper, e.g. "feedback units: force" '
                   "(hybridauv/studies/data/readings.toml; default: the nominal reading)")
@click.option("--set", "overrides", multiple=True, metavar="LAW.SECTION.KEY=VALUE",
              help="change one constant of a shipped controller first, e.g. msc.yaw.alpha=5 (repeatable)")
@click.option("--speeds", default=None, metavar="LIST",
              help="comma-separated speeds, m/s (default 0.65,1,1.5,2,2.5,3)")
@out_option("sweep")
@formats_option
@strict_option
def sweep_cmd(reading, overrides, speeds, out, formats, strict):
    """The speed sweep alone (depth and heading steps at 0.65-3 m/s, every law, oid1): under
    one reading of the paper and with constants of the shipped controllers changed. Prints
    the overshoot and IAE of each step per speed and the sweep's claims; writes
    speed_sweep/sweep.csv, the figure and sweep.md into OUT."""
    from ..analysis.verdicts import NOT_EVALUATED
    from ..core.files import atomic_write_text
    from ..studies.readings import readings_of, sweep_arguments
    from ..studies.sweep import SPEEDS, controllers_with, run_sweep, write_sweep

    fmt = check_formats(formats)
    chosen = SPEEDS
    if speeds is not None:
        try:
            chosen = tuple(sorted({float(v) for v in speeds.split(",") if v.strip()}))
        except ValueError:
            chosen = ()
        if not chosen or not all(math.isfinite(v) and 0.0 < v for v in chosen):
            raise ConfigError(f"--speeds {speeds}: give positive speeds in m/s, comma-separated (e.g. 2,2.5,3)")
    configs = controllers_with(overrides)
    arguments = {"configs": configs}
    if reading is not None:
        known = {r.name: r for r in readings_of()}
        if reading not in known:
            raise ConfigError(f"--reading {reading!r}: not a reading of readings.toml (readings: "
                              f"{'; '.join(known)})")
        arguments = sweep_arguments(known[reading], configs)
    folder = check_output_folder(out or default_out("sweep"))
    health: list = []
    try:
        records = run_sweep(speeds=chosen, health=health, **arguments)
    except KeyboardInterrupt as err:  # its files are written after the runs
        _fail(f"interrupted{': ' + str(err) if str(err) else ''}; nothing written", ExitCode.INTERRUPTED)
    output = write_sweep(folder, records, fmt, health=health)
    path = atomic_write_text(folder / "speed_sweep" / "sweep.md", output.section)
    what = f"under \"{reading}\"" if reading else "on the nominal reading"
    click.echo(f"speed sweep {what}" + (f", with {', '.join(overrides)}" if overrides else "") + ":")
    for dof in ("depth", "heading"):
        for metric, shown, unit in (("overshoot", 100.0, "%"), ("iae", 1.0, "m s" if dof == "depth" else "rad s")):
            click.echo(f"{dof} {metric} [{unit}] at " + ", ".join(f"{v:g}" for v in chosen) + " m/s:")
            for law in sorted({r.controller for r in records}):
                values = {r.speed: r.value for r in records
                          if (r.controller, r.dof, r.metric) == (law, dof, metric)}
                click.echo(f"  {law}: " + " / ".join(f"{shown * values[v]:.3g}" if v in values else "-"
                                                     for v in chosen))
    for c in output.claims:
        click.echo(f"[{c.verdict}] {c.claim.text}" + (f": {c.evidence}" if c.verdict == NOT_EVALUATED else ""))
    for p in output.files + [path]:
        click.echo(f"wrote {p}")
    exit_if_unhealthy(echo_health("speed_sweep", health), strict, "the speed sweep")


@main.command("scenarios")
def scenarios_cmd():
    """List the built-in scenarios."""
    from ..scenarios.schema import builtin_scenarios, load_scenario

    for name in builtin_scenarios():
        click.echo(f"{name}: {load_scenario(name).scenario.description}")


@main.command("run")
@click.argument("scenario")
@click.option("--controller", "controller", default=None,
              help=f"run only this controller (a law's kind: {_KINDS}; or a TOML file)")
@out_option("run", "SCENARIO")
@click.option("--duration", type=float, default=None, help="override the scenario's duration, s")
@formats_option
@vehicle_option
@strict_option
@progress_option
def run_cmd(scenario, controller, out, duration, formats, vehicle, strict, progress):
    """Run SCENARIO (a built-in name or a TOML file): data, figure, metrics."""
    from ..scenarios.schema import load_scenario

    sc = _with_vehicle(load_scenario(scenario), vehicle).with_controllers([controller] if controller else None)
    sc = sc.with_duration(duration)
    folder, fmt = _prepare_output(sc, out or default_out("run", sc.name), formats)
    _run_and_write(sc, folder, fmt, strict, progress)


@main.command("compare")
@click.argument("scenario")
@click.option("--controllers", default=",".join(law_kinds()), show_default=True,
              help="comma-separated controllers to run on the same scenario")
@out_option("compare", "SCENARIO")
@click.option("--duration", type=float, default=None, help="override the scenario's duration, s")
@formats_option
@vehicle_option
@strict_option
@progress_option
def compare_cmd(scenario, controllers, out, duration, formats, vehicle, strict, progress):
    """The same SCENARIO under each controller, overlaid in one figure."""
    from ..scenarios.schema import load_scenario

    names = distinct([c.strip() for c in controllers.split(",") if c.strip()], "--controllers")
    if not names:
        raise click.BadParameter("--controllers: give at least one controller")
    sc = _with_vehicle(load_scenario(scenario), vehicle).with_controllers(names).with_duration(duration)
    folder, fmt = _prepare_output(sc, out or default_out("compare", sc.name), formats)
    _run_and_write(sc, folder, fmt, strict, progress)


@main.command("reproduce")
@click.option("--out", type=click.Path(file_okay=False), default="results", show_default=True,
              help="results folder (one subfolder per experiment)")
@click.option("--duration", type=float, default=None, help="override every scenario's duration, s (for a quick look)")
@formats_option
@progress_option
@strict_option
def reproduce_cmd(out, duration, formats, progress, strict):
    """Reproduce the paper's experiments (figures 2 and 4-7), the speed sweep and the fault experiments."""
    import time

    start = time.perf_counter()  # the wall time reported includes the imports below
    import os

    from tqdm import tqdm

    from ..analysis.outputs import ExperimentOutput, Timings, write_reproduction, write_robustness_figure
    from ..scenarios.runner import prepare
    from ..scenarios.schema import load_scenario
    from ..simulation.warmup import warmup
    from ..studies.readings import reading_judges
    from ..studies.reproduction import ExperimentJob, SweepJob, reproduced_scenarios, run_jobs
    from ..studies.sensitivity import SHIPPED, stored_sensitivity_section

    fmt = check_formats(formats)
    scenarios = [load_scenario(n).with_duration(duration) for n in reproduced_scenarios()]
    prepared = [prepare(sc) for sc in scenarios]  # every file checked before anything runs
    out_dir = check_output_folder(out)
    timings = Timings()
    t0 = time.perf_counter()
    warmup()  # in this process, before the fork: the workers inherit the loaded kernels
    timings.extra["compile_or_cache_load"] = time.perf_counter() - t0
    # Every claim under each other reading of the paper (hybridauv.studies.readings); only
    # scenarios with claims run them, only the variants a reading changes are run again.
    judges = reading_judges()
    jobs = [ExperimentJob(sc, out_dir / sc.name, judges if sc.claims else (), checked)
            for sc, checked in zip(scenarios, prepared)]
    jobs.append(SweepJob(out_dir))  # the paper's central argument: performance against speed
    t0 = time.perf_counter()
    workers = min(2, os.cpu_count() or 1)
    with tqdm(total=len(jobs), desc="simulate and write", unit="experiment", file=sys.stderr,
              disable=not progress) as bar:
        def done(name):
            bar.set_postfix_str(name)
            bar.update(1)

        # The robustness figure needs every claim, not every job: drawn here while the
        # workers run the experiments without claims (run_jobs hands those out last).
        outputs, diverged, robustness_figure = run_jobs(
            jobs, timings, fmt, out_dir, workers=workers, progress=done,
            claims_done=lambda judged: write_robustness_figure(judged, out_dir, timings, fmt))
    timings.extra["experiments"] = time.perf_counter() - t0
    # Too long for reproduce's budget (minutes): the study in this folder if there is one,
    # else the one the project last measured, each said to be current or not.
    outputs.append(ExperimentOutput("sensitivity", [], [], [],
                                    stored_sensitivity_section(out_dir / "sensitivity", SHIPPED)))
    from ..studies.robustness import SHIPPED as ROBUSTNESS_SHIPPED, stored_robustness_section

    outputs.append(ExperimentOutput("robustness", [], [], [],
                                    stored_robustness_section(out_dir / "robustness", ROBUSTNESS_SHIPPED)))
    header = ("# Reproduction of \"Research on Motion Control of AUV with Hybrid Actuators\"\n\n"
              "Generated by `hybridauv reproduce` from the runs in this folder; every number below is "
              "measured from the logged data (see metrics.csv).\n\n"
              "The controllers are the gain procedure's, checked across each vehicle's speed envelope "
              "(`hybridauv design`; their reports in docs/design/). The verdicts that changed when the "
              "procedure began to check its own designs (issue 18), and why, are listed in docs/control.md, "
              "\"Reproduction verdicts changed by the checked design\".")
    write_reproduction(outputs, out_dir, timings, header, fmt, robustness_figure)
    wall = time.perf_counter() - start
    from ..analysis.report import headline_counts

    for o in outputs:
        for c, label in zip(o.claims, o.labels):
            click.echo(f"[{c.verdict}; {label}] {o.scenario}: {c.claim.text}")
    click.echo("claims: " + headline_counts([c for o in outputs for c in o.claims],
                                            [lab for o in outputs for lab in o.labels]).replace("**", ""))
    unhealthy = sum(echo_health(o.scenario, o.health) for o in outputs)
    if unhealthy:
        click.echo(f"health: {unhealthy} unhealthy runs (report.md says which; docs/health.md)")
    click.echo(f"wall time {wall:.1f} s: compile/cache load {timings.extra['compile_or_cache_load']:.1f}, "
               f"experiments {timings.extra['experiments']:.1f} on {workers} processes (their time: simulation "
               f"{timings.simulation:.1f}, other readings {timings.second_reading:.1f}, figures {timings.figures:.1f}, "
               f"metrics {timings.metrics:.1f}, files {timings.files:.1f}); report: {out_dir / 'report.md'}")
    for name, label, message in diverged:
        click.echo(f"error: {name}/{label}: {message} (log kept in {out_dir / name})", err=True)
    if diverged:
        sys.exit(int(ExitCode.DIVERGED))
    exit_if_unhealthy(unhealthy, strict, str(out_dir))


@main.command("montecarlo")
@click.argument("scenario", required=False)
@click.option("--runs", type=int, default=100, show_default=True, help="number of perturbed runs (draws)")
@click.option("--seed", type=int, default=0, show_default=True, help="root seed; run i uses child i of it")
@click.option("--vary", "vary", multiple=True, metavar="SPEC|FILE",
              help="perturbation, e.g. 'mass=normal(0, 3%)' or 'current.speed=uniform(0, 0.4)', or a TOML "
                   "file of [[vary]] tables (repeatable; see docs/studies.md)")
@click.option("--controllers", default=None, help="comma-separated controllers (default: the scenario's variants)")
@click.option("--duration", type=float, default=None, help="override the scenario's duration, s")
@click.option("--workers", type=int, default=None,
              help="worker processes of the embedded Dask cluster (default: one per core; 0: no Dask)")
@click.option("--scheduler", default=None, metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:port)")
@out_option("montecarlo", "SCENARIO")
@click.option("--resume", is_flag=True, help="continue the study in --out, skipping finished runs")
@click.option("--overwrite", is_flag=True, help="discard the study in --out and start again")
@click.option("--batch-size", type=int, default=None, help="runs per Dask task (default: chosen from the load)")
@click.option("--lost-bound", "lost_bound", multiple=True, metavar="DOF=VALUE",
              help="a completed run whose |error| exceeds this after metrics_start is 'lost' "
                   "(depth m, speed m/s, heading rad or with a 'deg' suffix; default: half the range the "
                   "DOF's reference spans over the metrics window, at least depth=2, heading=10deg, "
                   "speed=0.25; repeatable)")
@click.option("--saturation-threshold", type=float, default=0.2, show_default=True,
              help="fraction of the run with a command at its limit that marks a run 'saturated'")
@formats_option
@progress_option
@click.option("--list-parameters", is_flag=True, help="list the parameters --vary accepts and exit")
@strict_option
def montecarlo_cmd(scenario, runs, seed, vary, controllers, duration, workers, scheduler, out, resume, overwrite,
                   batch_size, lost_bound, saturation_threshold, formats, progress, list_parameters, strict):
    """Monte Carlo robustness of SCENARIO: perturbed plant, nominal controller, every run recorded."""
    from ..studies.execution import open_executor
    from ..studies.montecarlo import StudyStore, make_study, nominal_rows, run_study
    from ..studies.perturbation import parameter_table
    from ..studies.report import status_counts, write_study_outputs

    if list_parameters:
        click.echo(parameter_table())
        return
    if not scenario:
        raise click.UsageError("missing argument SCENARIO")
    if runs < 1:
        raise ConfigError(f"--runs {runs}: must be >= 1")
    if batch_size is not None and batch_size < 1:
        raise ConfigError(f"--batch-size {batch_size}: must be >= 1")
    names = distinct([c.strip() for c in controllers.split(",") if c.strip()], "--controllers") if controllers else None
    fmt = check_formats(formats)
    # everything is checked before the cluster starts or any run
    bounds = {}
    for item in lost_bound:
        if "=" not in item:
            raise click.BadParameter(f"--lost-bound '{item}': expected DOF=VALUE (e.g. depth=5)")
        dof, value = (p.strip() for p in item.split("=", 1))
        bounds[dof] = parse_value(value, f"--lost-bound {dof}")
    study = make_study(scenario, seed, vary, names, duration, saturation_threshold, lost_bounds=bounds)
    folder = Path(out or default_out("montecarlo", study.scenario.name))
    StudyStore(folder).check(study, resume, overwrite)
    check_output_folder(folder)
    try:
        with open_executor(workers, scheduler) as executor:
            click.echo(f"{study.scenario.name}: {runs} runs x {len(study.labels)} controllers "
                       f"({', '.join(study.labels)}) on {executor.description}", err=True)
            result = run_study(study, runs, executor, folder, resume=resume, overwrite=overwrite,
                               batch_size=batch_size, progress=progress)
    except KeyboardInterrupt as err:  # every finished batch is already on disk (StudyStore.write_batch)
        kept = len({r for r in StudyStore(folder).completed_runs() if r < runs})
        _fail(f"interrupted{': ' + str(err) if str(err) else ''}; {kept} of {runs} runs finished and kept in "
              f"{folder} (continue with --resume)", ExitCode.INTERRUPTED)
    store = StudyStore(folder)
    nominal, nominal_traj = nominal_rows(study)
    trajectories = store.read_trajectories(study, result.table)
    files = write_study_outputs(study, folder, result.table, trajectories, nominal, nominal_traj, fmt)
    counts = status_counts(result.table, study.labels)
    for lab, row in counts.iterrows():
        click.echo(f"  {lab}: " + ", ".join(f"{k} {int(v)}" for k, v in row.items()))
    rate = result.plant_steps / result.wall_time if result.wall_time > 0 else float("nan")
    click.echo(f"{result.runs_run} runs now, {result.runs_done_before} from before; {result.wall_time:.1f} s "
               f"({rate:,.0f} plant steps/s); wrote {len(files)} files to {folder}")
    from ..studies.montecarlo import health_counts, unhealthy_runs

    # One warning line per failed check (with how many runs failed it): a study has many runs.
    for lab, checks in health_counts(result.table, study.labels).items():
        for check, n in sorted(checks.items(), key=lambda kv: -kv[1]):
            click.echo(f"warning: {study.scenario.name}/{lab}: {check} failed in {n} of "
                       f"{int((result.table['controller'] == lab).sum())} runs (runs.csv, column health)", err=True)
    if result.failed_batches:
        n = sum(len(b) for b, _ in result.failed_batches)
        click.echo(f"error: {n} runs did not finish ({result.failed_batches[0][1]}); run again with --resume",
                   err=True)
        sys.exit(int(ExitCode.INCOMPLETE))
    exit_if_unhealthy(unhealthy_runs(result.table), strict, str(folder))


@main.command("tune")
@click.argument("scenarios", nargs=-1, required=True)
@click.option("--controller", "controller", required=True,
              help=f"starting controller: a law's kind ({_KINDS}) or a controller TOML file")
@click.option("--budget", type=int, default=100, show_default=True, help="number of trials (gain sets evaluated)")
@click.option("--seed", type=int, default=0, show_default=True, help="seed of the search and of the draws")
@click.option("--gains", default=None, metavar="LIST",
              help="comma-separated SECTION.KEY[=LOW:HIGH] to tune (default: the kind's main gains)")
@click.option("--range", "factor", type=float, default=4.0, show_default=True,
              help="a gain without LOW:HIGH is searched in start/RANGE .. start*RANGE (log-uniform)")
@click.option("--draws", type=int, default=1, show_default=True,
              help="Monte Carlo draws per scenario per trial (robust gains; with --vary)")
@click.option("--vary", "vary", multiple=True, metavar="SPEC|FILE", help="perturbations of the draws (as montecarlo)")
@click.option("--duration", type=float, default=None, help="override the scenarios' duration, s")
@click.option("--effort-weight", type=float, default=1.0, show_default=True,
              help="weight of the command travel (actuator ranges per 100 s) in the cost")
@click.option("--scale", "scales", multiple=True, metavar="DOF=VALUE",
              help="error counted as 1 in the cost: speed (m/s, 0.1), heading (rad, 0.05), depth (m, 0.5)")
@click.option("--batch", type=int, default=8, show_default=True, help="trials asked and evaluated together")
@click.option("--workers", type=int, default=None, help="embedded Dask cluster size (default: one per core; 0: no Dask)")
@click.option("--scheduler", default=None, metavar="ADDRESS", help="run on an existing Dask cluster")
@out_option("tune", "CONTROLLER")
@formats_option
@progress_option
def tune_cmd(scenarios, controller, budget, seed, gains, factor, draws, vary, duration, effort_weight, scales,
             batch, workers, scheduler, out, formats, progress):
    """Search CONTROLLER's gains minimising tracking error + effort over SCENARIOS (Optuna, seeded)."""
    from ..core.config import validate_mapping
    from ..studies.execution import open_executor
    from ..studies.tuning import TuneCost, make_tuning, run_tuning, write_tuning_outputs

    effort_weight = finite_number(effort_weight, "--effort-weight")
    factor = finite_number(factor, "--range")
    fmt = check_formats(formats)
    cost = {"effort_weight": effort_weight}
    for item in scales:
        dof, sep, value = item.partition("=")
        if not sep or dof.strip() not in ("speed", "heading", "depth"):
            raise ConfigError(f"--scale '{item}': expected speed=VALUE, heading=VALUE or depth=VALUE")
        cost[f"{dof.strip()}_scale"] = positive_number(value.strip(), f"--scale {item}")
    if effort_weight < 0:
        raise ConfigError(f"--effort-weight {effort_weight}: must be >= 0")
    setup = make_tuning(list(scenarios), controller, budget, seed, gains, factor, draws, vary, duration,
                        validate_mapping(TuneCost, cost, "tune options"), batch)
    folder = check_output_folder(out or default_out("tune", Path(controller).stem))
    with open_executor(workers, scheduler) as executor:
        click.echo(f"tuning {len(setup.task.gains)} gains of {controller} on {', '.join(setup.scenarios)}: "
                   f"{budget} trials x {len(setup.scenarios) * len(setup.task.draws)} runs on "
                   f"{executor.description}", err=True)
        result = run_tuning(setup, executor, progress)
        if result.interrupted:  # said at once: stopping the cluster and writing take a while
            click.echo(f"{result.interrupted}: stopped; writing the {len(result.trials)} finished trials to {folder}",
                       err=True)
    files = write_tuning_outputs(result, folder, fmt)
    if result.interrupted:
        _fail(f"{result.interrupted}: kept the {len(result.trials)} finished trials of {setup.budget} "
              f"({len(files)} files in {folder})", ExitCode.INTERRUPTED)
    click.echo(f"cost: start {result.start.cost:.5g}, tuned {result.best.cost:.5g} (trial {result.best.trial}); "
               f"{result.wall_time:.1f} s")
    click.echo(f"wrote {len(files)} files to {folder}; use: hybridauv run {setup.scenarios[0]} "
               f"--controller {folder / 'best_controller.toml'}")


from .onboard_commands import register as _register_onboard_commands  # noqa: E402

__all__ = ["parse_value", "check_command", "parse_settings", "main", "vehicles_cmd", "maneuver_cmd",
           "design_cmd", "sensitivity_cmd", "robustness_cmd", "scenarios_cmd", "run_cmd", "compare_cmd", "reproduce_cmd",
           "montecarlo_cmd", "tune_cmd"]

_register_onboard_commands(main)

if __name__ == "__main__":  # pragma: no cover
    main()
