"""Verdicts (hybridauv.analysis.verdicts): three outcomes with floors, identical laws not
testable, thresholds on our tuning counted apart, claims that cannot fail flagged."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, strategies as st

from hybridauv.analysis.report import (MetricRow, evaluate_claims, headline_counts, judge_claim, claim_floor,
                                       verdict_cell)
from hybridauv.analysis.verdicts import (CONFIRMED, CONTRADICTED, INDISTINGUISHABLE, NOT_TESTABLE, UNIT_FLOORS,
                                         absolute_floor, combine, compare, compare_threshold, identical_law_reason,
                                         no_margin)
from hybridauv.scenarios.runner import variant_controller
from hybridauv.scenarios.schema import Claim, load_scenario
from hybridauv.vehicle.forms import load_vehicle

_MIRROR = {CONFIRMED: CONTRADICTED, CONTRADICTED: CONFIRMED, INDISTINGUISHABLE: INDISTINGUISHABLE}
finite = st.floats(-1e3, 1e3, allow_nan=False)


@given(finite, finite, st.floats(0.0, 10.0))
def test_a_claim_and_its_converse_get_mirrored_verdicts(a, b, floor):
    assert compare(a, b, "less", floor) == _MIRROR[compare(a, b, "greater", floor)]
    assert compare(a, b, "less", floor) == compare(b, a, "greater", floor)


@given(finite, finite, st.floats(0.0, 10.0))
def test_a_difference_inside_the_floor_decides_nothing(a, b, floor):
    verdict = compare(a, b, "less", floor)
    if abs(a - b) <= floor:
        assert verdict == INDISTINGUISHABLE
        assert compare(a, b, "at_most", floor) == CONFIRMED  # "holds": not measurably worse
    elif verdict != INDISTINGUISHABLE:
        assert (verdict == CONFIRMED) == (a < b)


def test_the_fig7b_speed_claim_is_not_decided_by_a_fraction_of_a_millimetre_per_second():
    """Issue 19: Fig. 7(b) was decided by 0.21 mm/s, under any speed sensor's resolution."""
    floor = absolute_floor("m/s", "m/s")
    assert floor == UNIT_FLOORS["m/s"] == 0.01
    assert compare(0.00124, 0.00145, "less", floor) == INDISTINGUISHABLE
    assert compare(0.012, 0.045, "less", floor) == CONFIRMED
    # An integral's floor is the base floor held over its window: IAE in m s over 100 s.
    assert absolute_floor("m s", "m", 100.0) == pytest.approx(1.0)
    assert absolute_floor("rad", "rad") == pytest.approx(math.radians(0.5))


def test_several_comparisons_one_counter_example_contradicts():
    assert combine([CONFIRMED, CONFIRMED]) == CONFIRMED
    assert combine([CONFIRMED, INDISTINGUISHABLE]) == INDISTINGUISHABLE
    assert combine([CONFIRMED, CONTRADICTED, INDISTINGUISHABLE]) == CONTRADICTED


def test_thresholds_are_their_own_tolerance_and_a_claim_that_cannot_fail_is_flagged():
    assert compare_threshold(0.0002, 0.01, "less") == CONFIRMED  # far below 1 cm/s, whatever the floor
    assert compare_threshold(0.0098, 0.01, "less") == INDISTINGUISHABLE  # within 5 % of the threshold
    assert compare_threshold(1.5, 2.0, "greater") == CONTRADICTED
    assert no_margin(0.0, 0.1, "less") and no_margin(0.0008, 0.01, "less")
    assert not no_margin(0.05, 0.1, "less") and not no_margin(2.5, 2.0, "greater")
    claim = Claim(text="holds within 0.1 m", dof="depth", metric="max_abs_error", variant="msc_thrusters",
                  relation="less", value=0.1)
    rows = [MetricRow("fig1b", claim.variant, "msc", "depth", "max_abs_error", 0.0, "m")]
    (out,) = [judge_claim("fig1b", claim, rows, 0.01)]
    assert out.verdict == CONFIRMED and out.flag.startswith("no margin to fail")
    assert "no margin to fail" in verdict_cell(out)


def _configs(sc):
    vehicle = load_vehicle(sc.scenario.vehicle)
    return {v.label: variant_controller(sc, v, vehicle) for v in sc.variants}


def test_claims_between_identical_surge_laws_are_not_testable():
    sc = load_scenario("fig4_speed_sine_heading")
    configs = _configs(sc)
    variants = {v.label: v for v in sc.variants}
    lag = next(c for c in sc.claims if c.metric == "lag" and c.other == "splane")
    reason = identical_law_reason(lag, variants, configs)
    assert reason and "surge" in reason
    # The heading laws differ: testable.
    rise = next(c for c in sc.claims if c.metric == "rise_time")
    assert identical_law_reason(rise, variants, configs) is None
    # Against the PID (another surge law) the speed claim tests something.
    pid = lag.model_copy(update={"other": "pid"})
    assert identical_law_reason(pid, variants, configs) is None
    rows = [MetricRow(sc.name, v, v, "speed", "lag", x, "s") for v, x in (("msc", 1.0), ("splane", 3.0))]
    out = {c.claim.text: c for c in evaluate_claims(sc, rows, configs=configs)}
    assert out[lag.text].verdict == NOT_TESTABLE and out[lag.text].reason == reason
    assert "msc 1 < splane 3" in out[lag.text].evidence  # the numbers are still shown


def test_the_same_law_with_another_switching_is_a_testable_comparison():
    sc = load_scenario("fig1b_switching_energy_hold")
    energy = next(c for c in sc.claims if c.dof == "all")
    assert identical_law_reason(energy, {v.label: v for v in sc.variants}, _configs(sc)) is None


def test_tuning_thresholds_and_untestable_claims_are_counted_apart():
    sc = load_scenario("fig4_speed_sine_heading")
    ours = [c for c in sc.claims if c.basis == "our tuning"]
    assert len(ours) == 4 and all(c.dof == "speed" and c.value is not None for c in ours)
    rows = [MetricRow(sc.name, v, v, "speed", m, x, "s") for v in ("msc", "splane")
            for m, x in (("lag", 1.0), ("response_min", 0.9))]
    out = evaluate_claims(sc.model_copy(update={"claims": tuple(ours)}), rows)
    assert {c.kind for c in out} == {"threshold on our tuning"}
    head = headline_counts(out)
    assert "Of the 0 that test the paper's laws, on the nominal reading" in head and "4 thresholds on our own tuning" in head
    assert "4 contradicted" in head


def test_a_tuning_threshold_needs_a_value():
    with pytest.raises(ValueError, match="our tuning"):
        Claim(text="x", dof="speed", metric="lag", variant="msc", relation="less", other="splane",
              basis="our tuning")


def test_iae_floor_follows_the_metrics_window():
    sc = load_scenario("fig2_switching")
    iae = next(c for c in sc.claims if c.metric == "iae")
    window = sc.scenario.duration - (sc.scenario.metrics_start or 0.0)
    assert claim_floor(iae, window) == pytest.approx(UNIT_FLOORS["m"] * window)


def test_the_label_names_the_axes_that_flip_a_claim():
    from hybridauv.analysis.verdicts import FAILS, HOLDS, robustness_label

    assert robustness_label(CONFIRMED, [("start", CONFIRMED), ("S-plane gain", CONFIRMED)]) == HOLDS
    assert robustness_label(CONTRADICTED, [("start", INDISTINGUISHABLE)]) == FAILS
    assert robustness_label(CONFIRMED, [("start", CONFIRMED), ("S-plane gain", INDISTINGUISHABLE)]) == \
        "depends on S-plane gain"
    assert robustness_label(INDISTINGUISHABLE, [("start", CONFIRMED), ("S-plane gain", CONFIRMED)]) == \
        "depends on S-plane gain, start"
    assert robustness_label(NOT_TESTABLE, [("start", CONFIRMED)]) == NOT_TESTABLE
    assert robustness_label(CONFIRMED, []) == HOLDS


def test_fig1b_equal_performance_is_judged_where_the_hold_moves():
    """Issue 19: from exact trim with no disturbance a depth hold does not move, so "holds
    within 0.1 m" could not fail. Through the vertical current both vehicles' depths move by
    more than the floor: the comparison is decided by the data."""
    from hybridauv.analysis.report import run_metrics
    from hybridauv.scenarios.runner import run_scenario

    sc = load_scenario("fig1b_switching_energy_hold")
    assert sc.current.table is not None and max(row[3] for row in sc.current.table) > 0.0
    results = run_scenario(sc, duration=320.0, labels=["msc_switched", "msc_thrusters"])
    rows = run_metrics(sc, results)
    err = {r.variant: r.value for r in rows if r.dof == "depth" and r.metric == "max_abs_error"}
    assert min(err.values()) > UNIT_FLOORS["m"]
    claim = next(c for c in sc.claims if c.variant == "msc_thrusters" and c.relation == "at_most")
    out = judge_claim(sc.name, claim, rows, UNIT_FLOORS["m"])
    assert out.verdict in (CONFIRMED, CONTRADICTED) and not out.flag


def test_claims_csv_has_the_label_and_a_column_per_reading(tmp_path):
    import csv

    from hybridauv.analysis.outputs import ExperimentOutput, Timings, write_reproduction
    from hybridauv.analysis.report import ClaimResult

    sc = load_scenario("fig7_depth_sine")
    a, b = sc.claims[:2]
    nominal = [ClaimResult(sc.name, a, CONFIRMED, "x"), ClaimResult(sc.name, b, CONTRADICTED, "y")]
    reset = [ClaimResult(sc.name, a, INDISTINGUISHABLE, "x'"), ClaimResult(sc.name, b, CONTRADICTED, "y'")]
    gain = [ClaimResult(sc.name, a, CONFIRMED, "x''"), ClaimResult(sc.name, b, CONTRADICTED, "y''")]
    out = ExperimentOutput(sc.name, [], nominal, [], "", [("start: reset", "start", reset),
                                                          ("S-plane gain: matched", "S-plane gain", gain)])
    assert out.labels == ["depends on start", "fails under every reading"]
    write_reproduction([out], tmp_path, Timings(), "# test", formats=("png",))
    rows = list(csv.DictReader((tmp_path / "claims.csv").open()))
    assert [r["label"] for r in rows] == out.labels
    assert [r["verdict: start: reset"] for r in rows] == [INDISTINGUISHABLE, CONTRADICTED]
    assert [r["verdict: S-plane gain: matched"] for r in rows] == [CONFIRMED, CONTRADICTED]
    report = (tmp_path / "report.md").read_text()
    assert "1 fails under every reading, 1 depends on start" in report
    assert (tmp_path / "robustness.png").is_file() and "![robustness](robustness.png)" in report


def test_the_report_table_says_where_a_reading_does_not_apply():
    """A reading that changes none of a claim's runs leaves no verdict: its cell says so
    instead of staying blank (a blank reads as a missing result)."""
    from hybridauv.analysis.report import ClaimResult, claims_table

    sc = load_scenario("fig7_depth_sine")
    a, b = sc.claims[:2]
    nominal = [ClaimResult(sc.name, a, CONFIRMED, "x"), ClaimResult(sc.name, b, CONTRADICTED, "y")]
    gain = {1: ClaimResult(sc.name, b, CONFIRMED, "y''")}  # the reading judges the second claim only
    rows = claims_table(nominal, [("S-plane gain: matched", "S-plane gain", gain)]).splitlines()[2:]
    assert rows[0].rstrip(" |").endswith("does not apply")
    assert rows[1].rstrip(" |").endswith("**confirmed**: y''")
    assert "depends on S-plane gain" in rows[1] and "holds under every reading" in rows[0]
