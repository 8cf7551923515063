"""The UR10 actuator assembly (Section IV, experiment 3): ``ur10-assembly``.

The station (:func:`make_ur10_station`): a MultibodyPlant (1 ms) and
SceneGraph with the UR10 (:func:`~kinrefine.models.ur10.add_ur10`) under
:func:`~kinrefine.systems.stiff_arm.make_stiff_arm` (differential IK at E,
InverseDynamicsController at 20 Hz, drive inertia, gravity-compensated
wrist F/T sensor), the ``peg`` tool as the gripper whose mass and inertia
the controller knows, the actuator part below it on a compliant wrist
(:func:`add_compliant_part`; rigid on the peg's body with
``compliant_wrist`` off, :func:`add_actuator_part`), the displaced housing
(:func:`~kinrefine.models.environments.add_actuator_housing`), the
:class:`~kinrefine.systems.refinement_stack.RefinementStack` in variant (b)
(nu from the wrench, eq 18; d' of eq 22), the
:class:`~kinrefine.systems.human_operator.HumanOperator` whose wrench acts
on the peg's body at E (above the device: the hand holds the tool, the
sensor reads the push), and the
:class:`~kinrefine.systems.autonomous_drive.AutonomousDrive` with the force
guard for autonomous execution.

Status, decisions and findings (with their commands):
``docs/experiments/ur10-assembly.md``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common import MemoryFile
from pydrake.common.eigen_geometry import Quaternion
from pydrake.geometry import (
    CollisionFilterDeclaration,
    Convex,
    Cylinder,
    GeometrySet,
    InMemoryMesh,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PrismaticJoint,
    PrismaticSpring,
    RevoluteJoint,
    RevoluteSpring,
    SpatialInertia,
)
from pydrake.systems.framework import DiagramBuilder

from kinrefine.diagrams.methods import (
    built_in,
    check_method,
    method_metrics,
    with_method,
)
from kinrefine.diagrams.pass_plan import LegProgress, legs_of_passes
from kinrefine.diagrams.path_plots import (
    draw_bore_section,
    draw_policy_paths,
    pass_policies,
)
from kinrefine.diagrams.scenario_bounds import check_scenario_bounds
from kinrefine.diagrams.scenario_files import (
    check_integer,
    check_number,
    check_passes,
    check_vector,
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
    operator_legs,
    policy_start_pose,
    session_ports,
    solve_start_ik,
    start_station,
)
from kinrefine.diagrams.ur10_gain_schedule import (
    UR10_LEARNING_BOUND,
    add_gain_scheduler,
    rim_phase_model,
)
from kinrefine.models.demonstrations import Demonstration, peg_in_hole_approach
from kinrefine.models.environments import (
    ACTUATOR_RADIUS,
    Bore,
    add_actuator_housing,
    contact_properties,
    effective_normal_stiffness,
    set_point_stiffness,
)
from kinrefine.models.tools import add_tool
from kinrefine.models.ur10 import add_ur10
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.gain_scheduler import (
    GainScheduler,
    GainSchedulerParams,
    PhaseSchedule,
)
from kinrefine.systems.human_operator import (
    OperatorParams,
    TargetPath,
)
from kinrefine.systems.operator_perception import OperatorPerception
from kinrefine.systems.phase_controller import PhaseControllerParams
from kinrefine.systems.rls_learner import RlsParams, wrench_gain
from kinrefine.systems.stiff_arm import StiffArmParams, make_stiff_arm, tcp_compliance
from kinrefine.systems.tcp_signals import (
    ContactForceOnBody,
    SensorWrenchAtTcp,
    TcpVelocity,
)

GAIN_SCHEDULES = ("button", "estimated")
"""The learner's and eq (18)'s gain schedules (:class:`Ur10AssemblyScenario`)."""

PAPER_METHOD = {
    "compliant_wrist": False,
    "learning_fraction": 0.05,
    "built_in": {"regressor": "kernel"},
}
"""What ``method: paper`` sets (:mod:`kinrefine.diagrams.methods`): the
part rigid on the peg (the compliant wrist is kinrefine's addition, the
paper's robot is "stiff in all directions" with nothing between sensor and
part), the contact kappa (the kinrefine value: in the scan of
``docs/experiments/paper-method.md`` 0.025 and 0.05 gave the same passes,
the contact pass never started), and, with no scenario key of its own,
eq (25) as written: the kernel vector x(s) of eq (10) as the regressor
(the kinrefine method's is ``RlsParams``'s default, the filtered one).  The
displacement is the paper's d' of eq (22) and the arm stiff, on either
method; the button's two gains (``free_space_learning_fraction``,
``button_release_progress``) are the paper's wrist button and stay."""

ESTIMATOR_DEAD_ZONE = 2e-6
"""The estimated schedule's displacement trigger [m]: the rim at 4e5 N/m
moves 2.5 um per newton, and the simulated TCP pose carries no noise."""

FS_MIN_SPEED = 0.01
"""Path speed at nu = 1 below which the Frenet-Serret frame holds [m/s]
(as in :mod:`kinrefine.diagrams.point_refinement`)."""

DEMONSTRATION_END = np.array((0.55, -0.05, 0.22))
"""Where :func:`peg_in_hole_approach` ends, in its own frame [m]."""


@dataclass
class Ur10AssemblyScenario:
    """The assembly session on the UR10.

    Attributes:
        num_kernels: N of the policy.
        demonstration_duration_s: tau of the taught policy [s].
        entry_position_m: the bore's entry H0 where the policy was taught.
        housing_offset_m: the housing's displacement from H0 [m].
        housing_tilt_deg: its tilt about world x at the entry [deg].
        insertion_depth_m: the policy's depth of E below the entry [m].
        bore_depth_m, clearance_m: the bore (add_actuator_housing).
        part_length_m: length of the actuator part [m].
        part_chamfer_m: 45-degree chamfer of the part's tip edge [m]
            (0: a plain Cylinder).
        compliant_wrist: the part hangs from the gripper on a
            remote-centre-compliance device (module docstring, "The
            compliant wrist"); False: the part is rigid on the peg's body.
        part_mass_kg: the part's mass with the device's moving plate [kg]
            (only with the compliant wrist: rigid, the peg's mass stands
            for it).
        wrist_lateral_stiffness: the device's stiffness along the tool's
            x and y at the compliance centre (the part's tip) [N/m].
        wrist_rotational_stiffness: about x and y at that centre [N m/rad].
        wrist_lateral_damping, wrist_rotational_damping: [N s/m],
            [N m s/rad].
        contact_stiffness: point stiffness of the part and the housing
            [N/m] (5e4 N/m in series).
        force_limit_N: the guard of autonomous execution [N].
        depth_tolerance_m: |depth - insertion_depth_m| for success [m].
        blend_start, blend_end: progress over which the intended path
            turns from the policy to the displaced one.
        passes: each pass a list of (target progress, speed
            [progress/s]) or (target progress, speed, dwell [s]).
        learning_fraction: kappa of the contact K_l (wrench_gain against
            the contact's effective stiffness,
            :func:`effective_contact_stiffness`).
        free_space_learning_fraction: kappa while the button is pressed
            (wrench_gain against the hand's stiffness).
        button_release_progress: the progress beyond which the contact
            K_l applies.
        free_gain_follows_nu, contact_gain_follows_nu: scale that K_l by
            min(|nu|, 1) (:func:`scheduled_gain`).
        contact_learns_orientation: whether the contact K_l learns from
            the moment of d' (False: its rotational part is 0; module
            docstring, "Orientation in contact").
        gain_period_s: how often the session loop sets K_l [s].
        gain_schedule: "button" (the paper's wrist button: the two K_l
            above and the fixed k1, k2) or "estimated" (K_l and k1, k2
            from the contact's estimated stiffness,
            :mod:`~kinrefine.diagrams.ur10_gain_schedule`; the button's
            rotational K_l stays).
        schedule_margin: K_l / K_l* and k1 / k1* of the estimated schedule.
        stiffness_jump_factor: the housing and the part stiffen by this
            factor at the start of pass ``stiffness_jump_pass`` (1: never).
        stiffness_jump_pass: the pass (1 = the first guided pass).
        operator, phase_controller: the hand and eq (18)'s gains.
        max_session_time: simulated limit of the guided session [s].
        method: "kinrefine" (these defaults) or "paper": the paper's method,
            :data:`PAPER_METHOD` (each key where the scenario leaves it at
            these defaults; :mod:`kinrefine.diagrams.methods`).
    """

    num_kernels: int = 30
    demonstration_duration_s: float = 5.0
    entry_position_m: tuple[float, float, float] = (0.70, 0.16, 0.30)
    housing_offset_m: tuple[float, float, float] = (0.003, -0.002, 0.0)
    housing_tilt_deg: float = 0.0
    insertion_depth_m: float = 0.030
    bore_depth_m: float = 0.050
    clearance_m: float = 0.3e-3
    part_length_m: float = 0.08
    part_chamfer_m: float = 2e-3
    compliant_wrist: bool = True
    part_mass_kg: float = 0.2
    wrist_lateral_stiffness: float = 5e3
    wrist_rotational_stiffness: float = 50.0
    wrist_lateral_damping: float = 20.0
    wrist_rotational_damping: float = 0.1
    contact_stiffness: float = 1e5
    force_limit_N: float = 30.0
    depth_tolerance_m: float = 1e-3
    blend_start: float = 0.3
    blend_end: float = 0.7
    passes: list[list[list[float]]] = field(
        default_factory=lambda: [
            [(0.7, 0.15), (0.8, 0.1), (0.875, 0.04)],
            [(0.7, 0.15), (0.8, 0.1), (0.875, 0.04)],
            [(0.7, 0.15), (0.85, 0.1)]
            + [(0.95, 0.03), (0.78, 0.1)] * 4
            + [(0.98, 0.02), (0.8, 0.1)],
        ]
    )
    learning_fraction: float = 0.05
    free_space_learning_fraction: float = 0.5
    button_release_progress: float = 0.87
    free_gain_follows_nu: bool = True
    contact_gain_follows_nu: bool = False
    contact_learns_orientation: bool = True
    gain_period_s: float = 0.01
    gain_schedule: str = "button"
    schedule_margin: float = 0.5
    stiffness_jump_factor: float = 1.0
    stiffness_jump_pass: int = 3
    operator: OperatorParams = field(
        default_factory=lambda: OperatorParams(
            tolerance=0.003,
            patience=2.0,
            # 25 N at the largest lead: 20 N barely clears the reversal
            # threshold (17.7 N along t_p), which a perceived chord misses.
            push_gain=250.0,
            # Beyond the button's release the bore guides the part.
            perception=OperatorPerception(contact=[[0.87, 1.0]]),
        )
    )
    phase_controller: PhaseControllerParams = field(
        default_factory=lambda: PhaseControllerParams(
            k1=0.03, k2=0.2, reversal_threshold=0.5
        )
    )
    max_session_time: float = 130.0
    method: str = "kinrefine"

    def __post_init__(self):
        check_method(self.method)
        # Scenario files (kinrefine.diagrams.scenario_files): legs as lists,
        # so that a file's plan equals the default; messages name the field.
        self.passes = [[[float(v) for v in leg] for leg in p] for p in self.passes]
        check_passes("passes", self.passes, dwell=True)
        check_integer("num_kernels", self.num_kernels, low=2)
        for name in ("entry_position_m", "housing_offset_m"):
            setattr(self, name, check_vector(name, getattr(self, name)))
        check_number("housing_tilt_deg", self.housing_tilt_deg)
        for name in (
            "demonstration_duration_s",
            "clearance_m",
            "part_length_m",
            "part_mass_kg",
            "wrist_lateral_stiffness",
            "wrist_rotational_stiffness",
            "contact_stiffness",
            "force_limit_N",
            "depth_tolerance_m",
            "gain_period_s",
            "max_session_time",
        ):
            check_number(name, getattr(self, name), low=0.0, low_open=True)
        check_number("part_chamfer_m", self.part_chamfer_m, low=0.0)
        for name in ("wrist_lateral_damping", "wrist_rotational_damping"):
            check_number(name, getattr(self, name), low=0.0)
        for name in ("learning_fraction", "free_space_learning_fraction"):
            check_number(name, getattr(self, name), low=0.0, high=1.0)
        check_number(
            "button_release_progress", self.button_release_progress, low=0.0, high=1.0
        )
        if self.gain_schedule not in GAIN_SCHEDULES:
            raise ValueError(
                f"gain_schedule must be one of {', '.join(GAIN_SCHEDULES)}, "
                f"got {self.gain_schedule!r}"
            )
        check_number("schedule_margin", self.schedule_margin, low=0.0, high=1.0)
        if not 0.0 < self.schedule_margin < 1.0:
            raise ValueError(
                f"schedule_margin must be in (0, 1), got {self.schedule_margin!r}"
            )
        check_number(
            "stiffness_jump_factor", self.stiffness_jump_factor, low=0.0, low_open=True
        )
        check_integer("stiffness_jump_pass", self.stiffness_jump_pass, low=1)
        if not self.bore_depth_m > self.insertion_depth_m > 0.0:
            raise ValueError(
                "need bore_depth_m > insertion_depth_m > 0, got "
                f"{self.bore_depth_m!r}, {self.insertion_depth_m!r}"
            )
        if not 0.0 <= self.blend_start < self.blend_end <= 1.0:
            raise ValueError("need 0 <= blend_start < blend_end <= 1")


def nominal_entry(scenario: Ur10AssemblyScenario) -> RigidTransform:
    """X_WH0: the bore's entry where the policy was taught, z up."""
    return RigidTransform(np.asarray(scenario.entry_position_m, dtype=float))


def housing_pose(scenario: Ur10AssemblyScenario) -> RigidTransform:
    """X_WH: the displaced housing, shifted and tilted about world x at the entry."""
    X_WH0 = nominal_entry(scenario)
    R = RotationMatrix.MakeXRotation(math.radians(scenario.housing_tilt_deg))
    return RigidTransform(
        R, X_WH0.translation() + np.asarray(scenario.housing_offset_m, dtype=float)
    )


def assembly_demonstration(scenario: Ur10AssemblyScenario) -> Demonstration:
    """The taught insertion: the bundled approach, ending inserted at H0."""
    demo = peg_in_hole_approach(duration=scenario.demonstration_duration_s)
    end = nominal_entry(scenario).translation() - np.array(
        (0.0, 0.0, scenario.insertion_depth_m)
    )
    return Demonstration(t=demo.t, p=demo.p + (end - DEMONSTRATION_END), q=demo.q)


def fit_policy(scenario: Ur10AssemblyScenario) -> CartesianDmp:
    """The taught policy: N kernels fitted to :func:`assembly_demonstration`."""
    demo = assembly_demonstration(scenario)
    return CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=scenario.num_kernels)


def intended_path(dmp: CartesianDmp, scenario: Ur10AssemblyScenario) -> TargetPath:
    """The operator's target: the policy's path moved with the housing.

    X_WT_target(s) = X_blend(w(s)) X_WT_policy(s), X_blend(1) = X_WH X_WH0^-1
    (the displacement of the housing), w a minimum-jerk step over
    [blend_start, blend_end].
    """
    X_WH = housing_pose(scenario)
    pivot = nominal_entry(scenario).translation()
    shift = X_WH.translation() - pivot
    angle_axis = X_WH.rotation().ToAngleAxis()
    axis, angle = angle_axis.axis(), angle_axis.angle()

    def blend(w, X_WT):
        # w of the housing's move: its rotation about the nominal entry, then
        # its shift (w = 1: X_WH X_WH0^-1, the move of the housing itself).
        half = 0.5 * w * angle
        R = RotationMatrix(Quaternion(math.cos(half), *(math.sin(half) * axis)))
        return RigidTransform(R, pivot - R @ pivot + w * shift) @ X_WT

    return blended_target_path(dmp, scenario.blend_start, scenario.blend_end, blend)


def _legs(scenario: Ur10AssemblyScenario):
    # No passes: an operator who never takes hold (the replay station).
    return operator_legs(*legs_of_passes(scenario.passes))


def learning_gain(
    dmp: CartesianDmp,
    scenario: Ur10AssemblyScenario,
    fraction=None,
    reference_stiffness=None,
):
    """K_l of d' (eq 22): ``fraction`` (default the scenario's contact
    kappa) of :func:`~kinrefine.systems.rls_learner.wrench_gain` against
    ``reference_stiffness`` (default the operator's hand, 800 N/m)."""
    fraction = scenario.learning_fraction if fraction is None else fraction
    if reference_stiffness is None:
        reference_stiffness = scenario.operator.translational_stiffness
    return wrench_gain(
        dmp.gains,
        fraction,
        reference_stiffness=reference_stiffness,
        reference_rotational_stiffness=scenario.operator.rotational_stiffness,
    )


def scheduled_gain(K_free, K_contact, progress, nu, scenario) -> np.ndarray:
    """The learner's K_l at a tick (module docstring, "The button").

    Before ``button_release_progress``: K_free times min(|nu|, 1) (the
    critical gain of the loop is nearly proportional to |nu|,
    :mod:`~kinrefine.systems.gain_scheduler`); beyond it K_contact,
    times min(|nu|, 1) too if ``contact_gain_follows_nu``.
    """
    scale = min(abs(float(nu)), 1.0)
    if progress < scenario.button_release_progress:
        return K_free * (scale if scenario.free_gain_follows_nu else 1.0)
    return K_contact * (scale if scenario.contact_gain_follows_nu else 1.0)


@dataclass(kw_only=True)
class Ur10Station(Station):
    """The assembly :class:`~kinrefine.diagrams.station.Station`: also the
    peg ``tool``, the stiff ``arm``
    (:func:`~kinrefine.systems.stiff_arm.make_stiff_arm`, its own
    controller), the ``housing``, the part's collision geometry, the
    compliant wrist (or None) and the housing's pose X_WH."""

    tool: object
    arm: object
    housing: Bore
    part_geometry_id: object
    compliant: CompliantPart | None
    X_WH: RigidTransform
    scheduler: GainScheduler | None = None


PART_SIDES = 48
"""Sides of the polygonal part (vertices on the radius: 4 um inside between)."""


def part_obj(radius: float, length: float, chamfer: float, sides: int = PART_SIDES):
    """OBJ text of the part in its frame C: z from -length/2 to +length/2,
    the tip at +length/2, its edge chamfered at 45 degrees by ``chamfer``."""
    rings = [(radius, -0.5 * length), (radius, 0.5 * length - chamfer)]
    rings.append((radius - chamfer, 0.5 * length))
    lines = []
    for r, z in rings:
        for k in range(sides):
            a = 2.0 * math.pi * k / sides
            lines.append(f"v {r * math.cos(a)!r} {r * math.sin(a)!r} {z!r}")
    # Any faces will do: Drake takes the convex hull of the vertices.
    for ring in range(len(rings) - 1):
        for k in range(sides):
            a, b = ring * sides + k + 1, ring * sides + (k + 1) % sides + 1
            lines.append(f"f {a} {b} {b + sides} {a + sides}")
    lines.append("f " + " ".join(str(k + 1) for k in reversed(range(sides))))
    top = (len(rings) - 1) * sides
    lines.append("f " + " ".join(str(top + k + 1) for k in range(sides)))
    return "\n".join(lines) + "\n"


def _part_shape(scenario: Ur10AssemblyScenario):
    length = scenario.part_length_m
    if scenario.part_chamfer_m > 0.0:
        text = part_obj(ACTUATOR_RADIUS, length, scenario.part_chamfer_m)
        return Convex(InMemoryMesh(mesh_file=MemoryFile(text, ".obj", "part")))
    return Cylinder(ACTUATOR_RADIUS, length)


def _register_part(plant, body, X_BC, scenario: Ur10AssemblyScenario):
    shape = _part_shape(scenario)
    plant.RegisterVisualGeometry(
        body, X_BC, shape, "actuator_part_visual", np.array((0.8, 0.8, 0.85, 1))
    )
    return plant.RegisterCollisionGeometry(
        body,
        X_BC,
        shape,
        "actuator_part_collision",
        contact_properties(stiffness=scenario.contact_stiffness),
    )


def add_actuator_part(plant, tool, scenario: Ur10AssemblyScenario):
    """The actuator tube as the tool's working end (module docstring).

    Returns the part's collision geometry id; the peg's own collision
    geometry stays on the body (:func:`peg_geometries` names it, to be
    excluded from the housing).  Rigid on the peg's body; with
    ``scenario.compliant_wrist`` see :func:`add_compliant_part`.
    """
    X_SC = RigidTransform([0.0, 0.0, tool.length - 0.5 * scenario.part_length_m])
    return _register_part(plant, tool.body, X_SC, scenario)


WRIST_LINK_MASS = 1e-3
"""Mass of each of the compliance device's three intermediate links [kg]
(the chain of four joints needs bodies between them; 1 g each, a
sphere of 5 mm, keeps the articulated inertias regular)."""


@dataclass(frozen=True, eq=False)
class CompliantPart:
    """What :func:`add_compliant_part` added.

    Attributes:
        body: the part's body P, its origin at the compliance centre (the
            part's tip, E at zero deflection), z along the tool.
        geometry_id: the part's collision geometry.
        joints: prismatic x, prismatic y, revolute x, revolute y (tool
            axes, at the centre), in the tool's model instance.
        mass: the moving mass below the device (part and links) [kg].
        p_SCm: its centre of mass at zero deflection, in S [m].
        lateral_stiffness: of the device at the centre [N/m].
    """

    body: object
    geometry_id: object
    joints: tuple
    mass: float
    p_SCm: np.ndarray
    lateral_stiffness: float


def add_compliant_part(plant, tool, scenario: Ur10AssemblyScenario) -> CompliantPart:
    """The part on a remote-centre-compliance device under the peg's body.

    A chain peg -> prismatic x -> prismatic y -> revolute x -> revolute y
    -> part, all joint frames at the compliance centre (E, the part's tip
    at zero deflection; tool axes), each joint with a linear spring
    (PrismaticSpring, RevoluteSpring) and its damping: a lateral force at
    the tip translates the part, a moment about the tip turns it (the
    RCC's decoupling).  Axial and torsional directions are rigid (the
    device's axial stiffness is orders above its lateral one).  The bodies
    are in the tool's model instance, so the arm's state stays the arm's
    joints only and the replay (which sets the arm's positions) draws the
    part undeflected.
    """
    instance = tool.body.model_instance()
    length = scenario.part_length_m
    X_SE = tool.frame_E.GetFixedPoseInBodyFrame()
    link_inertia = SpatialInertia.SolidSphereWithMass(WRIST_LINK_MASS, 0.005)
    names = ("wrist_x", "wrist_y", "wrist_rx")
    links = [plant.AddRigidBody(f"{n}_link", instance, link_inertia) for n in names]
    # The part's inertia about its tip P: a solid cylinder of part_mass_kg
    # (its centre C at -length/2 along z from the tip).
    p_PC = np.array((0.0, 0.0, -0.5 * length))
    M_CC = SpatialInertia.SolidCylinderWithMass(
        scenario.part_mass_kg, ACTUATOR_RADIUS, length, [0.0, 0.0, 1.0]
    )
    part = plant.AddRigidBody("actuator_part", instance, M_CC.Shift(-p_PC))
    centre = plant.AddFrame(
        FixedOffsetFrame("wrist_centre", tool.body.body_frame(), X_SE)
    )
    k, kr = scenario.wrist_lateral_stiffness, scenario.wrist_rotational_stiffness
    c, cr = scenario.wrist_lateral_damping, scenario.wrist_rotational_damping
    parents = [centre, *(link.body_frame() for link in links)]
    children = [*(link.body_frame() for link in links), part.body_frame()]
    joints = []
    for i, (parent, child) in enumerate(zip(parents, children)):
        axis = np.eye(3)[i % 2]
        if i < 2:
            joint = plant.AddJoint(
                PrismaticJoint(f"wrist_{'xy'[i]}", parent, child, axis, damping=c)
            )
            plant.AddForceElement(PrismaticSpring(joint, 0.0, k))
        else:
            joint = plant.AddJoint(
                RevoluteJoint(f"wrist_r{'xy'[i % 2]}", parent, child, axis, damping=cr)
            )
            plant.AddForceElement(RevoluteSpring(joint, 0.0, kr))
        joints.append(joint)
    geometry = _register_part(plant, part, RigidTransform(p_PC), scenario)
    mass = scenario.part_mass_kg + len(links) * WRIST_LINK_MASS
    p_SCm = X_SE.translation() + scenario.part_mass_kg * p_PC / mass
    return CompliantPart(
        body=part,
        geometry_id=geometry,
        joints=tuple(joints),
        mass=mass,
        p_SCm=p_SCm,
        lateral_stiffness=float(k),
    )


def sensor_tool(tool, compliant: CompliantPart | None):
    """The tool as the wrist sensor's load compensation sees it: the peg
    and, with the compliant wrist, the part below the device at zero
    deflection (a real cell identifies the whole payload under the
    sensor).  The controller's model keeps the peg only
    (:func:`~kinrefine.systems.stiff_arm.make_controller_plant` rebuilds the
    tool by kind): module docstring, "The compliant wrist"."""
    if compliant is None:
        return tool
    mass = tool.mass + compliant.mass
    p_SCm = (tool.mass * tool.p_SCm + compliant.mass * compliant.p_SCm) / mass
    return dataclasses.replace(tool, mass=mass, p_SCm=p_SCm)


def peg_geometries(plant, tool, part) -> GeometrySet:
    """The tool body's collision geometries other than the part, as a set.

    Read from the plant and copied into the GeometrySet at once: the ids
    GetCollisionGeometriesForBody returns refer into the plant's own
    vector, and a geometry registered on the body later reallocates it
    (a list taken before the part was registered read the *part's* id
    afterwards, so the housing was filtered against the part and collided
    with the peg's box).
    """
    ids = plant.GetCollisionGeometriesForBody(tool.body)
    return GeometrySet([i for i in ids if i != part])


def add_ur10_scene(builder, scenario: Ur10AssemblyScenario) -> dict:
    """The station's plant (1 ms) and SceneGraph in ``builder``, finalized:
    the UR10, the peg with the actuator part, the displaced housing, and
    the filter that keeps the peg's box out of the housing (only the part
    touches it).  Also what the replay draws.

    With ``scenario.compliant_wrist`` the part is its own body on the
    device (:func:`add_compliant_part`) and is kept off the peg and the arm
    too.

    Returns {"plant", "scene_graph", "robot", "tool", "part" (its collision
    geometry), "compliant" (:class:`CompliantPart` or None), "part_body",
    "housing", "X_WH"}.
    """
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=TIME_STEP)
    robot = add_ur10(plant)
    tool = add_tool(
        plant, robot, "peg", point_contact_stiffness=scenario.contact_stiffness
    )
    compliant = None
    if scenario.compliant_wrist:
        compliant = add_compliant_part(plant, tool, scenario)
        part = compliant.geometry_id
    else:
        part = add_actuator_part(plant, tool, scenario)
    X_WH = housing_pose(scenario)
    housing = add_actuator_housing(
        plant,
        X_WH=X_WH,
        clearance=scenario.clearance_m,
        depth=scenario.bore_depth_m,
        stiffness=scenario.contact_stiffness,
    )
    plant.Finalize()
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeBetween(
            peg_geometries(plant, tool, part),
            GeometrySet(list(housing.collision_geometry_ids)),
        )
    )
    if compliant is not None:
        # The part overlaps the peg's box and starts at the flange: keep it
        # off the peg and the arm (bodies joined through the device's links
        # are not adjacent, so SceneGraph would let them collide).
        arm_bodies = [
            plant.get_body(i) for i in plant.GetBodyIndices(robot.model_instance)
        ]
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeBetween(
                GeometrySet([part]),
                plant.CollectRegisteredGeometries([*arm_bodies, tool.body]),
            )
        )
    return {
        "plant": plant,
        "scene_graph": scene_graph,
        "robot": robot,
        "tool": tool,
        "part": part,
        "compliant": compliant,
        "part_body": tool.body if compliant is None else compliant.body,
        "housing": housing,
        "X_WH": X_WH,
    }


def estimated_schedule(dmp: CartesianDmp, scenario: Ur10AssemblyScenario):
    """The GainSchedulerParams of ``gain_schedule: estimated``: K_l from
    :data:`~kinrefine.diagrams.ur10_gain_schedule.UR10_LEARNING_BOUND`
    capped at kappa = ``free_space_learning_fraction`` against the estimate
    (where passes still converge), k1 and k2 from the rim's phase loop (the
    scenario's k1, k2 at most), both at ``schedule_margin``; the estimate
    floored at the operator's hand."""
    part_mass = 0.0
    if scenario.compliant_wrist:
        part_mass = scenario.part_mass_kg + 3 * WRIST_LINK_MASS
    model, _ = rim_phase_model(
        dmp,
        top_z=housing_pose(scenario).translation()[2],
        contact_stiffness=scenario.contact_stiffness,
        moving_mass_extra=part_mass,
        time_step=TIME_STEP,
    )
    gains = scenario.phase_controller
    return GainSchedulerParams(
        margin=scenario.schedule_margin,
        dead_zone=ESTIMATOR_DEAD_ZONE,
        minimum_stiffness=scenario.operator.translational_stiffness,
        learning_bound=UR10_LEARNING_BOUND,
        pass_fraction=scenario.free_space_learning_fraction,
        phase=PhaseSchedule(
            model,
            margin=scenario.schedule_margin,
            k1_max=gains.k1,
            k2_max=gains.k2,
        ),
        dimension=3,
    )


def make_ur10_station(
    dmp: CartesianDmp,
    scenario: Ur10AssemblyScenario,
    *,
    K_l=None,
    target_for: CartesianDmp | None = None,
    meshcat=None,
) -> Ur10Station:
    """Build the UR10 assembly station around ``dmp``.

    Args:
        dmp: the policy the stack runs and refines.
        scenario: the session's parameters.
        K_l: the learner's gain (6,); default :func:`learning_gain`.
        target_for: the policy the intended path is made from (the
            original one; default ``dmp``).
        meshcat: a Meshcat to draw the station in, or None.
    """
    scenario = with_method(scenario, PAPER_METHOD)
    original = dmp if target_for is None else target_for
    builder = DiagramBuilder()
    scene = add_ur10_scene(builder, scenario)
    plant, robot, tool, X_WH = (scene[k] for k in ("plant", "robot", "tool", "X_WH"))
    compliant = scene["compliant"]
    # The sensor compensates the whole payload under it; the arm's
    # controller rebuilds the peg only (sensor_tool).
    arm = make_stiff_arm(
        builder, plant, robot, sensor_tool(tool, compliant), StiffArmParams()
    )
    target = intended_path(original, scenario)
    K_l = learning_gain(dmp, scenario) if K_l is None else np.asarray(K_l, float)
    stack = add_wrench_stack(
        builder,
        dmp,
        RlsParams(
            K_l=tuple(K_l),
            regressor=built_in(scenario, PAPER_METHOD, "regressor", "filtered"),
        ),
        displacement="d_prime",
        phase_params=scenario.phase_controller,
        min_speed=FS_MIN_SPEED,
    )
    legs, pass_of_leg = _legs(scenario)
    operator = add_operator(builder, target, legs, scenario.operator)
    drive = add_drive(builder, scenario.phase_controller, scenario.force_limit_N)
    X_SE = tool.frame_E.GetFixedPoseInBodyFrame()
    at_tcp = builder.AddSystem(SensorWrenchAtTcp(X_SE))
    velocity = builder.AddSystem(TcpVelocity(tool.body.index(), X_SE.translation()))
    contact = builder.AddSystem(ContactForceOnBody(scene["part_body"].index()))
    add_hand(builder, plant, operator, tool.body, X_SE.translation())

    connect = builder.Connect
    for name in ("p_WD", "quaternion_WD"):
        connect(stack.GetOutputPort(name), arm.desired_pose.GetInputPort(name))
    connect(plant.get_body_poses_output_port(), velocity.GetInputPort("body_poses"))
    connect(
        plant.get_body_spatial_velocities_output_port(),
        velocity.GetInputPort("body_spatial_velocities"),
    )
    measured = {
        "p_WT": arm.p_WT_output(),
        "quaternion_WT": arm.quaternion_WT_output(),
        "V_WT": velocity.GetOutputPort("V_WT"),
    }
    connect_by_name(builder, operator, measured)
    connect(measured["quaternion_WT"], stack.GetInputPort("quaternion_WT"))
    connect(stack.GetOutputPort("progress"), operator.GetInputPort("progress"))
    connect(arm.F_S_output(), at_tcp.GetInputPort("F_S"))
    # Variant (b): the stack reads the sensor (hand and contact), not the
    # hand; the drive adds its virtual push for autonomous execution.
    connect_drive(
        builder,
        drive,
        stack,
        wrench_T=at_tcp.GetOutputPort("F_T"),
        quaternion_WT=measured["quaternion_WT"],
        F_S=arm.F_S_output(),
    )
    connect(
        plant.get_contact_results_output_port(),
        contact.GetInputPort("contact_results"),
    )

    logged = {
        "p_WT": measured["p_WT"],
        "quaternion_WT": measured["quaternion_WT"],
        "contact": contact.GetOutputPort("f_W"),
        "F_T": at_tcp.GetOutputPort("F_T"),
        **session_ports(stack, operator),
        # For the Meshcat replay (kinrefine.analysis.replay).
        "q": plant.get_state_output_port(robot.model_instance),
    }
    if compliant is not None:
        # The device's deflection: x, y [m], rx, ry [rad], then velocities.
        logged["wrist"] = plant.get_state_output_port(tool.body.model_instance())
    scheduler = None
    if scenario.gain_schedule == "estimated":
        scheduler = add_gain_scheduler(
            builder,
            estimated_schedule(original, scenario),
            p_WT=measured["p_WT"],
            quaternion_WT=measured["quaternion_WT"],
            F_T=at_tcp.GetOutputPort("F_T"),
            nu=stack.GetOutputPort("nu"),
            time_step=TIME_STEP,
        )
        logged["k_env_hat"] = scheduler.GetOutputPort("k_env_hat")
    loggers = add_loggers(builder, logged)
    add_visualizer(builder, scene["scene_graph"], meshcat)
    diagram = builder.Build()
    return Ur10Station(
        diagram=diagram,
        plant=plant,
        scene_graph=scene["scene_graph"],
        robot=robot,
        tool=tool,
        arm=arm,
        housing=scene["housing"],
        part_geometry_id=scene["part"],
        compliant=compliant,
        stack=stack,
        operator=operator,
        drive=drive,
        loggers=loggers,
        pass_of_leg=pass_of_leg,
        target=target,
        X_WH=X_WH,
        dmp=dmp,
        K_l=np.asarray(K_l, float),
        ports=measured,
        scheduler=scheduler,
    )


def solve_start_configuration(station: Ur10Station, plant_context) -> np.ndarray:
    """Joint angles with E at the policy's start pose (IK from q_home)."""
    X_WE = policy_start_pose(station.dmp)
    if station.compliant is not None:
        # The plant has the device's joints too: solve on the controller's
        # (arm and peg, the same kinematics of E).
        arm = station.arm
        return solve_start_ik(
            arm.controller_plant,
            arm.controller_plant.CreateDefaultContext(),
            arm.controller_tool.frame_E,
            X_WE,
            station.robot,
            "UR10",
        )
    return solve_start_ik(
        station.plant, plant_context, station.tool.frame_E, X_WE, station.robot, "UR10"
    )


def start_run(station: Ur10Station) -> StationRun:
    """The station in a fresh Simulator at the start configuration, ready
    for a session or a replay."""
    return start_station(station, solve_start_configuration)


AUTONOMY = {"chunk": 0.02, "settle_s": 0.5, "after_trip_s": 0.2}
"""How the policy runs on its own (:func:`~kinrefine.diagrams.session.
run_autonomously`): half a second for the transformation system to settle
onto the end pose (tau / 12.5 = 0.4 s); after a trip, 0.2 s for the stop
to settle (the contact's push backs the policy off)."""


def contact_oscillation(
    times, force, *, window_s: float = 0.1, smoothing_s: float = 0.05
) -> dict:
    """The stability criterion of the contact force: no growing oscillation.

    The oscillation is |f| minus its centred moving average over
    ``smoothing_s`` (the slow part the operator and the path set); its RMS
    over consecutive windows of ``window_s`` is the amplitude a(k).  Over
    the samples in contact (|f| > 0.5 N, windows with contact only):

    * ``amplitude_max_N``: max a(k);
    * ``growth``: a of the last contact window over a of the first (> 1:
      the oscillation grew);
    * ``stable``: amplitude_max_N below 2 N (a tenth of the operator's
      20 N push; a 1 kHz chatter between contact and separation at
      3.75e4 N/m is tens of newtons) and growth <= 1.

    Returns the dict above; with no contact, amplitude 0, growth 1, stable.
    """
    times = np.asarray(times, float)
    force = np.asarray(force, float)
    dt = float(np.median(np.diff(times))) if times.size > 1 else TIME_STEP
    width = max(1, round(smoothing_s / dt))
    kernel = np.ones(width) / width
    # Padded with the end values: zero padding would read the ends of a
    # contact as a jump.
    padded = np.pad(force, (width // 2, width - 1 - width // 2), mode="edge")
    slow = np.convolve(padded, kernel, mode="valid")
    fast = force - slow
    per_window = max(1, round(window_s / dt))
    amplitudes = []
    for start in range(0, force.size - per_window + 1, per_window):
        chunk = slice(start, start + per_window)
        if np.all(force[chunk] > 0.5):
            amplitudes.append(float(np.sqrt(np.mean(fast[chunk] ** 2))))
    if not amplitudes:
        return {"amplitude_max_N": 0.0, "growth": 1.0, "stable": True, "windows": 0}
    growth = amplitudes[-1] / max(amplitudes[0], 1e-9)
    peak = max(amplitudes)
    return {
        "amplitude_max_N": peak,
        "growth": growth,
        "stable": bool(peak < 2.0 and growth <= 1.0),
        "windows": len(amplitudes),
    }


@dataclass(kw_only=True)
class Ur10AssemblyResult(SessionResult):
    """Everything the session produced
    (:class:`~kinrefine.diagrams.session.SessionResult`): also the
    housing's pose X_WH, the bore's radius, depth and clearance, and the
    replay's logs."""

    X_WH: RigidTransform
    bore: dict
    replay_logs: dict
    scenario: Ur10AssemblyScenario | None = None


def _window(times, start, end):
    return (times > start) & (times <= end)


def _contact_magnitude(logs) -> np.ndarray:
    return np.linalg.norm(logs["contact"].data(), axis=0)


def contact_after_session(scenario: Ur10AssemblyScenario, stiffened: bool):
    """``scenario`` with the contact stiffness its session ended on (the
    jump's, if the session ``stiffened``)."""
    if scenario.stiffness_jump_factor == 1.0 or not stiffened:
        return scenario
    return dataclasses.replace(
        scenario,
        contact_stiffness=scenario.contact_stiffness * scenario.stiffness_jump_factor,
        stiffness_jump_factor=1.0,
    )


def stiffen_contact(station: Ur10Station, run, scenario: Ur10AssemblyScenario):
    """The housing and the part take ``stiffness_jump_factor`` times their
    point stiffness in the running simulation (1: nothing changes)."""
    if scenario.stiffness_jump_factor == 1.0:
        return
    scene_graph = station.scene_graph
    set_point_stiffness(
        scene_graph,
        scene_graph.GetMyMutableContextFromRoot(run.root),
        station.plant.get_source_id(),
        (*station.housing.collision_geometry_ids, station.part_geometry_id),
        scenario.contact_stiffness * scenario.stiffness_jump_factor,
    )


def _depth(station: Ur10Station, logs, when: float) -> float:
    """Depth of E (the part's tip) below the bore's entry at ``when`` [m]."""
    times = logs["p_WT"].sample_times()
    k = int(np.clip(np.searchsorted(times, when), 0, times.size - 1))
    p_HE = station.X_WH.inverse() @ logs["p_WT"].data()[:, k]
    return float(-p_HE[2])


def run_ur10_assembly(
    scenario: Ur10AssemblyScenario | None = None, *, progress=None
) -> Ur10AssemblyResult:
    """The session: the failing attempt, the guided passes, the replay.

    The learner's gain follows the operator's button (module docstring):
    ``free_space_learning_fraction`` while the robot's progress is below
    ``button_release_progress``, ``learning_fraction`` beyond it.

    ``progress``, if given, is called every 50 ms of simulated session with
    the simulated time [s] and the estimated fraction of the guided session
    done (:class:`~kinrefine.diagrams.pass_plan.LegProgress`), e.g. a
    :class:`~kinrefine.analysis.progress.ProgressReporter`.
    """
    scenario = Ur10AssemblyScenario() if scenario is None else scenario
    scenario = with_method(scenario, PAPER_METHOD)
    check_scenario_bounds(scenario, "ur10-assembly")
    dmp = fit_policy(scenario)
    station = make_ur10_station(dmp, scenario)
    run = start_run(station)
    wall_start = time.perf_counter()
    attempt = run_autonomously(run, 1.5 * dmp.tau, **AUTONOMY)
    resyncs = station.stack.GetOutputPort("resynchronisations")
    session = GuidedSession(
        run.simulator,
        station.stack,
        run.stack_context,
        dmp,
        snapshot_extra=lambda: {
            "resynchronisations": float(resyncs.Eval(run.stack_context)[0])
        },
        first_extra={"resynchronisations": 0.0},
    )

    K_free = learning_gain(dmp, scenario, scenario.free_space_learning_fraction)
    K_contact = learning_gain(
        dmp, scenario, reference_stiffness=effective_contact_stiffness(station)
    )
    if not scenario.contact_learns_orientation:
        K_contact[3:] = 0.0
    nu_port = station.stack.GetOutputPort("nu")
    if station.scheduler is not None:
        scheduler_context = station.scheduler.GetMyContextFromRoot(run.root)
        scheduler_port = {
            name: station.scheduler.GetOutputPort(name)
            for name in ("K_l", "phase_gains")
        }
    station.operator.TakeHold(run.operator_context, run.progress())
    watch = LegProgress(
        progress,
        station.operator.plan,
        scenario.operator.turn_pause,
        start=run.progress(),
        start_time=run.time,
    )
    session_end = attempt["end"] + scenario.max_session_time
    stiffened = []

    def advance(dt):
        # The paper's wrist button (free-space gain until the release
        # progress, the contact gain after it), the gain following |nu|,
        # set every gain_period_s.
        stop = run.time + dt
        # The contact stiffens when the operator starts the jump's pass.
        if not stiffened and station.pass_of_leg[run.leg()] + 1 >= (
            scenario.stiffness_jump_pass
        ):
            stiffened.append(run.time)
            stiffen_contact(station, run, scenario)
        while run.time < stop - 1e-9:
            nu = nu_port.Eval(run.stack_context)[0]
            K = scheduled_gain(K_free, K_contact, run.progress(), nu, scenario)
            if station.scheduler is not None:
                K[:3] = scheduler_port["K_l"].Eval(scheduler_context)[0]
                station.stack.SetPhaseGains(
                    run.stack_context,
                    *scheduler_port["phase_gains"].Eval(scheduler_context),
                )
            station.stack.SetGain(run.stack_context, K)
            run.simulator.AdvanceTo(min(run.time + scenario.gain_period_s, stop))

    session.run(
        lambda: watch(run.time, run.leg()),
        station.pass_of_leg,
        keep_going=lambda: run.time < session_end,
        advance=advance,
        velocity_pass=False,
    )
    snapshots, session_end, refined = session.snapshots, session.end, session.refined
    session_wall = time.perf_counter() - wall_start
    logs = collect_logs(station.loggers, run.root)

    times = logs["contact"].sample_times()
    contact = _contact_magnitude(logs)
    metrics = {"scenario": scenario_dict(scenario)}
    metrics.update(method_metrics(scenario, PAPER_METHOD))
    metrics["contact_stiffness_N_per_m"] = effective_contact_stiffness(station)
    metrics["initial_attempt"] = attempt_metrics(
        attempt,
        depth_m=_depth(station, logs, attempt["end"]),
        max_force_N=float(contact[_window(times, 0.0, attempt["end"])].max()),
    )
    force = force_window(times, contact)

    def between(index, previous, snapshot):
        window = _window(times, previous, snapshot["time"])
        return {
            **force(index, previous, snapshot),
            "stability": contact_oscillation(times[window], contact[window]),
            "resynchronisations": snapshot["resynchronisations"]
            - snapshots[index - 1]["resynchronisations"],
            "lateral_error_m": lateral_errors(snapshot["policy"], station),
            "wrist_deflection_max_m": wrist_deflection(
                logs, previous, snapshot["time"]
            ),
        }

    metrics["passes"] = pass_metrics(snapshots, station.target, attempt["end"], between)
    metrics["passes"][0]["lateral_error_m"] = lateral_errors(dmp, station)

    # The replay meets the contact the session ended on.
    replay, replay_logs = replay_policy(
        refined, contact_after_session(scenario, bool(stiffened)), target_for=dmp
    )
    metrics["final_replay"] = replay
    metrics["simulation"] = simulation_metrics(
        session_end + replay["duration_s"], session_wall + replay["wall_s"]
    )
    housing = station.housing
    return Ur10AssemblyResult(
        metrics=metrics,
        initial_policy=dmp,
        refined_policy=refined,
        target=station.target,
        X_WH=station.X_WH,
        bore={
            "radius": housing.radius,
            "depth": housing.depth,
            "clearance": housing.clearance,
        },
        logs=logs,
        replay_logs=replay_logs,
        snapshots=snapshots,
        scenario=scenario,
    )


LATERAL_PROGRESS = (0.7, 0.8, 0.85, 0.87, 0.88, 0.9, 0.95, 1.0)
"""Where :func:`lateral_errors` reads the policy: the hover, the descent,
the entry (0.88) and the bore."""


def lateral_errors(policy: CartesianDmp, station: Ur10Station) -> dict:
    """Horizontal distance of ``policy`` (nu = 1) to the intended path at
    the progress values of :data:`LATERAL_PROGRESS` [m], keyed "0.88" etc."""
    rollout = policy.rollout(TIME_STEP, 1.0, duration=policy.tau)
    errors = {}
    for sigma in LATERAL_PROGRESS:
        k = min(int(np.searchsorted(rollout.progress, sigma)), len(rollout.p) - 1)
        target, _ = station.target.pose(sigma)
        errors[f"{sigma:g}"] = float(np.linalg.norm((target - rollout.p[k])[:2]))
    return errors


def effective_contact_stiffness(station: Ur10Station) -> float:
    """k of the part against the housing in series with the arm at E [N/m].

    The part's and the housing's point stiffnesses in series
    (:func:`~kinrefine.models.environments.effective_normal_stiffness`),
    then in series with the arm's lateral stiffness at E at q_home
    (:func:`~kinrefine.systems.stiff_arm.tcp_compliance`, x and y mean):
    what a lateral shift of the desired path meets in the bore.  With the
    compliant wrist, the device's lateral stiffness is in series too.
    """
    arm = station.arm
    context = arm.controller_plant.CreateDefaultContext()
    compliance = tcp_compliance(
        arm.controller_plant, context, arm.controller_tool.frame_E, arm.kp
    )
    k_arm = 2.0 / (compliance[0, 0] + compliance[1, 1])
    k_contact = effective_normal_stiffness(
        station.housing.stiffness, station.housing.stiffness
    )
    k = effective_normal_stiffness(k_contact, k_arm)
    if station.compliant is not None:
        k = effective_normal_stiffness(k, station.compliant.lateral_stiffness)
    return float(k)


def wrist_deflection(logs, start: float, end: float) -> float:
    """Largest lateral deflection of the compliant wrist in (start, end] [m]
    (0 without the device)."""
    if "wrist" not in logs:
        return 0.0
    times = logs["wrist"].sample_times()
    window = _window(times, start, end)
    if not np.any(window):
        return 0.0
    xy = logs["wrist"].data()[0:2, window]
    return float(np.linalg.norm(xy, axis=0).max())


def replay_policy(
    policy: CartesianDmp,
    scenario: Ur10AssemblyScenario,
    *,
    target_for: CartesianDmp,
) -> tuple[dict, dict]:
    """Execute ``policy`` at nu_cmd = 1 on a fresh station, without operator.

    Returns the metrics (``depth_m``, ``max_force_N``, ``tripped``,
    ``success``, ``duration_s``, ``wall_s``, ``realtime_factor``,
    ``stability``) and the logs.  ``success`` is the scenario's metric:
    the guard did not trip, the depth is within ``depth_tolerance_m`` of
    ``insertion_depth_m``, the peak contact force is below
    ``force_limit_N`` and :func:`contact_oscillation` finds the contact
    stable.
    """
    scenario = with_method(scenario, PAPER_METHOD)
    quiet = dataclasses.replace(scenario, passes=[])
    station = make_ur10_station(policy, quiet, target_for=target_for)
    outcome, logs = replay_autonomously(
        start_run(station), 2.0 * policy.tau, **AUTONOMY
    )
    times = logs["contact"].sample_times()
    contact = _contact_magnitude(logs)
    depth = _depth(station, logs, outcome["end"])
    window = _window(times, outcome["start"], outcome["end"])
    max_force = float(contact[window].max()) if np.any(window) else 0.0
    stability = contact_oscillation(times[window], contact[window])
    success = (
        not outcome["tripped"]
        and abs(depth - scenario.insertion_depth_m) <= scenario.depth_tolerance_m
        and max_force < scenario.force_limit_N
        and stability["stable"]
    )
    return (
        {
            "depth_m": depth,
            "max_force_N": max_force,
            "tripped": outcome["tripped"],
            "success": bool(success),
            **outcome_timing(outcome),
            "stability": stability,
            "wrist_deflection_max_m": wrist_deflection(
                logs, outcome["start"], outcome["end"]
            ),
        },
        logs,
    )


def write_outputs(result: Ur10AssemblyResult, out) -> list[Path]:
    """metrics.json, the paths with the bore and the contact force under ``out``."""
    return write_session_outputs(
        result.metrics,
        out,
        [
            ("paths", lambda path: plot_paths(result, path)),
            ("forces", lambda path: plot_forces(result, path)),
        ],
    )


def plot_paths(result: Ur10AssemblyResult, path_without_suffix) -> list[Path]:
    """Original and refined paths of E near the housing, the intended one,
    and the band the part's axis fits in (the bore's clearance about its
    axis, from the entry to the bottom): the bore's walls themselves are
    20 mm off, outside the view."""
    # Lazy: matplotlib (under the style) takes longer to import than the
    # scenario itself, and only the figures need it.
    import matplotlib.pyplot as plt

    from kinrefine.diagrams.style import DOUBLE_COLUMN_WIDTH, paper_style, save_figure

    centre = result.X_WH.translation()
    policies = pass_policies(result.initial_policy, result.snapshots)
    with paper_style():
        figure, axes = plt.subplots(
            1, 2, figsize=(DOUBLE_COLUMN_WIDTH, 3.2), layout="constrained"
        )
        for ax, i in zip(axes, (0, 1)):
            draw_policy_paths(
                ax, policies, result.target, TIME_STEP, plane=(i, 2), from_progress=0.75
            )
            draw_bore_section(
                ax,
                centre[i],
                centre[2],
                result.bore["clearance"],
                result.bore["depth"],
                "where the part's axis fits (clearance)",
            )
            ax.set_xlim(centre[i] - 0.01, centre[i] + 0.01)
            ax.set_xlabel("xyz"[i] + " of E [m]")
            ax.set_ylabel("z of E [m]")
        # Below the axes: inside, it would hide the paths' turn to the bore.
        figure.legend(
            *axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=3
        )
        return save_figure(figure, path_without_suffix)


def plot_forces(result: Ur10AssemblyResult, path_without_suffix) -> list[Path]:
    """Contact force and progress over the session and the replay."""
    return plot_session_signals(
        [
            ("session", result.logs, _contact_magnitude(result.logs)),
            (
                "final replay",
                result.replay_logs,
                _contact_magnitude(result.replay_logs),
            ),
        ],
        result.metrics["scenario"]["force_limit_N"],
        path_without_suffix,
        force_ylabel="contact |f| [N]",
        signals=("progress", "nu"),
    )


__all__ = [
    "PAPER_METHOD",
    "Ur10AssemblyResult",
    "Ur10AssemblyScenario",
    "Ur10Station",
    "assembly_demonstration",
    "contact_oscillation",
    "effective_contact_stiffness",
    "fit_policy",
    "housing_pose",
    "intended_path",
    "lateral_errors",
    "make_ur10_station",
    "replay_policy",
    "run_ur10_assembly",
    "scheduled_gain",
    "write_outputs",
]
