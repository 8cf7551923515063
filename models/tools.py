"""Tools the paper's robots hold, welded to a flange through an F/T sensor.

Each tool is one rigid body whose frame is the sensor frame S: it is welded
to the robot's flange with the identity (the sensor's mounting face is the
flange face), so the weld's reaction wrench is what a wrist force/torque
sensor measures (:mod:`kinrefine.systems.ft_sensor`).  The tool-centre-point
frame E sits at the working end, z along the tool axis (S's z, out of the
flange).  Masses and inertias follow from the primitive shapes and their
materials; only the working end gets collision geometry, with compliant
point-contact properties.

Kinds (dimensions in the docstrings of the builders below):

- ``peg``: the square aluminium peg of the peg-in-hole experiment (Panda).
- ``grinder``: a cylindrical spindle motor with a grinding drum, for the
  shoe-grinding experiment (Panda).
- ``pole_gripper``: a gripper block holding a vacuum-cleaner pole segment
  along the tool axis, for the bimanual pole assembly (LWR 4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    AddContactMaterial,
    Box,
    Cylinder,
    ProximityProperties,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    Frame,
    JointIndex,
    RigidBody,
    SpatialInertia,
)

from kinrefine.models.robot_model import RobotModel
from kinrefine.models.validation import finite, positive_finite

ALUMINIUM_DENSITY = 2700.0  # kg/m^3
STEEL_DENSITY = 7850.0  # kg/m^3


@dataclass(frozen=True, eq=False)
class Tool:
    """A tool welded to a robot's flange.

    Attributes:
        kind: ``"peg"``, ``"grinder"`` or ``"pole_gripper"``.
        body: the tool's rigid body; its body frame is S.
        weld_joint_index: the weld between flange and tool, the F/T sensor:
            index into the plant's reaction-forces output.
        frame_S: the sensor frame (tool body frame, coincident with the
            flange frame).
        frame_E: the tool-centre point at the working end, z along the tool
            axis.
        mass: tool mass [kg].
        p_SCm: (3,) centre of mass in S [m].
        I_SCm_S: (3, 3) rotational inertia about the centre of mass, in S
            [kg m^2].
        length: distance from S to E along z [m].
    """

    kind: str
    body: RigidBody
    weld_joint_index: JointIndex
    frame_S: Frame
    frame_E: Frame
    mass: float
    p_SCm: np.ndarray
    I_SCm_S: np.ndarray
    length: float


@dataclass(frozen=True)
class _Part:
    """A primitive of a tool, centred at p_SC on the tool axis."""

    shape: object
    mass: float
    p_SC: tuple
    color: tuple
    working_end: bool = False


def _box_part(size, density, z_bottom, color, working_end=False):
    size = tuple(float(s) for s in size)
    mass = density * size[0] * size[1] * size[2]
    return _Part(Box(*size), mass, (0, 0, z_bottom + size[2] / 2), color, working_end)


def _cylinder_part(radius, length, mass, z_bottom, color, working_end=False):
    return _Part(
        Cylinder(radius, length),
        mass,
        (0, 0, z_bottom + length / 2),
        color,
        working_end,
    )


def _peg_parts():
    """Square aluminium peg, 30 x 30 x 80 mm: 0.1944 kg; E at its tip."""
    return [
        _box_part((0.03, 0.03, 0.08), ALUMINIUM_DENSITY, 0.0, (0.8, 0.8, 0.85, 1), True)
    ], 0.08


def _grinder_parts():
    """Spindle motor (cylinder r = 35 mm, 150 mm, 1.2 kg), steel spindle
    (r = 5 mm, 40 mm) and grinding drum (r = 25 mm, 30 mm, 0.15 kg, the
    working end); E at the drum's centre, 205 mm from the flange."""
    spindle_mass = STEEL_DENSITY * np.pi * 0.005**2 * 0.04
    return [
        _cylinder_part(0.035, 0.15, 1.2, 0.0, (0.2, 0.2, 0.25, 1)),
        _cylinder_part(0.005, 0.04, spindle_mass, 0.15, (0.7, 0.7, 0.7, 1)),
        _cylinder_part(0.025, 0.03, 0.15, 0.19, (0.55, 0.45, 0.35, 1), True),
    ], 0.205


def _pole_gripper_parts():
    """Gripper block (80 x 120 x 60 mm, 0.9 kg) holding an aluminium
    vacuum-cleaner pole segment (tube, 35 mm outer diameter, 1 mm wall,
    500 mm, 0.29 kg) along the tool axis; the pole's last 50 mm are the
    working end, E at its tip, 560 mm from the flange."""
    tube_mass = ALUMINIUM_DENSITY * np.pi * (0.0175**2 - 0.0165**2) * 0.5
    block = _Part(Box(0.08, 0.12, 0.06), 0.9, (0, 0, 0.03), (0.3, 0.3, 0.3, 1))
    # A solid cylinder of the tube's mass: its transverse inertia is within
    # 0.1 % of the tube's at this slenderness; the axial one (1e-4 kg m^2)
    # is half the tube's, negligible next to the block's.  The tip is a
    # separate part so that only it carries collision geometry.
    pole = _cylinder_part(0.0175, 0.45, tube_mass * 0.9, 0.06, (0.75, 0.75, 0.8, 1))
    tip = _cylinder_part(
        0.0175, 0.05, tube_mass * 0.1, 0.51, (0.75, 0.75, 0.8, 1), True
    )
    return [block, pole, tip], 0.56


_BUILDERS = {
    "peg": _peg_parts,
    "grinder": _grinder_parts,
    "pole_gripper": _pole_gripper_parts,
}
TOOL_KINDS = tuple(_BUILDERS)


def _part_inertia(part: _Part) -> SpatialInertia:
    """The part's spatial inertia about S, expressed in S."""
    if isinstance(part.shape, Box):
        M_C = SpatialInertia.SolidBoxWithMass(
            part.mass, part.shape.width(), part.shape.depth(), part.shape.height()
        )
    else:
        M_C = SpatialInertia.SolidCylinderWithMass(
            part.mass, part.shape.radius(), part.shape.length(), [0, 0, 1]
        )
    # Shift from the part's centre C to S: the offset from C to S is -p_SC.
    return M_C.Shift(-np.asarray(part.p_SC, dtype=float))


def add_tool(
    plant: MultibodyPlant,
    robot: RobotModel,
    kind: str,
    *,
    name: str | None = None,
    point_contact_stiffness: float = 1e5,
    hunt_crossley_dissipation: float = 5.0,
    friction_coefficient: float = 0.3,
) -> Tool:
    """Weld a tool of ``kind`` to ``robot``'s flange; call before Finalize.

    Args:
        plant: the plant holding ``robot``.
        robot: the arm to equip.
        kind: one of :data:`TOOL_KINDS`.
        name: model instance and body name; default ``"{robot.name}_{kind}"``.
        point_contact_stiffness: of the working end's collision geometry
            [N/m] (point contact model).
        hunt_crossley_dissipation: [s/m].
        friction_coefficient: static and dynamic Coulomb friction [-].

    Visual and collision geometry are registered only when the plant is
    connected to a SceneGraph.

    Raises:
        ValueError: unknown ``kind`` (the message lists the kinds), or a
            contact parameter is not positive/finite.
    """
    if kind not in _BUILDERS:
        raise ValueError(f"kind must be one of {list(TOOL_KINDS)}, got {kind!r}")
    positive_finite("point_contact_stiffness", point_contact_stiffness)
    if finite("hunt_crossley_dissipation", hunt_crossley_dissipation) < 0.0:
        raise ValueError(
            "hunt_crossley_dissipation must be >= 0 [s/m], got "
            f"{hunt_crossley_dissipation!r}"
        )
    if finite("friction_coefficient", friction_coefficient) < 0.0:
        raise ValueError(
            f"friction_coefficient must be >= 0, got {friction_coefficient!r}"
        )
    name = name or f"{robot.name}_{kind}"
    parts, length = _BUILDERS[kind]()
    M_SSo_S = _part_inertia(parts[0])
    for part in parts[1:]:
        M_SSo_S += _part_inertia(part)
    instance = plant.AddModelInstance(name)
    body = plant.AddRigidBody(name, instance, M_SSo_S)
    weld = plant.WeldFrames(robot.flange_frame, body.body_frame(), RigidTransform())
    frame_E = plant.AddFrame(
        FixedOffsetFrame(f"{name}_E", body.body_frame(), RigidTransform([0, 0, length]))
    )
    if plant.geometry_source_is_registered():
        for i, part in enumerate(parts):
            X_SC = RigidTransform(np.asarray(part.p_SC, dtype=float))
            plant.RegisterVisualGeometry(
                body, X_SC, part.shape, f"{name}_visual_{i}", np.array(part.color)
            )
            if part.working_end:
                properties = ProximityProperties()
                AddContactMaterial(
                    properties=properties,
                    dissipation=hunt_crossley_dissipation,
                    point_stiffness=point_contact_stiffness,
                    friction=CoulombFriction(
                        friction_coefficient, friction_coefficient
                    ),
                )
                plant.RegisterCollisionGeometry(
                    body, X_SC, part.shape, f"{name}_collision_{i}", properties
                )
    p_SCm = M_SSo_S.get_com()
    I_SCm_S = M_SSo_S.Shift(p_SCm).CalcRotationalInertia().CopyToFullMatrix3()
    return Tool(
        kind=kind,
        body=body,
        weld_joint_index=weld.index(),
        frame_S=body.body_frame(),
        frame_E=frame_E,
        mass=M_SSo_S.get_mass(),
        p_SCm=np.array(p_SCm),
        I_SCm_S=I_SCm_S,
        length=length,
    )
