"""The shipped matrix-form vehicle files (remus100_matrix, oid1) and the geometry method that builds them.

Checks: both files load; M_RB + M_A is symmetric positive definite; each file equals what
``hybridauv.vehicle.geometry`` computes (so neither is hand-edited alone); the geometry
formulas against closed forms and Lamb's table; the steady surge balance of OID-I against
the paper's 7 kn / 5 kn; bad files raise ConfigError naming the key.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridauv.core.errors import ConfigError
from hybridauv.vehicle import geometry as gm
from hybridauv.vehicle.spheroid import lamb_k_factors
from hybridauv.vehicle.forms import load_vehicle, vehicle_path

KNOT = 0.514444


# ----------------------------------------------------------------------------- helpers


def _assert_same(a, b, where="", rel=1e-8):
    """Recursive equality of parsed TOML values; floats to a relative tolerance."""
    if isinstance(a, dict):
        assert isinstance(b, dict), where
        assert set(a) == set(b), f"{where}: keys {sorted(set(a) ^ set(b))} differ"
        for k in a:
            _assert_same(a[k], b[k], f"{where}.{k}", rel)
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), f"{where}: lengths differ"
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{where}[{i}]", rel)
    elif isinstance(a, (int, float)) and not isinstance(a, bool):
        assert isinstance(b, (int, float)) and not isinstance(b, bool), where
        assert math.isclose(a, b, rel_tol=rel, abs_tol=1e-12), f"{where}: file {a} != computed {b}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def _mass_matrix(vehicle) -> np.ndarray:
    rb = vehicle.rigid_body
    return gm.rigid_body_mass_matrix_cg(rb.mass, rb.r_g, rb.inertia_cg) + vehicle.added_mass.as_array()


def _file_thrust(vehicle, u: float, rpm_fraction: float = 1.0) -> float:
    """Total forward thrust (N) the hull receives from all propellers (params.py docstring)."""
    rho = vehicle.environment.rho
    total = 0.0
    for a in vehicle.actuators:
        if a.kind != "propeller":
            continue
        n = rpm_fraction * a.rpm_limit / 60.0
        j = (1.0 - a.wake_fraction) * u / (n * a.diameter)
        kt = a.kt0 + a.kt_slope * j
        total += (1.0 - a.thrust_deduction) * rho * a.diameter**4 * kt * abs(n) * n * a.direction[0]
    return total


def _file_drag(vehicle, u: float) -> float:
    """Straight-line surge resistance (N): (D_lin,11 + X_|u|u |u|) u (params.py)."""
    d = vehicle.damping
    return d.linear_array()[0, 0] * u + d.quadratic[0] * abs(u) * u


def _steady_speed_bisection(vehicle, rpm_fraction: float = 1.0) -> float:
    lo, hi = 0.0, 20.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _file_thrust(vehicle, mid, rpm_fraction) > _file_drag(vehicle, mid):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _edit(design: gm.VehicleDesign, header: str, key: str, value=None, drop=False, add=False):
    """A copy of ``design`` with one entry of table ``header`` changed, dropped or added."""
    tables = []
    done = False
    for t in design.tables:
        if t.header == header and not done:
            entries = list(t.entries)
            if add:
                entries.append(gm.Entry(key, value))
            else:
                idx = [e.key for e in entries].index(key)
                if drop:
                    entries.pop(idx)
                else:
                    entries[idx] = gm.Entry(key, value)
            t = dataclasses.replace(t, entries=tuple(entries))
            done = True
        tables.append(t)
    assert done
    return dataclasses.replace(design, tables=tuple(tables))


# ----------------------------------------------------------------------- the files


@pytest.mark.parametrize("name", ["remus100_matrix", "oid1"])
def test_builtin_file_loads(name):
    v = load_vehicle(name)
    assert v.name == name
    assert len(v.actuators) >= 3


def test_actuator_names():
    assert [a.name for a in load_vehicle("remus100_matrix").actuators] == ["rudder", "stern_plane", "propeller"]
    oid = load_vehicle("oid1")
    assert {a.name for a in oid.actuators} == {
        "propeller_port", "propeller_starboard", "bow_thruster", "stern_thruster",
        "bow_plane", "stern_plane", "rudder",
    }
    kinds = {a.name: a.kind for a in oid.actuators}
    assert kinds["bow_thruster"] == kinds["stern_thruster"] == "tunnel_thruster"


@pytest.mark.parametrize("name", ["remus100_matrix", "oid1"])
def test_mass_matrix_symmetric_positive_definite(name):
    m = _mass_matrix(load_vehicle(name))
    assert np.allclose(m, m.T, rtol=0, atol=1e-9 * np.abs(m).max())
    assert np.linalg.eigvalsh(m).min() > 0.0


@pytest.mark.parametrize("name", ["remus100_matrix", "oid1"])
def test_file_equals_geometry_computation(name):
    """The shipped file holds what geometry.py computes; regenerate with
    ``python -m hybridauv.vehicle.geometry NAME --write hybridauv/vehicle/data/NAME.toml``."""
    design = gm.DESIGNS[name]()
    path = vehicle_path(name)
    with open(path, "rb") as fh:
        on_disk = tomllib.load(fh)
    # values to 1e-9 relative (not the text: last-bit float differences across platforms)
    _assert_same(on_disk, gm.design_values(design), name, rel=1e-9)


@pytest.mark.parametrize("name", ["remus100_matrix", "oid1"])
def test_render_parses_to_design_values(name):
    design = gm.DESIGNS[name]()
    _assert_same(tomllib.loads(gm.render_toml(design)), gm.design_values(design), name, rel=1e-9)


# -------------------------------------------------------------------- geometry formulas


@settings(max_examples=40, deadline=None)
@given(length=st.floats(0.5, 20.0), ratio=st.floats(1.5, 15.0))
def test_spheroid_volume_and_inertia_closed_form(length, ratio):
    diameter = length / ratio
    hull = gm.spheroid_hull(length, diameter)
    a, b = 0.5 * length, 0.5 * diameter
    assert math.isclose(gm.hull_volume(hull), math.pi / 6 * length * diameter**2, rel_tol=1e-10)
    assert math.isclose(gm.hull_centroid(hull), a, rel_tol=1e-10)
    ix, iy, iz = gm.solid_inertia(hull, 10.0)
    assert math.isclose(ix, 0.4 * 10.0 * b**2, rel_tol=1e-9)
    assert math.isclose(iy, 0.2 * 10.0 * (a**2 + b**2), rel_tol=1e-9)
    assert iy == iz


def test_cylinder_with_ends_volume_and_inertia():
    # 2 m cylinder, 1 m nose, 1 m tail on a 1 m diameter: halves of a 2 m x 1 m spheroid.
    hull = gm.HullShape(4.0, 1.0, 1.0, 1.0)
    r = 0.5
    v_cyl, v_sph = math.pi * r**2 * 2.0, 4.0 / 3.0 * math.pi * 1.0 * r**2
    assert math.isclose(gm.hull_volume(hull), v_cyl + v_sph, rel_tol=1e-12)
    assert math.isclose(gm.hull_centroid(hull), 2.0, rel_tol=1e-12)
    assert math.isclose(gm.hull_planform_area(hull), 2.0 * 1.0 + math.pi * 1.0 * r, rel_tol=1e-12)
    # roll inertia per unit density: cylinder 1/2 m r^2 + spheroid 2/5 m r^2
    density = 1.0
    ix, iy, _ = gm.solid_inertia(hull, density * (v_cyl + v_sph))
    assert math.isclose(ix, 0.5 * v_cyl * r**2 + 0.4 * v_sph * r**2, rel_tol=1e-10)
    assert gm.diameter_for_volume(4.0, v_cyl + v_sph, 1.0, 1.0) == pytest.approx(1.0, rel=1e-12)


# Lamb (1932) table of k-factors for prolate spheroids, length/diameter -> (k1, k2, k').
LAMB_TABLE = {
    2.0: (0.209, 0.702, 0.240),
    4.0: (0.082, 0.860, 0.608),
    5.0: (0.059, 0.895, 0.701),
    8.0: (0.029, 0.945, 0.840),
    10.0: (0.021, 0.960, 0.883),
}


@pytest.mark.parametrize("ratio", sorted(LAMB_TABLE))
def test_lamb_k_factors_match_lamb_table(ratio):
    k = lamb_k_factors(ratio, 1.0)
    assert k == pytest.approx(LAMB_TABLE[ratio], abs=3e-3)  # table has 3 decimals


def test_lamb_k_factors_sphere_limit():
    k1, k2, kp = lamb_k_factors(1.0001, 1.0)
    assert k1 == pytest.approx(0.5, abs=1e-3)
    assert k2 == pytest.approx(0.5, abs=1e-3)
    assert kp == pytest.approx(0.0, abs=1e-3)


@settings(max_examples=40, deadline=None)
@given(r1=st.floats(1.2, 30.0), dr=st.floats(0.1, 10.0))
def test_lamb_k_factors_monotone_in_slenderness(r1, dr):
    a = lamb_k_factors(r1, 1.0)
    b = lamb_k_factors(r1 + dr, 1.0)
    assert b[0] < a[0] and b[1] > a[1] and b[2] > a[2]
    assert all(0.0 < x < 1.0 for x in a + b)


def test_linear_damping_time_constants_invert():
    m = np.diag([10.0, 20.0, 30.0, 2.0, 5.0, 6.0])
    d = gm.linear_damping_from_time_constants(m, 8.0, 20.0, 5.0, 4.0, 3.0, 0.5, 1.0, 2.0)
    assert d[:3] == pytest.approx((2.0, 5.0, 10.0))
    assert d[3] == pytest.approx(2 * 0.5 * 2.0 * 2.0)  # w4 = sqrt(8/2)
    assert d[4] == pytest.approx(2 * 1.0 * 2.0 * 5.0)  # w5 = sqrt(20/5)
    assert d[5] == pytest.approx(3.0)


def test_speed_averaged_time_constant_is_mean_of_faded_damping():
    t0, k, umax = 20.0, 3.0, 2.5
    us = np.linspace(0.0, umax, 200001)
    mean_fade = np.trapezoid(np.exp(-k * us), us) / umax
    assert gm.speed_averaged_time_constant(t0, k, umax) == pytest.approx(t0 / mean_fade, rel=1e-6)


def test_hoerner_and_lift_slope_values():
    assert gm.hoerner_crossflow_cd(1.0, 1.0) == pytest.approx(1.197, abs=2e-3)
    # very low aspect ratio: slope ~ pi AR / 2
    assert gm.hull_lift_slope(0.01, 1.0) == pytest.approx(math.pi * 1e-4 / 2, rel=1e-3)
    # Helmbold: large AR tends to the 2-D value 2 pi
    assert gm.fin_lift_slope(1e4) == pytest.approx(2 * math.pi, rel=1e-3)
    assert gm.fin_lift_slope(2.0) < gm.fin_lift_slope(4.0)


# ------------------------------------------------------------------------ REMUS 100


def test_remus_matches_published_parameters():
    v = load_vehicle("remus100_matrix")
    rb = v.rigid_body
    assert rb.mass == pytest.approx(1026.0 * math.pi / 6 * 1.6 * 0.19**2, rel=1e-9)
    assert rb.displaced_volume * v.environment.rho == pytest.approx(rb.mass, rel=1e-12)  # neutral
    k1, k2, kp = lamb_k_factors(1.6, 0.19)
    assert v.added_mass.as_array()[1, 1] == pytest.approx(k2 * rb.mass, rel=1e-9)
    prop = v.actuators[v.actuator_index("propeller")]
    assert prop.rpm_limit == 1525.0 and prop.diameter == 0.14
    assert prop.kt0 == 0.4566 and prop.thrust_deduction == 0.1
    assert v.damping.quadratic[0] == pytest.approx(0.5 * 1026 * 0.42 * math.pi * 0.095**2, rel=1e-9)


def test_remus_full_rpm_speed_close_to_published_2_5():
    v = load_vehicle("remus100_matrix")
    u = _steady_speed_bisection(v)
    assert u == pytest.approx(2.5, rel=0.05)


# ---------------------------------------------------------------------------- OID-I


def test_oid_buoyancy_geometry_and_stability_choices():
    v = load_vehicle("oid1")
    rb, env = v.rigid_body, v.environment
    net = env.rho * env.g * rb.displaced_volume - rb.mass * env.g
    assert net == pytest.approx(152.0, abs=1e-6)
    heave_authority = sum(a.max_thrust for a in v.actuators if a.kind == "tunnel_thruster")
    assert net / heave_authority == pytest.approx(0.31, abs=0.005)
    assert 1.0 <= v.vehicle.diameter <= 1.15
    assert rb.mass == 6600.0 and v.vehicle.length == 7.8
    assert 0.03 <= rb.r_g[2] - rb.r_b[2] <= 0.06  # bottom-heavy
    # the two propellers sit symmetrically so that differential thrust gives yaw moment
    ys = sorted(a.position[1] for a in v.actuators if a.kind == "propeller")
    assert ys[0] == pytest.approx(-ys[1]) and ys[1] > 0.2


def test_oid_full_thrust_gives_7_knots():
    """Analytic steady surge balance thrust(u) = drag(u) with the params.py formulas."""
    v = load_vehicle("oid1")
    u = _steady_speed_bisection(v)
    assert u == pytest.approx(7.0 * KNOT, rel=0.10)
    # same root from the closed form in geometry.py
    assert gm.surge_model_from_file(gm.design_values(gm.oid1_design())).steady_speed(1350.0) == (
        pytest.approx(u, rel=1e-6)
    )
    # the bollard thrust is 110 kgf per propeller
    for a in v.actuators:
        if a.kind == "propeller":
            n = a.rpm_limit / 60.0
            assert v.environment.rho * a.diameter**4 * a.kt0 * n * n == pytest.approx(110 * 9.80665)


def test_oid_cruise_needs_well_under_full_thrust():
    v = load_vehicle("oid1")
    u = 5.0 * KNOT
    needed = _file_drag(v, u)
    available = _file_thrust(v, u, 1.0)
    assert needed / available < 0.5  # measured 0.41
    # rpm fraction that holds 5 kn, by bisection on the rpm
    lo, hi = 0.05, 1.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if _steady_speed_bisection(v, mid) < u:
            lo = mid
        else:
            hi = mid
    assert 0.5 < mid < 0.85  # measured 0.73 of the rpm limit


def test_oid_110_kgf_total_reading_cannot_reach_7_knots():
    """The rejected reading (110 kgf for both propellers together) falls far short."""
    p = dataclasses.replace(gm.OidInputs(), prop_bollard_kgf=55.0)
    u = gm.oid1_surge_model(p).steady_speed(p.prop_rpm_limit)
    assert u < 0.9 * 7.0 * KNOT


def test_oid_reverse_thrust_weaker():
    for a in load_vehicle("oid1").actuators:
        if a.kind == "propeller":
            assert 0.5 <= a.reverse_factor <= 0.7


@pytest.mark.parametrize("u0", [0.5, 1.0, 2.0, 2.57, 3.6])
def test_oid_straight_line_dynamically_stable_with_full_munk_moment(u0):
    yaw, pitch = gm.straight_line_eigenvalues(load_vehicle("oid1"), u0, munk_factor=1.0)
    assert yaw.real.max() < 0.0
    assert pitch.real.max() < 0.0


def test_remus_unstable_with_full_munk_moment_stable_without():
    """Why MSS drops the Munk moment of REMUS 100: with it the linear model diverges."""
    v = load_vehicle("remus100_matrix")
    yaw_full, _ = gm.straight_line_eigenvalues(v, 1.5, munk_factor=1.0)
    yaw_none, pitch_none = gm.straight_line_eigenvalues(v, 1.5, munk_factor=0.0)
    assert yaw_full.real.max() > 0.0
    assert yaw_none.real.max() < 0.0 and pitch_none.real.max() < 0.0


# --------------------------------------------------------------------- bad files


def _write(tmp_path, design) -> str:
    path = tmp_path / "bad.toml"
    path.write_text(gm.render_toml(design))
    return str(path)


def test_unknown_key_names_the_key(tmp_path):
    path = _write(tmp_path, _edit(gm.oid1_design(), "rigid_body", "masss", 1.0, add=True))
    with pytest.raises(ConfigError) as err:
        load_vehicle(path)
    assert "rigid_body.masss" in str(err.value) and "unknown key" in str(err.value)
    assert path in str(err.value)


def test_negative_mass_names_the_key(tmp_path):
    path = _write(tmp_path, _edit(gm.oid1_design(), "rigid_body", "mass", -6600.0))
    with pytest.raises(ConfigError) as err:
        load_vehicle(path)
    assert "rigid_body.mass" in str(err.value) and "-6600" in str(err.value)


def test_non_spd_inertia_names_the_key(tmp_path):
    bad = ((-10.0, 0.0, 0.0), (0.0, 100.0, 0.0), (0.0, 0.0, 100.0))
    path = _write(tmp_path, _edit(gm.remus100_design(), "rigid_body", "inertia_cg", bad))
    with pytest.raises(ConfigError) as err:
        load_vehicle(path)
    assert "rigid_body.inertia_cg" in str(err.value) and "positive definite" in str(err.value)


def test_missing_key_names_the_key(tmp_path):
    path = _write(tmp_path, _edit(gm.oid1_design(), "rigid_body", "displaced_volume", drop=True))
    with pytest.raises(ConfigError) as err:
        load_vehicle(path)
    assert "rigid_body.displaced_volume" in str(err.value) and "missing" in str(err.value)
