"""The fault-aware stack in closed loop: the built-in fault experiments (aware vs unaware,
bands on the measured errors), the NPS AUV II saturated-planes regression, the CLI, the
report section, declarations through the stack, and Monte Carlo over fault times."""

from __future__ import annotations

import math

import numpy as np
import pytest
from click.testing import CliRunner

from hybridauv.analysis.faults import run_fault_metrics
from hybridauv.cli.main import main
from hybridauv.scenarios.runner import run_scenario, sensor_noise
from hybridauv.scenarios.schema import Noise, load_scenario
from hybridauv.stack.stack import ControlStack
from hybridauv.vehicle.forms import load_vehicle

OID1 = load_vehicle("oid1")


def _rms_after(result, dof, start):
    log = result.log
    sig, ref = {"depth": ("z", "z_d"), "speed": ("u", "u_d"), "heading": ("psi", "psi_d")}[dof]
    sel = log.t >= start
    err = log[ref][sel] - log[sig][sel]
    if dof == "heading":
        err = np.angle(np.exp(1j * err))
    return float(np.sqrt(np.mean(err ** 2)))


@pytest.fixture(scope="module")
def bow():
    sc = load_scenario("fault_bow_plane_stuck")
    return sc, {r.label: r for r in run_scenario(sc)}


def test_stuck_bow_plane_aware_tracks_depth_unaware_does_not(bow):
    sc, runs = bow
    t0 = sc.faults[0].start
    for law in ("msc", "splane", "pid"):
        a, u = runs[f"{law}_aware"], runs[f"{law}_unaware"]
        assert a.diverged is None and u.diverged is None
        ea, eu = _rms_after(a, "depth", t0), _rms_after(u, "depth", t0)
        # measured (600 s, no noise, from trim; issue 18's checked designs): aware 0.31 / 0.31 / 0.31 m,
        # unaware 0.74 / 0.52 / 0.53 m (before them: aware 1.06 / 1.04 / 1.04, unaware 7.29 / 3.63 / 17.3;
        # the unaware S-plane and PID hold better since their pitch integral counts the hull's stiffness)
        assert ea < 1.6 and ea < 0.7 * eu, (law, ea, eu)
        m = run_fault_metrics(sc, a, OID1)
        assert 0.0 < m["detection_time"] <= 15.0 and m["false_alarms"] == 0.0
        assert m["true_residual_rms_M"] < 0.05 * a.config.pitch.force_scale  # pitch first: met
        mu = run_fault_metrics(sc, u, OID1)
        assert math.isnan(mu.get("detection_time", math.nan))  # no detector in today's stack
        # measured: unaware 73 / 68 / 67 steps pitching the wrong way, aware 12 / 10 / 10
        assert mu["wrong_sign_pitch_steps"] > 3 * m["wrong_sign_pitch_steps"], (law, mu, m)


def test_before_the_fault_aware_and_unaware_fly_the_same(bow):
    sc, runs = bow
    for law in ("msc", "pid"):
        a, u = runs[f"{law}_aware"].log, runs[f"{law}_unaware"].log
        before = a.t < sc.faults[0].start
        assert np.max(np.abs(a["z"][before] - u["z"][before])) < 1e-9


def test_stern_thruster_loss_at_low_speed():
    sc = load_scenario("fault_stern_thruster_loss")
    runs = {r.label: r for r in run_scenario(sc, labels=["msc_aware", "msc_unaware", "pid_aware", "pid_unaware"])}
    t0 = sc.faults[0].start
    for law in ("msc", "pid"):
        a, u = runs[f"{law}_aware"], runs[f"{law}_unaware"]
        ea, eu = _rms_after(a, "depth", t0), _rms_after(u, "depth", t0)
        # measured: aware 0.29 / 0.18 m, unaware 2.60 / 8.37 m (heave first: depth held, trim given up)
        assert ea < 0.4 and ea < 0.25 * eu, (law, ea, eu)
        assert _rms_after(a, "speed", t0) < 0.01
        m = run_fault_metrics(sc, a, OID1)
        assert m["detection_time"] <= 3.0 and m["false_alarms"] == 0.0
        assert m["true_residual_rms_M"] > 0.1 * a.config.pitch.force_scale  # what one thruster cannot give


def test_propeller_loss_keeps_heading_and_speed():
    sc = load_scenario("fault_propeller_loss")
    runs = {r.label: r for r in run_scenario(sc, labels=["msc_aware", "msc_unaware"])}
    t0 = sc.faults[0].start
    a, u = runs["msc_aware"], runs["msc_unaware"]
    # measured: speed RMS aware 0.031, unaware 0.047 m/s; heading 0.095 vs 0.099 rad (mostly the step)
    assert _rms_after(a, "speed", t0) < 0.9 * _rms_after(u, "speed", t0)
    assert _rms_after(a, "heading", t0) <= 1.05 * _rms_after(u, "heading", t0)
    log = a.log
    late = log.t > 300.0
    assert np.max(np.abs(log["psi"][late] - math.radians(45.0))) < math.radians(2.0)
    assert np.max(np.abs(log["u"][late] - 2.0)) < 0.05
    assert run_fault_metrics(sc, a, OID1)["detection_time"] <= 3.0


def test_nps_auv2_saturated_planes_no_wrong_sign_pitch_moment():
    sc = load_scenario("nps_auv2_saturated_planes")
    nps = load_vehicle("nps_auv2")
    runs = {r.label: r for r in run_scenario(sc)}
    a, u = runs["msc_aware"], runs["msc_unaware"]
    assert a.diverged is None
    ma, mu = run_fault_metrics(sc, a, nps), run_fault_metrics(sc, u, nps)
    assert ma["wrong_sign_pitch_allocated"] == 0.0
    # today's distribution allots a nose-up moment while nose-down is asked (measured: 15
    # control steps); the vehicle climbs out of the water (z = -8.9 m)
    assert mu["wrong_sign_pitch_allocated"] > 5
    assert u.log["z"].min() < -5.0
    z = a.log["z"]
    assert z.max() <= 5.25 and abs(z[-1] - 5.0) <= 0.05 and z.min() > -0.5


def test_no_false_alarm_in_the_loop_on_fig7_with_noise():
    sc = load_scenario("fig7_depth_sine").model_copy(update={
        "noise": Noise(position=0.1, depth=0.05, attitude=math.radians(0.2), velocity=0.02,
                       rate=math.radians(0.1))})
    sc = sc.model_copy(update={"variants": sc.controller_variants([("msc", "msc")])})
    assert [v.label for v in sc.variants] == ["msc"]  # fig7 does not compare fault tolerance
    from hybridauv.scenarios.schema import Variant

    sc = sc.model_copy(update={"variants": (Variant(label="msc_aware", controller="msc", fault_tolerant=True),)})
    r = run_scenario(sc)[0]
    assert all(np.all(r.log[f"health_{a.name}"] == 1.0) for a in OID1.actuators)
    assert all(np.all(r.log[f"channel_{c}"] == 0.0) for c in ("x", "y", "z", "phi", "theta", "psi"))
    assert sensor_noise(sc, 10).std() > 0


def test_declared_fault_through_the_stack():
    from hybridauv.control.laws import load_controller

    cfg = load_controller("msc_oid1", OID1)
    stack = ControlStack(OID1, cfg, fault_tolerant=True)
    plain = ControlStack(OID1, cfg)
    meas = np.array([0, 0, 5.0, 0, 0, 0, 2.0, 0, 0, 0, 0, 0])
    s = stack.reset()
    s = stack.declare_fault(s, "rudder", "loss")
    cmd, s, info = stack.step(s, 0.0, meas, (2.0, 0.5, 5.0), feedback=[None] * 7)
    j = [a.name for a in OID1.actuators].index("rudder")
    assert info["health"][j] == 0.0 and cmd[j] == 0.0
    assert info["efforts"][j] == 0.0
    s = stack.clear_fault(s, "rudder")
    cmd, s, info = stack.step(s, 0.5, meas, (2.0, 0.5, 5.0))
    assert info["health"][j] == 1.0 and cmd[j] != 0.0
    with pytest.raises(ValueError, match="not fault-aware"):
        plain.declare_fault(plain.reset(), "rudder", "loss")
    with pytest.raises(ValueError, match="feedback"):
        stack.step(s, 1.0, meas, (2.0, 0.5, 5.0), feedback=[0.0] * 3)


def test_run_one_law_gives_both_variants_and_the_report_section(tmp_path):
    out = tmp_path / "bow"
    res = CliRunner().invoke(main, ["run", "fault_bow_plane_stuck", "--controller", "pid", "--duration", "200",
                                    "--out", str(out), "--formats", "png"])
    assert res.exit_code == 0, res.output
    assert (out / "pid_aware.csv").is_file() and (out / "pid_unaware.csv").is_file()
    text = (out / "report.md").read_text()
    assert "### Fault tolerance" in text and "| pid |" in text
    row = next(line for line in text.splitlines() if line.startswith("| pid |"))
    assert " s |" in row.split("|")[2] + "|"  # a detection time in seconds


def test_monte_carlo_draws_fault_times():
    from hybridauv.studies.montecarlo import make_study, simulate_run

    study = make_study("fault_bow_plane_stuck", 3, ["faults.0.start=uniform(-30, 30)"], ["msc"], 200.0)
    assert study.labels == ("msc_aware", "msc_unaware")
    rows, _ = simulate_run(study, 0, 12345)
    starts = {r["vary.faults.0.start"] for r in rows}
    assert len(starts) == 1 and 120.0 <= starts.pop() <= 180.0
    status = {r["controller"]: r["status"] for r in rows}
    assert status["msc_aware"] == "ok", rows
    assert status["msc_unaware"] in ("ok", "saturated", "lost"), rows  # measured: lost (depth)
