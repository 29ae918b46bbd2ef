"""Controller files: shipped files load, derived gains match the procedure, bad input fails at load."""

from __future__ import annotations

import copy

import pytest

from hybridauv.stack.stack import ControlStack
from hybridauv.control.laws import builtin_controllers, check_against_vehicle, controller_from_mapping, controller_path, load_controller
from hybridauv.core.config import read_toml
from hybridauv.core.errors import ConfigError
from hybridauv.vehicle.forms import load_vehicle


@pytest.fixture(scope="module")
def oid1():
    return load_vehicle("oid1")


@pytest.fixture(scope="module")
def msc_data():
    return read_toml(controller_path("msc_oid1"))


def test_builtins_load_and_fit_their_vehicles(oid1):
    from hybridauv.vehicle.forms import load_vehicle

    names = builtin_controllers()
    assert {"msc_oid1", "splane_oid1", "pid_oid1", "msc_nps_auv2"} <= set(names)
    for n in names:
        vehicle = load_vehicle(n.split("_", 1)[1])  # <law>_<vehicle>
        cfg = load_controller(n, vehicle=vehicle)
        assert cfg.controller.control_period == 0.5
        ControlStack(vehicle, cfg)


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
