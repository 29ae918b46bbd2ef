"""The published vehicles reproduce their published models (MSS remus100.m and npsauv.m).

Reference trajectories: ``../shared/reference/`` (MSS's own model files run unmodified in
GNU Octave, RK4 h = 0.01 s, inputs held from t = 0). The issue's bound is 1 % of the path
run; the models agree far closer, and the tighter bounds below keep them there.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from hybridauv.analysis.comparison import compare_trajectories, mirrored, read_trajectory_csv
from hybridauv.cli.main import main
from hybridauv.core.config import read_toml, validate_mapping
from hybridauv.core.errors import ConfigError
from hybridauv.simulation.open_loop import run_open_loop
from hybridauv.simulation.plant import TERM_ACTUATORS, TERM_RESTORING, build_plant, initial_state
from hybridauv.vehicle.forms import load_vehicle, vehicle_path
from hybridauv.vehicle.torpedo import TorpedoVehicle

#: Copies of ../shared/reference/*.csv (model outputs, no MSS code; see that README).
REFERENCE = Path(__file__).resolve().parent / "data"
REMUS_CSV = REFERENCE / "mss_remus100_turn.csv"
NPS_CSV = REFERENCE / "mss_npsauv_turn.csv"

REMUS_TURN = {"rudder": math.radians(10.0), "stern_plane": 0.0, "propeller": 1300.0}


def _compare(log, csv, mirror=False):
    recording = read_trajectory_csv(csv)
    run = {"t": log.t, **{c: log[c] for c in recording if c != "t"}}
    return compare_trajectories(run, mirrored(recording) if mirror else recording)


def test_remus100_reproduces_mss_remus100_turn():
    log = run_open_loop(load_vehicle("remus100"), REMUS_TURN, 60.0, speed=1.5, h=0.01, sample_dt=0.1)
    c = _compare(log, REMUS_CSV)
    assert c.samples == 601
    assert c.error_share < 0.01  # the bound
    assert c.error_share < 1e-7  # what it achieves (7e-12 m of 127 m): the same model
    assert c.turn_radius_run == pytest.approx(16.64, abs=0.01)
    assert max(c.max_state_errors.values()) < 1e-9


def test_nps_auv2_mss_reproduces_mss_npsauv_turn():
    vehicle = load_vehicle("nps_auv2_mss")
    # MSS's delta_r = +10 deg is this vehicle's rudder = -10 deg (the project's convention).
    log = run_open_loop(vehicle, {"rudder": math.radians(-10.0), "propeller_rpm": 1500.0}, 120.0, speed=2.0,
                        h=0.01, sample_dt=0.1)
    c = _compare(log, NPS_CSV)
    assert c.error_share < 1e-7
    assert c.turn_radius_run == pytest.approx(29.84, abs=0.01)
    # Mirrored: the products of inertia I_xy, I_yz are not mirror-symmetric, so the mirror
    # image of the turn is not exactly the other turn (5 mm after 207 m).
    log = run_open_loop(vehicle, {"rudder": math.radians(10.0), "propeller_rpm": 1500.0}, 120.0, speed=2.0,
                        h=0.01, sample_dt=0.1)
    c = _compare(log, NPS_CSV, mirror=True)
    assert c.error_share < 0.01
    assert c.error_share < 1e-4


DEG = math.pi / 180.0


@pytest.mark.parametrize("csv, name, commands, u0, duration", [
    ("mss_remus100_dive.csv", "remus100", {"stern_plane": 5 * DEG, "propeller": 1300.0}, 1.5, 40),
    ("mss_remus100_c3.csv", "remus100", {"rudder": -15 * DEG, "stern_plane": -5 * DEG, "propeller": 1500.0}, 1.0, 30),
    ("mss_remus100_c4.csv", "remus100", {"rudder": 20 * DEG, "stern_plane": 10 * DEG, "propeller": 800.0}, 0.5, 30),
    # Beyond MSS's limits (20 deg, 1525 rpm): both saturate the same way.
    ("mss_remus100_c5.csv", "remus100", {"rudder": 25 * DEG, "stern_plane": -3 * DEG, "propeller": 1600.0}, 2.0, 30),
    ("mss_npsauv_dive.csv", "nps_auv2_mss", {"stern_plane": 5 * DEG, "propeller_rpm": 1500.0}, 2.0, 60),
    # MSS's delta_r is -rudder here.
    ("mss_npsauv_c3.csv", "nps_auv2_mss", {"rudder": 15 * DEG, "stern_plane": 5 * DEG, "bow_plane_port": 3 * DEG,
                                           "bow_plane_starboard": -3 * DEG, "propeller_rpm": 1200.0}, 1.5, 40),
    ("mss_npsauv_c5.csv", "nps_auv2_mss", {"rudder": -20 * DEG, "stern_plane": -8 * DEG, "propeller_rpm": 1500.0}, 2.0,
     40),
])
def test_other_inputs_agree_with_the_published_models(csv, name, commands, u0, duration):
    """Other rudder, plane and rpm settings and speeds (tests/data/README.md: MSS at h = 0.02 s)."""
    log = run_open_loop(load_vehicle(name), commands, duration, speed=u0, h=0.02, sample_dt=0.1)
    c = _compare(log, REFERENCE / csv)
    assert c.duration == pytest.approx(duration)
    assert c.error_share < 1e-7


def _last_line(args):
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    return result.output.strip().splitlines()[-1]


def test_cli_compare_prints_a_one_line_summary_last():
    line = _last_line(["maneuver", "remus100", "--duration", "60", "--speed", "1.5", "--set", "rudder=10deg",
                       "--set", "stern_plane=0", "--set", "propeller_rpm=1300", "--compare", str(REMUS_CSV), "--no-plot"])
    assert line.startswith("compare: max position error")
    share = float(line.split("=")[1].split("%")[0])
    assert share < 0.01  # percent: the default 50 Hz plant step against MSS's 100 Hz
    assert "turn radius 16.64 m (run) vs 16.64 m (reference)" in line
    line = _last_line(["maneuver", "nps_auv2_mss", "--duration", "120", "--speed", "2.0", "--set", "rudder=10deg",
                       "--set", "stern_plane=0", "--set", "bow_plane_port=0", "--set", "bow_plane_starboard=0",
                       "--set", "propeller_rpm=1500", "--compare", str(NPS_CSV), "--mirror", "--no-plot"])
    assert float(line.split("=")[1].split("%")[0]) < 0.01
    assert "29.84 m (run) vs 29.84 m (reference)" in line


def test_corrected_nps_auv2_differs_from_the_published_model():
    """nps_auv2 (the corrections) is measurably not npsauv.m (docs/vehicles.md gives by how much)."""
    log = run_open_loop(load_vehicle("nps_auv2"), {"rudder": math.radians(10.0), "propeller_rpm": 1500.0}, 120.0,
                        speed=2.0, h=0.01, sample_dt=0.1)
    c = _compare(log, NPS_CSV, mirror=True)
    assert 0.005 < c.error_share < 0.05


def test_compare_names_missing_columns_and_mismatched_rows(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,z\n0,0,0\n0.1,0.1,0\n")
    with pytest.raises(ConfigError, match=r"bad.csv: columns \['y'\] are missing"):
        read_trajectory_csv(bad)
    bad.write_text("t,x,y\n0,0\n")
    with pytest.raises(ConfigError, match="bad.csv"):
        read_trajectory_csv(bad)
    result = CliRunner().invoke(main, ["maneuver", "remus100", "--duration", "1", "--compare", str(tmp_path / "no.csv")])
    assert result.exit_code == 2 and "no such file" in result.output


def test_compare_of_a_run_with_itself_and_its_mirror(tmp_path):
    log = run_open_loop(load_vehicle("remus100"), REMUS_TURN, 20.0, speed=1.5)
    path = log.write_csv(tmp_path / "run.csv")
    c = _compare(log, path)
    assert c.max_position_error < 1e-6 and c.path_length > 20.0  # the CSV's printed precision
    other = run_open_loop(load_vehicle("remus100"), {**REMUS_TURN, "rudder": -REMUS_TURN["rudder"]}, 20.0, speed=1.5)
    # The other turn is the mirror image but for the propeller's roll torque (same sign in both).
    assert _compare(other, path, mirror=True).max_position_error < 0.1
    assert _compare(other, path).max_position_error > 10.0


def test_torpedo_file_errors_name_the_key(tmp_path):
    data = read_toml(vehicle_path("remus100"))
    data["hull"]["coriolis_zeroed"] = [[7, 1]]
    with pytest.raises(ConfigError, match=r"hull.coriolis_zeroed.*rows and columns are 1..6"):
        validate_mapping(TorpedoVehicle, data, "<remus>")
    data = read_toml(vehicle_path("remus100"))
    data["crossflow"]["cd_values"] = data["crossflow"]["cd_values"][:-1]
    with pytest.raises(ConfigError, match="crossflow"):
        validate_mapping(TorpedoVehicle, data, "<remus>")


def test_remus100_mass_and_buoyancy_are_the_published_ones():
    plant = build_plant(load_vehicle("remus100"))
    assert plant.body.mass == pytest.approx(31.9, abs=0.05)  # "the mass of the vehicle is 31.9 kg"
    assert plant.body.weight == pytest.approx(plant.body.buoyancy)
    x0 = initial_state(plant)
    assert x0.shape == (12 + 3,)
    assert build_plant(load_vehicle("remus100"), terms=TERM_RESTORING | TERM_ACTUATORS).terms == 6


def test_a_comparison_writes_its_overlay_figure(tmp_path):
    """Next to --out (OUT_compare.png), or without --out next to the recording; the error
    curve it draws is the run's distance from the recording at the recorded times."""
    import shutil

    from hybridauv.analysis.comparison import position_errors

    args = ["maneuver", "remus100", "--duration", "20", "--speed", "1.5", "--set", "rudder=10deg", "--set",
            "stern_plane=0", "--set", "propeller_rpm=1300"]
    result = CliRunner().invoke(main, args + ["--compare", str(REMUS_CSV), "--out", str(tmp_path / "run.csv")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "run_compare.png").stat().st_size > 10_000 and f"wrote {tmp_path / 'run_compare.png'}" in \
        result.output
    copy = tmp_path / "ref" / "turn.csv"
    copy.parent.mkdir()
    shutil.copy(REMUS_CSV, copy)
    result = CliRunner().invoke(main, args + ["--compare", str(copy)])
    assert result.exit_code == 0, result.output
    assert (copy.parent / "turn_compare.png").stat().st_size > 10_000
    recording = read_trajectory_csv(REMUS_CSV)
    shifted = {**recording, "x": recording["x"] + 3.0, "y": recording["y"] - 4.0}
    t, _, _, error = position_errors(shifted, recording)
    assert np.allclose(error, 5.0) and t.size == recording["t"].size
