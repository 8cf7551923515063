"""The pass map with the phase loop of eq (18): the learning loop of a pass
whose phase the hand's force sets.

:func:`~kinrefine.analysis.learning_loop.simulate_normal_loop` runs the pass
at the plan's nu; here (:func:`simulate_phase_loop`) nu comes from eq (18)
applied to the modelled hand's force (variant b: the push along the
operator's chord, the normal pull's leak along t_p, t_p tilted by the
learned normal velocity), so that a pass can stall as the stack's does.  A
run fails by the empirical runs' rule (:func:`phase_loop_fails`: the force
criterion, or a largest progress below the pass reach), and
:func:`phase_loop_boundary` bisects the largest K_l that completes.  The
inputs (:class:`PhaseLoop`) come from
:func:`kinrefine.analysis.learning_empirical.point_phase_loop`; the
findings and commands are in docs/experiments/stability_learning.md, "The
phase loop in the pass map (measured)".  Usage::

    params, trajectory, offset = learning_empirical.point_model(1e4)
    loop = learning_empirical.point_phase_loop(1e4, tremor=True, two_axes=True)
    K_l = phase_loop_boundary(params, loop, guess=2.0)
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from kinrefine.analysis.admittance_loop import AdmittanceLoopParams
from kinrefine.analysis.learning_loop import (
    UNIT_PROBE,
    arm_input_blocks,
    force_limit,
    runaway_distance,
    weights_column,
)
from kinrefine.analysis.stability import (
    bisect_stable_gain,
    zoh,
)
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.phase_controller import (
    PhaseControllerParams,
    hold_reversal,
    speed_from_projections,
)
from kinrefine.systems.rls_learner import RlsCore, RlsParams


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
    progress, the hand's push along its chord [N], t_p . n (the tilt
    of the tangent by the learned normal velocity) and the tool's distance
    from the intended path across it [m]; ``reached``: the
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
    distance: np.ndarray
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
            arm_input_blocks(params, params.k_env),
            arm_input_blocks(params, 0.0),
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
        for name in (
            "F",
            "force",
            "along",
            "nu",
            "progress",
            "push",
            "tilt",
            "distance",
        )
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
        # The tool's distance from the intended path across it (the target's
        # offset at the tool's progress, the tremor left out).
        distance = math.hypot(x - float(loop.offset(progress)), xb)
        for name, value in zip(
            ("F", "force", "along", "nu", "progress", "push", "tilt", "distance"),
            (F, force, along, nu, progress, push, a_n, distance),
        ):
            logs[name][k] = value
        if not force <= limit:
            # The criterion has its verdict: the rest stays NaN.
            break
        before = weights_column(core, rls_state, 1.0)
        core.update(
            rls_state, nu, 1.0, lambda x=kernel: x, lambda: UNIT_PROBE, UNIT_PROBE
        )
        gain = weights_column(core, rls_state, 1.0) - before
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
    force past :func:`force_limit` (diverged), the tool farther from the
    path than :func:`runaway_distance` (ran away), or the largest progress
    below ``loop.pass_reach`` (stalled)."""
    run = simulate_phase_loop(params, loop, K_l, feedforward=feedforward)
    offset = max(abs(loop.offset(v)) for v in loop.progress)
    peak = float(np.nanmax(run.force))
    farthest = float(np.nanmax(run.distance))
    return (
        not peak <= force_limit(params, offset)
        or not farthest <= runaway_distance(offset)
        or run.reached < loop.pass_reach
    )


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


__all__ = [
    "STALL_FLOOR_FACTOR",
    "PhaseLoop",
    "PhaseLoopRun",
    "phase_loop_boundary",
    "phase_loop_fails",
    "simulate_phase_loop",
]
