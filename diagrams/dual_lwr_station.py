"""The bimanual KUKA LWR 4 station of the pole assembly (Section IV, ref [16]).

Two LWR 4 arms on a shared base (:func:`~kinrefine.models.lwr4.add_dual_lwr4`)
hold the two segments of a vacuum-cleaner pole: arm 1 (left) a
``pole_gripper`` whose pole tip is tool frame 1; arm 2 (right) a
``pole_gripper`` whose segment ends in the socket
(:func:`~kinrefine.models.environments.add_pole_socket`, welded to that
tool), tool frame 2 at the socket's mouth with z into the socket.  The pair
is controlled in absolute and relative coordinates
(:mod:`kinrefine.systems.dual_arm`):

* the absolute pose by a
  :class:`~kinrefine.systems.refinement_stack.RefinementStack` in variant
  (c): nu from the displacement (eq 23), d'' (eq 24) into the learner, its
  measured tool the absolute pose of the two tool frames;
* the relative pose by a second CDMP
  (:class:`~kinrefine.systems.cdmp_system.BidirectionalCdmp`), not learning,
  driven by the stack's nu so that both share one phase (the stack's nu is
  the value it applied one tick before: the relative CDMP lags by one
  millisecond of phase);
* the inverse map (:class:`~kinrefine.systems.dual_arm.ArmDesiredMotion`)
  turns both into each arm's desired pose, V and A for an
  :class:`~kinrefine.systems.fs_impedance.FsImpedanceController` per arm,
  equally compliant in all directions, 500 N/m and 50 N m/rad (the paper's
  values; ``F_ext_W`` carries the relative coupling, below);
* a :class:`~kinrefine.systems.dual_arm.RelativeImpedance` makes the
  relative coordinates stiff (see that module for why the two arms'
  impedances alone cannot): the operator moves the pair by either arm and
  the other follows, "so that it preserves the relative coordinates".

The operator is an external wrench (an ExternallyAppliedSpatialForce) at a
tool frame: a piecewise-constant push (:class:`Push`), or a
:class:`~kinrefine.systems.human_operator.HumanOperator` holding one tool
(the ``dual-lwr-poles`` scenario of :mod:`kinrefine.diagrams.dual_lwr`).

:func:`simulate_dual_lwr` runs the station alone (a push, no learning
session), for the coupling's tests and the bench.  Usage::

    push = Push(arm=1, wrench_W=(0, 0, 0, 0, 0, 5.0), start=0.2, stop=0.7)
    run = simulate_dual_lwr(DualLwrScenario(), push=push, duration=2.0)
    run.metrics["relative_position_error_max_m"]
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, JacobianWrtVariable
from pydrake.solvers import Solve
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Gain,
    LogVectorOutput,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from kinrefine.diagrams.dual_lwr_scenario import (
    FS_MIN_SPEED,
    SOCKET_BOTTOM,
    SOCKET_DEPTH,
    DualLwrScenario,
    fit_policies,
)
from kinrefine.diagrams.station import add_visualizer, connect_arm_controller
from kinrefine.models.environments import add_pole_socket
from kinrefine.models.lwr4 import add_dual_lwr4
from kinrefine.models.tools import add_tool
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.cdmp_system import BidirectionalCdmp
from kinrefine.systems.dual_arm import (
    AbsoluteRelativePose,
    ArmDesiredMotion,
    RelativeImpedance,
    RelativeImpedanceGains,
    arm_poses,
    critical_relative_damping,
)
from kinrefine.systems.frenet_serret import frame_at_path_start
from kinrefine.systems.fs_impedance import FsImpedanceController
from kinrefine.systems.human_operator import (
    HumanOperator,
)
from kinrefine.systems.point_wrench_applier import PointWrenchApplier
from kinrefine.systems.refinement_stack import RefinementStack
from kinrefine.systems.rls_learner import RlsParams, displacement_gain
from kinrefine.systems.tcp_signals import ContactForceOnBody


@dataclass
class Push:
    """The operator's hand: a constant wrench on one tool over an interval.

    Attributes:
        arm: 1 or 2, the tool pushed (at its tool frame's origin).
        wrench_W: (6,) [torque; force] in W [N m, N].
        start, stop: the interval [s].
    """

    arm: int = 1
    wrench_W: tuple = (0.0,) * 6
    start: float = 0.0
    stop: float = 0.0

    def trajectory(self) -> PiecewisePolynomial:
        wrench = np.asarray(self.wrench_W, dtype=float).reshape(6, 1)
        zero = np.zeros((6, 1))
        start, stop = max(self.start, 0.0), max(self.stop, self.start, 0.0)
        # Zero-order hold: the value at each breakpoint holds until the next.
        times = [0.0, start + 1e-9, stop + 2e-9, stop + 1.0]
        values = np.hstack(
            (zero if start > 0.0 else wrench, wrench, zero, zero)
            if stop > start
            else (zero, zero, zero, zero)
        )
        return PiecewisePolynomial.ZeroOrderHold(times, values)


@dataclass
class DualLwrStation:
    """The built diagram and handles."""

    diagram: object
    plant: MultibodyPlant
    arms: tuple
    tools: tuple
    frames: tuple
    socket: object
    controllers: tuple
    stack: RefinementStack
    relative_cdmp: BidirectionalCdmp
    coordinates: AbsoluteRelativePose
    desired: ArmDesiredMotion
    coupling: RelativeImpedance
    loggers: dict
    q0: np.ndarray
    absolute_policy: CartesianDmp
    operator: HumanOperator | None
    relative_policy: CartesianDmp
    scenario: DualLwrScenario
    K_l: np.ndarray


def _task_inertia(plant, context, instance, frame):
    J = plant.CalcJacobianSpatialVelocity(
        context,
        JacobianWrtVariable.kV,
        frame,
        np.zeros(3),
        plant.world_frame(),
        plant.world_frame(),
    )
    M = plant.CalcMassMatrix(context)
    index = []
    for joint_index in plant.GetJointIndices(instance):
        joint = plant.get_joint(joint_index)
        index.extend(
            range(
                joint.velocity_start(), joint.velocity_start() + joint.num_velocities()
            )
        )
    J = J[:, index]
    M = M[np.ix_(index, index)]
    return np.linalg.inv(J @ np.linalg.solve(M, J.T))


def solve_start_configuration(plant, context, arms, frames, poses) -> np.ndarray:
    """Both arms' joint angles with the tool frames at ``poses`` (IK).

    ``poses`` is ((p_W1, q_W1), (p_W2, q_W2)).  Starts from q_home and pulls
    towards the zero configuration, which for this layout leaves every joint
    at least 25 deg from its limits.
    """
    ik = InverseKinematics(plant, context)
    for frame, (p, q) in zip(frames, poses):
        ik.AddPositionConstraint(
            frame, np.zeros(3), plant.world_frame(), p - 1e-7, p + 1e-7
        )
        ik.AddOrientationConstraint(
            frame,
            RotationMatrix(),
            plant.world_frame(),
            RotationMatrix(Quaternion(q / np.linalg.norm(q))),
            1e-7,
        )
    program = ik.get_mutable_prog()
    nq = plant.num_positions()
    program.AddQuadraticErrorCost(np.eye(nq), np.zeros(nq), ik.q())
    for arm in arms:
        plant.SetPositions(context, arm.model_instance, arm.q_home)
    program.SetInitialGuess(ik.q(), plant.GetPositions(context))
    result = Solve(program)
    if not result.is_success():
        # SNOPT can stop at its iteration limit short of a solution: poses
        # 1e-16 apart (a refined policy's end and the original's) solved
        # and failed.  Once more from where it stopped; that converges.
        program.SetInitialGuess(ik.q(), result.GetSolution(ik.q()))
        result = Solve(program)
    if not result.is_success():
        raise ValueError("the start poses are out of the arms' reach")
    return result.GetSolution(ik.q())


def add_dual_lwr_scene(builder: DiagramBuilder, scenario: DualLwrScenario) -> dict:
    """The station's MultibodyPlant and SceneGraph in ``builder`` (finalized):
    both arms, their pole grippers and the socket on pole 2.  Also what the
    replay draws (:mod:`kinrefine.analysis.replay`).

    Returns a dict: ``plant``, ``scene_graph``, ``arms``, ``tools``,
    ``frames`` (tool frames 1 and 2) and ``socket``.
    """
    plant, scene_graph = AddMultibodyPlantSceneGraph(
        builder, time_step=scenario.time_step
    )
    arms = add_dual_lwr4(plant, spacing=scenario.spacing, names=("lwr4_1", "lwr4_2"))
    tools = tuple(add_tool(plant, arm, "pole_gripper") for arm in arms)
    # The socket sits beyond pole 2's tip (1 mm clear of it), its mouth
    # facing pole 1.
    X_S2H = RigidTransform(
        [0.0, 0.0, tools[1].length + SOCKET_DEPTH + SOCKET_BOTTOM + 1e-3]
    )
    socket = add_pole_socket(
        plant,
        X_WH=X_S2H,
        clearance=scenario.clearance,
        depth=SOCKET_DEPTH,
        bottom_thickness=SOCKET_BOTTOM,
        parent_frame=tools[1].frame_S,
    )
    frame_2 = plant.AddFrame(
        FixedOffsetFrame(
            "socket_mouth",
            tools[1].frame_S,
            X_S2H @ RigidTransform(RotationMatrix.MakeXRotation(math.pi)),
        )
    )
    plant.Finalize()
    return {
        "plant": plant,
        "scene_graph": scene_graph,
        "arms": arms,
        "tools": tools,
        "frames": (tools[0].frame_E, frame_2),
        "socket": socket,
    }


def make_dual_lwr_station(
    scenario: DualLwrScenario | None = None,
    *,
    push: Push | None = None,
    operator: HumanOperator | None = None,
    held_arm: int = 1,
    absolute_policy: CartesianDmp | None = None,
    relative_policy: CartesianDmp | None = None,
    relative_nu: float | None = None,
    meshcat=None,
) -> DualLwrStation:
    """Build the bimanual station (module docstring).

    Args:
        scenario: the parameters (defaults if None).
        push: the operator's wrench (none if None).
        operator: a :class:`~kinrefine.systems.human_operator.HumanOperator`
            whose hand holds tool ``held_arm`` (its wrench replaces
            ``push``; give one or the other), or None.
        held_arm: 1 or 2, the tool the operator holds.
        absolute_policy: the absolute policy the stack runs (default the
            one fitted to :func:`carry_demonstration`).
        relative_policy: the relative CDMP's policy (default the constant
            pre-insertion pose, :func:`relative_pose`).
        relative_nu: None drives the relative CDMP with the stack's nu (one
            phase for both); a number drives it at that constant nu, on its
            own clock (the insertion, :func:`insert_poles`).
        meshcat: a Meshcat to draw in, or None.
    """
    scenario = DualLwrScenario() if scenario is None else scenario
    if operator is not None and push is not None:
        raise ValueError("give the operator's hand as push or operator, not both")
    if held_arm not in (1, 2):
        raise ValueError(f"held_arm must be 1 or 2, got {held_arm!r}")
    push = Push() if push is None else push
    fitted, fitted_relative = fit_policies(scenario)
    absolute_policy = fitted if absolute_policy is None else absolute_policy
    relative_policy = fitted_relative if relative_policy is None else relative_policy

    builder = DiagramBuilder()
    scene = add_dual_lwr_scene(builder, scenario)
    plant, scene_graph = scene["plant"], scene["scene_graph"]
    arms, tools, frames = scene["arms"], scene["tools"], scene["frames"]
    socket = scene["socket"]

    context = plant.CreateDefaultContext()
    x0 = absolute_policy.initial_state()
    x0_r = relative_policy.initial_state()
    p_r, q_r = x0_r[0:3], x0_r[6:10]
    p1, q1, p2, q2 = arm_poses(x0[0:3], x0[6:10], p_r, q_r)
    q0 = solve_start_configuration(plant, context, arms, frames, ((p1, q1), (p2, q2)))
    plant.SetPositions(context, q0)
    Lambdas = [
        _task_inertia(plant, context, arm.model_instance, frame)
        for arm, frame in zip(arms, frames)
    ]
    relative_gains = RelativeImpedanceGains(
        scenario.relative_translational_stiffness,
        scenario.relative_rotational_stiffness,
    )
    relative_gains = RelativeImpedanceGains(
        relative_gains.translational_stiffness,
        relative_gains.rotational_stiffness,
        critical_relative_damping(
            *Lambdas,
            relative_gains.stiffness_matrix(
                RotationMatrix(Quaternion(q1 / np.linalg.norm(q1))).matrix()
            ),
        ),
    )

    controllers = tuple(
        builder.AddSystem(
            FsImpedanceController(plant, arm.model_instance, frame, scenario.arm_gains)
        )
        for arm, frame in zip(arms, frames)
    )
    K_l = displacement_gain(absolute_policy.gains, scenario.learning_fraction)
    try:
        initial_frame = frame_at_path_start(absolute_policy, min_speed=FS_MIN_SPEED)
    except ValueError:
        # A policy at rest (the insertion's hold) has no tangent; the gains
        # are isotropic, so the world frame does as well as any.
        initial_frame = None
    stack = builder.AddSystem(
        RefinementStack(
            absolute_policy,
            phase_mode="displacement",
            displacement="d_double_prime",
            rls_params=RlsParams(
                K_l=tuple(K_l), gamma=scenario.gamma, regressor=scenario.regressor
            ),
            phase_params=scenario.phase_controller,
            time_step=scenario.time_step,
            min_speed=FS_MIN_SPEED,
            initial_frame=initial_frame,
        )
    )
    relative_cdmp = builder.AddSystem(
        BidirectionalCdmp(relative_policy, scenario.time_step)
    )
    coordinates = builder.AddSystem(AbsoluteRelativePose())
    desired = builder.AddSystem(ArmDesiredMotion())
    coupling = builder.AddSystem(RelativeImpedance(relative_gains))

    connect = builder.Connect
    for i, (arm, controller) in enumerate(zip(arms, controllers), start=1):
        connect_arm_controller(builder, plant, arm.model_instance, controller)
        for measured, name in (
            ("p_WE", "p_W{}"),
            ("quaternion_WE", "quaternion_W{}"),
            ("V_WE", "V_W{}"),
        ):
            port = controller.GetOutputPort(measured)
            connect(port, coordinates.GetInputPort(name.format(i)))
            connect(port, coupling.GetInputPort(name.format(i)))
        for name in ("p_WD", "quaternion_WD", "V_WD", "A_WD"):
            connect(desired.GetOutputPort(f"{name}{i}"), controller.GetInputPort(name))
        connect(stack.GetOutputPort("R_WF"), controller.GetInputPort("R_WF"))
        negate = builder.AddSystem(Gain(-1.0, 6))
        connect(coupling.GetOutputPort(f"wrench_W{i}"), negate.get_input_port())
        connect(negate.get_output_port(), controller.get_F_ext_W_input_port())
    connect(coordinates.GetOutputPort("p_WA"), stack.GetInputPort("p_WT"))
    connect(
        coordinates.GetOutputPort("quaternion_WA"), stack.GetInputPort("quaternion_WT")
    )
    for stack_name, name in (
        ("p_WD", "p_WA"),
        ("quaternion_WD", "quaternion_WA"),
        ("V_WD", "V_WA"),
        ("A_WD", "A_WA"),
    ):
        connect(stack.GetOutputPort(stack_name), desired.GetInputPort(name))
    if relative_nu is None:
        connect(stack.GetOutputPort("nu"), relative_cdmp.get_nu_input_port())
    else:
        clock = builder.AddSystem(ConstantVectorSource([float(relative_nu)]))
        connect(clock.get_output_port(), relative_cdmp.get_nu_input_port())
    for cdmp_name, name in (
        ("p_WD", "p_r"),
        ("quaternion_WD", "quaternion_r"),
        ("V_WD", "V_r"),
        ("A_WD", "A_r"),
    ):
        port = relative_cdmp.GetOutputPort(cdmp_name)
        connect(port, desired.GetInputPort(name))
        if name != "A_r":
            connect(port, coupling.GetInputPort(f"{name}_desired"))

    arm = held_arm if operator is not None else push.arm
    pushed = tools[arm - 1]
    X_SE = frames[arm - 1].GetFixedPoseInBodyFrame()
    if operator is None:
        hand = builder.AddSystem(TrajectorySource(push.trajectory()))
        hand_port = hand.get_output_port()
    else:
        builder.AddSystem(operator)
        held = controllers[arm - 1]
        for measured, name in (
            ("p_WE", "p_WT"),
            ("quaternion_WE", "quaternion_WT"),
            ("V_WE", "V_WT"),
        ):
            connect(held.GetOutputPort(measured), operator.GetInputPort(name))
        connect(stack.GetOutputPort("progress"), operator.get_progress_input_port())
        if operator.get_t_p_input_port() is not None:
            connect(stack.GetOutputPort("t_p"), operator.get_t_p_input_port())
        hand_port = operator.get_wrench_W_output_port()
    applier = builder.AddSystem(
        PointWrenchApplier(pushed.body.index(), X_SE.translation())
    )
    connect(hand_port, applier.get_input_port())
    connect(applier.get_output_port(), plant.get_applied_spatial_force_input_port())
    contact = builder.AddSystem(ContactForceOnBody(tools[0].body.index()))
    connect(plant.get_contact_results_output_port(), contact.get_input_port())

    add_visualizer(builder, scene_graph, meshcat)

    log_period = (
        scenario.time_step if scenario.log_period is None else scenario.log_period
    )

    def log(port):
        return LogVectorOutput(port, builder, publish_period=log_period)

    loggers = {
        "q": log(plant.get_state_output_port()),
        "p_WA": log(coordinates.GetOutputPort("p_WA")),
        "quaternion_WA": log(coordinates.GetOutputPort("quaternion_WA")),
        "p_r": log(coordinates.GetOutputPort("p_r")),
        "quaternion_r": log(coordinates.GetOutputPort("quaternion_r")),
        "relative_error": log(coupling.GetOutputPort("relative_error")),
        "p_WD": log(stack.GetOutputPort("p_WD")),
        "frame": log(stack.GetOutputPort("R_WF")),
        "progress": log(stack.GetOutputPort("progress")),
        "direction": log(stack.GetOutputPort("direction")),
        "nu": log(stack.GetOutputPort("nu")),
        "p_W1": log(controllers[0].GetOutputPort("p_WE")),
        "p_W2": log(controllers[1].GetOutputPort("p_WE")),
        "saturated_1": log(controllers[0].GetOutputPort("saturated")),
        "saturated_2": log(controllers[1].GetOutputPort("saturated")),
        "hand": log(hand_port),
        "contact": log(contact.get_output_port()),
    }
    if operator is not None:
        loggers["leg"] = log(operator.get_leg_output_port())
    diagram = builder.Build()
    return DualLwrStation(
        diagram=diagram,
        plant=plant,
        arms=arms,
        tools=tools,
        frames=frames,
        socket=socket,
        controllers=controllers,
        stack=stack,
        relative_cdmp=relative_cdmp,
        coordinates=coordinates,
        desired=desired,
        coupling=coupling,
        loggers=loggers,
        q0=q0,
        absolute_policy=absolute_policy,
        relative_policy=relative_policy,
        scenario=scenario,
        K_l=K_l,
        operator=operator,
    )


@dataclass
class DualLwrRun:
    """What :func:`simulate_dual_lwr` measured.

    Attributes:
        metrics: ``relative_position_error_max_m`` (|p_r,d - p_r|),
            ``relative_lateral_error_max_m`` (its part across the pole axis),
            ``relative_angle_error_max_rad``, ``absolute_displacement_m``
            (|p_WA(end) - p_WA(0)|), ``tool_drift_max_m`` (largest distance
            of either tool frame from its start), ``progress_end``,
            ``weights_change`` (max |W - W_0| of the stack), ``finite``
            (no NaN in any log), ``saturated_steps``, ``simulated_time_s``,
            ``wall_time_s``, ``realtime_factor``.
        logs: the loggers' logs by name.
        station: the station.
    """

    metrics: dict
    logs: dict
    station: DualLwrStation


def simulate_dual_lwr(
    scenario: DualLwrScenario | None = None,
    *,
    push: Push | None = None,
    duration: float = 2.0,
) -> DualLwrRun:
    """Build the station, start it at rest at the policies' start, simulate."""
    station = make_dual_lwr_station(scenario, push=push)
    simulator = Simulator(station.diagram)
    root = simulator.get_mutable_context()
    station.plant.SetPositions(
        station.plant.GetMyMutableContextFromRoot(root), station.q0
    )
    stack_context = station.stack.GetMyContextFromRoot(root)
    weights_0 = station.stack.GetOutputPort("weights").Eval(stack_context).copy()
    simulator.Initialize()
    wall = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - wall
    logs = {
        name: logger.FindLog(simulator.get_context())
        for name, logger in station.loggers.items()
    }
    weights = station.stack.GetOutputPort("weights").Eval(stack_context)
    error = logs["relative_error"].data()
    p_WA = logs["p_WA"].data()
    drift = [
        np.linalg.norm(logs[name].data() - logs[name].data()[:, :1], axis=0).max()
        for name in ("p_W1", "p_W2")
    ]
    metrics = {
        "relative_position_error_max_m": float(np.linalg.norm(error[3:], axis=0).max()),
        "relative_lateral_error_max_m": float(np.linalg.norm(error[3:5], axis=0).max()),
        "relative_angle_error_max_rad": float(np.linalg.norm(error[:3], axis=0).max()),
        "absolute_displacement_m": float(np.linalg.norm(p_WA[:, -1] - p_WA[:, 0])),
        "tool_drift_max_m": float(max(drift)),
        "progress_end": float(logs["progress"].data()[0, -1]),
        "weights_change": float(np.abs(weights - weights_0).max()),
        "finite": bool(all(np.isfinite(log.data()).all() for log in logs.values())),
        "saturated_steps": int(
            np.count_nonzero(logs["saturated_1"].data())
            + np.count_nonzero(logs["saturated_2"].data())
        ),
        "simulated_time_s": duration,
        "wall_time_s": wall,
        "realtime_factor": duration / wall,
    }
    return DualLwrRun(metrics=metrics, logs=logs, station=station)


__all__ = [
    "DualLwrRun",
    "DualLwrStation",
    "Push",
    "add_dual_lwr_scene",
    "make_dual_lwr_station",
    "simulate_dual_lwr",
    "solve_start_configuration",
]
