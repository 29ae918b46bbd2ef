"""Monte Carlo studies: the perturbation grammar and its physical checks, seeding, recorded
failures, resume, and the same table on a real 2-process Dask cluster as in one process."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridauv.cli.main import main
from hybridauv.core.errors import ConfigError
from hybridauv.scenarios.schema import load_scenario
from hybridauv.simulation.plant import build_plant
from hybridauv.studies import execution
from hybridauv.studies.execution import DaskExecutor, SerialExecutor, connect
from hybridauv.studies.montecarlo import (StudyStore, make_study, nominal_rows, run_seeds, run_study,
                                          simulate_run)
from hybridauv.studies.perturbation import (PerturbationSet, check_perturbations, load_vary_file, parse_vary,
                                            parse_vary_options)
from hybridauv.studies.report import envelopes, status_counts, summary_table, write_study_outputs
from hybridauv.vehicle.forms import load_vehicle

SCENARIO = "fig7_depth_sine"
SHORT = 20.0  # s: 40 control steps, 1000 plant steps per run


@pytest.fixture(scope="module")
def oid1():
    return load_vehicle("oid1")


@pytest.fixture(scope="module")
def fig7():
    return load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def dask_client():
    """A real LocalCluster with two worker processes (one thread each), warmed up."""
    from distributed import Client

    cluster = execution.local_cluster(2)
    client = Client(cluster)
    client.register_plugin(execution.WarmupPlugin())
    yield client
    client.close()
    cluster.close()


def check(specs, vehicle, scenario):
    return check_perturbations(parse_vary_options(specs), vehicle, scenario)


# --------------------------------------------------------------------------- grammar
def test_grammar_relative_absolute_degrees_and_truncation():
    p = parse_vary("mass=normal(0, 3%)")
    assert p.relative and p.distribution == "normal" and p.std == pytest.approx(0.03) and p.truncate == 3.0
    q = parse_vary("current.speed=uniform(0, 0.4)")
    assert not q.relative and (q.low, q.high) == (0.0, 0.4)
    r = parse_vary("current.direction=uniform(-90deg, 90deg)")
    assert r.support() == pytest.approx((-math.pi / 2, math.pi / 2))
    t = parse_vary("buoyancy=normal(10, 50, 2)")
    assert t.support() == pytest.approx((-90.0, 110.0))
    assert parse_vary(p.label()) == p.model_copy(update={"source": parse_vary(p.label()).source})


@pytest.mark.parametrize("text, words", [
    ("masss=normal(0, 3%)", ["unknown parameter 'masss'", "did you mean 'mass'"]),
    ("mass=normal(0, 3)%", ["expected NAME=normal"]),
    ("mass=uniform(-1%, 2)", ["mix of relative"]),
    ("mass=uniform(0deg, 1deg)", ["'deg' is accepted only for angle"]),
    ("mass=normal(0)", ["normal takes (MEAN, STD[, TRUNCATE])"]),
    ("mass=uniform(2%, 1%)", ["high", "must exceed low"]),
    ("mass=normal(0, 1%, 0.1)", ["truncate"]),
])
def test_grammar_errors_name_the_spec(text, words):
    with pytest.raises(ConfigError) as err:
        parse_vary(text)
    assert f"--vary '{text}'" in str(err.value)
    for w in words:
        assert w in str(err.value)


def test_toml_file_with_degrees(tmp_path, oid1, fig7):
    f = tmp_path / "vary.toml"
    f.write_text('[[vary]]\nparameter = "mass"\ndistribution = "normal"\nstd = 0.02\nrelative = true\n\n'
                 '[[vary]]\nparameter = "current.direction"\ndistribution = "uniform"\nlow_deg = -45\nhigh_deg = 45\n')
    items = load_vary_file(f)
    assert [p.parameter for p in items] == ["mass", "current.direction"]
    assert items[1].high == pytest.approx(math.radians(45))
    check_perturbations(items, oid1, fig7)
    bad = tmp_path / "bad.toml"
    bad.write_text('[[vary]]\nparameter = "mass"\ndistribution = "normal"\nstd = 1\nsigma = 2\n')
    with pytest.raises(ConfigError, match="sigma"):
        load_vary_file(bad)


# --------------------------------------------------------------------------- physical checks
@pytest.mark.parametrize("spec, words", [
    ("mass=normal(0, 40%)", ["factor 1 + (-1.2) < 0"]),  # 3-sigma truncation reaches -120 %
    ("buoyancy=uniform(-70000, 0)", ["buoyancy", "must stay > 0"]),
    ("current.speed=normal(0, 0.1)", ["current.speed = -0.3", "must stay >= 0"]),
    ("noise.depth=uniform(-0.1, 0.1)", ["noise.depth", ">= 0"]),
    ("added_mass.heave=uniform(-7000, 0)", ["added_mass.heave", ">= 0"]),
    # a slender hull sits on I_xx + I_yy = I_zz: lowering I_yy alone breaks the triangle inequality
    ("inertia.yy=uniform(-10%, 0%)", ["triangle inequality", "not physical"]),
    ("r_g.y=normal(0, 1%)", ["nominal r_g.y is 0"]),
])
def test_non_physical_distributions_are_refused(spec, words, oid1, fig7):
    with pytest.raises(ConfigError) as err:
        check([spec], oid1, fig7)
    for w in words:
        assert w in str(err.value)


def test_the_same_parameter_twice_and_coefficient_vehicles_are_refused(oid1, fig7):
    with pytest.raises(ConfigError, match="perturbed twice"):
        check(["mass=normal(0, 1%)", "mass=uniform(-1%, 1%)"], oid1, fig7)
    nps = load_vehicle("nps_auv2")
    with pytest.raises(ConfigError, match="in coefficients form"):
        check(["mass=normal(0, 1%)"], nps, fig7)
    check(["current.speed=uniform(0, 0.2)"], nps, fig7)  # run conditions work on every vehicle


@settings(max_examples=30, deadline=None)
@given(st.sampled_from(["mass", "buoyancy", "inertia.scale", "added_mass.scale", "damping.scale",
                        "added_mass.pitch", "damping.linear.heave", "damping.crossflow.cd"]),
       st.floats(0.005, 0.6), st.floats(0.5, 4.0), st.integers(0, 2**32 - 1))
def test_accepted_specs_only_draw_physical_vehicles(name, std, truncate, seed):
    """Whatever relative normal is accepted, every draw stays in its support and gives a valid
    plant; whatever is refused reaches a non-physical value inside its support."""
    oid1, fig7 = load_vehicle("oid1"), load_scenario(SCENARIO)
    spec = parse_vary(f"{name}=normal(0, {100 * std}%, {truncate})")
    lo, hi = spec.support()
    try:
        ps = check_perturbations([spec], oid1, fig7)
    except ConfigError:
        assert 1 + lo <= 0  # only a draw that flips the sign is refused for these parameters
        return
    rng = np.random.default_rng(seed)
    for _ in range(5):
        d = ps.draw(rng)
        assert lo <= d[0] <= hi
        cond = ps.apply(oid1, fig7, d)
        build_plant(cond.vehicle)
        assert cond.values[name] >= 0.0


def test_apply_perturbs_the_plant_not_the_nominal(oid1, fig7):
    ps = check(["mass=uniform(10%, 10.0001%)", "buoyancy=uniform(-100, -99.999)",
                "current.speed=uniform(0.3, 0.30001)", "current.direction=uniform(90deg, 90.0001deg)",
                "initial.z=uniform(1, 1.00001)", "noise.depth=uniform(0.02, 0.02001)"], oid1, fig7)
    cond = ps.apply(oid1, fig7, ps.draw(np.random.default_rng(0)))
    assert cond.vehicle.rigid_body.mass == pytest.approx(1.1 * 6600.0, rel=1e-5)
    B0 = oid1.environment.rho * oid1.environment.g * oid1.rigid_body.displaced_volume
    B = cond.vehicle.environment.rho * cond.vehicle.environment.g * cond.vehicle.rigid_body.displaced_volume
    assert B - B0 == pytest.approx(-100.0, abs=1e-2)
    assert cond.current_ned == pytest.approx([0.0, 0.3, 0.0], abs=1e-4)  # flowing east
    assert cond.eta0[2] == pytest.approx(fig7.initial.eta[2] + 1.0, abs=1e-4)
    assert cond.noise_std[2] == pytest.approx(0.02, abs=1e-4) and cond.noise_std[0] == 0.0
    assert oid1.rigid_body.mass == 6600.0  # the nominal vehicle is untouched


# --------------------------------------------------------------------------- runs
def test_run_seeds_are_spawned_children_independent_of_the_count():
    a = run_seeds(11, 5)
    b = run_seeds(11, 9)
    assert np.array_equal(a, b[:5])
    child = np.random.SeedSequence(11).spawn(3)[2]
    assert a[2] == child.generate_state(1, np.uint64)[0]
    assert len(set(a.tolist())) == 5


def test_a_run_depends_on_its_seed_and_controllers_share_the_draw():
    study = make_study(SCENARIO, 5, ["mass=normal(0, 2%)", "current.speed=uniform(0, 0.3)"], ["msc", "pid"], SHORT)
    seeds = run_seeds(5, 2)
    rows_a, traj_a = simulate_run(study, 1, seeds[1])
    rows_b, traj_b = simulate_run(study, 1, seeds[1])
    assert pd.DataFrame(rows_a).equals(pd.DataFrame(rows_b))
    assert np.array_equal(traj_a["z"], traj_b["z"], equal_nan=True)
    assert rows_a[0]["vary.mass"] == rows_a[1]["vary.mass"]  # common random numbers
    rows_c, _ = simulate_run(study, 0, seeds[0])
    assert rows_c[0]["vary.mass"] != rows_a[0]["vary.mass"]
    assert all(r["status"] == "ok" for r in rows_a) and math.isfinite(rows_a[0]["depth_iae"])


def test_diverged_runs_are_recorded_with_their_seed_and_do_not_stop_the_study(tmp_path):
    # half the buoyancy gone: 32 kN heavy, the vehicle sinks at ~2.6 m/s through its 300 m envelope
    study = make_study(SCENARIO, 2, ["buoyancy=uniform(-60%, -50%)"], ["msc"], 150.0)
    res = run_study(study, 3, SerialExecutor(), tmp_path / "mc", progress=False, batch_size=2)
    t = res.table
    assert list(t["run"]) == [0, 1, 2] and set(t["status"]) == {"diverged"}
    assert all("envelope" in m for m in t["message"])
    assert list(t["run_seed"]) == [int(s) for s in run_seeds(2, 3)]
    assert "depth_iae" not in t or t["depth_iae"].isna().all()
    assert (t["t_end"] < 150.0).all()
    counts = status_counts(t, study.labels)
    assert counts.loc["msc", "diverged"] == 3 and counts.loc["msc", "runs"] == 3


def test_saturation_is_flagged_against_the_threshold(tmp_path):
    study = make_study(SCENARIO, 0, [], ["msc"], SHORT, saturation_threshold=1e-9)
    rows, _ = simulate_run(study, 0, 1)
    frac = rows[0]["saturation_fraction"]
    assert 0.0 <= frac <= 1.0
    assert rows[0]["status"] == ("saturated" if frac >= 1e-9 else "ok")
    with pytest.raises(ConfigError, match="saturation threshold"):
        make_study(SCENARIO, 0, [], ["msc"], SHORT, saturation_threshold=0.0)


def test_summary_statistics_exclude_failed_runs_but_count_them():
    table = pd.DataFrame({"run": [0, 1, 2, 3], "run_seed": [1, 2, 3, 4], "controller": ["a"] * 4,
                          "status": ["ok", "ok", "saturated", "diverged"], "message": [None] * 4,
                          "t_end": [1.0] * 4, "plant_steps": [1] * 4, "depth_iae": [1.0, 2.0, 4.0, np.nan]})
    s = summary_table(table, ["a"]).set_index("metric").loc["depth_iae"]
    assert s["n"] == 3 and s["mean"] == pytest.approx(7 / 3) and s["max"] == 4.0
    assert s["p50"] == pytest.approx(2.0) and s["std"] == pytest.approx(np.std([1, 2, 4], ddof=1))
    counts = status_counts(table, ["a"])
    assert counts.loc["a"].to_dict() == {"ok": 2, "saturated": 1, "lost": 0, "diverged": 1, "error": 0, "runs": 4}


# --------------------------------------------------------------------------- store and resume
def test_resume_runs_only_the_missing_runs_and_gives_the_same_table(tmp_path):
    study = make_study(SCENARIO, 9, ["mass=normal(0, 2%)", "initial.z=normal(0, 0.5)"], ["msc"], SHORT)
    full = run_study(study, 6, SerialExecutor(), tmp_path / "full", progress=False, batch_size=2).table
    out = tmp_path / "part"
    first = run_study(study, 4, SerialExecutor(), out, progress=False, batch_size=2)
    assert first.runs_run == 4
    with pytest.raises(ConfigError, match="already holds a study"):
        run_study(study, 6, SerialExecutor(), out, progress=False)
    # an interrupted batch leaves no row file: lose one, as a crash would
    parts = sorted((out / "parts").glob("part-*.parquet"))
    parts[0].unlink()
    again = run_study(study, 6, SerialExecutor(), out, resume=True, progress=False, batch_size=3)
    assert again.runs_done_before == 2 and again.runs_run == 4
    pd.testing.assert_frame_equal(again.table, full, check_exact=True)
    other = make_study(SCENARIO, 10, ["mass=normal(0, 2%)", "initial.z=normal(0, 0.5)"], ["msc"], SHORT)
    with pytest.raises(ConfigError, match=r"different study.*seed"):
        run_study(other, 6, SerialExecutor(), out, resume=True, progress=False)


def test_outputs_table_summary_and_figures(tmp_path):
    study = make_study(SCENARIO, 4, ["mass=normal(0, 2%)", "current.speed=uniform(0, 0.2)"], ["msc", "pid"], SHORT)
    res = run_study(study, 4, SerialExecutor(), tmp_path, progress=False)
    traj = StudyStore(tmp_path).read_trajectories(study, res.table)
    nominal, ntraj = nominal_rows(study)
    files = write_study_outputs(study, tmp_path, res.table, traj, nominal, ntraj)
    names = {f.name for f in files}
    assert {"runs.parquet", "runs.csv", "summary.csv", "summary.md", "envelope.csv", "metrics.png",
            "envelope.png"} <= names
    back = pd.read_parquet(tmp_path / "runs.parquet")
    # parquet reads text back as pandas strings (missing = NaN): compare the messages as text
    pd.testing.assert_frame_equal(back.drop(columns="message"), res.table.drop(columns="message"))
    assert list(back["message"].fillna("")) == list(res.table["message"].fillna(""))
    assert len(pd.read_csv(tmp_path / "runs.csv")) == 8
    env = envelopes(study, res.table, traj, ntraj)
    z = env[(env["signal"] == "z") & (env["controller"] == "msc")]
    assert (z["p5"] <= z["p50"] + 1e-12).all() and (z["p50"] <= z["p95"] + 1e-12).all()
    assert z["t"].iloc[-1] == pytest.approx(SHORT)
    # the nominal run is unperturbed: its trajectory starts where the scenario starts
    assert z["nominal"].iloc[0] == pytest.approx(load_scenario(SCENARIO).initial.eta[2])


# --------------------------------------------------------------------------- Dask
def test_same_table_on_two_dask_workers_as_in_one_process(tmp_path, dask_client):
    study = make_study(SCENARIO, 21, ["mass=normal(0, 3%)", "damping.scale=uniform(-20%, 20%)",
                                      "current.speed=uniform(0, 0.3)", "noise.depth=uniform(0, 0.05)"],
                       ["msc", "pid"], SHORT)
    executor = DaskExecutor(dask_client)
    assert executor.n_workers == 2
    serial = run_study(study, 6, SerialExecutor(), tmp_path / "serial", progress=False, batch_size=4).table
    dask = run_study(study, 6, executor, tmp_path / "dask", progress=False, batch_size=1)
    pd.testing.assert_frame_equal(dask.table, serial, check_exact=True)
    assert dask.runs_run == 6 and len(list((tmp_path / "dask" / "parts").glob("*.parquet"))) == 6
    workers = dask_client.run(lambda dask_worker: getattr(dask_worker, "hybridauv_warmup_seconds", None))
    assert len(workers) == 2 and all(v is not None for v in workers.values())  # every worker warmed up


def test_cli_montecarlo_on_an_existing_cluster(tmp_path, dask_client):
    address = dask_client.scheduler.address
    out = tmp_path / "cli"
    # A small mass spread: the test is about the CLI on a cluster, not about saturation.
    args = ["montecarlo", SCENARIO, "--runs", "3", "--seed", "3", "--vary", "mass=normal(0, 0.2%)",
            "--controllers", "msc", "--duration", str(SHORT), "--scheduler", address, "--out", str(out),
            "--no-progress"]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    assert (out / "runs.parquet").exists() and (out / "envelope.png").exists()
    assert "msc: ok 3," in res.output
    res2 = CliRunner().invoke(main, args)  # same folder without --resume: refused before any run
    assert res2.exit_code == 2 and "--resume" in res2.output
    res3 = CliRunner().invoke(main, args + ["--resume", "--runs", "4"])
    assert res3.exit_code == 0, res3.output
    assert "1 runs now, 3 from before" in res3.output


def test_cli_bad_input_fails_before_any_run(tmp_path, monkeypatch):
    out = tmp_path / "never"
    res = CliRunner().invoke(main, ["montecarlo", SCENARIO, "--runs", "2", "--vary", "mass=normal(0, 60%)",
                                    "--out", str(out), "--workers", "0"])
    assert res.exit_code == 2 and "mass" in res.output and not out.exists()
    res = CliRunner().invoke(main, ["montecarlo", SCENARIO, "--vary", "wings=uniform(0, 1)", "--out", str(out)])
    assert res.exit_code == 2 and "unknown parameter 'wings'" in res.output and not out.exists()
    monkeypatch.setattr(execution, "DEFAULT_CONNECT_TIMEOUT", 0.5)
    res = CliRunner().invoke(main, ["montecarlo", SCENARIO, "--runs", "2", "--scheduler", "tcp://127.0.0.1:9",
                                    "--out", str(out), "--duration", str(SHORT)])
    assert res.exit_code == 4 and "no Dask scheduler answered" in res.output
    assert not (out / "parts").exists() or not list((out / "parts").iterdir())
    res = CliRunner().invoke(main, ["montecarlo", "--list-parameters"])
    assert res.exit_code == 0 and "current.direction" in res.output


def test_unreachable_scheduler_is_a_config_error():
    with pytest.raises(ConfigError, match="no Dask scheduler answered within 0.5 s"):
        connect("tcp://127.0.0.1:9", timeout=0.5)


def test_tuning_on_two_dask_workers_gives_the_serial_search(dask_client):
    from hybridauv.studies.tuning import make_tuning, run_tuning

    setup = make_tuning([SCENARIO], "msc", budget=6, seed=2, gains="heave.k1,heave.k2", duration=SHORT, batch=3)
    serial = run_tuning(setup, SerialExecutor(), progress=False)
    dask = run_tuning(setup, DaskExecutor(dask_client), progress=False)
    assert [r.gains for r in dask.trials] == [r.gains for r in serial.trials]
    assert [r.cost for r in dask.trials] == [r.cost for r in serial.trials]
    assert dask.best.trial == serial.best.trial


def test_a_current_table_is_used_and_current_perturbations_need_a_constant_current(tmp_path, oid1):
    from importlib import resources

    src = (resources.files("hybridauv.scenarios") / "data" / f"{SCENARIO}.toml").read_text()
    f = tmp_path / "tidal.toml"
    f.write_text(src + "\n[current]\ntable = [[0.0, 0.0, 0.0, 0.0], [20.0, 0.0, 0.5, 0.0]]\n")
    with pytest.raises(ConfigError, match="table over time"):
        make_study(f, 0, ["current.speed=uniform(0, 0.2)"], ["msc"], SHORT)
    study = make_study(f, 0, ["mass=normal(0, 1%)"], ["msc"], SHORT)
    assert study.controllers[0].current[-1, 1] == pytest.approx(0.5 * 19.5 / 20.0)  # last step, t = 19.5 s
    rows, traj = simulate_run(study, 0, 1)
    calm = make_study(SCENARIO, 0, ["mass=normal(0, 1%)"], ["msc"], SHORT)
    rows_calm, _ = simulate_run(calm, 0, 1)
    assert rows[0]["vary.mass"] == rows_calm[0]["vary.mass"]
    assert rows[0]["heading_max_abs_error"] > rows_calm[0]["heading_max_abs_error"]  # the cross-current acts


def test_every_parameter_is_documented():
    from pathlib import Path

    from hybridauv.studies.perturbation import PARAMETERS

    text = (Path(__file__).resolve().parents[1] / "docs" / "studies.md").read_text()
    missing = [name for name in PARAMETERS if f"`{name}`" not in text]
    assert not missing, f"docs/studies.md does not list {missing}"


@pytest.mark.parametrize("text", ["current.direction=uniform(-180deg, 180deg)", "mass=normal(1%, 2%, 2.5)",
                                  "initial.z=normal(0.5, 0.25)", "noise.rate=uniform(0, 0.5deg)"])
def test_labels_parse_back_to_the_same_perturbation(text):
    p = parse_vary(text)
    q = parse_vary(p.label())
    assert q.model_dump(exclude={"source"}) == pytest.approx(p.model_dump(exclude={"source"}))


def test_a_run_that_loses_tracking_is_lost_not_ok():
    """A bound the run exceeds marks it 'lost' (with the reason); the default bounds keep the
    nominal run 'ok'; a bad bound is refused."""
    tight = make_study(SCENARIO, 1, [], ["msc"], SHORT, lost_bounds={"depth": 1e-4})
    rows, _ = simulate_run(tight, 0, int(run_seeds(1, 1)[0]))
    assert rows[0]["status"] == "lost" and "depth" in rows[0]["message"]
    plain = make_study(SCENARIO, 1, [], ["msc"], SHORT)
    rows, _ = simulate_run(plain, 0, int(run_seeds(1, 1)[0]))
    assert rows[0]["status"] == "ok"
    with pytest.raises(ConfigError, match="lost bound"):
        make_study(SCENARIO, 1, [], ["msc"], SHORT, lost_bounds={"roll": 1.0})


def test_the_lost_bound_is_relative_to_the_task():
    """fig7's depth sine spans 5-10 m: lost at half of it (2.5 m), not at the whole range;
    its held speed and heading at the floors; a bound given replaces only its DOF."""
    from hybridauv.studies.montecarlo import LOST_FLOORS, task_lost_bounds

    floors = dict(LOST_FLOORS)
    bounds = task_lost_bounds(load_scenario("fig7_depth_sine"))
    assert bounds["depth"] == pytest.approx(2.5, rel=1e-4)
    assert bounds["speed"] == floors["speed"] and bounds["heading"] == floors["heading"]
    fig4 = load_scenario("fig4_speed_sine_heading")
    span = np.ptp(fig4.reference_table(np.linspace(fig4.scenario.metrics_start, fig4.scenario.duration, 2001))[:, 0])
    assert task_lost_bounds(fig4)["speed"] == pytest.approx(max(floors["speed"], 0.5 * span))
    study = make_study("fig7_depth_sine", 1, [], ["msc"], None, lost_bounds={"heading": 0.5})
    assert dict(study.lost_bounds) == pytest.approx({"depth": 2.5, "heading": 0.5, "speed": floors["speed"]}, rel=1e-4)


def test_mass_and_buoyancy_perturbations_are_stated_in_newtons():
    """A 1 % mass change of OID-I is 4x its net buoyancy: the summary says so in newtons."""
    study = make_study(SCENARIO, 5, ["mass=normal(0, 1%)", "buoyancy=uniform(-50, 50)"], ["msc"], SHORT)
    veh = study.vehicle
    weight_sigma = 0.01 * veh.rigid_body.mass * veh.environment.g
    net = veh.environment.rho * veh.environment.g * veh.rigid_body.displaced_volume - veh.rigid_body.mass * veh.environment.g
    mass_text, buoyancy_text = study.perturbations.in_newtons(veh, study.scenario)
    assert f"1 sigma {weight_sigma:.4g} N" in mass_text and f"{3 * weight_sigma:+.4g} N" in mass_text
    assert "-50 N to +50 N" in buoyancy_text and f"B - W = {net:.4g} N" in buoyancy_text
    assert PerturbationSet(()).in_newtons(veh, study.scenario) == []
