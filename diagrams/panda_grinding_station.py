"""The Panda shoe-grinding station (Section IV, experiment 2), built by
:func:`make_grinding_station`.

A MultibodyPlant (1 ms) and SceneGraph with the Panda
(:func:`~kinrefine.models.panda.add_panda`), the
grinder (:func:`~kinrefine.models.tools.add_tool`, kind ``grinder``: E at
the drum's centre, the drum's flat end face 15 mm beyond it is the
working surface), one shoe last
(:func:`~kinrefine.models.environments.add_curved_surface`, variant
``first`` or ``second``); the
:class:`~kinrefine.systems.fs_impedance.FsImpedanceController` with the
paper's Panda gains (3000 N/m tangential, 500 N/m normal and binormal; 30
and 10 N m/rad) and ``F_ext_W`` disconnected (the compliant robot); the
:class:`~kinrefine.systems.refinement_stack.RefinementStack` in variant (a)
(nu from the operator's wrench, eq 18); the
:class:`~kinrefine.systems.human_operator.HumanOperator`, whose wrench acts
on the grinder at E; the :class:`~kinrefine.systems.autonomous_drive.
AutonomousDrive` to run the policy without the operator; the contact force
on the grinder (:class:`~kinrefine.systems.contact_pressing.
ContactForceOnBody`) and the learner's pressing offset
(:class:`~kinrefine.systems.contact_pressing.PressingOffset`).

:func:`add_grinding_scene` alone (robot, grinder, shoe) serves the replay.
Usage::

    scenario = PandaGrindingScenario()
    station = make_grinding_station(fit_policy(scenario), scenario)
    run = start_run(station, operator_holds=True)  # settled at the start
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Multiplexer,
)

from kinrefine.diagrams.methods import with_method
from kinrefine.diagrams.panda_grinding_scenario import (
    DRUM_FACE_OFFSET,
    GRINDING_GAINS,
    PAPER_METHOD,
    SHOE_VARIANTS,
    PandaGrindingScenario,
    intended_path,
)
from kinrefine.diagrams.pass_plan import legs_of_passes
from kinrefine.diagrams.station import (
    TIME_STEP,
    Station,
    StationRun,
    add_guided_compliant_arm,
    add_loggers,
    build_station,
    connect_drive,
    operator_legs,
    session_ports,
    solve_start_ik,
    start_station,
)
from kinrefine.models.environments import (
    CurvedSurface,
    add_curved_surface,
)
from kinrefine.models.panda import add_panda
from kinrefine.models.tools import add_tool
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.contact_pressing import ContactForceOnBody, PressingOffset
from kinrefine.systems.human_operator import (
    Leg,
)


def _legs(scenario: PandaGrindingScenario, with_operator: bool):
    if not with_operator:
        return operator_legs([], [])
    legs, pass_of_leg = legs_of_passes(scenario.passes)
    velocity = None
    if scenario.velocity_profile:
        knots = [[float(a), float(b)] for a, b in scenario.velocity_profile]
        # Back to the start first (a no-op after a pass that ends there).
        velocity = (
            Leg(to=0.0, speed=0.2),
            Leg(to=1.0, speed=knots[0][1], speed_profile=knots),
        )
    return operator_legs(legs, pass_of_leg, velocity)


@dataclass(kw_only=True)
class GrindingStation(Station):
    """The grinding :class:`~kinrefine.diagrams.station.Station`: also the
    grinder ``tool`` and the station's ``shoe``."""

    tool: object
    shoe: CurvedSurface


def add_grinding_scene(
    builder: DiagramBuilder, scenario: PandaGrindingScenario, shoe_variant: str
) -> dict:
    """The station's MultibodyPlant and SceneGraph in ``builder``: the Panda,
    the grinder and the ``shoe_variant`` shoe (finalized).  Also what the
    replay draws (:mod:`kinrefine.analysis.replay`).

    Returns a dict: ``plant``, ``scene_graph``, ``robot``, ``tool``, ``shoe``.
    """
    if shoe_variant not in SHOE_VARIANTS:
        raise ValueError(f"shoe_variant must be one of {SHOE_VARIANTS}")
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=TIME_STEP)
    robot = add_panda(plant)
    tool = add_tool(plant, robot, "grinder")
    shoe = add_curved_surface(
        plant,
        X_WH=scenario.X_WH,
        variant=shoe_variant,
        stiffness=scenario.contact_stiffness,
    )
    plant.Finalize()
    return {
        "plant": plant,
        "scene_graph": scene_graph,
        "robot": robot,
        "tool": tool,
        "shoe": shoe,
    }


def make_grinding_station(
    dmp: CartesianDmp,
    scenario: PandaGrindingScenario,
    *,
    shoe_variant: str = "second",
    with_operator: bool = True,
    meshcat=None,
) -> GrindingStation:
    """Build the grinding station around ``dmp`` with one shoe.

    Args:
        dmp: the policy the stack runs and refines.
        scenario: the session's parameters.
        shoe_variant: "first" or "second".
        with_operator: the scenario's pass plan for the hand; False for a
            replay station (the operator is then let go by the caller).
        meshcat: a Meshcat to draw the station in, or None.
    """
    if shoe_variant not in SHOE_VARIANTS:
        raise ValueError(f"shoe_variant must be one of {SHOE_VARIANTS}")
    scenario = with_method(scenario, PAPER_METHOD)
    builder = DiagramBuilder()
    scene = add_grinding_scene(builder, scenario, shoe_variant)
    plant, robot, tool, shoe = (scene[k] for k in ("plant", "robot", "tool", "shoe"))
    target = intended_path(scenario)

    legs, pass_of_leg = _legs(scenario, with_operator)
    arm = add_guided_compliant_arm(
        builder,
        plant,
        robot,
        dmp,
        scenario,
        frame_E=tool.frame_E,
        gains=GRINDING_GAINS,
        min_speed=scenario.fs_min_speed,
        target=target,
        legs=legs,
        hand_body=tool.body,
        # The hand holds the grinder at its far end.
        p_BQ=np.array((0.0, 0.0, tool.length)),
    )
    stack, operator, drive, measured = arm.stack, arm.operator, arm.drive, arm.ports
    contact = builder.AddSystem(ContactForceOnBody(tool.body.index()))
    depth = scenario.pressing_depth() if scenario.pressing_compensation else 0.0
    pressing = builder.AddSystem(PressingOffset(depth, scenario.contact_gate_N))

    connect = builder.Connect
    connect(plant.get_contact_results_output_port(), contact.get_input_port())
    connect(measured["p_WT"], pressing.GetInputPort("p_WT"))
    connect(contact.get_output_port(), pressing.GetInputPort("f_W"))
    connect(pressing.get_output_port(), stack.GetInputPort("p_WT"))
    connect(measured["quaternion_WT"], stack.GetInputPort("quaternion_WT"))
    # The guard watches the contact force, as [0; f] (the sensor's layout).
    no_torque = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    guard_input = builder.AddSystem(Multiplexer([3, 3]))
    connect(no_torque.get_output_port(), guard_input.get_input_port(0))
    connect(contact.get_output_port(), guard_input.get_input_port(1))
    connect_drive(
        builder,
        drive,
        stack,
        wrench_T=operator.GetOutputPort("wrench_T"),
        quaternion_WT=measured["quaternion_WT"],
        F_S=guard_input.get_output_port(),
    )

    loggers = add_loggers(
        builder,
        {
            "q": plant.get_state_output_port(robot.model_instance),
            "f_contact": contact.get_output_port(),
            "p_WE": measured["p_WT"],
            **session_ports(stack, operator),
        },
    )
    return build_station(
        GrindingStation,
        builder,
        scene,
        meshcat,
        **arm._asdict(),
        tool=tool,
        shoe=shoe,
        loggers=loggers,
        pass_of_leg=pass_of_leg,
        target=target,
        dmp=dmp,
    )


def solve_start_configuration(station: GrindingStation, plant_context) -> np.ndarray:
    """Joint angles with the policy's start orientation and the drum's face
    on the station's shoe at the path's start (IK from q_home)."""
    plant, robot = station.plant, station.robot
    x0 = station.dmp.initial_state()
    R_WE = RotationMatrix(Quaternion(x0[6:10] / np.linalg.norm(x0[6:10])))
    p_WP, n_W = station.shoe.path_point_W(0.0)
    p_WE = p_WP + DRUM_FACE_OFFSET * n_W
    return solve_start_ik(
        plant,
        plant_context,
        station.tool.frame_E,
        RigidTransform(R_WE, p_WE),
        robot,
        "Panda",
    )


START_SETTLE_S = 0.3
"""How long the arm rests on the shoe before a run starts [s] (:func:`start_run`)."""

START_SETTLED_SPEED = 2e-3
"""The drum's speed [m/s] under which the settled arm counts as at rest: the
drum creeps along the shoe at ~0.7 mm/s after 0.3 s (the contact's
regularized friction under the arm's tangential pull), down to 0.1 mm/s
after 2 s."""


def settled_start_configuration(station: GrindingStation) -> np.ndarray:
    """Joint angles of the arm at rest on the shoe at the path's start.

    The arm starts with the drum's face touching the shoe
    (:func:`solve_start_configuration`), the policy held (nu_cmd = 0, K_l
    = 0) and no hand, on a Simulator and context of its own, and rests for
    :data:`START_SETTLE_S`: the drum settles into the shoe under the arm's
    spring.

    Raises:
        RuntimeError: the arm still moves after the settling time.
    """
    rest = start_station(station, solve_start_configuration)
    station.stack.SetGain(rest.stack_context, np.zeros(6))
    station.drive.SetSpeed(rest.drive_context, 0.0)
    rest.simulator.AdvanceTo(START_SETTLE_S)
    plant, robot = station.plant, station.robot
    V_WE = station.controller.GetOutputPort("V_WE").Eval(rest.controller_context)
    speed = float(np.linalg.norm(V_WE[3:]))
    if not speed < START_SETTLED_SPEED:
        raise RuntimeError(
            f"the arm did not come to rest on the shoe in {START_SETTLE_S} s "
            f"(drum speed {speed:.2e} m/s, limit {START_SETTLED_SPEED:g})"
        )
    plant_context = plant.GetMyContextFromRoot(rest.root)
    return plant.GetPositions(plant_context, robot.model_instance).copy()


def start_run(station: GrindingStation, *, operator_holds: bool) -> StationRun:
    """The station at rest on the shoe (:func:`settled_start_configuration`).

    Placed with the face just touching the shoe, the arm's spring is
    stretched with no contact force against it: the policy's start lies
    about 19 mm beyond the second shoe along its normal and 4 mm aside.  A
    run from there would open with the drum dropping into the shoe and
    slipping, 18 N at the peak in a replay and 28 N in the session (the
    nominal force is 5 N), ringing for ~60 ms.  In a real experiment the
    tool rests on the workpiece before the run starts; so here.
    """
    q_rest = settled_start_configuration(station)
    return start_station(
        station, lambda station, plant_context: q_rest, operator_holds=operator_holds
    )


__all__ = [
    "START_SETTLED_SPEED",
    "START_SETTLE_S",
    "GrindingStation",
    "add_grinding_scene",
    "make_grinding_station",
    "settled_start_configuration",
    "solve_start_configuration",
    "start_run",
]
