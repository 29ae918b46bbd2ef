"""The paper's claims as encoded in the scenario files: coverage, meaning, evaluation."""

from __future__ import annotations

import numpy as np
import pytest

from hybridauv.analysis.report import MetricRow, dof_metrics, evaluate_claims
from hybridauv.core.errors import ConfigError
from hybridauv.scenarios.runner import dof_actuators, run_scenario, variant_controller
from hybridauv.scenarios.schema import builtin_scenarios, load_scenario, scenario_path

PAPER_PANELS = {"1", "2", "4(a)", "4(b)", "5(a)", "5(b)", "6(a)", "6(b)", "7(a)", "7(b)"}


def _paper_claims():
    return [(name, c) for name in builtin_scenarios() if name.startswith("fig")
            for c in load_scenario(name).claims]


def test_every_remark_on_figs_2_and_4_to_7_is_a_claim():
    claims = _paper_claims()
    assert len(claims) >= 24
    assert PAPER_PANELS <= {c.panel for _, c in claims}
    for name, c in claims:
        assert c.panel, f"{name}: claim without the paper's panel: {c.text}"
        if c.panel[0].isdigit() and "(" in c.panel:
            assert c.text.startswith(f"Fig. {c.panel}"), c.text


def test_panels_are_encoded_on_their_own_dof():
    claims = [c for name, c in _paper_claims() if name in ("fig6_speed_sine_depth", "fig7_depth_sine")]
    by_panel = {}
    for c in claims:
        by_panel.setdefault(c.panel, set()).add(c.dof)
    assert by_panel["6(a)"] == {"speed"}  # Fig. 6(a) is the velocity panel
    assert by_panel["6(b)"] == {"depth"}
    assert by_panel["7(a)"] == {"depth"} and by_panel["7(b)"] == {"speed"}


def test_oscillation_claims_measure_size_not_power_share():
    for name, c in _paper_claims():
        assert c.metric != "oscillation_fraction", f"{name}: {c.text}"
        if "oscillat" in c.text.lower():
            assert c.metric in ("oscillation_rms", "command_reversals", "command_variation"), c.text


def test_claims_where_the_msc_could_lose_are_kept():
    speed = [c for _, c in _paper_claims() if c.dof == "speed" and c.variant == "msc" and c.other == "splane"]
    assert {c.panel for c in speed} >= {"4(a)", "5(b)", "6(a)", "7(b)"}
    energy = [c for _, c in _paper_claims() if c.dof == "all"]
    assert energy and all(c.metric == "actuator_energy" for c in energy)


def test_claim_against_another_metric_of_the_same_run():
    sc = load_scenario("fig4_speed_sine_heading")
    rows = [MetricRow(sc.name, v, v, "speed", m, x, "m/s") for v, m, x in
            (("msc", "rms_error_falling", 0.3), ("msc", "rms_error_rising", 0.1),
             ("splane", "rms_error_falling", 0.1), ("splane", "rms_error_rising", 0.2))]
    out = {c.claim.variant: c for c in evaluate_claims(sc, rows) if c.claim.other_metric}
    assert out["msc"].verdict == "confirmed" and "rms_error_rising 0.1" in out["msc"].evidence
    assert out["splane"].verdict == "contradicted"


@pytest.mark.parametrize("claim,needle", [
    ('dof = "depth"\nmetric = "actuator_energy"', "belong to dof 'all'"),
    ('dof = "all"\nmetric = "rms_error"', "belong to dof 'all'"),
    ('dof = "depth"\nmetric = "rms_error"\nother_metric = "iae"\nvalue = 1.0', "give 'other' too"),
])
def test_bad_claims_are_refused(tmp_path, claim, needle):
    text = scenario_path("fig7_depth_sine").read_text()
    text += f'\n[[claims]]\ntext = "x"\n{claim}\nvariant = "msc"\nrelation = "less"\n'
    if "value" not in claim and "other_metric" not in claim:
        text += 'other = "splane"\n'
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=needle):
        load_scenario(f)


def test_switching_speed_needs_a_hard_switch(tmp_path):
    text = scenario_path("fig1_switching_energy").read_text().replace(
        'switching_mode = "hard"\nswitching_speed = 100.0', "switching_speed = 100.0", 1)
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match="switching_speed applies to a hard switch"):
        load_scenario(f)


def test_thrusters_only_variant_never_switches():
    sc = load_scenario("fig1_switching_energy")
    from hybridauv.vehicle.forms import load_vehicle

    variant = next(v for v in sc.variants if v.label == "msc_thrusters")
    cfg = variant_controller(sc, variant, load_vehicle("oid1"))
    assert cfg.switching.mode == "hard" and cfg.switching.switch_speed == 100.0
    switched, thrusters = run_scenario(sc, duration=30.0, labels=["msc_switched", "msc_thrusters"])
    assert np.all(thrusters.log["eps"] == 0.0) and np.all(switched.log["eps"] == 1.0)
    # At 2 m/s the thrusters-only vehicle works its tunnel thrusters; the switched one does not.
    assert np.max(np.abs(thrusters.log["bow_thruster"])) > 10.0
    assert np.max(np.abs(switched.log["bow_thruster"])) < 1e-6


def test_heading_counts_exclude_the_propellers():
    sc = load_scenario("fig6_speed_sine_depth")
    run = run_scenario(sc, duration=200.0, labels=["msc"])[0]
    groups = dof_actuators(run.config)
    assert "propeller_port" in groups["speed"] and "propeller_port" not in groups["heading"]
    assert groups["heading"] == ("rudder",)
    speed, heading = dof_metrics(sc, run, "speed"), dof_metrics(sc, run, "heading")
    # Constant heading while the speed varies: the propellers' work is not the heading's.
    assert speed["command_variation"] > 0.5 and heading["command_variation"] < 0.01 * speed["command_variation"]


def test_a_difference_within_the_tolerance_confirms_nothing():
    from hybridauv.analysis.report import COMPARISON_TOLERANCE

    sc = load_scenario("fig7_depth_sine")
    claim = next(c for c in sc.claims if c.dof == "depth" and c.metric == "rms_error")
    sc = sc.model_copy(update={"claims": (claim,)})
    close = 0.3 * (1 - 0.5 * COMPARISON_TOLERANCE)
    rows = [MetricRow(sc.name, "msc", "msc", "depth", "rms_error", close, "m"),
            MetricRow(sc.name, "splane", "splane", "depth", "rms_error", 0.3, "m")]
    (out,) = evaluate_claims(sc, rows)
    assert out.verdict == "indistinguishable" and "≈" in out.evidence
    # Below the absolute floor (1 cm of depth) a 40 % difference is no evidence either.
    rows = [MetricRow(sc.name, "msc", "msc", "depth", "rms_error", 0.003, "m"),
            MetricRow(sc.name, "splane", "splane", "depth", "rms_error", 0.005, "m")]
    (out,) = evaluate_claims(sc, rows)
    assert out.verdict == "indistinguishable"
    rows = [MetricRow(sc.name, "msc", "msc", "depth", "rms_error", 0.5, "m"),
            MetricRow(sc.name, "splane", "splane", "depth", "rms_error", 0.3, "m")]
    (out,) = evaluate_claims(sc, rows)
    assert out.verdict == "contradicted"
    rows[0] = MetricRow(sc.name, "msc", "msc", "depth", "rms_error", 0.2, "m")
    (out,) = evaluate_claims(sc, rows)
    assert out.verdict == "confirmed"


def test_report_shows_the_reset_start_reading_beside_the_trim_start(tmp_path):
    from hybridauv.analysis.outputs import Timings, write_experiment
    from hybridauv.studies.readings import Reading, reading_judges

    sc = load_scenario("fig7_depth_sine").with_duration(320.0)
    assert sc.initial.start == "trim"
    judges = reading_judges([Reading("start", "start", "reset")])
    results = run_scenario(sc)
    out = write_experiment(sc, results, tmp_path / "fig7", Timings(), formats=("png",), readings=judges)
    ((name, axis, theirs),) = out.readings
    assert name == "start: reset" and axis == "start" and len(theirs) == len(out.claims)
    assert (tmp_path / "fig7" / "metrics_start__reset.csv").exists()
    assert (tmp_path / "fig7" / "claims_start__reset.csv").exists()
    report = (tmp_path / "fig7" / "report.md").read_text()
    assert "| start: reset |" in report
    for first, second, label in zip(out.claims, theirs, out.labels):
        assert first.claim == second.claim
        cell = "same" if first.verdict == second.verdict else f"**{second.verdict}**: {second.evidence}"
        assert cell in report
        assert ("depends on start" in label) == ((first.verdict == "confirmed") != (second.verdict == "confirmed"))
    # A reset start starts the memories from zero: the two readings are different runs.
    assert any(a.evidence != b.evidence for a, b in zip(out.claims, theirs))


def test_no_start_reading_where_a_variant_sets_its_start():
    from hybridauv.studies.readings import APPLY

    sc = load_scenario("fig7_depth_sine")
    assert APPLY["start"](sc, "reset", {}) is not None
    variants = tuple(v.model_copy(update={"start": "reset"}) if v.label == "msc" else v for v in sc.variants)
    assert APPLY["start"](sc.model_copy(update={"variants": variants}), "reset", {}) is None
