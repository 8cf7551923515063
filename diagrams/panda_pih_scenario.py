"""The Panda peg-in-hole's parameters, grasp and intended path (Section IV,
experiment 1): :class:`PandaPihScenario`, the ``panda-pih`` key of a
scenario file.

A policy learned for one grasp of a square peg fails once the grasp is
displaced (:func:`grasp_displacement`); the hole (:func:`hole_pose`) sits
where the policy ends, and the operator's intended path
(:func:`intended_path`) brings the displaced peg's tip into it.  The
station is built by :mod:`kinrefine.diagrams.panda_pih_station`, the
session run by :mod:`kinrefine.diagrams.panda_refinement`.  Usage::

    scenario = PandaPihScenario(grasp_offset_m=0.004)
    X_EP = grasp_displacement(scenario)  # where the displaced tip sits
    target = intended_path(dmp, scenario, X_EP)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from kinrefine.diagrams.methods import check_method
from kinrefine.diagrams.scenario_files import (
    check_choice,
    check_integer,
    check_knots,
    check_number,
    check_passes,
)
from kinrefine.diagrams.session import (
    blended_target_path,
)
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.free_body_impedance import ImpedanceGains
from kinrefine.systems.human_operator import OperatorParams, TargetPath
from kinrefine.systems.operator_perception import OperatorPerception
from kinrefine.systems.phase_controller import PhaseControllerParams
from kinrefine.systems.rls_learner import REGRESSORS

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


__all__ = [
    "FS_MIN_SPEED",
    "PANDA_PIH_GAINS",
    "PAPER_METHOD",
    "VELOCITY_PASS_GAINS",
    "PandaPihScenario",
    "grasp_displacement",
    "hole_pose",
    "intended_path",
    "nominal_tcp",
]
