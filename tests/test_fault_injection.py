"""Injected faults: validated in scenarios, acting on the plant (force path, actuator motion)
and on the measurement, drawn by Monte Carlo studies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridauv.actuators.models import _actuator_forces, build_actuators
from hybridauv.control.laws import load_controller
from hybridauv.core.errors import ConfigError
from hybridauv.scenarios.schema import load_scenario
from hybridauv.simulation.closed_loop import run_closed_loop
from hybridauv.simulation.faults import (
    BiasFault,
    DegradedFault,
    DropoutFault,
    FreezeFault,
    LossFault,
    NoiseFault,
    StuckFault,
    check_faults,
    fault_tables,
)
from hybridauv.vehicle.forms import load_vehicle


@pytest.fixture(scope="module")
def oid1():
    return load_vehicle("oid1")


@pytest.fixture(scope="module")
def msc(oid1):
    return load_controller("msc_oid1", oid1)


def _run(oid1, msc, faults, duration=60.0, ref=(2.0, 0.0, 7.0), u0=2.0, **kw):
    return run_closed_loop(oid1, msc, ref, duration, eta0=[0, 0, 5.0, 0, 0, 0], nu0=[u0, 0, 0, 0, 0, 0],
                           faults=faults, **kw)


def test_efficiency_scales_each_actuators_force_exactly(oid1):
    act = build_actuators(oid1)
    n = act.kind.shape[0]
    states = np.array([900.0, 700.0, 100.0, -80.0, 0.1, -0.2, 0.15])
    nu_r = np.array([1.6, 0.05, 0.02, 0.0, 0.01, 0.02])
    full = np.zeros(6)
    _actuator_forces(act, states, nu_r, full)
    for j in range(n):
        own, half = np.zeros(6), np.zeros(6)
        eff = np.ones(n)
        eff[j] = 0.0
        _actuator_forces(act, states, nu_r, own, eff)
        own = full - own  # actuator j's own force
        eff[j] = 0.5
        _actuator_forces(act, states, nu_r, half, eff)
        assert np.linalg.norm(own) > 1.0, oid1.actuators[j].name
        assert np.allclose(half, full - 0.5 * own, rtol=1e-12, atol=1e-9)
    none = np.zeros(6)
    _actuator_forces(act, states, nu_r, none, np.zeros(n))
    assert np.all(none == 0.0)


def test_stuck_plane_holds_its_position_while_its_command_moves(oid1, msc):
    log = _run(oid1, msc, [StuckFault(kind="stuck", actuator="bow_plane", start=20.0, end=40.0)])
    t, pos, cmd = log.t, log["bow_plane"], log["cmd_bow_plane"]
    during = (t >= 20.5) & (t < 40.0)
    assert np.ptp(pos[during]) < 1e-12
    assert np.ptp(cmd[during]) > 0.01  # the stack keeps asking (it does not know)
    assert np.all(log["stuck_bow_plane"][during] == 1.0)
    after = t > 45.0
    assert np.max(np.abs(pos[after] - cmd[after])) < 0.05  # freed at end: follows again


def test_stuck_at_a_given_position_drives_the_actuator_there(oid1, msc):
    log = _run(oid1, msc, [StuckFault(kind="stuck", actuator="stern_plane", start=10.0, position=0.1)],
               duration=40.0)
    late = log.t > 20.0
    assert np.allclose(log["stern_plane"][late], 0.1, atol=1e-9)


def test_lost_thruster_runs_down_and_gives_no_force(oid1, msc):
    # Low speed: the tunnel thrusters hold depth; the stern one dies at 10 s.
    log = _run(oid1, msc, [LossFault(kind="loss", actuator="stern_thruster", start=10.0)],
               duration=40.0, ref=(0.3, 0.0, 6.0), u0=0.3)
    t = log.t
    before = (t > 2.0) & (t < 10.0)
    assert np.max(np.abs(log["stern_thruster"][before])) > 5.0
    late = t > 20.0
    assert np.max(np.abs(log["stern_thruster"][late])) < 1e-3
    assert np.max(np.abs(log["cmd_stern_thruster"][late])) > 5.0  # commanded, not delivered
    assert np.all(log["efficiency_stern_thruster"][late] == 0.0)


def test_degraded_propellers_lose_speed(oid1, msc):
    ok = _run(oid1, msc, [BiasFault(kind="bias", channel="x", start=1000.0, bias=0.0)], duration=120.0)
    weak = _run(oid1, msc, [DegradedFault(kind="degraded", actuator=a, start=0.0, efficiency=0.5)
                            for a in ("propeller_port", "propeller_starboard")], duration=120.0)
    # Half the thrust at the same rpm: the speed loop asks for more rpm to hold 2 m/s.
    assert np.mean(weak["propeller_port"][-20:]) > 1.2 * np.mean(ok["propeller_port"][-20:])
    assert np.all(weak["efficiency_propeller_port"] == 0.5)


def test_measurement_faults_act_between_plant_and_stack(oid1, msc):
    faults = [BiasFault(kind="bias", channel="z", start=10.0, end=20.0, bias=0.5),
              FreezeFault(kind="freeze", channel="theta", start=10.0, end=20.0),
              DropoutFault(kind="dropout", channel="u", start=30.0, end=31.0),
              NoiseFault(kind="noise", channel="psi", start=40.0, end=60.0, std=0.02)]
    log = _run(oid1, msc, faults)
    t = log.t[:-1]  # the last state row has no measurement of its own (it comes after the last step)
    log = {k: log[k][:-1] for k in ("meas_z", "z", "meas_theta", "theta", "meas_u", "flags", "meas_psi", "psi")}
    bias = (t >= 10.0) & (t < 20.0)
    assert np.allclose(log["meas_z"][bias] - log["z"][bias], 0.5, atol=1e-12)
    assert np.allclose(log["meas_z"][~bias], log["z"][~bias], atol=1e-12)
    frozen = log["meas_theta"][bias]
    assert np.ptp(frozen) == 0.0 and np.ptp(log["theta"][bias]) > 0.0
    drop = (t >= 30.0) & (t < 31.0)
    assert np.all(np.isnan(log["meas_u"][drop]))
    assert np.all(log["flags"][drop].astype(int) & 1)  # the stack held: measurement invalid
    burst = (t >= 40.0) & (t < 60.0)
    err = log["meas_psi"] - log["psi"]
    assert 0.01 < np.std(err[burst]) < 0.03 and np.all(err[~burst] == 0.0)


def test_noise_bursts_are_seeded(oid1):
    f = [NoiseFault(kind="noise", channel="z", start=0.0, std=0.1)]
    a = fault_tables(f, oid1, 50, 0.5, seed=3).meas_offset
    b = fault_tables(f, oid1, 50, 0.5, seed=3).meas_offset
    c = fault_tables(f, oid1, 50, 0.5, seed=4).meas_offset
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.parametrize("faults, words", [
    ([StuckFault(kind="stuck", actuator="bow_planes", start=1.0)], ["bow_planes", "no such actuator", "bow_plane"]),
    ([StuckFault(kind="stuck", actuator="rudder", start=1.0, position=1.0)], ["position", "outside", "rudder"]),
    ([LossFault(kind="loss", actuator="rudder", start=1.0, end=10.0),
      DegradedFault(kind="degraded", actuator="rudder", start=5.0, efficiency=0.5)], ["overlap", "rudder"]),
])
def test_impossible_faults_are_refused(oid1, faults, words):
    with pytest.raises(ConfigError) as err:
        check_faults(faults, oid1)
    for w in words:
        assert w in str(err.value)


def _scenario_with(tmp_path, text):
    base = (load_scenario("fig7_depth_sine").scenario.model_dump())
    path = tmp_path / "s.toml"
    path.write_text(f'[scenario]\nname = "faulty"\nvehicle = "oid1"\nduration = {base["duration"]}\n'
                    '[references.speed]\nkind = "constant"\nvalue = 2.0\n'
                    '[references.heading]\nkind = "constant"\nvalue = 0.0\n'
                    '[references.depth]\nkind = "constant"\nvalue = 5.0\n' + text)
    return path


def test_scenario_faults_are_validated_with_file_key_and_rule(tmp_path):
    good = _scenario_with(tmp_path, '[[faults]]\nkind = "stuck"\nactuator = "bow_plane"\nstart = 10.0\n'
                                    'position_deg = 5.0\n[[faults]]\nkind = "bias"\nchannel = "psi"\n'
                                    'start = 3.0\nbias_deg = 2.0\n')
    sc = load_scenario(good)
    assert sc.faults[0].position == pytest.approx(math.radians(5.0))
    assert sc.faults[1].bias == pytest.approx(math.radians(2.0))
    for text, words in [
        ('[[faults]]\nkind = "stuck"\nactuator = "bow_plane"\nstart = 10.0\nspeed = 1\n', ["faults.0", "speed", "unknown key"]),
        ('[[faults]]\nkind = "jammed"\nactuator = "bow_plane"\nstart = 10.0\n', ["faults.0", "jammed"]),
        ('[[faults]]\nkind = "loss"\nactuator = "fin"\nstart = 10.0\n', ["faults.0.actuator", "fin", "no such actuator"]),
        ('[[faults]]\nkind = "bias"\nchannel = "z"\nstart = 10.0\nbias_deg = 1.0\n', ["bias_deg", "angle channel"]),
        ('[[faults]]\nkind = "degraded"\nactuator = "rudder"\nstart = 10.0\nend = 5.0\nefficiency = 0.5\n',
         ["faults.0", "end"]),
        ('[[faults]]\nkind = "degraded"\nactuator = "rudder"\nstart = 1.0\nefficiency = 1.5\n', ["efficiency"]),
    ]:
        path = _scenario_with(tmp_path, text)
        with pytest.raises(ConfigError) as err:
            load_scenario(path)
        msg = str(err.value)
        assert str(path) in msg
        for w in words:
            assert w in msg, (w, msg)


def test_monte_carlo_draws_fault_times(tmp_path, oid1):
    from hybridauv.studies.perturbation import check_perturbations, parse_vary

    path = _scenario_with(tmp_path, '[[faults]]\nkind = "stuck"\nactuator = "bow_plane"\nstart = 100.0\nend = 200.0\n')
    sc = load_scenario(path)
    ps = check_perturbations([parse_vary("faults.0.start=uniform(-50, 50)")], oid1, sc)
    cond = ps.apply(oid1, sc, [30.0])
    assert cond.faults[0].start == 130.0 and cond.faults[0].end == 200.0
    assert sc.faults[0].start == 100.0  # the scenario is not touched
    with pytest.raises(ConfigError, match="a fault is not valid"):  # start could pass end
        check_perturbations([parse_vary("faults.0.start=uniform(0, 150)")], oid1, sc)
    with pytest.raises(ConfigError, match="has no faults.1.start"):
        check_perturbations([parse_vary("faults.1.start=uniform(0, 1)")], oid1, sc)


def test_faults_hold_across_the_closed_loops_chunks(oid1, msc):
    """A stuck-where-it-is plane and a frozen channel keep their held values across the
    chunk boundary of the interruptible loop (CHUNK_PLANT_STEPS plant steps)."""
    from hybridauv.core.interrupts import CHUNK_PLANT_STEPS

    boundary = CHUNK_PLANT_STEPS * 0.02  # s
    faults = [StuckFault(kind="stuck", actuator="bow_plane", start=boundary - 100.0),
              FreezeFault(kind="freeze", channel="theta", start=boundary - 100.0)]
    ref = np.column_stack([np.full(2400, 2.0), np.zeros(2400),
                           7.0 + 2.0 * np.sin(2 * np.pi * np.arange(2400) * 0.5 / 300.0)])
    log = run_closed_loop(oid1, msc, ref, boundary + 100.0, eta0=[0, 0, 7.0, 0, 0, 0], nu0=[2.0, 0, 0, 0, 0, 0],
                          faults=faults)
    held = (log.t >= boundary - 99.0) & (log.t < log.t[-1])
    assert np.ptp(log["bow_plane"][held]) < 1e-12 and np.ptp(log["meas_theta"][held]) == 0.0
    assert np.ptp(log["theta"][held]) > 0.0
