"""Environments of the paper's four experiments, for compliant point contact.

Each environment is a rigid fixture welded to the world (or to a given
parent frame) at a pose X_WH, where H is the environment's own frame, with
collision geometry for contact and visual geometry (coloured) for Meshcat:

- :func:`add_peg_hole`: the square hole of the peg-in-hole experiment
  (Panda), for the 30 mm square peg of :mod:`kinrefine.models.tools`.
- :func:`add_curved_surface`: a shoe-like convex surface for grinding
  (Panda), in two variants, since the experiment adapts a grinding path from
  one shoe to another.
- :func:`add_actuator_housing`: a housing with a cylindrical bore for the
  UR10 assembly of furniture actuators.
- :func:`add_pole_socket`: the socket a vacuum-cleaner pole segment is
  pushed into in the bimanual LWR 4 assembly.

Defaults
--------
``stiffness`` 1e5 N/m, ``dissipation`` 5 s/m and ``friction`` 0.3 match
:func:`~kinrefine.models.tools.add_tool`, so a default tool on a default
fixture sees k_eff = 5e4 N/m.  A machined aluminium fixture is stiffer
(1e6-1e7 N/m), but what a robot's wrist sees is in series with the fixture's
mounting, the F/T sensor and the tool: 1e4-1e6 N/m is the usual range for
such set-ups, and 5e4 N/m is 17-100 times the paper's robot stiffnesses
(3000 and 500 N/m), so contact still dominates, while the transient of a
light tool stays resolved at 1 ms (above).

The contact model and the solver, as Drake computes them: ``docs/method.md``,
section "Drake facts the code relies on".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common import MemoryFile
from pydrake.geometry import (
    AddContactMaterial,
    Box,
    Convex,
    Ellipsoid,
    GeometryId,
    InMemoryMesh,
    ProximityProperties,
    RoleAssign,
    SceneGraphInspector,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import ContactModel, CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import Frame, ModelInstanceIndex, RigidBody, SpatialInertia

from kinrefine.models.validation import finite, positive_finite

DEFAULT_STIFFNESS = 1e5  # N/m, see the module docstring
DEFAULT_DISSIPATION = 5.0  # s/m
DEFAULT_FRICTION = 0.3

# Dimensions of the parts that enter the fixtures.  The peg and the pole are
# those of kinrefine.models.tools (tests check that they agree); the UR10's
# actuator part has no tool model, it is held by a gripper in the paper.
PEG_SIDE = 0.030  # m, square peg
POLE_RADIUS = 0.0175  # m, vacuum-cleaner pole, 35 mm outer diameter
ACTUATOR_RADIUS = 0.020  # m, cylindrical actuator tube, 40 mm diameter

# Shoe lasts as ellipsoids, semi-axes (length, width, height) [m]: the second
# shoe is one size up, every semi-axis 10 mm longer.
SHOE_SEMI_AXES = {
    "first": (0.14, 0.05, 0.06),
    "second": (0.15, 0.06, 0.07),
}

_ALUMINIUM = (0.72, 0.74, 0.78, 1.0)
_DARK_ALUMINIUM = (0.5, 0.52, 0.56, 1.0)
_LEATHER = (0.45, 0.3, 0.2, 1.0)
_HOUSING = (0.25, 0.35, 0.5, 1.0)
_POLE = (0.75, 0.75, 0.8, 1.0)


# -- contact parameters -----------------------------------------------------


def _check_contact_parameters(stiffness, dissipation, friction) -> None:
    positive_finite("stiffness", stiffness)
    if finite("dissipation", dissipation) < 0.0:
        raise ValueError(f"dissipation must be >= 0 [s/m], got {dissipation!r}")
    if finite("friction", friction) < 0.0:
        raise ValueError(f"friction must be >= 0, got {friction!r}")


def contact_properties(
    stiffness: float = DEFAULT_STIFFNESS,
    dissipation: float = DEFAULT_DISSIPATION,
    friction: float = DEFAULT_FRICTION,
) -> ProximityProperties:
    """Proximity properties for compliant point contact.

    Args:
        stiffness: ``point_contact_stiffness`` [N/m]; the pair's stiffness
            combines it with the other geometry's in series.
        dissipation: ``hunt_crossley_dissipation`` [s/m].
        friction: static and dynamic Coulomb friction coefficient [-].

    Raises:
        ValueError: stiffness not positive, or dissipation or friction
            negative (or any of them not a finite number).
    """
    _check_contact_parameters(stiffness, dissipation, friction)
    properties = ProximityProperties()
    AddContactMaterial(
        dissipation=float(dissipation),
        point_stiffness=float(stiffness),
        friction=CoulombFriction(float(friction), float(friction)),
        properties=properties,
    )
    return properties


def effective_normal_stiffness(k_tool: float, k_environment: float) -> float:
    """The normal stiffness of a point contact between two geometries [N/m].

    Drake puts the geometries' ``point_contact_stiffness`` in series:
    k = k1 k2 / (k1 + k2).  This is the k_env a tool sees.
    """
    k1 = positive_finite("k_tool", k_tool)
    k2 = positive_finite("k_environment", k_environment)
    return k1 * k2 / (k1 + k2)


def effective_dissipation(
    k_tool: float, d_tool: float, k_environment: float, d_environment: float
) -> float:
    """Hunt-Crossley dissipation of the pair [s/m]: each geometry's weighted
    by the *other's* stiffness, d = (k2 d1 + k1 d2) / (k1 + k2)."""
    k1 = positive_finite("k_tool", k_tool)
    k2 = positive_finite("k_environment", k_environment)
    d1 = finite("d_tool", d_tool)
    d2 = finite("d_environment", d_environment)
    return (k2 * d1 + k1 * d2) / (k1 + k2)


def effective_friction(mu_tool: float, mu_environment: float) -> float:
    """Coulomb friction of the pair, 2 mu1 mu2 / (mu1 + mu2) (0 if both are)."""
    mu1 = finite("mu_tool", mu_tool)
    mu2 = finite("mu_environment", mu_environment)
    if mu1 < 0.0 or mu2 < 0.0:
        raise ValueError(
            f"mu_tool and mu_environment must be >= 0, got {mu1!r}, {mu2!r}"
        )
    return 0.0 if mu1 + mu2 == 0.0 else 2.0 * mu1 * mu2 / (mu1 + mu2)


def point_contact_stiffness(
    inspector: SceneGraphInspector, geometry_id: GeometryId
) -> float:
    """The ``point_contact_stiffness`` a collision geometry was given [N/m].

    Raises:
        ValueError: the geometry has no proximity role or no stiffness (then
            Drake would derive one from the plant's penetration allowance,
            which is not a known number).
    """
    properties = inspector.GetProximityProperties(geometry_id)
    if properties is None or not properties.HasProperty(
        "material", "point_contact_stiffness"
    ):
        raise ValueError(
            f"geometry_id {geometry_id} ({inspector.GetName(geometry_id)!r}) "
            "has no point_contact_stiffness"
        )
    return float(properties.GetProperty("material", "point_contact_stiffness"))


def set_point_stiffness(
    scene_graph, context, source_id, geometry_ids, stiffness: float
) -> None:
    """Give ``geometry_ids`` the ``point_contact_stiffness`` ``stiffness``
    [N/m] in ``scene_graph``'s ``context`` (their other properties kept).

    The plant reads contact properties from the context at every step, so
    this changes a running simulation's contact (a stiffness jump) without
    rebuilding it.  ``source_id`` is the registering source's (the plant's
    ``get_source_id()``).
    """
    stiffness = positive_finite("stiffness", stiffness)
    inspector = scene_graph.model_inspector()
    for geometry_id in geometry_ids:
        properties = ProximityProperties(inspector.GetProximityProperties(geometry_id))
        properties.UpdateProperty("material", "point_contact_stiffness", stiffness)
        scene_graph.AssignRole(
            context, source_id, geometry_id, properties, RoleAssign.kReplace
        )


def effective_stiffness_between(
    inspector: SceneGraphInspector, id_A: GeometryId, id_B: GeometryId
) -> float:
    """k_env of the point contact between two registered geometries [N/m]."""
    return effective_normal_stiffness(
        point_contact_stiffness(inspector, id_A),
        point_contact_stiffness(inspector, id_B),
    )


def use_point_contact(plant: MultibodyPlant) -> None:
    """Set the plant's contact model to point contact (see module docstring).

    Raises:
        ValueError: the plant is finalized, or not registered with a
            SceneGraph (collision geometry needs one).
    """
    if plant.is_finalized():
        raise ValueError("plant must not be finalized yet; add environments first")
    if not plant.geometry_source_is_registered():
        raise ValueError(
            "plant must be registered with a SceneGraph "
            "(AddMultibodyPlantSceneGraph): environments are collision geometry"
        )
    plant.set_contact_model(ContactModel.kPoint)


# -- the fixture body and its geometry ---------------------------------------


@dataclass(frozen=True, eq=False)
class Environment:
    """A fixture welded to the world (or a parent frame), with its geometry.

    Attributes:
        name: model instance and body name.
        model_instance: the fixture's model instance.
        body: the fixture's rigid body, massless (welded, so its inertia
            never matters, and the weld's reaction force is the contact load
            alone); its body frame is H.
        frame_H: the environment frame H.
        X_WH: pose of H in the parent frame (the world W unless a
            ``parent_frame`` was given).
        stiffness: ``point_contact_stiffness`` of all collision geometry
            [N/m].
        dissipation: ``hunt_crossley_dissipation`` [s/m].
        friction: Coulomb friction coefficient [-].
        collision_geometry_ids: the fixture's collision geometries.
    """

    name: str
    model_instance: ModelInstanceIndex
    body: RigidBody
    frame_H: Frame
    X_WH: RigidTransform
    stiffness: float
    dissipation: float
    friction: float
    collision_geometry_ids: tuple

    def effective_stiffness(self, tool_stiffness: float) -> float:
        """k_env a tool of ``tool_stiffness`` [N/m] sees here [N/m]."""
        return effective_normal_stiffness(tool_stiffness, self.stiffness)


def register_environment_geometry(
    plant: MultibodyPlant,
    body: RigidBody,
    X_BG: RigidTransform,
    shape,
    name: str,
    properties: ProximityProperties,
    color,
) -> GeometryId:
    """Register ``shape`` at X_BG on ``body`` for collision and illustration.

    The visual copy carries ``color`` (RGBA) for Meshcat.  Returns the
    collision geometry's id.
    """
    plant.RegisterVisualGeometry(body, X_BG, shape, f"{name}_visual", np.array(color))
    return plant.RegisterCollisionGeometry(
        body, X_BG, shape, f"{name}_collision", properties
    )


def _check_pose(X_WH) -> RigidTransform:
    if not isinstance(X_WH, RigidTransform):
        raise ValueError(
            f"X_WH must be a pydrake.math.RigidTransform, got {type(X_WH).__name__}"
        )
    return X_WH


def _add_fixture_body(plant, name, X_WH, parent_frame):
    """Model instance, massless body and weld of a fixture named ``name``."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    X_WH = _check_pose(X_WH)
    use_point_contact(plant)
    instance = plant.AddModelInstance(name)
    body = plant.AddRigidBody(name, instance, SpatialInertia.Zero())
    parent = plant.world_frame() if parent_frame is None else parent_frame
    plant.WeldFrames(parent, body.body_frame(), X_WH)
    return instance, body


def _environment_fields(name, instance, body, X_WH, materials, ids) -> dict:
    stiffness, dissipation, friction = materials
    return dict(
        name=name,
        model_instance=instance,
        body=body,
        frame_H=body.body_frame(),
        X_WH=X_WH,
        stiffness=float(stiffness),
        dissipation=float(dissipation),
        friction=float(friction),
        collision_geometry_ids=tuple(ids),
    )


def _prism_obj(profile, half_length) -> str:
    """OBJ text of a prism: the convex polygon ``profile`` [(u, z)] in the
    u-z plane, extruded over y in [-half_length, half_length]."""
    n = len(profile)
    lines = [f"v {u!r} {-half_length!r} {z!r}" for u, z in profile]
    lines += [f"v {u!r} {half_length!r} {z!r}" for u, z in profile]
    lines.append("f " + " ".join(str(i + 1) for i in reversed(range(n))))
    lines.append("f " + " ".join(str(n + i + 1) for i in range(n)))
    for i in range(n):
        j = (i + 1) % n
        lines.append(f"f {i + 1} {j + 1} {n + j + 1} {n + i + 1}")
    return "\n".join(lines) + "\n"


# -- 1. peg in hole -----------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PegHole(Environment):
    """A square hole, H at the centre of its entry, z_H out of the hole.

    The top face of the block is the plane z_H = 0; the hole's bottom is at
    z_H = -depth; the walls' inner faces at x_H, y_H = +-hole_side / 2.

    Attributes:
        peg_side: side of the square peg the hole is made for [m].
        clearance: gap between a centred peg and each wall [m].
        hole_side: side of the opening, peg_side + 2 clearance [m].
        depth: from the entry to the bottom [m].
        chamfer: 45-degree chamfer of the entry edges, leg length [m]
            (0 for none).
        insertion_axis_H: (3,) unit direction into the hole, -z_H.
        p_HB: (3,) centre of the hole's bottom in H [m].
        bottom_geometry_id: the bottom plate (the rest are walls).
    """

    peg_side: float
    clearance: float
    hole_side: float
    depth: float
    chamfer: float
    insertion_axis_H: np.ndarray
    p_HB: np.ndarray
    bottom_geometry_id: GeometryId


def add_peg_hole(
    plant: MultibodyPlant,
    *,
    X_WH: RigidTransform,
    name: str = "peg_hole",
    peg_side: float = PEG_SIDE,
    clearance: float = 0.5e-3,
    depth: float = 0.04,
    wall_thickness: float = 0.03,
    bottom_thickness: float = 0.01,
    chamfer: float = 0.0,
    stiffness: float = DEFAULT_STIFFNESS,
    dissipation: float = DEFAULT_DISSIPATION,
    friction: float = DEFAULT_FRICTION,
    parent_frame: Frame | None = None,
) -> PegHole:
    """Add a square hole: four walls around it and a bottom plate.

    Walls without chamfer are boxes, overlapping at the corners (one body,
    so they never collide with each other).  With a chamfer they are convex
    prisms (a right trapezoid extruded along the wall), still one convex
    shape each, which point contact needs.

    Args:
        plant: registered with a SceneGraph, not finalized.
        X_WH: pose of the entry frame H in the world (in ``parent_frame``
            when given).
        name: model instance and body name.
        peg_side: the peg's side [m]; the default is the tool's peg.
        clearance: per side, so the opening is peg_side + 2 clearance [m];
            0 for a line-to-line fit.
        depth: [m].
        wall_thickness, bottom_thickness: of the block around the hole [m].
        chamfer: leg of the 45-degree entry chamfer [m], below
            wall_thickness and depth.
        stiffness, dissipation, friction: contact parameters, see
            :func:`contact_properties`.
        parent_frame: weld to this frame instead of the world.

    Raises:
        ValueError: a dimension is not positive (clearance, chamfer: not
            negative) or the chamfer does not fit; bad contact parameters;
            X_WH not a RigidTransform; the plant finalized or without a
            SceneGraph.
    """
    peg_side = positive_finite("peg_side", peg_side)
    if finite("clearance", clearance) < 0.0:
        raise ValueError(f"clearance must be >= 0 [m], got {clearance!r}")
    depth = positive_finite("depth", depth)
    wall = positive_finite("wall_thickness", wall_thickness)
    bottom = positive_finite("bottom_thickness", bottom_thickness)
    chamfer = finite("chamfer", chamfer)
    if chamfer < 0.0 or chamfer >= min(wall, depth):
        raise ValueError(
            f"chamfer must be in [0, min(wall_thickness, depth)) = "
            f"[0, {min(wall, depth)!r}) [m], got {chamfer!r}"
        )
    _check_contact_parameters(stiffness, dissipation, friction)
    instance, body = _add_fixture_body(plant, name, X_WH, parent_frame)
    properties = contact_properties(stiffness, dissipation, friction)

    hole_side = peg_side + 2.0 * clearance
    w = hole_side / 2.0
    half_length = w + wall
    ids = []
    for k in range(4):
        # Wall k in a frame rotated by k * 90 degrees about z: its inner face
        # at u = w, its outer face at u = w + wall.
        R_HK = RotationMatrix.MakeZRotation(k * math.pi / 2.0)
        if chamfer > 0.0:
            profile = [
                (w + chamfer, 0.0),
                (w + wall, 0.0),
                (w + wall, -depth),
                (w, -depth),
                (w, -chamfer),
            ]
            shape = Convex(
                InMemoryMesh(
                    mesh_file=MemoryFile(
                        _prism_obj(profile, half_length), ".obj", f"{name}_wall_{k}"
                    )
                )
            )
            X_HG = RigidTransform(R_HK, [0.0, 0.0, 0.0])
        else:
            shape = Box(wall, 2.0 * half_length, depth)
            X_HG = RigidTransform(R_HK, R_HK @ [w + wall / 2.0, 0.0, -depth / 2.0])
        ids.append(
            register_environment_geometry(
                plant, body, X_HG, shape, f"{name}_wall_{k}", properties, _ALUMINIUM
            )
        )
    bottom_id = register_environment_geometry(
        plant,
        body,
        RigidTransform([0.0, 0.0, -depth - bottom / 2.0]),
        Box(2.0 * half_length, 2.0 * half_length, bottom),
        f"{name}_bottom",
        properties,
        _DARK_ALUMINIUM,
    )
    ids.append(bottom_id)
    return PegHole(
        **_environment_fields(
            name, instance, body, X_WH, (stiffness, dissipation, friction), ids
        ),
        peg_side=peg_side,
        clearance=float(clearance),
        hole_side=hole_side,
        depth=depth,
        chamfer=chamfer,
        insertion_axis_H=np.array([0.0, 0.0, -1.0]),
        p_HB=np.array([0.0, 0.0, -depth]),
        bottom_geometry_id=bottom_id,
    )


# -- 2. curved surface (shoe) -------------------------------------------------


@dataclass(frozen=True, eq=False)
class CurvedSurface(Environment):
    """A shoe last approximated by an ellipsoid centred at H.

    x_H points to the toe, y_H across, z_H up; the sole plane is z_H = 0
    (the lower half of the ellipsoid is the hidden part of the last).  The
    grinding path runs over the top along the centre line (y_H = 0), from
    the heel (s = 0) to the toe (s = 1)::

        phi(s) = phi_start + s (phi_end - phi_start)
        p_HP(s) = [a cos(phi), 0, c sin(phi)]
        n_H(s) = [cos(phi) / a, 0, sin(phi) / c] / |...|   (outward)

    The same s on the two shoe variants (:data:`SHOE_SEMI_AXES`) gives
    points exactly 10 mm apart, radially from H's origin; measured along the
    first shoe's normal the second shoe lies 9.25 mm (path ends) to 10 mm
    (apex, s = 0.5) outside it.

    Attributes:
        variant: ``"first"``, ``"second"`` or ``"custom"``.
        semi_axes: (3,) a, b, c: half length, half width, height [m].
        phi_start, phi_end: the path's ends, angle in the x-z plane [rad].
    """

    variant: str
    semi_axes: np.ndarray
    phi_start: float
    phi_end: float

    def _phi(self, s):
        s = np.asarray(s, dtype=float)
        if not np.all(np.isfinite(s)) or np.any((s < 0.0) | (s > 1.0)):
            raise ValueError(f"s must be in [0, 1], got {s!r}")
        return self.phi_start + s * (self.phi_end - self.phi_start)

    def path_point_H(self, s) -> tuple[np.ndarray, np.ndarray]:
        """Surface point p_HP [m] and outward unit normal n_H at path
        parameter s (scalar: (3,) each; array of K: (K, 3) each)."""
        phi = self._phi(s)
        a, _, c = self.semi_axes
        zero = np.zeros_like(phi)
        p = np.stack([a * np.cos(phi), zero, c * np.sin(phi)], axis=-1)
        n = np.stack([np.cos(phi) / a, zero, np.sin(phi) / c], axis=-1)
        return p, n / np.linalg.norm(n, axis=-1, keepdims=True)

    def path_point_W(
        self, s, X_WH: RigidTransform | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """p_WP [m] and n_W at s; ``X_WH`` defaults to the weld pose (pass
        ``frame_H.CalcPoseInWorld(context)`` for a moving parent)."""
        X_WH = self.X_WH if X_WH is None else X_WH
        p_HP, n_H = self.path_point_H(s)
        R = X_WH.rotation().matrix()
        return p_HP @ R.T + X_WH.translation(), n_H @ R.T


def add_curved_surface(
    plant: MultibodyPlant,
    *,
    X_WH: RigidTransform,
    variant: str = "first",
    semi_axes=None,
    name: str | None = None,
    phi_start: float = 5.0 * math.pi / 6.0,
    phi_end: float = math.pi / 6.0,
    stiffness: float = DEFAULT_STIFFNESS,
    dissipation: float = DEFAULT_DISSIPATION,
    friction: float = DEFAULT_FRICTION,
    parent_frame: Frame | None = None,
) -> CurvedSurface:
    """Add a shoe-like convex surface for grinding (an Ellipsoid).

    An ellipsoid is one convex primitive: point contact with it (and
    SceneGraph's signed distance to a point) works, and it has a closed-form
    surface point and normal, so the grinding path is known exactly.  Its
    curvature radius along the path runs from a^2/c at the apex (327 mm for
    the first shoe) to 79 mm at the default path ends (321 and 85 mm for
    the second), all above the grinder drum's 25 mm.

    Args:
        plant: registered with a SceneGraph, not finalized.
        X_WH: pose of H (see :class:`CurvedSurface`).
        variant: a key of :data:`SHOE_SEMI_AXES`; ignored when
            ``semi_axes`` is given.
        semi_axes: (3,) custom semi-axes [m].
        name: default ``"shoe_{variant}"``.
        phi_start, phi_end: the path's ends [rad], in [0, pi] (the upper
            half) and different.
        stiffness, dissipation, friction: see :func:`contact_properties`.
        parent_frame: weld to this frame instead of the world.

    Raises:
        ValueError: unknown variant, semi-axes not three positive numbers,
            path ends outside [0, pi] or equal, bad contact parameters, bad
            X_WH or plant.
    """
    if semi_axes is None:
        if variant not in SHOE_SEMI_AXES:
            raise ValueError(
                f"variant must be one of {list(SHOE_SEMI_AXES)}, got {variant!r}"
            )
        semi_axes = SHOE_SEMI_AXES[variant]
    else:
        variant = "custom"
    try:
        axes = np.array(semi_axes, dtype=float)
    except (TypeError, ValueError):
        axes = np.array([])
    if axes.shape != (3,) or not np.all(np.isfinite(axes)) or np.any(axes <= 0):
        raise ValueError(
            f"semi_axes must be three positive lengths [m], got {semi_axes!r}"
        )
    phi_start = finite("phi_start", phi_start)
    phi_end = finite("phi_end", phi_end)
    for label, phi in (("phi_start", phi_start), ("phi_end", phi_end)):
        if not 0.0 <= phi <= math.pi:
            raise ValueError(f"{label} must be in [0, pi] [rad], got {phi!r}")
    if phi_start == phi_end:
        raise ValueError(f"phi_start and phi_end must differ, both are {phi_end!r}")
    _check_contact_parameters(stiffness, dissipation, friction)
    name = f"shoe_{variant}" if name is None else name
    instance, body = _add_fixture_body(plant, name, X_WH, parent_frame)
    surface_id = register_environment_geometry(
        plant,
        body,
        RigidTransform(),
        Ellipsoid(*axes),
        f"{name}_surface",
        contact_properties(stiffness, dissipation, friction),
        _LEATHER,
    )
    axes.setflags(write=False)
    return CurvedSurface(
        **_environment_fields(
            name, instance, body, X_WH, (stiffness, dissipation, friction), [surface_id]
        ),
        variant=variant,
        semi_axes=axes,
        phi_start=phi_start,
        phi_end=phi_end,
    )


# -- 3. and 4. cylindrical bores ----------------------------------------------


@dataclass(frozen=True, eq=False)
class Bore(Environment):
    """A cylindrical bore approximated by a regular polygon of wall boxes.

    H sits at the centre of the entry, z_H out of the bore; the bore's
    bottom is at z_H = -depth.  The walls' inner faces are tangent to the
    circle of ``radius`` (the polygon's apothem), so a centred cylinder of
    ``part_radius`` has ``clearance`` to every face; moving sideways it
    touches a face after ``clearance`` when moving toward a face's middle
    and after ``max_lateral_play`` = clearance / cos(pi / num_sides) when
    moving toward a corner.

    Attributes:
        part_radius: radius of the cylinder the bore is made for [m].
        clearance: radius - part_radius [m].
        radius: apothem of the polygon, the nominal bore radius [m].
        corner_radius: radius / cos(pi / num_sides), the polygon's corners
            [m].
        max_lateral_play: clearance / cos(pi / num_sides) [m].
        depth: from the entry to the bottom [m].
        num_sides: number of wall boxes.
        insertion_axis_H: (3,) unit direction into the bore, -z_H.
        p_HB: (3,) centre of the bore's bottom in H [m].
        bottom_geometry_id: the bottom plate (the rest are walls).
    """

    part_radius: float
    clearance: float
    radius: float
    corner_radius: float
    max_lateral_play: float
    depth: float
    num_sides: int
    insertion_axis_H: np.ndarray
    p_HB: np.ndarray
    bottom_geometry_id: GeometryId


def _add_bore(
    plant,
    *,
    X_WH,
    name,
    part_radius,
    clearance,
    depth,
    wall_thickness,
    bottom_thickness,
    num_sides,
    materials,
    parent_frame,
    color,
) -> Bore:
    part_radius = positive_finite("part_radius", part_radius)
    if finite("clearance", clearance) < 0.0:
        raise ValueError(f"clearance must be >= 0 [m], got {clearance!r}")
    depth = positive_finite("depth", depth)
    wall = positive_finite("wall_thickness", wall_thickness)
    bottom = positive_finite("bottom_thickness", bottom_thickness)
    if isinstance(num_sides, bool) or not isinstance(num_sides, (int, np.integer)):
        raise ValueError(f"num_sides must be an integer >= 6, got {num_sides!r}")
    if num_sides < 6:
        raise ValueError(f"num_sides must be an integer >= 6, got {num_sides!r}")
    _check_contact_parameters(*materials)
    instance, body = _add_fixture_body(plant, name, X_WH, parent_frame)
    properties = contact_properties(*materials)

    radius = part_radius + float(clearance)
    half_angle = math.pi / num_sides
    # Wide enough that neighbouring boxes meet at the outer face too: the
    # ring is closed, and the overlap lies behind the neighbours' inner faces.
    width = 2.0 * (radius + wall) * math.tan(half_angle)
    ids = []
    for k in range(int(num_sides)):
        R_HK = RotationMatrix.MakeZRotation(2.0 * half_angle * k)
        ids.append(
            register_environment_geometry(
                plant,
                body,
                RigidTransform(R_HK, R_HK @ [radius + wall / 2.0, 0.0, -depth / 2.0]),
                Box(wall, width, depth),
                f"{name}_wall_{k}",
                properties,
                color,
            )
        )
    outer = 2.0 * (radius + wall)
    bottom_id = register_environment_geometry(
        plant,
        body,
        RigidTransform([0.0, 0.0, -depth - bottom / 2.0]),
        Box(outer, outer, bottom),
        f"{name}_bottom",
        properties,
        color,
    )
    ids.append(bottom_id)
    return Bore(
        **_environment_fields(name, instance, body, X_WH, materials, ids),
        part_radius=part_radius,
        clearance=float(clearance),
        radius=radius,
        corner_radius=radius / math.cos(half_angle),
        max_lateral_play=float(clearance) / math.cos(half_angle),
        depth=depth,
        num_sides=int(num_sides),
        insertion_axis_H=np.array([0.0, 0.0, -1.0]),
        p_HB=np.array([0.0, 0.0, -depth]),
        bottom_geometry_id=bottom_id,
    )


def add_actuator_housing(
    plant: MultibodyPlant,
    *,
    X_WH: RigidTransform,
    name: str = "actuator_housing",
    part_radius: float = ACTUATOR_RADIUS,
    clearance: float = 0.3e-3,
    depth: float = 0.05,
    wall_thickness: float = 0.01,
    bottom_thickness: float = 0.01,
    num_sides: int = 16,
    stiffness: float = DEFAULT_STIFFNESS,
    dissipation: float = DEFAULT_DISSIPATION,
    friction: float = DEFAULT_FRICTION,
    parent_frame: Frame | None = None,
) -> Bore:
    """Add the housing of the UR10 assembly: a bore for the actuator tube.

    A concave cylinder is not one convex shape, and point contact needs
    convex ones, so the bore is ``num_sides`` boxes around the circle (see
    :class:`Bore`); 16 sides keep the corners within 2 % of the radius
    (0.4 mm at 20 mm).

    Args:
        plant: registered with a SceneGraph, not finalized.
        X_WH: pose of the bore's entry frame H (see :class:`Bore`).
        name: model instance and body name.
        part_radius: of the inserted actuator tube [m], 20 mm by default
            (:data:`ACTUATOR_RADIUS`).
        clearance: radial, bore radius minus part radius [m].
        depth, wall_thickness, bottom_thickness: [m].
        num_sides: polygon sides, >= 6.
        stiffness, dissipation, friction: see :func:`contact_properties`.
        parent_frame: weld to this frame instead of the world.

    Raises:
        ValueError: a dimension not positive (clearance: negative),
            num_sides not an integer >= 6, bad contact parameters, bad X_WH
            or plant.
    """
    return _add_bore(
        plant,
        X_WH=X_WH,
        name=name,
        part_radius=part_radius,
        clearance=clearance,
        depth=depth,
        wall_thickness=wall_thickness,
        bottom_thickness=bottom_thickness,
        num_sides=num_sides,
        materials=(stiffness, dissipation, friction),
        parent_frame=parent_frame,
        color=_HOUSING,
    )


def add_pole_socket(
    plant: MultibodyPlant,
    *,
    X_WH: RigidTransform,
    name: str = "pole_socket",
    part_radius: float = POLE_RADIUS,
    clearance: float = 0.5e-3,
    depth: float = 0.04,
    wall_thickness: float = 0.003,
    bottom_thickness: float = 0.005,
    num_sides: int = 16,
    stiffness: float = DEFAULT_STIFFNESS,
    dissipation: float = DEFAULT_DISSIPATION,
    friction: float = DEFAULT_FRICTION,
    parent_frame: Frame | None = None,
) -> Bore:
    """Add the socket the vacuum-cleaner pole is pushed into (LWR 4 pair).

    The socket is the widened end of the other pole segment: a bore for
    the pole of the ``pole_gripper`` tool (35 mm diameter), thin walls, and
    a stop at ``depth``.  Built like :func:`add_actuator_housing`; weld it
    to the other arm's tool body with ``parent_frame`` for the bimanual
    task, or to the world to assemble against a fixed segment.

    Args and Raises: as :func:`add_actuator_housing`; ``part_radius``
    defaults to :data:`POLE_RADIUS`.
    """
    return _add_bore(
        plant,
        X_WH=X_WH,
        name=name,
        part_radius=part_radius,
        clearance=clearance,
        depth=depth,
        wall_thickness=wall_thickness,
        bottom_thickness=bottom_thickness,
        num_sides=num_sides,
        materials=(stiffness, dissipation, friction),
        parent_frame=parent_frame,
        color=_POLE,
    )
