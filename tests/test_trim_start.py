"""Start from trim: zero initial transient on straight-and-level, the same rule for every law."""

from __future__ import annotations

import numpy as np
import pytest

from hybridauv.control.laws import load_controller
from hybridauv.simulation.closed_loop import run_closed_loop
from hybridauv.simulation.trim import trim_force, trimmed_start
from hybridauv.stack.stack import S_MEMORY, ControlStack
from hybridauv.vehicle.forms import load_vehicle


@pytest.mark.parametrize("law", ["msc", "splane", "pid"])
@pytest.mark.parametrize("speed", [0.3, 2.0])
def test_straight_and_level_from_trim_has_no_transient(law, speed):
    """oid1 at 5 m depth, references = the initial condition: speed within 0.01 m/s and depth
    within 0.01 m of the start over 60 s (measured: exactly 0; a reset start moves by up to
    0.19 m/s in speed or 1.2 m in depth)."""
    v = load_vehicle("oid1")
    cfg = load_controller(f"{law}_oid1", v)
    stack = ControlStack(v, cfg)
    eta0, nu0 = [0, 0, 5.0, 0, 0, 0], [speed, 0, 0, 0, 0, 0]
    ref = (speed, 0.0, 5.0)
    state, act0 = trimmed_start(stack, eta0, nu0, ref)
    log = run_closed_loop(v, cfg, ref, 60.0, eta0=eta0, nu0=nu0, actuators0=act0, stack=stack, stack_state=state)
    assert np.abs(log["u"] - speed).max() <= 0.01
    assert np.abs(log["z"] - 5.0).max() <= 0.01
    reset = run_closed_loop(v, cfg, ref, 60.0, eta0=eta0, nu0=nu0)
    moved = max(np.abs(reset["u"] - speed).max(), np.abs(reset["z"] - 5.0).max())
    assert moved > 0.01  # what the trim start removes


def test_trim_memories_follow_one_rule():
    """Surge accumulator (MSC, S-plane) and PID integral term = trim X in % of force_scale;
    S-plane heave offset = trim Z / Ks; the MSC keeps G_hat (no heave memory)."""
    v = load_vehicle("oid1")
    meas = np.array([0, 0, 5.0, 0, 0, 0, 2.0, 0, 0, 0, 0, 0])
    for law in ("msc", "splane", "pid"):
        cfg = load_controller(f"{law}_oid1", v)
        stack = ControlStack(v, cfg)
        tau, _ = trim_force(stack, meas[:6], meas[6:])
        state, _ = stack.trim_state(0.0, meas, (2.0, 0.0, 5.0), tau)
        x_pct = 100 * tau[0] / cfg.surge.force_scale
        z_pct = 100 * tau[2] / cfg.heave.force_scale
        assert state[S_MEMORY] == pytest.approx(x_pct)
        expected_z = {"msc": 0.0, "splane": z_pct / cfg.heave.ks if law == "splane" else 0.0, "pid": z_pct}[law]
        assert state[S_MEMORY + 2] == pytest.approx(expected_z)
    assert tau[2] == pytest.approx(cfg.heave.force_scale * 0.31, rel=1e-3)  # the net buoyancy
