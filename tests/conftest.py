"""Shared fixtures: a small, fully specified test vehicle (independent of shipped data); and
which tests must run at normal priority, one at a time (the ``realtime`` mark, see
:func:`pytest_collection_modifyitems`)."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np
import pytest

from hybridauv.core.config import validate_mapping
from hybridauv.vehicle.params import Vehicle


def make_test_vehicle_dict(zg: float = 0.02, with_current_terms: bool = True) -> dict:
    """A 2 m torpedo with a propeller, a tunnel thruster, a rudder and a stern plane.

    Symmetric about the x-z plane (port/starboard), bottom-heavy by ``zg``.
    """
    L, D, m = 2.0, 0.25, 80.0
    V = m / 1025.0
    Ixx, Iyy = 0.5 * m * (D / 2) ** 2, m * (L**2) / 20.0
    return {
        "vehicle": {"name": "testsub", "length": L, "diameter": D, "cruise_speed": 1.5, "max_speed": 2.5},
        "rigid_body": {
            "mass": m, "displaced_volume": V, "r_g": [0.0, 0.0, zg], "r_b": [0.0, 0.0, 0.0],
            "inertia_cg": [[Ixx, 0.0, 0.0], [0.0, Iyy, 0.0], [0.0, 0.0, Iyy]],
        },
        "added_mass": {"diagonal": [2.0, 70.0, 70.0, 0.1, 18.0, 18.0]},
        "damping": {
            "linear_diagonal": [5.0, 40.0, 40.0, 2.0, 20.0, 20.0],
            "quadratic": [12.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            "crossflow": {"cd": 1.1, "diameter": D, "x_aft": -1.0, "x_fore": 1.0, "strips": 10},
            "hull_lift": {"area": 0.3, "cl_alpha": 1.0, "x_cp": 0.3},
        },
        "actuators": [
            {"name": "propeller", "kind": "propeller", "position": [-1.0, 0.0, 0.0], "diameter": 0.15,
             "kt0": 0.4, "kt_slope": -0.3, "kq0": 0.05, "kq_slope": -0.03, "wake_fraction": 0.05,
             "reverse_factor": 0.6, "torque_sign": 0, "rpm_limit": 1500.0, "time_constant": 0.2},
            {"name": "tunnel", "kind": "tunnel_thruster", "position": [0.6, 0.0, 0.0],
             "direction": [0.0, 0.0, 1.0], "max_thrust": 20.0, "speed_loss": 1.0, "time_constant": 0.1},
            {"name": "rudder", "kind": "surface", "position": [-0.95, 0.0, 0.0], "lift_direction": [0.0, 1.0, 0.0],
             "area": 0.02, "cl_alpha": 3.0, "cd0": 0.01, "angle_limit_deg": 30.0, "stall_angle_deg": 20.0,
             "time_constant": 0.1},
            {"name": "stern_plane", "kind": "surface", "position": [-0.95, 0.0, 0.0],
             "lift_direction": [0.0, 0.0, 1.0], "area": 0.02, "cl_alpha": 3.0, "cd0": 0.01,
             "angle_limit_deg": 30.0, "stall_angle_deg": 20.0, "time_constant": 0.1},
        ],
    }


#: Test modules whose tests start real nodes on the wall clock (onboard, vehicle-sim, sil,
#: their recorders), bind free TCP ports on 127.0.0.1 (picked by ``free_tcp_port``, which a
#: second worker could pick too before the first binds it) or time a reaction against a
#: deadline. `make test` runs them one at a time in a step of their own at normal priority,
#: beside the parallel step at nice 10: under a second busy worker of equal priority the nodes
#: miss control periods (``test_sil_matches_the_in_process_run``) and the 2 s stops run out.
REALTIME_MODULES = frozenset({
    "test_onboard_processes.py", "test_onboard_faults.py", "test_sil_truth.py", "test_errors_interrupts.py",
    "test_errors_cluster.py", "test_forked_workers.py",
})
#: Single tests of that kind in modules that are otherwise ordinary (a sil run; a 2 s stop).
REALTIME_TESTS = frozenset({
    "test_own_vehicle.py::test_sil_runs_the_scenario_on_another_vehicle_with_its_health",
    "test_robustness.py::test_ctrl_c_stops_robustness_within_2_s",
    # the node's main loop on the wall clock, its send delay within 5 ms: 5.2 ms once in CI at nice 10
    "test_onboard_node.py::test_the_main_loop_keeps_an_absolute_schedule_and_sends_the_safe_command_on_stop",
})


@pytest.hookimpl(tryfirst=True)  # before `-m` deselects by mark
def pytest_collection_modifyitems(config, items):
    """Mark the tests of :data:`REALTIME_MODULES` / :data:`REALTIME_TESTS` ``realtime``.

    `make test` runs ``-m "not realtime"`` on two pytest-xdist workers at nice 10 and, at the
    same time, ``-m realtime`` in one process at normal priority (their deadlines are on the
    wall clock; they mostly wait); a plain ``pytest`` runs both kinds one after another.
    """
    for item in items:
        module = item.path.name
        if module in REALTIME_MODULES or f"{module}::{item.originalname}" in REALTIME_TESTS:
            item.add_marker(pytest.mark.realtime)


@pytest.fixture
def test_vehicle() -> Vehicle:
    return validate_mapping(Vehicle, make_test_vehicle_dict(), "<test vehicle>")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
