"""The gain procedure checks its own design across the speed envelope (issue 18, items 1-3):
the sampled loop check reproduces the limit cycle it must prevent, the procedure's choices
remove it, every law reaches the same output range, the designs hold large depth and
heading steps at the checked speeds (reduced grid here, the full grid in a slow test) and
the CLI shows its work and says when a spec cannot be met."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from hybridauv.analysis.health import run_health
from hybridauv.cli.main import main
from hybridauv.control.laws import controller_from_mapping, law_module, load_controller
from hybridauv.core.errors import ExitCode
from hybridauv.scenarios.runner import dof_actuators
from hybridauv.actuators.models import command_limits
from hybridauv.simulation.closed_loop import run_closed_loop
from hybridauv.simulation.trim import trimmed_start
from hybridauv.stack.stack import ControlStack
from hybridauv.studies.design import PITCH_RATE_LIGHTENING, design, design_inputs, design_mappings, vehicle_facts
from hybridauv.studies.design_check import (DESIGN_TARGET, FULL_GRID, REDUCED_GRID, START_DEPTH, _Hull, authority_at,
                                            check_design, hull_linearisation, loop_check, loop_gains,
                                            loop_lag_sum, loop_step_response, settling_limit, speed_grid, step_check,
                                            surge_step_response)
from hybridauv.vehicle.forms import load_vehicle

ROOT = Path(__file__).resolve().parents[1]


def _heading_step(vehicle, cfg, speed, degrees=90.0, duration=200.0):
    stack = ControlStack(vehicle, cfg)
    eta0, nu0 = [0, 0, START_DEPTH, 0, 0, 0], [speed, 0, 0, 0, 0, 0]
    ref0 = (speed, 0.0, START_DEPTH)
    state, act0 = trimmed_start(stack, eta0, nu0, ref0)
    refs = np.tile([speed, math.radians(degrees), START_DEPTH], (int(duration / 0.5), 1))
    refs[0] = ref0
    log = run_closed_loop(vehicle, cfg, refs, duration, eta0=eta0, nu0=nu0, actuators0=act0, stack=stack,
                          stack_state=state)
    return run_health("step", log, dof_actuators(cfg), command_limits(vehicle))


def test_the_printed_yaw_exponent_limit_cycles_at_3_m_s_and_the_loop_check_says_so():
    """OID-I's MSC with the printed alpha6 = 5 (issue 18): at 3 m/s the sampled small-signal
    yaw loop is unstable and the simulated 90 deg heading step limit-cycles; the procedure's
    alpha passes the loop check there and the same step settles."""
    v = load_vehicle("oid1")
    maps = design_mappings(v)
    printed = controller_from_mapping(dict(maps["msc"], yaw=dict(maps["msc"]["yaw"], alpha=5.0)))
    chosen = controller_from_mapping(maps["msc"])
    assert chosen.yaw.alpha < 5.0
    hull = _Hull(v)
    bad = loop_check(v, printed, 3.0, hull, dofs=("yaw",))[0]
    good = loop_check(v, chosen, 3.0, hull, dofs=("yaw",))[0]
    assert not bad.stable and bad.omega_n_t > 1.0
    assert good.passed and good.stable and good.phase_margin_deg >= 45.0
    cycles = [f for f in _heading_step(v, printed, 3.0).failures if f.check == "limit_cycle"]
    assert cycles and cycles[0].subject == "heading"
    assert not [f for f in _heading_step(v, chosen, 3.0).failures if f.check == "limit_cycle"]


@pytest.mark.parametrize("vehicle", ["oid1", "remus100", "nps_auv2"])
def test_every_law_reaches_the_same_output_range(vehicle):
    """The same reachable feedback range for the MSC, the S-plane and the PID (Ks % of the
    authority: issue 18 item 2): each law's kernel on errors far beyond its linear zone, at
    the top speed and at rest, then the stack's output_limit, gives +-Ks; the PID's P + D is
    bounded inside the kernel as the S-plane's Ks h(s) is."""
    v = load_vehicle(vehicle)
    cfgs = design(v)
    u_top = vehicle_facts(v).top_speed
    for dof, i in (("heave", 2), ("pitch", 4), ("yaw", 5)):
        ks = cfgs["splane"].dof(dof).ks
        for sign in (1.0, -1.0):
            for u in (0.0, u_top):
                reached = {}
                for kind, cfg in cfgs.items():
                    arrays = ControlStack(v, cfg).arrays
                    law = law_module(cfg)
                    e = np.zeros(6)
                    e[i] = sign * 1e3
                    fb, static, mem_out = np.zeros(6), np.zeros(6), np.zeros(6)
                    internals = np.zeros(len(law.INTERNALS) * 6)
                    law.step(arrays.gains, e, np.zeros(6), u / arrays.settings.u_ref, 0.5, arrays.settings.output_limit,
                             np.zeros(6), fb, static, mem_out, internals)
                    reached[kind] = float(np.clip(fb[i], -arrays.settings.output_limit[i], arrays.settings.output_limit[i]))
                assert reached == pytest.approx({k: sign * ks for k in cfgs}, rel=1e-9), (dof, u, reached)


def test_speed_grid_spans_the_envelope():
    assert speed_grid(0.5, 2.0, 3.0, 5) == pytest.approx((0.5, 1.25, 2.0, 2.5, 3.0))
    grid = speed_grid(0.5, 1.8, 1.79, 5)  # a design speed above the top: evenly spaced
    assert len(set(grid)) == 5 and grid[0] == 0.5 and grid[-1] == 1.79
    facts = vehicle_facts(load_vehicle("oid1"))
    assert len(facts.check_speeds) >= 5 and facts.check_speeds[0] == 0.5
    assert facts.design_speed in facts.check_speeds and facts.check_speeds[-1] == pytest.approx(facts.top_speed)


def test_the_loop_model_carries_the_sway_coupling():
    """The heading loop model includes sway (N_v, the Munk moment): OID-I's S-plane yaw with the
    rule's rate normalisation has less phase margin at speed than its yaw alone would (the
    measured 10 deg step overshoots 28 %), which is why the procedure weights the rate more."""
    v = load_vehicle("oid1")
    maps = design_mappings(v)
    rule = controller_from_mapping(dict(maps["splane"], yaw=dict(maps["splane"]["yaw"], rate_scale=1.0)))
    hull = _Hull(v)
    lin = hull_linearisation(hull, 2.57)
    assert lin["yaw"][0].shape == (2, 2) and lin["pitch"][0].shape == (2, 2)
    row = loop_check(v, rule, 2.57, hull, dofs=("yaw",))[0]
    assert 40.0 < row.phase_margin_deg < 50.0
    chosen = loop_check(v, controller_from_mapping(maps["splane"]), 2.57, hull, dofs=("yaw",))[0]
    assert chosen.phase_margin_deg >= 55.0 - 1e-6


def test_the_small_signal_step_response_is_the_textbook_one():
    """loop_step_response on loops with known answers: a PD loop on a stiff hull (no lag, no
    integral) settles at Kp / (Kp + K) of the step (why a pitch without an integral follows
    only part of theta_d), an integral takes it to the step, and an unstiff loop with damping
    0.3 overshoots by exp(-zeta pi / sqrt(1 - zeta^2)) = 37.2 %."""
    mass, damping = np.array([[2.0]]), np.array([[3.0]])
    y = loop_step_response(mass, damping, 6.0, 0.0, (2.0, 1.0, 0.0), 0.01, 60.0)
    assert y[-1] == pytest.approx(2.0 / (2.0 + 6.0), rel=1e-3)
    assert loop_step_response(mass, damping, 6.0, 0.0, (2.0, 1.0, 1.0), 0.01, 300.0)[-1] == pytest.approx(1.0, abs=1e-3)
    zeta = 0.3
    y = loop_step_response(np.array([[1.0]]), np.array([[0.0]]), 0.0, 0.0, (1.0, 2.0 * zeta, 0.0), 0.001, 30.0)
    assert y.max() - 1.0 == pytest.approx(math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta ** 2)), abs=0.005)


def _one_m_step(vehicle, cfg, speed):
    return step_check(vehicle, cfg, ControlStack(vehicle, cfg), _Hull(vehicle), "depth", 1.0, speed,
                      vehicle_facts(vehicle).top_speed)


@pytest.mark.parametrize("law", ["splane", "pid", "msc"])
def test_remus100_follows_a_small_depth_step_at_the_low_edge(law):
    """REMUS 100 at 1.1 m/s, 1 m depth step: its righting moment is 2.7 x the rule's pitch
    stiffness there, so the pitch followed a quarter of theta_d and the S-plane's and PID's
    offset (its pole a decade below a loop that left out the hull's stiffness) crept in over
    minutes: 190 s against the 106 s limit; the MSC (no integral) 136 s. With the integral's
    pole placed on the loop with the hull's stiffness and k15 raised as far as the top speed's
    loop allows, every law meets overshoot and settling."""
    v = load_vehicle("remus100")
    low = vehicle_facts(v).check_speeds[0]
    row = _one_m_step(v, design(v)[law], low)
    assert row.passed, row.reason
    assert row.settling_time < 0.95 * row.settling_limit


def test_oid1_heave_integral_gate_meets_the_small_step_and_keeps_the_learning_rate():
    """OID-I at 0.5 m/s (tunnel thrusters alone, omega_n = 0.087 rad/s): with the rule's heave
    integral (its pole a decade below the loop) and no gate, the S-plane's 1 m depth step from
    trim overshoots beyond the settling band (the integral winds up on the slow approach) and
    decays at the integral's slow pole, past its limit (measured 18.4 %, 150 s against 113 s).
    With the design's gate (the integral holds while e + T_g e_dot has crossed zero) the same
    rate meets the step (measured 5.2 %, 66 s), so the procedure keeps the rule's rate (the
    reset-start learning: tests/test_closed_loop.py) and writes no note. The gated sampled loop
    predicts the simulated overshoot within 2 % of the step."""
    v = load_vehicle("oid1")
    facts = vehicle_facts(v)
    notes = []
    maps = design_mappings(v, notes=notes)
    rule = design_inputs(facts)["heave"]
    heave = maps["splane"]["heave"]
    assert heave["offset_rate"] == rule.integral_rate and heave["offset_gate_time"] == rule.integral_gate_time > 0.0
    assert maps["pid"]["heave"]["integral_gate_time"] == rule.integral_gate_time
    assert not [n for n in notes if "heave integral" in n]
    cfg = controller_from_mapping(maps["splane"])
    row = _one_m_step(v, cfg, 0.5)
    assert row.passed and row.overshoot < 0.1, row.reason
    ungated = controller_from_mapping(dict(maps["splane"], heave=dict(heave, offset_gate_time=0.0)))
    late = _one_m_step(v, ungated, 0.5)
    assert late.overshoot > 0.15 and not late.settling_time <= late.settling_limit
    stack = ControlStack(v, cfg)
    mass, damping, stiffness = hull_linearisation(_Hull(v), 0.5)["heave"]
    authority = authority_at(stack, 0.5)[2]
    gains = (0.25 * authority, 1.1 * authority, cfg.heave.force_scale * rule.integral_rate)  # Ks k1 / 200 A, ...
    y = loop_step_response(mass, damping, stiffness, 0.0, gains, 0.5, 400.0, gate=cfg.heave.offset_gate_time)
    assert y.max() - 1.0 == pytest.approx(row.overshoot, abs=0.02)
    y = loop_step_response(mass, damping, stiffness, 0.0, gains, 0.5, 400.0)
    assert y.max() - 1.0 == pytest.approx(late.overshoot, abs=0.02)


@pytest.mark.parametrize("vehicle", ["oid1", "nps_auv2", "remus100", "stretched"])
def test_designs_hold_large_steps_across_the_envelope_reduced_grid(vehicle, tmp_path):
    """Reduced grid (3 speeds: lowest, design, top; 10 m depth, 90 deg heading, a speed step):
    every law of the design holds the steps without sustained oscillation, within the steady
    specs, and a 10 m depth step commands the pitch limit."""
    v = load_vehicle(_stretched(tmp_path) if vehicle == "stretched" else vehicle)
    facts = vehicle_facts(v)
    cfgs = design(v)
    speeds = speed_grid(facts.low_speed, facts.design_speed, facts.top_speed, REDUCED_GRID.n_speeds)
    check = check_design(v, cfgs, speeds, REDUCED_GRID)
    assert len(check.steps) == 3 * 3 * 3
    for row in check.steps:
        where = f"{row.law} {row.dof} {row.step:g} at {row.speed:.3g} m/s: {row.reason}"
        assert "limit_cycle" not in row.health and "reversals" not in row.health, where
        assert abs(row.steady_error) <= row.steady_limit, where
        assert row.overshoot <= 0.2, where
        if row.dof == "depth" and row.speed >= cfgs[row.law].switching.u2:
            assert row.max_pitch_deg >= 0.9 * 15.0, where
    assert all(r.stable for r in check.loops)


def _stretched(folder: Path) -> Path:
    """REMUS 100 made 20 % longer (its mass and inertia recomputed from the hull, torpedo form)."""
    text = (ROOT / "hybridauv/vehicle/data/remus100.toml").read_text().replace('name = "remus100"',
                                                                               'name = "remus120"')
    text, n = re.subn(r"^length = 1\.6 ", "length = 1.92 ", text, flags=re.M)
    assert n == 2
    path = folder / "remus120.toml"
    path.write_text(text)
    return path


#: The failed checks docs/control.md ("What the shipped designs do") states, by vehicle:
#: (law, DOF, step (3 significant digits), speed m/s). None since the pitch rate weight
#: (docs/control.md, "pitch rate weight"): REMUS 100 in matrix form failed the MSC's 1 m depth
#: step at 0.887 m/s (134.3 s against 123 s) until then.
STATED_FAILURES: dict = {}


def test_the_pitch_rate_weight_is_lightened_where_k15_stops_short():
    """REMUS 100 in matrix form: with the rule's pitch rate weight the top speed's gain margin
    caps k15 at x0.761 of the rule, and the MSC (no pitch integral) follows 43 % of theta_d at
    0.887 m/s. The gain margin is the rate term's: with the chosen k15 and the rule's rate
    weight the sampled pitch loop misses the design target at the top speed, with the lighter
    chosen one it meets it at every checked speed (S-plane with and without its integral), and
    every law gets the same normalisation. OID-I and NPS AUV II keep the rule's."""
    v = load_vehicle("remus100_matrix")
    facts = vehicle_facts(v)
    maps = design_mappings(v)
    pitch = maps["splane"]["pitch"]
    rule = design_inputs(facts)["pitch"]
    assert pitch["rate_scale"] in PITCH_RATE_LIGHTENING and pitch["rate_scale"] > 1.0
    assert pitch["k1"] > rule.k1 > 0.761 * rule.k1  # the rule's rate weight allowed x0.761 only
    assert maps["msc"]["pitch"]["rate_scale"] == maps["pid"]["pitch"]["rate_scale"] == pitch["rate_scale"]
    hull = _Hull(v)
    top = facts.check_speeds[-1]
    for integral in (pitch["offset_rate"], 0.0):
        chosen = controller_from_mapping(dict(maps["splane"], pitch=dict(pitch, offset_rate=integral)))
        heavy = controller_from_mapping(dict(maps["splane"], pitch=dict(pitch, offset_rate=integral, rate_scale=1.0)))
        for u in facts.check_speeds:
            assert loop_check(v, chosen, u, hull, specs=DESIGN_TARGET, dofs=("pitch",))[0].passed, u
        row = loop_check(v, heavy, top, hull, specs=DESIGN_TARGET, dofs=("pitch",))[0]
        assert not row.passed and row.gain_margin_db < DESIGN_TARGET.gain_margin_db
    for name in ("oid1", "nps_auv2"):
        assert design_mappings(load_vehicle(name))["splane"]["pitch"]["rate_scale"] == 1.0


def test_remus100_matrix_msc_follows_a_small_depth_step_at_the_low_edge():
    """The cell the pitch rate weight met: REMUS 100 in matrix form, the MSC's 1 m depth step at
    0.887 m/s (the lowest speed where its fins hold the 15 deg pitch limit). With the constants
    the rule's rate weight allowed (k15 x0.761 of the rule, rate_scale 1) it settles after its
    limit (measured 134.3 s against 123 s); with the chosen ones within it (105.2 s)."""
    v = load_vehicle("remus100_matrix")
    facts = vehicle_facts(v)
    msc = design_mappings(v)["msc"]
    low = facts.check_speeds[0]
    row = _one_m_step(v, controller_from_mapping(msc), low)
    assert row.passed, row.reason
    before = dict(msc["pitch"], k1=0.761 * design_inputs(facts)["pitch"].k1, rate_scale=1.0)
    before["k2"] = before["k1"] * msc["pitch"]["k2"] / msc["pitch"]["k1"]
    late = _one_m_step(v, controller_from_mapping(dict(msc, pitch=before)), low)
    assert late.settling_time > late.settling_limit > row.settling_time


def test_yaw_error_weight_is_raised_only_where_the_hull_damping_dominates(tmp_path):
    """The stretched REMUS at 1.2 m/s: the S-plane's heading loop is overdamped (damping 1.45,
    the hull's N_r against the printed k26) and a 10 deg step crept in for 26.5 s against its
    25.9 s limit; the procedure raises the yaw's error weight (error_scale < 1) as far as the
    margins allow, and the step passes. OID-I, REMUS 100 and NPS AUV II keep the rule's 1."""
    v = load_vehicle(_stretched(tmp_path))
    notes = []
    maps = design_mappings(v, notes=notes)
    assert 0.4 < maps["splane"]["yaw"]["error_scale"] < 0.7
    assert maps["pid"]["yaw"]["error_scale"] == maps["splane"]["yaw"]["error_scale"]
    assert [n for n in notes if n.startswith("yaw error_scale")]
    cfg = controller_from_mapping(maps["splane"])
    row = step_check(v, cfg, ControlStack(v, cfg), _Hull(v), "heading", 10.0, 1.2, vehicle_facts(v).top_speed)
    assert row.passed, row.reason
    for name in ("oid1", "remus100", "nps_auv2"):
        assert design_mappings(load_vehicle(name))["splane"]["yaw"]["error_scale"] == 1.0


def _rounded(value):
    return None if value is None else float(f"{value:.3g}")


@pytest.mark.slow
@pytest.mark.parametrize("vehicle", ["oid1", "nps_auv2", "remus100", "nps_auv2_mss", "stretched", "remus100_matrix"])
def test_design_passes_its_own_checks_full_grid(vehicle, tmp_path):
    """The full grid (>= 5 speeds, depth 1 and 10 m, heading 10 and 90 deg, a speed step) of
    every law of the design: every check passes but the ones the docs state (and those still
    fail: a stated failure that passes is a stale statement)."""
    v = load_vehicle(_stretched(tmp_path) if vehicle == "stretched" else vehicle)
    check = check_design(v, design(v), vehicle_facts(v).check_speeds, FULL_GRID)
    failed = {(f.law, f.dof, _rounded(getattr(f, "step", None)), _rounded(f.speed)): f for f in check.failures}
    assert set(failed) == STATED_FAILURES.get(vehicle, set()), \
        "\n".join(f"{f.law} {f.dof} at {f.speed:.3g}: {f.reason}" for f in check.failures)


def test_cli_design_shows_its_work_and_fails_with_one_line(tmp_path):
    """`design` prints the DOF x speed table, writes design_report.md and its figure beside the
    controllers; a vehicle whose rudder is too slow for its specs exits 7 with one line naming
    the law, DOF and speed; --accept-failures exits 0 with that line as a warning."""
    text = (ROOT / "hybridauv/vehicle/data/nps_auv2.toml").read_text()
    rudder = 'time_constant = 0.1\ndescription = "rudder;'
    assert text.count(rudder) == 1
    slow = text.replace(rudder, 'time_constant = 0.1\nrate_limit_deg_s = 0.5\ndescription = "rudder;')
    vehicle = tmp_path / "slow_rudder.toml"
    vehicle.write_text(slow.replace('name = "nps_auv2"', 'name = "slow_rudder"', 1))
    out = tmp_path / "ctl"
    res = CliRunner().invoke(main, ["design", str(vehicle), "--out", str(out)])
    assert res.exit_code == ExitCode.DESIGN_FAILED, res.output
    errors = [line for line in res.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and re.search(r"the (msc|splane|pid) design fails its \w+ check at [0-9.]+ m/s",
                                          errors[0]), res.stderr
    assert "Traceback" not in res.output
    assert re.search(r"^law\s+DOF\s+u m/s\s+wn T", res.stdout, flags=re.M)
    assert {p.name for p in out.iterdir()} >= {"design_report.md", "design_steps.png", "msc_slow_rudder.toml"}
    report = (out / "design_report.md").read_text()
    assert "FAILED" in report and "| law | DOF |" in report and "## Failed checks" in report
    header = (out / "pid_slow_rudder.toml").read_text().split("\n\n")[0]
    assert "a test checks" not in header and "design_report.md" in header
    res = CliRunner().invoke(main, ["design", str(vehicle), "--out", str(out), "--accept-failures"])
    assert res.exit_code == 0 and "warning:" in res.stderr and "fails its" in res.stderr


def _matrix_with_propeller_lag(folder: Path, lag: float):
    text = (ROOT / "hybridauv/vehicle/data/remus100_matrix.toml").read_text()
    old = "time_constant = 1.0  # s (PythonVehicleSimulator T_n)"
    assert text.count(old) == 1
    path = folder / f"remus_lag_{lag:g}.toml"
    path.write_text(text.replace(old, f"time_constant = {lag}"))
    return load_vehicle(path)


def test_settling_limit_counts_the_actuator_lag_and_the_control_period(tmp_path):
    """The settling limit of a speed step is 5 (t_min + T_sigma + max(m / D, 4 T, 2 T_sigma)),
    T_sigma = the propeller's lag + T / 2 (docs/control.md "Checks"): REMUS 100 in matrix
    form at 2.42 m/s (hull 1.07 s) with its 1 s rpm lag against the same hull without it
    differs by 5 x ((1.25 - 0.25) + (2.5 - 2.0)) = 7.5 s; the heading's limit by the rudder's
    lag alone."""
    cfg = load_controller("splane_remus100")
    lagged, instant = _matrix_with_propeller_lag(tmp_path, 1.0), _matrix_with_propeller_lag(tmp_path, 0.0)
    u, du = 2.42, -0.2 * 2.42
    limits = {}
    for name, v in (("lagged", lagged), ("instant", instant)):
        hull = _Hull(v)
        auth = authority_at(ControlStack(v, cfg), u)
        limits[name] = (settling_limit("speed", du, u, hull, auth, cfg),
                        settling_limit("heading", math.radians(10.0), u, hull, auth, cfg))
        mass, damping, _ = hull_linearisation(hull, u)["surge"]
        t_sigma = loop_lag_sum(v, cfg, "surge", u)
        own = float(mass[0, 0] / damping[0, 0])
        expected = 5.0 * (float(hull.M[0, 0]) * abs(du) / auth[0] + t_sigma + max(own, 2.0, 2.0 * t_sigma))
        assert limits[name][0] == pytest.approx(expected, rel=1e-9)
        assert t_sigma == pytest.approx({"lagged": 1.25, "instant": 0.25}[name])
    assert own < 2.0
    assert limits["lagged"][0] - limits["instant"][0] == pytest.approx(7.5, rel=1e-6)
    assert limits["lagged"][1] == pytest.approx(limits["instant"][1], rel=1e-9)


def test_the_lagged_surge_pi_settles_speed_steps_at_the_top_of_the_envelope():
    """REMUS 100 in matrix form: a PI of constant gains placed by the modulus optimum at the
    slowest hull pole (0.887 m/s) left a slow real pole at speed (the 1.96 and 2.42 m/s steps
    settled in 24.1 s, overdamped); the PI searched over the checked speeds settles them
    within their limits, and its sampled small-signal step predicts the simulated one."""
    v = load_vehicle("remus100_matrix")
    cfg = design(v)["splane"]
    facts = vehicle_facts(v)
    hull = _Hull(v)
    stack = ControlStack(v, cfg)
    for u in facts.check_speeds[-2:]:
        row = step_check(v, cfg, stack, hull, "speed", 0.2, u, facts.top_speed)
        assert row.passed, f"{u:.3g} m/s: {row.reason}"
        assert row.settling_time < 0.9 * row.settling_limit
        mass, damping, _ = hull_linearisation(hull, u)["surge"]
        gains = loop_gains(cfg, "surge", u, float(authority_at(stack, u)[0]))
        y = surge_step_response(mass, damping, 1.0, gains, 0.5, 3.0 * row.settling_limit)
        outside = np.flatnonzero(np.abs(y - 1.0) > 0.05)
        predicted = 0.5 * (outside[-1] + 1)
        assert predicted == pytest.approx(row.settling_time, rel=0.35), (predicted, row.settling_time)
