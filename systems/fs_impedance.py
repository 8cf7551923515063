"""Operational-space impedance along the Frenet-Serret frame, for a robot arm.

The paper's Appendix (eqs 27-32) for an arm of n >= 6 joints with joint
inertia M(q) (the paper's H), Coriolis and centrifugal torques C(q, v) v,
gravity torques tau_g(q) (generalized forces, so h = C v - tau_g), and the
spatial velocity Jacobian J (6 x n, rows [w; v], of tool frame E's origin,
expressed in W, ``JacobianWrtVariable.kV``):

    tau = M J_H^+ (A_c - Jdot v) + M N xi + C v - tau_g - J^T F_ext_W,   (29)

with the inertia-weighted (dynamically consistent) pseudo-inverse
J_H^+ = M^-1 J^T Lambda, the task-space inertia Lambda = (J M^-1 J^T)^-1,
the null-space projector N = I - J_H^+ J (eq 28), and the null-space command
xi = -K_n v.  Substituting, M J_H^+ = J^T Lambda and M N = M - J^T Lambda J,
which is how the torque is computed.  The task command is eqs (30)-(31)
with acceleration gains K_a = Lambda^-1 K and D_a = Lambda^-1 D:

    A_c = A_WD + Lambda^-1 (K e + D edot),
    e = [2 log(q_WD * conj(q_WE)); p_WD - p_WE],  edot = V_WD - V_WE,

K = blockdiag(R_WF K_q' R_WF^T, R_WF K_p' R_WF^T) (eq 32; K' diagonal along
the tangent, normal and binormal, the columns of R_WF), so that

    tau = J^T (Lambda (A_WD - Jdot v) + K e + D edot - F_ext_W)
          - K_n (M - J^T Lambda J) v + C v - tau_g.

The decisions where the paper is silent: ``docs/method.md``, section
"Decisions where the paper is silent", the impedance controller.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.math import atan2, inv
from pydrake.multibody.plant import MultibodyPlant, MultibodyPlant_
from pydrake.multibody.tree import (
    Frame,
    Frame_,
    JacobianWrtVariable,
    ModelInstanceIndex,
)
from pydrake.systems.framework import BasicVector_, LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem

from kinrefine.models.validation import positive_finite
from kinrefine.systems.free_body_impedance import ImpedanceGains
from kinrefine.systems.station_backend import kernels, resolve_backend

DEFAULT_NULL_SPACE_DAMPING = 10.0
"""K_n [1/s]: null-space velocity decays with a 0.1 s time constant."""

PANDA_GAINS = ImpedanceGains()
"""The paper's Panda set-up: 3000 N/m tangential, 500 N/m normal and binormal
(the rotational stiffness is ImpedanceGains' default)."""

# Below this |u| the relative rotation is treated as zero; the first-order
# term 2 u is then exact to double precision (and differentiable).
_SMALL_ANGLE = 1e-12

_INPUT_SIZES = (
    ("p_WD", 3),
    ("quaternion_WD", 4),
    ("V_WD", 6),
    ("A_WD", 6),
    ("R_WF", 9),
    ("F_ext_W", 6),
)


def rotation_vector_error(q_WD, q_WE):
    """2 log(q_WD * conj(q_WE)) (eqs 6, 31): rotation vector from E to D in W.

    Takes the short way (the product is flipped when its scalar part is
    negative).  Works on floats and AutoDiffXd (w, x, y, z) sequences.
    """
    dw, dx, dy, dz = q_WD
    ew, ex, ey, ez = q_WE
    # q_WD * conj(q_WE), conj(q) = (w, -x, -y, -z).
    w = dw * ew + dx * ex + dy * ey + dz * ez
    x = -dw * ex + dx * ew - dy * ez + dz * ey
    y = -dw * ey + dx * ez + dy * ew - dz * ex
    z = -dw * ez - dx * ey + dy * ex + dz * ew
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    norm_sq = x * x + y * y + z * z
    if norm_sq < _SMALL_ANGLE * _SMALL_ANGLE:
        return np.array((2.0 * x, 2.0 * y, 2.0 * z))
    if isinstance(norm_sq, float):
        norm_u = math.sqrt(norm_sq)
        scale = 2.0 * math.atan2(norm_u, w) / norm_u
    else:
        norm_u = np.sqrt(norm_sq)
        scale = 2.0 * atan2(norm_u, w) / norm_u
    return np.array((scale * x, scale * y, scale * z))


def _values(array) -> np.ndarray:
    """The float values of a float or AutoDiffXd array."""
    if array.dtype != object:
        return array
    return np.array([a.value() for a in array.flat]).reshape(array.shape)


def fs_stiffness_matrix(R_WF, stiffness):
    """Eq (32): K = blockdiag(R_WF K_q' R_WF^T, R_WF K_p' R_WF^T) (6, 6).

    Args:
        R_WF: (3, 3) the FS frame, columns t, n, b.
        stiffness: (6,) K_p' then K_q' along t, n, b (ImpedanceGains'
            ``as_vector`` order); the matrix is in Drake's [w; v] order.
    """
    dtype = object if object in (R_WF.dtype, np.asarray(stiffness).dtype) else float
    K = np.zeros((6, 6), dtype=dtype)
    K[:3, :3] = (R_WF * stiffness[3:]) @ R_WF.T
    K[3:, 3:] = (R_WF * stiffness[:3]) @ R_WF.T
    return K


def principal_sqrt(S, *, tolerance=1e-13, max_iterations=50):
    """The principal square root of S (real positive eigenvalues).

    Denman-Beavers iteration in product form (Higham, Functions of Matrices,
    eq. 6.17) on S / c, c = trace(S) / n: only products and inverses, so it
    runs on float and AutoDiffXd arrays (the derivatives converge with the
    values).  Stops when the iterate M_k is within ``tolerance`` of I.

    Raises:
        numpy.linalg.LinAlgError: no convergence (S singular or with
            eigenvalues off the positive real axis).
    """
    n = S.shape[0]
    identity = np.eye(n)
    scale = np.trace(S) / n
    M_k = S / scale
    Y = M_k
    for _ in range(max_iterations):
        M_inv = inv(M_k)
        Y = 0.5 * Y @ (identity + M_inv)
        M_k = 0.5 * identity + 0.25 * (M_k + M_inv)
        if np.max(np.abs(_values(M_k) - identity)) < tolerance:
            return Y * np.sqrt(scale)
    raise ValueError(f"principal_sqrt did not converge in {max_iterations} iterations")


def task_inertia_and_critical_damping(Lambda_inv, K):
    """Lambda = (J M^-1 J^T)^-1 and the damping D = 2 Lambda (Lambda^-1 K)^(1/2).

    With the task acceleration of eq (30) written as
    A_c = A_WD + K_a e + D_a edot, K_a = Lambda^-1 K (so K is the physical
    stiffness), D_a = 2 sqrt(K_a) is eq (30)'s "D = 2 sqrt(K)" in the task
    coordinates of eq (29): every mode of Lambda edd + D ed + K e = 0 is a
    double root, critically damped.  D is symmetric positive definite:
    D = 2 Lambda^(1/2) (Lambda^(-1/2) K Lambda^(-1/2))^(1/2) Lambda^(1/2).

    Floats use the symmetric form (Cholesky Lambda^-1 = L L^T, eigh of
    L^T K L); AutoDiffXd, which has no eigensolver, uses
    :func:`principal_sqrt`.  Both agree to round-off.
    """
    if Lambda_inv.dtype != object:
        L = np.linalg.cholesky(Lambda_inv)
        L_inv = inv(L)
        w, V = np.linalg.eigh(L.T @ K @ L)
        B = L_inv.T @ V
        return L_inv.T @ L_inv, (B * (2.0 * np.sqrt(w))) @ B.T
    Lambda = inv(Lambda_inv)
    return Lambda, 2.0 * Lambda @ principal_sqrt(Lambda_inv @ K)


@dataclasses.dataclass(slots=True)
class ArmKinematics:
    """The state-dependent terms of eq (29) at one arm state.

    Vectors and matrices are in the arm's velocity order (its columns of the
    plant); any scalar type.  ``M`` and the fields after it are None when
    the velocities are not finite: only ``tau_g`` (at the positions) is then
    known, for the safe hold.

    Attributes:
        tau_g: gravity generalized forces tau_g(q) (n,) [N m].
        M: joint inertia (n, n) [kg m^2].
        Cv: Coriolis and centrifugal torques C(q, v) v (n,) [N m].
        v: joint velocities (n,) [rad/s].
        J: spatial velocity Jacobian of E's origin, rows [w; v], in W (6, n).
        Jdot_v: bias spatial acceleration Jdot v of E, [alpha; a], in W (6,).
        p_WE: position of E (3,) [m].
        quaternion_WE: orientation of E (4,) (w, x, y, z).
        V_WE: spatial velocity J v of E, [w; v], in W (6,).
        Lambda_inv: J M^-1 J^T (6, 6), the inverse task inertia.
    """

    tau_g: np.ndarray
    M: np.ndarray | None = None
    Cv: np.ndarray | None = None
    v: np.ndarray | None = None
    J: np.ndarray | None = None
    Jdot_v: np.ndarray | None = None
    p_WE: np.ndarray | None = None
    quaternion_WE: np.ndarray | None = None
    V_WE: np.ndarray | None = None
    Lambda_inv: np.ndarray | None = None


def impedance_torque(
    kinematics, p_WD, q_WD, V_WD, A_WD, R_WF, F_ext_W, stiffness, null_space_damping
):
    """Eq (29) with eqs (30)-(32), term by term; any scalar type.

    Args:
        kinematics: the arm's :class:`ArmKinematics` (complete).
        p_WD, q_WD, V_WD, A_WD: desired position, unit quaternion
            (w, x, y, z), spatial velocity [w; v] and acceleration.
        R_WF: (3, 3) the FS frame, columns t, n, b.
        F_ext_W: measured wrench on the arm at E, in W (6,), or None.
        stiffness: (6,) K_p' then K_q' along t, n, b.
        null_space_damping: K_n [1/s].

    Returns:
        The unsaturated torques (n,), in the arm's velocity order.

    Raises:
        numpy.linalg.LinAlgError: Lambda^-1 is singular.
    """
    k = kinematics
    K = fs_stiffness_matrix(R_WF, stiffness)
    Lambda, D = task_inertia_and_critical_damping(k.Lambda_inv, K)
    e = np.empty(6, dtype=k.V_WE.dtype)
    e[:3] = rotation_vector_error(q_WD.tolist(), k.quaternion_WE.tolist())
    e[3:] = p_WD - k.p_WE
    wrench = K @ e + D @ (V_WD - k.V_WE)
    if F_ext_W is not None:
        wrench = wrench - F_ext_W
    task = Lambda @ (A_WD - k.Jdot_v) + wrench
    # M N xi with xi = -K_n v and M N = M - J^T Lambda J.
    null = null_space_damping * (k.J.T @ (Lambda @ k.V_WE) - k.M @ k.v)
    return k.J.T @ task + null + k.Cv - k.tau_g


@TemplateSystem.define("FsImpedanceController_", T_list=[float, AutoDiffXd])
def FsImpedanceController_(T):
    # math.sqrt costs a tenth of np.sqrt on one float.
    _sqrt = math.sqrt if T is float else np.sqrt

    class Impl(LeafSystem_[T]):
        """Task-space impedance along the FS frame, eqs (27)-(32).

        See the module docstring for the law and the decisions it makes.

        .. pydrake_system::

            name: FsImpedanceController
            input_ports:
            - estimated_state
            - p_WD
            - quaternion_WD
            - V_WD
            - A_WD
            - R_WF
            - F_ext_W (optional)
            output_ports:
            - actuation
            - tau_unsaturated
            - saturated
            - p_WE
            - quaternion_WE
            - V_WE

        Ports:
            estimated_state: the arm's [q; v] (model_instance's positions
                and velocities, in the plant's order) [rad, rad/s].
            p_WD: desired position of E (3,) [m].
            quaternion_WD: desired orientation (4,) (w, x, y, z); it is
                normalised here.
            V_WD: desired spatial velocity [w_WD; v_WD] (6,) [rad/s, m/s].
            A_WD: desired spatial acceleration [alpha_WD; a_WD] (6,).
            R_WF: Frenet-Serret frame (9,), columns t, n, b stacked
                (``R.flatten(order="F")``, FrenetSerretFrame's layout).
            F_ext_W: measured wrench [torque; force] the environment
                applies on the arm at E, in W (6,); zero when disconnected.
            actuation: joint torques (n_u,) in actuator order, clipped at
                the effort limits [N m].
            tau_unsaturated: the same torques before clipping (n_u,).
            saturated: number of clipped actuators (1,), 0 when none.
            p_WE, quaternion_WE, V_WE: measured pose and spatial velocity
                [w; v] of E, for logging and the displacement of eq (21).

        The stiffness K' is a numeric parameter of the context
        (:meth:`SetStiffness`): the velocity-profile pass raises the
        normal and binormal stiffness.
        """

        def _construct(
            self,
            plant: MultibodyPlant,
            model_instance: ModelInstanceIndex,
            frame_E: Frame,
            gains: ImpedanceGains = PANDA_GAINS,
            *,
            null_space_damping: float = DEFAULT_NULL_SPACE_DAMPING,
            backend: str | None = None,
            converter=None,
        ):
            """
            Args:
                plant: a finalized MultibodyPlant holding the arm (float or
                    T); converted to T and kept by the controller.
                model_instance: the arm, fully actuated, >= 6 velocities.
                frame_E: the controlled frame (flange or TCP) of ``plant``,
                    moved by the arm's joints.
                gains: K' along t, n, b [N/m, N m/rad].
                null_space_damping: K_n [1/s], > 0.
                backend: who runs the float path's kernels
                    (:func:`~kinrefine.systems.station_kernels.task_inertia`,
                    :func:`~kinrefine.systems.station_kernels.impedance_law`):
                    "numba" (compiled) or "python" (their interpreted copy);
                    None takes
                    :func:`~kinrefine.systems.station_backend.default_backend`
                    ("python" without numba).  AutoDiffXd, and a zero
                    stiffness, run :func:`impedance_torque`.

            Raises:
                ValueError: naming the argument that is not as described.
            """
            LeafSystem_[T].__init__(self, converter=converter)
            _check_arguments(plant, model_instance, frame_E, gains)
            self._backend = resolve_backend(backend)
            # Floats run the station kernels, compiled or interpreted;
            # AutoDiffXd the term-by-term law, and fetches no kernel set.
            self._float_kernels = T is float
            self._kernels = kernels(self._backend) if self._float_kernels else None
            self._null_space_damping = positive_finite(
                "null_space_damping [1/s]", null_space_damping
            )
            self._model_instance = model_instance
            self._gains = gains
            # Drake converts a system to another scalar type, or clones it.
            if isinstance(plant, MultibodyPlant_[T]):
                self._plant = plant.Clone()
            else:
                self._plant = plant.ToScalarType[T]()
            self._plant_context = self._plant.CreateDefaultContext()
            self._frame_E = self._plant.get_frame(frame_E.index())
            world = self._plant.world_frame()
            # E's origin, measured and expressed in W; velocities wrt v.
            self._origin = np.zeros(3)
            self._in_W = (world, world)
            self._wrt = JacobianWrtVariable.kV
            self._setup_indices()
            self._no_wrench = np.zeros(6)
            if self._float_kernels and self._backend == "numba":
                self._kernels.warm_up()

            nx = self._nq + self._nv
            self._state_port = self.DeclareVectorInputPort("estimated_state", nx)
            self._ports = {
                name: self.DeclareVectorInputPort(name, size)
                for name, size in _INPUT_SIZES
            }
            self._desired_ports = [
                self._ports[name] for name, _ in _INPUT_SIZES if name != "F_ext_W"
            ]
            self._stiffness = self.DeclareNumericParameter(
                BasicVector_[T](gains.as_vector())
            )
            self._kinematics = self.DeclareCacheEntry(
                "kinematics",
                ValueProducer(
                    allocate=AbstractValue.Make(object()).Clone,
                    calc=self._calc_kinematics,
                ),
                {self._state_port.ticket()},
            )
            self._torques = self.DeclareCacheEntry(
                "torques",
                ValueProducer(
                    allocate=AbstractValue.Make(object()).Clone,
                    calc=self._calc_torques,
                ),
                {
                    self.all_input_ports_ticket(),
                    self.all_parameters_ticket(),
                    self._kinematics.ticket(),
                },
            )
            self._law = impedance_torque
            nu = self._nv
            torques_only = {self._torques.ticket()}
            for name, size, calc in (
                ("actuation", nu, self._calc_actuation),
                ("tau_unsaturated", nu, self._calc_tau_unsaturated),
                ("saturated", 1, self._calc_saturated),
            ):
                self.DeclareVectorOutputPort(
                    name, size, calc, prerequisites_of_calc=torques_only
                )
            kinematics_only = {self._kinematics.ticket()}
            for name, size, calc in (
                ("p_WE", 3, self._calc_p_WE),
                ("quaternion_WE", 4, self._calc_quaternion_WE),
                ("V_WE", 6, self._calc_V_WE),
            ):
                self.DeclareVectorOutputPort(
                    name, size, calc, prerequisites_of_calc=kinematics_only
                )

        def _construct_copy(self, other, converter=None):
            # The other's own plant is converted to T (not the plant it was
            # built from, which the caller may have destroyed since).
            Impl._construct(
                self,
                other._plant,
                other._model_instance,
                other._frame_E,
                other._gains,
                null_space_damping=other._null_space_damping,
                backend=other._backend,
                converter=converter,
            )

        def _setup_indices(self):
            plant = self._plant
            instance = self._model_instance
            self._nq = plant.num_positions(instance)
            self._nv = plant.num_velocities(instance)
            v_index = []
            for joint_index in plant.GetJointIndices(instance):
                joint = plant.get_joint(joint_index)
                start = joint.velocity_start()
                v_index.extend(range(start, start + joint.num_velocities()))
            # The plant orders an instance's velocities by their index.
            self._v_index = np.array(sorted(v_index), dtype=int)
            self._whole_plant = self._nv == plant.num_velocities()
            # Actuator k (in index order) drives velocity u_to_v[k] of the arm.
            velocity_of = {int(v): i for i, v in enumerate(self._v_index)}
            u_to_v, limits = [], []
            for index in plant.GetJointActuatorIndices(instance):
                actuator = plant.get_joint_actuator(index)
                joint = actuator.joint()
                if joint.num_velocities() != 1:
                    raise ValueError(
                        f"model_instance: actuator {actuator.name()!r} drives a "
                        f"{joint.num_velocities()}-DoF joint; only 1-DoF "
                        "joints are supported"
                    )
                u_to_v.append(velocity_of[joint.velocity_start()])
                limits.append(actuator.effort_limit())
            if sorted(u_to_v) != list(range(self._nv)):
                raise ValueError(
                    f"model_instance must be fully actuated: {self._nv} "
                    f"velocities, {len(u_to_v)} actuated"
                )
            self._u_to_v = np.array(u_to_v)
            self._effort_limits = np.array(limits)
            self._limits_v = np.empty(self._nv)
            self._limits_v[self._u_to_v] = self._effort_limits
            self._negative_limits_v = -self._limits_v
            # Actuator order from velocity order (a view when they agree).
            identity = np.array_equal(self._u_to_v, np.arange(self._nv))
            self._to_actuators = slice(None) if identity else self._u_to_v
            if not np.all(np.isfinite(self._effort_limits)):
                raise ValueError(
                    "model_instance: every actuator needs a finite effort "
                    f"limit, got {self._effort_limits.tolist()}"
                )

        @property
        def backend(self) -> str:
            """What computes the float path: "numba" or "python"."""
            return self._backend

        @property
        def plant(self):
            """The controller's own plant (scalar type T)."""
            return self._plant

        @property
        def effort_limits(self) -> np.ndarray:
            """Torque limits (n_u,) in actuator order [N m]."""
            return self._effort_limits.copy()

        def get_estimated_state_input_port(self):
            return self._state_port

        def get_F_ext_W_input_port(self):
            return self._ports["F_ext_W"]

        def SetStiffness(self, context, gains: ImpedanceGains) -> None:
            """Set K' (t, n, b) in ``context`` [N/m, N m/rad]."""
            if not isinstance(gains, ImpedanceGains):
                raise ValueError(
                    f"gains must be ImpedanceGains, got {type(gains).__name__}"
                )
            context.get_mutable_numeric_parameter(self._stiffness).set_value(
                gains.as_vector()
            )

        def _calc_kinematics(self, context, value):
            value.set_value(self._kinematics_at(self._state_port.Eval(context)))

        def _kinematics_at(self, x):
            """ArmKinematics at state x (None if the positions are not finite).

            The only place the internal plant context is written: each
            value carries what it needs, so contexts may interleave.
            """
            plant, plant_context = self._plant, self._plant_context
            if self._float_kernels:
                finite = self._kernels.all_finite(x)
            else:
                values = _values(x)
                finite = np.isfinite(values).all()
            if not finite:
                if not np.isfinite(_values(x)[: self._nq]).all():
                    return None
                x = x.copy()
                x[self._nq :] = 0.0
            plant.SetPositionsAndVelocities(plant_context, self._model_instance, x)
            tau_g = plant.CalcGravityGeneralizedForces(plant_context)
            if not finite:
                return ArmKinematics(tau_g=tau_g[self._v_index])
            M = plant.CalcMassMatrix(plant_context)
            Cv = plant.CalcBiasTerm(plant_context)
            J = plant.CalcJacobianSpatialVelocity(
                plant_context, self._wrt, self._frame_E, self._origin, *self._in_W
            )
            Jdot_v = plant.CalcBiasSpatialAcceleration(
                plant_context, self._wrt, self._frame_E, self._origin, *self._in_W
            ).get_coeffs()
            X_WE = self._frame_E.CalcPoseInWorld(plant_context)
            if not self._whole_plant:
                index = self._v_index
                M = M[np.ix_(index, index)]
                Cv = Cv[index]
                tau_g = tau_g[index]
                J = J[:, index]
            v = x[self._nq :]
            if self._float_kernels:
                Lambda_inv = np.empty((6, 6))
                V_WE = np.empty(6)
                # A broken model's M (not positive definite) gives no task
                # inertia: NaN, which the law turns into the safe hold.
                self._kernels.task_inertia(M, J, v, Lambda_inv, V_WE)
            else:
                Lambda_inv = J @ inv(M) @ J.T
                V_WE = J.dot(v)
            return ArmKinematics(
                tau_g=tau_g,
                M=M,
                Cv=Cv,
                v=v,
                J=J,
                Jdot_v=Jdot_v,
                p_WE=X_WE.translation(),
                quaternion_WE=X_WE.rotation().ToQuaternion().wxyz(),
                V_WE=V_WE,
                Lambda_inv=Lambda_inv,
            )

        def _calc_torques(self, context, value):
            value.set_value(self._torques_from_inputs(context))

        def _torques_from_inputs(self, context):
            """(tau_unsaturated, tau, number clipped), in the arm's velocity order."""
            kinematics = self._kinematics.Eval(context)
            if kinematics is None:
                zero = np.zeros(self._nv, dtype=self._state_port.Eval(context).dtype)
                return zero, zero, 0
            if kinematics.M is None:
                return self._hold(kinematics)
            if self._float_kernels:
                result = self._kernel_torques(context, kinematics)
                if result is not None:
                    return result
            desired = [port.Eval(context) for port in self._desired_ports]
            F_port = self._ports["F_ext_W"]
            F_ext_W = F_port.Eval(context) if F_port.HasValue(context) else None
            if F_ext_W is not None:
                desired.append(F_ext_W)
            if not np.isfinite(_values(np.concatenate(desired))).all():
                return self._hold(kinematics)
            p_WD, quaternion_WD, V_WD, A_WD, R_WF = desired[:5]
            norm = _sqrt(quaternion_WD.dot(quaternion_WD))
            if not norm > 0.0:
                return self._hold(kinematics)
            parameter = context.get_numeric_parameter(self._stiffness)
            # A view for floats (read only here); AutoDiffXd values are copied.
            stiffness = (
                parameter.get_value() if T is float else parameter.CopyToVector()
            )
            try:
                tau = self._law(
                    kinematics,
                    p_WD,
                    quaternion_WD / norm,
                    V_WD,
                    A_WD,
                    R_WF.reshape(3, 3, order="F"),
                    F_ext_W,
                    stiffness,
                    self._null_space_damping,
                )
            except np.linalg.LinAlgError:
                # A singular task inertia (J loses rank): no task to control.
                return self._hold(kinematics)
            if not np.isfinite(_values(tau)).all():
                return self._hold(kinematics)
            return (tau, *self._saturate(tau))

        def _kernel_torques(self, context, kinematics):
            """_torques_from_inputs by :func:`station_kernels.impedance_law`;
            None where the reference law must run (a zero stiffness)."""
            k = kinematics
            p_WD, quaternion_WD, V_WD, A_WD, R_WF = [
                port.Eval(context) for port in self._desired_ports
            ]
            F_port = self._ports["F_ext_W"]
            has_F = F_port.HasValue(context)
            F_ext_W = F_port.Eval(context) if has_F else self._no_wrench
            stiffness = context.get_numeric_parameter(self._stiffness).get_value()
            tau_unsaturated = np.empty(self._nv)
            tau = np.empty(self._nv)
            count = self._kernels.impedance_law(
                k.tau_g,
                k.M,
                k.Cv,
                k.v,
                k.J,
                k.Jdot_v,
                k.p_WE,
                k.quaternion_WE,
                k.V_WE,
                k.Lambda_inv,
                p_WD,
                quaternion_WD,
                V_WD,
                A_WD,
                R_WF,
                F_ext_W,
                has_F,
                stiffness,
                self._null_space_damping,
                self._negative_limits_v,
                self._limits_v,
                tau_unsaturated,
                tau,
            )
            if count == self._kernels.LAW_REFERENCE:
                return None
            return tau_unsaturated, tau, count

        def _saturate(self, tau):
            """tau clipped at the effort limits, and the number clipped."""
            limits = self._limits_v
            if T is float:
                clipped = np.minimum(np.maximum(tau, self._negative_limits_v), limits)
                return clipped, int(np.count_nonzero(clipped != tau))
            clipped = tau.copy()
            count = 0
            for i, limit in enumerate(limits):
                if tau[i] > limit:
                    clipped[i] = T(limit)
                    count += 1
                elif tau[i] < -limit:
                    clipped[i] = T(-limit)
                    count += 1
            return clipped, count

        def _hold(self, kinematics):
            """-tau_g at the state's positions: the safe hold."""
            tau = -kinematics.tau_g
            return (tau, *self._saturate(tau))

        def _calc_actuation(self, context, output):
            _, tau, _ = self._torques.Eval(context)
            output.SetFromVector(tau[self._to_actuators])

        def _calc_tau_unsaturated(self, context, output):
            tau, _, _ = self._torques.Eval(context)
            output.SetFromVector(tau[self._to_actuators])

        def _calc_saturated(self, context, output):
            _, _, count = self._torques.Eval(context)
            output.SetFromVector([float(count)])

        def _complete_kinematics(self, context):
            """The ArmKinematics, or None if the state is not finite."""
            kinematics = self._kinematics.Eval(context)
            if kinematics is None or kinematics.M is None:
                return None
            return kinematics

        def _calc_p_WE(self, context, output):
            kinematics = self._complete_kinematics(context)
            if kinematics is None:
                output.SetZero()
                return
            output.SetFromVector(kinematics.p_WE)

        def _calc_quaternion_WE(self, context, output):
            kinematics = self._complete_kinematics(context)
            if kinematics is None:
                output.SetFromVector([1.0, 0.0, 0.0, 0.0])
                return
            output.SetFromVector(kinematics.quaternion_WE)

        def _calc_V_WE(self, context, output):
            kinematics = self._complete_kinematics(context)
            if kinematics is None:
                output.SetZero()
                return
            output.SetFromVector(kinematics.V_WE)

    return Impl


FsImpedanceController = FsImpedanceController_[None]
"""The float instantiation; ``ToAutoDiffXd()`` converts it."""


def _check_arguments(plant, model_instance, frame_E, gains):
    if not isinstance(plant, (MultibodyPlant_[float], MultibodyPlant_[AutoDiffXd])):
        raise ValueError(f"plant must be a MultibodyPlant, got {type(plant).__name__}")
    if not plant.is_finalized():
        raise ValueError("plant must be finalized (call plant.Finalize() first)")
    if not isinstance(model_instance, ModelInstanceIndex) or not (
        0 <= int(model_instance) < plant.num_model_instances()
    ):
        raise ValueError(
            f"model_instance must be a ModelInstanceIndex of the plant, got "
            f"{model_instance!r}"
        )
    if plant.num_velocities(model_instance) < 6:
        raise ValueError(
            f"model_instance {plant.GetModelInstanceName(model_instance)!r} has "
            f"{plant.num_velocities(model_instance)} velocities; the 6-D task "
            "needs at least 6"
        )
    if plant.num_positions(model_instance) != plant.num_velocities(model_instance):
        raise ValueError(
            "model_instance must have as many positions as velocities (no "
            "quaternion floating joints)"
        )
    if (
        not isinstance(frame_E, (Frame_[float], Frame_[AutoDiffXd]))
        or frame_E.GetParentPlant() is not plant
    ):
        raise ValueError(f"frame_E must be a Frame of the given plant, got {frame_E!r}")
    joints = plant.GetJointIndices(model_instance)
    moved = plant.GetBodiesKinematicallyAffectedBy(joints)
    if frame_E.body().index() not in moved:
        raise ValueError(
            f"frame_E {frame_E.name()!r} is not moved by the joints of "
            f"{plant.GetModelInstanceName(model_instance)!r}"
        )
    if not isinstance(gains, ImpedanceGains):
        raise ValueError(f"gains must be ImpedanceGains, got {type(gains).__name__}")
