"""The feedback-units reading (D19, eq. 4): feedback in % of the authority at the current
speed (ours) or in fixed force units (the authority at force_units_speed); the stack's one
path, the gain procedure's force-units constants, the declared axis and its application."""

from __future__ import annotations

import numpy as np
import pytest

from hybridauv.control.laws import load_controller
from hybridauv.core.errors import ConfigError
from hybridauv.scenarios.runner import variant_controller
from hybridauv.scenarios.schema import load_scenario
from hybridauv.stack.stack import ControlStack, fixed_feedback_scale, force_units_speed
from hybridauv.studies.design import design
from hybridauv.studies.readings import APPLY, READINGS_FILE, force_units_controller, reading_axes, reading_judges
from hybridauv.vehicle.forms import load_vehicle

CONTROLLED = (2, 4, 5)  # heave, pitch, yaw: the DOFs with a feedback part a speed changes


def _in_force_units(cfg, speed=None):
    ctrl = cfg.controller.model_copy(update={"feedback_units": "force", "force_units_speed": speed})
    return cfg.model_copy(update={"controller": ctrl})


def _demand(stack, speed):
    meas = np.zeros(12)
    meas[2], meas[4], meas[6] = 5.0, 0.05, speed  # pitched: a pitch error where theta_d = 0 too
    _, _, info = stack.step(stack.reset(), 0.0, meas, (speed + 0.2, 0.4, 7.0))  # errors in every DOF
    return info["demand"], stack.authority(meas)


@pytest.mark.parametrize("law", ["splane", "msc"])
def test_force_units_equal_authority_units_at_the_force_speed_and_scale_by_the_authority_ratio(law):
    v = load_vehicle("oid1")
    cfg = load_controller(f"{law}_oid1", v)
    # the static part (% of force_scale, the same in both units): the MSC's G_hat; the
    # S-plane's offset is 0 from reset
    static = np.zeros(6)
    for i, dof in zip(CONTROLLED, ("heave", "pitch", "yaw")):
        static[i] = getattr(cfg.dof(dof), "g_hat", 0.0) / 100.0 * cfg.dof(dof).force_scale
    fixed = fixed_feedback_scale(v, cfg)
    assert force_units_speed(v, cfg) == v.vehicle.cruise_speed
    ours, forced = ControlStack(v, cfg), ControlStack(v, _in_force_units(cfg))
    u_f = force_units_speed(v, cfg)
    a, auth = _demand(ours, u_f)
    f, _ = _demand(forced, u_f)
    assert np.array_equal(a, f) and np.array_equal(auth, fixed)  # the same demands at u_f
    for speed in (0.3, 1.0, 2.0, 3.3):
        a, auth = _demand(ours, speed)
        f, _ = _demand(forced, speed)
        assert f[0] == a[0]  # surge's accumulated output is a static part: the same in both units
        for i in CONTROLLED:
            fa, ff = a[i] - static[i], f[i] - static[i]
            assert abs(fa) > 1.0
            assert ff / fa == pytest.approx(fixed[i] / auth[i], rel=1e-9), (speed, i)
        assert not np.allclose(f[list(CONTROLLED)], a[list(CONTROLLED)])


def test_force_units_speed_sets_the_fixed_scale():
    v = load_vehicle("oid1")
    cfg = load_controller("msc_oid1", v)
    stack = ControlStack(v, _in_force_units(cfg, 1.5))
    meas = np.zeros(12)
    meas[2], meas[6] = 5.0, 1.5
    assert np.array_equal(stack.feedback_scale(meas), stack.authority(meas))
    meas[6] = 3.0
    assert not np.allclose(stack.feedback_scale(meas)[list(CONTROLLED)], stack.authority(meas)[list(CONTROLLED)])
    assert np.array_equal(ControlStack(v, cfg).feedback_scale(meas), stack.authority(meas))


def test_the_force_units_design_sees_the_fixed_scale():
    """The gain procedure for force units: the rules at u* give the same surfaces; the
    controllers say their units; the checks across speed see the fixed scale (they re-fit
    the MSC's alpha6) and the integral's rule takes A(u*) (D19)."""
    v = load_vehicle("oid1")
    ours, theirs = design(v), design(v, feedback_units="force")
    for kind in ours:
        assert theirs[kind].controller.feedback_units == "force"
        assert theirs[kind].controller.force_units_speed == v.vehicle.cruise_speed
        assert ours[kind].controller.feedback_units == "authority"
        if kind in ("msc", "splane"):  # the printed surfaces
            assert theirs[kind].heave.k1 == ours[kind].heave.k1 and theirs[kind].yaw.k1 == ours[kind].yaw.k1
    assert theirs["msc"].yaw.alpha != ours["msc"].yaw.alpha
    assert theirs["splane"].heave.offset_rate > ours["splane"].heave.offset_rate  # A(u*) > the least authority


def test_the_force_reading_changes_the_units_only():
    v = load_vehicle("oid1")
    ours = load_controller("msc_oid1", v)
    forced = force_units_controller(ours)
    assert forced.controller.feedback_units == "force" and forced.controller.force_units_speed is None
    a, b = ours.model_dump(), forced.model_dump()
    a["controller"].pop("feedback_units"), b["controller"].pop("feedback_units")
    assert a == b
    assert force_units_controller(forced) is forced


def test_the_axis_is_declared_and_reruns_every_controlled_variant():
    axis = next(a for a in reading_axes() if a.name == "feedback_units")
    assert axis.nominal == "authority" and set(axis.values) == {"authority", "force"} and "Eq. 4" in axis.paper
    assert "feedback units: force" in [name for name, _, _ in reading_judges()]
    sc = load_scenario("fig5_heading_sine")
    vehicle = load_vehicle(sc.scenario.vehicle)
    cfgs = {v.label: variant_controller(sc, v, vehicle) for v in sc.variants}
    _, rerun = APPLY["feedback_units"](sc, "force", cfgs)
    assert set(rerun) == {k for k, c in cfgs.items() if c is not None}
    assert all(c.controller.feedback_units == "force" for c in rerun.values())
    assert APPLY["feedback_units"](sc, "authority", cfgs) is None


@pytest.mark.parametrize("edit,needle", [
    (lambda t: t.replace('values = ["authority", "force"]', 'values = ["authority", "kgf"]'),
     "axis.2.values = 'kgf': axis 'feedback_units' implements"),
    (lambda t: t.replace('nominal = "authority"', 'nominal = "kgf"'), "including the nominal 'kgf'"),
])
def test_a_bad_units_value_is_a_one_line_error(tmp_path, edit, needle):
    f = tmp_path / "readings.toml"
    f.write_text(edit(READINGS_FILE.read_text()))
    with pytest.raises(ConfigError) as info:
        reading_axes(f)
    msg = str(info.value)
    assert needle in msg and str(f) in msg and "\n" not in msg


def test_claims_are_judged_under_force_units_and_claims_csv_has_its_column(tmp_path):
    import csv

    from hybridauv.analysis.outputs import Timings, write_experiment, write_reproduction
    from hybridauv.analysis.verdicts import VERDICTS
    from hybridauv.scenarios.runner import run_scenario

    sc = load_scenario("fig5_heading_sine").with_duration(60.0)
    results = run_scenario(sc)
    judges = [j for j in reading_judges() if j[0] == "feedback units: force"]
    out = write_experiment(sc, results, tmp_path / sc.name, Timings(), (), None, judges)
    (name, axis, claims), = out.readings
    assert (name, axis) == ("feedback units: force", "feedback units") and len(claims) == len(sc.claims)
    # the reading ran every variant again: each variant's heading metrics differ from the nominal ones
    files = [p for p in (tmp_path / sc.name).iterdir() if p.name.startswith("metrics_feedback")]
    assert len(files) == 1
    nominal = {(r["variant"], r["dof"], r["metric"]): r["value"]
               for r in csv.DictReader((tmp_path / sc.name / "metrics.csv").open())}
    theirs = {(r["variant"], r["dof"], r["metric"]): r["value"] for r in csv.DictReader(files[0].open())}
    for label in {r.label for r in results}:
        assert any(theirs[k] != v for k, v in nominal.items() if k[0] == label and k[1] == "heading"), label
    write_reproduction([out], tmp_path, Timings(), "# test", formats=())
    rows = list(csv.DictReader((tmp_path / "claims.csv").open()))
    assert len(rows) == len(sc.claims)
    assert all(r["verdict: feedback units: force"] in VERDICTS for r in rows)
    assert [r["verdict: feedback units: force"] for r in rows] == [c.verdict for c in claims]


def test_the_sweep_is_judged_under_force_units(tmp_path):
    """write_sweep's ``forced`` records: the sweep's claims judged under the reading, their
    data written beside the nominal (records of a law better under force units flip a claim)."""
    from hybridauv.studies.sweep import FORCE_READING, SPEEDS, SweepRecord, write_sweep

    def records(msc, splane):
        return [SweepRecord(s, law, dof, m, 100.0 * float(vals[k]), "1")  # IAE clear of the floors
                for law, vals in (("msc", msc), ("splane", splane)) for k, s in enumerate(SPEEDS)
                for dof in ("depth", "heading") for m in ("iae", "overshoot", "iae_distance")]

    nominal = records([2.0] * 6, [1.0] * 6)
    forced = records([1.0] * 6, [2.0] * 6)
    out = write_sweep(tmp_path, nominal, formats=(), forced=forced)
    (name, axis, claims), = out.readings
    assert (name, axis) == FORCE_READING == ("feedback units: force", "feedback units")
    assert (tmp_path / "speed_sweep" / "sweep_force_units.csv").is_file()
    better = [i for i, c in enumerate(out.claims) if "is better" in c.claim.text and "(IAE)" in c.claim.text]
    assert better and [(out.claims[i].verdict, claims[i].verdict) for i in better] == [("contradicted", "confirmed")] * 2
