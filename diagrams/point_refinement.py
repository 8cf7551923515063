"""Refinement of a stored policy on a compliant tool, without a robot arm.

A rigid tool, a free body in a MultibodyPlant, is held by a Cartesian
impedance along the Frenet-Serret frame of the policy (Appendix, eqs 30-32).
A simulated operator pushes it forward and backward along the policy and
pulls it toward an intended target path; the phase controller turns the
push into the speed scaling nu (eq 18 or 23), the displacement (eq 21, 22 or
24) drives the recursive learner (eqs 25-26), and the CDMP (Section II)
follows its new weights while the simulation runs.  A final velocity pass
(K_l = 0, normal stiffness raised) samples nu along the path and regresses
the speed profile (eq 11).

Variants (Section III; docs/method.md):

* ``a``: stiff along the tangent (3000 N/m), compliant in the normal plane
  (500 N/m), as the paper's Panda; d of eq (21), nu from the wrench (eq 18).
* ``b``: stiff in all directions with a wrench sensor, as the paper's UR10;
  d' of eq (22) (forces in the normal plane), nu from the wrench.
* ``c``: compliant in all directions (500 N/m, 50 N m/rad), no sensor, as
  the paper's KUKA LWR 4 setup; d'' of eq (24), nu from eq (23).

``metrics.json`` keys (see :func:`run_point_refinement`):

* ``passes``: one entry per pass (a pass ends when the operator reaches an
  end of the path), after it, with ``position_rms_m``, ``position_max_m``
  (distance of the refined path to the target path, nearest point),
  ``orientation_rms_rad``, ``orientation_max_rad`` (angle to the target
  orientation at that nearest point), ``end_position_error_m``,
  ``end_orientation_error_rad`` (the policy's end pose against the target's),
  ``operator_effort_mean_N`` (mean |F| of the hand), ``duration_s``,
  ``direction_changes``; entry 0 is the policy before refinement.
* ``velocity_pass``: ``speed_profile_rms_relative_error`` of the replayed
  speed profile against the operator's target profile, over progress in
  [0.1, 0.9]; ``duration_s`` of the pass; ``replay_duration_s``, the time
  the replay (nu_cmd = 1, no operator) takes to 99.9 % of the path.
* ``forward_reverse_consistency``: max distance (m) and angle (rad) between
  the refined forward and reverse paths.
* ``simulation``: simulated time, wall time and realtime factor.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from kinrefine.diagrams.batch_baseline import (
    Guidance,
    batch_baselines,
    replay_batch,
)
from kinrefine.diagrams.methods import method_metrics, with_method
from kinrefine.diagrams.metrics import forward_reverse_consistency
from kinrefine.diagrams.pass_plan import (
    LegProgress,
    expected_plan_durations,
)
from kinrefine.diagrams.point_scenario import (
    FS_MIN_SPEED,
    VARIANTS,
    PointScenario,
    paper_preset,
    target_path_for,
    velocity_pass_gains,
)
from kinrefine.diagrams.scenario_bounds import check_scenario_bounds
from kinrefine.diagrams.session import (
    GuidedSession,
    SessionResult,
    collect_logs,
    pass_metrics,
    scenario_dict,
    simulation_metrics,
    speed_profile_from_logs,
)
from kinrefine.diagrams.station import (
    TIME_STEP,
    add_loggers,
    add_operator,
    connect_by_name,
    policy_start_pose,
)
from kinrefine.models.demonstrations import peg_in_hole_approach
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.cdmp_system import BidirectionalCdmp
from kinrefine.systems.displacements import Displacement
from kinrefine.systems.free_body_impedance import FreeBodyImpedance
from kinrefine.systems.frenet_serret import FrenetSerretFrame, frame_at_path_start
from kinrefine.systems.human_operator import (
    HumanOperator,
    Leg,
    TargetPath,
)
from kinrefine.systems.phase_controller import PhaseController
from kinrefine.systems.plant_adapters import FreeBodyState, SpatialForceApplier
from kinrefine.systems.refinement_stack import RefinementStack
from kinrefine.systems.rls_learner import (
    DEFAULT_ENVELOPE_M,
    RlsLearner,
    RlsParams,
    displacement_gain,
    wrench_gain,
)


def _legs(scenario: PointScenario):
    legs, pass_of_leg = [], []
    for index, legs_of_pass in enumerate(scenario.passes):
        for to, speed in legs_of_pass:
            dwell = scenario.end_dwell_s if to in (0.0, 1.0) else 0.0
            legs.append(Leg(to=float(to), speed=float(speed), dwell=dwell))
            pass_of_leg.append(index)
    if scenario.velocity_profile:
        knots = [[float(a), float(b)] for a, b in scenario.velocity_profile]
        # Back to the start first: the velocity pass (K_l = 0) includes the
        # way back, so nothing is learned outside the counted passes.
        legs.append(Leg(to=0.0, speed=0.2))
        pass_of_leg.append(-1)
        legs.append(Leg(to=1.0, speed=knots[0][1], speed_profile=knots))
        pass_of_leg.append(-1)
    return legs, pass_of_leg


_DESIRED_MOTION = ("progress", "p_WD", "quaternion_WD", "V_WD", "A_WD", "direction")
"""The CDMP outputs that the impedance, the operator and the logs read."""


@dataclass
class PointDiagram:
    """The built diagram and handles to its systems and loggers."""

    diagram: object
    plant: MultibodyPlant
    cdmp: BidirectionalCdmp | RefinementStack
    learner: RlsLearner | RefinementStack
    impedance: FreeBodyImpedance
    operator: HumanOperator
    phase: PhaseController | RefinementStack
    loggers: dict
    pass_of_leg: list
    target: TargetPath
    dmp: CartesianDmp


def make_point_diagram(
    dmp: CartesianDmp,
    scenario: PointScenario,
    *,
    fused: bool = True,
    backend: str | None = None,
    envelope_m: float | None = DEFAULT_ENVELOPE_M,
) -> PointDiagram:
    """Build the compliant-tool refinement diagram for one scenario.

    Args:
        dmp: the stored policy.
        scenario: the refinement scenario.
        fused: run the learning stack as one
            :class:`~kinrefine.systems.refinement_stack.RefinementStack`
            (the default, faster) or as its five modular systems (CDMP,
            Frenet-Serret frame, phase controller, displacement, learner).
            The two give the same trajectories; only the logged nu differs,
            the fused stack's being the value applied one tick earlier.
        backend: the fused stack's ``backend`` (``"numba"``, ``"python"``
            or None for its default); unused when not ``fused``.
        envelope_m: the learner's envelope guard
            (:attr:`~kinrefine.systems.rls_learner.RlsParams.envelope_m`);
            None switches it off, as a search for the unguarded method's
            stability boundary needs.
    """
    scenario = with_method(scenario, paper_preset(scenario))
    variant = VARIANTS[scenario.variant]
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(time_step=TIME_STEP))
    mass = scenario.tool_mass_kg
    # The free body stands for the end effector with the arm's apparent
    # (operational-space) inertia, not for the bare tool: a peg's own
    # rotational inertia (1e-3 kg m^2) would put the stiff rotational
    # impedance of variant b at omega dt ~ 0.6 at 1 kHz.
    inertia = scenario.tool_rotational_inertia_kg_m2
    unit = UnitInertia.TriaxiallySymmetric(inertia / mass)
    tool = plant.AddRigidBody("tool", SpatialInertia(mass, np.zeros(3), unit))
    plant.Finalize()
    I_T = inertia * np.eye(3)

    body_state = builder.AddSystem(FreeBodyState())
    builder.Connect(plant.get_state_output_port(), body_state.get_input_port())
    impedance = builder.AddSystem(
        FreeBodyImpedance(scenario.impedance_gains(), mass, I_T)
    )
    target, _ = target_path_for(dmp, scenario)
    legs, pass_of_leg = _legs(scenario)
    operator = add_operator(
        builder, target, legs, scenario.operator, feel_tangent=scenario.feels_tangent()
    )
    if scenario.variant == "b":
        K_l = wrench_gain(
            dmp.gains,
            scenario.learner_setting("learning_fraction"),
            reference_stiffness=scenario.operator.translational_stiffness,
            reference_rotational_stiffness=scenario.operator.rotational_stiffness,
        )
    else:
        K_l = displacement_gain(
            dmp.gains, scenario.learner_setting("learning_fraction")
        )
    rls_params = RlsParams(
        K_l=tuple(K_l),
        forgetting=scenario.forgetting,
        gamma=scenario.learner_setting("gamma"),
        regressor=scenario.learner_setting("regressor"),
        envelope_m=envelope_m,
    )
    # The tangent is trusted above 1 cm/s of path speed at nu = 1 (7 % of the
    # bundled path's peak): near the rest-to-rest ends the demonstrated
    # motion vanishes and a learner's correction of the end pose would
    # otherwise set the tangent (sideways), turning the operator's pull back
    # into a push forward.
    frame_options = {
        "time_step": TIME_STEP,
        "min_speed": FS_MIN_SPEED,
        "initial_frame": frame_at_path_start(dmp, min_speed=FS_MIN_SPEED),
    }
    displacement_variant = scenario.displacement_variant()
    if fused:
        stack = builder.AddSystem(
            RefinementStack(
                dmp,
                phase_mode=variant["phase"],
                displacement=displacement_variant,
                rls_params=rls_params,
                phase_params=scenario.phase_controller,
                backend=backend,
                **frame_options,
            )
        )
        cdmp = learner = phase = stack
        outputs = dict.fromkeys(
            (*_DESIRED_MOTION, "R_WF", "t_p", "t_r", "nu", "d", "weights"),
            stack,
        )
        state_port = stack.GetOutputPort("cdmp_state")
        computing = (stack,)
    else:
        cdmp = builder.AddSystem(BidirectionalCdmp(dmp, time_step=TIME_STEP))
        frame = builder.AddSystem(FrenetSerretFrame(**frame_options))
        phase = builder.AddSystem(
            PhaseController(mode=variant["phase"], params=scenario.phase_controller)
        )
        displacement = builder.AddSystem(Displacement(variant=displacement_variant))
        learner = builder.AddSystem(RlsLearner(dmp, rls_params, time_step=TIME_STEP))
        outputs = dict.fromkeys(
            (*_DESIRED_MOTION, "V_WD_nominal", "A_WD_nominal", "kernel_vector"),
            cdmp,
        )
        outputs.update(dict.fromkeys(("R_WF", "t_p", "t_r"), frame))
        outputs.update(nu=phase, d=displacement, weights=learner)
        state_port = cdmp.GetOutputPort("state")
        computing = (frame, phase, displacement, learner, cdmp)
    applier = builder.AddSystem(SpatialForceApplier(tool.index(), num_wrenches=2))

    sources = {
        "p_WT": body_state.GetOutputPort("p_WT"),
        "quaternion_WT": body_state.GetOutputPort("quaternion_WT"),
        "V_WT": body_state.GetOutputPort("V_WT"),
        "F_T": operator.GetOutputPort("wrench_T"),
    }
    sources.update(
        {name: system.GetOutputPort(name) for name, system in outputs.items()}
    )
    for system in (impedance, operator, *computing):
        connect_by_name(builder, system, sources)
    builder.Connect(impedance.GetOutputPort("wrench_W"), applier.get_input_port(0))
    builder.Connect(operator.GetOutputPort("wrench_W"), applier.get_input_port(1))
    builder.Connect(
        applier.get_output_port(), plant.get_applied_spatial_force_input_port()
    )

    loggers = add_loggers(
        builder,
        {
            "cdmp": state_port,
            "tool": plant.get_state_output_port(),
            "hand": operator.GetOutputPort("wrench_W"),
            "leg": operator.GetOutputPort("leg"),
            "nu": sources["nu"],
            "progress": sources["progress"],
            "frame": sources["R_WF"],
        },
    )
    diagram = builder.Build()
    return PointDiagram(
        diagram=diagram,
        plant=plant,
        cdmp=cdmp,
        learner=learner,
        impedance=impedance,
        operator=operator,
        phase=phase,
        loggers=loggers,
        pass_of_leg=pass_of_leg,
        target=target,
        dmp=dmp,
    )


@dataclass(kw_only=True)
class PointResult(SessionResult):
    """Everything a run produced
    (:class:`~kinrefine.diagrams.session.SessionResult`): also the policy
    after the velocity pass."""

    final_policy: CartesianDmp


def run_point_refinement(
    scenario: PointScenario,
    max_time: float = 200.0,
    *,
    fused: bool = True,
    backend: str | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> PointResult:
    """Run a refinement session; return metrics, policies and logs.

    ``fused`` and ``backend`` as in :func:`make_point_diagram`.  ``progress``,
    if given, is called every 50 ms of simulated time with the simulated time
    [s] and the estimated fraction of the session done (from the operator's
    leg plan, :class:`~kinrefine.diagrams.pass_plan.LegProgress`), e.g. an
    :class:`~kinrefine.analysis.progress.ProgressReporter`.
    ``scenario.method`` "paper" runs the variant's :data:`PAPER_METHOD`;
    the metrics' scenario block is the scenario as run.
    """
    scenario = with_method(scenario, paper_preset(scenario))
    check_scenario_bounds(scenario, "point")
    demo = peg_in_hole_approach()
    dmp = CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=scenario.num_kernels)
    handles = make_point_diagram(dmp, scenario, fused=fused, backend=backend)
    diagram = handles.diagram
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    place_tool_at_start(handles, dmp, root)
    learner_context = handles.learner.GetMyMutableContextFromRoot(root)
    operator_context = handles.operator.GetMyContextFromRoot(root)
    impedance_context = handles.impedance.GetMyMutableContextFromRoot(root)
    K_l = handles.learner.GetGain(learner_context)

    wall_start = time.perf_counter()
    session = GuidedSession(simulator, handles.learner, learner_context, dmp)
    leg_progress = LegProgress(
        progress, handles.operator.plan, scenario.operator.turn_pause
    )

    def current_leg():
        leg = int(handles.operator.GetOutputPort("leg").Eval(operator_context)[0])
        return leg_progress(session.time, leg)

    session.run(
        current_leg,
        handles.pass_of_leg,
        keep_going=lambda: session.time < max_time,
        # The stiff normal plane of the velocity pass (Section III).
        on_velocity_pass=lambda: handles.impedance.SetStiffness(
            impedance_context, velocity_pass_gains(scenario.impedance_gains())
        ),
    )
    snapshots, sim_time = session.snapshots, session.end
    wall = time.perf_counter() - wall_start
    handles.learner.SetGain(learner_context, K_l)

    logs = collect_logs(handles.loggers, root)
    refined = session.refined
    times = logs["leg"].sample_times()
    effort = np.linalg.norm(logs["hand"].data()[3:6], axis=0)
    cdmp_states = logs["cdmp"].data()

    def between(index, previous, snapshot):
        window = (times > previous) & (times <= snapshot["time"])
        direction = cdmp_states[14, window]
        return {
            "operator_effort_mean_N": float(effort[window].mean()),
            "duration_s": float(snapshot["time"] - previous),
            "direction_changes": int(np.count_nonzero(np.diff(direction))),
        }

    metrics = {
        "scenario": scenario_dict(scenario),
        "passes": pass_metrics(snapshots, handles.target, 0.0, between),
        **method_metrics(scenario, paper_preset(scenario)),
    }
    final = refined
    if session.velocity_started is not None:
        final, velocity_metrics = speed_profile_from_logs(
            refined, logs, session.velocity_started, scenario
        )
        metrics["velocity_pass"] = velocity_metrics
    consistency = forward_reverse_consistency(final)
    metrics["forward_reverse_consistency"] = {
        "position_max_m": consistency.position_max,
        "orientation_max_rad": consistency.orientation_max,
    }
    metrics["simulation"] = simulation_metrics(sim_time, wall)
    return PointResult(
        metrics=metrics,
        initial_policy=dmp,
        refined_policy=refined,
        final_policy=final,
        target=handles.target,
        logs=logs,
        snapshots=snapshots,
    )


def expected_leg_durations(scenario: PointScenario) -> np.ndarray:
    """The hand's own time for each leg of the session [s] (an estimate):
    :func:`~kinrefine.diagrams.pass_plan.expected_plan_durations` of its
    legs.  Used for a progress bar's ETA, never for results."""
    legs, _ = _legs(scenario)
    return expected_plan_durations(legs, scenario.operator.turn_pause)


def point_guidance(result: PointResult) -> Guidance:
    """The guidance a point session recorded: the tool's pose, the CDMP's
    progress and direction, up to the end of its last counted pass."""
    logs = result.logs
    tool = logs["tool"].data()
    return Guidance(
        times=logs["cdmp"].sample_times(),
        progress=logs["progress"].data()[0],
        direction=logs["cdmp"].data()[14],
        p_WT=tool[4:7].T,
        q_WT=tool[0:4].T,
    ).until(result.snapshots[-1]["time"])


def batch_baseline(
    result: PointResult, phase_jitter_s: float = 0.0, phase_source: str = "clock"
) -> CartesianDmp:
    """The batch-regression baseline (ref [16]) replayed on a run's guidance
    (:func:`point_guidance`); the policy after its last refit."""
    return replay_batch(
        result.initial_policy, point_guidance(result), phase_jitter_s, phase_source
    )


def point_batch_baselines(result) -> dict:
    """The batch baseline replayed each way of
    :data:`~kinrefine.diagrams.batch_baseline.BATCH_REPLAYS` on a point
    session: {label: refined policy}; each one's error to the target goes
    into ``result.metrics["batch_baseline"][label]``."""
    batch, errors = batch_baselines(
        result.initial_policy, result.target, point_guidance(result)
    )
    result.metrics["batch_baseline"] = errors
    return batch


def place_tool_at_start(handles: PointDiagram, dmp: CartesianDmp, root) -> None:
    """Put the free tool of ``handles`` at the pose the policy starts from,
    in the diagram's root context ``root``."""
    handles.plant.SetFreeBodyPose(
        handles.plant.GetMyMutableContextFromRoot(root),
        handles.plant.GetBodyByName("tool"),
        policy_start_pose(dmp),
    )


__all__ = [
    "PointDiagram",
    "PointResult",
    "batch_baseline",
    "expected_leg_durations",
    "make_point_diagram",
    "place_tool_at_start",
    "point_batch_baselines",
    "point_guidance",
    "run_point_refinement",
]
