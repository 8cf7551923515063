"""A simulated human operator who guides the robot's tool along a policy.

Section III of the paper has an operator push the robot forward and backward
along the stored policy (the tangential force sets nu, eq 18) and displace it
where it is wrong (the normal-plane displacement d, eqs 21-24, is what the
recursive learner absorbs).  This module stands in for that operator in
simulation: a hand that holds the tool with a spring-damper and pulls it
toward the pose the operator *intends*, as they perceive it (a visual
estimate with a bias and a slowly varying error, exact where a contact
guides the tool: :mod:`kinrefine.systems.operator_perception`), moving that
pose along the path at its own pace.

* :class:`TargetPath`: the intended path, a pose for every progress in
  [0, 1] (progress = t / tau of the policy, the CDMP's ``progress`` output).
* :class:`Leg`, :func:`validate_plan`: the script of one pass, a plain list
  of legs (go to progress ``to`` at ``speed``).
* :class:`OperatorParams`: the hand's impedance, noise and timing, with
  defaults from the human-arm literature.
* :func:`hand_wrench`: the spring-damper law.
* :class:`HumanOperator`: the Drake system.

The hand's law.  The operator pulls the tool toward the intended pose
where they see the robot, H = target(sigma_obs) at the robot's observed
progress sigma_obs, and pushes it along the path by the hand's lead
sigma_H - sigma_obs (all vectors in the world frame W):

    F_pull = K (p_WH - p_WT) + D (v_WH - v_WT),
    M = K_r 2 log(q_WH * conj(q_WT)) + D_r (w_WH - w_WT),
    F = (I - t t^T) F_pull + K_push (sigma_H - sigma_obs) t,

with t the path's direction at sigma_obs (a chord of +/- 0.05 in progress,
defined at the rest-to-rest ends too) and v_WH, w_WH the target path's
rates per unit progress times d sigma_H / dt.  The push sets nu through the
phase controller (eq 18); the normal pull displaces the tool toward the
intended path, which is what the learner takes up.  Pulling toward the
target at the hand's own, leading progress instead would bias every
correction by the target's slope times the lead, one way forward and the
other way back: the passes would not converge.  :func:`hand_wrench` is the
spring-damper F_pull, M alone.

The decisions where the paper is silent: ``docs/method.md``, section
"Decisions where the paper is silent", the simulated operator.
"""

import bisect
import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from kinrefine.models.quaternions import (
    quat_exp,
    quat_log_relative,
    quat_multiply,
)
from kinrefine.models.validation import as_array, check_strictly_increasing, finite
from kinrefine.systems.cdmp import CdmpRollout, unit_quaternions
from kinrefine.systems.operator_perception import OperatorPerception, perceived_path
from kinrefine.systems.station_backend import kernels, resolve_backend

PROGRESS_END_TOLERANCE = 1e-6
"""Largest gap accepted between a path's first (last) progress and 0 (1)."""

NOISE_BLOCK_SIZE = 1024
"""Ticks of white noise drawn per Generator (see the module docstring)."""

_SMALL_ANGLE = 1e-12


# ----------------------------------------------------------- target path
@dataclass(frozen=True)
class TargetPath:
    """The path the operator intends, a pose for every progress in [0, 1].

    Attributes:
        progress: (K,) knots, strictly increasing from 0 to 1 (t / tau of
            the policy).
        p: (K, 3) positions p_WH at the knots [m].
        q: (K, 4) orientations at the knots, unit quaternions (w, x, y, z);
            normalised and made sign-continuous on construction.
    """

    progress: np.ndarray
    p: np.ndarray
    q: np.ndarray

    def __post_init__(self):
        progress = as_array("progress", self.progress, (None,))
        k = progress.shape[0]
        if k < 2:
            raise ValueError(f"progress must have at least 2 knots, got {k}")
        p = as_array("p", self.p, (k, 3))
        q = as_array("q", self.q, (k, 4))
        check_strictly_increasing("progress", progress)
        for end, index in ((0.0, 0), (1.0, -1)):
            if abs(progress[index] - end) > PROGRESS_END_TOLERANCE:
                raise ValueError(
                    f"progress must run from 0 to 1; progress[{index}] is "
                    f"{progress[index]!r}, expected {end} "
                    f"+/- {PROGRESS_END_TOLERANCE}"
                )
        progress = progress.copy()
        progress[0], progress[-1] = 0.0, 1.0
        q = unit_quaternions("q", q)
        for name, value in (("progress", progress), ("p", p), ("q", q)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        # Per-segment data for the 1 kHz lookup, as plain floats: the knots,
        # dp/dprogress, the half rotation vector of slerp and the angular
        # rate per unit progress (world frame, left multiplication).
        width = np.diff(progress)
        dp = np.diff(p, axis=0) / width[:, None]
        half_r = np.array(
            [quat_log_relative(q[i + 1], q[i]) for i in range(k - 1)]
        ).reshape(k - 1, 3)
        omega = 2.0 * half_r / width[:, None]
        object.__setattr__(self, "_knots", progress.tolist())
        object.__setattr__(self, "_p", p.tolist())
        object.__setattr__(self, "_q", q.tolist())
        object.__setattr__(self, "_dp", dp.tolist())
        object.__setattr__(self, "_half_r", half_r.tolist())
        object.__setattr__(self, "_omega", omega.tolist())

    @property
    def num_knots(self) -> int:
        return len(self._knots)

    @classmethod
    def from_rollout(cls, rollout: CdmpRollout) -> "TargetPath":
        """The path a forward rollout of a policy traces, as a target.

        The rollout may have any positive nu (the path as a function of
        progress does not depend on it; nu = 1 is usual); samples whose
        progress does not exceed the previous one (nu = 0, or the hold at
        the end) are dropped.

        Args:
            rollout: a :class:`~kinrefine.systems.cdmp.CdmpRollout` of the
                forward CDMP from progress 0 to at least 1 (fields t,
                progress, p, q are used).
        """
        if not isinstance(rollout, CdmpRollout):
            raise ValueError(
                f"rollout must be a CdmpRollout, got {type(rollout).__name__}"
            )
        direction = np.asarray(rollout.direction)
        if np.any(direction <= 0):
            first = int(np.argmax(direction <= 0))
            raise ValueError(
                "rollout must run the forward CDMP throughout (direction +1); "
                f"sample {first} has direction {direction[first]!r}"
            )
        progress = as_array("rollout.progress", rollout.progress, (None,))
        k = progress.shape[0]
        p = as_array("rollout.p", rollout.p, (k, 3))
        q = as_array("rollout.q", rollout.q, (k, 4))
        if progress[-1] < 1.0 - PROGRESS_END_TOLERANCE:
            raise ValueError(
                "rollout must reach the end of the path (progress 1), got "
                f"progress {progress[-1]!r} at its last sample; roll out for "
                "at least tau / nu"
            )
        # Keep the first sample of every new progress value, up to the first
        # that reaches the end: the pose converging after the end belongs to
        # progress 1 no more than the pose at the end does.
        keep = [0]
        for i in range(1, k):
            if progress[i] > progress[keep[-1]]:
                keep.append(i)
                if progress[i] >= 1.0 - PROGRESS_END_TOLERANCE:
                    break
        keep = np.array(keep)
        return cls(progress=progress[keep], p=p[keep], q=q[keep])

    @classmethod
    def displaced(
        cls,
        base: "TargetPath",
        offset_p: Callable[[float], Sequence[float]],
        offset_rotvec: Callable[[float], Sequence[float]],
    ) -> "TargetPath":
        """A target away from ``base`` by offsets that vary with progress.

        At every knot of ``base``, p = p_base + offset_p(progress) and
        q = exp(offset_rotvec(progress) / 2) * q_base: the rotation vector is
        applied in the world frame (quat_exp takes half rotation vectors,
        eq 7).

        Args:
            base: the path to displace (its knots are kept).
            offset_p: progress -> (3,) position offset in W [m].
            offset_rotvec: progress -> (3,) rotation vector in W [rad].
        """
        if not isinstance(base, TargetPath):
            raise ValueError(f"base must be a TargetPath, got {type(base).__name__}")
        for name, function in (
            ("offset_p", offset_p),
            ("offset_rotvec", offset_rotvec),
        ):
            if not callable(function):
                raise ValueError(f"{name} must be a callable of progress")
        p = np.empty_like(base.p)
        q = np.empty_like(base.q)
        for i, sigma in enumerate(base.progress.tolist()):
            dp = as_array(f"offset_p({sigma})", offset_p(sigma), (3,))
            rotvec = as_array(f"offset_rotvec({sigma})", offset_rotvec(sigma), (3,))
            p[i] = base.p[i] + dp
            q[i] = quat_multiply(quat_exp(0.5 * rotvec), base.q[i])
        return cls(progress=base.progress, p=p, q=q)

    def pose(self, progress: float) -> tuple[np.ndarray, np.ndarray]:
        """(p (3,), q (4,)) at ``progress``, clamped to [0, 1]."""
        values = self._evaluate(finite("progress", progress))
        return np.array(values[0:3]), np.array(values[3:7])

    def velocity(self, progress: float) -> tuple[np.ndarray, np.ndarray]:
        """(dp/dprogress (3,) [m], angular rate per unit progress (3,) [rad]).

        The derivatives of the interpolant, world frame; the segment to the
        right of a knot is used at the knot (the left one at progress 1), and
        both are zero outside [0, 1], where the pose is clamped.
        """
        values = self._evaluate(finite("progress", progress))
        return np.array(values[7:10]), np.array(values[10:13])

    def _evaluate(self, sigma: float) -> tuple:
        """p (3), q (4), dp/dsigma (3), omega/dsigma (3) at sigma, 13 floats."""
        knots = self._knots
        inside = 0.0 <= sigma <= 1.0
        sigma = min(max(sigma, 0.0), 1.0)
        i = min(bisect.bisect_right(knots, sigma) - 1, len(knots) - 2)
        along = sigma - knots[i]
        u = along / (knots[i + 1] - knots[i])
        vx, vy, vz = self._dp[i]
        if sigma == 1.0:
            # The last knot itself, not p_i + width dp_i: exact at the end.
            if inside:
                return (*self._p[-1], *self._q[-1], vx, vy, vz, *self._omega[i])
            return (*self._p[-1], *self._q[-1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        px, py, pz = self._p[i]
        rx, ry, rz = self._half_r[i]
        qw, qx, qy, qz = self._q[i]
        # Slerp: exp(u r) * q_i with r the half rotation vector of the segment.
        angle = u * math.sqrt(rx * rx + ry * ry + rz * rz)
        if angle < _SMALL_ANGLE:
            ew, scale = 1.0, u
        else:
            ew, scale = math.cos(angle), u * math.sin(angle) / angle
        ex, ey, ez = scale * rx, scale * ry, scale * rz
        q = (
            ew * qw - ex * qx - ey * qy - ez * qz,
            ew * qx + ex * qw + ey * qz - ez * qy,
            ew * qy - ex * qz + ey * qw + ez * qx,
            ew * qz + ex * qy - ey * qx + ez * qw,
        )
        position = (px + along * vx, py + along * vy, pz + along * vz)
        if inside:
            return (*position, *q, vx, vy, vz, *self._omega[i])
        return (*position, *q, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


# ------------------------------------------------------------------ plan
@dataclass
class Leg:
    """One scripted leg of a pass: the hand goes to progress ``to``.

    The direction follows from where the hand is when the leg starts.
    Loadable from YAML with ``yaml_load_typed`` (validated when used).

    Attributes:
        to: target progress in [0, 1].
        speed: the hand's pace [progress/s], > 0; 0.2 is a 5 s policy at its
            demonstrated speed.
        speed_profile: optional [progress, speed] knots, piecewise linear in
            progress and constant beyond the first and last knot; when given
            it replaces ``speed`` (the velocity-profile pass, where the
            operator guides at their own pace).  Progress within [0, 1],
            strictly increasing; speeds > 0.
        dwell: seconds the hand keeps pressing toward ``to`` once the robot
            is there, before the leg ends [s], >= 0.  At a rest-to-rest end
            of the path the phase has stopped and the hand's push (its lead
            times ``push_gain``) vanishes into the phase controller's
            deadband, so without a dwell nothing is learned at the end pose
            once the robot arrives; a person presses the tool into its final
            pose (``OperatorParams.dwell_push``).
    """

    to: float = 1.0
    speed: float = 0.2
    speed_profile: list[list[float]] = field(default_factory=list)
    dwell: float = 0.0

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the field if this leg is not usable."""
        to = finite("to", self.to)
        if not 0.0 <= to <= 1.0:
            raise ValueError(f"to must be a progress within [0, 1], got {to!r}")
        dwell = finite("dwell", self.dwell)
        if dwell < 0.0:
            raise ValueError(f"dwell must be non-negative [s], got {dwell!r}")
        speed = finite("speed", self.speed)
        if speed <= 0.0:
            raise ValueError(
                f"speed must be positive [progress/s], got {speed!r}; the "
                "direction follows from where the hand is"
            )
        previous = -math.inf
        for i, knot in enumerate(self.speed_profile):
            name = f"speed_profile[{i}]"
            if not (isinstance(knot, Sequence) and len(knot) == 2):
                raise ValueError(
                    f"{name} must be a [progress, speed] pair, got {knot!r}"
                )
            sigma = finite(f"{name}[0]", knot[0])
            value = finite(f"{name}[1]", knot[1])
            if not 0.0 <= sigma <= 1.0:
                raise ValueError(
                    f"{name}[0] must be a progress within [0, 1], got {sigma!r}"
                )
            if sigma <= previous:
                raise ValueError(
                    f"speed_profile progress must be strictly increasing, got "
                    f"{previous!r} then {sigma!r} at {name}"
                )
            if value <= 0.0:
                raise ValueError(f"{name}[1] must be a positive speed, got {value!r}")
            previous = sigma

    def speed_at(self, progress: float) -> float:
        """The hand's pace at ``progress`` [progress/s]."""
        if not self.speed_profile:
            return float(self.speed)
        knots = [float(k[0]) for k in self.speed_profile]
        speeds = [float(k[1]) for k in self.speed_profile]
        return _piecewise_linear(knots, speeds, float(progress))


def validate_plan(plan: Sequence[Leg]) -> tuple[Leg, ...]:
    """Check a plan (a non-empty sequence of :class:`Leg`); return a copy.

    The copy keeps a system built from the plan independent of later edits
    to the Leg objects.

    Raises:
        ValueError: naming the leg and the field.
    """
    if isinstance(plan, Leg) or not isinstance(plan, Sequence):
        raise ValueError(
            f"plan must be a non-empty list of Leg, got {type(plan).__name__}"
        )
    if len(plan) == 0:
        raise ValueError("plan must be a non-empty list of Leg, got an empty one")
    legs = []
    for i, leg in enumerate(plan):
        if not isinstance(leg, Leg):
            raise ValueError(f"plan[{i}] must be a Leg, got {type(leg).__name__}")
        try:
            leg.validate()
        except ValueError as error:
            raise ValueError(f"plan[{i}].{error}") from None
        legs.append(copy.deepcopy(leg))
    return tuple(legs)


# ------------------------------------------------------------ parameters
@dataclass
class OperatorParams:
    """The simulated operator's hand: impedance, noise and timing.

    Loadable from YAML with ``pydrake.common.yaml.yaml_load_typed``
    (validated again when a :class:`HumanOperator` is built).  What each
    default rests on (no paper below gives the value itself unless said):

    * ``translational_stiffness`` 800 N/m.  The endpoint stiffness of the
      relaxed human arm holding a posture is a few hundred N/m, direction
      dependent (Mussa-Ivaldi, Hogan and Bizzi 1985, "Neural, mechanical,
      and geometric factors subserving arm posture in humans", J. Neurosci.
      5(10)); joint stiffness grows roughly in proportion to the torque the
      arm exerts, and co-contraction reshapes it (Gomi and Osu 1998,
      "Task-dependent viscoelasticity of human multijoint arm and its
      spatial characteristics for interaction with environments",
      J. Neurosci. 18(21)).  800 N/m, a few times the relaxed value, is
      chosen for a hand that grips, pushes and steers a tool; the spring
      also stands for the operator's visual correction, not only for
      muscle.  No paper above gives 800 N/m.
    * ``translational_damping`` 15 N s/m: hand viscosity in maintained
      posture is of the order of 10 N s/m (Tsuji, Morasso, Goto and Ito
      1995, "Human hand impedance characteristics during maintained
      posture", Biol. Cybern. 72).
    * ``rotational_stiffness`` 10 N m/rad: the passive stiffness of the
      relaxed wrist is of the order of 1 N m/rad, anisotropic (Formica,
      Charles, Zollo, Guglielmelli, Hogan and Krebs 2012, "The passive
      stiffness of the wrist and forearm", J. Neurophysiol. 108).  A hand
      that grips the tool and exerts torque is stiffer than a relaxed one
      (the arm's case in Gomi and Osu 1998, above), so 10 N m/rad, an order
      above the passive wrist, is chosen.
    * ``rotational_damping`` 0.1 N m s/rad: wrist rotations are dominated
      by stiffness, damping being small (Charles and Hogan 2011, "Dynamics
      of wrist rotations", J. Biomech. 44); the value is chosen.
    * ``reaction_delay`` 0.15 s: corrections to a shift of the seen hand
      appear within 117 ms when the shift is across the movement and after
      130-200 ms when it is along it (Saunders and Knill 2005,
      "Humans use continuous visual feedback from the hand to control both
      the direction and distance of pointing movements", Exp. Brain Res.
      162(4)).  Judging where the robot is along the path is the second
      kind.
    * ``force_noise_std`` 0.3 N, ``noise_bandwidth`` 10 Hz: physiological
      tremor has an 8-12 Hz component driven by motor-unit synchronisation
      (Elble and Randall 1976, "Motor-unit activity responsible for 8- to
      12-Hz component of human physiological finger tremor",
      J. Neurophysiol. 39(2)).  The size is chosen within the 0.1-0.5 N
      order of tremor force of a hand holding a light tool; no paper above
      gives it.  A phase controller's deadband should exceed it.
    * ``torque_noise_std`` 0.015 N m: the force noise at a 5 cm lever
      between the grip and the tool origin (chosen).
    * ``max_lead``, ``tolerance``, ``turn_pause``, ``patience``: task
      choices (see the module docstring).
    * ``perception``: the error of the operator's visual estimate of the
      intended path, 2 mm bias and 2 mm RMS noise by default
      (:class:`~kinrefine.systems.operator_perception.OperatorPerception`,
      whose documentation gives the reasons);
      ``OperatorPerception.exact()`` is the operator who knows the path.
    * ``correction_time`` (off, 0, by default): a person steering a tool
      onto a line they see does not stop at the force their arm's
      stiffness gives; they push until the tool is there.  In manual
      control the human operator closing a visual loop is described near
      crossover by an integrator with a delay, Y = K e^(-tau s) / s
      (McRuer and Jex 1967, "A review of quasi-linear pilot models", IEEE
      Trans. Human Factors in Electronics HFE-8(3)).  With
      ``correction_time`` T_c > 0 the hand adds a corrective wrench c that
      integrates the remaining offset of the tool from the intended pose
      (normal to the path), c' = K e / T_c - c / T_leak, bounded by
      ``max_correction_force`` and ``max_correction_torque``; in steady
      state the tool sits on the intended path whatever the robot's
      stiffness.  0.5 s is about a crossover frequency of 0.3 Hz, slow
      against the tremor and the 0.15 s reaction delay, as for a careful
      operator; the leak (5 s) lets go of a correction the robot resists
      for good (contact); the bounds are a firm push (20 N, 1 N m).

    Attributes:
        translational_stiffness: K [N/m].
        translational_damping: D [N s/m].
        rotational_stiffness: K_r, per radian of rotation vector [N m/rad].
        rotational_damping: D_r [N m s/rad].
        force_noise_std: stationary standard deviation of the force noise,
            per world axis [N].
        torque_noise_std: the same for the torque [N m].
        noise_bandwidth: corner frequency of the first-order low-pass that
            shapes the noise [Hz], > 0.
        noise_seed: seed of the noise, a non-negative integer.
        reaction_delay: how late the operator sees the robot's progress [s].
        max_lead: largest lead of the hand's progress over the robot's
            observed progress [progress], > 0.
        tolerance: a leg is reached when the observed robot progress is this
            close to its ``to`` [progress], > 0.
        turn_pause: stillness at the start of every leg after the first [s].
        patience: how long the hand, arrived at ``to``, waits for the robot
            before it takes the leg as done [s]; ``inf`` waits for ever.
        push_gain: tangential push per unit of the hand's lead over the
            observed robot [N per unit progress], >= 0; 200 gives 20 N at
            the default maximum lead.  The spring alone cannot move the
            robot near the ends of the path, where the path is almost at
            rest and a lead of 0.1 in progress is a fraction of a
            millimetre; a person pushes there with force.
        dwell_push: the press along the path during a leg's ``dwell`` [N],
            >= 0; 5 N is a firm press (nu = 0.4 beyond the 1 N deadband at
            k1 = 0.1 /N) that the stopped phase turns into learning at the
            end pose, not into motion.
        correction_time: T_c of the visual correction [s], >= 0; 0 is off
            (the hand is the spring-damper alone).
        correction_leak_time: T_leak, the correction's forgetting [s], > 0.
        max_correction_force: bound of |c_F| [N], >= 0.
        max_correction_torque: bound of |c_M| [N m], >= 0.
        perception: what the operator sees of the target: the hand pulls
            toward the perceived path, not the intended one.
        anticipate: anchor the pull at the robot's current progress (True)
            or at its progress one reaction delay ago (False).  A person
            steering a tool along a visible path anticipates its smooth
            motion; the delay is kept for decisions (a leg's end).  With the
            delayed anchor the pull lags the robot by nu delay / tau of the
            path (0.02 at nu = 0.75) and, where the intended offset changes
            fast, biases every correction by millimetres, one way forward
            and the other way back.
    """

    translational_stiffness: float = 800.0
    translational_damping: float = 15.0
    rotational_stiffness: float = 10.0
    rotational_damping: float = 0.1
    force_noise_std: float = 0.3
    torque_noise_std: float = 0.015
    noise_bandwidth: float = 10.0
    noise_seed: int = 0
    reaction_delay: float = 0.15
    max_lead: float = 0.1
    tolerance: float = 0.02
    turn_pause: float = 0.5
    patience: float = 2.0
    push_gain: float = 200.0
    dwell_push: float = 5.0
    correction_time: float = 0.0
    correction_leak_time: float = 5.0
    max_correction_force: float = 20.0
    max_correction_torque: float = 1.0
    anticipate: bool = True
    perception: OperatorPerception = field(default_factory=OperatorPerception)

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the field if a value is unusable."""
        for name in (
            "translational_stiffness",
            "translational_damping",
            "rotational_stiffness",
            "rotational_damping",
            "force_noise_std",
            "torque_noise_std",
            "reaction_delay",
            "turn_pause",
            "push_gain",
            "dwell_push",
            "correction_time",
            "max_correction_force",
            "max_correction_torque",
        ):
            value = finite(name, getattr(self, name))
            if value < 0.0:
                raise ValueError(f"{name} must be non-negative, got {value!r}")
        for name in (
            "noise_bandwidth",
            "max_lead",
            "tolerance",
            "correction_leak_time",
        ):
            value = finite(name, getattr(self, name))
            if value <= 0.0:
                raise ValueError(f"{name} must be positive, got {value!r}")
        patience = self.patience
        if not isinstance(patience, int | float) or math.isnan(patience):
            raise ValueError(f"patience must be a number of seconds, got {patience!r}")
        if patience < 0.0:
            raise ValueError(f"patience must be non-negative, got {patience!r}")
        seed = self.noise_seed
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"noise_seed must be a non-negative integer, got {seed!r}")
        if not isinstance(self.perception, OperatorPerception):
            raise ValueError(
                "perception must be an OperatorPerception, got "
                f"{type(self.perception).__name__}"
            )
        try:
            self.perception.validate()
        except ValueError as error:
            raise ValueError(f"perception.{error}") from None


# ------------------------------------------------------------- the law
def hand_wrench(p_WH, q_WH, v_WH, w_WH, p_WT, q_WT, V_WT, params: OperatorParams):
    """The hand's spring-damper wrench on the tool, [M; F] (6,) in W.

    F = K (p_WH - p_WT) + D (v_WH - v_WT) and
    M = K_r 2 log(q_WH * conj(q_WT)) + D_r (w_WH - w_WT), the logarithm taken
    the short way (eq 6); about the tool origin, no noise.

    Args:
        p_WH, q_WH: the hand's reference position [m] and unit quaternion.
        v_WH, w_WH: its linear and angular velocity in W [m/s, rad/s].
        p_WT, q_WT: the measured tool position and unit quaternion.
        V_WT: the measured tool spatial velocity [w; v] (6,).
        params: the stiffnesses and dampings.
    """
    gains = (
        params.translational_stiffness,
        params.translational_damping,
        params.rotational_stiffness,
        params.rotational_damping,
    )
    hand = [float(v) for v in (*p_WH, *q_WH, *v_WH, *w_WH)]
    return np.array(_spring_damper(hand, _tool_values(p_WT, q_WT, V_WT), gains))


def _tool_values(p_WT, q_WT, V_WT) -> list:
    return [*map(float, p_WT), *map(float, q_WT), *map(float, V_WT)]


def _spring_damper(hand, tool, gains):
    """[M; F] in W on plain floats.

    hand: p (3), q (4), v (3), w (3) of the reference; tool: p (3), q (4)
    unit, w (3), v (3) measured; gains: (K, D, K_r, D_r).
    """
    k, d, k_r, d_r = gains
    hx, hy, hz, hw, hqx, hqy, hqz, hvx, hvy, hvz, hwx, hwy, hwz = hand
    tx, ty, tz, tw, tqx, tqy, tqz, twx, twy, twz, tvx, tvy, tvz = tool
    # 2 log(q_WH * conj(q_WT)), the short way (eq 6).
    rx, ry, rz = quat_log_relative((hw, hqx, hqy, hqz), (tw, tqx, tqy, tqz))
    k_r2 = 2.0 * k_r
    return [
        k_r2 * rx + d_r * (hwx - twx),
        k_r2 * ry + d_r * (hwy - twy),
        k_r2 * rz + d_r * (hwz - twz),
        k * (hx - tx) + d * (hvx - tvx),
        k * (hy - ty) + d * (hvy - tvy),
        k * (hz - tz) + d * (hvz - tvz),
    ]


# -------------------------------------------------------------- system
class OperatorStateIndex:
    """Entries of the operator's discrete state vector.

    ``sigma`` the hand's progress sigma_H; ``rate`` d sigma_H / dt over the
    last step [progress/s]; ``leg`` the current leg's index (-1 when the
    plan is finished); ``direction`` +1, -1 or 0 for the current leg;
    ``pause`` remaining ticks of the turn pause; ``waited`` seconds the hand
    has been at the leg's ``to``; ``tick`` updates done; ``observed`` the
    delayed robot progress used by the last update; ``last_input`` the last
    finite progress input; ``head`` the ring buffer's write index;
    ``noise`` the low-pass states [torque (3); force (3)] in W;
    ``correction`` the visual correction c [torque (3); force (3)] in W;
    ``dwelled`` seconds of the current leg's dwell done so far;
    ``ring`` the delay buffer (``ring_start`` on, as many entries as ticks
    of delay).
    """

    sigma: int = 0
    rate: int = 1
    leg: int = 2
    direction: int = 3
    pause: int = 4
    waited: int = 5
    tick: int = 6
    observed: int = 7
    last_input: int = 8
    head: int = 9
    noise: slice = slice(10, 16)
    correction: slice = slice(16, 22)
    dwelled: int = 22
    ring_start: int = 23


OPERATOR_IDX = OperatorStateIndex()


class HumanOperator(LeafSystem):
    """A simulated operator who guides the tool along a :class:`TargetPath`.

    Every ``time_step`` the hand's progress sigma_H advances toward the
    current leg's ``to`` at the leg's speed (or its ``speed_profile`` at
    sigma_H), never more than ``max_lead`` ahead of the robot's progress as
    the operator sees it, one ``reaction_delay`` late.  A leg ends when that
    observed progress is within ``tolerance`` of ``to`` (or ``patience``
    seconds after the hand arrived there); the next leg starts after
    ``turn_pause``; after the last leg the hand lets go.  Meanwhile the hand
    pulls the tool toward the target pose at the observed progress, as the
    operator perceives it (``params.perception``), in the plane normal to
    the path (:func:`hand_wrench`), pushes it along the path
    by its lead (``push_gain``), and adds low-pass force and torque noise.  See the
    module docstring for the decisions behind each rule.

    .. pydrake_system::

        name: HumanOperator
        input_ports:
        - p_WT
        - quaternion_WT
        - V_WT
        - progress
        - t_p (feel_tangent only)
        output_ports:
        - wrench_W
        - wrench_T
        - hand_progress
        - leg
        - p_WH

    Ports:
        p_WT: measured tool position (3,) [m].
        quaternion_WT: measured tool orientation (4,), (w, x, y, z); a
            slightly denormalised value is normalised.
        V_WT: measured tool spatial velocity (6,) [w_WT; v_WT] [rad/s, m/s].
        progress: the robot's progress along the policy (1,), the CDMP's
            ``progress`` output.
        t_p: the robot's path tangent (3,), unit, forward (the stack's
            ``t_p``); declared with ``feel_tangent=True``: the hand pushes
            along it and pulls in the plane normal to it.
        wrench_W: the wrench the hand applies to the tool (6,) [M; F]
            [N m, N], about the tool origin, expressed in W: to be applied to
            a MultibodyPlant body.
        wrench_T: the same wrench expressed in the tool frame T (6,): what a
            wrist sensor or an external-wrench estimate reports.
        hand_progress: sigma_H (1,).
        leg: index of the current leg (1,), -1 once the plan is finished.
        p_WH: the hand's reference point, the target position at sigma_H
            (3,) [m].

    The wrenches depend on the pose and velocity inputs directly (the hand
    is a spring on the measured tool) but not on ``progress``; the other
    outputs depend on the state only.
    """

    def __init__(
        self,
        target: TargetPath,
        plan: Sequence[Leg],
        params: OperatorParams | None = None,
        time_step: float = 1e-3,
        *,
        initial_progress: float = 0.0,
        feel_tangent: bool = False,
        backend: str | None = None,
    ):
        """
        Args:
            target: the path the operator intends; the hand pulls toward it
                as ``params.perception`` perceives it.
            plan: the legs of the pass, in order (validated and copied).
            params: the hand; defaults to ``OperatorParams()``.
            time_step: update period [s], positive.
            initial_progress: where along the path the hand takes hold of
                the tool, and where it believes the robot is until the first
                delayed observation arrives [progress].
            feel_tangent: declare the ``t_p`` input, the axis along which
                the robot lets itself be pushed (module docstring, "Felt
                tangent"); the hand pushes along it and pulls normal to it.
            backend: "numba" (the kernels of
                :mod:`kinrefine.systems.station_kernels`) or "python" (the
                reference code of this module) for the wrench and the
                update; None takes
                :func:`~kinrefine.systems.station_backend.default_backend`.
        """
        super().__init__()
        self._backend = resolve_backend(backend)
        self._kernels = kernels(self._backend)
        if not isinstance(target, TargetPath):
            raise ValueError(
                f"target must be a TargetPath, got {type(target).__name__}"
            )
        params = OperatorParams() if params is None else params
        if not isinstance(params, OperatorParams):
            raise ValueError(
                f"params must be an OperatorParams, got {type(params).__name__}"
            )
        params.validate()
        self._params = copy.deepcopy(params)
        self._plan = validate_plan(plan)
        time_step = finite("time_step", time_step)
        if time_step <= 0.0:
            raise ValueError(
                f"time_step must be a positive period [s], got {time_step!r}"
            )
        initial_progress = finite("initial_progress", initial_progress)
        if not 0.0 <= initial_progress <= 1.0:
            raise ValueError(
                f"initial_progress must be within [0, 1], got {initial_progress!r}"
            )
        # The hand pulls toward the path as the operator perceives it; the
        # intended one is kept for the accessor (what metrics compare with).
        self._intended = target
        self._target = perceived_path(target, params.perception)
        self._time_step = time_step
        self._push_gain = float(params.push_gain)
        self._anticipate = bool(params.anticipate)
        self._push_directions = chord_directions(target)
        # (K / T_c, K_r / T_c, dt / T_leak, bounds) of the visual correction.
        self._correction = (
            (
                params.translational_stiffness / params.correction_time,
                params.rotational_stiffness / params.correction_time,
                time_step / params.correction_leak_time,
                params.max_correction_force,
                params.max_correction_torque,
            )
            if params.correction_time > 0.0
            else None
        )
        self._delay_ticks = round(params.reaction_delay / time_step)
        self._pause_ticks = round(params.turn_pause / time_step)
        self._gains = (
            float(params.translational_stiffness),
            float(params.translational_damping),
            float(params.rotational_stiffness),
            float(params.rotational_damping),
        )
        decay = math.exp(-2.0 * math.pi * params.noise_bandwidth * time_step)
        drive = math.sqrt(1.0 - decay * decay)
        self._noise_decay = decay
        self._noise_drive = (
            *(3 * (drive * params.torque_noise_std,)),
            *(3 * (drive * params.force_noise_std,)),
        )
        self._noise_on = params.force_noise_std > 0.0 or params.torque_noise_std > 0.0
        self._noise_seed = int(params.noise_seed)
        self._noise_array_index = -1
        self._noise_array = None
        self._profiles = tuple(
            (
                [float(k[0]) for k in leg.speed_profile],
                [float(k[1]) for k in leg.speed_profile],
            )
            if leg.speed_profile
            else None
            for leg in self._plan
        )
        self._prepare_kernels()

        idx = OPERATOR_IDX
        x0 = np.zeros(idx.ring_start + self._delay_ticks)
        x0[idx.sigma] = initial_progress
        x0[idx.direction] = _direction(initial_progress, self._plan[0].to)
        x0[idx.observed] = initial_progress
        x0[idx.last_input] = initial_progress
        x0[idx.ring_start :] = initial_progress
        self._p_port = self.DeclareVectorInputPort("p_WT", 3)
        self._q_port = self.DeclareVectorInputPort("quaternion_WT", 4)
        self._V_port = self.DeclareVectorInputPort("V_WT", 6)
        self._progress_port = self.DeclareVectorInputPort("progress", 1)
        self._t_p_port = self.DeclareVectorInputPort("t_p", 3) if feel_tangent else None
        self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step,
            offset_sec=0.0,
            update=self._update,
        )
        state_only = {self.xd_ticket()}
        wrench_prerequisites = {
            self.xd_ticket(),
            self._p_port.ticket(),
            self._q_port.ticket(),
            self._V_port.ticket(),
        }
        if self._t_p_port is not None:
            wrench_prerequisites.add(self._t_p_port.ticket())
        self._wrench_cache = self.DeclareCacheEntry(
            description="hand wrench [M_W; F_W; M_T; F_T]",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(np.zeros(12)),
                calc=self._calc_wrenches,
            ),
            prerequisites_of_calc=wrench_prerequisites,
        )
        cache_only = {self._wrench_cache.ticket()}
        self._wrench_W_port = self.DeclareVectorOutputPort(
            "wrench_W",
            6,
            self._make_wrench_calc(slice(0, 6)),
            prerequisites_of_calc=cache_only,
        )
        self._wrench_T_port = self.DeclareVectorOutputPort(
            "wrench_T",
            6,
            self._make_wrench_calc(slice(6, 12)),
            prerequisites_of_calc=cache_only,
        )
        self._hand_progress_port = self.DeclareVectorOutputPort(
            "hand_progress",
            1,
            self._calc_hand_progress,
            prerequisites_of_calc=state_only,
        )
        self._leg_port = self.DeclareVectorOutputPort(
            "leg", 1, self._calc_leg, prerequisites_of_calc=state_only
        )
        self._p_WH_port = self.DeclareVectorOutputPort(
            "p_WH", 3, self._calc_p_WH, prerequisites_of_calc=state_only
        )

    # ------------------------------------------------------- accessors
    @property
    def backend(self) -> str:
        """What computes the wrench and the update: "numba" or "python"."""
        return self._backend

    @property
    def target(self) -> TargetPath:
        """The intended path (as given)."""
        return self._intended

    @property
    def perceived_target(self) -> TargetPath:
        """The path the hand pulls toward: the intended one as the operator
        perceives it (``params.perception``); the intended one itself when
        the perception is exact."""
        return self._target

    @property
    def plan(self) -> tuple[Leg, ...]:
        """The validated copy of the plan this system runs."""
        return self._plan

    @property
    def params(self) -> OperatorParams:
        return copy.deepcopy(self._params)

    @property
    def time_step(self) -> float:
        return self._time_step

    @property
    def delay_ticks(self) -> int:
        """The reaction delay in whole ticks (its effective value / time_step)."""
        return self._delay_ticks

    def get_p_WT_input_port(self):
        return self._p_port

    def get_quaternion_WT_input_port(self):
        return self._q_port

    def get_V_WT_input_port(self):
        return self._V_port

    def get_progress_input_port(self):
        return self._progress_port

    def get_t_p_input_port(self):
        """The felt tangent (``feel_tangent=True`` only, else None)."""
        return self._t_p_port

    def get_wrench_W_output_port(self):
        return self._wrench_W_port

    def get_wrench_T_output_port(self):
        return self._wrench_T_port

    def get_hand_progress_output_port(self):
        return self._hand_progress_port

    def get_leg_output_port(self):
        return self._leg_port

    def get_p_WH_output_port(self):
        return self._p_WH_port

    def TakeHold(self, context, progress: float) -> None:
        """The operator grasps the tool at ``progress`` and starts the plan.

        Sets the state in ``context`` as if the hand had held the tool there
        from the start: the hand at the robot's progress, the delayed
        observations equal to it, leg 0 beginning without a pause, no dwell
        or visual correction under way.  For a session where the robot runs
        on its own first and the operator takes over where it stopped.
        """
        progress = finite("progress", progress)
        idx = OPERATOR_IDX
        state = context.get_mutable_discrete_state_vector()
        x = state.CopyToVector()
        x[idx.sigma] = progress
        x[idx.rate] = 0.0
        x[idx.leg] = 0.0
        x[idx.direction] = _direction(progress, self._plan[0].to)
        x[idx.pause] = 0.0
        x[idx.waited] = 0.0
        x[idx.observed] = progress
        x[idx.last_input] = progress
        x[idx.head] = 0.0
        x[idx.correction] = 0.0
        x[idx.dwelled] = 0.0
        x[idx.ring_start :] = progress
        state.SetFromVector(x)

    def LetGo(self, context) -> None:
        """The operator lets go of the tool: no wrench and no plan (leg -1)."""
        context.get_mutable_discrete_state_vector().SetAtIndex(OPERATOR_IDX.leg, -1.0)

    # --------------------------------------------------------- outputs
    def _make_wrench_calc(self, rows):
        def calc(context, output):
            output.SetFromVector(self._wrench_cache.Eval(context)[rows])

        return calc

    def _calc_hand_progress(self, context, output):
        output.SetAtIndex(
            0, context.get_discrete_state_vector().GetAtIndex(OPERATOR_IDX.sigma)
        )

    def _calc_leg(self, context, output):
        output.SetAtIndex(
            0, context.get_discrete_state_vector().GetAtIndex(OPERATOR_IDX.leg)
        )

    def _calc_p_WH(self, context, output):
        sigma = context.get_discrete_state_vector().GetAtIndex(OPERATOR_IDX.sigma)
        output.SetFromVector(self._target._evaluate(sigma)[0:3])

    # --------------------------------------------------------- kernels
    def _prepare_kernels(self):
        """The arrays the kernels of :mod:`station_kernels` read."""
        sk = self._kernels
        target = self._target
        params = self._params
        knots = np.array(target._knots)
        rates = (
            np.array(target._dp),
            np.array(target._half_r),
            np.array(target._omega),
        )
        progress, directions = self._push_directions
        self._kernel_target = (
            knots,
            np.array(target._p),
            np.array(target._q),
            *rates,
            np.array(progress),
            np.array(directions),
        )
        vector = np.zeros(sk.OPERATOR_PARAMETER_SIZE + 6)
        vector[sk.OP_K : sk.OP_D_R + 1] = self._gains
        vector[sk.OP_PUSH_GAIN] = self._push_gain
        vector[sk.OP_DWELL_PUSH] = params.dwell_push
        vector[sk.OP_ANTICIPATE] = 1.0 if self._anticipate else 0.0
        if self._correction is not None:
            vector[sk.OP_CORRECTION_ON] = 1.0
            (
                vector[sk.OP_RATE_P],
                vector[sk.OP_RATE_R],
                vector[sk.OP_LEAK],
                vector[sk.OP_MAX_FORCE],
                vector[sk.OP_MAX_TORQUE],
            ) = self._correction
        vector[sk.OP_FELT_TOLERANCE] = FELT_TANGENT_TOLERANCE
        vector[sk.OP_TIME_STEP] = self._time_step
        vector[sk.OP_TOLERANCE] = params.tolerance
        vector[sk.OP_PATIENCE] = params.patience
        vector[sk.OP_MAX_LEAD] = params.max_lead
        vector[sk.OP_DELAY_TICKS] = self._delay_ticks
        vector[sk.OP_PAUSE_TICKS] = self._pause_ticks
        vector[sk.OP_NOISE_ON] = 1.0 if self._noise_on else 0.0
        vector[sk.OP_NOISE_DECAY] = self._noise_decay
        vector[sk.OP_NOISE_DRIVE :] = self._noise_drive
        self._kernel_params = vector
        legs, knots_list, values_list = [], [], []
        for leg, profile in zip(self._plan, self._profiles):
            if profile is None:
                legs.append((leg.to, leg.speed, leg.dwell, 0.0, 0.0))
            else:
                start = len(knots_list)
                knots_list += profile[0]
                values_list += profile[1]
                legs.append((leg.to, leg.speed, leg.dwell, start, len(profile[0])))
        self._kernel_legs = np.array(legs, dtype=float).reshape(-1, 5)
        self._kernel_profiles = (
            np.array(knots_list or [0.0]),
            np.array(values_list or [0.0]),
        )
        self._no_vector = np.zeros(3)
        self._no_quaternion = np.array((1.0, 0.0, 0.0, 0.0))
        self._no_noise = np.zeros(6)
        if self._backend == "numba":
            sk.warm_up()

    def _calc_wrenches(self, context, abstract_value):
        """The hand's wrench [M_W; F_W; M_T; F_T]
        (:func:`~kinrefine.systems.station_kernels.operator_wrenches`)."""
        x = context.get_discrete_state_vector().value()
        wrenches = abstract_value.get_mutable_value()
        if x[OPERATOR_IDX.leg] < 0.0:
            # Let go: zero whatever the inputs (the kernel's first test).
            wrenches[:] = 0.0
            return
        t_p_port = self._t_p_port
        self._kernels.operator_wrenches(
            x,
            self._p_port.Eval(context),
            self._q_port.Eval(context),
            self._V_port.Eval(context),
            self._no_vector if t_p_port is None else t_p_port.Eval(context),
            t_p_port is not None,
            self._kernel_params,
            *self._kernel_target,
            wrenches,
        )

    def _update(self, context, discrete_state):
        """One tick of the hand
        (:func:`~kinrefine.systems.station_kernels.operator_update`)."""
        # Drake hands the update a copy of the current state: the kernel
        # works on it in place.
        x = discrete_state.get_mutable_vector().get_mutable_value()
        white = (
            self._white_noise_row(int(x[OPERATOR_IDX.tick]))
            if self._noise_on
            else self._no_noise
        )
        if self._correction is not None and x[OPERATOR_IDX.leg] >= 0.0:
            p_WT, q_WT = self._p_port.Eval(context), self._q_port.Eval(context)
            t_p_port = self._t_p_port
            t_p = self._no_vector if t_p_port is None else t_p_port.Eval(context)
        else:
            p_WT, q_WT, t_p = self._no_vector, self._no_quaternion, self._no_vector
        self._kernels.operator_update(
            x,
            float(self._progress_port.Eval(context)[0]),
            white,
            p_WT,
            q_WT,
            t_p,
            self._t_p_port is not None,
            self._kernel_params,
            *self._kernel_target,
            self._kernel_legs,
            *self._kernel_profiles,
        )

    def _white_noise_row(self, tick: int) -> np.ndarray:
        """Six standard normal variates for ``tick``, a function of the seed
        (a row of a block of NOISE_BLOCK_SIZE ticks)."""
        block, row = divmod(tick, NOISE_BLOCK_SIZE)
        if block != self._noise_array_index:
            generator = np.random.default_rng((self._noise_seed, block))
            self._noise_array = generator.standard_normal((NOISE_BLOCK_SIZE, 6))
            self._noise_array_index = block
        return self._noise_array[row]


FELT_TANGENT_TOLERANCE = 1e-2
"""Largest | |t_p| - 1 | of a felt tangent the hand uses; a zero, non-finite
or far from unit input (a wiring error) falls back to the chord."""

PUSH_CHORD = 0.05
"""Half-width [progress] of the chord that gives the push direction."""


def chord_directions(target):
    """Unit chords p(sigma + h) - p(sigma - h) along the target path.

    The direction in which the operator pushes: the path's tangent, taken
    over a chord because at the ends, where the path comes to rest, the
    derivative is too small to give a direction.
    """
    progress = np.linspace(0.0, 1.0, 401)
    directions = []
    for sigma in progress:
        a = target.pose(max(0.0, sigma - PUSH_CHORD))[0]
        b = target.pose(min(1.0, sigma + PUSH_CHORD))[0]
        chord = np.asarray(b) - np.asarray(a)
        norm = float(np.linalg.norm(chord))
        directions.append((chord / norm).tolist() if norm > 0.0 else [0.0, 0.0, 0.0])
    return progress.tolist(), directions


def _direction(sigma: float, to: float) -> float:
    return 1.0 if to > sigma else -1.0 if to < sigma else 0.0


def _piecewise_linear(knots, values, x):
    if x <= knots[0]:
        return values[0]
    if x >= knots[-1]:
        return values[-1]
    i = bisect.bisect_right(knots, x) - 1
    u = (x - knots[i]) / (knots[i + 1] - knots[i])
    return values[i] + u * (values[i + 1] - values[i])


# ------------------------------------------------------------ validation


__all__ = [
    "OPERATOR_IDX",
    "HumanOperator",
    "Leg",
    "OperatorParams",
    "OperatorStateIndex",
    "TargetPath",
    "chord_directions",
    "hand_wrench",
    "validate_plan",
]
