"""Many closed-loop runs as the lanes of one batched kernel call.

A *lane* is one run, prepared exactly as :func:`~hybridauv.simulation.closed_loop.run_closed_loop`
prepares it (:func:`~hybridauv.simulation.closed_loop.prepare_run`): its own true vehicle
(plant arrays), its own controller (gains, scales, allocation: the stack's arrays), reference,
noise, current, initial plant and stack state and fault tables. :func:`run_lanes` advances
up to :data:`LANES_PER_CALL` lanes together through one jitted call per chunk of control steps
(:func:`_batched_chunk`); a lane that diverges is masked out there and the others go on.

Each lane's control step is the scalar path's own step (:func:`~hybridauv.simulation.closed_loop._closed_loop_chunk`:
the plant's RK4 and the stack's step): there is one copy of the physics, and a lane's log is
the scalar run's, to the bit.

What one kernel call holds in common (its *kind*): the control law (the type of the gains
picks the law's step, :mod:`hybridauv.control.laws`), the vehicle form (the type of the
hydrodynamic arrays picks its forces, :mod:`hybridauv.vehicle.forms`), the state and stack
sizes, the plant step, the control period and log rate. Not the number of control steps:
each lane runs its own, and a lane that reaches its end is masked out of the later chunks
exactly as a diverged lane is (its per-step tables are padded to the longest lane's, and the
padding is never read). Lanes of different kinds in one :func:`run_lanes` call are run as
separate kernel calls (a batch is per law and per form); every lane of a kind runs in the
same compiled kernel.

Memory stays bounded: :func:`run_lanes` takes the lanes as an iterable and hands each lane's
log to a callback as soon as its call ends (a study turns it into its metrics and sampled
trajectories and drops it), so at most :data:`LANES_PER_CALL` lanes' inputs and logs exist
at once, however many lanes there are, each the size of the longest lane of its call.
"""

from __future__ import annotations

import itertools
from typing import Callable, Iterable, Iterator

import numba
import numpy as np
from numba import njit, types
from numba.extending import overload

from ..core.errors import RunInterrupted, SimulationDiverged
from ..core.interrupts import CHUNK_PLANT_STEPS, sigint_flag
from ..core.state import N_MEAS
from .closed_loop import PreparedRun, _closed_loop_chunk, run_outcome
from .log import SimulationLog
from .plant import STATUS_OK

__all__ = ["LANES_PER_CALL", "stack_lanes", "lane_of", "lane_kind", "run_lanes", "run_lane_list"]

#: Lanes advanced together by one kernel call (and the most whose logs exist at once): enough
#: that the Python work between calls is negligible, few enough that 600 s lanes' logs stay
#: within tens of MB.
LANES_PER_CALL = 32


def _is_named_tuple(value) -> bool:
    return isinstance(value, tuple) and hasattr(value, "_fields")


def stack_lanes(items: list):
    """Lanes' kernel structures (named tuples of arrays and numbers, nested) as one structure
    of the same named-tuple classes whose leaves carry a leading lane axis: an (n,) array
    per number, an (n, ...) array per array. :func:`lane_of` takes lane ``i`` back out.

    The lanes must agree in every array's shape and dtype (their kind, :func:`lane_kind`)."""
    first = items[0]
    if _is_named_tuple(first):
        return type(first)(*(stack_lanes([item[k] for item in items]) for k in range(len(first))))
    if isinstance(first, np.ndarray):
        return np.stack(items)
    if isinstance(first, (bool, np.bool_)):
        return np.array(items, dtype=np.bool_)
    if isinstance(first, (int, np.integer)):
        return np.array(items, dtype=np.int64)
    return np.array(items, dtype=np.float64)


def lane_of(stacked, i):
    """Lane ``i`` of a :func:`stack_lanes` structure, with the types of the lane's own
    structure (so the scalar kernels it is handed to are the compiled ones)."""
    if _is_named_tuple(stacked):
        return type(stacked)(*(lane_of(field, i) for field in stacked))
    return stacked[i]


@overload(lane_of)
def _lane_of_overload(stacked, i):
    """The compiled :func:`lane_of`: one named-tuple constructor per class, built field by field."""
    if isinstance(stacked, types.BaseNamedTuple):
        fields = ", ".join(f"lane_of(stacked[{k}], i)" for k in range(len(stacked)))
        namespace = {"cls": stacked.instance_class, "lane_of": lane_of}
        exec(f"def impl(stacked, i):\n    return cls({fields})\n", namespace)
        return namespace["impl"]
    if isinstance(stacked, types.Array):
        return lambda stacked, i: stacked[i]
    return None


@njit(cache=True)
def _batched_chunk(plants, ctrls, faults, x, stack_state, references, noise, current, h, steps_per_control,
                   log_every, states_log, commands_log, info_log, stack_log, meas_log, meas, held,
                   status, bad_step, n_done, rows, n_end, k_end):
    """Advance every live lane (status OK and not yet at its end) to control step ``k_end``,
    or to its own last step ``n_end[i]`` if that comes first.

    Lane ``i`` is ``lane_of(plants, i)``, ``lane_of(ctrls, i)``, ``lane_of(faults, i)`` (the
    lanes' structures stacked, :func:`stack_lanes`) and row ``i`` of every array; its step is :func:`~hybridauv.simulation.closed_loop._closed_loop_chunk`
    (its parameters, with a leading lane axis: ``x`` (N, n_x), ``references`` (N, n_max, 3),
    ``states_log`` (N, n_rows_max, n_x), ..., the per-step tables padded to the longest lane's
    n_max control steps). ``status``, ``bad_step``, ``n_done``, ``rows`` (N,) int64 carry each
    lane's outcome: a lane whose status is not OK, or that has done its ``n_end[i]`` control
    steps, is not stepped again (it is masked out; the padding past its end is never read).
    """
    for i in range(x.shape[0]):
        end = min(k_end, n_end[i])
        if status[i] != STATUS_OK or n_done[i] >= end:
            continue
        s, b, d, r = _closed_loop_chunk(lane_of(plants, i), lane_of(ctrls, i), x[i], stack_state[i], references[i], noise[i],
                                        current[i], h, steps_per_control, log_every, states_log[i],
                                        commands_log[i], info_log[i], stack_log[i], n_done[i], end, rows[i],
                                        lane_of(faults, i), meas_log[i], meas[i], held[i])
        status[i], bad_step[i], n_done[i], rows[i] = s, b, d, r


def _shapes(value) -> tuple:
    if _is_named_tuple(value):
        return tuple(_shapes(field) for field in value)
    return value.shape if isinstance(value, np.ndarray) else ()


def lane_kind(run: PreparedRun) -> tuple:
    """What lanes sharing one kernel call must have in common (module doc): the kernel types
    of their plant and stack (law and form), every array's shape but the per-control-step
    tables' length (each lane runs its own number of control steps), and the timing."""
    return (numba.typeof(run.plant), numba.typeof(run.stack.arrays), _shapes(run.plant), _shapes(run.stack.arrays),
            tuple(a.shape[1:] for a in run.faults), run.x0.shape[0], run.stack.state_size, run.h,
            run.steps_per_control, run.log_every)


def _padded(table: np.ndarray, n: int) -> np.ndarray:
    """A per-control-step table with ``n`` rows: its own, then zeros (past the lane's end:
    never read, :func:`_batched_chunk`)."""
    if table.shape[0] == n:
        return table
    out = np.zeros((n,) + table.shape[1:], dtype=table.dtype)
    out[:table.shape[0]] = table
    return out


def _run_same_kind(lanes: list[PreparedRun]) -> Iterator[tuple[SimulationLog, SimulationDiverged | None]]:
    """One kernel kind's lanes, advanced together (at the first ``next``): then each lane's
    (log, divergence or None) in turn."""
    first = lanes[0]
    n_end = np.array([r.n_control for r in lanes], dtype=np.int64)
    n, n_c, n_x = len(lanes), int(n_end.max()), first.x0.shape[0]
    n_act, spc = first.plant.n_act, first.steps_per_control
    plants = stack_lanes([r.plant for r in lanes])
    ctrls = stack_lanes([r.stack.arrays for r in lanes])
    faults = stack_lanes([type(r.faults)(*(_padded(a, n_c) for a in r.faults)) for r in lanes])
    x = np.stack([r.x0 for r in lanes])
    stack_state = np.stack([r.stack_state for r in lanes])
    references = np.stack([_padded(r.references, n_c) for r in lanes])
    noise = np.stack([_padded(r.noise, n_c) for r in lanes])
    current = np.stack([_padded(r.current, n_c) for r in lanes])
    states_log = np.zeros((n, max(r.n_rows for r in lanes), n_x))
    states_log[:, 0, :] = x
    commands_log = np.zeros((n, n_c, n_act))
    info_log = np.zeros((n, n_c, first.stack.info_size))
    stack_log = np.zeros((n, n_c, first.stack.state_size))
    meas_log = np.zeros((n, n_c, N_MEAS))
    meas, held = np.zeros((n, N_MEAS)), np.zeros((n, n_act))
    status = np.full(n, STATUS_OK, dtype=np.int64)
    bad_step = np.full(n, -1, dtype=np.int64)
    n_done = np.zeros(n, dtype=np.int64)
    rows = np.ones(n, dtype=np.int64)
    chunk = max(1, CHUNK_PLANT_STEPS // (spc * n))  # ~0.1 s per call: Ctrl-C acts between calls
    k = 0

    def running() -> bool:  # a lane neither diverged nor at its own end
        return bool(np.any((status == STATUS_OK) & (n_done < n_end)))

    with sigint_flag() as interrupted:
        while not interrupted and running():
            k = min(n_c, k + chunk)
            _batched_chunk(plants, ctrls, faults, x, stack_state, references, noise, current, first.h, spc,
                           first.log_every, states_log, commands_log, info_log, stack_log, meas_log, meas, held,
                           status, bad_step, n_done, rows, n_end, k)
    if interrupted and running():
        t_stop = k * first.period
        raise RunInterrupted(f"{n} runs of {first.stack.config.kind} on {first.vehicle.name}: interrupted at "
                             f"t = {t_stop:.2f} s of {n_c * first.period:g} s", t_stop, None)
    interrupted.pass_on()
    for i, lane in enumerate(lanes):  # one named log at a time: the caller drops it before the next
        yield run_outcome(lane, int(status[i]), int(bad_step[i]), int(n_done[i]), int(rows[i]), states_log[i],
                          commands_log[i], info_log[i], stack_log[i], meas_log[i], stack_state[i].copy())


def run_lanes(lanes: Iterable[PreparedRun],
              on_lane: Callable[[int, SimulationLog, SimulationDiverged | None], None],
              lanes_per_call: int = LANES_PER_CALL) -> None:
    """Run every lane; ``on_lane(index, log, diverged)`` is called once per lane (``index``
    its place in ``lanes``; ``diverged`` the :class:`SimulationDiverged` the scalar run would
    raise, carrying the same truncated log, or None).

    ``lanes`` is consumed ``lanes_per_call`` at a time (a generator keeps only those
    prepared), and the logs of a call are handed over and dropped before the next: memory
    is bounded by ``lanes_per_call`` lanes (module doc). Raises
    :class:`~hybridauv.core.errors.RunInterrupted` on SIGINT (between chunks of ~0.1 s).
    """
    if lanes_per_call < 1:
        raise ValueError(f"lanes_per_call = {lanes_per_call}: must be >= 1")
    it = iter(lanes)
    base = 0
    while True:
        group = list(itertools.islice(it, lanes_per_call))
        if not group:
            return
        kinds: dict[tuple, list[int]] = {}
        for j, lane in enumerate(group):
            kinds.setdefault(lane_kind(lane), []).append(j)
        for members in kinds.values():
            for j, (log, diverged) in zip(members, _run_same_kind([group[j] for j in members])):
                on_lane(base + j, log, diverged)
                del log, diverged
        base += len(group)
        del group


def run_lane_list(lanes: Iterable[PreparedRun],
                  lanes_per_call: int = LANES_PER_CALL) -> list[tuple[SimulationLog, SimulationDiverged | None]]:
    """Every lane's (log, divergence or None), in order (keeps every log: for a few lanes)."""
    out: dict[int, tuple] = {}
    run_lanes(lanes, lambda i, log, diverged: out.__setitem__(i, (log, diverged)), lanes_per_call)
    return [out[i] for i in range(len(out))]
