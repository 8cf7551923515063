"""Environments: point-contact stiffness, clearances, surface geometry.

The tools are the real ones of kinrefine.models.tools, welded to a small
"carrier" body that stands in for an arm's flange: on a prismatic joint
where the test needs a known equilibrium (a free peg rocks on the single
corner contact of box-on-box point contact), free where it must fall.
"""

import math

import numpy as np
import pytest
from pydrake.geometry import Box, Cylinder, ProximityProperties
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, PrismaticJoint, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus

from kinrefine.models import environments
from kinrefine.models.environments import (
    DEFAULT_STIFFNESS,
    POLE_RADIUS,
    SHOE_SEMI_AXES,
    add_actuator_housing,
    add_curved_surface,
    add_peg_hole,
    add_pole_socket,
    effective_dissipation,
    effective_friction,
    effective_normal_stiffness,
    effective_stiffness_between,
)
from kinrefine.models.robot_model import RobotModel
from kinrefine.models.tools import add_tool

TIME_STEP = 1e-3
CARRIER_MASS = 0.1  # kg


def _empty():
    return np.zeros(0)


def _add_carrier(plant, kind, *, X_WF=None):
    """A carrier body holding tool ``kind``: free, or on a prismatic joint
    along z of the frame X_WF (tool axis = joint axis, pointing +z_F)."""
    carrier = plant.AddRigidBody(
        "carrier",
        plant.AddModelInstance("carrier"),
        SpatialInertia.SolidBoxWithMass(CARRIER_MASS, 0.02, 0.02, 0.02),
    )
    joint = None
    if X_WF is not None:
        frame_F = plant.AddFrame(FixedOffsetFrame("F", plant.world_frame(), X_WF))
        joint = plant.AddJoint(
            PrismaticJoint("z", frame_F, carrier.body_frame(), [0.0, 0.0, 1.0])
        )
        plant.AddJointActuator("z_actuator", joint)
    stand_in = RobotModel(
        name="carrier",
        model_instance=carrier.model_instance(),
        base_frame=plant.world_frame(),
        flange_frame=carrier.body_frame(),
        joint_names=(),
        q_home=_empty(),
        position_lower=_empty(),
        position_upper=_empty(),
        velocity_limits=_empty(),
        effort_limits=_empty(),
        num_positions=0,
    )
    return carrier, joint, add_tool(plant, stand_in, kind)


def _tool_collision_id(plant, tool):
    (geometry_id,) = plant.GetCollisionGeometriesForBody(tool.body)
    return geometry_id


def _new_plant():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=TIME_STEP)
    return builder, plant, scene_graph


def _axial_load(plant, mass, axis_W, push):
    """Load along the insertion axis: the push plus weight's component [N]."""
    g_W = plant.gravity_field().gravity_vector()
    return push + mass * float(g_W @ axis_W)


# -- (a) effective stiffness -------------------------------------------------

X_WH_TILTED = RigidTransform(RollPitchYaw(0.2, -0.1, 0.5), [0.4, -0.2, 0.1])


def test_peg_pressed_on_hole_bottom_settles_at_load_over_series_stiffness():
    builder, plant, scene_graph = _new_plant()
    k_env = 2e5  # N/m; with the tool's 1e5 the series value is 6.67e4
    dut = add_peg_hole(plant, X_WH=X_WH_TILTED, stiffness=k_env)
    # Joint frame F: tool axis along the hole's insertion axis, centred,
    # the tip 5 mm above the bottom when the joint is at zero.
    X_HF = RigidTransform(RotationMatrix.MakeXRotation(math.pi), [0, 0, 0.08 - 0.035])
    _, _, tool = _add_carrier(plant, "peg", X_WF=X_WH_TILTED @ X_HF)
    plant.Finalize()
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    push = 20.0  # N
    plant.get_actuation_input_port().FixValue(context, [push])
    simulator.AdvanceTo(0.5)

    axis_W = X_WH_TILTED.rotation() @ dut.insertion_axis_H
    load = _axial_load(plant, CARRIER_MASS + tool.mass, axis_W, push)
    k_eff = dut.effective_stiffness(1e5)
    # The closed form and what Drake's geometry says agree exactly.
    inspector = scene_graph.model_inspector()
    tool_id = _tool_collision_id(plant, tool)
    assert effective_stiffness_between(
        inspector, tool_id, dut.bottom_geometry_id
    ) == pytest.approx(k_eff, rel=1e-12)  # same arithmetic on the same numbers
    assert k_eff == pytest.approx(2e10 / 3e5, rel=1e-12)

    p_WE = tool.frame_E.CalcPoseInWorld(context).translation()
    p_WB = X_WH_TILTED @ dut.p_HB
    penetration = float((p_WE - p_WB) @ axis_W)
    # Measured 1e-5 relative after 0.5 s (the transient has decayed); 1e-3
    # separates k_eff from k_env (50 % off) and from k_tool (33 % off).
    assert penetration == pytest.approx(load / k_eff, rel=1e-3)
    contacts = plant.get_contact_results_output_port().Eval(context)
    assert contacts.num_point_pair_contacts() == 1  # the bottom alone
    info = contacts.point_pair_contact_info(0)
    assert {info.point_pair().id_A, info.point_pair().id_B} == {
        tool_id,
        dut.bottom_geometry_id,
    }
    # Normal force balances the load (friction is zero at rest along z).
    assert abs(info.contact_force() @ axis_W) == pytest.approx(load, rel=1e-3)
    # The massless fixture's weld carries the contact force alone (the
    # joint holds the peg's lateral weight, so the force is tilted).
    (weld,) = plant.GetJointIndices(dut.model_instance)
    reaction = plant.get_reaction_forces_output_port().Eval(context)[int(weld)]
    np.testing.assert_allclose(
        np.linalg.norm(reaction.translational()),
        np.linalg.norm(info.contact_force()),
        rtol=1e-9,  # the same force, two read-outs
    )


def test_combination_rules():
    # Hand-computed: springs in series, dissipation weighted by the other
    # stiffness, harmonic mean of friction.
    assert effective_normal_stiffness(1e5, 1e5) == pytest.approx(5e4, rel=1e-12)
    assert effective_dissipation(1e5, 5.0, 3e5, 1.0) == pytest.approx(
        (3e5 * 5.0 + 1e5 * 1.0) / 4e5, rel=1e-12
    )
    assert effective_friction(0.3, 0.6) == pytest.approx(0.4, rel=1e-12)
    assert effective_friction(0.3, 0.0) == 0.0


# -- (b) clearance -----------------------------------------------------------


def _contact_log(simulator, plant):
    """Set a monitor that records (time, geometries in contact) per step."""
    log = []

    def monitor(root_context):
        context = plant.GetMyContextFromRoot(root_context)
        contacts = plant.get_contact_results_output_port().Eval(context)
        touching = set()
        for i in range(contacts.num_point_pair_contacts()):
            pair = contacts.point_pair_contact_info(i).point_pair()
            touching |= {pair.id_A, pair.id_B}
        log.append((root_context.get_time(), touching))
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    return log


def test_free_peg_within_clearance_falls_to_the_bottom_without_touching_walls():
    builder, plant, _ = _new_plant()
    X_WH = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.2, 0.1, 0.0])
    dut = add_peg_hole(plant, X_WH=X_WH)
    carrier, _, tool = _add_carrier(plant, "peg")
    plant.Finalize()
    simulator = Simulator(builder.Build())
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    # Offset by 0.1 mm less than the clearance along x_H (0.1 mm left on
    # that side); tip 10 mm above the entry.
    offset = dut.clearance - 0.1e-3
    drop = 0.01 + dut.depth
    X_HS = RigidTransform(
        RotationMatrix.MakeXRotation(math.pi), [offset, 0.0, 0.01 + tool.length]
    )
    plant.SetFreeBodyPose(context, carrier, X_WH @ X_HS)
    log = _contact_log(simulator, plant)
    simulator.AdvanceTo(0.12)

    first = next(i for i, (_, touching) in enumerate(log) if touching)
    # Nothing touched on the way down, and the first contact is the bottom.
    # (After landing the peg rocks on its single corner contact and may
    # then touch a wall: not a clearance question.)
    assert not any(touching for _, touching in log[:first])
    tool_id = _tool_collision_id(plant, tool)
    assert log[first][1] == {tool_id, dut.bottom_geometry_id}
    # ... after falling freely through the whole depth: t = sqrt(2 h / g)
    # = 0.101 s; 2 ms allows the step of detection and the discrete fall.
    assert log[first][0] == pytest.approx(math.sqrt(2 * drop / 9.81), abs=2e-3)


def _peg_on_axis(*, offset, chamfer=0.0, friction=0.3, push=5.0):
    """A peg on a prismatic joint along the hole's axis, offset along x_H,
    tip 5 mm above the entry, pushed down; returns the settled state."""
    builder, plant, _ = _new_plant()
    X_WH = RigidTransform([0.1, 0.0, 0.05])
    dut = add_peg_hole(plant, X_WH=X_WH, chamfer=chamfer, friction=friction)
    X_HF = RigidTransform(RotationMatrix.MakeXRotation(math.pi), [offset, 0, 0.085])
    _, _, tool = _add_carrier(plant, "peg", X_WF=X_WH @ X_HF)
    plant.Finalize()
    simulator = Simulator(builder.Build())
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant.get_actuation_input_port().FixValue(context, [push])
    simulator.AdvanceTo(0.5)
    p_HE = X_WH.inverse() @ tool.frame_E.CalcPoseInWorld(context).translation()
    contacts = plant.get_contact_results_output_port().Eval(context)
    load = _axial_load(plant, CARRIER_MASS + tool.mass, np.array([0, 0, -1.0]), push)
    return dut, p_HE, contacts, load


def test_peg_offset_beyond_clearance_lands_on_the_top():
    offset = 0.5e-3 + 1e-3  # clearance + 1 mm
    dut, p_HE, contacts, load = _peg_on_axis(offset=offset)
    walls = set(dut.collision_geometry_ids) - {dut.bottom_geometry_id}
    assert contacts.num_point_pair_contacts() >= 1
    force = sum(
        contacts.point_pair_contact_info(i).contact_force()
        for i in range(contacts.num_point_pair_contacts())
    )
    ids = {contacts.point_pair_contact_info(0).point_pair().id_A} | {
        contacts.point_pair_contact_info(0).point_pair().id_B
    }
    assert ids & walls
    # Upward force carrying the load; 1e-3 as in the stiffness test.
    assert force[2] == pytest.approx(load, rel=1e-3)
    # Held on the top face, sunk by load / k_eff (0.16 mm) only.
    assert -p_HE[2] == pytest.approx(load / 5e4, rel=1e-3)


def test_chamfer_guides_an_offset_peg_to_the_slope():
    # 1 mm beyond the clearance meets the 2 mm chamfer 1 mm below the top;
    # frictionless, the 45-degree normal force carries load sqrt(2), and
    # the joint's axial travel into the slope is 2 load / k_eff.
    overlap = 1e-3
    _, p_HE, contacts, load = _peg_on_axis(
        offset=0.5e-3 + overlap, chamfer=2e-3, friction=0.0
    )
    expected = overlap + 2.0 * load / 5e4
    # EPA's penetration on a convex mesh: measured within 1e-10 m; 1e-6 m.
    assert -p_HE[2] == pytest.approx(expected, abs=1e-6)
    # One contact, on the slope: its force is as much sideways (-x_H, away
    # from the wall) as up; 1e-6 relative covers the settling residual.
    assert contacts.num_point_pair_contacts() == 1
    force = contacts.point_pair_contact_info(0).contact_force()
    np.testing.assert_allclose(force, [-load, 0.0, load], rtol=1e-6, atol=1e-9)


# -- (c) curved surface ------------------------------------------------------


def test_shoe_path_points_and_normals_agree_with_signed_distance():
    builder, plant, scene_graph = _new_plant()
    X_WH = RigidTransform(RollPitchYaw(0.1, 0.2, -0.4), [0.5, 0.1, 0.2])
    dut = add_curved_surface(plant, X_WH=X_WH, variant="first")
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(
        scene_graph.GetMyContextFromRoot(context)
    )
    (surface_id,) = dut.collision_geometry_ids
    s = np.linspace(0.0, 1.0, 9)
    p_WP, n_W = dut.path_point_W(s)
    np.testing.assert_allclose(np.linalg.norm(n_W, axis=1), 1.0, atol=1e-12)
    for height in (0.0, 5e-3):
        for p, n in zip(p_WP, n_W):
            (result,) = [
                r
                for r in query.ComputeSignedDistanceToPoint(p + height * n, 1.0)
                if r.id_G == surface_id
            ]
            # The closed form is exact (a point along the outward normal of
            # a convex surface has its foot there); Drake's ellipsoid query
            # is iterative and overestimates by up to 1.1e-5 m (measured).
            assert result.distance == pytest.approx(height, abs=2e-5)
            if height > 0.0:
                # Its gradient: measured within 1.2e-3 of the normal; a
                # radial instead of normal direction would be 0.3 off.
                np.testing.assert_allclose(result.grad_W.ravel(), n, atol=2e-3)


def test_second_shoe_lies_about_one_centimetre_outside_the_first():
    builder, plant, scene_graph = _new_plant()
    X_WH = RigidTransform([0.3, 0.0, 0.0])
    first = add_curved_surface(plant, X_WH=X_WH, variant="first")
    dut = add_curved_surface(plant, X_WH=X_WH, variant="second")
    plant.Finalize()
    diagram = builder.Build()
    query = scene_graph.get_query_output_port().Eval(
        scene_graph.GetMyContextFromRoot(diagram.CreateDefaultContext())
    )
    np.testing.assert_allclose(
        np.array(SHOE_SEMI_AXES["second"]) - SHOE_SEMI_AXES["first"], 0.01, atol=1e-15
    )
    s = np.linspace(0.0, 1.0, 11)
    p1, _ = first.path_point_W(s)
    p2, _ = dut.path_point_W(s)
    # Same s, 10 mm apart (closed form, so to rounding).
    np.testing.assert_allclose(np.linalg.norm(p2 - p1, axis=1), 0.01, atol=1e-12)
    (second_id,) = dut.collision_geometry_ids
    gaps = []
    for p in p1:
        (result,) = [
            r for r in query.ComputeSignedDistanceToPoint(p, 1.0) if r.id_G == second_id
        ]
        gaps.append(-result.distance)
    gaps = np.array(gaps)
    # Documented: 10 mm at the apex, 9.25 mm at the path ends (computed
    # independently by a bounded 1-D minimisation: 9.2509 mm); 1e-6 m is
    # the ellipsoid query's accuracy.
    assert gaps[5] == pytest.approx(0.010, abs=1e-6)
    assert gaps[0] == pytest.approx(9.2509e-3, abs=1e-6)
    assert gaps[-1] == pytest.approx(9.2509e-3, abs=1e-6)
    assert np.all((gaps > 9.25e-3) & (gaps < 10.0e-3 + 1e-6))


# -- (d) bores fit their parts -----------------------------------------------


def _tool_shape(plant, scene_graph, tool):
    inspector = scene_graph.model_inspector()
    return inspector.GetShape(_tool_collision_id(plant, tool))


def test_module_dimensions_match_the_tools():
    _, plant, scene_graph = _new_plant()
    _, _, peg = _add_carrier(plant, "peg")
    shape = _tool_shape(plant, scene_graph, peg)
    assert isinstance(shape, Box)
    assert (shape.width(), shape.depth()) == (environments.PEG_SIDE,) * 2
    _, plant, scene_graph = _new_plant()
    _, _, pole = _add_carrier(plant, "pole_gripper")
    shape = _tool_shape(plant, scene_graph, pole)
    assert isinstance(shape, Cylinder)
    assert shape.radius() == POLE_RADIUS


def _bore_scene(kind):
    """A bore and the part it is made for, posed by a free carrier."""
    builder, plant, scene_graph = _new_plant()
    X_WH = RigidTransform(RollPitchYaw(0.3, 0.0, 0.2), [0.2, -0.3, 0.4])
    if kind == "socket":
        dut = add_pole_socket(plant, X_WH=X_WH)
        carrier, _, tool = _add_carrier(plant, "pole_gripper")
        tip_to_carrier = tool.length
    else:
        dut = add_actuator_housing(plant, X_WH=X_WH)
        carrier = plant.AddRigidBody(
            "actuator",
            plant.AddModelInstance("actuator"),
            SpatialInertia.SolidCylinderWithMass(0.3, 0.02, 0.1, [0, 0, 1]),
        )
        plant.RegisterCollisionGeometry(
            carrier,
            RigidTransform(),
            Cylinder(environments.ACTUATOR_RADIUS, 0.1),
            "actuator",
            ProximityProperties(),
        )
        tip_to_carrier = 0.05
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return dut, plant, scene_graph, carrier, tip_to_carrier, X_WH, context


def _max_depth(dut, plant, scene_graph, carrier, tip_to_carrier, X_WH, context, d):
    """Deepest penetration with the part's tip 5 mm above the bottom and its
    axis displaced by d (2,) in the x-y plane of H."""
    plant_context = plant.GetMyMutableContextFromRoot(context)
    X_HC = RigidTransform(
        RotationMatrix.MakeXRotation(math.pi),
        [d[0], d[1], -dut.depth + 5e-3 + tip_to_carrier],
    )
    plant.SetFreeBodyPose(plant_context, carrier, X_WH @ X_HC)
    query = scene_graph.get_query_output_port().Eval(
        scene_graph.GetMyContextFromRoot(context)
    )
    return max((p.depth for p in query.ComputePointPairPenetration()), default=0.0)


@pytest.mark.parametrize("kind", ["socket", "housing"])
def test_bore_fits_its_part_with_the_documented_clearance(kind):
    scene = _bore_scene(kind)
    dut = scene[0]
    half = math.pi / dut.num_sides
    # Centred and at 95 % of the play in 16 directions: free.
    for angle in np.linspace(0.0, 2.0 * math.pi, 16, endpoint=False):
        for distance in (0.0, 0.95 * dut.clearance):
            d = distance * np.array([math.cos(angle), math.sin(angle)])
            assert _max_depth(*scene, d) == 0.0
    # Toward a face's middle (wall 0 faces +x_H): contact after the
    # clearance, as deep as the excess (FCL's cylinder-box depth: measured
    # to 1e-17 m; 1e-7 m bound).
    excess = 0.2 * dut.clearance
    assert _max_depth(*scene, [dut.clearance + excess, 0.0]) == pytest.approx(
        excess, abs=1e-7
    )
    # Toward a corner: free until max_lateral_play, in contact past it.
    corner = np.array([math.cos(half), math.sin(half)])
    assert _max_depth(*scene, 0.98 * dut.max_lateral_play * corner) == 0.0
    assert _max_depth(*scene, 1.05 * dut.max_lateral_play * corner) > 0.0


# -- (e) bad inputs ----------------------------------------------------------


def _plant():
    return _new_plant()[1]


IDENTITY = RigidTransform()


@pytest.mark.parametrize(
    "call, argument",
    [
        (lambda p: add_peg_hole(p, X_WH=IDENTITY, clearance=-1e-3), "clearance"),
        (lambda p: add_peg_hole(p, X_WH=IDENTITY, depth=0.0), "depth"),
        (lambda p: add_peg_hole(p, X_WH=IDENTITY, peg_side=float("nan")), "peg_side"),
        (lambda p: add_peg_hole(p, X_WH=IDENTITY, chamfer=0.05), "chamfer"),
        (lambda p: add_peg_hole(p, X_WH=IDENTITY, stiffness=0.0), "stiffness"),
        (lambda p: add_peg_hole(p, X_WH=IDENTITY, dissipation=-1.0), "dissipation"),
        (lambda p: add_peg_hole(p, X_WH=IDENTITY, friction=-0.1), "friction"),
        (lambda p: add_peg_hole(p, X_WH=np.eye(4)), "X_WH"),
        (lambda p: add_peg_hole(p, X_WH=IDENTITY, name=""), "name"),
        (lambda p: add_curved_surface(p, X_WH=IDENTITY, variant="third"), "variant"),
        (
            lambda p: add_curved_surface(p, X_WH=IDENTITY, semi_axes=(0.1, -0.1, 0.1)),
            "semi_axes",
        ),
        (lambda p: add_curved_surface(p, X_WH=IDENTITY, phi_start=4.0), "phi_start"),
        (
            lambda p: add_curved_surface(p, X_WH=IDENTITY, phi_start=1.0, phi_end=1.0),
            "phi_end",
        ),
        (lambda p: add_actuator_housing(p, X_WH=IDENTITY, num_sides=4), "num_sides"),
        (lambda p: add_pole_socket(p, X_WH=IDENTITY, num_sides=16.0), "num_sides"),
        (lambda p: add_pole_socket(p, X_WH=IDENTITY, part_radius=0.0), "part_radius"),
        (lambda p: add_pole_socket(p, X_WH=IDENTITY, wall_thickness=0), "wall_thick"),
    ],
)
def test_bad_inputs_raise_value_error_naming_the_argument(call, argument):
    with pytest.raises(ValueError, match=argument):
        call(_plant())


def test_plant_without_scene_graph_or_finalized_is_refused():
    with pytest.raises(ValueError, match="SceneGraph"):
        add_peg_hole(MultibodyPlant(TIME_STEP), X_WH=IDENTITY)
    plant = _plant()
    plant.Finalize()
    with pytest.raises(ValueError, match="finalized"):
        add_pole_socket(plant, X_WH=IDENTITY)


def test_path_parameter_and_stiffness_lookups_are_checked():
    _, plant, scene_graph = _new_plant()
    dut = add_curved_surface(plant, X_WH=IDENTITY)
    with pytest.raises(ValueError, match="s must be in"):
        dut.path_point_H(1.5)
    with pytest.raises(ValueError, match="k_tool"):
        effective_normal_stiffness(0.0, DEFAULT_STIFFNESS)
    bare = plant.RegisterCollisionGeometry(
        plant.world_body(), IDENTITY, Box(1, 1, 1), "bare", ProximityProperties()
    )
    with pytest.raises(ValueError, match="point_contact_stiffness"):
        environments.point_contact_stiffness(scene_graph.model_inspector(), bare)


def test_set_point_stiffness_changes_the_running_contact_only():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=1e-3)
    geometry_id = plant.RegisterCollisionGeometry(
        plant.world_body(),
        RigidTransform(),
        Box(0.1, 0.1, 0.1),
        "block",
        environments.contact_properties(1e4, 2.0, 0.5),
    )
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    scene_graph_context = scene_graph.GetMyMutableContextFromRoot(context)
    environments.set_point_stiffness(
        scene_graph, scene_graph_context, plant.get_source_id(), [geometry_id], 1e5
    )
    query = scene_graph.get_query_output_port().Eval(scene_graph_context)
    in_context = query.inspector().GetProximityProperties(geometry_id)
    # The context's copy has the new stiffness and keeps the rest; the
    # model (and so a fresh context) keeps the old one.
    assert in_context.GetProperty("material", "point_contact_stiffness") == 1e5
    assert in_context.GetProperty("material", "hunt_crossley_dissipation") == 2.0
    model = scene_graph.model_inspector().GetProximityProperties(geometry_id)
    assert model.GetProperty("material", "point_contact_stiffness") == 1e4
    with pytest.raises(ValueError, match="stiffness"):
        environments.set_point_stiffness(
            scene_graph, scene_graph_context, plant.get_source_id(), [geometry_id], 0.0
        )
