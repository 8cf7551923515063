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

import math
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
from kinrefine.systems.rls_learner import RlsCore, RlsParams

UNIT_PROBE = np.ones(6)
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


def weights_column(core: RlsCore, state, direction: float) -> np.ndarray:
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
        before = weights_column(core, state, direction)
        core.update(
            state, float(nu_k), direction, lambda x=x: x, lambda: UNIT_PROBE, UNIT_PROBE
        )
        if not reset:
            # With d K_l = 1, eq (25) moves W by exactly its gain vector
            # P phi / (lambda + phi^T P phi): rls_step stays the one source.
            gain[k] = weights_column(core, state, direction) - before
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


def arm_input_blocks(params: AdmittanceLoopParams, k_env: float):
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
            arm_input_blocks(params, params.k_env),
            arm_input_blocks(params, 0.0),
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


RUNAWAY_FACTOR = 5.0
"""A pass whose tool gets farther from the intended path than this many
times the target's largest offset (20 mm on the point scenario: 100 mm)
has run away, whatever the force: against a soft hand the learned path
drifts off with the force bounded (at 10^2 N/m and K_l 2235 the point
diagram's tool ends metres off at 16 N).  The point diagram's runs and the
phase loop's model both fail by it (:func:`runaway_distance`)."""


def runaway_distance(offset: float) -> float:
    """The runaway threshold [m] of :data:`RUNAWAY_FACTOR` for a target
    offset ``offset`` [m]."""
    return RUNAWAY_FACTOR * abs(offset)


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


__all__ = [
    "CALIBRATION_STIFFNESSES",
    "FORCE_LIMIT_FACTOR",
    "FORCE_LIMIT_FLOOR",
    "LEG_RAMP_S",
    "MAX_GAIN_FACTOR",
    "RUNAWAY_FACTOR",
    "NormalLoopRun",
    "RhoTrajectory",
    "arm_input_blocks",
    "force_limit",
    "frozen_critical_gain",
    "leg_nu",
    "pass_boundary",
    "pass_diverges",
    "pass_map_bound",
    "predicted_boundary",
    "rho_trajectory",
    "runaway_distance",
    "simulate_normal_loop",
    "weights_column",
]
