"""The gain procedure checks its own design across the vehicle's speed envelope (issue 18).

:func:`check_design` takes the designed controllers of a vehicle (every law) and checks each
at speeds from the lower edge of the switching band, through the design speed, to the top
speed the vehicle reaches at full thrust (:func:`check_speeds`), for every DOF it controls:

* **the sampled small-signal loop** (:func:`loop_check`): each DOF's hull linearised at the
  speed (inertia M, damping D, stiffness K, with the pitch's Munk moment), its actuators'
  first-order lag, the law linearised at zero error (h(s) ~ s / 2) on the authority of that
  speed, sampled by a zero-order hold at the control period. It gives omega_n T and the
  damping of the closed loop's least damped pole, and the gain and phase margins of the
  sampled loop. Spec: stable, gain margin >= :attr:`DesignSpecs.gain_margin_db`, phase
  margin >= :attr:`DesignSpecs.phase_margin_deg`.
* **simulated steps from trim** (:func:`step_check`): depth steps (1 m up to 10 m), heading
  steps (10 deg up to 90 deg) and a speed step within the envelope, each on the full
  nonlinear plant from the nominal trim at the speed. Specs (:class:`DesignSpecs`): no
  failed health check (:func:`hybridauv.analysis.health.run_health`: no sustained
  oscillation, no actuator pinned or chattering, settled, no steady bias, below the surface),
  overshoot <= 20 %, settling time (5 % band) <= the DOF's limit at that speed
  (:func:`settling_limit`, from the vehicle's own authority and damping), steady error
  <= 2 % of the speed reference, 0.1 m in depth, 1 deg in heading; a large depth step (10 m)
  commands the guidance's pitch limit at every speed where the planes hold the depth.

A failed check names the law, the DOF, the speed and why (:attr:`CheckRow.reason`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..actuators.models import PROPELLER, build_actuators, command_limits
from ..allocation.switching import SWITCH_SMOOTH, _switching_weight_kernel
from ..analysis.health import LIMITS, HealthLimits, run_health
from ..analysis.metrics import step_metrics
from ..core.state import ACTUATORS_START, N_MEAS, NU_START
from ..scenarios.runner import dof_actuators
from ..simulation.batched import run_lanes
from ..simulation.closed_loop import prepare_run, run_closed_loop
from ..simulation.plant import build_plant, initial_state, _make_workspace, _plant_rhs
from ..simulation.trim import trimmed_start
from ..stack.stack import ControlStack, fixed_feedback_scale

__all__ = ["DesignSpecs", "SPECS", "DESIGN_TARGET", "CheckGrid", "FULL_GRID", "REDUCED_GRID", "LoopRow", "CheckRow",
           "DesignCheck", "speed_grid", "top_speed", "SPEED_BISECTIONS", "surge_acceleration", "full_thrust_speed", "check_speeds", "hull_linearisation", "authority_at", "loop_margins", "loop_step_response", "surge_step_response", "loop_verdict", "loop_gains", "loop_check", "loop_lag_sum", "settling_limit",
           "step_check", "step_checks", "grid_steps", "check_design", "START_DEPTH"]

#: m, the depth every check starts from (deep enough that a 10 m step up or down stays far
#: from the surface of every shipped vehicle; the surface is its own health check).
START_DEPTH = 20.0
_DOF_INDEX = {"surge": 0, "heave": 2, "pitch": 4, "yaw": 5}


@dataclass(frozen=True)
class DesignSpecs:
    """The specs the procedure checks its design against (issue 18, docs/control.md "Checks")."""

    #: largest overshoot of a step, share of the step
    max_overshoot: float = 0.20
    #: the health checks every step passes; their bands are the steady-error specs (speed
    #: share of the speed reference, depth m, heading rad: one place for the thresholds)
    health: HealthLimits = LIMITS
    #: settling band, share of the step (the settling time is measured in it)
    settling_band: float = 0.05
    #: the settling limit is this many times the vehicle's own time scale for the step
    #: (:func:`settling_limit`: its minimum time plus its approach time constant): a first-order
    #: approach enters a 5 % band after 3 time constants, a well damped second-order one
    #: after about 4; a law with a linear zone also uses less than full authority on the way
    settling_factor: float = 5.0
    #: a 10 m depth step must command at least this share of the guidance's pitch limit
    #: (where eps(u) = 1: the planes hold the depth)
    pitch_share: float = 0.9
    #: sampled small-signal loop: least gain margin dB, least phase margin deg (the textbook
    #: least margins of a robust loop; the procedure designs for more, :data:`DESIGN_TARGET`)
    gain_margin_db: float = 6.0
    phase_margin_deg: float = 45.0
    #: least phase margin of the pitch loop: an inner loop (its reference is the guidance's
    #: theta_d, eq. 1); the response that carries the specs, the depth, is simulated
    inner_phase_margin_deg: float = 30.0
    #: speeds checked (at least 5) and the top one as a share of the full-thrust speed (at
    #: full thrust itself the surge loop has no authority left to regulate with)
    n_speeds: int = 5
    top_share: float = 0.95
    #: share of the settling limit a constant the procedure chooses from the small-signal
    #: loop aims at (the sampled linear loop settles OID-I's 1 m heave step at 0.5 m/s 20-30 %
    #: sooner than the simulated nonlinear plant: 71 s against 92 s)
    settling_share: float = 1.0


SPECS = DesignSpecs()
#: What the procedure aims at where it chooses a constant (rate normalisation, alpha, the
#: heave integral): a phase margin of 55 deg (OID-I's heading overshoots a 10 deg step by
#: 28 % at 45 deg and by 21 % at 50 deg; a second-order loop with 55 deg overshoots by
#: about 15 %), a small-signal settling time within 0.6 x the limit.
DESIGN_TARGET = DesignSpecs(phase_margin_deg=55.0, inner_phase_margin_deg=45.0, settling_share=0.6)


@dataclass(frozen=True)
class CheckGrid:
    """Which steps are simulated at each checked speed (sizes in m, deg, share of speed)."""

    depth_steps: tuple[float, ...] = (1.0, 10.0)
    heading_steps_deg: tuple[float, ...] = (10.0, 90.0)
    speed_steps: tuple[float, ...] = (0.2,)
    n_speeds: int = 5


#: The procedure's own grid (``hybridauv design``).
FULL_GRID = CheckGrid()
#: A grid for quick checks: 3 speeds (band edge, design speed, top), the large steps only.
REDUCED_GRID = CheckGrid(depth_steps=(10.0,), heading_steps_deg=(90.0,), speed_steps=(0.2,), n_speeds=3)


@dataclass(frozen=True)
class LoopRow:
    """The sampled small-signal loop of one law's DOF at one speed."""

    law: str
    dof: str
    speed: float  # m/s
    omega_n_t: float  # omega_n x control period, omega_n = sqrt((K + Kp) / M)
    damping: float  # (D + Kd) / (2 sqrt((K + Kp) M))
    gain_margin_db: float  # upper, dB; inf: no phase crossing
    lower_margin_db: float  # dB <= 0, the gain reduction that destabilises; -inf: none
    phase_margin_deg: float  # inf: the loop gain never reaches 1
    stable: bool
    passed: bool
    reason: str = ""


@dataclass(frozen=True)
class CheckRow:
    """One simulated step of one law at one speed and its verdict."""

    law: str
    dof: str  # depth, heading, speed
    speed: float  # m/s, the trim speed the step starts from
    step: float  # m, deg, m/s
    overshoot: float  # share of the step
    settling_time: float  # s (nan: not settled in the band by the end)
    settling_limit: float  # s
    steady_error: float  # m, deg, m/s (signed)
    steady_limit: float
    max_pitch_deg: float  # largest commanded pitch (depth steps), deg
    health: str  # "ok" or the failed health checks
    passed: bool
    reason: str = ""
    t: np.ndarray = field(default=None, repr=False, compare=False)
    response: np.ndarray = field(default=None, repr=False, compare=False)


@dataclass
class DesignCheck:
    """Every check of one design: the loop rows and the step rows."""

    vehicle: str
    speeds: tuple[float, ...]
    loops: list[LoopRow]
    steps: list[CheckRow]

    @property
    def failures(self) -> list:
        return [r for r in self.loops if not r.passed] + [r for r in self.steps if not r.passed]

    @property
    def passed(self) -> bool:
        return not self.failures

    def first_failure_line(self) -> str:
        """One line naming the law, DOF and speed of the first failed check."""
        f = self.failures[0]
        return (f"{self.vehicle}: the {f.law} design fails its {f.dof} check at {f.speed:.3g} m/s: {f.reason} "
                f"({len(self.failures)} failed check{'s' if len(self.failures) != 1 else ''}; "
                f"see design_report.md)")


# --------------------------------------------------------------------------- speeds
def speed_grid(low: float, design_speed: float, top: float, n: int = SPECS.n_speeds) -> tuple[float, ...]:
    """``n`` speeds (at least 3), m/s: ``low``, the design speed, ``top``, and speeds evenly
    spaced between them (half below the design speed, half above)."""
    n = max(3, int(n))
    u_star = min(max(float(design_speed), low), top)
    if not low < u_star < top:  # the design speed at an end (above the full-thrust speed): even steps
        return tuple(float(u) for u in np.linspace(low, top, n))
    below = (n - 1) // 2
    lo = np.linspace(low, u_star, below + 1)
    hi = np.linspace(u_star, top, n - 1 - below + 1)[1:]
    return tuple(float(u) for u in np.concatenate([lo, hi]))


#: Bisection steps of the full-thrust speed (the bracket [0, envelope max_speed] shrinks 2^-40).
SPEED_BISECTIONS = 40


def surge_acceleration(plant, u: float, commands: np.ndarray) -> float:
    """du/dt (m/s^2) straight and level at ``u`` with the actuators at ``commands``."""
    x = initial_state(plant, eta=[0, 0, 10.0, 0, 0, 0], nu=[u, 0, 0, 0, 0, 0], actuators=commands)
    out = np.zeros_like(x)
    _plant_rhs(plant, x, commands, np.zeros(3), _make_workspace(x.shape[0]), out)
    return float(out[6])


def full_thrust_speed(vehicle, plant=None) -> float:
    """Steady surge speed, m/s, with every propeller at its rpm limit and the other actuators
    at rest (bisection on du/dt = 0 in [0, envelope.max_speed]); nan without a propeller."""
    plant = plant or build_plant(vehicle)
    act = build_actuators(vehicle)
    props = [j for j in range(plant.n_act) if int(act.kind[j]) == PROPELLER]
    if not props:
        return float("nan")
    cmd = np.zeros(plant.n_act)
    for j in props:
        cmd[j] = act.cmd_max[j]
    lo, hi = 0.0, float(vehicle.envelope.max_speed)
    if surge_acceleration(plant, hi, cmd) > 0.0:
        return hi  # faster than the envelope allows
    for _ in range(SPEED_BISECTIONS):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if surge_acceleration(plant, mid, cmd) > 0.0 else (lo, mid)
    return 0.5 * (lo + hi)


def top_speed(vehicle, specs: DesignSpecs = SPECS, plant=None) -> float:
    """m/s: the top checked speed, ``top_share`` x the speed at full thrust."""
    return specs.top_share * full_thrust_speed(vehicle, plant)


def check_speeds(vehicle, cfg, design_speed: float, n: int = SPECS.n_speeds,
                 specs: DesignSpecs = SPECS, plant=None) -> tuple[float, ...]:
    """The checked speeds, m/s: the lower edge of the switching band u1, the design speed
    u*, the top speed (``top_share`` x the speed at full thrust), and speeds between."""
    return speed_grid(float(cfg.switching.u1), design_speed, top_speed(vehicle, specs, plant), n)


# --------------------------------------------------------------------------- linear loop
class _Hull:
    """The nominal hull's generalised force (N, N m) with the actuators at rest."""

    def __init__(self, vehicle, plant=None):
        self.vehicle = vehicle
        self.plant = plant or build_plant(vehicle)
        self.M = np.linalg.inv(self.plant.body.M_inv)
        n = ACTUATORS_START + self.plant.n_act
        self._ws = _make_workspace(n)
        self._xdot = np.zeros(n)
        self._cmd = np.zeros(self.plant.n_act)

    def force(self, eta, nu) -> np.ndarray:
        x = initial_state(self.plant, eta=eta, nu=nu, actuators=self._cmd)
        _plant_rhs(self.plant, x, self._cmd, np.zeros(3), self._ws, self._xdot)
        return self.M @ self._xdot[NU_START:ACTUATORS_START]


#: The DOF each controlled DOF is coupled with in the loop model (the hull's cross terms
#: there, N_v and M_w (the Munk moments), make a turn or a pitch-over less damped than
#: the DOF alone: OID-I's heading overshoots 28 % where the yaw alone predicts damping 1.07).
_COUPLED = {"pitch": 2, "yaw": 1}


def hull_linearisation(hull: _Hull, speed: float) -> dict:
    """DOF -> (M, D, K) of the hull at straight and level ``speed`` (SI): M and D the inertia
    and damping -dF/dnu over (the coupled DOF, the DOF) for pitch (heave, pitch) and yaw
    (sway, yaw), 1 x 1 for surge and heave; K the DOF's stiffness -dF_i/deta_i."""
    eta = np.array([0, 0, START_DEPTH, 0, 0, 0.0])
    nu = np.array([speed, 0, 0, 0, 0, 0.0])
    out = {}
    for dof, i in _DOF_INDEX.items():
        idx = [_COUPLED[dof], i] if dof in _COUPLED else [i]
        damping = np.zeros((len(idx), len(idx)))
        for col, j in enumerate(idx):
            d = 1e-3 * max(speed, 0.1) if j < 3 else 1e-3
            dn = np.zeros(6)
            dn[j] = d
            damping[:, col] = -(hull.force(eta, nu + dn)[idx] - hull.force(eta, nu - dn)[idx]) / (2 * d)
        stiffness = 0.0
        if dof == "pitch":
            de = np.zeros(6)
            de[4] = 1e-3
            stiffness = -(hull.force(eta + de, nu)[4] - hull.force(eta - de, nu)[4]) / 2e-3
        out[dof] = (hull.M[np.ix_(idx, idx)].copy(), damping, float(stiffness))
    return out


#: The laws whose small-signal linearisation :func:`loop_gains` knows (a law registered from
#: outside is checked by its simulated steps only).
LINEARISED_LAWS = ("msc", "splane", "pid")


def loop_gains(cfg, dof: str, speed: float, authority: float) -> tuple[float, float, float] | None:
    """(Kp N per unit, Kd N per unit/s, Ki N per unit s) of the law linearised at zero error
    (h(s) ~ s / 2), on ``authority`` (N, N m: 100 % of its feedback part, the DOF's authority at
    ``speed`` or the fixed force of D19); None for a law not in
    :data:`LINEARISED_LAWS`."""
    if cfg.kind not in LINEARISED_LAWS:
        return None
    d = cfg.dof(dof)
    scale = d.force_scale
    es, rs = d.error_scale, d.rate_scale
    kind = cfg.kind
    if kind == "pid":
        return (authority * d.kp / 100.0 / es, authority * d.kd / 100.0 / rs, scale * d.ki / 100.0 / es)
    if dof == "surge":  # the accumulated law (eq. 17, i = 1): a PI on the speed error
        c = scale * d.ks / (200.0 * d.accumulation_time)
        return c * d.k2 / rs, 0.0, c * d.k1 / es
    gain = d.ks / 200.0 * authority
    ki = 0.0
    if kind == "msc":
        gain *= math.exp(d.alpha * (speed / cfg.controller.reference_speed) ** 2)
    elif kind == "splane":
        ki = scale * d.ks * d.offset_rate / 100.0 / es
    return gain * d.k1 / es, gain * d.k2 / rs, ki


def _expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (small matrices)."""
    norm = float(np.max(np.sum(np.abs(a), axis=1))) if a.size else 0.0
    k = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0.5 else 0
    b = a / (2.0 ** k)
    out = np.eye(a.shape[0])
    term = np.eye(a.shape[0])
    for j in range(1, 20):
        term = term @ b / j
        out = out + term
    for _ in range(k):
        out = out @ out
    return out


def _sampled_loop(mass, damping, stiffness, lag, kp, kd, ki, period, surge, push=None):
    """(Ad, Bd, K) of the zero-order-hold loop (``mass``, ``damping``: the hull's k x k
    matrices over (coupled DOF,) DOF, the DOF last): states [position, velocities, actuator
    force] (+ the integral of the position where Ki > 0; surge: [speed, actuator force
    (, integral)], its rate measured as the acceleration); the control is f_k = -K x_k.
    With ``push`` (N, N m; not surge), also Gd: the state change over one period that a
    constant force ``push`` on the DOF makes (x_k+1 = Ad x_k + Bd f_k + Gd)."""
    m_inv = np.linalg.inv(mass)
    k = mass.shape[0]
    if surge:
        n = 2
        a = np.zeros((n, n))
        a[0, 0] = -(m_inv @ damping)[0, 0]
        a[0, 1] = m_inv[0, 0]
        k_row = np.array([kp, 0.0]) + kd * a[0]
        force = 1
    else:
        n = k + 2  # position, velocities, force
        a = np.zeros((n, n))
        a[0, k] = 1.0  # the DOF's position rate = its velocity (the last velocity)
        a[1:k + 1, 1:k + 1] = -m_inv @ damping
        a[1:k + 1, 0] = -m_inv[:, -1] * stiffness
        a[1:k + 1, k + 1] = m_inv[:, -1]  # the actuator acts on the DOF
        k_row = np.zeros(n)
        k_row[0], k_row[k] = kp, kd
        force = k + 1
    if ki > 0.0:
        a = np.pad(a, ((0, 1), (0, 1)))
        a[n, 0] = 1.0
        k_row = np.append(k_row, ki)
        n += 1
    b = np.zeros(n)
    # no lag: the actuator force follows the command within a hundredth of the period
    tau = lag if lag > 0.0 else 0.01 * period
    a[force, force] = -1.0 / tau
    b[force] = 1.0 / tau
    inputs = [b] if push is None else [b, np.concatenate([[0.0], m_inv[:, -1] * push, np.zeros(n - k - 1)])]
    aug = np.zeros((n + len(inputs), n + len(inputs)))
    aug[:n, :n] = a * period
    for c, column in enumerate(inputs):
        aug[:n, n + c] = column * period
    e = _expm(aug)
    if push is None:
        return e[:n, :n], e[:n, n], k_row
    return e[:n, :n], e[:n, n], k_row, e[:n, n + 1]


def _margins(ad, bd, k_row, period) -> tuple[float, float, float]:
    """(upper gain margin dB, lower gain margin dB, phase margin deg) of the sampled loop
    L(z) = K (zI - Ad)^-1 Bd on the unit circle up to the Nyquist frequency. The lower
    margin (<= 0 dB; -inf: none) is the gain reduction that destabilises a loop around an
    unstable hull (the pitch's Munk moment); inf: no crossing."""
    w = np.geomspace(1e-5, math.pi / period, 1500)
    eye = np.eye(ad.shape[0])
    z = np.exp(1j * w * period)
    loop = np.linalg.solve(z[:, None, None] * eye[None] - ad[None], np.broadcast_to(bd, (w.size, bd.size))[..., None])
    loop = loop[..., 0] @ k_row
    mag = np.abs(loop)
    phase = np.angle(loop)
    upper, lower = math.inf, -math.inf
    # crossings of the negative real axis (phase +-180 deg with Re < 0)
    im = loop.imag
    for c in np.flatnonzero((np.sign(im[1:]) != np.sign(im[:-1])) & (loop.real[1:] < 0.0)):
        g = -20.0 * math.log10(max(float(mag[c]), 1e-300))
        if g >= 0.0:
            upper = min(upper, g)
        else:
            lower = max(lower, g)
    if w[-1] * period >= math.pi - 1e-9 and loop.real[-1] < 0.0:  # the Nyquist point lies on the real axis
        g = -20.0 * math.log10(max(float(mag[-1]), 1e-300))
        upper = min(upper, g) if g >= 0.0 else upper
    pm = math.inf
    above = mag >= 1.0
    for c in np.flatnonzero(above[1:] != above[:-1]):
        margin = (math.degrees(float(phase[c])) + 180.0) % 360.0
        pm = min(pm, margin - 360.0 if margin > 180.0 else margin)
    return upper, lower, pm


def loop_margins(mass, damping, stiffness, lag, gains, period, surge=False) -> tuple[bool, float, float, float, float]:
    """(stable, largest closed-loop |z|, upper GM dB, lower GM dB, PM deg) of one DOF's
    sampled loop (``gains`` = (Kp, Kd, Ki), SI)."""
    ad, bd, k_row = _sampled_loop(mass, damping, stiffness, lag, *gains, period, surge)
    radius = float(np.max(np.abs(np.linalg.eigvals(ad - np.outer(bd, k_row)))))
    return (radius < 1.0, radius) + _margins(ad, bd, k_row, period)


def loop_step_response(mass, damping, stiffness, lag, gains, period, duration, gate: float = 0.0) -> np.ndarray:
    """The DOF's position (share of the step) at every control period over ``duration`` s
    after a unit step of its reference, on its sampled small-signal loop (``gains`` =
    (Kp, Kd, Ki), SI; the law acts on the error, the hull's stiffness pulls towards 0).
    ``gate`` (s): the integral's gate time T_g (the integral holds over a period that starts
    with e (e + T_g e_dot) < 0, as the laws' conditional integration; 0: always integrates)."""
    # in the error's coordinates (position - 1) the loop is f = -K x plus the hull's
    # stiffness at the reference: a constant force -stiffness on the DOF
    ad, bd, k_row, gd = _sampled_loop(mass, damping, stiffness, lag, *gains, period, False, push=-stiffness)
    closed = ad - np.outer(bd, k_row)
    x = np.zeros(ad.shape[0])
    x[0] = -1.0
    rate = mass.shape[0]  # the DOF's velocity (e_dot = -velocity)
    gated = gate > 0.0 and gains[2] > 0.0
    out = np.empty(int(round(duration / period)))
    for j in range(out.size):
        held = gated and x[0] * (x[0] + gate * x[rate]) < 0.0
        integral = x[-1]
        x = closed @ x + gd
        if held:
            x[-1] = integral
        out[j] = 1.0 + x[0]
    return out


def surge_step_response(mass, damping, lag, gains, period, duration) -> np.ndarray:
    """The speed (share of the step) at every control period over ``duration`` s after a
    unit step of the speed reference from trim, on the sampled small-signal surge loop
    (``mass``, ``damping``: 1 x 1; ``gains`` = (Kp, 0, Ki) of the PI, SI). In the error's
    coordinates at the new speed the start is trimmed: the actuator force is the old trim's,
    -D x the step, and the integral holds it (Kp + D) / Ki."""
    kp, _, ki = gains
    ad, bd, k_row = _sampled_loop(mass, damping, 0.0, lag, kp, 0.0, ki, period, True)
    closed = ad - np.outer(bd, k_row)
    d = float(damping[0, 0])
    x = np.array([-1.0, -d] + ([(kp + d) / ki] if ki > 0.0 else []))
    out = np.empty(int(round(duration / period)))
    for j in range(out.size):
        x = closed @ x
        out[j] = 1.0 + x[0]
    return out


def loop_verdict(stable, radius, upper, lower, pm, specs: DesignSpecs = SPECS, inner: bool = False) -> str:
    """Why a sampled loop fails the specs ("" if it passes); ``inner``: the pitch loop."""
    if not stable:
        return f"the sampled small-signal loop is unstable (closed-loop pole |z| = {radius:.3g})"
    if upper < specs.gain_margin_db:
        return f"gain margin {upper:.3g} dB < {specs.gain_margin_db:g} dB"
    if lower > -specs.gain_margin_db:
        return f"lower gain margin {lower:.3g} dB > -{specs.gain_margin_db:g} dB"
    least = specs.inner_phase_margin_deg if inner else specs.phase_margin_deg
    if pm < least:
        return f"phase margin {pm:.3g} deg < {least:g} deg"
    return ""


def _lag(vehicle, cfg, dof: str, speed: float) -> float:
    """s: the slowest time constant among the DOF's actuators that act at ``speed``."""
    names = [a.name for a in vehicle.actuators]
    act = build_actuators(vehicle)
    eps = _switching_weight_kernel(speed, cfg.switching.u1, cfg.switching.u2, SWITCH_SMOOTH,
                                   0.5 * (cfg.switching.u1 + cfg.switching.u2))
    group = getattr(cfg.allocation, dof)
    used = list(group.surfaces if eps > 0.0 else ()) + list(group.thrusters if eps < 1.0 or dof == "surge" else ())
    lags = [float(act.time_constant[names.index(n)]) for n in used if n in names]
    return max(lags) if lags else 0.0


def authority_at(stack: ControlStack, speed: float) -> np.ndarray:
    """(6,) the stack's authority per DOF straight and level at ``speed`` (N, N m)."""
    meas = np.zeros(N_MEAS)
    meas[2], meas[6] = START_DEPTH, speed
    return stack.authority(meas)


def loop_check(vehicle, cfg, speed: float, hull: _Hull | None = None, stack: ControlStack | None = None,
               specs: DesignSpecs = SPECS, dofs=tuple(_DOF_INDEX), authority=None, lin=None) -> list[LoopRow]:
    """The sampled small-signal loop of every DOF ``cfg`` controls (of ``dofs``), at ``speed``
    (module doc). ``authority`` (6,) and ``lin`` (:func:`hull_linearisation`) may be given."""
    hull = hull or _Hull(vehicle)
    lin = lin or hull_linearisation(hull, speed)
    if authority is None:
        authority = authority_at(stack or ControlStack(vehicle, cfg), speed)
    # the law's gains act on its feedback's 100 %: the authority here, or the fixed force (D19)
    feedback = fixed_feedback_scale(vehicle, cfg) if cfg.controller.feedback_units == "force" else authority
    period = float(cfg.controller.control_period)
    rows = []
    for dof in dofs:
        i = _DOF_INDEX[dof]
        group = getattr(cfg.allocation, dof)
        if not (group.thrusters or group.surfaces) or not authority[i] > 0.0:
            continue
        mass, damping, stiffness = lin[dof]
        m, d_ii = float(mass[-1, -1]), float(damping[-1, -1])
        gains = loop_gains(cfg, dof, speed, float(feedback[i]))
        if gains is None:
            continue
        stable, radius, upper, lower, pm = loop_margins(mass, damping, stiffness, _lag(vehicle, cfg, dof, speed),
                                                        gains, period, dof == "surge")
        # the small-signal natural frequency and damping of the DOF (continuous, the law's
        # stiffness and damping on the hull's): surge by its PI (Ki, Kp)
        if dof == "surge":
            wn = math.sqrt(gains[2] / m)
            zeta = (d_ii + gains[0]) / (2.0 * math.sqrt(gains[2] * m)) if gains[2] > 0 else math.inf
        else:
            k_total = max(stiffness + gains[0], 1e-300)
            wn = math.sqrt(k_total / m)
            zeta = (d_ii + gains[1]) / (2.0 * math.sqrt(k_total * m))
        reason = loop_verdict(stable, radius, upper, lower, pm, specs, inner=dof == "pitch")
        rows.append(LoopRow(cfg.kind, dof, float(speed), float(wn * period), float(zeta), float(upper), float(lower),
                            float(pm), stable, not reason, reason))
    return rows


# --------------------------------------------------------------------------- settling
def _saturated_rate(hull: _Hull, speed: float, i: int, authority: float) -> float:
    """The steady rate (m/s, rad/s) of DOF ``i`` at which the hull's resistance balances its
    full ``authority`` (bisection on the nominal hull force)."""
    eta = np.array([0, 0, START_DEPTH, 0, 0, 0.0])
    nu0 = np.array([speed, 0, 0, 0, 0, 0.0])

    def resist(v):
        nu = nu0.copy()
        nu[i] += v
        return -(hull.force(eta, nu)[i] - hull.force(eta, nu0)[i])

    hi = 0.1
    while resist(hi) < authority and hi < 1e3:
        hi *= 2.0
    lo = 0.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if resist(mid) < authority else (lo, mid)
    return 0.5 * (lo + hi)


def _guidance_weight(cfg, speed: float) -> float:
    """The share of eq. 1's theta_d the guidance commands at ``speed``: eps(u) (D5) when
    ``guidance.scale_by_switching``, else 1."""
    if not cfg.guidance.scale_by_switching:
        return 1.0
    return _switching_weight_kernel(speed, cfg.switching.u1, cfg.switching.u2, SWITCH_SMOOTH,
                                    0.5 * (cfg.switching.u1 + cfg.switching.u2))


def minimum_time(hull: _Hull, speed: float, i: int, authority: float, distance: float) -> float:
    """s: the shortest rest-to-rest move of ``distance`` (m, rad) in DOF ``i`` at ``speed``
    with the full ``authority`` (N, N m): bang-bang (accelerate, then brake at full authority
    against the hull's own resistance; bisection on the switching instant)."""
    eta = np.array([0, 0, START_DEPTH, 0, 0, 0.0])
    nu0 = np.array([speed, 0, 0, 0, 0, 0.0])
    m = float(hull.M[i, i])
    f0 = hull.force(eta, nu0)[i]
    v_top = _saturated_rate(hull, speed, i, authority)
    dt = max(distance / max(v_top, 1e-9), 2.0 * math.sqrt(distance * m / authority)) / 400.0

    def move(t_switch):
        x = v = t = 0.0
        while True:
            nu = nu0.copy()
            nu[i] += v
            drag = hull.force(eta, nu)[i] - f0
            push = authority if t < t_switch else -authority
            v_new = v + dt * (push + drag) / m
            if t >= t_switch and v_new <= 0.0:
                return x, t
            x += dt * v
            v = v_new
            t += dt

    lo, hi = 0.0, 4.0 * max(distance / max(v_top, 1e-9), 2.0 * math.sqrt(distance * m / authority))
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if move(mid)[0] < distance else (lo, mid)
    return move(hi)[1]


def loop_lag_sum(vehicle, cfg, dof: str, speed: float) -> float:
    """s: T_sigma, the small lags of a DOF's loop at ``speed`` lumped into one: the slowest
    first-order lag of its actuators acting there plus half the control period (the zero-order
    hold's mean delay), as the modulus optimum lumps them."""
    return _lag(vehicle, cfg, dof, speed) + 0.5 * float(cfg.controller.control_period)


def settling_limit(dof: str, step: float, speed: float, hull: _Hull, authority: np.ndarray, cfg,
                   specs: DesignSpecs = SPECS) -> float:
    """s: the settling limit of a ``step`` (m, rad, m/s) in ``dof`` (depth, heading, speed)
    from ``speed``: ``settling_factor`` x (t_min + n T_sigma + tau), all the vehicle's own at
    that speed. t_min: its shortest move on its full authority (:func:`minimum_time`);
    T_sigma: its loop's small lags (:func:`loop_lag_sum`: the actuators' lag plus half the
    control period), which delay each of the n full-authority moves (n = 1, and 2 for the
    pitch-over and back of a depth step by pitch); tau: the time constant of its final
    approach, the slowest of the hull's (or the guidance's) own, 4 control periods (a sampled
    loop with omega_n T <= 0.25 closes no faster) and 2 T_sigma (the fastest well-damped loop
    around those lags: the modulus optimum's closed loop is about 1 / (1 + 2 T_sigma s)).
    Heading: the bang-bang turn, and the hull's yaw time constant I_z / N_r. Speed: m |step|
    / the surge authority, and the hull's m / D_u. Depth: the faster of the heave actuators'
    bang-bang move (with the hull's heave time constant) and the dive at the pitch limit,
    |step| / (u sin(max_pitch) eps(u)) plus twice the pitch-over to the limit (with the
    guidance's 1 / (|mu| sqrt(u) eps(u)))."""
    g = cfg.guidance
    eps = _guidance_weight(cfg, speed)
    lin = hull_linearisation(hull, speed)
    period = float(cfg.controller.control_period)

    def lags(dof_name):
        return loop_lag_sum(hull.vehicle, cfg, dof_name, speed)

    def approach(own, dof_name):
        return max(own, 4.0 * period, 2.0 * lags(dof_name))

    def hull_tau(dof_name):
        mass, damping, _ = lin[dof_name]
        return float(mass[-1, -1]) / max(float(damping[-1, -1]), 1e-9)

    if dof == "speed":
        t = float(hull.M[0, 0]) * abs(step) / max(float(authority[0]), 1e-9) + lags("surge") \
            + approach(hull_tau("surge"), "surge")
    elif dof == "heading":
        t = minimum_time(hull, speed, 5, float(authority[5]), abs(step)) + lags("yaw") \
            + approach(hull_tau("yaw"), "yaw")
    else:
        options = []
        if eps > 0.0 and authority[4] > 0.0:
            options.append(abs(step) / (speed * math.sin(g.max_pitch) * eps)
                           + 2.0 * (minimum_time(hull, speed, 4, float(authority[4]), g.max_pitch) + lags("pitch"))
                           + approach(1.0 / (abs(g.mu) * math.sqrt(max(speed, g.min_speed)) * eps), "pitch"))
        if (cfg.allocation.heave.thrusters or cfg.allocation.heave.surfaces) and authority[2] > 0.0:
            options.append(minimum_time(hull, speed, 2, float(authority[2]), abs(step)) + lags("heave")
                           + approach(hull_tau("heave"), "heave"))
        if not options:
            return math.nan  # no depth authority at this speed (step_check says so)
        t = min(options)
    return specs.settling_factor * t


# --------------------------------------------------------------------------- steps
@dataclass(frozen=True)
class _StepRun:
    """A simulated step check, ready to run: what :func:`_step_verdict` judges its log by and
    the closed loop's inputs (:func:`_step_setup`)."""

    dof: str
    step: float  # as given: m, deg, share of the speed
    speed: float  # m/s
    size: float  # the step in SI: m, rad, m/s
    signal: str  # the logged signal that steps: z, psi, u
    ref0: np.ndarray  # (3,) the references at t = 0 (the trim's)
    ref: np.ndarray  # (3,) the references after it
    limit: float  # s, the settling limit
    duration: float  # s
    refs: np.ndarray  # (n_control, 3)
    eta0: list
    nu0: list
    stack_state: np.ndarray  # the trim's stack state
    actuators0: np.ndarray  # the trim's actuator states


def _step_setup(vehicle, cfg, stack: ControlStack, hull: _Hull, dof: str, step: float, speed: float,
                top: float, specs: DesignSpecs = SPECS, limits_cache: dict | None = None) -> _StepRun | CheckRow:
    """A step check's settling limit, references, length and trimmed start (:func:`step_check`);
    the row itself if the step cannot run (no authority for it at ``speed``)."""
    period = float(cfg.controller.control_period)
    meas = np.zeros(N_MEAS)
    meas[2], meas[6] = START_DEPTH, speed
    authority = stack.authority(meas)
    ref0 = np.array([speed, 0.0, START_DEPTH])
    ref = ref0.copy()
    if dof == "depth":
        ref[2] += step
        size, signal = step, "z"
    elif dof == "heading":
        ref[1] = math.radians(step)
        size, signal = math.radians(step), "psi"
    else:
        target = speed * (1.0 + step) if speed * (1.0 + step) <= top else speed * (1.0 - step)
        ref[0] = target
        size, signal = target - speed, "u"
    key = (dof, float(size), float(speed))
    cache = {} if limits_cache is None else limits_cache
    if key not in cache:
        cache[key] = settling_limit(dof, size, speed, hull, authority, cfg, specs)
    limit = cache[key]
    if not math.isfinite(limit):
        return CheckRow(cfg.kind, dof, float(speed), float(step), math.nan, math.nan, math.nan, math.nan, math.nan,
                        0.0, "not run", False, f"the vehicle has no {dof} authority at {speed:.3g} m/s "
                        f"(no heave actuator, and the guidance commands no pitch there)")
    duration = period * math.ceil(min(max(3.0 * limit, 120.0), 3000.0) / period)
    n = int(round(duration / period))
    refs = np.tile(ref, (n, 1))
    refs[0] = ref0
    eta0 = [0, 0, START_DEPTH, 0, 0, 0]
    nu0 = [speed, 0, 0, 0, 0, 0]
    state, act0 = trimmed_start(stack, eta0, nu0, ref0, plant=hull.plant)
    return _StepRun(dof, float(step), float(speed), float(size), signal, ref0, ref, float(limit), duration, refs,
                    eta0, nu0, state, act0)


def _step_run_arguments(vehicle, cfg, stack: ControlStack, hull: _Hull, run: _StepRun) -> tuple[tuple, dict]:
    """The closed loop of a step check: (args, kwargs) of ``run_closed_loop`` / ``prepare_run``."""
    return ((vehicle, cfg, run.refs, run.duration),
            dict(eta0=run.eta0, nu0=run.nu0, actuators0=run.actuators0, stack=stack, stack_state=run.stack_state,
                 plant=hull.plant))


def _step_verdict(vehicle, cfg, run: _StepRun, log, specs: DesignSpecs = SPECS) -> CheckRow:
    """The row of a step check from its run's log: its metrics and health against the specs."""
    dof, step, speed, limit, ref0, ref = run.dof, run.step, run.speed, run.limit, run.ref0, run.ref
    shown = math.degrees if dof == "heading" else float
    t, y = log.t, log[run.signal]
    index = {"z": 2, "psi": 1, "u": 0}[run.signal]
    metrics = step_metrics(t, y, float(ref0[index]), float(ref[index]), band=specs.settling_band)
    limits = specs.health
    steady_limit = {"depth": limits.depth_band, "heading": limits.heading_band,
                    "speed": limits.speed_band * abs(ref[0])}[dof]
    health = run_health(f"{cfg.kind} {dof} {step:g} at {speed:.3g} m/s", log, dof_actuators(cfg),
                        command_limits(vehicle), vehicle.envelope.max_depth, None, limits)
    health_failures = list(health.failures)
    max_pitch = math.degrees(float(np.max(np.abs(log["theta_d"])))) if "theta_d" in log.signals else 0.0
    reasons = [f.message for f in health_failures]
    if metrics.overshoot > specs.max_overshoot:
        reasons.append(f"overshoot {100 * metrics.overshoot:.1f} % > {100 * specs.max_overshoot:.0f} %")
    if not metrics.settling_time <= limit:
        reasons.append(f"settling time {metrics.settling_time:.4g} s > {limit:.4g} s" if math.isfinite(
            metrics.settling_time) else f"not within {100 * specs.settling_band:.0f} % of the step by the end "
                                        f"({run.duration:g} s)")
    if abs(metrics.steady_state_error) > steady_limit:
        reasons.append(f"steady error {shown(metrics.steady_state_error):.3g} > {shown(steady_limit):.3g}")
    eps = _guidance_weight(cfg, speed)
    if dof == "depth" and abs(step) >= 10.0 and eps >= 1.0 and \
            max_pitch < specs.pitch_share * math.degrees(cfg.guidance.max_pitch):
        reasons.append(f"the guidance commands only {max_pitch:.3g} deg of pitch for a {step:g} m step "
                       f"(pitch limit {math.degrees(cfg.guidance.max_pitch):g} deg)")
    return CheckRow(cfg.kind, dof, float(speed), float(step if dof != "speed" else run.size), float(metrics.overshoot),
                    float(metrics.settling_time), float(limit), float(shown(metrics.steady_state_error)),
                    float(shown(steady_limit)), max_pitch, health.summary if health_failures else "ok",
                    not reasons, "; ".join(reasons), t, y)


def step_check(vehicle, cfg, stack: ControlStack, hull: _Hull, dof: str, step: float, speed: float,
               top: float, specs: DesignSpecs = SPECS, limits_cache: dict | None = None) -> CheckRow:
    """One simulated step (``dof`` depth m, heading deg or speed share) from the trim at
    ``speed``, run alone; its verdict against the specs (module doc). ``limits_cache``:
    settling limits by (dof, step, speed), shared by the laws (the limit is the vehicle's, not
    the law's). :func:`step_checks` runs many as lanes, with the same rows."""
    run = _step_setup(vehicle, cfg, stack, hull, dof, step, speed, top, specs, limits_cache)
    if isinstance(run, CheckRow):
        return run
    args, kwargs = _step_run_arguments(vehicle, cfg, stack, hull, run)
    return _step_verdict(vehicle, cfg, run, run_closed_loop(*args, **kwargs), specs)


def step_checks(vehicle, cfg, stack: ControlStack, hull: _Hull, steps, top: float, specs: DesignSpecs = SPECS,
                limits_cache: dict | None = None) -> list[CheckRow]:
    """The rows of :func:`step_check` for every (dof, step, speed) of ``steps``, in order, the
    closed loops run as the lanes of one batched kernel call (one law, one form:
    :func:`~hybridauv.simulation.batched.run_lanes`; each lane its own length, 3x its settling
    limit) instead of one by one: the same rows, to the bit (a lane's log is the scalar run's).
    A step that diverges raises the :class:`~hybridauv.core.errors.SimulationDiverged` the
    run-by-run path raises (the first in ``steps``' order)."""
    setups = [_step_setup(vehicle, cfg, stack, hull, dof, step, speed, top, specs, limits_cache)
              for dof, step, speed in steps]
    rows: list[CheckRow | None] = [r if isinstance(r, CheckRow) else None for r in setups]
    runnable = [i for i, r in enumerate(setups) if not isinstance(r, CheckRow)]

    def lanes():
        for i in runnable:
            args, kwargs = _step_run_arguments(vehicle, cfg, stack, hull, setups[i])
            yield prepare_run(*args, **kwargs)

    def finish(j: int, log, diverged) -> None:
        if diverged is not None:
            raise diverged
        i = runnable[j]
        rows[i] = _step_verdict(vehicle, cfg, setups[i], log, specs)

    run_lanes(lanes(), finish)
    return rows


def check_design(vehicle, cfgs: dict, speeds: tuple, grid: CheckGrid = FULL_GRID,
                 specs: DesignSpecs = SPECS, loops_only: bool = False) -> DesignCheck:
    """Every check of the designed controllers ``cfgs`` (kind -> config) of ``vehicle`` at
    ``speeds`` (m/s, ascending; :attr:`hybridauv.studies.design.VehicleFacts.check_speeds`,
    or :func:`speed_grid` for another count)."""
    hull = _Hull(vehicle)
    speeds = tuple(float(u) for u in speeds)
    top = speeds[-1]
    loops, steps = [], []
    cache: dict = {}
    for kind, cfg in cfgs.items():
        stack = ControlStack(vehicle, cfg)
        for u in speeds:
            loops += loop_check(vehicle, cfg, u, hull, stack, specs)
        if not loops_only:  # the law's steps at every speed: lanes of one kernel call
            steps += step_checks(vehicle, cfg, stack, hull, grid_steps(grid, speeds), top, specs, cache)
    return DesignCheck(vehicle.name, speeds, loops, steps)


def grid_steps(grid: CheckGrid, speeds) -> list[tuple[str, float, float]]:
    """(dof, step, speed) of every simulated step of ``grid`` at ``speeds``: speed by speed,
    the depth steps (m), the heading steps (deg), the speed steps (share)."""
    out = []
    for u in speeds:
        out += [("depth", dz, u) for dz in grid.depth_steps]
        out += [("heading", dpsi, u) for dpsi in grid.heading_steps_deg]
        out += [("speed", du, u) for du in grid.speed_steps]
    return out
