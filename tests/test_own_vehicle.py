"""A user's own vehicle without editing the source tree (issue 18, item 6), end to end through
the CLI: copy a shipped file, change it, `vehicles FILE`, `design FILE`, `run --vehicle FILE`."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pandas as pd
from click.testing import CliRunner

from hybridauv.cli.main import main
from hybridauv.core.errors import ExitCode

ROOT = Path(__file__).resolve().parents[1]
REMUS = ROOT / "hybridauv/vehicle/data/remus100.toml"


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def stretched_remus(folder: Path) -> Path:
    """REMUS 100 made 20 % longer (its mass and inertia follow from the hull in the torpedo form)."""
    text = REMUS.read_text().replace('name = "remus100"', 'name = "myauv"')
    text, n = re.subn(r"^length = 1\.6 ", "length = 1.92 ", text, flags=re.M)
    assert n == 2  # [vehicle] and [hull]
    path = folder / "myauv.toml"
    path.write_text(text)
    return path


def mass_of(output: str) -> float:
    return float(re.search(r"mass\s+([0-9.e+]+) kg", output).group(1))


def test_own_vehicle_from_a_shipped_copy_to_a_run(tmp_path):
    vehicle = stretched_remus(tmp_path)
    shipped = run(["vehicles", "remus100"])
    checked = run(["vehicles", vehicle])
    assert checked.exit_code == 0, checked.output
    assert "vehicle 'myauv'" in checked.output and "is valid" in checked.output
    assert mass_of(checked.output) > 1.15 * mass_of(shipped.output)  # the longer hull is heavier
    top = float(re.search(r"speed at full thrust ([0-9.]+) m/s", checked.output).group(1))
    assert 1.0 < top < 5.0
    authority = [line for line in checked.output.splitlines() if re.match(r"\s+[0-9.]+ \|", line)]
    assert len(authority) >= 5  # one row per speed
    yaw = [float(line.split("|")[4]) for line in authority]
    assert yaw == sorted(yaw) and yaw[-1] > yaw[1] > 0.0  # fin authority grows with speed

    designed = tmp_path / "controllers"
    r = run(["design", vehicle, "--out", designed])  # no --accept-failures: the design passes its own checks
    assert r.exit_code == 0, r.output
    assert (designed / "design_report.md").read_text().splitlines()[0] == "# Gain design of myauv: every check passed"
    assert {p.name for p in designed.iterdir()} >= {"msc_myauv.toml", "splane_myauv.toml", "pid_myauv.toml"}

    # the shipped scenario's controllers are the built-ins of another vehicle: said, with what to do
    r = run(["run", "fig7_depth_sine", "--vehicle", vehicle, "--out", tmp_path / "refused"])
    assert r.exit_code == ExitCode.BAD_INPUT
    assert "no built-in" in r.stderr and "myauv" in r.stderr and "hybridauv design" in r.stderr

    out = tmp_path / "run"
    r = run(["run", "fig7_depth_sine", "--vehicle", vehicle, "--controller", designed / "msc_myauv.toml",
             "--duration", "60", "--out", out, "--formats", "png"])
    assert r.exit_code == 0, r.output
    log = pd.read_csv(out / "msc_myauv.csv")
    assert log["t"].iloc[-1] == 60.0 and abs(log["u"].iloc[0] - 2.0) < 1e-9  # the scenario's initial state
    assert "myauv.toml" in (out / "report.md").read_text()  # the run names the vehicle it flew
    # the stretched REMUS's designed MSC flies fig7 healthy (the shipped MSC on REMUS 100 banged its rudder)
    assert json.loads((out / "manifest.json").read_text())["health"]["msc_myauv"]["healthy"]


def test_a_typo_in_a_vehicle_file_gets_did_you_mean(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text(REMUS.read_text().replace("cruise_speed = 1.5", "cruise_sped = 1.5"))
    r = run(["vehicles", path])
    assert r.exit_code == ExitCode.BAD_INPUT
    assert "vehicle.cruise_sped" in r.stderr and "did you mean 'cruise_speed'" in r.stderr


def test_relative_paths_in_a_scenario_resolve_beside_it(tmp_path, monkeypatch):
    folder = tmp_path / "mission"
    folder.mkdir()
    (folder / "boat.toml").write_text((ROOT / "hybridauv/vehicle/data/oid1.toml").read_text())
    text = (ROOT / "hybridauv/scenarios/data/fig7_depth_sine.toml").read_text()
    (folder / "sc.toml").write_text(text.replace('vehicle = "oid1"', 'vehicle = "boat.toml"'))
    monkeypatch.chdir(tmp_path)  # not the scenario's folder
    from hybridauv.scenarios.schema import load_scenario

    sc = load_scenario("mission/sc.toml")
    assert Path(sc.scenario.vehicle) == folder / "boat.toml"


def test_sil_runs_the_scenario_on_another_vehicle_with_its_health(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "sil"
    proc = subprocess.run([sys.executable, "-m", "hybridauv.cli.main", "sil", "fig7_depth_sine", "--vehicle",
                           "remus100", "--controller", "msc", "--duration", "15", "--rate", "20", "--out", str(out)],
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    from hybridauv.scenarios.schema import load_scenario

    sc = load_scenario(out / "sil_scenario.toml")  # what both nodes flew
    assert sc.scenario.vehicle == "remus100" and sc.scenario.duration == 15.0
    assert sc.initial.nu[0] == 2.0  # the scenario's initial state, on REMUS 100
    health = json.loads((out / "manifest.json").read_text())["health"]
    assert set(health) == {"msc_sil", "msc_inprocess"}
    sil = pd.read_csv(out / "msc_sil.csv")
    assert sil["t"].iloc[-1] > 14.0 and "cmd_rudder" in sil.columns  # REMUS's actuators, not OID-I's
