"""The studies' experiments on lanes of the batched kernel (scenarios.runner.run_variants):
every lane's run, metrics and verdicts equal the same variant run alone (issue 20, item 2)."""

from __future__ import annotations

import math

import numpy as np

from hybridauv.analysis.report import claims_for_variants, evaluate_claims, run_metrics
from hybridauv.scenarios.runner import prepare, run_scenario, run_variant, run_variants
from hybridauv.scenarios.schema import load_scenario
from hybridauv.simulation.plant import build_plant
from hybridauv.studies.sensitivity import claim_verdicts
from hybridauv.studies.vehicle_family import draw_family, load_family, sampled_vehicle

SCENARIOS = ("fig1_switching_energy", "fig7_depth_sine")
DURATION = 30.0


def _close(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))


def _scaled_gains(cfg, factor: float):
    """``cfg`` with every DOF's sliding-surface / proportional scale multiplied (other gains)."""
    data = cfg.model_dump()
    for dof in ("heave", "pitch", "yaw"):
        for key in ("ks", "kp"):
            if key in data[dof]:
                data[dof][key] = data[dof][key] * factor
    out = type(cfg).model_validate(data)
    out._source = f"{cfg.source} x{factor:g}"
    return out


def test_lanes_of_mixed_experiments_vehicles_and_gains_equal_each_run_alone():
    family = load_family()
    other = sampled_vehicle(draw_family(family, 1, 3)[0], family.calibrate_surge_drag, "vehicle 0")
    runs, pairs = [], []
    for name in SCENARIOS:
        sc = load_scenario(name).with_duration(DURATION)
        named, configs, duration = prepare(sc)
        for flown in (named, other):
            plant = build_plant(flown)
            for variant, cfg in configs:
                runs.append((sc, flown, variant, cfg, duration, plant))
        variant, cfg = configs[0]
        pairs.append((len(runs) - 2 * len(configs), len(runs)))  # the nominal run, the same with other gains
        runs.append((sc, named, variant, _scaled_gains(cfg, 1.5), duration, build_plant(named)))
    lanes = run_variants(runs)
    assert len(lanes) == len(runs)
    for run, lane in zip(runs, lanes):
        alone = run_variant(*run)
        assert (lane.scenario, lane.label, lane.diverged) == (alone.scenario, alone.label, alone.diverged)
        assert lane.log.signals.keys() == alone.log.signals.keys()
        for key, values in alone.log.signals.items():
            np.testing.assert_allclose(lane.log.signals[key], values, rtol=1e-9, atol=1e-12, err_msg=key)
        sc = run[0]
        got = {(r.variant, r.dof, r.metric): r.value for r in run_metrics(sc, [lane])}
        want = {(r.variant, r.dof, r.metric): r.value for r in run_metrics(sc, [alone])}
        assert got.keys() == want.keys() and len(want) > 10
        assert all(_close(got[k], v) for k, v in want.items()), [k for k, v in want.items() if not _close(got[k], v)]
    # Lanes of one kernel call stay apart: other gains, another run.
    for nominal, scaled in pairs:
        assert runs[nominal][2] is runs[scaled][2]
        assert not np.allclose(lanes[nominal].log.signals["z"], lanes[scaled].log.signals["z"], rtol=1e-6, atol=1e-9)


def test_the_sensitivity_studys_verdicts_on_lanes_are_the_run_by_run_verdicts():
    scenarios = [load_scenario(n).with_duration(DURATION) for n in SCENARIOS]
    on_lanes = claim_verdicts(scenarios, None)
    one_by_one = {}
    for sc in scenarios:
        results = run_scenario(sc)
        rows = run_metrics(sc, results)
        scoped = sc.model_copy(update={"claims": claims_for_variants(sc, {r.label for r in results})})
        diverged = {r.label: r.diverged for r in results if r.diverged}
        for c in evaluate_claims(scoped, rows, diverged, {r.label: r.config for r in results}):
            one_by_one[(sc.name, c.claim.text)] = c.verdict
    assert on_lanes == one_by_one and len(one_by_one) >= 5
