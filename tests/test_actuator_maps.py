"""_command_to_effort and _effort_to_command agree with the plant's actuator forces.

For every actuator kind (propeller, table propeller, tunnel thruster, surface, linear fin)
and every propeller inflow mode ("axial", "speed"): the effort that ``_command_to_effort``
gives at a command, times the actuator's effectiveness column, is the force the plant's
``_actuator_forces`` gives at that command (the linear rows for surfaces); and
``_effort_to_command`` takes that effort back to the command.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hybridauv.actuators.models import (
    FORCE_LINEAR_FIN,
    FORCE_TABLE,
    INFLOW_AXIAL,
    INFLOW_SPEED,
    P_DEDUCTION,
    P_INFLOW,
    PROPELLER,
    SURFACE,
    TUNNEL_THRUSTER,
    _actuator_effectiveness,
    _actuator_forces,
    build_actuators,
    _command_to_effort,
    _effort_to_command,
)
from hybridauv.vehicle.forms import builtin_vehicles, load_vehicle

#: (vehicle, inflow mode forced on its physical propellers, or None as in the file).
CASES = [(name, mode) for name in builtin_vehicles() for mode in (None, INFLOW_AXIAL, INFLOW_SPEED)]


def _arrays(name, mode):
    act = build_actuators(load_vehicle(name))
    if mode is not None:
        par = act.par.copy()
        physical = (act.kind == PROPELLER) & (act.force_model != FORCE_TABLE)
        par[physical, P_INFLOW] = mode
        act = act._replace(par=par)
    return act


ARRAYS = {case: _arrays(*case) for case in CASES}


def test_every_kind_and_inflow_mode_is_covered():
    kinds = set()
    for act in ARRAYS.values():
        for j in range(act.kind.size):
            inflow = act.par[j, P_INFLOW] if act.kind[j] == PROPELLER and act.force_model[j] != FORCE_TABLE else None
            kinds.add((int(act.kind[j]), int(act.force_model[j]), inflow))
    assert {(PROPELLER, 0, INFLOW_AXIAL), (PROPELLER, 0, INFLOW_SPEED), (PROPELLER, FORCE_TABLE, None),
            (TUNNEL_THRUSTER, 0, None), (SURFACE, 0, None), (SURFACE, FORCE_LINEAR_FIN, None),
            (SURFACE, FORCE_TABLE, None)} <= kinds


def _plant_force(act, j, nu_r, command):
    """Force (6,) of actuator j alone at state ``command`` (the others' efficiency 0)."""
    states = np.zeros(act.kind.size)
    states[j] = command
    efficiency = np.zeros(act.kind.size)
    efficiency[j] = 1.0
    out = np.zeros(6)
    _actuator_forces(act, states, nu_r, out, efficiency)
    return out


velocity = st.floats(-0.5, 2.5)
cross = st.floats(-0.4, 0.4)
rate = st.floats(-0.3, 0.3)


@settings(max_examples=300, deadline=None)
@given(case=st.sampled_from(CASES), data=st.data(), fraction=st.floats(-1.0, 1.0),
       nu=st.tuples(velocity, cross, cross, rate, rate, rate))
def test_forward_and_inverse_agree_with_the_plant(case, data, fraction, nu):
    act = ARRAYS[case]
    j = data.draw(st.integers(0, act.kind.size - 1), label="actuator")
    nu_r = np.array(nu)
    command = fraction * act.cmd_max[j]
    effort = _command_to_effort(act, j, nu_r, command)
    b = np.zeros(6)
    _actuator_effectiveness(act, j, nu_r, b)
    force = _plant_force(act, j, nu_r, command)
    kind, model = act.kind[j], act.force_model[j]
    scale = 1e-9 * (1.0 + np.abs(force).max() + np.abs(b * effort).max())
    if kind == PROPELLER and model != FORCE_TABLE:
        # The thrust rows (the shaft torque is added to the moment rows on top).
        np.testing.assert_allclose(b[:3] * effort, force[:3], rtol=1e-9, atol=scale)
        d = act.direction[j]
        assert (1.0 - act.par[j, P_DEDUCTION]) * effort == pytest.approx(force[:3] @ d, rel=1e-9, abs=scale)
    elif kind == PROPELLER or kind == TUNNEL_THRUSTER:
        np.testing.assert_allclose(b * effort, force, rtol=1e-9, atol=scale)
    elif model == FORCE_LINEAR_FIN:
        # Lift linear in the deflection (the drag, -q A C_Ld delta^2, is along body x).
        assert effort == command
        np.testing.assert_allclose(b[1:3] * effort, force[1:3], rtol=1e-9, atol=scale)
    else:
        # Surfaces: the effort is the deflection; the column is the plant's slope at
        # zero deflection in straight flight (table surfaces: in the coefficient table).
        assert effort == command
    # The inverse takes the effort back to the command (a propeller's positive thrust
    # branch ahead, its reverse branch astern).
    if kind == PROPELLER:
        assume((command >= 0.0) == (effort >= 0.0) and abs(effort) > 1e-9)
    assert _effort_to_command(act, j, nu_r, effort) == pytest.approx(command, rel=1e-7, abs=1e-7 * act.cmd_max[j])


@pytest.mark.parametrize("case", [c for c in CASES if c[1] is None])
def test_surface_columns_are_the_plants_slope_in_straight_flight(case):
    act = ARRAYS[case]
    nu_r = np.array([1.7, 0.0, 0.0, 0.0, 0.0, 0.0])
    for j in np.flatnonzero((act.kind == SURFACE) & (act.force_model != FORCE_TABLE)):
        b = np.zeros(6)
        _actuator_effectiveness(act, j, nu_r, b)
        h = 1e-6
        slope = (_plant_force(act, j, nu_r, h) - _plant_force(act, j, nu_r, -h)) / (2 * h)
        np.testing.assert_allclose(slope, b, rtol=1e-5, atol=1e-6 * np.abs(b).max())


def test_speed_inflow_propeller_is_the_plants_thrust():
    """The review's case: remus100 (inflow = "speed") at 1000 rpm, nu_r = (1.5, 0.3, 0.2, 0, 0, 0)."""
    act = ARRAYS[("remus100", None)]
    j = int(np.flatnonzero(act.kind == PROPELLER)[0])
    assert act.par[j, P_INFLOW] == INFLOW_SPEED
    nu_r = np.array([1.5, 0.3, 0.2, 0.0, 0.0, 0.0])
    thrust = _plant_force(act, j, nu_r, 1000.0)[:3] @ act.direction[j] / (1.0 - act.par[j, P_DEDUCTION])
    assert _command_to_effort(act, j, nu_r, 1000.0) == pytest.approx(thrust, rel=1e-12)
    # The axial-flow estimate (the old allocation copy) differs by several per cent.
    axial = _arrays("remus100", INFLOW_AXIAL)
    assert not math.isclose(_command_to_effort(axial, j, nu_r, 1000.0), thrust, rel_tol=0.01)
