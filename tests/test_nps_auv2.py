"""NPS AUV II in coefficient form (issue 5): published behaviour, exactness, bad tables.

``healey_lienard_nu_dot`` below is an independent, explicit statement of the NPS AUV II
equations of motion (Healey and Lienard 1993, as the MSS ``npsauv`` model states them),
written term by term with numpy: the generic table machinery of
``hybridauv.vehicle.coefficients`` must reproduce it. Options reproduce the quadrature
and the sign slips of the MSS 2024 statement, to measure what they change (docs).
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import make_test_vehicle_dict
from hybridauv.actuators.models import (
    PROPELLER,
    SURFACE,
    _actuator_effectiveness,
    _actuator_forces,
    _effort_to_command,
)
from hybridauv.analysis.maneuvers import turning_circle_metrics
from hybridauv.core.config import toml_document, validate_mapping
from hybridauv.core.errors import ConfigError
from hybridauv.simulation.open_loop import run_open_loop
from hybridauv.simulation.plant import (
    build_plant,
    plant_derivative,
)
from hybridauv.vehicle.coefficients import (
    CoefficientArrays,
    CoefficientVehicle,
    coefficient_forces,
    parse_coefficient_name,
    _propeller_u_epsilon,
)
from hybridauv.vehicle.dynamics import MatrixHydro
from hybridauv.vehicle.forms import load_vehicle
from hybridauv.vehicle.params import Vehicle

RUDDER, STERN, BOW_P, BOW_S, PROP = range(5)


def nps_data() -> dict:
    """The shipped NPS AUV II file as a mapping (to edit in tests)."""
    path = resources.files("hybridauv.vehicle") / "data" / "nps_auv2.toml"
    return tomllib.loads(path.read_text())


@pytest.fixture(scope="module")
def nps() -> CoefficientVehicle:
    return load_vehicle("nps_auv2")


@pytest.fixture(scope="module")
def nps_plant(nps):
    return build_plant(nps)


# --------------------------------------------------------------------------- reference
def healey_lienard_nu_dot(data: dict, eta, nu, delta_r, delta_s, delta_bp, delta_bs, rpm,
                          mss_points: bool = False, mss_2024_signs: bool = False) -> np.ndarray:
    """nu_dot (6,) of NPS AUV II from its published equations, no current.

    ``delta_r`` in the published sign (positive: bow to port). ``mss_points``: cross-flow
    summed over the 11 points -L/2, -L/2 + L/10, ..., L/2 each weighted L/10 (MSS) instead
    of 10 strip middles. ``mss_2024_signs``: the MSS 2024 statement's +m(v p - u q + ...) in
    Z, -(Iz - Ix) p r in M and (w + x q) in the cross-flow pitch integral.
    """
    c = data["hydrodynamics"]["coefficients"]
    rho, g = data["environment"]["rho"], data["environment"]["g"]
    L = data["hydrodynamics"]["reference_length"]
    W, B = data["rigid_body"]["weight"], data["rigid_body"]["buoyancy"]
    m = W / g
    rg = np.array(data["rigid_body"]["r_g"], dtype=float)
    rb = np.array(data["rigid_body"]["r_b"], dtype=float)
    I0 = np.array(data["rigid_body"]["inertia_co"], dtype=float)
    cf = data["hydrodynamics"]["crossflow"]
    pm = data["hydrodynamics"]["propeller"]
    r2, r3, r4, r5 = (0.5 * rho * L**k for k in (2, 3, 4, 5))
    u, v, w, p, q, r = nu
    phi, theta = eta[3], eta[4]
    ds, dr, db = delta_s, delta_r, delta_bp + delta_bs
    n = rpm * 2 * math.pi / 60
    prop = pm["advance_gain"] * n / u
    ct = pm["ct_gain"] * L**2 * abs(prop) * prop / 2
    ct1 = pm["ct_gain"] * L**2 / 2
    eps = -1 + np.sign(n) / np.sign(u) * (math.sqrt(ct + 1) - 1) / (math.sqrt(ct1 + 1) - 1)
    x_prop = pm["cd0"] * (abs(prop) * prop - 1)

    X = (r4 * (c["Xpp"] * p * p + c["Xqq"] * q * q + c["Xrr"] * r * r + c["Xpr"] * p * r)
         + r3 * (c["Xwq"] * w * q + c["Xvp"] * v * p + c["Xvr"] * v * r)
         + r3 * u * (c["Xqds"] * q * ds + c["Xqdb2"] * q * db + c["Xrdr"] * r * dr)
         + r2 * (c["Xvv"] * v * v + c["Xww"] * w * w)
         + r2 * u * (c["Xvdr"] * v * dr + c["Xwds"] * w * ds + c["Xwdb2"] * w * db)
         + r2 * u * u * (c["Xdsds"] * ds * ds + c["Xdrdr"] * dr * dr)
         + eps * (r3 * c["Xqdsn"] * u * q * ds + r2 * (c["Xwdsn"] * u * w * ds + c["Xdsdsn"] * u * u * ds * ds))
         + r2 * u * u * x_prop)
    Y = (r4 * (c["Ypq"] * p * q + c["Yqr"] * q * r)
         + r3 * (c["Yp"] * u * p + c["Yr"] * u * r + c["Yvq"] * v * q + c["Ywp"] * w * p + c["Ywr"] * w * r)
         + r2 * (c["Yv"] * u * v + c["Yvw"] * v * w)
         + r2 * c["Ydr"] * u * u * dr)
    Z = (r4 * (c["Zpp"] * p * p + c["Zpr"] * p * r + c["Zrr"] * r * r)
         + r3 * (c["Zq"] * u * q + c["Zvp"] * v * p + c["Zvr"] * v * r)
         + r2 * (c["Zw"] * u * w + c["Zvv"] * v * v)
         + r2 * u * u * (c["Zds"] * ds + c["Zdb2"] * db)
         + eps * (r3 * c["Zqn"] * u * q + r2 * (c["Zwn"] * u * w + c["Zdsn"] * u * u * ds)))
    K = (r5 * (c["Kpq"] * p * q + c["Kqr"] * q * r)
         + r4 * (c["Kp"] * u * p + c["Kr"] * u * r + c["Kvq"] * v * q + c["Kwp"] * w * p + c["Kwr"] * w * r)
         + r3 * (c["Kv"] * u * v + c["Kvw"] * v * w)
         + r3 * u * u * c["Kdb2"] * db
         + eps * r4 * c["Kpn"] * u * p + r3 * u * u * c["Kprop"])
    Mm = (r5 * (c["Mpp"] * p * p + c["Mpr"] * p * r + c["Mrr"] * r * r)
          + r4 * (c["Muq"] * u * q + c["Mvp"] * v * p + c["Mvr"] * v * r)
          + r3 * (c["Muw"] * u * w + c["Mvv"] * v * v)
          + r3 * u * u * (c["Mds"] * ds + c["Mdb2"] * db)
          + eps * (r4 * c["Mqn"] * u * q + r3 * (c["Mwn"] * u * w + c["Mdsn"] * u * u * ds)))
    N = (r5 * (c["Npq"] * p * q + c["Nqr"] * q * r)
         + r4 * (c["Np"] * u * p + c["Nr"] * u * r + c["Nvq"] * v * q + c["Nwp"] * w * p + c["Nwr"] * w * r)
         + r3 * (c["Nv"] * u * v + c["Nvw"] * v * w)
         + r3 * u * u * (c["Ndr"] * dr + c["Nprop"]))
    tau = np.array([X, Y, Z, K, Mm, N], dtype=float)

    # Cross-flow drag, strip by strip.
    if mss_points:
        xs = np.linspace(-L / 2, L / 2, 11)
        dx = np.full(11, L / 10)
    else:
        edges = np.linspace(cf["x_aft"], cf["x_fore"], cf["strips"] + 1)
        xs, dx = 0.5 * (edges[1:] + edges[:-1]), np.diff(edges)
    for x, d in zip(xs, dx):
        vn, wn = v + x * r, w - x * q
        ucf = math.hypot(vn, wn)
        if ucf == 0.0:
            continue
        drag = 0.5 * rho * d * (cf["cd_y"] * cf["height"] * vn**2 + cf["cd_z"] * cf["width"] * wn**2) / ucf
        fy, fz = -drag * vn, -drag * wn
        tau += [0.0, fy, fz, 0.0, 0.0, x * fy]
        tau[4] += (drag * (w + x * q) * (-x)) if mss_2024_signs else -x * fz

    # Weight and buoyancy (body frame), moments about CO.
    R_T_down = np.array([-math.sin(theta), math.cos(theta) * math.sin(phi), math.cos(theta) * math.cos(phi)])
    tau[:3] += (W - B) * R_T_down
    tau[3:] += np.cross(rg, W * R_T_down) + np.cross(rb, -B * R_T_down)

    # Rigid body (Newton-Euler about CO): M_RB nu_dot + [m w x v + m w x (w x rg);
    # m rg x (w x v) + w x (I0 w)] = tau.
    vel, om = np.array([u, v, w]), np.array([p, q, r])
    tau[:3] -= m * np.cross(om, vel) + m * np.cross(om, np.cross(om, rg))
    tau[3:] -= m * np.cross(rg, np.cross(om, vel)) + np.cross(om, I0 @ om)
    if mss_2024_signs:
        tau[2] += 2 * m * (v * p - u * q + rg[0] * p * r + rg[1] * q * r - rg[2] * (p * p + q * q))
        tau[4] -= 2 * (I0[2, 2] - I0[0, 0]) * p * r
    S = np.array([[0, -rg[2], rg[1]], [rg[2], 0, -rg[0]], [-rg[1], rg[0], 0]])
    M_RB = np.block([[m * np.eye(3), -m * S], [m * S, I0]])
    M_A = np.zeros((6, 6))
    M_A[0, 0] = -r3 * c["Xudot"]
    M_A[1, 1], M_A[1, 3], M_A[1, 5] = -r3 * c["Yvdot"], -r4 * c["Ypdot"], -r4 * c["Yrdot"]
    M_A[2, 2], M_A[2, 4] = -r3 * c["Zwdot"], -r4 * c["Zqdot"]
    M_A[3, 1], M_A[3, 3], M_A[3, 5] = -r4 * c["Kvdot"], -r5 * c["Kpdot"], -r5 * c["Krdot"]
    M_A[4, 2], M_A[4, 4] = -r4 * c["Mwdot"], -r5 * c["Mqdot"]
    M_A[5, 1], M_A[5, 3], M_A[5, 5] = -r4 * c["Nvdot"], -r5 * c["Npdot"], -r5 * c["Nrdot"]
    return np.linalg.solve(M_RB + M_A, tau)


def _plant_nu_dot(plant, eta, nu, states):
    return plant_derivative(plant, np.concatenate([eta, nu, states]), states)[6:12]


state = st.tuples(
    st.floats(0.3, 2.5), st.floats(-0.4, 0.4), st.floats(-0.4, 0.4),  # u, v, w
    st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-0.3, 0.3),  # p, q, r
    st.floats(-0.6, 0.6), st.floats(-0.6, 0.6),  # phi, theta
    st.floats(-0.35, 0.35), st.floats(-0.35, 0.35), st.floats(-0.35, 0.35), st.floats(-0.35, 0.35),
    st.floats(50.0, 1500.0),  # rpm > 0: the published epsilon is real for n, u > 0
)


@settings(max_examples=80, deadline=None)
@given(state)
def test_table_reproduces_the_published_equations(nps_plant, s):
    u, v, w, p, q, r, phi, theta, rud, ds, dbp, dbs, rpm = s
    eta = np.array([0.0, 0.0, 10.0, phi, theta, 0.3])
    nu = np.array([u, v, w, p, q, r])
    # The file's rudder is the published delta_r with the sign turned (symbol_weight -1).
    ref = healey_lienard_nu_dot(nps_data(), eta, nu, -rud, ds, dbp, dbs, rpm)
    got = _plant_nu_dot(nps_plant, eta, nu, [rud, ds, dbp, dbs, rpm])
    assert np.allclose(got, ref, rtol=1e-9, atol=1e-12 * (1.0 + np.abs(ref).max()))


def test_reference_sees_the_mss_options(nps_plant):
    """The reference's MSS options change the answer (so the docs' comparisons mean something)."""
    eta = np.array([0.0, 0.0, 10.0, 0.05, -0.1, 0.0])
    nu = np.array([1.8, 0.2, 0.1, 0.05, 0.04, -0.1])
    base = healey_lienard_nu_dot(nps_data(), eta, nu, 0.1, 0.05, 0.0, 0.0, 1400)
    for opt in ({"mss_points": True}, {"mss_2024_signs": True}):
        other = healey_lienard_nu_dot(nps_data(), eta, nu, 0.1, 0.05, 0.0, 0.0, 1400, **opt)
        assert np.max(np.abs(other - base)) > 1e-4


# --------------------------------------------------------------------------- propeller model
@settings(max_examples=100, deadline=None)
@given(st.floats(0.05, 3.0), st.floats(1.0, 1500.0))
def test_u_epsilon_is_the_published_epsilon_times_u(nps_plant, u, rpm):
    data = nps_data()
    pm, L = data["hydrodynamics"]["propeller"], data["hydrodynamics"]["reference_length"]
    n = rpm * 2 * math.pi / 60
    prop = pm["advance_gain"] * n / u
    ct, ct1 = pm["ct_gain"] * L**2 * prop * prop / 2, pm["ct_gain"] * L**2 / 2
    eps = -1 + (math.sqrt(ct + 1) - 1) / (math.sqrt(ct1 + 1) - 1)
    assert _propeller_u_epsilon(nps_plant.hydro, u, rpm) == pytest.approx(u * eps, rel=1e-10, abs=1e-12)


def test_epsilon_vanishes_at_the_self_propelled_point_and_is_finite_at_rest(nps_plant):
    coef = nps_plant.hydro
    rpm = 1200.0
    u_sp = 0.012 * rpm * 2 * math.pi / 60  # prop = 1
    assert _propeller_u_epsilon(coef, u_sp, rpm) == pytest.approx(0.0, abs=1e-12)
    at_rest = _propeller_u_epsilon(coef, 0.0, rpm)
    assert math.isfinite(at_rest) and at_rest > 0.0
    # Continuous through u = 0 and for reversed shaft speed (where the printed formula is complex).
    assert _propeller_u_epsilon(coef, 1e-9, rpm) == pytest.approx(at_rest, rel=1e-6)
    assert math.isfinite(_propeller_u_epsilon(coef, 1.5, -1500.0))
    assert _propeller_u_epsilon(coef, 1.0, 0.0) == -1.0  # no propeller: epsilon = -1


def test_self_propelled_speed_at_full_rpm(nps):
    """At 1500 rpm thrust balances drag where prop = 1, u = k n = 1.885 m/s: an exact trim."""
    u_sp = 0.012 * 1500 * 2 * math.pi / 60
    log = run_open_loop(nps, {"propeller_rpm": 1500.0}, 100.0, speed=u_sp, sample_dt=1.0)
    assert np.allclose(log["u"], u_sp, rtol=1e-12)
    for col in ("z", "theta", "v", "w", "p", "q", "r", "phi"):
        assert np.max(np.abs(log[col])) < 1e-12, col
    # From 2 m/s it slows down to that speed (surge time constant about 30 s).
    log = run_open_loop(nps, {"propeller_rpm": 1500.0}, 300.0, speed=2.0, h=0.05, sample_dt=1.0)
    assert log["u"][-1] == pytest.approx(u_sp, rel=1e-4)


# --------------------------------------------------------------------------- manoeuvres
@pytest.fixture(scope="module")
def turning_circle(nps):
    log = run_open_loop(nps, {"rudder": math.radians(10.0), "propeller_rpm": 1500.0}, 250.0, speed=2.0,
                        sample_dt=0.1)
    return log, turning_circle_metrics(log.t, log["x"], log["y"], log["psi"], log["u"], log["v"], log["r"])


def test_turning_circle_10deg_rudder(turning_circle):
    """10 deg rudder, 1500 rpm, from 2 m/s: a steady starboard turn of about 58.7 m diameter.

    (docs/vehicles.md: 58.7 m steady, 58.8 m tactical, r = 0.0557 rad/s, 1.64 m/s; the same
    equations with MSS's cross-flow quadrature give a smaller circle, see the docs.)
    """
    log, m = turning_circle
    assert m.steady_diameter == pytest.approx(58.7, abs=1.0)
    assert m.tactical_diameter == pytest.approx(m.steady_diameter, rel=0.05)
    assert m.steady_turn_rate > 0.0  # positive rudder: bow to starboard (project convention)
    assert m.steady_turn_rate == pytest.approx(0.0557, rel=0.03)
    assert m.steady_speed == pytest.approx(1.64, abs=0.03)  # speed lost in the turn
    # Steady: the turn rate over the last 100 s varies by under 1 %.
    last = log.t > log.t[-1] - 100.0
    assert np.ptp(log["r"][last]) < 0.01 * abs(m.steady_turn_rate)
    # The turn is not flat: with planes at zero the vehicle sinks in the turn (Z_rr r^2, Z_vr v r).
    assert log["z"][-1] > 5.0


def test_turning_circle_with_the_mss_quadrature():
    """MSS sums the cross-flow over 11 points -L/2..L/2 each weighted L/10 (1.1 L of hull):
    the same as 11 strips from -0.55 L to 0.55 L. That extra yaw damping widens the circle
    from 58.7 m to 60.0 m (the explicit reference gives 59.96 m, docs/vehicles.md)."""
    data = nps_data()
    data["hydrodynamics"]["crossflow"].update(x_aft=-0.55 * 5.3, x_fore=0.55 * 5.3, strips=11)
    mss = validate_mapping(CoefficientVehicle, data, "<NPS, MSS quadrature>")
    eta = np.array([0.0, 0.0, 5.0, 0.1, -0.05, 0.0])
    nu = np.array([1.7, 0.15, -0.05, 0.02, 0.03, 0.06])
    ref = healey_lienard_nu_dot(nps_data(), eta, nu, -0.1, 0.05, 0.02, 0.0, 1400.0, mss_points=True)
    got = _plant_nu_dot(build_plant(mss), eta, nu, [0.1, 0.05, 0.02, 0.0, 1400.0])
    assert np.allclose(got, ref, rtol=1e-9, atol=1e-12)
    log = run_open_loop(mss, {"rudder": math.radians(10.0), "propeller_rpm": 1500.0}, 250.0, speed=2.0)
    m = turning_circle_metrics(log.t, log["x"], log["y"], log["psi"], log["u"], log["v"], log["r"])
    assert m.steady_diameter == pytest.approx(59.96, abs=0.2)


def test_mirrored_rudder_mirrors_the_turn(nps, turning_circle):
    """Mirror symmetry: exact without the products of inertia Ixy, Iyz (which break it), and
    to 1e-4 with them."""
    log, m = turning_circle
    cmds = {"rudder": math.radians(-10.0), "propeller_rpm": 1500.0}
    mirror = run_open_loop(nps, cmds, 250.0, speed=2.0, sample_dt=0.1)
    span = np.abs(log["y"]).max()
    assert np.allclose(mirror["y"], -log["y"], atol=1e-4 * span)
    data = nps_data()
    I = data["rigid_body"]["inertia_co"]
    I[0][1] = I[1][0] = I[1][2] = I[2][1] = 0.0
    sym = validate_mapping(CoefficientVehicle, data, "<symmetric NPS>")
    logs = [run_open_loop(sym, {**cmds, "rudder": a}, 100.0, speed=2.0, sample_dt=0.5)
            for a in (math.radians(10.0), math.radians(-10.0))]
    assert np.allclose(logs[1]["y"], -logs[0]["y"], atol=1e-9 * np.abs(logs[0]["y"]).max())
    assert np.allclose(logs[1]["z"], logs[0]["z"], atol=1e-9 * np.abs(logs[0]["z"]).max())
    assert np.allclose(logs[1]["phi"], -logs[0]["phi"], atol=1e-12)


def test_dive_at_5deg_stern_plane(nps):
    """5 deg stern plane, 1500 rpm, from 2 m/s: a steady dive of 0.830 m/s at -27.7 deg pitch.

    The steady state is the balance of the plane's moment and the Munk moment M_uw u w
    against the metacentric moment z_G W sin(theta) (checked below), and of the plane's
    lift against the hull's Z_w u w.
    """
    log = run_open_loop(nps, {"stern_plane": math.radians(5.0), "propeller_rpm": 1500.0}, 250.0, speed=2.0,
                        sample_dt=0.5)
    t, z = log.t, log["z"]
    last = t > t[-1] - 50.0
    rate = np.polyfit(t[last], z[last], 1)[0]
    assert rate == pytest.approx(0.830, abs=0.01)
    theta = log["theta"][-1]
    assert math.degrees(theta) == pytest.approx(-27.7, abs=0.3)
    # Moment balance at the end: plane + Munk + restoring = 0 (q, p, r -> 0).
    data = nps_data()
    c, L, rho = data["hydrodynamics"]["coefficients"], 5.3, 1025.0
    u, w = log["u"][-1], log["w"][-1]
    r3 = 0.5 * rho * L**3
    eps = _propeller_u_epsilon(build_plant(nps).hydro, u, 1500.0) / u
    d = math.radians(5.0)
    plane_and_munk = r3 * u * u * d * (c["Mds"] + eps * c["Mdsn"]) + r3 * u * w * (c["Muw"] + eps * c["Mwn"])
    restoring = -0.061 * 53400.0 * math.sin(theta)
    assert plane_and_munk + restoring == pytest.approx(0.0, abs=0.01 * abs(restoring))


# --------------------------------------------------------------------------- allocation API
def test_surface_effectiveness_matches_the_table(nps, nps_plant):
    """dtau/d(delta) from _actuator_effectiveness = finite difference of the table at straight flight."""
    act, coef = nps_plant.act, nps_plant.hydro
    u = 1.8
    nu_r = np.array([u, 0, 0, 0, 0, 0.0])
    rpm_sp = u / 0.012 * 60 / (2 * math.pi)  # self-propelled: epsilon = 0
    for j in (RUDDER, STERN, BOW_P, BOW_S):
        assert act.kind[j] == SURFACE
        b = np.zeros(6)
        lo, hi = _actuator_effectiveness(act, j, nu_r, b)
        assert (lo, hi) == pytest.approx((-math.radians(20), math.radians(20)))
        s_plus = np.array([0, 0, 0, 0, rpm_sp])
        s_minus = s_plus.copy()
        s_plus[j], s_minus[j] = 1e-6, -1e-6
        fd = (coefficient_forces(coef, nu_r, s_plus) - coefficient_forces(coef, nu_r, s_minus)) / 2e-6
        assert np.allclose(b, fd, rtol=1e-5, atol=1e-6)
        assert np.dot(b[:3], act.direction[j]) > 0.0  # along the nominal lift direction
    b = np.zeros(6)
    _actuator_effectiveness(act, RUDDER, nu_r, b)
    assert b[5] > 0.0  # positive rudder: bow to starboard
    _actuator_effectiveness(act, STERN, nu_r, b)
    assert b[4] < 0.0 and b[2] < 0.0  # stern plane: lift at the tail, nose down
    _actuator_effectiveness(act, BOW_P, nu_r, b)
    assert b[4] > 0.0  # bow plane: nose up
    _actuator_effectiveness(act, STERN, np.zeros(6), b)
    assert np.all(b == 0.0)  # no authority at rest


def test_propeller_effort_round_trip(nps_plant):
    act = nps_plant.act
    assert act.kind[PROP] == PROPELLER
    nu_r = np.array([1.5, 0, 0, 0, 0, 0.0])
    b = np.zeros(6)
    lo, hi = _actuator_effectiveness(act, PROP, nu_r, b)
    assert np.allclose(b, [1, 0, 0, 0, 0, 0])
    c_t = 0.5 * 1025 * 5.3**2 * 0.00385 * 0.012**2
    assert hi == pytest.approx(c_t * (1500 * 2 * math.pi / 60) ** 2, rel=1e-12) and lo == -hi
    for thrust in (-150.0, 0.0, 20.0, 150.0):
        rpm = _effort_to_command(act, PROP, nu_r, thrust)
        states = np.zeros(5)
        states[PROP] = rpm
        tau = np.zeros(6)
        _actuator_forces(act, states, nu_r, tau)
        assert tau[0] == pytest.approx(thrust, abs=1e-9)
    assert _effort_to_command(act, PROP, nu_r, 1e6) == 1500.0  # clamped


# --------------------------------------------------------------------------- exactness
def _both_forms():
    """A small vehicle in matrix form and the same vehicle written as a coefficient table.

    Matrix form: diagonal added mass (full C_A), quadratic damping, cross-flow, hull lift,
    no linear damping (a coefficient table scales everything with a velocity squared).
    """
    d = make_test_vehicle_dict()
    d["damping"].pop("linear_diagonal", None)
    d["damping"].pop("linear", None)
    d["damping"]["quadratic"] = [12.0, 30.0, 35.0, 0.4, 9.0, 8.0]
    matrix = validate_mapping(Vehicle, d, "<matrix form>")
    rho = matrix.environment.rho
    L = 1.7  # any reference length: the table is scaled by it and back
    s = {k: 0.5 * rho * L**k for k in (2, 3, 4, 5)}
    a = np.diag(matrix.added_mass.as_array())
    dq = d["damping"]["quadratic"]
    hl, cf = d["damping"]["hull_lift"], d["damping"]["crossflow"]
    cl = 0.5 * rho * hl["area"] * hl["cl_alpha"]
    table = {
        "Xudot": -a[0] / s[3], "Yvdot": -a[1] / s[3], "Zwdot": -a[2] / s[3],
        "Kpdot": -a[3] / s[5], "Mqdot": -a[4] / s[5], "Nrdot": -a[5] / s[5],
        # -C_A(nu_r) nu_r of a diagonal M_A (Fossen 2021, eq. 6.43), term by term.
        "Xvr": a[1] / s[3], "Xwq": -a[2] / s[3],
        "Yr": -a[0] / s[3], "Ywp": a[2] / s[3],
        "Zq": a[0] / s[3], "Zvp": -a[1] / s[3],
        "Kvw": (a[1] - a[2]) / s[3], "Kqr": (a[4] - a[5]) / s[5],
        "Muw": (a[2] - a[0]) / s[3], "Mpr": (a[5] - a[3]) / s[5],
        "Nuv": (a[0] - a[1]) / s[3], "Npq": (a[3] - a[4]) / s[5],
        # quadratic damping -d_i |nu_i| nu_i
        "Xu|u|": -dq[0] / s[2], "Yv|v|": -dq[1] / s[2], "Zw|w|": -dq[2] / s[2],
        "Kp|p|": -dq[3] / s[5], "Mq|q|": -dq[4] / s[5], "Nr|r|": -dq[5] / s[5],
        # hull lift -c |u| (v, w) at x_cp
        "Y|u|v": -cl / s[2], "Z|u|w": -cl / s[2], "N|u|v": -cl * hl["x_cp"] / s[3], "M|u|w": cl * hl["x_cp"] / s[3],
        # required, zero in this vehicle
        "Zw": 0.0, "Kp": 0.0, "Mq": 0.0, "Nr": 0.0, "Yv": 0.0,
    }
    rb = d["rigid_body"]
    coeff = {
        "form": "coefficients",
        "vehicle": d["vehicle"],
        "rigid_body": {"mass": rb["mass"], "displaced_volume": rb["displaced_volume"], "r_g": rb["r_g"],
                       "r_b": rb["r_b"], "inertia_cg": rb["inertia_cg"]},
        "hydrodynamics": {
            "reference_length": L,
            "coefficients": table,
            "crossflow": {"cd_y": cf["cd"], "cd_z": cf["cd"], "height": cf["diameter"], "width": cf["diameter"],
                          "x_aft": cf["x_aft"], "x_fore": cf["x_fore"], "strips": cf["strips"]},
        },
        "actuators": d["actuators"],  # physical actuator models work in both forms
    }
    return matrix, validate_mapping(CoefficientVehicle, coeff, "<coefficient form>")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0), min_size=6, max_size=6),
       st.lists(st.floats(-0.7, 0.7), min_size=3, max_size=3),
       st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3))
def test_coefficient_form_reproduces_matrix_form(nu, angles, current):
    matrix, coeff = _both_forms()
    pm, pc = build_plant(matrix), build_plant(coeff)
    assert isinstance(pm.hydro, MatrixHydro) and isinstance(pc.hydro, CoefficientArrays)
    assert np.allclose(pc.body.M_RB + pc.body.M_A, pm.body.M_RB + pm.body.M_A, rtol=1e-13, atol=1e-12)
    x = np.zeros(12 + pm.n_act)
    x[3:6] = angles
    x[6:12] = nu
    x[12:] = [900.0, 5.0, 0.1, -0.05]
    cmd = np.array([1000.0, 0.0, 0.2, 0.0])
    outs = []
    for plant in (pm, pc):
        outs.append(plant_derivative(plant, x, cmd, current))
    assert np.allclose(outs[1], outs[0], rtol=1e-11, atol=1e-11 * (1 + np.abs(outs[0]).max()))


def test_coefficient_form_reproduces_matrix_form_over_a_run():
    matrix, coeff = _both_forms()
    cmds = {"propeller": 1300.0, "rudder": 0.2, "stern_plane": -0.1, "tunnel": 8.0}
    logs = [run_open_loop(v, cmds, 60.0, speed=1.2, current_ned=(0.2, -0.1, 0.0)) for v in (matrix, coeff)]
    for col in ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"):
        a, b = logs[0][col], logs[1][col]
        assert np.allclose(b, a, rtol=1e-9, atol=1e-9 * (1 + np.abs(a).max())), col
    assert abs(logs[0]["psi"][-1]) > 1.0  # a real manoeuvre, not a trivial one


# --------------------------------------------------------------------------- names
@pytest.mark.parametrize("name, factors, order", [
    ("Yv", (0, 1), 2),  # u v
    ("Yvw", (1, 2), 2),
    ("Zds", (0, 0, 14 + 1), 2),  # u^2 delta_s (symbols sorted: dr -> z[14], ds -> z[15], |dr| -> z[16])
    ("Mqn", (13, 4), 4),  # (u eps) q
    ("Xdsdsn", (13, 0, 14 + 1, 14 + 1), 2),
    ("Kpdot", (), 5),
    ("Nvdot", (), 4),
    ("Xu|u|", (0, 6), 2),
    ("Nprop", (0, 0), 3),
    ("Y|dr|uv", (0, 1, 14 + 2 + 0), 2),
])
def test_name_grammar(name, factors, order):
    t = parse_coefficient_name(name, 1.0, ("dr", "ds"), has_propeller=True)
    assert t.order == order
    assert tuple(sorted(t.factors)) == tuple(sorted(factors))


# --------------------------------------------------------------------------- bad tables
def _write(tmp_path, data) -> str:
    path = tmp_path / "bad.toml"
    path.write_text(toml_document(data))
    return str(path)


def test_file_round_trip(tmp_path):
    assert isinstance(load_vehicle(_write(tmp_path, nps_data())), CoefficientVehicle)


@pytest.mark.parametrize("change, expect", [
    ({"Yvx": 0.1}, ["hydrodynamics.coefficients.Yvx", "cannot read 'x'"]),
    ({"Qv": 0.1}, ["hydrodynamics.coefficients.Qv", "starts with one of"]),
    ({"Yvvv": 0.1}, ["hydrodynamics.coefficients.Yvvv", "order 3"]),
    ({"Xudotv": 0.1}, ["hydrodynamics.coefficients.Xudotv", "stands alone"]),
    ({"Zvvn": 0.1}, ["hydrodynamics.coefficients.Zvvn", "needs a factor u"]),
    ({"Zwnn": 0.1}, ["hydrodynamics.coefficients.Zwnn", "at most once"]),
    ({"Xprop": 0.1}, ["hydrodynamics.coefficients.Xprop", "propeller model"]),
    ({"Yuv": 0.1}, ["hydrodynamics.coefficients.Yuv", "'Yuv' and 'Yv' are the same term"]),
    ({"Ydx": 0.1}, ["hydrodynamics.coefficients.Ydx", "cannot read"]),
])
def test_bad_coefficient_is_named(tmp_path, change, expect):
    data = nps_data()
    data["hydrodynamics"]["coefficients"].update(change)
    with pytest.raises(ConfigError) as err:
        load_vehicle(_write(tmp_path, data))
    msg = str(err.value)
    assert "bad.toml" in msg
    for e in expect:
        assert e in msg, msg


@pytest.mark.parametrize("missing", ["Nrdot", "Yv", "Mq"])
def test_missing_required_coefficient_is_named(tmp_path, missing):
    data = nps_data()
    coefs = data["hydrodynamics"]["coefficients"]
    coefs.pop("Muq" if missing == "Mq" else missing)
    with pytest.raises(ConfigError, match=rf"hydrodynamics\.coefficients\.{missing} = '\(not given\)': required coefficient"):
        load_vehicle(_write(tmp_path, data))


def test_epsilon_term_without_propeller_model(tmp_path):
    data = nps_data()
    del data["hydrodynamics"]["propeller"]
    data["actuators"] = [a for a in data["actuators"] if a["kind"] != "table_propeller"]
    with pytest.raises(ConfigError, match=r"coefficients\.Zqn.*no \[hydrodynamics\.propeller\]"):
        load_vehicle(_write(tmp_path, data))


def test_ambiguous_symbol_is_refused(tmp_path):
    data = nps_data()
    data["actuators"][1]["symbol"] = "dot"  # then 'Yvdot' reads as v-dot or v x dot
    with pytest.raises(ConfigError, match="reads two ways"):
        load_vehicle(_write(tmp_path, data))


def test_wrong_sign_of_added_mass_is_refused(tmp_path):
    data = nps_data()
    data["hydrodynamics"]["coefficients"]["Zwdot"] = 0.9
    with pytest.raises(ConfigError, match="not positive definite"):
        load_vehicle(_write(tmp_path, data))


def test_lift_direction_must_agree_with_the_table(tmp_path):
    data = nps_data()
    data["actuators"][1]["lift_direction"] = [0.0, 0.0, 1.0]
    with pytest.raises(ConfigError, match=r"actuators\.1\.lift_direction.*stern_plane"):
        load_vehicle(_write(tmp_path, data))


def test_surface_symbol_must_be_used_by_the_table(tmp_path):
    data = nps_data()
    tab = dict(data["actuators"][1], name="trim_tab", symbol="dt")  # no table term uses dt
    data["actuators"].append(tab)
    with pytest.raises(ConfigError, match=r"actuators\.5\.symbol = 'dt'.*no coefficient is linear in 'dt'"):
        load_vehicle(_write(tmp_path, data))


def test_unknown_form_and_unknown_key(tmp_path):
    data = nps_data()
    data["form"] = "tables"
    with pytest.raises(ConfigError, match=r"form = 'tables'.*matrix.*coefficients"):
        load_vehicle(_write(tmp_path, data))
    data = nps_data()
    data["hydrodynamics"]["crossflow"]["cdy"] = 0.5
    with pytest.raises(ConfigError, match=r"hydrodynamics\.crossflow\.cdy.*unknown key"):
        load_vehicle(_write(tmp_path, data))


def test_propeller_model_must_name_the_table_propeller(tmp_path):
    data = nps_data()
    data["hydrodynamics"]["propeller"]["actuator"] = "rudder"
    with pytest.raises(ConfigError, match=r"hydrodynamics\.propeller\.actuator = 'rudder'"):
        load_vehicle(_write(tmp_path, data))


# --------------------------------------------------------------------------- CLI
def test_cli_maneuver(tmp_path):
    from click.testing import CliRunner

    from hybridauv.cli.main import main

    out = tmp_path / "nps.csv"
    res = CliRunner().invoke(main, ["maneuver", "nps_auv2", "--duration", "20", "--speed", "2",
                                    "--set", "rudder=10deg", "--set", "propeller_rpm=1500",
                                    "--set", "stern_plane=0", "--set", "bow_plane_port=0",
                                    "--set", "bow_plane_starboard=0", "--out", str(out), "--no-plot"])
    assert res.exit_code == 0, res.output
    import pandas as pd

    frame = pd.read_csv(out)
    assert list(frame.columns[:13]) == ["t", "x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"]
    assert frame["r"].iloc[-1] > 0.03
    assert frame["rudder"].iloc[-1] == pytest.approx(math.radians(10.0))


# --------------------------------------------------------------------------- control stack
# Controller files for NPS AUV II (built-ins; see docs/vehicles.md, "NPS AUV II under the
# control stack"): the output of the gain procedure (hybridauv design nps_auv2; the test
# that the shipped files are its output is in tests/test_design.py).
NPS_CONTROLLERS = ("msc_nps_auv2", "splane_nps_auv2", "pid_nps_auv2")
DESIGN_SPEED = 1.8  # m/s, u*: NPS AUV II's cruise speed
PLANES = ("bow_plane_port", "bow_plane_starboard", "stern_plane")


@pytest.fixture(scope="module")
def nps_configs(nps):
    from hybridauv.control.laws import load_controller

    return {n: load_controller(n, vehicle=nps) for n in NPS_CONTROLLERS}


def _in_band_from(t, err, band):
    bad = np.nonzero(err > band)[0]
    return 0.0 if bad.size == 0 else (t[bad[-1] + 1] if bad[-1] + 1 < t.size else math.inf)


@pytest.mark.parametrize("name", NPS_CONTROLLERS)
def test_closed_loop_depth_step(nps, nps_configs, name):
    """Depth 0 -> 5 m at 1.8 m/s by the planes alone: in 0.25 m from 180 s, no overshoot."""
    from hybridauv.simulation.closed_loop import run_closed_loop

    log = run_closed_loop(nps, nps_configs[name], (DESIGN_SPEED, 0.0, 5.0), 400.0, nu0=[DESIGN_SPEED, 0, 0, 0, 0, 0])
    z = log["z"]
    assert _in_band_from(log.t, np.abs(z - 5.0), 0.25) <= 180.0
    assert z.max() <= 5.25 and abs(z[-1] - 5.0) <= 0.05
    assert np.all(np.abs(log["u"][log.t >= 100.0] - DESIGN_SPEED) <= 0.1)
    assert np.all(np.abs(log["psi"]) <= math.radians(1.0))


def test_msc_pitch_with_the_yaw_exponent_limit_cycles(nps, nps_configs):
    """Why the procedure gives pitch the vertical plane's alpha3 = 0.8, not yaw's alpha6 = 5:
    with alpha5 = 5 the MSC's pitch feedback is exp(5 u_n^2) = 95 x the S-plane's at 1.8 m/s
    (u_ref = the 1.885 m/s maximum), and the planes limit-cycle over most of their +-20 deg at
    the control period (within the feedback bound Ks that every law shares, issue 18); the
    drag costs speed and the depth step settles short. The shipped MSC holds the planes still."""
    from hybridauv.control.laws import controller_from_mapping
    from hybridauv.simulation.closed_loop import run_closed_loop

    data = nps_configs["msc_nps_auv2"].model_dump()
    data["pitch"]["alpha"] = 5.0
    stiff = controller_from_mapping(data)
    logs = {k: run_closed_loop(nps, c, (DESIGN_SPEED, 0.0, 5.0), 400.0, nu0=[DESIGN_SPEED, 0, 0, 0, 0, 0])
            for k, c in (("alpha5", stiff), ("shipped", nps_configs["msc_nps_auv2"]))}
    late = logs["alpha5"].t >= 300.0
    assert np.ptp(logs["alpha5"]["cmd_stern_plane"][late]) >= math.radians(20.0)
    assert np.ptp(logs["shipped"]["cmd_stern_plane"][late]) <= math.radians(1.0)
    assert logs["alpha5"]["u"][late].mean() < logs["shipped"]["u"][late].mean() - 0.015


@pytest.mark.parametrize("name", NPS_CONTROLLERS)
def test_closed_loop_heading_step(nps, nps_configs, name):
    """Heading 0 -> 45 deg at 1.8 m/s, depth held at 5 m: in 2.25 deg from 90 s, max 50 deg."""
    from hybridauv.simulation.closed_loop import run_closed_loop

    target = math.radians(45.0)
    log = run_closed_loop(nps, nps_configs[name], (DESIGN_SPEED, target, 5.0), 300.0,
                          eta0=[0, 0, 5, 0, 0, 0], nu0=[DESIGN_SPEED, 0, 0, 0, 0, 0])
    psi = log["psi"]
    assert _in_band_from(log.t, np.abs(psi - target), math.radians(2.25)) <= 90.0
    assert psi.max() <= math.radians(50.0) and abs(psi[-1] - target) <= math.radians(0.5)
    assert np.all(np.abs(log["z"] - 5.0) <= 0.5)


@pytest.mark.parametrize("name", NPS_CONTROLLERS)
def test_closed_loop_speed_step(nps, nps_configs, name):
    """Speed 1.5 -> 1.8 m/s at 5 m: in 0.05 m/s from 100 s, max 1.9 m/s."""
    from hybridauv.simulation.closed_loop import run_closed_loop

    log = run_closed_loop(nps, nps_configs[name], (DESIGN_SPEED, 0.0, 5.0), 300.0,
                          eta0=[0, 0, 5, 0, 0, 0], nu0=[1.5, 0, 0, 0, 0, 0])
    u = log["u"]
    assert _in_band_from(log.t, np.abs(u - DESIGN_SPEED), 0.05) <= 100.0
    assert u.max() <= 1.9 and abs(u[-1] - DESIGN_SPEED) <= 0.005


@pytest.mark.parametrize("speed", [0.0, 0.3])
def test_without_speed_the_stack_knows_what_the_surfaces_can_give(nps, nps_configs, speed):
    """No tunnel thrusters: 100 % of a feedback term is the authority the surfaces have at
    the measured speed (0 at rest), so the demand never pretends more than they can give."""
    from hybridauv.stack.stack import ControlStack

    stack = ControlStack(nps, nps_configs["msc_nps_auv2"])
    state = stack.reset()
    meas = np.zeros(12)
    meas[6] = speed
    for k in range(3):
        cmd, state, d = stack.step(state, 0.5 * k, meas, (speed, math.radians(30.0), 5.0))
    # What the planes and the rudder can give at this speed, at full deflection.
    act, names, b = build_plant(nps).act, [a.name for a in nps.actuators], np.zeros(6)
    full = {"Z": 0.0, "N": 0.0}
    for label, dof, group in (("Z", 2, PLANES), ("N", 5, ("rudder",))):
        for n in group:
            lo, hi = _actuator_effectiveness(act, names.index(n), np.array([speed, 0, 0, 0, 0, 0.0]), b)
            full[label] += abs(b[dof]) * hi
    for label in ("Z", "N"):
        assert d[f"authority_{label}"] == pytest.approx(full[label], rel=1e-9, abs=1e-12)
        limit = stack.arrays.settings.output_limit[2 if label == "Z" else 5] / 100.0
        assert abs(d[f"demand_{label}"]) <= limit * full[label] + 1e-9
        assert abs(d[f"achieved_{label}"]) <= full[label] * (1 + 1e-6) + 1e-9
    if speed == 0.0:
        assert d["achieved_Z"] == 0.0 and d["achieved_N"] == 0.0 and d["demand_N"] == 0.0
