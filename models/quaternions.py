"""Unit-quaternion algebra in the paper's convention.

Quaternions are stored as Drake stores them, ``(w, x, y, z)``.  The logarithm
and exponential are the paper's eqs (6)-(7): ``log`` returns *half* the
rotation vector (``arccos`` of the scalar part), so ``2 * quat_log(q)`` is the
rotation vector.  Eq (3) uses ``2 log``, eq (21) uses ``log``; callers keep
that factor visible in their names (``half_rotvec``, ``rotvec``).

Every logarithm of a product takes the short way round the double cover: q and
-q are the same orientation, so :func:`quat_log` flips the sign of a quaternion
whose scalar part is negative before taking the arccos.

The single-quaternion functions work on plain floats (``math``) because they
run inside the 1 kHz loop, where numpy's per-call overhead on 4-vectors
dominates; the ``*_array`` variants are vectorised over (K, 4) arrays for
fitting and analysis.
"""

import math

import numpy as np

# Below this |u| the rotation is treated as zero in log/exp; the first-order
# Taylor terms are exact to double precision there.
SMALL_ANGLE = 1e-12


def quat_multiply(a, b):
    """Hamilton product a * b of two quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        )
    )


def quat_conjugate(q):
    """Conjugate q̄ (the inverse of a unit quaternion)."""
    return np.array((q[0], -q[1], -q[2], -q[3]))


def quat_log(q):
    """Eq (6): half the rotation vector of unit quaternion q, the short way.

    Returns ``arccos(w) u/|u|`` for ``q = (w, u)`` after flipping q to w >= 0,
    so the result has norm at most pi/2.
    """
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    norm_u = math.sqrt(x * x + y * y + z * z)
    if norm_u < SMALL_ANGLE:
        return np.array((x, y, z))
    # atan2 is the well-conditioned form of arccos(w) for unit q.
    scale = math.atan2(norm_u, w) / norm_u
    return np.array((scale * x, scale * y, scale * z))


def quat_exp(r):
    """Eq (7): the unit quaternion exp(r) = (cos|r|, sin|r| r/|r|), |r| < 2 pi."""
    rx, ry, rz = r
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < SMALL_ANGLE:
        return np.array((1.0, rx, ry, rz))
    scale = math.sin(angle) / angle
    return np.array((math.cos(angle), scale * rx, scale * ry, scale * rz))


def quat_multiply_array(a, b):
    """Row-wise Hamilton product of (K, 4) arrays (or one 4-vector and (K, 4))."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        axis=-1,
    )


def quat_conjugate_array(q):
    """Row-wise conjugate of a (K, 4) array."""
    q = np.asarray(q, dtype=float)
    return q * np.array((1.0, -1.0, -1.0, -1.0))


def quat_log_array(q):
    """Row-wise eq (6), the short way: (K, 4) -> (K, 3) half rotation vectors."""
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., :1] < 0.0, -q, q)
    u = q[..., 1:]
    norm_u = np.linalg.norm(u, axis=-1, keepdims=True)
    angle = np.arctan2(norm_u, q[..., :1])
    safe = np.where(norm_u < SMALL_ANGLE, 1.0, norm_u)
    scale = np.where(norm_u < SMALL_ANGLE, 1.0, angle / safe)
    return scale * u


def quat_exp_array(r):
    """Row-wise eq (7): (K, 3) -> (K, 4) unit quaternions."""
    r = np.asarray(r, dtype=float)
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    safe = np.where(angle < SMALL_ANGLE, 1.0, angle)
    scale = np.where(angle < SMALL_ANGLE, 1.0, np.sin(angle) / safe)
    return np.concatenate((np.cos(angle), scale * r), axis=-1)


def make_sign_continuous(q):
    """Flip samples of a (K, 4) quaternion sequence so neighbours agree in sign.

    q and -q are the same orientation, but a recorded sequence that jumps
    between them has a discontinuous derivative.  The first sample keeps its
    sign; each later one takes the sign closest to its predecessor.
    """
    q = np.array(q, dtype=float, copy=True)
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    # Parity of the flips seen so far: sample k is negated when an odd number
    # of sign changes lies between it and sample 0.
    flips = np.concatenate(([False], np.logical_xor.accumulate(dots < 0.0)))
    q[flips] *= -1.0
    return q


def rotation_angle_between(q_a, q_b):
    """Row-wise angle (rad) of the rotation taking q_b to q_a, in [0, pi]."""
    relative = quat_multiply_array(q_a, quat_conjugate_array(q_b))
    return 2.0 * np.linalg.norm(quat_log_array(relative), axis=-1)


def quat_log_relative(a, b):
    """log(a * conj(b)) (eq 6), the short way, on plain floats: 3 floats.

    Half the rotation vector taking orientation b to a (eq 21 with a = q,
    b = q_d; half of eq 3's term with a = g_o, b = q).  Written out on floats
    for the 1 kHz loop; atan2 is the well-conditioned form of arccos(w).
    """
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    rw = aw * bw + ax * bx + ay * by + az * bz
    rx = -aw * bx + ax * bw - ay * bz + az * by
    ry = -aw * by + ax * bz + ay * bw - az * bx
    rz = -aw * bz - ax * by + ay * bx + az * bw
    if rw < 0.0:
        rw, rx, ry, rz = -rw, -rx, -ry, -rz
    norm_r = math.sqrt(rx * rx + ry * ry + rz * rz)
    if norm_r < SMALL_ANGLE:
        return rx, ry, rz
    scale = math.atan2(norm_r, rw) / norm_r
    return scale * rx, scale * ry, scale * rz
