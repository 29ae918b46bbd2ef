"""speed_sweep: long-format data, claims that the data decide (synthetic records), one real run."""

from __future__ import annotations

import csv
import io
import math

import pytest

from hybridauv.simulation.plant import build_plant
from hybridauv.studies.sweep import SPEEDS, SweepRecord, run_one, sweep_claims, sweep_csv, write_sweep
from hybridauv.vehicle.forms import load_vehicle


def _records(msc, splane):
    out = []
    for law, values in (("msc", msc), ("splane", splane), ("pid", splane)):
        for speed, v in zip(SPEEDS, values):
            for dof in ("depth", "heading"):
                out.append(SweepRecord(speed, law, dof, "iae", v, "m s"))
    return out


def test_sweep_covers_the_band_and_the_top_speed():
    assert len(SPEEDS) >= 6 and 0.5 < min(SPEEDS) < 0.8 and max(SPEEDS) >= 3.0


def test_claims_follow_the_data():
    flat_msc = [1.0, 1.1, 1.0, 1.05, 1.0, 1.1]
    degrading = [3.0, 2.0, 1.2, 1.2, 2.0, 3.0]
    got = {(c.claim.dof, i % 3): c.verdict for i, c in enumerate(sweep_claims(_records(flat_msc, degrading)))}
    assert got[("depth", 0)] == "confirmed"  # the MSC's spread is smaller
    assert got[("depth", 1)] == "confirmed"  # and it is better at every speed
    assert got[("depth", 2)] == "confirmed"  # the S-plane degrades at both ends
    # The other way round, the same claims are refuted.
    got = {(c.claim.dof, i % 3): c.verdict for i, c in enumerate(sweep_claims(_records(degrading, flat_msc)))}
    assert got[("heading", 0)] == "not confirmed" and got[("heading", 2)] == "not confirmed"
    assert got[("heading", 1)] == "not confirmed"  # worse at every speed
    diverged = _records([math.nan] + flat_msc[1:], degrading)
    assert sweep_claims(diverged)[0].verdict == "not evaluated"


def test_csv_is_long_format(tmp_path):
    recs = _records([1.0] * 6, [2.0] * 6)
    rows = list(csv.reader(io.StringIO(sweep_csv(recs))))
    assert rows[0] == ["speed", "controller", "dof", "metric", "value", "unit"]
    assert len(rows) == 1 + len(recs) and float(rows[1][0]) == SPEEDS[0]
    out = write_sweep(tmp_path, recs)
    assert (tmp_path / "speed_sweep" / "sweep.csv").exists() and (tmp_path / "speed_sweep" / "sweep.png").exists()
    assert len(out.claims) == 6 and "speed_sweep" in out.section


def test_one_run_of_the_sweep_settles():
    v = load_vehicle("oid1")
    m = run_one(v, build_plant(v), "msc", 2.0, "depth")
    assert all(math.isfinite(x) for x in m.values())
    assert m["settled_error"] <= 0.05 and m["iae"] > 0.0
