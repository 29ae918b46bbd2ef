"""Controller files: shipped files load, derived gains match the procedure, bad input fails at load."""

from __future__ import annotations

import copy
import math

import pytest

from hybridauv.stack.stack import ControlStack
from hybridauv.control.config import (
    builtin_controllers,
    check_against_vehicle,
    controller_from_mapping,
    controller_path,
    load_controller,
)
from hybridauv.control.gains import (
    derive_pid,
    derive_splane,
    derived_controller_toml,
    equivalent_gains,
    pitch_gains_from_yaw,
)
from hybridauv.core.config import read_toml
from hybridauv.core.errors import ConfigError
from hybridauv.vehicle.params import load_vehicle


@pytest.fixture(scope="module")
def oid1():
    return load_vehicle("oid1")


@pytest.fixture(scope="module")
def msc_data():
    return read_toml(controller_path("msc_oid1"))


def test_builtins_load_and_fit_their_vehicles(oid1):
    from hybridauv.vehicle.params import load_vehicle

    names = builtin_controllers()
    assert {"msc_oid1", "splane_oid1", "pid_oid1", "msc_nps_auv2"} <= set(names)
    for n in names:
        vehicle = load_vehicle(n.split("_", 1)[1])  # <law>_<vehicle>
        cfg = load_controller(n, vehicle=vehicle)
        assert cfg.controller.control_period == 0.5
        ControlStack(vehicle, cfg)


def test_msc_file_has_the_papers_gains():
    c = load_controller("msc_oid1")
    assert c.guidance.mu == -0.025 and (c.switching.u1, c.switching.u2) == (0.5, 0.8)
    assert (c.surge.ks, c.surge.k1, c.surge.k2) == (100, 7.0, 8.0)
    assert (c.heave.ks, c.heave.k1, c.heave.k2, c.heave.g_hat, c.heave.alpha) == (100, 0.5, 2.2, 31, 0.8)
    assert (c.yaw.ks, c.yaw.k1, c.yaw.k2, c.yaw.alpha) == (95, 3.0, 2.0, 5)
    # G_hat3 = 31 % of 2 x 25 kgf is the vehicle's true net buoyancy (B - W = 152 N).
    v = load_vehicle("oid1")
    net = v.environment.rho * v.environment.g * v.rigid_body.displaced_volume - v.rigid_body.mass * v.environment.g
    assert c.heave.g_hat / 100 * c.heave.force_scale == pytest.approx(net, rel=0.01)


def test_pitch_gains_follow_the_procedure(oid1):
    c = load_controller("msc_oid1")
    ma = oid1.added_mass.as_array()
    g = pitch_gains_from_yaw(c.yaw.ks, c.yaw.k1, c.yaw.k2, c.yaw.alpha, c.yaw.force_scale,
                             c.pitch.force_scale, ma[2, 2] - ma[0, 0], c.controller.reference_speed)
    for k in ("ks", "k1", "k2", "alpha"):
        assert getattr(c.pitch, k) == pytest.approx(g[k], rel=1e-3)


@pytest.mark.parametrize("kind", ["splane", "pid"])
def test_shipped_baselines_are_the_derivation(kind):
    shipped = load_controller(f"{kind}_oid1")
    msc = load_controller("msc_oid1")
    derived = derive_splane(msc) if kind == "splane" else derive_pid(msc)
    for dof, vals in derived.items():
        for key, val in vals.items():
            assert getattr(getattr(shipped, dof), key) == pytest.approx(val, rel=1e-5), (dof, key)
    text = derived_controller_toml(controller_path("msc_oid1"), kind)
    assert controller_from_mapping(__import__("tomllib").loads(text)).model_dump() == shipped.model_dump()


def test_baseline_gains_follow_the_procedure():
    # PID linearised at e = 0 gives the MSC's equivalent gains at 2 m/s; the S-plane is the
    # MSC's surface without speed compensation (pitch: same stiffness at 2 m/s).
    msc = load_controller("msc_oid1")
    eq = equivalent_gains(msc)
    sp = load_controller("splane_oid1")
    pid = load_controller("pid_oid1")
    for dof in ("surge", "heave", "pitch", "yaw"):
        assert getattr(pid, dof).kp == pytest.approx(eq[dof]["kp"], rel=1e-5)
        assert getattr(pid, dof).kd == pytest.approx(eq[dof]["kd"], rel=1e-5)
    for dof in ("heave", "yaw"):
        d, m = getattr(sp, dof), getattr(msc, dof)
        assert (d.ks, d.k1, d.k2, d.error_scale, d.rate_scale) == (m.ks, m.k1, m.k2, m.error_scale, m.rate_scale)
    d = sp.pitch
    assert d.ks * d.k1 / (2 * d.error_scale) == pytest.approx(eq["pitch"]["kp"], rel=1e-5)
    assert d.ks * d.k2 / (2 * d.rate_scale) == pytest.approx(eq["pitch"]["kd"], rel=1e-5)
    m = msc.yaw
    c = math.exp(m.alpha * (2.0 / msc.controller.reference_speed) ** 2)
    assert eq["yaw"]["kp"] == pytest.approx(m.ks * c * m.k1 / 2)
    assert eq["heave"]["ki"] > 0 and eq["yaw"]["ki"] == 0.0  # integral only where G_hat != 0


def _bad(data, path, value):
    d = copy.deepcopy(data)
    node = d
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value
    return d


@pytest.mark.parametrize("path, value, words", [
    ("heave.ks", -1.0, ["heave.ks", "-1.0", "greater than or equal to 0"]),
    ("yaw.k1", -3.0, ["yaw.k1", "greater than or equal"]),
    ("surge.accumulation_time", 0.0, ["surge.accumulation_time", "greater than 0"]),
    ("switching.u1", 0.9, ["switching", "u1 (0.9) must be less than u2 (0.8)"]),
    ("switching.u1", 0.8, ["switching", "u1 (0.8) must be less than u2"]),
    ("allocation.pitch", {}, ["allocation", "pitch: no actuator"]),
    ("heave.unknown_gain", 1.0, ["heave.unknown_gain", "unknown key"]),
    ("kind", "lqr", ["kind", "lqr", "must be one of"]),
    ("controller.control_period", -0.5, ["controller.control_period", "greater than 0"]),
])
def test_bad_config_is_rejected_at_load_naming_key_and_rule(msc_data, path, value, words):
    with pytest.raises(ConfigError) as err:
        controller_from_mapping(_bad(msc_data, path, value), "bad.toml")
    msg = str(err.value)
    assert msg.startswith("bad.toml")
    for w in words:
        assert w in msg, msg


@pytest.mark.parametrize("alloc, words", [
    ({"thrusters": ["propeller_port", "no_such_thruster"]}, ["allocation.yaw.thrusters", "no_such_thruster", "no such actuator"]),
    ({"thrusters": ["bow_thruster"]}, ["allocation.yaw.thrusters", "bow_thruster", "cannot act on yaw"]),
    ({"surfaces": ["bow_plane"]}, ["allocation.yaw.surfaces", "bow_plane", "cannot act on yaw"]),
    ({"thrusters": ["rudder"]}, ["allocation.yaw.thrusters", "rudder", "must be listed under 'surfaces'"]),
])
def test_allocation_checked_against_the_vehicle(oid1, msc_data, alloc, words):
    cfg = controller_from_mapping(_bad(msc_data, "allocation.yaw", alloc), "bad.toml")
    with pytest.raises(ConfigError) as err:
        check_against_vehicle(cfg, oid1)
    for w in words:
        assert w in str(err.value), str(err.value)
    with pytest.raises(ConfigError):
        ControlStack(oid1, cfg)  # the stack refuses it before any step


def test_unknown_builtin_names_the_list():
    with pytest.raises(ConfigError, match="msc_oid1"):
        load_controller("no_such_controller")
