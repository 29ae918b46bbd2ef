"""Print the published-model figures of docs/vehicles.md: every recorded MSS case, and the
effect of each nps_auv2 correction on the turn and the dive.

    python scripts/published_models.py

Recorded trajectories: tests/data/mss_*.csv (tests/data/README.md says how each was made).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

from hybridauv.analysis.comparison import compare_trajectories, read_trajectory_csv
from hybridauv.core.config import read_toml, validate_mapping
from hybridauv.simulation.open_loop import run_open_loop
from hybridauv.vehicle.coefficients import CoefficientVehicle
from hybridauv.vehicle.forms import load_vehicle, vehicle_path

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"
DEG = math.pi / 180.0

#: file, vehicle, MSS inputs (in MSS's own signs), u0 (m/s), duration (s), plant step (s)
CASES = [
    ("mss_remus100_turn.csv", "remus100", {"rudder": 10 * DEG, "stern_plane": 0.0, "propeller": 1300.0}, 1.5, 60, 0.01),
    ("mss_remus100_dive.csv", "remus100", {"rudder": 0.0, "stern_plane": 5 * DEG, "propeller": 1300.0}, 1.5, 40, 0.02),
    ("mss_remus100_c3.csv", "remus100", {"rudder": -15 * DEG, "stern_plane": -5 * DEG, "propeller": 1500.0}, 1.0, 30, 0.02),
    ("mss_remus100_c4.csv", "remus100", {"rudder": 20 * DEG, "stern_plane": 10 * DEG, "propeller": 800.0}, 0.5, 30, 0.02),
    ("mss_remus100_c5.csv", "remus100", {"rudder": 25 * DEG, "stern_plane": -3 * DEG, "propeller": 1600.0}, 2.0, 30, 0.02),
    ("mss_npsauv_turn.csv", "nps_auv2_mss", {"rudder": 10 * DEG, "propeller_rpm": 1500.0}, 2.0, 120, 0.01),
    ("mss_npsauv_dive.csv", "nps_auv2_mss", {"stern_plane": 5 * DEG, "propeller_rpm": 1500.0}, 2.0, 60, 0.02),
    ("mss_npsauv_c3.csv", "nps_auv2_mss", {"rudder": -15 * DEG, "stern_plane": 5 * DEG, "bow_plane_port": 3 * DEG,
                                           "bow_plane_starboard": -3 * DEG, "propeller_rpm": 1200.0}, 1.5, 40, 0.02),
    ("mss_npsauv_c5.csv", "nps_auv2_mss", {"rudder": 20 * DEG, "stern_plane": -8 * DEG, "propeller_rpm": 1500.0}, 2.0, 40,
     0.02),
]


def ours(commands: dict, vehicle) -> dict:
    """MSS's inputs in this vehicle's convention: NPS AUV II's rudder is -delta_r here."""
    if vehicle.name.startswith("nps_auv2"):
        return {k: (-v if k == "rudder" else v) for k, v in commands.items()}
    return dict(commands)


def compare(vehicle, csv: str, commands: dict, u0: float, duration: float, h: float):
    recording = read_trajectory_csv(DATA / csv)
    log = run_open_loop(vehicle, ours(commands, vehicle), duration, speed=u0, h=h, sample_dt=0.1 if h == 0.01 else h * 5)
    run = {"t": log.t, **{c: log[c] for c in recording if c != "t"}}
    return compare_trajectories(run, recording), log


def nps_variants() -> list[tuple[str, CoefficientVehicle]]:
    """nps_auv2_mss, then each correction of nps_auv2 applied alone, then nps_auv2."""
    base = read_toml(vehicle_path("nps_auv2_mss"))

    def variant(label, edit):
        d = copy.deepcopy(base)
        edit(d)
        return label, validate_mapping(CoefficientVehicle, d, label)

    def strips(d):
        d["hydrodynamics"]["crossflow"].update(x_aft=-2.65, x_fore=2.65, strips=10)

    def pitch_sign(d):
        d["hydrodynamics"]["crossflow"]["pitch_moment_w_sign"] = 1

    def coriolis(d):
        d["rigid_body"]["coriolis_statement"] = "newton_euler"

    def floor(d):
        d["hydrodynamics"]["crossflow"]["speed_floor"] = 0.0

    return [variant("nps_auv2_mss (npsauv.m)", lambda d: None),
            variant("+ strips over L once (10 of L/10)", strips),
            variant("+ pitch cross-flow with (w - x q)", pitch_sign),
            variant("+ Newton-Euler C_RB (Z row, (Iz-Ix) p r)", coriolis),
            variant("+ no 1e-6 in U_cf", floor),
            ("nps_auv2 (all corrections)", load_vehicle("nps_auv2"))]


def main() -> None:
    print("recorded MSS case | vehicle | max position error | share of path | radius run / MSS")
    for csv, name, commands, u0, duration, h in CASES:
        c, _ = compare(load_vehicle(name), csv, commands, u0, duration, h)
        print(f"{csv} | {name} (h = {h} s) | {c.max_position_error:.3g} m | {100 * c.error_share:.3g} % of "
              f"{c.path_length:.1f} m | {c.radius_label(c.turn_radius_run)} / {c.radius_label(c.turn_radius_reference)}")
    print()
    print("NPS AUV II variant | turn: max error vs MSS, radius | dive (60 s): max error vs MSS, depth, pitch")
    for label, vehicle in nps_variants():
        turn, _ = compare(vehicle, "mss_npsauv_turn.csv", CASES[5][2], 2.0, 120, 0.01)
        dive, log = compare(vehicle, "mss_npsauv_dive.csv", CASES[6][2], 2.0, 60, 0.02)
        print(f"{label} | {100 * turn.error_share:.3g} % ({turn.max_position_error:.3g} m), {turn.turn_radius_run:.2f} m | "
              f"{100 * dive.error_share:.3g} % ({dive.max_position_error:.3g} m), z = {log['z'][-1]:.3f} m, "
              f"theta = {math.degrees(log['theta'][-1]):.2f} deg")


if __name__ == "__main__":
    main()
