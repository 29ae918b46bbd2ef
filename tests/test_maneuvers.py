"""Open-loop manoeuvres and the `hybridauv maneuver` command."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from hybridauv.analysis.maneuvers import turning_circle_metrics, zigzag_metrics
from hybridauv.cli.main import main
from hybridauv.simulation.maneuvers import turning_circle, zigzag
from hybridauv.vehicle.forms import load_vehicle


def test_remus100_reaches_a_steady_turn():
    vehicle = load_vehicle("remus100")
    log = turning_circle(vehicle, math.radians(15), {"propeller": 1525.0}, speed=1.5, duration=200.0)
    m = turning_circle_metrics(log.t, log["x"], log["y"], log["psi"], log["u"], log["v"], log["r"])
    # Steady: over the last 60 s the turn rate and the speed are constant to 1 %.
    last = log.t > log.t[-1] - 60
    assert np.std(log["r"][last]) < 0.01 * abs(np.mean(log["r"][last]))
    assert np.std(np.hypot(log["u"], log["v"])[last]) < 0.01 * m.steady_speed
    # Kinematic consistency of a steady turn: D = 2 U / r.
    assert m.steady_diameter == pytest.approx(2 * m.steady_speed / abs(m.steady_turn_rate), rel=0.02)
    # Figures stated in docs/vehicles.md (regression band, not a target).
    assert 20.0 < m.steady_diameter < 30.0  # 24.5 m (the MSS model, docs/vehicles.md)
    assert m.tactical_diameter == pytest.approx(m.steady_diameter, rel=0.15)


def test_zigzag_overshoots_and_reverses():
    vehicle = load_vehicle("remus100")
    sw = math.radians(20)
    log = zigzag(vehicle, math.radians(20), sw, {"propeller": 1525.0}, speed=1.5, duration=80.0)
    m = zigzag_metrics(log.t, log["psi"], sw)
    assert 0.0 < m.first_overshoot < math.radians(20)
    assert 0.0 < m.second_overshoot < math.radians(20)
    # The rudder really alternated.
    assert log["rudder"].max() > 0.3 and log["rudder"].min() < -0.3


def test_cli_maneuver_writes_csv_with_the_stated_columns(tmp_path):
    out = tmp_path / "run.csv"
    result = CliRunner().invoke(main, ["maneuver", "remus100", "--duration", "20", "--speed", "1.5",
                                       "--set", "rudder=10deg", "--set", "propeller_rpm=1200", "--out", str(out)])
    assert result.exit_code == 0, result.output
    frame = pd.read_csv(out)
    assert list(frame.columns[:13]) == ["t", "x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"]
    assert np.allclose(np.diff(frame["t"]), 0.1)
    assert frame["rudder"].iloc[0] == pytest.approx(math.radians(10))
    assert frame["propeller"].iloc[-1] == pytest.approx(1200.0)
    assert (tmp_path / "run.png").stat().st_size > 10_000
    assert not list(tmp_path.glob(".*tmp"))  # no temporary file left behind


def test_cli_rejects_an_unknown_actuator():
    result = CliRunner().invoke(main, ["maneuver", "remus100", "--set", "rudderr=0.1"])
    assert result.exit_code != 0
    assert "no actuator 'rudderr'" in result.output and "rudder" in result.output


def test_cli_rejects_an_unknown_vehicle():
    result = CliRunner().invoke(main, ["maneuver", "nosuchsub"])
    assert result.exit_code == 2
    assert "unknown vehicle 'nosuchsub'" in result.output


def test_oid1_full_thrust_gives_about_7_knots_and_cruise_needs_less():
    from hybridauv.simulation.open_loop import run_open_loop

    vehicle = load_vehicle("oid1")
    full = run_open_loop(vehicle, {"propeller_port": 1350.0, "propeller_starboard": 1350.0}, 600.0, speed=3.0)
    assert full["u"][-1] == pytest.approx(3.60, rel=0.10)
    cruise = run_open_loop(vehicle, {"propeller_port": 985.0, "propeller_starboard": 985.0}, 600.0, speed=2.57)
    assert cruise["u"][-1] == pytest.approx(2.57, rel=0.05)
    # Cruise needs well under full thrust: thrust at 985 rpm over thrust at 1350 rpm, same inflow.
    from hybridauv.actuators.models import build_actuators, _propeller_thrust

    act = build_actuators(vehicle)
    j = vehicle.actuator_index("propeller_port")
    ratio = _propeller_thrust(act.par[j], act.rho, 985.0, 2.57) / _propeller_thrust(act.par[j], act.rho, 1350.0, 2.57)
    assert ratio < 0.6
