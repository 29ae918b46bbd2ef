"""A diverged run: exit 3, an error saying when and how, the experiment folder complete
with the log kept up to the last good sample (issue 9, items 4 and 6)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from click.testing import CliRunner

from hybridauv.cli.main import main
from hybridauv.core.errors import ExitCode

FIG7 = Path(__file__).resolve().parents[1] / "hybridauv/scenarios/data/fig7_depth_sine.toml"


def scenario_with_initial(tmp_path: Path, eta: str, nu: str) -> Path:
    text = FIG7.read_text()
    text = text.replace("eta = [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]", f"eta = {eta}")
    text = text.replace("nu = [2.0, 0.0, 0.0, 0.0, 0.0, 0.0]", f"nu = {nu}")
    path = tmp_path / "start.toml"
    path.write_text(text)
    return path


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_inverted_start_diverges_with_exit_3_and_keeps_the_log(tmp_path):
    sc = scenario_with_initial(tmp_path, "[0.0, 0.0, 5.0, 3.141592653589793, 0.0, 0.0]",
                               "[2.0, 0.0, 0.0, 0.0, 0.0, 0.0]")
    out = tmp_path / "out"
    r = run(["run", sc, "--controller", "msc", "--duration", "60", "--out", out, "--formats", "png"])
    assert r.exit_code == ExitCode.DIVERGED, r.output
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("error: msc:") and "run stopped at t =" in line and "msc.csv" in line
    t_stop = float(line.split("t = ")[1].split(" s")[0])
    log = pd.read_csv(out / "msc.csv")
    assert 0.0 < log["t"].iloc[-1] <= t_stop < 60.0
    assert np.all(np.isfinite(log[["x", "z", "phi", "theta"]].to_numpy()))
    assert "diverged" in (out / "report.md").read_text()
    assert "msc.csv" in json.loads((out / "manifest.json").read_text())["files"]


def test_divergence_in_the_first_control_period_writes_a_complete_folder(tmp_path):
    sc = scenario_with_initial(tmp_path, "[0.0, 0.0, 5.0, 0.0, 0.0, 0.0]", "[2.0, 0.0, 0.0, 0.0, 0.0, 2.9]")
    out = tmp_path / "out"
    r = run(["run", sc, "--controller", "msc", "--duration", "60", "--out", out, "--formats", "png"])
    assert r.exit_code == ExitCode.DIVERGED, r.output
    assert "Traceback" not in r.output and "at least 2 samples" not in r.output
    assert "angular rate" in r.stderr
    files = set(json.loads((out / "manifest.json").read_text())["files"])
    assert {"msc.csv", "msc.parquet", "report.md", "metrics.csv", "claims.csv"} <= files
    assert all((out / f).is_file() for f in files)
    assert len(pd.read_csv(out / "msc.csv")) == 1  # the initial state: the first step already failed
