"""Physics of the plant: invariants that a wrong model breaks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import make_test_vehicle_dict
from hybridauv.core.config import toml_document, validate_mapping
from hybridauv.core.errors import ConfigError, SimulationDiverged
from hybridauv.core.frames import attitude_transform, _eta_dot, rotation
from hybridauv.simulation.open_loop import run_open_loop, _simulate_constant_input
from hybridauv.simulation.plant import TERM_DAMPING, TERM_RESTORING, build_plant, initial_state
from hybridauv.vehicle.dynamics import coriolis_matrix
from hybridauv.vehicle.params import Vehicle

finite = st.floats(-3.0, 3.0, allow_nan=False)


def _vehicle(**changes) -> Vehicle:
    d = make_test_vehicle_dict()
    for path, value in changes.items():
        node = d
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
    return validate_mapping(Vehicle, d, "<test>")


def _simulate(plant, x0, cmd, h, duration, current=(0.0, 0.0, 0.0)):
    n = int(round(duration / h))
    out = np.empty((n + 1, x0.shape[0]))
    status, rows = _simulate_constant_input(plant, x0, cmd, np.asarray(current, float), h, n, 1, out)
    assert status == 0
    return out[:rows]


def test_kinetic_energy_conserved_without_damping_restoring_inputs(test_vehicle):
    plant = build_plant(test_vehicle, terms=0)
    M = plant.body.M_RB + plant.body.M_A
    x0 = initial_state(plant, nu=[1.2, 0.3, -0.2, 0.4, 0.3, -0.5])
    out = _simulate(plant, x0, np.zeros(plant.n_act), 0.01, 30.0)
    energy = 0.5 * np.einsum("ni,ij,nj->n", out[:, 6:12], M, out[:, 6:12])
    assert np.max(np.abs(energy / energy[0] - 1.0)) < 1e-7
    # ...and the motion is not trivial: the velocities did change.
    assert np.max(np.abs(out[:, 6:12] - out[0, 6:12])) > 0.1


@settings(max_examples=60, deadline=None)
@given(st.lists(finite, min_size=6, max_size=6), st.lists(finite, min_size=6, max_size=6))
def test_coriolis_is_skew_symmetric(nu, nu_r):
    vehicle = _vehicle(added_mass={"matrix": [[5, 0, 0, 0, 0, 0], [0, 60, 0, 0, 0, 4], [0, 0, 60, 0, -4, 0],
                                              [0, 0, 0, 0.2, 0, 0], [0, 0, -4, 0, 15, 0], [0, 4, 0, 0, 0, 15]]})
    plant = build_plant(vehicle)
    C = coriolis_matrix(plant.body, plant.hydro, nu, nu_r)
    assert np.allclose(C + C.T, 0.0, atol=1e-9)
    nu = np.asarray(nu)
    C_same = coriolis_matrix(plant.body, plant.hydro, nu)
    assert abs(nu @ C_same @ nu) < 1e-8 * (1 + nu @ nu) ** 1.5


@pytest.mark.parametrize("munk", [1.0, 0.3, 0.0])
def test_coriolis_kernels_match_matrix_form(munk, rng):
    from hybridauv.vehicle.dynamics import _coriolis_added_mass_times_nu
    from hybridauv.vehicle.rigid_body import _coriolis_rigid_body_times_nu

    plant = build_plant(_vehicle(added_mass={"diagonal": [2.0, 70.0, 70.0, 0.1, 18.0, 18.0],
                                             "munk_moment_factor": munk}))
    for _ in range(5):
        nu = rng.normal(size=6)
        a, b = np.zeros(6), np.zeros(6)
        _coriolis_rigid_body_times_nu(plant.body, nu, a)
        _coriolis_added_mass_times_nu(plant.hydro.M_A, plant.hydro.munk_factor, nu, b)
        both = a + b
        assert np.allclose(both, coriolis_matrix(plant.body, plant.hydro, nu) @ nu, atol=1e-10)


def test_bottom_heavy_vehicle_returns_to_level(test_vehicle):
    plant = build_plant(test_vehicle, terms=TERM_DAMPING | TERM_RESTORING)
    x0 = initial_state(plant, eta=[0, 0, 10, 0.4, 0.3, 0])
    out = _simulate(plant, x0, np.zeros(plant.n_act), 0.02, 150.0)
    assert abs(out[-1, 3]) < 0.01 and abs(out[-1, 4]) < 0.01
    assert np.max(np.abs(out[:, 3])) <= 0.4 + 1e-9  # damped, never beyond the initial roll


def test_top_heavy_vehicle_does_not_return_to_level():
    vehicle = _vehicle(rigid_body__r_g=[0.0, 0.0, -0.02], envelope={"max_rate": 100.0})
    plant = build_plant(vehicle, terms=TERM_DAMPING | TERM_RESTORING)
    x0 = initial_state(plant, eta=[0, 0, 10, 0.05, 0.0, 0])
    out = _simulate(plant, x0, np.zeros(plant.n_act), 0.02, 60.0)
    assert abs(out[-1, 3]) > 0.5


@pytest.mark.parametrize("rudder", [0.1, 0.25])
def test_mirrored_rudder_gives_mirrored_track(test_vehicle, rudder):
    common = {"propeller": 1200.0}
    a = run_open_loop(test_vehicle, {**common, "rudder": rudder}, 80.0, speed=1.0)
    b = run_open_loop(test_vehicle, {**common, "rudder": -rudder}, 80.0, speed=1.0)
    assert np.max(np.abs(a["y"])) > 5.0  # the vehicle really turned
    for name, sign in [("x", 1), ("y", -1), ("z", 1), ("phi", -1), ("theta", 1), ("psi", -1),
                       ("u", 1), ("v", -1), ("w", 1), ("p", -1), ("q", 1), ("r", -1)]:
        assert np.allclose(a[name], sign * b[name], atol=1e-9), name


def test_rk4_converges_at_fourth_order(test_vehicle):
    plant = build_plant(test_vehicle)
    cmd = np.array([1000.0, 5.0, 0.15, -0.1])
    x0 = initial_state(plant, eta=[0, 0, 5, 0.1, 0.05, 0], nu=[1.0, 0.1, 0.05, 0.1, 0.05, 0.1], actuators=cmd)
    duration = 4.0
    ref = _simulate(plant, x0, cmd, 0.1 / 64, duration)[-1]
    errors = []
    for h in (0.1, 0.05, 0.025):
        errors.append(np.linalg.norm(_simulate(plant, x0, cmd, h, duration)[-1] - ref))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert all(3.6 < o < 4.4 for o in orders), orders


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1.4, 1.4), min_size=3, max_size=3), st.lists(finite, min_size=6, max_size=6))
def test_frame_transforms_invert(angles, nu):
    eta = np.array([1.0, 2.0, 3.0, angles[0], angles[1], angles[2] * 2])
    R = rotation(eta)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)
    T = attitude_transform(eta)
    nu = np.asarray(nu)
    d = np.zeros(6)
    _eta_dot(eta, nu, d)
    assert np.allclose(d[:3], R @ nu[:3])
    assert np.allclose(d[3:], T @ nu[3:])
    # Back from earth-frame rates to body rates.
    assert np.allclose(np.linalg.solve(T, d[3:]), nu[3:], atol=1e-9)
    assert np.allclose(R.T @ d[:3], nu[:3], atol=1e-12)


def test_unpowered_vehicle_drifts_with_the_current(test_vehicle):
    plant = build_plant(test_vehicle)
    current = (0.3, -0.2, 0.0)
    x0 = initial_state(plant, eta=[0, 0, 10, 0, 0, 0.7])
    out = _simulate(plant, x0, np.zeros(plant.n_act), 0.02, 300.0, current)
    # Earth-frame velocity at the end equals the current.
    v_earth = rotation(out[-1, :6]) @ out[-1, 6:9]
    assert np.allclose(v_earth[:2], current[:2], atol=0.01)


def test_divergence_stops_with_time_and_keeps_the_log():
    vehicle = _vehicle(envelope={"max_speed": 1.2})
    with pytest.raises(SimulationDiverged) as info:
        run_open_loop(vehicle, {"propeller": 1500.0}, 100.0, speed=1.0)
    err = info.value
    assert 0.0 < err.time < 100.0
    assert "speed outside the vehicle envelope" in str(err)
    assert len(err.log) > 1 and err.log.t[-1] <= err.time
    assert np.all(np.isfinite(err.log["u"]))


@pytest.mark.parametrize("path,value,needle", [
    ("rigid_body__mass", -5.0, "rigid_body.mass"),
    ("rigid_body__inertia_cg", [[1, 0, 0], [0, -1, 0], [0, 0, 1]], "positive definite"),
    ("rigid_body__massx", 5.0, "unknown key"),
    ("damping__crossflow__x_aft", 2.0, "x_aft"),
    ("actuators__0__rpm_limit", -1.0, "rpm_limit"),
])
def test_bad_vehicle_files_name_the_key(tmp_path, path, value, needle):
    d = make_test_vehicle_dict()
    node = d
    keys = path.split("__")
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node[k]
    node[keys[-1]] = value
    f = tmp_path / "bad.toml"
    f.write_text(toml_document(d))
    from hybridauv.vehicle.forms import load_vehicle

    with pytest.raises(ConfigError) as info:
        load_vehicle(f)
    msg = str(info.value)
    assert str(f) in msg and needle in msg


def test_missing_key_is_named(tmp_path):
    from hybridauv.vehicle.forms import load_vehicle

    d = make_test_vehicle_dict()
    del d["rigid_body"]["mass"]
    f = tmp_path / "v.toml"
    f.write_text(toml_document(d))
    with pytest.raises(ConfigError, match=r"rigid_body\.mass: required key is missing"):
        load_vehicle(f)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-0.6, 0.6), min_size=6, max_size=6), st.lists(st.floats(-2, 2), min_size=6, max_size=6),
       st.lists(st.floats(-1, 1), min_size=4, max_size=4), st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3))
def test_kernel_matches_numpy_reference(eta, nu, act, current):
    from hybridauv.simulation.plant import plant_derivative
    from hybridauv.simulation.reference import plant_rhs_reference

    vehicle = _vehicle()
    plant = build_plant(vehicle)
    states = np.array([1500 * act[0], 20 * act[1], 0.6 * act[2], 0.6 * act[3]])
    x = np.concatenate([eta, nu, states])
    cmd = -states
    fast = plant_derivative(plant, x, cmd, current)
    slow = plant_rhs_reference(vehicle, x, cmd, current)
    assert np.allclose(fast, slow, rtol=1e-9, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-0.6, 0.6), min_size=6, max_size=6), st.lists(st.floats(-1, 1), min_size=6, max_size=6),
       st.lists(st.floats(-1, 1), min_size=3, max_size=3), st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3))
def test_torpedo_kernel_matches_numpy_reference(eta, nu, act, current):
    """The torpedo form (remus100) against its numpy statement from the validated vehicle."""
    from hybridauv.simulation.plant import plant_derivative
    from hybridauv.simulation.reference import plant_rhs_reference
    from hybridauv.vehicle.forms import load_vehicle

    vehicle = load_vehicle("remus100")
    plant = build_plant(vehicle)
    nu = [1.5 + nu[0], 0.3 * nu[1], 0.3 * nu[2], 0.3 * nu[3], 0.3 * nu[4], 0.3 * nu[5]]
    states = np.array([0.3 * act[0], 0.3 * act[1], 1500 * act[2]])
    x = np.concatenate([eta, nu, states])
    fast = plant_derivative(plant, x, states, current)
    slow = plant_rhs_reference(vehicle, x, states, current)
    assert np.allclose(fast, slow, rtol=1e-9, atol=1e-9)


def test_checked_doors_refuse_wrong_shapes(test_vehicle):
    """The kernels read arrays unchecked; the public doors check every shape first."""
    from hybridauv.simulation.plant import plant_derivative, plant_step

    plant = build_plant(test_vehicle)
    x, cmd = initial_state(plant, nu=[1.0, 0, 0, 0, 0, 0]), np.zeros(plant.n_act)
    with pytest.raises(ValueError, match=r"x \(state.*shape \(16,\), got \(15,\)"):
        plant_derivative(plant, x[:-1], cmd)
    with pytest.raises(ValueError, match=r"cmd .*shape \(4,\), got \(3,\)"):
        plant_step(plant, x, cmd[:-1])
    with pytest.raises(ValueError, match="current_ned"):
        plant_step(plant, x, cmd, (0.0, 0.0))
    stepped = plant_step(plant, x, cmd, h=0.02)
    assert stepped[0] == pytest.approx(0.02, rel=0.01) and x[0] == 0.0  # moved on; input untouched
