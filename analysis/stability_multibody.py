r"""The variant (b) admittance loop with a real UR10: the multibody check.

:mod:`kinrefine.analysis.stability` finds the critical learning gain K_l*
of the reduced loop along the contact normal (one axis, the arm an ideal
critically damped second-order system of stiffness k_robot).  This module
builds the same loop around a full UR10 MultibodyPlant and takes K_l* from
the AutoDiffXd Jacobian of the diagram's periodic discrete update, to check
the reduction: does a six-joint arm with configuration-dependent inertia
behave, along the normal, like the series of k_robot (from
:func:`~kinrefine.systems.stiff_arm.tcp_compliance`) and k_env?

The diagram (all at T = 1 ms, all convertible to AutoDiffXd)::

    ForcingLearner --f--> CdmpAxis --p_d--> ZeroOrderHold (the IK's tick)
        --> AffineSystem (p_d -> [q_d; 0]) --> InverseDynamicsController
        --> UR10 plant (discrete, sampled output ports off)
    plant state --> NormalSpringEnvironment --spatial force--> plant
                                            --F--> sensor holds --> ForcingLearner

The diagram's update is x_{k+1} = A(K_l) x_k near the operating point with
A affine in K_l (K_l multiplies the learner's input only), so
:class:`MultibodyLoop` takes A_0 = A(0) and E = A(1) - A(0) from two
AutoDiffXd Jacobians per k_env and bisects the spectral radius of A_0 + K E
for K_l* (:meth:`MultibodyLoop.critical_gain`).  The reduced model it is
compared with (:meth:`MultibodyLoop.reduced_params`) has k_robot =
1 / (n^T C n), C the TCP compliance J_v M^-1 J_v^T / Kp, and omega_n = wn.

Modelling decisions and the time-domain check: ``docs/experiments/stability.md``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce_
from pydrake.multibody.plant import (
    ExternallyAppliedSpatialForce_,
    MultibodyPlant,
    MultibodyPlant_,
)
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import BasicVector_, DiagramBuilder, LeafSystem_
from pydrake.systems.primitives import (
    AffineSystem,
    ConstantVectorSource,
    LogVectorOutput,
    MatrixGain,
    ZeroOrderHold,
)
from pydrake.systems.scalar_conversion import TemplateSystem

from kinrefine.analysis.admittance_loop import (
    AdmittanceLoopParams,
    CdmpAxis,
    ForcingLearner,
    LoopRun,
)
from kinrefine.analysis.stability import (
    bisect_stable_gain,
    critical_gain,
    critical_gain_closed_form,
    judge_run,
    time_domain_plan,
)
from kinrefine.models.tools import add_tool
from kinrefine.models.ur10 import add_ur10
from kinrefine.models.validation import as_array, finite, positive_finite
from kinrefine.systems.stiff_arm import (
    UR10_REFLECTED_INERTIA,
    StiffArmParams,
    critically_damped_gains,
    make_controller_plant,
    make_stiff_arm,
    natural_frequency,
    tcp_compliance,
)


@dataclass(frozen=True)
class MultibodyLoopOptions:
    """The arm of the multibody loop.

    Attributes:
        bandwidth_hz: joint loop bandwidth [Hz] (Kp = wn^2, Kd = 2 wn), as
            :class:`~kinrefine.systems.stiff_arm.StiffArmParams`.
        tool_kind: the tool on the flange (:data:`kinrefine.models.tools.TOOL_KINDS`).
        normal_W: direction into the environment, in W (normalised here);
            the default presses straight down along the peg's axis.
        reflected_inertia: drive inertia per joint [kg m^2].
    """

    bandwidth_hz: float = 20.0
    tool_kind: str = "peg"
    normal_W: tuple = (0.0, 0.0, -1.0)
    reflected_inertia: tuple = UR10_REFLECTED_INERTIA

    def __post_init__(self):
        positive_finite("bandwidth_hz", self.bandwidth_hz)
        n = as_array("normal_W", self.normal_W, (3,))
        norm = float(np.linalg.norm(n))
        if not norm > 0.0:
            raise ValueError(
                f"normal_W must be a nonzero 3-vector, got {self.normal_W!r}"
            )
        object.__setattr__(self, "normal_W", tuple((n / norm).tolist()))


@TemplateSystem.define("NormalSpringEnvironment_", T_list=[float, AutoDiffXd])
def NormalSpringEnvironment_(T):
    class Impl(LeafSystem_[T]):
        """A linear spring-damper plane acting on a frame E of the plant.

        x = n . (p_WE - p_WS) (penetration, > 0 into the environment),
        F = -k_env x - c_env x', applied at E as the world force F n.

        .. pydrake_system::

            name: NormalSpringEnvironment
            input_ports:
            - state
            output_ports:
            - spatial_forces
            - F
            - x

        Ports:
            state: the plant's state [q; v] (nq + nv,).
            spatial_forces: list of one ExternallyAppliedSpatialForce on the
                body of E, at E (for the plant's applied spatial force input).
            F: force of the environment on the tool along n (1,) [N].
            x: penetration and its rate [x, x'] (2,) [m, m/s].

        Numeric parameter: [k_env [N/m], c_env [N s/m]] (:meth:`SetContact`),
        by default the constructor's ``k_env``, ``c_env`` (0: no contact).
        """

        def _construct(
            self, plant, frame_E, p_WS, n_W, k_env=0.0, c_env=0.0, converter=None
        ):
            LeafSystem_[T].__init__(self, converter=converter)
            if isinstance(plant, MultibodyPlant_[T]):
                self._plant = plant.Clone()
            else:
                self._plant = plant.ToScalarType[T]()
            self._plant_context = self._plant.CreateDefaultContext()
            self._frame_E = self._plant.get_frame(frame_E.index())
            self._body_index = self._frame_E.body().index()
            self._p_BE = frame_E.GetFixedPoseInBodyFrame().translation()
            self._p_WS = np.array(p_WS, dtype=float)
            self._n_W = np.array(n_W, dtype=float)
            nx = self._plant.num_positions() + self._plant.num_velocities()
            self._state = self.DeclareVectorInputPort("state", nx)
            self._default_contact = (float(k_env), float(c_env))
            self._contact = self.DeclareNumericParameter(
                BasicVector_[T](list(self._default_contact))
            )
            self.DeclareAbstractOutputPort(
                "spatial_forces",
                lambda: AbstractValue.Make([ExternallyAppliedSpatialForce_[T]()]),
                self._calc_spatial_forces,
            )
            self.DeclareVectorOutputPort("F", 1, self._calc_F)
            self.DeclareVectorOutputPort("x", 2, self._calc_x)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other._plant,
                other._frame_E,
                other._p_WS,
                other._n_W,
                *other._default_contact,
                converter=converter,
            )

        def SetContact(self, context, k_env: float, c_env: float = 0.0) -> None:
            """Set k_env [N/m] and c_env [N s/m]."""
            context.get_mutable_numeric_parameter(self._contact).SetFromVector(
                [k_env, c_env]
            )

        def _penetration(self, context):
            plant, plant_context = self._plant, self._plant_context
            plant.SetPositionsAndVelocities(plant_context, self._state.Eval(context))
            world = plant.world_frame()
            p_WE = self._frame_E.CalcPoseInWorld(plant_context).translation()
            J = plant.CalcJacobianTranslationalVelocity(
                plant_context,
                JacobianWrtVariable.kV,
                self._frame_E,
                np.zeros(3),
                world,
                world,
            )
            v_WE = J @ plant.GetVelocities(plant_context)
            x = self._n_W @ (p_WE - self._p_WS)
            return x, self._n_W @ v_WE

        def _force(self, context):
            k_env, c_env = context.get_numeric_parameter(self._contact).CopyToVector()
            x, x_dot = self._penetration(context)
            return -k_env * x - c_env * x_dot

        def _calc_spatial_forces(self, context, output):
            force = ExternallyAppliedSpatialForce_[T]()
            force.body_index = self._body_index
            force.p_BoBq_B = self._p_BE
            force.F_Bq_W = SpatialForce_[T](
                np.zeros(3, dtype=object) * 0.0, self._force(context) * self._n_W
            )
            output.set_value([force])

        def _calc_F(self, context, output):
            output.SetFromVector([self._force(context)])

        def _calc_x(self, context, output):
            output.SetFromVector(list(self._penetration(context)))

    return Impl


NormalSpringEnvironment = NormalSpringEnvironment_[None]


@dataclass(frozen=True, eq=False)
class MultibodyLoopHandles:
    """The systems of :func:`make_multibody_admittance_loop`.

    Attributes:
        params: the loop's parameters (k_env, c_env set on the environment).
        options: the arm's options.
        plant: the UR10 plant (discrete).
        controller_plant: the controller's continuous plant (keep alive).
        environment: :class:`NormalSpringEnvironment`.
        ik_hold: ZeroOrderHold of p_d (the differential IK's tick).
        joint_map: AffineSystem p_d -> [q_d; 0].
        controller: the InverseDynamicsController.
        cdmp: :class:`~kinrefine.analysis.admittance_loop.CdmpAxis`.
        learner: :class:`~kinrefine.analysis.admittance_loop.ForcingLearner`.
        sensor_holds: ZeroOrderHolds of F, first to last.
        q0: the operating point [rad].
        robot_stiffness: 1 / (n^T C n) at q0 [N/m].
        omega_n: the joint loop's natural frequency [rad/s].
        force_logger: VectorLogSink of the environment's F, or None.
    """

    params: AdmittanceLoopParams
    options: MultibodyLoopOptions
    plant: MultibodyPlant
    controller_plant: MultibodyPlant
    environment: object
    ik_hold: ZeroOrderHold
    joint_map: AffineSystem
    controller: InverseDynamicsController
    cdmp: object
    learner: object
    sensor_holds: tuple
    q0: np.ndarray
    robot_stiffness: float
    omega_n: float
    force_logger: object = None


def _add_wall_and_learning(
    builder, plant, controller_plant, frame_E, p_WS, n_W, params
):
    """The normal wall at p_WS (NormalSpringEnvironment on the plant, its
    wrench applied to it) and the learning axis (CdmpAxis, ForcingLearner),
    as both multibody loops name them."""
    environment = builder.AddNamedSystem(
        "environment",
        NormalSpringEnvironment(
            controller_plant, frame_E, p_WS, n_W, params.k_env, params.c_env
        ),
    )
    builder.Connect(plant.get_state_output_port(), environment.GetInputPort("state"))
    builder.Connect(
        environment.GetOutputPort("spatial_forces"),
        plant.get_applied_spatial_force_input_port(),
    )
    cdmp = builder.AddNamedSystem("cdmp", CdmpAxis(params))
    learner = builder.AddNamedSystem("learner", ForcingLearner(params))
    return environment, cdmp, learner


def add_multibody_admittance_loop(
    builder: DiagramBuilder,
    params: AdmittanceLoopParams | None = None,
    options: MultibodyLoopOptions | None = None,
    *,
    log_period: float | None = None,
) -> MultibodyLoopHandles:
    """Add the loop of the module docstring around a UR10 plant to ``builder``.

    The environment's k_env and c_env are params' (the default value of its
    numeric parameter; ``handles.environment.SetContact`` changes them in a
    context).

    Args:
        builder: where to add the systems (named as in the module docstring).
        params: CDMP, learner, sensor and contact (k_robot and omega_n are
            not used: the arm is the plant); defaults if None.
        options: the arm; defaults if None.
        log_period: if given, log the environment's F at this period [s]
            (simulation only; a logger adds a publish event, not state).
    """
    params = AdmittanceLoopParams() if params is None else params
    options = MultibodyLoopOptions() if options is None else options
    T = params.time_step
    plant = builder.AddNamedSystem("plant", MultibodyPlant(T))
    robot = add_ur10(plant)
    tool = add_tool(plant, robot, options.tool_kind)
    plant.SetUseSampledOutputPorts(False)
    plant.Finalize()
    for index, inertia in zip(
        plant.GetJointActuatorIndices(robot.model_instance), options.reflected_inertia
    ):
        actuator = plant.get_joint_actuator(index)
        actuator.set_default_rotor_inertia(inertia)
        actuator.set_default_gear_ratio(1.0)
    controller_plant, _, controller_tool = make_controller_plant(plant, robot, tool)
    kp, kd = critically_damped_gains(options.bandwidth_hz)

    # The operating point: q_home, E on the surface.
    q0 = np.array(robot.q_home)
    c_context = controller_plant.CreateDefaultContext()
    controller_plant.SetPositions(c_context, q0)
    frame_E = controller_tool.frame_E
    p_WS = frame_E.CalcPoseInWorld(c_context).translation()
    n_W = np.array(options.normal_W)
    world = controller_plant.world_frame()
    J6 = controller_plant.CalcJacobianSpatialVelocity(
        c_context, JacobianWrtVariable.kV, frame_E, np.zeros(3), world, world
    )
    dq_dp = np.linalg.solve(J6, np.concatenate((np.zeros(3), n_W)))
    compliance = tcp_compliance(controller_plant, c_context, frame_E, kp)
    robot_stiffness = 1.0 / float(n_W @ compliance @ n_W)

    environment, cdmp, learner = _add_wall_and_learning(
        builder, plant, controller_plant, frame_E, p_WS, n_W, params
    )
    ik_hold, joint_map, controller = add_joint_tracking(
        builder, plant, controller_plant, robot, dq_dp, q0, kp, kd, T
    )
    builder.Connect(learner.GetOutputPort("f"), cdmp.GetInputPort("f"))
    builder.Connect(cdmp.GetOutputPort("p_d"), ik_hold.get_input_port())
    source = environment.GetOutputPort("F")
    holds = []
    for index in range(params.sensor_delay_steps):
        hold = builder.AddNamedSystem(f"sensor_hold_{index}", ZeroOrderHold(T, 1))
        builder.Connect(source, hold.get_input_port())
        source = hold.get_output_port()
        holds.append(hold)
    builder.Connect(source, learner.GetInputPort("d"))
    force_logger = None
    if log_period is not None:
        force_logger = LogVectorOutput(
            environment.GetOutputPort("F"),
            builder,
            publish_period=positive_finite("log_period", log_period),
        )
    return MultibodyLoopHandles(
        params=params,
        options=options,
        plant=plant,
        controller_plant=controller_plant,
        environment=environment,
        ik_hold=ik_hold,
        joint_map=joint_map,
        controller=controller,
        cdmp=cdmp,
        learner=learner,
        sensor_holds=tuple(holds),
        q0=q0,
        robot_stiffness=robot_stiffness,
        omega_n=natural_frequency(options.bandwidth_hz),
        force_logger=force_logger,
    )


def make_multibody_admittance_loop(
    params: AdmittanceLoopParams | None = None,
    options: MultibodyLoopOptions | None = None,
    *,
    log_period: float | None = None,
):
    """The loop of the module docstring around a UR10 plant, as a Diagram.

    Args:
        params, options, log_period: as :func:`add_multibody_admittance_loop`.

    Returns:
        (diagram, :class:`MultibodyLoopHandles`); the default context is the
        operating point (q_home, at rest, on the surface, f = 0) with
        params' k_env and c_env.
    """
    builder = DiagramBuilder()
    handles = add_multibody_admittance_loop(
        builder, params, options, log_period=log_period
    )
    return builder.Build(), handles


def diagram_state(context) -> np.ndarray:
    """All discrete state groups of ``context`` concatenated, in group order."""
    state = context.get_discrete_state()
    return np.concatenate(
        [state.get_vector(i).CopyToVector() for i in range(state.num_groups())]
    )


def set_diagram_state(context, values) -> None:
    """Write the concatenation of :func:`diagram_state` back into ``context``."""
    state = context.get_discrete_state()
    values = np.asarray(values)
    start = 0
    for i in range(state.num_groups()):
        size = state.get_vector(i).size()
        context.SetDiscreteState(i, values[start : start + size])
        start += size


def periodic_update(diagram, context) -> np.ndarray:
    """x_{k+1} by ``EvalUniquePeriodicDiscreteUpdate``, groups concatenated."""
    update = diagram.EvalUniquePeriodicDiscreteUpdate(context)
    return np.concatenate(
        [update.get_vector(i).CopyToVector() for i in range(update.num_groups())]
    )


class MultibodyLoop:
    """One multibody loop, its AutoDiffXd copy, and the Jacobians it gives.

    Args:
        params: as :func:`make_multibody_admittance_loop` (k_env, c_env are
            the defaults; :meth:`jacobian` takes others).
        options: the arm.
    """

    def __init__(
        self,
        params: AdmittanceLoopParams | None = None,
        options: MultibodyLoopOptions | None = None,
    ):
        self.diagram, self.handles = make_multibody_admittance_loop(params, options)
        self.params = self.handles.params
        self._float_context = self.diagram.CreateDefaultContext()
        self.operating_point = diagram_state(self._float_context)
        self._ad = self.diagram.ToAutoDiffXd()
        self._ad_context = self._ad.CreateDefaultContext()
        by_name = {s.get_name(): s for s in self._ad.GetSystems()}
        self._ad_environment = by_name["environment"]
        self._ad_learner = by_name["learner"]
        self.size = self.operating_point.size

    @property
    def robot_stiffness(self) -> float:
        """k_robot along n at the operating point [N/m]."""
        return self.handles.robot_stiffness

    def reduced_params(self, params: AdmittanceLoopParams | None = None):
        """The reduced model of the same loop: k_robot and omega_n of this arm."""
        params = self.params if params is None else params
        return replace(
            params, k_robot=self.robot_stiffness, omega_n=self.handles.omega_n
        )

    def jacobian(self, k_env: float, K_l: float, c_env: float = 0.0, state=None):
        """d x_{k+1} / d x_k by AutoDiffXd at ``state`` (the operating point)."""
        context = self._ad_context
        self._ad_environment.SetContact(
            self._ad_environment.GetMyMutableContextFromRoot(context),
            AutoDiffXd(float(k_env)),
            AutoDiffXd(float(c_env)),
        )
        self._ad_learner.SetGain(
            self._ad_learner.GetMyMutableContextFromRoot(context),
            AutoDiffXd(float(K_l)),
        )
        x0 = self.operating_point if state is None else np.asarray(state, float)
        set_diagram_state(context, InitializeAutoDiff(x0))
        return ExtractGradient(periodic_update(self._ad, context))

    def parts(self, k_env: float, c_env: float = 0.0):
        """(A_0, E) with A(K_l) = A_0 + K_l E at the operating point."""
        A0 = self.jacobian(k_env, 0.0, c_env)
        return A0, self.jacobian(k_env, 1.0, c_env) - A0

    def float_update(self, k_env: float, K_l: float, state, c_env: float = 0.0):
        """x_{k+1} of the float diagram from ``state`` (for finite differences)."""
        context = self._float_context
        env = self.handles.environment
        env.SetContact(env.GetMyMutableContextFromRoot(context), k_env, c_env)
        learner = self.handles.learner
        learner.SetGain(learner.GetMyMutableContextFromRoot(context), K_l)
        set_diagram_state(context, state)
        return periodic_update(self.diagram, context)

    def critical_gain(
        self, k_env: float, c_env: float = 0.0, *, rtol: float = 1e-6
    ) -> float:
        """K_l* [m/N] of the multibody loop (inf in free space or at nu = 0)."""
        if k_env == 0.0 or self.params.nu == 0.0:
            return math.inf
        A0, E = self.parts(k_env, c_env)
        reduced = replace(self.reduced_params(), k_env=float(k_env), c_env=c_env)
        return bisect_stable_gain(
            lambda K: np.max(np.abs(np.linalg.eigvals(A0 + K * E))) < 1.0,
            critical_gain_closed_form(reduced),
            rtol,
        )

    def spectral_radii(self, k_env: float, K_l_grid, c_env: float = 0.0):
        """max |eig A(K_l)| for each gain of ``K_l_grid`` at one k_env."""
        K = as_array("K_l_grid", K_l_grid, (None,))
        A0, E = self.parts(k_env, c_env)
        eigenvalues = np.linalg.eigvals(A0[None] + K[:, None, None] * E[None])
        return np.max(np.abs(eigenvalues), axis=1)


def critical_gain_curve_multibody(
    k_env_grid,
    params: AdmittanceLoopParams | None = None,
    options: MultibodyLoopOptions | None = None,
    *,
    rtol: float = 1e-6,
    loop: MultibodyLoop | None = None,
) -> np.ndarray:
    """K_l* [m/N] of the multibody loop for each k_env [N/m] of the grid."""
    loop = MultibodyLoop(params, options) if loop is None else loop
    grid = as_array("k_env_grid", k_env_grid, (None,))
    return np.array([loop.critical_gain(float(k), rtol=rtol) for k in grid])


def stability_map_multibody(
    k_env_grid, K_l_grid, params=None, options=None, *, loop=None
) -> np.ndarray:
    """Spectral radii of the multibody loop over (k_env, K_l)."""
    loop = MultibodyLoop(params, options) if loop is None else loop
    grid = as_array("k_env_grid", k_env_grid, (None,))
    return np.array([loop.spectral_radii(float(k), K_l_grid) for k in grid])


@dataclass(frozen=True)
class MultibodyComparison:
    """K_l* of the multibody loop beside the reduced model's.

    Attributes:
        k_env: environment stiffnesses (K,) [N/m].
        multibody: K_l* of the UR10 diagram (K,) [m/N].
        reduced: K_l* of the reduced model with this arm's k_robot (K,).
        closed_form: closed form (d) of the reduced model (K,).
        robot_stiffness: k_robot used [N/m].
        seconds: wall time of the multibody column [s].
    """

    k_env: np.ndarray
    multibody: np.ndarray
    reduced: np.ndarray
    closed_form: np.ndarray
    robot_stiffness: float
    seconds: float

    @property
    def ratio(self) -> np.ndarray:
        """multibody / reduced."""
        return self.multibody / self.reduced


def compare_with_reduced(
    k_env_grid, params=None, options=None, *, loop=None
) -> MultibodyComparison:
    """The agreement table of the module docstring's question."""
    loop = MultibodyLoop(params, options) if loop is None else loop
    grid = as_array("k_env_grid", k_env_grid, (None,))
    start = time.perf_counter()
    multibody = critical_gain_curve_multibody(grid, loop=loop)
    seconds = time.perf_counter() - start
    reduced_params = loop.reduced_params()
    reduced = np.array(
        [critical_gain(replace(reduced_params, k_env=float(k))) for k in grid]
    )
    closed = np.array(
        [
            critical_gain_closed_form(replace(reduced_params, k_env=float(k)))
            for k in grid
        ]
    )
    return MultibodyComparison(
        k_env=grid,
        multibody=multibody,
        reduced=reduced,
        closed_form=closed,
        robot_stiffness=loop.robot_stiffness,
        seconds=seconds,
    )


# ------------------------------------------------------- time domain
TIME_DOMAIN_K_ENV = (1e2, 1e4, 1e6)
"""Environment stiffnesses of the multibody time-domain check [N/m]: both
ends and the middle of the sweep's 1e2-1e6 N/m."""

DEFAULT_FORCING_OFFSET = 1e-4
"""Initial forcing offset of :func:`simulate_multibody_loop`, as the path
displacement f / (alpha_z beta_z) it commands [m]: 0.1 mm.  The runs stay
far from the effort limits (25 N at most, at 1e6 N/m): measured at 1e4
N/m and 1.2 K_l*, offsets of 1e-5 and 1e-3 m give the same envelope rate
to 1e-5 up to 130 N; beyond ~150 N the elbow's limit binds."""


ARMS = ("analysis", "station")
"""The arms of :func:`simulate_multibody_loop`: ``analysis``, the diagram
that is linearised (:func:`make_multibody_admittance_loop`); ``station``,
the stiff arm of the UR10 station
(:func:`~kinrefine.systems.stiff_arm.make_stiff_arm`: Drake's
DifferentialInverseKinematicsIntegrator, the torque Saturation, the wrist
F/T sensor with tool-load compensation, sampled plant output ports)."""


@dataclass(frozen=True, eq=False)
class StationLoopHandles:
    """The systems of :func:`add_station_admittance_loop`.

    Attributes:
        params: the loop's parameters (k_env, c_env the environment's
            defaults).
        options: the arm's options.
        plant: the UR10 plant (discrete, sampled output ports).
        arm: the :class:`~kinrefine.systems.stiff_arm.StiffArmHandles`.
        environment: :class:`NormalSpringEnvironment`.
        cdmp: :class:`~kinrefine.analysis.admittance_loop.CdmpAxis`.
        learner: :class:`~kinrefine.analysis.admittance_loop.ForcingLearner`.
        normal_force: MatrixGain F_S -> the sensor's force along n (1,) [N],
            the learner's input.
        p_WS: E at q_0, on the surface (3,) [m].
        n_W: the normal into the environment (3,).
    """

    params: AdmittanceLoopParams
    options: MultibodyLoopOptions
    plant: MultibodyPlant
    arm: object
    environment: object
    cdmp: object
    learner: object
    normal_force: object
    p_WS: np.ndarray
    n_W: np.ndarray

    @property
    def controller(self):
        """The arm's InverseDynamicsController (before its Saturation)."""
        return self.arm.controller


def add_station_admittance_loop(
    builder: DiagramBuilder,
    params: AdmittanceLoopParams | None = None,
    options: MultibodyLoopOptions | None = None,
) -> StationLoopHandles:
    """The loop with the UR10 station's stiff arm (:data:`ARMS`).

    CDMP and learner along the normal as in the analysis diagram; p_d is
    sent as the pose p_WS + n p_d with E's orientation at q_0 held, and the
    learner reads the wrist sensor's force along n (the load the tool
    applies to the sensor, rotated to W with R_WS at q_0: the environment's
    force on the tool plus the peg's inertial force) in place of the
    analysis diagram's ideal sensor holds (the sensor samples at 1 kHz).
    The default context is the operating point (q_home, at rest, E on the
    surface, f = 0; the IK starts at the measured q).
    """
    params = AdmittanceLoopParams() if params is None else params
    options = MultibodyLoopOptions() if options is None else options
    T = params.time_step
    plant = builder.AddNamedSystem("plant", MultibodyPlant(T))
    robot = add_ur10(plant)
    tool = add_tool(plant, robot, options.tool_kind)
    plant.Finalize()
    arm = make_stiff_arm(
        builder,
        plant,
        robot,
        tool,
        StiffArmParams(
            bandwidth_hz=options.bandwidth_hz,
            reflected_inertia=options.reflected_inertia,
        ),
    )
    controller_context = arm.controller_plant.CreateDefaultContext()
    arm.controller_plant.SetPositions(controller_context, np.array(robot.q_home))
    frame_E = arm.controller_tool.frame_E
    X_WE = frame_E.CalcPoseInWorld(controller_context)
    p_WS = X_WE.translation()
    R_WS = arm.controller_tool.frame_S.CalcPoseInWorld(controller_context).rotation()
    n_W = np.array(options.normal_W)
    environment, cdmp, learner = _add_wall_and_learning(
        builder, plant, arm.controller_plant, frame_E, p_WS, n_W, params
    )
    p_WD = builder.AddNamedSystem(
        "p_WD",
        AffineSystem(
            np.zeros((0, 0)),
            np.zeros((0, 1)),
            np.zeros(0),
            np.zeros((3, 0)),
            n_W[:, None],
            p_WS,
            0.0,
        ),
    )
    quaternion_WD = builder.AddNamedSystem(
        "quaternion_WD", ConstantVectorSource(X_WE.rotation().ToQuaternion().wxyz())
    )
    normal_force = builder.AddNamedSystem(
        "normal_force",
        MatrixGain(np.concatenate((np.zeros(3), n_W @ R_WS.matrix()))[None, :]),
    )
    builder.Connect(learner.GetOutputPort("f"), cdmp.GetInputPort("f"))
    builder.Connect(cdmp.GetOutputPort("p_d"), p_WD.get_input_port())
    builder.Connect(p_WD.get_output_port(), arm.p_WD_input())
    builder.Connect(quaternion_WD.get_output_port(), arm.quaternion_WD_input())
    builder.Connect(arm.F_S_output(), normal_force.get_input_port())
    builder.Connect(normal_force.get_output_port(), learner.GetInputPort("d"))
    return StationLoopHandles(
        params=params,
        options=options,
        plant=plant,
        arm=arm,
        environment=environment,
        cdmp=cdmp,
        learner=learner,
        normal_force=normal_force,
        p_WS=p_WS,
        n_W=n_W,
    )


def simulate_multibody_loop(
    k_env: float,
    K_l: float,
    duration: float,
    *,
    params: AdmittanceLoopParams | None = None,
    options: MultibodyLoopOptions | None = None,
    forcing_offset: float = DEFAULT_FORCING_OFFSET,
    log_period: float = 1e-2,
    arm: str = "analysis",
):
    """Simulate the full nonlinear UR10 loop from a perturbed operating point.

    The diagram of :func:`make_multibody_admittance_loop` (the UR10 plant,
    its inverse-dynamics joint loop, the environment's kinematics: all
    nonlinear; the IK's map is its linearisation at q_0, module docstring),
    or with ``arm="station"`` the station's stiff arm in its place
    (:data:`ARMS`: the IK, torque limits and wrist sensor of
    ``ur10-assembly``), starts at the operating point (q_home, at rest, E on
    the surface) with the learner's forcing f = alpha_z beta_z
    ``forcing_offset`` instead of 0: a learned offset that commands the path
    ``forcing_offset`` into the environment (eqs 1-2: a constant f moves the
    CDMP's equilibrium by f / (alpha_z beta_z)).  The CDMP presses in, F
    builds, eq (25) removes the offset again, through the loop whose
    stability is in question.

    Args:
        k_env: environment stiffness [N/m].
        K_l: learning gain [m/N].
        duration: simulated time [s].
        params, options: as :func:`make_multibody_admittance_loop`.
        forcing_offset: the perturbation [m] (:data:`DEFAULT_FORCING_OFFSET`).
        log_period: logging period of F [s].
        arm: one of :data:`ARMS`.

    Returns:
        :class:`~kinrefine.analysis.admittance_loop.LoopRun` of the
        environment's force on the tool.
    """
    params = AdmittanceLoopParams() if params is None else params
    params = replace(params, k_env=finite("k_env", k_env))
    options = MultibodyLoopOptions() if options is None else options
    log_period = positive_finite("log_period", log_period)
    if arm == "analysis":
        diagram, handles = make_multibody_admittance_loop(
            params, options, log_period=log_period
        )
        learner, logger = handles.learner, handles.force_logger
    elif arm == "station":
        builder = DiagramBuilder()
        handles = add_station_admittance_loop(builder, params, options)
        logger = LogVectorOutput(
            handles.environment.GetOutputPort("F"), builder, publish_period=log_period
        )
        diagram, learner = builder.Build(), handles.learner
    else:
        raise ValueError(f"arm must be one of {', '.join(ARMS)}, got {arm!r}")
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    learner_context = learner.GetMyMutableContextFromRoot(context)
    learner.SetGain(learner_context, finite("K_l", K_l))
    gains = params.gains
    learner_context.SetDiscreteState(
        [gains.alpha_z * gains.beta_z * finite("forcing_offset", forcing_offset)]
    )
    simulator.AdvanceTo(positive_finite("duration", duration))
    log = logger.FindLog(context)
    return LoopRun(t=log.sample_times().copy(), F=log.data()[0].copy())


@dataclass(frozen=True)
class MultibodyTimeDomain:
    """The time-domain check of the UR10 loop at one k_env.

    Attributes:
        k_env: environment stiffness [N/m].
        critical_gain: K_l* of the loop's own linearisation
            (:meth:`MultibodyLoop.critical_gain`) [m/N].
        window: the criterion's window, one period of the dominant mode [s].
        duration: simulated time of each run [s].
        checks: one :class:`~kinrefine.analysis.stability.TimeDomainCheck`
            per factor of K_l*.
        runs: the simulated (t, F) of each check.
    """

    k_env: float
    critical_gain: float
    window: float
    duration: float
    checks: tuple
    runs: tuple


def confirm_multibody_in_time_domain(
    k_env: float,
    factors=(0.8, 1.2),
    *,
    loop: MultibodyLoop | None = None,
    growth_decades: float = 0.5,
    forcing_offset: float = DEFAULT_FORCING_OFFSET,
    arm: str = "analysis",
) -> MultibodyTimeDomain:
    """Simulate the UR10 loop at factors of its K_l* and judge each run.

    The divergence criterion is the reduced loop's
    (:func:`~kinrefine.analysis.stability.envelope_ratio`): the maximum of
    |F| over the last window against that over the second, one period of
    the dominant mode each; a ratio > 1 is divergent.  The prediction is the
    dominant eigenvalue of the AutoDiffXd Jacobian A_0 + K_l E of the same
    diagram, and the duration lets the slowest predicted envelope change by
    ``growth_decades`` decades between the windows
    (:func:`~kinrefine.analysis.stability.time_domain_plan`).

    Args:
        k_env: environment stiffness [N/m], > 0.
        factors: K_l / K_l* of the runs.
        loop: the linearisation's :class:`MultibodyLoop` (built if None);
            its params and options are those simulated.
        growth_decades: decades of predicted envelope change [-].
        forcing_offset: the perturbation of :func:`simulate_multibody_loop` [m].
        arm: the arm simulated (:data:`ARMS`); the prediction is always the
            analysis diagram's linearisation.
    """
    loop = MultibodyLoop() if loop is None else loop
    k_env = positive_finite("k_env", k_env)
    K_star = loop.critical_gain(k_env)
    A0, E = loop.parts(k_env)
    gains = [float(f) * K_star for f in factors]
    dominant = []
    for K_l in gains:
        eigenvalues = np.linalg.eigvals(A0 + K_l * E)
        dominant.append(eigenvalues[np.argmax(np.abs(eigenvalues))])
    T = loop.params.time_step
    window, duration = time_domain_plan(dominant, T, growth_decades)
    checks, runs = [], []
    for factor, K_l, z in zip(factors, gains, dominant):
        run = simulate_multibody_loop(
            k_env,
            K_l,
            duration,
            params=loop.params,
            options=loop.handles.options,
            forcing_offset=forcing_offset,
            arm=arm,
        )
        checks.append(
            judge_run(
                run.t, run.F, window, K_l=K_l, factor=factor, dominant=z, time_step=T
            )
        )
        runs.append(run)
    return MultibodyTimeDomain(
        k_env=k_env,
        critical_gain=K_star,
        window=window,
        duration=duration,
        checks=tuple(checks),
        runs=tuple(runs),
    )


def add_joint_tracking(builder, plant, controller_plant, robot, dq_dp, q0, kp, kd, T):
    """The arm's joint loop of the analysis diagrams: a hold of the commanded
    tool position p_d (one tick, the controller's input register), the
    linear inverse kinematics q = q0 + dq/dp p_d (the arm stays near its
    operating point), and Drake's inverse-dynamics PD (kp, kd per joint) on
    the robot's joints.  Returns the hold, whose input is p_d."""
    n = len(q0)
    ik_hold = builder.AddNamedSystem("ik_hold", ZeroOrderHold(T, 1))
    joint_map = builder.AddNamedSystem(
        "joint_map",
        AffineSystem(
            np.zeros((0, 0)),
            np.zeros((0, 1)),
            np.zeros(0),
            np.zeros((2 * n, 0)),
            np.concatenate((dq_dp, np.zeros(n)))[:, None],
            np.concatenate((q0, np.zeros(n))),
            0.0,
        ),
    )
    controller = builder.AddNamedSystem(
        "controller",
        InverseDynamicsController(
            controller_plant,
            kp=np.full(n, kp),
            ki=np.zeros(n),
            kd=np.full(n, kd),
            has_reference_acceleration=False,
        ),
    )
    builder.Connect(ik_hold.get_output_port(), joint_map.get_input_port())
    builder.Connect(
        joint_map.get_output_port(), controller.get_input_port_desired_state()
    )
    builder.Connect(
        plant.get_state_output_port(robot.model_instance),
        controller.get_input_port_estimated_state(),
    )
    builder.Connect(
        controller.get_output_port_control(),
        plant.get_actuation_input_port(robot.model_instance),
    )
    return ik_hold, joint_map, controller
