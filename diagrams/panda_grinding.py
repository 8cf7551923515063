"""The Panda shoe-grinding transfer (Section IV, experiment 2): ``panda-grinding``.

A grinding path demonstrated on one shoe is adapted to another, one size
larger: the operator pushes the grinder forward and backward along the
policy and presses it onto the new shoe over several passes, a last pass
teaches the speed, and the refined policy grinds the new shoe with the
demonstrated force.

The station (:func:`make_grinding_station`): a MultibodyPlant (1 ms) and
SceneGraph with the Panda (:func:`~kinrefine.models.panda.add_panda`), the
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

Decisions, findings and the ``metrics.json`` keys:
``docs/experiments/panda-grinding.md``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Multiplexer,
)
from scipy.ndimage import median_filter

from kinrefine.diagrams.methods import check_method, method_metrics, with_method
from kinrefine.diagrams.pass_plan import LegProgress, legs_of_passes
from kinrefine.diagrams.path_plots import draw_policy_paths, pass_policies
from kinrefine.diagrams.scenario_bounds import check_scenario_bounds
from kinrefine.diagrams.scenario_files import (
    check_integer,
    check_knots,
    check_number,
    check_passes,
)
from kinrefine.diagrams.session import (
    GuidedSession,
    SessionResult,
    collect_logs,
    force_window,
    outcome_timing,
    pass_metrics,
    replay_autonomously,
    scenario_dict,
    simulation_metrics,
    velocity_pass_metrics,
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
    session_ports,
    solve_start_ik,
    start_station,
)
from kinrefine.models.environments import (
    DEFAULT_STIFFNESS,
    CurvedSurface,
    add_curved_surface,
    effective_normal_stiffness,
)
from kinrefine.models.panda import add_panda
from kinrefine.models.tools import add_tool
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.contact_pressing import ContactForceOnBody, PressingOffset
from kinrefine.systems.free_body_impedance import ImpedanceGains
from kinrefine.systems.fs_impedance import FsImpedanceController
from kinrefine.systems.human_operator import (
    Leg,
    OperatorParams,
    TargetPath,
)
from kinrefine.systems.phase_controller import PhaseControllerParams
from kinrefine.systems.rls_learner import RlsParams, displacement_gain

GRINDING_GAINS = ImpedanceGains((3000.0, 500.0, 500.0), (30.0, 10.0, 10.0))
"""The paper's Panda stiffness along t, n, b [N/m]; rotation [N m/rad]."""

VELOCITY_PASS_GAINS = ImpedanceGains((3000.0, 500.0, 500.0), (30.0, 30.0, 30.0))
"""The velocity pass: rotation stiff, the normal plane as in refinement
(module docstring)."""

PAPER_METHOD = {
    "regressor": "kernel",
    "displacement": "d",
    "pressing_compensation": False,
    "learning_fraction": 0.025,
}
"""The keys ``method: paper`` sets (:mod:`kinrefine.diagrams.methods`):
eq (25) as written (the kernel vector x(s) of eq 10 as the regressor), the
paper's d of eq (21) (the Panda's), no pressing compensation (kinrefine's,
the paper describes none), and the kappa that worked best with them in the
scan of ``docs/experiments/paper-method.md``.  The stiffness is the
paper's on either method (:data:`GRINDING_GAINS`); gamma and the
Frenet-Serret hold, where the paper gives no number, stay the scenario's."""

DRUM_FACE_OFFSET = 0.015
"""From E (the drum's centre) to the drum's flat end face along z_E [m]:
the drum of :func:`~kinrefine.models.tools.add_tool` is 30 mm long."""

SHOE_VARIANTS = ("first", "second")


@dataclass
class PandaGrindingScenario:
    """The shoe-grinding transfer on the Panda.

    The scenario file ``models/scenarios/panda_grinding.yaml`` spells out
    these defaults (:mod:`kinrefine.diagrams.scenario_files`; ``kinrefine
    simulate --scenario panda_grinding``); the validation's messages name
    the field.

    Attributes:
        num_kernels: N of the policy.
        duration_s: tau of the demonstration [s].
        ramp_fraction: the demonstration's speed ramps, each this fraction
            of tau (module docstring).
        nominal_force_N: the grinding force the demonstration presses with
            [N]; sets the pressing depth.
        band_fraction: the success band, nominal +/- this fraction.
        band_progress: [start, end] progress over which the band applies.
        shoe_position: origin of H in W [m].
        shoe_yaw_deg: rotation of H about the world's z [deg].
        contact_stiffness: point-contact stiffness of the shoe [N/m] (the
            grinder's is 1e5, so the pair's is half of it at 1e5).
        passes: each pass a list of [to, speed [progress/s]] or [to,
            speed, dwell [s]] legs, from progress 0 (dwell: the hand
            presses that long at ``to``).
        velocity_profile: [progress, speed] knots of the velocity pass
            [progress/s]; empty to skip it.
        learning_fraction: kappa of :func:`displacement_gain` (module
            docstring: 0.15, because in contact the learner sees the whole
            displacement).
        regressor: the learner's regressor (``RlsParams.regressor``).
        gamma: P = gamma I at each reset of the RLS (``RlsParams.gamma``).
        fs_min_speed: path speed at nu = 1 below which the Frenet-Serret
            frame holds [m/s] (module docstring).
        displacement: "d" (eq 21) or "d_double_prime" (eq 24).
        pressing_compensation: give the learner the pressing offset
            (module docstring); False runs the paper's learner.
        contact_gate_N: the force over which the offset ramps in [N].
        force_limit_N: the replays' force guard [N].
        operator: the hand (PIH's: turning within 0.003 of the ends).
        phase_controller: eq (18)'s gains (k2 a fifth of the default, as in
            point_refinement).
        max_session_time: simulated time limit of the session [s].
        method: "kinrefine" (these defaults) or "paper": the paper's method,
            each key of :data:`PAPER_METHOD` set where the scenario leaves
            it at these defaults (:mod:`kinrefine.diagrams.methods`).
    """

    num_kernels: int = 30
    duration_s: float = 5.0
    ramp_fraction: float = 0.1
    nominal_force_N: float = 5.0
    band_fraction: float = 0.5
    band_progress: list[float] = field(default_factory=lambda: [0.1, 0.9])
    shoe_position: list[float] = field(default_factory=lambda: [0.55, 0.0, 0.05])
    shoe_yaw_deg: float = 90.0
    contact_stiffness: float = DEFAULT_STIFFNESS
    passes: list[list[list[float]]] = field(
        default_factory=lambda: [
            [[1.0, 0.15, 3.0], [0.0, 0.15, 3.0]],
            [[1.0, 0.15, 3.0], [0.0, 0.15, 3.0]],
        ]
    )
    velocity_profile: list[list[float]] = field(
        default_factory=lambda: [[0.0, 0.15], [0.5, 0.25], [1.0, 0.15]]
    )
    learning_fraction: float = 0.15
    regressor: str = "filtered"
    gamma: float = 1.0
    fs_min_speed: float = 0.03
    displacement: str = "d_double_prime"
    pressing_compensation: bool = True
    contact_gate_N: float = 1.0
    force_limit_N: float = 60.0
    operator: OperatorParams = field(
        default_factory=lambda: OperatorParams(
            tolerance=0.003, patience=2.0, rotational_stiffness=30.0
        )
    )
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
        for name in (
            "duration_s",
            "nominal_force_N",
            "contact_stiffness",
            "fs_min_speed",
            "contact_gate_N",
            "force_limit_N",
            "max_session_time",
        ):
            check_number(name, getattr(self, name), low=0.0, low_open=True)
        check_number("ramp_fraction", self.ramp_fraction, low=0.0, high=0.5)
        check_number("shoe_yaw_deg", self.shoe_yaw_deg)
        check_number("learning_fraction", self.learning_fraction, low=0.0, high=1.0)
        if not 0.0 < check_number("band_fraction", self.band_fraction) < 1.0:
            raise ValueError(
                f"band_fraction must be in (0, 1), got {self.band_fraction!r}"
            )
        if len(self.shoe_position) != 3:
            raise ValueError(
                f"shoe_position must be [x, y, z] [m], got {self.shoe_position!r}"
            )
        for value in self.shoe_position:
            check_number("shoe_position", value)
        if len(self.band_progress) != 2:
            raise ValueError(
                f"band_progress must be [start, end], got {self.band_progress!r}"
            )
        start, end = (check_number("band_progress", v) for v in self.band_progress)
        if not 0.0 <= start < end <= 1.0:
            raise ValueError(
                "band_progress must be [start, end] with 0 <= start < end <= 1, "
                f"got {list(self.band_progress)!r}"
            )
        check_passes("passes", self.passes, dwell=True)
        check_knots("velocity_profile", self.velocity_profile)

    @property
    def X_WH(self) -> RigidTransform:
        return RigidTransform(
            RotationMatrix.MakeZRotation(math.radians(self.shoe_yaw_deg)),
            np.asarray(self.shoe_position, dtype=float),
        )

    @property
    def band_N(self) -> tuple[float, float]:
        force = self.nominal_force_N
        return force * (1.0 - self.band_fraction), force * (1.0 + self.band_fraction)

    def pressing_depth(self, tool_stiffness: float = 1e5) -> float:
        """Depth of the face's reference beyond the surface for the nominal
        force: F (1 / K_n + 1 / k_contact) [m] (module docstring)."""
        k_contact = effective_normal_stiffness(tool_stiffness, self.contact_stiffness)
        k_normal = GRINDING_GAINS.translational[1]
        return self.nominal_force_N * (1.0 / k_normal + 1.0 / k_contact)


def _shoe_geometry(scenario: PandaGrindingScenario, variant: str) -> CurvedSurface:
    """The shoe's closed-form path, from a plant of its own (never simulated;
    the builder keeps the SceneGraph alive while the shoe is added)."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    return add_curved_surface(plant, X_WH=scenario.X_WH, variant=variant)


def grinding_poses(shoe: CurvedSurface, s, height: float):
    """E on ``shoe`` at path parameters s: (K, 3) positions, (K, 4) quaternions.

    E at p(s) + height n(s), z_E = -n, x_E against the path's direction
    (module docstring).  ``height`` is h - depth for the demonstration.
    """
    s = np.atleast_1d(np.asarray(s, dtype=float))
    p_WP, n_W = shoe.path_point_W(s)
    # The path's direction from the closed form's derivative in s.
    ds = 1e-6
    ahead = np.clip(s + ds, 0.0, 1.0)
    behind = np.clip(s - ds, 0.0, 1.0)
    tangent = shoe.path_point_W(ahead)[0] - shoe.path_point_W(behind)[0]
    tangent -= np.sum(tangent * n_W, axis=1, keepdims=True) * n_W
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    positions = p_WP + height * n_W
    quaternions = np.empty((s.size, 4))
    for k in range(s.size):
        z = -n_W[k]
        x = -tangent[k]
        y = np.cross(z, x)
        R = RotationMatrix(np.column_stack((x, y, z)))
        quaternions[k] = R.ToQuaternion().wxyz()
    return positions, quaternions


def path_timing(u, ramp: float) -> np.ndarray:
    """s(u) of the demonstration: constant speed with quintic speed ramps
    over the first and last ``ramp`` of the time u in [0, 1] (rest to rest,
    continuous jerk), s(0) = 0, s(1) = 1."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    speed = 1.0 / (1.0 - ramp)

    def ramp_integral(x):
        # The integral of the quintic smoothstep 6x^5 - 15x^4 + 10x^3.
        return x**6 - 3.0 * x**5 + 2.5 * x**4

    def rising(v):
        return np.where(
            v < ramp,
            speed * ramp * ramp_integral(v / ramp),
            speed * (0.5 * ramp + v - ramp),
        )

    return np.where(u <= 0.5, rising(u), 1.0 - rising(1.0 - u))


def grinding_demonstration(scenario: PandaGrindingScenario, variant: str = "first"):
    """(t, p, q) of the grinding pass on the ``variant`` shoe (module doc)."""
    shoe = _shoe_geometry(scenario, variant)
    t = np.linspace(0.0, scenario.duration_s, round(scenario.duration_s / 0.01) + 1)
    s = path_timing(t / scenario.duration_s, scenario.ramp_fraction)
    height = DRUM_FACE_OFFSET - scenario.pressing_depth()
    p, q = grinding_poses(shoe, s, height)
    return t, p, q


def intended_path(scenario: PandaGrindingScenario) -> TargetPath:
    """The operator's target: the demonstration's construction on the second
    shoe, at the same progress."""
    t, p, q = grinding_demonstration(scenario, "second")
    return TargetPath(progress=t / t[-1], p=p, q=q)


def fit_policy(scenario: PandaGrindingScenario) -> CartesianDmp:
    """The policy fitted to the demonstration on the first shoe."""
    t, p, q = grinding_demonstration(scenario, "first")
    return CartesianDmp.fit(t, p, q, num_kernels=scenario.num_kernels)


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

    controller = builder.AddSystem(
        FsImpedanceController(plant, robot.model_instance, tool.frame_E, GRINDING_GAINS)
    )
    K_l = displacement_gain(dmp.gains, scenario.learning_fraction)
    stack = add_wrench_stack(
        builder,
        dmp,
        RlsParams(K_l=tuple(K_l), gamma=scenario.gamma, regressor=scenario.regressor),
        displacement=scenario.displacement,
        phase_params=scenario.phase_controller,
        min_speed=scenario.fs_min_speed,
    )
    legs, pass_of_leg = _legs(scenario, with_operator)
    operator = add_operator(builder, target, legs, scenario.operator)
    drive = add_drive(builder, scenario.phase_controller, scenario.force_limit_N)
    contact = builder.AddSystem(ContactForceOnBody(tool.body.index()))
    depth = scenario.pressing_depth() if scenario.pressing_compensation else 0.0
    pressing = builder.AddSystem(PressingOffset(depth, scenario.contact_gate_N))
    add_hand(builder, plant, operator, tool.body, np.array((0.0, 0.0, tool.length)))

    connect = builder.Connect
    measured = connect_impedance_controller(builder, plant, robot, controller, stack)
    connect_by_name(builder, operator, measured)
    connect(plant.get_contact_results_output_port(), contact.get_input_port())
    connect(measured["p_WT"], pressing.GetInputPort("p_WT"))
    connect(contact.get_output_port(), pressing.GetInputPort("f_W"))
    connect(pressing.get_output_port(), stack.GetInputPort("p_WT"))
    connect(measured["quaternion_WT"], stack.GetInputPort("quaternion_WT"))
    connect(stack.GetOutputPort("progress"), operator.GetInputPort("progress"))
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
    add_visualizer(builder, scene["scene_graph"], meshcat)
    diagram = builder.Build()
    return GrindingStation(
        diagram=diagram,
        plant=plant,
        scene_graph=scene["scene_graph"],
        robot=robot,
        tool=tool,
        shoe=shoe,
        controller=controller,
        stack=stack,
        operator=operator,
        drive=drive,
        loggers=loggers,
        pass_of_leg=pass_of_leg,
        target=target,
        dmp=dmp,
        K_l=K_l,
        ports=measured,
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


FORCE_MEDIAN_WINDOW = 21
"""Samples (ms) of the moving median the band is judged on (module doc)."""


def smoothed_force(logs) -> np.ndarray:
    """|f| of the contact at every logged sample, through a 21 ms moving
    median (module docstring) [N]."""
    force = np.linalg.norm(logs["f_contact"].data(), axis=0)
    return median_filter(force, size=FORCE_MEDIAN_WINDOW, mode="nearest")


def force_along_path(logs, start: float, end: float, scenario) -> dict:
    """The contact force against progress in [start, end] of a replay, and
    its band statistics (``force_min_N``, ``force_max_N``, ``force_mean_N``,
    ``in_band_fraction``, ``in_band``; over ``band_progress``)."""
    times = logs["progress"].sample_times()
    window = (times > start) & (times <= end)
    force = smoothed_force(logs)[window]
    progress = logs["progress"].data()[0, window]
    low, high = scenario.band_progress
    # The first arrival: a replay that dwells at the end adds no path.
    forward = np.concatenate(([True], np.diff(progress) > 0.0))
    inside = forward & (progress >= low) & (progress <= high)
    band_low, band_high = scenario.band_N
    values = force[inside]
    if values.size == 0:
        return {
            "force_min_N": 0.0,
            "force_max_N": 0.0,
            "force_mean_N": 0.0,
            "in_band_fraction": 0.0,
            "in_band": False,
        }
    within = (values >= band_low) & (values <= band_high)
    return {
        "force_min_N": float(values.min()),
        "force_max_N": float(values.max()),
        "force_mean_N": float(values.mean()),
        "in_band_fraction": float(np.mean(within)),
        "in_band": bool(np.all(within)),
    }


def replay_policy(
    policy: CartesianDmp, scenario: PandaGrindingScenario, shoe_variant: str
) -> tuple[dict, dict]:
    """Execute ``policy`` at nu_cmd = 1 on a fresh station with the
    ``shoe_variant`` shoe, without operator.

    Returns the replay's metrics (those of :func:`force_along_path`, and
    ``max_force_N``, ``tripped``, ``stop_progress``, ``duration_s``,
    ``wall_s``, ``realtime_factor``) and its logs.
    """
    scenario = with_method(scenario, PAPER_METHOD)
    station = make_grinding_station(
        policy, scenario, shoe_variant=shoe_variant, with_operator=False
    )
    outcome, logs = replay_autonomously(
        start_run(station, operator_holds=False),
        3.0 * policy.tau,
        chunk=0.05,
        settle_s=0.3,
    )
    metrics = force_along_path(logs, outcome["start"], outcome["end"], scenario)
    force = np.linalg.norm(logs["f_contact"].data(), axis=0)
    metrics.update(
        {
            "max_force_N": float(force.max()),
            "tripped": outcome["tripped"],
            "stop_progress": outcome["stop_progress"],
            **outcome_timing(outcome),
        }
    )
    return metrics, logs


@dataclass(kw_only=True)
class PandaGrindingResult(SessionResult):
    """Everything the session produced
    (:class:`~kinrefine.diagrams.session.SessionResult`): also the policy
    after the velocity pass, the scenario, the replays' logs by name and
    the phases' time spans."""

    final_policy: CartesianDmp
    scenario: PandaGrindingScenario
    replay_logs: dict
    phases: dict


def run_panda_grinding(
    scenario: PandaGrindingScenario | None = None,
    *,
    first_shoe_replay: bool = True,
    progress=None,
) -> PandaGrindingResult:
    """Run the transfer: replays before, the passes, the velocity pass, the
    final replay on the second shoe.

    Args:
        scenario: the parameters (defaults if None).
        first_shoe_replay: also replay the original policy on the first shoe
            (the demonstration's own force; metrics ``first_shoe_replay``).
        progress: if given, called every 50 ms of simulated session with
            the simulated time [s] and the estimated fraction of the guided
            session done (:class:`~kinrefine.diagrams.pass_plan.LegProgress`),
            e.g. a :class:`~kinrefine.analysis.progress.ProgressReporter`.
    """
    scenario = PandaGrindingScenario() if scenario is None else scenario
    scenario = with_method(scenario, PAPER_METHOD)
    check_scenario_bounds(scenario, "panda-grinding")
    dmp = fit_policy(scenario)
    replay_logs = {}
    metrics = {"scenario": scenario_dict(scenario)}
    metrics.update(method_metrics(scenario, PAPER_METHOD))
    metrics["nominal"] = {
        "force_N": scenario.nominal_force_N,
        "band_N": list(scenario.band_N),
        "band_progress": list(scenario.band_progress),
        "pressing_depth_m": scenario.pressing_depth(),
    }
    wall_replays, sim_replays = 0.0, 0.0
    replays = [("initial_replay", "second")]
    if first_shoe_replay:
        replays.insert(0, ("first_shoe_replay", "first"))
    for name, variant in replays:
        metrics[name], replay_logs[name] = replay_policy(dmp, scenario, variant)
        wall_replays += metrics[name]["wall_s"]
        sim_replays += metrics[name]["duration_s"]

    station = make_grinding_station(dmp, scenario, shoe_variant="second")
    run = start_run(station, operator_holds=True)
    wall_start = time.perf_counter()
    session = GuidedSession(run.simulator, station.stack, run.stack_context, dmp)
    watch = LegProgress(progress, station.operator.plan, scenario.operator.turn_pause)
    session.run(
        lambda: watch(run.time, run.leg()),
        station.pass_of_leg,
        keep_going=lambda: run.time < scenario.max_session_time,
        on_velocity_pass=lambda: station.controller.SetStiffness(
            run.controller_context, VELOCITY_PASS_GAINS
        ),
    )
    snapshots, session_end, refined = session.snapshots, session.end, session.refined
    logs = collect_logs(station.loggers, run.root)
    session_wall = time.perf_counter() - wall_start

    times = logs["progress"].sample_times()
    contact = np.linalg.norm(logs["f_contact"].data(), axis=0)
    metrics["passes"] = pass_metrics(
        snapshots, station.target, 0.0, force_window(times, contact)
    )
    phases = {
        f"pass {index}": (snapshots[index - 1]["time"], snapshots[index]["time"])
        for index in range(1, len(snapshots))
    }
    final, velocity_metrics = velocity_pass_metrics(
        session, logs, scenario, times, contact
    )
    if velocity_metrics is not None:
        metrics["velocity_pass"] = velocity_metrics
        phases["velocity"] = (session.velocity_started, session_end)

    metrics["final_replay"], replay_logs["final_replay"] = replay_policy(
        final, scenario, "second"
    )
    metrics["simulation"] = simulation_metrics(
        session_end + sim_replays + metrics["final_replay"]["duration_s"],
        session_wall + wall_replays + metrics["final_replay"]["wall_s"],
    )
    return PandaGrindingResult(
        metrics=metrics,
        initial_policy=dmp,
        refined_policy=refined,
        final_policy=final,
        target=station.target,
        scenario=scenario,
        logs=logs,
        replay_logs=replay_logs,
        snapshots=snapshots,
        phases=phases,
    )


def write_outputs(result: PandaGrindingResult, out) -> list[Path]:
    """metrics.json and the figures of a session under ``out``."""
    return write_session_outputs(
        result.metrics,
        out,
        [
            ("paths", lambda path: plot_grinding_paths(result, path)),
            ("force_along_path", lambda path: plot_force_along_path(result, path)),
        ],
    )


def plot_grinding_paths(result: PandaGrindingResult, path_without_suffix) -> list[Path]:
    """Original and refined paths of E, the intended one and both shoes, in
    the path's plane (H's x-z plane)."""
    # Lazy: matplotlib (under the style) takes longer to import than the
    # scenario itself, and only the figures need it.
    import matplotlib.pyplot as plt

    from kinrefine.diagrams.style import SINGLE_COLUMN_WIDTH, paper_style, save_figure

    scenario = result.scenario
    X_HW = scenario.X_WH.inverse()

    def in_H(points):
        points = np.asarray(points)
        return points @ X_HW.rotation().matrix().T + X_HW.translation()

    policies = pass_policies(result.initial_policy, result.snapshots)
    phi = np.linspace(0.0, math.pi, 200)
    with paper_style():
        figure, ax = plt.subplots(
            figsize=(SINGLE_COLUMN_WIDTH, 2.4), layout="constrained"
        )
        for variant, colour in (("first", "0.6"), ("second", "0.3")):
            a, _, c = _shoe_geometry(scenario, variant).semi_axes
            ax.plot(
                a * np.cos(phi),
                c * np.sin(phi),
                color=colour,
                lw=1.5,
                label=f"{variant} shoe",
            )
        draw_policy_paths(
            ax,
            policies,
            result.target,
            TIME_STEP,
            to_frame=in_H,
            target_label="intended (second shoe)",
        )
        ax.set_xlabel("x_H (heel to toe) [m]")
        ax.set_ylabel("z_H [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(loc="lower center", ncols=2)
        return save_figure(figure, path_without_suffix)


def plot_force_along_path(
    result: PandaGrindingResult, path_without_suffix
) -> list[Path]:
    """Contact force against progress in the replays, with the band."""
    # Lazy: matplotlib (under the style) takes longer to import than the
    # scenario itself, and only the figures need it.
    import matplotlib.pyplot as plt

    from kinrefine.diagrams.style import SINGLE_COLUMN_WIDTH, paper_style, save_figure

    scenario = result.scenario
    low, high = scenario.band_N
    labels = {
        "first_shoe_replay": "original, first shoe",
        "initial_replay": "original, second shoe",
        "final_replay": "refined, second shoe",
    }
    with paper_style():
        figure, ax = plt.subplots(
            figsize=(SINGLE_COLUMN_WIDTH, 2.2), layout="constrained"
        )
        start, end = scenario.band_progress
        ax.fill_between(
            [start, end], [low, low], [high, high], color="0.85", label="band"
        )
        for index, (name, label) in enumerate(labels.items()):
            if name not in result.replay_logs:
                continue
            logs = result.replay_logs[name]
            progress = logs["progress"].data()[0]
            forward = np.concatenate(([True], np.diff(progress) > 0.0))
            ax.plot(
                progress[forward],
                smoothed_force(logs)[forward],
                color=f"C{index}",
                label=label,
            )
        ax.axhline(scenario.nominal_force_N, color="k", ls=":", lw=0.8)
        ax.set_xlabel("progress [-]")
        ax.set_ylabel("contact force [N]")
        ax.set_xlim(0.0, 1.0)
        ax.legend(loc="upper right")
        return save_figure(figure, path_without_suffix)


__all__ = [
    "GRINDING_GAINS",
    "PAPER_METHOD",
    "VELOCITY_PASS_GAINS",
    "GrindingStation",
    "PandaGrindingResult",
    "PandaGrindingScenario",
    "fit_policy",
    "force_along_path",
    "grinding_demonstration",
    "grinding_poses",
    "intended_path",
    "make_grinding_station",
    "path_timing",
    "replay_policy",
    "run_panda_grinding",
    "smoothed_force",
    "write_outputs",
]
