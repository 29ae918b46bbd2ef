"""The gain procedure (hybridauv.studies.design): shipped files are its output, it works on
other vehicles, it refuses a vehicle it cannot control, and the MSC and S-plane differ by the
MSC's two modifications only."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridauv.control.laws import controller_from_mapping, controller_path
from hybridauv.core.errors import ConfigError
from hybridauv.simulation.closed_loop import run_closed_loop
from hybridauv.studies.design import PAPER, design, design_mappings, design_texts, guidance_gain, vehicle_facts
from hybridauv.vehicle.forms import load_vehicle


@pytest.mark.parametrize("vehicle", ["oid1", "nps_auv2", "remus100", "remus100_matrix", "nps_auv2_mss"])
def test_shipped_controllers_are_the_procedures_output(vehicle):
    for name, text in design_texts(load_vehicle(vehicle)).items():
        assert controller_path(name[:-5]).read_text() == text, name


def test_paper_gains_as_printed_and_g_hat_from_the_model():
    v = load_vehicle("oid1")
    c = design(v)["msc"]
    # mu: the printed -0.025 commands only 3.9 deg for a 5 m error at the top speed, so the
    # procedure takes the mu that reaches the 15 deg limit there (issue 18)
    assert c.guidance.mu == guidance_gain(vehicle_facts(v)) < PAPER["mu"]
    assert (c.switching.u1, c.switching.u2) == (0.5, 0.8)
    assert (c.surge.ks, c.surge.k1, c.surge.k2) == (100, 7.0, 8.0)
    assert (c.heave.ks, c.heave.k1, c.heave.k2, c.heave.alpha) == (100, 0.5, 2.2, 0.8)
    # alpha6 = 5 limit-cycles the heading above 2.5 m/s: the procedure's is smaller (test_design_check)
    assert (c.yaw.ks, c.yaw.k1, c.yaw.k2) == (95, 3.0, 2.0) and 0.0 < c.yaw.alpha < 5
    # G_hat from the nominal model's static force: oid1's net buoyancy is the printed 31 %
    # of its two 25 kgf tunnel thrusters; yaw has no static moment (D8).
    assert c.heave.g_hat == pytest.approx(31.0, rel=1e-4) and c.yaw.g_hat == 0.0
    for dof in ("surge", "heave", "pitch", "yaw"):
        assert c.dof(dof).error_scale == 1.0 and (dof in ("surge", "yaw") or c.dof(dof).rate_scale == 1.0)


def test_the_laws_share_everything_but_the_modifications():
    cfg = design(load_vehicle("oid1"))
    m, s, p = cfg["msc"], cfg["splane"], cfg["pid"]
    assert m.surge.model_dump() == s.surge.model_dump()  # the accumulated surge law is both laws'
    for dof in ("heave", "pitch", "yaw"):
        a, b, c = m.dof(dof), s.dof(dof), p.dof(dof)
        assert (a.ks, a.k1, a.k2, a.force_scale) == (b.ks, b.k1, b.k2, b.force_scale)
        assert (c.kp, c.kd) == pytest.approx((b.ks * b.k1 / 2, b.ks * b.k2 / 2))  # linearised surface
        assert c.ki == pytest.approx(b.ks * b.offset_rate) and c.integral_band == b.offset_band
    assert s.yaw.offset_rate == 0.0 and s.heave.offset_rate > 0.0 and s.pitch.offset_rate > 0.0


def test_msc_without_its_modifications_is_the_splane():
    """alpha = 0 and G_hat = 0 in the MSC, no adaptive offset in the S-plane: same commands
    to 1e-12 over a 200 s run with depth and heading steps."""
    v = load_vehicle("oid1")
    maps = design_mappings(v)
    for dof in ("heave", "pitch", "yaw"):
        maps["msc"][dof].update(alpha=0.0, g_hat=0.0)
        maps["splane"][dof].update(offset_rate=0.0)
    msc = controller_from_mapping(maps["msc"])
    spl = controller_from_mapping(maps["splane"])
    refs = np.tile([2.0, 0.0, 0.0], (400, 1))
    refs[40:, 1], refs[60:, 2] = math.radians(30.0), 4.0
    a = run_closed_loop(v, msc, refs, 200.0, nu0=[1.5, 0, 0, 0, 0, 0])
    b = run_closed_loop(v, spl, refs, 200.0, nu0=[1.5, 0, 0, 0, 0, 0])
    for name in v.actuators:
        np.testing.assert_allclose(a[f"cmd_{name.name}"], b[f"cmd_{name.name}"], rtol=0, atol=1e-12)
    assert np.ptp(a["z"]) > 3.0 and np.ptp(a["psi"]) > 0.4  # the run did move


def test_a_vehicle_without_authority_in_a_dof_is_refused():
    v = load_vehicle("remus100")
    data = v.model_dump()
    data["actuators"] = [a for a in data["actuators"] if a["name"] != "rudder"]
    no_rudder = type(v).model_validate(data)
    with pytest.raises(ConfigError, match="no actuator has authority in yaw"):
        vehicle_facts(no_rudder)


def _settled_error(vehicle, cfg, speed, dof):
    if dof == "depth":
        log = run_closed_loop(vehicle, cfg, (speed, 0.0, 5.0), 400.0, nu0=[speed, 0, 0, 0, 0, 0])
        return np.abs(log["z"] - 5.0)[log.t >= 300.0].max()
    log = run_closed_loop(vehicle, cfg, (speed, math.radians(45.0), 0.0), 300.0, nu0=[speed, 0, 0, 0, 0, 0])
    return math.degrees(np.abs(log["psi"] - math.radians(45.0))[log.t >= 200.0].max())


@pytest.mark.parametrize("vehicle", ["remus100", "nps_auv2"])
@pytest.mark.parametrize("law", ["msc", "splane", "pid"])
def test_designed_controllers_hold_depth_and_heading_steps(vehicle, law):
    """Within 0.3 m of a 5 m depth step (from 300 s) and 3 deg of a 45 deg heading step (from
    200 s) at the design (cruise) speed, stack reset at t = 0."""
    v = load_vehicle(vehicle)
    cfg = design(v)[law]
    speed = vehicle_facts(v).design_speed
    assert _settled_error(v, cfg, speed, "depth") <= 0.3
    assert _settled_error(v, cfg, speed, "heading") <= 3.0


def test_ctrl_c_during_the_design_checks_says_the_controllers_are_written_but_not_checked(tmp_path, monkeypatch):
    """The controllers are written before the envelope checks; a Ctrl-C there said only
    "interrupted", leaving a folder of controllers that look designed and checked."""
    from click.testing import CliRunner

    import hybridauv.studies.design_check as design_check
    from hybridauv.cli.main import main
    from hybridauv.core.errors import ExitCode

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(design_check, "check_design", interrupted)
    out = tmp_path / "ctl"
    res = CliRunner().invoke(main, ["design", "oid1", "--out", str(out)])
    assert res.exit_code == ExitCode.INTERRUPTED, res.output
    assert res.output.strip().splitlines()[-1] == (f"error: interrupted during the envelope checks; the controllers in "
                                                   f"{out} are written but not checked (no design_report.md)")
    assert sorted(p.name for p in out.iterdir()) == ["msc_oid1.toml", "pid_oid1.toml", "splane_oid1.toml"]


def test_cli_design_writes_files_that_run_accepts(tmp_path):
    from click.testing import CliRunner

    from hybridauv.cli.main import main

    res = CliRunner().invoke(main, ["design", "oid1", "--out", str(tmp_path / "ctl"), "--accept-failures"])
    assert res.exit_code == 0, res.output
    names = sorted(p.name for p in (tmp_path / "ctl").iterdir())
    assert names == ["design_report.md", "design_steps.png", "msc_oid1.toml", "pid_oid1.toml", "splane_oid1.toml"]
    res = CliRunner().invoke(main, ["run", "fig7_depth_sine", "--controller", str(tmp_path / "ctl" / "pid_oid1.toml"),
                                    "--duration", "10", "--out", str(tmp_path / "run"), "--formats", "png"])
    assert res.exit_code == 0, res.output
    bad = tmp_path / "no_rudder.toml"
    text = controller_path("msc_oid1").parent.parent.parent.joinpath("vehicle", "data", "remus100.toml").read_text()
    start = text.index('[[actuators]]\nname = "rudder"')
    end = text.index("[[actuators]]", start + 10)
    bad.write_text(text[:start] + text[end:])
    res = CliRunner().invoke(main, ["design", str(bad), "--out", str(tmp_path / "bad")])
    assert res.exit_code == 2 and "yaw" in res.output and "Traceback" not in res.output
