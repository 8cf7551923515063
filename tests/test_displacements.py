"""The learner's displacement vectors d, d' and d'' (eqs 21, 22, 24)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from kinrefine.models.quaternions import quat_exp, quat_multiply
from kinrefine.systems.cdmp_system import BidirectionalCdmp
from kinrefine.systems.displacements import (
    Displacement,
    normal_plane_displacement,
    pose_displacement,
    wrench_displacement,
    wrench_in_world,
)
from kinrefine.systems.frenet_serret import FrenetSerretFrame, frame_at_path_start

DT = 1e-3

# A few products of O(1) numbers, and atan2 of a unit quaternion: exact to
# a few ulps.
ROUND_OFF = 1e-12

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
YAWED_90 = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
X, Y, Z = np.eye(3)

unit_vectors = (
    arrays(float, 3, elements=st.floats(-1.0, 1.0, allow_nan=False))
    .filter(lambda v: np.linalg.norm(v) > 0.1)
    .map(lambda v: v / np.linalg.norm(v))
)
six_vectors = arrays(float, 6, elements=st.floats(-100.0, 100.0, allow_nan=False))


def test_pose_displacement_known_values():
    q_WD = quat_exp([0.2, -0.1, 0.4])
    half_rotvec = np.array([0.03, -0.05, 0.02])
    q_WT = quat_multiply(quat_exp(half_rotvec), q_WD)
    dut = pose_displacement([0.5, 0.2, 0.3], q_WT, [0.45, 0.25, 0.3], q_WD)
    # Half the rotation vector, as eq (21) writes it (eq 6).
    np.testing.assert_allclose(dut, [0.05, -0.05, 0.0, *half_rotvec], atol=ROUND_OFF)


def test_pose_displacement_takes_the_short_way_round_the_double_cover():
    q_WD = quat_exp([0.2, -0.1, 0.4])
    q_WT = quat_multiply(quat_exp([0.0, 0.1, 0.0]), q_WD)
    p = [0.1, 0.2, 0.3]
    expected = pose_displacement(p, q_WT, p, q_WD)
    for q_T, q_D in ((q_WT, -q_WD), (-q_WT, q_WD), (-q_WT, -q_WD)):
        np.testing.assert_allclose(
            pose_displacement(p, q_T, p, q_D), expected, atol=ROUND_OFF
        )
    # A rotation of 0.9 pi is shorter than the 1.1 pi the other way round:
    # |d_q| = 0.45 pi, never more than pi / 2.
    q_far = quat_multiply(quat_exp([0.0, 0.0, 0.55 * math.pi]), q_WD)
    d_q = pose_displacement(p, q_far, p, q_WD)[3:]
    np.testing.assert_allclose(d_q, [0.0, 0.0, -0.45 * math.pi], atol=ROUND_OFF)


def test_wrench_displacement_known_values():
    F_W = np.array([1.0, 2.0, 3.0, 3.0, 4.0, 5.0])  # [torque; force]
    dut = wrench_displacement(F_W, X, Z)
    # Force first, without its part along t_p; torque without its part
    # along t_r (the paper's order, not Drake's).
    np.testing.assert_array_equal(dut, [0.0, 4.0, 5.0, 1.0, 2.0, 0.0])
    # t_r = 0: the torque is left unprojected.
    np.testing.assert_array_equal(
        wrench_displacement(F_W, X, np.zeros(3)), [0.0, 4.0, 5.0, 1.0, 2.0, 3.0]
    )


def test_wrench_in_world_rotates_torque_and_force():
    # x_T = y_W and y_T = -x_W for a tool yawed by 90 deg.
    F_T = np.array([1.0, 0.0, 0.5, 0.0, 2.0, 0.0])
    np.testing.assert_allclose(
        wrench_in_world(F_T, YAWED_90), [0.0, 1.0, 0.5, -2.0, 0.0, 0.0], atol=1e-15
    )
    # A quaternion off unit norm by round-off still rotates (no scaling).
    np.testing.assert_allclose(
        wrench_in_world(F_T, 1.001 * YAWED_90),
        [0.0, 1.0, 0.5, -2.0, 0.0, 0.0],
        atol=1e-15,
    )


def test_normal_plane_displacement_known_values():
    d = np.array([0.01, 0.02, 0.03, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(
        normal_plane_displacement(d, X, Z),
        [0.0, 0.02, 0.03, 0.1, 0.2, 0.0],
        atol=ROUND_OFF,
    )
    np.testing.assert_array_equal(
        normal_plane_displacement(d, X, np.zeros(3))[3:], d[3:]
    )


@given(six_vectors, unit_vectors, unit_vectors)
@settings(max_examples=200, deadline=None)
def test_projections_are_normal_to_the_tangents(vector, t_p, t_r):
    # |vector| <= 245: the residual along the tangent is round-off of that
    # size, ~1e-13.
    for dut in (
        normal_plane_displacement(vector, t_p, t_r),
        wrench_displacement(np.r_[vector[3:], vector[:3]], t_p, t_r),
    ):
        assert abs(dut[:3] @ t_p) < 1e-12
        assert abs(dut[3:] @ t_r) < 1e-12
        # What is removed is along the tangent only: the rest is unchanged.
        np.testing.assert_allclose(np.cross(dut[:3] - vector[:3], t_p), 0.0, atol=1e-11)


def test_public_functions_name_a_bad_argument():
    with pytest.raises(ValueError, match=r"quaternion_WD must have shape \(4,\)"):
        pose_displacement(np.zeros(3), IDENTITY, np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="t_r must be an array of 3 numbers"):
        wrench_displacement(np.zeros(6), X, "z")


# --------------------------------------------------------------- system
VARIANT_INPUTS = {
    "d": {"p_WT": 3, "quaternion_WT": 4, "p_WD": 3, "quaternion_WD": 4},
    "d_prime": {"F_T": 6, "quaternion_WT": 4, "t_p": 3, "t_r": 3},
    "d_double_prime": {
        "p_WT": 3,
        "quaternion_WT": 4,
        "p_WD": 3,
        "quaternion_WD": 4,
        "t_p": 3,
        "t_r": 3,
    },
    "d_normal": {
        "p_WT": 3,
        "quaternion_WT": 4,
        "p_WD": 3,
        "quaternion_WD": 4,
        "t_p": 3,
    },
}

Q_WD = quat_exp([0.2, -0.1, 0.4])
GOOD_VALUES = {
    "p_WT": np.array([0.5, 0.2, 0.3]),
    "quaternion_WT": quat_multiply(quat_exp([0.03, -0.05, 0.02]), Q_WD),
    "p_WD": np.array([0.45, 0.25, 0.3]),
    "quaternion_WD": Q_WD,
    "F_T": np.array([1.0, 0.0, 0.5, 0.0, 2.0, 3.0]),
    "t_p": X,
    "t_r": Z,
}


def _eval(dut, values):
    context = dut.CreateDefaultContext()
    for i in range(dut.num_input_ports()):
        port = dut.get_input_port(i)
        port.FixValue(context, values[port.get_name()])
    return dut.GetOutputPort("d").Eval(context), dut.GetOutputPort("fault").Eval(
        context
    )[0]


@pytest.mark.parametrize("variant", list(VARIANT_INPUTS))
def test_ports(variant):
    dut = Displacement(variant)
    assert dut.variant == variant
    inputs = {
        dut.get_input_port(i).get_name(): dut.get_input_port(i).size()
        for i in range(dut.num_input_ports())
    }
    assert inputs == VARIANT_INPUTS[variant]
    outputs = {
        dut.get_output_port(i).get_name(): dut.get_output_port(i).size()
        for i in range(dut.num_output_ports())
    }
    assert outputs == {"d": 6, "fault": 1}
    assert dut.num_discrete_state_groups() == 0


def test_system_values_for_each_variant():
    v = GOOD_VALUES
    d, fault = _eval(Displacement("d"), v)
    np.testing.assert_allclose(d, [0.05, -0.05, 0.0, 0.03, -0.05, 0.02], atol=ROUND_OFF)
    assert fault == 0.0
    d, _ = _eval(Displacement("d_double_prime"), v)
    np.testing.assert_allclose(d, [0.0, -0.05, 0.0, 0.03, -0.05, 0.0], atol=ROUND_OFF)
    # d_normal: the position part of d'', the rotation part of d.
    d, _ = _eval(Displacement("d_normal"), v)
    np.testing.assert_allclose(d, [0.0, -0.05, 0.0, 0.03, -0.05, 0.02], atol=ROUND_OFF)
    # d' from the tool wrench: rotated into W by the measured orientation.
    expected = wrench_displacement(
        wrench_in_world(v["F_T"], v["quaternion_WT"]), v["t_p"], v["t_r"]
    )
    d, _ = _eval(Displacement("d_prime"), v)
    np.testing.assert_array_equal(d, expected)
    d, _ = _eval(Displacement("d_prime"), {**v, "quaternion_WT": YAWED_90})
    # f_T = (0, 2, 3) is f_W = (-2, 0, 3); tau_T = (1, 0, 0.5) is (0, 1, 0.5).
    np.testing.assert_allclose(d, [0.0, 0.0, 3.0, 0.0, 1.0, 0.0], atol=1e-15)


@pytest.mark.parametrize("bad", [np.nan, -np.inf])
@pytest.mark.parametrize("variant", list(VARIANT_INPUTS))
def test_non_finite_input_gives_zero_and_a_fault(variant, bad):
    dut = Displacement(variant)
    for name in VARIANT_INPUTS[variant]:
        values = dict(GOOD_VALUES)
        values[name] = np.array(values[name], dtype=float)
        values[name][0] = bad
        d, fault = _eval(dut, values)
        np.testing.assert_array_equal(d, 0.0)
        assert fault == 1.0, name


def test_non_unit_quaternion_is_a_fault():
    d, fault = _eval(
        Displacement("d"),
        {**GOOD_VALUES, "quaternion_WD": 0.5 * GOOD_VALUES["quaternion_WD"]},
    )
    np.testing.assert_array_equal(d, 0.0)
    assert fault == 1.0


def test_rejects_unknown_variant():
    with pytest.raises(
        ValueError, match="variant must be one of d, d_prime, d_double_prime"
    ):
        Displacement("d_triple_prime")


def test_systems_in_a_simulator_match_the_pure_functions(dmp):
    # The policy runs forward while a tool is held still near its start:
    # d and d'' from the poses, d' from a constant tool wrench.
    builder = DiagramBuilder()
    cdmp = builder.AddSystem(BidirectionalCdmp(dmp, time_step=DT))
    frame = builder.AddSystem(
        FrenetSerretFrame(time_step=DT, initial_frame=frame_at_path_start(dmp))
    )
    for name in ("V_WD_nominal", "A_WD_nominal", "direction"):
        builder.Connect(cdmp.GetOutputPort(name), frame.GetInputPort(name))
    nu = builder.AddSystem(ConstantVectorSource([1.0]))
    builder.Connect(nu.get_output_port(), cdmp.get_nu_input_port())
    tool = {
        "p_WT": dmp.forward.p0 + np.array([0.01, -0.02, 0.005]),
        "quaternion_WT": quat_multiply(quat_exp([0.02, 0.0, -0.01]), dmp.forward.q0),
        "F_T": np.array([0.3, -0.2, 0.1, 4.0, -3.0, 2.0]),
    }
    sources = {
        name: builder.AddSystem(ConstantVectorSource(value))
        for name, value in tool.items()
    }
    duts = {
        variant: builder.AddSystem(Displacement(variant)) for variant in VARIANT_INPUTS
    }
    for dut in duts.values():
        for i in range(dut.num_input_ports()):
            name = dut.get_input_port(i).get_name()
            if name in sources:
                upstream = sources[name].get_output_port()
            elif name in ("t_p", "t_r"):
                upstream = frame.GetOutputPort(name)
            else:
                upstream = cdmp.GetOutputPort(name)
            builder.Connect(upstream, dut.get_input_port(i))
    loggers = {
        name: LogVectorOutput(system.GetOutputPort(port), builder, publish_period=DT)
        for name, system, port in (
            *((variant, dut, "d") for variant, dut in duts.items()),
            *((f"fault {variant}", dut, "fault") for variant, dut in duts.items()),
            ("p_WD", cdmp, "p_WD"),
            ("quaternion_WD", cdmp, "quaternion_WD"),
            ("t_p", frame, "t_p"),
            ("t_r", frame, "t_r"),
        )
    }
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(1.0)
    context = simulator.get_context()
    logs = {name: log.FindLog(context).data().T for name, log in loggers.items()}
    F_W = wrench_in_world(tool["F_T"], tool["quaternion_WT"])
    for k in range(0, logs["d"].shape[0], 10):
        d = pose_displacement(
            tool["p_WT"],
            tool["quaternion_WT"],
            logs["p_WD"][k],
            logs["quaternion_WD"][k],
        )
        t_p, t_r = logs["t_p"][k], logs["t_r"][k]
        # The same float kernels on the same numbers: equal bit for bit.
        np.testing.assert_array_equal(logs["d"][k], d)
        np.testing.assert_array_equal(
            logs["d_double_prime"][k], normal_plane_displacement(d, t_p, t_r)
        )
        np.testing.assert_array_equal(
            logs["d_prime"][k], wrench_displacement(F_W, t_p, t_r)
        )
    for variant in VARIANT_INPUTS:
        assert np.all(logs[f"fault {variant}"] == 0.0)
    # The policy moved away from the tool, so d changed over the run.
    assert np.linalg.norm(logs["d"][-1] - logs["d"][0]) > 0.01
