"""The compiled kernels of the learning stack against the Python functions.

Most kernels are plain float arithmetic in the Python functions' order,
compiled without fastmath: they are compared exactly (tolerance 0).  Where
the Python runs numpy's SIMD exp or OpenBLAS sums, the kernels differ in
the last bits (see :mod:`kinrefine.systems.stack_kernel`); those tests
state their tolerance and its reason.
"""

import math

import numpy as np
import pytest

from kinrefine.models.quaternions import quat_log_relative
from kinrefine.systems import stack_kernel as sk
from kinrefine.systems.cdmp import STATE_SIZE, StepWeights, _transformation_rates
from kinrefine.systems.displacements import VARIANT_CALCS, checked_values
from kinrefine.systems.frenet_serret import frame_columns, orientation_tangent_floats
from kinrefine.systems.phase_controller import PhaseControllerParams, commanded_speed
from kinrefine.systems.rls_learner import RlsCore, RlsParams, rls_step

# Relative tolerance where the Python's psi comes from numpy's SIMD exp
# (1 ulp off the C library's for ~5 % of arguments) and its sums from
# OpenBLAS (another summation order): a few ulps of the result's scale.
LAST_BITS = 1e-14


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def _unit_quaternion(rng):
    q = rng.standard_normal(4)
    return q / np.linalg.norm(q)


def test_pairwise_sum_is_numpys(rng):
    for n in (*range(1, 40), 127, 128, 129, 300, 1000):
        a = rng.standard_normal(n) * 10.0 ** rng.uniform(-6, 6, n)
        assert sk.pairwise_sum(a, 0, n, 1) == a.sum(), n
    for n in (30, 50, 200):
        P = rng.standard_normal((n, n))
        assert sk.pairwise_sum(P.ravel(), 0, n, n + 1) == np.trace(P), n


def test_quat_log_relative_is_exact(rng):
    for _ in range(500):
        a = _unit_quaternion(rng)
        # Near-equal pairs exercise the small-angle branch and the flip.
        b = a + rng.choice((0.0, 1e-13, 1e-3)) * rng.standard_normal(4)
        b *= rng.choice((1.0, -1.0))
        assert sk.quat_log_relative(*a, *b) == quat_log_relative(a, b)


def test_transformation_rates_are_exact(rng):
    out = np.empty(13)
    for _ in range(200):
        y = rng.standard_normal(13)
        y[6:10] = _unit_quaternion(rng)
        f = 100.0 * rng.standard_normal(6)
        goal = np.concatenate((rng.standard_normal(3), _unit_quaternion(rng)))
        sk.transformation_rates(y, f, goal, 48.0, 576.0, out)
        expected = _transformation_rates(
            y.tolist(), f.tolist(), tuple(goal.tolist()), 48.0, 576.0
        )
        np.testing.assert_array_equal(out, expected)


def test_frame_columns_are_exact(rng):
    out = np.empty(9)
    cases = 0
    for _ in range(2000):
        v = rng.standard_normal(3) * 10.0 ** rng.uniform(-4, 0)
        a = rng.standard_normal(3) * 10.0 ** rng.uniform(-4, 1)
        if rng.uniform() < 0.05:
            a[rng.integers(3)] = np.nan
        direction = rng.choice((1.0, -1.0))
        R = np.linalg.qr(rng.standard_normal((3, 3)))[0]
        previous = R.flatten(order="F")
        has_previous = bool(rng.integers(2))
        defined = sk.frame_columns(
            tuple(v), tuple(a), direction, previous, has_previous, 1e-2, 1e-2, out
        )
        columns, expected_defined = frame_columns(
            v.tolist(),
            a.tolist(),
            direction,
            previous.tolist() if has_previous else None,
            1e-2,
            1e-2,
        )
        assert defined == expected_defined
        np.testing.assert_array_equal(out, columns)
        cases += 1
    assert cases == 2000


def test_orientation_tangent_is_exact(rng):
    for _ in range(300):
        w = rng.standard_normal(3) * 10.0 ** rng.uniform(-3, 0)
        direction = rng.choice((1.0, -1.0))
        assert sk.orientation_tangent(tuple(w), direction, 1e-2) == (
            orientation_tangent_floats(w.tolist(), direction, 1e-2)
        )


def _tool_and_tangents(rng):
    F_T = rng.standard_normal(6) * 10.0
    p_WT = rng.standard_normal(3)
    q_WT = _unit_quaternion(rng)
    x = np.zeros(STATE_SIZE)
    x[0:3] = p_WT + 0.01 * rng.standard_normal(3)
    x[6:10] = q_WT + 0.01 * rng.standard_normal(4)
    x[6:10] /= np.linalg.norm(x[6:10])
    t_p = tuple(_unit_quaternion(rng)[:3] / np.linalg.norm(_unit_quaternion(rng)[:3]))
    t_p = tuple((np.array(t_p) / np.linalg.norm(t_p)).tolist())
    t_r = (0.0, 0.0, 0.0) if rng.uniform() < 0.3 else t_p[::-1]
    return F_T, p_WT, q_WT, x, t_p, t_r


def test_commanded_speed_is_exact(rng):
    params = PhaseControllerParams(k3=500.0, k4=1000.0)
    array = sk.phase_parameters(params)
    d = np.empty(6)
    for _ in range(500):
        F_T, p_WT, q_WT, x, t_p, t_r = _tool_and_tangents(rng)
        direction = rng.choice((1.0, -1.0))
        expected = commanded_speed(
            "wrench", [F_T.tolist(), q_WT.tolist(), t_p, t_r], params, direction
        )
        assert sk.commanded_speed(0, F_T, q_WT, d, t_p, t_r, array, direction) == (
            expected
        )
        values = [p_WT.tolist(), q_WT.tolist(), x[0:3].tolist(), x[6:10].tolist()]
        expected = commanded_speed(
            "displacement", [*values, t_p, t_r], params, direction
        )
        sk.pose_displacement(p_WT, q_WT, x, d)
        assert sk.commanded_speed(1, F_T, q_WT, d, t_p, t_r, array, direction) == (
            expected
        )


def test_displacements_are_exact(rng):
    out = np.empty(6)
    for _ in range(300):
        F_T, p_WT, q_WT, x, t_p, t_r = _tool_and_tangents(rng)
        pose = [p_WT.tolist(), q_WT.tolist(), x[0:3].tolist(), x[6:10].tolist()]
        inputs = {
            "d": pose,
            "d_prime": [F_T.tolist(), q_WT.tolist(), t_p, t_r],
            "d_double_prime": [*pose, t_p, t_r],
            "d_normal": [*pose, t_p],
        }
        for name, code in sk.VARIANT_CODES.items():
            sk.displacement(code, F_T, p_WT, q_WT, x, t_p, t_r, out)
            np.testing.assert_array_equal(out, VARIANT_CALCS[name](inputs[name]))


def test_input_checks_are_checked_values(rng):
    slots = {
        ("phase", 0): (1,),
        ("phase", 1): (1, 3),
        ("displacement", 0): (1, 3),
        ("displacement", 1): (1,),
        ("displacement", 2): (1, 3),
    }
    for _ in range(400):
        F_T, p_WT, q_WT, x, t_p, t_r = _tool_and_tangents(rng)
        spoil = rng.integers(5)
        if spoil == 0:
            F_T[rng.integers(6)] = np.inf
        elif spoil == 1:
            p_WT[rng.integers(3)] = np.nan
        elif spoil == 2:
            q_WT *= rng.choice((0.98, 1.02, 0.995))
        elif spoil == 3:
            x[6:10] *= 1.05
        values = {
            "F_T": F_T.tolist(),
            "p_WT": p_WT.tolist(),
            "quaternion_WT": q_WT.tolist(),
            "p_WD": x[0:3].tolist(),
            "quaternion_WD": x[6:10].tolist(),
            "t_p": list(t_p),
            "t_r": list(t_r),
        }
        pose = ["p_WT", "quaternion_WT", "p_WD", "quaternion_WD"]
        names = {
            ("phase", 0): ["F_T", "quaternion_WT", "t_p", "t_r"],
            ("phase", 1): [*pose, "t_p", "t_r"],
            ("displacement", 0): pose,
            ("displacement", 1): ["F_T", "quaternion_WT", "t_p", "t_r"],
            ("displacement", 2): [*pose, "t_p", "t_r"],
        }

        def ok(key, names=names, values=values):
            return (
                checked_values([values[n] for n in names[key]], slots[key]) is not None
            )

        for mode in (0, 1):
            for variant in (0, 1, 2):
                phase_ok, displacement_ok = sk.inputs_valid(
                    mode, variant, F_T, p_WT, q_WT, x, t_p, t_r
                )
                assert phase_ok == ok(("phase", mode))
                assert displacement_ok == ok(("displacement", variant))


def test_nominal_rates_and_forcing_vector(dmp, rng):
    params = sk.cdmp_parameters(dmp)
    c, neg_h = dmp.kernels.c, np.array(dmp._neg_h)
    x = dmp.initial_state()
    out = np.empty(dmp.num_kernels)
    for k in range(3000):
        x = dmp.step(x, 1.0, 1e-3)
        if k % 50:
            continue
        V, A = dmp.nominal_rates(x)
        np.testing.assert_array_equal(sk.nominal_rates(x, params), (*V, *A))
        sk.forcing_vector(x[13], c, neg_h, out)
        # numpy's SIMD exp (see LAST_BITS).
        np.testing.assert_allclose(
            out, dmp.kernels.forcing_vector(x[13]), rtol=LAST_BITS, atol=0.0
        )


@pytest.mark.parametrize("profile", ["constant", "varying"])
def test_cdmp_step_matches_to_the_last_bits(dmp, rng, profile):
    n = dmp.num_kernels
    weights = dmp.weights_vector()[: 7 * n + 7].copy()
    if profile == "varying":
        weights[6 * n : 7 * n] = rng.uniform(0.5, 1.5, n)
    pair = (StepWeights(weights, n),) * 2
    params = sk.cdmp_parameters(dmp)
    c, neg_h = dmp.kernels.c, np.array(dmp._neg_h)
    y = np.empty(STATE_SIZE)
    x = dmp.initial_state()
    error = np.zeros(STATE_SIZE)
    scale = np.zeros(STATE_SIZE)
    for k in range(2000):
        # Forward, back (a direction switch), faster forward (another).
        nu = (0.0, 1.3, -0.7, 1.9)[(k // 200) % 4]
        expected = dmp.step(x, nu, 1e-3, pair)
        sk.cdmp_step(x, nu, 1e-3, weights, c, neg_h, params, y)
        if nu == 0.0:
            np.testing.assert_array_equal(y, expected)
        error = np.maximum(error, np.abs(y - expected))
        scale = np.maximum(scale, np.abs(expected))
        # The Python's state goes on, so the errors do not accumulate.
        x = expected
    # numpy's SIMD exp and OpenBLAS's order in psi @ stacked: each entry
    # within LAST_BITS of its largest magnitude over the run (the
    # accelerations, up to 300, are differences of terms of that size).
    assert np.all(error <= LAST_BITS * scale)


def test_rls_step_matches_to_the_last_bits(rng):
    n = 30
    for forgetting in (1.0, 0.99):
        A = rng.standard_normal((n, n))
        P = A @ A.T / n
        W = 100.0 * rng.standard_normal((n, 6))
        expected_P, expected_W = P.copy(), W.copy()
        for _ in range(50):
            x = np.abs(rng.standard_normal(n)) * 0.1
            d = 1e-3 * rng.standard_normal(6)
            K_l = np.full(6, 288.0)
            rls_step(expected_W, expected_P, x, d, K_l, forgetting, 2.0 * n)
            sk.rls_step(W, P, x, d, K_l, forgetting, 2.0 * n)
        # OpenBLAS's order in P @ x and x @ Px, over 50 updates (LAST_BITS).
        np.testing.assert_allclose(P, expected_P, rtol=0.0, atol=LAST_BITS)
        np.testing.assert_allclose(W, expected_W, rtol=0.0, atol=100.0 * LAST_BITS)


@pytest.mark.parametrize("regressor", ["kernel", "filtered", "augmented"])
def test_learner_update_and_the_switch(dmp, rng, regressor):
    params = RlsParams(K_l=(288.0,) * 3 + (576.0,) * 3, regressor=regressor)
    core = RlsCore(dmp, params, 1e-3)
    rls = sk.rls_parameters(params, dmp, 1e-3)
    c, neg_h = dmp.kernels.c, np.array(dmp._neg_h)
    K_l = np.asarray(params.K_l)
    expected = core.initial_state()
    state = expected.copy()
    s = 1.0
    for _ in range(300):
        s *= 0.998
        d = 1e-3 * rng.standard_normal(6)
        core.update(
            expected,
            0.8,
            1.0,
            lambda s=s: dmp.kernels.forcing_vector(s),
            lambda d=d: d,
            K_l,
        )
        flag = sk.learner_update(state, 0.8, 1.0, s, d, K_l, c, neg_h, rls, dmp.tau)
        assert flag == sk.TICK_DONE
    # The weights have moved; the match is to OpenBLAS's and numpy's exp's
    # last bits (LAST_BITS of the weights' scale).
    assert state[core.dirty_index] == 1.0
    scale = np.abs(expected).max()
    np.testing.assert_allclose(state, expected, rtol=0.0, atol=LAST_BITS * scale)
    assert state.size == core.size
    psi = state[core._psi]
    if regressor == "augmented":
        # The augmented error's filter ran (and matches, above).
        assert np.abs(psi).max() > 0.0
    else:
        assert not np.any(psi)
    before = state.copy()
    flag = sk.learner_update(state, -0.5, 1.0, s, d, K_l, c, neg_h, rls, dmp.tau)
    assert flag == sk.TICK_SWITCH
    np.testing.assert_array_equal(state, before)


def test_warm_up_reports_the_first_call():
    assert sk.first_call_seconds() is None or sk.first_call_seconds() > 0.0
    assert math.isfinite(sk.first_call_seconds() or 0.0)
