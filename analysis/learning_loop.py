r"""The learning loop with the learner that runs: rho(t) along a pass.

The frozen bound of :mod:`kinrefine.analysis.stability` holds the RLS gain
at its value right after a reset.  Here the gain comes from the actual P of
eq (26) along a pass: the phase moves (eq 5, tau s' = -nu alpha_s s) at the
nu(t) of the pass, the CDMP moves across kernels, P is reset to gamma I at
each sign change of nu and shrinks (or, with lambda < 1, is forgotten)
along the excited kernels.  The learner is
:class:`~kinrefine.systems.rls_learner.RlsCore` itself (eq 26 by
``rls_step``, the filtered regressor, the resets, the trace cap): P does not
depend on d or W, so the trajectory is exact for any run with the same
phase and direction.

The loop gain.  One update changes the forcing at the next tick by
x^T Delta W = rho_loop K_l d, with

    rho_loop = x^T P phi / (lambda + phi^T P phi)    (eqs 25-26)

x the kernel vector (the forcing eq 10 applies), phi the regressor the
learner updates with (phi = x for ``regressor="kernel"``, then rho_loop is
:func:`~kinrefine.analysis.admittance_loop.rls_gain`); the gain vector
P phi / (lambda + phi^T P phi) is read off ``rls_step`` itself.  In the sampled
normal loop A = A_0 + K_l rho E_1 (:func:`kinrefine.analysis.stability.
discrete_model_parts`), so the critical gain scales exactly with 1 / rho:
K_l*(rho) = K_l*(1) / rho.

The predictions.  (i) The frozen-time bound at the P the pass reaches
(:func:`predicted_boundary`): at tick k the loop frozen at (nu_k, rho_k)
is stable iff K_l < K_l*(1; nu_k) / rho_k; the bound is the smallest over
the ticks at speed after ``settle``.  It proves that the frozen loop is
stable at every tick, and assumes the phase frozen: the weight a tick
writes keeps acting on the forcing.  The phase moves on, though: a kernel
is active for ~0.2 s while the CDMP's lag is 1 / w_c ~ 0.3 s, so the
learner is a leaky integrator over the kernels it crosses, and this bound
is one to two orders of magnitude low (docs/experiments).  (ii) The pass
map (:func:`simulate_normal_loop`, :func:`pass_boundary`): the normal
loop over the whole pass as a time-varying linear map, f_k = x(s_k)^T W,
W moved by eq (25)'s gain vector of the actual P, the CDMP (eqs 1-2) and
the arm exact ZOH per tick; its boundary is the smallest K_l at which the
pass's force passes the divergence criterion (:func:`pass_diverges`, the
one the full stack is judged by).  It proves nothing beyond the pass it
simulates: it is a prediction for that pass, linear, without the hand's
noise, the rotational loop or the plant's own integrator; it assumes the
nu(t) of the plan.  Unilateral contact (``unilateral=True``): the
environment only pushes, the arm is free while the tool is off it; the
force cannot then grow as a pull and the criterion, a force, does not
trip (the divergent loop chatters on and off the contact instead).

(iii) The pass map with the phase loop (:func:`simulate_phase_loop`,
:func:`phase_loop_boundary`): nu is not the plan's but eq (18)'s on the
modelled hand's force, so a growing normal force that leaks against t_p
stalls the pass; it fails by the runs' rule (the force criterion, or a
pass that stalls short of its reach).

Findings and the table: ``docs/experiments/stability_learning.md``.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from kinrefine.analysis.admittance_loop import AdmittanceLoopParams
from kinrefine.analysis.stability import (
    bisect_stable_gain,
    cdmp_blocks,
    critical_gain,
    zoh,
)
from kinrefine.models.validation import as_array, positive_finite
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.gain_scheduler import LearningBound
from kinrefine.systems.phase_controller import (
    PhaseControllerParams,
    hold_reversal,
    speed_from_projections,
)
from kinrefine.systems.rls_learner import RlsCore, RlsParams

_PROBE = np.ones(6)
"""d and K_l of the probe updates: any non-zero values (P ignores them)."""


@dataclass(frozen=True)
class RhoTrajectory:
    """rho along a pass (:func:`rho_trajectory`).

    Attributes:
        t: tick times (K,) [s].
        nu: the scaling of each tick (K,).
        phase: s of the running CDMP (K,).
        rho: rho_loop of each tick's update (K,) (0 where no update ran).
        resets: tick indices of the resets of P.
        kernel: x(s) of each tick (K, N), eq (10).
        gain: P phi / (lambda + phi^T P phi) of each tick's update (K, N),
            eq (25)'s gain (0 where no update ran).
    """

    t: np.ndarray
    nu: np.ndarray
    phase: np.ndarray
    rho: np.ndarray
    resets: tuple
    kernel: np.ndarray
    gain: np.ndarray

    def mean_rho(self, start: float = 0.0) -> float:
        """The mean of rho over the ticks after ``start`` [s] that updated."""
        window = (self.t >= start) & (self.rho > 0.0)
        return float(self.rho[window].mean()) if np.any(window) else 0.0


def _weights_column(core: RlsCore, state, direction: float) -> np.ndarray:
    """The first column of the running CDMP's W (N,) in ``state``."""
    offset = 0 if direction > 0.0 else 7 * core.n + 7
    return state[offset : offset + 6 * core.n : 6].copy()


def rho_trajectory(
    dmp: CartesianDmp, params: RlsParams, nu, time_step: float = 1e-3
) -> RhoTrajectory:
    """rho_loop at each tick of a pass with scaling ``nu`` (K,) per tick.

    The phase integrates eq (5) with each tick's nu (the stack's CDMP steps
    the phase the same way; at a sign change the other CDMP starts at its
    mirrored phase s_bar = exp(-alpha_s) / s).  The learner is
    :class:`RlsCore` with probe updates (d = K_l = 1).
    """
    nu = as_array("nu", nu, (None,))
    core = RlsCore(dmp, replace(params, K_l=(0.0,) * 6), time_step)
    state = core.initial_state()
    kernels = dmp.kernels
    alpha_s, s_end = dmp.gains.alpha_s, dmp.gains.phase_at_end
    phase, direction = 1.0, 1.0
    rho = np.zeros(nu.size)
    phases = np.empty(nu.size)
    kernel = np.empty((nu.size, core.n))
    gain = np.zeros((nu.size, core.n))
    resets = []
    for k, nu_k in enumerate(nu):
        coming = direction if nu_k == 0.0 else math.copysign(1.0, nu_k)
        reset = coming != direction
        if reset:
            phase = min(1.0, s_end / phase)
            direction = coming
            resets.append(k)
        x = kernels.forcing_vector(phase)
        before = _weights_column(core, state, direction)
        core.update(
            state, float(nu_k), direction, lambda x=x: x, lambda: _PROBE, _PROBE
        )
        if not reset:
            # With d K_l = 1, eq (25) moves W by exactly its gain vector
            # P phi / (lambda + phi^T P phi): rls_step stays the one source.
            gain[k] = _weights_column(core, state, direction) - before
            rho[k] = float(x @ gain[k])
        phases[k] = phase
        kernel[k] = x
        phase = max(s_end, phase * math.exp(-alpha_s * abs(nu_k) * time_step / dmp.tau))
    return RhoTrajectory(
        t=np.arange(nu.size) * time_step,
        nu=nu,
        phase=phases,
        rho=rho,
        resets=tuple(resets),
        kernel=kernel,
        gain=gain,
    )


LEG_RAMP_S = 0.5
"""How long the hand and eq (18) take to reach a leg's speed [s]."""


def leg_nu(
    speeds, durations, tau: float, time_step: float = 1e-3, ramp: float = LEG_RAMP_S
) -> np.ndarray:
    """nu per tick of a pass plan: each leg at progress rate ``speed`` [1/s]
    (nu = speed tau, signed), reached over ``ramp`` seconds from the
    previous leg's (the hand and eq 18 do not turn instantly)."""
    tau = positive_finite("tau", tau)
    pieces, previous = [], 0.0
    for speed, duration in zip(speeds, durations):
        steps = round(positive_finite("durations", duration) / time_step)
        target = float(speed) * tau
        ramp_steps = min(steps, max(1, round(ramp / time_step)))
        blend = np.minimum(np.arange(1, steps + 1) / ramp_steps, 1.0)
        pieces.append(previous + (target - previous) * blend)
        previous = target
    return np.concatenate(pieces)


def frozen_critical_gain(params: AdmittanceLoopParams) -> float:
    """K_l*(1; nu) [m/N]: the frozen bound at rho = 1 (K_l* = this / rho)."""
    return critical_gain(replace(params, rls_gain=1.0))


def predicted_boundary(
    params: AdmittanceLoopParams,
    trajectory: RhoTrajectory,
    *,
    settle: float = 0.5,
    at_speed: float = 0.5,
    nu_bins: int = 12,
) -> dict:
    """The frozen-time bound at the P the pass reaches (module docstring).

    Returns {"K_l": the predicted boundary [m/N], "t": the binding tick's
    time [s], "rho": rho there, "nu": nu there, "mean_rho": the mean rho
    after ``settle``}, over the ticks at speed, |nu| >= ``at_speed`` of
    the pass's largest (as nu -> 0, K_l*(1; nu) -> 0 while the CDMP stops
    and the loop with it: a frozen bound there says nothing a pass can
    reach before it stops).  K_l*(1; nu) is evaluated on ``nu_bins`` values of
    |nu| spanning the segment and interpolated in log-log (it is smooth in
    nu, nearly proportional to it: closed form (b) of stability.py).
    """
    moving = np.abs(trajectory.nu) >= at_speed * np.max(np.abs(trajectory.nu))
    window = (trajectory.t >= settle) & (trajectory.rho > 0.0) & moving
    if not np.any(window):
        raise ValueError("the trajectory has no update after the settle time")
    speed = np.abs(trajectory.nu[window])
    rho = trajectory.rho[window]
    grid = (
        np.geomspace(speed.min(), speed.max(), nu_bins) if np.ptp(speed) else speed[:1]
    )
    bound_1 = np.array(
        [frozen_critical_gain(replace(params, nu=float(v))) for v in grid]
    )
    if grid.size > 1:
        per_tick = np.exp(np.interp(np.log(speed), np.log(grid), np.log(bound_1)))
    else:
        per_tick = np.full(speed.size, bound_1[0])
    bounds = per_tick / rho
    i = int(np.argmin(bounds))
    return {
        "K_l": float(bounds[i]),
        "t": float(trajectory.t[window][i]),
        "rho": float(rho[i]),
        "nu": float(trajectory.nu[window][i]),
        "mean_rho": float(rho.mean()),
    }


# ------------------------------------------- the pass map (time-varying)
@dataclass(frozen=True)
class NormalLoopRun:
    """A run of :func:`simulate_normal_loop`: time (K,) [s], the force of
    the environment on the tool F (K,) [N] and the forcing f (K,)."""

    t: np.ndarray
    F: np.ndarray
    f: np.ndarray


_RUNAWAY_FORCE = 1e100
""":func:`simulate_normal_loop` stops a pass whose force passes this [N]."""


def _arm_input_blocks(params: AdmittanceLoopParams, k_env: float):
    """ZOH of the arm on [x, x'] with inputs [p, p', p'', o] held over the
    tick: o the environment's rest position (the hand's target), F =
    -k_env (x - o) - c_env x'.  The impedance's force is k_r (p - x) + c_r
    (p' - x') + m p'' (FreeBodyImpedance: damping and acceleration feed
    forward); without feed-forward the B columns of p' and p'' are unused."""
    m = params.mass
    c = params.robot_damping + params.c_env
    A = np.array([[0.0, 1.0], [-(params.k_robot + k_env) / m, -c / m]])
    B = np.array(
        [
            [0.0, 0.0, 0.0, 0.0],
            [params.k_robot / m, params.robot_damping / m, 1.0, k_env / m],
        ]
    )
    return zoh(A, B, params.time_step)


def simulate_normal_loop(
    params: AdmittanceLoopParams,
    trajectory: RhoTrajectory,
    K_l: float,
    offset,
    *,
    unilateral: bool = False,
    feedforward: bool = False,
) -> NormalLoopRun:
    """The normal loop over a pass with the learner that runs.

    Per tick k: the forcing the CDMP applies is f_k = x_k^T W (eq 10, the
    weights of the normal axis, N), the CDMP (eqs 1-2 along the normal,
    exact ZOH at the tick's nu) steps with it, the arm (exact ZOH, inputs
    p and the environment's rest position ``offset`` (K,) [m]) follows, and
    eq (25) moves W by gain_k K_l F_{k-d}, gain_k the trajectory's (the
    actual P of eq 26).  Linear in (state, offset) for a bilateral contact:
    the map of the pass.  ``unilateral``: the environment pushes only
    (F = min(0, .), x > o in contact), the arm then free.
    ``feedforward``: the impedance also feeds the CDMP's p' and p'' forward
    (the point diagram's FreeBodyImpedance); without it the arm is the
    position loop of analysis.stability (p alone).
    """
    K_l = float(K_l)
    offset = as_array("offset", offset, (trajectory.t.size,))
    # Plain floats per tick: numpy's per-call overhead on 2-vectors would
    # dominate (a pass is 4500 ticks, a bisection some 25 passes).
    blocks = [
        (Phi.tolist(), Gamma.tolist())
        for Phi, Gamma in (
            _arm_input_blocks(params, params.k_env),
            _arm_input_blocks(params, 0.0),
        )
    ]
    cache = {}
    delay = params.sensor_delay_steps
    holds = [0.0] * delay
    x = v = p = z = 0.0
    k_env, c_env = params.k_env, params.c_env
    alpha_z = params.gains.alpha_z
    alpha_beta = alpha_z * params.gains.beta_z
    W = np.zeros(trajectory.gain.shape[1])
    forcing = np.full(offset.size, np.nan)
    F_log = np.full(offset.size, np.inf)
    kernel, gain, nu = trajectory.kernel, trajectory.gain, trajectory.nu
    for k in range(offset.size):
        speed = abs(float(nu[k]))
        if speed not in cache:
            Phi_c, Gamma_c, _ = cdmp_blocks(replace(params, nu=speed))
            cache[speed] = (Phi_c.tolist(), Gamma_c.tolist())
        (c00, c01), (c10, c11) = cache[speed][0]
        g0, g1 = cache[speed][1]
        f = float(kernel[k] @ W)
        o = float(offset[k])
        F = -k_env * (x - o) - c_env * v
        touching = not unilateral or F < 0.0
        if not touching:
            F = 0.0
        F_log[k], forcing[k] = F, f
        if delay:
            measured = holds[-1]
            holds = [F, *holds[:-1]]
        else:
            measured = F
        ((a00, a01), (a10, a11)), (b0, b1) = blocks[not touching]
        if feedforward:
            # p' = w z and p'' = w^2 (-alpha_z beta_z p - alpha_z z + f): the
            # CDMP's velocity and acceleration of this tick (eqs 1-2).
            rate = speed / params.tau
            p_rate = rate * z
            p_accel = rate * rate * (-alpha_beta * p - alpha_z * z + f)
            u = (p, p_rate, p_accel, o)
        else:
            u = (p, 0.0, 0.0, o)
        x, v = (
            a00 * x + a01 * v + sum(bi * ui for bi, ui in zip(b0, u)),
            a10 * x + a11 * v + sum(bi * ui for bi, ui in zip(b1, u)),
        )
        p, z = c00 * p + c01 * z + g0 * f, c10 * p + c11 * z + g1 * f
        if not abs(F) < _RUNAWAY_FORCE:
            # Diverged past any criterion: stop before the state overflows
            # (the rest of F stays inf).
            break
        W += gain[k] * (K_l * measured)
    return NormalLoopRun(t=trajectory.t, F=F_log, f=forcing)


# ------------------------------------------------- criterion and boundary
FORCE_LIMIT_FACTOR = 5.0
"""A run diverges when the environment's force exceeds this many times the
force of the whole offset held in the springs, k_eff x offset (a stable
loop learns the offset away and stays below 1 x)."""

FORCE_LIMIT_FLOOR = 100.0
"""... and at least this [N]: in the point diagram the hand's own push (up
to 20 N) and tremor must not count as divergence on a soft environment."""


def force_limit(params: AdmittanceLoopParams, offset: float) -> float:
    """The divergence threshold [N] of :data:`FORCE_LIMIT_FACTOR`."""
    return max(
        FORCE_LIMIT_FACTOR * params.effective_stiffness * abs(offset),
        FORCE_LIMIT_FLOOR,
    )


def pass_diverges(
    params: AdmittanceLoopParams,
    trajectory: RhoTrajectory,
    K_l: float,
    offset,
    *,
    unilateral: bool = False,
    feedforward: bool = False,
) -> bool:
    """The criterion on the pass map: max |F| over the pass past the limit."""
    run = simulate_normal_loop(
        params,
        trajectory,
        K_l,
        offset,
        unilateral=unilateral,
        feedforward=feedforward,
    )
    peak = float(np.max(np.abs(run.F)))
    return not peak <= force_limit(params, float(np.max(np.abs(offset))))


MAX_GAIN_FACTOR = 1e6
""":func:`pass_boundary` reports inf when the pass map is still bounded at
this many times the frozen-time bound (the bisection would not end)."""


def pass_boundary(
    params: AdmittanceLoopParams,
    trajectory: RhoTrajectory,
    offset,
    *,
    unilateral: bool = False,
    feedforward: bool = False,
    rtol: float = 0.05,
) -> float:
    """The smallest K_l [m/N] at which the pass map diverges (bisection),
    started at the frozen-time bound of :func:`predicted_boundary`; inf
    past :data:`MAX_GAIN_FACTOR` times that bound."""
    guess = predicted_boundary(params, trajectory)["K_l"]

    def is_stable(K):
        return not pass_diverges(
            params,
            trajectory,
            K,
            offset,
            unilateral=unilateral,
            feedforward=feedforward,
        )

    if is_stable(MAX_GAIN_FACTOR * guess):
        return math.inf
    return bisect_stable_gain(is_stable, guess, rtol)


# ------------------------------------- the phase loop in the pass map
@dataclass(frozen=True)
class PhaseLoop:
    """What :func:`simulate_phase_loop` needs beyond the pass map: the pass's
    learner, the hand of variant b, eq (18) and the path's geometry.

    Geometry, on the operator's own push-direction grid (the chords of
    :func:`~kinrefine.systems.human_operator.chord_directions`, looked up
    piecewise constant as the hand does), in the plane of the nominal
    path's tangent t_0 and the offset's normal n (the normal of
    :func:`~kinrefine.diagrams.point_refinement.target_path_for`):

    Attributes:
        dmp: the policy (its phase gains, tau and kernels).
        rls: the learner (:class:`RlsParams`; its K_l is unused).
        progress: the grid (M,), increasing, from 0.
        chord: (M, 2) the push direction c, its components (c . t_0, c . n).
        path_speed: (M,) |v| of the nominal path at nu = 1 [m/s]: the
            t_0 component of the Frenet-Serret tangent's nominal velocity.
        offset: the target's normal offset o(progress) [m], a callable.
        push_gain: the hand's push per unit of its lead [N].
        max_lead: the hand's largest lead over the observed robot [progress].
        reaction_delay: how late the hand sees the robot's progress [s].
        leg: (to, speed) of the pass's one leg [progress, progress/s].
        tolerance: the leg is done when the observed progress is this
            close to ``to`` [progress]; then the hand lets go.
        patience: ... or this long after the hand arrived at ``to`` [s].
        phase: the gains, deadband and limit of eq (18).
        seconds: the length of the pass [s].
        pass_reach: a pass whose largest progress stays below this stalls.
        min_speed: the Frenet-Serret frame's threshold [m/s]: below this
            nominal speed t_p holds.
        end_zone: ... and below this progress (the CDMP's nominal rates are
            0 in its first END_ZONE, :meth:`CartesianDmp.nominal_rates`).
        frame: (M, 3, 3) t_0, n and b = t_0 x n in the world on the grid;
            needed with ``noise`` only.
        noise: the hand's tremor, a force on the tool in the world per tick
            (K, 3) [N], or None (off, the pass map's input is the offset
            alone).
        learner_input: ``"d_prime"`` (eq 22's d', the stack's) or
            ``"normal"`` (the pass map's F_n): :func:`simulate_phase_loop`.
        binormal: (M,) c . b on the grid to model the binormal axis too (a
            second normal loop, no offset, the same gain vector), or None
            (the normal axis alone).
    """

    dmp: CartesianDmp
    rls: RlsParams
    progress: np.ndarray
    chord: np.ndarray
    path_speed: np.ndarray
    offset: Callable[[float], float]
    push_gain: float
    max_lead: float
    reaction_delay: float
    leg: tuple
    tolerance: float
    patience: float
    phase: PhaseControllerParams
    seconds: float
    pass_reach: float
    min_speed: float = 0.01
    end_zone: float = 0.1
    frame: np.ndarray | None = None
    noise: np.ndarray | None = None
    learner_input: str = "d_prime"
    binormal: np.ndarray | None = None


@dataclass(frozen=True)
class PhaseLoopRun:
    """A run of :func:`simulate_phase_loop`, per tick (K,): time t [s], the
    hand's normal force F (the pass map's) and the magnitude of its whole
    force [N], its component along t_p (eq 18's input) [N], nu, the
    progress, the hand's push along its chord [N] and t_p . n (the tilt
    of the tangent by the learned normal velocity); ``reached``: the
    largest progress; ``reversed``: a tick at which eq (18) asked for a
    reversal (held at 0 by the model)."""

    t: np.ndarray
    F: np.ndarray
    force: np.ndarray
    along: np.ndarray
    nu: np.ndarray
    progress: np.ndarray
    push: np.ndarray
    tilt: np.ndarray
    reached: float
    reversed: bool


def simulate_phase_loop(
    params: AdmittanceLoopParams,
    loop: PhaseLoop,
    K_l: float,
    *,
    feedforward: bool = True,
) -> PhaseLoopRun:
    """The pass map with its nu from the hand's force, eq (18).

    The normal loop is :func:`simulate_normal_loop`'s (forcing x(s)^T W,
    eq 10; the CDMP, eqs 1-2, and the arm exact ZOH per tick; eq (25) with
    the gain vector of the actual P, eq 26, by :class:`RlsCore` itself),
    but nu is not planned: per tick

    * the hand (systems/human_operator.py) pulls toward the target at the
      robot's progress, normal to its push direction c, and pushes along c
      by push_gain (sigma_H - progress): F = (I - c c^T) F_n n + P c, F_n
      the pass map's normal force, sigma_H advancing at the leg's speed,
      at most max_lead ahead of the progress it sees reaction_delay late;
    * eq (18): nu = k1 S(F . t_p), S the 1 N deadband, |nu| <= nu_max,
      with t_p the unit nominal tangent of the CDMP (eq 16 from the nominal
      rates): (path_speed t_0 + (z / tau) n), z the learned normal velocity
      state of the pass map's CDMP; so
      F . t_p = F_n (t_p . n - c_n (c . t_p)) + P (c . t_p);
    * the phase advances by that nu (eq 5), the learner updates at it (no
      update at nu = 0, as RlsCore), the CDMP moves at it.

    The learner's input (``loop.learner_input``): ``"d_prime"``, the n
    component of eq (22)'s d' = F - (F . t_p) t_p, i.e. F_n (1 - c_n^2) +
    P c_n - (F . t_p)(t_p . n): what the stack's learner takes in; or
    ``"normal"``, F_n alone, the pass map's input.  The hand's tremor
    (``loop.noise``, a world force per tick) adds to the force on the tool:
    its n part to F_n, its t_0 part to F . t_p.

    With ``loop.binormal`` the binormal axis b runs the same loop beside n
    (no offset; the hand pulls it back, the tremor and the chord's small
    c . b drive it; the gain vector is shared, as P is), and t_p, F . t_p,
    |F| and d' take its part.

    Assumed (the reduced model): the learner's tangential axis is not
    modelled (a runaway of the learned pose along the path, which the hand
    does not resist, is not in it); the tool's position along the path is
    the policy's (the pull's component along t_0, k_env times the tool's
    lag, and the hand's damping along the path are left out); without
    ``loop.binormal`` the path's geometry is planar in (t_0, n) (the chords
    leave that plane by < 3 % up to progress 0.6);
    t_p is held in the CDMP's first end zone and below the frame's
    min_speed, as the Frenet-Serret frame holds it; the torque term of
    eq (18), the hand's damping of the target's normal rate and the end
    offset (sideways, from progress 0.5) are left out; a nu below 0 (a
    reversal in the stack) is held at 0 and flagged.
    """
    if loop.learner_input not in ("d_prime", "normal"):
        raise ValueError(
            f"learner_input must be 'd_prime' or 'normal', got {loop.learner_input!r}"
        )
    K_l = float(K_l)
    dmp = loop.dmp
    dt = params.time_step
    steps = round(loop.seconds / dt)
    core = RlsCore(dmp, replace(loop.rls, K_l=(0.0,) * 6), dt)
    rls_state = core.initial_state()
    kernels = dmp.kernels
    alpha_s, s_end, tau = dmp.gains.alpha_s, dmp.gains.phase_at_end, dmp.tau
    arm = [
        (Phi.tolist(), Gamma.tolist())
        for Phi, Gamma in (
            _arm_input_blocks(params, params.k_env),
            _arm_input_blocks(params, 0.0),
        )
    ]
    alpha_z = params.gains.alpha_z
    alpha_beta = alpha_z * params.gains.beta_z
    cdmp_A = np.array([[0.0, 1.0], [-alpha_beta, -alpha_z]])
    cdmp_B = np.array([[0.0], [1.0]])
    k_env, c_env = params.k_env, params.c_env
    grid = loop.progress.tolist()
    chord = loop.chord.tolist()
    path_speed = loop.path_speed.tolist()
    phase_params = loop.phase
    limit = force_limit(params, max(abs(loop.offset(v)) for v in grid))
    to, leg_speed = (float(v) for v in loop.leg)
    ring = [0.0] * max(1, round(loop.reaction_delay / dt))
    head = 0
    sigma_hand, anchor, waited, holding = 0.0, 0.0, 0.0, True
    delay = params.sensor_delay_steps
    holds = [0.0] * delay
    x = v = p = z = 0.0
    phase = 1.0
    W = np.zeros(core.n)
    tangent = (1.0, 0.0)
    # The binormal axis (loop.binormal): its own arm, CDMP, weights and
    # sensor holds; t_p then has three components.
    two_axes = loop.binormal is not None
    chord_b = loop.binormal.tolist() if two_axes else None
    xb = vb = pb = zb = a_b = 0.0
    Wb = np.zeros(core.n)
    holds_b = [0.0] * delay
    tangent_3 = (1.0, 0.0, 0.0)
    noise, frame = loop.noise, loop.frame
    if noise is not None:
        noise = np.asarray(noise, dtype=float).tolist()
        frame = np.asarray(frame, dtype=float).tolist()

    def j_frame(sigma):
        return min(max(bisect.bisect_right(grid, sigma) - 1, 0), len(grid) - 1)

    logs = {
        name: np.full(steps, np.nan)
        for name in ("F", "force", "along", "nu", "progress", "push", "tilt")
    }
    reached, reversed_ = 0.0, False
    for k in range(steps):
        progress = -math.log(phase) / alpha_s
        reached = max(reached, progress)
        kernel = kernels.forcing_vector(phase)
        f = float(kernel @ W)
        f_b = float(kernel @ Wb) if two_axes else 0.0
        if holding:
            i = min(max(bisect.bisect_right(grid, anchor) - 1, 0), len(grid) - 2)
            c_t, c_n = chord[i]
            o = float(loop.offset(anchor))
            if noise is not None:
                # The tremor is a force on the tool: along n it acts as an
                # offset of the hand's rest by noise_n / k_env.
                t_w, n_w, b_w = frame[j_frame(anchor)]
                e = noise[k]
                noise_n = e[0] * n_w[0] + e[1] * n_w[1] + e[2] * n_w[2]
                noise_t = e[0] * t_w[0] + e[1] * t_w[1] + e[2] * t_w[2]
                noise_b = e[0] * b_w[0] + e[1] * b_w[1] + e[2] * b_w[2]
                o += noise_n / k_env
            F = -k_env * (x - o) - c_env * v
            push = loop.push_gain * (sigma_hand - anchor)
            # t_p from the CDMP's nominal velocity: the path's own along t_0
            # plus the learned normal one (z / tau), so that learning the
            # offset turns t_p toward the chord and closes the leak.
            j = min(max(bisect.bisect_right(grid, progress) - 1, 0), len(grid) - 1)
            a_t, a_n = path_speed[j], z / tau
            norm = math.hypot(a_t, a_n)
            if norm >= loop.min_speed and progress >= loop.end_zone:
                tangent = (a_t / norm, a_n / norm)
            # else the Frenet-Serret frame holds its last tangent (below
            # min_speed, and in the end zone, where the CDMP's nominal rates
            # are 0; at the start the path's own).
            a_t, a_n = tangent
            c_dot_t = c_t * a_t + c_n * a_n
            along = F * (a_n - c_n * c_dot_t) + push * c_dot_t
            if noise is not None:
                # F above holds the tremor's n part; its t_0 part adds here.
                along += noise_t * a_t
            # |F|: the pull normal to c is orthogonal to the push along c.
            force = math.sqrt(F * F * max(0.0, 1.0 - c_n * c_n) + push * push)
            if loop.learner_input == "d_prime":
                # Eq (22): d' = F - (F . t_p) t_p, its n component; F . n
                # holds the push's normal part P c_n.
                sensed = F * (1.0 - c_n * c_n) + push * c_n - along * a_n
            else:
                sensed = F
            if two_axes:
                # The same hand on two normal axes: F_pull = F n + F_b b,
                # its part along c removed, t_p = (a_t, a_n, a_b).
                c_b = chord_b[i]
                o_b = noise_b / k_env if noise is not None else 0.0
                F_b = -k_env * (xb - o_b) - c_env * vb
                a_t, a_n, a_b = path_speed[j], z / tau, zb / tau
                norm = math.sqrt(a_t * a_t + a_n * a_n + a_b * a_b)
                if norm >= loop.min_speed and progress >= loop.end_zone:
                    tangent_3 = (a_t / norm, a_n / norm, a_b / norm)
                a_t, a_n, a_b = tangent_3
                c_dot_t = c_t * a_t + c_n * a_n + c_b * a_b
                pulled = F * c_n + F_b * c_b
                along = F * a_n + F_b * a_b + (push - pulled) * c_dot_t
                if noise is not None:
                    along += noise_t * a_t
                force = math.sqrt(
                    max(0.0, F * F + F_b * F_b - pulled * pulled) + push * push
                )
                if loop.learner_input == "d_prime":
                    sensed = F + (push - pulled) * c_n - along * a_n
                    sensed_b = F_b + (push - pulled) * c_b - along * a_b
                else:
                    sensed_b = F_b
        else:
            F = along = force = push = a_n = sensed = 0.0
            F_b = a_b = sensed_b = 0.0
        nu = hold_reversal(
            speed_from_projections(along, 0.0, phase_params), 1.0, phase_params
        )
        if nu < 0.0:
            # The stack would reverse the CDMP and reset P: outside this
            # model, which holds the phase instead.
            reversed_, nu = True, 0.0
        for name, value in zip(
            ("F", "force", "along", "nu", "progress", "push", "tilt"),
            (F, force, along, nu, progress, push, a_n),
        ):
            logs[name][k] = value
        if not force <= limit:
            # The criterion has its verdict: the rest stays NaN.
            break
        before = _weights_column(core, rls_state, 1.0)
        core.update(rls_state, nu, 1.0, lambda x=kernel: x, lambda: _PROBE, _PROBE)
        gain = _weights_column(core, rls_state, 1.0) - before
        if delay:
            measured = holds[-1]
            holds = [sensed, *holds[:-1]]
        else:
            measured = sensed
        if two_axes:
            if delay:
                measured_b = holds_b[-1]
                holds_b = [sensed_b, *holds_b[:-1]]
            else:
                measured_b = sensed_b
            o_step_b = o_b if holding else xb
        ((a00, a01), (a10, a11)), (b0, b1) = arm[not holding]
        if not holding:
            o = x
        rate = nu / tau
        if feedforward:
            u = (p, rate * z, rate * rate * (-alpha_beta * p - alpha_z * z + f), o)
        else:
            u = (p, 0.0, 0.0, o)
        x, v = (
            a00 * x + a01 * v + sum(bi * ui for bi, ui in zip(b0, u)),
            a10 * x + a11 * v + sum(bi * ui for bi, ui in zip(b1, u)),
        )
        if two_axes:
            if feedforward:
                accel_b = rate * rate * (-alpha_beta * pb - alpha_z * zb + f_b)
                u_b = (pb, rate * zb, accel_b, o_step_b)
            else:
                u_b = (pb, 0.0, 0.0, o_step_b)
            xb, vb = (
                a00 * xb + a01 * vb + sum(bi * ui for bi, ui in zip(b0, u_b)),
                a10 * xb + a11 * vb + sum(bi * ui for bi, ui in zip(b1, u_b)),
            )
        if nu > 0.0:
            Phi_c, Gamma_c = zoh(rate * cdmp_A, rate * cdmp_B, dt)
            p, z = (
                Phi_c[0, 0] * p + Phi_c[0, 1] * z + Gamma_c[0, 0] * f,
                Phi_c[1, 0] * p + Phi_c[1, 1] * z + Gamma_c[1, 0] * f,
            )
            if two_axes:
                pb, zb = (
                    Phi_c[0, 0] * pb + Phi_c[0, 1] * zb + Gamma_c[0, 0] * f_b,
                    Phi_c[1, 0] * pb + Phi_c[1, 1] * zb + Gamma_c[1, 0] * f_b,
                )
        W += gain * (K_l * measured)
        if two_axes:
            Wb += gain * (K_l * measured_b)
        phase = max(s_end, phase * math.exp(-alpha_s * nu * dt / tau))
        # The hand's update (HumanOperator._update): it reads the progress
        # of this tick, sees the one reaction_delay old, and moves sigma_H.
        observed = ring[head]
        ring[head] = progress
        head = (head + 1) % len(ring)
        anchor = progress
        if holding:
            if abs(observed - to) <= loop.tolerance or (
                sigma_hand == to and waited >= loop.patience
            ):
                holding = False
            else:
                step = leg_speed * dt
                new = max(
                    min(sigma_hand + step, to, observed + loop.max_lead),
                    sigma_hand - step,
                )
                waited = waited + dt if new == to else 0.0
                sigma_hand = new
    return PhaseLoopRun(
        t=np.arange(steps) * dt,
        reached=reached,
        reversed=reversed_,
        **logs,
    )


def phase_loop_fails(
    params: AdmittanceLoopParams,
    loop: PhaseLoop,
    K_l: float,
    *,
    feedforward: bool = True,
) -> bool:
    """The runs' failure rule on :func:`simulate_phase_loop`: the hand's
    force past :func:`force_limit` (diverged) or the largest progress below
    ``loop.pass_reach`` (stalled)."""
    run = simulate_phase_loop(params, loop, K_l, feedforward=feedforward)
    limit = force_limit(params, max(abs(loop.offset(v)) for v in loop.progress))
    peak = float(np.nanmax(run.force))
    return not peak <= limit or run.reached < loop.pass_reach


STALL_FLOOR_FACTOR = 1e-6
""":func:`phase_loop_boundary` reports 0 when the pass still fails at this
many times the guess: the hand stalls it at every gain."""


def phase_loop_boundary(
    params: AdmittanceLoopParams,
    loop: PhaseLoop,
    guess: float,
    *,
    feedforward: bool = True,
    rtol: float = 0.05,
) -> float:
    """The largest K_l [m/N] below which :func:`phase_loop_fails` does not,
    found by :func:`bisect_stable_gain` from ``guess`` (the plan-nu pass
    map's :func:`pass_boundary`, as the runs' bisection starts there); 0
    when it fails down to :data:`STALL_FLOOR_FACTOR` x ``guess``.  The
    failure set need not be an upper set (a stiff hand stalls the pass at
    K_l ~ 0 too): the bisection finds the edge nearest below ``guess``."""
    floor = STALL_FLOOR_FACTOR * guess

    def is_stable(K):
        if K < floor:
            raise _BelowFloorError
        return not phase_loop_fails(params, loop, K, feedforward=feedforward)

    try:
        return bisect_stable_gain(is_stable, guess, rtol)
    except _BelowFloorError:
        return 0.0


class _BelowFloorError(Exception):
    """Raised inside :func:`phase_loop_boundary`'s bisection below its floor."""


# ------------------------------------------------ the scheduler's table
CALIBRATION_STIFFNESSES = (1e2, 3e2, 1e3, 3e3, 1e4, 3e4, 1e5, 3e5, 1e6)
"""The knots of :func:`pass_map_bound` [N/m]: the hand's 100 N/m to a
rigid housing in series with the UR10 (1.5e5 N/m at the tool)."""


def pass_map_bound(
    params: AdmittanceLoopParams,
    dmp: CartesianDmp,
    rls: RlsParams,
    *,
    nu_ref: float = 0.5,
    progress: float = 0.9,
    offset: float = 1e-3,
    k_env_grid=CALIBRATION_STIFFNESSES,
) -> LearningBound:
    """The pass map's boundary as the gain scheduler's table.

    The pass: the CDMP of ``dmp`` at constant ``nu_ref`` (reached over
    :func:`leg_nu`'s ramp) from progress 0 to ``progress``, the learner
    ``rls`` from a reset, the environment's rest ``offset`` [m] along it
    (reached over the same ramp), a bilateral contact (a unilateral one
    only chatters off it); each knot's K_l* is :func:`pass_boundary` at
    ``params`` with that k_env.  The table then bounds the loop of a pass
    at least as fast as this one (K_l* grows with nu, ~nu^0.6 measured:
    docs/experiments/stability_schedule.md).
    """
    nu_ref = positive_finite("nu_ref", nu_ref)
    seconds = positive_finite("progress", progress) * dmp.tau / nu_ref
    nu = leg_nu([nu_ref / dmp.tau], [seconds], dmp.tau, params.time_step)
    trajectory = rho_trajectory(dmp, rls, nu, params.time_step)
    # The rest position comes in with nu's ramp: a step would press the
    # stiffest knots past the criterion before the arm could yield.
    offsets = float(offset) * np.minimum(trajectory.t / LEG_RAMP_S, 1.0)
    grid = tuple(float(k) for k in k_env_grid)
    bounds = tuple(
        pass_boundary(replace(params, k_env=k, nu=nu_ref), trajectory, offsets)
        for k in grid
    )
    return LearningBound(
        k_env=grid,
        K_l=bounds,
        nu_ref=nu_ref,
        source=(
            f"pass map: N = {dmp.num_kernels}, tau = {dmp.tau:g} s, "
            f"regressor {rls.regressor}, nu {nu_ref:g} to progress {progress:g}, "
            f"k_robot {params.k_robot:g} N/m"
        ),
    )
