"""The batched lane kernel (hybridauv/simulation/batched.py) against the scalar closed loop.

Every lane of a batch must give what ``run_closed_loop`` gives for the same inputs, to
<= 1e-9 relative on every logged signal (it runs the same step functions, so in practice to
the bit): lanes differ in the vehicle's parameters, the controller's gains, the reference,
the initial state, noise, current and faults (every fault kind, and a fault-aware stack),
and one lane diverges mid-run without stopping the others. Each law is run on oid1 (matrix
form) and the MSC on remus100 (torpedo form) and nps_auv2 (coefficients form): every law and
every form, five kernel kinds (each kind is one more compilation of the batched kernel).
"""

from __future__ import annotations

import numpy as np
import pytest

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
    deepest = float(np.max(_scalar(deep)[0]["z"]))
    limit = {"max_depth": 0.5 * (1.0 + deepest)}
    shallow = vehicle.model_copy(update={"envelope": vehicle.envelope.model_copy(update=limit)})
    lanes.append({**deep, "vehicle": shallow, "nominal_vehicle": vehicle})
    return lanes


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
    assert list(batched.signals) == list(scalar.signals), what
    np.testing.assert_allclose(batched.t, scalar.t, rtol=RTOL, atol=0.0, err_msg=what)
    for name in scalar.signals:
        np.testing.assert_allclose(batched[name], scalar[name], rtol=RTOL, atol=0.0, equal_nan=True,
                                   err_msg=f"{what}: {name}")
    np.testing.assert_allclose(batched.meta["final_stack_state"], scalar.meta["final_stack_state"],
                               rtol=RTOL, atol=0.0, equal_nan=True, err_msg=what)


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
    # the shallow lane (last) diverges mid-run; every other lane runs to its end
    assert diverged == [len(lanes) - 1]
    assert 1 < len(outcomes[-1][0]) < N_CONTROL
    assert all(len(log) == N_CONTROL + 1 for log, _ in outcomes[2:-1])


def test_lanes_are_prepared_only_as_they_are_run():
    """A generator of lanes is consumed ``lanes_per_call`` at a time: the logs handed over
    before lane k's preparation are those of the calls before it (bounded memory)."""
    every = _lanes("msc", "oid1")
    lanes = every[:1] + every[2:6]  # control-rate logs
    prepared, seen = [], []

    def lane_source():
        for i, kw in enumerate(lanes):
            prepared.append(i)
            yield _prepared(kw)

    def on_lane(i, log, err):
        seen.append(i)
        assert len(prepared) <= 2 * (i // 2 + 1)  # only this call's lanes are prepared
        assert err is None and len(log) == N_CONTROL + 1

    run_lanes(lane_source(), on_lane, lanes_per_call=2)
    assert seen == [0, 1, 2, 3, 4] and prepared == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("vehicle_name", ["oid1", "nps_auv2"])
def test_a_lane_taken_out_of_the_stack_has_the_scalar_kernel_types(vehicle_name):
    """lane_of(stack_lanes(...), i) gives back lane i's own structures, with the same Numba
    types, so the batched kernel calls the scalar kernels' compiled specialisations."""
    import numba

    from hybridauv.simulation.batched import lane_of, stack_lanes

    runs = [_prepared(kw) for kw in _lanes("msc", vehicle_name)[:3]]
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
