"""The station layer the robot scenarios build on: a typed :class:`Station`
and the small parts every station is made of.

A *station* is a built diagram around one policy: a MultibodyPlant (1 ms)
and SceneGraph with the robot, its tool and the scene; the robot's
controller; the learning stack
(:class:`~kinrefine.systems.refinement_stack.RefinementStack`, nu from the
wrench, eq 18); the operator
(:class:`~kinrefine.systems.human_operator.HumanOperator`); the
:class:`~kinrefine.systems.autonomous_drive.AutonomousDrive` that runs the
policy on its own; and the loggers a session reads.  A scenario's builder
(``make_panda_station``, ``make_grinding_station``, ``make_ur10_station``)
adds its scene and its own systems and wires them with these parts:

* :func:`add_wrench_stack`, :func:`add_operator`, :func:`add_drive`: the
  learning stack, the hand and the drive, at :data:`TIME_STEP`;
* :func:`connect_arm_controller`: an arm's state into its controller,
  the actuation back;
* :func:`add_guided_compliant_arm`: the compliant (Panda) robot guided by
  hand, those parts together: the builder both Panda stations share;
* :func:`connect_impedance_controller`: the compliant robot's
  :class:`~kinrefine.systems.fs_impedance.FsImpedanceController` between
  the plant and the stack, returning the measured pose ports of E;
* :func:`connect_drive`: the drive between what it reads and the stack;
* :func:`add_hand`: the operator's wrench applied to the tool;
* :func:`connect_by_name`: every input port of a system to the source of
  the same name;
* :func:`add_loggers`: a LogVectorOutput at :data:`TIME_STEP` per named
  port, and :func:`session_ports`, the ports every session logs;
* :func:`add_visualizer`: Meshcat, for a builder given ``meshcat``;
* :func:`operator_legs`: the hand's legs and their passes, with the
  idle leg of a station whose operator never takes hold;
* :func:`policy_start_pose` and :func:`solve_start_ik`: the pose a policy
  starts from, and joint angles that put a frame at a pose, nearest the
  robot's home configuration;
* :class:`StationRun` and :func:`start_station`: the station in a
  Simulator at its start configuration, with the contexts a session reads.

:mod:`kinrefine.diagrams.session` runs the guided session and the
autonomous runs on a :class:`StationRun`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import LogVectorOutput

from kinrefine.systems.autonomous_drive import AutonomousDrive
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.frenet_serret import frame_at_path_start
from kinrefine.systems.fs_impedance import FsImpedanceController
from kinrefine.systems.human_operator import HumanOperator, Leg, TargetPath
from kinrefine.systems.point_wrench_applier import PointWrenchApplier
from kinrefine.systems.refinement_stack import RefinementStack
from kinrefine.systems.rls_learner import RlsParams, displacement_gain

TIME_STEP = 1e-3
"""The plant's, the stack's, the operator's and the loggers' period [s]."""


@dataclass(kw_only=True)
class Station:
    """A built station: the diagram and handles to its systems and loggers.

    Attributes:
        diagram: the built Diagram.
        plant: its MultibodyPlant (finalized).
        robot: the robot's handles (``model_instance``, ``q_home``, ...).
        stack: the learning stack.
        operator: the hand.
        drive: the autonomous drive and its force guard.
        loggers: LogVectorOutput systems by name (``nu``, ``progress``, ...).
        pass_of_leg: the pass index of each of the operator's legs (-1: the
            velocity pass or the idle leg).
        target: the operator's intended path.
        dmp: the policy the stack started from.
        K_l: the learner's gain (6,).
        scene_graph: the plant's SceneGraph.
        controller: the robot's controller: the compliant Panda's impedance
            controller; the stiff UR10's joint loop (InverseDynamicsController,
            its differential IK and drive in the station's ``arm``).
        sensor: the wrist force/torque sensor (output ``F_S``), None where
            there is none.
        ports: named output ports of the station (``p_WT``,
            ``quaternion_WT``, ``V_WT``: E's measured pose and velocity).
    """

    diagram: object
    plant: object
    robot: object
    stack: RefinementStack
    operator: HumanOperator
    drive: AutonomousDrive
    loggers: dict
    pass_of_leg: list
    target: TargetPath
    dmp: CartesianDmp
    K_l: np.ndarray
    scene_graph: object = None
    controller: object = None
    sensor: object = None
    ports: dict = field(default_factory=dict)


def connect_by_name(builder, system, sources: dict) -> None:
    """Connect every input port of ``system`` to the output port of the same
    name in ``sources`` ({name: OutputPort}); ports without a source stay
    as they are."""
    for i in range(system.num_input_ports()):
        port = system.get_input_port(i)
        name = port.get_name()
        if name in sources:
            builder.Connect(sources[name], port)


def add_wrench_stack(
    builder, dmp: CartesianDmp, rls_params, *, displacement, phase_params, min_speed
) -> RefinementStack:
    """The fused learning stack on ``dmp`` with nu from the wrench (eq 18):
    ``displacement`` the learner's d (eq 21, 22 or 24), the Frenet-Serret
    frame holding below ``min_speed`` [m/s] of path speed at nu = 1."""
    return builder.AddSystem(
        RefinementStack(
            dmp,
            phase_mode="wrench",
            displacement=displacement,
            rls_params=rls_params,
            phase_params=phase_params,
            time_step=TIME_STEP,
            min_speed=min_speed,
            initial_frame=frame_at_path_start(dmp, min_speed=min_speed),
        )
    )


def add_operator(
    builder, target: TargetPath, legs, params, *, feel_tangent: bool = False
) -> HumanOperator:
    """The hand guiding E along ``target`` over ``legs``."""
    return builder.AddSystem(
        HumanOperator(
            target, legs, params, time_step=TIME_STEP, feel_tangent=feel_tangent
        )
    )


def add_drive(builder, phase_params, force_limit: float) -> AutonomousDrive:
    """The autonomous drive with its force guard at ``force_limit`` [N]."""
    return builder.AddSystem(
        AutonomousDrive(phase_params, force_limit=force_limit, time_step=TIME_STEP)
    )


def connect_arm_controller(builder, plant, model_instance, controller) -> None:
    """Close the loop of one arm: its state into ``controller``, the
    controller's actuation into the plant."""
    builder.Connect(
        plant.get_state_output_port(model_instance),
        controller.get_estimated_state_input_port(),
    )
    builder.Connect(
        controller.GetOutputPort("actuation"),
        plant.get_actuation_input_port(model_instance),
    )


def connect_impedance_controller(builder, plant, robot, controller, stack) -> dict:
    """Wire the Frenet-Serret impedance between the plant and the stack.

    The robot's state into the controller, its actuation into the plant, the
    stack's desired motion (p_WD, quaternion_WD, V_WD, A_WD) and frame R_WF
    into the controller.  Returns E's measured pose and velocity as the
    stack and the operator name them: {"p_WT", "quaternion_WT", "V_WT"}.
    """
    connect_arm_controller(builder, plant, robot.model_instance, controller)
    for name in ("p_WD", "quaternion_WD", "V_WD", "A_WD", "R_WF"):
        builder.Connect(stack.GetOutputPort(name), controller.GetInputPort(name))
    return {
        "p_WT": controller.GetOutputPort("p_WE"),
        "quaternion_WT": controller.GetOutputPort("quaternion_WE"),
        "V_WT": controller.GetOutputPort("V_WE"),
    }


def connect_drive(builder, drive, stack, *, wrench_T, quaternion_WT, F_S) -> None:
    """Wire the autonomous drive into the stack's wrench input.

    The drive reads ``wrench_T`` (what the phase law sees: the hand's
    wrench, or in variant (b) the sensor's at E), E's measured
    ``quaternion_WT``, the stack's tangent t_p and, for its force guard,
    ``F_S`` ([torque; force], the wrist sensor's layout); its F_T (that
    wrench with its virtual push added) drives the stack.
    """
    connect = builder.Connect
    connect(wrench_T, drive.GetInputPort("wrench_T"))
    connect(quaternion_WT, drive.GetInputPort("quaternion_WT"))
    connect(stack.GetOutputPort("t_p"), drive.GetInputPort("t_p"))
    connect(F_S, drive.GetInputPort("F_S"))
    connect(drive.GetOutputPort("F_T"), stack.GetInputPort("F_T"))


class GuidedArm(NamedTuple):
    """What :func:`add_guided_compliant_arm` added and wired (unpack it in
    this order).

    Attributes:
        controller: the arm's FsImpedanceController.
        stack: the learning stack (its ``p_WT``, ``quaternion_WT`` and
            ``F_T`` inputs left to the caller).
        operator: the hand, reading E's measured motion and the progress.
        drive: the autonomous drive (its inputs left to the caller,
            :func:`connect_drive`).
        ports: E's measured pose and velocity, {"p_WT", "quaternion_WT",
            "V_WT"} (the Station's ``ports``).
        K_l: the learner's gain (6,).

    Its fields are the :class:`Station`'s of the same names
    (``build_station(..., **arm._asdict())``).
    """

    controller: FsImpedanceController
    stack: RefinementStack
    operator: HumanOperator
    drive: AutonomousDrive
    ports: dict
    K_l: np.ndarray


def add_guided_compliant_arm(
    builder,
    plant,
    robot,
    dmp: CartesianDmp,
    scenario,
    *,
    frame_E,
    gains,
    min_speed: float,
    target: TargetPath,
    legs,
    hand_body,
    p_BQ,
    feel_tangent: bool = False,
) -> GuidedArm:
    """The compliant (Panda) robot guided by hand: the builder both Panda
    stations share.

    Adds the :class:`~kinrefine.systems.fs_impedance.FsImpedanceController`
    at ``frame_E`` with ``gains`` (:func:`connect_impedance_controller`), the
    wrench stack on ``dmp`` (:func:`add_wrench_stack`; K_l of eq 21 at the
    scenario's kappa, its ``displacement``, ``gamma``, ``regressor`` and
    ``phase_controller``), the operator with the scenario's ``operator``
    parameters over ``legs`` along ``target`` (:func:`add_operator`; it
    reads E's measured motion and the stack's progress, and with
    ``feel_tangent`` its t_p), its wrench on ``hand_body`` at p_BQ
    (:func:`add_hand`) and the drive with its guard at the scenario's
    ``force_limit_N`` (:func:`add_drive`).  What the stations do
    differently (what the stack measures, what the guard watches) is left
    to the caller.
    """
    controller = builder.AddSystem(
        FsImpedanceController(plant, robot.model_instance, frame_E, gains)
    )
    K_l = displacement_gain(dmp.gains, scenario.learning_fraction)
    stack = add_wrench_stack(
        builder,
        dmp,
        RlsParams(K_l=tuple(K_l), gamma=scenario.gamma, regressor=scenario.regressor),
        displacement=scenario.displacement,
        phase_params=scenario.phase_controller,
        min_speed=min_speed,
    )
    operator = add_operator(
        builder, target, legs, scenario.operator, feel_tangent=feel_tangent
    )
    drive = add_drive(builder, scenario.phase_controller, scenario.force_limit_N)
    add_hand(builder, plant, operator, hand_body, p_BQ)
    measured = connect_impedance_controller(builder, plant, robot, controller, stack)
    connect_by_name(builder, operator, measured)
    builder.Connect(stack.GetOutputPort("progress"), operator.GetInputPort("progress"))
    if feel_tangent:
        builder.Connect(stack.GetOutputPort("t_p"), operator.GetInputPort("t_p"))
    return GuidedArm(controller, stack, operator, drive, measured, K_l)


def build_station(station_class, builder, scene: dict, meshcat=None, **fields):
    """Draw the scene in ``meshcat`` (None: no drawing), build the diagram
    and return it as ``station_class`` (a :class:`Station`), its ``plant``,
    ``scene_graph`` and ``robot`` taken from ``scene`` and everything else
    from ``fields``."""
    add_visualizer(builder, scene["scene_graph"], meshcat)
    return station_class(
        diagram=builder.Build(),
        plant=scene["plant"],
        scene_graph=scene["scene_graph"],
        robot=scene["robot"],
        **fields,
    )


def add_hand(builder, plant, operator, body, p_BQ) -> PointWrenchApplier:
    """The operator's ``wrench_W`` applied to ``body`` at its point Q
    (p_BQ, in the body's frame [m]): the hand holding the tool."""
    applier = builder.AddSystem(PointWrenchApplier(body.index(), p_BQ))
    builder.Connect(operator.GetOutputPort("wrench_W"), applier.get_input_port())
    builder.Connect(
        applier.get_output_port(), plant.get_applied_spatial_force_input_port()
    )
    return applier


def add_loggers(builder, ports: dict) -> dict:
    """A LogVectorOutput at :data:`TIME_STEP` for each of ``ports``
    ({name: OutputPort}); returns {name: logger}."""
    return {
        name: LogVectorOutput(port, builder, publish_period=TIME_STEP)
        for name, port in ports.items()
    }


def session_ports(stack, operator) -> dict:
    """The ports every station logs for its session and replay: the hand's
    wrench (``hand``), the stack's ``nu``, ``progress``, CDMP state
    (``cdmp``), the operator's ``leg`` and the Frenet-Serret frame
    (``frame``, for the replay's triad)."""
    return {
        "hand": operator.GetOutputPort("wrench_W"),
        "nu": stack.GetOutputPort("nu"),
        "progress": stack.GetOutputPort("progress"),
        "cdmp": stack.GetOutputPort("cdmp_state"),
        "leg": operator.GetOutputPort("leg"),
        "frame": stack.GetOutputPort("R_WF"),
    }


def add_visualizer(builder, scene_graph, meshcat=None) -> None:
    """A MeshcatVisualizer of ``scene_graph`` in ``meshcat``; nothing if
    ``meshcat`` is None (a station's builders all take ``meshcat=None``)."""
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer

        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)


def operator_legs(legs: list, pass_of_leg: list, velocity=None):
    """The operator's legs with the velocity pass and the idle leg added.

    ``velocity``, if given, is the velocity pass as (withdrawal, forward):
    two legs appended with pass -1 (K_l = 0 from the withdrawal on).  With
    no legs at all the operator gets one idle leg (a replay station, whose
    operator never takes hold).  Returns (legs, pass_of_leg).
    """
    legs, pass_of_leg = list(legs), list(pass_of_leg)
    if velocity is not None:
        legs.extend(velocity)
        pass_of_leg.extend((-1, -1))
    if not legs:
        legs.append(Leg(to=1.0, speed=0.2))
        pass_of_leg.append(-1)
    return legs, pass_of_leg


IK_POSITION_TOLERANCE_M = 1e-6
IK_ORIENTATION_TOLERANCE_RAD = 1e-5


def policy_start_pose(dmp: CartesianDmp) -> RigidTransform:
    """X_WE, the pose the policy starts from (its initial state)."""
    x0 = dmp.initial_state()
    return RigidTransform(Quaternion(x0[6:10] / np.linalg.norm(x0[6:10])), x0[0:3])


def solve_start_ik(
    plant, plant_context, frame_E, X_WE: RigidTransform, robot, robot_name: str
) -> np.ndarray:
    """Joint angles with ``frame_E`` at ``X_WE``, the nearest to
    ``robot.q_home`` (IK from q_home); ValueError naming ``robot_name`` if
    the pose is out of reach."""
    ik = InverseKinematics(plant, plant_context)
    p_WE = X_WE.translation()
    ik.AddPositionConstraint(
        frame_E,
        np.zeros(3),
        plant.world_frame(),
        p_WE - IK_POSITION_TOLERANCE_M,
        p_WE + IK_POSITION_TOLERANCE_M,
    )
    ik.AddOrientationConstraint(
        frame_E,
        RotationMatrix(),
        plant.world_frame(),
        X_WE.rotation(),
        IK_ORIENTATION_TOLERANCE_RAD,
    )
    program = ik.get_mutable_prog()
    program.AddQuadraticErrorCost(np.eye(robot.num_positions), robot.q_home, ik.q())
    program.SetInitialGuess(ik.q(), robot.q_home)
    result = Solve(program)
    if not result.is_success():
        raise ValueError(f"the policy's start pose is out of the {robot_name}'s reach")
    return result.GetSolution(ik.q())


@dataclass
class StationRun:
    """A station in a Simulator, with its contexts (``controller_context``
    None for a station without a ``controller``)."""

    station: object
    simulator: Simulator
    root: object
    stack_context: object
    operator_context: object
    drive_context: object
    controller_context: object = None

    @property
    def time(self) -> float:
        return self.root.get_time()

    def progress(self) -> float:
        port = self.station.stack.GetOutputPort("progress")
        return float(port.Eval(self.stack_context)[0])

    def tripped(self) -> bool:
        port = self.station.drive.GetOutputPort("tripped")
        return bool(port.Eval(self.drive_context)[0] > 0.5)

    def leg(self) -> int:
        port = self.station.operator.GetOutputPort("leg")
        return int(port.Eval(self.operator_context)[0])


def start_station(
    station,
    start_configuration: Callable[[object, object], np.ndarray],
    *,
    operator_holds: bool = False,
) -> StationRun:
    """The station in a fresh Simulator at ``start_configuration(station,
    plant_context)``, the operator holding the tool at progress 0 or not,
    initialized."""
    simulator = Simulator(station.diagram)
    root = simulator.get_mutable_context()
    plant_context = station.plant.GetMyMutableContextFromRoot(root)
    q0 = start_configuration(station, plant_context)
    station.robot.SetPositions(station.plant, plant_context, q0)
    controller = getattr(station, "controller", None)
    run = StationRun(
        station=station,
        simulator=simulator,
        root=root,
        stack_context=station.stack.GetMyMutableContextFromRoot(root),
        operator_context=station.operator.GetMyMutableContextFromRoot(root),
        drive_context=station.drive.GetMyMutableContextFromRoot(root),
        controller_context=(
            None if controller is None else controller.GetMyMutableContextFromRoot(root)
        ),
    )
    if operator_holds:
        station.operator.TakeHold(run.operator_context, 0.0)
    else:
        station.operator.LetGo(run.operator_context)
    simulator.Initialize()
    return run


__all__ = [
    "TIME_STEP",
    "GuidedArm",
    "Station",
    "StationRun",
    "add_drive",
    "add_guided_compliant_arm",
    "add_hand",
    "add_loggers",
    "add_operator",
    "add_visualizer",
    "add_wrench_stack",
    "build_station",
    "connect_arm_controller",
    "connect_by_name",
    "connect_drive",
    "connect_impedance_controller",
    "operator_legs",
    "policy_start_pose",
    "session_ports",
    "solve_start_ik",
    "start_station",
]
