"""Thrust distribution: generalised-force demand -> actuator efforts -> commands.

The paper's "thrust distribution" with its "equilibrium strategy", made explicit
(``docs/control.md``, D7):

1. **Split.** Each controlled DOF i's demand tau_i is split by the switching function
   (eq. 2) into a surface share eps(u) tau_i and a thruster share (1 - eps(u)) tau_i
   (surge is never split: it always goes to the thruster group). A DOF that lists
   actuators on one side only gives that side its whole demand.
2. **Share inside a group.** Each group (thrusters, surfaces) solves for the efforts x of
   its actuators (N of thrust, rad of deflection) a regularised weighted least-squares
   problem on the rows of the DOFs it serves::

       min || W_f (B x - tau_g) ||^2 + lambda || W_x x ||^2

   with B the actuators' effectiveness at the measured velocity
   (:func:`~hybridauv.actuators.models._actuator_effectiveness`), W_f = 1 / force_scale
   (DOF weights) and W_x = effort range (actuator weights), i.e. a weighted
   pseudo-inverse in normalised units: actuators share the work in proportion to what
   they can give ("balanced"). Only actuators assigned to a DOF with a non-zero share
   take part, so below u1 no surface moves and above u2 no tunnel thruster runs.
3. **Saturation.** Efforts outside their limits are clamped and fixed, and the rest of the
   group is re-solved for what is left (repeat until none is violated): what one actuator
   cannot give is redistributed to the others that can.
4. **Residual.** demand minus the force the clamped efforts give (linearised, all
   actuators) is reported per DOF: what nothing could give.
5. **Inverse models.** Efforts become commands through
   :func:`~hybridauv.actuators.models._effort_to_command` (thrust -> rpm; N and rad as is).

All kernels are pure: demand in, efforts / commands / residual out.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..actuators.models import _actuator_effectiveness, _effort_to_command
from ..core.state import CONTROLLED_DOFS, CONTROLLED_INDEX
from .switching import SWITCH_SMOOTH, _switching_weight_kernel

__all__ = ["CONTROLLED", "allocation_masks", "allocate"]

#: The controlled DOFs (indices into the 6-DOF generalised force X, Y, Z, K, M, N).
CONTROLLED = CONTROLLED_INDEX  # the controlled DOFs, surge first (core.state)


@njit(cache=True)
def _solve_linear_system(A, b, n, x_out):
    """Solve A[:n,:n] x = b[:n] by Gaussian elimination with partial pivoting (in place).

    ``A`` and ``b`` are overwritten. A (near-)singular pivot gives 0 for that unknown.
    """
    for k in range(n):
        piv = k
        best = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > best:
                best = abs(A[i, k])
                piv = i
        if piv != k:
            for c in range(n):
                tmp = A[k, c]
                A[k, c] = A[piv, c]
                A[piv, c] = tmp
            tmp = b[k]
            b[k] = b[piv]
            b[piv] = tmp
        if abs(A[k, k]) < 1e-300:
            continue
        for i in range(k + 1, n):
            f = A[i, k] / A[k, k]
            if f != 0.0:
                for c in range(k, n):
                    A[i, c] -= f * A[k, c]
                b[i] -= f * b[k]
    for k in range(n - 1, -1, -1):
        acc = b[k]
        for c in range(k + 1, n):
            acc -= A[k, c] * x_out[c]
        x_out[k] = acc / A[k, k] if abs(A[k, k]) >= 1e-300 else 0.0
    return x_out


@njit(cache=True)
def _effectiveness_matrix(act, nu_r, B_out, lo_out, hi_out):
    """B (6, n_act): force per unit effort of every actuator at ``nu_r``; effort limits."""
    b = np.zeros(6)
    for j in range(act.kind.shape[0]):
        lo, hi = _actuator_effectiveness(act, j, nu_r, b)
        lo_out[j] = lo
        hi_out[j] = hi
        for i in range(6):
            B_out[i, j] = b[i]


@njit(cache=True)
def _solve_group(B, lo, hi, rows, n_rows, members, n_mem, target, dof_scale, reg, max_iter,
                efforts_out):
    """Saturation-redistributing weighted pseudo-inverse for one actuator group.

    Parameters
    ----------
    B : (6, n_act) effectiveness (N or N m per unit effort)
    lo, hi : (n_act,) effort limits
    rows : (n_rows,) int DOF indices the group serves
    members : (n_mem,) int actuator indices taking part
    target : (6,) demand of this group, N / N m
    dof_scale : (6,) DOF force scales (weights 1/scale)
    reg : float, lambda of the regularisation (normalised units)
    max_iter : int, saturation passes
    efforts_out : (n_act,) written for the members (others untouched)
    """
    if n_mem == 0:
        return
    m, r_ = n_mem, n_rows
    # Scratch carved from two buffers (this runs twice per control step, more under
    # priority passes: one allocation instead of fourteen).
    buf = np.empty(2 * m * m + r_ * m + 7 * m + 2 * r_)
    rng, A = buf[0:m], buf[m:m + r_ * m].reshape((r_, m))
    o = m + r_ * m
    y, yr = buf[o:o + r_], buf[o + r_:o + 2 * r_]
    o += 2 * r_
    x, rhs, sol, rhs0, corr_rhs, corr = (buf[o:o + m], buf[o + m:o + 2 * m], buf[o + 2 * m:o + 3 * m],
                                         buf[o + 3 * m:o + 4 * m], buf[o + 4 * m:o + 5 * m],
                                         buf[o + 5 * m:o + 6 * m])
    o += 6 * m
    N, Nc = buf[o:o + m * m].reshape((m, m)), buf[o + m * m:o + 2 * m * m].reshape((m, m))
    ints = np.zeros(2 * m, dtype=np.int64)
    free_idx, fixed = ints[:m], ints[m:]  # fixed: 1 once an effort is clamped
    for k in range(n_mem):
        j = members[k]
        r = max(abs(lo[j]), abs(hi[j]))
        rng[k] = r if r > 0.0 else 1.0
        x[k] = 0.0
    for a in range(n_rows):
        i = rows[a]
        for k in range(n_mem):
            A[a, k] = B[i, members[k]] * rng[k] / dof_scale[i]
    for a in range(n_rows):
        y[a] = target[rows[a]] / dof_scale[rows[a]]
    for _ in range(max_iter):
        nf = np.int64(0)  # not a literal 0: core/kernels.py, "Literal counters"
        for k in range(n_mem):
            if fixed[k] == 0:
                free_idx[nf] = k
                nf += 1
        if nf == 0:
            break
        for a in range(n_rows):
            acc = y[a]
            for k in range(n_mem):
                if fixed[k] != 0:
                    acc -= A[a, k] * x[k]
            yr[a] = acc
        for p in range(nf):
            kp = free_idx[p]
            acc = 0.0
            for a in range(n_rows):
                acc += A[a, kp] * yr[a]
            rhs[p] = acc
            for q in range(nf):
                kq = free_idx[q]
                acc = 0.0
                for a in range(n_rows):
                    acc += A[a, kp] * A[a, kq]
                N[p, q] = acc + (reg if p == q else 0.0)
        # Damped normal equations, then two steps of iterative refinement: the result is
        # the weighted pseudo-inverse solution with the regularisation bias removed (to
        # O(lambda^3)), and stays bounded where the group has no authority (B ~ 0).
        for p in range(nf):
            for q in range(nf):
                Nc[p, q] = N[p, q]
            rhs0[p] = rhs[p]
        _solve_linear_system(N, rhs, nf, sol)
        for _r in range(2):
            for p in range(nf):
                acc = rhs0[p]
                for q in range(nf):
                    acc -= (Nc[p, q] - (reg if p == q else 0.0)) * sol[q]
                corr_rhs[p] = acc
                for q in range(nf):
                    N[p, q] = Nc[p, q]
            _solve_linear_system(N, corr_rhs, nf, corr)
            for p in range(nf):
                sol[p] += corr[p]
        violated = False
        for p in range(nf):
            k = free_idx[p]
            j = members[k]
            v = sol[p]
            x[k] = v
            if v * rng[k] > hi[j]:
                x[k] = hi[j] / rng[k]
                fixed[k] = 1
                violated = True
            elif v * rng[k] < lo[j]:
                x[k] = lo[j] / rng[k]
                fixed[k] = 1
                violated = True
        if not violated:
            break
    for k in range(n_mem):
        j = members[k]
        e = x[k] * rng[k]
        efforts_out[j] = min(max(e, lo[j]), hi[j])


@njit(cache=True)
def _group_share(mask, other, usable, i, g, eps):
    """(served, share) of group ``g`` (0 thrusters, 1 surfaces) on DOF ``i`` (step 1).

    ``served``: an actuator the group may use (``usable``, (n_act,) bool; None: every
    actuator) is assigned to DOF i in ``mask``;
    ``share``: the group's part of the demand: 1 for surge and for a DOF the other group
    (``other``) cannot serve, else eps(u) for the surfaces and 1 - eps(u) for the thrusters.
    """
    mine = False
    theirs = False
    for j in range(mask.shape[1]):
        ok = True
        if usable is not None:
            ok = usable[j]
        if ok and mask[i, j] > 0.0:
            mine = True
        if ok and other[i, j] > 0.0:
            theirs = True
    if not mine:
        return False, 0.0
    if i == 0 or not theirs:
        return True, 1.0
    return True, (eps if g == 1 else 1.0 - eps)


@njit(cache=True)
def _allocate_kernel(act, thr_mask, srf_mask, dof_scale, reg, max_iter, nu_r, demand, eps,
                    efforts_out, residual_out, achieved_out):
    """Distribute a demand (6,) over the actuators (steps 1-4 of the module doc).

    Parameters
    ----------
    act : ActuatorArrays of the (nominal) vehicle
    thr_mask, srf_mask : (6, n_act) float64, 1 where actuator j serves DOF i in the
        thruster / surface group
    dof_scale : (6,) N or N m, DOF weights (1 / scale)
    reg : float, regularisation lambda; max_iter : int, saturation passes
    nu_r : (6,) measured velocity (used as the relative velocity), body frame
    demand : (6,) generalised force demand, N and N m (rows 1 and 3 are ignored)
    eps : float, surface share eps(u) (eq. 2)
    efforts_out : (n_act,) N (propellers, tunnel thrusters) or rad (surfaces)
    residual_out : (6,) demand minus the linearised force of the efforts, controlled DOFs
    achieved_out : (6,) linearised force of the efforts, all DOFs
    """
    n_act = act.kind.shape[0]
    B = np.zeros((6, n_act))
    lo = np.zeros(n_act)
    hi = np.zeros(n_act)
    _effectiveness_matrix(act, nu_r, B, lo, hi)
    _distribute_kernel(B, lo, hi, thr_mask, srf_mask, dof_scale, reg, max_iter, demand, eps, efforts_out,
                      residual_out, achieved_out)


@njit(cache=True)
def _distribute_kernel(B, lo, hi, thr_mask, srf_mask, dof_scale, reg, max_iter, demand, eps, efforts_out,
                      residual_out, achieved_out):
    """:func:`_allocate_kernel` given the effectiveness ``B`` (6, n_act) and the effort limits
    ``lo``, ``hi`` (n_act,) at the measured velocity (:func:`_effectiveness_matrix`): for a
    caller that needs them for something else too (the stack's authority)."""
    n_act = B.shape[1]
    for j in range(n_act):
        efforts_out[j] = 0.0
    target = np.empty(6)
    share_pos = np.empty(6, dtype=np.bool_)
    rows = np.empty(4, dtype=np.int64)
    members = np.empty(n_act, dtype=np.int64)
    for g in range(2):
        mask = thr_mask if g == 0 else srf_mask
        other = srf_mask if g == 0 else thr_mask
        for i in range(6):
            target[i] = 0.0
            share_pos[i] = False
        n_rows = np.int64(0)
        for a in range(CONTROLLED.shape[0]):
            i = CONTROLLED[a]
            served, share = _group_share(mask, other, None, i, g, eps)
            if not served:
                continue
            target[i] = share * demand[i]
            share_pos[i] = share > 0.0
            rows[n_rows] = i
            n_rows += 1
        n_mem = np.int64(0)
        for j in range(n_act):
            take = False
            for a in range(n_rows):
                i = rows[a]
                if mask[i, j] > 0.0 and share_pos[i]:
                    take = True
            if take:
                members[n_mem] = j
                n_mem += 1
        _solve_group(B, lo, hi, rows, n_rows, members, n_mem, target, dof_scale, reg, max_iter,
                    efforts_out)
    for i in range(6):
        acc = 0.0
        for j in range(n_act):
            acc += B[i, j] * efforts_out[j]
        achieved_out[i] = acc
    _controlled_residual(demand, achieved_out, residual_out)


@njit(cache=True)
def _controlled_residual(demand, achieved, residual_out):
    """Unmet demand per DOF: demand - achieved in the controlled rows, 0 elsewhere (N, N m)."""
    for i in range(6):
        residual_out[i] = 0.0
    for a in range(CONTROLLED.shape[0]):
        i = CONTROLLED[a]
        residual_out[i] = demand[i] - achieved[i]


@njit(cache=True)
def _dof_authority_kernel(act, thr_mask, srf_mask, nu_r, eps, out):
    """Authority of each controlled DOF at ``nu_r``: the force its actuators give at their
    effort limits, each group weighted by its share (step 1), N or N m.

    A_i = (1 - eps) T_i + eps S_i, with T_i (S_i) = sum over the DOF's thrusters (surfaces)
    of |b_ij| max(|effort_min_j|, |effort_max_j|) at the measured velocity; a DOF served by
    one group only (and surge) gets that group's sum. Rows of uncontrolled DOFs are 0.
    This is what 100 % of a law's feedback output means at the current speed, the same
    for every law (docs/control.md, "Authority").
    """
    n_act = act.kind.shape[0]
    B = np.zeros((6, n_act))
    lo = np.zeros(n_act)
    hi = np.zeros(n_act)
    _effectiveness_matrix(act, nu_r, B, lo, hi)
    _authority_kernel(B, lo, hi, thr_mask, srf_mask, eps, out)


@njit(cache=True)
def _authority_kernel(B, lo, hi, thr_mask, srf_mask, eps, out):
    """:func:`_dof_authority_kernel` given the effectiveness ``B`` (6, n_act) and the effort
    limits ``lo``, ``hi`` (n_act,) at the measured velocity (:func:`_effectiveness_matrix`)."""
    n_act = B.shape[1]
    thr = np.zeros(6)
    srf = np.zeros(6)
    has_thr = np.zeros(6, dtype=np.bool_)
    has_srf = np.zeros(6, dtype=np.bool_)
    for j in range(n_act):
        reach = max(abs(lo[j]), abs(hi[j]))
        for a in range(CONTROLLED.shape[0]):
            i = CONTROLLED[a]
            if thr_mask[i, j] > 0.0:
                thr[i] += abs(B[i, j]) * reach
                has_thr[i] = True
            if srf_mask[i, j] > 0.0:
                srf[i] += abs(B[i, j]) * reach
                has_srf[i] = True
    for i in range(6):
        out[i] = 0.0
    for a in range(CONTROLLED.shape[0]):
        i = CONTROLLED[a]
        if has_thr[i] and has_srf[i] and i != 0:
            out[i] = (1.0 - eps) * thr[i] + eps * srf[i]
        else:
            out[i] = thr[i] + srf[i]


@njit(cache=True)
def _efforts_to_commands_kernel(act, nu_r, efforts, commands_out):
    """Inverse actuator models: efforts (N or rad) -> commands (rpm, N, rad), clamped."""
    for j in range(act.kind.shape[0]):
        commands_out[j] = _effort_to_command(act, j, nu_r, efforts[j])


# --------------------------------------------------------------------------- Python API
def allocation_masks(vehicle, allocation) -> tuple[np.ndarray, np.ndarray]:
    """(thr_mask, srf_mask), each (6, n_act), from a controller's ``[allocation]`` section."""
    names = [a.name for a in vehicle.actuators]
    thr = np.zeros((6, len(names)))
    srf = np.zeros((6, len(names)))
    for dof, i in CONTROLLED_DOFS.items():
        group = getattr(allocation, dof)
        for n in group.thrusters:
            thr[i, names.index(n)] = 1.0
        for n in group.surfaces:
            srf[i, names.index(n)] = 1.0
    return thr, srf


def allocate(act, thr_mask, srf_mask, dof_scale, nu_r, demand, eps=None, u1=0.5, u2=0.8,
             regularisation=1e-6, max_iterations=10):
    """Distribute a generalised-force demand over the actuators (pure; see module doc).

    Parameters
    ----------
    act : ActuatorArrays
        The vehicle's actuators (``build_actuators(vehicle)`` or ``build_plant(v).act``).
    thr_mask, srf_mask : (6, n_act) array_like
        Group membership (see :func:`allocation_masks`).
    dof_scale : (6,) array_like
        DOF force scales, N or N m (weights).
    nu_r : (6,) array_like
        Velocity relative to the water, body frame (m/s, rad/s).
    demand : (6,) array_like
        Demand tau (X, Y, Z, K, M, N), N and N m; Y and K are not allocated.
    eps : float, optional
        Surface share; default eps(u) of eq. 2 at u = nu_r[0] with band (u1, u2).

    Returns
    -------
    dict
        ``efforts`` (n_act,) N / rad, ``commands`` (n_act,) rpm / N / rad,
        ``residual`` (6,) N / N m, ``achieved`` (6,) N / N m, ``eps``.
    """
    nu_r = np.ascontiguousarray(nu_r, dtype=np.float64)
    demand = np.ascontiguousarray(demand, dtype=np.float64)
    if eps is None:
        eps = _switching_weight_kernel(float(nu_r[0]), float(u1), float(u2), SWITCH_SMOOTH, 0.0)
    n = act.kind.shape[0]
    efforts, residual, achieved, commands = np.zeros(n), np.zeros(6), np.zeros(6), np.zeros(n)
    _allocate_kernel(act, np.ascontiguousarray(thr_mask, dtype=np.float64),
                    np.ascontiguousarray(srf_mask, dtype=np.float64),
                    np.ascontiguousarray(dof_scale, dtype=np.float64), float(regularisation),
                    int(max_iterations), nu_r, demand, float(eps), efforts, residual, achieved)
    _efforts_to_commands_kernel(act, nu_r, efforts, commands)
    return {"efforts": efforts, "commands": commands, "residual": residual,
            "achieved": achieved, "eps": float(eps)}
