"""Fault-tolerant thrust distribution: a health mask, stuck actuators, priorities.

The distribution of :mod:`~hybridauv.allocation.distribution` (switching split, weighted
pseudo-inverse per group, saturation redistributed), with what the stack knows of faults:

1. **Health mask.** ``health[j]`` is actuator j's known force factor: 1 healthy, 0 not
   usable (lost, or stuck), in between a known degradation (its effectiveness column is
   scaled by it). Only usable actuators take part; a DOF that has usable actuators in one
   group only gives that group its whole demand (as a DOF assigned to one group does).
   The thruster group solves first, for the rows it has a share of; the surface group
   then solves for what is left of the demand (its share, plus whatever the thrusters
   missed or gave on a row they were not asked for: a lone propeller's yaw moment), so
   what one group cannot give is redistributed to the other.
2. **Stuck actuators.** ``stuck_effort[j]`` (finite: actuator j is stuck at this effort, N
   or rad; NaN: not stuck) gives a known force B_j e_j. It is subtracted from the demand
   before the split: the others cancel it as a known disturbance. A stuck actuator's
   effort is reported as its stuck value.
3. **Priority when saturated.** When a group cannot meet its share (an effort clamped
   and a residual left), its rows are solved again level by level in the group's
   priority order (DOF indices; the controller file's ``[allocation]``
   ``surface_priority`` and ``thruster_priority``): pass p solves the rows of the levels
   kept so far and level p, each level weighing 100 times the next, so a lower level
   only gets what the higher ones leave. A pass is kept only if every row it solves has
   its force with the sign of its target and no further from it than nothing would be,
   and no kept level is further from its target than before; otherwise level p gets
   nothing of its own and the next level is tried. So a higher-priority DOF's force never
   has the wrong sign because of a lower one (the known Z/M weakness of a plain
   least-squares compromise between saturated rows). If no pass is kept the group gives
   nothing (a zero effort is never worse than a wrong-sign one).
4. **Residual and controllability.** The residual (demand - linearised force of all
   efforts, stuck included) is reported per DOF; a controlled DOF none of whose assigned
   actuators is usable is flagged uncontrollable (its residual is its demand less what
   the stuck actuators give), and the other DOFs are allocated as usual.

With ``health`` all ones, no stuck actuator and a feasible demand the result is the plain
distribution's. All kernels are pure: arrays in, arrays out.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .distribution import (CONTROLLED, _controlled_residual, _distribute_kernel, _effectiveness_matrix, _group_share,
                           _solve_group)

__all__ = ["PRIORITY_WEIGHT", "MET_TOLERANCE", "DEFAULT_SURFACE_PRIORITY", "DEFAULT_THRUSTER_PRIORITY",
           "allocate_tolerant"]

#: Weight ratio between consecutive priority levels (normalised units). Large enough that
#: a pass is close to lexicographic, small enough that four levels keep the normal
#: equations well conditioned; the acceptance test of each pass, not the weight, is what
#: guarantees the higher levels.
PRIORITY_WEIGHT = 100.0
#: A row counts as met when its residual is below this fraction of its force scale.
MET_TOLERANCE = 1e-9
#: Default priorities (DOF indices). Surfaces (at speed, where depth follows the pitch
#: attitude): pitch before heave. Thrusters (at low speed, where the heave force holds the
#: depth and eq. 1's pitch target is scaled to 0): heave before pitch; yaw before surge.
DEFAULT_SURFACE_PRIORITY = np.array([4, 2, 5], dtype=np.int64)
DEFAULT_THRUSTER_PRIORITY = np.array([2, 4, 5, 0], dtype=np.int64)


@njit(cache=True)
def _rows_achieved(B, x_all, rows, n_rows, out):
    for a in range(n_rows):
        i = rows[a]
        acc = 0.0
        for j in range(x_all.shape[0]):
            acc += B[i, j] * x_all[j]
        out[a] = acc


@njit(cache=True)
def _solve_with_priority(B, lo, hi, rows, n_rows, members, n_mem, target, dof_scale, reg, max_iter,
                         priority, efforts_out):
    """Solve one group (plain first; by priority levels if the plain result leaves a residual)."""
    n_act = B.shape[1]
    _solve_group(B, lo, hi, rows, n_rows, members, n_mem, target, dof_scale, reg, max_iter, efforts_out)
    x = np.zeros(n_act)
    for k in range(n_mem):
        x[members[k]] = efforts_out[members[k]]
    got = np.empty(n_rows)
    _rows_achieved(B, x, rows, n_rows, got)
    met = True
    for a in range(n_rows):
        i = rows[a]
        if abs(target[i] - got[a]) > MET_TOLERANCE * dof_scale[i]:
            met = False
    if met or n_rows < 2:
        return
    # Levels: the group's rows in priority order (rows not in the list come last).
    order = np.empty(n_rows, dtype=np.int64)
    n_ord = 0
    for p in range(priority.shape[0]):
        for a in range(n_rows):
            if rows[a] == priority[p]:
                order[n_ord] = rows[a]
                n_ord += 1
    for a in range(n_rows):
        found = False
        for p in range(priority.shape[0]):
            if rows[a] == priority[p]:
                found = True
        if not found:
            order[n_ord] = rows[a]
            n_ord += 1
    best = np.zeros(n_act)
    best_got = np.zeros(n_rows)  # achieved by the kept pass, on the included levels (by position)
    trial = np.zeros(n_act)
    scale = np.empty(6)
    sub_target = np.zeros(6)
    sub_rows = np.empty(n_rows, dtype=np.int64)
    included = np.empty(n_rows, dtype=np.int64)  # the levels kept so far, in priority order
    n_inc = np.int64(0)  # not a literal 0: core/kernels.py, "Literal counters"
    trial_got = np.empty(n_rows)
    for p in range(n_ord):
        # Rows of this pass: the kept levels, then level p; level q weighs PRIORITY_WEIGHT
        # times the next (in normalised units).
        for q in range(n_inc):
            sub_rows[q] = included[q]
        sub_rows[n_inc] = order[p]
        m = n_inc + 1
        for i in range(6):
            scale[i] = dof_scale[i]
            sub_target[i] = 0.0
        for q in range(m):
            i = sub_rows[q]
            scale[i] = dof_scale[i] / PRIORITY_WEIGHT ** (m - 1 - q)
            sub_target[i] = target[i]
        for j in range(n_act):
            trial[j] = 0.0
        _solve_group(B, lo, hi, sub_rows, m, members, n_mem, sub_target, scale, reg, max_iter, trial)
        _rows_achieved(B, trial, sub_rows, m, trial_got)
        ok = True
        for q in range(m):
            i = sub_rows[q]
            t = target[i]
            tol = 1e-6 * dof_scale[i]
            if t * trial_got[q] < 0.0 and abs(trial_got[q]) > tol:
                ok = False  # wrong sign
            if abs(t - trial_got[q]) > abs(t) + tol:
                ok = False  # worse than nothing
            if q < n_inc and abs(t - trial_got[q]) > abs(t - best_got[q]) + tol:
                ok = False  # a higher level lost ground
        if not ok:
            continue  # level p gets nothing of its own; the next levels are still tried
        for j in range(n_act):
            best[j] = trial[j]
        for q in range(m):
            best_got[q] = trial_got[q]
        included[n_inc] = order[p]
        n_inc += 1
    for k in range(n_mem):
        efforts_out[members[k]] = best[members[k]]


@njit(cache=True)
def _flag_uncontrollable(thr_mask, srf_mask, usable, uncontrollable_out):
    """1.0 in ``uncontrollable_out`` (6,) for each controlled DOF with no ``usable`` actuator
    ((n_act,) bool; None: every actuator) assigned to it in either group; True if there is any."""
    some = False
    for a in range(CONTROLLED.shape[0]):
        i = CONTROLLED[a]
        served = False
        for j in range(thr_mask.shape[1]):
            ok = True
            if usable is not None:
                ok = usable[j]
            if ok and (thr_mask[i, j] > 0.0 or srf_mask[i, j] > 0.0):
                served = True
        if not served:
            uncontrollable_out[i] = 1.0
            some = True
    return some


@njit(cache=True)
def _allocate_tolerant_kernel(act, thr_mask, srf_mask, dof_scale, reg, max_iter, nu_r, demand, eps, health,
                             stuck_effort, thr_priority, srf_priority, efforts_out, residual_out, achieved_out,
                             uncontrollable_out):
    """Distribute ``demand`` (6,) over the usable actuators (module doc, steps 1-4).

    Parameters
    ----------
    act, thr_mask, srf_mask, dof_scale, reg, max_iter, nu_r, demand, eps
        As :func:`~hybridauv.allocation.distribution._allocate_kernel`.
    health : (n_act,) float64, known force factor of each actuator (1 healthy, 0 unusable)
    stuck_effort : (n_act,) float64, effort of a stuck actuator (N or rad), NaN if not stuck
    thr_priority, srf_priority : (k,) int64, DOF indices in priority order (highest first)
        in the thruster and the surface group
    efforts_out : (n_act,) N or rad (stuck: the stuck value; unusable: 0)
    residual_out : (6,) N / N m, demand - linearised force of every effort (controlled DOFs)
    achieved_out : (6,) N / N m, linearised force of every effort
    uncontrollable_out : (6,) 1.0 where a controlled DOF has no usable actuator, else 0.0
    """
    n_act = act.kind.shape[0]
    B = np.zeros((6, n_act))
    lo = np.zeros(n_act)
    hi = np.zeros(n_act)
    _effectiveness_matrix(act, nu_r, B, lo, hi)
    usable = np.zeros(n_act, dtype=np.bool_)
    stuck_force = np.zeros(6)
    for j in range(n_act):
        efforts_out[j] = 0.0
        stuck = math.isfinite(stuck_effort[j])
        if stuck:
            e = min(max(stuck_effort[j], lo[j]), hi[j])
            efforts_out[j] = e
            for i in range(6):
                stuck_force[i] += B[i, j] * e
        h = health[j] if math.isfinite(health[j]) else 0.0
        h = min(max(h, 0.0), 1.0)
        usable[j] = (not stuck) and h > 0.0
    # Effectiveness of the solve: usable actuators, scaled by their known health.
    Bs = np.zeros((6, n_act))
    for j in range(n_act):
        if usable[j]:
            for i in range(6):
                Bs[i, j] = B[i, j] * health[j]
    net = np.empty(6)
    for i in range(6):
        net[i] = demand[i] - stuck_force[i]
        uncontrollable_out[i] = 0.0
    _flag_uncontrollable(thr_mask, srf_mask, usable, uncontrollable_out)
    rows = np.empty(4, dtype=np.int64)
    members = np.empty(n_act, dtype=np.int64)
    given = np.zeros(6)  # force of the thruster group's efforts (spilled to the surfaces)
    for g in range(2):
        mask = thr_mask if g == 0 else srf_mask
        other = srf_mask if g == 0 else thr_mask
        target = np.zeros(6)
        n_rows = np.int64(0)
        for a in range(CONTROLLED.shape[0]):
            i = CONTROLLED[a]
            served, share = _group_share(mask, other, usable, i, g, eps)
            if not served:
                continue
            if g == 0:
                t = share * net[i]
            else:
                # What the thrusters did not give (their share missed, or their side
                # effect on a row they were not asked for) goes to the surfaces.
                t = net[i] - given[i]
                if share <= 0.0 and abs(t) <= MET_TOLERANCE * dof_scale[i]:
                    continue
            if g == 0 and share <= 0.0:
                continue
            target[i] = t
            rows[n_rows] = i
            n_rows += 1
        n_mem = np.int64(0)
        for j in range(n_act):
            if not usable[j]:
                continue
            take = False
            for a in range(n_rows):
                if mask[rows[a], j] > 0.0:
                    take = True
            if take:
                members[n_mem] = j
                n_mem += 1
        if n_mem > 0:
            _solve_with_priority(Bs, lo, hi, rows, n_rows, members, n_mem, target, dof_scale, reg,
                                 max_iter, thr_priority if g == 0 else srf_priority, efforts_out)
        if g == 0:
            for i in range(6):
                acc = 0.0
                for j in range(n_act):
                    if usable[j]:  # only the thruster group has efforts yet
                        acc += Bs[i, j] * efforts_out[j]
                given[i] = acc
    for i in range(6):
        acc = 0.0
        for j in range(n_act):
            if usable[j]:
                acc += Bs[i, j] * efforts_out[j]
            elif math.isfinite(stuck_effort[j]):
                acc += B[i, j] * efforts_out[j]
        achieved_out[i] = acc
    _controlled_residual(demand, achieved_out, residual_out)


@njit(cache=True)
def _nothing_known_faulty(health, stuck_effort):
    """True when every actuator is known healthy (``health`` 1) and none is stuck."""
    for j in range(health.shape[0]):
        if health[j] != 1.0 or math.isfinite(stuck_effort[j]):
            return False
    return True


@njit(cache=True)
def _plain_is_enough(thr_mask, srf_mask, dof_scale, residual, uncontrollable_out):
    """True when a plain distribution's ``residual`` (6,) meets every controlled row (below
    ``MET_TOLERANCE`` of its force scale) and every controlled DOF has an actuator; writes
    ``uncontrollable_out`` (6,) as the tolerant form would for a healthy vehicle."""
    for i in range(6):
        uncontrollable_out[i] = 0.0
    if _flag_uncontrollable(thr_mask, srf_mask, None, uncontrollable_out):
        return False
    for a in range(CONTROLLED.shape[0]):
        i = CONTROLLED[a]
        if not abs(residual[i]) <= MET_TOLERANCE * dof_scale[i]:
            return False
    return True


@njit(cache=True)
def _distribute_fault_aware_kernel(B, lo, hi, act, thr_mask, srf_mask, dof_scale, reg, max_iter, nu_r, demand, eps,
                                  health, stuck_effort, thr_priority, srf_priority, efforts_out, residual_out,
                                  achieved_out, uncontrollable_out):
    """The fault-aware stack's distribution rule: the plain one while it is enough, else the
    fault-tolerant one (arguments and outputs as :func:`_allocate_tolerant_kernel`, plus the
    actuators' effectiveness ``B`` (6, n_act) and effort limits ``lo``, ``hi`` at ``nu_r``,
    :func:`~hybridauv.allocation.distribution._effectiveness_matrix`).

    With every actuator healthy (``health`` all 1), none stuck, every controlled DOF served
    and the demand met by the plain distribution
    (:func:`~hybridauv.allocation.distribution._distribute_kernel`; every controlled row's
    residual below ``MET_TOLERANCE`` of its force scale), that result is used: nothing for
    the health mask, the stuck forces or the priorities to change (the tolerant form then
    meets the same demand). Otherwise, a fault known or a group saturated, the result is
    :func:`_allocate_tolerant_kernel`'s. The fault-free, unsaturated step (most of a run)
    then costs what the plain stack's distribution costs. The stack runs this kernel.
    """
    if _nothing_known_faulty(health, stuck_effort):
        _distribute_kernel(B, lo, hi, thr_mask, srf_mask, dof_scale, reg, max_iter, demand, eps, efforts_out,
                          residual_out, achieved_out)
        if _plain_is_enough(thr_mask, srf_mask, dof_scale, residual_out, uncontrollable_out):
            return
    _allocate_tolerant_kernel(act, thr_mask, srf_mask, dof_scale, reg, max_iter, nu_r, demand, eps, health,
                             stuck_effort, thr_priority, srf_priority, efforts_out, residual_out, achieved_out,
                             uncontrollable_out)


@njit(cache=True)
def _allocate_fault_aware_kernel(act, thr_mask, srf_mask, dof_scale, reg, max_iter, nu_r, demand, eps, health,
                                stuck_effort, thr_priority, srf_priority, efforts_out, residual_out, achieved_out,
                                uncontrollable_out):
    """:func:`_distribute_fault_aware_kernel` with the effectiveness computed at ``nu_r``."""
    n_act = act.kind.shape[0]
    B, lo, hi = np.zeros((6, n_act)), np.zeros(n_act), np.zeros(n_act)
    _effectiveness_matrix(act, nu_r, B, lo, hi)
    _distribute_fault_aware_kernel(B, lo, hi, act, thr_mask, srf_mask, dof_scale, reg, max_iter, nu_r, demand, eps,
                                  health, stuck_effort, thr_priority, srf_priority, efforts_out, residual_out,
                                  achieved_out, uncontrollable_out)


def allocate_tolerant(act, thr_mask, srf_mask, dof_scale, nu_r, demand, eps, health=None, stuck=None,
                      surface_priority=DEFAULT_SURFACE_PRIORITY, thruster_priority=DEFAULT_THRUSTER_PRIORITY,
                      regularisation=1e-6, max_iterations=10, plain_first=False):
    """Fault-tolerant distribution (pure; module doc), checked arguments.

    Parameters
    ----------
    act : ActuatorArrays
    thr_mask, srf_mask : (6, n_act) group membership (:func:`~.distribution.allocation_masks`)
    dof_scale : (6,) N or N m, DOF force scales (weights)
    nu_r : (6,) relative velocity, body (m/s, rad/s)
    demand : (6,) N and N m
    eps : float, surface share (eq. 2)
    health : (n_act,) known force factors (default all 1)
    stuck : (n_act,) stuck efforts, N or rad, NaN where not stuck (default none)
    surface_priority, thruster_priority : DOF indices, highest first, per group (defaults:
        pitch, heave, yaw; heave, pitch, yaw, surge)
    plain_first : bool
        The fault-aware stack's form (:func:`_allocate_fault_aware_kernel`): the plain
        distribution while nothing is known faulty and it meets the demand.

    Returns
    -------
    dict
        ``efforts`` (n_act,), ``residual`` (6,), ``achieved`` (6,), ``uncontrollable``
        (6,) bool.
    """
    n = int(act.kind.shape[0])

    def vec(v, shape, fill, name):
        a = np.full(shape, fill, dtype=np.float64) if v is None else np.ascontiguousarray(v, dtype=np.float64)
        if a.shape != shape:
            raise ValueError(f"{name} has shape {a.shape}, expected {shape}")
        return a

    thr = vec(thr_mask, (6, n), 0.0, "thr_mask")
    srf = vec(srf_mask, (6, n), 0.0, "srf_mask")
    scale = vec(dof_scale, (6,), 1.0, "dof_scale")
    if np.any(~(scale > 0)):
        raise ValueError(f"dof_scale must be > 0, got {scale}")
    pris = []
    for name, pr in (("thruster_priority", thruster_priority), ("surface_priority", surface_priority)):
        a = np.ascontiguousarray(pr, dtype=np.int64)
        if a.ndim != 1 or np.any((a < 0) | (a > 5)):
            raise ValueError(f"{name} must list DOF indices 0..5, got {pr}")
        pris.append(a)
    efforts, residual, achieved, unc = np.zeros(n), np.zeros(6), np.zeros(6), np.zeros(6)
    kernel = _allocate_fault_aware_kernel if plain_first else _allocate_tolerant_kernel
    kernel(act, thr, srf, scale, float(regularisation), int(max_iterations),
           vec(nu_r, (6,), 0.0, "nu_r"), vec(demand, (6,), 0.0, "demand"), float(eps),
           vec(health, (n,), 1.0, "health"), vec(stuck, (n,), np.nan, "stuck"), pris[0], pris[1], efforts, residual,
           achieved, unc)
    return {"efforts": efforts, "residual": residual, "achieved": achieved, "uncontrollable": unc > 0.5}
