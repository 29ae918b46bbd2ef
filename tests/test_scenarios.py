"""Scenarios: every built-in runs (shortened) with finite metrics; bad files are refused
before anything runs; the report is generated from runs."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from hybridauv.analysis.outputs import Timings, write_experiment
from hybridauv.analysis.report import evaluate_claims, run_metrics
from hybridauv.analysis.verdicts import VERDICTS
from hybridauv.cli.main import main
from hybridauv.core.errors import ConfigError
from hybridauv.scenarios.runner import prepare, run_scenario, sensor_noise
from hybridauv.scenarios.schema import builtin_scenarios, load_scenario

PAPER = ["fig1_switching_energy", "fig1b_switching_energy_hold", "fig2_switching", "fig2b_single_crossing", "fig4_speed_sine_heading",
         "fig4b_speed_sine_literal", "fig5_heading_sine", "fig6_speed_sine_depth", "fig6b_speed_sine_literal",
         "fig7_depth_sine"]


def test_the_five_experiments_ship():
    assert set(PAPER) <= set(builtin_scenarios())


@pytest.mark.parametrize("name", builtin_scenarios())
def test_each_scenario_runs_with_finite_metrics(name):
    sc = load_scenario(name)
    results = run_scenario(sc, duration=60.0)
    assert [r.label for r in results] == [v.label for v in sc.variants]
    for r in results:
        assert r.diverged is None, r.diverged
        assert r.log.t[-1] == pytest.approx(60.0)
    rows = run_metrics(sc, results)
    core = [r for r in rows if r.metric in ("iae", "rms_error", "max_abs_error", "command_reversals")]
    assert core and all(math.isfinite(r.value) for r in core)


def test_step_metrics_count_from_the_step_time():
    from hybridauv.analysis.report import dof_metrics

    sc = load_scenario("nps_auv2_steps")
    r = run_scenario(sc, labels=["pid"])[0]
    m = dof_metrics(sc, r, "heading")
    # The heading step is at t = 100 s: its rise time is measured from there.
    t, psi = r.log.t, r.log["psi"]
    t90 = t[np.nonzero(psi >= 0.9 * math.radians(45))[0][0]]
    t10 = t[np.nonzero(psi >= 0.1 * math.radians(45))[0][0]]
    assert t10 > 100.0 and m["rise_time"] == pytest.approx(t90 - t10, abs=1.0)
    assert m["settling_time"] < 100.0


def test_references_follow_the_paper_reading():
    sc = load_scenario("fig4_speed_sine_heading")
    t = np.array([0.0, 75.0, 150.0, 300.0])
    table = sc.reference_table(t)
    assert np.allclose(table[:, 0], [2.0, 1.5, 1.0, 2.0])  # range 1-2 m/s, starts at the maximum
    assert np.allclose(table[:, 1], math.radians(45))
    sc7 = load_scenario("fig7_depth_sine")
    assert np.allclose(sc7.reference_table(np.array([0.0, 150.0]))[:, 2], [5.0, 10.0])


def test_noise_is_seeded_and_shared_by_variants(tmp_path):
    text = load_scenario_text("fig7_depth_sine") + "\n[noise]\ndepth = 0.05\nattitude = 0.002\n"
    f = tmp_path / "noisy.toml"
    f.write_text(text)
    sc = load_scenario(f)
    a, b = sensor_noise(sc, 100), sensor_noise(sc, 100)
    assert np.array_equal(a, b) and np.std(a[:, 2]) == pytest.approx(0.05, rel=0.3)
    r1 = run_scenario(sc, duration=20.0, labels=["msc"])[0]
    r2 = run_scenario(sc, duration=20.0, labels=["msc"])[0]
    assert np.array_equal(r1.log["z"], r2.log["z"])  # same seed, same numbers


def load_scenario_text(name: str) -> str:
    from hybridauv.scenarios.schema import scenario_path

    return scenario_path(name).read_text()


@pytest.mark.parametrize("edit,needle", [
    (lambda s: s.replace("duration = 600.0", "duration = 600.0\ndurations = 3"), "unknown key"),
    (lambda s: s.replace('vehicle = "oid1"', 'vehicle = "nosuch"'), "unknown vehicle 'nosuch'"),
    (lambda s: s.replace("duration = 600.0", "duration = 600.0\nplant_step = 0.03\ncontrol_period = 0.5"),
     "not a multiple of plant_step"),
    (lambda s: s.replace('[references.heading]\nkind = "constant"\nvalue = 0.0',
                         '[references.heading]\nkind = "constant"\nvalue = 0.0\n\n[references.roll]\nkind = "constant"\nvalue = 0.0'),
     "references.roll"),
    (lambda s: s.replace("minimum = 5.0", "minimum = 12.0"), "must exceed minimum"),
])
def test_bad_scenarios_are_refused_before_running(tmp_path, edit, needle):
    f = tmp_path / "bad.toml"
    f.write_text(edit(load_scenario_text("fig7_depth_sine")))
    with pytest.raises(ConfigError) as info:
        prepare(load_scenario(f))
    assert needle in str(info.value) and str(f) in str(info.value)


def test_report_is_generated_from_runs(tmp_path):
    sc = load_scenario("fig7_depth_sine")
    results = run_scenario(sc, duration=320.0)
    out = write_experiment(sc, results, tmp_path / "fig7", Timings(), formats=("png",))
    assert (tmp_path / "fig7" / "figure.png").stat().st_size > 20_000
    metrics = pd.read_csv(tmp_path / "fig7" / "metrics.csv")
    rms_msc = metrics.query("variant == 'msc' and dof == 'depth' and metric == 'rms_error'")["value"].item()
    err = results[1].log["z_d"] - results[1].log["z"]
    assert rms_msc == pytest.approx(np.sqrt(np.trapezoid(err**2, results[1].log.t) / results[1].log.t[-1]), rel=1e-6)
    report = (tmp_path / "fig7" / "report.md").read_text()
    for c in out.claims:
        assert c.claim.text in report and c.verdict in VERDICTS
    holds = metrics.query("variant == 'msc' and metric == 'eq16_holds_fraction'")["value"].item()
    assert 0.0 <= holds <= 1.0 and (tmp_path / "fig7" / "eq16_margin.png").exists()
    assert metrics.query("variant == 'splane' and metric == 'eq16_holds_fraction'").empty  # MSC only
    pq = pd.read_parquet(tmp_path / "fig7" / "msc.parquet")
    assert list(pq.columns[:13]) == ["t", "x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"]


def test_claim_verdict_follows_the_numbers():
    sc = load_scenario("fig7_depth_sine")
    from hybridauv.analysis.report import MetricRow

    rows = [MetricRow(sc.name, "msc", "msc", "depth", "rms_error", 0.1, "m"),
            MetricRow(sc.name, "splane", "splane", "depth", "rms_error", 0.3, "m")]
    verdicts = {(c.claim.dof, c.claim.metric): c.verdict for c in evaluate_claims(sc, rows)}
    assert verdicts["depth", "rms_error"] == "confirmed"
    rows[0] = MetricRow(sc.name, "msc", "msc", "depth", "rms_error", 0.5, "m")
    verdicts = {(c.claim.dof, c.claim.metric): c.verdict for c in evaluate_claims(sc, rows)}
    assert verdicts["depth", "rms_error"] == "contradicted"


def test_output_folder_is_not_mixed(tmp_path):
    runner = CliRunner()
    out = tmp_path / "res"
    r = runner.invoke(main, ["compare", "fig5_heading_sine", "--controllers", "msc,splane", "--duration", "30",
                             "--out", str(out), "--formats", "png"])
    assert r.exit_code == 0, r.output
    assert (out / "splane.csv").exists()
    (out / "notes.txt").write_text("mine")
    r = runner.invoke(main, ["run", "fig5_heading_sine", "--controller", "msc", "--duration", "30",
                             "--out", str(out), "--formats", "png"])
    assert r.exit_code == 0, r.output
    assert not (out / "splane.csv").exists()  # the earlier run's file is gone, not mixed in
    assert (out / "msc.csv").exists() and (out / "notes.txt").read_text() == "mine"
    assert not list(out.glob(".*.tmp"))


def test_slowly_varying_current_from_a_table(tmp_path):
    text = load_scenario_text("fig5_heading_sine") + "\n[current]\ntable = [[0.0, 0.0, 0.0, 0.0], [60.0, 0.0, 0.4, 0.0]]\n"
    f = tmp_path / "current.toml"
    f.write_text(text)
    sc = load_scenario(f)
    assert np.allclose(sc.current.values(np.array([0.0, 30.0, 90.0]))[:, 1], [0.0, 0.2, 0.4])
    drift = run_scenario(sc, duration=60.0, labels=["msc"])[0].log
    calm = run_scenario(load_scenario("fig5_heading_sine"), duration=60.0, labels=["msc"])[0].log
    # The beam current pushes the vehicle east; the effect grows as the current builds up.
    assert drift["y"][-1] > calm["y"][-1] + 1.0
    bad = tmp_path / "bad.toml"
    bad.write_text(load_scenario_text("fig5_heading_sine") + "\n[current]\ntable = [[10.0, 0, 0, 0], [5.0, 0, 0, 0]]\n")
    with pytest.raises(ConfigError, match="strictly increasing"):
        load_scenario(bad)


def test_compare_accepts_controller_files_in_dotted_folders(tmp_path):
    from hybridauv.control.laws import controller_path

    folder = tmp_path / "my.gains"
    folder.mkdir()
    f = folder / "msc.tuned.toml"
    f.write_text(controller_path("msc_oid1").read_text())
    r = CliRunner().invoke(main, ["compare", "fig5_heading_sine", "--controllers", f"splane,{f}",
                                  "--duration", "10", "--out", str(tmp_path / "out"), "--formats", "png"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "out" / "msc_tuned.csv").exists()
