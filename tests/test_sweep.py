"""speed_sweep: long-format data, claims that the data decide (synthetic records), one real run."""

from __future__ import annotations

import csv
import io
import math

import pytest

from hybridauv.simulation.plant import build_plant
from hybridauv.studies.sweep import SPEEDS, SweepRecord, ballasted, run_one, sweep_claims, sweep_csv, write_sweep
from hybridauv.vehicle.forms import load_vehicle


def _records(msc, splane, metrics=("iae", "overshoot", "iae_distance")):
    out = []
    for law, values in (("msc", msc), ("splane", splane), ("pid", splane)):
        for speed, v in zip(SPEEDS, values):
            for dof in ("depth", "heading"):
                for metric in metrics:
                    # IAE large enough to clear the floors; overshoot as a fraction of the step
                    scale = {"iae": 100.0, "overshoot": 0.2, "iae_distance": 100.0 * speed, "settling_time": 30.0}[metric]
                    out.append(SweepRecord(speed, law, dof, metric, v * scale, "x"))
    return out


def _verdicts(records, u_design=2.0):
    return {c.claim.text: c.verdict for c in sweep_claims(records, u_design)}


def _one(verdicts, *words):
    (hit,) = [v for text, v in verdicts.items() if all(w in text for w in words)]
    return hit


def test_sweep_covers_the_band_and_the_top_speed():
    assert len(SPEEDS) >= 6 and 0.5 < min(SPEEDS) < 0.8 and max(SPEEDS) >= 3.0


def test_claims_follow_the_data():
    flat_msc = [1.0, 1.1, 1.0, 1.05, 1.0, 1.02]
    # fine up to the design speed (2 m/s), worse above it: the paper's one-sided argument
    degrading_above = [1.2, 1.2, 1.2, 1.2, 2.0, 3.0]
    got = _verdicts(_records(flat_msc, degrading_above))
    assert _one(got, "S-plane's depth step degrades", "overshoot") == "confirmed"
    assert _one(got, "S-plane's heading step degrades", "IAE per distance") == "confirmed"
    assert _one(got, "MSC holds its depth step", "overshoot") == "confirmed"
    assert _one(got, "MSC's depth step is better", "(IAE)") == "confirmed"
    # The other way round: a flat S-plane has not degraded (within the tolerance), the MSC has.
    got = _verdicts(_records(degrading_above, flat_msc))
    assert _one(got, "S-plane's depth step degrades", "overshoot") == "indistinguishable"
    assert _one(got, "MSC holds its heading step", "overshoot") == "contradicted"
    assert _one(got, "MSC's heading step is better", "(IAE)") == "contradicted"
    diverged = _records([math.nan] + flat_msc[1:], degrading_above)
    assert _one(_verdicts(diverged), "MSC's depth step is better", "(IAE)") == "not evaluated"


def test_degradation_is_one_sided():
    """A law that is worse at low speed and better above its design speed has not degraded
    (the old max/min spread over speed called it the worse law)."""
    msc = [1.0] * 6
    improving = [3.0, 2.5, 2.0, 1.5, 1.0, 0.8]  # worse at low speed, better above 2 m/s
    got = _verdicts(_records(msc, improving))
    for dof in ("depth", "heading"):
        assert _one(got, f"S-plane's {dof} step degrades", "overshoot") == "contradicted"
    # Within the tolerance is "holds" for the MSC, "indistinguishable" for a claimed degradation.
    got = _verdicts(_records(msc, [1.0, 1.0, 1.0, 1.0, 1.0, 1.02]))
    assert _one(got, "S-plane's depth step degrades", "overshoot") == "indistinguishable"
    assert _one(got, "MSC holds its depth step", "overshoot") == "confirmed"
    assert _one(got, "MSC's depth step is better", "(IAE)") == "indistinguishable"


def test_csv_is_long_format(tmp_path):
    recs = _records([1.0] * 6, [2.0] * 6, metrics=("iae", "overshoot", "iae_distance", "settling_time"))
    rows = list(csv.reader(io.StringIO(sweep_csv(recs))))
    assert rows[0] == ["speed", "controller", "dof", "metric", "value", "unit"]
    assert len(rows) == 1 + len(recs) and float(rows[1][0]) == SPEEDS[0]
    out = write_sweep(tmp_path, recs)
    assert (tmp_path / "speed_sweep" / "sweep.csv").exists() and (tmp_path / "speed_sweep" / "sweep.png").exists()
    # per DOF: degrades / holds x (overshoot, IAE per distance), better at every speed x (IAE, overshoot)
    assert len(out.claims) == 12 and "speed_sweep" in out.section


def test_one_run_of_the_sweep_settles():
    v = load_vehicle("oid1")
    m = run_one(v, build_plant(v), "msc", 2.0, "depth")
    assert all(math.isfinite(x) for x in m.values())
    assert m["settled_error"] <= 0.05 and m["iae"] > 0.0


def test_the_ballast_error_is_a_share_of_the_net_buoyancy_and_judged_at_every_speed():
    v = load_vehicle("oid1")
    env = v.environment

    def net(x):
        return env.rho * env.g * x.rigid_body.displaced_volume - x.rigid_body.mass * env.g

    heavy = ballasted(v, 0.5)
    assert net(heavy) == pytest.approx(0.5 * net(v)) and heavy.rigid_body.mass == v.rigid_body.mass
    recs = _records([1.0] * 6, [1.0] * 6)
    for speed in SPEEDS:
        recs += [SweepRecord(speed, "msc", "depth", "steady_state_error", 0.002, "m"),
                 SweepRecord(speed, "splane", "depth", "steady_state_error", 0.3, "m")]
    got = _verdicts(recs)
    assert _one(got, "ballast error") == "confirmed"
    recs[-1] = SweepRecord(SPEEDS[-1], "splane", "depth", "steady_state_error", 0.005, "m")  # under 1 cm
    assert _one(_verdicts(recs), "ballast error") == "indistinguishable"


def test_the_ballast_hold_runs_on_the_heavier_vehicle():
    v = load_vehicle("oid1")
    m = run_one(v, build_plant(v), "splane", 2.0, "ballast")
    assert set(m) == {"steady_state_error"} and math.isfinite(m["steady_state_error"])


def test_the_sweep_figure_draws_the_band_each_one_sided_claim_judges(tmp_path):
    from hybridauv.analysis.verdicts import RELATIVE_TOLERANCE
    from hybridauv.studies.sweep import plot_sweep, sweep_bands

    flat_msc = [1.0, 1.1, 1.0, 1.05, 1.0, 1.02]
    degrading_above = [1.2, 1.2, 1.2, 1.2, 2.0, 3.0]
    records = _records(flat_msc, degrading_above)
    bands = sweep_bands(records, 2.0)
    assert {(d, m, law) for d, m, law, *_ in bands} == {(d, m, law) for d in ("depth", "heading")
                                                        for m in ("overshoot", "iae_distance")
                                                        for law in ("msc", "splane")}
    verdicts = _verdicts(records)
    seen = set()
    for dof, metric, law, ref, lo, hi in bands:
        assert ref == 2.0  # the sweep's speed nearest the design speed
        value = {r.speed: r.value for r in records if (r.dof, r.metric, r.controller) == (dof, metric, law)}
        mid = value[ref]
        assert math.isclose(0.5 * (lo + hi), mid) and hi - mid >= RELATIVE_TOLERANCE * mid - 1e-12
        above = [value[v] for v in SPEEDS if v > 2.0]
        what = "overshoot" if metric == "overshoot" else "IAE per distance"
        if law == "splane":  # "degrades": confirmed exactly when every point above the design speed is above the band
            verdict = _one(verdicts, f"S-plane's {dof} step degrades", what)
            assert (verdict == "confirmed") == all(v > hi for v in above), (dof, metric, above, hi)
        else:  # "holds": confirmed exactly when none is above the band
            verdict = _one(verdicts, f"MSC holds its {dof} step", what)
            assert (verdict == "confirmed") == all(v <= hi for v in above), (dof, metric, above, hi)
        seen.add(verdict)
    assert seen >= {"confirmed", "contradicted"}  # the data put points on both sides of a band
    assert sweep_bands(records, 5.0) == []  # no speed above the design speed: no one-sided claim, no band
    (png,) = plot_sweep(records, tmp_path / "sweep", ("png",), u_design=2.0)
    assert png.is_file()
