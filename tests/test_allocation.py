"""Switching function (eq. 2) and thrust distribution (split, pseudo-inverse, saturation)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hybridauv.actuators.models import (
    PROPELLER,
    SURFACE,
    TUNNEL_THRUSTER,
    _actuator_forces,
    build_actuators,
    _effort_to_command,
)
from hybridauv.allocation.distribution import allocate, allocation_masks, _effectiveness_matrix
from hybridauv.allocation.switching import (
    hard_switching_weight,
    switching_weight,
    switching_weight_slope,
)
from hybridauv.control.laws import load_controller
from hybridauv.core.config import validate_mapping
from hybridauv.vehicle.forms import load_vehicle
from hybridauv.vehicle.params import Vehicle

U1, U2 = 0.5, 0.8


# --------------------------------------------------------------------------- eq. 2
def test_switching_weight_ends_and_midpoint():
    assert switching_weight(0.0) == 0.0 and switching_weight(U1) == 0.0
    assert switching_weight(-1.0) == 0.0
    assert switching_weight(U2 + 1e-9) == 1.0 and switching_weight(5.0) == 1.0
    assert switching_weight(0.5 * (U1 + U2)) == pytest.approx(0.5)


def test_switching_weight_is_monotonic_continuous_and_c1():
    u = np.linspace(-0.2, 1.2, 14001)
    eps = switching_weight(u)
    assert np.all(np.diff(eps) >= 0.0)
    assert np.max(np.abs(np.diff(eps))) < 1e-3  # no jump anywhere on a 1e-4 grid
    # Continuous value and first derivative at both ends of the band.
    for end, inside in ((U1, U1 + 1e-7), (U2, U2 - 1e-7)):
        assert switching_weight(inside) == pytest.approx(switching_weight(end), abs=1e-12)
        assert switching_weight_slope(inside) == pytest.approx(0.0, abs=1e-5)
    # The slope is the derivative of eps (finite-difference check inside the band).
    for x in (0.55, 0.65, 0.75):
        fd = (switching_weight(x + 1e-6) - switching_weight(x - 1e-6)) / 2e-6
        assert switching_weight_slope(x) == pytest.approx(fd, rel=1e-5)


def test_hard_switch_and_bad_band():
    assert hard_switching_weight(0.64, 0.65) == 0.0 and hard_switching_weight(0.65, 0.65) == 1.0
    with pytest.raises(ValueError):
        switching_weight(0.6, 0.8, 0.8)


# --------------------------------------------------------------------------- distribution
@pytest.fixture(scope="module")
def oid1():
    v = load_vehicle("oid1")
    cfg = load_controller("msc_oid1")
    act = build_actuators(v)
    thr, srf = allocation_masks(v, cfg.allocation)
    scale = np.ones(6)
    for name, i in (("surge", 0), ("heave", 2), ("pitch", 4), ("yaw", 5)):
        scale[i] = getattr(cfg, name).force_scale
    return v, act, thr, srf, scale


def _nu(u):
    return np.array([u, 0.0, 0.0, 0.0, 0.0, 0.0])


def test_below_u1_no_surface_above_u2_no_tunnel_thruster(oid1):
    v, act, thr, srf, scale = oid1
    demand = np.array([300.0, 0.0, 200.0, 0.0, -150.0, 100.0])
    low = allocate(act, thr, srf, scale, _nu(0.3), demand)
    assert low["eps"] == 0.0
    assert np.all(low["commands"][act.kind == SURFACE] == 0.0)
    high = allocate(act, thr, srf, scale, _nu(2.0), demand)
    assert high["eps"] == 1.0
    assert np.all(high["commands"][act.kind == TUNNEL_THRUSTER] == 0.0)
    # Surge always goes to the propellers.
    assert high["residual"][0] == pytest.approx(0.0, abs=1e-6)


def _feasible_demand(act, thr, srf, u, eps, x_thr):
    """A demand whose thruster share is made by efforts ``x_thr`` (propellers, tunnels)."""
    B = np.zeros((6, act.kind.shape[0]))
    lo, hi = np.zeros(act.kind.shape[0]), np.zeros(act.kind.shape[0])
    _effectiveness_matrix(act, _nu(u), B, lo, hi)
    tau_t = B @ x_thr
    demand = np.zeros(6)
    demand[0] = tau_t[0]
    for i in (2, 4, 5):
        demand[i] = tau_t[i] / (1.0 - eps) if eps < 1.0 else 0.0
    return demand, B, lo, hi


@settings(max_examples=60, deadline=None)
@given(st.sampled_from([0.0, 0.3, 0.55, 0.62, 0.65, 0.7, 0.75]),
       st.lists(st.floats(-0.9, 0.9), min_size=4, max_size=4))
def test_allocation_reproduces_feasible_demand_through_forward_models(oid1, u, frac):
    v, act, thr, srf, scale = oid1
    eps = switching_weight(u)
    n = act.kind.shape[0]
    B = np.zeros((6, n))
    lo, hi = np.zeros(n), np.zeros(n)
    _effectiveness_matrix(act, _nu(u), B, lo, hi)
    # Thruster efforts: propellers (0, 1) and tunnel thrusters (2, 3) inside their limits.
    x = np.zeros(n)
    for j, f in zip(range(4), frac):
        x[j] = (hi[j] if f > 0 else -lo[j]) * f if j < 2 else hi[j] * f
    demand, B, lo, hi = _feasible_demand(act, thr, srf, u, eps, x)
    # The surface share must be feasible too: solve the square plane / rudder systems.
    if eps > 0.0:
        zm = np.linalg.solve(B[np.ix_([2, 4], [4, 5])], eps * demand[[2, 4]])
        rud = eps * demand[5] / B[5, 6]
        assume(np.all(np.abs(zm) <= 0.95 * hi[4:6]) and abs(rud) <= 0.95 * hi[6])
    res = allocate(act, thr, srf, scale, _nu(u), demand)
    cmd = res["commands"]
    assert np.all(cmd >= act.cmd_min) and np.all(cmd <= act.cmd_max)
    # Forward models (actuator states = commands): Z, M, N from all actuators.
    tau = np.zeros(6)
    _actuator_forces(act, cmd, _nu(u), tau)
    x_all = tau[0]
    for i in (2, 4, 5):
        assert tau[i] == pytest.approx(demand[i], abs=1e-6 * scale[i] + 1e-6 * abs(demand[i]))
    # X: the propellers give the surge demand (surface drag is not allocated): compare the
    # propellers' share, all forces minus those with the propellers at zero thrust.
    no_prop = cmd.copy()
    for j in np.flatnonzero(act.kind == PROPELLER):
        no_prop[j] = _effort_to_command(act, j, _nu(u), 0.0)
    _actuator_forces(act, no_prop, _nu(u), tau)
    assert x_all - tau[0] == pytest.approx(demand[0], abs=1e-6 * scale[0])
    assert np.all(np.abs(res["residual"][[0, 2, 4, 5]]) < 1e-6 * scale[[0, 2, 4, 5]])


def test_saturation_is_redistributed_and_the_rest_reported(test_vehicle):
    # Three heave thrusters at x = 2, 0, -2 (100 N each): Z = 250 N, M = -100 N m is
    # feasible (100, 100, 50) but the min-norm solution asks 108 N of the bow one.
    from tests.conftest import make_test_vehicle_dict

    d = make_test_vehicle_dict()
    d["actuators"] = [
        {"name": f"t{k}", "kind": "tunnel_thruster", "position": [x, 0.0, 0.0],
         "direction": [0.0, 0.0, 1.0], "max_thrust": 100.0, "speed_loss": 0.0}
        for k, x in enumerate((2.0, 0.0, -2.0))
    ]
    act = build_actuators(validate_mapping(Vehicle, d, "<3 thrusters>"))
    thr = np.zeros((6, 3))
    thr[2, :] = thr[4, :] = 1.0
    srf = np.zeros((6, 3))
    scale = np.array([1.0, 1.0, 300.0, 1.0, 400.0, 1.0])
    res = allocate(act, thr, srf, scale, _nu(0.0), np.array([0, 0, 250.0, 0, -100.0, 0]))
    np.testing.assert_allclose(res["efforts"], [100.0, 100.0, 50.0], atol=1e-3)
    assert np.all(np.abs(res["residual"]) < 1e-3)
    # Beyond the authority: every thruster at its limit, the rest reported.
    res = allocate(act, thr, srf, scale, _nu(0.0), np.array([0, 0, 400.0, 0, 0.0, 0]))
    np.testing.assert_allclose(res["efforts"], [100.0, 100.0, 100.0], atol=1e-6)
    assert res["residual"][2] == pytest.approx(100.0, abs=1e-6)


def test_balanced_sharing_between_equal_actuators(oid1):
    v, act, thr, srf, scale = oid1
    res = allocate(act, thr, srf, scale, _nu(0.3), np.array([400.0, 0, 0, 0, 0, 0]))
    e = res["efforts"]
    deduction = v.actuators[0].thrust_deduction
    assert e[0] == pytest.approx(e[1]) and e[0] == pytest.approx(200.0 / (1 - deduction), rel=1e-6)
    assert math.isclose(res["residual"][5], 0.0, abs_tol=1e-9)
