"""The onboard control stack: measurement + reference -> actuator commands, every period.

One control step (:func:`_stack_step_kernel`, behind the checked door :meth:`ControlStack.step`):

1. check the measurement (N_MEAS,) ``[eta, nu]`` and reference (3,) ``(u_d, psi_d, z_d)``:
   anything non-finite -> hold the last command, set a flag, leave the state as it was;
2. switching weight eps(u) (eq. 2) at the measured surge speed;
3. guidance: theta_d = eps(u) * eq. 1 (level trim at low speed, where depth is held by the
   tunnel thrusters; pitching toward the target as speed rises), D1/D5;
4. errors and rates per controlled DOF (surge speed, depth, pitch, heading wrapped to
   (-pi, pi]); rates from the measured velocities through the kinematics (derivative on
   the measurement; the surge acceleration by a backward difference);
5. the law of the configuration (any registered law, :mod:`hybridauv.control.laws`: S-plane
   eq. 3, MSC eq. 4-6/17, PID) -> a feedback part and a static part (% of force_scale) ->
   demand tau_i, N or N m. The feedback's 100 % is the DOF's authority at this speed
   (``[controller] feedback_units = "authority"``, ours) or a fixed force, the DOF's
   authority straight ahead at ``force_units_speed`` (``"force"``: eq. 4 as printed adds
   G_hat, a force, to Ks exp(alpha u^2) h(s); D19): :func:`fixed_feedback_scale`;
6. thrust distribution (:mod:`hybridauv.allocation.distribution`) -> efforts -> commands.

A *fault-aware* stack (``ControlStack(..., fault_tolerant=True)``, the ``<law>_aware``
variants of the fault experiments) also runs the onboard detector
(:mod:`hybridauv.detection.monitor`) on the commands it sent, the actuator feedback and the
measurement, before step 1 (the feedback is independent of the navigation), and
distributes with the fault-tolerant form (:mod:`hybridauv.allocation.tolerant`): the
detector's health mask, its stuck positions as known disturbances, the controller file's
priority orders when saturated. While nothing is known faulty it runs the plain
distribution first and keeps it when it meets the demand (the rule of
:func:`~hybridauv.allocation.tolerant._distribute_fault_aware_kernel`), so a fault-free,
unsaturated step costs today's distribution plus the detector. Its state carries the detector's state after the
fixed part; its info adds ``health_<actuator>``, ``stuck_position_<actuator>`` (command
units, NaN when not stuck), ``channel_<x..r>`` (the detector's channel bits) and
``uncontrollable_<DOF>``. The unaware stack ignores the feedback.

The stack needs the nominal vehicle's actuator arrays (for the effectiveness and the
inverse models) and nothing else of the plant. Its state is an explicit float64 vector
(:mod:`.layout`) returned by :meth:`ControlStack.reset` and by every
:meth:`ControlStack.step`; the internals of a step are an info vector (:mod:`.layout`).
Its kernel is compiled once per law (the type of the law's gains picks its step).

The stack is its own stage (``hybridauv/stack/``, after ``allocation``): it composes the
control laws (stage ``control``) with the thrust distribution (stage ``allocation``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from ..actuators.models import ActuatorArrays, build_actuators, _command_to_effort, command_units, effort_units
from ..allocation.distribution import (
    _allocate_kernel,
    _distribute_kernel,
    allocation_masks,
    _authority_kernel,
    _dof_authority_kernel,
    _effectiveness_matrix,
    _efforts_to_commands_kernel,
)
from ..allocation.switching import SWITCH_HARD, SWITCH_SMOOTH, _switching_weight_kernel
from ..allocation.tolerant import _distribute_fault_aware_kernel
from ..control.config import ControllerBase
from ..control.laws import check_against_vehicle, law_module, law_step, law_trim_memory
from ..control.shapes import _clip, _depth_to_pitch_kernel
from ..core.frames import wrap_to_pi
from ..vehicle.envelope import PlausibilityEnvelope
from ..core.state import CONTROLLED_DOFS, CONTROLLED_INDEX, DOF_LABELS, N_DOF, N_MEAS, N_REF, NU_START
from ..detection.monitor import Detector, DetectorArrays, build_detector, _detector_reset_kernel, _detector_step_kernel
from ..detection.monitor import state_size as detector_state_size
from .layout import (
    I_ACHIEVED,
    I_AUTHORITY,
    I_DEMAND,
    I_DT,
    I_E,
    I_EDOT,
    I_EPS,
    I_F,
    I_FLAGS,
    I_MEMORY,
    I_RESIDUAL,
    I_THETA_D,
    I_U_N,
    S_CMD,
    S_HAS_PREV,
    S_HOLDS,
    S_MEMORY,
    S_REF_PREV,
    S_T_PREV,
    S_U_PREV,
    StackLayout,
    info_names,
    info_units,
    stack_layout,
)

__all__ = ["ControlStack", "ControlArrays", "build_control_arrays", "stack_layout_for", "DOF_LABELS",
           "FEEDBACK_AUTHORITY", "FEEDBACK_FORCE", "FEEDBACK_UNITS", "force_units_speed", "fixed_feedback_scale",
           "FLAG_MEASUREMENT_INVALID", "FLAG_REFERENCE_INVALID", "FLAG_RESIDUAL", "FLAG_OUTPUT_LIMITED",
           "FLAG_COMMAND_INVALID", "FLAG_TIME_INVALID", "FLAG_DT_TOO_SHORT", "FLAG_DT_FALLBACK",
           "MIN_DT_FRACTION", "MAX_DT_PERIODS", "S_CMD", "S_MEMORY"]

#: ``[controller] feedback_units``: 100 % of a law's feedback part is the DOF's authority at
#: the current speed (authority) or a fixed force (force, eq. 4 as printed; D19).
FEEDBACK_AUTHORITY = 0
FEEDBACK_FORCE = 1
FEEDBACK_UNITS = {"authority": FEEDBACK_AUTHORITY, "force": FEEDBACK_FORCE}
# The `[switching] mode` names of the config, mapped once to the kernel's flags.
SWITCH_MODES = {"smooth": SWITCH_SMOOTH, "hard": SWITCH_HARD}

FLAG_MEASUREMENT_INVALID = 1
FLAG_REFERENCE_INVALID = 2
FLAG_RESIDUAL = 4  # a DOF's demand was not met (|residual| > 1 % of its force_scale)
FLAG_OUTPUT_LIMITED = 8  # a law's feedback part hit its output_limit
FLAG_COMMAND_INVALID = 16  # the allocation produced a non-finite command (held instead)
FLAG_TIME_INVALID = 32  # t is not finite (held)
FLAG_DT_TOO_SHORT = 64  # t is not later than the last valid step by MIN_DT_FRACTION periods (held)
FLAG_DT_FALLBACK = 128  # t jumped by 10 periods or more: the nominal period was used as dt

#: A measurement less than this fraction of a control period after the last valid one
#: (or earlier) carries no new information and would turn noise into huge rates (a 1 ns
#: step gives a 1e7 rate error): the last command is held instead.
MIN_DT_FRACTION = 0.1
#: A time jump of this many control periods or more (a navigation dropout) is not
#: integrated as it is: dt falls back to the nominal period, flagged FLAG_DT_FALLBACK.
MAX_DT_PERIODS = 10.0


class StackSettings(NamedTuple):
    """The stack's settings that do not depend on the law (timing, switching, guidance,
    scales, allocation, the layout of the state and info vectors): the kernels that take
    only these (errors, allocation, hold, detector, reset) compile once for every law."""

    period: float  # s
    u_ref: float  # m/s
    switch_mode: int
    u1: float
    u2: float
    u_switch: float
    mu: float
    max_pitch: float  # rad
    min_speed: float  # m/s
    pitch_by_eps: int
    feedback_units: int  # FEEDBACK_AUTHORITY or FEEDBACK_FORCE: what 100 % of a feedback part is
    feedback_force: np.ndarray  # (6,) N / N m per 100 % of feedback in force units (D19)
    force_scale: np.ndarray  # (6,) N / N m per 100 %
    error_scale: np.ndarray  # (6,)
    rate_scale: np.ndarray  # (6,)
    output_limit: np.ndarray  # (6,) %
    thr_mask: np.ndarray  # (6, n_act)
    srf_mask: np.ndarray  # (6, n_act)
    regularisation: float
    max_iterations: int
    act: ActuatorArrays  # nominal vehicle's actuators
    n_act: int
    layout: StackLayout
    thr_priority: np.ndarray  # (k,) int64 DOF indices, highest first, thruster group (fault-aware only)
    srf_priority: np.ndarray  # (k,) int64, surface group
    det: DetectorArrays  # detector thresholds (fault-aware only)


class ControlArrays(NamedTuple):
    """A controller configuration as kernel-ready arrays (see :func:`build_control_arrays`):
    the law's own gains (its module's ``Gains``: the type the stack's step kernel is compiled
    for) and the law-independent settings."""

    gains: tuple  # the law's Gains
    settings: StackSettings


def stack_layout_for(cfg: ControllerBase, n_act: int, fault_tolerant: bool = False) -> StackLayout:
    """The state and info layout of a stack of ``cfg``'s law over ``n_act`` actuators."""
    return stack_layout(n_act, len(law_module(cfg).INTERNALS) * N_DOF, fault_tolerant, detector_state_size(n_act))


def force_units_speed(vehicle, cfg: ControllerBase) -> float:
    """m/s: the speed whose authority is the fixed force scale of ``feedback_units = "force"``
    (``[controller] force_units_speed``; default the vehicle's cruise speed, the gain
    procedure's design speed u*, so the designed gains mean the same loop there in both units)."""
    speed = cfg.controller.force_units_speed
    return float(vehicle.vehicle.cruise_speed if speed is None else speed)


def fixed_feedback_scale(vehicle, cfg: ControllerBase) -> np.ndarray:
    """(6,) N / N m: 100 % of a law's feedback part in force units (D19; eq. 4 as printed adds
    G_hat, a force, to Ks exp(alpha u^2) h(s), so its feedback is a fixed force too): the
    DOF's authority A_i(u_f) straight ahead at u_f = :func:`force_units_speed`, the share of
    each actuator group by eps(u_f) (eq. 2). Where u = u_f (straight and level) the force
    and authority units give the same demand; elsewhere the force units' feedback is
    A_i(u_f) / A_i(u) times the authority units'."""
    act = build_actuators(vehicle)
    thr, srf = allocation_masks(vehicle, cfg.allocation)
    sw = cfg.switching
    u = force_units_speed(vehicle, cfg)
    eps = _switching_weight_kernel(u, float(sw.u1), float(sw.u2), SWITCH_MODES[sw.mode],
                                   float(sw.switch_speed))
    nu_r = np.zeros(6)
    nu_r[0] = u
    out = np.zeros(N_DOF)
    _dof_authority_kernel(act, thr, srf, nu_r, eps, out)
    return out


def build_control_arrays(vehicle, cfg: ControllerBase, fault_tolerant: bool = False) -> ControlArrays:
    """Kernel arrays for ``cfg`` on the nominal ``vehicle`` (checked against it by the caller:
    :class:`ControlStack` does it once)."""
    law = law_module(cfg)
    act = build_actuators(vehicle)
    n_act = int(act.kind.shape[0])
    force_scale, error_scale, rate_scale = np.ones(N_DOF), np.ones(N_DOF), np.ones(N_DOF)
    output_limit = np.full(N_DOF, 100.0)
    for name, i in CONTROLLED_DOFS.items():
        d = cfg.dof(name)
        force_scale[i], error_scale[i], rate_scale[i] = d.force_scale, d.error_scale, d.rate_scale
        output_limit[i] = d.output_limit
    thr, srf = allocation_masks(vehicle, cfg.allocation)
    sw, g = cfg.switching, cfg.guidance
    layout = stack_layout_for(cfg, n_act, fault_tolerant)
    return ControlArrays(gains=law.gains(cfg), settings=StackSettings(
        period=float(cfg.controller.control_period),
        u_ref=float(cfg.controller.reference_speed),
        switch_mode=SWITCH_MODES[sw.mode],
        u1=float(sw.u1), u2=float(sw.u2), u_switch=float(sw.switch_speed),
        mu=float(g.mu), max_pitch=float(g.max_pitch), min_speed=float(g.min_speed),
        pitch_by_eps=int(g.scale_by_switching),
        feedback_units=FEEDBACK_UNITS[cfg.controller.feedback_units],
        feedback_force=fixed_feedback_scale(vehicle, cfg),
        force_scale=force_scale, error_scale=error_scale, rate_scale=rate_scale,
        output_limit=output_limit, thr_mask=thr, srf_mask=srf,
        regularisation=float(cfg.allocation.regularisation),
        max_iterations=int(cfg.allocation.max_iterations), act=act, n_act=n_act, layout=layout,
        thr_priority=np.array([CONTROLLED_DOFS[d] for d in cfg.allocation.thruster_priority], dtype=np.int64),
        srf_priority=np.array([CONTROLLED_DOFS[d] for d in cfg.allocation.surface_priority], dtype=np.int64),
        det=build_detector(vehicle, cfg.detection, cfg.controller.control_period)))


@njit(cache=True)
def _stack_reset_kernel(s, state):
    """Zero the stack state (no history, zero memories, zero last command); a fresh detector."""
    for i in range(state.shape[0]):
        state[i] = 0.0
    L = s.layout
    if L.tolerant != 0:
        _detector_reset_kernel(s.n_act, state[L.s_detector:])


@njit(cache=True)
def _hold(s, state, info, cmd_out, flag):
    """Hold the last command: finite and inside the limits whatever the state holds (a
    non-finite last command becomes 0, clipped into the limits)."""
    for j in range(s.n_act):
        c = state[S_CMD + j]
        if not math.isfinite(c):
            c = 0.0
        c = _clip(c, s.act.cmd_min[j], s.act.cmd_max[j])
        cmd_out[j] = c
        state[S_CMD + j] = c
    state[S_HOLDS] += 1.0
    info[I_FLAGS] = float(flag)


@njit(cache=True)
def _invalid_input(meas, ref):
    """FLAG_* of the first non-finite input (0 = all finite)."""
    for i in range(N_MEAS):
        if not math.isfinite(meas[i]):
            return FLAG_MEASUREMENT_INVALID
    for i in range(N_REF):
        if not math.isfinite(ref[i]):
            return FLAG_REFERENCE_INVALID
    return 0


@njit(cache=True)
def _errors_kernel(s, state, t, meas, ref, e, ed, dof_ref):
    """Guidance (eq. 1, D1/D5), errors and error rates of the controlled DOFs (SI).

    e = r - y per DOF (speed, depth, pitch, heading wrapped to (-pi, pi]); the error rate
    is e_dot = r_dot - y_dot (D12): the reference's rate by a backward difference over the
    period (0 on the first step), the measured rate from the velocities through the
    kinematics (z_dot, theta_dot, psi_dot) and, for surge, by a backward difference.
    Writes ``e``, ``ed`` (6,) and the per-DOF reference ``dof_ref`` (6,): (u_d, -, z_d, -,
    theta_d, psi_d). Returns (dt, eps, u_n, theta_d).
    """
    phi, theta, psi = meas[3], meas[4], meas[5]
    u, v, w, q, r = meas[6], meas[7], meas[8], meas[10], meas[11]
    z = meas[2]
    has_prev = state[S_HAS_PREV] > 0.0
    dt = s.period
    if has_prev:
        elapsed = t - state[S_T_PREV]
        if elapsed > 0.0 and elapsed < MAX_DT_PERIODS * s.period:
            dt = elapsed
    u_dot = (u - state[S_U_PREV]) / dt if has_prev else 0.0
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    if abs(cth) < 1e-6:
        cth = 1e-6
    z_dot = -sth * u + cth * sphi * v + cth * cphi * w
    theta_dot = cphi * q - sphi * r
    psi_dot = (sphi * q + cphi * r) / cth

    eps = _switching_weight_kernel(u, s.u1, s.u2, s.switch_mode, s.u_switch)
    u_n = _clip(u / s.u_ref, -2.0, 2.0)
    depth_error = ref[2] - z
    theta_d = _depth_to_pitch_kernel(depth_error, u, s.mu, s.max_pitch, s.min_speed)
    if s.pitch_by_eps != 0:
        theta_d *= eps
    for i in range(N_DOF):
        e[i] = 0.0
        ed[i] = 0.0
        dof_ref[i] = 0.0
    dof_ref[0], dof_ref[2], dof_ref[4], dof_ref[5] = ref[0], ref[2], theta_d, ref[1]
    ref_rate = np.zeros(N_DOF)
    if has_prev:
        for i in range(N_DOF):
            ref_rate[i] = (dof_ref[i] - state[S_REF_PREV + i]) / dt
        ref_rate[5] = wrap_to_pi(dof_ref[5] - state[S_REF_PREV + 5]) / dt
    e[0], ed[0] = ref[0] - u, ref_rate[0] - u_dot
    e[2], ed[2] = depth_error, ref_rate[2] - z_dot
    e[4], ed[4] = theta_d - theta, ref_rate[4] - theta_dot
    e[5], ed[5] = wrap_to_pi(ref[1] - psi), ref_rate[5] - psi_dot
    return dt, eps, u_n, theta_d


@njit(cache=True)
def _detect(s, state, t, meas, feedback, info):
    """The detector's step (fault-aware stack): health, stuck positions, channel bits written
    straight into their places in info (no temporary arrays: this runs every step)."""
    n, L = s.n_act, s.layout
    _detector_step_kernel(s.det, state[L.s_detector:], t, state[S_CMD:S_CMD + n], feedback, meas,
                         info[L.i_health:L.i_health + n], info[L.i_stuck:L.i_stuck + n],
                         info[L.i_channel:L.i_channel + N_MEAS])


@njit(cache=True)
def _stack_step_kernel(ctrl, state, t, meas, ref, cmd_out, info, feedback):
    """One control step (module doc); ``state`` is updated in place. Unchecked: the shapes
    must be those of ``ctrl.settings.layout`` (:meth:`ControlStack.step` is the checked door).

    Parameters
    ----------
    ctrl : ControlArrays
    state : (layout.state_size,) float64, stack state, updated in place
    t : float, time of the measurement, s
    meas : (N_MEAS,) float64, measured [x, y, z, phi, theta, psi, u, v, w, p, q, r] (SI, NED/body)
    ref : (N_REF,) float64, (u_d m/s, psi_d rad, z_d m)
    cmd_out : (n_act,) float64, commands written (rpm, N, rad)
    info : (layout.info_size,) float64, internals written (:mod:`.layout`)
    feedback : (n_act,) float64, fed-back actuator positions (rpm, N, rad), NaN where not
        sent (read by a fault-aware stack only)
    """
    s = ctrl.settings
    for i in range(info.shape[0]):
        info[i] = 0.0
    n, L = s.n_act, s.layout
    if L.tolerant != 0:
        _detect(s, state, t, meas, feedback, info)
    bad_input = _invalid_input(meas, ref)
    if bad_input == 0 and not math.isfinite(t):
        bad_input = FLAG_TIME_INVALID
    dt_flag = 0
    if bad_input == 0 and state[S_HAS_PREV] > 0.0:
        elapsed = t - state[S_T_PREV]
        if elapsed < MIN_DT_FRACTION * s.period:
            bad_input = FLAG_DT_TOO_SHORT
        elif elapsed >= MAX_DT_PERIODS * s.period:
            dt_flag = FLAG_DT_FALLBACK
    if bad_input != 0:
        _hold(s, state, info, cmd_out, bad_input)
        return
    e, ed, dof_ref = np.zeros(N_DOF), np.zeros(N_DOF), np.zeros(N_DOF)
    dt, eps, u_n, theta_d = _errors_kernel(s, state, t, meas, ref, e, ed, dof_ref)
    e_n, ed_n = np.zeros(N_DOF), np.zeros(N_DOF)
    for i in range(N_DOF):
        e_n[i] = e[i] / s.error_scale[i]
        ed_n[i] = ed[i] / s.rate_scale[i]
    mem = state[S_MEMORY:S_MEMORY + N_DOF].copy()
    fb, static, mem_new = np.zeros(N_DOF), np.zeros(N_DOF), np.zeros(N_DOF)
    internals = np.zeros(L.n_internals)
    law_step(ctrl.gains, e_n, ed_n, u_n, dt, s.output_limit, mem, fb, static, mem_new, internals)
    nu_r = meas[NU_START:N_MEAS].copy()
    # The actuators' effectiveness once, for the authority and the distribution.
    B, lo, hi = np.zeros((N_DOF, n)), np.zeros(n), np.zeros(n)
    _effectiveness_matrix(s.act, nu_r, B, lo, hi)
    authority = np.zeros(N_DOF)
    _authority_kernel(B, lo, hi, s.thr_mask, s.srf_mask, eps, authority)
    flags = dt_flag
    demand = np.zeros(N_DOF)
    f_pct = np.zeros(N_DOF)
    for a in range(CONTROLLED_INDEX.shape[0]):
        i = CONTROLLED_INDEX[a]
        lim = s.output_limit[i]
        if fb[i] > lim or fb[i] < -lim:
            flags |= FLAG_OUTPUT_LIMITED
            fb[i] = _clip(fb[i], -lim, lim)
        # eq. 4: f = static + feedback; the feedback's 100 % by the configured units (D19)
        fb_scale = authority[i] if s.feedback_units == FEEDBACK_AUTHORITY else s.feedback_force[i]
        demand[i] = fb[i] / 100.0 * fb_scale + static[i] / 100.0 * s.force_scale[i]
        f_pct[i] = 100.0 * demand[i] / s.force_scale[i]
    _allocate_and_finish(s, state, nu_r, B, lo, hi, eps, demand, mem_new, cmd_out, info, flags)
    if info[I_FLAGS] == float(FLAG_COMMAND_INVALID):
        return
    for i in range(N_DOF):
        state[S_REF_PREV + i] = dof_ref[i]
        info[I_E + i] = e[i]
        info[I_EDOT + i] = ed[i]
        info[I_F + i] = f_pct[i]
        info[I_AUTHORITY + i] = authority[i]
    for k in range(L.n_internals):
        info[L.i_internals + k] = internals[k]
    info[I_EPS] = eps
    info[I_THETA_D] = theta_d
    info[I_U_N] = u_n
    info[I_DT] = dt
    state[S_HAS_PREV] = 1.0
    state[S_T_PREV] = t
    state[S_U_PREV] = meas[6]


@njit(cache=True)
def _allocate_and_finish(s, state, nu_r, B, lo, hi, eps, demand, mem_new, cmd_out, info, flags):
    """Thrust distribution of ``demand``, commands, and the state/info that go with them.

    ``B``, ``lo``, ``hi``: the actuators' effectiveness (6, n_act) and effort limits at
    ``nu_r`` (:func:`~hybridauv.allocation.distribution._effectiveness_matrix`). The unaware
    stack distributes plainly; the fault-aware one by the rule of
    :func:`~hybridauv.allocation.tolerant._distribute_fault_aware_kernel` with the
    detector's health and stuck positions (read from info).

    A non-finite intermediate (absurd but finite inputs can overflow) holds the last command
    and keeps the previous memories, as for an invalid measurement (flag COMMAND_INVALID).
    """
    n, L = s.n_act, s.layout
    efforts = np.zeros(n)
    residual = np.zeros(N_DOF)
    achieved = np.zeros(N_DOF)
    if L.tolerant != 0:
        stuck_effort = np.full(n, np.nan)
        for j in range(n):
            stuck = info[L.i_stuck + j]
            if math.isfinite(stuck):
                stuck_effort[j] = _command_to_effort(s.act, j, nu_r, stuck)
        _distribute_fault_aware_kernel(B, lo, hi, s.act, s.thr_mask, s.srf_mask, s.force_scale,
                                      s.regularisation, s.max_iterations, nu_r, demand, eps,
                                      info[L.i_health:L.i_health + n], stuck_effort, s.thr_priority,
                                      s.srf_priority, efforts, residual, achieved,
                                      info[L.i_uncontrollable:L.i_uncontrollable + N_DOF])
    else:
        _distribute_kernel(B, lo, hi, s.thr_mask, s.srf_mask, s.force_scale, s.regularisation,
                          s.max_iterations, demand, eps, efforts, residual, achieved)
    _efforts_to_commands_kernel(s.act, nu_r, efforts, cmd_out)
    bad = False
    for j in range(n):
        if not math.isfinite(cmd_out[j]):
            bad = True
    for i in range(N_DOF):
        if not math.isfinite(mem_new[i]) or not math.isfinite(demand[i]):
            bad = True
    if bad:
        # np.int64: not a literal (core/kernels.py, "Literal counters")
        _hold(s, state, info, cmd_out, np.int64(FLAG_COMMAND_INVALID))
        return
    for j in range(n):
        cmd_out[j] = _clip(cmd_out[j], s.act.cmd_min[j], s.act.cmd_max[j])
        state[S_CMD + j] = cmd_out[j]
        info[L.i_effort + j] = efforts[j]
    for i in range(N_DOF):
        state[S_MEMORY + i] = mem_new[i]
        if abs(residual[i]) > 0.01 * s.force_scale[i]:
            flags |= FLAG_RESIDUAL
        info[I_MEMORY + i] = mem_new[i]
        info[I_DEMAND + i] = demand[i]
        info[I_RESIDUAL + i] = residual[i]
        info[I_ACHIEVED + i] = achieved[i]
    info[I_FLAGS] = float(flags)


@njit(cache=True)
def _stack_trim_kernel(ctrl, state, t, meas, ref, trim_force, cmd_out):
    """A stack state as after cruising at trim: memories from the trim force, the trim's
    commands as the last command, the measurement and references as the previous sample.

    ``trim_force`` (6,): the generalised force (N, N m) that holds the nominal vehicle in
    its initial condition (:func:`hybridauv.simulation.trim.trim_force`). Each law's
    memories are set by its trim rule (:func:`~hybridauv.control.laws.law_trim_memory`);
    the commands are the allocation of the demand the law then gives at zero error.
    """
    s = ctrl.settings
    _stack_reset_kernel(s, state)  # a fresh detector too (fault-aware)
    L = s.layout
    trim_pct = np.zeros(N_DOF)
    for i in range(N_DOF):
        trim_pct[i] = 100.0 * trim_force[i] / s.force_scale[i]
    mem = np.zeros(N_DOF)
    law_trim_memory(ctrl.gains, trim_pct, mem)
    zeros = np.zeros(N_DOF)
    fb, static, mem_new = np.zeros(N_DOF), np.zeros(N_DOF), np.zeros(N_DOF)
    internals = np.zeros(L.n_internals)
    u_n = _clip(meas[6] / s.u_ref, -2.0, 2.0)
    # One law evaluation at zero error with dt -> 0 leaves every memory where it is.
    law_step(ctrl.gains, zeros, zeros, u_n, 1e-300, s.output_limit, mem, fb, static, mem_new, internals)
    demand = np.zeros(N_DOF)
    for a in range(CONTROLLED_INDEX.shape[0]):
        i = CONTROLLED_INDEX[a]
        demand[i] = static[i] / 100.0 * s.force_scale[i]
    nu_r = meas[NU_START:N_MEAS].copy()
    eps = _switching_weight_kernel(meas[6], s.u1, s.u2, s.switch_mode, s.u_switch)
    n = s.n_act
    info = np.zeros(L.info_size)
    if L.tolerant != 0:  # before any feedback: every actuator healthy, none stuck
        for j in range(n):
            info[L.i_health + j] = 1.0
            info[L.i_stuck + j] = np.nan
    B, lo, hi = np.zeros((N_DOF, n)), np.zeros(n), np.zeros(n)
    _effectiveness_matrix(s.act, nu_r, B, lo, hi)
    _allocate_and_finish(s, state, nu_r, B, lo, hi, eps, demand, mem, cmd_out, info, np.int64(0))
    e, ed, dof_ref = np.zeros(N_DOF), np.zeros(N_DOF), np.zeros(N_DOF)
    _errors_kernel(s, state, t, meas, ref, e, ed, dof_ref)
    for i in range(N_DOF):
        state[S_REF_PREV + i] = dof_ref[i]
    state[S_HAS_PREV] = 1.0
    state[S_T_PREV] = t - s.period
    state[S_U_PREV] = meas[6]


def _real_vector(value, what: str, shape: tuple[int, ...], meaning: str = "") -> np.ndarray:
    """A new contiguous float64 copy of ``value``, refused (ValueError) unless it is real and
    exactly ``shape``: a (3, 4) array is not flattened into 12 values, and a complex one does
    not silently lose its imaginary part."""
    arr = np.asarray(value)
    if np.iscomplexobj(arr):
        raise ValueError(f"{what} is complex ({arr.dtype}); expected real values")
    if arr.shape != shape:
        raise ValueError(f"{what} has shape {arr.shape}, expected {shape}{meaning}")
    try:
        return np.array(arr, dtype=np.float64, order="C", copy=True)
    except (TypeError, ValueError):
        raise ValueError(f"{what} of dtype {arr.dtype}: expected numbers") from None


class ControlStack:
    """The onboard control stack for one vehicle and one controller configuration.

    Parameters
    ----------
    vehicle : Vehicle
        The *nominal* vehicle: the stack uses its actuator data (effectiveness, limits,
        inverse models) and nothing else of the plant.
    config : a law's Config
        A validated controller (:func:`hybridauv.control.laws.load_controller`); it is
        checked against ``vehicle`` here, once.
    fault_tolerant : bool
        Fault-aware: detection on the actuator feedback and measurement, and the
        fault-tolerant distribution (module doc). False: today's stack.

    Examples
    --------
    >>> stack = ControlStack(vehicle, config)          # doctest: +SKIP
    >>> state = stack.reset()                           # doctest: +SKIP
    >>> cmd, state, info = stack.step(state, 0.0, measurement, (2.0, 0.0, 5.0))  # doctest: +SKIP
    """

    def __init__(self, vehicle, config: ControllerBase, fault_tolerant: bool = False):
        check_against_vehicle(config, vehicle)
        self.vehicle = vehicle
        self.config = config
        self.law = law_module(config)
        self.fault_tolerant = bool(fault_tolerant)
        self.arrays = build_control_arrays(vehicle, config, fault_tolerant)
        self.envelope = PlausibilityEnvelope.of(vehicle)
        self.layout = self.arrays.settings.layout
        self.detector = Detector(vehicle, config.detection) if self.fault_tolerant else None
        self.actuator_names = [a.name for a in vehicle.actuators]
        self.command_units = command_units(self.arrays.settings.act)
        self.info_names = info_names(self.layout, self.law.INTERNALS, self.actuator_names)
        self.info_units = info_units(self.layout, self.law.INTERNALS, effort_units(self.arrays.settings.act), self.command_units)

    @property
    def n_act(self) -> int:
        return self.arrays.settings.n_act

    @property
    def period(self) -> float:
        """Control period, s."""
        return self.arrays.settings.period

    @property
    def state_size(self) -> int:
        return self.layout.state_size

    @property
    def info_size(self) -> int:
        return self.layout.info_size

    def reset(self) -> np.ndarray:
        """A fresh stack state: no history, zero accumulators/offsets/integrals, zero command."""
        state = np.zeros(self.state_size)
        _stack_reset_kernel(self.arrays.settings, state)
        return state

    def _with_detector_state(self, state, change):
        if self.detector is None:
            raise ValueError("this stack is not fault-aware (ControlStack(..., fault_tolerant=True))")
        new = np.array(state, dtype=np.float64, copy=True)
        if new.shape != (self.state_size,):
            raise ValueError(f"state has shape {new.shape}, expected ({self.state_size},)")
        start = self.layout.s_detector
        new[start:] = change(new[start:])
        return new

    def declare_fault(self, state: np.ndarray, actuator: str, kind: str, value: float | None = None) -> np.ndarray:
        """A new state with a fault declared from outside (a status message, an operator).

        ``kind``: "loss", "stuck" (at ``value``, command units; None: at its last feedback)
        or "degraded" (``value`` = known efficiency). See
        :meth:`hybridauv.detection.monitor.Detector.declare`.
        """
        return self._with_detector_state(state, lambda d: self.detector.declare(d, actuator, kind, value))

    def clear_fault(self, state: np.ndarray, actuator: str) -> np.ndarray:
        """A new state with ``actuator``'s detected or declared fault cleared (repaired)."""
        return self._with_detector_state(state, lambda d: self.detector.clear(d, actuator))

    def step(self, state: np.ndarray, t: float, measurement, reference, feedback=None):
        """One control step.

        Parameters
        ----------
        state : (state_size,) float64
            Stack state from :meth:`reset` or the previous step (not modified).
        t : float
            Time of the measurement, s. Non-finite: the last command is held
            (``info["time_invalid"]``). Less than ``MIN_DT_FRACTION`` periods after the last
            valid step (or earlier): held (``info["dt_too_short"]``). ``MAX_DT_PERIODS``
            periods or more after it: the step runs with dt = the nominal period,
            flagged ``info["dt_fallback"]``.
        measurement : (N_MEAS,) array_like or None
            ``[x, y, z, phi, theta, psi, u, v, w, p, q, r]`` (m, rad, m/s, rad/s; NED and
            body), real, exactly of shape (N_MEAS,) (ValueError otherwise). ``None`` or any
            non-finite entry: the last command is held and ``info["measurement_invalid"]``
            is True (the state only counts the hold).
        reference : (3,) array_like or mapping
            ``(u_d, psi_d, z_d)`` in m/s, rad, m, or a mapping with those keys.
            A measurement or reference outside the vehicle's plausibility envelope
            (:mod:`hybridauv.vehicle.envelope`: depth, speed, rates, angles) is treated
            as a non-finite one (held, ``measurement_invalid`` / ``reference_invalid``).
        feedback : (n_act,) array_like, optional
            Fed-back actuator positions (rpm, N, rad; NaN or None where not sent), as the
            onboard measurement message carries them; read by a fault-aware stack.

        A held command is the last valid one, made finite and clipped into the limits
        whatever ``state`` holds.

        Returns
        -------
        commands : (n_act,) numpy.ndarray
            rpm for propellers, N for tunnel thrusters, rad for surfaces; always finite
            and inside the actuator limits.
        state : numpy.ndarray
            The new stack state.
        info : dict
            Internals by name (``eps``, ``theta_d``, ``s_Z``, ``h_N``, ``memory_X``,
            ``demand_M``, ``residual_Z``, ...) plus the decoded flags.
        """
        new_state = _real_vector(state, "state", (self.state_size,))
        if measurement is None:
            meas = np.full(N_MEAS, np.nan)
        else:
            meas = _real_vector(measurement, "measurement", (N_MEAS,))
        if isinstance(reference, dict):
            reference = [reference["u_d"], reference["psi_d"], reference["z_d"]]
        ref = _real_vector(reference, "reference", (N_REF,), " = (u_d, psi_d, z_d)")
        if isinstance(t, (complex, np.complexfloating)) or isinstance(t, (str, bytes)):
            raise TypeError(f"t = {t!r}: must be a real number, s")
        if feedback is None:
            fb = np.full(self.n_act, np.nan)
        else:  # None entries: not sent
            fb = _real_vector([np.nan if v is None else v for v in np.asarray(feedback, dtype=object).reshape(-1)],
                              "feedback", (self.n_act,), " = one per actuator")
        cmd = np.zeros(self.n_act)
        info = np.zeros(self.info_size)
        meas, ref = self.envelope.screened(meas, ref)  # outside the vehicle's envelope: held, as non-finite
        _stack_step_kernel(self.arrays, new_state, float(t), meas, ref, cmd, info, fb)
        return cmd, new_state, self.decode_info(info)

    def authority(self, measurement) -> np.ndarray:
        """(6,) authority of each controlled DOF at the measured speed, N / N m: what 100 %
        of a law's feedback part means there (the same for every law)."""
        meas = self._measurement(measurement)
        eps = _switching_weight_kernel(float(meas[6]), self.arrays.settings.u1, self.arrays.settings.u2,
                                      self.arrays.settings.switch_mode, self.arrays.settings.u_switch)
        out = np.zeros(6)
        _dof_authority_kernel(self.arrays.settings.act, self.arrays.settings.thr_mask, self.arrays.settings.srf_mask,
                             np.ascontiguousarray(meas[NU_START:N_MEAS]), eps, out)
        return out

    def feedback_scale(self, measurement) -> np.ndarray:
        """(6,) what 100 % of a law's feedback part is at the measurement, N / N m: the
        authority there (``feedback_units = "authority"``) or the fixed force scale
        (``"force"``, :func:`fixed_feedback_scale`; D19)."""
        if self.arrays.settings.feedback_units == FEEDBACK_FORCE:
            self._measurement(measurement)
            return self.arrays.settings.feedback_force.copy()
        return self.authority(measurement)

    def allocate(self, measurement, demand) -> np.ndarray:
        """Actuator commands (rpm, N, rad) for a generalised-force ``demand`` (6,) N / N m
        at ``measurement`` (the stack's thrust distribution, without any law)."""
        meas = self._measurement(measurement)
        dem = np.asarray(demand, dtype=np.float64).reshape(-1)
        if dem.shape != (6,) or not np.all(np.isfinite(dem)):
            raise ValueError(f"demand must be 6 finite values (N, N m); got {dem}")
        a = self.arrays.settings
        eps = _switching_weight_kernel(float(meas[6]), a.u1, a.u2, a.switch_mode, a.u_switch)
        efforts, residual, achieved, cmd = np.zeros(self.n_act), np.zeros(6), np.zeros(6), np.zeros(self.n_act)
        nu_r = np.ascontiguousarray(meas[NU_START:N_MEAS])
        _allocate_kernel(a.act, a.thr_mask, a.srf_mask, a.force_scale, a.regularisation, a.max_iterations,
                        nu_r, np.ascontiguousarray(dem), eps, efforts, residual, achieved)
        _efforts_to_commands_kernel(a.act, nu_r, efforts, cmd)
        return np.clip(cmd, a.act.cmd_min, a.act.cmd_max)

    def trim_state(self, t: float, measurement, reference, trim_force) -> tuple[np.ndarray, np.ndarray]:
        """A stack state as if the vehicle had been cruising under this controller at trim.

        Parameters
        ----------
        t : float
            Time of the first step, s.
        measurement : (N_MEAS,) array_like
            The initial condition [eta, nu].
        reference : (3,) array_like
            The references at ``t`` (u_d, psi_d, z_d).
        trim_force : (6,) array_like
            Generalised force that holds the nominal vehicle there, N / N m
            (:func:`hybridauv.simulation.trim.trim_force`).

        Returns
        -------
        (state, commands): the state (memories set by the same rule for every law, the
        previous sample = this one) and the commands the law gives at zero error, which are
        also the state's last command (the actuators' initial states).
        """
        meas = self._measurement(measurement)
        ref = np.asarray(reference, dtype=np.float64).reshape(-1)
        tf = np.asarray(trim_force, dtype=np.float64).reshape(-1)
        if ref.shape != (3,) or tf.shape != (6,) or not (np.all(np.isfinite(ref)) and np.all(np.isfinite(tf))):
            raise ValueError("reference must be 3 and trim_force 6 finite values")
        state = np.zeros(self.state_size)
        cmd = np.zeros(self.n_act)
        _stack_trim_kernel(self.arrays, state, float(t), meas, ref, np.ascontiguousarray(tf), cmd)
        return state, cmd

    @staticmethod
    def _measurement(measurement) -> np.ndarray:
        meas = _real_vector(measurement, "measurement", (N_MEAS,), " = [eta, nu]")
        if not np.all(np.isfinite(meas)):
            raise ValueError(f"measurement must be {N_MEAS} finite values [eta, nu]")
        return meas

    def decode_info(self, info: np.ndarray) -> dict:
        """An info vector as a dict of named values (and the decoded flags)."""
        d = {name: float(v) for name, v in zip(self.info_names, info)}
        flags = int(info[I_FLAGS])
        d["measurement_invalid"] = bool(flags & FLAG_MEASUREMENT_INVALID)
        d["reference_invalid"] = bool(flags & FLAG_REFERENCE_INVALID)
        d["command_invalid"] = bool(flags & FLAG_COMMAND_INVALID)
        d["time_invalid"] = bool(flags & FLAG_TIME_INVALID)
        d["dt_too_short"] = bool(flags & FLAG_DT_TOO_SHORT)
        d["dt_fallback"] = bool(flags & FLAG_DT_FALLBACK)
        d["held"] = bool(flags & (FLAG_MEASUREMENT_INVALID | FLAG_REFERENCE_INVALID
                                  | FLAG_COMMAND_INVALID | FLAG_TIME_INVALID | FLAG_DT_TOO_SHORT))
        d["residual_flag"] = bool(flags & FLAG_RESIDUAL)
        d["output_limited"] = bool(flags & FLAG_OUTPUT_LIMITED)
        d["demand"] = info[I_DEMAND:I_DEMAND + 6].copy()
        d["residual"] = info[I_RESIDUAL:I_RESIDUAL + 6].copy()
        L, n = self.layout, self.n_act
        d["efforts"] = info[L.i_effort:L.i_effort + n].copy()
        if self.fault_tolerant:
            d["health"] = info[L.i_health:L.i_health + n].copy()
            d["stuck_position"] = info[L.i_stuck:L.i_stuck + n].copy()
            d["uncontrollable"] = info[L.i_uncontrollable:L.i_uncontrollable + N_DOF] > 0.5
        return d
