"""Physics invariants on every vehicle form, and the form interface itself.

Energy (no damping, restoring or inputs: C(nu) does no work), mirror symmetry of a
port/starboard-symmetric vehicle, RK4's fourth order, and that every form module exports
the interface of ``hybridauv.vehicle.forms``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import make_test_vehicle_dict
from hybridauv.core.config import validate_mapping
from hybridauv.simulation.open_loop import run_open_loop, _simulate_constant_input
from hybridauv.simulation.plant import TERM_ACTUATORS, TERM_RESTORING, build_plant, initial_state
from hybridauv.vehicle import forms
from hybridauv.vehicle.forms import load_vehicle
from hybridauv.vehicle.params import Vehicle


def _vehicle(name):
    if name == "testsub":
        return validate_mapping(Vehicle, make_test_vehicle_dict(), "<test>")
    return load_vehicle(name)


#: One vehicle per form (name, its form); nps_auv2_mss below (its statement slip is not conservative).
ONE_PER_FORM = [("testsub", "matrix"), ("nps_auv2", "coefficients"), ("remus100", "torpedo")]


def _simulate(plant, x0, cmd, h, duration):
    n = int(round(duration / h))
    out = np.empty((n + 1, x0.shape[0]))
    status, rows = _simulate_constant_input(plant, x0, cmd, np.zeros(3), h, n, 1, out)
    assert status == 0
    return out[:rows]


def test_every_form_module_exports_the_interface():
    keys = [m.FORM for m in forms.FORM_MODULES]
    assert sorted(keys) == sorted(set(keys)) == sorted(["matrix", "coefficients", "torpedo"])
    for m in forms.FORM_MODULES:
        assert m.Schema.model_fields["form"].annotation.__args__ == (m.FORM,)
        assert callable(m.build) and callable(m.forces)
        assert isinstance(m.PERTURBABLE, bool) and isinstance(m.SCRATCH_SIZE, int) and m.SCRATCH_SIZE >= 0
        assert not hasattr(m, "matrices") or callable(m.matrices)
    for name, form in ONE_PER_FORM:
        v = _vehicle(name)
        assert v.form == form and forms.form_module(v).FORM == form
        body, hydro = forms.build_form(v)
        assert isinstance(hydro, forms.form_module(v).HydroArrays)


@pytest.mark.parametrize("name,form", ONE_PER_FORM)
def test_kinetic_energy_conserved_without_damping_restoring_inputs(name, form):
    plant = build_plant(_vehicle(name), terms=0)
    M = plant.body.M_RB + plant.body.M_A
    speed = _vehicle(name).vehicle.cruise_speed
    x0 = initial_state(plant, nu=[speed, 0.2 * speed, -0.15 * speed, 0.1, 0.08, -0.1])
    out = _simulate(plant, x0, np.zeros(plant.n_act), 0.01, 10.0)
    energy = 0.5 * np.einsum("ni,ij,nj->n", out[:, 6:12], M, out[:, 6:12])
    assert np.max(np.abs(energy / energy[0] - 1.0)) < 1e-7
    assert np.max(np.abs(out[:, 6:12] - out[0, 6:12])) > 1e-3  # the motion is not trivial


def test_the_published_npsauv_statement_is_not_conservative():
    """npsauv.m's heave-row sign slip makes C_RB(nu) do work (docs/vehicles.md): measured here."""
    plant = build_plant(load_vehicle("nps_auv2_mss"), terms=0)
    M = plant.body.M_RB + plant.body.M_A
    x0 = initial_state(plant, nu=[1.8, 0.36, -0.27, 0.1, 0.08, -0.1])
    out = _simulate(plant, x0, np.zeros(plant.n_act), 0.01, 10.0)
    energy = 0.5 * np.einsum("ni,ij,nj->n", out[:, 6:12], M, out[:, 6:12])
    assert np.max(np.abs(energy / energy[0] - 1.0)) > 1e-3


@pytest.mark.parametrize("name,form,cmd", [
    ("testsub", "matrix", {"propeller": 1200.0}),
    ("nps_auv2", "coefficients", {"propeller_rpm": 1500.0}),
    # REMUS's propeller torque rolls it the same way in both turns: mirror it unpowered.
    ("remus100", "torpedo", {}),
])
def test_mirrored_rudder_gives_mirrored_track(name, form, cmd):
    v = _vehicle(name)
    speed = v.vehicle.cruise_speed
    a = run_open_loop(v, {**cmd, "rudder": 0.15}, 30.0, speed=speed)
    b = run_open_loop(v, {**cmd, "rudder": -0.15}, 30.0, speed=speed)
    assert np.max(np.abs(a["y"])) > 0.5
    # NPS AUV II's products of inertia I_xy, I_yz are not mirror-symmetric: a small residue.
    tol = 1e-3 if form == "coefficients" else 1e-9
    for col, sign in [("x", 1), ("y", -1), ("z", 1), ("phi", -1), ("theta", 1), ("psi", -1),
                      ("u", 1), ("v", -1), ("w", 1), ("p", -1), ("q", 1), ("r", -1)]:
        assert np.allclose(a[col], sign * b[col], atol=tol * max(1.0, np.max(np.abs(a[col])))), col


@pytest.mark.parametrize("name,form,terms", [
    ("testsub", "matrix", None),
    ("nps_auv2", "coefficients", None),
    # The torpedo form's cross-flow switches its table at Re = 2e5 and interpolates linearly
    # (kinks): there RK4 converges at first order, as MSS's own trajectory does (reference
    # README). The smooth terms (C_A, restoring, fins, propeller) are checked at fourth order.
    ("remus100", "torpedo", TERM_RESTORING | TERM_ACTUATORS),
])
def test_rk4_converges_at_fourth_order(name, form, terms):
    v = _vehicle(name)
    plant = build_plant(v) if terms is None else build_plant(v, terms=terms)
    cmd = np.zeros(plant.n_act)
    cmd[v.actuator_index("rudder")] = 0.15
    x0 = initial_state(plant, eta=[0, 0, 5, 0.1, 0.05, 0], actuators=cmd,
                       nu=v.vehicle.cruise_speed * np.array([1.0, 0.1, 0.05, 0.1, 0.05, 0.1]))
    ref = _simulate(plant, x0, cmd, 0.1 / 64, 4.0)[-1]
    errors = [np.linalg.norm(_simulate(plant, x0, cmd, h, 4.0)[-1] - ref) for h in (0.1, 0.05, 0.025)]
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert all(3.5 < o < 4.5 for o in orders), orders


def test_forms_flags_gate_the_margin_and_the_perturbations():
    assert forms.has_matrices(_vehicle("testsub")) and forms.is_perturbable(_vehicle("testsub"))
    body, hydro, damping = forms.matrices(_vehicle("testsub"))
    assert body.M_A.shape == (6, 6) and callable(damping)
    for name in ("nps_auv2", "remus100"):
        assert not forms.has_matrices(load_vehicle(name)) and not forms.is_perturbable(load_vehicle(name))
        assert forms.matrices(load_vehicle(name)) is None


def test_a_vehicle_file_is_validated_once_per_content_and_read_afresh_when_it_changes(tmp_path):
    text = forms.vehicle_path("oid1").read_text()
    path = tmp_path / "mine.toml"
    path.write_text(text)
    first = load_vehicle(path)
    assert load_vehicle(str(path)) is first  # the same bytes: the kept, frozen vehicle
    assert f"mass = {first.rigid_body.mass!r}" in text
    path.write_text(text.replace(f"mass = {first.rigid_body.mass!r}", f"mass = {first.rigid_body.mass * 1.25!r}", 1))
    second = load_vehicle(path)
    assert second.rigid_body.mass == first.rigid_body.mass * 1.25 and load_vehicle("oid1").rigid_body.mass == first.rigid_body.mass
    assert second == forms._validated_vehicle(path, None)  # what an uncached load gives
    path.write_text("mass = [")
    with pytest.raises(Exception, match="not valid TOML"):
        load_vehicle(path)
    path.unlink()
    with pytest.raises(Exception, match="no such file"):
        load_vehicle(path)
