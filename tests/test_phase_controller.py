"""The speed scaling of eq (18) (wrench) and eq (23) (displacement)."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from kinrefine.models.quaternions import quat_exp, quat_multiply
from kinrefine.systems.cdmp_system import BidirectionalCdmp
from kinrefine.systems.displacements import pose_displacement, wrench_in_world
from kinrefine.systems.frenet_serret import FrenetSerretFrame, frame_at_path_start
from kinrefine.systems.phase_controller import (
    PhaseController,
    PhaseControllerParams,
    soft_threshold,
    speed_scaling_from_displacement,
    speed_scaling_from_wrench,
)

DT = 1e-3

# nu is a few products and sums of O(1) numbers: exact to a few ulps.
ROUND_OFF = 1e-14

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
# The tool turned by 90 deg about world z: x_T = y_W, y_T = -x_W.
YAWED_90 = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
T_P = np.array([0.6, 0.8, 0.0])
T_R = np.array([0.0, 0.0, 1.0])


def _wrench(torque=(0.0, 0.0, 0.0), force=(0.0, 0.0, 0.0)):
    return np.array((*torque, *force), dtype=float)


def _eval(dut, values):
    context = dut.CreateDefaultContext()
    for name, value in values.items():
        dut.GetInputPort(name).FixValue(context, value)
    nu = dut.GetOutputPort("nu").Eval(context)[0]
    fault = dut.GetOutputPort("fault").Eval(context)[0]
    return nu, fault


def _wrench_inputs(F_T, quaternion_WT=IDENTITY, t_p=T_P, t_r=T_R):
    return {"F_T": F_T, "quaternion_WT": quaternion_WT, "t_p": t_p, "t_r": t_r}


def test_pushing_along_the_tangent_moves_forward():
    params = PhaseControllerParams()
    forward = speed_scaling_from_wrench(_wrench(force=5.0 * T_P), T_P, T_R)
    backward = speed_scaling_from_wrench(_wrench(force=-5.0 * T_P), T_P, T_R)
    # 5 N, 1 N of it inside the deadband, times k1 = 0.1 /N.
    assert forward == pytest.approx(0.4, abs=ROUND_OFF)
    assert backward == pytest.approx(-0.4, abs=ROUND_OFF)
    # A push across the path does not move the policy.
    across = np.array([-0.8, 0.6, 0.0])
    assert speed_scaling_from_wrench(_wrench(force=30.0 * across), T_P, T_R) == 0.0
    # Twisting about t_r moves it too: (0.6 - 0.1) N m times k2 = 1 /(N m).
    twist = speed_scaling_from_wrench(_wrench(torque=0.6 * T_R), T_P, T_R, params)
    assert twist == pytest.approx(0.5, abs=ROUND_OFF)


def test_the_tool_wrench_is_rotated_into_the_world():
    dut = PhaseController("wrench")
    t_p = np.array([0.0, 1.0, 0.0])
    # 6 N along x_T of a tool yawed by 90 deg is 6 N along y_W = t_p.
    along_x_T = _wrench(force=(6.0, 0.0, 0.0))
    nu, fault = _eval(dut, _wrench_inputs(along_x_T, YAWED_90, t_p, T_R))
    assert nu == pytest.approx(0.5, abs=ROUND_OFF)
    assert fault == 0.0
    # Unrotated it would be across the path.
    nu, _ = _eval(dut, _wrench_inputs(along_x_T, IDENTITY, t_p, T_R))
    assert nu == 0.0
    # The torque turns with the force: 0.6 N m about x_T is about y_W.
    twist = _wrench(torque=(0.6, 0.0, 0.0))
    nu, _ = _eval(dut, _wrench_inputs(twist, YAWED_90, t_p, t_p))
    assert nu == pytest.approx(0.5, abs=ROUND_OFF)
    np.testing.assert_allclose(
        wrench_in_world(_wrench((0.6, 0, 0), (6.0, 0, 0)), YAWED_90),
        [0.0, 0.6, 0.0, 0.0, 6.0, 0.0],
        atol=ROUND_OFF,
    )


@pytest.mark.parametrize(
    ("force", "torque", "expected"),
    [
        (0.9, 0.0, 0.0),  # inside the force deadband
        (1.0, 0.0, 0.0),  # at its edge: still zero, the threshold is soft
        (6.0, 0.0, 0.5),
        (-6.0, 0.0, -0.5),
        (0.0, 0.09, 0.0),  # inside the torque deadband
        (0.0, -0.6, -0.5),
        (6.0, 0.6, 1.0),  # the two terms add
        (25.0, 0.0, 2.0),  # 2.4 saturates at nu_max
        (-25.0, -3.0, -2.0),
    ],
)
def test_deadband_and_saturation(force, torque, expected):
    nu = speed_scaling_from_wrench(_wrench(torque * T_R, force * T_P), T_P, T_R)
    assert nu == pytest.approx(expected, abs=ROUND_OFF)


def test_deadband_is_continuous():
    # Across the threshold nu changes by at most k1 times the change of the
    # force (slope 0 inside, 1 outside): no jump.
    params = PhaseControllerParams()
    epsilon = 1e-6
    below, above = (
        speed_scaling_from_wrench(_wrench(force=f * T_P), T_P, T_R, params)
        for f in (params.force_deadband - epsilon, params.force_deadband + epsilon)
    )
    assert 0.0 <= above - below <= params.k1 * 2.0 * epsilon * (1.0 + 1e-6)
    assert soft_threshold(1.5, 1.0) == 0.5
    assert soft_threshold(-1.5, 1.0) == -0.5
    assert soft_threshold(0.7, 1.0) == 0.0


def test_zero_orientation_tangent_contributes_nothing():
    zero = np.zeros(3)
    huge_twist = _wrench(torque=(50.0, -40.0, 30.0), force=6.0 * T_P)
    assert speed_scaling_from_wrench(huge_twist, T_P, zero) == pytest.approx(
        0.5, abs=ROUND_OFF
    )
    rotated = np.r_[0.0, 0.0, 0.0, 0.3, 0.2, 0.1]
    assert speed_scaling_from_displacement(rotated, T_P, zero) == 0.0


def test_displacement_mode_values():
    params = PhaseControllerParams()
    # 2.2 cm ahead along t_p: (0.022 - 0.002) m times k3 = 50 /m.
    d = np.r_[0.022 * T_P, 0.0, 0.0, 0.0]
    assert speed_scaling_from_displacement(d, T_P, T_R, params) == pytest.approx(
        1.0, abs=ROUND_OFF
    )
    # A 0.022 rad rotation about t_r: d_q = 0.011 (half the rotation
    # vector), (0.011 - 0.001) times k4 = 100.
    d = np.r_[0.0, 0.0, 0.0, 0.011 * T_R]
    assert speed_scaling_from_displacement(d, T_P, T_R, params) == pytest.approx(
        1.0, abs=ROUND_OFF
    )
    assert speed_scaling_from_displacement(-10.0 * d, T_P, T_R, params) == -2.0
    # The system computes d of eq (21) from the poses.
    dut = PhaseController("displacement")
    q_WD = quat_exp([0.1, -0.2, 0.3])
    # Turned from q_WD by 0.022 rad about t_r (world z): d_q = 0.011 t_r.
    q_WT = quat_multiply(quat_exp(0.011 * T_R), q_WD)
    p_WD = np.array([0.4, 0.1, 0.3])
    values = {
        "p_WT": p_WD + 0.012 * T_P,
        "quaternion_WT": q_WT,
        "p_WD": p_WD,
        "quaternion_WD": -q_WD,  # the double cover: the same orientation
        "t_p": T_P,
        "t_r": T_R,
    }
    nu, fault = _eval(dut, values)
    # (0.012 - 0.002) 50 + (0.011 - 0.001) 100 = 0.5 + 1.0.
    assert nu == pytest.approx(1.5, abs=1e-12)
    assert fault == 0.0


@pytest.mark.parametrize("bad", [np.nan, np.inf])
@pytest.mark.parametrize("mode", ["wrench", "displacement"])
def test_non_finite_inputs_hold_and_raise_the_fault(mode, bad):
    dut = PhaseController(mode)
    good = (
        _wrench_inputs(_wrench(force=6.0 * T_P))
        if mode == "wrench"
        else {
            "p_WT": np.array([0.1, 0.0, 0.0]),
            "quaternion_WT": IDENTITY,
            "p_WD": np.zeros(3),
            "quaternion_WD": IDENTITY,
            "t_p": T_P,
            "t_r": T_R,
        }
    )
    assert _eval(dut, good)[1] == 0.0
    for name in good:
        values = dict(good)
        values[name] = np.array(good[name], dtype=float)
        values[name][1] = bad
        assert _eval(dut, values) == (0.0, 1.0), name


def test_non_unit_quaternion_is_a_fault():
    nu, fault = _eval(
        PhaseController("wrench"),
        _wrench_inputs(_wrench(force=6.0 * T_P), quaternion_WT=np.zeros(4)),
    )
    assert (nu, fault) == (0.0, 1.0)


@pytest.mark.parametrize(
    ("mode", "names"),
    [
        ("wrench", {"F_T": 6, "quaternion_WT": 4, "t_p": 3, "t_r": 3}),
        (
            "displacement",
            {
                "p_WT": 3,
                "quaternion_WT": 4,
                "p_WD": 3,
                "quaternion_WD": 4,
                "t_p": 3,
                "t_r": 3,
            },
        ),
    ],
)
def test_ports(mode, names):
    dut = PhaseController(mode)
    inputs = {
        dut.get_input_port(i).get_name(): dut.get_input_port(i).size()
        for i in range(dut.num_input_ports())
    }
    # Plus the optional running direction of the CDMP (reversal hysteresis).
    assert inputs == {**names, "direction": 1}
    assert [dut.get_output_port(i).get_name() for i in range(2)] == ["nu", "fault"]
    assert dut.get_output_port(0).size() == dut.get_output_port(1).size() == 1
    # Stateless and direct feedthrough: nu follows the push within the tick.
    assert dut.num_discrete_state_groups() == 0
    assert dut.num_continuous_states() == 0
    assert all(dut.HasDirectFeedthrough(i, 0) for i in range(len(names) + 1))


def _guided_policy(dmp, mode, duration):
    """CDMP -> Frenet-Serret frame -> phase controller -> CDMP, with a hand
    fixed in the world: a constant 11 N push along the start tangent
    (wrench), or the tool held 3 cm ahead of the start, its orientation
    following the policy's (displacement)."""
    builder = DiagramBuilder()
    cdmp = builder.AddSystem(BidirectionalCdmp(dmp, time_step=DT))
    start = frame_at_path_start(dmp)
    frame = builder.AddSystem(FrenetSerretFrame(time_step=DT, initial_frame=start))
    dut = builder.AddSystem(PhaseController(mode))
    for name in ("V_WD_nominal", "A_WD_nominal", "direction"):
        builder.Connect(cdmp.GetOutputPort(name), frame.GetInputPort(name))
    for name in ("t_p", "t_r"):
        builder.Connect(frame.GetOutputPort(name), dut.GetInputPort(name))
    builder.Connect(dut.GetOutputPort("nu"), cdmp.get_nu_input_port())
    if mode == "wrench":
        constants = {
            "F_T": _wrench(force=11.0 * start[:, 0]),
            "quaternion_WT": IDENTITY,
        }
    else:
        constants = {"p_WT": dmp.forward.p0 + 0.03 * start[:, 0]}
        builder.Connect(cdmp.GetOutputPort("p_WD"), dut.GetInputPort("p_WD"))
        for name in ("quaternion_WT", "quaternion_WD"):
            builder.Connect(cdmp.GetOutputPort("quaternion_WD"), dut.GetInputPort(name))
    for name, value in constants.items():
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), dut.GetInputPort(name))
    loggers = {
        name: LogVectorOutput(system.GetOutputPort(name), builder, publish_period=DT)
        for system, name in (
            (dut, "nu"),
            (dut, "fault"),
            (frame, "t_p"),
            (frame, "t_r"),
            (cdmp, "p_WD"),
            (cdmp, "quaternion_WD"),
            (cdmp, "progress"),
        )
    }
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    logs = {name: log.FindLog(context).data().T for name, log in loggers.items()}
    return logs, constants


@pytest.mark.parametrize("mode", ["wrench", "displacement"])
def test_both_modes_drive_the_policy_in_a_simulator(dmp, mode):
    logs, constants = _guided_policy(dmp, mode, duration=1.5)
    assert np.all(logs["fault"] == 0.0)
    for k in range(logs["nu"].shape[0]):
        t_p, t_r = logs["t_p"][k], logs["t_r"][k]
        if mode == "wrench":
            F_W = wrench_in_world(constants["F_T"], constants["quaternion_WT"])
            expected = speed_scaling_from_wrench(F_W, t_p, t_r)
        else:
            q_WD = logs["quaternion_WD"][k]
            d = pose_displacement(constants["p_WT"], q_WD, logs["p_WD"][k], q_WD)
            expected = speed_scaling_from_displacement(d, t_p, t_r)
        # The same float kernels on the same numbers.
        assert logs["nu"][k][0] == expected
    # The push starts the policy forward: 11 N, less the 1 N deadband, times
    # 0.1 /N; or 3 cm, less the 2 mm deadband, times 50 /m.
    first = 1.0 if mode == "wrench" else 1.4
    assert logs["nu"][0][0] == pytest.approx(first, abs=1e-12)
    assert logs["progress"][-1][0] > logs["progress"][0][0] + 0.01
    if mode == "displacement":
        # The policy runs up to the held tool and slows to a stop where
        # what is left along the tangent nears the 2 mm deadband (nu falls
        # exponentially; after 1.5 s the rest is 0.1 mm above it).
        ahead = (constants["p_WT"] - logs["p_WD"][-1]) @ logs["t_p"][-1]
        assert 0.002 < ahead < 0.003
        assert logs["nu"][-1][0] < 0.05


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("k1", -0.1, "k1 must be >= 0"),
        ("k4", float("nan"), "k4 must be a finite number"),
        ("force_deadband", -1.0, "force_deadband must be >= 0"),
        ("rotation_deadband", float("inf"), "rotation_deadband must be a finite"),
        ("nu_max", 0.0, "nu_max must be positive"),
        ("k2", True, "k2 must be a finite number"),
        ("k3", "50", "k3 must be a finite number"),
    ],
)
def test_params_validation(field, value, message):
    with pytest.raises(ValueError, match=message):
        PhaseControllerParams(**{field: value})


def test_rejects_unknown_mode_and_params():
    with pytest.raises(ValueError, match="mode must be one of wrench, displacement"):
        PhaseController("force")
    with pytest.raises(ValueError, match="params must be a PhaseControllerParams"):
        PhaseController("wrench", params={"k1": 0.1})


def test_weak_reversals_are_held():
    """A nu against the running direction below reversal_threshold is 0."""
    params = PhaseControllerParams(k1=0.1, force_deadband=1.0, reversal_threshold=0.05)
    for push, direction, expected in (
        (-1.3, 1.0, 0.0),  # nu = -0.03 against forward motion: held
        (-1.7, 1.0, -0.07),  # a decisive push back reverses
        (1.3, 1.0, 0.03),  # along the motion: no hysteresis
        (-1.3, -1.0, -0.03),
    ):
        builder = DiagramBuilder()
        dut = builder.AddSystem(PhaseController("wrench", params))
        sources = {
            "F_T": [0.0, 0.0, 0.0, push, 0.0, 0.0],
            "quaternion_WT": [1.0, 0.0, 0.0, 0.0],
            "t_p": [1.0, 0.0, 0.0],
            "t_r": [0.0, 0.0, 0.0],
            "direction": [direction],
        }
        for name, value in sources.items():
            source = builder.AddSystem(ConstantVectorSource(value))
            builder.Connect(source.get_output_port(), dut.GetInputPort(name))
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        nu = dut.GetOutputPort("nu").Eval(dut.GetMyContextFromRoot(context))[0]
        # Soft deadband: k1 (|F| - 1 N); exact up to rounding.
        assert nu == pytest.approx(expected, abs=1e-12)
