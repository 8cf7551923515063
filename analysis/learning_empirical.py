"""The empirical boundary of the learning loop in the full nonlinear stack.

The point diagram of variant (b) (:mod:`kinrefine.diagrams.point_refinement`:
a free tool on a stiff Cartesian impedance, the fused
:class:`~kinrefine.systems.refinement_stack.RefinementStack`, d' of eq (22),
nu of eq (18)) has one environment: the operator's hand, a spring of
``OperatorParams.translational_stiffness`` that pulls the tool across the
path toward the intended path.  Its stiffness is the k_env of the learning
loop (eq 25 through the sensed normal force); :func:`run_contact_segment`
sets it and K_l directly (the scenario's K_l is kappa alpha_z beta_z / k_env,
kappa <= 1, which cannot reach past the boundary).

One run is one short pass (:data:`CONTACT_LEG`: progress 0 -> 0.6, the
middle of the path where the target is 20 mm off, with the noisy hand) with
the position gain K_l on the three force axes; the rotational gain is the
scenario's.  :func:`diverged` is the criterion, with a pass that stalls
(:data:`PASS_REACH`) or a tool that runs away from the path
(:func:`~kinrefine.analysis.learning_loop.runaway_distance`) counted as
failed too; :func:`empirical_boundary`
bisects K_l in log space; :func:`empirical_boundaries` runs one bisection
per k_env in a process pool.
"""

from __future__ import annotations

import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace

import numpy as np
from pydrake.systems.analysis import Simulator
from scipy.spatial import cKDTree

from kinrefine.analysis.admittance_loop import AdmittanceLoopParams
from kinrefine.analysis.learning_loop import (
    RhoTrajectory,
    force_limit,
    leg_nu,
    rho_trajectory,
    runaway_distance,
)
from kinrefine.analysis.phase_pass_map import (
    PhaseLoop,
)
from kinrefine.analysis.stability import bisect_stable_gain
from kinrefine.diagrams.point_refinement import (
    make_point_diagram,
    place_tool_at_start,
)
from kinrefine.diagrams.point_scenario import (
    FS_MIN_SPEED,
    PointScenario,
    bump,
    target_path_for,
)
from kinrefine.models.demonstrations import peg_in_hole_approach
from kinrefine.models.validation import positive_finite
from kinrefine.systems.cdmp import END_ZONE, CartesianDmp
from kinrefine.systems.human_operator import (
    NOISE_BLOCK_SIZE,
    OperatorParams,
    chord_directions,
)
from kinrefine.systems.operator_perception import OperatorPerception
from kinrefine.systems.rls_learner import RlsParams

CONTACT_LEG = (0.6, 0.15)
"""The pass of a run: to progress 0.6 at 0.15 progress/s (4 s): the hand
pulls the tool across the path all the way, the target's offset rising to
its 20 mm middle."""

RUN_SECONDS = 4.5
"""Simulated time of a run [s]: the leg plus the operator's start."""

FEEDFORWARD = True
"""The point diagram's impedance feeds the CDMP's velocity and acceleration
forward (FreeBodyImpedance): the pass map's ``feedforward``."""

PASS_REACH = 0.5
"""A run that is not stopped by the criterion must carry the tool to this
progress (the offset's middle, where the target is the full 20 mm off);
one that stops short is a stalled pass, not a bounded one: the learning
loop the pass map models never saw the offset.  Against a stiff hand the
pass stalls: at 10^6 N/m the tool stops at progress 0.16 with K_l 2.27
and at 0.37 with K_l ~ 0 (docs/experiments/stability_learning.md)."""

LEG_END_SLACK = 0.2
"""The model's leg lasts to / speed plus this [s], then nu ramps to 0: the
0.5 s ramp-up of :func:`~kinrefine.analysis.learning_loop.leg_nu` costs
0.25 s of progress, and the logged stack reaches 0.59 at 4.4 s, nu falling
to 0.17 there (nu 0.69-0.79 over 1-4 s against the model's 0.75)."""


def point_scenario(k_env: float) -> PointScenario:
    """Variant (b) with the hand of stiffness ``k_env`` [N/m] and one leg.

    The hand perceives the path exactly (``OperatorPerception.exact()``): the
    loop's input is the target's offset, as in the pass map; a perceived
    path's 2 mm bias would press a 10^6 N/m hand with 2 kN at the start, past
    the divergence criterion before the learner has acted.
    """
    k_env = positive_finite("k_env", k_env)
    operator = replace(
        OperatorParams(tolerance=0.003, patience=4.0),
        translational_stiffness=k_env,
        perception=OperatorPerception.exact(),
    )
    return PointScenario(
        variant="b",
        passes=[[list(CONTACT_LEG)]],
        velocity_profile=[],
        end_dwell_s=0.0,
        operator=operator,
    )


def point_loop_params(k_env: float) -> AdmittanceLoopParams:
    """The reduced normal loop of the point diagram with hand ``k_env``:
    the variant's normal stiffness and the tool's mass (critically damped,
    as FreeBodyImpedance), the hand's damping as c_env, the policy's tau,
    nu of :data:`CONTACT_LEG`, one tick of sensor delay."""
    scenario = point_scenario(k_env)
    k_robot = scenario.impedance_gains().translational[1]
    tau = _policy(scenario.num_kernels).tau
    return AdmittanceLoopParams(
        k_env=float(k_env),
        c_env=scenario.operator.translational_damping,
        k_robot=k_robot,
        omega_n=math.sqrt(k_robot / scenario.tool_mass_kg),
        tau=tau,
        nu=CONTACT_LEG[1] * tau,
        sensor_delay_steps=1,
    )


def point_model(k_env: float) -> tuple[AdmittanceLoopParams, RhoTrajectory, np.ndarray]:
    """The model of one run: (loop parameters, the rho trajectory of the
    pass, the hand's target offset along the normal per tick [m]).

    The pass: nu of the leg (:func:`~kinrefine.analysis.learning_loop.leg_nu`,
    reached over 0.5 s, back to 0 at the leg's end), the scenario's learner
    (filtered regressor, gamma 1, lambda 1, N = 30); the offset: the
    target's middle offset, offset_middle_m bump(progress), at the phase's
    progress.
    """
    params = point_loop_params(k_env)
    scenario = point_scenario(k_env)
    dmp = _policy(scenario.num_kernels)
    rls = RlsParams(
        forgetting=scenario.forgetting,
        gamma=scenario.learner_setting("gamma"),
        regressor=scenario.learner_setting("regressor"),
    )
    to, speed = CONTACT_LEG
    at_speed = to / speed + LEG_END_SLACK
    nu = leg_nu([speed, 0.0], [at_speed, RUN_SECONDS - at_speed], dmp.tau)
    trajectory = rho_trajectory(dmp, rls, nu)
    progress = -np.log(trajectory.phase) / dmp.gains.alpha_s
    return params, trajectory, scenario.offset_middle_m * bump(progress)


def hand_tremor(operator: OperatorParams, steps: int, time_step: float = 1e-3):
    """The operator's force noise (steps, 3) [N] in the world: the same
    first-order low-pass of the same seeded white noise as
    :class:`~kinrefine.systems.human_operator.HumanOperator` (its force
    columns), the realization of a run."""
    decay = math.exp(-2.0 * math.pi * operator.noise_bandwidth * time_step)
    drive = math.sqrt(1.0 - decay * decay) * operator.force_noise_std
    blocks = -(-steps // NOISE_BLOCK_SIZE)
    white = np.concatenate(
        [
            np.random.default_rng((operator.noise_seed, block)).standard_normal(
                (NOISE_BLOCK_SIZE, 6)
            )[:, 3:6]
            for block in range(blocks)
        ]
    )[:steps]
    noise = np.zeros((steps, 3))
    state = np.zeros(3)
    for k in range(steps):
        state = decay * state + drive * white[k]
        noise[k] = state
    return noise


def point_phase_loop(
    k_env: float, *, tremor: bool = False, two_axes: bool = False
) -> PhaseLoop:
    """The phase loop of one run (:class:`~kinrefine.analysis.learning_loop.
    PhaseLoop`): the learner of :func:`point_model`, the scenario's hand
    (push gain, lead, reaction delay, the leg's tolerance and patience) and
    eq (18)'s gains, the geometry of its target path.

    The geometry is computed, not fitted: the hand's push directions are
    the operator's own chords of
    :func:`~kinrefine.diagrams.point_refinement.target_path_for`'s path
    (:func:`~kinrefine.systems.human_operator.chord_directions`), each
    projected on the nominal rollout's tangent t_0 and the offset's normal n
    (up made normal to t_0, as target_path_for builds it) at its progress;
    path_speed is the rollout's |v| at nu = 1 there.  ``tremor``: with the
    hand's force noise of the run (:func:`hand_tremor`, the operator's seed).
    ``two_axes``: the binormal axis b = t_0 x n modelled too.
    """
    scenario = point_scenario(k_env)
    dmp = _policy(scenario.num_kernels)
    target, rollout = target_path_for(dmp, scenario)
    progress, directions = chord_directions(target)
    progress, directions = np.array(progress), np.array(directions)
    # t_0 as the Frenet-Serret frame has it: the nominal velocity's
    # direction, held where the path is slower than FS_MIN_SPEED (at the
    # start the frame the stack starts with, the first moving tangent).
    speed = np.linalg.norm(rollout.v, axis=1)
    moving = np.flatnonzero(speed >= FS_MIN_SPEED)
    held = moving[
        np.clip(np.searchsorted(moving, np.arange(speed.size), "right") - 1, 0, None)
    ]
    tangent = rollout.v[held] / speed[held, None]
    up = np.array((0.0, 0.0, 1.0))
    normal = up - (tangent @ up)[:, None] * tangent
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    binormal = np.cross(tangent, normal)
    at = np.clip(np.searchsorted(rollout.progress, progress), 0, rollout.p.shape[0] - 1)
    chord = np.stack(
        (
            np.einsum("ij,ij->i", directions, tangent[at]),
            np.einsum("ij,ij->i", directions, normal[at]),
        ),
        axis=1,
    )
    operator = scenario.operator
    middle = scenario.offset_middle_m
    return PhaseLoop(
        dmp=dmp,
        rls=RlsParams(
            forgetting=scenario.forgetting,
            gamma=scenario.learner_setting("gamma"),
            regressor=scenario.learner_setting("regressor"),
        ),
        progress=progress,
        chord=chord,
        path_speed=speed[at],
        offset=lambda sigma: middle * float(bump(sigma)),
        push_gain=operator.push_gain,
        max_lead=operator.max_lead,
        reaction_delay=operator.reaction_delay,
        leg=CONTACT_LEG,
        tolerance=operator.tolerance,
        patience=operator.patience,
        phase=scenario.phase_controller,
        seconds=RUN_SECONDS,
        pass_reach=PASS_REACH,
        min_speed=FS_MIN_SPEED,
        end_zone=END_ZONE,
        frame=np.stack((tangent[at], normal[at], binormal[at]), axis=1),
        binormal=np.einsum("ij,ij->i", directions, binormal[at]) if two_axes else None,
        noise=hand_tremor(operator, round(RUN_SECONDS / 1e-3)) if tremor else None,
    )


@dataclass(frozen=True)
class ContactRun:
    """One run of :func:`run_contact_segment`.

    Attributes:
        k_env, K_l: the hand's stiffness [N/m] and the position gain [m/N ..].
        peak_force: max |F| of the hand [N] (its push along the path
            included: up to 20 N).
        final_force: max of it over the last 0.5 s [N].
        limit: the threshold of
            :func:`~kinrefine.analysis.learning_loop.force_limit` [N].
        fault_ticks: ticks on which the stack's guard refused an update.
        progress_reached: the largest progress of the CDMP in the run.
        stopped_at: simulated time at which the run was stopped, the force
            past the limit [s], or None.
        diverged: the verdict of :func:`diverged`.
        stalled: not diverged nor run away, and the pass stopped short of
            :data:`PASS_REACH`.
        max_distance_m: the tool's largest distance from the intended path
            over the run [m].
        ran_away: not diverged, and the tool went farther from the path
            than :func:`~kinrefine.analysis.learning_loop.runaway_distance`
            of the middle offset.
        failed: diverged, stalled or ran away: the verdict the bisection of
            :func:`empirical_boundary` uses.
    """

    k_env: float
    K_l: float
    peak_force: float
    final_force: float
    limit: float
    fault_ticks: int
    stopped_at: float | None
    diverged: bool
    progress_reached: float = math.nan
    stalled: bool = False
    max_distance_m: float = math.nan
    ran_away: bool = False

    @property
    def failed(self) -> bool:
        return self.diverged or self.stalled or self.ran_away


def diverged(peak_force: float, limit: float, fault_ticks: int) -> bool:
    """The divergence criterion: the force passed the limit, or it was not
    finite, or the learner's divergence guard refused an update (weights or
    P no longer finite: the loop had already run away; the envelope guard
    is off in these runs)."""
    return bool(not (peak_force <= limit) or fault_ticks > 0)


_DMP = {}


def _policy(num_kernels: int) -> CartesianDmp:
    if num_kernels not in _DMP:
        demo = peg_in_hole_approach()
        _DMP[num_kernels] = CartesianDmp.fit(
            demo.t, demo.p, demo.q, num_kernels=num_kernels
        )
    return _DMP[num_kernels]


def run_contact_segment(
    k_env: float, K_l: float, *, seconds: float = RUN_SECONDS
) -> ContactRun:
    """One short pass of the point diagram with hand stiffness ``k_env``
    [N/m] and position gain ``K_l`` [m/(N s^2)] on the three force axes."""
    K_l = positive_finite("K_l", K_l)
    scenario = point_scenario(k_env)
    dmp = _policy(scenario.num_kernels)
    # The boundary sought is the method's own, so the envelope guard is off:
    # at high K_l it refuses updates of runs whose force stays bounded (36
    # ticks at K_l = 2235 against the 100 N/m hand, peak 21 N), which the
    # criterion below would count as divergence.  The divergence guard
    # (weights or P not finite) stays on.
    handles = make_point_diagram(dmp, scenario, envelope_m=None)
    simulator = Simulator(handles.diagram)
    root = simulator.get_mutable_context()
    place_tool_at_start(handles, dmp, root)
    learner_context = handles.learner.GetMyMutableContextFromRoot(root)
    gain = handles.learner.GetGain(learner_context)
    gain[:3] = K_l
    handles.learner.SetGain(learner_context, gain)
    limit = force_limit(point_loop_params(k_env), scenario.offset_middle_m)
    runaway = runaway_distance(scenario.offset_middle_m)
    path = cKDTree(handles.target.p)
    fault_port = handles.learner.GetOutputPort("fault")
    faults, stopped_at, now, farthest = 0, None, 0.0, 0.0
    # Advance in 50 ms chunks and stop early once the force is past the
    # limit or the tool past the runaway distance: a divergent run would
    # otherwise integrate kN forces (or metres of drift) for seconds.
    hand_log, tool_log = handles.loggers["hand"], handles.loggers["tool"]
    while now < seconds - 1e-9:
        now = min(seconds, now + 0.05)
        simulator.AdvanceTo(now)
        faults += int(fault_port.Eval(handles.learner.GetMyContextFromRoot(root))[0])
        data = hand_log.FindLog(simulator.get_context()).data()
        if not np.all(np.isfinite(data[3:6, -50:])):
            stopped_at = now
            break
        # The free body's state: [quaternion; p_WT; velocities].
        p_WT = tool_log.FindLog(simulator.get_context()).data()[4:7, -50:].T
        if np.all(np.isfinite(p_WT)):
            farthest = max(farthest, float(np.max(path.query(p_WT)[0])))
        if np.max(np.linalg.norm(data[3:6, -50:], axis=0)) > limit:
            stopped_at = now
            break
        if farthest > runaway:
            stopped_at = now
            break
    log = hand_log.FindLog(simulator.get_context())
    t, force = log.sample_times(), log.data()[3:6]
    magnitude = np.linalg.norm(force, axis=0)
    peak = float(np.max(magnitude)) if np.all(np.isfinite(magnitude)) else math.inf
    late = t >= t[-1] - 0.5
    final = float(np.max(magnitude[late])) if np.any(late) else peak
    reached = float(
        np.max(handles.loggers["progress"].FindLog(simulator.get_context()).data())
    )
    verdict = diverged(peak, limit, faults)
    return ContactRun(
        k_env=float(k_env),
        K_l=K_l,
        peak_force=peak,
        final_force=final,
        limit=limit,
        fault_ticks=faults,
        stopped_at=stopped_at,
        diverged=verdict,
        progress_reached=reached,
        stalled=not verdict and farthest <= runaway and not reached >= PASS_REACH,
        max_distance_m=farthest,
        ran_away=not verdict and farthest > runaway,
    )


def empirical_boundary(k_env: float, guess: float, *, rtol: float = 0.25) -> dict:
    """The smallest K_l at which :func:`run_contact_segment` fails (diverges,
    stalls or runs away: :attr:`ContactRun.failed`), by
    bisection in log K_l from ``guess`` (the bracket: the last stable and
    the first divergent gain, within a factor 1 + rtol).  Returns
    {"k_env", "stable", "divergent" [m/N], "boundary" (their geometric
    mean), "runs": [[K_l, failed, peak_force, max_distance_m], ...]}."""
    runs = []

    def is_stable(K):
        run = run_contact_segment(k_env, K)
        runs.append([run.K_l, bool(run.failed), run.peak_force, run.max_distance_m])
        return not run.failed

    stable = bisect_stable_gain(is_stable, guess, rtol)
    divergent = min(K for K, bad, *_ in runs if bad and K > stable)
    return {
        "k_env": float(k_env),
        "stable": stable,
        "divergent": divergent,
        "boundary": math.sqrt(stable * divergent),
        "runs": runs,
    }


def _boundary_task(arguments):
    k_env, guess, rtol = arguments
    return empirical_boundary(k_env, guess, rtol=rtol)


def empirical_boundaries(guesses: dict, *, rtol: float = 0.25, workers: int = 2):
    """:func:`empirical_boundary` for each k_env of ``guesses`` {k_env: K_l
    guess}, one process per stiffness (each run builds its own diagram)."""
    tasks = [(float(k), float(g), rtol) for k, g in guesses.items()]
    if workers <= 1 or len(tasks) == 1:
        return [_boundary_task(task) for task in tasks]
    # spawn, not fork: a forked child inherits the parent's pydrake and
    # numba state (a pool of forked workers left one idle for minutes).
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        return list(pool.map(_boundary_task, tasks))
