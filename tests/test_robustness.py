"""The robustness study (issue 19): OID-I's vehicle family and its draws, the shares and
labels of the claims, and ``hybridauv robustness`` through the CLI on a real Dask cluster."""

from __future__ import annotations

import csv
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from hybridauv.analysis.verdicts import CONFIRMED, CONTRADICTED, INDISTINGUISHABLE, NOT_TESTABLE, PAPER_VERDICTS
from hybridauv.cli.main import main
from hybridauv.core.errors import ConfigError, ExitCode
from hybridauv.core.provenance import source_fingerprint
from hybridauv.studies.robustness import (NOMINAL, RobustnessTask, robustness_rows, stored_robustness_section,
                                          write_robustness, RobustnessResult)
from hybridauv.studies.vehicle_family import (FAMILY_FILE, calibrated_inputs, draw_family, draw_inputs, load_family,
                                              sampled_vehicle)
from hybridauv.vehicle import geometry
from hybridauv.vehicle.geometry import OidInputs

CLI = [sys.executable, "-m", "hybridauv.cli.main"]
FAST = ["--experiments", "fig7_depth_sine", "--duration", "120", "--no-constants", "--no-progress"]


# ----------------------------------------------------------------------------- the family
def test_every_drawn_vehicle_is_inside_its_ranges_and_valid():
    family = load_family()
    ranges = {q.name: (q.low, q.high) for q in family.quantity}
    assert len(ranges) >= 17  # every decision of docs/vehicles.md that has a number
    target = geometry.oid1_surge_model().steady_speed(OidInputs().prop_rpm_limit)
    for values in draw_family(family, 12, seed=5):
        assert set(values) == set(ranges)
        for name, value in values.items():
            lo, hi = ranges[name]
            assert lo <= value <= hi, (name, value)
        vehicle = sampled_vehicle(values)  # validated by the vehicle schema
        assert vehicle.rigid_body.r_g[2] == pytest.approx(values["z_g"])
        rudder = next(a for a in vehicle.actuators if a.name == "rudder")
        assert rudder.area == pytest.approx(values["rudder_area"])
        # derived quantities recomputed, and full thrust still gives the nominal top speed
        p = calibrated_inputs(values)
        model = geometry.oid1_surge_model(p)
        assert model.steady_speed(p.prop_rpm_limit) == pytest.approx(target, rel=1e-9)
        assert vehicle.vehicle.diameter == pytest.approx(geometry.oid1_hull(p).diameter)


def test_same_seed_same_vehicles_and_a_vehicle_does_not_depend_on_the_count():
    family = load_family()
    assert draw_family(family, 6, seed=3) == draw_family(family, 6, seed=3)
    assert draw_family(family, 3, seed=3) == draw_family(family, 6, seed=3)[:3]
    assert draw_inputs(family, 3, 0) != draw_inputs(family, 4, 0)
    assert draw_inputs(family, 3, 0) != draw_inputs(family, 3, 1)


def test_the_nominal_values_give_the_shipped_vehicle():
    family = load_family()
    nominal = {q.name: q.nominal for q in family.quantity}
    assert calibrated_inputs(nominal).cd_surge == pytest.approx(OidInputs().cd_surge, rel=1e-9)


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('name = "z_g"', 'name = "z_g"\nspread = 2'), "spread"),
    (lambda t: t.replace('name = "z_g"\nnominal = 0.05', 'name = "z_g"\nnominal = 0.04'), "not the OID-I design's"),
    (lambda t: t.replace("low = 0.02\n", "low = 0.07\n"), "low < high"),
    (lambda t: t.replace('name = "z_g"', 'name = "z_gravity"'), "not a number of the OID-I design"),
])
def test_a_bad_family_file_is_a_one_line_error(tmp_path, edit, message):
    path = tmp_path / "family.toml"
    path.write_text(edit(FAMILY_FILE.read_text()))
    with pytest.raises(ConfigError, match=message) as err:
        load_family(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


# ----------------------------------------------------------------------------- the logic
def test_a_claims_share_and_label_are_computed_from_the_vehicles():
    tasks = [RobustnessTask(NOMINAL, None), RobustnessTask("pitch_rate x2", "pitch_rate")]
    tasks += [RobustnessTask(f"vehicle {k}", "vehicle", None, {}) for k in range(4)]
    a, b, c = ("fig", "claim a"), ("fig", "claim b"), ("fig", "claim c")
    verdicts = {NOMINAL: {a: CONFIRMED, b: CONFIRMED, c: NOT_TESTABLE},
                "pitch_rate x2": {a: CONFIRMED, b: CONTRADICTED, c: NOT_TESTABLE},
                "vehicle 0": {a: CONFIRMED, b: CONFIRMED, c: NOT_TESTABLE},
                "vehicle 1": {a: CONFIRMED, b: INDISTINGUISHABLE, c: NOT_TESTABLE},
                "vehicle 2": {a: CONFIRMED, b: CONFIRMED, c: NOT_TESTABLE}}  # vehicle 3 failed: not evaluated
    rows = {r.claim: r for r in robustness_rows(verdicts, tasks, failed={"vehicle 3": "ValueError: no trim"})}
    # vehicle 3 could not evaluate any claim: it flips none and is not in the shares
    assert rows["claim a"].share == pytest.approx(3 / 3) and rows["claim a"].verdicts["vehicle 3"] == "not evaluated"
    assert rows["claim a"].label == ("holds under every reading; not evaluated under 1 of 5 settings: "
                                     "vehicle 3 (the setting failed: ValueError: no trim)")
    assert rows["claim a"].why == {"vehicle 3": "the setting failed: ValueError: no trim"}
    assert rows["claim b"].share == pytest.approx(2 / 3)
    assert rows["claim b"].label.startswith("depends on pitch_rate, vehicle; not evaluated under 1 of 5 settings")
    assert rows["claim c"].share is None and rows["claim c"].label == NOT_TESTABLE


def test_the_report_says_whether_the_stored_study_is_current(tmp_path):
    tasks = [RobustnessTask(NOMINAL, None), RobustnessTask("vehicle 0", "vehicle", None, {"z_g": 0.03})]
    rows = robustness_rows({NOMINAL: {("fig7", "c"): CONFIRMED}, "vehicle 0": {("fig7", "c"): CONTRADICTED}}, tasks)
    result = RobustnessResult(rows, tasks, 1, str(FAMILY_FILE), 60.0, 12.0, "test", {}, {"vehicle 0": 0.12})
    write_robustness(tmp_path / "own", result)
    text = stored_robustness_section(tmp_path / "own")
    assert "| fig7 | c | depends on vehicle | confirmed | 0 % |" in text
    assert "on this version of the code and data" in text and "shortened to 60 s" in text
    meta = tmp_path / "own" / "robustness.json"
    meta.write_text(json.dumps(json.loads(meta.read_text()) | {"fingerprint": "0" * 16}))
    text = stored_robustness_section(tmp_path / "own")
    assert "earlier version" in text and "0" * 16 in text and source_fingerprint() in text
    assert "No stored study" in stored_robustness_section(tmp_path / "none")
    assert not list((tmp_path / "own").glob(".*.tmp"))


# ----------------------------------------------------------------------------- the CLI
def _claims(folder):
    with open(folder / "robustness_claims.csv") as fh:
        return list(csv.DictReader(fh))


def test_robustness_on_two_vehicles_through_the_cli_on_a_dask_cluster(tmp_path):
    """A real Dask cluster on 127.0.0.1 (2 worker processes) given by --scheduler, then the
    same study in this process (--workers 0): the same verdicts, shares in [0, 1] and
    computed from the per-vehicle verdicts, the vehicles those of the seed."""
    from distributed import Client

    from hybridauv.studies.execution import local_cluster

    cluster = local_cluster(2)
    try:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        runs = {}
        for where, option in (("dask", ["--scheduler", cluster.scheduler_address]), ("serial", ["--workers", "0"])):
            out = tmp_path / where
            res = CliRunner().invoke(main, ["robustness", "--vehicles", "2", "--seed", "7", "--out", str(out)]
                                     + option + FAST)
            assert res.exit_code == 0, res.output
            runs[where] = out
        with Client(cluster) as client:
            assert len(client.scheduler_info()["workers"]) == 2
    finally:
        cluster.close()
    runs["2"], runs["0"] = runs["dask"], runs["serial"]
    with open(runs["2"] / "robustness.csv") as a, open(runs["0"] / "robustness.csv") as b:
        assert sorted(a.read().splitlines()) == sorted(b.read().splitlines())
    with open(runs["2"] / "robustness.csv") as fh:
        long = list(csv.DictReader(fh))
    claims = _claims(runs["2"])
    assert claims
    for row in claims:
        per = [r["verdict"] for r in long if r["claim"] == row["claim"] and r["setting"].startswith("vehicle ")]
        assert len(per) == 2
        testable = [v for v in per if v in PAPER_VERDICTS]  # a vehicle that could not evaluate it is not in the share
        if testable:
            share = float(row["vehicle_share"])
            assert 0.0 <= share <= 1.0 and share == pytest.approx(testable.count(CONFIRMED) / len(testable))
        else:
            assert row["vehicle_share"] == ""
    meta = json.loads((runs["2"] / "robustness.json").read_text())
    assert meta["fingerprint"] == source_fingerprint() and meta["vehicles"] == 2 and meta["seed"] == 7
    with open(runs["2"] / "vehicles.csv") as fh:
        drawn = list(csv.DictReader(fh))
    expected = draw_family(load_family(), 2, 7)
    for row, values in zip(drawn, expected):
        assert all(math.isclose(float(row[k]), v, rel_tol=1e-7) for k, v in values.items())


def test_robustness_bad_input_is_one_line_before_any_work(tmp_path):
    out = tmp_path / "never"
    for args, message in ((["--vehicles", "0"], "--vehicles 0: must be >= 1"),
                          (["--experiments", "fig99"], "fig99 not among the figure experiments"),
                          (["--duration", "-5"], "--duration -5")):
        res = CliRunner().invoke(main, ["robustness", "--out", str(out)] + args)
        assert res.exit_code == ExitCode.BAD_INPUT and message in res.output, res.output
        assert len(res.output.strip().splitlines()) == 1 and not out.exists()


@pytest.mark.parametrize("workers", [[], ["--workers", "0"]], ids=["dask", "in-process"])
def test_ctrl_c_stops_robustness_within_2_s(tmp_path, workers):
    out = tmp_path / "rb"
    proc = subprocess.Popen(CLI + ["robustness", "--vehicles", "16", "--out", str(out), "--experiments",
                                   "fig4_speed_sine_heading,fig7_depth_sine", "--no-progress"] + workers,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr.readline().startswith("robustness: "), proc.communicate()
        time.sleep(3.0)  # the workers are running tasks
        assert proc.poll() is None, proc.communicate()
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == ExitCode.INTERRUPTED, err
    # One line for the user: no worker's log of its lost scheduler, no resource tracker's warning.
    last = err.strip().splitlines()[-1]
    assert last.startswith("error: interrupted") and last.endswith("; nothing written"), err
    assert not any(word in err for word in ("Traceback", "ERROR", "Warning")), err
    assert elapsed < 2.0, f"took {elapsed:.2f} s to stop"
    assert not out.exists() or not list(out.iterdir())


_A_WORKER_LOGS_ITS_LOST_SCHEDULER = """
import logging
from distributed import Client
from hybridauv.studies.execution import local_cluster

def lost_heartbeat():
    try:
        raise OSError("Stream is closed")
    except OSError:
        logging.getLogger("distributed.worker").exception("Failed to communicate with scheduler during heartbeat.")
    return 1

cluster = local_cluster(1)
with Client(cluster) as client:
    assert client.submit(lost_heartbeat).result() == 1
cluster.close()
"""


def test_a_local_workers_error_log_does_not_reach_the_users_stderr():
    """What a worker logs when the CLI has exited at once on Ctrl-C (its heartbeat fails, an
    ERROR with a traceback: seen once in CI, under load) is not printed: the embedded cluster's
    processes log only CRITICAL messages."""
    res = subprocess.run([sys.executable, "-c", _A_WORKER_LOGS_ITS_LOST_SCHEDULER], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "Failed to communicate" not in res.stderr and "Traceback" not in res.stderr, res.stderr


@pytest.mark.slow
def test_robustness_with_8_vehicles_through_the_cli(tmp_path):
    out = tmp_path / "rb8"
    res = CliRunner().invoke(main, ["robustness", "--vehicles", "8", "--out", str(out), "--no-progress"])
    assert res.exit_code == 0, res.output
    claims = _claims(out)
    assert any(r["scenario"] == "speed_sweep" for r in claims)
    for row in claims:
        if row["vehicle_share"]:
            assert 0.0 <= float(row["vehicle_share"]) <= 1.0
        assert sum(int(row[k]) for k in row if k.startswith("vehicles_")) == 8
    meta = json.loads((out / "robustness.json").read_text())
    assert meta["vehicles"] == 8 and not meta["failed"]


# ----------------------------------------------------------------------------- the reading axes
def test_the_readings_marked_in_readings_toml_are_settings_of_the_study(tmp_path):
    from hybridauv.studies.readings import reading_axes, robustness_readings
    from hybridauv.studies.robustness import robustness_tasks

    marked = [a for a in reading_axes() if a.robustness]
    assert "feedback_units" in {a.name for a in marked}
    tasks = robustness_tasks(2, 0, load_family())
    read = [t for t in tasks if t.reading is not None]
    assert [t.label for t in read] == [r.name for r in robustness_readings()]
    assert "feedback units: force" in {t.label for t in read}
    assert all(t.axis == t.reading.title and t.setting is None and t.values is None for t in read)
    assert not any(t.reading for t in robustness_tasks(2, 0, load_family(), readings=False))
    # The declaration is data: an axis unmarked in the file is not a setting.
    text = (Path(__file__).resolve().parents[1] / "hybridauv/studies/data/readings.toml").read_text()
    unmarked = tmp_path / "readings.toml"
    unmarked.write_text(text.replace("\nrobustness = true", "\nrobustness = false"))
    assert robustness_readings(reading_axes(unmarked)) == []
    unmarked.write_text(text.replace("\nrobustness = true", "\nrobustness = \"often\"", 1))
    with pytest.raises(ConfigError, match="robustness"):
        reading_axes(unmarked)


def test_a_reading_setting_gives_the_verdicts_reproduce_gives_under_it():
    """The robustness study's 'feedback units: force' judges each claim as reproduce's
    reading does (the same controllers, converted once), and differs from the nominal."""
    from hybridauv.analysis.report import evaluate_claims, run_metrics
    from hybridauv.scenarios.runner import run_scenario
    from hybridauv.scenarios.schema import load_scenario
    from hybridauv.studies.readings import judge_reading, robustness_readings
    from hybridauv.studies.sensitivity import claim_verdicts

    (force,) = [r for r in robustness_readings() if r.name == "feedback units: force"]
    sc = load_scenario("fig5_heading_sine").with_duration(60.0)
    results = run_scenario(sc)
    rows = run_metrics(sc, results)
    _, claims = judge_reading(sc, force, results, rows)
    expected = {(sc.name, c.claim.text): c.verdict for c in claims}
    assert claim_verdicts([sc], None, reading=force) == expected
    nominal = {(sc.name, c.claim.text): c.verdict
               for c in evaluate_claims(sc, rows, {}, {r.label: r.config for r in results})}
    assert claim_verdicts([sc], None) == nominal


def test_a_reading_that_flips_a_claim_is_named_in_its_label():
    from hybridauv.studies.readings import Reading

    force = Reading("feedback_units", "feedback units", "force")
    tasks = [RobustnessTask(NOMINAL, None), RobustnessTask(force.name, force.title, reading=force),
             RobustnessTask("vehicle 0", "vehicle", None, {})]
    a, b = ("fig", "a"), ("fig", "b")
    verdicts = {NOMINAL: {a: CONFIRMED, b: CONFIRMED}, force.name: {a: CONTRADICTED, b: CONFIRMED},
                "vehicle 0": {a: CONFIRMED, b: CONFIRMED}}
    rows = {r.claim: r for r in robustness_rows(verdicts, tasks)}
    assert rows["a"].label == "depends on feedback units" and rows["b"].label == "holds under every reading"
    assert rows["a"].why == {} and rows["b"].why == {}
    assert rows["a"].share == 1.0  # the share is over the vehicles only


def test_a_setting_that_cannot_evaluate_a_claim_flips_nothing_and_says_why():
    from hybridauv.analysis.verdicts import NOT_EVALUATED, label_kind, robustness_label

    # pitch_rate x0.5: the runs leave the depth envelope, no verdict; the others hold
    others = [("pitch_rate", NOT_EVALUATED, "splane stopped: left the depth envelope at t = 149 s", "pitch_rate x0.5"),
              ("pitch_rate", CONFIRMED, "", "pitch_rate x2"), ("vehicle", CONFIRMED, "", "vehicle 0")]
    label = robustness_label(CONFIRMED, others, "settings")
    assert label_kind(label) == "holds under every reading"
    assert "not evaluated under 1 of 3 settings" in label and "pitch_rate x0.5 (splane stopped: left the depth" in label
    # without the unevaluated one the label is the same kind: the unevaluated setting changed nothing
    assert robustness_label(CONFIRMED, others[1:]) == label_kind(label)
    # a real flip is still a flip, beside an unevaluated setting
    flipped = others + [("vehicle", CONTRADICTED, "", "vehicle 1")]
    assert label_kind(robustness_label(CONFIRMED, flipped)) == "depends on vehicle"
    # a nominally failing claim whose only other "verdict" is not evaluated fails under every reading judged
    assert label_kind(robustness_label(CONTRADICTED, others[:1])) == "fails under every reading"
    # many unevaluated: the count is exact, the first few are named, the rest counted
    many = [("vehicle", NOT_EVALUATED, "task failed", f"vehicle {k}") for k in range(7)]
    text = robustness_label(CONFIRMED, many, "settings")
    assert "not evaluated under 7 of 7 settings" in text and "and 4 more" in text and "vehicle 0 (task failed)" in text


def test_the_label_counts_and_the_report_table_use_the_label_kind():
    from hybridauv.analysis.report import label_counts

    labels = ["holds under every reading", "holds under every reading; not evaluated under 1 of 3 readings: x (y)"]
    assert label_counts(labels) == "2 holds under every reading"


def test_the_study_draws_claims_x_settings_without_a_column_per_vehicle(tmp_path):
    from hybridauv.studies.readings import Reading
    from hybridauv.studies.robustness import figure_rows

    force = Reading("feedback_units", "feedback units", "force")
    tasks = [RobustnessTask(NOMINAL, None), RobustnessTask(force.name, force.title, reading=force),
             RobustnessTask("alpha x2", "alpha"), RobustnessTask("vehicle 0", "vehicle", None, {}),
             RobustnessTask("vehicle 1", "vehicle", None, {})]
    a = ("fig7", "the MSC tracks better")
    verdicts = {NOMINAL: {a: CONFIRMED}, force.name: {a: CONTRADICTED}, "alpha x2": {a: INDISTINGUISHABLE},
                "vehicle 0": {a: CONFIRMED}, "vehicle 1": {a: CONTRADICTED}}
    result = RobustnessResult(robustness_rows(verdicts, tasks), tasks, 0, str(FAMILY_FILE), None, 1.0, "test",
                              cd_surge={"vehicle 0": 0.12, "vehicle 1": 0.1})
    rows, columns = figure_rows(result)
    assert columns == [NOMINAL, "feedback units: force", "alpha x2"]
    (label, cells), = rows
    assert cells == [CONFIRMED, CONTRADICTED, INDISTINGUISHABLE] and "holds on 50 % of vehicles" in label
    written = write_robustness(tmp_path, result)
    assert tmp_path / "robustness.png" in written and (tmp_path / "robustness.png").stat().st_size > 5_000
    assert tmp_path / "robustness.png" not in write_robustness(tmp_path / "none", result, formats=())
