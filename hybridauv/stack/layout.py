"""The layouts of the stack's packed state and info vectors, named once.

State: a fixed part (``S_*``), the last commands (n_act), then, for a fault-aware stack,
the detector's state. Info: a fixed part (``I_*``), the law's internals (its
``INTERNALS`` x 6 DOFs), the efforts (n_act), then, for a fault-aware stack, the health and
stuck position of each actuator, the detector's channel bits (one per measured channel)
and the uncontrollable DOFs (6). :class:`StackLayout` holds the offsets of the parts that
depend on the vehicle, the law and the fault awareness; the kernels, the decoders, the log
names and units and the memory estimate all read it.
"""

from __future__ import annotations

from typing import NamedTuple

from ..core.state import CHANNEL_UNITS, CHANNELS, DOF_FORCE_UNITS, DOF_LABELS, N_DOF, N_MEAS

__all__ = ["StackLayout", "stack_layout", "info_names", "info_units",
           "S_HAS_PREV", "S_T_PREV", "S_U_PREV", "S_HOLDS", "S_MEMORY", "S_REF_PREV", "S_CMD", "N_STATE_FIXED",
           "I_FLAGS", "I_EPS", "I_THETA_D", "I_U_N", "I_DT", "I_E", "I_EDOT", "I_F", "I_DEMAND", "I_RESIDUAL",
           "I_ACHIEVED", "I_MEMORY", "I_AUTHORITY", "N_INFO_FIXED"]

# State vector, fixed part.
S_HAS_PREV = 0  # 1 after the first valid step
S_T_PREV = 1  # s, time of the last valid step
S_U_PREV = 2  # m/s, surge speed of the last valid step
S_HOLDS = 3  # number of steps held because of a bad measurement or reference
S_MEMORY = 4  # (6,) per DOF: the law's memories (surge accumulator %, S-plane dOmega, PID integral %)
S_REF_PREV = S_MEMORY + N_DOF  # (6,) per DOF: the reference of the last valid step (u_d, -, z_d, -, theta_d, psi_d)
S_CMD = S_REF_PREV + N_DOF  # (n_act,) last commands
N_STATE_FIXED = S_CMD

# Info vector, fixed part.
I_FLAGS = 0  # bit set of FLAG_*
I_EPS = 1  # surface share eps(u)
I_THETA_D = 2  # rad, desired pitch
I_U_N = 3  # normalised speed u / u_ref
I_DT = 4  # s, period used
I_E = 5  # (6,) errors (SI)
I_EDOT = I_E + N_DOF  # (6,) error rates (SI)
I_F = I_EDOT + N_DOF  # (6,) law output, the demand in % of force_scale
I_DEMAND = I_F + N_DOF  # (6,) demand, N / N m
I_RESIDUAL = I_DEMAND + N_DOF  # (6,) unmet demand, N / N m
I_ACHIEVED = I_RESIDUAL + N_DOF  # (6,) linearised force of the efforts, N / N m
I_MEMORY = I_ACHIEVED + N_DOF  # (6,) the law's memories after the step
I_AUTHORITY = I_MEMORY + N_DOF  # (6,) N / N m: the DOF's authority at this step (100 % of feedback in authority units)
N_INFO_FIXED = I_AUTHORITY + N_DOF

_FIXED_NAMES = ["flags", "eps", "theta_d", "u_n", "dt"] + [
    f"{p}_{d}" for p in ("e", "e_dot", "f_pct", "demand", "residual", "achieved", "memory", "authority")
    for d in DOF_LABELS]
_FIXED_UNITS = (["1", "1", "rad", "1", "s"]
                + ["m/s", "m", "m", "rad", "rad", "rad"]  # e (X: speed, Z: depth, M: pitch, N: heading)
                + ["m/s^2", "m/s", "m/s", "rad/s", "rad/s", "rad/s"]
                + ["%"] * N_DOF + list(DOF_FORCE_UNITS) * 3 + ["law"] * N_DOF + list(DOF_FORCE_UNITS))
assert len(_FIXED_NAMES) == len(_FIXED_UNITS) == N_INFO_FIXED


class StackLayout(NamedTuple):
    """Offsets and sizes of the parts of the state and info vectors that vary (ints)."""

    n_act: int
    tolerant: int  # 1: fault-aware
    s_detector: int  # start of the detector's state (fault-aware)
    state_size: int
    i_internals: int  # start of the law's internals
    n_internals: int  # their count (len(INTERNALS) x 6)
    i_effort: int  # (n_act,) efforts, N or rad
    i_health: int  # (n_act,) fault-aware: known force factor per actuator
    i_stuck: int  # (n_act,) fault-aware: stuck position, command units (NaN: not stuck)
    i_channel: int  # (N_MEAS,) fault-aware: the detector's channel bits
    i_uncontrollable: int  # (6,) fault-aware: 1 where a controlled DOF has no usable actuator
    info_size: int


def stack_layout(n_act: int, n_internals: int, fault_tolerant: bool, detector_state: int) -> StackLayout:
    """The layout for ``n_act`` actuators, a law with ``n_internals`` internals and, when
    ``fault_tolerant``, a detector state of ``detector_state`` entries."""
    tolerant = bool(fault_tolerant)
    s_det = N_STATE_FIXED + n_act
    i_eff = N_INFO_FIXED + n_internals
    i_health = i_eff + n_act
    i_stuck = i_health + n_act
    i_channel = i_stuck + n_act
    i_unc = i_channel + N_MEAS
    return StackLayout(n_act=n_act, tolerant=int(tolerant), s_detector=s_det,
                       state_size=s_det + (detector_state if tolerant else 0),
                       i_internals=N_INFO_FIXED, n_internals=n_internals, i_effort=i_eff,
                       i_health=i_health, i_stuck=i_stuck, i_channel=i_channel, i_uncontrollable=i_unc,
                       info_size=(i_unc + N_DOF) if tolerant else i_health)


def info_names(layout: StackLayout, internals, actuator_names) -> list[str]:
    """Names of the info vector's entries, in order (the log's signal names).
    ``internals``: the law's ((prefix, unit), ...)."""
    names = list(_FIXED_NAMES)
    names += [f"{prefix}_{d}" for prefix, _ in internals for d in DOF_LABELS]
    names += [f"effort_{a}" for a in actuator_names]
    if layout.tolerant:
        names += [f"health_{a}" for a in actuator_names]
        names += [f"stuck_position_{a}" for a in actuator_names]
        names += [f"channel_{c}" for c in CHANNELS]
        names += [f"uncontrollable_{d}" for d in DOF_LABELS]
    assert len(names) == layout.info_size
    return names


def info_units(layout: StackLayout, internals, effort_units, command_units) -> list[str]:
    """Units of the info entries (same order as :func:`info_names`)."""
    units = list(_FIXED_UNITS)
    units += [unit for _, unit in internals for _ in DOF_LABELS]
    units += list(effort_units)
    if layout.tolerant:
        units += ["1"] * layout.n_act + list(command_units) + ["bits"] * len(CHANNEL_UNITS) + ["1"] * N_DOF
    return units
