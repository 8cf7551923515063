"""The simulated operator: target path, spring-damper hand, plan and noise."""

import math

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from kinrefine.models.demonstrations import peg_in_hole_approach
from kinrefine.models.quaternions import quat_exp, rotation_angle_between
from kinrefine.systems.cdmp import CartesianDmp
from kinrefine.systems.human_operator import (
    OPERATOR_IDX,
    PUSH_CHORD,
    HumanOperator,
    Leg,
    OperatorParams,
    TargetPath,
    hand_wrench,
    validate_plan,
)
from kinrefine.systems.operator_perception import OperatorPerception

DT = 1e-3
# No tremor, and the exact path (the law is checked against the intended
# path; tests/test_operator_perception.py checks the perceived one).
QUIET = {
    "force_noise_std": 0.0,
    "torque_noise_std": 0.0,
    "perception": OperatorPerception.exact(),
}
# These tests set the delayed observation directly: anchor the pull there.
DELAYED = {"anticipate": False}
# 90 deg about world z over the path: slerp has a closed form to compare with.
Q_END = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))
# The progress knots on which the push direction is tabulated (documented in
# HumanOperator chord_directions: 401 knots, looked up
# piecewise-constant, the last interval closed at 1).
CHORD_KNOTS = np.linspace(0.0, 1.0, 401)


@pytest.fixture(scope="module")
def line():
    """0.4 m along x while turning 90 deg about z."""
    return TargetPath(
        progress=[0.0, 1.0],
        p=[[0.0, 0.0, 0.0], [0.4, 0.0, 0.0]],
        q=[[1.0, 0.0, 0.0, 0.0], Q_END],
    )


@pytest.fixture(scope="module")
def rollout():
    demo = peg_in_hole_approach()
    dmp = CartesianDmp.fit(demo.t, demo.p, demo.q, num_kernels=30)
    return dmp, dmp.rollout(1e-3, 1.0)


def _fix(dut, context, p=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0), V=None, progress=0.0):
    dut.get_p_WT_input_port().FixValue(context, np.asarray(p, dtype=float))
    dut.get_quaternion_WT_input_port().FixValue(context, np.asarray(q, dtype=float))
    dut.get_V_WT_input_port().FixValue(
        context, np.zeros(6) if V is None else np.asarray(V, dtype=float)
    )
    dut.get_progress_input_port().FixValue(context, [float(progress)])


def _simulator(dut, **inputs):
    context = dut.CreateDefaultContext()
    _fix(dut, context, **inputs)
    return Simulator(dut, context), context


def _state(context):
    return context.get_discrete_state_vector().value()


def _log_run(dut, duration, **inputs):
    """Wrench_W, wrench_T, hand_progress, leg logged every tick, fixed inputs."""
    builder = DiagramBuilder()
    builder.AddSystem(dut)
    loggers = [
        LogVectorOutput(dut.GetOutputPort(name), builder, publish_period=DT)
        for name in ("wrench_W", "wrench_T", "hand_progress", "leg")
    ]
    diagram = builder.Build()
    simulator = Simulator(diagram)
    _fix(
        dut, dut.GetMyMutableContextFromRoot(simulator.get_mutable_context()), **inputs
    )
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    return [logger.FindLog(context).data().T for logger in loggers]


# ------------------------------------------------------------ TargetPath
def test_slerp_midpoint_and_interpolation(line):
    p, q = line.pose(0.5)
    # Linear interpolation and slerp of 90 deg at 1/2: 45 deg about z.  The
    # tolerance is a few ulps of the float arithmetic.
    np.testing.assert_allclose(p, (0.2, 0.0, 0.0), rtol=0.0, atol=1e-15)
    expected = (math.cos(math.pi / 8), 0.0, 0.0, math.sin(math.pi / 8))
    np.testing.assert_allclose(q, expected, rtol=0.0, atol=1e-15)
    # Against Drake's slerp at other fractions (independent implementation).
    start = Quaternion(1.0, 0.0, 0.0, 0.0)
    end = Quaternion(*Q_END)
    for u in (0.1, 0.37, 0.9):
        _, q = line.pose(u)
        np.testing.assert_allclose(q, start.slerp(u, end).wxyz(), atol=1e-14)


def test_clamping_and_velocity(line):
    for outside, end in ((-0.3, 0.0), (1.7, 1.0)):
        for got, want in zip(line.pose(outside), line.pose(end)):
            np.testing.assert_array_equal(got, want)
        # The clamped pose does not move: zero rates outside [0, 1].
        for rate in line.velocity(outside):
            np.testing.assert_array_equal(rate, np.zeros(3))
    dp, omega = line.velocity(0.3)
    # The derivative of the interpolant: exact up to rounding.
    np.testing.assert_allclose(dp, (0.4, 0.0, 0.0), atol=1e-15)
    np.testing.assert_allclose(omega, (0.0, 0.0, math.pi / 2), atol=1e-14)


def test_velocity_is_the_derivative_of_the_pose(rollout):
    _, data = rollout
    path = TargetPath.from_rollout(data)
    h = 1e-6
    for sigma in (0.2001, 0.5503, 0.8707):
        dp, omega = path.velocity(sigma)
        (p_minus, q_minus), (p_plus, q_plus) = (
            path.pose(sigma - h),
            path.pose(sigma + h),
        )
        # Within one segment (width 2e-4 > 2h) the interpolant is linear in
        # position and constant-rate in orientation, so the central
        # difference is exact up to rounding / h: 1e-16 / 1e-6 -> 1e-9.
        np.testing.assert_allclose((p_plus - p_minus) / (2 * h), dp, atol=1e-8)
        rotvec = 2.0 * _half_rotvec(q_plus, q_minus)
        np.testing.assert_allclose(rotvec / (2 * h), omega, atol=1e-8)


def _half_rotvec(q_a, q_b):
    angle = rotation_angle_between(q_a, q_b)
    relative = Quaternion(q_a).multiply(Quaternion(q_b).inverse()).wxyz()
    if relative[0] < 0:
        relative = -relative
    axis = relative[1:] / max(np.linalg.norm(relative[1:]), 1e-300)
    return 0.5 * angle * axis


def test_from_rollout_reproduces_the_rollout(rollout):
    dmp, data = rollout
    path = TargetPath.from_rollout(data)
    assert path.num_knots == data.t.shape[0]
    for k in (0, 1234, 2500, 4999, data.t.shape[0] - 1):
        p, q = path.pose(data.progress[k])
        # At a knot the interpolant is the knot; normalising a unit
        # quaternion changes it by rounding only.
        np.testing.assert_allclose(p, data.p[k], atol=1e-14)
        np.testing.assert_allclose(q, data.q[k], atol=1e-14)
    np.testing.assert_array_equal(path.pose(1.0)[0], data.p[-1])
    # A rollout with a stop and a hold after the end traces the same path
    # at the same progress: the repeated samples are dropped.
    held = dmp.rollout(1e-3, lambda t: 0.0 if 1.0 <= t < 1.5 else 1.0, duration=6.0)
    again = TargetPath.from_rollout(held)
    np.testing.assert_array_equal(again.progress, path.progress)
    np.testing.assert_array_equal(again.p, path.p)


def test_from_rollout_rejects_partial_and_reverse_rollouts(rollout):
    dmp, _ = rollout
    with pytest.raises(ValueError, match="progress 1"):
        TargetPath.from_rollout(dmp.rollout(1e-3, 1.0, duration=2.0))
    with pytest.raises(ValueError, match="direction"):
        TargetPath.from_rollout(
            dmp.rollout(1e-3, lambda t: 1.0 if t < 1.0 else -1.0, duration=6.0)
        )


def _window(sigma, start, end, ramp=0.1):
    """1 on [start, end], raised-cosine ramps of width ``ramp`` outside it."""
    if sigma < start - ramp or sigma > end + ramp:
        return 0.0
    if sigma < start:
        return 0.5 - 0.5 * math.cos(math.pi * (sigma - start + ramp) / ramp)
    if sigma > end:
        return 0.5 + 0.5 * math.cos(math.pi * (sigma - end) / ramp)
    return 1.0


def test_displaced_target_offsets(rollout):
    _, data = rollout
    base = TargetPath.from_rollout(data)
    axis_p = np.array([0.0, 1.0, 0.0])
    axis_r = np.array([1.0, 0.0, 0.0])
    # 20 mm and 10 deg over the middle section, 10 mm at the end.
    dut = TargetPath.displaced(
        base,
        lambda s: (
            0.020 * _window(s, 0.4, 0.6) * axis_p
            + 0.010 * _window(s, 0.95, 1.0, ramp=0.05) * np.array([0.0, 0.0, 1.0])
        ),
        lambda s: math.radians(10.0) * _window(s, 0.4, 0.6) * axis_r,
    )
    for sigma, offset, angle in (
        (0.5, 0.020, 10.0),
        (1.0, 0.010, 0.0),
        (0.1, 0.0, 0.0),
    ):
        p, q = dut.pose(sigma)
        p_base, q_base = base.pose(sigma)
        # Offsets are exact at knots (sigma = 0.5, 1, 0.1 are knots of a 1 ms
        # rollout of a 5 s policy, up to rounding of the progress).
        assert np.linalg.norm(p - p_base) == pytest.approx(offset, abs=1e-9)
        assert math.degrees(rotation_angle_between(q, q_base)) == pytest.approx(
            angle, abs=1e-6
        )
    # The rotation is applied in the world frame: q = exp(r/2) * q_base.
    p, q = dut.pose(0.5)
    _, q_base = base.pose(0.5)
    expected = Quaternion(quat_exp(0.5 * math.radians(10.0) * axis_r)).multiply(
        Quaternion(q_base)
    )
    np.testing.assert_allclose(q, expected.wxyz(), atol=1e-9)


def test_target_path_validation():
    with pytest.raises(ValueError, match="strictly increasing"):
        TargetPath(
            progress=[0.0, 0.5, 0.5, 1.0], p=np.zeros((4, 3)), q=[[1, 0, 0, 0]] * 4
        )
    with pytest.raises(ValueError, match="from 0 to 1"):
        TargetPath(progress=[0.0, 0.9], p=np.zeros((2, 3)), q=[[1, 0, 0, 0]] * 2)
    with pytest.raises(ValueError, match="unit quaternions"):
        TargetPath(
            progress=[0.0, 1.0], p=np.zeros((2, 3)), q=[[1, 0, 0, 0], [2, 0, 0, 0]]
        )
    with pytest.raises(ValueError, match=r"p must have shape \(2, 3\)"):
        TargetPath(progress=[0.0, 1.0], p=np.zeros((2, 2)), q=[[1, 0, 0, 0]] * 2)
    with pytest.raises(ValueError, match="finite"):
        TargetPath(
            progress=[0.0, 1.0], p=[[0, 0, np.nan], [0, 0, 0]], q=[[1, 0, 0, 0]] * 2
        )
    # Sign flips (double cover) are made continuous rather than rejected.
    path = TargetPath(
        progress=[0.0, 1.0], p=np.zeros((2, 3)), q=[[1, 0, 0, 0], [-1, 0, 0, 0]]
    )
    np.testing.assert_array_equal(path.q[1], (1.0, 0.0, 0.0, 0.0))


# ---------------------------------------------------------- the hand law
def _expected_wrench(p_H, q_H, v_H, w_H, p_T, q_T, V_T, params):
    """The law written with Drake's rotation classes, independently."""
    R_WH = RotationMatrix(Quaternion(q_H))
    R_WT = RotationMatrix(Quaternion(q_T / np.linalg.norm(q_T)))
    angle_axis = (R_WH @ R_WT.inverse()).ToAngleAxis()
    rotvec = angle_axis.angle() * angle_axis.axis()
    torque = params.rotational_stiffness * rotvec + params.rotational_damping * (
        np.asarray(w_H) - V_T[:3]
    )
    force = params.translational_stiffness * (
        np.asarray(p_H) - p_T
    ) + params.translational_damping * (np.asarray(v_H) - V_T[3:])
    return np.concatenate((torque, force)), R_WT.matrix()


def test_hand_wrench_function():
    params = OperatorParams()
    p_T = np.array([0.01, -0.02, 0.005])
    q_T = np.array(quat_exp((0.05, -0.1, 0.2)))
    V_T = np.array([0.1, -0.2, 0.3, 0.01, 0.02, -0.03])
    p_H, q_H = np.array([0.0, 0.0, 0.01]), np.array(quat_exp((0.0, 0.1, 0.0)))
    v_H, w_H = np.array([0.05, 0.0, 0.0]), np.array([0.0, 0.0, 0.3])
    expected, _ = _expected_wrench(p_H, q_H, v_H, w_H, p_T, q_T, V_T, params)
    dut = hand_wrench(p_H, q_H, v_H, w_H, p_T, q_T, V_T, params)
    # Two implementations of the same formula: rounding (values ~ 10 N).
    np.testing.assert_allclose(dut, expected, atol=1e-12)
    # The short way round the double cover: -q_WT is the same orientation.
    np.testing.assert_allclose(
        hand_wrench(p_H, q_H, v_H, w_H, p_T, -q_T, V_T, params), expected, atol=1e-12
    )


def _expected_push_direction(path, sigma):
    """t by hand: the unit chord p(s + h) - p(s - h), clamped to [0, 1], at
    the tabulated knot s at or below sigma (h = PUSH_CHORD)."""
    k = int(np.searchsorted(CHORD_KNOTS, sigma, side="right")) - 1
    s = CHORD_KNOTS[min(max(k, 0), len(CHORD_KNOTS) - 2)]
    chord = (
        path.pose(min(1.0, s + PUSH_CHORD))[0] - path.pose(max(0.0, s - PUSH_CHORD))[0]
    )
    return chord / np.linalg.norm(chord)


def _expected_law(path, sigma_H, sigma_obs, rate, p_T, q_T, V_T, params):
    """The documented hand law, by hand: [M; F] in W, noise off.

    Anchor H = target(sigma_obs) with the feed-forward velocity rate x the
    target's rates per unit progress (taken at the anchor, sigma_obs: the
    module docstring does not say where; the code uses the anchor's);
    F = (I - t t^T) F_pull + push_gain (sigma_H - sigma_obs) t; M unprojected.
    """
    p_H, q_H = path.pose(sigma_obs)
    dp, omega = path.velocity(sigma_obs)
    pulled, _ = _expected_wrench(
        p_H, q_H, rate * dp, rate * omega, p_T, q_T, V_T, params
    )
    t = _expected_push_direction(path, sigma_obs)
    force = pulled[3:] - (pulled[3:] @ t) * t
    force += params.push_gain * (sigma_H - sigma_obs) * t
    return np.concatenate((pulled[:3], force)), pulled, t


def _hold(dut, context, sigma_H, sigma_obs, rate=0.0):
    """Put the hand at sigma_H, seeing the robot at sigma_obs, moving at rate."""
    x = context.get_mutable_discrete_state_vector()
    x.SetAtIndex(OPERATOR_IDX.sigma, sigma_H)
    x.SetAtIndex(OPERATOR_IDX.observed, sigma_obs)
    x.SetAtIndex(OPERATOR_IDX.rate, rate)


def test_system_wrench_matches_the_law(line):
    params = OperatorParams(reaction_delay=0.02, max_lead=1.0, **QUIET)
    dut = HumanOperator(line, [Leg(to=1.0, speed=0.2)], params, initial_progress=0.3)
    p_T = np.array([0.13, 0.01, -0.004])
    q_T = np.array(quat_exp((0.02, -0.03, 0.1)))
    V_T = np.array([0.05, 0.0, 0.2, 0.04, -0.01, 0.0])
    # The robot is at 0.25, behind the hand, which starts at 0.3.
    simulator, context = _simulator(dut, p=p_T, q=q_T, V=V_T, progress=0.25)
    simulator.AdvanceTo(0.1)
    x = _state(context)
    sigma, rate = x[OPERATOR_IDX.sigma], x[OPERATOR_IDX.rate]
    # 100 updates (at 0, ..., 0.099 s) at 0.2 progress/s; the lead limit
    # (1.0) does not bind.  Tolerance: rounding of 100 additions.
    assert sigma == pytest.approx(0.32, abs=1e-14)
    assert rate == pytest.approx(0.2, abs=1e-10)
    # The robot is seen 20 ticks late: updates 0-19 saw initial_progress,
    # updates from 20 on see 0.25 (exact: a copy through the ring buffer).
    observed = x[OPERATOR_IDX.observed]
    assert observed == 0.25
    # The law by hand on the line: the anchor is the target at sigma_obs =
    # 0.25 (Drake's slerp for the orientation), its velocity the target's
    # constant rates times d sigma_H / dt, and t is the line's direction x.
    p_H = np.array([0.4 * observed, 0.0, 0.0])
    q_H = Quaternion(1.0, 0.0, 0.0, 0.0).slerp(observed, Quaternion(*Q_END)).wxyz()
    v_H = np.array([0.4, 0.0, 0.0]) * rate
    w_H = np.array([0.0, 0.0, math.pi / 2]) * rate
    pulled, _ = _expected_wrench(p_H, q_H, v_H, w_H, p_T, q_T, V_T, params)
    t = np.array([1.0, 0.0, 0.0])
    push = params.push_gain * (sigma - observed)
    expected = pulled.copy()
    expected[3:] += (push - pulled[3:] @ t) * t
    wrench_W = dut.get_wrench_W_output_port().Eval(context)
    # Independent formula with Drake's slerp and angle-axis: rounding
    # (forces ~ 20 N, 1e-10 N is ~ 1e4 ulps).
    np.testing.assert_allclose(wrench_W, expected, atol=1e-10)
    # The push is 200 x lead 0.07 = 14 N along x; the spring's own x
    # component (-23 N, anchor 3 cm behind the tool) is gone.
    assert wrench_W[3] == pytest.approx(14.0, abs=1e-10)
    assert abs(pulled[3] - 14.0) > 10.0
    # The reference point shown on p_WH is the hand's own (sigma_H), not the
    # anchor of the spring.
    np.testing.assert_allclose(
        dut.get_p_WH_output_port().Eval(context),
        (0.4 * sigma, 0.0, 0.0),
        rtol=0.0,
        atol=1e-15,
    )
    assert dut.get_hand_progress_output_port().Eval(context)[0] == sigma
    assert dut.get_leg_output_port().Eval(context)[0] == 0.0


# The cases on the CDMP path: (sigma_obs, lead sigma_H - sigma_obs, rate).
# sigma_obs at tabulated knots and between them, leads of both signs.
_PATH_CASES = [
    (CHORD_KNOTS[80], 0.07, 0.2),
    (0.5013, -0.04, -0.2),
    (CHORD_KNOTS[320], 0.0, 0.0),
]


def _tool_off(path, sigma_obs):
    """A tool 2.5 cm off the anchor (partly along the path), turned, moving."""
    p_A, q_A = path.pose(sigma_obs)
    p_T = p_A + np.array([0.01, -0.02, 0.015])
    q_T = np.array(
        Quaternion(quat_exp((0.03, 0.05, -0.02))).multiply(Quaternion(q_A)).wxyz()
    )
    V_T = np.array([0.1, -0.05, 0.2, 0.03, 0.02, -0.04])
    return p_T, q_T, V_T


def test_push_along_the_path_is_push_gain_times_the_lead(rollout):
    _, data = rollout
    path = TargetPath.from_rollout(data)
    params = OperatorParams(push_gain=150.0, **QUIET, **DELAYED)
    dut = HumanOperator(path, [Leg(to=1.0)], params)
    context = dut.CreateDefaultContext()
    for sigma_obs, lead, rate in _PATH_CASES:
        p_T, q_T, V_T = _tool_off(path, sigma_obs)
        _fix(dut, context, p=p_T, q=q_T, V=V_T, progress=sigma_obs)
        _hold(dut, context, sigma_obs + lead, sigma_obs, rate)
        force = dut.get_wrench_W_output_port().Eval(context)[3:]
        t = _expected_push_direction(path, sigma_obs)
        # The same chord of the same interpolated poses on both sides:
        # rounding of a ~ 30 N force, so 1e-10 N.
        assert force @ t == pytest.approx(150.0 * lead, abs=1e-10), sigma_obs
        # The spring alone would have pulled along t too (the tool is off
        # the anchor along the path): the law removed that.
        _, pulled, _ = _expected_law(
            path, sigma_obs + lead, sigma_obs, rate, p_T, q_T, V_T, params
        )
        assert abs(pulled[3:] @ t) > 1.0, sigma_obs


def test_the_pull_has_no_component_along_the_path(rollout):
    _, data = rollout
    path = TargetPath.from_rollout(data)
    params = OperatorParams(**QUIET, **DELAYED)
    dut = HumanOperator(path, [Leg(to=1.0)], params)
    context = dut.CreateDefaultContext()
    wrench = dut.get_wrench_W_output_port()
    for sigma_obs, lead, rate in _PATH_CASES:
        p_T, q_T, V_T = _tool_off(path, sigma_obs)
        _fix(dut, context, p=p_T, q=q_T, V=V_T, progress=sigma_obs)
        _hold(dut, context, sigma_obs + lead, sigma_obs, rate)
        got = wrench.Eval(context)
        expected, pulled, t = _expected_law(
            path, sigma_obs + lead, sigma_obs, rate, p_T, q_T, V_T, params
        )
        # The whole law by hand (Drake's angle-axis for the rotation
        # vector): rounding of ~ 30 N forces and ~ 1 N m torques.
        np.testing.assert_allclose(got, expected, atol=1e-10)
        # Beyond the push, the force is normal to t (rounding, as above) ...
        beyond = got[3:] - params.push_gain * lead * t
        assert beyond @ t == pytest.approx(0.0, abs=1e-10), sigma_obs
        # ... and the torque is the spring-damper's, unprojected.
        np.testing.assert_allclose(got[:3], pulled[:3], atol=1e-12)
        # Moving the tool along t, or giving it speed along t, changes
        # nothing: the hand has no stiffness or damping along the path.
        # Tolerance: rounding of the shifted inputs times K (800 N/m).
        V_along = V_T.copy()
        V_along[3:] += 0.3 * t
        _fix(dut, context, p=p_T + 0.005 * t, q=q_T, V=V_along, progress=sigma_obs)
        np.testing.assert_allclose(wrench.Eval(context), got, atol=1e-10)
        # Across the path it pulls back with K per metre.
        n = np.cross(t, [0.0, 0.0, 1.0])
        n /= np.linalg.norm(n)
        _fix(dut, context, p=p_T + 0.005 * n, q=q_T, V=V_T, progress=sigma_obs)
        change = wrench.Eval(context)[3:] - got[3:]
        np.testing.assert_allclose(
            change, -params.translational_stiffness * 0.005 * n, atol=1e-10
        )


def test_a_felt_tangent_splits_push_and_pull_along_and_across_it(rollout):
    _, data = rollout
    path = TargetPath.from_rollout(data)
    params = OperatorParams(**QUIET, **DELAYED)
    chord_only = HumanOperator(path, [Leg(to=1.0)], params)
    dut = HumanOperator(path, [Leg(to=1.0)], params, feel_tangent=True)
    assert chord_only.get_t_p_input_port() is None
    assert dut.get_t_p_input_port().size() == 3
    context = dut.CreateDefaultContext()
    reference = chord_only.CreateDefaultContext()
    for sigma_obs, lead, rate in _PATH_CASES:
        p_T, q_T, V_T = _tool_off(path, sigma_obs)
        chord = _expected_push_direction(path, sigma_obs)
        # A robot tangent 20 deg off the chord (the refined path turned).
        across = np.cross(chord, (0.0, 0.0, 1.0))
        across /= np.linalg.norm(across)
        t_p = math.cos(0.35) * chord + math.sin(0.35) * across
        for system, ctx in ((dut, context), (chord_only, reference)):
            _fix(system, ctx, p=p_T, q=q_T, V=V_T, progress=sigma_obs)
            _hold(system, ctx, sigma_obs + lead, sigma_obs, rate)
        dut.get_t_p_input_port().FixValue(context, t_p)
        got = dut.get_wrench_W_output_port().Eval(context)
        _, pulled, _ = _expected_law(
            path, sigma_obs + lead, sigma_obs, rate, p_T, q_T, V_T, params
        )
        # Along t_p the push alone, across it the spring's pull, the torque
        # unprojected: rounding of ~ 30 N forces, 1e-10 N.
        assert got[3:] @ t_p == pytest.approx(params.push_gain * lead, abs=1e-10)
        across_t = pulled[3:] - (pulled[3:] @ t_p) * t_p
        np.testing.assert_allclose(
            got[3:] - params.push_gain * lead * t_p, across_t, atol=1e-10
        )
        np.testing.assert_allclose(got[:3], pulled[:3], atol=1e-12)
        # A tangent that is no unit vector (unconnected upstream, NaN) falls
        # back to the chord: the chord-only system's wrench exactly.
        expected = chord_only.get_wrench_W_output_port().Eval(reference)
        for bad in (np.zeros(3), np.full(3, np.nan), 2.0 * t_p):
            dut.get_t_p_input_port().FixValue(context, bad)
            np.testing.assert_array_equal(
                dut.get_wrench_W_output_port().Eval(context), expected
            )


def test_push_direction_is_the_chord_at_the_rest_to_rest_ends(rollout):
    _, data = rollout
    path = TargetPath.from_rollout(data)
    # Spring and damper off, noise off: the force is the push alone,
    # push_gain x lead x t, so t can be read off the output.
    params = OperatorParams(
        translational_stiffness=0.0, translational_damping=0.0, **QUIET, **DELAYED
    )
    dut = HumanOperator(path, [Leg(to=1.0)], params)
    context = dut.CreateDefaultContext()
    _fix(dut, context, progress=0.0)
    peak_rate = np.max(
        np.linalg.norm(np.diff(path.p, axis=0), axis=1) / np.diff(path.progress)
    )
    # Departure at the start, arrival at the end; both directions of push.
    for sigma_obs, lead, toward in (
        (0.0, 0.1, (0.0, PUSH_CHORD)),
        (0.002, 0.05, (0.0, PUSH_CHORD)),
        (0.999, -0.1, (1.0 - PUSH_CHORD, 1.0)),
        (1.0, -0.05, (1.0 - PUSH_CHORD, 1.0)),
    ):
        _hold(dut, context, sigma_obs + lead, sigma_obs)
        force = dut.get_wrench_W_output_port().Eval(context)[3:]
        t = force / (params.push_gain * lead)
        # A unit vector (rounding of a 10-20 N force divided back) ...
        assert np.linalg.norm(t) == pytest.approx(1.0, abs=1e-12), sigma_obs
        # ... the documented chord at the tabulated knot (same arithmetic) ...
        np.testing.assert_allclose(
            t, _expected_push_direction(path, sigma_obs), atol=1e-12
        )
        # ... which is the path's way out of (into) the end over the chord:
        # within the table's step of 1/400 in progress of the chord over
        # [0, h] ([1 - h, 1]); 1e-3 rad is generous for that.
        a, b = (path.pose(s)[0] for s in toward)
        arrival = (b - a) / np.linalg.norm(b - a)
        assert t @ arrival > math.cos(1e-3), sigma_obs
        # The cases are where the path is nearly at rest: the local
        # derivative is under 2 % of the path's peak rate per unit progress
        # (about 1 % at the end, 0.1 % at the start), too short to steer by.
        dp, _ = path.velocity(sigma_obs)
        assert np.linalg.norm(dp) < 0.02 * peak_rate, sigma_obs


def test_wrench_T_is_wrench_W_in_the_tool_frame(line):
    # Noise on: the tool-frame output carries the same (rotated) noise.
    dut = HumanOperator(line, [Leg(to=1.0)], OperatorParams(noise_seed=3))
    q_T = np.array(quat_exp((0.4, -0.2, 0.7)))
    simulator, context = _simulator(dut, p=(0.01, 0.02, 0.0), q=q_T, progress=0.0)
    simulator.AdvanceTo(0.05)
    wrench_W = dut.get_wrench_W_output_port().Eval(context)
    wrench_T = dut.get_wrench_T_output_port().Eval(context)
    R_WT = RotationMatrix(Quaternion(q_T)).matrix()
    # A rotation of 3-vectors: rounding only.
    np.testing.assert_allclose(wrench_T[:3], R_WT.T @ wrench_W[:3], atol=1e-12)
    np.testing.assert_allclose(wrench_T[3:], R_WT.T @ wrench_W[3:], atol=1e-12)
    # A slightly denormalised measured quaternion is normalised, not obeyed.
    _fix(dut, context, p=(0.01, 0.02, 0.0), q=1.001 * q_T, progress=0.0)
    np.testing.assert_allclose(
        dut.get_wrench_W_output_port().Eval(context), wrench_W, atol=1e-12
    )


def test_ports_and_feedthrough(line):
    dut = HumanOperator(line, [Leg()])
    inputs = {
        dut.get_input_port(i).get_name(): dut.get_input_port(i).size()
        for i in range(dut.num_input_ports())
    }
    outputs = {
        dut.get_output_port(i).get_name(): dut.get_output_port(i).size()
        for i in range(dut.num_output_ports())
    }
    assert inputs == {"p_WT": 3, "quaternion_WT": 4, "V_WT": 6, "progress": 1}
    assert outputs == {
        "wrench_W": 6,
        "wrench_T": 6,
        "hand_progress": 1,
        "leg": 1,
        "p_WH": 3,
    }
    progress = dut.get_progress_input_port().get_index()
    for j in range(dut.num_output_ports()):
        name = dut.get_output_port(j).get_name()
        for i in range(dut.num_input_ports()):
            # The spring acts on the measured pose at once; the progress
            # reaches the hand only through the (delayed) state.
            spring = name.startswith("wrench") and i != progress
            assert dut.HasDirectFeedthrough(i, j) == spring, (i, name)


# -------------------------------------------------------- hand progress
def test_hand_progress_rate_and_lead_limit(line):
    params = OperatorParams(reaction_delay=0.0, max_lead=0.1, **QUIET)
    dut = HumanOperator(line, [Leg(to=1.0, speed=0.2)], params)
    simulator, context = _simulator(dut, progress=0.0)
    simulator.AdvanceTo(0.3)
    # 300 updates at 0.2 progress/s; tolerance: rounding of the additions.
    assert _state(context)[OPERATOR_IDX.sigma] == pytest.approx(0.06, abs=1e-14)
    simulator.AdvanceTo(1.0)
    # The robot has not moved: the hand waits max_lead ahead of it (exact:
    # the limit is a min()).
    assert _state(context)[OPERATOR_IDX.sigma] == 0.1
    assert _state(context)[OPERATOR_IDX.rate] == 0.0
    # The robot follows to 0.05: the hand goes on to 0.15 at its speed.
    _fix(dut, context, progress=0.05)
    simulator.AdvanceTo(1.1)
    assert _state(context)[OPERATOR_IDX.sigma] == pytest.approx(0.12, abs=1e-12)
    simulator.AdvanceTo(1.5)
    assert _state(context)[OPERATOR_IDX.sigma] == pytest.approx(0.15, abs=1e-12)
    # The robot falls back to 0: the hand comes back, at its speed, not in
    # a jump.
    _fix(dut, context, progress=0.0)
    simulator.AdvanceTo(1.6)
    assert _state(context)[OPERATOR_IDX.sigma] == pytest.approx(0.13, abs=1e-12)
    simulator.AdvanceTo(2.0)
    assert _state(context)[OPERATOR_IDX.sigma] == pytest.approx(0.1, abs=1e-12)


def test_speed_profile_sets_the_pace(line):
    params = OperatorParams(reaction_delay=0.0, max_lead=1.0, **QUIET)
    leg = Leg(to=1.0, speed_profile=[[0.0, 0.1], [0.5, 0.3]])
    dut = HumanOperator(line, [leg], params)
    _, _, hand_progress, _ = _log_run(dut, 2.0, progress=0.0)
    sigma = hand_progress[:, 0]
    rate = np.diff(sigma) / DT
    # Each step moves at the profile's value where it starts; tolerance:
    # rounding of a difference of progresses ~ 1 divided by dt.
    expected = [leg.speed_at(s) for s in sigma[:-1]]
    np.testing.assert_allclose(
        rate[sigma[1:] < 1.0], np.array(expected)[sigma[1:] < 1.0], atol=1e-9
    )
    assert leg.speed_at(0.25) == pytest.approx(0.2, abs=1e-15)
    assert leg.speed_at(0.9) == 0.3


# ---------------------------------------------------------------- legs
def test_leg_switches_one_reaction_delay_after_the_robot_arrives(line):
    params = OperatorParams(reaction_delay=0.15, turn_pause=0.2, max_lead=1.0, **QUIET)
    plan = [Leg(to=0.3, speed=1.0), Leg(to=0.0, speed=1.0)]
    dut = HumanOperator(line, plan, params)
    assert dut.delay_ticks == 150
    simulator, context = _simulator(dut, progress=0.0)
    # Times are read half-way between ticks so no update is ambiguous.
    simulator.AdvanceTo(0.5005)
    assert _state(context)[OPERATOR_IDX.sigma] == pytest.approx(0.3, abs=1e-12)
    _fix(dut, context, progress=0.3)  # first seen by the update at 0.501 s
    leg = dut.get_leg_output_port()
    simulator.AdvanceTo(0.6505)
    assert leg.Eval(context)[0] == 0.0
    simulator.AdvanceTo(0.6515)
    # The update at 0.501 + 0.150 s saw the arrival: exactly one delay.
    assert leg.Eval(context)[0] == 1.0
    # The turn pause: the hand holds for 0.2 s (updates 0.651 ... 0.850),
    # then goes back at 1 progress/s from the update at 0.851 s.
    simulator.AdvanceTo(0.8505)
    assert _state(context)[OPERATOR_IDX.sigma] == 0.3
    simulator.AdvanceTo(0.9005)
    assert _state(context)[OPERATOR_IDX.sigma] == pytest.approx(0.3 - 0.050, abs=1e-12)


def test_plan_finishes_and_the_hand_lets_go(line):
    params = OperatorParams(reaction_delay=0.01, noise_seed=1)
    dut = HumanOperator(line, [Leg(to=0.2, speed=1.0)], params)
    # Tool 2 cm off and turned: a large wrench while the hand holds it.
    q_T = quat_exp((0.0, 0.0, 0.2))
    simulator, context = _simulator(dut, p=(0.0, 0.02, 0.0), q=q_T, progress=0.0)
    simulator.AdvanceTo(0.1)
    assert np.linalg.norm(dut.get_wrench_W_output_port().Eval(context)) > 10.0
    _fix(dut, context, p=(0.0, 0.02, 0.0), q=q_T, progress=0.2)
    simulator.AdvanceTo(0.2)
    assert dut.get_leg_output_port().Eval(context)[0] == -1.0
    # Let go: exactly zero, noise included.
    for port in (dut.get_wrench_W_output_port(), dut.get_wrench_T_output_port()):
        np.testing.assert_array_equal(port.Eval(context), np.zeros(6))
    sigma = dut.get_hand_progress_output_port().Eval(context)[0]
    simulator.AdvanceTo(0.5)
    assert dut.get_hand_progress_output_port().Eval(context)[0] == sigma


def test_patience_ends_a_leg_the_robot_does_not_finish(line):
    params = OperatorParams(reaction_delay=0.0, max_lead=1.0, patience=0.3, **QUIET)
    dut = HumanOperator(line, [Leg(to=0.05, speed=1.0)], params)
    simulator, context = _simulator(dut, progress=0.0)
    # The hand arrives at 0.05 after 50 updates (0.05 s), then waits 0.3 s.
    simulator.AdvanceTo(0.3405)
    assert dut.get_leg_output_port().Eval(context)[0] == 0.0
    simulator.AdvanceTo(0.3605)
    assert dut.get_leg_output_port().Eval(context)[0] == -1.0


# --------------------------------------------------------------- noise
def test_noise_standard_deviation_and_bandwidth(line):
    force_std, torque_std, bandwidth = 0.3, 0.015, 10.0
    params = OperatorParams(
        translational_stiffness=0.0,
        translational_damping=0.0,
        rotational_stiffness=0.0,
        rotational_damping=0.0,
        push_gain=0.0,
        force_noise_std=force_std,
        torque_noise_std=torque_std,
        noise_bandwidth=bandwidth,
    )
    # The robot stays at 0: the leg never ends and the hand keeps holding.
    # All gains (push included) zero: the wrench is the noise alone.
    dut = HumanOperator(line, [Leg(to=1.0, speed=0.01)], params)
    wrench, *_ = _log_run(dut, 20.0, progress=0.0)
    # Drop 0.1 s, 6 filter time constants of 1 / (2 pi 10 Hz): the variance
    # transient is below exp(-12) there.
    samples = wrench[100:]
    n = samples.shape[0]
    a = math.exp(-2.0 * math.pi * bandwidth * DT)
    # AR(1) sample statistics over n correlated samples: the relative
    # standard error of the standard deviation is sqrt((1 + a^2) /
    # (2 (1 - a^2) n)) (2.0 % here), of the lag-1 autocorrelation
    # sqrt((1 - a^2) / n), of the mean sigma sqrt((1 + a) / ((1 - a) n)).
    # Assert within 4 standard errors (false alarm ~ 1e-4 per check).
    std_error = math.sqrt((1 + a * a) / (2 * (1 - a * a) * n))
    corr_error = math.sqrt((1 - a * a) / n)
    mean_error = math.sqrt((1 + a) / ((1 - a) * n))
    for channel in range(6):
        sigma = torque_std if channel < 3 else force_std
        x = samples[:, channel]
        assert abs(x.std() / sigma - 1.0) < 4 * std_error, channel
        assert abs(x.mean()) < 4 * sigma * mean_error, channel
        lag1 = np.corrcoef(x[:-1], x[1:])[0, 1]
        assert abs(lag1 - a) < 4 * corr_error, channel
    # Channels are independent: |correlation| within 4 / sqrt(n_eff).
    n_eff = n * (1 - a) / (1 + a)
    assert abs(np.corrcoef(samples[:, 3], samples[:, 4])[0, 1]) < 4 / math.sqrt(n_eff)


def test_noise_is_deterministic_from_the_seed(line):
    def run(seed, dut=None):
        dut = dut or HumanOperator(line, [Leg(to=1.0)], OperatorParams(noise_seed=seed))
        wrench, *_ = _log_run(dut, 2.2, progress=0.0)
        return dut, wrench

    dut, first = run(7)
    _, same_seed = run(7)
    _, other_seed = run(8)
    # 2.2 s spans three noise blocks of 1024 ticks.
    np.testing.assert_array_equal(first, same_seed)
    assert np.max(np.abs(first - other_seed)) > 0.1
    # The noise follows the context, not the system's history: the system
    # of the first run, simulated again from a fresh context, reproduces it
    # (the log at t = k dt shows the state after k updates).
    simulator, context = _simulator(dut, progress=0.0)
    simulator.AdvanceTo(1.0005)
    np.testing.assert_array_equal(
        dut.get_wrench_W_output_port().Eval(context), first[1001]
    )


# ---------------------------------------------------------- bad inputs
def test_non_finite_inputs_give_a_zero_wrench(line):
    dut = HumanOperator(line, [Leg(to=1.0)], OperatorParams())
    # 1 cm across the line (along it the hand only pushes): 8 N of spring.
    simulator, context = _simulator(dut, p=(0.0, 0.01, 0.0), progress=0.0)
    simulator.AdvanceTo(0.05)
    wrench = dut.get_wrench_W_output_port()
    assert np.linalg.norm(wrench.Eval(context)) > 1.0
    for bad in (
        {"p": (np.nan, 0.0, 0.0)},
        {"q": (np.inf, 0.0, 0.0, 0.0)},
        {"q": (0.0, 0.0, 0.0, 0.0)},
        {"V": (0.0, 0.0, 0.0, np.nan, 0.0, 0.0)},
    ):
        _fix(dut, context, progress=0.0, **bad)
        for port in (wrench, dut.get_wrench_T_output_port()):
            np.testing.assert_array_equal(port.Eval(context), np.zeros(6))
    # A NaN progress is "not seen": the state stays finite.
    _fix(dut, context, p=(0.0, 0.01, 0.0), progress=np.nan)
    simulator.AdvanceTo(0.3)
    assert np.all(np.isfinite(_state(context)))
    assert np.all(np.isfinite(wrench.Eval(context)))


# ---------------------------------------------------------- simulator
def test_simulator_with_primitive_sources(line):
    params = OperatorParams(reaction_delay=0.15, turn_pause=0.1, **QUIET)
    plan = [Leg(to=0.2, speed=0.25), Leg(to=0.0, speed=0.25)]
    builder = DiagramBuilder()
    dut = builder.AddSystem(HumanOperator(line, plan, params))
    p0, q0 = line.pose(0.0)
    for value, port in (
        (p0, dut.get_p_WT_input_port()),
        (q0, dut.get_quaternion_WT_input_port()),
        (np.zeros(6), dut.get_V_WT_input_port()),
    ):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), port)
    # The robot's progress: out to 0.2 in 1 s, a stop, back to 0 by 2.3 s.
    times = [0.0, 1.0, 1.3, 2.3, 4.0]
    values = np.array([[0.0, 0.2, 0.2, 0.0, 0.0]])
    robot = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, values))
    )
    builder.Connect(robot.get_output_port(), dut.get_progress_input_port())
    loggers = {
        name: LogVectorOutput(dut.GetOutputPort(name), builder, publish_period=DT)
        for name in ("leg", "hand_progress", "wrench_W")
    }
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(3.0)
    logs = {
        name: logger.FindLog(simulator.get_context())
        for name, logger in loggers.items()
    }
    t = logs["leg"].sample_times()
    leg = logs["leg"].data()[0]
    # The robot is within tolerance (0.02) of 0.2 from 0.9 s and of 0 from
    # 2.2 s: the legs switch one delay later.  Tolerance: two ticks (the
    # first-order hold is sampled at the ticks, and the log lags a tick).
    switches = t[1:][np.diff(leg) != 0]
    np.testing.assert_allclose(switches, [1.05, 2.35], atol=2.5e-3)
    assert list(leg[np.r_[True, np.diff(leg) != 0]]) == [0.0, 1.0, -1.0]
    # The hand never leads the robot as it sees it by more than max_lead.
    sigma = logs["hand_progress"].data()[0]
    forward = leg == 0.0
    seen = np.interp(t - params.reaction_delay, times, values[0])
    assert np.all(sigma[forward] <= seen[forward] + params.max_lead + 1e-3)
    # Done: the hand has let go.
    np.testing.assert_array_equal(logs["wrench_W"].data()[:, -1], np.zeros(6))


# --------------------------------------------------------- validation
@pytest.mark.parametrize(
    "field",
    [
        "translational_stiffness",
        "rotational_damping",
        "reaction_delay",
        "turn_pause",
        "push_gain",
    ],
)
@pytest.mark.parametrize("value", [-1.0, math.nan])
def test_params_reject_negative_and_nan(field, value):
    with pytest.raises(ValueError, match=field):
        OperatorParams(**{field: value})


def test_push_gain_zero_is_allowed_and_checked_again_when_loaded(line):
    # >= 0: zero turns the push off (and is what the noise test uses).
    assert OperatorParams(push_gain=0.0).push_gain == 0.0
    with pytest.raises(ValueError, match="push_gain"):
        OperatorParams(push_gain=math.inf)
    # Loading bypasses __post_init__; the system checks push_gain too.
    for value in ("-1.0", ".nan"):
        bad = yaml_load_typed(schema=OperatorParams, data=f"push_gain: {value}\n")
        with pytest.raises(ValueError, match="push_gain"):
            HumanOperator(line, [Leg()], bad)


def test_params_and_plan_validation(line):
    for field in ("noise_bandwidth", "max_lead", "tolerance"):
        with pytest.raises(ValueError, match=field):
            OperatorParams(**{field: 0.0})
    with pytest.raises(ValueError, match="noise_seed"):
        OperatorParams(noise_seed=-1)
    with pytest.raises(ValueError, match="patience"):
        OperatorParams(patience=math.nan)
    with pytest.raises(ValueError, match="speed"):
        Leg(speed=0.0)
    with pytest.raises(ValueError, match="to"):
        Leg(to=1.5)
    with pytest.raises(ValueError, match="speed_profile"):
        Leg(speed_profile=[[0.5, 0.1], [0.2, 0.1]])
    with pytest.raises(ValueError, match="speed_profile"):
        Leg(speed_profile=[[0.5, -0.1]])
    with pytest.raises(ValueError, match="non-empty"):
        validate_plan([])
    with pytest.raises(ValueError, match=r"plan\[1\]"):
        validate_plan([Leg(), "not a leg"])
    with pytest.raises(ValueError, match="time_step"):
        HumanOperator(line, [Leg()], time_step=0.0)
    with pytest.raises(ValueError, match="initial_progress"):
        HumanOperator(line, [Leg()], initial_progress=1.2)
    # The system keeps its own copy of the plan.
    plan = [Leg(to=0.5)]
    dut = HumanOperator(line, plan)
    plan[0].to = 0.9
    assert dut.plan[0].to == 0.5


def test_params_and_legs_load_from_yaml(line):
    params = yaml_load_typed(
        schema=OperatorParams, data="translational_stiffness: 600.0\nnoise_seed: 4\n"
    )
    assert params.translational_stiffness == 600.0
    assert params.noise_seed == 4
    assert params.rotational_stiffness == OperatorParams().rotational_stiffness
    leg = yaml_load_typed(
        schema=Leg, data="to: 0.0\nspeed_profile: [[0.0, 0.1], [1.0, 0.3]]\n"
    )
    assert leg.speed_at(0.5) == pytest.approx(0.2, abs=1e-15)
    # Loading bypasses __post_init__ on the loaded values; the system checks.
    bad = yaml_load_typed(schema=OperatorParams, data="max_lead: -0.1\n")
    with pytest.raises(ValueError, match="max_lead"):
        HumanOperator(line, [leg], bad)
    bad_leg = yaml_load_typed(schema=Leg, data="speed: -1.0\n")
    with pytest.raises(ValueError, match=r"plan\[0\]\.speed"):
        HumanOperator(line, [bad_leg])


def test_anticipating_operator_pulls_where_the_robot_is(rollout):
    """With ``anticipate`` (the default) the pull is anchored at the robot's
    current progress; without it, at its progress one reaction delay ago."""
    _, data = rollout
    path = TargetPath.from_rollout(data)
    p_now, q_now = path.pose(0.4)
    forces = {}
    for anticipate in (True, False):
        params = OperatorParams(
            reaction_delay=0.15, push_gain=0.0, anticipate=anticipate, **QUIET
        )
        dut = HumanOperator(path, [Leg(to=1.0)], params)
        context = dut.CreateDefaultContext()
        # The tool sits exactly on the target at progress 0.4; the delayed
        # observation still says 0.3.
        _fix(dut, context, p=p_now, q=q_now, V=np.zeros(6), progress=0.4)
        state = context.get_mutable_discrete_state_vector()
        state.SetAtIndex(OPERATOR_IDX.last_input, 0.4)
        state.SetAtIndex(OPERATOR_IDX.observed, 0.3)
        state.SetAtIndex(OPERATOR_IDX.sigma, 0.4)
        state.SetAtIndex(OPERATOR_IDX.rate, 0.0)
        forces[anticipate] = dut.get_wrench_W_output_port().Eval(context)[3:]
    # On the target where the robot is: no pull (rounding of the slerp).
    np.testing.assert_allclose(forces[True], 0.0, atol=1e-9)
    # Anchored 0.1 of the path back on a curved path, the pull across the
    # path is K times the chord's normal part: over a newton here.
    assert np.linalg.norm(forces[False]) > 1.0


def test_visual_correction_integrates_the_offset_normal_to_the_path(line):
    # The line runs along x; the tool is held 10 mm off it in y and 5 mm
    # ahead in x, at the target orientation of progress 0 (identity).  The
    # hand (noise off, no damping on a still tool) adds c, growing at
    # K e / T_c and leaking at 1 / T_leak, in the normal plane only.
    params = OperatorParams(
        correction_time=0.5,
        correction_leak_time=5.0,
        max_correction_force=20.0,
        turn_pause=0.0,
        **QUIET,
    )
    dut = HumanOperator(line, [Leg(to=1.0, speed=1e-9)], params)
    simulator, context = _simulator(dut, p=(0.005, 0.01, 0.0), progress=0.0)
    bare = HumanOperator(
        line, [Leg(to=1.0, speed=1e-9)], OperatorParams(turn_pause=0.0, **QUIET)
    )
    bare_simulator, bare_context = _simulator(bare, p=(0.005, 0.01, 0.0), progress=0.0)
    for duration in (0.1, 2.0):
        simulator.AdvanceTo(duration)
        bare_simulator.AdvanceTo(duration)
        extra = dut.get_wrench_W_output_port().Eval(
            context
        ) - bare.get_wrench_W_output_port().Eval(bare_context)
        # dc/dt = K e / T_c - c / T_leak with e = -0.01 m in y: the closed
        # form of that first-order ODE (the 1 ms Euler steps differ from it
        # by dt / T_leak, 2e-4, relative).
        rate = params.translational_stiffness * -0.01 / params.correction_time
        expected_y = (
            rate
            * params.correction_leak_time
            * (1.0 - math.exp(-duration / params.correction_leak_time))
        )
        expected_y = max(expected_y, -params.max_correction_force)
        assert extra[4] == pytest.approx(expected_y, rel=1e-3)
        # Nothing along the path (x) and nothing rotational.
        assert extra[3] == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(extra[:3], 0.0, atol=1e-12)
    # After 2 s the integral (32 N unbounded) sits at the 20 N bound.
    assert extra[4] == pytest.approx(-20.0, rel=1e-9)


def test_visual_correction_is_off_by_default_and_validated(line):
    assert OperatorParams().correction_time == 0.0
    with pytest.raises(ValueError, match="correction_time"):
        OperatorParams(correction_time=-1.0)
    with pytest.raises(ValueError, match="correction_leak_time"):
        OperatorParams(correction_leak_time=0.0)


def test_dwell_presses_at_the_end_before_the_leg_ends(line):
    # The robot is at the end of the path (progress 1, the tool on the
    # target's end pose); the hand takes hold just short of it.  Once the
    # operator sees the robot there (one reaction delay, 0.15 s) the leg is
    # reached, and with a dwell the hand keeps pressing along the path for
    # that long before the leg ends.
    params = OperatorParams(turn_pause=0.0, dwell_push=5.0, **QUIET)
    dut = HumanOperator(line, [Leg(to=1.0, dwell=0.5)], params, initial_progress=0.99)
    simulator, context = _simulator(dut, p=(0.4, 0.0, 0.0), q=Q_END, progress=1.0)
    simulator.AdvanceTo(0.4)
    assert dut.get_leg_output_port().Eval(context)[0] == 0.0
    force = dut.get_wrench_W_output_port().Eval(context)[3:]
    # The press along the line (+x), nothing across it: the spring is
    # relaxed with the tool on the target and the hand at the end (rounding
    # of the spring only).
    np.testing.assert_allclose(force, (5.0, 0.0, 0.0), atol=1e-9)
    # Reached at about 0.15 s, 0.5 s of dwell: the plan is done by 0.8 s.
    simulator.AdvanceTo(0.8)
    assert dut.get_leg_output_port().Eval(context)[0] == -1.0
    with pytest.raises(ValueError, match="dwell"):
        Leg(to=1.0, dwell=-1.0)


def test_take_hold_starts_the_plan_where_the_robot_is(line):
    params = OperatorParams(turn_pause=0.0, correction_time=0.5, **QUIET)
    dut = HumanOperator(line, [Leg(to=1.0), Leg(to=0.0)], params)
    simulator, context = _simulator(dut, p=(0.0, 0.02, 0.0), progress=0.0)
    simulator.AdvanceTo(0.2)
    # A correction is under way (the tool is 20 mm off the line).
    assert np.any(_state(context)[OPERATOR_IDX.correction] != 0.0)
    dut.LetGo(context)
    assert dut.get_leg_output_port().Eval(context)[0] == -1.0
    np.testing.assert_array_equal(dut.get_wrench_W_output_port().Eval(context), 0.0)
    dut.TakeHold(context, 0.4)
    x = _state(context)
    assert x[OPERATOR_IDX.leg] == 0.0 and x[OPERATOR_IDX.sigma] == 0.4
    assert x[OPERATOR_IDX.direction] == 1.0
    # Every delayed observation is the new progress; nothing carried over.
    np.testing.assert_array_equal(x[OPERATOR_IDX.ring_start :], 0.4)
    np.testing.assert_array_equal(x[OPERATOR_IDX.correction], 0.0)
    assert x[OPERATOR_IDX.dwelled] == 0.0
    with pytest.raises(ValueError, match="progress"):
        dut.TakeHold(context, math.nan)
