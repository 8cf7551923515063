"""The Panda peg-in-hole station (Section IV, experiment 1): :func:`make_panda_station`.

A MultibodyPlant (1 ms) and SceneGraph with the Panda
(:func:`~kinrefine.models.panda.add_panda`), the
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

:func:`add_pih_scene` alone (robot, peg, hole) serves the replay.  Usage::

    scenario = PandaPihScenario()
    demo = peg_in_hole_approach()
    dmp = CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=scenario.num_kernels)
    station = make_panda_station(dmp, scenario)
    run = start_run(station)  # a Simulator at the policy's start pose
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import FixedOffsetFrame
from pydrake.systems.framework import DiagramBuilder

from kinrefine.diagrams.methods import with_method
from kinrefine.diagrams.panda_pih_scenario import (
    FS_MIN_SPEED,
    PANDA_PIH_GAINS,
    PAPER_METHOD,
    PandaPihScenario,
    grasp_displacement,
    hole_pose,
    intended_path,
    nominal_tcp,
)
from kinrefine.diagrams.station import (
    TIME_STEP,
    Station,
    StationRun,
    add_guided_compliant_arm,
    add_loggers,
    build_station,
    connect_by_name,
    connect_drive,
    operator_legs,
    policy_start_pose,
    session_ports,
    solve_start_ik,
    start_station,
)
from kinrefine.models.environments import add_peg_hole
from kinrefine.models.panda import add_panda
from kinrefine.models.tools import add_tool
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.ft_sensor import FtSensorOptions, WristForceTorqueSensor
from kinrefine.systems.human_operator import Leg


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

    legs, pass_of_leg = _legs(scenario)
    X_SE = X_FS.inverse() @ X_FE
    arm = add_guided_compliant_arm(
        builder,
        plant,
        robot,
        dmp,
        scenario,
        frame_E=frame_E,
        gains=PANDA_PIH_GAINS,
        min_speed=FS_MIN_SPEED,
        target=target,
        legs=legs,
        hand_body=tool.body,
        p_BQ=X_SE.translation(),
        feel_tangent=scenario.operator_feels_tangent,
    )
    controller, stack, operator, drive, measured = arm[:5]
    sensor = builder.AddSystem(
        WristForceTorqueSensor.ForTool(
            tool, FtSensorOptions(period=TIME_STEP, gravity_compensation=True)
        )
    )
    connect = builder.Connect
    connect_by_name(builder, stack, measured)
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
    return build_station(
        PandaStation,
        builder,
        scene,
        meshcat,
        **arm._asdict(),
        tool=tool,
        frame_E=frame_E,
        sensor=sensor,
        loggers=loggers,
        pass_of_leg=pass_of_leg,
        target=target,
        X_WH=X_WH,
        X_EP=X_EP,
        dmp=dmp,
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


__all__ = [
    "PandaStation",
    "add_pih_scene",
    "make_panda_station",
    "solve_start_configuration",
    "start_run",
]
