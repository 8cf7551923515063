"""The speed scaling nu from the operator's wrench, eq (18), or displacement, eq (23).

The operator moves the policy along its path by pushing along the tangents
of the path, t_p (eq 16) and t_r (eq 17), from
:mod:`kinrefine.systems.frenet_serret`:

* eq (18), robots that measure the wrench (Panda, UR10):
  nu = k1 F . t_p + k2 M . t_r, with the world wrench of eqs (19)-(20);
* eq (23), robots compliant in all directions without a wrench measurement
  (KUKA LWR 4): nu = k3 d_p . t_p + k4 d_q . t_r, with d = [d_p; d_q] of
  eq (21).

Decisions where the paper is silent (docs/method.md, "Deadband"; slip 3: the
quantity is nu, not tau):

* **World wrench.** Eqs (19)-(20) are written in the paper's quaternion
  convention; with Drake's quaternion_WT (= R_WT) they are F_W = R_WT F_T
  (see :func:`kinrefine.systems.displacements.wrench_in_world`).  F is the
  wrench the operator applies to the tool; a sensor reporting the tool's
  load on it must be negated upstream.
* **Deadband, as a soft threshold on each projection.** The paper applies
  "a threshold" against sensor noise.  Each projection x (F . t_p, M . t_r,
  d_p . t_p, d_q . t_r) becomes sign(x) max(|x| - delta, 0) before it is
  scaled.  A hard threshold (x where |x| > delta, else 0) would make nu jump
  from 0 to k delta at the threshold: a step of the CDMP's speed, hence an
  impulse of its desired acceleration that the impedance controller feeds
  forward, and a buzz (nu toggling between 0 and k delta) while noise holds
  the projection near delta.  The soft threshold is continuous (slope 0
  inside, 1 outside), so the policy starts moving smoothly.  The cost is an
  offset: beyond the deadband a push of x gives k (|x| - delta).
* **Saturation.** |nu| <= nu_max, after the sum of both terms.
* **t_r = 0** (the path does not rotate): the rotational term vanishes
  exactly, so torques cannot move the policy along a pure translation.
* **Eq (23) sees the tracking lag.** While the policy moves, an impedance
  controller trails its reference, so d_p . t_p < 0 by the lag: it lowers
  nu, a feedback through the robot that the stability analysis must cover.
* **Faults.** A non-finite input or a non-unit quaternion (see
  :mod:`kinrefine.systems.displacements`) gives nu = 0, so the policy holds,
  and fault = 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from pydrake.systems.framework import LeafSystem

# The float kernels behind the displacements' numpy functions: the phase
# controller and the learner's displacement compute the same numbers.
from kinrefine.models.validation import float_list
from kinrefine.systems.displacements import (
    checked_inputs,
    pose_displacement_floats,
    wrench_in_world_floats,
)

MODES = ("wrench", "displacement")
"""The ``mode`` names of :class:`PhaseController`: eq (18) and eq (23)."""


@dataclass(frozen=True)
class PhaseControllerParams:
    """Gains, deadbands and limit of eqs (18) and (23).

    Eq (18), the wrench:

    * k1 = 0.1 /N: a firm 10 N push along the path (about the weight of
      1 kg) runs the policy at about its demonstrated speed (nu = 0.9 after
      the 1 N deadband).
    * k2 = 1.0 /(N m): a 1 N m twist about the path's axis of rotation does
      the same, i.e. the 10 N push at the 0.1 m lever of a hand on a tool.
    * force_deadband = 1.0 N: a Panda's external-wrench estimate (from its
      joint-torque sensors and dynamic model) is off by several tenths of a
      newton at rest, more while moving and with an imprecise payload; a
      wrist F/T sensor (the UR10 set-up) is quieter but drifts by tenths of
      a newton.  Without the deadband a 0.5 N error would creep the policy
      along at 5 % of its speed.
    * torque_deadband = 0.1 N m: the same error at a 0.1 m lever.

    Eq (23), the displacement (defaults derived from eq (18)'s through the
    KUKA LWR 4 set-up's stiffness, 500 N/m and 50 N m/rad, so both modes
    respond alike to the same hand):

    * k3 = 50 /m = k1 x 500 N/m: the 10 N push displaces the tool by 2 cm.
    * k4 = 100 per unit of d_q = k2 x 2 x 50 N m/rad: the 1 N m twist
      rotates the tool by 0.02 rad, d_q = 0.01 (half the rotation vector).
    * position_deadband = 2e-3 m: the 1 N force deadband at 500 N/m.
    * rotation_deadband = 1e-3 (half rotation vector, i.e. 2 mrad of
      rotation): the 0.1 N m torque deadband at 50 N m/rad.

    Both:

    * nu_max = 2: twice the demonstrated speed, the fastest at which the
      CDMP's integration at 1 ms is verified against its 1e-4 m
      path-deviation budget (:mod:`kinrefine.systems.cdmp`).

    Attributes:
        k1: force gain [1/N], >= 0.
        k2: torque gain [1/(N m)], >= 0.
        force_deadband: soft threshold on F . t_p [N], >= 0.
        torque_deadband: soft threshold on M . t_r [N m], >= 0.
        k3: position-displacement gain [1/m], >= 0.
        k4: orientation-displacement gain [1/rad of the half rotation
            vector], >= 0.
        position_deadband: soft threshold on d_p . t_p [m], >= 0.
        rotation_deadband: soft threshold on d_q . t_r [rad, half rotation
            vector], >= 0.
        nu_max: saturation of |nu| [-], > 0.
        reversal_threshold: a nu against the running direction of the CDMP
            smaller than this is held at 0 [-], >= 0 (needs the ``direction``
            input).  Each sign change of nu reverses the CDMP and resets the
            learner (eqs 12-15, text after eq 26); while the operator pauses
            at a turn, a small tangential bias plus force noise crosses the
            deadband and would flip nu's sign tens of times a second.  0.05 is
            a push of 0.5 N beyond the deadband at k1 = 0.1 /N: decisive for a
            human, well above the 0.3 N noise.
    """

    k1: float = 0.1
    k2: float = 1.0
    force_deadband: float = 1.0
    torque_deadband: float = 0.1
    k3: float = 50.0
    k4: float = 100.0
    position_deadband: float = 2e-3
    rotation_deadband: float = 1e-3
    nu_max: float = 2.0
    reversal_threshold: float = 0.05

    def __post_init__(self):
        for field in fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not (
                isinstance(value, int | float) and math.isfinite(value)
            ):
                raise ValueError(f"{field.name} must be a finite number, got {value!r}")
            if field.name == "nu_max":
                if value <= 0.0:
                    raise ValueError(f"nu_max must be positive, got {value!r}")
            elif value < 0.0:
                raise ValueError(f"{field.name} must be >= 0, got {value!r}")
            object.__setattr__(self, field.name, float(value))

    def as_array(self) -> list[float]:
        """The fields in their order (:data:`PHASE_PARAMETER_NAMES`): the
        numeric parameter of a stack and the compiled tick's array."""
        return [getattr(self, name) for name in PHASE_PARAMETER_NAMES]


PHASE_PARAMETER_NAMES = tuple(f.name for f in fields(PhaseControllerParams))
"""The fields of :class:`PhaseControllerParams`, in order."""


def soft_threshold(x: float, deadband: float) -> float:
    """sign(x) max(|x| - deadband, 0): zero inside the deadband, continuous.

    ``>=`` gives the same value at the edge and, on AutoDiffXd, the outer
    slope there (a zero deadband then has slope 1 at 0, not 0).
    """
    if x >= deadband:
        return x - deadband
    if x < -deadband:
        return x + deadband
    return 0.0


def _saturate(nu, nu_max):
    return nu_max if nu > nu_max else -nu_max if nu < -nu_max else nu


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def speed_from_projections(force_along_t_p, torque_along_t_r, params):
    """Eq (18) from the projections F . t_p [N] and M . t_r [N m].

    nu = k1 S(F . t_p) + k2 S(M . t_r), saturated to nu_max; plain
    arithmetic and comparisons, so it also runs on AutoDiffXd (the phase
    loop's analysis system differentiates it).
    """
    nu = params.k1 * soft_threshold(
        force_along_t_p, params.force_deadband
    ) + params.k2 * soft_threshold(torque_along_t_r, params.torque_deadband)
    return _saturate(nu, params.nu_max)


def hold_reversal(nu, direction, params):
    """nu, or 0 where it opposes ``direction`` (+1 / -1, or None) by less
    than ``params.reversal_threshold``: the reversal hysteresis."""
    if (
        nu != 0.0
        and direction is not None
        and nu * direction < 0.0
        and abs(nu) < params.reversal_threshold
    ):
        return 0.0
    return nu


def _speed_from_wrench(F_W, t_p, t_r, params):
    """Eq (18) on plain floats; F_W = [M; f] in W."""
    return speed_from_projections(_dot(F_W[3:6], t_p), _dot(F_W[0:3], t_r), params)


def _speed_from_displacement(d, t_p, t_r, params):
    """Eq (23) on plain floats; d = [d_p; d_q] of eq (21)."""
    nu = params.k3 * soft_threshold(
        _dot(d[0:3], t_p), params.position_deadband
    ) + params.k4 * soft_threshold(_dot(d[3:6], t_r), params.rotation_deadband)
    return _saturate(nu, params.nu_max)


def speed_scaling_from_wrench(
    F_W, t_p, t_r, params: PhaseControllerParams | None = None
) -> float:
    """Eq (18): nu = k1 S(F . t_p) + k2 S(M . t_r), saturated to nu_max.

    S is the soft threshold (deadband) of each projection.

    Args:
        F_W: (6,) [torque; force] the operator applies to the tool, in the
            world frame (Drake's order; from the tool frame with
            :func:`~kinrefine.systems.displacements.wrench_in_world`).
        t_p: (3,) unit translational tangent, eq (16).
        t_r: (3,) unit orientation tangent, eq (17), or zeros.
        params: gains, deadbands and limit (defaults if None).

    Returns:
        The speed scaling nu: > 0 forward along the path, < 0 backward.
    """
    return _speed_from_wrench(
        float_list("F_W", F_W, 6),
        float_list("t_p", t_p, 3),
        float_list("t_r", t_r, 3),
        PhaseControllerParams() if params is None else params,
    )


def speed_scaling_from_displacement(
    d, t_p, t_r, params: PhaseControllerParams | None = None
) -> float:
    """Eq (23): nu = k3 S(d_p . t_p) + k4 S(d_q . t_r), saturated to nu_max.

    Args:
        d: (6,) [d_p; d_q] of eq (21)
            (:func:`~kinrefine.systems.displacements.pose_displacement`),
            d_q half the rotation vector.
        t_p: (3,) unit translational tangent, eq (16).
        t_r: (3,) unit orientation tangent, eq (17), or zeros.
        params: gains, deadbands and limit (defaults if None).

    Returns:
        The speed scaling nu.
    """
    return _speed_from_displacement(
        float_list("d", d, 6),
        float_list("t_p", t_p, 3),
        float_list("t_r", t_r, 3),
        PhaseControllerParams() if params is None else params,
    )


def commanded_speed(mode, values, params, direction=None) -> float:
    """The phase controller's nu from its checked inputs (plain floats).

    Args:
        mode: "wrench" (eq 18) or "displacement" (eq 23).
        values: the inputs of ``mode`` in the order of :data:`MODE_INPUTS`
            as float lists, or None on a fault (then nu = 0).
        params: :class:`PhaseControllerParams`.
        direction: the running CDMP's direction, or None; with it a nu
            against that direction below ``reversal_threshold`` is held at 0.
    """
    if values is None:
        return 0.0
    if mode == "wrench":
        F_T, q_WT, t_p, t_r = values
        nu = _speed_from_wrench(wrench_in_world_floats(F_T, q_WT), t_p, t_r, params)
    else:
        p_WT, q_WT, p_WD, q_WD, t_p, t_r = values
        d = pose_displacement_floats(p_WT, q_WT, p_WD, q_WD)
        nu = _speed_from_displacement(d, t_p, t_r, params)
    return hold_reversal(nu, direction, params)


MODE_INPUTS = {
    "wrench": (("F_T", 6), ("quaternion_WT", 4), ("t_p", 3), ("t_r", 3)),
    "displacement": (
        ("p_WT", 3),
        ("quaternion_WT", 4),
        ("p_WD", 3),
        ("quaternion_WD", 4),
        ("t_p", 3),
        ("t_r", 3),
    ),
}


class PhaseController(LeafSystem):
    """The commanded speed scaling nu of eq (18) or eq (23) as a system.

    Stateless and direct feedthrough: nu follows the operator's push within
    the tick.  Connect ``nu`` to the CDMP's input; the CDMP's outputs depend
    on its state only, so the loop has no algebraic cycle.  T is the
    measured tool frame, D the policy's desired pose, W the world.

    .. pydrake_system::

        name: PhaseController
        input_ports:
        - F_T (wrench)
        - p_WT (displacement)
        - quaternion_WT
        - p_WD (displacement)
        - quaternion_WD (displacement)
        - t_p
        - t_r
        - direction (optional)
        output_ports:
        - nu
        - fault

    Each mode declares only the inputs it uses, in this order: ``wrench``:
    F_T, quaternion_WT, t_p, t_r; ``displacement``: p_WT, quaternion_WT,
    p_WD, quaternion_WD, t_p, t_r.

    Ports:
        F_T: wrench the operator applies to the tool (6,), [torque; force]
            about the tool origin, expressed in T [N m, N].
        p_WT: measured tool position (3,) [m].
        quaternion_WT: measured tool orientation R_WT (4,), (w, x, y, z).
        p_WD: desired position of the policy (3,) [m].
        quaternion_WD: desired orientation (4,), (w, x, y, z).
        t_p, t_r: the tangents of eqs (16)-(17) (3,) each, from
            :class:`~kinrefine.systems.frenet_serret.FrenetSerretFrame`.
        direction: optional, the CDMP's running direction (1,), +1 / -1.
        nu: the commanded speed scaling (1,), |nu| <= nu_max.
        fault: 1.0 while an input is non-finite or a quaternion is not unit,
            then nu = 0 (the policy holds); 0.0 otherwise (1,).

    Args:
        mode: "wrench" (eq 18) or "displacement" (eq 23).
        params: gains, deadbands and limit; the defaults of
            :class:`PhaseControllerParams` if None.
    """

    def __init__(
        self, mode: str = "wrench", params: PhaseControllerParams | None = None
    ):
        super().__init__()
        if mode not in MODE_INPUTS:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        if params is None:
            params = PhaseControllerParams()
        elif not isinstance(params, PhaseControllerParams):
            raise ValueError(
                f"params must be a PhaseControllerParams, got {type(params).__name__}"
            )
        self._mode = mode
        self._params = params
        self._evaluators = tuple(
            self.DeclareVectorInputPort(name, size).Eval
            for name, size in MODE_INPUTS[mode]
        )
        self._quaternion_slots = tuple(
            i
            for i, (name, _) in enumerate(MODE_INPUTS[mode])
            if name.startswith("quaternion")
        )
        # Optional: the running direction of the CDMP, for the hysteresis of
        # reversals (PhaseControllerParams.reversal_threshold).
        self._direction = self.DeclareVectorInputPort("direction", 1)
        self.DeclareVectorOutputPort("nu", 1, self._calc_nu)
        self.DeclareVectorOutputPort("fault", 1, self._calc_fault)

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def params(self) -> PhaseControllerParams:
        return self._params

    def _calc_nu(self, context, output):
        values = checked_inputs(self._evaluators, self._quaternion_slots, context)
        direction = (
            self._direction.Eval(context)[0]
            if self._direction.HasValue(context)
            else None
        )
        output.SetAtIndex(
            0, commanded_speed(self._mode, values, self._params, direction)
        )

    def _calc_fault(self, context, output):
        values = checked_inputs(self._evaluators, self._quaternion_slots, context)
        output.SetAtIndex(0, 1.0 if values is None else 0.0)


__all__ = [
    "MODES",
    "MODE_INPUTS",
    "PHASE_PARAMETER_NAMES",
    "PhaseController",
    "PhaseControllerParams",
    "commanded_speed",
    "hold_reversal",
    "soft_threshold",
    "speed_from_projections",
    "speed_scaling_from_displacement",
    "speed_scaling_from_wrench",
]
