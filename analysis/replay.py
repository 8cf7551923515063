"""Meshcat replays of a refinement session as one self-contained HTML file.

Robot scenarios (:func:`robot_replay_html`: ``panda-pih``,
``panda-grinding``, ``ur10-assembly``, ``dual-lwr-poles``) draw the
station's own SceneGraph, its illustration geometry (the arm or both arms,
the tools, the hole, the shoe, the housing or the socket) through Drake's
``MeshcatVisualizer``, after the simulation: a plant of the same scene is
posed from the logged joint angles at each frame while Meshcat records
(``Meshcat.StartRecording``), so the simulation itself runs without a
visualizer and its realtime factor is unchanged.  The paths and the
Frenet-Serret triad are drawn as for the point scenario.  The arm is drawn
with its collision meshes (``light_robot``): the Panda's visual COLLADA
meshes would put 13.6 MB into every page, the STL collision meshes (as
OBJ) 0.3 MB.  Measured on the default sessions: ``panda-pih`` 3.4 MB at 5
fps and 4.5 MB at 15 fps, ``panda-grinding`` 3.2 and 4.3 MB (about 2.3 kB
a frame over the 2.5 MB of viewer and scene); at 15 fps ``ur10-assembly``
5.5 MB (1589 frames) and ``dual-lwr-poles`` 3.5 MB (370; the LWR 4 is drawn
from primitives, recoloured: :func:`recolour_bodies`); building a page
takes about 1 ms a frame.

The point scenario has no robot arm and no SceneGraph to visualize, so the
replay is drawn directly: the tool body, the Frenet-Serret frame at the
desired pose (a triad whose pose follows the logged R_WF), the desired
point, and three paths as lines: the policy before refinement, the refined
policy and the operator's target path.  The motion is a
``MeshcatAnimation`` keyed from the run's 1 kHz logs at a reduced frame
rate (the page stays small: every frame is a transform per moving object,
tens of bytes, on top of Meshcat's ~2.3 MB viewer); ``Meshcat.StaticHtml``
inlines the viewer's scripts, so the page opens offline.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import (
    Box,
    Cylinder,
    Meshcat,
    MeshcatAnimation,
    Rgba,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix

from kinrefine.diagrams.dual_lwr import (
    DualLwrPolesResult,
)
from kinrefine.diagrams.dual_lwr_station import (
    add_dual_lwr_scene,
)
from kinrefine.diagrams.panda_grinding import (
    PandaGrindingResult,
)
from kinrefine.diagrams.panda_grinding_station import (
    add_grinding_scene,
)
from kinrefine.diagrams.panda_pih_station import (
    add_pih_scene,
)
from kinrefine.diagrams.panda_refinement import (
    PandaPihResult,
)
from kinrefine.diagrams.ur10_assembly import (
    Ur10AssemblyResult,
)
from kinrefine.diagrams.ur10_station import (
    add_ur10_scene,
)
from kinrefine.models.files import atomic_write_text
from kinrefine.systems.cdmp import IDX

DEFAULT_REPLAY_FPS = 15.0
"""Frames per second of a replay: smooth enough to follow the operator's
turns (legs of seconds), a quarter of Meshcat's default 64."""

PATH_COLOURS = {
    "original": Rgba(0.45, 0.45, 0.45, 1.0),
    "refined": Rgba(0.85, 0.35, 0.05, 1.0),
    "target": Rgba(0.10, 0.60, 0.20, 1.0),
}
"""Line colours, as in the refinement plots: grey before, orange after, green
the target."""

_TRIAD_LENGTH = 0.04
_TRIAD_RADIUS = 0.0015


def add_triad(meshcat: Meshcat, path: str, length=_TRIAD_LENGTH, radius=_TRIAD_RADIUS):
    """Three cylinders along x (red), y (green), z (blue) of the frame ``path``.

    For the Frenet-Serret frame [t n b]: red the tangent t, green the normal
    n, blue the binormal b.
    """
    axes = (
        ("x", RotationMatrix.MakeYRotation(np.pi / 2), Rgba(0.9, 0.1, 0.1, 1)),
        ("y", RotationMatrix.MakeXRotation(-np.pi / 2), Rgba(0.1, 0.8, 0.1, 1)),
        ("z", RotationMatrix(), Rgba(0.1, 0.2, 0.9, 1)),
    )
    for name, R, colour in axes:
        X = RigidTransform(R, R.multiply(np.array((0.0, 0.0, length / 2))))
        meshcat.SetObject(f"{path}/{name}", Cylinder(radius, length), colour)
        meshcat.SetTransform(f"{path}/{name}", X)


def _pose(q_wxyz, p) -> RigidTransform:
    from pydrake.common.eigen_geometry import Quaternion

    q = np.asarray(q_wxyz, dtype=float)
    return RigidTransform(Quaternion(q / np.linalg.norm(q)), np.asarray(p, dtype=float))


def _frame_pose(R_WF_flat, p) -> RigidTransform:
    R = np.asarray(R_WF_flat, dtype=float).reshape(3, 3, order="F")
    # Before the first defined frame the log holds zeros; a projection keeps
    # the triad drawable.
    if not np.all(np.isfinite(R)) or abs(np.linalg.det(R)) < 0.5:
        R = np.eye(3)
    return RigidTransform(RotationMatrix.ProjectToRotationMatrix(R), p)


def point_replay_html(
    result,
    *,
    fps: float = DEFAULT_REPLAY_FPS,
    meshcat: Meshcat | None = None,
    time_step: float = 1e-3,
) -> str:
    """The replay page of a point-scenario run.

    Args:
        result: a :class:`~kinrefine.diagrams.point_refinement.PointResult`.
        fps: frames per second of the animation (> 0); the logs are sampled
            at this rate.
        meshcat: the Meshcat to draw in (its scene is replaced under
            ``/replay``); None starts one here.
        time_step: step of the policies' rollouts drawn as paths [s].

    Returns:
        The self-contained HTML (``Meshcat.StaticHtml``).
    """
    if not fps > 0.0:
        raise ValueError(f"fps must be positive, got {fps!r}")
    if meshcat is None:
        meshcat = Meshcat()
    meshcat.Delete("/replay")
    root = "/replay"
    # The FS triad is the frame that matters; the world axes at the origin,
    # far from the path, would only be mistaken for it.
    meshcat.SetProperty("/Axes", "visible", False)

    paths = {
        "original": result.initial_policy.rollout(time_step, 1.0).p,
        "refined": result.final_policy.rollout(time_step, 1.0).p,
        "target": np.asarray(result.target.p),
    }
    for name, points in paths.items():
        meshcat.SetLine(
            f"{root}/paths/{name}", points.T, line_width=3.0, rgba=PATH_COLOURS[name]
        )

    # A peg along the tool's z (the approach direction) in a square grip.
    meshcat.SetObject(
        f"{root}/tool/peg", Cylinder(0.008, 0.08), Rgba(0.70, 0.72, 0.78, 1.0)
    )
    meshcat.SetTransform(f"{root}/tool/peg", RigidTransform([0.0, 0.0, 0.02]))
    meshcat.SetObject(
        f"{root}/tool/grip", Box(0.03, 0.03, 0.03), Rgba(0.25, 0.30, 0.45, 1.0)
    )
    meshcat.SetTransform(f"{root}/tool/grip", RigidTransform([0.0, 0.0, -0.035]))
    add_triad(meshcat, f"{root}/fs_frame")
    meshcat.SetObject(f"{root}/desired", Sphere(0.004), Rgba(0.95, 0.75, 0.10, 1.0))

    logs = result.logs
    times = logs["tool"].sample_times()
    tool = logs["tool"].data()
    cdmp = logs["cdmp"].data()
    frame = logs["frame"].data()
    frame_times = np.arange(0.0, times[-1] + 0.5 / fps, 1.0 / fps)
    indices = np.clip(np.searchsorted(times, frame_times), 0, times.size - 1)
    animation = MeshcatAnimation(frames_per_second=fps)
    for k, i in enumerate(indices):
        p_WD = cdmp[IDX.p, i]
        animation.SetTransform(k, f"{root}/tool", _pose(tool[0:4, i], tool[4:7, i]))
        animation.SetTransform(
            k, f"{root}/desired", RigidTransform(np.asarray(p_WD, dtype=float))
        )
        animation.SetTransform(k, f"{root}/fs_frame", _frame_pose(frame[:, i], p_WD))
    meshcat.SetAnimation(animation)

    everything = np.vstack(list(paths.values()))
    centre = 0.5 * (everything.min(axis=0) + everything.max(axis=0))
    extent = float(np.max(everything.max(axis=0) - everything.min(axis=0)))
    direction = np.array((1.0, -1.2, 0.8)) / np.linalg.norm((1.0, -1.2, 0.8))
    meshcat.SetCameraPose(centre + 1.6 * max(extent, 0.1) * direction, centre)
    return meshcat.StaticHtml()


REPLAY_GAP_S = 1.0
"""Seconds the replay holds the last frame of one part (the session, a
replay of a policy) before the next starts."""


ROBOT_COLOUR = Rgba(0.92, 0.92, 0.94, 1.0)
"""The robot's links in a light replay (a Panda's white)."""


def _stl_as_obj(path) -> str:
    """A binary or ASCII STL file's triangles as Wavefront OBJ text (Meshcat
    draws OBJ, not STL)."""
    from pathlib import Path

    data = Path(path).read_bytes()
    count = int.from_bytes(data[80:84], "little") if len(data) >= 84 else -1
    if len(data) == 84 + 50 * count:
        record = np.dtype(
            [("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attribute", "<u2")]
        )
        vertices = np.frombuffer(data, dtype=record, count=count, offset=84)["v"]
    else:
        numbers = [
            line.split()[1:4]
            for line in data.decode("ascii", "replace").splitlines()
            if line.strip().startswith("vertex")
        ]
        vertices = np.asarray(numbers, dtype=float).reshape(-1, 3, 3)
    lines = [f"v {x:.5g} {y:.5g} {z:.5g}" for x, y, z in vertices.reshape(-1, 3)]
    lines += [f"f {3 * k + 1} {3 * k + 2} {3 * k + 3}" for k in range(len(vertices))]
    return "\n".join(lines) + "\n"


def _collision_mesh_of(visual_path):
    """The collision mesh beside a visual mesh in the example-robot-data
    layout (``meshes/visual/link1.dae`` -> ``meshes/collision/link1.stl``),
    or None."""
    from pathlib import Path

    visual = Path(visual_path)
    if visual.parent.name != "visual":
        return None
    candidate = visual.parent.parent / "collision" / f"{visual.stem}.stl"
    return candidate if candidate.is_file() else None


def _draw_robot_with_collision_meshes(plant, scene_graph, instance) -> int:
    """Replace each visual mesh of ``instance``'s bodies whose collision
    mesh lies beside it (:func:`_collision_mesh_of`) by that coarser mesh
    (as OBJ, coloured :data:`ROBOT_COLOUR`), in ``scene_graph``'s model
    before the diagram is built; returns how many were replaced."""
    from pydrake.common import MemoryFile
    from pydrake.geometry import (
        GeometryInstance,
        IllustrationProperties,
        InMemoryMesh,
        Mesh,
        Role,
    )

    inspector = scene_graph.model_inspector()
    source = plant.get_source_id()
    replaced = 0
    for body_index in plant.GetBodyIndices(instance):
        frame = plant.GetBodyFrameIdOrThrow(body_index)
        for geometry in inspector.GetGeometries(frame, Role.kIllustration):
            shape = inspector.GetShape(geometry)
            if not isinstance(shape, Mesh) or shape.source().is_in_memory():
                continue
            stl = _collision_mesh_of(shape.source().path())
            if stl is None:
                continue
            name = inspector.GetName(geometry)
            obj = MemoryFile(_stl_as_obj(stl), ".obj", f"{stl.stem}.obj")
            light = GeometryInstance(
                inspector.GetPoseInFrame(geometry),
                Mesh(InMemoryMesh(mesh_file=obj), shape.scale3()),
                f"{name}_light",
            )
            properties = IllustrationProperties()
            properties.AddProperty("phong", "diffuse", ROBOT_COLOUR)
            light.set_illustration_properties(properties)
            scene_graph.RemoveRole(source, geometry, Role.kIllustration)
            scene_graph.RegisterGeometry(source, frame, light)
            replaced += 1
    return replaced


def make_translucent(plant, scene_graph, body, alpha: float) -> None:
    """Set the opacity of ``body``'s illustration geometry to ``alpha``, in
    ``scene_graph``'s model before the diagram is built (the grinding
    replay's shoe: the intended path lies inside it)."""
    from pydrake.geometry import IllustrationProperties, Role

    inspector = scene_graph.model_inspector()
    source = plant.get_source_id()
    frame = plant.GetBodyFrameIdOrThrow(body.index())
    for geometry in inspector.GetGeometries(frame, Role.kIllustration):
        old = inspector.GetIllustrationProperties(geometry)
        colour = old.GetPropertyOrDefault("phong", "diffuse", Rgba(0.8, 0.8, 0.8, 1))
        properties = IllustrationProperties(old)
        properties.UpdateProperty(
            "phong", "diffuse", Rgba(colour.r(), colour.g(), colour.b(), alpha)
        )
        # Removed and assigned anew: a replacement warns about visualizers.
        scene_graph.RemoveRole(source, geometry, Role.kIllustration)
        scene_graph.AssignRole(source, geometry, properties)


def recolour_bodies(plant, scene_graph, instance, colour: Rgba) -> None:
    """Draw every body of ``instance`` in ``colour`` (its illustration
    geometry's diffuse colour), in ``scene_graph``'s model before the
    diagram is built: the LWR 4's KUKA orange would be taken for the
    refined path's orange."""
    from pydrake.geometry import IllustrationProperties, Role

    inspector = scene_graph.model_inspector()
    source = plant.get_source_id()
    for body_index in plant.GetBodyIndices(instance):
        frame = plant.GetBodyFrameIdOrThrow(body_index)
        for geometry in inspector.GetGeometries(frame, Role.kIllustration):
            properties = IllustrationProperties(
                inspector.GetIllustrationProperties(geometry)
            )
            properties.UpdateProperty("phong", "diffuse", colour)
            scene_graph.RemoveRole(source, geometry, Role.kIllustration)
            scene_graph.AssignRole(source, geometry, properties)


def robot_replay_html(
    build_scene,
    parts,
    paths: dict,
    *,
    fps: float = DEFAULT_REPLAY_FPS,
    meshcat: Meshcat | None = None,
    light_robot: bool = True,
    robot_colour: Rgba | None = None,
    camera_offset=(0.7, -0.8, 0.45),
    camera_target=None,
) -> tuple[str, dict]:
    """The replay page of a robot scenario, keyed from logged joint states.

    Args:
        build_scene: ``build_scene(builder) -> (plant, scene_graph,
            robots)``: adds the finalized MultibodyPlant and SceneGraph of
            the station every part ran on.  ``robots`` is the robot's model
            instance (its positions are the first ones of the logged state
            ``q``) or a tuple of the robots' instances (``q`` is then the
            whole plant's state, the two LWR 4 of ``dual-lwr-poles``).
        parts: (label, logs) pairs played one after the other, the last
            frame of each held :data:`REPLAY_GAP_S`; each ``logs`` has
            ``q`` (the robot's state), ``cdmp`` (the stack's CDMP state:
            the desired position) or ``p_WD`` (that position itself) and
            ``frame`` (R_WF, column-major), logged at the same times.
        paths: name -> (K, 3) points of the lines to draw, names of
            :data:`PATH_COLOURS`.
        fps: frames per second (> 0): the logs are sampled at this rate.
        meshcat: the Meshcat to draw in; None starts one here.
        light_robot: draw the robot's links with their collision meshes
            (the Panda's: 0.13 MB of STL) instead of the visual ones (10 MB
            of COLLADA, 13.6 MB in the page); the tool and the environment
            keep their illustration geometry and colours.
        robot_colour: draw the robots' links in this colour
            (:func:`recolour_bodies`), or keep theirs (None).
        camera_offset: the camera from the point it looks at [m].
        camera_target: that point [m]; None: the paths' centre.

    Returns:
        The self-contained HTML (``Meshcat.StaticHtml``) and statistics:
        ``frames``, ``parts`` (label -> [start, end] time in the replay
        [s]) and ``seconds`` (wall time to build the page).
    """
    import time

    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
    from pydrake.systems.framework import DiagramBuilder

    if not fps > 0.0:
        raise ValueError(f"fps must be positive, got {fps!r}")
    wall = time.perf_counter()
    if meshcat is None:
        meshcat = Meshcat()
    root = "/replay"
    meshcat.Delete(root)
    meshcat.SetProperty("/Axes", "visible", False)
    for name, points in paths.items():
        meshcat.SetLine(
            f"{root}/paths/{name}",
            np.asarray(points, dtype=float).T,
            line_width=3.0,
            rgba=PATH_COLOURS[name],
        )
    add_triad(meshcat, f"{root}/fs_frame", length=0.06, radius=0.002)
    meshcat.SetObject(f"{root}/desired", Sphere(0.005), Rgba(0.95, 0.75, 0.10, 1.0))

    builder = DiagramBuilder()
    plant, scene_graph, robots = build_scene(builder)
    whole_plant = isinstance(robots, tuple | list)
    instances = tuple(robots) if whole_plant else (robots,)
    if light_robot:
        for instance in instances:
            _draw_robot_with_collision_meshes(plant, scene_graph, instance)
    if robot_colour is not None:
        for instance in instances:
            recolour_bodies(plant, scene_graph, instance, robot_colour)
    params = MeshcatVisualizerParams(
        role=Role.kIllustration,
        prefix="replay_scene",
        publish_period=1.0 / fps,
        delete_on_initialization_event=False,
    )
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    vis_context = visualizer.GetMyContextFromRoot(context)
    n = plant.num_positions() if whole_plant else plant.num_positions(robots)

    def set_positions(q):
        if whole_plant:
            plant.SetPositions(plant_context, q)
        else:
            plant.SetPositions(plant_context, robots, q)

    meshcat.StartRecording(
        frames_per_second=fps, set_visualizations_while_recording=False
    )
    frame, spans = 0, {}
    for index, (label, logs) in enumerate(parts):
        times = logs["q"].sample_times()
        q, R_WF = logs["q"].data(), logs["frame"].data()
        if "cdmp" in logs:
            desired = logs["cdmp"].data()[IDX.p]
        else:
            desired = logs["p_WD"].data()
        sample_times = np.arange(times[0], times[-1] + 0.5 / fps, 1.0 / fps)
        indices = np.clip(np.searchsorted(times, sample_times), 0, times.size - 1)
        hold = round(REPLAY_GAP_S * fps) if index + 1 < len(parts) else 0
        start = frame
        for i in [*indices, *[indices[-1]] * hold]:
            # Mid-frame times: the recording floors t * fps to the frame.
            t = (frame + 0.5) / fps
            context.SetTime(t)
            set_positions(q[:n, i])
            visualizer.ForcedPublish(vis_context)
            p_WD = np.asarray(desired[:, i], dtype=float)
            meshcat.SetTransform(f"{root}/desired", RigidTransform(p_WD), t)
            meshcat.SetTransform(f"{root}/fs_frame", _frame_pose(R_WF[:, i], p_WD), t)
            frame += 1
        spans[label] = [start / fps, frame / fps]
    meshcat.StopRecording()
    meshcat.PublishRecording()

    if camera_target is None:
        everything = np.vstack([np.asarray(p, dtype=float) for p in paths.values()])
        centre = 0.5 * (everything.min(axis=0) + everything.max(axis=0))
    else:
        centre = np.asarray(camera_target, dtype=float)
    meshcat.SetCameraPose(centre + np.asarray(camera_offset, dtype=float), centre)
    html = meshcat.StaticHtml()
    return html, {
        "frames": frame,
        "parts": spans,
        "seconds": time.perf_counter() - wall,
    }


def _policy_path(policy, time_step: float = 1e-3) -> np.ndarray:
    return policy.rollout(time_step, 1.0).p


def _session_paths(result, refined) -> dict:
    """The original, ``refined`` and intended paths of E in a robot
    session's result (``refined``: the policy the final replay ran)."""
    return {
        "original": _policy_path(result.initial_policy),
        "refined": _policy_path(refined),
        "target": np.asarray(result.target.p),
    }


def panda_pih_replay_html(result, *, fps: float = DEFAULT_REPLAY_FPS, meshcat=None):
    """The replay of a ``panda-pih`` session
    (:class:`~kinrefine.diagrams.panda_refinement.PandaPihResult`): the
    failing attempt, the passes and the velocity pass, then the final
    replay of the refined policy; the paths of the nominal tool-centre
    point E (original, refined with the learned speed, intended).

    Returns (html, statistics) as :func:`robot_replay_html`.
    """
    if result.scenario is None:
        raise ValueError("the result carries no scenario to rebuild the scene from")

    def build_scene(builder):
        scene = add_pih_scene(builder, result.scenario, result.initial_policy)
        return scene["plant"], scene["scene_graph"], scene["robot"].model_instance

    parts = [("session", result.logs), ("final replay", result.replay_logs)]
    paths = _session_paths(result, result.final_policy)
    # From the hole's side, in front of the arm: the descent unobstructed.
    return robot_replay_html(
        build_scene,
        parts,
        paths,
        fps=fps,
        meshcat=meshcat,
        camera_offset=(0.35, -0.25, 0.15),
    )


def panda_grinding_replay_html(
    result, *, fps: float = DEFAULT_REPLAY_FPS, meshcat=None
):
    """The replay of a ``panda-grinding`` session
    (:class:`~kinrefine.diagrams.panda_grinding.PandaGrindingResult`), all
    on the second shoe: the original policy's replay (too hard a grind),
    the passes and the velocity pass, the final replay; the paths of E
    (original, refined, intended).

    Returns (html, statistics) as :func:`robot_replay_html`.
    """

    def build_scene(builder):
        scene = add_grinding_scene(builder, result.scenario, "second")
        plant, scene_graph = scene["plant"], scene["scene_graph"]
        # The intended path lies the pressing depth (10 mm) inside the shoe.
        make_translucent(plant, scene_graph, scene["shoe"].body, 0.55)
        return plant, scene_graph, scene["robot"].model_instance

    parts = []
    if "initial_replay" in result.replay_logs:
        parts.append(("original policy", result.replay_logs["initial_replay"]))
    parts.append(("session", result.logs))
    parts.append(("final replay", result.replay_logs["final_replay"]))
    paths = _session_paths(result, result.final_policy)
    # In front of the shoe, across the path (which runs along the world's y).
    return robot_replay_html(
        build_scene,
        parts,
        paths,
        fps=fps,
        meshcat=meshcat,
        camera_offset=(0.3, -0.06, 0.28),
    )


DUAL_LWR_CAMERA_OFFSET = (0.35, -0.15, 0.45)
"""The dual-lwr-poles camera from the paths' centre [m]: from above the
poles, in front of the pair; both wrists, the socket and the carry's paths
(15 cm across, 1.2 m between the arms) in view."""


def dual_lwr_poles_replay_html(
    result, *, fps: float = DEFAULT_REPLAY_FPS, meshcat=None
):
    """The replay of a ``dual-lwr-poles`` session
    (:class:`~kinrefine.diagrams.dual_lwr.DualLwrPolesResult`): both LWR 4,
    their pole grippers and the socket on pole 2; the guided session, then
    the insertion (if it ran); the paths of the absolute frame (original,
    refined, intended) and the Frenet-Serret frame at its desired pose.

    Returns (html, statistics) as :func:`robot_replay_html`.
    """
    station = result.station.scenario

    def build_scene(builder):
        scene = add_dual_lwr_scene(builder, station)
        arms = tuple(arm.model_instance for arm in scene["arms"])
        return scene["plant"], scene["scene_graph"], arms

    parts = [("session", result.logs)]
    if result.insertion_logs is not None:
        parts.append(("insertion", result.insertion_logs))
    paths = _session_paths(result, result.refined_policy)
    # The arms drawn light: the LWR 4's orange is the refined path's colour.
    return robot_replay_html(
        build_scene,
        parts,
        paths,
        fps=fps,
        meshcat=meshcat,
        robot_colour=ROBOT_COLOUR,
        camera_offset=DUAL_LWR_CAMERA_OFFSET,
    )


def _add_ur10_scene(builder, scenario):
    """The ``ur10-assembly`` station's plant and SceneGraph
    (:func:`~kinrefine.diagrams.ur10_station.add_ur10_scene`)."""
    scene = add_ur10_scene(builder, scenario)
    return scene["plant"], scene["scene_graph"], scene["robot"].model_instance


UR10_CAMERA_OFFSET = (0.3, 0.1, 0.15)
"""The ur10-assembly camera from the bore's entry [m]: beyond the housing,
a little above, looking back at the arm: the descent and the entry in view
(the paths part by millimetres only there)."""


def ur10_assembly_replay_html(result, *, fps: float = DEFAULT_REPLAY_FPS, meshcat=None):
    """The replay of a ``ur10-assembly`` session
    (:class:`~kinrefine.diagrams.ur10_assembly.Ur10AssemblyResult`): the
    UR10 with the peg and the actuator part, the displaced housing; the
    failing attempt and the guided passes, then the final replay of the
    refined policy; the paths of E (original, refined, intended).

    Returns (html, statistics) as :func:`robot_replay_html`.
    """
    if result.scenario is None:
        raise ValueError("the result carries no scenario to rebuild the scene from")
    parts = [("session", result.logs), ("final replay", result.replay_logs)]
    paths = _session_paths(result, result.refined_policy)
    return robot_replay_html(
        lambda builder: _add_ur10_scene(builder, result.scenario),
        parts,
        paths,
        fps=fps,
        meshcat=meshcat,
        camera_offset=UR10_CAMERA_OFFSET,
        camera_target=result.X_WH.translation(),
    )


def write_robot_replay(result, path, *, fps: float = DEFAULT_REPLAY_FPS):
    """Write the replay of a robot scenario's result (``panda-pih``,
    ``panda-grinding``, ``ur10-assembly``, ``dual-lwr-poles``) to ``path``
    (atomically); returns (path, statistics)."""
    if isinstance(result, PandaPihResult):
        html, statistics = panda_pih_replay_html(result, fps=fps)
    elif isinstance(result, PandaGrindingResult):
        html, statistics = panda_grinding_replay_html(result, fps=fps)
    elif isinstance(result, DualLwrPolesResult):
        html, statistics = dual_lwr_poles_replay_html(result, fps=fps)
    elif isinstance(result, Ur10AssemblyResult):
        html, statistics = ur10_assembly_replay_html(result, fps=fps)
    else:
        raise TypeError(f"no robot replay for a {type(result).__name__}")
    return atomic_write_text(path, html), statistics


def write_point_replay(result, path, **options):
    """Write :func:`point_replay_html` to ``path`` (atomically); return it."""
    return atomic_write_text(path, point_replay_html(result, **options))


__all__ = [
    "DEFAULT_REPLAY_FPS",
    "REPLAY_GAP_S",
    "add_triad",
    "dual_lwr_poles_replay_html",
    "make_translucent",
    "panda_grinding_replay_html",
    "panda_pih_replay_html",
    "point_replay_html",
    "recolour_bodies",
    "robot_replay_html",
    "ur10_assembly_replay_html",
    "write_point_replay",
    "write_robot_replay",
]
