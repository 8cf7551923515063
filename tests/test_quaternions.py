"""Quaternion algebra of eqs (6)-(7) and the double cover."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from kinrefine.models.quaternions import (
    make_sign_continuous,
    quat_conjugate,
    quat_exp,
    quat_exp_array,
    quat_log,
    quat_log_array,
    quat_multiply,
    rotation_angle_between,
)

# Rotation vectors within the principal range: |r| < pi/2 for the half
# rotation vector that eq (7) takes, i.e. rotations of less than pi.
half_rotvecs = arrays(
    float,
    3,
    elements=st.floats(-0.9, 0.9, allow_nan=False),
).filter(lambda r: np.linalg.norm(r) < 1.55)


@given(half_rotvecs)
@settings(max_examples=200, deadline=None)
def test_log_inverts_exp(r):
    # Round-off of atan2/sin/cos: a few ulps of the angle.
    np.testing.assert_allclose(quat_log(quat_exp(r)), r, atol=1e-12)


@given(half_rotvecs)
@settings(max_examples=200, deadline=None)
def test_log_takes_the_short_way(r):
    q = quat_exp(r)
    np.testing.assert_allclose(quat_log(-q), quat_log(q), atol=1e-12)


def test_exp_is_a_unit_quaternion_of_the_right_angle():
    r = np.array([0.3, -0.2, 0.1])
    q = quat_exp(r)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-15
    # exp(r) rotates by 2 |r| (eq 7 takes half the rotation vector).
    assert abs(2.0 * np.arccos(q[0]) - 2.0 * np.linalg.norm(r)) < 1e-12


def test_zero_rotation():
    np.testing.assert_array_equal(quat_exp(np.zeros(3)), [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(quat_log(np.array([1.0, 0.0, 0.0, 0.0])), np.zeros(3))


def test_product_with_conjugate_is_identity():
    q = quat_exp(np.array([0.4, 0.1, -0.3]))
    np.testing.assert_allclose(
        quat_multiply(q, quat_conjugate(q)), [1, 0, 0, 0], atol=1e-15
    )


def test_array_forms_match_scalar_forms():
    rng = np.random.default_rng(3)
    r = rng.uniform(-0.7, 0.7, size=(20, 3))
    q = quat_exp_array(r)
    for k in range(20):
        np.testing.assert_allclose(q[k], quat_exp(r[k]), atol=1e-15)
        np.testing.assert_allclose(quat_log_array(q)[k], quat_log(q[k]), atol=1e-15)


def test_sign_continuity_undoes_random_flips():
    r = np.linspace(0.0, 1.4, 50)[:, None] * np.array([0.6, 0.0, 0.8])
    q = quat_exp_array(r)
    signs = np.random.default_rng(0).choice([-1.0, 1.0], size=50)
    signs[0] = 1.0
    np.testing.assert_array_equal(make_sign_continuous(q * signs[:, None]), q)


def test_rotation_angle_between():
    q_a = quat_exp_array(np.array([[0.0, 0.0, 0.25]]))
    q_b = np.array([[1.0, 0.0, 0.0, 0.0]])
    np.testing.assert_allclose(rotation_angle_between(q_a, q_b), [0.5], atol=1e-15)
    np.testing.assert_allclose(rotation_angle_between(q_a, -q_a), [0.0], atol=1e-7)
