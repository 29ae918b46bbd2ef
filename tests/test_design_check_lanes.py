"""The design's envelope checks on lanes (studies/design_check.py ``step_checks``) against the
run-by-run path (``step_check``, one ``run_closed_loop`` per step).

``check_design`` runs a law's steps at every speed as the lanes of one batched kernel call,
each lane its own length (3x its settling limit); every row, every number the design's
table and report print, and every logged response must be the run-by-run path's, to the bit.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hybridauv.control.laws import load_controller
from hybridauv.studies.design import vehicle_facts
from hybridauv.studies.design_check import (FULL_GRID, REDUCED_GRID, CheckRow, DesignCheck, _Hull, check_design,
                                            grid_steps, speed_grid, step_check)
from hybridauv.studies.design_report import design_table
from hybridauv.stack.stack import ControlStack
from hybridauv.vehicle.forms import load_vehicle


def _assert_same_row(lane: CheckRow, alone: CheckRow) -> None:
    what = f"{alone.law} {alone.dof} {alone.step:g} at {alone.speed:.3g} m/s"
    for f in dataclasses.fields(CheckRow):
        a, b = getattr(lane, f.name), getattr(alone, f.name)
        if isinstance(b, np.ndarray) or isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=f"{what}: {f.name}")
        elif isinstance(b, float) and math.isnan(b):
            assert isinstance(a, float) and math.isnan(a), f"{what}: {f.name} {a} != nan"
        else:
            assert a == b, f"{what}: {f.name} {a!r} != {b!r}"


@pytest.mark.parametrize("vehicle_name,laws", [("oid1", ("msc", "splane", "pid")), ("remus100", ("msc",))])
def test_the_steps_as_lanes_give_the_run_by_run_rows(vehicle_name, laws):
    """The reduced grid (3 speeds, lowest to top; a 10 m depth step, a 90 deg heading step, a
    speed step: lanes of different lengths in one call) of the shipped controllers of oid1
    (matrix form, every law) and remus100 (torpedo form): the same rows and the same table."""
    v = load_vehicle(vehicle_name)
    facts = vehicle_facts(v)
    speeds = speed_grid(facts.low_speed, facts.design_speed, facts.top_speed, REDUCED_GRID.n_speeds)
    cfgs = {law: load_controller(f"{law}_{vehicle_name}", v) for law in laws}
    lanes = check_design(v, cfgs, speeds, REDUCED_GRID)
    hull, top, cache = _Hull(v), speeds[-1], {}
    alone = []
    for cfg in cfgs.values():
        stack = ControlStack(v, cfg)
        alone += [step_check(v, cfg, stack, hull, dof, step, u, top, limits_cache=cache)
                  for dof, step, u in grid_steps(REDUCED_GRID, speeds)]
    assert len(lanes.steps) == len(alone) == 3 * 3 * len(laws)
    for lane, row in zip(lanes.steps, alone):
        _assert_same_row(lane, row)
    # lanes of different lengths shared each law's call
    assert len({r.t.shape for r in lanes.steps if r.t is not None}) > 1
    assert design_table(lanes) == design_table(DesignCheck(lanes.vehicle, lanes.speeds, lanes.loops, alone))


def test_grid_steps_are_the_grids_steps_speed_by_speed():
    steps = grid_steps(FULL_GRID, (0.5, 1.0))
    per_speed = len(FULL_GRID.depth_steps) + len(FULL_GRID.heading_steps_deg) + len(FULL_GRID.speed_steps)
    assert len(steps) == 2 * per_speed
    assert [u for _, _, u in steps] == [0.5] * per_speed + [1.0] * per_speed
    assert steps[:per_speed] == ([("depth", dz, 0.5) for dz in FULL_GRID.depth_steps]
                                 + [("heading", d, 0.5) for d in FULL_GRID.heading_steps_deg]
                                 + [("speed", du, 0.5) for du in FULL_GRID.speed_steps])
