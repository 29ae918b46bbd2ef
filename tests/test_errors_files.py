"""Files: atomic writes honour the umask, a failed write leaves nothing outside the
manifest, and damaged study parts on --resume are found and recomputed (issue 9, items 3, 6)."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pandas as pd
import pytest

from hybridauv.analysis import outputs
from hybridauv.analysis.outputs import Timings, write_experiment
from hybridauv.scenarios.runner import run_scenario
from hybridauv.scenarios.schema import load_scenario
from hybridauv.core import files
from hybridauv.core.files import atomic_write, atomic_write_text, write_batch
from hybridauv.studies.execution import SerialExecutor
from hybridauv.studies.montecarlo import make_study, run_study

SHORT = 10.0


@pytest.fixture
def umask():
    def set_mask(mask):
        old = os.umask(mask)
        masks.append(old)
        return mask

    masks = []
    yield set_mask
    for m in reversed(masks):
        os.umask(m)


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_atomic_write_gives_the_mode_of_the_umask(tmp_path, umask, mask, mode):
    umask(mask)
    path = atomic_write_text(tmp_path / "a.txt", "x\n")
    assert stat.S_IMODE(path.stat().st_mode) == mode
    assert path.read_text() == "x\n"


def test_a_failing_writer_leaves_the_old_file_and_no_temporary(tmp_path):
    target = atomic_write_text(tmp_path / "a.txt", "old\n")

    def fail(tmp):
        with open(tmp, "w") as fh:
            fh.write("half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError):
        atomic_write(target, fail)
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_a_batch_puts_its_files_in_place_at_its_end_each_fsynced_and_each_folder_once(tmp_path, monkeypatch):
    old = atomic_write_text(tmp_path / "a" / "x.txt", "old\n")
    synced = []
    real = files._fsync_path
    monkeypatch.setattr(files, "_fsync_path", lambda path, directory=False: (synced.append((str(path), directory)),
                                                                             real(path, directory))[1])
    with write_batch():
        for folder in ("a", "b"):
            for k in range(3):
                atomic_write_text(tmp_path / folder / f"{k}.txt", f"{folder}{k}\n")
        atomic_write_text(old, "new\n")
        with write_batch():  # nested: the outer batch puts it in place
            atomic_write_text(tmp_path / "a" / "inner.txt", "inner\n")
        assert old.read_text() == "old\n" and not (tmp_path / "b" / "0.txt").exists()
        assert synced == []
    assert old.read_text() == "new\n" and (tmp_path / "a" / "inner.txt").read_text() == "inner\n"
    assert [(tmp_path / f / f"{k}.txt").read_text() for f in "ab" for k in range(3)] == \
        [f"{f}{k}\n" for f in "ab" for k in range(3)]
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["0.txt", "1.txt", "2.txt", "inner.txt", "x.txt"]
    files_synced = [p for p, d in synced if not d]
    assert len(files_synced) == 8 and all(os.path.basename(p).startswith(".") for p in files_synced)
    assert sorted(p for p, d in synced if d) == [str(tmp_path / "a"), str(tmp_path / "b")]


def test_an_exception_in_a_batch_puts_none_of_its_files_in_place_and_leaves_no_temporary(tmp_path):
    old = atomic_write_text(tmp_path / "x.txt", "old\n")
    with pytest.raises(KeyboardInterrupt):
        with write_batch():
            atomic_write_text(tmp_path / "new.txt", "new\n")
            atomic_write_text(old, "half of a run\n")
            raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.txt"]
    assert old.read_text() == "old\n"
    atomic_write_text(tmp_path / "after.txt", "y\n")  # outside a batch again: in place at once
    assert (tmp_path / "after.txt").read_text() == "y\n"


@pytest.fixture(scope="module")
def short_run():
    sc = load_scenario("fig7_depth_sine").with_duration(SHORT)
    sc = sc.model_copy(update={"variants": sc.variants[:2], "claims": ()})
    return sc, run_scenario(sc)


def test_a_failed_experiment_write_leaves_no_file_outside_the_manifest(tmp_path, short_run, monkeypatch):
    sc, results = short_run
    folder = tmp_path / "exp"
    first = write_experiment(sc, results, folder, Timings(), ("png",))
    assert first.files

    def full_disk(*args, **kwargs):  # the figure writer fails after the data files were written
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(outputs, "plot_experiment", full_disk)
    with pytest.raises(OSError):
        write_experiment(sc, results, folder, Timings(), ("png",))
    manifest = json.loads((folder / "manifest.json").read_text())
    on_disk = {p.name for p in folder.iterdir()} - {"manifest.json"}
    assert on_disk == set(manifest["files"])
    assert "incomplete" in manifest and "No space left" in manifest["incomplete"]
    assert not any(n.endswith(".csv") and n[:-4] in {r.label for r in results} for n in on_disk)


def _study(tmp_path):
    study = make_study("fig7_depth_sine", 3, ["mass=normal(0, 2%)"], ["msc"], SHORT)
    full = run_study(study, 4, SerialExecutor(), tmp_path / "full", progress=False, batch_size=2).table
    out = tmp_path / "part"
    run_study(study, 4, SerialExecutor(), out, progress=False, batch_size=2)
    return study, full, out


@pytest.mark.parametrize("damage", ["truncate parquet", "garbage parquet", "truncate npz", "garbage npz"])
def test_damaged_part_on_resume_is_named_and_recomputed(tmp_path, capsys, damage):
    study, full, out = _study(tmp_path)
    parts = sorted((out / "parts").glob("part-*.parquet"))
    target = parts[0] if "parquet" in damage else parts[0].with_name(parts[0].name[:-8] + ".traj.npz")
    data = target.read_bytes()
    target.write_bytes(data[: len(data) // 2] if damage.startswith("truncate") else b"\x00garbage" * 50)
    again = run_study(study, 4, SerialExecutor(), out, resume=True, progress=False, batch_size=2)
    err = capsys.readouterr().err
    assert "damaged part" in err and target.name in err
    assert again.runs_done_before == 2 and again.runs_run == 2
    pd.testing.assert_frame_equal(again.table, full, check_exact=True)
    from hybridauv.studies.montecarlo import StudyStore

    traj = StudyStore(out).read_trajectories(study, again.table)
    assert all(np.all(np.isfinite(v)) for v in traj.values())
