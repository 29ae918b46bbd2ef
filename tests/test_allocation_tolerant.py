"""Fault-tolerant distribution: health mask, stuck actuators as known disturbances,
priority when saturated, residual and uncontrollable DOFs (pure functions)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridauv.actuators.models import build_actuators
from hybridauv.allocation.distribution import allocate, allocation_masks, _effectiveness_matrix
from hybridauv.allocation.switching import switching_weight
from hybridauv.allocation.tolerant import allocate_tolerant
from hybridauv.control.laws import load_controller
from hybridauv.vehicle.forms import load_vehicle

OID1 = load_vehicle("oid1")
CFG = load_controller("msc_oid1", OID1)
ACT = build_actuators(OID1)
THR, SRF = allocation_masks(OID1, CFG.allocation)
SCALE = np.array([CFG.surge.force_scale, 1.0, CFG.heave.force_scale, 1.0, CFG.pitch.force_scale,
                  CFG.yaw.force_scale])
NAMES = [a.name for a in OID1.actuators]
N = len(NAMES)
CONTROLLED = [0, 2, 4, 5]


def _nu(u):
    return np.array([u, 0.0, 0.0, 0.0, 0.0, 0.0])


def _B(u):
    B, lo, hi = np.zeros((6, N)), np.zeros(N), np.zeros(N)
    _effectiveness_matrix(ACT, _nu(u), B, lo, hi)
    return B, lo, hi


@pytest.mark.parametrize("lost", range(N), ids=NAMES)
@pytest.mark.parametrize("u", [0.3, 2.0])
def test_each_single_loss_still_meets_feasible_demands_exactly(lost, u):
    """A demand built from random efforts of the usable actuators is met exactly.

    At 0.3 m/s eps = 0 (thrusters only), at 2 m/s eps = 1 (surfaces, and the propellers
    for surge). A lone propeller's yaw moment is part of what it gives; the rudder takes
    the rest of the yaw demand.
    """
    rng = np.random.default_rng(100 + lost)
    health = np.ones(N)
    health[lost] = 0.0
    eps = switching_weight(u)
    B, lo, hi = _B(u)
    props = [j for j in np.flatnonzero(THR[0] > 0) if j != lost]
    for _ in range(20):
        x = np.zeros(N)
        for j in range(N):
            serves = SRF[:, j].any() if eps == 1.0 else THR[:, j].any()
            if j != lost and serves:
                x[j] = rng.uniform(0.4 * lo[j], 0.4 * hi[j])
        for j in props:
            x[j] = rng.uniform(0.0, 0.4 * hi[j])
        if eps == 1.0 and len(props) == 2:
            x[props[1]] = x[props[0]]  # both propellers: surge only (yaw is the rudder's share)
        d = B @ x
        demand = np.zeros(6)
        demand[CONTROLLED] = d[CONTROLLED]
        r = allocate_tolerant(ACT, THR, SRF, SCALE, _nu(u), demand, eps, health=health)
        assert r["efforts"][lost] == 0.0
        assert np.all(r["efforts"] >= lo - 1e-12) and np.all(r["efforts"] <= hi + 1e-12)
        err = np.abs(r["residual"][CONTROLLED]) / SCALE[CONTROLLED]
        assert np.all(err < 1e-6), (NAMES[lost], u, r["residual"], demand)


def test_healthy_feasible_demand_is_the_plain_distribution():
    rng = np.random.default_rng(1)
    for u in (0.3, 0.65, 2.0):
        demand = np.array([300.0, 0.0, 60.0, 0.0, -120.0, 50.0]) * rng.uniform(0.2, 1.0, 6)
        eps = switching_weight(u)
        plain = allocate(ACT, THR, SRF, SCALE, _nu(u), demand)
        tol = allocate_tolerant(ACT, THR, SRF, SCALE, _nu(u), demand, eps)
        assert np.allclose(plain["efforts"], tol["efforts"], rtol=1e-9, atol=1e-12)
        assert not tol["uncontrollable"].any()


def test_a_stuck_plane_is_cancelled_as_a_known_disturbance():
    u = 2.0
    B, lo, hi = _B(u)
    bow, stern = NAMES.index("bow_plane"), NAMES.index("stern_plane")
    stuck = np.full(N, np.nan)
    stuck[bow] = 0.12
    health = np.ones(N)
    health[bow] = 0.0
    # A demand the stern plane can give on top of the stuck bow plane's force.
    demand = np.zeros(6)
    demand[[2, 4]] = (B[:, bow] * 0.12 + B[:, stern] * -0.05)[[2, 4]]
    r = allocate_tolerant(ACT, THR, SRF, SCALE, _nu(u), demand, 1.0, health=health, stuck=stuck)
    assert r["efforts"][bow] == 0.12
    assert r["efforts"][stern] == pytest.approx(-0.05, rel=1e-6)
    assert np.all(np.abs(r["residual"][[2, 4]]) < 1e-6 * SCALE[[2, 4]])


def test_every_actuator_of_a_dof_lost_flags_it_and_holds_the_others():
    u = 2.0
    health = np.ones(N)
    health[NAMES.index("rudder")] = 0.0
    for j in np.flatnonzero(THR[5] > 0):  # the propellers serve yaw too: lose them as well
        health[j] = 0.0
    demand = np.array([0.0, 0.0, 50.0, 0.0, -100.0, 80.0])
    r = allocate_tolerant(ACT, THR, SRF, SCALE, _nu(u), demand, 1.0, health=health)
    assert r["uncontrollable"][5] and r["uncontrollable"][0]
    assert not r["uncontrollable"][2] and not r["uncontrollable"][4]
    assert r["residual"][5] == pytest.approx(80.0)
    assert np.all(np.abs(r["residual"][[2, 4]]) < 1e-6 * SCALE[[2, 4]])  # heave and pitch still met


@settings(max_examples=150, deadline=None)
@given(mask=st.lists(st.sampled_from([0.0, 0.3, 1.0]), min_size=N, max_size=N),
       stuck=st.lists(st.one_of(st.none(), st.floats(-1.0, 1.0)), min_size=N, max_size=N),
       demand=st.lists(st.floats(-1e5, 1e5), min_size=6, max_size=6),
       u=st.floats(0.0, 3.6))
def test_bounded_and_finite_for_any_mask(mask, stuck, demand, u):
    B, lo, hi = _B(u)
    st_eff = np.array([np.nan if s is None else lo[j] + (s + 1.0) / 2.0 * (hi[j] - lo[j])
                       for j, s in enumerate(stuck)])
    r = allocate_tolerant(ACT, THR, SRF, SCALE, _nu(u), np.array(demand), switching_weight(u),
                          health=np.array(mask), stuck=st_eff)
    e = r["efforts"]
    assert np.all(np.isfinite(e)) and np.all(np.isfinite(r["residual"]))
    assert np.all(e >= lo - 1e-9) and np.all(e <= hi + 1e-9)
    for j in range(N):
        if np.isfinite(st_eff[j]):
            assert e[j] == min(max(st_eff[j], lo[j]), hi[j])
        elif mask[j] == 0.0:
            assert e[j] == 0.0
    for i in CONTROLLED:  # a DOF with a usable actuator assigned is not flagged
        usable = any((THR[i, j] or SRF[i, j]) and mask[j] > 0 and not np.isfinite(st_eff[j]) for j in range(N))
        assert r["uncontrollable"][i] == (not usable)


@settings(max_examples=200, deadline=None)
@given(z=st.floats(-5e4, 5e4), m=st.floats(-5e4, 5e4), u=st.floats(0.9, 3.6),
       bow_ok=st.booleans(), order=st.permutations([2, 4]))
def test_priority_never_reverses_a_higher_dofs_force(z, m, u, bow_ok, order):
    health = np.ones(N)
    if not bow_ok:
        health[NAMES.index("bow_plane")] = 0.0
    demand = np.array([0.0, 0.0, z, 0.0, m, 0.0])
    priority = np.array(list(order) + [5])
    r = allocate_tolerant(ACT, THR, SRF, SCALE, _nu(u), demand, 1.0, health=health, surface_priority=priority)
    top = order[0]
    got = r["achieved"][top]
    assert demand[top] * got >= -1e-9 * SCALE[top], (demand, r["achieved"])
    # never worse than nothing (up to the 1e-6 of a force scale the passes may trade)
    assert abs(demand[top] - got) <= abs(demand[top]) + 1e-6 * SCALE[top]


@settings(max_examples=150, deadline=None)
@given(demand=st.lists(st.floats(-3.0, 3.0), min_size=4, max_size=4), u=st.floats(0.0, 3.6),
       faulty=st.one_of(st.none(), st.integers(0, N - 1)), stuck=st.booleans())
def test_the_aware_stacks_plain_first_form_is_plain_while_enough_else_tolerant(demand, u, faulty, stuck):
    """The fault-aware stack's distribution (``plain_first``) is the plain distribution,
    exactly, when nothing is known faulty and the plain one meets the demand, and exactly the
    fault-tolerant one otherwise (a fault known, or a group saturated). Demands span
    feasible to several times the authority (in force scales)."""
    d = np.zeros(6)
    d[CONTROLLED] = np.array(demand) * SCALE[CONTROLLED]
    eps = switching_weight(u)
    health, stuck_eff = np.ones(N), np.full(N, np.nan)
    if faulty is not None:
        health[faulty] = 0.0
        if stuck:
            stuck_eff[faulty] = 0.5 * _B(u)[2][faulty]
    aware = allocate_tolerant(ACT, THR, SRF, SCALE, _nu(u), d, eps, health=health, stuck=stuck_eff, plain_first=True)
    tol = allocate_tolerant(ACT, THR, SRF, SCALE, _nu(u), d, eps, health=health, stuck=stuck_eff)
    plain = allocate(ACT, THR, SRF, SCALE, _nu(u), d, eps=eps)
    plain_met = bool(np.all(np.abs(plain["residual"][CONTROLLED]) <= 1e-9 * SCALE[CONTROLLED]))
    expected = plain if (faulty is None and plain_met) else tol
    assert np.array_equal(aware["efforts"], expected["efforts"])
    assert np.array_equal(aware["residual"], expected["residual"])
    if faulty is None and plain_met:  # and the tolerant form meets it too, to rounding
        assert np.allclose(tol["efforts"], plain["efforts"], rtol=1e-9, atol=1e-9 * np.abs(_B(u)[2]).max())
        assert not aware["uncontrollable"].any()
    else:
        assert np.array_equal(aware["uncontrollable"], tol["uncontrollable"])


def test_plain_first_takes_both_branches():
    """The property above is not vacuous: at 2 m/s a small demand is met by the plain
    distribution and a large one saturates it."""
    small, large = np.zeros(6), np.zeros(6)
    small[[2, 4]] = 0.05 * SCALE[[2, 4]]
    large[[2, 4]] = [3.0 * SCALE[2], -3.0 * SCALE[4]]
    for d, met in ((small, True), (large, False)):
        plain = allocate(ACT, THR, SRF, SCALE, _nu(2.0), d, eps=1.0)
        assert bool(np.all(np.abs(plain["residual"][CONTROLLED]) <= 1e-9 * SCALE[CONTROLLED])) == met
