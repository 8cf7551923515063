"""The compiled station kernels against their interpreted copy.

Each station system (FsImpedanceController, HumanOperator,
WristForceTorqueSensor, AutonomousDrive) is built twice, ``backend="numba"``
and ``backend="python"`` (the same kernels run by CPython,
:func:`kinrefine.systems.jit.interpreted`), fed the same inputs, and
compared.  The operator, the sensor and the drive are plain float
arithmetic: compared exactly.  The impedance law's eigensolve is numba's
``eigh`` against numpy's: compared to round-off (see
:mod:`kinrefine.systems.station_kernels`).
"""

import math

import numpy as np
import pytest
from panda_cases import panda_plant, random_case
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.systems.analysis import Simulator

from kinrefine.systems import jit, stack_kernel
from kinrefine.systems import station_kernels as sk
from kinrefine.systems.autonomous_drive import AutonomousDrive
from kinrefine.systems.fs_impedance import FsImpedanceController
from kinrefine.systems.ft_sensor import FtSensorOptions, WristForceTorqueSensor
from kinrefine.systems.human_operator import (
    OPERATOR_IDX,
    HumanOperator,
    Leg,
    OperatorParams,
    TargetPath,
)
from kinrefine.systems.phase_controller import PhaseControllerParams
from kinrefine.systems.station_backend import (
    default_backend,
    resolve_backend,
    station_backend,
)

BACKENDS = ("python", "numba")


def _fixed_inputs(dut, context, q, v, X_WD, R_WF, F_ext_W):
    dut.get_estimated_state_input_port().FixValue(context, np.concatenate((q, v)))
    dut.GetInputPort("p_WD").FixValue(context, X_WD.translation())
    dut.GetInputPort("quaternion_WD").FixValue(
        context, X_WD.rotation().ToQuaternion().wxyz()
    )
    dut.GetInputPort("V_WD").FixValue(context, [0.1, -0.2, 0.05, 0.02, 0.0, -0.03])
    dut.GetInputPort("A_WD").FixValue(context, [0.3, 0.1, -0.2, 0.5, -0.4, 0.2])
    dut.GetInputPort("R_WF").FixValue(context, R_WF.flatten(order="F"))
    if F_ext_W is not None:
        dut.get_F_ext_W_input_port().FixValue(context, F_ext_W)


def _unit(rng, n=4):
    q = rng.standard_normal(n)
    return q / np.linalg.norm(q)


def test_backend_choice():
    assert default_backend() == "numba"
    assert resolve_backend(None) == "numba"
    with station_backend("python"):
        assert default_backend() == "python"
        assert HumanOperator(_curve(), [Leg()]).backend == "python"
    assert HumanOperator(_curve(), [Leg()]).backend == "numba"
    with pytest.raises(ValueError, match="backend"):
        resolve_backend("cython")


def test_the_interpreted_copy_runs_no_compiled_code():
    copy = jit.interpreted(sk)
    assert copy is jit.interpreted(sk)  # made once
    assert copy is not sk and copy.__name__.endswith(jit.INTERPRETED_SUFFIX)
    for name in ("impedance_law", "operator_update", "sensor_update", "drive_wrench"):
        assert jit.is_compiled(getattr(sk, name)), name
        assert not jit.is_compiled(getattr(copy, name)), name
    # A kernel imported from another module is that module's interpreted
    # copy's, not the compiled one (the copy calls nothing compiled).
    assert copy.quat_log_relative is jit.interpreted(stack_kernel).quat_log_relative
    assert not any(jit.is_compiled(value) for value in vars(copy).values())


def test_without_numba_the_decorator_is_the_identity(monkeypatch):
    monkeypatch.setattr(jit, "njit", None)

    def kernel(x):
        return 2.0 * x

    assert jit.njit_cached(kernel) is kernel
    assert jit.interpreted(sk) is sk  # nothing to interpret
    assert default_backend() == "python"
    with pytest.raises(ValueError, match="numba"):
        resolve_backend("numba")


def test_warm_up_is_recorded():
    sk.warm_up()
    assert sk.first_call_seconds() > 0.0


# ------------------------------------------------------------ controller
def test_controller_backends_agree():
    plant, robot = panda_plant(1e-3)
    duts = [
        FsImpedanceController(
            plant, robot.model_instance, robot.flange_frame, backend=backend
        )
        for backend in BACKENDS
    ]
    assert [dut.backend for dut in duts] == list(BACKENDS)
    assert duts[1].ToAutoDiffXd().backend == "numba"
    rng = np.random.default_rng(3)
    names = ("tau_unsaturated", "actuation", "saturated", "p_WE", "quaternion_WE")
    for case in range(100):
        q, v, X_WD, R_WF, gains, F_ext_W = random_case(rng, robot)
        if case % 10 == 0:
            F_ext_W = None
        outputs = []
        for dut in duts:
            context = dut.CreateDefaultContext()
            _fixed_inputs(dut, context, q, v, X_WD, R_WF, F_ext_W)
            dut.SetStiffness(context, gains)
            outputs.append(
                {n: dut.GetOutputPort(n).Eval(context).copy() for n in (*names, "V_WE")}
            )
        python, numba = outputs
        # Cholesky and eigh in the kernel, dposv / dsyev and OpenBLAS in
        # numpy: round-off, amplified by the condition of Lambda (measured
        # 4e-15 of the largest torque).
        scale = max(1.0, np.max(np.abs(python["tau_unsaturated"])))
        for name in ("tau_unsaturated", "actuation"):
            np.testing.assert_allclose(
                numba[name], python[name], rtol=0.0, atol=1e-12 * scale
            )
        assert numba["saturated"] == python["saturated"]
        # The pose is Drake's, the same calls in both backends.
        for name in ("p_WE", "quaternion_WE"):
            np.testing.assert_array_equal(numba[name], python[name])
        np.testing.assert_allclose(numba["V_WE"], python["V_WE"], rtol=0, atol=1e-14)


def test_controller_faults_agree():
    plant, robot = panda_plant(1e-3)
    rng = np.random.default_rng(4)
    q, v, X_WD, R_WF, _, _ = random_case(rng, robot)
    cases = {
        "nan_desired": dict(p_WD=np.full(3, np.nan)),
        "zero_quaternion": dict(quaternion_WD=np.zeros(4)),
        "nan_wrench": dict(F_ext_W=np.full(6, np.nan)),
        "nan_velocity": dict(estimated_state=np.concatenate((q, np.full(7, np.nan)))),
        "nan_position": dict(estimated_state=np.full(14, np.nan)),
    }
    for name, inputs in cases.items():
        results = []
        for backend in BACKENDS:
            dut = FsImpedanceController(
                plant, robot.model_instance, robot.flange_frame, backend=backend
            )
            context = dut.CreateDefaultContext()
            _fixed_inputs(dut, context, q, v, X_WD, R_WF, None)
            for port, value in inputs.items():
                dut.GetInputPort(port).FixValue(context, value)
            results.append(
                [
                    dut.GetOutputPort(n).Eval(context).copy()
                    for n in ("actuation", "tau_unsaturated", "saturated")
                ]
            )
        for a, b in zip(*results):
            np.testing.assert_array_equal(a, b, err_msg=name)


def test_law_kernel_hands_a_zero_stiffness_to_the_reference():
    plant, robot = panda_plant(1e-3)
    dut = FsImpedanceController(
        plant, robot.model_instance, robot.flange_frame, backend="numba"
    )
    rng = np.random.default_rng(5)
    _, _, X_WD, R_WF, _, _ = random_case(rng, robot)
    # A stretched arm (q = 0): Lambda^-1 singular; with a zero stiffness the
    # kernel hands the tick to the Python reference law.
    k = dut._kinematics_at(np.zeros(14))
    stiffness = np.array((3000.0, 0.0, 500.0, 50.0, 50.0, 50.0))
    out = np.empty(7), np.empty(7)
    code = sk.impedance_law(
        k.tau_g, k.M, k.Cv, k.v, k.J, k.Jdot_v, k.p_WE, k.quaternion_WE, k.V_WE,
        k.Lambda_inv, X_WD.translation(), np.array((1.0, 0.0, 0.0, 0.0)),
        np.zeros(6), np.zeros(6), R_WF.ravel(order="F"), np.zeros(6), False,
        stiffness, 10.0, -dut._limits_v, dut._limits_v, *out,
    )  # fmt: skip
    assert code == sk.LAW_REFERENCE


def test_task_inertia_of_a_broken_mass_matrix_is_nan():
    M = -np.eye(7)
    J = np.ones((6, 7))
    Lambda_inv, V_WE = np.empty((6, 6)), np.empty(6)
    assert not sk.task_inertia(M, J, np.ones(7), Lambda_inv, V_WE)
    assert np.isnan(Lambda_inv).all()
    np.testing.assert_array_equal(V_WE, np.full(6, 7.0))


# -------------------------------------------------------------- operator
def _curve():
    """A bent path that turns, with unequal knots."""
    progress = np.array((0.0, 0.13, 0.4, 0.55, 0.8, 1.0))
    p = np.column_stack((0.4 * progress, 0.05 * np.sin(3 * progress), progress**2))
    q = [
        RotationMatrix.MakeZRotation(1.2 * s)
        .multiply(RotationMatrix.MakeXRotation(0.3 * s))
        .ToQuaternion()
        .wxyz()
        for s in progress
    ]
    return TargetPath(progress=progress, p=p, q=np.array(q))


OPERATOR_CASES = {
    "default": dict(params=OperatorParams(), feel=False),
    "felt_tangent_correction": dict(
        params=OperatorParams(correction_time=0.5, anticipate=False, turn_pause=0.01),
        feel=True,
    ),
    "no_delay_no_noise": dict(
        params=OperatorParams(
            reaction_delay=0.0, force_noise_std=0.0, torque_noise_std=0.0
        ),
        feel=False,
    ),
}


@pytest.mark.parametrize("case", sorted(OPERATOR_CASES))
def test_operator_backends_are_bit_identical(case):
    params, feel = OPERATOR_CASES[case]["params"], OPERATOR_CASES[case]["feel"]
    target = _curve()
    plan = [
        Leg(to=0.6, speed=0.5, dwell=0.02),
        Leg(to=0.2, speed_profile=[[0.3, 0.4], [0.5, 0.8]]),
        Leg(to=1.0, speed=0.9),
    ]
    duts = [
        HumanOperator(
            target, plan, params, initial_progress=0.1, feel_tangent=feel, backend=b
        )
        for b in BACKENDS
    ]
    contexts = [dut.CreateDefaultContext() for dut in duts]
    simulators = [Simulator(dut, context) for dut, context in zip(duts, contexts)]
    rng = np.random.default_rng(11)
    robot = 0.1
    legs = set()
    for tick in range(3000):
        hand = duts[0].GetOutputPort("hand_progress").Eval(contexts[0])[0]
        robot += 0.3 * (hand - robot) + 0.002 * rng.standard_normal()
        p, q = target.pose(robot)
        p = p + 0.01 * rng.standard_normal(3)
        q = q + 0.01 * rng.standard_normal(4)  # slightly denormalised
        V = rng.standard_normal(6)
        t_p = _unit(rng, 3) * (1.0 if tick % 7 else 1.5)  # sometimes unusable
        progress = np.nan if tick % 97 == 5 else robot
        if tick % 501 == 3:
            p = np.full(3, np.nan)
        if tick == 2500:
            for dut, context in zip(duts, contexts):
                dut.TakeHold(context, 0.7)
        outputs = []
        for dut, context, simulator in zip(duts, contexts, simulators):
            dut.get_p_WT_input_port().FixValue(context, p)
            dut.get_quaternion_WT_input_port().FixValue(context, q)
            dut.get_V_WT_input_port().FixValue(context, V)
            dut.get_progress_input_port().FixValue(context, [progress])
            if feel:
                dut.get_t_p_input_port().FixValue(context, t_p)
            outputs.append(
                [
                    dut.GetOutputPort(name).Eval(context).copy()
                    for name in ("wrench_W", "wrench_T", "leg", "p_WH")
                ]
            )
            simulator.AdvanceTo((tick + 1) * 1e-3)
        for a, b in zip(*outputs):
            np.testing.assert_array_equal(a, b, err_msg=f"tick {tick}")
        np.testing.assert_array_equal(
            contexts[0].get_discrete_state_vector().value(),
            contexts[1].get_discrete_state_vector().value(),
            err_msg=f"tick {tick}",
        )
        legs.add(
            float(contexts[1].get_discrete_state_vector().value()[OPERATOR_IDX.leg])
        )
    assert len(legs) > 1  # the plan moved on


def test_target_lookup_is_exact():
    target = _curve()
    arrays = [np.array(a) for a in (target._knots, target._p, target._q)]
    rates = [np.array(a) for a in (target._dp, target._half_r, target._omega)]
    knots = [0.0, 0.13, 0.4, 1.0]
    for sigma in (*np.linspace(-0.1, 1.1, 301), *knots, *np.nextafter(knots, 2)):
        np.testing.assert_array_equal(
            sk.target_evaluate(*arrays, *rates, float(sigma)),
            target._evaluate(float(sigma)),
        )


# ---------------------------------------------------------------- sensor
@pytest.mark.parametrize(
    "options",
    [
        FtSensorOptions(),
        FtSensorOptions(
            noise_std=(0.01, 0.02, 0.03, 0.5, 0.6, 0.7),
            seed=3,
            bias=(0.1, -0.2, 0.3, 1.0, -2.0, 3.0),
            cutoff_hz=30.0,
            gravity_compensation=True,
        ),
    ],
)
def test_sensor_backends_agree(options):
    duts = [
        WristForceTorqueSensor(
            weld_joint_index=2,
            options=options,
            tool_body_index=1,
            tool_mass=0.7,
            p_SCm=(0.01, -0.02, 0.1),
            backend=backend,
        )
        for backend in BACKENDS
    ]
    contexts = [dut.CreateDefaultContext() for dut in duts]
    simulators = [Simulator(dut, context) for dut, context in zip(duts, contexts)]
    rng = np.random.default_rng(2)
    for tick in range(300):
        coeffs = 10.0 * rng.standard_normal(6)
        if tick in (7, 8):
            coeffs[4] = np.nan
        reaction = [SpatialForce() for _ in range(3)]
        reaction[2] = SpatialForce(coeffs)
        R = RotationMatrix.MakeZRotation(0.01 * tick).multiply(
            RotationMatrix.MakeXRotation(0.3)
        )
        poses = [RigidTransform(), RigidTransform(R, [0.1, 0.2, 0.3])]
        for dut, context, simulator in zip(duts, contexts, simulators):
            dut.GetInputPort("reaction_forces").FixValue(context, reaction)
            if options.gravity_compensation:
                dut.GetInputPort("body_poses").FixValue(context, poses)
            simulator.AdvanceTo((tick + 1) * options.period)
        a, b = (c.get_discrete_state_vector().value() for c in contexts)
        # The tool weight's R_WS^T g: OpenBLAS in numpy, sequential sums in
        # the kernel (round-off); everything else exact.
        np.testing.assert_array_equal(a[:6], b[:6])
        np.testing.assert_allclose(a[6:12], b[6:12], rtol=0.0, atol=1e-13)
        np.testing.assert_array_equal(a[12:], b[12:])
        assert b[13] == tick  # the sample at (tick + 1) period is the next step's
        for name in ("F_S", "fault"):
            np.testing.assert_allclose(
                duts[0].GetOutputPort(name).Eval(contexts[0]),
                duts[1].GetOutputPort(name).Eval(contexts[1]),
                rtol=0.0,
                atol=1e-13,
            )


# ----------------------------------------------------------------- drive
def test_drive_backends_agree():
    params = PhaseControllerParams()
    duts = [
        AutonomousDrive(params, force_limit=15.0, time_step=1e-3, backend=backend)
        for backend in BACKENDS
    ]
    contexts = [dut.CreateDefaultContext() for dut in duts]
    rng = np.random.default_rng(6)
    for case in range(200):
        nu = (0.0, 0.5, -0.7, 1.0)[case % 4]
        inputs = {
            "wrench_T": rng.standard_normal(6),
            "quaternion_WT": _unit(rng),
            "t_p": _unit(rng, 3),
            "F_S": 10.0 * rng.standard_normal(6),
        }
        values = []
        for dut, context in zip(duts, contexts):
            dut.SetSpeed(context, nu)
            for name, value in inputs.items():
                dut.GetInputPort(name).FixValue(context, value)
            values.append(dut.GetOutputPort("F_T").Eval(context).copy())
        np.testing.assert_array_equal(values[0][:3], values[1][:3])
        # R_WT^T f_W: OpenBLAS in numpy, sequential sums in the kernel.
        np.testing.assert_allclose(values[0], values[1], rtol=0.0, atol=1e-14)
        if nu == 0.0:
            np.testing.assert_array_equal(values[1], inputs["wrench_T"])
        else:
            assert not math.isclose(values[1][3], inputs["wrench_T"][3])
