"""The UR10 assembly's parameters, policy and intended path (Section IV,
experiment 3): :class:`Ur10AssemblyScenario`, the ``ur10-assembly`` key of a
scenario file.

The taught policy (:func:`fit_policy`) ends inserted at the bore's nominal
entry H0; the housing is then displaced (:func:`housing_pose`) and the
operator's intended path (:func:`intended_path`) is the policy's path moved
with it.  :func:`learning_gain` is K_l of d' (eq 22) and
:func:`scheduled_gain` the paper's wrist button.  The station is built by
:mod:`kinrefine.diagrams.ur10_station`, the session run by
:mod:`kinrefine.diagrams.ur10_assembly`.  Usage::

    scenario = Ur10AssemblyScenario(housing_offset_m=(0.0, 0.005, 0.0))
    dmp = fit_policy(scenario)
    target = intended_path(dmp, scenario)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix

from kinrefine.diagrams.methods import (
    check_method,
)
from kinrefine.diagrams.scenario_files import (
    check_integer,
    check_number,
    check_passes,
    check_vector,
)
from kinrefine.diagrams.session import (
    blended_target_path,
)
from kinrefine.models.demonstrations import Demonstration, peg_in_hole_approach
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.human_operator import (
    OperatorParams,
    TargetPath,
)
from kinrefine.systems.operator_perception import OperatorPerception
from kinrefine.systems.phase_controller import PhaseControllerParams
from kinrefine.systems.rls_learner import wrench_gain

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


__all__ = [
    "DEMONSTRATION_END",
    "ESTIMATOR_DEAD_ZONE",
    "FS_MIN_SPEED",
    "GAIN_SCHEDULES",
    "PAPER_METHOD",
    "Ur10AssemblyScenario",
    "assembly_demonstration",
    "fit_policy",
    "housing_pose",
    "intended_path",
    "learning_gain",
    "nominal_entry",
    "scheduled_gain",
]
