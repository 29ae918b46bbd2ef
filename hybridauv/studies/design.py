"""The gain procedure: one design rule for every law and every vehicle (docs/control.md, "Gains").

:func:`design` applies it to a vehicle file (any form) and gives one controller per
registered law (:mod:`hybridauv.control.laws`: MSC, S-plane, PID and any law registered
from outside) as validated configurations; :func:`write_design` writes them as
``<kind>_<vehicle>.toml`` (the CLI's ``hybridauv design``). The procedure derives the same
quantities for every law (:func:`design_inputs`); each law maps them onto its own keys
(its module's ``design_section``). The shipped controllers are its output (a test checks it).

The same for every law:

* **information**: error e = r - y and error rate e_dot = r_dot - y_dot per DOF (D12);
* **normalisation**: raw SI (error_scale = rate_scale = 1: m, m/s, rad, rad/s), the unit
  the paper's printed gains read in, except the surge acceleration, whose scale R is
  derived (:func:`surge_rate_scale`); the same for every law;
* **authority**: 100 % of a feedback term is the DOF's authority at the current speed
  (:func:`hybridauv.allocation.distribution._dof_authority_kernel`); static terms (G_hat,
  adaptive offset, integral, surge accumulator) are forces in % of the DOF's fixed
  ``force_scale`` = the authority of its thrusters at rest, or, for a DOF without
  thrusters, of its surfaces at u2 (where eq. 2 gives them the whole DOF).

Then the MSC differs from the S-plane by its two modifications only (exp(alpha u_n^2) and
G_hat in place of the adaptive offset); the PID is the S-plane surface linearised at
e = 0 (h(s) ~ s / 2), with the same integral.

Constants: the paper's where printed; every other one derived by a stated rule from the
nominal vehicle at the design speed u* (:class:`DerivedFactors` scales each rule's result,
1 = the rule; the sensitivity table varies them by x0.5 and x2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from ..actuators.models import PROPELLER, SURFACE, TUNNEL_THRUSTER, _actuator_effectiveness, build_actuators
from ..allocation.distribution import allocation_masks, _dof_authority_kernel
from ..allocation.switching import SWITCH_SMOOTH, _switching_weight_kernel
from ..control.config import Allocation, ControllerBase, DesignInputs
from ..control.laws import controller_from_mapping, law_kinds, law_module
from ..core.errors import ConfigError
from ..core.files import atomic_write_text
from ..core.state import ACTUATORS_START, CONTROLLED_DOFS, NU_START
from ..stack.stack import ControlStack
from ..simulation.plant import build_plant, initial_state, _make_workspace, _plant_rhs
from .design_check import (DESIGN_TARGET, FULL_GRID, SPECS, authority_at, hull_linearisation, loop_check,
                           loop_gains, loop_margins, loop_step_response, loop_verdict, settling_limit, speed_grid,
                           surge_step_response, top_speed, _guidance_weight, _Hull, _lag)
from .tuning import controller_to_toml

__all__ = ["PAPER", "MAX_PITCH_DEG", "MIN_GUIDANCE_SPEED", "INTEGRAL_DECADE", "INTEGRAL_DOFS", "INTEGRAL_GATE_SHARE",
           "STIFFNESS_RATIO", "LINEAR_H", "MIN_SHARE", "DOF_INDEX", "DerivedFactors", "VehicleFacts",
           "vehicle_facts", "surfaces", "surge_rate_scale", "surge_lag", "lagged_surge_gains", "SURGE_GRID_STEPS", "SURGE_TARGET_OVERSHOOT", "design_inputs", "design_mappings", "design",
           "design_texts", "write_design", "design_command", "guidance_gain",
           "PITCH_LIMIT_ERROR", "PITCH_RATE_LIGHTENING"]

#: The paper's printed constants (section 3): guidance, switching, surge, heave, yaw.
PAPER = {
    "mu": -0.025, "u1": 0.5, "u2": 0.8, "control_period": 0.5,
    "surge": {"ks": 100.0, "k1": 7.0, "k2": 8.0},
    "heave": {"ks": 100.0, "k1": 0.5, "k2": 2.2, "alpha": 0.8, "g_hat": 31.0},
    "yaw": {"ks": 95.0, "k1": 3.0, "k2": 2.0, "alpha": 5.0, "g_hat": 15.0},
}
#: Guidance settings of ours (D1): pitch saturation and low-speed guard.
MAX_PITCH_DEG = 15.0
MIN_GUIDANCE_SPEED = 0.25  # m/s
#: Rule constants (the "10" of a decade, the "2" of twice the hull's instability, ...).
INTEGRAL_DECADE = 10.0  # the integral's pole at omega_n / 10: a decade below the loop's natural frequency
#: DOFs with integral action in the baselines: where eq. 7's static force G acts (residual
#: buoyancy in heave, restoring moment in pitch), the MSC's G_hat answers it; yaw has none (D8).
INTEGRAL_DOFS = ("heave", "pitch")
STIFFNESS_RATIO = 2.0  # pitch stiffness = 2 x the hull's pitch-moment slope
LINEAR_H = 0.5  # integrate while |h(k1 e)| <= 0.5: the near-linear part of the S curve
#: The integral's gate time T_g as a share of its learning time constant K / Ki (= 10 / omega_n
#: with the rule's Ki): the integral stays out while the feedback alone closes the error
#: faster than |e| / T_g. A step's approach closes at about omega_n / (2 zeta) (OID-I's heave
#: at 0.5 m/s: ~17 s), the integral's learning at about Ki / K (96-123 s); half of K / Ki lies
#: between them with a factor 2 to spare on the learning's side.
INTEGRAL_GATE_SHARE = 0.5
#: A DOF's actuator counts when it gives at least this share of the DOF's largest one.
MIN_SHARE = 1e-3
#: m: the depth error at which the guidance (eq. 1) reaches its pitch limit at the top
#: checked speed, at most (half the largest checked step, 10 m: a large step flies at the
#: limit for at least half its way, as an ordinary depth autopilot does)
PITCH_LIMIT_ERROR = 5.0
#: Surfaces alone hold the pitch limit at a speed where their pitch authority is this many
#: times the righting moment at the limit.
HOLD_MARGIN = 1.0
DOF_INDEX = CONTROLLED_DOFS


@dataclass(frozen=True)
class DerivedFactors:
    """Multipliers of the derived constants (1 = the procedure's rule; docs/control.md).

    accumulation_time : T_acc = factor x the hull's surge time constant m_x / D_x(u*)
    surge_rate_scale : R = factor x the rate scale that makes the surge loop critically damped
    pitch_stiffness : k15 = factor x the rule's value (stiffness 2 x the hull's slope)
    pitch_rate : k25 = factor x k15 k26 / k16
    integral_time : the integral's pole = omega_n / (factor x 10), omega_n of the DOF's loop
        (hull stiffness + Ks k1 / 200 A) at the least authority over the checked speeds
    integral_band : band = factor x 2 atanh(0.5) / k1 (S-plane offset, PID integral)
    """

    accumulation_time: float = 1.0
    surge_rate_scale: float = 1.0
    pitch_stiffness: float = 1.0
    pitch_rate: float = 1.0
    integral_time: float = 1.0
    integral_band: float = 1.0

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


@dataclass(frozen=True)
class VehicleFacts:
    """What the procedure reads from the nominal vehicle (SI)."""

    design_speed: float  # m/s, u*
    max_speed: float  # m/s, u_ref (D4)
    top_speed: float  # m/s, the top checked speed (design_check.top_speed)
    low_speed: float  # m/s, the lowest checked speed (u1, or where the planes alone hold the pitch limit)
    check_speeds: tuple  # m/s, the speeds the design is checked at
    surge_time_constant: float  # s, m_x / D_x at u*
    surge_time_constant_low: float  # s, m_x / D_x at the lowest checked speed (the largest over them)
    pitch_slope: float  # N m/rad, u* dM/dw at u* (> 0: destabilising, the Munk moment)
    righting_stiffness: float  # N m/rad, -dM/dtheta at rest, level (the righting moment's slope)
    static_force: np.ndarray  # (6,) N / N m that cancels the restoring forces at rest, level
    inertia: dict  # DOF -> kg or kg m^2, diagonal of M_RB + M_A
    force_scale: dict  # DOF -> N / N m (the fixed 100 %)
    authority_design: dict  # DOF -> N / N m at u*
    authority_low: dict  # DOF -> N / N m, the least over the checked speeds
    allocation: dict  # DOF -> {"thrusters": [...], "surfaces": [...]}
    #: the designed controllers' ``[controller] feedback_units`` (D19): "force" designs the
    #: feedback on the fixed A_i(u*) at every speed (``force_units_speed`` = u*)
    feedback_units: str = "authority"


def _actuator_groups(vehicle) -> dict:
    """Which actuators serve which DOF: every actuator with a useful share of the DOF's
    force (at rest for thrusters, at the cruise speed for surfaces); surge by propellers."""
    act = build_actuators(vehicle)
    names = [a.name for a in vehicle.actuators]
    b = np.zeros(6)
    groups = {d: {"thrusters": [], "surfaces": []} for d in DOF_INDEX}
    reach = {}
    for j, name in enumerate(names):
        kind = int(act.kind[j])
        speed = vehicle.vehicle.cruise_speed if kind == SURFACE else 0.0
        lo, hi = _actuator_effectiveness(act, j, np.array([speed, 0, 0, 0, 0, 0.0]), b)
        reach[name] = (kind, np.abs(b) * max(abs(lo), abs(hi)))
    for dof, i in DOF_INDEX.items():
        best = max(r[i] for _, r in reach.values()) if reach else 0.0
        for name, (kind, r) in reach.items():
            if best <= 0.0 or r[i] < MIN_SHARE * best:
                continue
            if dof == "surge" and kind != PROPELLER:
                continue
            if kind == SURFACE:
                groups[dof]["surfaces"].append(name)
            elif kind in (PROPELLER, TUNNEL_THRUSTER):
                groups[dof]["thrusters"].append(name)
        if not groups[dof]["thrusters"] and not groups[dof]["surfaces"]:
            raise ConfigError(f"{vehicle.name}: no actuator has authority in {dof} (rule: the procedure "
                              f"needs at least one actuator that produces force in every controlled DOF: "
                              f"surge, heave, pitch, yaw)")
    if not groups["heave"]["thrusters"] and _rank_zm([reach[n][1] for n in groups["heave"]["surfaces"]]) < 2:
        # One plane (or planes acting together) cannot give heave without pitch: its heave
        # force comes with the pitch moment that drives the vehicle the other way. Depth is
        # then held through pitch alone (eq. 1); the heave law has no actuator.
        groups["heave"]["surfaces"] = []
    return groups


def _rank_zm(columns) -> int:
    """Rank of the actuators' (Z, M) columns (relative tolerance 1e-6)."""
    if not columns:
        return 0
    a = np.array([[c[2], c[4]] for c in columns])
    a = a / np.maximum(np.abs(a).max(axis=0), 1e-300)
    return int(np.linalg.matrix_rank(a, tol=1e-6))


def _actuator_surfaces_in(vehicle, act, dof_index: int) -> list[str]:
    b = np.zeros(6)
    out = []
    for j, a in enumerate(vehicle.actuators):
        if int(act.kind[j]) == SURFACE:
            _actuator_effectiveness(act, j, np.array([vehicle.vehicle.cruise_speed, 0, 0, 0, 0, 0.0]), b)
            if b[dof_index] != 0.0:
                out.append(a.name)
    return out


def _authority(act, thr, srf, speed: float, u1: float, u2: float) -> np.ndarray:
    out = np.zeros(6)
    eps = _switching_weight_kernel(speed, u1, u2, SWITCH_SMOOTH, 0.5 * (u1 + u2))
    _dof_authority_kernel(act, thr, srf, np.array([speed, 0, 0, 0, 0, 0.0]), eps, out)
    return out


def vehicle_facts(vehicle, design_speed: float | None = None, feedback_units: str = "authority") -> VehicleFacts:
    """Read the procedure's inputs from the nominal ``vehicle`` at ``design_speed``
    (default: its cruise speed), for controllers with ``feedback_units`` (D19)."""
    u = float(design_speed if design_speed is not None else vehicle.vehicle.cruise_speed)
    if not 0.0 < u <= vehicle.vehicle.max_speed:
        raise ConfigError(f"{vehicle.name}: design speed {u} m/s must be in (0, max_speed = "
                          f"{vehicle.vehicle.max_speed}] m/s")
    groups = _actuator_groups(vehicle)
    alloc = Allocation(**{d: g for d, g in groups.items()})
    thr, srf = allocation_masks(vehicle, alloc)
    act = build_actuators(vehicle)
    u1, u2 = PAPER["u1"], PAPER["u2"]
    plant = build_plant(vehicle)
    M = np.linalg.inv(plant.body.M_inv)
    ws = _make_workspace(ACTUATORS_START + plant.n_act)
    xdot = np.zeros(ACTUATORS_START + plant.n_act)
    cmd0 = np.zeros(plant.n_act)

    def force(nu, theta=0.0):  # hull + restoring generalised force (N, N m), actuators at rest
        x = initial_state(plant, eta=[0, 0, 10.0, 0, theta, 0], nu=nu, actuators=cmd0)
        _plant_rhs(plant, x, cmd0, np.zeros(3), ws, xdot)
        return M @ xdot[NU_START:ACTUATORS_START]

    static = -force(np.zeros(6))
    d_theta = 1e-3
    righting_stiffness = -float(force(np.zeros(6), d_theta)[4] - force(np.zeros(6), -d_theta)[4]) / (2 * d_theta)
    du = 1e-3 * u
    slope_u = (force([u + du, 0, 0, 0, 0, 0])[0] - force([u - du, 0, 0, 0, 0, 0])[0]) / (2 * du)
    if not slope_u < 0.0:
        raise ConfigError(f"{vehicle.name}: the hull has no surge damping at {u} m/s (dX/du = {slope_u:.3g})")
    dw = 1e-3 * u
    slope_w = (force([u, 0, dw, 0, 0, 0])[4] - force([u, 0, -dw, 0, 0, 0])[4]) / (2 * dw)
    at_rest = _authority(act, thr, srf, 0.0, u1, u2)
    at_u2 = _authority(act, thr, srf, u2, u1, u2)
    at_design = _authority(act, thr, srf, u, u1, u2)
    scale, auth = {}, {}
    heave_alone = {"thrusters": [], "surfaces": _actuator_surfaces_in(vehicle, act, 2)}
    for dof, i in DOF_INDEX.items():
        scale[dof] = float(at_rest[i] if groups[dof]["thrusters"] else at_u2[i])
        auth[dof] = float(at_design[i])
        if dof == "heave" and not (groups[dof]["thrusters"] or groups[dof]["surfaces"]):
            # Heave left to pitch: the units of its (unused) law output are still the heave
            # authority of the surfaces at u2.
            h_thr, h_srf = allocation_masks(vehicle, Allocation(**dict(groups, heave=heave_alone)))
            scale[dof] = float(_authority(act, h_thr, h_srf, u2, u1, u2)[i])
            auth[dof] = float(_authority(act, h_thr, h_srf, u, u1, u2)[i])
        if not scale[dof] > 0.0 or not auth[dof] > 0.0:
            raise ConfigError(f"{vehicle.name}: no authority in {dof} (its actuators {groups[dof]} give "
                              f"{scale[dof]:.3g} at the reference speed and {auth[dof]:.3g} at u* = {u} m/s)")
    inertia = {d: float(M[i, i]) for d, i in DOF_INDEX.items()}
    top = top_speed(vehicle, plant=plant)
    low = u1
    if not groups["pitch"]["thrusters"]:
        # Surfaces alone hold the pitch: below the speed where their authority holds the pitch
        # limit against the righting moment, no depth step can be flown at the guidance's
        # limit (REMUS 100 at 0.5 m/s: 6 m short after 10 min); the check starts there.
        righting = abs(float(force(np.zeros(6), math.radians(MAX_PITCH_DEG))[4] - force(np.zeros(6))[4]))
        if _authority(act, thr, srf, low, u1, u2)[4] < HOLD_MARGIN * righting:
            lo_u, hi_u = low, top
            for _ in range(30):
                mid = 0.5 * (lo_u + hi_u)
                lo_u, hi_u = (mid, hi_u) if _authority(act, thr, srf, mid, u1, u2)[4] < HOLD_MARGIN * righting \
                    else (lo_u, mid)
            low = min(float(f"{hi_u:.3g}") + 0.0, top)
    speeds = speed_grid(low, u, top)
    du_low = 1e-3 * speeds[0]
    slope_low = (force([speeds[0] + du_low, 0, 0, 0, 0, 0])[0] - force([speeds[0] - du_low, 0, 0, 0, 0, 0])[0]) / (
        2 * du_low)
    authority_low = {}
    for dof, i in DOF_INDEX.items():
        authority_low[dof] = min(float(_authority(act, thr, srf, v, u1, u2)[i]) for v in speeds)
    return VehicleFacts(design_speed=u, max_speed=float(vehicle.vehicle.max_speed), top_speed=top, low_speed=low,
                        check_speeds=speeds, authority_low=authority_low, inertia=inertia,
                        surge_time_constant=float(M[0, 0] / -slope_u),
                        surge_time_constant_low=float(M[0, 0] / -slope_low) if slope_low < 0.0 else math.inf,
                        pitch_slope=float(u * slope_w),
                        righting_stiffness=righting_stiffness,
                        static_force=static, force_scale=scale, authority_design=auth, allocation=groups,
                        feedback_units=feedback_units)


def guidance_gain(facts: VehicleFacts) -> float:
    """mu of eq. 1: the paper's -0.025 unless, at the top checked speed, a depth error of
    :data:`PITCH_LIMIT_ERROR` would then command less than the pitch limit; then the mu that
    reaches the limit there, |mu| = max_pitch sqrt(u_top) / PITCH_LIMIT_ERROR (the
    guidance uses the pitch authority it has; issue 18)."""
    needed = math.radians(MAX_PITCH_DEG) * math.sqrt(facts.top_speed) / PITCH_LIMIT_ERROR
    return -max(abs(PAPER["mu"]), float(f"{needed:.4g}"))


def _common(vehicle, facts: VehicleFacts, kind: str, description: str) -> dict:
    return {
        "kind": kind,
        "controller": {"description": description, "control_period": PAPER["control_period"],
                       "reference_speed": facts.max_speed,
                       # force units (D19): the fixed scale is the authority at u*, where the
                       # rules below design the loop, so both units' designs agree there
                       **({"feedback_units": "force", "force_units_speed": facts.design_speed}
                          if facts.feedback_units == "force" else {})},
        "switching": {"mode": "smooth", "u1": PAPER["u1"], "u2": PAPER["u2"]},
        # theta_d x eps(u) (D5) only where heave thrusters hold the depth at low speed: without
        # them the planes are the only way down at every speed (REMUS 100 at u1 = 0.5 m/s)
        "guidance": {"mu": guidance_gain(facts), "max_pitch_deg": MAX_PITCH_DEG, "min_speed": MIN_GUIDANCE_SPEED,
                     "scale_by_switching": bool(facts.allocation["heave"]["thrusters"])},
        "allocation": {d: {k: list(v) for k, v in g.items() if v} for d, g in facts.allocation.items()},
    }


def surfaces(facts: VehicleFacts, factors: DerivedFactors = DerivedFactors(), pitch_multiple: float = 1.0) -> dict:
    """The sliding surfaces (Ks, k1, k2) and the MSC's alpha, G_hat per DOF, and T_acc.

    Paper values where printed; pitch (not printed): Ks5 = Ks6 (pitch and yaw of a body of
    revolution, in % of their authority), alpha5 = alpha3 (pitch serves the depth, eq. 1:
    the vertical plane's printed speed exponent; with yaw's alpha6 = 5 the MSC's planes
    limit-cycle on NPS AUV II and REMUS 100, docs/control.md), k15 such that the surface's small-signal stiffness at
    u*, Ks5/100 A_M(u*) k15 / 2, is twice the hull's pitch-moment slope |u* dM/dw| (the
    Munk moment that a pitch change at speed excites), times ``pitch_multiple``
    (:func:`_fit_pitch_stiffness`: the righting moment), k25 = k15 k26 / k16. G_hat from the
    nominal model's static force (oid1: 31 % heave, the printed G_hat3; 0 % yaw, D8).
    """
    p = PAPER
    yaw, heave = p["yaw"], p["heave"]
    ks5 = yaw["ks"]
    # At least yaw's printed k16 (the same weight on an attitude error): a hull without a
    # pitch-moment slope at u* (REMUS 100 in its MSS form) still gets a pitch loop.
    k15 = factors.pitch_stiffness * pitch_multiple * max(2.0 * STIFFNESS_RATIO * abs(facts.pitch_slope) / (
        ks5 / 100.0 * facts.authority_design["pitch"]), yaw["k1"])
    k25 = factors.pitch_rate * k15 * yaw["k2"] / yaw["k1"]
    g_hat = {}
    for d in ("heave", "pitch", "yaw"):
        value = 100.0 * float(facts.static_force[DOF_INDEX[d]]) / facts.force_scale[d]
        g_hat[d] = value if abs(value) > 1e-9 else 0.0  # no "-0.0" from a symmetric model
    t_acc = factors.accumulation_time * facts.surge_time_constant
    return {
        "surge": dict(p["surge"], accumulation_time=t_acc,
                      rate_scale=factors.surge_rate_scale * surge_rate_scale(facts, t_acc)),
        "heave": {"ks": heave["ks"], "k1": heave["k1"], "k2": heave["k2"], "alpha": heave["alpha"],
                  "g_hat": g_hat["heave"]},
        "pitch": {"ks": ks5, "k1": k15, "k2": k25, "alpha": heave["alpha"], "g_hat": g_hat["pitch"]},
        "yaw": {"ks": yaw["ks"], "k1": yaw["k1"], "k2": yaw["k2"], "alpha": yaw["alpha"], "g_hat": g_hat["yaw"]},
    }


def surge_rate_scale(facts: VehicleFacts, accumulation_time: float) -> float:
    """R (m/s^2) of the surge error rate: the accumulated law linearised at u* is a PI on
    the speed error, Kp = Ks1 k21 F / (200 T_acc R), Ki = Ks1 k11 F / (200 T_acc) (N per
    m/s, per m); with the hull's m_x and D_x = m_x / tau_u the loop is
    m_x s^2 + (D_x + Kp) s + Ki; R makes it critically damped (D_x + Kp = 2 sqrt(Ki m_x)).
    The paper prints k21 without a unit; its heave and yaw gains read in raw SI."""
    p = PAPER["surge"]
    m = facts.inertia["surge"]
    damping = m / facts.surge_time_constant
    c = p["ks"] * facts.force_scale["surge"] / (200.0 * accumulation_time)
    kp_needed = 2.0 * math.sqrt(c * p["k1"] * m) - damping
    if not kp_needed > 0.0:
        return 1.0  # the hull alone damps the loop enough: raw SI
    return c * p["k2"] / kp_needed


def _integral(dof: str, surface: dict, facts: VehicleFacts, factors: DerivedFactors) -> tuple[float, float, float]:
    """(rate 1/s of the normalised offset, band on |e|, gate time T_g s) of a DOF's integral
    (S-plane, PID).

    The integral's pole a decade below the loop's natural frequency, at the least authority A
    over the checked speeds (the slowest loop of the envelope): the loop's stiffness
    K = K_hull + Ks k1 / 200 A (K_hull the righting moment's slope in pitch, 0 in heave),
    omega_n = sqrt(K / M_ii), and the integral gain Ki (N per unit error and second) such
    that its slow pole Ki / K = omega_n / 10. In % of force_scale per unit error and second,
    rate = 100 Ki / (Ks force_scale). (An earlier rule, Ki = Ks k1 / 200 force_scale x
    omega_n / 10 with omega_n from the law's stiffness alone, left out the hull's: REMUS 100's
    righting moment is 2.7 x its pitch law's stiffness at 1.1 m/s, so the offset that makes
    the pitch follow theta_d crept in over ~130 s and a 1 m depth step took 190 s.)
    Integrating only while |h(k1 e)| <= 0.5 (band = 2 atanh(0.5) / k1) and while the error
    extrapolated T_g ahead keeps its sign, e (e + T_g e_dot) >= 0, T_g =
    :data:`INTEGRAL_GATE_SHARE` x the learning time constant K / Ki (conditional integration:
    the integral does not wind up while the feedback alone closes a step's error; OID-I's
    heave at 0.5 m/s, without the gate: a 1 m step from trim overshot 18 % and settled after
    150 s against its 113 s limit, the integral's slow pole decaying the overshoot).
    Rate 0 outside :data:`INTEGRAL_DOFS`.
    """
    k1 = surface["k1"]
    band = factors.integral_band * 2.0 * math.atanh(LINEAR_H) / k1
    if dof not in INTEGRAL_DOFS:
        return 0.0, band, 0.0
    low = facts.authority_low[dof]
    authority = min(facts.authority_design[dof], low) if low > 0.0 else facts.authority_design[dof]
    if facts.feedback_units == "force":  # the feedback's 100 % is A(u*) at every speed (D19)
        authority = facts.authority_design[dof]
    hull = max(facts.righting_stiffness, 0.0) if dof == "pitch" else 0.0
    stiffness = hull + surface["ks"] * k1 / 200.0 * authority
    omega_n = math.sqrt(stiffness / facts.inertia[dof])
    ki = stiffness * omega_n / (factors.integral_time * INTEGRAL_DECADE)
    gate = INTEGRAL_GATE_SHARE * stiffness / ki
    return 100.0 * ki / (surface["ks"] * facts.force_scale[dof]), band, float(f"{gate:.4g}")


def design_inputs(facts: VehicleFacts, factors: DerivedFactors = DerivedFactors(),
                  pitch_multiple: float = 1.0) -> dict[str, DesignInputs]:
    """What the procedure hands every law for each DOF section (the same for every law;
    ``pitch_multiple``: see :func:`surfaces`)."""
    surf = surfaces(facts, factors, pitch_multiple)
    out = {}
    for dof in DOF_INDEX:
        s = surf[dof]
        base = {"force_scale": facts.force_scale[dof], "error_scale": 1.0, "rate_scale": 1.0}
        if dof == "surge":
            base["rate_scale"] = s["rate_scale"]
            rate, band, gate = 0.0, math.inf, 0.0
        else:
            rate, band, gate = _integral(dof, s, facts, factors)
        out[dof] = DesignInputs(dof=dof, base=base, ks=s["ks"], k1=s["k1"], k2=s["k2"], alpha=s.get("alpha", 0.0),
                                g_hat=s.get("g_hat", 0.0), accumulation_time=s.get("accumulation_time", 0.0),
                                integral_rate=rate, integral_band=band, integral_gate_time=gate,
                                force_scale=facts.force_scale[dof],
                                authority=facts.authority_design[dof])
    return out


def design_mappings(vehicle, design_speed: float | None = None,
                    factors: DerivedFactors = DerivedFactors(), notes: list | None = None,
                    feedback_units: str = "authority") -> dict[str, dict]:
    """Every registered law's controller as a TOML-ready mapping: {"splane": ..., "msc": ..., ...}.
    ``notes`` (a list) receives one sentence per constant the procedure changed from its
    first choice, and why. ``feedback_units`` (D19): "force" designs controllers whose
    feedback is in fixed force units (the rules' constants are the same at u*; the checks
    across speed, and the integral's rate, see the fixed scale)."""
    facts = vehicle_facts(vehicle, design_speed, feedback_units)
    inputs = design_inputs(facts, factors)
    notes = [] if notes is None else notes
    if facts.low_speed > PAPER["u1"]:
        notes.append(f"checked from {facts.low_speed:.3g} m/s, not from u1 = {PAPER['u1']:g} m/s: {vehicle.name} holds "
                     f"its pitch by surfaces alone, and below {facts.low_speed:.3g} m/s their full authority "
                     f"cannot hold the {MAX_PITCH_DEG:g} deg pitch limit against the righting moment "
                     f"(no depth step can be flown there as the specs ask)")
    mu = guidance_gain(facts)
    if mu != PAPER["mu"]:
        notes.append(f"guidance mu = {mu:.4g} (printed -0.025): with -0.025 a {PITCH_LIMIT_ERROR:g} m depth "
                     f"error at the top checked speed {facts.top_speed:.3g} m/s commands only "
                     f"{math.degrees(abs(PAPER['mu']) * PITCH_LIMIT_ERROR / math.sqrt(facts.top_speed)):.3g} deg "
                     f"of the {MAX_PITCH_DEG:g} deg pitch limit")
    hull = _Hull(vehicle)
    inputs = _fit_pitch_stiffness(vehicle, facts, inputs, factors, hull, notes)
    inputs = _fit_accumulation_time(vehicle, facts, inputs, factors, hull, notes)
    inputs = _fit_rate_scales(vehicle, facts, inputs, hull, notes)
    inputs = _fit_yaw_error_scale(vehicle, facts, inputs, hull, notes)
    _weigh_integral_rate(vehicle, facts, inputs, hull, notes)
    out = {}
    for kind in law_kinds():
        law = law_module(kind)
        data = _common(vehicle, facts, kind, law.design_description(vehicle.name, facts.design_speed))
        for dof, d in inputs.items():
            data[dof] = law.design_section(d)
        out[kind] = data
    if "msc" in out:
        _fit_speed_exponents(vehicle, out["msc"], facts, notes)
    return out


#: Bisection steps of a speed exponent alpha (to 2^-14 of its printed value) and of a
#: rate normalisation.
ALPHA_BISECTIONS = 14
#: The smallest rate normalisation tried, as a share of the rule's (x64 the derivative weight).
MIN_RATE_SHARE = 1.0 / 64.0


def _boundary(passes, good: float, bad: float) -> float:
    """The value nearest ``bad`` that still passes: bisection (:data:`ALPHA_BISECTIONS`
    steps) between ``good`` (passes) and ``bad`` (fails); ``passes(value) -> bool``."""
    for _ in range(ALPHA_BISECTIONS):
        mid = 0.5 * (good + bad)
        good, bad = (mid, bad) if passes(mid) else (good, mid)
    return good


def _rounded(value: float, passes) -> float:
    """``value`` to 3 significant digits where that still passes, else ``value``."""
    short = float(f"{value:.3g}")
    return short if passes(short) else value


def _loop_points(vehicle, cfg, facts: VehicleFacts, hull) -> list:
    stack = ControlStack(vehicle, cfg)
    return [(u, authority_at(stack, u), hull_linearisation(hull, u)) for u in facts.check_speeds]


def _first_loop_failure(vehicle, cfg, points, dof: str, hull, specs=DESIGN_TARGET):
    for u, auth, lin in points:
        for row in loop_check(vehicle, cfg, u, hull, specs=specs, dofs=(dof,), authority=auth, lin=lin):
            if not row.passed:
                return row
    return None


def _splane_config(vehicle, facts: VehicleFacts, inputs: dict):
    """The S-plane (the surface every law shares) of trial design inputs."""
    law = law_module("splane")
    data = _common(vehicle, facts, "splane", "trial")
    for dof, d in inputs.items():
        data[dof] = law.design_section(d)
    return controller_from_mapping(data, f"design of {vehicle.name} (trial)")


def _fit_pitch_stiffness(vehicle, facts: VehicleFacts, inputs: dict, factors: DerivedFactors, hull,
                         notes: list) -> dict:
    """k15 (and k25 = k15 k26 / k16 with it), as a multiple c of the rule's (:func:`surfaces`),
    checked on the S-plane's sampled pitch loop with and without its integral (the MSC's at
    alpha = 0) at every checked speed:

    * the rule's fails the spec (the Munk-moment rule is too stiff for the top speed:
      REMUS 100 in matrix form, gain margin 3.6 dB at 2.42 m/s): the largest c < 1 that
      meets the design target (the spec where the target cannot be met);
    * the rule's meets the design target and the law's small-signal pitch stiffness at the
      least pitch authority, Ks5 / 200 A k15, is below :data:`STIFFNESS_RATIO` x the righting
      moment's slope: the largest c, up to the one that reaches it, that still meets the
      target. Without it the pitch follows theta_d only by Kp / (Kp + K_righting) until an
      integral makes up the rest (REMUS 100 at 1.1 m/s: 27 %), and a law without integral
      (the MSC) approaches a new depth that much slower (136 s for 1 m against its 106 s);
    * otherwise the rule's.

    Where the c so found (with the rule's rate weight) still leaves the law's stiffness at the
    least pitch authority below :data:`STIFFNESS_RATIO` x the righting moment's slope, the
    pitch's rate normalisation is lightened with it (:func:`_lighter_pitch_rate`: the top
    speed's gain margin is the rate term's; REMUS 100 in matrix form: c 0.761 -> 1.16 with
    rate_scale 2, and the MSC's 1 m depth step at 0.887 m/s settles in 105 s instead of 134 s
    against its 123 s limit). The spec's fallback (no c meets the target) is not lightened.

    c is found with the derived factors at 1 and applied under them (the sensitivity
    study's pitch_stiffness factor scales the result)."""
    if "splane" not in law_kinds() or not (facts.allocation["pitch"]["thrusters"] or
                                           facts.allocation["pitch"]["surfaces"]):
        return inputs
    unit = replace(factors, pitch_stiffness=1.0)
    rule = design_inputs(facts, unit)["pitch"]
    authority = facts.authority_low["pitch"]
    points = _loop_points(vehicle, _splane_config(vehicle, facts, inputs), facts, hull)

    def failing(c, specs=DESIGN_TARGET, rate_scale=None):
        pitch = design_inputs(facts, unit, pitch_multiple=c)["pitch"]
        if rate_scale is not None:
            pitch = pitch._replace(base=dict(pitch.base, rate_scale=rate_scale))
        for trial in (pitch, pitch._replace(integral_rate=0.0)):
            cfg = _splane_config(vehicle, facts, dict(inputs, pitch=trial))
            row = _first_loop_failure(vehicle, cfg, points, "pitch", hull, specs)
            if row is not None:
                return row
        return None

    def largest(lo, hi, specs=DESIGN_TARGET):  # lo passes, hi fails
        def passes(c):
            return failing(c, specs) is None

        return _rounded(_boundary(passes, lo, hi), passes)

    stiff = rule.ks / 200.0 * authority * rule.k1 if authority > 0.0 else 0.0
    # the multiple that makes the law's stiffness at the least pitch authority STIFFNESS_RATIO x
    # the righting moment's slope (the aim; 0: the hull has no righting moment to answer)
    top = STIFFNESS_RATIO * max(facts.righting_stiffness, 0.0) / stiff if stiff > 0.0 else 0.0
    first = failing(1.0)
    if first is None:
        if not top > 1.0:
            return inputs
        chosen = top if failing(top) is None else largest(1.0, top)
        reach = (f"x{chosen:.3g} makes the law's {STIFFNESS_RATIO:g} x" if chosen >= top else
                 f"x{chosen:.3g} is the largest for which the pitch loop meets the design target at every checked "
                 f"speed ({100 * chosen / top:.0f} % of the {STIFFNESS_RATIO:g} x the rule aims at)")
        why = (f"the righting moment's slope {facts.righting_stiffness:.4g} N m/rad is "
               f"{facts.righting_stiffness / stiff:.3g} x the rule's pitch stiffness at the least pitch authority "
               f"({authority:.4g} N m); {reach}")
    elif failing(1.0, SPECS) is None:
        return inputs  # the rule's misses the target but meets the spec: it stays (as alpha's rule)
    else:
        c = 0.5
        while c > MIN_RATE_SHARE and failing(c) is not None:
            c *= 0.5
        specs = DESIGN_TARGET if failing(c) is None else SPECS
        if failing(c, specs) is not None:
            return inputs  # no k15 meets even the spec: the rule's stays (the check says so)
        chosen = largest(c, min(2.0 * c, 1.0), specs)
        why = (f"with the rule's the pitch loop fails at {first.speed:.3g} m/s ({first.reason}); x{chosen:.3g} is the "
               f"largest that meets the {'design target' if specs is DESIGN_TARGET else 'spec'} at every checked speed")
        if specs is not DESIGN_TARGET:
            top = 0.0  # the spec's fallback: no lighter rate weight is looked for
    rate = float(rule.base["rate_scale"])
    lighter = _lighter_pitch_rate(failing, chosen, top, rate) if top > chosen else None
    if lighter is not None:
        multiple, light = lighter
        k_hull = facts.righting_stiffness

        def held(c):  # the law's stiffness at the least pitch authority / the righting moment's, share of theta_d
            return f"{c * stiff / k_hull:.3g} x the righting moment's slope, theta_d followed by " \
                   f"{c * stiff / (c * stiff + k_hull):.0%} without an integral"

        why += (f"; that leaves the law's stiffness at the least pitch authority at {held(chosen)} (the MSC). The "
                f"margin that caps k15 at the top speed is the rate term's (the sampled loop's gain margin is set by "
                f"its Kd): with the pitch rate_scale = {light:.3g} (rule: {rate:g}, a lighter weight on the pitch "
                f"rate) k15 rises to x{multiple:.3g} of the rule ({held(multiple)}), the largest for which a rate_scale "
                f"up to x{PITCH_RATE_LIGHTENING[-1]:g} the rule's meets the design target at every checked speed")
        chosen = multiple
    notes.append(f"pitch k15 = {chosen * rule.k1:.4g} /rad (rule: {rule.k1:.4g}, x{chosen:.3g}): {why}")
    pitch = design_inputs(facts, factors, pitch_multiple=chosen)["pitch"]
    if lighter is not None:
        pitch = pitch._replace(base=dict(pitch.base, rate_scale=lighter[1]))
    return dict(inputs, pitch=pitch)


#: The pitch rate normalisations tried where the rule's rate weight stops k15 short of its
#: aim (:func:`_fit_pitch_stiffness`): multiples of the rule's rate_scale in steps of 2^(1/4)
#: (each a 16 % lighter weight on the pitch rate) up to x8, 3 significant digits.
PITCH_RATE_LIGHTENING = tuple(float(f"{2.0 ** (k / 4.0):.3g}") for k in range(1, 13))


def _lighter_pitch_rate(failing, chosen: float, aim: float, rate: float) -> tuple[float, float] | None:
    """(k15 multiple, pitch rate_scale) above ``chosen`` (the largest multiple that meets the
    design target with the rule's rate weight ``rate``), up to ``aim``: the largest multiple
    for which some lighter rate weight (rate_scale ``rate`` x :data:`PITCH_RATE_LIGHTENING`)
    meets the design target at every checked speed, with the least such lightening; None
    where no lightening lets k15 rise. Why: the sampled pitch loop's gain margin at the top
    speed is set by its derivative gain (the phase crossing lies where the rate term
    dominates), its phase margin by the proportional one; with the rate weight of the rule
    the margin that caps k15 is the derivative's (REMUS 100 in matrix form at 2.42 m/s:
    k15 x1.5 of that x0.761 with the rule's rate weight: a 2.5 dB gain margin; with rate_scale 2: 8.9 dB
    and 46 deg). ``failing(c, rate_scale=...)`` -> the first failed loop row or None."""
    def lightest(c):
        for share in PITCH_RATE_LIGHTENING:
            if failing(c, rate_scale=rate * share) is None:
                return rate * share
        return None

    if lightest(aim) is not None:
        multiple = aim
    else:
        def passes(c):
            return lightest(c) is not None

        multiple = _rounded(_boundary(passes, chosen, aim), passes)
    if not multiple > chosen * (1.0 + 1e-3):
        return None
    light = lightest(multiple)
    return (multiple, light) if light is not None else None


#: The largest accumulation time tried, as a multiple of the rule's (the hull's m_x / D_x).
MAX_ACCUMULATION_FACTOR = 64.0


def _fit_accumulation_time(vehicle, facts: VehicleFacts, inputs: dict, factors: DerivedFactors, hull,
                           notes: list) -> dict:
    """The surge's T_acc: the rule's (the hull's surge time constant m_x / D_x(u*)) unless the
    sampled surge loop misses the design target with it at a checked speed; then the
    smallest multiple of it that meets the target at every checked speed (R follows its rule
    for each). A hull with a short time constant (REMUS 100's 1.76 s: 33 kg against strong
    quadratic drag) would otherwise sweep 100 % of thrust in 1.76 s: omega_n T = 1.26, a
    speed limit cycle."""
    if "splane" not in law_kinds():
        return inputs

    def trial(c):
        return design_inputs(facts, replace(factors, accumulation_time=c * factors.accumulation_time))

    points = _loop_points(vehicle, _splane_config(vehicle, facts, inputs), facts, hull)

    def failing(c):
        return _first_loop_failure(vehicle, _splane_config(vehicle, facts, trial(c)), points, "surge", hull)

    first = failing(1.0)
    if first is None:
        return inputs
    hi = 2.0
    while hi < MAX_ACCUMULATION_FACTOR and failing(hi) is not None:
        hi *= 2.0
    if failing(hi) is not None:
        return _place_lagged_surge(vehicle, facts, inputs, factors, hull, points, first, notes)
    hi = _boundary(lambda c: failing(c) is None, hi, hi / 2.0)
    chosen = trial(hi)
    rule = inputs["surge"].accumulation_time
    notes.append(f"surge accumulation_time = {chosen['surge'].accumulation_time:.4g} s (rule: the hull's "
                 f"{rule:.4g} s): with {rule:.4g} s the surge loop fails at {first.speed:.3g} m/s ({first.reason}); "
                 f"x{hi:.3g} is the least that passes at every checked speed")
    return dict(inputs, surge=chosen["surge"])


def surge_lag(vehicle, facts: VehicleFacts) -> float:
    """s: the slowest first-order lag of the surge's propellers (their rpm time constant)."""
    act = build_actuators(vehicle)
    names = [a.name for a in vehicle.actuators]
    lags = [float(act.time_constant[names.index(n)]) for n in facts.allocation["surge"]["thrusters"] if n in names]
    return max(lags) if lags else 0.0


#: The lagged surge PI's search grid (:func:`lagged_surge_gains`): Kp from 1/4 to 4 x the
#: modulus optimum's m_x / (2 T_sigma), T_i from 1/4 to 2 x the hull's slowest surge time
#: constant, each in this many geometric steps.
SURGE_GRID_STEPS = 25
#: Largest small-signal overshoot of a speed step the lagged surge PI may have at any checked
#: speed: a second-order loop with the design target's 55 deg phase margin overshoots by
#: about 15 % (the target's margin stands in for that overshoot where the step is not computed).
SURGE_TARGET_OVERSHOOT = 0.15


def _surge_pi(facts: VehicleFacts, kp: float, ki: float) -> tuple[float, float]:
    """(T_acc s, R m/s^2) of the accumulated surge law whose linearisation
    (:func:`surge_rate_scale`) is the PI (Kp N per m/s, Ki N per m): Kp = c k21 / R,
    Ki = c k11, c = Ks1 F / (200 T_acc), so T_acc = Ks1 F k11 / (200 Ki), R = (k21 / k11) Ki / Kp."""
    p = PAPER["surge"]
    return p["ks"] * facts.force_scale["surge"] * p["k1"] / (200.0 * ki), (p["k2"] / p["k1"]) * ki / kp


def lagged_surge_gains(vehicle, facts: VehicleFacts, cfg, hull, points, lag: float) -> tuple | None:
    """The accumulated surge law placed on the loop that includes the actuator's ``lag`` s:
    (T_acc s, R m/s^2, worst settling ratio, least phase margin deg), or None where no PI of
    the grid keeps the margins. A PI of constant gains on a hull whose surge damping grows
    with speed (quadratic drag: REMUS 100 x2.7 over its envelope) cannot be the modulus
    optimum at every speed (its zero on the hull's pole, Kp = m_x / (2 T_sigma)): placed at
    the slowest pole it leaves a slow real pole Ki / (D_x + Kp) where the hull is faster. So
    the PI (Kp, T_i = Kp / Ki) is searched on a grid (:data:`SURGE_GRID_STEPS` around the
    modulus optimum, T_sigma = lag + T / 2) for the least worst ratio, over the checked
    speeds, of the sampled small-signal speed step's settling time (the checked step, from
    trim: :func:`surge_step_response`) to its settling limit, among the PIs whose sampled
    loop keeps the spec's margins (:data:`SPECS`) and overshoots by at most
    :data:`SURGE_TARGET_OVERSHOOT` at every checked speed."""
    period = float(cfg.controller.control_period)
    m = facts.inertia["surge"]
    t_sigma = lag + 0.5 * period
    top = facts.check_speeds[-1]
    cases = []
    for u, auth, lin in points:
        target = u * (1.0 + FULL_GRID.speed_steps[0])
        size = (target if target <= top else u * (1.0 - FULL_GRID.speed_steps[0])) - u
        limit = settling_limit("speed", size, u, hull, auth, cfg)
        mass, damping, _ = lin["surge"]
        cases.append((u, mass, damping, limit, period * math.ceil(2.0 * limit / period)))
    best = None
    for kp in m / (2.0 * t_sigma) * np.geomspace(0.25, 4.0, SURGE_GRID_STEPS):
        for t_i in facts.surge_time_constant_low * np.geomspace(0.25, 2.0, SURGE_GRID_STEPS):
            gains = (float(kp), 0.0, float(kp / t_i))
            worst, least_pm = 0.0, math.inf
            for u, mass, damping, limit, duration in cases:
                stable, _, upper, lower, pm = loop_margins(mass, damping, 0.0, lag, gains, period, True)
                if loop_verdict(stable, 0.0, upper, lower, pm, SPECS):
                    worst = math.inf
                    break
                y = surge_step_response(mass, damping, lag, gains, period, duration)
                if y.max() - 1.0 > SURGE_TARGET_OVERSHOOT:
                    worst = math.inf
                    break
                outside = np.flatnonzero(np.abs(y - 1.0) > SPECS.settling_band)
                settled = period * (outside[-1] + 1) if outside.size else 0.0
                worst = max(worst, settled / limit if outside.size < y.size else math.inf)
                least_pm = min(least_pm, pm)
            if math.isfinite(worst) and (best is None or worst < best[0]):
                best = (worst, least_pm, gains)
    if best is None:
        return None
    worst, least_pm, (kp, _, ki) = best
    return _surge_pi(facts, kp, ki) + (worst, least_pm)


def _place_lagged_surge(vehicle, facts: VehicleFacts, inputs: dict, factors: DerivedFactors, hull, points,
                        first, notes: list) -> dict:
    """Where no multiple of the hull's time constant gives the sampled surge loop its target
    (the actuator's lag, not the hull, sets its phase: REMUS 100 in matrix form, a 1 s rpm lag
    on a 1.7 s hull: unstable with the rule's, 47 deg at 64 x), the PI placed on the loop
    with the lag (:func:`lagged_surge_gains`); kept if it meets the spec at every checked
    speed (else the rule's stays and the check says if the spec fails)."""
    lag = surge_lag(vehicle, facts)
    if not lag > 0.0 or not math.isfinite(facts.surge_time_constant_low):
        return inputs
    placed = lagged_surge_gains(vehicle, facts, _splane_config(vehicle, facts, inputs), hull, points, lag)
    if placed is None:
        return inputs
    t_acc, rate, worst, least_pm = placed
    d = inputs["surge"]
    placed = d._replace(accumulation_time=factors.accumulation_time * t_acc,
                        base=dict(d.base, rate_scale=factors.surge_rate_scale * rate))
    trial = dict(inputs, surge=placed)
    if _first_loop_failure(vehicle, _splane_config(vehicle, facts, trial), points, "surge", hull, SPECS) is not None:
        return inputs
    notes.append(f"surge accumulation_time = {placed.accumulation_time:.4g} s, rate_scale = "
                 f"{placed.base['rate_scale']:.4g} m/s^2 (rule: {d.accumulation_time:.4g} s, "
                 f"{d.base['rate_scale']:.4g} m/s^2): with the rule's the surge loop fails at {first.speed:.3g} m/s "
                 f"({first.reason}) and no multiple of the hull's time constant up to x{MAX_ACCUMULATION_FACTOR:g} "
                 f"meets the target: the propellers' {lag:g} s lag sets the loop's phase. The PI is placed on the "
                 f"loop with the lag (T_sigma = lag + T/2 = {lag + 0.5 * PAPER['control_period']:g} s): a PI of "
                 f"constant gains on a hull whose surge damping grows with speed is the modulus optimum at one speed "
                 f"only, so it is the one, of a grid around it, whose sampled speed step settles soonest against its "
                 f"limit at the worst checked speed ({100 * worst:.0f} % of the limit) with the spec's margins "
                 f"(least phase margin {least_pm:.3g} deg) and at most {100 * SURGE_TARGET_OVERSHOOT:.0f} % overshoot")
    return trial


def _fit_rate_scales(vehicle, facts: VehicleFacts, inputs: dict, hull, notes: list) -> dict:
    """The rate normalisation (rate_scale, D17) per DOF: the rule's (1, surge: R) unless the
    sampled loop of the S-plane (the surface every law shares, h linearised) fails at a checked
    speed with it; then the largest value below it for which it passes at every checked speed
    (more weight on the error rate: the hull's coupling with sway and heave, N_v and M_w,
    takes phase margin from the heading and pitch loops as speed grows)."""
    law = law_module("splane") if "splane" in law_kinds() else None
    if law is None:
        return inputs

    def config(trial):
        data = _common(vehicle, facts, "splane", "trial")
        for dof, d in trial.items():
            data[dof] = law.design_section(d)
        return controller_from_mapping(data, f"design of {vehicle.name} (rate normalisation)")

    points = _loop_points(vehicle, config(inputs), facts, hull)
    for dof in DOF_INDEX:
        d = inputs[dof]
        if not (facts.allocation[dof]["thrusters"] or facts.allocation[dof]["surfaces"]):
            continue
        rule = float(d.base["rate_scale"])

        def failing(scale):
            trial = dict(inputs, **{dof: d._replace(base=dict(d.base, rate_scale=scale))})
            return _first_loop_failure(vehicle, config(trial), points, dof, hull)

        first = failing(rule)
        if first is None:
            continue
        lo = rule
        while lo > rule * MIN_RATE_SHARE and failing(lo) is not None:
            lo *= 0.5
        if failing(lo) is not None:
            continue  # no rate weight reaches the target: the rule's stays (the check says if the spec fails)
        def passes(scale):
            return failing(scale) is None

        chosen = _rounded(_boundary(passes, lo, min(2.0 * lo, rule)), passes)
        inputs = dict(inputs, **{dof: d._replace(base=dict(d.base, rate_scale=chosen))})
        notes.append(f"{dof} rate_scale = {chosen:.3g} (rule: {rule:.4g}): with {rule:.4g} the {dof} loop fails at "
                     f"{first.speed:.3g} m/s ({first.reason}); {chosen:.3g} is the largest that passes at every "
                     f"checked speed")
    return inputs


def _fit_yaw_error_scale(vehicle, facts: VehicleFacts, inputs: dict, hull, notes: list) -> dict:
    """The yaw's error normalisation (error_scale, D17) where
    the hull's yaw damping dominates. At a checked speed where the S-plane's sampled
    small-signal heading loop is overdamped (damping > 1: the heading creeps in on the slow
    real pole) and its smallest checked heading step settles later than the design target's
    share of its settling limit, the error weight is raised to make that loop critically
    damped (error_scale = 1 / damping^2), then lowered (bisection) to the largest weight that
    keeps the design target's margins at every checked speed."""
    law = law_module("splane") if "splane" in law_kinds() else None
    d = inputs["yaw"]
    if law is None or not (facts.allocation["yaw"]["thrusters"] or facts.allocation["yaw"]["surfaces"]):
        return inputs

    def config(scale):
        return _splane_config(vehicle, facts, dict(inputs, yaw=d._replace(base=dict(d.base, error_scale=scale))))

    base = config(1.0)
    points = _loop_points(vehicle, base, facts, hull)
    period = float(base.controller.control_period)
    step = math.radians(min(FULL_GRID.heading_steps_deg))
    i = DOF_INDEX["yaw"]
    worst = 1.0
    for u, auth, lin in points:
        rows = loop_check(vehicle, base, u, hull, dofs=("yaw",), authority=auth, lin=lin)
        if not rows or not rows[0].damping > 1.0:
            continue
        limit = settling_limit("heading", step, u, hull, auth, base)
        mass, damping, stiffness = lin["yaw"]
        y = loop_step_response(mass, damping, stiffness, _lag(vehicle, base, "yaw", u),
                               loop_gains(base, "yaw", u, float(auth[i])), period,
                               period * math.ceil(3.0 * limit / period))
        outside = np.flatnonzero(np.abs(y - 1.0) > SPECS.settling_band)
        settled = period * (outside[-1] + 1) if outside.size else 0.0
        if settled > DESIGN_TARGET.settling_share * limit:
            worst = max(worst, rows[0].damping)
    if worst <= 1.0:
        return inputs
    target = 1.0 / worst ** 2

    def passes(scale):
        return _first_loop_failure(vehicle, config(scale), points, "yaw", hull) is None

    chosen = target if passes(target) else _rounded(_boundary(passes, 1.0, target), passes)
    if chosen >= 1.0:
        return inputs
    notes.append(f"yaw error_scale = {chosen:.3g} (rule: 1): the heading loop is overdamped (damping {worst:.3g}: the "
                 f"hull's yaw damping dominates) and its small-signal step settles late; {chosen:.3g} "
                 f"{'makes it critically damped' if chosen == target else 'is the largest weight that keeps the margins'}")
    return dict(inputs, yaw=d._replace(base=dict(d.base, error_scale=chosen)))


def _weigh_integral_rate(vehicle, facts: VehicleFacts, inputs: dict, hull, notes: list) -> None:
    """The heave integral's rate (S-plane offset, PID Ki) stays the rule's (:func:`_integral`);
    this says what it costs where it costs something. At a checked speed where the heave alone
    holds the depth (the guidance commands no pitch there, eps(u) = 0), the sampled
    small-signal heave loop of the S-plane (h linearised, with the gated integral) may
    overshoot the smallest checked depth step by more than the spec or settle later than the
    design target's share of its settling limit: a slow loop's integral winds up while the
    vehicle approaches the new depth, and the overshoot decays at the integral's own slow pole.
    The integral's gate (:data:`INTEGRAL_GATE_SHARE`) holds it while the feedback alone closes
    the error, and meets the step on every shipped vehicle (OID-I at 0.5 m/s, omega_n = 0.087
    rad/s: without the gate a 1 m step from trim overshoots by 18 % and settles after 150 s
    against its 113 s limit; with it 5 %, 66 s). Where it still misses, the largest rate that
    would meet both (bisection) and its learning time constant go into a note (OID-I without
    the gate: 0.00034 /s, Kp / Ki 573 s instead of 115 s); the procedure keeps the learning."""
    d = inputs["heave"]
    if "splane" not in law_kinds() or "heave" not in INTEGRAL_DOFS or not d.integral_rate > 0.0 or \
            not (facts.allocation["heave"]["thrusters"] or facts.allocation["heave"]["surfaces"]):
        return
    base = _splane_config(vehicle, facts, inputs)
    points = [(u, auth, lin) for u, auth, lin in _loop_points(vehicle, base, facts, hull)
              if _guidance_weight(base, u) == 0.0 and auth[DOF_INDEX["heave"]] > 0.0]
    if not points:
        return
    step = min(FULL_GRID.depth_steps)
    period = float(base.controller.control_period)
    limits = [settling_limit("depth", step, u, hull, auth, base) for u, auth, _ in points]
    i = DOF_INDEX["heave"]

    def failing(rate):
        cfg = _splane_config(vehicle, facts, dict(inputs, heave=d._replace(integral_rate=rate)))
        for (u, auth, lin), limit in zip(points, limits):
            mass, damping, stiffness = lin["heave"]
            duration = period * math.ceil(max(3.0 * limit, 120.0) / period)
            y = loop_step_response(mass, damping, stiffness, _lag(vehicle, cfg, "heave", u),
                                   loop_gains(cfg, "heave", u, float(auth[i])), period, duration,
                                   gate=cfg.heave.offset_gate_time)
            t = period * np.arange(1, y.size + 1)
            outside = np.flatnonzero(np.abs(y - 1.0) > SPECS.settling_band)
            settled = float(t[outside[-1]]) if outside.size else 0.0
            overshoot = max(float(y.max()) - 1.0, 0.0)
            if overshoot > DESIGN_TARGET.max_overshoot or settled > DESIGN_TARGET.settling_share * limit:
                return (f"its small-signal {step:g} m step at {u:.3g} m/s overshoots by {100 * overshoot:.1f} % "
                        f"and settles after {settled:.4g} s (target: {100 * DESIGN_TARGET.max_overshoot:.0f} %, "
                        f"{DESIGN_TARGET.settling_share:g} x the {limit:.4g} s limit)")
        return None

    rule = d.integral_rate
    first = failing(rule)
    if first is None:
        return
    lo = rule
    while lo > rule * MIN_RATE_SHARE and failing(lo) is not None:
        lo *= 0.5
    if failing(lo) is not None:
        return  # no integral rate meets the target (the check says if the spec fails)

    def passes(rate):
        return failing(rate) is None

    chosen = _rounded(_boundary(passes, lo, min(2.0 * lo, rule)), passes)
    u, auth, _ = points[0]
    kp, _, ki_rule = loop_gains(_splane_config(vehicle, facts, inputs), "heave", u, float(auth[i]))

    def learning(rate):  # s: Kp / Ki, the time constant of learning a static force from zero
        return kp / (ki_rule * rate / rule)

    notes.append(f"heave integral rate kept at the rule's {rule:.4g} /s (the integral's pole a decade below the "
                 f"slowest loop): with it {first}; {chosen:.3g} /s would meet the target at every checked speed "
                 f"where the heave alone holds the depth, but would learn a static force from a reset start with "
                 f"a time constant of {learning(chosen):.0f} s instead of {learning(rule):.0f} s (at {u:.3g} m/s), "
                 f"so the design keeps the learning and the check reports the step")


def _fit_speed_exponents(vehicle, data: dict, facts: VehicleFacts, notes: list) -> None:
    """The MSC's alpha per DOF: the printed one (alpha5 = alpha3) unless the sampled
    small-signal loop (:func:`~hybridauv.studies.design_check.loop_check`) misses the design
    target (:data:`~hybridauv.studies.design_check.DESIGN_TARGET`) at a checked speed with
    it; then the largest alpha below it for which the loop meets it at every checked speed
    (bisection, 3 significant digits); where even alpha = 0 (the S-plane's loop) misses the
    target, the largest alpha that keeps the loop within the spec. exp(alpha u_n^2) multiplies the
    feedback on top of the authority, which grows as u^2 itself (issue 18: x420 in yaw moment
    per radian from 0.65 to 3 m/s on OID-I); the loop then limit-cycles at the top speeds."""
    hull = _Hull(vehicle)
    points = _loop_points(vehicle, controller_from_mapping(data, f"design of {vehicle.name} (msc)"), facts, hull)

    def failing(alpha, dof, specs=DESIGN_TARGET):
        trial = controller_from_mapping(dict(data, **{dof: dict(data[dof], alpha=alpha)}))
        return _first_loop_failure(vehicle, trial, points, dof, hull, specs)

    for dof in ("heave", "pitch", "yaw"):
        alpha = float(data[dof]["alpha"])
        first = failing(alpha, dof) if alpha > 0.0 else None
        if first is None:
            continue
        specs = DESIGN_TARGET
        if failing(0.0, dof) is not None:
            # even the S-plane's loop misses the target: the speed factor may still not break the spec
            if failing(alpha, dof, SPECS) is None:
                continue
            worst = failing(0.0, dof, SPECS)
            if worst is not None:
                data[dof] = dict(data[dof], alpha=0.0)
                notes.append(f"msc {dof}.alpha = 0 (rule: {alpha:g}): the {dof} loop fails its spec at "
                             f"{worst.speed:.3g} m/s even without the speed factor ({worst.reason})")
                continue
            specs = SPECS

        def passes(a):
            return failing(a, dof, specs) is None

        chosen = _rounded(_boundary(passes, 0.0, alpha), passes)
        data[dof] = dict(data[dof], alpha=chosen)
        if specs is SPECS:
            notes.append(f"msc {dof}.alpha = {chosen:.3g} (rule: {alpha:g}): with {alpha:g} the {dof} loop fails "
                         f"the spec; {chosen:.3g} is the largest that keeps it at every checked speed")
        else:
            notes.append(f"msc {dof}.alpha = {chosen:.3g} (rule: {alpha:g}): with {alpha:g} the {dof} loop fails at "
                         f"{first.speed:.3g} m/s ({first.reason}); {chosen:.3g} is the largest that passes at every "
                         f"checked speed")


def design(vehicle, design_speed: float | None = None,
           factors: DerivedFactors = DerivedFactors(), notes: list | None = None,
           feedback_units: str = "authority") -> dict[str, ControllerBase]:
    """The procedure's controllers for ``vehicle``, validated: one per registered law, by kind
    (``notes``, ``feedback_units``: see :func:`design_mappings`)."""
    maps = design_mappings(vehicle, design_speed, factors, notes, feedback_units)
    return {k: controller_from_mapping(m, f"design of {vehicle.name} ({k})") for k, m in maps.items()}


def design_command(vehicle_name: str, design_speed: float | None = None, feedback_units: str = "authority") -> str:
    """The command line that makes a design (for headers and reports)."""
    speed = "" if design_speed is None else f" --speed {design_speed:g}"
    units = "" if feedback_units == "authority" else f" --feedback-units {feedback_units}"
    return f"hybridauv design {vehicle_name}{speed}{units}"


def design_texts(vehicle, design_speed: float | None = None, factors: DerivedFactors = DerivedFactors(),
                 notes: list | None = None, configs: dict | None = None,
                 feedback_units: str = "authority") -> dict[str, str]:
    """File name -> TOML text of the designed controllers (one per registered law); the
    header says how they were made, the constants the procedure chose and why (``notes``
    receives them; ``configs``: the designed controllers, if already made with ``notes``;
    ``feedback_units``: see :func:`design_mappings`)."""
    facts = vehicle_facts(vehicle, design_speed, feedback_units)
    notes = [] if notes is None else notes
    cfgs = configs if configs is not None else design(vehicle, design_speed, factors, notes, feedback_units)
    units = ("feedback in % of the DOF's authority at the current speed" if feedback_units == "authority" else
             f"feedback in % of a fixed force, the DOF's authority at u* = {facts.design_speed:g} m/s (D19)")
    header = [f"GENERATED by `{design_command(vehicle.name, design_speed, feedback_units)}` (hybridauv.studies.design):",
              "the gain procedure of docs/control.md (\"Gains\"), checked across the speed envelope",
              "(the same command writes design_report.md beside these files: how each law did).",
              "Regenerate rather than edit: the checks hold for these gains only.",
              f"Design speed u* = {facts.design_speed:g} m/s; checked at "
              f"{', '.join(f'{u:.3g}' for u in facts.check_speeds)} m/s; hull surge time constant "
              f"{facts.surge_time_constant:.4g} s; pitch-moment slope {facts.pitch_slope:.4g} N m/rad.",
              f"Units: {units}, static terms in % of",
              "force_scale (N, N m); errors SI (m/s, m, rad; rates per s)."]
    if notes:
        header.append("Constants the procedure chose (the rule's value missed its checks):")
        header += [f"- {n}" for n in notes]
    if any(v != 1.0 for v in vars(factors).values()):
        header.append(f"Derived constants scaled: {vars(factors)}")
    return {f"{k}_{vehicle.name}.toml": controller_to_toml(c, header) for k, c in cfgs.items()}


def write_design(vehicle, out: Path, design_speed: float | None = None, notes: list | None = None,
                 configs: dict | None = None, feedback_units: str = "authority") -> list[Path]:
    """Write ``<kind>_<vehicle>.toml`` for every registered law into ``out`` (atomically);
    returns the paths (``notes``, ``configs``, ``feedback_units``: see :func:`design_texts`)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    texts = design_texts(vehicle, design_speed, notes=notes, configs=configs, feedback_units=feedback_units)
    return [atomic_write_text(out / name, text) for name, text in texts.items()]
