"""FsImpedanceController: the Appendix's impedance on a Panda (eqs 27-32)."""

import numpy as np
import pytest
from panda_cases import panda_plant, random_case
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    DiagramBuilder,
    InputPortSelection,
    OutputPortSelection,
)
from pydrake.systems.primitives import (
    ConstantValueSource,
    ConstantVectorSource,
    Linearize,
    LogVectorOutput,
)

from kinrefine.models.panda import add_panda
from kinrefine.systems import station_kernels as sk
from kinrefine.systems.free_body_impedance import ImpedanceGains
from kinrefine.systems.fs_impedance import (
    DEFAULT_NULL_SPACE_DAMPING,
    FsImpedanceController,
    FsImpedanceController_,
    fs_stiffness_matrix,
    impedance_torque,
    principal_sqrt,
    rotation_vector_error,
    task_inertia_and_critical_damping,
)

# An FS frame whose axes are not the world's: t, n, b are the columns.
R_WF_TILTED = RotationMatrix(RollPitchYaw(0.4, -0.7, 1.1)).matrix()


def _build(
    *,
    time_step=1e-3,
    R_WF=R_WF_TILTED,
    wrench_W=None,
    measured_wrench_W=None,
    desired_offset_W=(0.0, 0.0, 0.0),
    null_space_damping=DEFAULT_NULL_SPACE_DAMPING,
):
    """Panda + controller holding the home flange pose (plus an offset).

    wrench_W: [torque; force] applied on the flange at E (or None).
    measured_wrench_W: the value fed to F_ext_W (None: disconnected).
    """
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(time_step))
    robot = add_panda(plant)
    plant.Finalize()
    dut = builder.AddSystem(
        FsImpedanceController(
            plant,
            robot.model_instance,
            robot.flange_frame,
            null_space_damping=null_space_damping,
        )
    )
    builder.Connect(
        plant.get_state_output_port(robot.model_instance),
        dut.get_estimated_state_input_port(),
    )
    builder.Connect(
        dut.GetOutputPort("actuation"),
        plant.get_actuation_input_port(robot.model_instance),
    )
    X_WE0 = robot.flange_frame.CalcPoseInWorld(plant.CreateDefaultContext())
    for name, value in (
        ("p_WD", X_WE0.translation() + np.asarray(desired_offset_W)),
        ("quaternion_WD", X_WE0.rotation().ToQuaternion().wxyz()),
        ("V_WD", np.zeros(6)),
        ("A_WD", np.zeros(6)),
        ("R_WF", np.asarray(R_WF).flatten(order="F")),
    ):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), dut.GetInputPort(name))
    if wrench_W is not None:
        applied = ExternallyAppliedSpatialForce()
        applied.body_index = robot.flange_frame.body().index()
        applied.p_BoBq_B = np.zeros(3)
        applied.F_Bq_W = SpatialForce(wrench_W[:3], wrench_W[3:])
        source = builder.AddSystem(ConstantValueSource(AbstractValue.Make([applied])))
        builder.Connect(
            source.get_output_port(), plant.get_applied_spatial_force_input_port()
        )
    if measured_wrench_W is not None:
        source = builder.AddSystem(ConstantVectorSource(measured_wrench_W))
        builder.Connect(source.get_output_port(), dut.get_F_ext_W_input_port())
    state_log = LogVectorOutput(plant.get_state_output_port(), builder)
    diagram = builder.Build()
    return diagram, plant, robot, dut, X_WE0, state_log


def _flange_pose(plant, robot, diagram_context):
    return robot.flange_frame.CalcPoseInWorld(
        plant.GetMyContextFromRoot(diagram_context)
    )


def _simulate(diagram, duration, v0=None, plant=None):
    simulator = Simulator(diagram)
    if v0 is not None:
        plant.SetVelocities(
            plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), v0
        )
    simulator.AdvanceTo(duration)
    return simulator.get_context()


def test_ports():
    plant, robot = panda_plant(1e-3)
    dut = FsImpedanceController(plant, robot.model_instance, robot.flange_frame)
    inputs = {
        dut.get_input_port(i).get_name(): dut.get_input_port(i).size()
        for i in range(dut.num_input_ports())
    }
    outputs = {
        dut.get_output_port(i).get_name(): dut.get_output_port(i).size()
        for i in range(dut.num_output_ports())
    }
    assert inputs == {
        "estimated_state": 14,
        "p_WD": 3,
        "quaternion_WD": 4,
        "V_WD": 6,
        "A_WD": 6,
        "R_WF": 9,
        "F_ext_W": 6,
    }
    assert outputs == {
        "actuation": 7,
        "tau_unsaturated": 7,
        "saturated": 1,
        "p_WE": 3,
        "quaternion_WE": 4,
        "V_WE": 6,
    }
    np.testing.assert_array_equal(dut.effort_limits, robot.effort_limits)
    # Computed on demand: the torque feeds through from every input; the
    # measured pose only from the state.
    for i in range(dut.num_input_ports()):
        assert dut.HasDirectFeedthrough(i, 0)
    p_WE = dut.GetOutputPort("p_WE").get_index()
    assert dut.HasDirectFeedthrough(0, p_WE)
    assert not dut.HasDirectFeedthrough(1, p_WE)


def test_holds_pose_under_gravity():
    diagram, plant, robot, dut, X_WE0, _ = _build()
    context = _simulate(diagram, 2.0)
    X_WE = _flange_pose(plant, robot, context)
    # The controller's model is the simulated plant, so gravity and bias are
    # cancelled to round-off and the arm, at rest, stays at rest (measured:
    # 0 m).  0.1 mm is what 0.05 N of uncompensated load would sag against
    # the 500 N/m normal spring: any error in the gravity or bias terms of
    # eq (29) (the arm weighs 16.7 kg) fails it by orders of magnitude.
    assert np.linalg.norm(X_WE.translation() - X_WE0.translation()) < 1e-4
    angle = np.linalg.norm(
        rotation_vector_error(
            X_WE.rotation().ToQuaternion().wxyz(),
            X_WE0.rotation().ToQuaternion().wxyz(),
        )
    )
    assert angle < 1e-4
    dut_context = dut.GetMyContextFromRoot(context)
    np.testing.assert_allclose(
        dut.GetOutputPort("p_WE").Eval(dut_context), X_WE.translation(), atol=1e-12
    )


def _case(axis, kind):
    """wrench [torque; force] of magnitude 10 N (or 1 N m) along FS axis."""
    wrench = np.zeros(6)
    direction = R_WF_TILTED[:, axis]
    if kind == "force":
        wrench[3:] = 10.0 * direction
    else:
        wrench[:3] = 1.0 * direction
    return wrench


@pytest.mark.parametrize("kind", ["force", "torque"])
@pytest.mark.parametrize("axis", [0, 1, 2], ids=["t", "n", "b"])
def test_stiffness_along_fs_axes(axis, kind):
    wrench = _case(axis, kind)
    diagram, plant, robot, _, X_WE0, _ = _build(wrench_W=wrench)
    context = _simulate(diagram, 1.5)
    X_WE = _flange_pose(plant, robot, context)
    gains = ImpedanceGains()
    direction = R_WF_TILTED[:, axis]
    if kind == "force":
        displacement = X_WE.translation() - X_WE0.translation()
        stiffness = gains.translational[axis]
        magnitude = 10.0
    else:
        displacement = rotation_vector_error(
            X_WE.rotation().ToQuaternion().wxyz(),
            X_WE0.rotation().ToQuaternion().wxyz(),
        )
        stiffness = gains.rotational[axis]
        magnitude = 1.0
    measured = magnitude / displacement.dot(direction)
    # 5 %: the brief's bound.  In static equilibrium J^T (K e + F) = 0 with
    # J of full row rank gives K e = -F exactly, so the residual is the
    # settling left after 1.5 s (slowest axis ~ 10 rad/s, critically damped).
    assert measured == pytest.approx(stiffness, rel=0.05)
    # The displacement is along the pushed axis only (K' is diagonal in FS).
    off_axis = displacement - displacement.dot(direction) * direction
    assert np.linalg.norm(off_axis) < 0.05 * np.linalg.norm(displacement)


def test_measured_wrench_is_compensated():
    wrench = _case(1, "force")
    diagram, plant, robot, _, X_WE0, _ = _build(
        wrench_W=wrench, measured_wrench_W=wrench
    )
    context = _simulate(diagram, 0.5)
    X_WE = _flange_pose(plant, robot, context)
    # Eq (29)'s J^T F term cancels the measured wrench exactly: the 20 mm
    # the normal spring would yield shrinks to round-off (1 um bound).
    assert np.linalg.norm(X_WE.translation() - X_WE0.translation()) < 1e-6


def _null_space_velocity(plant, robot, elbow_speed=0.2):
    """A joint velocity through the elbow projected on the dynamically
    consistent null space, N = I - M^-1 J^T Lambda J."""
    context = plant.CreateDefaultContext()
    M = plant.CalcMassMatrix(context)
    J = plant.CalcJacobianSpatialVelocity(
        context,
        JacobianWrtVariable.kV,
        robot.flange_frame,
        np.zeros(3),
        plant.world_frame(),
        plant.world_frame(),
    )
    M_inv = np.linalg.inv(M)
    Lambda = np.linalg.inv(J @ M_inv @ J.T)
    N = np.eye(7) - M_inv @ J.T @ Lambda @ J
    v = np.zeros(7)
    v[2] = elbow_speed
    return N @ v


def test_null_space_motion_decays_at_K_n():
    null_space_damping = 10.0
    diagram, plant, robot, _, X_WE0, state_log = _build(
        null_space_damping=null_space_damping
    )
    v0 = _null_space_velocity(plant, robot)
    context = _simulate(diagram, 0.4, v0=v0, plant=plant)
    log = state_log.FindLog(context)
    t = log.sample_times()
    speed = np.linalg.norm(log.data()[7:], axis=0)
    window = (t > 0.05) & (t < 0.35)
    rate = -np.polyfit(t[window], np.log(speed[window]), 1)[0]
    # 3 %: xi = -K_n v gives d(N v)/dt = -K_n N v to first order in v; the
    # neglected Ndot v term and the 1 ms step (K_n dt = 1 %) are below it.
    assert rate == pytest.approx(null_space_damping, rel=0.03)
    # The task stays put while the arm self-moves: J v0 = 0 and J v stays
    # small, so the flange moves less than 1 mm while the elbow turns.
    X_WE = _flange_pose(plant, robot, context)
    assert np.linalg.norm(X_WE.translation() - X_WE0.translation()) < 1e-3


def test_torque_saturates_at_effort_limits():
    diagram, _, robot, dut, _, _ = _build(desired_offset_W=(0.5, -0.3, 0.3))
    context = diagram.CreateDefaultContext()
    dut_context = dut.GetMyContextFromRoot(context)
    tau = dut.GetOutputPort("actuation").Eval(dut_context)
    unsaturated = dut.GetOutputPort("tau_unsaturated").Eval(dut_context)
    limits = robot.effort_limits
    # The 0.65 m error asks for more than the limits (else the test is void).
    assert np.any(np.abs(unsaturated) > limits)
    assert np.all(np.abs(tau) <= limits)
    clipped = np.abs(unsaturated) > limits
    np.testing.assert_array_equal(
        tau[clipped], np.sign(unsaturated[clipped]) * limits[clipped]
    )
    np.testing.assert_array_equal(tau[~clipped], unsaturated[~clipped])
    assert dut.GetOutputPort("saturated").Eval(dut_context)[0] == clipped.sum()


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


def _off_pose_inputs(robot):
    q = robot.q_home + np.array((0.05, -0.04, 0.03, 0.06, -0.05, 0.04, -0.03))
    v = np.array((0.1, -0.2, 0.15, 0.05, -0.1, 0.2, 0.1))
    X_WD = RigidTransform(
        RotationMatrix(RollPitchYaw(0.05, -0.03, 0.08)), [0.32, 0.02, 0.55]
    ) @ RigidTransform(RotationMatrix.MakeXRotation(np.pi))
    return q, v, X_WD


def test_autodiff_matches_float_and_finite_differences():
    plant, robot = panda_plant(0.0)
    dut = FsImpedanceController(plant, robot.model_instance, robot.flange_frame)
    dut_ad = dut.ToAutoDiffXd()
    assert isinstance(dut_ad, FsImpedanceController_[AutoDiffXd])
    q, v, X_WD = _off_pose_inputs(robot)
    F_ext_W = np.array((0.2, -0.1, 0.3, 2.0, -1.0, 3.0))

    def tau_float(q_):
        context = dut.CreateDefaultContext()
        _fixed_inputs(dut, context, q_, v, X_WD, R_WF_TILTED, F_ext_W)
        return dut.GetOutputPort("tau_unsaturated").Eval(context)

    context_ad = dut_ad.CreateDefaultContext()
    _fixed_inputs(dut_ad, context_ad, q, v, X_WD, R_WF_TILTED, F_ext_W)
    q_ad = np.array([AutoDiffXd(q[i], np.eye(7)[i]) for i in range(7)])
    dut_ad.get_estimated_state_input_port().FixValue(
        context_ad, np.concatenate((q_ad, [AutoDiffXd(x) for x in v]))
    )
    tau_ad = dut_ad.GetOutputPort("tau_unsaturated").Eval(context_ad)
    reference = tau_float(q)
    assert np.max(np.abs(reference)) > 1.0  # a non-trivial torque
    # 1e-10: the same arithmetic in double; only operation order differs.
    np.testing.assert_allclose(ExtractValue(tau_ad).ravel(), reference, atol=1e-10)
    gradient = ExtractGradient(tau_ad)
    step = 1e-6
    finite_difference = np.column_stack(
        [
            (tau_float(q + step * e) - tau_float(q - step * e)) / (2 * step)
            for e in np.eye(7)
        ]
    )
    # Central differences with h = 1e-6 on O(100 N m/rad) slopes: truncation
    # O(h^2) and round-off O(eps tau / h) ~ 1e-8, so 1e-5 has margin.
    np.testing.assert_allclose(gradient, finite_difference, atol=1e-5)


def test_linearized_continuous_loop_is_stable():
    diagram, *_ = _build(time_step=0.0)
    context = diagram.CreateDefaultContext()
    linear = Linearize(
        diagram,
        context,
        input_port_index=InputPortSelection.kNoInput,
        output_port_index=OutputPortSelection.kNoOutput,
    )
    eigenvalues = np.linalg.eigvals(linear.A())
    assert linear.A().shape == (14, 14)
    order = np.argsort(np.abs(eigenvalues))
    # The paper's null-space command xi = -K_n v damps self-motion but does
    # not restore it: the self-motion angle is an integrator, one eigenvalue
    # at 0 (|.| < 1e-6: round-off of the 14 x 14 eigen-solve).
    assert abs(eigenvalues[order[0]]) < 1e-6
    rest = eigenvalues[order[1:]]
    # All the others are strictly stable and none oscillates: with critical
    # damping each task mode is a double real root, which the URDF's joint
    # damping (0.003 N m s/rad) splits into two real roots.  An underdamped
    # design (per-axis D, damping ratio 0.64 here) fails the 1e-6 bound.
    assert np.all(rest.real < -1.0)
    assert np.max(np.abs(rest.imag)) < 1e-6
    # The self-motion's velocity decays at K_n (0.3 %: the joint damping
    # 0.003 N m s/rad against the self-motion inertia adds ~0.02 1/s).
    assert np.min(np.abs(rest + DEFAULT_NULL_SPACE_DAMPING)) < 0.03


def _random_spd(rng, n, scales):
    A = rng.normal(size=(n, n))
    Q, _ = np.linalg.qr(A)
    return (Q * scales) @ Q.T


def test_damping_is_critical_in_task_coordinates():
    rng = np.random.default_rng(4)
    Lambda_ref = _random_spd(rng, 6, [0.02, 0.05, 0.1, 2.0, 3.0, 5.0])
    K = fs_stiffness_matrix(R_WF_TILTED, ImpedanceGains().as_vector())
    Lambda, D = task_inertia_and_critical_damping(np.linalg.inv(Lambda_ref), K)
    # Round-off of a 6 x 6 inverse with condition ~250: 1e-10 relative.
    np.testing.assert_allclose(Lambda, Lambda_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(D, D.T, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(D) > 0.0)
    # D_a = Lambda^-1 D is 2 sqrt(K_a): (D_a / 2)^2 = K_a = Lambda^-1 K.
    half_D_a = np.linalg.solve(Lambda, D) / 2.0
    K_a = np.linalg.solve(Lambda, K)
    np.testing.assert_allclose(
        half_D_a @ half_D_a, K_a, rtol=1e-9, atol=1e-9 * np.abs(K_a).max()
    )
    # The AutoDiff path (Denman-Beavers) gives the same D to round-off.
    as_ad = np.vectorize(AutoDiffXd, otypes=[object])
    _, D_ad = task_inertia_and_critical_damping(
        as_ad(np.linalg.inv(Lambda_ref)), as_ad(K)
    )
    np.testing.assert_allclose(ExtractValue(D_ad), D, rtol=1e-9, atol=1e-9)


def test_principal_sqrt():
    rng = np.random.default_rng(5)
    S = _random_spd(rng, 6, [1.0, 10.0, 50.0, 300.0, 1000.0, 3000.0]) @ (
        _random_spd(rng, 6, [0.5, 1.0, 1.0, 2.0, 2.0, 4.0])
    )
    root = principal_sqrt(S)
    # Converged to 1e-13 in M_k; the residual scales with |S| ~ 1e4.
    np.testing.assert_allclose(root @ root, S, atol=1e-9 * np.abs(S).max())
    assert np.all(np.linalg.eigvals(root).real > 0.0)


def test_non_finite_input_gives_gravity_hold():
    plant, robot = panda_plant(1e-3)
    dut = FsImpedanceController(plant, robot.model_instance, robot.flange_frame)
    q, v, X_WD = _off_pose_inputs(robot)
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, q)
    hold = -plant.CalcGravityGeneralizedForces(plant_context)
    for port, value in (
        ("p_WD", [np.nan, 0.0, 0.5]),
        ("quaternion_WD", [0.0, 0.0, 0.0, 0.0]),
        ("R_WF", np.full(9, np.inf)),
        ("F_ext_W", [0, 0, 0, np.nan, 0, 0]),
    ):
        context = dut.CreateDefaultContext()
        _fixed_inputs(dut, context, q, v, X_WD, R_WF_TILTED, None)
        dut.GetInputPort(port).FixValue(context, value)
        tau = dut.GetOutputPort("actuation").Eval(context)
        # Same function of q in the same plant: exact to round-off.
        np.testing.assert_allclose(tau, hold, atol=1e-12, err_msg=port)
    context = dut.CreateDefaultContext()
    _fixed_inputs(dut, context, q, v, X_WD, R_WF_TILTED, None)
    dut.get_estimated_state_input_port().FixValue(
        context, np.concatenate((q, [np.nan] * 7))
    )
    np.testing.assert_allclose(
        dut.GetOutputPort("actuation").Eval(context), hold, atol=1e-12
    )
    dut.get_estimated_state_input_port().FixValue(
        context, np.concatenate(([np.nan] * 7, v))
    )
    for name in ("actuation", "tau_unsaturated", "p_WE", "quaternion_WE", "V_WE"):
        assert np.all(np.isfinite(dut.GetOutputPort(name).Eval(context))), name


def test_singular_configuration_gives_gravity_hold():
    plant, robot = panda_plant(1e-3)
    dut = FsImpedanceController(plant, robot.model_instance, robot.flange_frame)
    _, v, X_WD = _off_pose_inputs(robot)
    q = np.zeros(7)  # stretched up: the flange Jacobian has rank 5
    context = dut.CreateDefaultContext()
    _fixed_inputs(dut, context, q, v, X_WD, R_WF_TILTED, None)
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, q)
    hold = -plant.CalcGravityGeneralizedForces(plant_context)
    # Same function of q in the same plant: exact to round-off.
    np.testing.assert_allclose(
        dut.GetOutputPort("actuation").Eval(context), hold, atol=1e-12
    )


def test_bad_arguments_are_named():
    plant, robot = panda_plant(1e-3)
    _, other_robot = panda_plant(1e-3)
    with pytest.raises(ValueError, match="frame_E"):
        FsImpedanceController(plant, robot.model_instance, other_robot.flange_frame)
    with pytest.raises(ValueError, match="frame_E"):
        FsImpedanceController(plant, robot.model_instance, plant.world_frame())
    with pytest.raises(ValueError, match="null_space_damping"):
        FsImpedanceController(
            plant, robot.model_instance, robot.flange_frame, null_space_damping=0.0
        )
    with pytest.raises(ValueError, match="gains"):
        FsImpedanceController(
            plant, robot.model_instance, robot.flange_frame, (3000.0, 500.0, 500.0)
        )
    with pytest.raises(ValueError, match="translational stiffness"):
        ImpedanceGains(translational=(3000.0, -500.0, 500.0))
    with pytest.raises(ValueError, match="model_instance"):
        FsImpedanceController(
            plant, plant.world_frame().model_instance(), robot.flange_frame
        )
    unfinalized = MultibodyPlant(1e-3)
    add_panda(unfinalized)
    with pytest.raises(ValueError, match="finalized"):
        FsImpedanceController(unfinalized, robot.model_instance, robot.flange_frame)


def test_set_stiffness_scales_the_spring_torque():
    plant, robot = panda_plant(1e-3)
    dut = FsImpedanceController(plant, robot.model_instance, robot.flange_frame)
    context = dut.CreateDefaultContext()
    X_WE0 = robot.flange_frame.CalcPoseInWorld(plant.CreateDefaultContext())
    # At rest (v = 0, V_WD = A_WD = 0) the torque beyond gravity is J^T K e;
    # a 1 mm error along n sees only K'_n.
    X_WD = RigidTransform(
        X_WE0.rotation(), X_WE0.translation() + 1e-3 * R_WF_TILTED[:, 1]
    )
    dut.get_estimated_state_input_port().FixValue(
        context, np.concatenate((robot.q_home, np.zeros(7)))
    )
    dut.GetInputPort("p_WD").FixValue(context, X_WD.translation())
    dut.GetInputPort("quaternion_WD").FixValue(
        context, X_WD.rotation().ToQuaternion().wxyz()
    )
    dut.GetInputPort("V_WD").FixValue(context, np.zeros(6))
    dut.GetInputPort("A_WD").FixValue(context, np.zeros(6))
    dut.GetInputPort("R_WF").FixValue(context, R_WF_TILTED.flatten(order="F"))
    plant_context = plant.CreateDefaultContext()
    hold = -plant.CalcGravityGeneralizedForces(plant_context)
    spring = dut.GetOutputPort("actuation").Eval(context) - hold
    dut.SetStiffness(context, ImpedanceGains(translational=(3000.0, 1000.0, 500.0)))
    stiffer = dut.GetOutputPort("actuation").Eval(context) - hold
    assert np.max(np.abs(spring)) > 0.1  # 0.5 N at the flange: a real torque
    # 1e-9 N m: the same arithmetic, K'_n doubled; round-off only.
    np.testing.assert_allclose(stiffer, 2.0 * spring, atol=1e-9)


def test_float_fast_path_matches_autodiff_reference():
    plant, robot = panda_plant(1e-3)
    dut = FsImpedanceController(plant, robot.model_instance, robot.flange_frame)
    dut_ad = dut.ToAutoDiffXd()
    rng = np.random.default_rng(7)
    for _ in range(20):
        q, v, X_WD, R_WF, gains, F_ext_W = random_case(rng, robot)
        results = []
        for system in (dut, dut_ad):
            context = system.CreateDefaultContext()
            _fixed_inputs(system, context, q, v, X_WD, R_WF, F_ext_W)
            system.SetStiffness(context, gains)
            results.append(
                [
                    ExtractValue(system.GetOutputPort(name).Eval(context)).ravel()
                    for name in ("tau_unsaturated", "p_WE", "quaternion_WE", "V_WE")
                ]
            )
        (tau, *pose), (tau_ad, *pose_ad) = results
        # The float path (one eigensolve of K^(1/2) Lambda^-1 K^(1/2)) and
        # the AutoDiffXd path (inverses, Denman-Beavers to 1e-13) are the
        # same law: they differ by round-off, amplified by the condition of
        # Lambda (2e3-4e3 here).  Measured: 1.3e-15 of the largest torque;
        # 1e-11 leaves room for another BLAS.
        scale = max(1.0, np.max(np.abs(tau)))
        np.testing.assert_allclose(tau, tau_ad, rtol=0.0, atol=1e-11 * scale)
        for value, value_ad in zip(pose, pose_ad):
            np.testing.assert_allclose(value, value_ad, rtol=0.0, atol=1e-12)


def _kernel_law(dut, kinematics, p_WD, q_WD, V_WD, A_WD, R_WF, F_ext_W, K, K_n):
    """The float path's law (station_kernels.impedance_law, compiled) on
    impedance_torque's arguments: its code and unsaturated torques."""
    k = kinematics
    tau_unsaturated, tau = np.empty(k.v.size), np.empty(k.v.size)
    code = sk.impedance_law(
        k.tau_g, k.M, k.Cv, k.v, k.J, k.Jdot_v, k.p_WE, k.quaternion_WE, k.V_WE,
        k.Lambda_inv, p_WD, q_WD, V_WD, A_WD, R_WF.ravel(order="F"),
        np.zeros(6) if F_ext_W is None else F_ext_W, F_ext_W is not None,
        K, K_n, -dut._limits_v, dut._limits_v, tau_unsaturated, tau,
    )  # fmt: skip
    return code, tau_unsaturated


def test_float_fast_path_matches_float_reference_law():
    plant, robot = panda_plant(1e-3)
    dut = FsImpedanceController(plant, robot.model_instance, robot.flange_frame)
    rng = np.random.default_rng(8)
    for _ in range(50):
        q, v, X_WD, R_WF, gains, F_ext_W = random_case(rng, robot)
        kinematics = dut._kinematics_at(np.concatenate((q, v)))
        args = (
            kinematics,
            X_WD.translation(),
            X_WD.rotation().ToQuaternion().wxyz(),
            rng.normal(size=6),
            rng.normal(size=6),
            R_WF,
            F_ext_W,
            gains.as_vector(),
            rng.uniform(1.0, 20.0),
        )
        code, fast = _kernel_law(dut, *args)
        assert code != sk.LAW_REFERENCE
        reference = impedance_torque(*args)
        # Eq (29) term by term (Cholesky, eigh, inverses) against the
        # eigen-coordinates form: round-off only (measured 2e-14 of the
        # largest torque).
        scale = max(1.0, np.max(np.abs(reference)))
        np.testing.assert_allclose(fast, reference, rtol=0.0, atol=1e-11 * scale)


def test_zero_stiffness_takes_the_reference_law():
    plant, robot = panda_plant(1e-3)
    dut = FsImpedanceController(plant, robot.model_instance, robot.flange_frame)
    q, v, X_WD = _off_pose_inputs(robot)
    kinematics = dut._kinematics_at(np.concatenate((q, v)))
    stiffness = ImpedanceGains().as_vector()
    stiffness[1] = 0.0  # a free normal axis (ImpedanceGains forbids it)
    args = (
        kinematics,
        X_WD.translation(),
        X_WD.rotation().ToQuaternion().wxyz(),
        np.zeros(6),
        np.zeros(6),
        R_WF_TILTED,
        None,
        stiffness,
        DEFAULT_NULL_SPACE_DAMPING,
    )
    # K^(1/2) is singular, so the eigen-coordinates form does not apply:
    # the kernel hands the tick to the term-by-term law, which still gives
    # finite torques.
    code, _ = _kernel_law(dut, *args)
    assert code == sk.LAW_REFERENCE
    assert np.isfinite(impedance_torque(*args)).all()


def test_plant_state_is_set_once_per_state_change():
    plant, robot = panda_plant(1e-3)
    dut = FsImpedanceController(plant, robot.model_instance, robot.flange_frame)
    calls = []
    kinematics_at = dut._kinematics_at

    def counting(x):
        calls.append(x.copy())
        return kinematics_at(x)

    dut._kinematics_at = counting
    context = dut.CreateDefaultContext()
    q, v, X_WD = _off_pose_inputs(robot)
    _fixed_inputs(dut, context, q, v, X_WD, R_WF_TILTED, None)
    names = [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())]
    for name in names:
        dut.GetOutputPort(name).Eval(context)
    assert len(calls) == 1
    # A new desired pose recomputes the torques, not the kinematics.
    before = dut.GetOutputPort("actuation").Eval(context)
    dut.GetInputPort("p_WD").FixValue(
        context, X_WD.translation() + np.array((0.0, 0.0, 0.01))
    )
    assert not np.allclose(dut.GetOutputPort("actuation").Eval(context), before)
    for name in names:
        dut.GetOutputPort(name).Eval(context)
    assert len(calls) == 1
    dut.get_estimated_state_input_port().FixValue(context, np.concatenate((q, 2 * v)))
    for name in names:
        dut.GetOutputPort(name).Eval(context)
    assert len(calls) == 2


def test_measured_pose_and_velocity_match_the_plant():
    plant, robot = panda_plant(1e-3)
    dut = FsImpedanceController(plant, robot.model_instance, robot.flange_frame)
    rng = np.random.default_rng(9)
    contexts, expected = [], []
    for _ in range(3):
        q, v, X_WD, R_WF, _, _ = random_case(rng, robot)
        context = dut.CreateDefaultContext()
        _fixed_inputs(dut, context, q, v, X_WD, R_WF, None)
        contexts.append(context)
        plant_context = plant.CreateDefaultContext()
        plant.SetPositionsAndVelocities(plant_context, np.concatenate((q, v)))
        X_WE = robot.flange_frame.CalcPoseInWorld(plant_context)
        V_WE = robot.flange_frame.CalcSpatialVelocityInWorld(plant_context)
        expected.append(
            (X_WE.translation(), X_WE.rotation().ToQuaternion().wxyz(), V_WE)
        )
    # Interleaved contexts: each output comes from its own context's state,
    # whatever the controller's internal plant context last held.
    for _ in range(2):
        for context, (p_WE, quaternion_WE, V_WE) in zip(contexts, expected):
            dut.GetOutputPort("actuation").Eval(context)
            np.testing.assert_allclose(
                dut.GetOutputPort("p_WE").Eval(context), p_WE, atol=1e-14
            )
            np.testing.assert_allclose(
                dut.GetOutputPort("quaternion_WE").Eval(context),
                quaternion_WE,
                atol=1e-14,
            )
            # J v against Drake's velocity kinematics: round-off.
            np.testing.assert_allclose(
                dut.GetOutputPort("V_WE").Eval(context),
                V_WE.get_coeffs(),
                atol=1e-13,
            )
