"""A run that fails says so (issue 18, item 5): health checks on real runs made to fail, and
on a healthy one, through the CLI (warnings, manifest, metrics.csv, report, --strict)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from hybridauv.analysis.health import LIMITS, HealthLimits, run_health
from hybridauv.cli.main import main
from hybridauv.core.errors import ExitCode

ROOT = Path(__file__).resolve().parents[1]
OID1 = ROOT / "hybridauv/vehicle/data/oid1.toml"
#: The controllers the issue's failing runs flew (main before issue 18's design checks): the
#: shipped ones, designed and checked across the speed envelope, no longer fail these runs.
BEFORE = ROOT / "tests/data/before_issue18"


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def step_scenario(tmp_path: Path, name: str, speed: float, dof: str, duration: float, vehicle="oid1") -> Path:
    """The speed sweep's step (depth 5 -> 7 m, or heading 0 -> 30 deg at t = 5 s) from trim at ``speed``."""
    heading = ('kind = "step"\ninitial_deg = 0.0\nfinal_deg = 30.0\ntime = 5.0' if dof == "heading"
               else 'kind = "constant"\nvalue = 0.0')
    depth = 'kind = "step"\ninitial = 5.0\nfinal = 7.0\ntime = 5.0' if dof == "depth" else 'kind = "constant"\nvalue = 5.0'
    path = tmp_path / f"{name}.toml"
    path.write_text(f"""[scenario]
name = "{name}"
vehicle = "{vehicle}"
duration = {duration}

[references.speed]
kind = "constant"
value = {speed}

[references.heading]
{heading}

[references.depth]
{depth}

[initial]
eta = [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]
nu = [{speed}, 0.0, 0.0, 0.0, 0.0, 0.0]
""")
    return path


def health_of(folder: Path, label: str) -> dict:
    return json.loads((folder / "manifest.json").read_text())["health"][label]


def failed(folder: Path, label: str) -> set[str]:
    return {f"{f['check']}({f['subject']})" for f in health_of(folder, label)["failures"]}


def test_oid1_shipped_msc_at_3ms_heading_step_is_a_limit_cycle_at_the_rudder_limit(tmp_path):
    sc = step_scenario(tmp_path, "oid1_heading_3ms", 3.0, "heading", 200.0)
    out = tmp_path / "out"
    r = run(["run", sc, "--controller", BEFORE / "msc_oid1.toml", "--out", out, "--formats", "png", "--strict"])
    assert r.exit_code == ExitCode.UNHEALTHY, r.output
    label = "msc_oid1"
    assert {"limit_cycle(heading)", "at_limit(rudder)"} <= failed(out, label)
    cycle = next(f for f in health_of(out, label)["failures"] if f["check"] == "limit_cycle")
    assert cycle["value"] > 10.0  # deg: the +-17 deg cycle of the issue, not a wobble
    rudder = next(f for f in health_of(out, label)["failures"] if f["subject"] == "rudder")
    assert rudder["value"] > 80.0  # % of the run at full deflection
    warnings = [line for line in r.stderr.splitlines() if line.startswith(f"warning: oid1_heading_3ms/{label}:")]
    assert len(warnings) == len(health_of(out, label)["failures"])  # one line per failed check
    assert any("sustained oscillation in heading" in w for w in warnings)
    assert r.stderr.strip().splitlines()[-1].startswith("error: 1 unhealthy run")
    metrics = pd.read_csv(out / "metrics.csv")
    assert set(metrics["health"]) == {";".join(f"{f['check']}({f['subject']})"
                                               for f in health_of(out, label)["failures"])}
    report = (out / "report.md").read_text()
    assert report.splitlines()[0].endswith("with 1 unhealthy run")
    assert f"**{label} unhealthy**: sustained oscillation in heading" in report


def test_oid1_designed_msc_at_3ms_heading_step_is_healthy(tmp_path):
    sc = step_scenario(tmp_path, "oid1_heading_3ms", 3.0, "heading", 200.0)
    out = tmp_path / "out"
    r = run(["run", sc, "--controller", "msc", "--out", out, "--formats", "png", "--strict"])
    assert r.exit_code == 0, r.output
    assert health_of(out, "msc")["healthy"]


def test_oid1_pid_on_fig6_flies_above_the_surface_and_says_so_without_strict_exit_0(tmp_path):
    out = tmp_path / "out"
    r = run(["run", "fig6_speed_sine_depth", "--controller", BEFORE / "pid_oid1.toml", "--duration", "100",
             "--out", out, "--formats", "png"])
    assert r.exit_code == 0, r.output
    assert {"above_surface(vehicle)", "at_limit(bow_plane)"} <= failed(out, "pid_oid1")
    above = next(f for f in health_of(out, "pid_oid1")["failures"] if f["check"] == "above_surface")
    assert above["value"] > 0.5  # m above the surface
    assert "warning: fig6_speed_sine_depth/pid_oid1: above the surface" in r.stderr
    assert "with 1 unhealthy run" in (out / "report.md").read_text().splitlines()[0]


def test_remus100_shipped_msc_on_fig7_bangs_its_rudder(tmp_path):
    out = tmp_path / "out"
    r = run(["run", "fig7_depth_sine", "--vehicle", "remus100", "--controller", BEFORE / "msc_remus100.toml",
             "--duration", "120", "--out", out, "--formats", "png", "--strict"])
    assert r.exit_code == ExitCode.UNHEALTHY, r.output
    assert {"reversals(rudder)", "at_limit(rudder)"} <= failed(out, "msc_remus100")
    reversals = next(f for f in health_of(out, "msc_remus100")["failures"] if f["check"] == "reversals"
                     and f["subject"] == "rudder")
    assert reversals["value"] > 60.0  # per minute: the rudder reverses every control period or so


def test_oid1_splane_depth_step_at_1ms_has_not_settled_and_keeps_a_bias(tmp_path):
    sc = step_scenario(tmp_path, "oid1_depth_1ms", 1.0, "depth", 200.0)
    out = tmp_path / "out"
    r = run(["run", sc, "--controller", BEFORE / "splane_oid1.toml", "--out", out, "--formats", "png"])
    assert r.exit_code == 0, r.output
    assert {"not_settled(depth)", "steady_bias(depth)"} <= failed(out, "splane_oid1")
    bias = next(f for f in health_of(out, "splane_oid1")["failures"] if f["check"] == "steady_bias")
    assert abs(bias["value"]) > 2 * LIMITS.depth_band


def test_a_run_into_the_last_tenth_of_the_depth_rating_is_below_the_depth_limit(tmp_path):
    shallow = tmp_path / "oid1_shallow.toml"
    shallow.write_text(OID1.read_text().replace("max_depth = 300.0", "max_depth = 7.5"))
    sc = step_scenario(tmp_path, "oid1_depth_2ms", 2.0, "depth", 150.0, vehicle="oid1_shallow.toml")
    out = tmp_path / "out"
    r = run(["run", sc, "--controller", "msc", "--out", out, "--formats", "png", "--strict"])
    assert r.exit_code == ExitCode.UNHEALTHY, r.output
    assert failed(out, "msc") == {"below_depth_limit(vehicle)"}  # otherwise the healthy step below


def test_healthy_runs_pass_oid1_msc_fig7_at_2ms_and_a_depth_step(tmp_path):
    out = tmp_path / "fig7"
    r = run(["run", "fig7_depth_sine", "--controller", "msc", "--out", out, "--formats", "png", "--strict"])
    assert r.exit_code == 0, r.output
    assert health_of(out, "msc") == {"healthy": True, "skipped": None, "failures": []}
    assert "warning:" not in r.stderr
    assert set(pd.read_csv(out / "metrics.csv")["health"]) == {"ok"}
    assert "unhealthy" not in (out / "report.md").read_text().splitlines()[0]
    sc = step_scenario(tmp_path, "oid1_depth_2ms", 2.0, "depth", 150.0)
    r = run(["run", sc, "--controller", "msc", "--out", tmp_path / "step", "--formats", "png", "--strict"])
    assert r.exit_code == 0, r.output


def test_sweep_shows_no_limit_cycle_at_the_top_speeds_under_any_law(tmp_path):
    """Issue 18's done-when: the OID-I speed sweep has no limit cycle under any law (the
    shipped MSC's +-17 deg heading cycle at 2.5-3 m/s is gone), and the sweep says so."""
    from hybridauv.studies.sweep import RUNS, run_sweep, write_sweep

    health = []
    records = run_sweep(speeds=(2.5, 3.0), health=health)
    assert len(health) == 2 * 3 * len(RUNS)  # speeds x laws x runs (depth, heading, ballast)
    cycles = [h.label for h in health if any(f.check == "limit_cycle" for f in h.failures)]
    assert cycles == []
    out = write_sweep(tmp_path, records, health=health)
    assert "limit_cycle" not in out.section


def test_a_diverged_run_is_not_judged_and_a_short_log_is_not_either():
    from hybridauv.simulation.log import SimulationLog
    import numpy as np

    log = SimulationLog(np.arange(3.0), {"z": np.zeros(3)}, {"z": "m"})
    assert run_health("x", log, None, None, stopped="diverged at t = 1 s").summary == "not checked"
    assert run_health("x", log, None, None).skipped


def test_every_threshold_is_documented_with_its_value():
    text = (ROOT / "docs/health.md").read_text()
    for name, field in HealthLimits.model_fields.items():
        assert f"`{name}`" in text, name
        value = field.default
        shown = f"{math.degrees(value):g} deg" if name == "heading_band" else f"{value:g}"
        assert re.search(rf"`{name}`[^\n]*{re.escape(shown)}", text), (name, shown)
    assert "| 6 |" in (ROOT / "docs/errors.md").read_text()


@pytest.mark.parametrize("text, expected", [
    ('[scenario]\nname = "x"\nvehicle = "oid1"\nduraton = 10.0\n', "did you mean 'duration'"),
    ('[scenario]\nname = "x"\nvehicle = "oid1"\nduration = 10.0\n[references.depth]\nkind = "step"\nintial = 1.0\n',
     "did you mean 'initial'"),
])
def test_a_key_typo_in_a_scenario_gets_did_you_mean(tmp_path, text, expected):
    from hybridauv.core.errors import ConfigError
    from hybridauv.scenarios.schema import load_scenario

    path = tmp_path / "typo.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=expected):
        load_scenario(path)


def test_montecarlo_counts_unhealthy_runs_per_check_and_strict_exits_6(tmp_path):
    out = tmp_path / "mc"
    r = run(["montecarlo", "fig6_speed_sine_depth", "--controllers", BEFORE / "pid_oid1.toml", "--runs", "2",
             "--seed", "1", "--vary", "mass=normal(0, 0.5%)", "--duration", "100", "--workers", "0", "--no-progress",
             "--out", out, "--strict"])
    assert r.exit_code == ExitCode.UNHEALTHY, r.output
    assert "warning: fig6_speed_sine_depth/pid_oid1: above_surface(vehicle) failed in 2 of 2 runs" in r.stderr
    runs = pd.read_csv(out / "runs.csv")
    assert all("above_surface(vehicle)" in cell for cell in runs["health"])
    summary = (out / "summary.md").read_text()
    assert "with 2 unhealthy runs" in summary.splitlines()[0] and "pid_oid1: above_surface(vehicle) in 2 runs" in summary
