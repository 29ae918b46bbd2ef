"""The batched lane kernel (hybridauv/simulation/batched.py) against the scalar closed loop.

Every lane of a batch must give what ``run_closed_loop`` gives for the same inputs, to
<= 1e-9 relative on every logged signal (it runs the same step functions, so in fact to the
bit, which the tests check): lanes differ in the vehicle's parameters, the controller's
gains, the reference, the initial state, noise, current, faults (every fault kind, and a
fault-aware stack) and their number of control steps (a lane that reaches its end is masked
out while the longer ones go on), and one lane diverges mid-run without stopping the others. Each law is run on oid1 (matrix
form) and the MSC on remus100 (torpedo form) and nps_auv2 (coefficients form): every law and
every form, five kernel kinds (each kind is one more compilation of the batched kernel).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hybridauv.control.laws import law_module, load_controller
from hybridauv.core.errors import SimulationDiverged
from hybridauv.simulation.batched import run_lane_list, run_lanes
from hybridauv.simulation.closed_loop import prepare_run, run_closed_loop
from hybridauv.simulation.faults import FAULT_KINDS, FAULT_MODELS
from hybridauv.studies.tuning import _get_gain, with_gains
from hybridauv.vehicle.forms import load_vehicle

KINDS = [("msc", "oid1"), ("splane", "oid1"), ("pid", "oid1"), ("msc", "remus100"), ("msc", "nps_auv2")]
#: The actuator an actuator fault hits, and the propeller a loss or a degradation hits.
RUDDER = "rudder"
PROPELLER = {"oid1": "propeller_port", "remus100": "propeller", "nps_auv2": "propeller_rpm"}
N_CONTROL = 80
#: Each lane's control steps beyond (or short of) N_CONTROL, in the order of :func:`_lanes`:
#: lanes of one kernel call end at different steps (every fault lane still reaches its
#: fault's end, step 48).
EXTRA_STEPS = [0, 0, -24, 24, -8, 0, 16, -16, 8, -30, 20]
RTOL = 1e-9


def _fault(kind: str, vehicle_name: str):
    timing = {"kind": kind, "start": 8.0, "end": 24.0}
    extra = {"stuck": {"actuator": RUDDER}, "loss": {"actuator": PROPELLER[vehicle_name]},
             "degraded": {"actuator": PROPELLER[vehicle_name], "efficiency": 0.4},
             "bias": {"channel": "z", "bias": 0.3}, "freeze": {"channel": "psi"},
             "dropout": {"channel": "u"}, "noise": {"channel": "w", "std": 0.02}}[kind]
    return FAULT_MODELS[kind](**timing, **extra)


def _heavier(vehicle, factor: float):
    """The same vehicle in another fluid density (every form's forces depend on it)."""
    env = vehicle.environment
    return vehicle.model_copy(update={"environment": env.model_copy(update={"rho": env.rho * factor})})


def _lanes(law: str, vehicle_name: str) -> list[dict]:
    """run_closed_loop keyword sets: one lane each (module doc)."""
    vehicle = load_vehicle(vehicle_name)
    cfg = load_controller(f"{law}_{vehicle_name}", vehicle)
    tuned = [g for g in law_module(cfg).TUNED if _get_gain(cfg, g) > 0][:3]
    retuned = with_gains(cfg, {g: 1.3 * _get_gain(cfg, g) for g in tuned})
    period = cfg.controller.control_period
    duration = N_CONTROL * period
    u = float(vehicle.vehicle.cruise_speed)
    rng = np.random.default_rng(7)
    steps = np.column_stack([np.full(N_CONTROL, u), np.where(np.arange(N_CONTROL) < 20, 0.0, 0.4),
                             np.where(np.arange(N_CONTROL) < 10, 1.0, 3.0)])
    base = dict(vehicle=vehicle, controller_config=cfg, references=(u, 0.0, 2.0), duration=duration,
                nu0=[u, 0, 0, 0, 0, 0], eta0=[0, 0, 1.0, 0, 0, 0])
    lanes = [base,
             {**base, "vehicle": _heavier(vehicle, 1.01), "nominal_vehicle": vehicle,
              "controller_config": retuned, "references": steps, "eta0": [0, 0, 2.0, 0, 0.02, 0.1],
              "nu0": [0.8 * u, 0, 0.05, 0, 0, 0], "noise": rng.standard_normal((N_CONTROL, 12)) * 1e-3,
              "current_ned": (0.1, -0.05, 0.0), "log_every": "plant"}]
    lanes += [{**base, "faults": [_fault(kind, vehicle_name)], "fault_seed": 3} for kind in FAULT_KINDS]
    lanes.append({**base, "faults": [_fault("stuck", vehicle_name)], "fault_tolerant": True})
    # an envelope whose depth limit the dive toward 8 m crosses half-way: a divergence mid-run
    deep = {**base, "references": (u, 0.0, 8.0)}
    lanes.append(deep)
    assert len(lanes) == len(EXTRA_STEPS)
    lanes = [{**kw, "duration": (N_CONTROL + extra) * period} for kw, extra in zip(lanes, EXTRA_STEPS)]
    deepest = float(np.max(_scalar(lanes[-1])[0]["z"]))
    limit = {"max_depth": 0.5 * (1.0 + deepest)}
    shallow = vehicle.model_copy(update={"envelope": vehicle.envelope.model_copy(update=limit)})
    lanes[-1] = {**lanes[-1], "vehicle": shallow, "nominal_vehicle": vehicle}
    return lanes


@functools.lru_cache(maxsize=1)
def _msc_oid1_lane() -> dict:
    """The first lane of :func:`_lanes` of the MSC on oid1 (built once)."""
    return _lanes("msc", "oid1")[0]


def _scalar(kw):
    args = dict(kw)
    try:
        return run_closed_loop(args.pop("vehicle"), args.pop("controller_config"), args.pop("references"),
                               args.pop("duration"), **args), None
    except SimulationDiverged as err:
        return err.log, err


def _prepared(kw):
    args = dict(kw)
    return prepare_run(args.pop("vehicle"), args.pop("controller_config"), args.pop("references"),
                       args.pop("duration"), **args)


def _assert_same_log(batched, scalar, what):
    """The spec (<= RTOL relative on every signal), and what the lanes give: the same bits."""
    assert list(batched.signals) == list(scalar.signals), what
    np.testing.assert_allclose(batched.t, scalar.t, rtol=RTOL, atol=0.0, err_msg=what)
    for name in scalar.signals:
        np.testing.assert_allclose(batched[name], scalar[name], rtol=RTOL, atol=0.0, equal_nan=True,
                                   err_msg=f"{what}: {name}")
        np.testing.assert_array_equal(batched[name], scalar[name], err_msg=f"{what}: {name}")
    np.testing.assert_allclose(batched.meta["final_stack_state"], scalar.meta["final_stack_state"],
                               rtol=RTOL, atol=0.0, equal_nan=True, err_msg=what)
    np.testing.assert_array_equal(batched.meta["final_stack_state"], scalar.meta["final_stack_state"], what)
    np.testing.assert_array_equal(batched.meta["stack_states"], scalar.meta["stack_states"], what)


@pytest.mark.parametrize("law,vehicle_name", KINDS)
def test_every_lane_is_the_scalar_run(law, vehicle_name):
    lanes = _lanes(law, vehicle_name)
    outcomes = run_lane_list(_prepared(kw) for kw in lanes)
    assert len(outcomes) == len(lanes)
    diverged = []
    for i, (kw, (log, err)) in enumerate(zip(lanes, outcomes)):
        ref_log, ref_err = _scalar(kw)
        what = f"{law} on {vehicle_name}, lane {i}"
        assert (err is None) == (ref_err is None), what
        if err is not None:
            assert str(err) == str(ref_err) and err.time == ref_err.time, what
            diverged.append(i)
        _assert_same_log(log, ref_log, what)
    # the shallow lane (last) diverges mid-run; every other lane runs to its own end
    assert diverged == [len(lanes) - 1]
    assert 1 < len(outcomes[-1][0]) < N_CONTROL
    assert [len(log) for log, _ in outcomes[2:-1]] == [N_CONTROL + extra + 1 for extra in EXTRA_STEPS[2:-1]]


def test_lanes_of_different_lengths_share_one_kernel_call():
    """The number of control steps is not part of a lane's kind: runs of one law and form
    that differ only in their duration are lanes of the same call."""
    from hybridauv.simulation.batched import lane_kind

    base = _msc_oid1_lane()
    kinds = {lane_kind(_prepared({**base, "duration": n * 0.5})) for n in (1, 7, 80, 1201)}
    assert len(kinds) == 1


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lengths=st.lists(st.integers(1, 1000), min_size=2, max_size=5),
       depths=st.lists(st.floats(-3.0, 3.0), min_size=5, max_size=5))
def test_lanes_of_any_lengths_end_each_at_its_own_step(lengths, depths):
    """Lanes of 1 to 1,000 control steps in one call (several chunks of the longest: a lane that
    ends is masked out of the chunks after it), each with its own depth step: each lane's log
    is its scalar run's, bit for bit, and has its own length."""
    base = _msc_oid1_lane()
    period = base["controller_config"].controller.control_period
    u = float(base["nu0"][0])
    lanes = [{**base, "duration": n * period, "references": (u, 0.0, 1.0 + dz)} for n, dz in zip(lengths, depths)]
    outcomes = run_lane_list(_prepared(kw) for kw in lanes)
    for i, (kw, (log, err), n) in enumerate(zip(lanes, outcomes, lengths)):
        ref_log, ref_err = _scalar(kw)
        assert err is None and ref_err is None
        assert len(log) == n + 1
        _assert_same_log(log, ref_log, f"lane {i} of {lengths}")


def test_lanes_are_prepared_only_as_they_are_run():
    """A generator of lanes is consumed ``lanes_per_call`` at a time: the logs handed over
    before lane k's preparation are those of the calls before it (bounded memory)."""
    every = _lanes("msc", "oid1")
    lanes = every[:1] + every[2:6]  # control-rate logs
    lengths = [N_CONTROL + extra + 1 for extra in EXTRA_STEPS[:1] + EXTRA_STEPS[2:6]]
    prepared, seen = [], []

    def lane_source():
        for i, kw in enumerate(lanes):
            prepared.append(i)
            yield _prepared(kw)

    def on_lane(i, log, err):
        seen.append(i)
        assert len(prepared) <= 2 * (i // 2 + 1)  # only this call's lanes are prepared
        assert err is None and len(log) == lengths[i]

    run_lanes(lane_source(), on_lane, lanes_per_call=2)
    assert seen == [0, 1, 2, 3, 4] and prepared == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("vehicle_name", ["oid1", "nps_auv2"])
def test_a_lane_taken_out_of_the_stack_has_the_scalar_kernel_types(vehicle_name):
    """lane_of(stack_lanes(...), i) gives back lane i's own structures, with the same Numba
    types, so the batched kernel calls the scalar kernels' compiled specialisations."""
    import numba

    from hybridauv.simulation.batched import lane_of, stack_lanes

    same_length = [kw for kw, extra in zip(_lanes("msc", vehicle_name), EXTRA_STEPS) if extra == 0]
    runs = [_prepared(kw) for kw in same_length[:3]]
    for part in ("plant", "faults"):
        items = [getattr(r, part) for r in runs]
        stacked = stack_lanes(items)
        for i, item in enumerate(items):
            back = lane_of(stacked, i)
            assert numba.typeof(back) == numba.typeof(item), part
            for a, b in zip(_leaves(back), _leaves(item)):
                np.testing.assert_array_equal(a, b)
    ctrls = [r.stack.arrays for r in runs]
    assert numba.typeof(lane_of(stack_lanes(ctrls), 1)) == numba.typeof(ctrls[1])


def _leaves(value):
    if isinstance(value, tuple) and hasattr(value, "_fields"):
        for field in value:
            yield from _leaves(field)
    else:
        yield value
