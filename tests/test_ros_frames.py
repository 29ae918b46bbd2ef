"""NED/FRD <-> ENU/FLU at the boundary (REP-103/105): known poses and the round trip."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridauv.runtime.ros_frames import enu_flu_to_ned_frd, ned_frd_to_enu_flu


def test_known_poses():
    # heading east, level: FLU coincides with ENU (identity); 5 m deep is z = -5 up
    p, q, v, w = ned_frd_to_enu_flu([10.0, 20.0, 5.0, 0.0, 0.0, math.pi / 2], [2.0, 0.1, 0.2, 0.01, 0.02, 0.03])
    assert np.allclose(p, [20.0, 10.0, -5.0]) and np.allclose(q, [0, 0, 0, 1], atol=1e-12)
    assert np.allclose(v, [2.0, -0.1, -0.2]) and np.allclose(w, [0.01, -0.02, -0.03])
    # heading north: yaw +90 deg about ENU z
    _, q, _, _ = ned_frd_to_enu_flu([0, 0, 0, 0, 0, 0.0], [0] * 6)
    assert np.allclose(q, [0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)])
    # nose up (theta > 0 in NED/FRD) is a negative rotation about FLU's y (left): the nose
    # (body x) points up in ENU
    _, q, _, _ = ned_frd_to_enu_flu([0, 0, 0, 0, 0.3, math.pi / 2], [0] * 6)
    x, y, z, qw = q
    nose_up = 2 * (x * z - y * qw)  # z component of the rotated body x axis
    assert math.isclose(nose_up, math.sin(0.3), rel_tol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3), st.floats(-3.1, 3.1), st.floats(-1.5, 1.5),
       st.floats(-3.1, 3.1), st.lists(st.floats(-10, 10), min_size=6, max_size=6))
def test_round_trip(pos, phi, theta, psi, nu):
    eta = np.array([*pos, phi, theta, psi])
    p, q, v, w = ned_frd_to_enu_flu(eta, nu)
    assert math.isclose(np.linalg.norm(q), 1.0, rel_tol=1e-12)
    eta2, nu2 = enu_flu_to_ned_frd(p, q, v, w)
    assert np.allclose(eta2[:3], eta[:3], atol=1e-9) and np.allclose(nu2, nu, atol=1e-12)
    assert np.allclose(np.angle(np.exp(1j * (eta2[3:] - eta[3:]))), 0.0, atol=1e-7)
