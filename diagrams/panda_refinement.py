"""The Panda peg-in-hole refinement (Section IV, experiment 1): ``panda-pih``.

A policy learned for one grasp of a square peg fails once the grasp is
displaced; the robot stops when the contact force exceeds a limit, the
refinement starts by itself, the operator corrects the policy in passes
back and forth, a last pass teaches the speed, and the refined policy
inserts the peg.

The station (:func:`make_panda_station`): a MultibodyPlant (1 ms) and
SceneGraph with the Panda (:func:`~kinrefine.models.panda.add_panda`), the
square peg (:func:`~kinrefine.models.tools.add_tool`, kind ``peg``) welded
to the flange through the wrist F/T sensor weld, and the square hole
(:func:`~kinrefine.models.environments.add_peg_hole`); the
:class:`~kinrefine.systems.fs_impedance.FsImpedanceController` with the
paper's Panda gains (3000 N/m tangential, 500 N/m normal and binormal;
30 and 10 N m/rad, ImpedanceGains' defaults, as the rotational counterpart)
and ``F_ext_W`` disconnected (the compliant robot: the operator's push
displaces the tool); the
:class:`~kinrefine.systems.refinement_stack.RefinementStack` in variant (a)
(nu from the wrench, eq 18); the
:class:`~kinrefine.systems.human_operator.HumanOperator`, whose wrench acts
on the peg; the :class:`~kinrefine.systems.ft_sensor.WristForceTorqueSensor`
(gravity-compensated) for the contact force; and the
:class:`~kinrefine.systems.autonomous_drive.AutonomousDrive`, which runs the
policy on its own and stops it at the force limit.

Frames.  F the flange (``panda_link8``); E the *nominal* tool-centre point,
fixed to the flange 80 mm along its z axis, where the tip of a peg held as
designed sits: the frame the policy, the controller and the stack know
(p_WT, quaternion_WT of the stack are E's measured pose, the controller's
p_WE, quaternion_WE).  S the peg's body frame, mounted at X_FS (the grasp);
P the peg's actual tip (the tool's frame_E).  With the designed grasp
X_FS = I and P = E.

Decisions, findings and the ``metrics.json`` keys: ``docs/experiments/panda-pih.md``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import FixedOffsetFrame
from pydrake.systems.framework import DiagramBuilder

from kinrefine.diagrams.methods import check_method, method_metrics, with_method
from kinrefine.diagrams.pass_plan import LegProgress
from kinrefine.diagrams.path_plots import (
    draw_bore_section,
    draw_policy_paths,
    pass_policies,
)
from kinrefine.diagrams.scenario_bounds import check_scenario_bounds
from kinrefine.diagrams.scenario_files import (
    check_choice,
    check_integer,
    check_knots,
    check_number,
    check_passes,
)
from kinrefine.diagrams.session import (
    GuidedSession,
    SessionResult,
    attempt_metrics,
    blended_target_path,
    collect_logs,
    force_window,
    outcome_timing,
    pass_metrics,
    plot_session_signals,
    replay_autonomously,
    run_autonomously,
    scenario_dict,
    simulation_metrics,
    velocity_pass_metrics,
    window_max,
    write_session_outputs,
)
from kinrefine.diagrams.station import (
    TIME_STEP,
    Station,
    StationRun,
    add_drive,
    add_hand,
    add_loggers,
    add_operator,
    add_visualizer,
    add_wrench_stack,
    connect_by_name,
    connect_drive,
    connect_impedance_controller,
    operator_legs,
    policy_start_pose,
    session_ports,
    solve_start_ik,
    start_station,
)
from kinrefine.models.demonstrations import peg_in_hole_approach
from kinrefine.models.environments import add_peg_hole
from kinrefine.models.panda import add_panda
from kinrefine.models.tools import add_tool
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.free_body_impedance import ImpedanceGains
from kinrefine.systems.fs_impedance import FsImpedanceController
from kinrefine.systems.ft_sensor import FtSensorOptions, WristForceTorqueSensor
from kinrefine.systems.human_operator import Leg, OperatorParams, TargetPath
from kinrefine.systems.operator_perception import OperatorPerception
from kinrefine.systems.phase_controller import PhaseControllerParams
from kinrefine.systems.rls_learner import REGRESSORS, RlsParams, displacement_gain

FS_MIN_SPEED = 0.01
"""Path speed at nu = 1 below which the Frenet-Serret frame holds [m/s]
(as in :mod:`kinrefine.diagrams.point_refinement`)."""

PANDA_PIH_GAINS = ImpedanceGains((3000.0, 500.0, 500.0), (30.0, 10.0, 10.0))
"""The paper's Panda stiffness along t, n, b [N/m]; rotation [N m/rad]."""

VELOCITY_PASS_GAINS = ImpedanceGains((3000.0, 3000.0, 3000.0), (30.0, 30.0, 30.0))
"""The velocity pass: the normal plane as stiff as the tangent (module doc)."""

PAPER_METHOD = {"regressor": "kernel", "displacement": "d", "learning_fraction": 0.1}
"""The keys ``method: paper`` sets (:mod:`kinrefine.diagrams.methods`):
eq (25) as written (the kernel vector x(s) of eq 10 as the regressor), the
paper's d of eq (21), and the kappa that worked best with them in the scan
of ``docs/experiments/paper-method.md``.  The stiffness is the paper's on
either method (:data:`PANDA_PIH_GAINS`); gamma, where the paper gives no
number, stays the scenario's."""


@dataclass
class PandaPihScenario:
    """The peg-in-hole refinement session on the Panda.

    The scenario file ``models/scenarios/panda_pih.yaml`` spells out these
    defaults (:mod:`kinrefine.diagrams.scenario_files`; ``kinrefine simulate
    --scenario panda_pih``); the validation's messages name the field.

    Attributes:
        num_kernels: N of the policy.
        grasp_offset_m: the peg's slip along the flange's x axis [m].
        grasp_rotation_deg: its pivot about the flange's y axis [deg].
        insertion_depth_m: how deep the policy (designed grasp) inserts the
            tip below the hole's entry [m].
        hole_depth_m: depth of the hole to its bottom [m], > insertion.
        clearance_m: hole side minus peg side [m] (1 mm: 0.5 mm per side,
            module docstring, "The hole").
        chamfer_m: width of the 45 deg entry chamfer [m]; an unchamfered
            hole needs the tip within the 0.5 mm clearance before it enters.
        contact_stiffness: point-contact stiffness of the hole [N/m].
        force_limit_N: the guard's limit (module docstring) [N].
        depth_tolerance_m: success tolerance on the depth [m].
        blend_start, blend_end: progress over which the intended path
            turns from the policy to the displaced-grasp path.
        passes: each pass a list of [to, speed [progress/s]]
            legs; the first leg starts where the robot stopped.  Two passes
            to the end of the path (module docstring, "Passes").
        guide_speed_profile: [progress, speed] knots [progress/s] of the
            hand's pace in every guided leg and in the velocity pass's
            withdrawal (``Leg.speed_profile``, replacing the legs' speed);
            empty to use the legs' speeds.  Slow at the hole (module
            docstring, "The operator slows down at the hole").
        velocity_profile: [progress, speed] knots of the velocity pass
            [progress/s]; empty to skip it.  Slow in the insertion (module
            docstring, "Velocity pass").
        learning_fraction: kappa of :func:`displacement_gain`.
        gamma: P = gamma I at each reset of the RLS (``RlsParams.gamma``).
        regressor: the learner's regressor (``RlsParams.regressor``):
            "augmented" by default (module docstring, "Learner").
        end_dwell_s: the operator's dwell at the ends of the path
            (``Leg.dwell``) for the legs that go to 0 or 1 [s].  0 by
            default, by measurement: with 1 s the hand's press along the
            path at the end (``dwell_push``, 5 N) pushes the peg to the
            hole's bottom and d teaches that depth; after two passes the
            position RMS is 5.9 mm (2.6 without), the end pose 12.7 mm
            off (5.2), and the replay ends on the bottom (39.8 mm deep,
            6.8 N; it still counts as inserted).
        displacement: "d" (eq 21, the paper's variant a; the default) or
            "d_double_prime" (eq 24).  d'' removes the displacement along
            the tangent (the operator's push displaces E along it by
            F / 3000 N/m), which d teaches as a shift along the path;
            point_refinement measured d'' better for variant a in free
            space (85 % against 70 % in three passes).  Here d is the
            default by measurement (module docstring, "Displacement"); both
            insert the peg (2.4 N with d, 2.3 N with d'').
        operator: the hand (as point_refinement's, turning within 0.003 of
            the ends).
        operator_feels_tangent: the hand pushes along the stack's t_p and
            pulls normal to it (``HumanOperator(feel_tangent=True)``) instead
            of along the intended path's chord.  Off by default, by
            measurement: with four passes 0.3 -> 1.0 at learning_fraction
            0.3 it reached 2.8 mm position RMS against 2.3 mm with the
            chord, and at 0.8 it made the passes diverge (13 -> 14 mm); the
            tilt of t_p it removes was not what limited this scenario (the
            filtered learner's overshoot was).  Measured with the filtered
            regressor; not re-measured with the augmented one.
        phase_controller: eq (18)'s gains (k2 a fifth of the default, as in
            point_refinement: the corrective torque must not drive nu).
        max_session_time: simulated time limit of the session [s].
        method: "kinrefine" (these defaults) or "paper": the paper's method,
            each key of :data:`PAPER_METHOD` set where the scenario leaves
            it at these defaults (:mod:`kinrefine.diagrams.methods`).
    """

    num_kernels: int = 30
    grasp_offset_m: float = 0.010
    grasp_rotation_deg: float = 5.0
    insertion_depth_m: float = 0.030
    hole_depth_m: float = 0.040
    clearance_m: float = 1e-3
    chamfer_m: float = 0.005
    contact_stiffness: float = 1e5
    force_limit_N: float = 15.0
    depth_tolerance_m: float = 2e-3
    blend_start: float = 0.3
    blend_end: float = 0.7
    passes: list[list[list[float]]] = field(
        default_factory=lambda: [
            [[0.3, 0.15], [1.0, 0.15]],
            [[0.3, 0.15], [1.0, 0.15]],
        ]
    )
    guide_speed_profile: list[list[float]] = field(
        default_factory=lambda: [[0.75, 0.15], [0.82, 0.05]]
    )
    velocity_profile: list[list[float]] = field(
        default_factory=lambda: [[0.0, 0.15], [0.6, 0.25], [0.8, 0.1], [0.85, 0.04]]
    )
    learning_fraction: float = 1.0
    gamma: float = 3.0
    regressor: str = "augmented"
    end_dwell_s: float = 0.0
    displacement: str = "d"
    operator: OperatorParams = field(
        default_factory=lambda: OperatorParams(
            tolerance=0.003,
            patience=2.0,
            rotational_stiffness=30.0,
            # In the hole the walls guide the peg, not the operator's eye.
            perception=OperatorPerception(contact=[[0.88, 1.0]]),
        )
    )
    operator_feels_tangent: bool = False
    phase_controller: PhaseControllerParams = field(
        default_factory=lambda: PhaseControllerParams(k2=0.2, k4=20.0)
    )
    max_session_time: float = 200.0
    method: str = "kinrefine"

    def __post_init__(self):
        check_method(self.method)
        if self.displacement not in ("d", "d_double_prime"):
            raise ValueError(
                "displacement must be 'd' or 'd_double_prime' (variant a), got "
                f"{self.displacement!r}"
            )
        check_integer("num_kernels", self.num_kernels, low=2)
        for name in ("grasp_offset_m", "grasp_rotation_deg"):
            check_number(name, getattr(self, name))
        for name in (
            "clearance_m",
            "contact_stiffness",
            "force_limit_N",
            "depth_tolerance_m",
            "gamma",
            "max_session_time",
        ):
            check_number(name, getattr(self, name), low=0.0, low_open=True)
        check_number("chamfer_m", self.chamfer_m, low=0.0)
        check_number("end_dwell_s", self.end_dwell_s, low=0.0)
        check_number("learning_fraction", self.learning_fraction, low=0.0, high=1.0)
        check_choice("regressor", self.regressor, REGRESSORS)
        check_passes("passes", self.passes)
        check_knots("guide_speed_profile", self.guide_speed_profile)
        check_knots("velocity_profile", self.velocity_profile)
        if not self.hole_depth_m > self.insertion_depth_m > 0.0:
            raise ValueError(
                "need hole_depth_m > insertion_depth_m > 0, got "
                f"{self.hole_depth_m!r}, {self.insertion_depth_m!r}"
            )
        if not 0.0 <= self.blend_start < self.blend_end <= 1.0:
            raise ValueError("need 0 <= blend_start < blend_end <= 1")


def grasp_displacement(scenario: PandaPihScenario) -> RigidTransform:
    """X_FS, the displaced grasp: pivot about flange y, slip along flange x."""
    return RigidTransform(
        RollPitchYaw(0.0, math.radians(scenario.grasp_rotation_deg), 0.0),
        [scenario.grasp_offset_m, 0.0, 0.0],
    )


def nominal_tcp(tool_length: float) -> RigidTransform:
    """X_FE: the designed grasp's tip, on the flange axis."""
    return RigidTransform([0.0, 0.0, tool_length])


def hole_pose(dmp: CartesianDmp, scenario: PandaPihScenario) -> RigidTransform:
    """X_WH: entry centre of the hole, z up, sides along the end pose's x, y."""
    p_end, q_end = dmp.end_pose(1)
    R_end = RotationMatrix(Quaternion(q_end / np.linalg.norm(q_end)))
    x_axis = R_end.col(0).copy()
    x_axis[2] = 0.0
    yaw = math.atan2(x_axis[1], x_axis[0])
    return RigidTransform(
        RotationMatrix.MakeZRotation(yaw),
        np.asarray(p_end) + np.array((0.0, 0.0, scenario.insertion_depth_m)),
    )


def intended_path(
    dmp: CartesianDmp, scenario: PandaPihScenario, X_EP: RigidTransform
) -> TargetPath:
    """The operator's target for E: the policy path with the tip P on it.

    X_WE_target(s) = X_WE_policy(s) X_blend(w(s)), X_blend(1) = X_EP^-1 (then
    X_WP = X_WE_policy: the actual tip follows the policy's path), X_blend(0)
    = I, w a minimum-jerk step over [blend_start, blend_end]; the blend
    interpolates the translation linearly and the rotation on its axis.
    """
    X_PE = X_EP.inverse()
    angle_axis = X_PE.rotation().ToAngleAxis()
    axis, angle = angle_axis.axis(), angle_axis.angle()

    def blend(w, X_WE):
        R_blend = RotationMatrix(_angle_axis_quaternion(w * angle, axis))
        return X_WE @ RigidTransform(R_blend, w * X_PE.translation())

    return blended_target_path(dmp, scenario.blend_start, scenario.blend_end, blend)


def _angle_axis_quaternion(angle, axis):
    half = 0.5 * angle
    return Quaternion(math.cos(half), *(math.sin(half) * np.asarray(axis)))


def _guide_profile(scenario: PandaPihScenario) -> list:
    return [[float(a), float(b)] for a, b in scenario.guide_speed_profile]


def _legs(scenario: PandaPihScenario):
    legs, pass_of_leg = [], []
    for index, legs_of_pass in enumerate(scenario.passes):
        for to, speed in legs_of_pass:
            dwell = scenario.end_dwell_s if to in (0.0, 1.0) else 0.0
            legs.append(
                Leg(
                    to=float(to),
                    speed=float(speed),
                    speed_profile=_guide_profile(scenario),
                    dwell=dwell,
                )
            )
            pass_of_leg.append(index)
    velocity = None
    if scenario.velocity_profile:
        knots = [[float(a), float(b)] for a, b in scenario.velocity_profile]
        # Withdraw to the start first, inside the velocity pass (K_l = 0).
        velocity = (
            Leg(to=0.0, speed=0.2, speed_profile=_guide_profile(scenario)),
            Leg(to=1.0, speed=knots[0][1], speed_profile=knots),
        )
    return operator_legs(legs, pass_of_leg, velocity)


@dataclass(kw_only=True)
class PandaStation(Station):
    """The peg-in-hole :class:`~kinrefine.diagrams.station.Station`: also the
    peg ``tool``, the nominal tool-centre point ``frame_E``, the hole's
    entry X_WH and the actual tip in E, X_EP."""

    tool: object
    frame_E: object
    X_WH: RigidTransform
    X_EP: RigidTransform


def add_pih_scene(
    builder: DiagramBuilder, scenario: PandaPihScenario, hole_for: CartesianDmp
) -> dict:
    """The station's MultibodyPlant and SceneGraph in ``builder``: the Panda,
    the peg in the displaced grasp and the hole of ``hole_for``'s end pose
    (finalized).  Also what the replay draws (:mod:`kinrefine.analysis.replay`).

    Returns a dict: ``plant``, ``scene_graph``, ``robot``, ``tool``,
    ``frame_E`` (the nominal tool-centre point), ``X_WH``, ``X_FS`` (the
    grasp) and ``X_FE``.
    """
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=TIME_STEP)
    robot = add_panda(plant)
    X_FS = grasp_displacement(scenario)
    mount = plant.AddFrame(FixedOffsetFrame("panda_grasp", robot.flange_frame, X_FS))
    tool = add_tool(plant, dataclasses.replace(robot, flange_frame=mount), "peg")
    X_FE = nominal_tcp(tool.length)
    frame_E = plant.AddFrame(
        FixedOffsetFrame("panda_nominal_tcp", robot.flange_frame, X_FE)
    )
    X_WH = hole_pose(hole_for, scenario)
    add_peg_hole(
        plant,
        X_WH=X_WH,
        name="hole",
        clearance=0.5 * scenario.clearance_m,
        depth=scenario.hole_depth_m,
        wall_thickness=0.04,
        chamfer=scenario.chamfer_m,
        stiffness=scenario.contact_stiffness,
    )
    plant.Finalize()
    return {
        "plant": plant,
        "scene_graph": scene_graph,
        "robot": robot,
        "tool": tool,
        "frame_E": frame_E,
        "X_WH": X_WH,
        "X_FS": X_FS,
        "X_FE": X_FE,
    }


def make_panda_station(
    dmp: CartesianDmp,
    scenario: PandaPihScenario,
    *,
    hole_for: CartesianDmp = None,
    meshcat=None,
) -> PandaStation:
    """Build the Panda peg-in-hole station around ``dmp``.

    Args:
        dmp: the policy the stack runs and refines.
        scenario: the session's parameters.
        hole_for: the policy whose designed-grasp end defines the hole and
            the intended path (the original one; default ``dmp``).
        meshcat: a Meshcat to draw the station in, or None.
    """
    scenario = with_method(scenario, PAPER_METHOD)
    original = dmp if hole_for is None else hole_for
    builder = DiagramBuilder()
    scene = add_pih_scene(builder, scenario, original)
    plant, robot, tool, frame_E = (
        scene["plant"],
        scene["robot"],
        scene["tool"],
        scene["frame_E"],
    )
    X_WH, X_FS, X_FE = scene["X_WH"], scene["X_FS"], scene["X_FE"]
    X_SP = RigidTransform([0.0, 0.0, tool.length])
    X_EP = X_FE.inverse() @ X_FS @ X_SP
    target = intended_path(original, scenario, X_EP)

    controller = builder.AddSystem(
        FsImpedanceController(plant, robot.model_instance, frame_E, PANDA_PIH_GAINS)
    )
    K_l = displacement_gain(dmp.gains, scenario.learning_fraction)
    stack = add_wrench_stack(
        builder,
        dmp,
        RlsParams(K_l=tuple(K_l), gamma=scenario.gamma, regressor=scenario.regressor),
        displacement=scenario.displacement,
        phase_params=scenario.phase_controller,
        min_speed=FS_MIN_SPEED,
    )
    legs, pass_of_leg = _legs(scenario)
    operator = add_operator(
        builder,
        target,
        legs,
        scenario.operator,
        feel_tangent=scenario.operator_feels_tangent,
    )
    drive = add_drive(builder, scenario.phase_controller, scenario.force_limit_N)
    sensor = builder.AddSystem(
        WristForceTorqueSensor.ForTool(
            tool, FtSensorOptions(period=TIME_STEP, gravity_compensation=True)
        )
    )
    X_SE = X_FS.inverse() @ X_FE
    add_hand(builder, plant, operator, tool.body, X_SE.translation())

    connect = builder.Connect
    measured = connect_impedance_controller(builder, plant, robot, controller, stack)
    connect_by_name(builder, operator, measured)
    connect_by_name(builder, stack, measured)
    connect(stack.GetOutputPort("progress"), operator.GetInputPort("progress"))
    if scenario.operator_feels_tangent:
        connect(stack.GetOutputPort("t_p"), operator.GetInputPort("t_p"))
    connect_drive(
        builder,
        drive,
        stack,
        wrench_T=operator.GetOutputPort("wrench_T"),
        quaternion_WT=measured["quaternion_WT"],
        F_S=sensor.GetOutputPort("F_S"),
    )
    connect(
        plant.get_reaction_forces_output_port(),
        sensor.GetInputPort("reaction_forces"),
    )
    connect(plant.get_body_poses_output_port(), sensor.GetInputPort("body_poses"))

    loggers = add_loggers(
        builder,
        {
            "q": plant.get_state_output_port(robot.model_instance),
            "F_S": sensor.GetOutputPort("F_S"),
            **session_ports(stack, operator),
            "d": stack.GetOutputPort("d"),
            "t_p": stack.GetOutputPort("t_p"),
            "p_WE": controller.GetOutputPort("p_WE"),
        },
    )
    add_visualizer(builder, scene["scene_graph"], meshcat)
    diagram = builder.Build()
    return PandaStation(
        diagram=diagram,
        plant=plant,
        scene_graph=scene["scene_graph"],
        robot=robot,
        tool=tool,
        frame_E=frame_E,
        controller=controller,
        stack=stack,
        operator=operator,
        drive=drive,
        sensor=sensor,
        loggers=loggers,
        pass_of_leg=pass_of_leg,
        target=target,
        X_WH=X_WH,
        X_EP=X_EP,
        dmp=dmp,
        K_l=K_l,
        ports=measured,
    )


def solve_start_configuration(station: PandaStation, plant_context) -> np.ndarray:
    """Joint angles with E at the policy's start pose (IK from q_home)."""
    return solve_start_ik(
        station.plant,
        plant_context,
        station.frame_E,
        policy_start_pose(station.dmp),
        station.robot,
        "Panda",
    )


def start_run(station: PandaStation) -> StationRun:
    """The station in a fresh Simulator at the start configuration, ready
    for a session or a replay."""
    return start_station(station, solve_start_configuration)


AUTONOMOUS_SETTLE_S = 0.5
"""After arriving, the transformation system's settling onto the end pose
(its time constant is tau / 12.5 = 0.4 s) before an autonomous run ends."""


@dataclass(kw_only=True)
class PandaPihResult(SessionResult):
    """Everything the session produced
    (:class:`~kinrefine.diagrams.session.SessionResult`): also the policy
    after the velocity pass, the hole's entry X_WH, the replay's logs, the
    phases' time spans, the contact force of the session and the replay."""

    final_policy: CartesianDmp
    X_WH: RigidTransform
    replay_logs: dict
    phases: dict
    forces: dict
    scenario: PandaPihScenario | None = None


def run_panda_pih(
    scenario: PandaPihScenario | None = None, *, progress=None
) -> PandaPihResult:
    """Run the session: the failing attempt, refinement, velocity pass, replay.

    ``progress``, if given, is called every 50 ms of simulated session with
    the simulated time [s] and the estimated fraction of the guided session
    done (:class:`~kinrefine.diagrams.pass_plan.LegProgress`), e.g. a
    :class:`~kinrefine.analysis.progress.ProgressReporter`.
    """
    scenario = PandaPihScenario() if scenario is None else scenario
    scenario = with_method(scenario, PAPER_METHOD)
    check_scenario_bounds(scenario, "panda-pih")
    demo = peg_in_hole_approach()
    dmp = CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=scenario.num_kernels)
    station = make_panda_station(dmp, scenario)
    run = start_run(station)
    wall_start = time.perf_counter()

    attempt = run_autonomously(
        run, 1.5 * dmp.tau, chunk=0.02, settle_s=AUTONOMOUS_SETTLE_S
    )
    phases = {"attempt": (attempt["start"], attempt["end"])}

    # The refinement starts by itself: the operator takes hold where the
    # robot stopped, and the learner gets its gain back.
    stack, operator = station.stack, station.operator
    session = GuidedSession(run.simulator, stack, run.stack_context, dmp)
    stack.SetGain(run.stack_context, station.K_l)
    operator.TakeHold(run.operator_context, run.progress())
    watch = LegProgress(
        progress,
        operator.plan,
        scenario.operator.turn_pause,
        start=run.progress(),
        start_time=run.time,
    )
    session_end = attempt["end"] + scenario.max_session_time
    forward_leg = len(station.pass_of_leg) - 1
    stiffened = False

    def advance(dt):
        # K_l = 0 from the withdrawal on; the normal plane stiffens only on
        # the forward leg, in free space (module docstring, "Velocity pass").
        nonlocal stiffened
        run.simulator.AdvanceTo(run.time + dt)
        if (
            session.velocity_started is not None
            and not stiffened
            and run.leg() == forward_leg
        ):
            station.controller.SetStiffness(run.controller_context, VELOCITY_PASS_GAINS)
            stiffened = True

    session.run(
        lambda: watch(run.time, run.leg()),
        station.pass_of_leg,
        keep_going=lambda: run.time < session_end,
        advance=advance,
    )
    snapshots, session_end = session.snapshots, session.end
    logs = collect_logs(station.loggers, run.root)
    refined = session.refined
    session_wall = time.perf_counter() - wall_start

    kinematics = _Kinematics(station)
    contact = kinematics.contact_force(logs)
    times = logs["nu"].sample_times()
    final, velocity_metrics = velocity_pass_metrics(
        session, logs, scenario, times, contact
    )
    if velocity_metrics is not None:
        phases["velocity"] = (session.velocity_started, session_end)
    metrics = {"scenario": scenario_dict(scenario)}
    metrics.update(method_metrics(scenario, PAPER_METHOD))
    metrics["initial_attempt"] = attempt_metrics(
        attempt,
        depth_m=kinematics.depth_at(logs, attempt["end"]),
        max_force_N=window_max(times, contact, *phases["attempt"]),
    )
    metrics["passes"] = pass_metrics(
        snapshots, station.target, attempt["end"], force_window(times, contact)
    )
    if velocity_metrics is not None:
        metrics["velocity_pass"] = velocity_metrics

    replay, replay_logs, replay_contact = replay_policy(final, scenario, hole_for=dmp)
    metrics["final_replay"] = replay
    metrics["simulation"] = simulation_metrics(
        session_end + replay["duration_s"], session_wall + replay["wall_s"]
    )
    return PandaPihResult(
        metrics=metrics,
        initial_policy=dmp,
        refined_policy=refined,
        final_policy=final,
        target=station.target,
        X_WH=station.X_WH,
        logs=logs,
        replay_logs=replay_logs,
        snapshots=snapshots,
        phases=phases,
        forces={"session": contact, "final replay": replay_contact},
        scenario=scenario,
    )


def replay_policy(
    policy: CartesianDmp, scenario: PandaPihScenario, *, hole_for: CartesianDmp
) -> tuple[dict, dict, np.ndarray]:
    """Execute ``policy`` at nu_cmd = 1 on a fresh station, without operator.

    Returns the replay's metrics (``depth_m``, ``required_depth_m``,
    ``lateral_offset_m`` of the tip from the hole's axis at the end,
    ``max_force_N``, ``force_limit_N``, ``tripped``, ``success``,
    ``duration_s``, ``wall_s``, ``realtime_factor``), its logs and the
    contact force at every logged sample [N].
    """
    scenario = with_method(scenario, PAPER_METHOD)
    quiet = dataclasses.replace(scenario, passes=[], velocity_profile=[])
    station = make_panda_station(policy, quiet, hole_for=hole_for)
    outcome, logs = replay_autonomously(
        start_run(station), 3.0 * policy.tau, chunk=0.02, settle_s=AUTONOMOUS_SETTLE_S
    )
    kinematics = _Kinematics(station)
    contact = kinematics.contact_force(logs)
    times = logs["nu"].sample_times()
    p_HP = kinematics.tip_in_hole_at(logs, outcome["end"])
    depth = float(-p_HP[2])
    max_force = window_max(times, contact, outcome["start"], outcome["end"])
    required_depth = scenario.insertion_depth_m - scenario.depth_tolerance_m
    success = (
        not outcome["tripped"]
        and depth >= required_depth
        and max_force < scenario.force_limit_N
    )
    return (
        {
            "depth_m": depth,
            "required_depth_m": required_depth,
            "lateral_offset_m": float(np.linalg.norm(p_HP[:2])),
            "max_force_N": max_force,
            "force_limit_N": scenario.force_limit_N,
            "tripped": outcome["tripped"],
            "success": bool(success),
            **outcome_timing(outcome),
        },
        logs,
        contact,
    )


class _Kinematics:
    """Forward kinematics of logged joint states: the peg's pose, the force."""

    def __init__(self, station: PandaStation):
        self._station = station
        self._context = station.plant.CreateDefaultContext()

    def _poses(self, q_log):
        plant, robot, tool = (
            self._station.plant,
            self._station.robot,
            self._station.tool,
        )
        n = robot.num_positions
        R_WS = np.empty((q_log.shape[1], 3, 3))
        p_WP = np.empty((q_log.shape[1], 3))
        for k in range(q_log.shape[1]):
            robot.SetPositions(plant, self._context, q_log[:n, k])
            X_WS = tool.frame_S.CalcPoseInWorld(self._context)
            R_WS[k] = X_WS.rotation().matrix()
            p_WP[k] = tool.frame_E.CalcPoseInWorld(self._context).translation()
        return R_WS, p_WP

    def tip_positions(self, logs) -> np.ndarray:
        """(K, 3) the actual tip P at every logged sample."""
        return self._poses(logs["q"].data())[1]

    def contact_force(self, logs) -> np.ndarray:
        """(K,) |f| of the contact on the peg: sensor force minus the hand's."""
        R_WS, _ = self._poses(logs["q"].data())
        f_W = np.einsum("kij,jk->ki", R_WS, logs["F_S"].data()[3:6])
        return np.linalg.norm(f_W - logs["hand"].data()[3:6].T, axis=1)

    def tip_in_hole_at(self, logs, when: float) -> np.ndarray:
        """p_HP, the actual tip in the hole's frame H at time ``when`` [m]."""
        times = logs["q"].sample_times()
        k = int(np.clip(np.searchsorted(times, when), 0, times.size - 1))
        q = logs["q"].data()[:, k : k + 1]
        p_WP = self._poses(q)[1][0]
        return self._station.X_WH.inverse() @ p_WP

    def depth_at(self, logs, when: float) -> float:
        """Depth of the actual tip below the hole's entry at time ``when`` [m]."""
        return float(-self.tip_in_hole_at(logs, when)[2])


def write_outputs(result: PandaPihResult, out) -> list[Path]:
    """metrics.json and the figures of a session under ``out``."""
    return write_session_outputs(
        result.metrics,
        out,
        [
            ("paths", lambda path: plot_panda_paths(result, path)),
            ("signals", lambda path: plot_panda_signals(result, path)),
        ],
    )


def plot_panda_paths(result: PandaPihResult, path_without_suffix) -> list[Path]:
    """Original and refined positional paths of E, the intended one, the hole."""
    # Lazy: matplotlib (under the style) takes longer to import than the
    # scenario itself, and only the figures need it.
    import matplotlib.pyplot as plt

    from kinrefine.diagrams.style import DOUBLE_COLUMN_WIDTH, paper_style, save_figure

    scenario = result.metrics["scenario"]
    side = 0.03 + scenario["clearance_m"]
    centre = result.X_WH.translation()
    policies = pass_policies(result.initial_policy, result.snapshots)
    with paper_style():
        figure, axes = plt.subplots(
            1, 2, figsize=(DOUBLE_COLUMN_WIDTH, 2.8), layout="constrained"
        )
        for ax, i in zip(axes, (0, 1)):
            draw_policy_paths(ax, policies, result.target, TIME_STEP, plane=(i, 2))
            draw_bore_section(
                ax,
                centre[i],
                centre[2],
                0.5 * side,
                scenario["hole_depth_m"],
                "hole (E of the designed grasp)",
            )
            ax.set_xlabel("xyz"[i] + " [m]")
            ax.set_ylabel("z [m]")
            ax.set_aspect("equal", adjustable="datalim")
        axes[0].legend(loc="best")
        return save_figure(figure, path_without_suffix)


def plot_panda_signals(result: PandaPihResult, path_without_suffix) -> list[Path]:
    """Contact force, nu and progress over the session and the replay."""
    return plot_session_signals(
        [
            ("session", result.logs, result.forces["session"]),
            ("final replay", result.replay_logs, result.forces["final replay"]),
        ],
        result.metrics["scenario"]["force_limit_N"],
        path_without_suffix,
        force_ylabel="force [N]",
        force_label="contact |f|",
        pass_times=[snapshot["time"] for snapshot in result.snapshots[1:]],
    )


__all__ = [
    "PANDA_PIH_GAINS",
    "PAPER_METHOD",
    "VELOCITY_PASS_GAINS",
    "PandaPihResult",
    "PandaPihScenario",
    "PandaStation",
    "grasp_displacement",
    "hole_pose",
    "intended_path",
    "make_panda_station",
    "replay_policy",
    "run_panda_pih",
    "write_outputs",
]
