"""Readings of the paper as declared axes (hybridauv.studies.readings)."""

from __future__ import annotations

import math

import pytest

from hybridauv.analysis.report import run_metrics
from hybridauv.core.errors import ConfigError
from hybridauv.scenarios.runner import run_scenario, variant_controller
from hybridauv.scenarios.schema import load_scenario
from hybridauv.studies.design_check import loop_gains
from hybridauv.studies.readings import (APPLY, READINGS_FILE, Reading, judge_reading, matched_splane, reading_axes,
                                        readings_of, scenario_speed)
from hybridauv.vehicle.forms import load_vehicle


def test_every_declared_axis_is_implemented_and_says_what_it_reads():
    axes = reading_axes()
    assert {a.name for a in axes} >= {"start", "splane_gain"}
    for a in axes:
        assert a.nominal in a.values and len(a.paper) > 80 and a.name in APPLY
    names = [r.name for r in readings_of(axes)]
    assert "start: reset" in names and "S-plane gain: equal small-signal gain" in names
    assert len(names) == sum(len(a.values) - 1 for a in axes)  # one axis at a time, nominal excluded


@pytest.mark.parametrize("edit,needle", [
    (lambda t: t.replace('nominal = "trim"', 'nominal = "cold"'), "including the nominal"),
    (lambda t: t.replace('title = "start"', 'title = "start"\ncolour = "red"'), "colour"),
    (lambda t: t.replace('name = "start"', 'name = "tides"'), "no implementation"),
])
def test_a_bad_readings_file_is_refused(tmp_path, edit, needle):
    f = tmp_path / "readings.toml"
    f.write_text(edit(READINGS_FILE.read_text()))
    with pytest.raises(ConfigError, match=needle) as info:
        reading_axes(f)
    assert str(f) in str(info.value)


def test_the_matched_splane_has_the_msc_small_signal_gain_at_the_test_speed():
    sc = load_scenario("fig5_heading_sine")
    vehicle = load_vehicle(sc.scenario.vehicle)
    cfg = {v.label: variant_controller(sc, v, vehicle) for v in sc.variants}
    speed = scenario_speed(sc)
    assert speed == pytest.approx(sc.initial.nu[0], rel=1e-3)  # a constant-speed test
    matched = matched_splane(cfg["splane"], cfg["msc"], speed)
    for dof in ("heave", "pitch", "yaw"):
        msc = loop_gains(cfg["msc"], dof, speed, 1000.0)
        ours = loop_gains(matched, dof, speed, 1000.0)
        before = loop_gains(cfg["splane"], dof, speed, 1000.0)
        assert ours[0] == pytest.approx(msc[0]) and ours[1] == pytest.approx(msc[1])
        assert ours[2] == pytest.approx(before[2])  # the offset's integral gain kept
        if cfg["msc"].dof(dof).alpha > 0:
            assert ours[0] > before[0]
    assert matched.surge == cfg["splane"].surge


def test_a_reading_runs_again_only_what_it_changes():
    sc = load_scenario("fig5_heading_sine").with_duration(60.0)
    results = run_scenario(sc)
    rows = run_metrics(sc, results)
    reading = Reading("splane_gain", "S-plane gain", "equal small-signal gain")
    new_rows, claims = judge_reading(sc, reading, results, rows)
    assert len(claims) == len(sc.claims)
    key = lambda r: (r.variant, r.dof, r.metric)  # noqa: E731
    before, after = {key(r): r.value for r in rows}, {key(r): r.value for r in new_rows}
    assert before.keys() == after.keys()
    for k, v in before.items():
        same = v == after[k] or (math.isnan(v) and math.isnan(after[k]))
        if k[0] != "splane":
            assert same, k  # the MSC and the PID were not run again
    assert any(before[k] != after[k] for k in before if k[0] == "splane" and k[1] == "heading")
    # Not applicable: no S-plane with an MSC partner, no start where variants set their own.
    assert APPLY["splane_gain"](sc, "equal small-signal gain", {r.label: r.config for r in results
                                                               if r.controller != "msc"}) is None
