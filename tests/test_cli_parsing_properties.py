"""Property tests of the CLI's argument parsing (issue 9): any text for a number, a
duration, a setting or a format gives a value or a one-line bad-input error (exit 2),
never an internal error or a traceback."""

from __future__ import annotations

import math

import click
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hybridauv.cli.main import main, parse_settings, parse_value
from hybridauv.core.checks import check_formats, whole_steps
from hybridauv.core.errors import ConfigError, ExitCode
from hybridauv.vehicle.forms import load_vehicle

NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(min_value=-1e6, max_value=1e6).map(lambda x: f"{x}deg"),
    st.text(alphabet="0123456789.-+eEnaifdg ", max_size=12),
    st.text(max_size=8),
)


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_parse_value_reads_back_every_finite_float(x):
    assert parse_value(repr(x), "v") == x


@given(st.floats(min_value=-1e6, max_value=1e6))
def test_parse_value_reads_degrees(x):
    assert parse_value(f"{x}deg", "v") == pytest.approx(math.radians(x), rel=1e-12, abs=1e-300)


@given(NUMBER_TEXT)
def test_parse_value_gives_a_finite_number_or_a_bad_parameter(text):
    try:
        value = parse_value(text, "v")
    except click.BadParameter as err:
        assert "v:" in str(err)
    else:
        assert math.isfinite(value)


@given(st.floats(min_value=1e-3, max_value=10.0), st.integers(min_value=1, max_value=10**6))
def test_whole_steps_counts_whole_durations(step, n):
    assert whole_steps(n * step, step, "d", "step") == n


@given(st.floats(min_value=1e-3, max_value=10.0), st.integers(min_value=0, max_value=10**5),
       st.floats(min_value=0.01, max_value=0.99))
def test_whole_steps_refuses_a_fraction_of_a_step(step, n, frac):
    with pytest.raises(ConfigError, match="^d = "):
        whole_steps((n + frac) * step, step, "d", "step")


@given(st.lists(st.sampled_from(["png", "svg", "pdf", "bogus", "", " png", "PNG", "jpg"]), max_size=4))
def test_formats_are_known_and_distinct_or_refused(items):
    text = ",".join(items)
    try:
        names = check_formats(text)
    except ConfigError as err:
        assert str(err).startswith("--formats")
    else:
        assert len(set(names)) == len(names) and set(names) <= {"png", "svg", "pdf"}


@pytest.fixture(scope="module")
def oid1():
    return load_vehicle("oid1")


SETTING = st.tuples(st.sampled_from(["rudder", "propeller_rpm", "propeller_port", "bow_plane", "wings", ""]),
                    NUMBER_TEXT).map(lambda p: f"{p[0]}={p[1]}")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.one_of(SETTING, st.text(max_size=10)), max_size=4))
def test_settings_are_inside_the_limits_or_refused(oid1, items):
    from hybridauv.actuators.models import command_limits

    limits = command_limits(oid1)
    try:
        commands = parse_settings(oid1, tuple(items))
    except click.BadParameter as err:
        assert str(err).startswith("--set")
    else:
        for name, value in commands.items():
            lo, hi = limits[name]
            assert lo <= value <= hi


@settings(max_examples=25, deadline=None)
@given(NUMBER_TEXT)
def test_run_duration_text_never_gives_an_internal_error(text):
    # --formats bogus: a valid duration gets as far as the format check, so nothing runs
    r = CliRunner().invoke(main, ["run", "fig7_depth_sine", "--duration", text, "--formats", "bogus",
                                  "--out", "/nonexistent-hybridauv-test"])
    assert r.exit_code == ExitCode.BAD_INPUT, r.output
    assert "Traceback" not in r.output and "internal error" not in r.output
    assert "--duration" in r.output or "--formats" in r.output or "duration" in r.output


@settings(max_examples=25, deadline=None)
@given(st.lists(SETTING, min_size=1, max_size=3))
def test_maneuver_settings_never_give_an_internal_error(items):
    # an out folder under a file: valid settings stop there, before anything runs
    args = ["maneuver", "oid1", "--duration", "1", "--out", "/dev/null/x.csv"]
    for item in items:
        args += ["--set", item]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == ExitCode.BAD_INPUT, r.output
    assert "Traceback" not in r.output and "internal error" not in r.output
