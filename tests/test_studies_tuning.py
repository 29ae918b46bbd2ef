"""Gain tuning: controller files round-trip, the stated cost, a seeded search that starts from
the given gains and improves detuned ones, and a tuned file that `run` accepts."""

from __future__ import annotations

import math

import pandas as pd
import pytest
from click.testing import CliRunner

from hybridauv.cli.main import main
from hybridauv.control.laws import builtin_controllers, load_controller
from hybridauv.core.errors import ConfigError
from hybridauv.studies.execution import SerialExecutor
from hybridauv.studies.montecarlo import simulate_run
from hybridauv.studies.tuning import (TuneCost, controller_to_toml, make_tuning, parse_gains, run_cost,
                                      run_tuning, with_gains, write_tuning_outputs)
from hybridauv.vehicle.forms import load_vehicle

SCENARIO = "fig7_depth_sine"


@pytest.mark.parametrize("name", builtin_controllers())
def test_controller_files_round_trip(name, tmp_path):
    vehicle = load_vehicle(name.split("_", 1)[1])
    cfg = load_controller(name, vehicle)
    path = tmp_path / f"{name}.toml"
    path.write_text(controller_to_toml(cfg, ["a header"]))
    back = load_controller(path, vehicle)
    assert back.model_dump() == cfg.model_dump()


def test_gain_ranges_defaults_and_errors():
    vehicle = load_vehicle("oid1")
    msc = load_controller("msc_oid1", vehicle)
    ranges = parse_gains(None, msc, 4.0)
    names = [g.name for g in ranges]
    assert "heave.k1" in names and "surge.ks" in names
    assert all(g.start > 0 and g.low == pytest.approx(g.start / 4) and g.log for g in ranges)
    g = parse_gains("heave.g_hat=0:60,yaw.k1", msc, 2.0)
    assert (g[0].low, g[0].high, g[0].log) == (0.0, 60.0, False) and g[1].high == pytest.approx(6.0)
    for text, words in [("heave.force_scale", "not a gain"), ("pitch.g_hat", "start value is 0"),
                        ("wing.k1", "not one of"), ("heave.k1,heave.k1", "twice"), ("heave.k1=3:1", "must exceed")]:
        with pytest.raises(ConfigError, match=words):
            parse_gains(text, msc, 4.0)
    with pytest.raises(ConfigError, match="--range"):
        parse_gains(None, msc, 1.0)
    assert with_gains(msc, {"heave.k1": 0.7}).heave.k1 == 0.7
    with pytest.raises(ConfigError):
        with_gains(msc, {"heave.k1": -1.0})  # the controller schema still applies


def test_the_stated_cost():
    cost = TuneCost(speed_scale=0.1, heading_scale=0.05, depth_scale=0.5, effort_weight=2.0)
    row = {"status": "ok", "speed_iae": 10.0, "heading_iae": 5.0, "depth_iae": 100.0, "effort_variation": 3.0}
    c = run_cost(row, cost, duration=200.0, window=100.0)
    # mean errors 0.1 m/s, 0.05 rad, 1 m -> 1 + 1 + 2; effort 3 ranges in 200 s = 1.5 per 100 s
    assert c["tracking"] == pytest.approx(4.0) and c["effort"] == pytest.approx(1.5)
    assert c["cost"] == pytest.approx(4.0 + 2.0 * 1.5)
    assert run_cost({"status": "diverged"}, cost, 200.0, 100.0)["cost"] == cost.diverged_cost


@pytest.fixture(scope="module")
def detuned(tmp_path_factory):
    """The MSC with its heave and pitch gains cut to a tenth: sluggish depth tracking."""
    vehicle = load_vehicle("oid1")
    msc = load_controller("msc_oid1", vehicle)
    bad = with_gains(msc, {"heave.k1": msc.heave.k1 / 10, "pitch.k1": msc.pitch.k1 / 10})
    path = tmp_path_factory.mktemp("ctl") / "detuned.toml"
    path.write_text(controller_to_toml(bad))
    return path


def test_search_starts_from_the_given_gains_improves_them_and_is_seeded(detuned, tmp_path):
    setup = make_tuning([SCENARIO], str(detuned), budget=10, seed=3, gains="heave.k1,pitch.k1", factor=20.0,
                        duration=120.0, batch=5)
    a = run_tuning(setup, SerialExecutor(), progress=False)
    start = load_controller(detuned)
    assert a.trials[0].gains == {"heave.k1": start.heave.k1, "pitch.k1": start.pitch.k1}
    assert [r.trial for r in a.trials] == list(range(10))
    assert a.best.cost < 0.8 * a.start.cost  # the detuned depth loop is clearly improved
    assert a.best.cost == min(r.cost for r in a.trials)
    b = run_tuning(setup, SerialExecutor(), progress=False)
    assert [r.cost for r in a.trials] == [r.cost for r in b.trials]  # same seed, same search

    files = {p.name for p in write_tuning_outputs(a, tmp_path)}
    assert {"best_controller.toml", "trials.csv", "cost_history.png", "comparison.csv", "comparison.md",
            "comparison.png", "tune.json"} <= files
    tuned = load_controller(tmp_path / "best_controller.toml", load_vehicle("oid1"))
    assert tuned.heave.k1 == pytest.approx(a.best.gains["heave.k1"])
    comp = pd.read_csv(tmp_path / "comparison.csv")
    assert list(comp["gains"]) == ["start", "tuned"]
    assert comp.loc[1, "depth_iae"] < comp.loc[0, "depth_iae"]
    trials = pd.read_csv(tmp_path / "trials.csv")
    assert len(trials) == 10 and math.isclose(trials["cost"].min(), a.best.cost)

    res = CliRunner().invoke(main, ["run", SCENARIO, "--controller", str(tmp_path / "best_controller.toml"),
                                    "--duration", "10", "--out", str(tmp_path / "run"), "--formats", "png"])
    assert res.exit_code == 0, res.output


def test_robust_tuning_averages_over_draws():
    setup = make_tuning([SCENARIO], "msc", budget=2, seed=1, gains="heave.k1", draws=3,
                        vary=["mass=normal(0, 2%)", "current.speed=uniform(0, 0.2)"], duration=20.0, batch=2)
    res = run_tuning(setup, SerialExecutor(), progress=False)
    ev = res.trials[0].evaluations
    assert len(ev) == 3 and len({e["run"] for e in ev}) == 3
    assert res.trials[0].cost == pytest.approx(sum(e["cost"] for e in ev) / 3)
    # the draws ran as lanes of one call; each costs what its run alone costs
    task, study = setup.task, setup.task.studies[0]
    window = study.duration - study.scenario.scenario.metrics_start
    for (run, seed), e in zip(task.draws, ev):
        alone = run_cost(simulate_run(study, run, seed)[0][0], task.cost, study.duration, window)
        assert e["cost"] == pytest.approx(alone["cost"], rel=1e-9)


def test_tune_bad_input_is_refused_before_any_run(tmp_path):
    runner = CliRunner()
    for args, words in [(["--gains", "heave.wing"], "not a gain"), (["--budget", "1"], "--budget"),
                        (["--vary", "mass=normal(0, 50%)"], "mass"), (["--scale", "depth=0"], "must be > 0")]:
        res = runner.invoke(main, ["tune", SCENARIO, "--controller", "msc", "--workers", "0",
                                   "--out", str(tmp_path / "t"), *args])
        assert res.exit_code == 2, res.output
        assert words in res.output
    assert not (tmp_path / "t").exists()
