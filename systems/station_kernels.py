"""The per-tick arithmetic of the robot station's systems, written once.

A robot station (``panda-pih``, ``panda-grinding``, ``ur10-assembly``) runs,
at every 1 kHz tick, the
:class:`~kinrefine.systems.fs_impedance.FsImpedanceController` (its float
path), the :class:`~kinrefine.systems.human_operator.HumanOperator`, the
:class:`~kinrefine.systems.ft_sensor.WristForceTorqueSensor` and the
:class:`~kinrefine.systems.autonomous_drive.AutonomousDrive` beside the
compiled learning stack.  Their arithmetic is here, once, as
``@njit_cached`` functions on floats and flat arrays in numba's subset:
``backend="numba"`` runs them compiled, ``backend="python"`` runs the same
source interpreted (:func:`~kinrefine.systems.jit.interpreted`, the
module executed again with the decorator as the identity): the reference
the tests compare the compiled code with.  One switch picks the backend
(:mod:`kinrefine.systems.station_backend`).  The plant calls, the noise
generators and every AutoDiffXd path stay in the systems' modules.

Compiled and interpreted runs agree to the last bit but for numba's
``eigh`` (LAPACK dsyevd, in :func:`impedance_law`) against numpy's, and
transcendental functions where LLVM's and the C library's differ: the
tests' tolerances say where.  Compiled without ``fastmath`` (no
reassociation, no FMA contraction).
"""

from __future__ import annotations

import math
import time

import numpy as np

from kinrefine.systems.jit import njit_cached
from kinrefine.systems.stack_kernel import quat_log_relative


# ------------------------------------------------------------ helpers
@njit_cached
def all_finite(a):
    """Every entry of the 1-D array ``a`` is finite."""
    for i in range(a.shape[0]):
        if not math.isfinite(a[i]):
            return False
    return True


@njit_cached
def task_inertia(M, J, v, Lambda_inv, V_WE):
    """Lambda^-1 = J M^-1 J^T and V_WE = J v (FsImpedanceController).

    M^-1 J^T by a Cholesky factorisation of M (symmetric positive definite)
    and two triangular solves, as LAPACK's dposv in the Python path.
    Returns False (Lambda^-1 left NaN) if M is not positive definite.
    """
    n = M.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            Lambda_inv[:, :] = np.nan
            for r in range(6):
                V_WE[r] = 0.0
                for c in range(n):
                    V_WE[r] += J[r, c] * v[c]
            return False
        d = math.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
    # X = M^-1 J^T column by column: L y = J^T[:, r], L^T x = y.
    X = np.empty((n, 6))
    for r in range(6):
        for i in range(n):
            s = J[r, i]
            for k in range(i):
                s -= L[i, k] * X[k, r]
            X[i, r] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = X[i, r]
            for k in range(i + 1, n):
                s -= L[k, i] * X[k, r]
            X[i, r] = s / L[i, i]
    for r in range(6):
        for c in range(6):
            s = 0.0
            for k in range(n):
                s += J[r, k] * X[k, c]
            Lambda_inv[r, c] = s
        s = 0.0
        for k in range(n):
            s += J[r, k] * v[k]
        V_WE[r] = s
    return True


LAW_REFERENCE = -1
""":func:`impedance_law`'s code: the stiffness has a zero, take the
reference law (``impedance_torque``) in Python."""


@njit_cached
def _saturate(tau, lower, upper, out):
    count = 0
    for i in range(tau.shape[0]):
        value = min(max(tau[i], lower[i]), upper[i])
        out[i] = value
        if value != tau[i]:
            count += 1
    return count


@njit_cached
def hold_torque(tau_g, lower, upper, tau_unsaturated, tau):
    """The safe hold -tau_g and its saturation; returns the number clipped."""
    for i in range(tau_g.shape[0]):
        tau_unsaturated[i] = -tau_g[i]
    return _saturate(tau_unsaturated, lower, upper, tau)


@njit_cached
def impedance_law(
    tau_g,
    M,
    Cv,
    v,
    J,
    Jdot_v,
    p_WE,
    q_WE,
    V_WE,
    Lambda_inv,
    p_WD,
    q_WD_raw,
    V_WD,
    A_WD,
    R_WF,
    F_ext_W,
    has_F,
    stiffness,
    null_space_damping,
    lower,
    upper,
    tau_unsaturated,
    tau,
):
    """One tick of FsImpedanceController._torques_from_inputs on floats.

    The input checks, the quaternion normalisation, eq (29) with eqs
    (30)-(32) in eigen-coordinates, the fault hold and the saturation.

    With Q = blockdiag(R_WF, R_WF) and Sigma = diag(sqrt(k')) in Drake's
    [w; v] order, F = Q Sigma gives K = F F^T.  The eigendecomposition
    F^T Lambda^-1 F = V diag(s) V^T and B = F V then give, exactly,

        Lambda = B diag(1 / s) B^T,    D = 2 B diag(1 / sqrt(s)) B^T,

    since Lambda^-1 = F^-T V diag(s) V^T F^-1, and
    Lambda^-1 B diag(1 / sqrt(s)) B^T = F^-T V diag(sqrt(s)) V^T F^T has
    positive eigenvalues and squares to Lambda^-1 K: it is the principal
    square root, so D = 2 Lambda (Lambda^-1 K)^(1/2).  Also K = B B^T, so
    the task wrench is B applied to diagonally weighted B^T products, and
    the null-space term joins the task term:
    J^T Lambda (A_WD - Jdot v + K_n V_WE) - K_n M v.  The same torques as
    :func:`~kinrefine.systems.fs_impedance.impedance_torque` (term by
    term, any scalar) to round-off, for a positive stiffness.
    R_WF is the (9,) input (columns stacked).  Fills ``tau_unsaturated``
    and ``tau`` (velocity order) and returns the number clipped, or
    :data:`LAW_REFERENCE` (nothing filled) for a stiffness with a zero
    whose Lambda^-1 looks singular, which the Python reference handles.
    """
    n = tau_g.shape[0]
    finite = (
        all_finite(p_WD)
        and all_finite(q_WD_raw)
        and all_finite(V_WD)
        and all_finite(A_WD)
        and all_finite(R_WF)
        and (not has_F or all_finite(F_ext_W))
    )
    norm = 0.0
    if finite:
        for i in range(4):
            norm += q_WD_raw[i] * q_WD_raw[i]
        norm = math.sqrt(norm)
    if not (finite and norm > 0.0):
        return hold_torque(tau_g, lower, upper, tau_unsaturated, tau)
    # F = blockdiag(R_WF, R_WF) diag(sqrt(k')), k' in Drake's [w; v] order
    # (K_q' then K_p').
    F = np.zeros((6, 6))
    for j in range(6):
        root = math.sqrt(stiffness[(j + 3) % 6])
        block = 3 * (j // 3)
        for i in range(3):
            F[block + i, j] = R_WF[i + 3 * (j % 3)] * root
    # S = F^T Lambda^-1 F.
    G = np.empty((6, 6))
    for i in range(6):
        for j in range(6):
            s = 0.0
            for k in range(6):
                s += Lambda_inv[i, k] * F[k, j]
            G[i, j] = s
    S = np.empty((6, 6))
    for i in range(6):
        for j in range(6):
            s = 0.0
            for k in range(6):
                s += F[k, i] * G[k, j]
            S[i, j] = s
    singular = not all_finite(S.ravel())
    if not singular:
        # eigh reads the lower triangle.
        s_values, V = np.linalg.eigh(S)
        # Lambda^-1 is singular (no task to control) when its
        # stiffness-weighted form has a condition number above 1e12 (or a
        # non-positive eigenvalue): beyond it the task torques are
        # round-off.  With the Panda gains it is 1.2e2 at home; at the
        # stretched pose (q = 0) the smallest eigenvalue is -1e-13, an exact
        # zero plus round-off.
        singular = not s_values[0] > s_values[5] / 1e12
    if singular:
        for i in range(6):
            if not stiffness[i] > 0.0:
                return LAW_REFERENCE
        return hold_torque(tau_g, lower, upper, tau_unsaturated, tau)
    B = np.empty((6, 6))
    for i in range(6):
        for j in range(6):
            s = 0.0
            for k in range(6):
                s += F[i, k] * V[k, j]
            B[i, j] = s
    dw, dx, dy, dz = (
        q_WD_raw[0] / norm,
        q_WD_raw[1] / norm,
        q_WD_raw[2] / norm,
        q_WD_raw[3] / norm,
    )
    e = np.empty(6)
    e[0], e[1], e[2] = rotation_vector_error(
        dw, dx, dy, dz, q_WE[0], q_WE[1], q_WE[2], q_WE[3]
    )
    for i in range(3):
        e[3 + i] = p_WD[i] - p_WE[i]
    modal = np.empty(6)
    for j in range(6):
        acceleration = 0.0
        velocity = 0.0
        error = 0.0
        for k in range(6):
            a_k = A_WD[k] - Jdot_v[k] + null_space_damping * V_WE[k]
            acceleration += a_k * B[k, j]
            velocity += (V_WD[k] - V_WE[k]) * B[k, j]
            error += e[k] * B[k, j]
        inv_s = 1.0 / s_values[j]
        modal[j] = acceleration * inv_s + velocity * (2.0 * math.sqrt(inv_s)) + error
    wrench = np.empty(6)
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += B[i, j] * modal[j]
        if has_F:
            s -= F_ext_W[i]
        wrench[i] = s
    for i in range(n):
        s = 0.0
        for k in range(6):
            s += J[k, i] * wrench[k]
        m = 0.0
        for k in range(n):
            m += M[i, k] * v[k]
        tau_unsaturated[i] = s - null_space_damping * m + (Cv[i] - tau_g[i])
    if not all_finite(tau_unsaturated):
        return hold_torque(tau_g, lower, upper, tau_unsaturated, tau)
    return _saturate(tau_unsaturated, lower, upper, tau)


@njit_cached
def rotation_vector_error(dw, dx, dy, dz, ew, ex, ey, ez):
    """:func:`kinrefine.systems.fs_impedance.rotation_vector_error`, floats:
    2 log(q_WD conj(q_WE)) (doubling is exact, so this is bit for bit the
    reference's formula)."""
    x, y, z = quat_log_relative(dw, dx, dy, dz, ew, ex, ey, ez)
    return 2.0 * x, 2.0 * y, 2.0 * z


# ------------------------------------------------------- human operator
# Operator state offsets (OperatorStateIndex).
_SIGMA, _RATE, _LEG, _DIRECTION, _PAUSE, _WAITED, _TICK = 0, 1, 2, 3, 4, 5, 6
_OBSERVED, _LAST_INPUT, _HEAD, _NOISE, _CORRECTION, _DWELLED, _RING = (
    7,
    8,
    9,
    10,
    16,
    22,
    23,
)

# operator_parameters
(
    OP_K,
    OP_D,
    OP_K_R,
    OP_D_R,
    OP_PUSH_GAIN,
    OP_DWELL_PUSH,
    OP_ANTICIPATE,
    OP_CORRECTION_ON,
    OP_RATE_P,
    OP_RATE_R,
    OP_LEAK,
    OP_MAX_FORCE,
    OP_MAX_TORQUE,
    OP_FELT_TOLERANCE,
    OP_TIME_STEP,
    OP_TOLERANCE,
    OP_PATIENCE,
    OP_MAX_LEAD,
    OP_DELAY_TICKS,
    OP_PAUSE_TICKS,
    OP_NOISE_ON,
    OP_NOISE_DECAY,
) = range(22)
OPERATOR_PARAMETER_SIZE = 22
# Offset of the six noise drives after the scalars above.
OP_NOISE_DRIVE = OPERATOR_PARAMETER_SIZE


@njit_cached
def target_evaluate(knots, p, q, dp, half_r, omega, sigma):
    """TargetPath._evaluate: p (3), q (4), dp/dsigma (3), omega (3), 13 floats."""
    k = knots.shape[0]
    inside = 0.0 <= sigma <= 1.0
    sigma = min(max(sigma, 0.0), 1.0)
    i = min(np.searchsorted(knots, sigma, side="right") - 1, k - 2)
    along = sigma - knots[i]
    u = along / (knots[i + 1] - knots[i])
    vx, vy, vz = dp[i, 0], dp[i, 1], dp[i, 2]
    out = np.empty(13)
    if sigma == 1.0:
        for j in range(3):
            out[j] = p[k - 1, j]
        for j in range(4):
            out[3 + j] = q[k - 1, j]
        if inside:
            out[7], out[8], out[9] = vx, vy, vz
            for j in range(3):
                out[10 + j] = omega[i, j]
        else:
            out[7:13] = 0.0
        return out
    px, py, pz = p[i, 0], p[i, 1], p[i, 2]
    rx, ry, rz = half_r[i, 0], half_r[i, 1], half_r[i, 2]
    qw, qx, qy, qz = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
    angle = u * math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < 1e-12:
        ew, scale = 1.0, u
    else:
        ew, scale = math.cos(angle), u * math.sin(angle) / angle
    ex, ey, ez = scale * rx, scale * ry, scale * rz
    out[3] = ew * qw - ex * qx - ey * qy - ez * qz
    out[4] = ew * qx + ex * qw + ey * qz - ez * qy
    out[5] = ew * qy - ex * qz + ey * qw + ez * qx
    out[6] = ew * qz + ex * qy - ey * qx + ez * qw
    out[0] = px + along * vx
    out[1] = py + along * vy
    out[2] = pz + along * vz
    if inside:
        out[7], out[8], out[9] = vx, vy, vz
        for j in range(3):
            out[10 + j] = omega[i, j]
    else:
        out[7:13] = 0.0
    return out


@njit_cached
def operator_tangent(t_p, has_t_p, felt_tolerance, chord_knots, chords, sigma):
    """HumanOperator._tangent: the felt t_p if usable, else the chord."""
    if has_t_p:
        tx, ty, tz = t_p[0], t_p[1], t_p[2]
        norm = math.sqrt(tx * tx + ty * ty + tz * tz)
        if math.isfinite(norm) and abs(norm - 1.0) < felt_tolerance:
            return tx / norm, ty / norm, tz / norm
    k = min(
        max(np.searchsorted(chord_knots, sigma, side="right") - 1, 0),
        chord_knots.shape[0] - 2,
    )
    return chords[k, 0], chords[k, 1], chords[k, 2]


@njit_cached
def operator_wrenches(
    x,
    p_WT,
    q_WT,
    V_WT,
    t_p,
    has_t_p,
    params,
    knots,
    p,
    q,
    dp,
    half_r,
    omega,
    chord_knots,
    chords,
    out,
):
    """HumanOperator._calc_wrenches: [M_W; F_W; M_T; F_T] (12,) into ``out``."""
    finite = all_finite(p_WT) and all_finite(q_WT) and all_finite(V_WT)
    qw, qx, qy, qz = q_WT[0], q_WT[1], q_WT[2], q_WT[3]
    norm_q = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if x[_LEG] < 0.0 or not finite or not norm_q > 1e-12:
        out[:] = 0.0
        return
    qw, qx, qy, qz = qw / norm_q, qx / norm_q, qy / norm_q, qz / norm_q
    rate = x[_RATE]
    anchor = x[_LAST_INPUT] if params[OP_ANTICIPATE] > 0.0 else x[_OBSERVED]
    hand = target_evaluate(knots, p, q, dp, half_r, omega, anchor)
    # _spring_damper on (hand with rates times the hand's rate, tool).
    k, d, k_r, d_r = params[OP_K], params[OP_D], params[OP_K_R], params[OP_D_R]
    rx, ry, rz = quat_log_relative(hand[3], hand[4], hand[5], hand[6], qw, qx, qy, qz)
    k_r2 = 2.0 * k_r
    w = np.empty(6)
    w[0] = k_r2 * rx + d_r * (rate * hand[10] - V_WT[0])
    w[1] = k_r2 * ry + d_r * (rate * hand[11] - V_WT[1])
    w[2] = k_r2 * rz + d_r * (rate * hand[12] - V_WT[2])
    w[3] = k * (hand[0] - p_WT[0]) + d * (rate * hand[7] - V_WT[3])
    w[4] = k * (hand[1] - p_WT[1]) + d * (rate * hand[8] - V_WT[4])
    w[5] = k * (hand[2] - p_WT[2]) + d * (rate * hand[9] - V_WT[5])
    tx, ty, tz = operator_tangent(
        t_p, has_t_p, params[OP_FELT_TOLERANCE], chord_knots, chords, anchor
    )
    along = w[3] * tx + w[4] * ty + w[5] * tz
    push = params[OP_PUSH_GAIN] * (x[_SIGMA] - anchor) - along
    if x[_DWELLED] > 0.0:
        push += params[OP_DWELL_PUSH] * x[_DIRECTION]
    w[3] += push * tx
    w[4] += push * ty
    w[5] += push * tz
    for i in range(6):
        w[i] = w[i] + x[_NOISE + i]
    if params[OP_CORRECTION_ON] > 0.0:
        c0, c1, c2 = x[_CORRECTION], x[_CORRECTION + 1], x[_CORRECTION + 2]
        c3, c4, c5 = x[_CORRECTION + 3], x[_CORRECTION + 4], x[_CORRECTION + 5]
        along_c = c3 * tx + c4 * ty + c5 * tz
        c3 -= along_c * tx
        c4 -= along_c * ty
        c5 -= along_c * tz
        w[0] = w[0] + c0
        w[1] = w[1] + c1
        w[2] = w[2] + c2
        w[3] = w[3] + c3
        w[4] = w[4] + c4
        w[5] = w[5] + c5
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    r00, r01, r02 = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
    r10, r11, r12 = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
    r20, r21, r22 = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
    for i in range(6):
        out[i] = w[i]
    for j in range(2):
        a, b, c = w[3 * j], w[3 * j + 1], w[3 * j + 2]
        out[6 + 3 * j] = r00 * a + r10 * b + r20 * c
        out[7 + 3 * j] = r01 * a + r11 * b + r21 * c
        out[8 + 3 * j] = r02 * a + r12 * b + r22 * c


@njit_cached
def _bounded(a, b, c, bound):
    norm = math.sqrt(a * a + b * b + c * c)
    if norm > bound:
        scale = bound / norm
        return scale * a, scale * b, scale * c
    return a, b, c


@njit_cached
def _direction(sigma, to):
    if to > sigma:
        return 1.0
    if to < sigma:
        return -1.0
    return 0.0


@njit_cached
def _piecewise_linear(knots, values, start, count, x):
    if x <= knots[start]:
        return values[start]
    if x >= knots[start + count - 1]:
        return values[start + count - 1]
    i = start + np.searchsorted(knots[start : start + count], x, side="right") - 1
    u = (x - knots[i]) / (knots[i + 1] - knots[i])
    return values[i] + u * (values[i + 1] - values[i])


@njit_cached
def operator_update(
    x,
    robot,
    white,
    p_WT,
    q_WT,
    t_p,
    has_t_p,
    params,
    knots,
    p,
    q,
    dp,
    half_r,
    omega,
    chord_knots,
    chords,
    legs,
    profile_knots,
    profile_values,
):
    """HumanOperator._update on the state ``x`` (a copy, updated in place).

    ``robot``: the progress input; ``white``: the tick's six white variates
    (unused without noise); ``p_WT``, ``q_WT``, ``t_p``: the tool inputs
    (read with the visual correction only).  ``legs`` rows: to, speed,
    dwell, profile start, profile length (0: no profile) into
    ``profile_knots`` and ``profile_values``.
    """
    if not math.isfinite(robot):
        robot = x[_LAST_INPUT]
    x[_LAST_INPUT] = robot
    ticks = int(params[OP_DELAY_TICKS])
    if ticks > 0:
        head = int(x[_HEAD])
        observed = x[_RING + head]
        x[_RING + head] = robot
        x[_HEAD] = (head + 1) % ticks
    else:
        observed = robot
    x[_OBSERVED] = observed
    tick = int(x[_TICK])
    if params[OP_NOISE_ON] > 0.0:
        decay = params[OP_NOISE_DECAY]
        for i in range(6):
            x[_NOISE + i] = (
                decay * x[_NOISE + i] + params[OP_NOISE_DRIVE + i] * white[i]
            )
    x[_TICK] = tick + 1
    if params[OP_CORRECTION_ON] > 0.0:
        _integrate_correction(
            x, p_WT, q_WT, t_p, has_t_p, params, knots, p, q, dp, half_r, omega,
            chord_knots, chords,
        )  # fmt: skip
    x[_RATE] = 0.0
    leg = int(x[_LEG])
    num_legs = legs.shape[0]
    pause_ticks = params[OP_PAUSE_TICKS]
    if leg >= 0 and x[_PAUSE] == 0.0:
        to = legs[leg, 0]
        arrived = x[_SIGMA] == to
        reached = abs(observed - to) <= params[OP_TOLERANCE] or (
            arrived and x[_WAITED] >= params[OP_PATIENCE]
        )
        if reached and x[_DWELLED] < legs[leg, 2]:
            x[_DWELLED] += params[OP_TIME_STEP]
            reached = False
        if reached:
            x[_DWELLED] = 0.0
            leg = leg + 1 if leg + 1 < num_legs else -1
            x[_LEG] = leg
            x[_WAITED] = 0.0
            if leg >= 0:
                x[_PAUSE] = pause_ticks
                if pause_ticks == 0:
                    x[_DIRECTION] = _direction(x[_SIGMA], legs[leg, 0])
    if leg >= 0:
        if x[_PAUSE] > 0.0:
            x[_PAUSE] -= 1.0
            if x[_PAUSE] == 0.0:
                x[_DIRECTION] = _direction(x[_SIGMA], legs[leg, 0])
        else:
            # _advance_hand.
            dt = params[OP_TIME_STEP]
            sigma = x[_SIGMA]
            to = legs[leg, 0]
            count = int(legs[leg, 4])
            if count == 0:
                speed = legs[leg, 1]
            else:
                speed = _piecewise_linear(
                    profile_knots, profile_values, int(legs[leg, 3]), count, sigma
                )
            step = speed * dt
            lead = params[OP_MAX_LEAD]
            direction = x[_DIRECTION]
            if direction > 0.0:
                new = max(min(min(sigma + step, to), observed + lead), sigma - step)
            elif direction < 0.0:
                new = min(max(max(sigma - step, to), observed - lead), sigma + step)
            else:
                new = sigma
            x[_WAITED] = x[_WAITED] + dt if new == to else 0.0
            x[_RATE] = (new - sigma) / dt
            x[_SIGMA] = new


@njit_cached
def _integrate_correction(
    x, p_WT, q_WT, t_p, has_t_p, params, knots, p, q, dp, half_r, omega,
    chord_knots, chords,
):  # fmt: skip
    """HumanOperator._integrate_correction, in place on ``x``."""
    if x[_LEG] < 0.0:
        for i in range(6):
            x[_CORRECTION + i] = 0.0
        return
    norm_q = 0.0
    for i in range(4):
        norm_q += q_WT[i] * q_WT[i]
    norm_q = math.sqrt(norm_q)
    if not (all_finite(p_WT) and all_finite(q_WT) and norm_q > 1e-12):
        return
    qw, qx, qy, qz = (
        q_WT[0] / norm_q,
        q_WT[1] / norm_q,
        q_WT[2] / norm_q,
        q_WT[3] / norm_q,
    )
    anchor = x[_LAST_INPUT] if params[OP_ANTICIPATE] > 0.0 else x[_OBSERVED]
    hand = target_evaluate(knots, p, q, dp, half_r, omega, anchor)
    tx, ty, tz = operator_tangent(
        t_p, has_t_p, params[OP_FELT_TOLERANCE], chord_knots, chords, anchor
    )
    ex, ey, ez = hand[0] - p_WT[0], hand[1] - p_WT[1], hand[2] - p_WT[2]
    along = ex * tx + ey * ty + ez * tz
    epx, epy, epz = ex - along * tx, ey - along * ty, ez - along * tz
    lx, ly, lz = quat_log_relative(hand[3], hand[4], hand[5], hand[6], qw, qx, qy, qz)
    erx, ery, erz = 2.0 * lx, 2.0 * ly, 2.0 * lz
    rate_p, rate_r, leak = params[OP_RATE_P], params[OP_RATE_R], params[OP_LEAK]
    dt = params[OP_TIME_STEP]
    c = _CORRECTION
    keep = 1.0 - leak
    t0 = x[c] * keep + dt * rate_r * erx
    t1 = x[c + 1] * keep + dt * rate_r * ery
    t2 = x[c + 2] * keep + dt * rate_r * erz
    f0 = x[c + 3] * keep + dt * rate_p * epx
    f1 = x[c + 4] * keep + dt * rate_p * epy
    f2 = x[c + 5] * keep + dt * rate_p * epz
    x[c], x[c + 1], x[c + 2] = _bounded(t0, t1, t2, params[OP_MAX_TORQUE])
    x[c + 3], x[c + 4], x[c + 5] = _bounded(f0, f1, f2, params[OP_MAX_FORCE])


# ---------------------------------------------------------- F/T sensor
@njit_cached
def sensor_update(
    x, reaction, bias, noise, has_noise, weight_inputs, compensate, alpha
):
    """WristForceTorqueSensor._update on its state ``x`` (a copy, in place).

    ``reaction``: the weld's reaction [tau; f] (6,); ``noise``: the tick's
    six noise values (used if ``has_noise``); ``weight_inputs``: R_WS (9,
    row-major), g_W (3,), p_SCm (3,) and the tool's mass, used if
    ``compensate``.
    """
    count = x[13]
    sample = np.empty(6)
    for i in range(6):
        sample[i] = -reaction[i] + bias[i]
    if has_noise:
        for i in range(6):
            sample[i] = sample[i] + noise[i]
    weight = np.zeros(6)
    if compensate:
        # f_S = R_WS^T (m g_W); the Python computes m (R_WS^T g_W).
        R, g = weight_inputs[0:9], weight_inputs[9:12]
        mass = weight_inputs[15]
        fx = mass * (R[0] * g[0] + R[3] * g[1] + R[6] * g[2])
        fy = mass * (R[1] * g[0] + R[4] * g[1] + R[7] * g[2])
        fz = mass * (R[2] * g[0] + R[5] * g[1] + R[8] * g[2])
        px, py, pz = weight_inputs[12], weight_inputs[13], weight_inputs[14]
        weight[0] = py * fz - pz * fy
        weight[1] = pz * fx - px * fz
        weight[2] = px * fy - py * fx
        weight[3], weight[4], weight[5] = fx, fy, fz
    if not (all_finite(sample) and all_finite(weight)):
        x[12] = 1.0
        x[13] = count + 1.0
        return
    if count == 0:
        for i in range(6):
            x[i] = sample[i]
    else:
        for i in range(6):
            old = x[i]
            x[i] = old + alpha * (sample[i] - old)
    for i in range(6):
        x[6 + i] = x[i] - weight[i]
    x[12] = 0.0
    x[13] = count + 1.0


# -------------------------------------------------------------- drive
@njit_cached
def drive_wrench(wrench, nu_cmd, q_WT, t_p, k1, force_deadband, out):
    """AutonomousDrive._calc_F_T: ``wrench`` plus the push in T, into ``out``."""
    for i in range(6):
        out[i] = wrench[i]
    if nu_cmd == 0.0:
        return
    magnitude = math.copysign(abs(nu_cmd) / k1 + force_deadband, nu_cmd)
    fx, fy, fz = magnitude * t_p[0], magnitude * t_p[1], magnitude * t_p[2]
    w, x, y, z = q_WT[0], q_WT[1], q_WT[2], q_WT[3]
    r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    out[3] += r00 * fx + r10 * fy + r20 * fz
    out[4] += r01 * fx + r11 * fy + r21 * fz
    out[5] += r02 * fx + r12 * fy + r22 * fz


# ------------------------------------------------------------ warm-up
_first_call_seconds: list = []


def warm_up() -> float:
    """Run every kernel once on small arrays; return the seconds it took.

    The first call in a process compiles the kernels (numba) or, with
    ``cache=True``, loads them from the cache next to this module; later
    calls take microseconds.  :func:`first_call_seconds` keeps the first
    figure.  The systems call it when they are built with the numba
    backend, so that a simulation does not stall on its first tick.
    """
    start = time.perf_counter()
    n = 7
    M = np.eye(n)
    J = np.ones((6, n)) + np.eye(6, n)
    v = np.zeros(n)
    Lambda_inv = np.empty((6, 6))
    V_WE = np.empty(6)
    task_inertia(M, J, v, Lambda_inv, V_WE)
    unit = np.array((1.0, 0.0, 0.0, 0.0))
    frame = np.eye(3).ravel(order="F")
    limit = np.full(n, 100.0)
    impedance_law(
        np.zeros(n), M, np.zeros(n), v, J, np.zeros(6), np.zeros(3), unit, V_WE,
        Lambda_inv, np.zeros(3), unit, np.zeros(6), np.zeros(6), frame,
        np.zeros(6), True, np.ones(6), 1.0, -limit, limit, np.empty(n),
        np.empty(n),
    )  # fmt: skip
    knots = np.array((0.0, 1.0))
    p = np.zeros((2, 3))
    q = np.array(((1.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
    rates = np.zeros((1, 3))
    chords = np.array(((0.0, 0.0, 1.0), (0.0, 0.0, 1.0)))
    params = np.zeros(OPERATOR_PARAMETER_SIZE + 6)
    params[OP_TIME_STEP] = 1e-3
    x = np.zeros(_RING + 1)
    frozen = x.copy()
    frozen.setflags(write=False)
    read_only = [a.copy() for a in (np.zeros(3), unit, np.zeros(6))]
    for a in read_only:
        a.setflags(write=False)
    for state in (x, frozen):
        operator_wrenches(
            state, *read_only, np.zeros(3), False, params, knots, p, q, rates,
            rates, rates, knots, chords, np.empty(12),
        )  # fmt: skip
    legs = np.array(((1.0, 0.2, 0.0, 0.0, 0.0),))
    operator_update(
        x, 0.0, np.zeros(6), np.zeros(3), unit, np.zeros(3), False, params, knots,
        p, q, rates, rates, rates, knots, chords, legs, np.zeros(1), np.zeros(1),
    )  # fmt: skip
    sensor_update(
        np.zeros(14), np.zeros(6), np.zeros(6), np.zeros(6), False, np.zeros(16),
        False, 1.0,
    )  # fmt: skip
    for wrench in (np.zeros(6), read_only[2]):
        drive_wrench(wrench, 0.0, unit, np.zeros(3), 1.0, 0.0, np.empty(6))
    elapsed = time.perf_counter() - start
    if not _first_call_seconds:
        _first_call_seconds.append(elapsed)
    return elapsed


def first_call_seconds() -> float | None:
    """Seconds of this process's first :func:`warm_up` (compile or cache load)."""
    return _first_call_seconds[0] if _first_call_seconds else None


__all__ = ["first_call_seconds", "warm_up"]
