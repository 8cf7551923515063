"""The point scenario's parameters, variants and target paths (Section III):
:class:`PointScenario`, the ``point`` key of a scenario file.

Variants (Section III; docs/method.md), :data:`VARIANTS`:

* ``a``: stiff along the tangent (3000 N/m), compliant in the normal plane
  (500 N/m), as the paper's Panda; d of eq (21), nu from the wrench (eq 18).
* ``b``: stiff in all directions with a wrench sensor, as the paper's UR10;
  d' of eq (22) (forces in the normal plane), nu from the wrench.
* ``c``: compliant in all directions (500 N/m, 50 N m/rad), no sensor, as
  the paper's KUKA LWR 4 setup; d'' of eq (24), nu from eq (23).

:func:`target_path_for` is the operator's intended path (the policy's path
displaced by a :func:`bump` or a :func:`ramp`).  The diagram is built by
:mod:`kinrefine.diagrams.point_diagram`, the session run by
:mod:`kinrefine.diagrams.point_refinement`.  Usage::

    scenario = PointScenario(variant="b")
    target, _ = target_path_for(dmp, scenario)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from kinrefine.diagrams.methods import check_method
from kinrefine.diagrams.station import (
    TIME_STEP,
)
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.free_body_impedance import ImpedanceGains
from kinrefine.systems.human_operator import (
    OperatorParams,
    TargetPath,
)
from kinrefine.systems.phase_controller import PhaseControllerParams
from kinrefine.systems.rls_learner import (
    REGRESSORS,
)

FS_MIN_SPEED = 0.01
"""Path speed at nu = 1 below which the Frenet-Serret frame holds [m/s]."""

# Variant a learns with the augmented error at kappa = 1 and gamma = 3
# (rls_learner's module docstring: no update is counted twice, so the whole
# displacement can be absorbed per update): three passes reduce position,
# orientation and end-pose errors by 94, 95 and 98 %, against 78, 61, 63 %
# with the filtered regressor.  The wrench displacement d' of variant b has
# no pose to augment; variant c keeps the filtered regressor at kappa = 0.5
# too: with the augmented error its orientation falls 57 % instead of 72 %
# (d'' drops the rotation along t_r, and the augmented error's correction,
# not projected, then pushes along t_r).
VARIANTS = {
    "a": {
        "displacement": "d_normal",
        "phase": "wrench",
        "gains": ImpedanceGains((3000.0, 500.0, 500.0), (30.0, 10.0, 10.0)),
        "learner": {"regressor": "augmented", "learning_fraction": 1.0, "gamma": 3.0},
        "operator_feels_tangent": True,
    },
    "b": {
        "displacement": "d_prime",
        "phase": "wrench",
        "gains": ImpedanceGains((20000.0, 20000.0, 20000.0), (300.0, 300.0, 300.0)),
        "learner": {"regressor": "filtered", "learning_fraction": 0.5, "gamma": 1.0},
        "operator_feels_tangent": False,
    },
    "c": {
        "displacement": "d_double_prime",
        "phase": "displacement",
        "gains": ImpedanceGains((500.0, 500.0, 500.0), (50.0, 50.0, 50.0)),
        "learner": {"regressor": "filtered", "learning_fraction": 0.5, "gamma": 1.0},
        "operator_feels_tangent": True,
    },
}
"""Per variant: displacement (eqs 21/22/24, or d_normal: eq 21 with its
position part normal to t_p), nu law, FS stiffness, the learner's defaults,
whether the operator pushes along the felt t_p (PointScenario)."""

PAPER_METHOD = {
    "a": {
        "regressor": "kernel",
        "displacement": "d",
        "learning_fraction": 0.1,
        "translational_stiffness": [3000.0, 500.0, 500.0],
    },
    "b": {
        "regressor": "kernel",
        "displacement": "d_prime",
        "learning_fraction": 0.25,
    },
    "c": {
        "regressor": "kernel",
        "displacement": "d_double_prime",
        "learning_fraction": 0.25,
        "translational_stiffness": [500.0, 500.0, 500.0],
        "rotational_stiffness": [50.0, 50.0, 50.0],
    },
}
"""Per variant, the keys ``method: paper`` sets (:mod:`kinrefine.diagrams.
methods`): eq (25) as written (the kernel vector x(s) of eq 10 as the
regressor); the paper's displacement for the robot the variant stands for
(a: d of eq 21, the Panda; b: d' of eq 22, the UR10; c: d'' of eq 24, the
LWRs); the paper's stiffnesses (a: 3000 N/m along the tangent, 500 N/m in
the normal plane; c: 500 N/m and 50 N m/rad; b is stiff everywhere, the
paper gives no number); and the kappa that worked best with them in the
scan of ``docs/experiments/paper-method.md``.  gamma and the rotational
stiffness of a, where the paper gives no number, stay the variant's."""


def paper_preset(scenario: PointScenario) -> dict:
    """The keys ``method: paper`` sets on ``scenario`` (its variant's
    :data:`PAPER_METHOD`)."""
    return PAPER_METHOD[scenario.variant]


DISPLACEMENTS = ("d", "d_prime", "d_double_prime", "d_normal")
"""Displacements a scenario may choose (:mod:`kinrefine.systems.displacements`)."""

VELOCITY_PASS_NORMAL_STIFFNESS = (20000.0, 300.0)
"""Normal and binormal stiffness of the velocity pass [N/m, N m/rad]: the
pass raises them to keep the tool on the path (Section III); the tangent
keeps the variant's stiffness, so the operator still sets the speed through
eq (18) or, for variant c, eq (23)."""


def velocity_pass_gains(gains: ImpedanceGains) -> ImpedanceGains:
    """The variant's gains with the normal plane stiffened for the velocity pass."""
    translational, rotational = VELOCITY_PASS_NORMAL_STIFFNESS
    return ImpedanceGains(
        (gains.translational[0], translational, translational),
        (gains.rotational[0], rotational, rotational),
    )


@dataclass
class PointScenario:
    """A refinement session on the compliant tool.

    Attributes:
        variant: "a", "b" or "c" (module docstring).
        num_kernels: N.
        offset_middle_m: the target path's offset from the policy over the
            middle of the path [m], normal to the path.
        offset_middle_deg: the target's rotation offset over the middle [deg].
        offset_end_m: the target's offset of the end pose [m], horizontal.
        passes: each pass a list of legs [target progress in [0, 1], speed
            in progress per second > 0]; a pass ends at an end of the path.
        velocity_profile: [progress, speed] knots of the operator's speed in
            the velocity pass [progress/s], progress strictly increasing in
            [0, 1], speeds > 0; empty to skip the pass.
        learning_fraction: kappa of :func:`displacement_gain`, in [0, 1];
            None keeps the variant's (:data:`VARIANTS`: 1 with the augmented
            error, 0.5 for variant b).
        gamma: P reset value, > 0; None keeps the variant's (3, or 1 for b).
        forgetting: lambda, in (0, 1].
        regressor: the learner's regressor (:data:`REGRESSORS` of
            :mod:`kinrefine.systems.rls_learner`): "filtered", "kernel" or
            "augmented" (the filtered regressor with the augmented error; not
            with the wrench displacement d_prime, e.g. variant b); None keeps
            the variant's ("augmented" for a and c, "filtered" for b).
        end_dwell_s: seconds the operator keeps pressing at an end of the
            path before turning (:class:`~kinrefine.systems.human_operator.Leg`
            ``dwell``), >= 0, for the legs of the passes that go to 0 or 1:
            the phase has stopped there, and only a press lets the learner
            refine the end pose.  Default 3 s: the end pose's error falls
            from 10 mm to 0.17 mm in three passes of variant a, against
            1.3 mm with a 1 s press and 1.8 mm without one (the end pose
            converges only while nu > 0 there).
        displacement: override of the variant's displacement (one of
            :data:`DISPLACEMENTS`); None keeps the variant's.  Variant a
            defaults to "d_normal", not the paper's "d" (eq 21): the push
            that sets nu displaces the tool along the tangent by F / 3000
            N/m (2.7 mm at 8 N, as large as the corrections), and eq (21)
            teaches that as a shift of the position along the path which
            the orientation does not share; measured against the target at
            the nearest position, the orientation is then out of step by
            up to 1 deg where the path moves slowly (its first third).
            "d_normal" drops that tangential part of d_p and keeps all of
            d_r; "d_double_prime" (eq 24) also drops d_r along t_r, which
            holds part of the target's rotation offset.
        translational_stiffness: K_p' along (t, n, b) of the Frenet-Serret
            frame [N/m], 3 positive numbers; None keeps the variant's
            (:data:`VARIANTS`).
        rotational_stiffness: K_q' along (t, n, b) [N m/rad], likewise.
        tool_mass_kg: mass of the tool body: the end effector's apparent
            mass (a Panda's operational-space inertia is a few kg), > 0.
        tool_rotational_inertia_kg_m2: its rotational inertia, isotropic,
            likewise the arm's apparent inertia at the flange, > 0.
        operator: the hand's parameters.  The operator goes to within
            0.003 of each end (and waits up to 4 s for the robot to get
            there) before turning: the end pose is set by the last few per
            cent of the path, which a turn at 0.02 short of the end never
            visits (end error 8.8 -> 5.6 mm after one pass of variant a).
        operator_feels_tangent: the hand pushes along the stack's t_p and
            pulls across it (:class:`~kinrefine.systems.human_operator.
            HumanOperator` ``feel_tangent``) instead of along the intended
            path's chord; None keeps the variant's (a and c: True, b:
            False).  Where the path stops between two straight stretches
            (progress 0.72 of the bundled approach, above the hole), the
            frame holds the approach's tangent while the chord already
            points down: in variant c, whose nu is the displacement along
            t_p (eq 23), a push along the chord there stalls the phase (nu
            0.25 at 0.74, then 1.13 at 0.8), and the taught speed profile
            is 15-18 % RMS off the operator's; along the felt tangent, 3 %.
            Variant a: 95/95/97 % in three passes and 2.2 % (94/95/98 % and
            2.6 % with the chord).  Variant b, stiff in every direction
            with nothing to feel, keeps the chord (with the felt tangent
            87/63/82 % against 89/64/88 %).
        phase_controller: gains of eqs (18) and (23).  The rotational gains
            are a fifth of the controller's defaults: the hand's torque that
            turns the tool toward the target orientation (about 1 N m for a
            6 deg offset) also pushes along t_r, and at k2 = 1 /(N m) it
            drives the policy on its own while the operator pauses.
        method: "kinrefine" (these defaults) or "paper": the paper's method,
            each key of the variant's :data:`PAPER_METHOD` set where the
            scenario leaves it at these defaults
            (:mod:`kinrefine.diagrams.methods`).
    """

    variant: str = "a"
    num_kernels: int = 30
    offset_middle_m: float = 0.020
    offset_middle_deg: float = 10.0
    offset_end_m: float = 0.010
    passes: list[list[list[float]]] = field(
        default_factory=lambda: [
            [[0.6, 0.15], [0.3, 0.15], [1.0, 0.15]],
            [[0.0, 0.15]],
            [[1.0, 0.15]],
        ]
    )
    velocity_profile: list[list[float]] = field(
        default_factory=lambda: [[0.0, 0.1], [0.5, 0.25], [1.0, 0.1]]
    )
    learning_fraction: float | None = None
    gamma: float | None = None
    forgetting: float = 1.0
    regressor: str | None = None
    end_dwell_s: float = 3.0
    displacement: str | None = None
    operator_feels_tangent: bool | None = None
    translational_stiffness: list[float] | None = None
    rotational_stiffness: list[float] | None = None
    tool_mass_kg: float = 3.0
    tool_rotational_inertia_kg_m2: float = 0.05
    operator: OperatorParams = field(
        default_factory=lambda: OperatorParams(tolerance=0.003, patience=4.0)
    )
    phase_controller: PhaseControllerParams = field(
        default_factory=lambda: PhaseControllerParams(k2=0.2, k4=20.0)
    )
    method: str = "kinrefine"

    def __post_init__(self):
        check_method(self.method)
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of a, b, c; got {self.variant!r}")
        if self.regressor is not None and self.regressor not in REGRESSORS:
            raise ValueError(
                f"regressor must be one of {', '.join(REGRESSORS)} or None; "
                f"got {self.regressor!r}"
            )
        if self.displacement is not None and self.displacement not in DISPLACEMENTS:
            raise ValueError(
                f"displacement must be one of {', '.join(DISPLACEMENTS)} or "
                f"None; got {self.displacement!r}"
            )
        displacement = self.displacement_variant()
        if self.learner_setting("regressor") == "augmented" and (
            displacement == "d_prime"
        ):
            # The augmented error's correction is a pose displacement.
            raise ValueError(
                "regressor 'augmented' needs a pose displacement (d or "
                "d_double_prime), not the wrench displacement d_prime"
            )
        if (
            isinstance(self.num_kernels, bool)
            or not isinstance(self.num_kernels, int | np.integer)
            or self.num_kernels < 2
        ):
            raise ValueError(
                f"num_kernels must be an integer >= 2, got {self.num_kernels!r}"
            )
        for name in ("offset_middle_m", "offset_middle_deg", "offset_end_m"):
            _finite_number(name, getattr(self, name))
        if _finite_number("end_dwell_s", self.end_dwell_s) < 0.0:
            raise ValueError(
                f"end_dwell_s must be non-negative [s], got {self.end_dwell_s!r}"
            )
        fraction = self.learning_fraction
        if fraction is not None and not (
            0.0 <= _finite_number("learning_fraction", fraction) <= 1
        ):
            raise ValueError(f"learning_fraction must be in [0, 1], got {fraction!r}")
        if not 0.0 < _finite_number("forgetting", self.forgetting) <= 1.0:
            raise ValueError(f"forgetting must be in (0, 1], got {self.forgetting!r}")
        if self.gamma is not None and _finite_number("gamma", self.gamma) <= 0.0:
            raise ValueError(f"gamma must be positive, got {self.gamma!r}")
        for name in ("tool_mass_kg", "tool_rotational_inertia_kg_m2"):
            if _finite_number(name, getattr(self, name)) <= 0.0:
                raise ValueError(
                    f"{name} must be positive, got {getattr(self, name)!r}"
                )
        for name in ("translational_stiffness", "rotational_stiffness"):
            value = getattr(self, name)
            if value is not None and (
                len(value) != 3 or any(_finite_number(name, k) <= 0.0 for k in value)
            ):
                raise ValueError(
                    f"{name} must be 3 positive numbers (t, n, b) or None, "
                    f"got {value!r}"
                )
        for i, legs in enumerate(self.passes):
            for j, leg in enumerate(legs):
                name = f"passes[{i}][{j}]"
                if len(leg) != 2:
                    raise ValueError(f"{name} must be [to, speed], got {leg!r}")
                to = _finite_number(name, leg[0])
                speed = _finite_number(name, leg[1])
                if not 0.0 <= to <= 1.0 or speed <= 0.0:
                    raise ValueError(
                        f"{name} must be [to, speed] with to in [0, 1] and "
                        f"speed > 0, got {leg!r}"
                    )
        knots = self.velocity_profile
        for k, knot in enumerate(knots):
            name = f"velocity_profile[{k}]"
            if len(knot) != 2:
                raise ValueError(f"{name} must be [progress, speed], got {knot!r}")
            progress = _finite_number(name, knot[0])
            if not 0.0 <= progress <= 1.0 or _finite_number(name, knot[1]) <= 0.0:
                raise ValueError(
                    f"{name} must be [progress, speed] with progress in [0, 1] "
                    f"and speed > 0, got {knot!r}"
                )
            if k > 0 and progress <= knots[k - 1][0]:
                raise ValueError(
                    f"{name} progress must be greater than the previous knot's, "
                    f"got {knot!r} after {knots[k - 1]!r}"
                )

    def feels_tangent(self) -> bool:
        """Whether the operator pushes along the felt t_p (set or the variant's)."""
        if self.operator_feels_tangent is None:
            return VARIANTS[self.variant]["operator_feels_tangent"]
        return bool(self.operator_feels_tangent)

    def displacement_variant(self) -> str:
        """The displacement the learner uses: the override or the variant's."""
        return self.displacement or VARIANTS[self.variant]["displacement"]

    def learner_setting(self, name: str):
        """``regressor``, ``learning_fraction`` or ``gamma``: set or the variant's."""
        value = getattr(self, name)
        return VARIANTS[self.variant]["learner"][name] if value is None else value

    def kinrefine_setting(self, name: str):
        """What the kinrefine method resolves key ``name`` to on this variant
        (a key :data:`PAPER_METHOD` names): the variant's value of a key
        left at None (:func:`kinrefine.diagrams.methods.with_method` treats
        it as left at the default, as the shipped files spell it out)."""
        variant = VARIANTS[self.variant]
        if name in variant["learner"]:
            return variant["learner"][name]
        if name == "displacement":
            return variant["displacement"]
        if name == "translational_stiffness":
            return list(variant["gains"].translational)
        if name == "rotational_stiffness":
            return list(variant["gains"].rotational)
        raise KeyError(f"no kinrefine setting {name!r}")

    def impedance_gains(self) -> ImpedanceGains:
        """The Frenet-Serret stiffness: the variant's unless overridden."""
        gains = VARIANTS[self.variant]["gains"]
        translational, rotational = (
            default if value is None else value
            for value, default in (
                (self.translational_stiffness, gains.translational),
                (self.rotational_stiffness, gains.rotational),
            )
        )
        return ImpedanceGains(translational, rotational)


def _finite_number(name, value) -> float:
    """``value`` as a float; ValueError naming ``name`` unless a finite number."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return float(value)


def bump(progress, centre=0.5, width=0.5):
    """A smooth (C2) bump: 1 at ``centre``, 0 beyond ``width / 2`` on each side."""
    x = np.clip(np.abs(np.asarray(progress) - centre) / (0.5 * width), 0.0, 1.0)
    return (1.0 - x**2) ** 3


def ramp(progress, start=0.5):
    """A smooth step from 0 at ``start`` to 1 at progress 1."""
    x = np.clip((np.asarray(progress) - start) / (1.0 - start), 0.0, 1.0)
    return x**3 * (10.0 - 15.0 * x + 6.0 * x**2)


def target_path_for(
    dmp: CartesianDmp, scenario: PointScenario
) -> tuple[TargetPath, object]:
    """The intended path: the policy's path displaced over its middle and end.

    The middle offset is normal to the path, in the plane that holds the
    world z axis (the tool must pass higher over an obstacle); the rotation
    offset is about world z made normal to the path's axis of rotation; the
    end offset is horizontal, so the end pose (the hole) is elsewhere.
    """
    rollout = dmp.rollout(TIME_STEP, 1.0)
    base = TargetPath.from_rollout(rollout)
    tangent = np.gradient(rollout.p, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    up = np.array((0.0, 0.0, 1.0))
    normal = up - (tangent @ up)[:, None] * tangent
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    sideways = np.array((1.0, 1.0, 0.0)) / math.sqrt(2.0)
    progress = rollout.progress

    def offset_p(sigma):
        k = int(np.clip(np.searchsorted(progress, sigma), 0, progress.size - 1))
        return (
            scenario.offset_middle_m * bump(sigma) * normal[k]
            + scenario.offset_end_m * ramp(sigma) * sideways
        )

    # The rotation offset is about world z made normal to the path's own
    # axis of rotation t_r (eq 17), as the position offset is normal to t_p:
    # a rotation along t_r is, to this method, the orientation being ahead
    # or behind along the path, which eq (18) turns into speed and d''
    # (eq 24) leaves out by design.  (About world z itself, largely along
    # t_r on the bundled path, variant a's orientation error falls only
    # 40-46 % in three passes.)
    w = rollout.w
    speed = np.linalg.norm(w, axis=1)
    moving = speed > 1e-3 * speed.max()
    t_r = np.where(moving[:, None], w / np.maximum(speed, 1e-12)[:, None], np.nan)
    for k in range(1, t_r.shape[0]):
        if not moving[k]:
            t_r[k] = t_r[k - 1]
    for k in range(t_r.shape[0] - 2, -1, -1):
        if np.isnan(t_r[k, 0]):
            t_r[k] = t_r[k + 1]
    axis = up - (t_r @ up)[:, None] * t_r
    axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)

    def offset_rotvec(sigma):
        k = int(np.clip(np.searchsorted(progress, sigma), 0, progress.size - 1))
        return math.radians(scenario.offset_middle_deg) * bump(sigma) * axis[k]

    return TargetPath.displaced(base, offset_p, offset_rotvec), rollout


__all__ = [
    "DISPLACEMENTS",
    "FS_MIN_SPEED",
    "PAPER_METHOD",
    "VARIANTS",
    "VELOCITY_PASS_NORMAL_STIFFNESS",
    "PointScenario",
    "bump",
    "paper_preset",
    "ramp",
    "target_path_for",
    "velocity_pass_gains",
]
