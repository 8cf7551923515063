"""Absolute/relative coordinates and the bimanual LWR 4 station."""

import numpy as np
import pytest

from kinrefine.diagrams.dual_lwr_scenario import (
    DualLwrScenario,
)
from kinrefine.diagrams.dual_lwr_station import (
    Push,
    simulate_dual_lwr,
)
from kinrefine.models.quaternions import quat_exp, quat_multiply
from kinrefine.systems.dual_arm import (
    PoseMotion,
    absolute_relative_motion,
    absolute_relative_poses,
    arm_motion,
    arm_poses,
    relative_wrench_pair,
)


def _random_quaternion(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def _same_rotation(a, b):
    return 1.0 - abs(float(np.dot(a, b)))


def test_round_trip_poses():
    rng = np.random.default_rng(4)
    for _ in range(50):
        p1, p2 = rng.normal(size=3), rng.normal(size=3)
        q1, q2 = _random_quaternion(rng), _random_quaternion(rng)
        p_a, q_a, p_r, q_r = absolute_relative_poses(p1, q1, p2, q2)
        dut = arm_poses(p_a, q_a, p_r, q_r)
        # Round-off of a few quaternion products: 1e-12 is 4000 ulp.
        np.testing.assert_allclose(dut[0], p1, atol=1e-12)
        np.testing.assert_allclose(dut[2], p2, atol=1e-12)
        assert _same_rotation(dut[1], q1) < 1e-12
        assert _same_rotation(dut[3], q2) < 1e-12
        assert q_r[0] >= 0.0
        # The definitions: midpoint, X_12 = X_W1^-1 X_W2.
        np.testing.assert_allclose(p_a, 0.5 * (p1 + p2), atol=1e-12)


def _trajectory(t, q0, q1):
    p1 = np.array((0.1 * t, 0.2 * np.sin(t), 0.3 * t * t))
    p2 = np.array((1.0 + np.cos(t), 0.5 * t, -t))
    r1 = quat_multiply(quat_exp(0.3 * np.array((t, 0.5 * t * t, 0.2))), q0)
    r2 = quat_multiply(quat_exp(0.4 * np.array((np.sin(t), t, -t * t))), q1)
    return p1, r1, p2, r2


def _numeric_motion(p, q, h):
    """V, A of sampled (p, q) at t-h, t, t+h by central differences."""
    q = [qq if np.dot(qq, q[1]) > 0 else -qq for qq in q]
    v = (p[2] - p[0]) / (2 * h)
    a = (p[2] - 2 * p[1] + p[0]) / h**2
    qd = (q[2] - q[0]) / (2 * h)
    qdd = (q[2] - 2 * q[1] + q[0]) / h**2
    qc = q[1] * np.array((1, -1, -1, -1))
    w = 2 * quat_multiply(qd, qc)[1:]
    alpha = 2 * quat_multiply(qdd, qc)[1:]
    return np.r_[w, v], np.r_[alpha, a]


def test_velocities_and_accelerations_match_finite_differences():
    rng = np.random.default_rng(7)
    q0, q1 = _random_quaternion(rng), _random_quaternion(rng)
    t, h = 0.7, 1e-4
    samples = [_trajectory(t + k * h, q0, q1) for k in (-1, 0, 1)]
    arms = []
    for i in (0, 1):
        V, A = _numeric_motion(
            [s[2 * i] for s in samples], [s[2 * i + 1] for s in samples], h
        )
        arms.append(
            PoseMotion(
                p=tuple(samples[1][2 * i]),
                q=tuple(samples[1][2 * i + 1]),
                V=tuple(V),
                A=tuple(A),
            )
        )
    absolute, relative = absolute_relative_motion(*arms)
    coordinates = [absolute_relative_poses(*s) for s in samples]
    for which, motion in ((0, absolute), (1, relative)):
        V, A = _numeric_motion(
            [c[2 * which] for c in coordinates],
            [c[2 * which + 1] for c in coordinates],
            h,
        )
        # Central differences at h = 1e-4: O(h^2) truncation and eps / h^2
        # round-off in the second difference, 1e-5 above both.
        np.testing.assert_allclose(motion.V, V, atol=1e-7)
        np.testing.assert_allclose(motion.A, A, atol=1e-5)
    # And the inverse map returns the arms' rates to round-off.
    back = arm_motion(absolute, relative)
    for arm, dut in zip(arms, back):
        np.testing.assert_allclose(dut.V, arm.V, atol=1e-12)
        np.testing.assert_allclose(dut.A, arm.A, atol=1e-12)


def test_relative_wrench_pair_is_internal():
    rng = np.random.default_rng(2)
    q1 = _random_quaternion(rng)
    p1, p2 = rng.normal(size=3), rng.normal(size=3)
    w1, w2 = relative_wrench_pair(q1, p1, p2, rng.normal(size=6))
    np.testing.assert_allclose(w1[3:] + w2[3:], 0.0, atol=1e-14)
    # Net moment about the world origin.
    moment = w1[:3] + np.cross(p1, w1[3:]) + w2[:3] + np.cross(p2, w2[3:])
    np.testing.assert_allclose(moment, 0.0, atol=1e-12)


@pytest.fixture(scope="module")
def hold():
    return simulate_dual_lwr(duration=0.5)


@pytest.fixture(scope="module")
def push():
    # 20 N on arm 1's pole tip, straight down (across the pole, with a
    # component along the carry's path), from 0.1 s for 1 s.
    hand = Push(arm=1, wrench_W=(0, 0, 0, 0, 0, -20.0), start=0.1, stop=1.1)
    return simulate_dual_lwr(push=hand, duration=1.3)


def test_arms_hold_without_push(hold):
    m = hold.metrics
    print("hold", m)
    assert m["finite"]
    assert m["tool_drift_max_m"] < 1e-4
    assert m["saturated_steps"] == 0


@pytest.mark.slow
def test_push_moves_the_pair_and_keeps_the_relative_pose(push):
    m = push.metrics
    print("push", m)
    scenario = DualLwrScenario()
    assert m["finite"]
    assert m["saturated_steps"] == 0
    # The socket's clearance (0.5 mm radial) and clearance / depth.
    assert m["relative_position_error_max_m"] < scenario.relative_position_tolerance_m
    assert m["relative_angle_error_max_rad"] < scenario.relative_angle_tolerance_rad
    # The pair moved: the pushed arm by centimetres, the absolute pose with it.
    assert m["tool_drift_max_m"] > 0.02
    assert m["absolute_displacement_m"] > 0.005
    # The stack followed: eq (23) advanced the phase, the learner moved W.
    assert m["progress_end"] > 0.05
    assert m["weights_change"] > 0.0
