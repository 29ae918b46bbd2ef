"""Compile (or load from the cache) every hot kernel once, before timed or parallel work."""

from __future__ import annotations

import numpy as np

__all__ = ["warmup"]


def warmup(vehicle_name: str = "oid1") -> None:
    """Run a two-control-period closed loop and a short open-loop run on ``vehicle_name``."""
    from ..control.laws import LAW_MODULES, load_controller
    from ..vehicle.forms import load_vehicle
    from .closed_loop import run_closed_loop
    from .open_loop import run_open_loop

    vehicle = load_vehicle(vehicle_name)
    run_open_loop(vehicle, {}, 0.2)
    for law in LAW_MODULES:  # the built-in laws, whose files ship for every built-in vehicle
        cfg = load_controller(f"{law.KIND}_{vehicle_name}", vehicle)
        run_closed_loop(vehicle, cfg, np.array([1.0, 0.0, 1.0]), 2 * cfg.controller.control_period)
