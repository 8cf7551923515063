"""The UR10 assembly station (Section IV, experiment 3): :func:`make_ur10_station`.

A MultibodyPlant (1 ms) and SceneGraph with the UR10
(:func:`~kinrefine.models.ur10.add_ur10`) under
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
guard for autonomous execution.  :func:`add_ur10_scene` alone (robot,
tool, part, housing) serves the replay.  Usage::

    scenario = Ur10AssemblyScenario()
    station = make_ur10_station(fit_policy(scenario), scenario)
    run = start_run(station)  # a Simulator at the policy's start pose
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from pydrake.common import MemoryFile
from pydrake.geometry import (
    CollisionFilterDeclaration,
    Convex,
    Cylinder,
    GeometrySet,
    InMemoryMesh,
)
from pydrake.math import RigidTransform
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
    with_method,
)
from kinrefine.diagrams.pass_plan import legs_of_passes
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
from kinrefine.diagrams.ur10_scenario import (
    ESTIMATOR_DEAD_ZONE,
    FS_MIN_SPEED,
    PAPER_METHOD,
    Ur10AssemblyScenario,
    housing_pose,
    intended_path,
    learning_gain,
)
from kinrefine.models.environments import (
    ACTUATOR_RADIUS,
    Bore,
    add_actuator_housing,
    contact_properties,
)
from kinrefine.models.tools import add_tool
from kinrefine.models.ur10 import add_ur10
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.gain_scheduler import (
    GainScheduler,
    GainSchedulerParams,
    PhaseSchedule,
)
from kinrefine.systems.rls_learner import RlsParams
from kinrefine.systems.stiff_arm import StiffArmParams, make_stiff_arm
from kinrefine.systems.tcp_signals import (
    ContactForceOnBody,
    SensorWrenchAtTcp,
    TcpVelocity,
)


def _legs(scenario: Ur10AssemblyScenario):
    # No passes: an operator who never takes hold (the replay station).
    return operator_legs(*legs_of_passes(scenario.passes))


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
        controller=arm.controller,
        sensor=arm.ft_sensor,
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


__all__ = [
    "PART_SIDES",
    "WRIST_LINK_MASS",
    "CompliantPart",
    "Ur10Station",
    "add_actuator_part",
    "add_compliant_part",
    "add_ur10_scene",
    "estimated_schedule",
    "make_ur10_station",
    "part_obj",
    "peg_geometries",
    "sensor_tool",
    "solve_start_configuration",
    "start_run",
]
