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
(the ``dual-lwr-poles`` scenario, below).

The ``dual-lwr-poles`` scenario (:func:`run_dual_lwr_poles`,
``kinrefine simulate dual-lwr-poles --out DIR``): the stored absolute
policy is the carry demonstration (:func:`carry_demonstration`, the pair
assembled but for the 30 mm gap); the operator wants the carry to pass an
obstacle and refines the absolute path in passes back and forth by guiding
the pole tip (tool 1) by the hand; arm 2 follows through the relative
coordinates, and the relative pose (the pole tip 30 mm before the socket,
on its axis) is held within the socket's tolerance throughout.  Its
parameters (:class:`DualLwrPolesScenario`, the station's
:class:`DualLwrScenario` nested) read from a scenario file
(``models/scenarios/dual_lwr_poles.yaml``, ``kinrefine simulate --scenario
dual_lwr_poles``); ``--replay`` draws both arms, the poles, the socket and
the absolute paths in Meshcat (:mod:`kinrefine.analysis.replay`, from the
``q`` and ``frame`` logs and :func:`add_dual_lwr_scene`).

Decisions, findings and the ``metrics.json`` keys:
``docs/experiments/dual-lwr-poles.md``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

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

from kinrefine.diagrams.methods import check_method, method_metrics, with_method
from kinrefine.diagrams.pass_plan import LegProgress
from kinrefine.diagrams.path_plots import draw_policy_paths, pass_policies
from kinrefine.diagrams.scenario_bounds import check_scenario_bounds
from kinrefine.diagrams.scenario_files import (
    check_choice,
    check_integer,
    check_number,
    check_passes,
    check_vector,
)
from kinrefine.diagrams.session import (
    GuidedSession,
    SessionResult,
    collect_logs,
    pass_metrics,
    scenario_dict,
    window_max,
    write_session_outputs,
)
from kinrefine.diagrams.station import add_visualizer, connect_arm_controller
from kinrefine.models.environments import add_pole_socket
from kinrefine.models.lwr4 import add_dual_lwr4
from kinrefine.models.quaternions import quat_exp, quat_multiply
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
from kinrefine.systems.free_body_impedance import ImpedanceGains
from kinrefine.systems.frenet_serret import frame_at_path_start
from kinrefine.systems.fs_impedance import FsImpedanceController
from kinrefine.systems.human_operator import (
    HumanOperator,
    Leg,
    OperatorParams,
    TargetPath,
)
from kinrefine.systems.phase_controller import PhaseControllerParams
from kinrefine.systems.point_wrench_applier import PointWrenchApplier
from kinrefine.systems.refinement_stack import RefinementStack
from kinrefine.systems.rls_learner import REGRESSORS, RlsParams, displacement_gain
from kinrefine.systems.tcp_signals import ContactForceOnBody

FS_MIN_SPEED = 0.01
"""Path speed at nu = 1 below which the Frenet-Serret frame holds [m/s]."""

LWR_GAINS = ImpedanceGains((500.0, 500.0, 500.0), (50.0, 50.0, 50.0))
"""The paper's bimanual set-up: equally compliant in all directions."""

PAPER_METHOD = {"regressor": "kernel", "learning_fraction": 0.25}
"""The keys ``method: paper`` sets on :class:`DualLwrPolesScenario`
(:mod:`kinrefine.diagrams.methods`): eq (25) as written (the kernel vector
x(s) of eq 10 as the regressor) and the kappa that worked best with it in
the scan of ``docs/experiments/paper-method.md``.  On either method the
displacement is the paper's d'' of eq (24), nu that of eq (23) and the arms
the paper's 500 N/m and 50 N m/rad (:data:`LWR_GAINS`); the relative
impedance stays: the paper's controller holds the relative coordinates
(ref [16]: "by moving one arm, the other moves in such a way that it
preserves the relative coordinates") and gives no stiffness for it, and
gamma, where the paper gives no number, stays the scenario's."""

SOCKET_DEPTH = 0.04
SOCKET_BOTTOM = 0.005


@dataclass
class DualLwrScenario:
    """The bimanual station's parameters.

    Attributes:
        spacing: distance between the two arms' mounts [m].
        start_position: the absolute frame's start position in W [m].
        gap: distance from the pole tip to the socket's mouth along the
            pole axis (the relative pose's z) [m].
        carry_offset: where the demonstrated carry takes the absolute
            frame, relative to the start, in W [m].
        carry_yaw_deg: its turn about the world z axis [deg].
        duration: of the absolute demonstration [s].
        num_kernels: N of both CDMPs.
        arm_gains: each arm's stiffness [N/m, N m/rad].
        relative_translational_stiffness: K_r [N/m] (module docstring).
        relative_rotational_stiffness: [N m/rad].
        clearance: the socket's radial clearance [m].
        learning_fraction: kappa of :func:`displacement_gain`.
        regressor, gamma: the learner's (``RlsParams``).
        phase_controller: eq (23)'s gains (defaults derived for 500 N/m).
        time_step: of the plant, the controllers and both CDMPs [s]
            (module docstring: the relative stiffness needs 0.5 ms).
        log_period: of the loggers [s]; None logs every ``time_step``.

    Readable from a scenario file (the ``station`` of a ``dual-lwr-poles``
    file, :mod:`kinrefine.diagrams.scenario_files`): the tuples are YAML
    lists; the validation's messages name the field.
    """

    spacing: float = 1.2
    start_position: tuple[float, float, float] = (0.5, 0.0, 0.5)
    gap: float = 0.03
    carry_offset: tuple[float, float, float] = (0.08, 0.0, -0.12)
    carry_yaw_deg: float = 10.0
    duration: float = 4.0
    num_kernels: int = 20
    arm_gains: ImpedanceGains = LWR_GAINS
    relative_translational_stiffness: float = 3e4
    relative_rotational_stiffness: tuple[float, float, float] = (1000.0, 1000.0, 20.0)
    time_step: float = 5e-4
    clearance: float = 0.5e-3
    learning_fraction: float = 0.5
    regressor: str = "filtered"
    gamma: float = 1.0
    phase_controller: PhaseControllerParams = field(
        default_factory=PhaseControllerParams
    )
    log_period: float | None = None

    def __post_init__(self):
        positive = {"low": 0.0, "low_open": True}
        for name in (
            "spacing",
            "gap",
            "duration",
            "relative_translational_stiffness",
            "time_step",
            "clearance",
            "gamma",
        ):
            check_number(name, getattr(self, name), **positive)
        self.start_position = check_vector("start_position", self.start_position)
        self.carry_offset = check_vector("carry_offset", self.carry_offset)
        check_number("carry_yaw_deg", self.carry_yaw_deg)
        check_integer("num_kernels", self.num_kernels, low=2)
        if not isinstance(self.arm_gains, ImpedanceGains):
            raise ValueError(
                f"arm_gains must be an ImpedanceGains, got {self.arm_gains!r}"
            )
        self.relative_rotational_stiffness = check_vector(
            "relative_rotational_stiffness",
            self.relative_rotational_stiffness,
            what="[across, across, about the pole axis] [N m/rad], positive",
            **positive,
        )
        check_number("learning_fraction", self.learning_fraction, low=0.0, high=1.0)
        check_choice("regressor", self.regressor, REGRESSORS)
        if self.log_period is not None:
            check_number("log_period", self.log_period, **positive)

    @property
    def relative_position_tolerance_m(self) -> float:
        """The radial clearance: farther off the axis, the tip misses."""
        return self.clearance

    @property
    def relative_angle_tolerance_rad(self) -> float:
        """clearance / depth: a larger tilt jams the pole in the bore."""
        return self.clearance / SOCKET_DEPTH


def start_orientation() -> np.ndarray:
    """q_WA at the start: z_A along -y_W (from arm 1 to arm 2), x_A = x_W."""
    return RotationMatrix.MakeXRotation(math.pi / 2).ToQuaternion().wxyz()


def _minimum_jerk(t, duration):
    sigma = np.clip(np.asarray(t) / duration, 0.0, 1.0)
    return sigma**3 * (10.0 - 15.0 * sigma + 6.0 * sigma**2)


def carry_demonstration(scenario: DualLwrScenario, rate_hz: float = 500.0):
    """The absolute pose of a demonstrated carry: (t, p (K, 3), q (K, 4)).

    The assembled pair moves by ``carry_offset`` on an arc bulging 3 cm
    sideways (so the path curves and its Frenet-Serret frame is defined)
    while it turns by ``carry_yaw_deg`` about the world z axis, minimum jerk,
    at rest at both ends.
    """
    t = np.arange(0.0, scenario.duration + 0.5 / rate_hz, 1.0 / rate_hz)
    sigma = _minimum_jerk(t, scenario.duration)
    start = np.asarray(scenario.start_position, dtype=float)
    p = start + sigma[:, None] * np.asarray(scenario.carry_offset, dtype=float)
    p[:, 1] += 0.03 * np.sin(np.pi * sigma)
    q0 = start_orientation()
    yaw = math.radians(scenario.carry_yaw_deg) * sigma
    q = np.array([quat_multiply(quat_exp((0.0, 0.0, 0.5 * a)), q0) for a in yaw])
    return t, p, q


def relative_pose(scenario: DualLwrScenario) -> tuple[np.ndarray, np.ndarray]:
    """X_12 pre-insertion: (p_r, q_r) = ((0, 0, gap), identity)."""
    return np.array((0.0, 0.0, scenario.gap)), np.array((1.0, 0.0, 0.0, 0.0))


def fit_policies(scenario: DualLwrScenario) -> tuple[CartesianDmp, CartesianDmp]:
    """(absolute CDMP, relative CDMP), both of the same duration."""
    t, p, q = carry_demonstration(scenario)
    absolute = CartesianDmp.fit(t, p, q, num_kernels=scenario.num_kernels)
    p_r, q_r = relative_pose(scenario)
    relative = CartesianDmp.fit(
        t,
        np.tile(p_r, (t.size, 1)),
        np.tile(q_r, (t.size, 1)),
        num_kernels=scenario.num_kernels,
    )
    return absolute, relative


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


# --------------------------------------------------------- dual-lwr-poles
ROLLOUT_STEP = 1e-3
"""Step of the kinematic rollouts that define and measure paths [s]
(:func:`~kinrefine.diagrams.session.policy_error` uses 1 ms)."""

OPERATOR_TIME_STEP = 1e-3
"""The hand's planning period [s]; its wrench follows the measured tool at
every plant step (it is an output of the inputs)."""


def _poles_station_default() -> DualLwrScenario:
    return DualLwrScenario(log_period=1e-3)


@dataclass
class DualLwrPolesScenario:
    """The ``dual-lwr-poles`` refinement session (module docstring).

    Attributes:
        station: the bimanual station (logged at 1 ms).
        obstacle_offset_m: how far the intended absolute path passes from
            the carry over the middle of the path [m], normal to the path
            in the vertical plane through it (up and forward).
        obstacle_centre, obstacle_width: where along the path (progress)
            the offset is, a C2 bump (zero beyond centre +- width / 2).
        held_arm: the tool the operator guides (1: the pole tip).
        passes: each pass a list of (target progress, speed [progress/s])
            legs; the first starts at progress 0.
        quick_passes: the shortened session (``quick=True``, tests/CI):
            over the obstacle and back, turning inside the path.
        learning_fraction, regressor, gamma: the absolute stack's learner
            (replace the station's; module docstring, "Learner").
        operator: the hand.
        operator_feels_tangent: the hand pushes along the stack's t_p and
            pulls across it (``HumanOperator(feel_tangent=True)``) instead
            of along the intended path's chord.
        max_session_time: simulated limit of the guided session [s].
        insertion_depth_m: how deep the pole tip enters the socket in the
            insertion after the session [m] (0: no insertion); the socket
            is 40 mm deep.
        insertion_duration_s: tau of the relative insertion policy [s].
        insertion_settle_s: simulated after it [s].
        insertion_force_limit_N: success needs the contact force below it.

    The scenario file ``models/scenarios/dual_lwr_poles.yaml`` spells out
    these defaults (:mod:`kinrefine.diagrams.scenario_files`; ``kinrefine
    simulate --scenario dual_lwr_poles``); the validation's messages name
    the field.  ``method``: "kinrefine" (these defaults) or "paper": the
    paper's method, each key of :data:`PAPER_METHOD` set where the scenario
    leaves it at these defaults (:mod:`kinrefine.diagrams.methods`).
    """

    station: DualLwrScenario = field(default_factory=_poles_station_default)
    obstacle_offset_m: float = 0.03
    obstacle_centre: float = 0.5
    obstacle_width: float = 0.6
    held_arm: int = 1
    passes: list[list[list[float]]] = field(
        default_factory=lambda: [[[1.0, 0.2]], [[0.0, 0.2]], [[1.0, 0.2]]]
    )
    quick_passes: list[list[list[float]]] = field(
        default_factory=lambda: [[[0.85, 0.2]], [[0.15, 0.2]]]
    )
    learning_fraction: float = 1.0
    regressor: str = "augmented"
    gamma: float = 3.0
    operator: OperatorParams = field(
        default_factory=lambda: OperatorParams(patience=1.0)
    )
    operator_feels_tangent: bool = True
    max_session_time: float = 60.0
    insertion_depth_m: float = 0.02
    insertion_duration_s: float = 2.0
    insertion_settle_s: float = 0.5
    insertion_force_limit_N: float = 20.0
    method: str = "kinrefine"

    def __post_init__(self):
        check_method(self.method)
        if not isinstance(self.station, DualLwrScenario):
            raise ValueError(f"station must be a DualLwrScenario, got {self.station!r}")
        if self.held_arm not in (1, 2):
            raise ValueError(f"held_arm must be 1 or 2, got {self.held_arm!r}")
        check_number("obstacle_offset_m", self.obstacle_offset_m)
        check_number("obstacle_centre", self.obstacle_centre, low=0.0, high=1.0)
        check_number("obstacle_width", self.obstacle_width, low=0.0, low_open=True)
        check_passes("passes", self.passes)
        check_passes("quick_passes", self.quick_passes)
        check_number("learning_fraction", self.learning_fraction, low=0.0, high=1.0)
        check_choice("regressor", self.regressor, REGRESSORS)
        for name in (
            "gamma",
            "max_session_time",
            "insertion_duration_s",
            "insertion_force_limit_N",
        ):
            check_number(name, getattr(self, name), low=0.0, low_open=True)
        check_number(
            "insertion_depth_m", self.insertion_depth_m, low=0.0, high=SOCKET_DEPTH
        )
        check_number("insertion_settle_s", self.insertion_settle_s, low=0.0)


def _bump(progress, centre, width):
    """C2 bump: 1 at ``centre``, 0 beyond ``width / 2`` on either side."""
    x = np.clip(np.abs(np.asarray(progress) - centre) / (0.5 * width), 0.0, 1.0)
    return (1.0 - x**2) ** 3


def intended_absolute_path(
    policy: CartesianDmp, scenario: DualLwrPolesScenario
) -> TargetPath:
    """The absolute path the operator wants: the carry, clear of an obstacle.

    The policy's path (forward rollout) displaced by ``obstacle_offset_m``
    times a bump in progress, normal to the path in the vertical plane
    through its tangent (the up vector made normal to the tangent); the
    orientation is the policy's.
    """
    base = TargetPath.from_rollout(policy.rollout(ROLLOUT_STEP, 1.0))
    tangent = np.gradient(base.p, base.progress, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    up = np.array((0.0, 0.0, 1.0))
    normal = up - (tangent @ up)[:, None] * tangent
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    weight = _bump(base.progress, scenario.obstacle_centre, scenario.obstacle_width)
    p = base.p + scenario.obstacle_offset_m * weight[:, None] * normal
    return TargetPath(progress=base.progress, p=p, q=base.q)


def held_tool_path(
    absolute: TargetPath, station: DualLwrScenario, arm: int
) -> TargetPath:
    """The held tool's intended path: the inverse map of the absolute one
    with the held relative pose (:func:`relative_pose`)."""
    p_r, q_r = relative_pose(station)
    p = np.empty_like(absolute.p)
    q = np.empty_like(absolute.q)
    for k in range(absolute.progress.size):
        p1, q1, p2, q2 = arm_poses(absolute.p[k], absolute.q[k], p_r, q_r)
        p[k], q[k] = (p1, q1) if arm == 1 else (p2, q2)
    return TargetPath(progress=absolute.progress, p=p, q=q)


def _pole_legs(passes):
    legs, pass_of_leg = [], []
    for index, legs_of_pass in enumerate(passes):
        for to, speed in legs_of_pass:
            legs.append(Leg(to=float(to), speed=float(speed)))
            pass_of_leg.append(index)
    if not legs:
        raise ValueError("the session needs at least one pass")
    return legs, pass_of_leg


@dataclass(kw_only=True)
class DualLwrPolesResult(SessionResult):
    """Everything a ``dual-lwr-poles`` session produced
    (:class:`~kinrefine.diagrams.session.SessionResult`): also the station
    and the insertion's logs."""

    station: DualLwrStation
    insertion_logs: dict | None = None


def relative_errors(logs) -> dict:
    """The relative pose error over the logs: arrays by name [m, rad].

    ``lateral`` |e_p| across the pole axis (x, y of frame 1), ``axial``
    |e_p,z|, ``position`` |e_p|, ``tilt`` |e_r| across the axis (the angle
    between the pole's and the socket's axes), ``angle`` |e_r|.
    """
    e = logs["relative_error"].data()
    return {
        "lateral": np.linalg.norm(e[3:5], axis=0),
        "axial": np.abs(e[5]),
        "position": np.linalg.norm(e[3:6], axis=0),
        "tilt": np.linalg.norm(e[0:2], axis=0),
        "angle": np.linalg.norm(e[0:3], axis=0),
    }


def _relative_metrics(times, errors, start, end, station: DualLwrScenario) -> dict:
    lateral = window_max(times, errors["lateral"], start, end)
    tilt = window_max(times, errors["tilt"], start, end)
    return {
        "relative_lateral_error_max_m": lateral,
        "relative_axial_error_max_m": window_max(times, errors["axial"], start, end),
        "relative_position_error_max_m": window_max(
            times, errors["position"], start, end
        ),
        "relative_tilt_error_max_rad": tilt,
        "relative_angle_error_max_rad": window_max(times, errors["angle"], start, end),
        "relative_within_tolerance": bool(
            lateral < station.relative_position_tolerance_m
            and tilt < station.relative_angle_tolerance_rad
        ),
    }


@dataclass
class PolesStation:
    """The ``dual-lwr-poles`` station of a session (:func:`make_poles_station`).

    Attributes:
        station: the :class:`DualLwrStation`, its operator holding the pole.
        station_scenario: the station's :class:`DualLwrScenario`, with the
            session's learner (kappa, regressor, gamma).
        policy: the absolute policy before refinement.
        target: the intended absolute path (:func:`intended_absolute_path`).
        pass_of_leg: the pass each of the operator's legs belongs to.
    """

    station: DualLwrStation
    station_scenario: DualLwrScenario
    policy: CartesianDmp
    target: TargetPath
    pass_of_leg: list


def poles_station_scenario(scenario: DualLwrPolesScenario) -> DualLwrScenario:
    """The session's station: ``scenario.station`` with its learner (kappa,
    regressor, gamma)."""
    scenario = with_method(scenario, PAPER_METHOD)
    return dataclasses.replace(
        scenario.station,
        learning_fraction=scenario.learning_fraction,
        regressor=scenario.regressor,
        gamma=scenario.gamma,
    )


def make_poles_station(scenario: DualLwrPolesScenario, passes) -> PolesStation:
    """The station :func:`run_dual_lwr_poles` runs, for the pass plan
    ``passes`` (``scenario.passes`` or ``quick_passes``); the benchmark
    builds its window from it too."""
    scenario = with_method(scenario, PAPER_METHOD)
    station_scenario = poles_station_scenario(scenario)
    policy, _ = fit_policies(station_scenario)
    target = intended_absolute_path(policy, scenario)
    legs, pass_of_leg = _pole_legs(passes)
    operator = HumanOperator(
        held_tool_path(target, station_scenario, scenario.held_arm),
        legs,
        scenario.operator,
        time_step=OPERATOR_TIME_STEP,
        feel_tangent=scenario.operator_feels_tangent,
    )
    station = make_dual_lwr_station(
        station_scenario,
        operator=operator,
        held_arm=scenario.held_arm,
        absolute_policy=policy,
    )
    return PolesStation(station, station_scenario, policy, target, pass_of_leg)


def run_dual_lwr_poles(
    scenario: DualLwrPolesScenario | None = None,
    out_dir=None,
    quick: bool = False,
    *,
    progress=None,
) -> DualLwrPolesResult:
    """Run the session: passes of kinesthetic refinement of the absolute path.

    Args:
        scenario: the session (defaults if None).
        out_dir: if given, :func:`write_outputs` writes there.
        quick: run ``quick_passes`` instead of ``passes`` (tests, CI).
        progress: if given, called every 50 ms of simulated session with the
            simulated time [s] and the estimated fraction of the session
            done (:class:`~kinrefine.diagrams.pass_plan.LegProgress`), e.g. a
            :class:`~kinrefine.analysis.progress.ProgressReporter`.
    """
    scenario = DualLwrPolesScenario() if scenario is None else scenario
    scenario = with_method(scenario, PAPER_METHOD)
    check_scenario_bounds(scenario, "dual-lwr-poles")
    wall_start = time.perf_counter()
    poles = make_poles_station(
        scenario, scenario.quick_passes if quick else scenario.passes
    )
    station, station_scenario = poles.station, poles.station_scenario
    policy, target, pass_of_leg = poles.policy, poles.target, poles.pass_of_leg
    operator = station.operator
    simulator = Simulator(station.diagram)
    root = simulator.get_mutable_context()
    station.plant.SetPositions(
        station.plant.GetMyMutableContextFromRoot(root), station.q0
    )
    stack_context = station.stack.GetMyContextFromRoot(root)
    operator_context = operator.GetMyContextFromRoot(root)
    simulator.Initialize()
    build_wall = time.perf_counter() - wall_start

    simulate_start = time.perf_counter()
    guided = GuidedSession(simulator, station.stack, stack_context, policy)
    watch = LegProgress(progress, operator.plan, scenario.operator.turn_pause)
    guided.run(
        lambda: watch(
            guided.time,
            int(operator.get_leg_output_port().Eval(operator_context)[0]),
        ),
        pass_of_leg,
        keep_going=lambda: guided.time < scenario.max_session_time,
        velocity_pass=False,
    )
    simulate_wall = time.perf_counter() - simulate_start
    snapshots, session_end, refined = guided.snapshots, guided.end, guided.refined
    metrics_start = time.perf_counter()
    logs = collect_logs(station.loggers, root)

    times = logs["relative_error"].sample_times()
    errors = relative_errors(logs)
    contact = np.linalg.norm(logs["contact"].data(), axis=0)
    hand = np.linalg.norm(logs["hand"].data()[3:6], axis=0)
    metrics = {
        "scenario": scenario_dict(scenario),
        **method_metrics(scenario, PAPER_METHOD),
        "quick": bool(quick),
        "tolerances": {
            "relative_lateral_m": station_scenario.relative_position_tolerance_m,
            "relative_tilt_rad": station_scenario.relative_angle_tolerance_rad,
        },
    }

    def between(index, previous, snapshot):
        end = snapshot["time"]
        duration = end - previous
        return {
            **_relative_metrics(times, errors, previous, end, station_scenario),
            "max_contact_force_N": window_max(times, contact, previous, end),
            "max_hand_force_N": window_max(times, hand, previous, end),
            "duration_s": duration,
            "realtime_factor": duration / snapshot["wall"],
        }

    metrics["passes"] = pass_metrics(snapshots, target, 0.0, between)
    session = _relative_metrics(times, errors, 0.0, session_end, station_scenario)
    session.update(
        {
            "max_contact_force_N": float(contact.max()),
            "max_hand_force_N": float(hand.max()),
            "saturated_steps": int(
                np.count_nonzero(logs["saturated_1"].data())
                + np.count_nonzero(logs["saturated_2"].data())
            ),
            "finite": bool(all(np.isfinite(log.data()).all() for log in logs.values())),
            "passes_completed": len(snapshots) - 1,
        }
    )
    first, last = metrics["passes"][0], metrics["passes"][-1]
    session["absolute_rms_reduction"] = (
        1.0 - last["position_rms_m"] / first["position_rms_m"]
    )
    metrics["session"] = session
    metrics_wall = time.perf_counter() - metrics_start
    insertion_logs = None
    simulated = session_end
    insertion_wall = 0.0
    if scenario.insertion_depth_m > 0.0:
        start = time.perf_counter()
        metrics["insertion"], insertion_logs = insert_poles(scenario, refined)
        insertion_wall = time.perf_counter() - start
        simulated += metrics["insertion"]["duration_s"]
    metrics["simulation"] = {
        "simulated_time_s": simulated,
        "wall_time_s": time.perf_counter() - wall_start,
        "build_wall_s": build_wall,
        "simulate_wall_s": simulate_wall,
        "metrics_wall_s": metrics_wall,
        "insertion_wall_s": insertion_wall,
        "realtime_factor": session_end / simulate_wall,
    }
    result = DualLwrPolesResult(
        metrics=metrics,
        initial_policy=policy,
        refined_policy=refined,
        target=target,
        logs=logs,
        snapshots=snapshots,
        station=station,
        insertion_logs=insertion_logs,
    )
    if out_dir is not None:
        write_outputs(result, out_dir)
    return result


def insertion_demonstration(
    station: DualLwrScenario,
    depth: float,
    duration: float,
    lateral_offset_m: float = 0.0,
):
    """X_12 of the insertion: (t, p_r (K, 3), q_r (K, 4)).

    The socket's mouth comes from ``gap`` before the pole tip to ``depth``
    behind it along the common axis, minimum jerk, the rotation the
    identity throughout; ``lateral_offset_m`` shifts the whole motion along
    x of frame 1 (a misaligned pair, for the check that contact is real).
    """
    t = np.arange(0.0, duration + 1e-3, 2e-3)
    sigma = _minimum_jerk(t, duration)
    p_r, q_r = relative_pose(station)
    p = np.tile(p_r, (t.size, 1))
    p[:, 0] += lateral_offset_m
    p[:, 2] = station.gap + (-depth - station.gap) * sigma
    return t, p, np.tile(q_r, (t.size, 1))


def _hold_policy(policy: CartesianDmp, station: DualLwrScenario) -> CartesianDmp:
    """A CDMP that rests where ``policy`` ends (its end pose)."""
    p_end, q_end = policy.end_pose(1)
    t = np.arange(0.0, station.duration + 1e-3, 2e-2)
    return CartesianDmp.fit(
        t,
        np.tile(p_end, (t.size, 1)),
        np.tile(q_end, (t.size, 1)),
        num_kernels=station.num_kernels,
    )


def insert_poles(
    scenario: DualLwrPolesScenario,
    policy: CartesianDmp,
    *,
    lateral_offset_m: float = 0.0,
    duration: float | None = None,
) -> tuple[dict, dict]:
    """Push the pole into the socket where ``policy`` ends the carry.

    A fresh station: the absolute stack holds the end pose of ``policy``
    (a CDMP resting there; nobody pushes, so eq (23) keeps nu = 0), the
    relative CDMP runs :func:`insertion_demonstration` at nu = 1 on its own
    clock.  Returns (metrics, logs): ``depth_m`` (the tip's depth beyond
    the socket's mouth at the end, measured), ``required_depth_m``
    (``insertion_depth_m`` - 2 mm), ``lateral_offset_m`` (the tip from the
    socket's axis at the end), ``max_contact_force_N``, ``force_limit_N``,
    ``success``, ``duration_s``, ``realtime_factor``.

    ``lateral_offset_m`` misaligns the insertion (:func:`insertion_demonstration`);
    ``duration`` overrides the simulated time (default the insertion's
    tau plus ``insertion_settle_s``).
    """
    station_scenario = scenario.station
    t, p, q = insertion_demonstration(
        station_scenario,
        scenario.insertion_depth_m,
        scenario.insertion_duration_s,
        lateral_offset_m,
    )
    relative = CartesianDmp.fit(t, p, q, num_kernels=station_scenario.num_kernels)
    station = make_dual_lwr_station(
        station_scenario,
        absolute_policy=_hold_policy(policy, station_scenario),
        relative_policy=relative,
        relative_nu=1.0,
    )
    simulator = Simulator(station.diagram)
    root = simulator.get_mutable_context()
    station.plant.SetPositions(
        station.plant.GetMyMutableContextFromRoot(root), station.q0
    )
    simulator.Initialize()
    if duration is None:
        duration = scenario.insertion_duration_s + scenario.insertion_settle_s
    wall = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - wall
    logs = {name: logger.FindLog(root) for name, logger in station.loggers.items()}
    p_r = logs["p_r"].data()
    contact = np.linalg.norm(logs["contact"].data(), axis=0)
    depth = float(-p_r[2, -1])
    required = scenario.insertion_depth_m - 2e-3
    max_force = float(contact.max())
    metrics = {
        "depth_m": depth,
        "required_depth_m": required,
        "lateral_offset_m": float(np.linalg.norm(p_r[0:2, -1])),
        "max_contact_force_N": max_force,
        "force_limit_N": scenario.insertion_force_limit_N,
        "finite": bool(all(np.isfinite(log.data()).all() for log in logs.values())),
        "success": bool(
            depth >= required and max_force < scenario.insertion_force_limit_N
        ),
        "duration_s": duration,
        "realtime_factor": duration / wall,
    }
    return metrics, logs


def write_outputs(result: DualLwrPolesResult, out_dir) -> list[Path]:
    """metrics.json and the figure ``paths`` (PNG, PDF) under ``out_dir``."""
    return write_session_outputs(
        result.metrics,
        out_dir,
        [("paths", lambda path: plot_poles(result, path))],
    )


def plot_poles(result: DualLwrPolesResult, path_without_suffix) -> list[Path]:
    """Original, refined and intended absolute paths; the relative error."""
    # Lazy: matplotlib (under the style) takes longer to import than the
    # scenario itself, and only the figures need it.
    import matplotlib.pyplot as plt

    from kinrefine.diagrams.style import DOUBLE_COLUMN_WIDTH, paper_style, save_figure

    tolerances = result.metrics["tolerances"]
    policies = pass_policies(result.initial_policy, result.snapshots)
    times = result.logs["relative_error"].sample_times()
    errors = relative_errors(result.logs)
    with paper_style():
        figure, axes = plt.subplots(
            2, 2, figsize=(DOUBLE_COLUMN_WIDTH, 4.6), layout="constrained"
        )
        for ax, (i, j) in zip(axes[0], ((0, 2), (1, 2))):
            draw_policy_paths(ax, policies, result.target, ROLLOUT_STEP, plane=(i, j))
            ax.set_xlabel("xyz"[i] + " of the absolute frame [m]")
            ax.set_ylabel("z of the absolute frame [m]")
            ax.set_aspect("equal", adjustable="datalim")
        axes[0, 0].legend(loc="best")
        ax_p, ax_r = axes[1]
        ax_p.plot(times, 1e3 * errors["lateral"], label="lateral (across the axis)")
        ax_p.plot(times, 1e3 * errors["axial"], label="axial", lw=0.8)
        ax_p.axhline(
            1e3 * tolerances["relative_lateral_m"],
            color="k",
            ls=":",
            lw=0.8,
            label="tolerance (clearance)",
        )
        ax_p.set_ylabel("relative position error [mm]")
        ax_r.plot(times, 1e3 * errors["tilt"], label="tilt (across the axis)")
        ax_r.plot(times, 1e3 * errors["angle"], label="total", lw=0.8)
        ax_r.axhline(
            1e3 * tolerances["relative_tilt_rad"],
            color="k",
            ls=":",
            lw=0.8,
            label="tolerance (clearance / depth)",
        )
        ax_r.set_ylabel("relative angle error [mrad]")
        for ax in (ax_p, ax_r):
            ax.set_xlabel("time [s]")
            ax.legend(loc="upper right")
            for snapshot in result.snapshots[1:]:
                ax.axvline(snapshot["time"], color="0.5", lw=0.8, ls=":")
        return save_figure(figure, path_without_suffix)


__all__ = [
    "LWR_GAINS",
    "PAPER_METHOD",
    "DualLwrPolesResult",
    "DualLwrPolesScenario",
    "DualLwrRun",
    "DualLwrScenario",
    "DualLwrStation",
    "PolesStation",
    "Push",
    "add_dual_lwr_scene",
    "carry_demonstration",
    "fit_policies",
    "held_tool_path",
    "insert_poles",
    "insertion_demonstration",
    "intended_absolute_path",
    "make_dual_lwr_station",
    "make_poles_station",
    "poles_station_scenario",
    "relative_errors",
    "relative_pose",
    "run_dual_lwr_poles",
    "simulate_dual_lwr",
    "solve_start_configuration",
    "write_outputs",
]
