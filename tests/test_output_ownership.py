"""Results are never mislabelled or lost: a resumed study without its description, two
commands into one folder."""

from __future__ import annotations

import subprocess
import sys

import pytest
from click.testing import CliRunner

from hybridauv.cli.main import main
from hybridauv.core.errors import ConfigError
from hybridauv.studies.execution import SerialExecutor
from hybridauv.studies.montecarlo import STUDY_FILE, make_study, run_study


def test_resume_refuses_parts_it_cannot_check_against_a_study_description(tmp_path):
    study = make_study("fig7_depth_sine", 3, ["mass=normal(0, 2%)"], ["msc"], 10.0)
    out = tmp_path / "mc"
    run_study(study, 2, SerialExecutor(), out, progress=False, batch_size=1)
    (out / STUDY_FILE).unlink()
    other_seed = make_study("fig7_depth_sine", 4, ["mass=normal(0, 2%)"], ["msc"], 10.0)
    with pytest.raises(ConfigError, match=r"no study\.json to check them against"):  # reused under seed 4's label
        run_study(other_seed, 2, SerialExecutor(), out, resume=True, progress=False)
    fresh = run_study(study, 1, SerialExecutor(), tmp_path / "empty", resume=True, progress=False)
    assert fresh.runs_run == 1  # nothing to check: --resume of an empty folder starts the study


def test_a_second_run_into_a_folder_in_use_refuses_and_a_dead_holder_does_not_block(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen(  # a real process holding the folder, as a running `hybridauv run` does
        [sys.executable, "-c", "import sys, time; from pathlib import Path; "
         "from hybridauv.core.checks import lock_output_folder; lock_output_folder(Path(sys.argv[1])); "
         "print('held', flush=True); time.sleep(60)", str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        args = ["run", "fig7_depth_sine", "--controller", "msc", "--duration", "5", "--out", str(out),
                "--formats", "png"]
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 2, result.output
        assert f"another hybridauv command (pid {holder.pid}) is writing there" in result.output
        assert not (out / "msc.csv").exists()
        holder.kill()  # kill -9: the kernel drops its lock; the lock file stays and does not block
        holder.wait(10)
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 0, result.output
        assert (out / "msc.csv").exists()
    finally:
        if holder.poll() is None:
            holder.kill()


def test_what_cannot_be_meant_is_refused_before_any_work(tmp_path):
    from hybridauv.vehicle.forms import vehicle_path

    heavy = tmp_path / "heavy.toml"  # 6.6e9 kg for 6.45 m^3: the mass in g, not kg
    heavy.write_text(vehicle_path("oid1").read_text().replace("mass = 6600.0", "mass = 6.6e9"))
    runner = CliRunner()
    result = runner.invoke(main, ["design", str(heavy), "--out", str(tmp_path / "ctl")])
    assert result.exit_code == 2 and "differ by a factor" in result.output and "buoyancy" in result.output
    assert not list((tmp_path / "ctl").glob("*.toml"))  # nothing written
    from hybridauv.scenarios.schema import scenario_path

    late = tmp_path / "late.toml"  # the file's own run ends before its fault: a --duration quick look may
    late.write_text(scenario_path("fault_bow_plane_stuck").read_text().replace("duration = 600.0", "duration = 100.0", 1)
                    .replace("metrics_start = 150.0", "metrics_start = 50.0", 1))
    result = runner.invoke(main, ["run", str(late), "--controller", "msc", "--out", str(tmp_path / "late")])
    assert result.exit_code == 2 and "faults.0.start = 150 s: at or after the end of the run (duration 100 s)" in \
        result.output, result.output
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    for args in (["design", "oid1", "--out", str(blocker / "sub")], ["sensitivity", "--out", str(blocker / "sub")]):
        result = runner.invoke(main, args)  # at once, not after the computation (or exit 5)
        assert result.exit_code == 2 and "cannot write there" in result.output, (args, result.output)


def test_misleading_messages_name_the_key_the_value_and_what_is_allowed(tmp_path):
    from hybridauv.scenarios.schema import scenario_path

    runner = CliRunner()
    src = scenario_path("fig7_depth_sine").read_text()
    odd = tmp_path / "odd.toml"  # 0.3 s is a multiple of the plant step but does not divide 0.5 s
    odd.write_text(src.replace('name = "fig7_depth_sine"', 'name = "odd"\nsample_dt = 0.3', 1))
    result = runner.invoke(main, ["run", str(odd), "--controller", "msc", "--duration", "5", "--out",
                                  str(tmp_path / "o")])
    assert result.exit_code == 2 and "scenario.sample_dt = 0.3 s must divide the control period 0.5 s" in result.output
    assert "log_every" not in result.output and "0.1, 0.5" in result.output
    lost = tmp_path / "lost.toml"
    lost.write_text(src.replace('vehicle = "oid1"', 'vehicle = "my_oid1.toml"', 1))
    result = runner.invoke(main, ["run", str(lost), "--controller", "msc", "--duration", "5"])
    assert result.exit_code == 2 and f"{tmp_path / 'my_oid1.toml'}: no such file" in result.output  # beside it
    result = runner.invoke(main, ["maneuver", "oid1", "--kind", "turning-circle", "--rudder", "10deg", "--rudder-name",
                                  "propeller_port", "--duration", "50"])
    assert result.exit_code == 2 and "turns with a control surface" in result.output, result.output
    empty = tmp_path / "empty.csv"
    empty.write_text("t,x,y,psi\n")
    result = runner.invoke(main, ["maneuver", "oid1", "--kind", "turning-circle", "--rudder", "10deg", "--duration", "50",
                                  "--compare", str(empty)])
    assert result.exit_code == 2 and "no data rows" in result.output and "Warning" not in result.output
