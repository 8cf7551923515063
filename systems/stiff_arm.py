"""A stiff, position-controlled arm: the UR10 of the paper's variant (b).

The UR10 takes joint position (or velocity) commands; its joint servo is
proprietary.  This module models what the refinement needs from it: a
Cartesian pose command at 1 kHz turned into joint references, a stiff joint
position loop that holds them against gravity and the operator's push, and
the wrist force/torque sensor that reads the push.  The operator cannot
move a stiff arm, so the learner is driven by the measured wrench (d' of
eq (22)), and the environment's stiffness enters the learning loop gain.

Chain (all C++ but the two pose adapters and the sensor)::

    p_WD, quaternion_WD -> X_WD -> DifferentialInverseKinematicsIntegrator
        -> q_d -> [q_d; 0] -> InverseDynamicsController -> Saturation -> plant
    plant body poses -> TcpPose -> p_WT, quaternion_WT
    plant reaction forces -> WristForceTorqueSensor -> F_S

The decisions where the paper is silent: ``docs/method.md``, section
"Decisions where the paper is silent", the stiff arm.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsIntegrator,
    DifferentialInverseKinematicsParameters,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import MatrixGain, Saturation

from kinrefine.models.robot_model import RobotModel
from kinrefine.models.tools import Tool, add_tool
from kinrefine.models.ur10 import add_ur10
from kinrefine.models.validation import as_array, positive_finite
from kinrefine.systems.ft_sensor import FtSensorOptions, WristForceTorqueSensor

BANDWIDTH_PER_NATURAL_FREQUENCY = math.sqrt(math.sqrt(2.0) - 1.0)
"""-3 dB frequency of wn^2 / (s + wn)^2 over wn (0.6436)."""

RISE_TIME_TIMES_NATURAL_FREQUENCY = 3.3579
"""10-90 % rise time of wn^2 / (s + wn)^2 times wn: 1 - e^-x (1 + x) is 0.1
at x = 0.5318 and 0.9 at x = 3.8897."""

UR10_REFLECTED_INERTIA = (1.0, 1.0, 0.5, 0.2, 0.2, 0.2)
"""Estimated reflected drive inertia per UR10 joint [kg m^2], base to wrist
3 (see the module docstring: an estimate, not an identified value)."""


DEFAULT_FT_SENSOR = FtSensorOptions(gravity_compensation=True)
"""The wrist sensor of the UR10 set-up: ideal, 1 kHz, tool load compensated."""


def natural_frequency(bandwidth_hz: float) -> float:
    """wn [rad/s] of the critically damped loop whose -3 dB point is at
    ``bandwidth_hz``."""
    return 2.0 * math.pi * bandwidth_hz / BANDWIDTH_PER_NATURAL_FREQUENCY


def critically_damped_gains(bandwidth_hz: float) -> tuple:
    """(Kp [1/s^2], Kd [1/s]) = (wn^2, 2 wn) for ``bandwidth_hz`` [Hz]."""
    wn = natural_frequency(positive_finite("bandwidth_hz", bandwidth_hz))
    return wn * wn, 2.0 * wn


def tcp_compliance(plant: MultibodyPlant, plant_context, frame_E, kp) -> np.ndarray:
    """Static translational compliance at E, J M^-1 J^T / Kp (3, 3) [m/N].

    The displacement of E (world frame) per force at E, for the
    inverse-dynamics loop with position gain ``kp`` (scalar [1/s^2]) at the
    configuration in ``plant_context``; M includes the actuators' reflected
    inertia.  Valid for a plant whose positions are the arm's only (the
    controller plant).
    """
    J = plant.CalcJacobianTranslationalVelocity(
        plant_context,
        JacobianWrtVariable.kV,
        frame_E,
        np.zeros(3),
        plant.world_frame(),
        plant.world_frame(),
    )
    M = plant.CalcMassMatrix(plant_context)
    return J @ np.linalg.solve(M, J.T) / kp


@dataclass(frozen=True)
class StiffArmParams:
    """Inner loop, differential IK and sensor of a stiff position-controlled arm.

    Attributes:
        bandwidth_hz: -3 dB frequency of every joint's position loop
            q / q_d = wn^2 / (s + wn)^2 [Hz]; sets Kp = wn^2, Kd = 2 wn.
        reflected_inertia: (n,) drive inertia added to each joint [kg m^2],
            set on the plant's and the controller plant's actuators; None
            keeps the plant's actuators as they are (and copies them).
        velocity_limit_fraction: fraction (0, 1] of the arm's joint speed
            limits the differential IK may command [-].
        position_lower, position_upper: (n,) joint limits for the
            differential IK [rad]; None for the arm's own.  Must lie within
            the arm's limits.
        ft_sensor: options of the wrist F/T sensor on the tool's weld; None
            for no sensor.
    """

    bandwidth_hz: float = 20.0
    reflected_inertia: tuple | None = UR10_REFLECTED_INERTIA
    velocity_limit_fraction: float = 1.0
    position_lower: tuple | None = None
    position_upper: tuple | None = None
    ft_sensor: FtSensorOptions | None = DEFAULT_FT_SENSOR

    def __post_init__(self):
        positive_finite("bandwidth_hz", self.bandwidth_hz)
        fraction = positive_finite(
            "velocity_limit_fraction", self.velocity_limit_fraction
        )
        if fraction > 1.0:
            raise ValueError(
                f"velocity_limit_fraction must be in (0, 1], got {fraction!r}"
            )
        if self.reflected_inertia is not None:
            inertia = as_array("reflected_inertia", self.reflected_inertia, (None,))
            if np.any(inertia < 0.0):
                raise ValueError(
                    "reflected_inertia must be >= 0 [kg m^2], got "
                    f"{self.reflected_inertia!r}"
                )
            object.__setattr__(self, "reflected_inertia", tuple(inertia.tolist()))
        for name in ("position_lower", "position_upper"):
            value = getattr(self, name)
            if value is not None:
                array = as_array(name, value, (None,))
                object.__setattr__(self, name, tuple(array.tolist()))
        if self.ft_sensor is not None and not isinstance(
            self.ft_sensor, FtSensorOptions
        ):
            raise ValueError(
                "ft_sensor must be FtSensorOptions or None, got "
                f"{type(self.ft_sensor).__name__}"
            )

    def gains(self) -> tuple:
        """(Kp [1/s^2], Kd [1/s]), the same for every joint."""
        return critically_damped_gains(self.bandwidth_hz)

    def natural_frequency(self) -> float:
        """wn [rad/s]."""
        return natural_frequency(self.bandwidth_hz)


class DesiredPose(LeafSystem):
    """Packs the desired position and quaternion into a RigidTransform.

    .. pydrake_system::

        name: DesiredPose
        input_ports:
        - p_WD
        - quaternion_WD
        output_ports:
        - X_WD

    Ports:
        p_WD: desired position of the TCP (3,) [m].
        quaternion_WD: desired orientation (4,) (w, x, y, z); normalised
            here, so a CDMP's small integration drift off the unit sphere
            is harmless.
        X_WD: the pose (abstract RigidTransform).

    Raises (at evaluation):
        ValueError: non-finite position or quaternion, or a quaternion of
            norm < 0.5: a stiff arm must not be sent anywhere on a faulty
            command, and there is no safe pose to substitute.
    """

    def __init__(self):
        super().__init__()
        self._p = self.DeclareVectorInputPort("p_WD", 3)
        self._q = self.DeclareVectorInputPort("quaternion_WD", 4)
        self.DeclareAbstractOutputPort(
            "X_WD", lambda: AbstractValue.Make(RigidTransform()), self._calc
        )

    def _calc(self, context, output):
        p = self._p.Eval(context)
        q = self._q.Eval(context)
        norm = math.sqrt(q @ q)
        # One finiteness test for all seven numbers (a NaN or inf anywhere
        # makes the sum non-finite): this runs every tick.
        if not (math.isfinite(norm + p.sum()) and norm >= 0.5):
            raise ValueError(
                f"desired TCP pose must be finite with a unit quaternion; got "
                f"p_WD = {p!r}, quaternion_WD = {q!r} at t = {context.get_time()}"
            )
        output.set_value(RigidTransform(Quaternion(q / norm), p))


class TcpPose(LeafSystem):
    """The measured pose of a frame fixed to a body, from the plant's poses.

    T is the measured tool-centre point E: X_WT = X_WB X_BE.

    .. pydrake_system::

        name: TcpPose
        input_ports:
        - body_poses
        output_ports:
        - p_WT
        - quaternion_WT

    Ports:
        body_poses: the plant's body poses (list of RigidTransform by body
            index).
        p_WT: position (3,) [m].
        quaternion_WT: orientation (4,) (w, x, y, z), Drake's canonical sign
            (w >= 0); consumers take the short way (double cover).
    """

    def __init__(self, body_index, X_BE: RigidTransform):
        super().__init__()
        self._body = int(body_index)
        self._X_BE = RigidTransform(X_BE)
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self.DeclareVectorOutputPort("p_WT", 3, self._calc_p)
        self.DeclareVectorOutputPort("quaternion_WT", 4, self._calc_q)

    def _X_WT(self, context) -> RigidTransform:
        return self._poses.Eval(context)[self._body] @ self._X_BE

    def _calc_p(self, context, output):
        output.SetFromVector(self._X_WT(context).translation())

    def _calc_q(self, context, output):
        output.SetFromVector(self._X_WT(context).rotation().ToQuaternion().wxyz())


@dataclass(frozen=True, eq=False)
class StiffArmHandles:
    """What :func:`make_stiff_arm` added, and the ports to wire.

    Attributes:
        params: the parameters used.
        kp, kd: the joint gains [1/s^2], [1/s].
        controller_plant: the controller's own plant (arm + tool, continuous,
            finalised).  Keep the handles alive as long as the diagram: the
            controller and the IK refer to it.
        controller_robot, controller_tool: the arm and tool in it.
        desired_pose: :class:`DesiredPose` (inputs p_WD, quaternion_WD).
        diff_ik: the DifferentialInverseKinematicsIntegrator (output
            ``joint_positions``, q_d).
        reference: MatrixGain q_d -> [q_d; 0].
        controller: the InverseDynamicsController.
        saturation: Saturation at the effort limits (output: the applied
            joint torques).
        tcp_pose: :class:`TcpPose` (outputs p_WT, quaternion_WT).
        ft_sensor: the WristForceTorqueSensor (output F_S), or None.
    """

    params: StiffArmParams
    kp: float
    kd: float
    controller_plant: MultibodyPlant
    controller_robot: RobotModel
    controller_tool: Tool
    desired_pose: DesiredPose
    diff_ik: DifferentialInverseKinematicsIntegrator
    reference: MatrixGain
    controller: InverseDynamicsController
    saturation: Saturation
    tcp_pose: TcpPose
    ft_sensor: WristForceTorqueSensor | None

    def p_WD_input(self):
        return self.desired_pose.GetInputPort("p_WD")

    def quaternion_WD_input(self):
        return self.desired_pose.GetInputPort("quaternion_WD")

    def p_WT_output(self):
        return self.tcp_pose.GetOutputPort("p_WT")

    def quaternion_WT_output(self):
        return self.tcp_pose.GetOutputPort("quaternion_WT")

    def q_d_output(self):
        return self.diff_ik.GetOutputPort("joint_positions")

    def torque_output(self):
        return self.saturation.get_output_port()

    def F_S_output(self):
        if self.ft_sensor is None:
            raise ValueError("the stiff arm was built without an F/T sensor")
        return self.ft_sensor.GetOutputPort("F_S")


def set_reflected_inertia(plant: MultibodyPlant, robot: RobotModel, inertia) -> None:
    """Give ``robot``'s actuators in ``plant`` the drives' joint-side inertia
    [kg m^2], one value per joint, as their default rotor inertia at gear
    ratio 1 (the value is already reflected to the joint); contexts created
    afterwards use it."""
    actuators = _arm_actuators(plant, robot)
    if len(inertia) != len(actuators):
        raise ValueError(
            f"reflected_inertia must have one value per joint ({len(actuators)}), "
            f"got {len(inertia)}"
        )
    for actuator, value in zip(actuators, inertia):
        actuator.set_default_rotor_inertia(value)
        actuator.set_default_gear_ratio(1.0)


def _arm_actuators(plant: MultibodyPlant, robot: RobotModel) -> list:
    return [
        plant.get_joint_actuator(i)
        for i in plant.GetJointActuatorIndices(robot.model_instance)
    ]


def make_controller_plant(
    plant: MultibodyPlant,
    robot: RobotModel,
    tool: Tool,
    *,
    add_robot: Callable = add_ur10,
) -> tuple:
    """A continuous plant of the arm and its tool only, for the controller.

    The arm is loaded again with ``add_robot`` at the base pose it has in
    ``plant``, the tool with :func:`add_tool` of the same kind (same mass
    and inertia), the actuators' rotor inertia and gear ratio are copied,
    and gravity is the plant's.

    Returns:
        (controller_plant, controller_robot, controller_tool), finalised.

    Raises:
        ValueError: the copy's joints or actuators differ from the arm's.
    """
    X_WB = robot.base_frame.CalcPoseInWorld(plant.CreateDefaultContext())
    controller_plant = MultibodyPlant(0.0)
    controller_robot = add_robot(controller_plant, X_WB=X_WB, name=robot.name)
    controller_tool = add_tool(
        controller_plant, controller_robot, tool.kind, name=tool.body.name()
    )
    controller_plant.mutable_gravity_field().set_gravity_vector(
        plant.gravity_field().gravity_vector()
    )
    controller_plant.Finalize()
    names = (
        plant.GetPositionNames(robot.model_instance, add_model_instance_prefix=False),
        plant.GetActuatorNames(robot.model_instance, add_model_instance_prefix=False),
    )
    copied = (
        controller_plant.GetPositionNames(add_model_instance_prefix=False),
        controller_plant.GetActuatorNames(add_model_instance_prefix=False),
    )
    if names != copied:
        raise ValueError(
            f"the controller's copy of {robot.name!r} has positions/actuators "
            f"{copied}, the plant's arm {names}: pass the add_robot that loaded it"
        )
    for source, target in zip(
        _arm_actuators(plant, robot), _arm_actuators(controller_plant, controller_robot)
    ):
        target.set_default_rotor_inertia(source.default_rotor_inertia())
        target.set_default_gear_ratio(source.default_gear_ratio())
    return controller_plant, controller_robot, controller_tool


def _limits(name, override, own, lower_is_min) -> np.ndarray:
    if override is None:
        return np.array(own)
    values = as_array(name, override, (own.size,))
    outside = values < own if lower_is_min else values > own
    if np.any(outside):
        i = int(np.flatnonzero(outside)[0])
        raise ValueError(
            f"{name}[{i}] = {values[i]!r} rad is outside the arm's limit {own[i]!r}"
        )
    return values


def make_stiff_arm(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    robot: RobotModel,
    tool: Tool,
    params: StiffArmParams = StiffArmParams(),
    *,
    add_robot: Callable = add_ur10,
) -> StiffArmHandles:
    """Add the differential IK, the joint servo and the sensors of a stiff arm.

    ``plant`` (in ``builder``, finalised, discrete) holds ``robot`` with
    ``tool``; this connects the arm's actuation input and leaves the desired
    pose inputs (``handles.p_WD_input()``, ``quaternion_WD_input()``) for the
    caller.  With ``params.reflected_inertia`` set, the arm's actuators'
    default rotor inertia is set on ``plant`` (contexts created afterwards
    carry it).  The IK's reference q_d starts at the measured q when the
    Simulator initialises (its ``robot_state`` input is connected).

    Args:
        builder: the builder holding ``plant``.
        plant: the simulated plant (time step = the control period).
        robot: the arm, e.g. from :func:`kinrefine.models.ur10.add_ur10`.
        tool: the tool on its flange, from :func:`add_tool`.
        params: gains, limits and sensor options.
        add_robot: the loader of ``robot``, to build the controller's copy.

    Raises:
        ValueError: the plant is not finalised or not discrete, the arm or
            tool is not in it, or a parameter does not fit the arm.
    """
    if not plant.is_finalized():
        raise ValueError("plant must be finalised before make_stiff_arm")
    time_step = plant.time_step()
    if not time_step > 0.0:
        raise ValueError(
            "plant must be discrete (time_step > 0): its time step is the "
            f"control period; got {time_step!r}"
        )
    if robot.flange_frame.GetParentPlant() is not plant:
        raise ValueError(f"robot {robot.name!r} is not in this plant")
    if tool.body.GetParentPlant() is not plant:
        raise ValueError(f"tool {tool.body.name()!r} is not in this plant")
    n = robot.num_positions
    if params.reflected_inertia is not None:
        set_reflected_inertia(plant, robot, params.reflected_inertia)
    lower = _limits("position_lower", params.position_lower, robot.position_lower, True)
    upper = _limits(
        "position_upper", params.position_upper, robot.position_upper, False
    )
    if np.any(lower >= upper):
        raise ValueError(f"position_lower {lower} must be below position_upper {upper}")

    controller_plant, controller_robot, controller_tool = make_controller_plant(
        plant, robot, tool, add_robot=add_robot
    )
    prefix = robot.name
    arm_state = plant.get_state_output_port(robot.model_instance)

    desired_pose = builder.AddNamedSystem(f"{prefix}_desired_pose", DesiredPose())
    ik_params = DifferentialInverseKinematicsParameters(n, n)
    ik_params.set_time_step(time_step)
    ik_params.set_nominal_joint_position(np.array(robot.q_home))
    ik_params.set_joint_position_limits((lower, upper))
    speed = params.velocity_limit_fraction * np.array(robot.velocity_limits)
    ik_params.set_joint_velocity_limits((-speed, speed))
    diff_ik = builder.AddNamedSystem(
        f"{prefix}_diff_ik",
        DifferentialInverseKinematicsIntegrator(
            controller_plant, controller_tool.frame_E, time_step, ik_params
        ),
    )
    builder.Connect(
        desired_pose.GetOutputPort("X_WD"), diff_ik.GetInputPort("X_AE_desired")
    )
    builder.Connect(arm_state, diff_ik.GetInputPort("robot_state"))

    reference = builder.AddNamedSystem(
        f"{prefix}_reference", MatrixGain(np.vstack((np.eye(n), np.zeros((n, n)))))
    )
    builder.Connect(
        diff_ik.GetOutputPort("joint_positions"), reference.get_input_port()
    )

    kp, kd = params.gains()
    controller = builder.AddNamedSystem(
        f"{prefix}_inverse_dynamics",
        InverseDynamicsController(
            controller_plant,
            kp=np.full(n, kp),
            ki=np.zeros(n),
            kd=np.full(n, kd),
            has_reference_acceleration=False,
        ),
    )
    builder.Connect(arm_state, controller.get_input_port_estimated_state())
    builder.Connect(
        reference.get_output_port(), controller.get_input_port_desired_state()
    )
    effort = np.array(robot.effort_limits)
    saturation = builder.AddNamedSystem(
        f"{prefix}_torque_limits", Saturation(min_value=-effort, max_value=effort)
    )
    builder.Connect(controller.get_output_port_control(), saturation.get_input_port())
    builder.Connect(
        saturation.get_output_port(),
        plant.get_actuation_input_port(robot.model_instance),
    )

    tcp_pose = builder.AddNamedSystem(
        f"{prefix}_tcp_pose",
        TcpPose(tool.body.index(), tool.frame_E.GetFixedPoseInBodyFrame()),
    )
    builder.Connect(
        plant.get_body_poses_output_port(), tcp_pose.GetInputPort("body_poses")
    )

    ft_sensor = None
    if params.ft_sensor is not None:
        ft_sensor = builder.AddNamedSystem(
            f"{prefix}_ft_sensor",
            WristForceTorqueSensor.ForTool(
                tool, params.ft_sensor, gravity_W=plant.gravity_field().gravity_vector()
            ),
        )
        builder.Connect(
            plant.get_reaction_forces_output_port(),
            ft_sensor.GetInputPort("reaction_forces"),
        )
        if params.ft_sensor.gravity_compensation:
            builder.Connect(
                plant.get_body_poses_output_port(), ft_sensor.GetInputPort("body_poses")
            )

    return StiffArmHandles(
        params=params,
        kp=kp,
        kd=kd,
        controller_plant=controller_plant,
        controller_robot=controller_robot,
        controller_tool=controller_tool,
        desired_pose=desired_pose,
        diff_ik=diff_ik,
        reference=reference,
        controller=controller,
        saturation=saturation,
        tcp_pose=tcp_pose,
        ft_sensor=ft_sensor,
    )
