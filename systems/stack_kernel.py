"""The per-tick arithmetic of :class:`RefinementStack`, compiled with numba.

:class:`~kinrefine.systems.refinement_stack.RefinementStack` runs, at each
1 kHz tick, the CDMP step, the Frenet-Serret frame, the phase controller,
the displacement and the RLS update; in Python that is ~150 us of
interpreter work per tick on 3- and 4-vectors.  This module holds the same
arithmetic as ``@njit(cache=True)`` functions on floats and flat arrays, in
the operation order of the Python functions they mirror (named in each
docstring), so that the reference implementation stays the Python one:
the modular systems and the stack's ``backend="python"`` run those, and the
tests compare the two.

What is *not* bit-identical, and why (the tests' tolerances follow from it):

* **exp.**  numpy's ``np.exp`` on float64 arrays uses its own SIMD
  implementation (AVX512F here) that differs from the C library's ``exp``
  in the last bit for about 5 % of arguments; compiled code calls the C
  library, as ``math.exp`` does.  The kernels' Gaussian kernels Psi_j(s)
  therefore differ from :class:`PhaseKernels` by up to 1 ulp.
* **BLAS sums.**  ``psi @ stacked``, ``P @ x``, ``x @ Px``,
  ``dpsi @ w_nu``, the augmented error's ``x @ W`` and ``phi @ W`` and the
  envelope guard's distance in the Python code run in OpenBLAS, whose kernels order
  (and fuse) the products differently from the plain sequential sums here.
  numpy's own reductions (``sum``, ``trace``) are reproduced exactly
  (:func:`pairwise_sum`, numpy's pairwise summation).
* Everything else (quaternions, frame, phase controller, displacements,
  the filtered regressor, the element-wise parts of the RLS step) is plain
  float arithmetic in the same order, compiled without ``fastmath`` (no
  reassociation, no FMA contraction): bit-identical to the Python.

The rare resynchronisation at a sign change of nu (a refit of a CDMP,
:meth:`CartesianDmp.resynchronised`) stays in Python: :func:`stack_tick`
then leaves the learner's state untouched and returns :data:`TICK_SWITCH`,
and the caller runs :meth:`RlsCore.update` on it.

Parameter vectors (built by :func:`cdmp_parameters`,
:func:`frame_parameters`, :func:`phase_parameters`, :func:`rls_parameters`)
are float arrays whose indices are the ``*_INDEX`` constants below.
"""

from __future__ import annotations

import math
import time

import numpy as np

from kinrefine.models.quaternions import SMALL_ANGLE
from kinrefine.systems.cdmp import STATE_SIZE, CartesianDmp
from kinrefine.systems.displacements import MAX_NORM_SQ, MIN_NORM_SQ
from kinrefine.systems.frenet_serret import SHORT_TRANSPORT_SQ
from kinrefine.systems.jit import njit_cached
from kinrefine.systems.phase_controller import PhaseControllerParams
from kinrefine.systems.rls_learner import RlsParams

MODE_CODES = {"wrench": 0, "displacement": 1}
"""Phase modes (eq 18, eq 23) as the integers :func:`stack_tick` takes."""

VARIANT_CODES = {"d": 0, "d_prime": 1, "d_double_prime": 2, "d_normal": 3}
"""Displacement variants (eqs 21, 22, 24) as integers."""

TICK_DONE = 0
"""The tick is complete."""

TICK_FAULT = 2
"""The learner's update was refused by the divergence guard
(:func:`~kinrefine.systems.rls_learner.learner_healthy`) or the envelope
guard (:func:`~kinrefine.systems.rls_learner.leaves_envelope`): its weights
and P are those before it, and the tick's fault flag is raised."""

TICK_SWITCH = 1
"""nu changed sign against the learner's running CDMP: everything but the
learner's state is done; the caller runs :meth:`RlsCore.update` on it (the
reset, and the resynchronisation if the CDMP learned)."""

# cdmp_parameters
TAU, ALPHA_Z, ALPHA_BETA, ALPHA_S, PHASE_AT_END, END_ZONE_PHASE, END_ZONE_END_PHASE = (
    range(7)
)
# frame_parameters
MIN_SPEED, MIN_NORMAL_ACCELERATION, MIN_ANGULAR_SPEED = range(3)
# phase_parameters (the fields of PhaseControllerParams, in their order)
(
    K1,
    K2,
    FORCE_DEADBAND,
    TORQUE_DEADBAND,
    K3,
    K4,
    POSITION_DEADBAND,
    ROTATION_DEADBAND,
    NU_MAX,
    REVERSAL_THRESHOLD,
) = range(10)
# rls_parameters
(
    FORGETTING,
    TRACE_CAP,
    FILTERED,
    LEARN_WHILE_STOPPED,
    TIME_STEP,
    FILTER_ALPHA_Z,
    FILTER_ALPHA_BETA,
    AUGMENTED,
    ENVELOPE,
    ORIGIN,
) = range(10)
"""``ORIGIN`` is where the original policy's weights vector (2 (7 N + 7),
the centre of the envelope guard) starts: the rest of the array."""

# Offsets in the CDMP state (StateIndex) and the stack's state.
_S, _DIRECTION, _SPEED = 13, 14, 15
_FRAME = STATE_SIZE
_RLS = STATE_SIZE + 10


def cdmp_parameters(dmp: CartesianDmp) -> np.ndarray:
    """The scalars the CDMP step and the nominal rates read (``*_INDEX``)."""
    gains = dmp.gains
    return np.array(
        (
            dmp.tau,
            gains.alpha_z,
            gains.alpha_z * gains.beta_z,
            gains.alpha_s,
            gains.phase_at_end,
            dmp._end_zone_phase,
            dmp._end_zone_end_phase,
        )
    )


def frame_parameters(
    min_speed: float, min_normal_acceleration: float, min_angular_speed: float
) -> np.ndarray:
    """The Frenet-Serret thresholds [m/s, m/s^2, rad/s] as an array."""
    return np.array((min_speed, min_normal_acceleration, min_angular_speed))


def phase_parameters(params: PhaseControllerParams) -> np.ndarray:
    """The gains, deadbands and limits of eqs (18) and (23) as an array."""
    return np.array(params.as_array())


def rls_parameters(
    params: RlsParams, dmp: CartesianDmp, time_step: float
) -> np.ndarray:
    """lambda, the trace cap N gamma, the regressor and gating flags, the
    period [s], the filtered regressor's gains alpha_z, alpha_z beta_z and
    the augmented-error flag (``FILTERED`` is set for it too: it uses phi),
    the envelope guard's distance [m] (inf when off) and, from ``ORIGIN``
    on, the original policy's weights vector."""
    gains = dmp.gains
    envelope = math.inf if params.envelope_m is None else float(params.envelope_m)
    scalars = np.array(
        (
            params.forgetting,
            dmp.num_kernels * params.gamma,
            1.0 if params.regressor in ("filtered", "augmented") else 0.0,
            1.0 if params.learn_while_stopped else 0.0,
            time_step,
            gains.alpha_z,
            gains.alpha_z * gains.beta_z,
            1.0 if params.regressor == "augmented" else 0.0,
            envelope,
        )
    )
    return np.concatenate((scalars, dmp.weights_vector()))


LEARNER_EXTRA = 4 + 12
"""Learner state beyond the weights, P and 2 N phi states: direction, dirty,
count, last phase, and psi, dpsi/dsigma (6 each) of the augmented error."""


# ------------------------------------------------------------- reductions
_PAIRWISE_BLOCK = 128
"""numpy's PW_BLOCKSIZE: the largest block summed with eight accumulators."""


@njit_cached
def _block_sum(a, start, n, stride):
    """numpy's pairwise_sum of n <= 128 values: eight accumulators."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[start + i * stride]
        return res
    r0 = a[start]
    r1 = a[start + stride]
    r2 = a[start + 2 * stride]
    r3 = a[start + 3 * stride]
    r4 = a[start + 4 * stride]
    r5 = a[start + 5 * stride]
    r6 = a[start + 6 * stride]
    r7 = a[start + 7 * stride]
    i = 8
    stop = n - n % 8
    while i < stop:
        k = start + i * stride
        r0 += a[k]
        r1 += a[k + stride]
        r2 += a[k + 2 * stride]
        r3 += a[k + 3 * stride]
        r4 += a[k + 4 * stride]
        r5 += a[k + 5 * stride]
        r6 += a[k + 6 * stride]
        r7 += a[k + 7 * stride]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[start + i * stride]
        i += 1
    return res


@njit_cached
def pairwise_sum(a, start, n, stride):
    """numpy's pairwise summation of n values a[start :: stride].

    The same blocking and order as numpy's ``add.reduce`` on float64 (eight
    accumulators in blocks of at most 128, halves summed recursively), so
    ``a.sum()`` and ``np.trace`` are reproduced to the last bit.  The
    recursion is unrolled onto explicit stacks: numba's cache cannot reload
    a self-recursive function (the process crashes).
    """
    if n <= _PAIRWISE_BLOCK:
        return _block_sum(a, start, n, stride)
    starts = np.empty(64, dtype=np.int64)
    sizes = np.empty(64, dtype=np.int64)
    stages = np.empty(64, dtype=np.int64)
    values = np.empty(64)
    top = 0
    starts[0], sizes[0], stages[0] = start, n, 0
    count = 0
    while top >= 0:
        first, size = starts[top], sizes[top]
        left = size // 2
        left -= left % 8
        if size <= _PAIRWISE_BLOCK:
            values[count] = _block_sum(a, first, size, stride)
            count += 1
            top -= 1
        elif stages[top] == 0:
            stages[top] = 1
            top += 1
            starts[top], sizes[top], stages[top] = first, left, 0
        elif stages[top] == 1:
            stages[top] = 2
            top += 1
            starts[top] = first + left * stride
            sizes[top], stages[top] = size - left, 0
        else:
            count -= 1
            values[count - 1] = values[count - 1] + values[count]
            top -= 1
    return values[0]


# ------------------------------------------------------------ quaternions
@njit_cached
def quat_log_relative(aw, ax, ay, az, bw, bx, by, bz):
    """:func:`~kinrefine.models.quaternions.quat_log_relative`: log(a conj(b))."""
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


@njit_cached
def rotate(w, ux, uy, uz, vx, vy, vz):
    """:func:`~kinrefine.systems.displacements._rotate`: R(q) v."""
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


# ------------------------------------------------------------------- CDMP
@njit_cached
def transformation_rates(y, f, goal, alpha_z, alpha_beta, out):
    """:func:`~kinrefine.systems.cdmp._transformation_rates` into ``out`` (13).

    ``y`` (13,) is (p, z, q, eta), ``f`` (6,) the forcing term, ``goal``
    (7,) (g_p, g_o).
    """
    px, py, pz = y[0], y[1], y[2]
    zx, zy, zz = y[3], y[4], y[5]
    qw, qx, qy, qz = y[6], y[7], y[8], y[9]
    ex, ey, ez = y[10], y[11], y[12]
    rx, ry, rz = quat_log_relative(goal[3], goal[4], goal[5], goal[6], qw, qx, qy, qz)
    ox, oy, oz = 2.0 * rx, 2.0 * ry, 2.0 * rz
    out[0] = zx
    out[1] = zy
    out[2] = zz
    out[3] = alpha_beta * (goal[0] - px) - alpha_z * zx + f[0]
    out[4] = alpha_beta * (goal[1] - py) - alpha_z * zy + f[1]
    out[5] = alpha_beta * (goal[2] - pz) - alpha_z * zz + f[2]
    out[6] = 0.5 * (-ex * qx - ey * qy - ez * qz)
    out[7] = 0.5 * (ex * qw + ey * qz - ez * qy)
    out[8] = 0.5 * (-ex * qz + ey * qw + ez * qx)
    out[9] = 0.5 * (ex * qy - ey * qx + ez * qw)
    out[10] = alpha_beta * ox - alpha_z * ex + f[3]
    out[11] = alpha_beta * oy - alpha_z * ey + f[4]
    out[12] = alpha_beta * oz - alpha_z * ez + f[5]


@njit_cached
def _kernel_exp(argument):
    """exp of a kernel's exponent -h (s - c)^2, 0 where it underflows.

    exp(x) rounds to 0.0 below ln(2^-1075) = -745.13; the C library
    reaches that 0 through a slow special case (~100 ns), and with the
    narrow kernels of N = 50 (h up to 3e4) most of a tick's exponents are
    far below it.  The result is the same 0.0.
    """
    if argument < _EXP_UNDERFLOW:
        return 0.0
    return math.exp(argument)


_EXP_UNDERFLOW = -746.0
"""Below this, exp is exactly 0.0 in float64."""


@njit_cached
def _kernel_sums(phase, c, neg_h, weights, n, psi, sums, row):
    """Psi(phase) into ``psi`` and [Psi W, Psi w_nu, sum Psi] into sums[row].

    ``psi @ stacked`` of :meth:`CartesianDmp.step` as sequential sums.
    Kernels that underflowed to 0 are skipped: the weights are finite (the
    stack checks them), so their products are zeros that leave the sums
    as they are.
    """
    a0 = a1 = a2 = a3 = a4 = a5 = profile = total = 0.0
    for j in range(n):
        e = phase - c[j]
        p = _kernel_exp(neg_h[j] * (e * e))
        psi[j] = p
        if p == 0.0:
            continue
        base = 6 * j
        a0 += p * weights[base]
        a1 += p * weights[base + 1]
        a2 += p * weights[base + 2]
        a3 += p * weights[base + 3]
        a4 += p * weights[base + 4]
        a5 += p * weights[base + 5]
        profile += p * weights[6 * n + j]
        total += p
    sums[row, 0] = a0
    sums[row, 1] = a1
    sums[row, 2] = a2
    sums[row, 3] = a3
    sums[row, 4] = a4
    sums[row, 5] = a5
    sums[row, 6] = profile
    sums[row, 7] = total


@njit_cached
def step_phases(s0, rate, dt, alpha_s, end):
    """:meth:`CartesianDmp._phases`: the exact phase at 0, dt/2 and dt."""
    decay = math.exp(-0.5 * rate * alpha_s * dt)
    mid = s0 * decay
    last = s0 * decay * decay
    # Python's max(a, b) is b only if b > a.
    return s0, end if end > mid else mid, end if end > last else last


@njit_cached
def cdmp_step(x, nu, dt, weights, c, neg_h, cdmp_params, y):
    """:meth:`CartesianDmp.step` of state ``x`` (34,) into ``y`` (34,).

    ``weights`` (7 N + 7,) is one half of :meth:`CartesianDmp.weights_vector`
    (W row-major, w_nu, g_p, g_o), used whichever CDMP runs (as the stack
    passes the pair (weights, weights)).  ``y`` must not alias ``x``.
    """
    if nu == 0.0:
        for i in range(STATE_SIZE):
            y[i] = x[i]
        y[_SPEED] = 0.0
        for i in range(16, 28):
            y[i] = 0.0
        return
    tau = cdmp_params[TAU]
    alpha_z = cdmp_params[ALPHA_Z]
    alpha_beta = cdmp_params[ALPHA_BETA]
    alpha_s = cdmp_params[ALPHA_S]
    end = cdmp_params[PHASE_AT_END]
    n = c.shape[0]
    y0 = np.empty(13)
    for i in range(13):
        y0[i] = x[i]
    s0 = x[_S]
    direction = x[_DIRECTION]
    if (nu > 0.0) != (direction > 0.0):
        # Eqs (12)-(14), CartesianDmp.switch_direction.
        ratio = end / s0
        s0 = ratio if ratio < 1.0 else 1.0
        for i in (3, 4, 5, 10, 11, 12):
            y0[i] = -y0[i]
        direction = -direction
    speed = abs(nu)
    w_min = weights[6 * n]
    w_max = weights[6 * n]
    for j in range(1, n):
        w = weights[6 * n + j]
        w_min = min(w_min, w)
        w_max = max(w_max, w)
    psi = np.empty(n)
    sums = np.empty((3, 8))
    if w_min == w_max:
        rate = speed * weights[6 * n] / tau
        phases = step_phases(s0, rate, dt, alpha_s, end)
        for row in range(3):
            _kernel_sums(phases[row], c, neg_h, weights, n, psi, sums, row)
        rate1 = rate
        rate1_dot = 0.0
    else:
        _kernel_sums(s0, c, neg_h, weights, n, psi, sums, 0)
        rate = speed * (sums[0, 6] / sums[0, 7]) / tau
        phases = step_phases(s0, rate, dt, alpha_s, end)
        _kernel_sums(phases[1], c, neg_h, weights, n, psi, sums, 1)
        _kernel_sums(phases[2], c, neg_h, weights, n, psi, sums, 2)
        # Eq (11)'s profile and its slope at the new phase (psi holds Psi(s1)).
        s1 = phases[2]
        profile1 = sums[2, 6] / sums[2, 7]
        rate1 = speed * profile1 / tau
        dpsi = np.empty(n)
        dot = 0.0
        for j in range(n):
            dpsi[j] = (2.0 * (s1 - c[j]) * neg_h[j]) * psi[j]
            dot += dpsi[j] * weights[6 * n + j]
        slope = (dot - profile1 * pairwise_sum(dpsi, 0, n, 1)) / sums[2, 7]
        rate1_dot = speed / tau * slope * (-rate1 * alpha_s * s1)
    # Eqs (8)-(10): f = s [Psi W] / sum Psi at the start, middle and end.
    forcing = np.empty((3, 6))
    for row in range(3):
        scale = phases[row] / sums[row, 7]
        for k in range(6):
            forcing[row, k] = sums[row, k] * scale
    goal = weights[7 * n : 7 * n + 7]

    h = dt * rate
    half = 0.5 * h
    k1 = np.empty(13)
    k2 = np.empty(13)
    k3 = np.empty(13)
    k4 = np.empty(13)
    stage = np.empty(13)
    transformation_rates(y0, forcing[0], goal, alpha_z, alpha_beta, k1)
    for i in range(13):
        stage[i] = y0[i] + half * k1[i]
    transformation_rates(stage, forcing[1], goal, alpha_z, alpha_beta, k2)
    for i in range(13):
        stage[i] = y0[i] + half * k2[i]
    transformation_rates(stage, forcing[1], goal, alpha_z, alpha_beta, k3)
    for i in range(13):
        stage[i] = y0[i] + h * k3[i]
    transformation_rates(stage, forcing[2], goal, alpha_z, alpha_beta, k4)
    sixth = h / 6.0
    for i in range(13):
        y[i] = y0[i] + sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    qw, qx, qy, qz = y[6], y[7], y[8], y[9]
    norm_squared = qw * qw + qx * qx + qy * qy + qz * qz
    # A quaternion that collapsed to 0 (or overflowed) gives NaN, which the
    # stack's tick holds and flags, instead of a ZeroDivisionError.
    inv_norm = 1.0 / math.sqrt(norm_squared) if norm_squared > 0.0 else math.nan
    y[6] = qw * inv_norm
    y[7] = qx * inv_norm
    y[8] = qy * inv_norm
    y[9] = qz * inv_norm

    y[_S] = phases[2]
    y[_DIRECTION] = direction
    y[_SPEED] = speed
    # v = rate z, w = rate eta; a = rate^2 z_sigma + rate' z (and alpha).
    accel = np.empty(13)
    transformation_rates(y, forcing[2], goal, alpha_z, alpha_beta, accel)
    rate1_sq = rate1 * rate1
    for i in range(3):
        z = y[3 + i]
        eta = y[10 + i]
        y[19 + i] = rate1 * z
        y[16 + i] = rate1 * eta
        a = rate1_sq * accel[3 + i]
        alpha = rate1_sq * accel[10 + i]
        if rate1_dot != 0.0:
            a += rate1_dot * z
            alpha += rate1_dot * eta
        y[25 + i] = a
        y[22 + i] = alpha
        y[28 + i] = accel[3 + i]
        y[31 + i] = accel[10 + i]


@njit_cached
def nominal_rates(x, cdmp_params):
    """:meth:`CartesianDmp.nominal_rates` as 12 floats (w, v, alpha, a)."""
    s = x[_S]
    if s <= cdmp_params[END_ZONE_END_PHASE] or s >= cdmp_params[END_ZONE_PHASE]:
        return (0.0,) * 12
    tau = cdmp_params[TAU]
    tau_sq = tau * tau
    return (
        x[10] / tau,
        x[11] / tau,
        x[12] / tau,
        x[3] / tau,
        x[4] / tau,
        x[5] / tau,
        x[31] / tau_sq,
        x[32] / tau_sq,
        x[33] / tau_sq,
        x[28] / tau_sq,
        x[29] / tau_sq,
        x[30] / tau_sq,
    )


@njit_cached
def forcing_vector(s, c, neg_h, out):
    """:meth:`PhaseKernels.forcing_vector`, eq (10), into ``out`` (N,)."""
    n = c.shape[0]
    for j in range(n):
        e = s - c[j]
        out[j] = _kernel_exp(neg_h[j] * (e * e))
    scale = s / pairwise_sum(out, 0, n, 1)
    for j in range(n):
        out[j] = out[j] * scale


# ----------------------------------------------------------- Frenet-Serret
@njit_cached
def _project(ex, ey, ez, tx, ty, tz):
    along = ex * tx + ey * ty + ez * tz
    px, py, pz = ex - along * tx, ey - along * ty, ez - along * tz
    return px, py, pz, px * px + py * py + pz * pz


@njit_cached
def frame_columns(
    v, a, direction, previous, has_previous, min_speed, min_normal_acceleration, out
):
    """:func:`~kinrefine.systems.frenet_serret.frame_columns` into ``out`` (9).

    ``v``, ``a``: 3 floats each; ``previous`` (9,) is read only if
    ``has_previous``.  Returns whether the columns are a frame of the path.
    """
    vx, vy, vz = v
    ax, ay, az = a
    speed_sq = vx * vx + vy * vy + vz * vz
    # The frame is held when an input is non-finite or the path is slow.
    if not (
        math.isfinite(vx + vy + vz)
        and math.isfinite(ax + ay + az)
        and math.isfinite(direction)
        and speed_sq > min_speed * min_speed
    ):
        if has_previous:
            for i in range(9):
                out[i] = previous[i]
            return True
        for i in range(9):
            out[i] = 1.0 if i % 4 == 0 else 0.0
        return False
    scale = (1.0 if direction > 0.0 else -1.0) / math.sqrt(speed_sq)
    tx, ty, tz = vx * scale, vy * scale, vz * scale
    bx = ty * az - tz * ay
    by = tz * ax - tx * az
    bz = tx * ay - ty * ax
    normal_sq = bx * bx + by * by + bz * bz
    if normal_sq > min_normal_acceleration * min_normal_acceleration:
        inv = 1.0 / math.sqrt(normal_sq)
        bx, by, bz = bx * inv, by * inv, bz * inv
        nx = by * tz - bz * ty
        ny = bz * tx - bx * tz
        nz = bx * ty - by * tx
        if has_previous and (
            nx * previous[3] + ny * previous[4] + nz * previous[5] < 0.0
        ):
            nx, ny, nz, bx, by, bz = -nx, -ny, -nz, -bx, -by, -bz
    else:
        use_binormal = False
        if not has_previous:
            # The world axis least aligned with t (the first of equals).
            mx, my, mz = abs(tx), abs(ty), abs(tz)
            smallest = min(mx, my, mz)
            if mx == smallest:
                ex, ey, ez = 1.0, 0.0, 0.0
            elif my == smallest:
                ex, ey, ez = 0.0, 1.0, 0.0
            else:
                ex, ey, ez = 0.0, 0.0, 1.0
            px, py, pz, _ = _project(ex, ey, ez, tx, ty, tz)
        else:
            px, py, pz, length_sq = _project(
                previous[3], previous[4], previous[5], tx, ty, tz
            )
            use_binormal = length_sq < SHORT_TRANSPORT_SQ
            if use_binormal:
                px, py, pz, _ = _project(
                    previous[6], previous[7], previous[8], tx, ty, tz
                )
        inv = 1.0 / math.sqrt(px * px + py * py + pz * pz)
        px, py, pz = px * inv, py * inv, pz * inv
        if use_binormal:
            bx, by, bz = px, py, pz
            nx = by * tz - bz * ty
            ny = bz * tx - bx * tz
            nz = bx * ty - by * tx
        else:
            nx, ny, nz = px, py, pz
            bx = ty * nz - tz * ny
            by = tz * nx - tx * nz
            bz = tx * ny - ty * nx
    out[0], out[1], out[2] = tx, ty, tz
    out[3], out[4], out[5] = nx, ny, nz
    out[6], out[7], out[8] = bx, by, bz
    return True


@njit_cached
def orientation_tangent(w, direction, min_angular_speed):
    """:func:`~kinrefine.systems.frenet_serret.orientation_tangent_floats`, eq (17)."""
    wx, wy, wz = w
    if not (math.isfinite(wx + wy + wz) and math.isfinite(direction)):
        return 0.0, 0.0, 0.0
    speed_sq = wx * wx + wy * wy + wz * wz
    if speed_sq <= min_angular_speed * min_angular_speed:
        return 0.0, 0.0, 0.0
    scale = (1.0 if direction > 0.0 else -1.0) / math.sqrt(speed_sq)
    return wx * scale, wy * scale, wz * scale


# -------------------------------------------------------- phase controller
@njit_cached
def soft_threshold(x, deadband):
    """:func:`~kinrefine.systems.phase_controller.soft_threshold`."""
    if x > deadband:
        return x - deadband
    if x < -deadband:
        return x + deadband
    return 0.0


@njit_cached
def commanded_speed(mode, F_T, q_WT, d, t_p, t_r, phase_params, direction):
    """:func:`~kinrefine.systems.phase_controller.commanded_speed` on checked inputs.

    Eq (18) from ``F_T`` (6,) and ``q_WT`` (4,) (``mode`` 0), or eq (23)
    from the pose displacement ``d`` (6,) of eq (21) (``mode`` 1); ``t_p``
    and ``t_r`` are 3 floats each.
    """
    tpx, tpy, tpz = t_p
    trx, try_, trz = t_r
    if mode == 0:
        qw, qx, qy, qz = q_WT[0], q_WT[1], q_WT[2], q_WT[3]
        mx, my, mz = rotate(qw, qx, qy, qz, F_T[0], F_T[1], F_T[2])
        fx, fy, fz = rotate(qw, qx, qy, qz, F_T[3], F_T[4], F_T[5])
        nu = phase_params[K1] * soft_threshold(
            fx * tpx + fy * tpy + fz * tpz, phase_params[FORCE_DEADBAND]
        ) + phase_params[K2] * soft_threshold(
            mx * trx + my * try_ + mz * trz, phase_params[TORQUE_DEADBAND]
        )
    else:
        nu = phase_params[K3] * soft_threshold(
            d[0] * tpx + d[1] * tpy + d[2] * tpz, phase_params[POSITION_DEADBAND]
        ) + phase_params[K4] * soft_threshold(
            d[3] * trx + d[4] * try_ + d[5] * trz, phase_params[ROTATION_DEADBAND]
        )
    nu_max = phase_params[NU_MAX]
    nu = nu_max if nu > nu_max else -nu_max if nu < -nu_max else nu
    if (
        nu != 0.0
        and nu * direction < 0.0
        and abs(nu) < phase_params[REVERSAL_THRESHOLD]
    ):
        return 0.0
    return nu


# ----------------------------------------------------------- displacements
@njit_cached
def is_unit_quaternion(q, start):
    """:func:`~kinrefine.systems.displacements._is_unit_quaternion` of q[start:]."""
    w, x, y, z = q[start], q[start + 1], q[start + 2], q[start + 3]
    norm_sq = w * w + x * x + y * y + z * z
    return MIN_NORM_SQ <= norm_sq <= MAX_NORM_SQ


@njit_cached
def all_finite(a, start, stop):
    for i in range(start, stop):
        if not math.isfinite(a[i]):
            return False
    return True


@njit_cached
def pose_displacement(p_WT, q_WT, x, out):
    """Eq (21), :func:`~kinrefine.systems.displacements.pose_displacement_floats`.

    The measured pose against the desired pose of the CDMP state ``x``.
    """
    out[0] = p_WT[0] - x[0]
    out[1] = p_WT[1] - x[1]
    out[2] = p_WT[2] - x[2]
    out[3], out[4], out[5] = quat_log_relative(
        q_WT[0], q_WT[1], q_WT[2], q_WT[3], x[6], x[7], x[8], x[9]
    )


@njit_cached
def _reject(xx, xy, xz, t):
    tx, ty, tz = t
    along = xx * tx + xy * ty + xz * tz
    return xx - along * tx, xy - along * ty, xz - along * tz


@njit_cached
def displacement(variant, F_T, p_WT, q_WT, x, t_p, t_r, out):
    """``VARIANT_CALCS[variant]`` (eqs 21, 22, 24; d_normal) into ``out`` (6,)."""
    if variant == 1:
        qw, qx, qy, qz = q_WT[0], q_WT[1], q_WT[2], q_WT[3]
        mx, my, mz = rotate(qw, qx, qy, qz, F_T[0], F_T[1], F_T[2])
        fx, fy, fz = rotate(qw, qx, qy, qz, F_T[3], F_T[4], F_T[5])
        out[0], out[1], out[2] = _reject(fx, fy, fz, t_p)
        out[3], out[4], out[5] = _reject(mx, my, mz, t_r)
        return
    pose_displacement(p_WT, q_WT, x, out)
    if variant >= 2:
        out[0], out[1], out[2] = _reject(out[0], out[1], out[2], t_p)
    if variant == 2:
        out[3], out[4], out[5] = _reject(out[3], out[4], out[5], t_r)


@njit_cached
def inputs_valid(mode, variant, F_T, p_WT, q_WT, x, t_p, t_r):
    """``checked_values`` of the phase controller's and the displacement's inputs.

    Returns (phase_ok, displacement_ok): every input of that consumer finite
    and its quaternions of unit norm within the tolerance.
    """
    tangents = math.isfinite(t_p[0]) and math.isfinite(t_p[1])
    tangents = tangents and math.isfinite(t_p[2]) and math.isfinite(t_r[0])
    tangents = tangents and math.isfinite(t_r[1]) and math.isfinite(t_r[2])
    wrench = all_finite(F_T, 0, 6)
    tool_q = all_finite(q_WT, 0, 4) and is_unit_quaternion(q_WT, 0)
    tool_p = all_finite(p_WT, 0, 3)
    desired = all_finite(x, 0, 3) and all_finite(x, 6, 10)
    desired = desired and is_unit_quaternion(x, 6)
    # Non-finite values are checked before any quaternion norm, as in
    # checked_values; the result is the conjunction either way.
    if mode == 0:
        phase_ok = wrench and tool_q and tangents
    else:
        phase_ok = tool_p and tool_q and desired and tangents
    if variant == 1:
        displacement_ok = wrench and tool_q and tangents
    elif variant == 0:
        displacement_ok = tool_p and tool_q and desired
    else:
        displacement_ok = tool_p and tool_q and desired and tangents
    return phase_ok, displacement_ok


# --------------------------------------------------------------------- RLS
@njit_cached
def rls_step(W, P, x, d, K_l, forgetting, trace_cap):
    """:func:`~kinrefine.systems.rls_learner.rls_step`, eqs (26) then (25).

    ``W`` (N, 6) and ``P`` (N, N) are updated in place.
    """
    n = x.shape[0]
    Px = np.empty(n)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += P[i, j] * x[j]
        Px[i] = acc
    xPx = 0.0
    for i in range(n):
        xPx += x[i] * Px[i]
    denominator = forgetting + xPx
    gain = np.empty(n)
    for i in range(n):
        gain[i] = Px[i] / denominator
    for i in range(n):
        g = gain[i]
        for j in range(n):
            P[i, j] -= g * Px[j]
    if forgetting != 1.0:
        for i in range(n):
            for j in range(n):
                P[i, j] /= forgetting
    trace = pairwise_sum(P.ravel(), 0, n, n + 1)
    if trace > trace_cap:
        factor = trace_cap / trace
        for i in range(n):
            for j in range(n):
                P[i, j] *= factor
    dK = np.empty(6)
    for k in range(6):
        dK[k] = d[k] * K_l[k]
    for i in range(n):
        g = gain[i]
        for k in range(6):
            W[i, k] += g * dK[k]


@njit_cached
def learner_update(learner, nu, direction, s, d, K_l, c, neg_h, rls_params, tau):
    """:meth:`RlsCore.update` on the learner's flat state, in place.

    ``s`` is the running CDMP's phase (for x(s)), ``d`` (6,) the
    displacement.  Returns :data:`TICK_SWITCH`, with ``learner`` untouched,
    when the other CDMP takes over (the caller runs RlsCore.update), else
    :data:`TICK_DONE`.
    """
    n = c.shape[0]
    num_weights = 2 * (7 * n + 7)
    direction_index = num_weights + n * n
    dirty_index = direction_index + 1
    phase_index = direction_index + 3
    phi_start = phase_index + 1
    rate_start = phi_start + n
    psi_start = rate_start + n
    psi_rate_start = psi_start + 6
    active = learner[direction_index]
    finite_nu = math.isfinite(nu)
    if nu != 0.0 and finite_nu:
        coming = 1.0 if nu > 0.0 else -1.0
    else:
        coming = direction
    if coming != active:
        return TICK_SWITCH
    if nu == 0.0 or not finite_nu:
        return TICK_DONE
    x = np.empty(n)
    forcing_vector(s, c, neg_h, x)
    kernel = x.copy()
    # sum(x) = s (eq 10): the phase, which stops at the ends of the path.
    phase = pairwise_sum(x, 0, n, 1)
    moved = phase != learner[phase_index]
    learner[phase_index] = phase
    if not (moved or rls_params[LEARN_WHILE_STOPPED] != 0.0):
        return TICK_DONE
    offset = 0 if active > 0.0 else 7 * n + 7
    W = learner[offset : offset + 6 * n].reshape(n, 6)
    # The error the update regresses: d, or the augmented error.
    error = np.empty(6)
    for k in range(6):
        error[k] = d[k]
    if rls_params[FILTERED] != 0.0:
        # RlsCore._filter_regressor.
        dsigma = abs(nu) * rls_params[TIME_STEP] / tau
        alpha_z = rls_params[FILTER_ALPHA_Z]
        alpha_beta = rls_params[FILTER_ALPHA_BETA]
        for j in range(n):
            phi = learner[phi_start + j]
            rate = learner[rate_start + j]
            rate += dsigma * (alpha_beta * (x[j] - phi) - alpha_z * rate)
            learner[rate_start + j] = rate
            phi += dsigma * rate
            learner[phi_start + j] = phi
            x[j] = phi
        if rls_params[AUGMENTED] != 0.0:
            # RlsCore._augmented_error: psi driven by x(s)^T W, then
            # eps = d + (psi - phi^T W) / (alpha_z beta_z (1, 1, 1, 2, 2, 2)).
            for k in range(6):
                forcing = 0.0
                model = 0.0
                for j in range(n):
                    forcing += kernel[j] * W[j, k]
                    model += x[j] * W[j, k]
                psi = learner[psi_start + k]
                rate = learner[psi_rate_start + k]
                rate += dsigma * (alpha_beta * (forcing - psi) - alpha_z * rate)
                learner[psi_rate_start + k] = rate
                psi += dsigma * rate
                learner[psi_start + k] = psi
                factor = 1.0 if k < 3 else 2.0
                error[k] = d[k] + (psi - model) * (1.0 / (alpha_beta * factor))
    if not (all_finite(error, 0, 6) and all_finite(x, 0, n)):
        return TICK_DONE
    excited = False
    for k in range(6):
        if K_l[k] * error[k] != 0.0:
            excited = True
    if not excited:
        return TICK_DONE
    P = learner[num_weights : num_weights + n * n].reshape(n, n)
    W_before = W.copy()
    P_before = P.copy()
    rls_step(W, P, x, error, K_l, rls_params[FORGETTING], rls_params[TRACE_CAP])
    origin = rls_params[ORIGIN + offset : ORIGIN + offset + 6 * n].reshape(n, 6)
    goal = offset + 7 * n
    if not learner_healthy(W, P) or leaves_envelope(
        kernel,
        W,
        W_before,
        origin,
        learner[goal : goal + 3],
        rls_params[ORIGIN + goal : ORIGIN + goal + 3],
        rls_params[FILTER_ALPHA_BETA],
        rls_params[ENVELOPE],
    ):
        W[:, :] = W_before
        P[:, :] = P_before
        return TICK_FAULT
    learner[dirty_index] = 1.0
    return TICK_DONE


@njit_cached
def learner_healthy(W, P):
    """:func:`~kinrefine.systems.rls_learner.learner_healthy`."""
    for i in range(W.shape[0]):
        for k in range(W.shape[1]):
            if not math.isfinite(W[i, k]):
                return False
    for i in range(P.shape[0]):
        if not P[i, i] > 0.0:
            return False
        for j in range(P.shape[1]):
            if not math.isfinite(P[i, j]):
                return False
    return True


@njit_cached
def envelope_distance_sq(x, W, W_origin, g_p, g_p_origin, alpha_beta):
    """:func:`~kinrefine.systems.rls_learner.envelope_distance_sq` (the
    forcing's sums in sequence, not OpenBLAS's order)."""
    distance_sq = 0.0
    for k in range(3):
        forcing = 0.0
        for j in range(x.shape[0]):
            forcing += x[j] * (W[j, k] - W_origin[j, k])
        offset = forcing / alpha_beta + (g_p[k] - g_p_origin[k])
        distance_sq += offset * offset
    return distance_sq


@njit_cached
def leaves_envelope(x, W, W_before, W_origin, g_p, g_p_origin, alpha_beta, envelope_m):
    """:func:`~kinrefine.systems.rls_learner.leaves_envelope`."""
    if envelope_m == math.inf:
        return False
    after = envelope_distance_sq(x, W, W_origin, g_p, g_p_origin, alpha_beta)
    if after <= envelope_m * envelope_m:
        return False
    before = envelope_distance_sq(x, W_before, W_origin, g_p, g_p_origin, alpha_beta)
    return not after <= before


# -------------------------------------------------------------- the tick
@njit_cached
def stack_tick(
    state,
    F_T,
    p_WT,
    q_WT,
    K_l,
    last_finite,
    c,
    neg_h,
    cdmp_params,
    frame_params,
    phase_params,
    rls_params,
    mode,
    variant,
):
    """One tick of :class:`RefinementStack`, in place on its flat ``state``.

    The order of the stack's Python ``_update`` (see that module): the
    CDMP's nominal rates, the frame and tangents, nu, d, the learner, the
    CDMP step with the weights the learner held at the start of the tick
    (or the last finite ones of that CDMP, kept in ``last_finite`` (2,
    7 N + 7), row 0 forward, 1 reverse), the stored frame, nu, d, fault.

    ``F_T`` (6,), ``p_WT`` (3,), ``q_WT`` (4,) are the inputs (any values
    where the mode and variant do not read them), ``K_l`` (6,) the gain.
    Returns :data:`TICK_DONE` or :data:`TICK_SWITCH`.
    """
    n = c.shape[0]
    half = 7 * n + 7
    learner_size = 2 * half + n * n + 2 * n + LEARNER_EXTRA
    nu_index = _RLS + learner_size
    direction = state[_DIRECTION]
    rates = nominal_rates(state, cdmp_params)
    columns = np.empty(9)
    defined = frame_columns(
        rates[3:6],
        rates[9:12],
        direction,
        state[_FRAME : _FRAME + 9],
        state[_FRAME + 9] > 0.5,
        frame_params[MIN_SPEED],
        frame_params[MIN_NORMAL_ACCELERATION],
        columns,
    )
    t_p = (columns[0], columns[1], columns[2])
    t_r = orientation_tangent(rates[0:3], direction, frame_params[MIN_ANGULAR_SPEED])

    phase_ok, displacement_ok = inputs_valid(
        mode, variant, F_T, p_WT, q_WT, state, t_p, t_r
    )
    d_pose = np.empty(6)
    nu = 0.0
    if phase_ok:
        if mode == 1:
            pose_displacement(p_WT, q_WT, state, d_pose)
        nu = commanded_speed(mode, F_T, q_WT, d_pose, t_p, t_r, phase_params, direction)
    d = np.zeros(6)
    if displacement_ok:
        displacement(variant, F_T, p_WT, q_WT, state, t_p, t_r, d)

    coming = direction if nu == 0.0 else (1.0 if nu > 0.0 else -1.0)
    row = 0 if coming > 0.0 else 1
    start = _RLS + row * half
    total = 0.0
    for i in range(half):
        total += state[start + i]
    if math.isfinite(total):
        for i in range(half):
            last_finite[row, i] = state[start + i]
    weights = last_finite[row]

    flag = learner_update(
        state[_RLS:nu_index],
        nu,
        direction,
        state[_S],
        d,
        K_l,
        c,
        neg_h,
        rls_params,
        cdmp_params[TAU],
    )
    y = np.empty(STATE_SIZE)
    cdmp_step(state, nu, rls_params[TIME_STEP], weights, c, neg_h, cdmp_params, y)
    # A non-finite step of finite inputs holds the pose, flagged as a fault.
    stepped = all_finite(y, 0, STATE_SIZE)
    for i in range(STATE_SIZE if stepped else 0):
        state[i] = y[i]
    for i in range(9):
        state[_FRAME + i] = columns[i]
    state[_FRAME + 9] = 1.0 if defined else 0.0
    state[nu_index] = nu
    for k in range(6):
        state[nu_index + 1 + k] = d[k]
    healthy = phase_ok and displacement_ok and stepped and flag != TICK_FAULT
    state[nu_index + 7] = 0.0 if healthy else 1.0
    return flag


# ---------------------------------------------------------------- outputs
@njit_cached
def stored_frame(state, cdmp_params, frame_params, out):
    """The stack's R_WF output (9,) from its state: the frame of the tick."""
    rates = nominal_rates(state, cdmp_params)
    frame_columns(
        rates[3:6],
        rates[9:12],
        state[_DIRECTION],
        state[_FRAME : _FRAME + 9],
        state[_FRAME + 9] > 0.5,
        frame_params[MIN_SPEED],
        frame_params[MIN_NORMAL_ACCELERATION],
        out,
    )


@njit_cached
def state_orientation_tangent(state, cdmp_params, frame_params):
    """The stack's t_r output (3 floats) from its state, eq (17)."""
    rates = nominal_rates(state, cdmp_params)
    return orientation_tangent(
        rates[0:3], state[_DIRECTION], frame_params[MIN_ANGULAR_SPEED]
    )


_first_call_seconds: list = []


def warm_up(state, last_finite, K_l, kernel_args) -> float:
    """Run the stack's kernels once on copies; return the seconds it took.

    The first call in a process compiles the kernels (numba, a few seconds
    on this project's 2-core machine) or, with ``cache=True``, loads them
    from the cache next to this module (far less); later calls take
    microseconds.  :func:`first_call_seconds` keeps the first figure.
    The arrays have the types of the stack's calls (the state and inputs
    writable, K_l and the outputs' state read-only, as Drake hands them),
    so the simulation reuses what is compiled here.
    """
    start = time.perf_counter()
    x = np.array(state, dtype=float)
    gain = np.array(K_l, dtype=float)
    gain.setflags(write=False)
    stack_tick(
        x,
        np.zeros(6),
        x[0:3].copy(),
        x[6:10].copy(),
        gain,
        last_finite.copy(),
        *kernel_args,
    )
    frozen = x.copy()
    frozen.setflags(write=False)
    cdmp_params, frame_params = kernel_args[2], kernel_args[3]
    stored_frame(frozen, cdmp_params, frame_params, np.empty(9))
    state_orientation_tangent(frozen, cdmp_params, frame_params)
    elapsed = time.perf_counter() - start
    if not _first_call_seconds:
        _first_call_seconds.append(elapsed)
    return elapsed


def first_call_seconds() -> float | None:
    """Seconds of this process's first :func:`warm_up` (compile or cache load)."""
    return _first_call_seconds[0] if _first_call_seconds else None
