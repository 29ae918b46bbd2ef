"""Onboard fault detection: stuck and dead actuators from their feedback within the stated
time, no alarm over a fault-free noisy fig. 7 run, measurement plausibility, declarations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridauv.detection.monitor import (
    CHANNEL_FROZEN,
    CHANNEL_JUMP,
    CHANNEL_MISSING,
    CHANNELS,
    DetectionConfig,
    Detector,
    _lag_advance,
)
from hybridauv.scenarios.runner import run_scenario, sensor_noise
from hybridauv.scenarios.schema import Noise, load_scenario
from hybridauv.simulation.faults import BiasFault, DegradedFault, FreezeFault, LossFault
from hybridauv.vehicle.forms import load_vehicle

OID1 = load_vehicle("oid1")
#: Sensor noise of the "fig. 7 with noise" runs (standard deviations).
NOISE = Noise(position=0.1, depth=0.05, attitude=math.radians(0.2), velocity=0.02, rate=math.radians(0.1))


def _replay(scenario, label="msc_unaware", detector=None):
    """Run ``scenario`` (unaware stack) and feed its log to a detector, step by step.

    Feedback is the plant's actuator state at each control instant; the measurement is
    what the stack received. Returns (detector, final state, outputs per step, log).
    """
    result = run_scenario(scenario, labels=[label])[0]
    assert result.diverged is None
    log = result.log
    det = detector or Detector(OID1)
    names = det.actuator_names
    n = len(log.t) - 1
    if "meas_z" in log.signals:
        meas = np.column_stack([log[f"meas_{c}"] for c in CHANNELS])
    else:
        meas = np.column_stack([log[c] for c in CHANNELS]) + np.vstack([sensor_noise(scenario, n), np.zeros((1, 12))])
    fb = np.column_stack([log[a] for a in names])
    cmd = np.column_stack([log[f"cmd_{a}"] for a in names])
    state = det.reset()
    outs = []
    for k in range(n):
        sent = cmd[k - 1] if k > 0 else np.zeros(len(names))
        state, out = det.step(state, log.t[k], sent, fb[k], meas[k])
        outs.append(out)
    return det, state, outs, log


def _sustained_departure_time(det, log, j, t_fault):
    """First control instant after ``t_fault`` by which the nominal model of actuator j,
    driven by the logged commands, has been further than the threshold from where the
    actuator stuck for the persistence time without a break (the stated detection time)."""
    a = det.arrays
    t = log.t
    k0 = int(np.searchsorted(t, t_fault - 1e-9))
    stuck = log[det.actuator_names[j]][k0]
    model = stuck
    cmd = log[f"cmd_{det.actuator_names[j]}"]
    since = None
    for k in range(k0 + 1, len(t)):
        model = _lag_advance(model, cmd[k - 1], a.time_constant[j], a.rate_limit[j], t[k] - t[k - 1])
        if abs(model - stuck) > a.threshold[j]:
            since = t[k - 1] if since is None else since
            if t[k] - since >= a.persistence - 1e-9:
                return t[k]
        else:
            since = None
    return math.inf


def test_no_alarm_over_a_fault_free_fig7_run_with_noise():
    sc = load_scenario("fig7_depth_sine").model_copy(update={"noise": NOISE})
    for label in ("msc", "pid", "splane"):  # fig. 7's own variants
        det, state, outs, _ = _replay(sc, label)
        last = outs[-1]
        assert last["flagged"] == [], (label, last["detected_at"])
        assert all(v == 0 for v in last["channels"].values()), (label, last["channels"])
        assert all(h == 1.0 for h in last["health"].values())


def test_a_stuck_bow_plane_is_flagged_within_the_stated_time():
    sc = load_scenario("fault_bow_plane_stuck").model_copy(update={"noise": NOISE})
    det, state, outs, log = _replay(sc)
    j = det.actuator_names.index("bow_plane")
    t_fault = sc.faults[0].start
    t_detect = outs[-1]["detected_at"]["bow_plane"]
    period = log.t[1] - log.t[0]
    bound = _sustained_departure_time(det, log, j, t_fault) + period
    assert t_fault < t_detect <= bound
    assert t_detect - t_fault < 30.0  # on fig. 7 the bow plane moves enough to show it soon
    assert outs[-1]["flagged"] == ["bow_plane"]  # and nothing else
    assert outs[-1]["health"]["bow_plane"] == 0.0
    assert outs[-1]["stuck"]["bow_plane"] == pytest.approx(log["bow_plane"][-1])
    # No flag before the fault.
    k_fault = int(np.searchsorted(log.t, t_fault))
    assert all(o["flagged"] == [] for o in outs[:k_fault])


def test_a_dead_thruster_is_flagged_a_degraded_one_is_not():
    sc = load_scenario("fault_stern_thruster_loss").model_copy(update={"noise": NOISE})
    det, _, outs, log = _replay(sc)
    t_detect = outs[-1]["detected_at"]["stern_thruster"]
    assert sc.faults[0].start < t_detect < sc.faults[0].start + 10.0
    assert outs[-1]["flagged"] == ["stern_thruster"]
    # A degraded propeller keeps its rpm feedback: nothing in it shows the fault (stated).
    weak = load_scenario("fig7_depth_sine").model_copy(update={"variants": sc.variants,
        "noise": NOISE, "faults": (DegradedFault(kind="degraded", actuator="propeller_port", start=100.0,
                                                 efficiency=0.5),)})
    _, _, outs, _ = _replay(weak)
    assert outs[-1]["flagged"] == []


def test_measurement_plausibility():
    sc = load_scenario("fig7_depth_sine").with_duration(200.0).model_copy(update={
        "noise": NOISE, "variants": load_scenario("fault_bow_plane_stuck").variants,
        "faults": (FreezeFault(kind="freeze", channel="z", start=50.0),
                   BiasFault(kind="bias", channel="theta", start=80.0, bias=math.radians(10.0)),
                   LossFault(kind="loss", actuator="rudder", start=190.0))})
    det, _, outs, _ = _replay(sc)
    at = outs[-1]["channel_detected_at"]
    assert outs[-1]["channels"]["z"] & CHANNEL_FROZEN
    assert 50.0 < at["z"] <= 50.0 + det.config.freeze_steps * 0.5 + 0.5
    assert outs[-1]["channels"]["theta"] & CHANNEL_JUMP and at["theta"] == pytest.approx(80.0)
    others = [c for c in CHANNELS if c not in ("z", "theta")]
    assert all(outs[-1]["channels"][c] == 0 for c in others)
    assert outs[-1]["flagged"] == []  # a lost rudder still turns with its servo: its feedback shows nothing


def test_missing_channels_and_feedback():
    det = Detector(OID1)
    s = det.reset()
    meas = np.zeros(12)
    meas[6] = 2.0
    n = len(det.actuator_names)
    s, out = det.step(s, 0.0, np.zeros(n), None, meas)
    meas2 = meas.copy()
    meas2[2] = np.nan
    s, out = det.step(s, 0.5, np.zeros(n), None, meas2)
    assert out["channels"]["z"] == CHANNEL_MISSING and out["flagged"] == []
    with pytest.raises(ValueError, match="feedback"):
        det.step(s, 1.0, np.zeros(n), np.zeros(n + 1), meas)


def test_declared_faults_and_clear():
    det = Detector(OID1)
    n = len(det.actuator_names)
    s = det.reset()
    s = det.declare(s, "rudder", "stuck", 0.1)
    s = det.declare(s, "propeller_port", "loss")
    s = det.declare(s, "stern_plane", "degraded", 0.4)
    s, out = det.step(s, 0.0, np.zeros(n), np.zeros(n), np.zeros(12))
    assert out["health"]["rudder"] == 0.0 and out["stuck"]["rudder"] == 0.1
    assert out["health"]["propeller_port"] == 0.0 and math.isnan(out["stuck"]["propeller_port"])
    assert out["health"]["stern_plane"] == 0.4
    s = det.clear(s, "rudder")
    s, out = det.step(s, 0.5, np.zeros(n), np.zeros(n), np.zeros(12))
    assert out["health"]["rudder"] == 1.0
    with pytest.raises(ValueError, match="no actuator 'fin'"):
        det.declare(s, "fin", "loss")
    with pytest.raises(ValueError, match="efficiency"):
        det.declare(s, "rudder", "degraded", 1.5)


def test_lag_model_matches_the_plant_actuator():
    # The closed form against a fine Euler integration of the plant's lag with rate limit.
    for a0, c, T, rate in ((0.0, 0.4, 0.3, 0.26), (100.0, -200.0, 0.5, 500.0), (0.1, 0.12, 0.3, 0.26)):
        a, h = a0, 1e-5
        for _ in range(int(0.5 / h)):
            a += h * min(max((c - a) / T, -rate), rate)
        assert _lag_advance(a0, c, T, rate, 0.5) == pytest.approx(a, abs=1e-4 * max(1.0, abs(c)))


def test_thresholds_are_validated():
    from hybridauv.core.config import validate_mapping
    from hybridauv.core.errors import ConfigError

    with pytest.raises(ConfigError, match="actuator_threshold"):
        validate_mapping(DetectionConfig, {"actuator_threshold": 0.0}, "detection")
    with pytest.raises(ConfigError, match="unknown key"):
        validate_mapping(DetectionConfig, {"threshold": 0.1}, "detection")
