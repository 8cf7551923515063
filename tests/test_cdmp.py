"""The bidirectional, speed-scaled CDMP of Section II."""

import math

import numpy as np
import pytest

from kinrefine.diagrams.metrics import path_deviation, reproduction_error
from kinrefine.models.quaternions import rotation_angle_between
from kinrefine.systems.cdmp import IDX, CartesianDmp
from kinrefine.systems.schedules import PiecewiseConstantNu

DT = 1e-3


# Reproduction of the bundled demonstration (5 s, 1 kHz, position and
# orientation moving).  The fit is deterministic; measured RMS errors are
# 55 / 12 / 2.0 um and 2.3e-5 / 6.1e-6 / 1.2e-6 rad for N = 20 / 30 / 50, and
# they fall as about N^-3.5.  Each bound is ~2.5x the measurement: loose
# enough for LAPACK differences between machines, tight enough to catch a
# fit that lost an order of convergence.  Even the N = 20 bound (0.1 mm) is
# the ISO 9283 repeatability of a Franka Panda.
@pytest.mark.parametrize(
    ("num_kernels", "position_rms_bound", "orientation_rms_bound"),
    [(20, 1.4e-4, 6e-5), (30, 3e-5, 1.5e-5), (50, 5e-6, 3e-6)],
)
def test_reproduces_the_demonstration(
    demo, num_kernels, position_rms_bound, orientation_rms_bound
):
    dut = CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=num_kernels)
    error = reproduction_error(dut, demo.t, demo.p, demo.q)
    assert error.position_rms < position_rms_bound
    assert error.orientation_rms < orientation_rms_bound


def test_more_kernels_fit_better(demo):
    errors = [
        reproduction_error(
            CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=n),
            demo.t,
            demo.p,
            demo.q,
        ).position_rms
        for n in (10, 20, 40)
    ]
    assert errors[0] > 3.0 * errors[1] > 9.0 * errors[2]


def test_double_cover_flips_fit_exactly_as_the_continuous_demo(demo, dmp):
    signs = np.where(np.arange(demo.t.shape[0]) % 3 == 1, -1.0, 1.0)
    dut = CartesianDmp.fit(demo.t, demo.p, demo.q * signs[:, None], num_kernels=30)
    # Sign flips are undone before fitting: the weights are bit-identical.
    np.testing.assert_array_equal(dut.weights_vector(), dmp.weights_vector())


def test_nu_two_traverses_the_path_in_half_the_time(dmp):
    slow = dmp.rollout(DT, 1.0)
    fast = dmp.rollout(DT, 2.0)
    assert fast.t[-1] == pytest.approx(slow.t[-1] / 2.0, abs=DT)
    # Same path: each fast sample is within 1e-4 m of the slow path, and at
    # equal progress the poses agree (RK4 at 1 and 2 ms: about 1e-12 m).
    deviation = path_deviation(fast.p, fast.q, slow.p, slow.q)
    assert deviation.position_max < 1e-4
    np.testing.assert_allclose(fast.p, slow.p[::2], atol=1e-4)
    np.testing.assert_allclose(fast.progress, slow.progress[::2], atol=1e-12)


def test_nu_zero_holds_the_pose_exactly(dmp):
    x = dmp.initial_state()
    for _ in range(1200):
        x = dmp.step(x, 1.0, DT)
    held = x.copy()
    for _ in range(500):
        x = dmp.step(x, 0.0, DT)
    np.testing.assert_array_equal(x[:14], held[:14])
    np.testing.assert_array_equal(x[IDX.V], np.zeros(6))


@pytest.fixture(scope="module")
def there_and_back(dmp):
    """Forward to mid-path, back to the start (and past it), then to the end."""
    forward = dmp.rollout(DT, 1.0, duration=6.0)
    schedule = PiecewiseConstantNu(times=(0.0, 2.5, 5.5), values=(1.0, -1.0, 1.0))
    return forward, dmp.rollout(DT, schedule, duration=12.0)


def test_backward_leg_retraces_the_forward_path(there_and_back):
    forward, rollout = there_and_back
    backward = rollout.direction < 0
    deviation = path_deviation(
        rollout.p[backward], rollout.q[backward], forward.p, forward.q
    )
    # Paper requirement, issue 2: 1 mm and 0.5 deg.  Measured 0.06 mm and
    # 0.008 deg: the forward and reverse fits differ by their fit errors.
    assert deviation.position_max < 1e-3
    assert math.degrees(deviation.orientation_max) < 0.5


def test_pose_is_continuous_and_velocity_reverses_at_each_switch(there_and_back):
    _, rollout = there_and_back
    switches = np.flatnonzero(np.diff(rollout.direction)) + 1
    assert switches.size == 2
    speed = np.linalg.norm(rollout.v, axis=1)
    # No jump: one step moves the pose by at most max speed x dt.
    step = np.linalg.norm(np.diff(rollout.p, axis=0), axis=1)
    assert step.max() <= speed.max() * DT * 1.01
    angle_step = rotation_angle_between(rollout.q[1:], rollout.q[:-1])
    assert angle_step.max() <= np.linalg.norm(rollout.w, axis=1).max() * DT * 1.01
    for k in switches:
        before, after = rollout.v[k - 1], rollout.v[k]
        assert np.dot(before, after) < 0.0
        # Eq (13): z_bar = -z, so |v| is the same on both sides up to what
        # one step of acceleration changes (the samples are a step apart).
        one_step = np.linalg.norm(rollout.a[k - 1 : k + 1], axis=1).max() * DT
        assert abs(np.linalg.norm(after) - np.linalg.norm(before)) <= 1.5 * one_step


def test_switch_maps_the_phase_by_eq_12(dmp):
    x = dmp.initial_state()
    for _ in range(1700):
        x = dmp.step(x, 1.0, DT)
    y = dmp.switch_direction(x)
    # docs/method.md, slip 1: s * s_bar = exp(-alpha_s), with the phase constant.
    assert x[IDX.s] * y[IDX.s] == pytest.approx(math.exp(-dmp.gains.alpha_s), rel=1e-15)
    np.testing.assert_array_equal(y[IDX.z], -x[IDX.z])
    np.testing.assert_array_equal(y[IDX.eta], -x[IDX.eta])
    assert dmp.progress(y[IDX.s], y[IDX.direction]) == pytest.approx(
        dmp.progress(x[IDX.s], x[IDX.direction]), abs=1e-14
    )
    back = dmp.switch_direction(y)
    assert back[IDX.s] == pytest.approx(x[IDX.s], rel=1e-15)


def test_switch_inside_a_rollout_obeys_eq_12(there_and_back, dmp):
    _, rollout = there_and_back
    k = int(np.flatnonzero(np.diff(rollout.direction))[0]) + 1
    # The phase just before the switch and just after it, one step apart:
    # s_bar(after) = exp(-alpha_s) / s(before) advanced by one reverse step.
    s_before, s_after = rollout.s[k - 1], rollout.s[k]
    one_step = math.exp(-dmp.gains.alpha_s * DT / dmp.tau)
    assert s_before * s_after == pytest.approx(
        math.exp(-dmp.gains.alpha_s) * one_step, rel=1e-12
    )


@pytest.mark.parametrize("nu", [1.0, -1.0])
def test_holds_at_either_end_of_the_path(dmp, demo, nu):
    # Forward past the end (nu = 1 for 2 tau) or backward from the start.
    rollout = dmp.rollout(DT, nu, duration=2.0 * dmp.tau)
    end = demo.p[-1] if nu > 0 else demo.p[0]
    settled = rollout.t > 1.6 * dmp.tau
    # The end is an exact rest point of the fit (x(s_end) W = 0): the pose
    # settles on the demonstrated end pose to within 1 um and stays there.
    assert np.linalg.norm(rollout.p[settled] - end, axis=1).max() < 1e-6
    assert np.abs(rollout.progress[-1] - (1.0 if nu > 0 else 0.0)) < 1e-12


def test_velocity_and_acceleration_outputs_are_derivatives(dmp):
    # Stays inside the path (progress 0.4 + 1.7 x 1.5 / 5 = 0.91): where the
    # phase stops at the end, f stops changing and the jerk jumps.
    rollout = dmp.rollout(DT, PiecewiseConstantNu((0.0, 2.0), (1.0, 1.7)), duration=3.5)
    # nu steps at t = 2 s, so the velocity jumps there: skip that sample's
    # neighbourhood and the ends, where central differences do not apply.
    jump = round(2.0 / DT)
    mask = np.ones(rollout.t.shape[0], bool)
    mask[:2] = mask[-2:] = False
    mask[jump - 2 : jump + 3] = False
    # Central differences: error O(dt^2 |p'''|), about 1e-7 m/s and 1e-6 m/s^2.
    v_numeric = np.gradient(rollout.p, rollout.t, axis=0)
    np.testing.assert_allclose(rollout.v[mask], v_numeric[mask], atol=2e-6)
    a_numeric = np.gradient(rollout.v, rollout.t, axis=0)
    np.testing.assert_allclose(rollout.a[mask], a_numeric[mask], atol=2e-5)


def test_speed_profile_scales_the_speed(dmp):
    # A profile nu(s) = 0.5 everywhere is equivalent to commanding nu = 0.5.
    half = dmp.with_weights(_with_profile(dmp, 0.5))
    a = half.rollout(DT, 1.0, duration=4.0)
    b = dmp.rollout(DT, 0.5, duration=4.0)
    np.testing.assert_allclose(a.p, b.p, atol=1e-12)


def _with_profile(dmp, value):
    weights = dmp.weights_vector().copy()
    n = dmp.num_kernels
    size = 7 * n + 7
    for offset in (0, size):
        weights[offset + 6 * n : offset + 7 * n] = value
    return weights


def test_weights_vector_round_trips(dmp):
    dut = dmp.with_weights(dmp.weights_vector())
    np.testing.assert_array_equal(dut.weights_vector(), dmp.weights_vector())
    with pytest.raises(ValueError, match="weights vector must have shape"):
        dmp.unpack_weights(np.zeros(5))


def test_nominal_rates_are_the_motion_at_unit_nu(dmp):
    x = dmp.initial_state()
    for _ in range(1500):
        x = dmp.step(x, 0.6, DT)
    moving = x.copy()
    V, A = dmp.nominal_rates(moving)
    # At constant nu the actual velocity is nu times the nominal one and the
    # acceleration nu^2 times (the profile is 1).
    np.testing.assert_allclose(moving[IDX.V], 0.6 * V, rtol=1e-12)
    np.testing.assert_allclose(moving[IDX.A], 0.36 * A, rtol=1e-12)
    # Stopped, the actual rates vanish but the nominal ones are unchanged.
    stopped = dmp.step(moving, 0.0, DT)
    assert not np.any(stopped[IDX.V])
    np.testing.assert_array_equal(dmp.nominal_rates(stopped)[0], V)
    # Reversed, the nominal velocity points the other way along the path.
    reversed_ = dmp.switch_direction(moving)
    np.testing.assert_allclose(dmp.nominal_rates(reversed_)[0], -V, rtol=1e-15)


def test_speed_profile_stays_positive_and_the_replay_finishes(dmp):
    # An operator who slows into the end: nu falls linearly to 0.06 at the
    # end (kept: above min_nu).  Unbounded least squares puts the last
    # kernel's weight below zero and the replay stalls short of the end.
    progress = np.linspace(0.0, 1.0, 3001)
    nu = np.where(progress < 0.8, 1.0, 1.0 - (progress - 0.8) / 0.2 * 0.94)
    dut = dmp.with_speed_profile(progress, nu)
    assert dut.forward.w_nu.min() >= 0.05
    assert dut.reverse.w_nu.min() >= 0.05
    # The profile follows the samples where they are (within 10 %) ...
    check = np.array([0.2, 0.5, 0.85, 0.9])
    expected = np.interp(check, progress, nu)
    np.testing.assert_allclose(dut.speed_profile(check), expected, rtol=0.1)
    # ... and the replay reaches the end of the path.
    replay = dut.rollout(DT, 1.0, duration=3.0 * dmp.tau)
    assert replay.progress[-1] == pytest.approx(1.0, abs=1e-12)


def test_a_policy_starts_where_its_path_starts(dmp):
    # Fitted: the reverse CDMP comes to rest on the demonstration's start.
    np.testing.assert_array_equal(dmp.initial_state()[IDX.p], dmp.forward.p0)
    np.testing.assert_array_equal(dmp.initial_state()[IDX.q], dmp.forward.q0)
    # A learner moves the start by the reverse CDMP's weights at its end
    # (rls_learner, "End pose"), never p0: 5 mm along y here, the last
    # kernel's weights (the one active at s_end) raised by that times
    # alpha_z beta_z over its normalised activation.
    _, reverse = dmp.unpack_weights(dmp.weights_vector())
    activation = dmp.kernels.forcing_vector(dmp.gains.phase_at_end)
    ab = dmp.gains.alpha_z * dmp.gains.beta_z
    W = reverse.W.copy()
    W[:, 1] += 0.005 * ab * activation / (activation @ activation)
    vector = dmp.weights_vector().copy()
    n = dmp.num_kernels
    start = 7 * n + 7  # the reverse's block follows the forward's
    vector[start : start + 6 * n] = W.ravel()
    moved = dmp.with_weights(vector)
    p_rest, _ = moved.end_pose(-1)
    np.testing.assert_allclose(p_rest - dmp.forward.p0, (0.0, 0.005, 0.0), atol=1e-12)
    # The forward CDMP starts there (its p0 still the demonstration's), and
    # its path, sampled as resynchronised() samples it, from the same pose.
    assert np.array_equal(moved.forward.p0, dmp.forward.p0)
    np.testing.assert_array_equal(moved.initial_state()[IDX.p], p_rest)
    _, p, _ = moved.path_samples(1, 11)
    np.testing.assert_array_equal(p[0], p_rest)
