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
from hybridauv.studies.design import design_texts
from hybridauv.studies.readings import (APPLY, FORCE_UNITS_DIR, READINGS_FILE, force_units_controller,
                                        reading_axes, reading_judges)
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


def test_shipped_force_units_controllers_are_the_procedures_output():
    texts = design_texts(load_vehicle("oid1"), feedback_units="force")
    assert sorted(texts) == sorted(p.name for p in FORCE_UNITS_DIR.glob("*.toml"))
    for name, text in texts.items():
        assert (FORCE_UNITS_DIR / name).read_text() == text, name


def test_the_force_reading_takes_the_procedures_force_constants_unless_a_variant_sets_its_own():
    v = load_vehicle("oid1")
    ours = load_controller("msc_oid1", v)
    theirs = load_controller(FORCE_UNITS_DIR / "msc_oid1.toml", v)
    assert theirs.controller.feedback_units == "force"
    forced = force_units_controller(ours, "oid1")
    assert forced.model_dump() == theirs.model_dump()
    printed = ours.model_copy(update={"yaw": ours.yaw.model_copy(update={"alpha": 5.0})})
    forced = force_units_controller(printed, "oid1")
    assert forced.yaw.alpha == 5.0 and forced.controller.feedback_units == "force"
    assert forced.pitch == theirs.pitch  # the keys it did not set: the procedure's force-units values
    assert force_units_controller(forced, "oid1") is forced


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
