"""Bad input -> one line naming the cause, exit 2, nothing computed (issue 9, items 1, 4, 6, 7).

Each case is one a new user tried; the message must name the option or key at fault.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from hybridauv.cli.main import main
from hybridauv.core.errors import ExitCode

DATA = Path(__file__).resolve().parents[1] / "hybridauv"


def invoke(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def error_line(result) -> str:
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert lines, result.output
    return lines[-1]


def assert_bad_input(result, *words):
    assert result.exit_code == ExitCode.BAD_INPUT, result.output
    assert "Traceback" not in result.output
    line = error_line(result)
    for w in words:
        assert w in line, line


@pytest.mark.parametrize("value", ["nan", "inf", "-10", "0"])
def test_run_duration_not_finite_or_not_positive(tmp_path, value):
    r = invoke(["run", "fig7_depth_sine", "--duration", value, "--out", tmp_path / "o"])
    assert_bad_input(r, "--duration")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("value", ["nan", "inf", "-1"])
def test_maneuver_duration_not_finite_or_not_positive(value):
    assert_bad_input(invoke(["maneuver", "oid1", "--duration", value]), "--duration")


def test_run_duration_not_whole_control_periods_is_not_rounded(tmp_path):
    r = invoke(["run", "fig7_depth_sine", "--duration", "0.3", "--out", tmp_path / "o"])
    assert_bad_input(r, "duration = 0.3 s", "0.5 s", "control_period")


def test_run_duration_below_one_period_names_the_period_not_zero(tmp_path):
    r = invoke(["run", "fig7_depth_sine", "--duration", "0.02", "--out", tmp_path / "o"])
    assert_bad_input(r, "0.02 s", "shorter than one 0.5 s step")
    assert "(0.0)" not in error_line(r)


@pytest.mark.parametrize("args", [["run", "fig7_depth_sine", "--duration", "1e9"],
                                  ["maneuver", "oid1", "--duration", "1e12"]])
def test_a_run_too_long_for_memory_is_refused_with_the_memory_it_needs(tmp_path, args):
    r = invoke(args + ["--out", tmp_path / ("o" if args[0] == "run" else "o.csv")])
    assert_bad_input(r, "GiB", "limit")


def test_unwritable_out_is_refused_before_computing(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = invoke(["run", "fig7_depth_sine", "--duration", "10", "--out", blocker / "sub"])
    assert_bad_input(r, "--out")


def test_unknown_figure_format_is_refused_before_computing(tmp_path):
    r = invoke(["run", "fig7_depth_sine", "--duration", "10", "--out", tmp_path / "o", "--formats", "png,bogus"])
    assert_bad_input(r, "--formats", "bogus")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("setting, words", [
    ("rudder=90deg", ["rudder", "-30..30 deg"]),
    ("propeller_rpm=1e9", ["propeller_rpm", "rpm"]),
    ("rudder=nan", ["finite"]),
])
def test_maneuver_settings_outside_limits_are_refused_not_clamped(setting, words):
    r = invoke(["maneuver", "oid1", "--duration", "5", "--set", setting])
    assert r.exit_code == ExitCode.BAD_INPUT and "Traceback" not in r.output
    for w in words:
        assert w in r.output


def test_maneuver_setting_given_twice_is_refused():
    r = invoke(["maneuver", "oid1", "--duration", "5", "--set", "rudder=15deg", "--set", "rudder=-15deg"])
    assert r.exit_code == ExitCode.BAD_INPUT and "more than once" in r.output


@pytest.mark.parametrize("extra, word", [(["--rudder", "20deg", "--switch", "0deg"], "--switch"),
                                         (["--rudder", "20deg", "--switch", "nan"], "--switch"),
                                         (["--rudder", "0"], "--rudder")])
def test_zigzag_needs_a_rudder_and_a_switch_angle(extra, word):
    r = invoke(["maneuver", "oid1", "--kind", "zigzag", "--duration", "5", *extra])
    assert r.exit_code == ExitCode.BAD_INPUT and word in r.output and "Traceback" not in r.output


@pytest.mark.parametrize("kind", ["turning-circle", "zigzag"])
def test_manoeuvre_too_short_for_its_figures_is_an_error(kind):
    r = invoke(["maneuver", "oid1", "--kind", kind, "--rudder", "20deg", "--speed", "2", "--duration", "5"])
    assert_bad_input(r, "--duration 5 s")


def test_compare_refuses_a_repeated_controller(tmp_path):
    r = invoke(["compare", "fig7_depth_sine", "--controllers", "msc,msc", "--duration", "10", "--out", tmp_path])
    assert_bad_input(r, "--controllers", "msc")


def test_tune_refuses_a_nan_effort_weight(tmp_path):
    r = invoke(["tune", "fig7_depth_sine", "--controller", "msc", "--effort-weight", "nan", "--budget", "2",
                "--out", tmp_path])
    assert_bad_input(r, "--effort-weight")


@pytest.mark.parametrize("command", [["run"], ["maneuver"], ["montecarlo", "fig7_depth_sine", "--vary"]])
def test_binary_file_as_data_file_names_the_file(tmp_path, command):
    binary = tmp_path / "junk.toml"
    binary.write_bytes(bytes(range(256)) * 4)
    r = invoke(command + [binary])
    assert_bad_input(r, str(binary), "not a text")


def _edited(src: Path, dst: Path, old: str, new: str) -> Path:
    """``src`` with the first line matching the regular expression ``old`` (whole line) replaced."""
    text = src.read_text()
    edited, n = re.subn(rf"^{old}$", new, text, count=1, flags=re.MULTILINE)
    assert n == 1, old
    dst.write_text(edited)
    return dst


def test_infinite_rho_is_blamed_on_the_vehicle_key(tmp_path):
    veh = _edited(DATA / "vehicle/data/oid1.toml", tmp_path / "v.toml", r"rho = 1025\.0.*", "rho = inf")
    sc = _edited(DATA / "scenarios/data/fig7_depth_sine.toml", tmp_path / "s.toml", 'vehicle = "oid1"',
                 f'vehicle = "{veh}"')
    r = invoke(["run", sc, "--controller", "msc", "--duration", "10", "--out", tmp_path / "o"])
    assert_bad_input(r, str(veh), "rho = inf", "finite")


def test_infinite_force_scale_is_blamed_on_its_key(tmp_path):
    ctrl = _edited(DATA / "control/data/msc_oid1.toml", tmp_path / "c.toml", r"force_scale = .*",
                   "force_scale = inf")
    r = invoke(["run", "fig7_depth_sine", "--controller", ctrl, "--duration", "10", "--out", tmp_path / "o"])
    assert_bad_input(r, "surge.force_scale = inf")
    assert "cannot act" not in r.output


def test_huge_control_period_names_the_control_period(tmp_path):
    ctrl = _edited(DATA / "control/data/msc_oid1.toml", tmp_path / "c.toml", r"control_period = 0\.5.*",
                   "control_period = 1e9")
    r = invoke(["run", "fig7_depth_sine", "--controller", ctrl, "--duration", "10", "--out", tmp_path / "o"])
    assert_bad_input(r, "control_period", "1e+09 s")


def test_msc_speed_gain_overflow_is_refused_at_alpha(tmp_path):
    # the printed alpha6 = 5 of the controllers before issue 18 (tests/data/before_issue18), made absurd
    ctrl = _edited(Path(__file__).parent / "data/before_issue18/msc_oid1.toml", tmp_path / "c.toml",
                   r"alpha = 5\.0.*", "alpha = 1e6")
    r = invoke(["run", "fig7_depth_sine", "--controller", ctrl, "--duration", "10", "--out", tmp_path / "o"])
    assert_bad_input(r, ".alpha = 1e+06", "overflows")


def test_depth_reference_above_the_surface_is_refused(tmp_path):
    sc = _edited(DATA / "scenarios/data/fig7_depth_sine.toml", tmp_path / "s.toml", r"minimum = 5\.0",
                 "minimum = -5.0")
    assert_bad_input(invoke(["run", sc, "--out", tmp_path / "o"]), "references.depth", "above the surface")


def test_metrics_start_after_the_end_is_refused(tmp_path):
    sc = _edited(DATA / "scenarios/data/fig7_depth_sine.toml", tmp_path / "s.toml", "seed = 7",
                 "seed = 7\nmetrics_start = 700.0")
    assert_bad_input(invoke(["run", sc, "--out", tmp_path / "o"]), "metrics_start", "700")


def test_a_quick_look_shorter_than_metrics_start_says_so(tmp_path):
    r = invoke(["run", "fig6_speed_sine_depth", "--controller", "msc", "--duration", "10", "--out", tmp_path / "o",
                "--formats", "png"])
    assert r.exit_code == 0, r.output
    assert "metrics cover the whole run" in r.stderr
