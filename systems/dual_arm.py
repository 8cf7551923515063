"""Absolute and relative coordinates of two arms' tool frames (ref [16]).

The paper's bimanual set-up (Section IV, after its ref [16]) controls the
pair of KUKA LWR 4 arms in the *cooperative task space* of Uchiyama and
Dauchez (symmetric formulation, 1988) and Chiacchio, Chiaverini and
Siciliano (1996; Caccavale, Chiacchio and Chiaverini, "Task-space
regulation of cooperative manipulators", Automatica 2000): one pose for
where the pair is (absolute) and one for how the two tools stand to each
other (relative).  One CDMP encodes each; the operator refines the
absolute one, the relative one keeps the assembly together.

Definitions (1, 2 the tool-centre frames of the two arms, W the world,
A the absolute frame; quaternions (w, x, y, z) as Drake stores them):

* **Relative pose** X_12 = X_W1^-1 X_W2, the pose of tool 2 in tool 1:
  p_r = R_W1^T (p_W2 - p_W1), q_r = conj(q_W1) * q_W2.  Chiacchio et al.
  express p_r in the base frame; in frame 1 it is the assembly's own
  coordinate (for the pole assembly: where the socket stands in the pole
  tip's frame), invariant when the pair is carried and turned, which is
  what "the other arm follows so that the relative pose is kept" means.
* **Absolute pose** p_A = (p_W1 + p_W2) / 2, q_A = q_W1 * q_r^(1/2): the
  midpoint of the positions and the orientation half way from tool 1 to
  tool 2 along the relative rotation (slerp at 1/2), Caccavale's R_a =
  R_1 R_k(1/2 angle of R_12).  q_r is taken the short way (w >= 0) first,
  so q_A is the nearer of the two midpoints; the relative rotation must
  stay below pi (at pi the midpoint is undefined): choose the tool frames
  so that the assembled relative rotation is small (here the identity).
* **Inverse map.** q_W1 = q_A * conj(q_h), q_W2 = q_A * q_h with
  q_h = q_r^(1/2); p_W1 = p_A - R_W1 p_r / 2, p_W2 = p_A + R_W1 p_r / 2.
  The forward and inverse maps are exact inverses (tests: 1e-12).
* **Velocities and accelerations**, as a CDMP gives them: V = [w; v] with
  v = dp/dt and w from dq/dt = 1/2 (0, w) * q, A = [alpha; a] their
  derivatives.  For the arms and the absolute pose w is in W; for the
  relative pose p_r, q_r are coordinates in frame 1 and V_r = [w_r; dp_r/dt]
  with w_r = R_W1^T (w_W2 - w_W1), what a CDMP fitted to X_12(t) outputs.
  The maps are differentiated analytically: each pose travels as a
  second-order jet (value, first and second time derivative) through
  quaternion products, conjugates and the square root, which for a unit
  quaternion with w >= 0 is algebraic, q^(1/2) = (1 + q) / |1 + q|.

The single-pose functions work on plain floats (tuples), since they run in
the 1 kHz loop where numpy's per-call overhead on 4-vectors dominates.

Systems:

* :class:`AbsoluteRelativePose`: the measured tools -> absolute and
  relative pose and velocity (the RefinementStack's measured tool is the
  absolute pose).
* :class:`ArmDesiredMotion`: absolute and relative desired motion -> each
  arm's desired pose, V and A (the controllers' references).
* :class:`RelativeImpedance`: a stiff spring-damper on the relative pose
  only, as an internal wrench pair (module :func:`relative_wrench_pair`).
  Why it is needed: two independent impedances of stiffness k, with the
  references from the inverse map, hold the relative coordinates with the
  stiffness of the two arms in series; a force f on one tool then opens
  the relative pose by f / k (40 mm at 20 N and 500 N/m).  The coupling
  adds a relative stiffness K_r, so the opening is f / (k + 2 K_r), while
  the absolute coordinates keep the arms' own compliance: the cooperative
  impedance of ref [16], compliant in the absolute, stiff in the relative
  coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from kinrefine.models.validation import as_array, positive_finite
from kinrefine.systems.fs_impedance import task_inertia_and_critical_damping

# ----------------------------------------------------------- quaternion jets
# A jet is (value, first derivative, second derivative) of a 4-vector
# (quaternion) or 3-vector, each a tuple of floats.


def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def _add(*vectors):
    return tuple(map(sum, zip(*vectors)))


def _scale(c, v):
    return tuple(c * x for x in v)


def _dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def _jet_mul(a, b):
    """(a b)' = a' b + a b', (a b)'' = a'' b + 2 a' b' + a b''."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return (
        _qmul(a0, b0),
        _add(_qmul(a1, b0), _qmul(a0, b1)),
        _add(_qmul(a2, b0), _scale(2.0, _qmul(a1, b1)), _qmul(a0, b2)),
    )


def _conj(q):
    return (q[0], -q[1], -q[2], -q[3])


def _jet_conj(a):
    return tuple(_conj(x) for x in a)


def _jet_neg(a):
    return tuple(_scale(-1.0, x) for x in a)


def _pure(v):
    return (0.0, v[0], v[1], v[2])


def _vec(q):
    return (q[1], q[2], q[3])


def _jet_sqrt(a):
    """The jet of q^(1/2) = (1 + q) / |1 + q| for a unit quaternion, w > -1."""
    u0 = (1.0 + a[0][0], *a[0][1:])
    u1, u2 = a[1], a[2]
    n = math.sqrt(_dot(u0, u0))
    n1 = _dot(u0, u1) / n
    n2 = (_dot(u1, u1) + _dot(u0, u2)) / n - n1 * n1 / n
    h0 = _scale(1.0 / n, u0)
    h1 = _add(_scale(1.0 / n, u1), _scale(-n1 / (n * n), u0))
    h2 = _add(
        _scale(1.0 / n, u2),
        _scale(-2.0 * n1 / (n * n), u1),
        _scale(-n2 / (n * n) + 2.0 * n1 * n1 / (n * n * n), u0),
    )
    return h0, h1, h2


def _quaternion_jet(q, w, alpha):
    """q, q' = 1/2 (0, w) q, q'' = 1/2 ((0, alpha) q + (0, w) q')."""
    q = tuple(q)
    q1 = _scale(0.5, _qmul(_pure(w), q))
    q2 = _scale(0.5, _add(_qmul(_pure(alpha), q), _qmul(_pure(w), q1)))
    return q, q1, q2


def _rates_of(jet):
    """(w, alpha) of a unit-quaternion jet: vec(2 q' q*), vec(2 q'' q*)."""
    q0, q1, q2 = jet
    q0c = _conj(q0)
    w = _scale(2.0, _vec(_qmul(q1, q0c)))
    # d/dt (2 q' q*) = 2 q'' q* + 2 q' q'*, and q' q'* = |q'|^2 is real.
    alpha = _scale(2.0, _vec(_qmul(q2, q0c)))
    return w, alpha


def _rotate_jet(q, v):
    """The jet of R(q) v = q (0, v) q* for a quaternion jet q, vector jet v."""
    pure = tuple(_pure(x) for x in v)
    return tuple(_vec(x) for x in _jet_mul(_jet_mul(q, pure), _jet_conj(q)))


def _short_way(jet):
    return _jet_neg(jet) if jet[0][0] < 0.0 else jet


@dataclass(frozen=True)
class PoseMotion:
    """A pose with its spatial velocity and acceleration.

    Attributes:
        p: (3,) position [m].
        q: (4,) unit quaternion (w, x, y, z).
        V: (6,) [w; v], v = dp/dt, dq/dt = 1/2 (0, w) * q [rad/s, m/s].
        A: (6,) [alpha; a], the time derivatives of V.
    """

    p: tuple
    q: tuple
    V: tuple = (0.0,) * 6
    A: tuple = (0.0,) * 6

    def jets(self):
        """(position jet, quaternion jet)."""
        p = (tuple(self.p), tuple(self.V[3:6]), tuple(self.A[3:6]))
        return p, _quaternion_jet(self.q, self.V[0:3], self.A[0:3])

    @classmethod
    def from_jets(cls, p, q) -> PoseMotion:
        w, alpha = _rates_of(q)
        return cls(
            p=tuple(p[0]),
            q=tuple(q[0]),
            V=(*w, *p[1]),
            A=(*alpha, *p[2]),
        )


def _as_motion(value) -> PoseMotion:
    if isinstance(value, PoseMotion):
        return value
    p, q = value
    return PoseMotion(p=tuple(map(float, p)), q=tuple(map(float, q)))


def absolute_relative_motion(arm_1, arm_2) -> tuple[PoseMotion, PoseMotion]:
    """The absolute and relative pose (with V, A) of two tool frames.

    Args:
        arm_1, arm_2: :class:`PoseMotion` of tool frames 1 and 2 in W, or
            (p, q) pairs (then at rest).

    Returns:
        (absolute, relative): the absolute frame A in W, and X_12 with
        V_r, A_r in frame-1 coordinates (module docstring).  q_r has w >= 0
        (the sign of q_W2 is chosen so), q_A the nearer midpoint.
    """
    p1, q1 = _as_motion(arm_1).jets()
    p2, q2 = _as_motion(arm_2).jets()
    q1c = _jet_conj(q1)
    q_r = _jet_mul(q1c, q2)
    q_r = _short_way(q_r)
    q_a = _jet_mul(q1, _jet_sqrt(q_r))
    p_a = tuple(_scale(0.5, _add(a, b)) for a, b in zip(p1, p2))
    difference = tuple(_add(b, _scale(-1.0, a)) for a, b in zip(p1, p2))
    p_r = _rotate_jet(q1c, difference)
    return PoseMotion.from_jets(p_a, q_a), PoseMotion.from_jets(p_r, q_r)


def arm_motion(absolute, relative) -> tuple[PoseMotion, PoseMotion]:
    """The inverse map: each tool frame's pose, V and A in W.

    Args:
        absolute: :class:`PoseMotion` of A in W (or a (p, q) pair).
        relative: :class:`PoseMotion` of X_12, V_r and A_r in frame 1.

    Returns:
        (arm_1, arm_2).  A relative quaternion with w < 0 is the same
        rotation as its negation and is used the short way.
    """
    p_a, q_a = _as_motion(absolute).jets()
    p_r, q_r = _as_motion(relative).jets()
    q_h = _jet_sqrt(_short_way(q_r))
    q1 = _jet_mul(q_a, _jet_conj(q_h))
    q2 = _jet_mul(q_a, q_h)
    half = _rotate_jet(q1, p_r)
    p1 = tuple(_add(a, _scale(-0.5, h)) for a, h in zip(p_a, half))
    p2 = tuple(_add(a, _scale(0.5, h)) for a, h in zip(p_a, half))
    return PoseMotion.from_jets(p1, q1), PoseMotion.from_jets(p2, q2)


def absolute_relative_poses(p_W1, q_W1, p_W2, q_W2):
    """(p_A, q_A, p_r, q_r) of two tool poses (module docstring), as arrays."""
    absolute, relative = absolute_relative_motion((p_W1, q_W1), (p_W2, q_W2))
    return (
        np.array(absolute.p),
        np.array(absolute.q),
        np.array(relative.p),
        np.array(relative.q),
    )


def arm_poses(p_A, q_A, p_r, q_r):
    """(p_W1, q_W1, p_W2, q_W2) from the absolute and relative pose, as arrays."""
    arm_1, arm_2 = arm_motion((p_A, q_A), (p_r, q_r))
    return np.array(arm_1.p), np.array(arm_1.q), np.array(arm_2.p), np.array(arm_2.q)


def relative_error(relative_desired: PoseMotion, relative: PoseMotion):
    """[rotation vector; position] error (6,) of X_12 in frame 1, and its rate.

    The rotation vector is 2 log(q_r,d * conj(q_r)) the short way (eq 6),
    the position p_r,d - p_r; the rate is V_r,d - V_r.
    """
    dq = _qmul(relative_desired.q, _conj(relative.q))
    if dq[0] < 0.0:
        dq = _scale(-1.0, dq)
    norm = math.sqrt(dq[1] * dq[1] + dq[2] * dq[2] + dq[3] * dq[3])
    scale = 2.0 if norm < 1e-12 else 2.0 * math.atan2(norm, dq[0]) / norm
    e = np.array(
        (
            *_scale(scale, _vec(dq)),
            *(a - b for a, b in zip(relative_desired.p, relative.p)),
        )
    )
    return e, np.asarray(relative_desired.V) - np.asarray(relative.V)


def relative_wrench_pair(q_W1, p_W1, p_W2, wrench_r):
    """The arm wrenches that realise a relative wrench; their sum is zero.

    ``wrench_r`` = [m_r; f_r] (6,) is conjugate to V_r (frame-1
    coordinates).  By virtual work with w_r = R_W1^T (w_W2 - w_W1) and
    dp_r/dt = R_W1^T (v_W2 - v_W1 - w_W1 x (p_W2 - p_W1)), tool 2 gets
    [m; f] = R_W1 [m_r; f_r] and tool 1 gets [-m - (p_W2 - p_W1) x f; -f],
    both about the tool origins, in W: an internal wrench, zero in sum about
    any point, so it leaves the absolute coordinates alone.

    Returns:
        (wrench_W1, wrench_W2), each (6,) [torque; force].
    """
    R = _rotation_matrix(q_W1)
    m = R @ np.asarray(wrench_r[:3], dtype=float)
    f = R @ np.asarray(wrench_r[3:], dtype=float)
    lever = np.asarray(p_W2, dtype=float) - np.asarray(p_W1, dtype=float)
    wrench_1 = np.concatenate((-m - np.cross(lever, f), -f))
    return wrench_1, np.concatenate((m, f))


def _rotation_matrix(q):
    w, x, y, z = q
    return np.array(
        (
            (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
        )
    )


def _unit(q):
    norm = math.sqrt(_dot(q, q))
    return tuple(x / norm for x in q) if norm > 0.0 else None


# ------------------------------------------------------------------ systems
_ARM_PORTS = (("p_W{}", 3), ("quaternion_W{}", 4), ("V_W{}", 6))
_COOPERATIVE_PORTS = (
    ("p_WA", 3),
    ("quaternion_WA", 4),
    ("V_WA", 6),
    ("A_WA", 6),
    ("p_r", 3),
    ("quaternion_r", 4),
    ("V_r", 6),
    ("A_r", 6),
)


def _finite(values) -> bool:
    return all(math.isfinite(x) for v in values for x in v)


class AbsoluteRelativePose(LeafSystem):
    """The measured tool frames -> absolute and relative pose and velocity.

    .. pydrake_system::

        name: AbsoluteRelativePose
        input_ports:
        - p_W1
        - quaternion_W1
        - V_W1
        - p_W2
        - quaternion_W2
        - V_W2
        output_ports:
        - p_WA
        - quaternion_WA
        - V_WA
        - p_r
        - quaternion_r
        - V_r

    Ports:
        p_Wi, quaternion_Wi, V_Wi: tool frame i's pose and [w; v] in W.
        p_WA, quaternion_WA, V_WA: the absolute frame (module docstring).
        p_r, quaternion_r, V_r: X_12 and its rates in frame 1.

    A non-finite or zero quaternion input gives NaN outputs: the
    RefinementStack's input checks then hold the policy (nu = 0, d = 0).
    Quaternion inputs are normalised.
    """

    def __init__(self):
        super().__init__()
        self._inputs = [
            self.DeclareVectorInputPort(name.format(i), size)
            for i in (1, 2)
            for name, size in _ARM_PORTS
        ]
        self._motion = self.DeclareCacheEntry(
            "motion",
            ValueProducer(
                allocate=AbstractValue.Make(object()).Clone, calc=self._calc_motion
            ),
            {self.all_input_ports_ticket()},
        )
        for name, size, which, field in (
            ("p_WA", 3, 0, "p"),
            ("quaternion_WA", 4, 0, "q"),
            ("V_WA", 6, 0, "V"),
            ("p_r", 3, 1, "p"),
            ("quaternion_r", 4, 1, "q"),
            ("V_r", 6, 1, "V"),
        ):
            self.DeclareVectorOutputPort(
                name,
                size,
                _motion_calc(self._motion, which, field, size),
                prerequisites_of_calc={self._motion.ticket()},
            )

    def _calc_motion(self, context, value):
        values = [port.Eval(context).tolist() for port in self._inputs]
        q1, q2 = _unit(values[1]), _unit(values[4])
        if q1 is None or q2 is None or not _finite(values):
            value.set_value(None)
            return
        arm_1 = PoseMotion(p=values[0], q=q1, V=values[2])
        arm_2 = PoseMotion(p=values[3], q=q2, V=values[5])
        absolute, relative = absolute_relative_motion(arm_1, arm_2)
        value.set_value((absolute, relative))


class ArmDesiredMotion(LeafSystem):
    """Absolute and relative desired motion -> each arm's desired motion.

    .. pydrake_system::

        name: ArmDesiredMotion
        input_ports:
        - p_WA
        - quaternion_WA
        - V_WA
        - A_WA
        - p_r
        - quaternion_r
        - V_r
        - A_r
        output_ports:
        - p_WD1
        - quaternion_WD1
        - V_WD1
        - A_WD1
        - p_WD2
        - quaternion_WD2
        - V_WD2
        - A_WD2

    Ports:
        p_WA, quaternion_WA, V_WA, A_WA: the absolute desired pose (the
            RefinementStack's p_WD ... A_WD).
        p_r, quaternion_r, V_r, A_r: the relative desired pose X_12 and its
            rates in frame 1 (the relative CDMP's outputs).
        p_WDi ... A_WDi: arm i's desired tool pose, [w; v], [alpha; a] in W,
            the inverse map with its analytic derivatives.

    A non-finite input gives NaN outputs; the FsImpedanceController then
    holds its arm against gravity (its fault rule).
    """

    def __init__(self):
        super().__init__()
        self._inputs = [
            self.DeclareVectorInputPort(name, size) for name, size in _COOPERATIVE_PORTS
        ]
        self._motion = self.DeclareCacheEntry(
            "motion",
            ValueProducer(
                allocate=AbstractValue.Make(object()).Clone, calc=self._calc_motion
            ),
            {self.all_input_ports_ticket()},
        )
        for which in (0, 1):
            for name, size, field in (
                ("p_WD{}", 3, "p"),
                ("quaternion_WD{}", 4, "q"),
                ("V_WD{}", 6, "V"),
                ("A_WD{}", 6, "A"),
            ):
                self.DeclareVectorOutputPort(
                    name.format(which + 1),
                    size,
                    _motion_calc(self._motion, which, field, size),
                    prerequisites_of_calc={self._motion.ticket()},
                )

    def _calc_motion(self, context, value):
        values = [port.Eval(context).tolist() for port in self._inputs]
        q_a, q_r = _unit(values[1]), _unit(values[5])
        if q_a is None or q_r is None or not _finite(values):
            value.set_value(None)
            return
        absolute = PoseMotion(p=values[0], q=q_a, V=values[2], A=values[3])
        relative = PoseMotion(p=values[4], q=q_r, V=values[6], A=values[7])
        value.set_value(arm_motion(absolute, relative))


def _motion_calc(cache_entry, which, field, size):
    def calc(context, output):
        motions = cache_entry.Eval(context)
        if motions is None:
            output.SetFromVector(np.full(size, np.nan))
            return
        output.SetFromVector(getattr(motions[which], field))

    return calc


@dataclass(frozen=True)
class RelativeImpedanceGains:
    """Stiffness and damping of the relative coordinates, isotropic.

    Attributes:
        translational_stiffness: K_r on p_r [N/m].
        rotational_stiffness: on the relative rotation vector [N m/rad],
            one number or three about the axes of tool frame 1 (a round
            pole needs no stiffness about its own axis, where the tools'
            inertia is smallest).
        damping: (6, 6) D_r on [w_r; dp_r/dt] in W [N m s/rad, N s/m], or
            None for critical damping of unit inertia (2 sqrt(K)); use
            :func:`critical_relative_damping` for the arms' inertia.
    """

    translational_stiffness: float = 5e4
    rotational_stiffness: float | tuple = 500.0
    damping: np.ndarray | None = None

    def __post_init__(self):
        positive_finite("translational_stiffness", self.translational_stiffness)
        rotational = np.broadcast_to(
            np.asarray(self.rotational_stiffness, dtype=float), (3,)
        )
        for value in rotational:
            positive_finite("rotational_stiffness", value)
        object.__setattr__(self, "rotational_stiffness", tuple(rotational.tolist()))
        if self.damping is not None:
            damping = as_array("damping", self.damping, (6, 6))
            if not np.allclose(damping, damping.T):
                raise ValueError("damping must be symmetric")
            object.__setattr__(self, "damping", damping)

    def stiffness_matrix(self, R_W1=None) -> np.ndarray:
        """K_r (6, 6) in frame 1, or in W if the orientation R_W1 is given."""
        K = np.diag([*self.rotational_stiffness] + [self.translational_stiffness] * 3)
        if R_W1 is not None:
            R = np.asarray(R_W1, dtype=float)
            K[:3, :3] = R @ K[:3, :3] @ R.T
        return K

    def damping_matrix(self) -> np.ndarray:
        if self.damping is not None:
            return self.damping
        return 2.0 * np.sqrt(self.stiffness_matrix())


def critical_relative_damping(Lambda_1, Lambda_2, K) -> np.ndarray:
    """D_r that damps the relative mode of two arms critically.

    The relative coordinates accelerate by (Lambda_1^-1 + Lambda_2^-1) times
    the relative wrench (two task inertias in series, the lever term of
    :func:`relative_wrench_pair` neglected: the tools are centimetres
    apart), so D_r = 2 M_r (M_r^-1 K)^(1/2) with M_r^-1 = Lambda_1^-1 +
    Lambda_2^-1, the FsImpedanceController's rule
    (:func:`~kinrefine.systems.fs_impedance.task_inertia_and_critical_damping`).
    """
    inverse = np.linalg.inv(Lambda_1) + np.linalg.inv(Lambda_2)
    return task_inertia_and_critical_damping(inverse, np.asarray(K, dtype=float))[1]


class RelativeImpedance(LeafSystem):
    """A spring-damper on the relative coordinates, as a wrench on each arm.

    wrench_r = K_r e + D_r edot with e = [2 log(q_r,d conj(q_r)); p_r,d - p_r]
    and edot = V_r,d - V_r (:func:`relative_error`, frame 1), mapped onto
    the arms by :func:`relative_wrench_pair`; K_r acts in frame 1, D_r in
    W.

    .. pydrake_system::

        name: RelativeImpedance
        input_ports:
        - p_W1
        - quaternion_W1
        - V_W1
        - p_W2
        - quaternion_W2
        - V_W2
        - p_r_desired
        - quaternion_r_desired
        - V_r_desired
        output_ports:
        - wrench_W1
        - wrench_W2
        - relative_error

    Ports:
        p_Wi, quaternion_Wi, V_Wi: measured tool frame i in W.
        p_r_desired, quaternion_r_desired, V_r_desired: desired X_12 and its
            rates in frame 1.
        wrench_Wi: (6,) [torque; force] for arm i to apply at its tool
            origin, in W.  The FsImpedanceController adds -J^T F_ext_W, so
            its ``F_ext_W`` port takes the negated wrench.  Zero when an
            input is non-finite.
        relative_error: (6,) e in frame 1 [rad, m] (NaN on a fault).
    """

    def __init__(self, gains: RelativeImpedanceGains):
        super().__init__()
        if not isinstance(gains, RelativeImpedanceGains):
            raise ValueError(
                f"gains must be RelativeImpedanceGains, got {type(gains).__name__}"
            )
        self._gains = gains
        self._K = gains.stiffness_matrix()
        self._D = gains.damping_matrix()
        self._inputs = [
            self.DeclareVectorInputPort(name.format(i), size)
            for i in (1, 2)
            for name, size in _ARM_PORTS
        ]
        self._desired = [
            self.DeclareVectorInputPort(name, size)
            for name, size in (
                ("p_r_desired", 3),
                ("quaternion_r_desired", 4),
                ("V_r_desired", 6),
            )
        ]
        self._result = self.DeclareCacheEntry(
            "wrenches",
            ValueProducer(
                allocate=AbstractValue.Make(object()).Clone, calc=self._calc_result
            ),
            {self.all_input_ports_ticket()},
        )
        for index, name in enumerate(("wrench_W1", "wrench_W2", "relative_error")):
            self.DeclareVectorOutputPort(
                name,
                6,
                _result_calc(self._result, index),
                prerequisites_of_calc={self._result.ticket()},
            )

    @property
    def gains(self) -> RelativeImpedanceGains:
        return self._gains

    def _calc_result(self, context, value):
        values = [port.Eval(context).tolist() for port in self._inputs]
        desired = [port.Eval(context).tolist() for port in self._desired]
        q1, q2, q_d = _unit(values[1]), _unit(values[4]), _unit(desired[1])
        if None in (q1, q2, q_d) or not _finite(values + desired):
            zero = np.zeros(6)
            value.set_value((zero, zero, np.full(6, np.nan)))
            return
        arm_1 = PoseMotion(p=values[0], q=q1, V=values[2])
        arm_2 = PoseMotion(p=values[3], q=q2, V=values[5])
        _, relative = absolute_relative_motion(arm_1, arm_2)
        target = PoseMotion(p=desired[0], q=q_d, V=desired[2])
        e, edot = relative_error(target, relative)
        R = _rotation_matrix(q1)
        # K_r e in frame 1; D_r acts on the rates in W.
        edot_W = np.concatenate((R @ edot[:3], R @ edot[3:]))
        damping = self._D @ edot_W
        wrench_r = self._K @ e + np.concatenate((R.T @ damping[:3], R.T @ damping[3:]))
        wrench_1, wrench_2 = relative_wrench_pair(q1, values[0], values[3], wrench_r)
        value.set_value((wrench_1, wrench_2, e))


def _result_calc(cache_entry, index):
    def calc(context, output):
        output.SetFromVector(cache_entry.Eval(context)[index])

    return calc


__all__ = [
    "AbsoluteRelativePose",
    "ArmDesiredMotion",
    "PoseMotion",
    "RelativeImpedance",
    "RelativeImpedanceGains",
    "absolute_relative_motion",
    "absolute_relative_poses",
    "arm_motion",
    "arm_poses",
    "critical_relative_damping",
    "relative_error",
    "relative_wrench_pair",
]
