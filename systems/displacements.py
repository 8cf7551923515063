"""The displacement vectors that drive the recursive learner, eqs (19)-(22) and (24).

Three signals feed the weight update of eq (25), one per robot set-up
(docs/method.md, "Variants"):

* d, eq (21): the pose error [p - p_d; log(q * conj(q_d))] of a robot that is
  compliant in the normal plane (Panda);
* d', eq (22): the operator's wrench with its tangential parts removed, for a
  robot that is stiff in all directions and has a wrist F/T sensor (UR10);
* d'', eq (24): d projected onto the normal plane, for a robot that is
  compliant in all directions and has no F/T sensor (KUKA LWR 4);
* d_normal (beyond the paper): d with its position part projected onto the
  plane normal to t_p as in eq (24), its rotation part whole: variant (a)'s
  default in the scenarios.  A robot that is stiff along t_p but not rigid
  yields to the push that sets nu (eq 18): at the paper's 3000 N/m an 8 N
  push displaces the tool 2.7 mm along the path, and eq (21) teaches that
  as a shift of the position along the path which the orientation does not
  share.  The operator pushes with a force only, so the rotation keeps all
  of d_r (the rotation offsets eq (24) would drop along t_r are corrections).

Conventions and decisions:

* **Order.** Every displacement is [translational part; rotational part]
  (the paper's [d_p; d_r], the learner's W = [W_p W_o]), while Drake's
  wrenches put the torque first, F = [M; f].  Inputs follow Drake, outputs
  the paper.
* **Half rotation vector.** The rotational part of d and d'' is
  log(q * conj(q_d)) of eq (6), *half* the rotation vector, as eq (21)
  writes it (2 log would be the rotation vector).  The product is the
  world-frame error (q = exp(d_q) q_d), the frame t_r is expressed in, and
  the log takes the short way round the double cover, so q_d and -q_d give
  the same d.
* **World wrench, eqs (19)-(20).** The paper writes (0, F) = conj(q) *
  (0, F_t) * q in its own quaternion convention.  With Drake's
  q = quaternion_WT (the orientation R_WT of the tool frame T in W) the same
  mapping is F_W = R_WT F_T, i.e. q * (0, F_T) * conj(q), applied to the
  torque and to the force alike (both about the tool origin, so no moment
  arm enters).
* **F is the operator's wrench on the tool.**  A sensor that reports the
  load the tool applies to it (Drake's reaction forces, most F/T sensors)
  must be negated upstream.
* **t_r = 0** (the path does not rotate, see
  :mod:`kinrefine.systems.frenet_serret`): the rotational part of d' and d''
  is left unprojected.  With no tangent of rotation every orientation error
  (or torque) is a displacement of the policy, none of it a push along the
  path.
* **Faults.** A non-finite input, or a quaternion whose norm differs from 1
  by more than :data:`~kinrefine.systems.cdmp.UNIT_QUATERNION_TOLERANCE`
  (a wiring error, not round-off), makes the system output d = 0 and
  fault = 1: a learner fed d = 0 leaves the weights as they are.

The math is in plain floats (``math``), not numpy: it runs at 1 kHz, where
numpy's per-call overhead on 3-vectors exceeds the arithmetic.
"""

from __future__ import annotations

import math
from itertools import chain

import numpy as np
from pydrake.systems.framework import LeafSystem

from kinrefine.models.quaternions import quat_log_relative
from kinrefine.models.validation import float_list
from kinrefine.systems.cdmp import UNIT_QUATERNION_TOLERANCE

_SMALL_ANGLE = 1e-12
"""Below this |u| the relative rotation is zero to double precision."""

MIN_NORM_SQ = (1.0 - UNIT_QUATERNION_TOLERANCE) ** 2
MAX_NORM_SQ = (1.0 + UNIT_QUATERNION_TOLERANCE) ** 2

VARIANTS = ("d", "d_prime", "d_double_prime", "d_normal")
"""The ``variant`` names of :class:`Displacement`: eqs (21), (22), (24)."""


# ---------------------------------------------------------- float kernels
def _is_unit_quaternion(q) -> bool:
    """Of norm 1 within UNIT_QUATERNION_TOLERANCE (a finite q is assumed)."""
    w, x, y, z = q
    norm_sq = w * w + x * x + y * y + z * z
    return MIN_NORM_SQ <= norm_sq <= MAX_NORM_SQ


def _rotate(q, v):
    """R(q) v for a (near-)unit quaternion q = (w, u): 3 floats.

    v + 2 (w (u x v) + u x (u x v)) / |q|^2: dividing by |q|^2 makes the
    result a rotation even for a quaternion off unit norm by round-off.
    """
    w, ux, uy, uz = q
    vx, vy, vz = v
    scale = 2.0 / (w * w + ux * ux + uy * uy + uz * uz)
    cx = uy * vz - uz * vy
    cy = uz * vx - ux * vz
    cz = ux * vy - uy * vx
    ccx = uy * cz - uz * cy
    ccy = uz * cx - ux * cz
    ccz = ux * cy - uy * cx
    return (
        vx + scale * (w * cx + ccx),
        vy + scale * (w * cy + ccy),
        vz + scale * (w * cz + ccz),
    )


def wrench_in_world_floats(F_T, q_WT):
    """Eqs (19)-(20): [M_W; f_W] = R_WT [M_T; f_T] as 6 floats."""
    return (*_rotate(q_WT, F_T[0:3]), *_rotate(q_WT, F_T[3:6]))


def pose_displacement_floats(p, q, p_d, q_d):
    """Eq (21): [p - p_d; log(q * conj(q_d))] as 6 floats."""
    return (
        p[0] - p_d[0],
        p[1] - p_d[1],
        p[2] - p_d[2],
        *quat_log_relative(q, q_d),
    )


def _reject(x, t):
    """x - (x . t) t: the part of x normal to the unit (or zero) vector t."""
    xx, xy, xz = x
    tx, ty, tz = t
    along = xx * tx + xy * ty + xz * tz
    return (xx - along * tx, xy - along * ty, xz - along * tz)


def _wrench_displacement(F_W, t_p, t_r):
    """Eq (22) from the world wrench [M; f]: [f normal to t_p; M normal to t_r]."""
    return (*_reject(F_W[3:6], t_p), *_reject(F_W[0:3], t_r))


def _normal_plane_displacement(d, t_p, t_r):
    """Eq (24): [d_p normal to t_p; d_q normal to t_r] as 6 floats."""
    return (*_reject(d[0:3], t_p), *_reject(d[3:6], t_r))


def _normal_position_displacement(d, t_p):
    """d_normal: [d_p normal to t_p; d_q] as 6 floats (module docstring)."""
    return (*_reject(d[0:3], t_p), *d[3:6])


# ------------------------------------------------------- public functions
def wrench_in_world(F_T, quaternion_WT) -> np.ndarray:
    """Eqs (19)-(20): the tool wrench expressed in the world, F_W = R_WT F_T.

    Args:
        F_T: (6,) [torque; force] the operator applies to the tool, about the
            tool origin, expressed in T [N m, N].
        quaternion_WT: (4,) tool orientation R_WT, (w, x, y, z).

    Returns:
        (6,) [M_W; f_W], the same wrench expressed in W (about the tool
        origin).
    """
    return np.array(
        wrench_in_world_floats(
            float_list("F_T", F_T, 6), float_list("quaternion_WT", quaternion_WT, 4)
        )
    )


def pose_displacement(p_WT, quaternion_WT, p_WD, quaternion_WD) -> np.ndarray:
    """Eq (21): d = [p - p_d; log(q * conj(q_d))], the measured pose's error.

    Args:
        p_WT, quaternion_WT: (3,) and (4,) measured tool pose [m].
        p_WD, quaternion_WD: (3,) and (4,) desired pose of the policy [m].

    Returns:
        (6,) [d_p; d_q]: d_p [m] in W, d_q half the world-frame rotation
        vector from the desired to the measured orientation [rad], the short
        way (q_d and -q_d give the same d).
    """
    return np.array(
        pose_displacement_floats(
            float_list("p_WT", p_WT, 3),
            float_list("quaternion_WT", quaternion_WT, 4),
            float_list("p_WD", p_WD, 3),
            float_list("quaternion_WD", quaternion_WD, 4),
        )
    )


def wrench_displacement(F_W, t_p, t_r) -> np.ndarray:
    """Eq (22): d' = [f - (f . t_p) t_p; M - (M . t_r) t_r].

    Args:
        F_W: (6,) [torque; force] on the tool in the world frame, Drake's
            order (:func:`wrench_in_world`) [N m, N].
        t_p: (3,) unit translational tangent, eq (16).
        t_r: (3,) unit orientation tangent, eq (17), or zeros (then the
            torque is left unprojected).

    Returns:
        (6,) [d'_p; d'_r] [N, N m], force first (the paper's order).
    """
    return np.array(
        _wrench_displacement(
            float_list("F_W", F_W, 6),
            float_list("t_p", t_p, 3),
            float_list("t_r", t_r, 3),
        )
    )


def normal_plane_displacement(d, t_p, t_r) -> np.ndarray:
    """Eq (24): d'' = [d_p - (d_p . t_p) t_p; d_q - (d_q . t_r) t_r].

    Args:
        d: (6,) [d_p; d_q] of eq (21) (:func:`pose_displacement`).
        t_p: (3,) unit translational tangent, eq (16).
        t_r: (3,) unit orientation tangent, eq (17), or zeros (then d_q is
            left unprojected).

    Returns:
        (6,) [d''_p; d''_q] [m, rad (half rotation vector)].
    """
    return np.array(
        _normal_plane_displacement(
            float_list("d", d, 6), float_list("t_p", t_p, 3), float_list("t_r", t_r, 3)
        )
    )


# ------------------------------------------------------------ the system
PORT_SIZES = {
    "p_WT": 3,
    "quaternion_WT": 4,
    "p_WD": 3,
    "quaternion_WD": 4,
    "F_T": 6,
    "t_p": 3,
    "t_r": 3,
}

VARIANT_INPUTS = {
    "d": ("p_WT", "quaternion_WT", "p_WD", "quaternion_WD"),
    "d_prime": ("F_T", "quaternion_WT", "t_p", "t_r"),
    "d_double_prime": (
        "p_WT",
        "quaternion_WT",
        "p_WD",
        "quaternion_WD",
        "t_p",
        "t_r",
    ),
    "d_normal": ("p_WT", "quaternion_WT", "p_WD", "quaternion_WD", "t_p"),
}

ZERO_DISPLACEMENT = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _variant_d(u):
    p, q, p_d, q_d = u
    return pose_displacement_floats(p, q, p_d, q_d)


def _variant_d_prime(u):
    F_T, q, t_p, t_r = u
    return _wrench_displacement(wrench_in_world_floats(F_T, q), t_p, t_r)


def _variant_d_double_prime(u):
    p, q, p_d, q_d, t_p, t_r = u
    return _normal_plane_displacement(
        pose_displacement_floats(p, q, p_d, q_d), t_p, t_r
    )


def _variant_d_normal(u):
    p, q, p_d, q_d, t_p = u
    return _normal_position_displacement(pose_displacement_floats(p, q, p_d, q_d), t_p)


VARIANT_CALCS = {
    "d": _variant_d,
    "d_prime": _variant_d_prime,
    "d_double_prime": _variant_d_double_prime,
    "d_normal": _variant_d_normal,
}


def checked_inputs(evaluators, quaternion_slots, context):
    """Evaluate vector input ports as lists of floats; None on a fault.

    ``evaluators`` are the ports' bound ``Eval`` methods (looked up once, not
    per tick).  A fault is a non-finite value anywhere, or a quaternion (the
    inputs at the indices ``quaternion_slots``) that is not of unit norm
    within UNIT_QUATERNION_TOLERANCE.  Shared with the phase controller.
    """
    return checked_values(
        [evaluate(context).tolist() for evaluate in evaluators], quaternion_slots
    )


def checked_values(values, quaternion_slots):
    """``values`` (lists of floats), or None if one is faulty (see above)."""
    if not all(map(math.isfinite, chain.from_iterable(values))):
        return None
    for slot in quaternion_slots:
        if not _is_unit_quaternion(values[slot]):
            return None
    return values


class Displacement(LeafSystem):
    """The learner's displacement d, d' or d'' (eqs 21, 22, 24) as a system.

    Stateless and direct feedthrough.  T is the measured tool frame, D the
    desired pose of the policy, W the world.

    .. pydrake_system::

        name: Displacement
        input_ports:
        - p_WT (d, d_double_prime)
        - F_T (d_prime)
        - quaternion_WT
        - p_WD (d, d_double_prime)
        - quaternion_WD (d, d_double_prime)
        - t_p (d_prime, d_double_prime)
        - t_r (d_prime, d_double_prime)
        output_ports:
        - d
        - fault

    Each variant declares only the inputs it uses, in this order: ``d``:
    p_WT, quaternion_WT, p_WD, quaternion_WD; ``d_prime``: F_T,
    quaternion_WT, t_p, t_r; ``d_double_prime``: p_WT, quaternion_WT, p_WD,
    quaternion_WD, t_p, t_r.

    Ports:
        p_WT: measured tool position (3,) [m].
        quaternion_WT: measured tool orientation R_WT (4,), (w, x, y, z).
        p_WD: desired position of the policy (3,) [m].
        quaternion_WD: desired orientation (4,), (w, x, y, z).
        F_T: wrench the operator applies to the tool (6,), [torque; force]
            about the tool origin, expressed in T [N m, N].
        t_p, t_r: the tangents of eqs (16)-(17) (3,) each, from
            :class:`~kinrefine.systems.frenet_serret.FrenetSerretFrame`.
        d: the displacement (6,), translational (or force) part first, then
            rotational (or torque): [m, rad] for d and d'', [N, N m] for d'.
        fault: 1.0 while an input is non-finite or a quaternion is not
            unit, then d = 0; 0.0 otherwise (1,).

    Args:
        variant: "d" (eq 21), "d_prime" (eq 22) or "d_double_prime" (eq 24).
    """

    def __init__(self, variant: str = "d"):
        super().__init__()
        if variant not in VARIANT_INPUTS:
            raise ValueError(
                f"variant must be one of {', '.join(VARIANTS)}, got {variant!r}"
            )
        self._variant = variant
        names = VARIANT_INPUTS[variant]
        self._evaluators = tuple(
            self.DeclareVectorInputPort(name, PORT_SIZES[name]).Eval for name in names
        )
        self._quaternion_slots = tuple(
            i for i, name in enumerate(names) if name.startswith("quaternion")
        )
        self._compute = VARIANT_CALCS[variant]
        self.DeclareVectorOutputPort("d", 6, self._calc_d)
        self.DeclareVectorOutputPort("fault", 1, self._calc_fault)

    @property
    def variant(self) -> str:
        return self._variant

    def _calc_d(self, context, output):
        values = checked_inputs(self._evaluators, self._quaternion_slots, context)
        output.SetFromVector(
            ZERO_DISPLACEMENT if values is None else self._compute(values)
        )

    def _calc_fault(self, context, output):
        values = checked_inputs(self._evaluators, self._quaternion_slots, context)
        output.SetAtIndex(0, 1.0 if values is None else 0.0)


__all__ = [
    "VARIANTS",
    "VARIANT_CALCS",
    "VARIANT_INPUTS",
    "ZERO_DISPLACEMENT",
    "Displacement",
    "checked_inputs",
    "checked_values",
    "normal_plane_displacement",
    "pose_displacement",
    "wrench_displacement",
    "wrench_in_world",
]
