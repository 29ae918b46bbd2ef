"""``hybridauv sweep``: the speed sweep under one reading with constants changed (issue 19:
the printed alpha6 = 5 under force units, measured by a shipped command)."""

from __future__ import annotations

import csv

import pytest
from click.testing import CliRunner

from hybridauv.cli.main import main
from hybridauv.core.errors import ConfigError, ExitCode
from hybridauv.studies.sweep import controllers_with


def _overshoot(folder, law, dof, speed):
    with open(folder / "speed_sweep" / "sweep.csv") as fh:
        (row,) = [r for r in csv.DictReader(fh) if (r["controller"], r["dof"], r["metric"]) == (law, dof, "overshoot")
                  and float(r["speed"]) == speed]
    return float(row["value"])


def test_a_set_changes_that_constant_only():
    shipped = controllers_with()
    changed = controllers_with(["msc.yaw.alpha=5"])
    assert changed["msc"].dof("yaw").alpha == 5.0 != shipped["msc"].dof("yaw").alpha
    a, b = shipped["msc"].model_dump(), changed["msc"].model_dump()
    a["yaw"].pop("alpha"), b["yaw"].pop("alpha")
    assert a == b and changed["splane"].model_dump() == shipped["splane"].model_dump()
    assert "--set yaw.alpha = 5" in changed["msc"].source


@pytest.mark.parametrize("item, needle", [("msc.yaw.alfa=5", "msc has no key 'alfa' in [yaw]"),
                                          ("lqr.yaw.alpha=5", "no law 'lqr'"),
                                          ("msc.yaw.alpha", "give LAW.SECTION.KEY=VALUE"),
                                          ("msc.yaw.alpha=-1", "alpha")])
def test_a_bad_set_is_a_one_line_error(item, needle):
    with pytest.raises(ConfigError, match=needle.replace("[", r"\[").replace("]", r"\]")) as err:
        controllers_with([item])
    assert "\n" not in str(err.value)


def test_bad_input_exits_before_any_run(tmp_path):
    out = tmp_path / "never"
    for args, needle in ((["--reading", "units: newtons"], "not a reading of readings.toml"),
                         (["--speeds", "2,-1"], "--speeds 2,-1"),
                         (["--set", "msc.yaw.alfa=5"], "no key 'alfa'")):
        res = CliRunner().invoke(main, ["sweep", "--out", str(out)] + args)
        assert res.exit_code == ExitCode.BAD_INPUT and needle in res.output, res.output
        assert len(res.output.strip().splitlines()) == 1 and not out.exists()


def test_the_printed_alpha6_under_force_units_through_the_command(tmp_path):
    """The measurement the issue's "overshoot <= 13 % at every speed" was refuted with: with
    alpha6 = 5 the MSC's heading overshoot grows with speed above the design speed, and
    more than with the shipped alpha6, in the same units."""
    runs, printed_out = {}, {}
    for name, extra in (("printed", ["--set", "msc.yaw.alpha=5"]), ("shipped", [])):
        runs[name] = tmp_path / name
        res = CliRunner().invoke(main, ["sweep", "--reading", "feedback units: force", "--speeds", "2,3",
                                        "--formats", "png", "--out", str(runs[name])] + extra)
        assert res.exit_code == 0, res.output
        assert 'under "feedback units: force"' in res.output and "heading overshoot [%] at 2, 3 m/s:" in res.output
        assert (runs[name] / "speed_sweep" / "sweep.md").is_file()
        printed_out[name] = res.output
    printed = [_overshoot(runs["printed"], "msc", "heading", v) for v in (2.0, 3.0)]
    shipped = [_overshoot(runs["shipped"], "msc", "heading", v) for v in (2.0, 3.0)]
    assert printed[1] > printed[0] + 0.05  # degrades with speed by more than 5 points
    assert printed[1] > shipped[1] + 0.05  # the printed alpha6 is what makes it so
    # the table printed is the CSV's numbers (in %)
    lines = printed_out["printed"].splitlines()
    block = lines[lines.index("heading overshoot [%] at 2, 3 m/s:") + 1:]
    line = next(ln for ln in block if ln.startswith("  msc: "))
    assert line == f"  msc: {100 * printed[0]:.3g} / {100 * printed[1]:.3g}"
