"""The phase loop of eq (18) around a UR10 MultibodyPlant, linearised.

The station's loop without its nonlinear parts, for a linearisation: the
UR10 plant (discrete, sampled output ports off, the drive inertia) under
Drake's InverseDynamicsController at 20 Hz, the differential IK replaced by
its linearisation at q_home (a ZeroOrderHold for its tick and an
AffineSystem p_d -> [q_d; 0]), a linear spring-damper plane ahead of E
along t_p = n (``NormalSpringEnvironment`` of
:mod:`kinrefine.analysis.stability_multibody`), the sensor's one-tick
hold, and :class:`PhaseIntegrator`, eq (18) and the CDMP's progress
along t_p: r_{k+1} = r_k + T v k1 F.  Drake's update order gives the
station's L = 3 ticks (hold, integrator, IK hold).

The plant, the holds and the integrator each hold a discrete state group,
so ``Linearize`` refuses the diagram (and the station's differential IK has
no AutoDiffXd instantiation at all): :class:`PhaseMultibodyLoop` takes the
Jacobian of ``EvalUniquePeriodicDiscreteUpdate`` of the AutoDiffXd diagram
instead, A(k1) = A_0 + k1 E, and bisects its spectral radius for k1*.  The
reduced model it is compared with (:meth:`PhaseMultibodyLoop.reduced_params`)
takes k_robot = 1 / (n^T C n) and m = k_robot / wn^2 of this arm.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector_, DiagramBuilder, LeafSystem_
from pydrake.systems.primitives import ZeroOrderHold
from pydrake.systems.scalar_conversion import TemplateSystem

from kinrefine.analysis.phase_loop import (
    PhaseLoopParams,
    critical_gain,
    critical_gain_delayed,
)
from kinrefine.analysis.stability_multibody import (
    NormalSpringEnvironment,
    add_joint_tracking,
    diagram_state,
    periodic_update,
    set_diagram_state,
)
from kinrefine.models.tools import add_tool
from kinrefine.models.ur10 import add_ur10
from kinrefine.models.validation import positive_finite
from kinrefine.systems.stiff_arm import (
    UR10_REFLECTED_INERTIA,
    critically_damped_gains,
    make_controller_plant,
    natural_frequency,
    set_reflected_inertia,
    tcp_compliance,
)


@TemplateSystem.define("PhaseIntegrator_", T_list=[float, AutoDiffXd])
def PhaseIntegrator_(T):
    class Impl(LeafSystem_[T]):
        """Eq (18) and the CDMP's progress along t_p: r += T v k1 F.

        .. pydrake_system::

            name: PhaseIntegrator
            input_ports:
            - F
            output_ports:
            - p_d

        Ports:
            F: the sensor's force along t_p (1,) [N] (deviation from rest).
            p_d: the reference along t_p (1,) [m], the state.

        k1 [1/N] is a numeric parameter (:meth:`SetGain`, 0 by default).
        """

        def _construct(self, time_step, path_speed, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self._time_step = float(time_step)
            self._path_speed = float(path_speed)
            self._F = self.DeclareVectorInputPort("F", 1)
            self._k1 = self.DeclareNumericParameter(BasicVector_[T]([0.0]))
            state = self.DeclareDiscreteState(1)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._time_step, offset_sec=0.0, update=self._update
            )
            self.DeclareStateOutputPort("p_d", state)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self, other._time_step, other._path_speed, converter=converter
            )

        def SetGain(self, context, k1) -> None:
            """Set k1 [1/N]."""
            context.get_mutable_numeric_parameter(self._k1).SetFromVector([k1])

        def _update(self, context, discrete_state):
            r = context.get_discrete_state_vector().GetAtIndex(0)
            k1 = context.get_numeric_parameter(self._k1).GetAtIndex(0)
            step = self._time_step * self._path_speed * k1 * self._F.Eval(context)[0]
            discrete_state.get_mutable_vector().SetFromVector([r + step])

    return Impl


PhaseIntegrator = PhaseIntegrator_[None]


class PhaseMultibodyLoop:
    """The diagram of the module docstring, its AutoDiffXd copy and Jacobians.

    Args:
        path_speed: v [m/s].
        time_step: the control period [s].
        bandwidth_hz: the joint loop's bandwidth [Hz].
        normal_W: t_p = n, into the environment (straight down by default).
    """

    def __init__(
        self,
        path_speed: float = 0.1,
        time_step: float = 1e-3,
        bandwidth_hz: float = 20.0,
        normal_W=(0.0, 0.0, -1.0),
    ):
        self.path_speed = positive_finite("path_speed", path_speed)
        self.time_step = positive_finite("time_step", time_step)
        T = self.time_step
        builder = DiagramBuilder()
        plant = builder.AddNamedSystem("plant", MultibodyPlant(T))
        robot = add_ur10(plant)
        tool = add_tool(plant, robot, "peg")
        plant.SetUseSampledOutputPorts(False)
        plant.Finalize()
        set_reflected_inertia(plant, robot, UR10_REFLECTED_INERTIA)
        controller_plant, _, controller_tool = make_controller_plant(plant, robot, tool)
        kp, kd = critically_damped_gains(bandwidth_hz)
        q0 = np.array(robot.q_home)
        context = controller_plant.CreateDefaultContext()
        controller_plant.SetPositions(context, q0)
        frame_E = controller_tool.frame_E
        world = controller_plant.world_frame()
        n_W = np.asarray(normal_W, float) / np.linalg.norm(normal_W)
        J6 = controller_plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, frame_E, np.zeros(3), world, world
        )
        dq_dp = np.linalg.solve(J6, np.concatenate((np.zeros(3), n_W)))
        compliance = tcp_compliance(controller_plant, context, frame_E, kp)
        self.robot_stiffness = 1.0 / float(n_W @ compliance @ n_W)
        self.omega_n = natural_frequency(bandwidth_hz)
        p_WS = frame_E.CalcPoseInWorld(context).translation()
        environment = builder.AddNamedSystem(
            "environment", NormalSpringEnvironment(controller_plant, frame_E, p_WS, n_W)
        )
        builder.Connect(
            plant.get_state_output_port(), environment.GetInputPort("state")
        )
        builder.Connect(
            environment.GetOutputPort("spatial_forces"),
            plant.get_applied_spatial_force_input_port(),
        )
        sensor = builder.AddNamedSystem("sensor_hold", ZeroOrderHold(T, 1))
        integrator = builder.AddNamedSystem("phase", PhaseIntegrator(T, path_speed))
        ik_hold, _, _ = add_joint_tracking(
            builder, plant, controller_plant, robot, dq_dp, q0, kp, kd, T
        )
        connect = builder.Connect
        connect(environment.GetOutputPort("F"), sensor.get_input_port())
        connect(sensor.get_output_port(), integrator.GetInputPort("F"))
        connect(integrator.GetOutputPort("p_d"), ik_hold.get_input_port())
        self._controller_plant = controller_plant
        self.diagram = builder.Build()
        float_context = self.diagram.CreateDefaultContext()
        plant.SetPositions(plant.GetMyMutableContextFromRoot(float_context), q0)
        self.operating_point = diagram_state(float_context)
        self._ad = self.diagram.ToAutoDiffXd()
        self._ad_context = self._ad.CreateDefaultContext()
        by_name = {s.get_name(): s for s in self._ad.GetSystems()}
        self._ad_environment = by_name["environment"]
        self._ad_phase = by_name["phase"]

    def jacobian(self, k_env: float, k1: float, c_env: float = 0.0) -> np.ndarray:
        """d x_{k+1} / d x_k at rest on the surface (q_home), by AutoDiffXd."""
        context = self._ad_context
        self._ad_environment.SetContact(
            self._ad_environment.GetMyMutableContextFromRoot(context),
            AutoDiffXd(float(k_env)),
            AutoDiffXd(float(c_env)),
        )
        self._ad_phase.SetGain(
            self._ad_phase.GetMyMutableContextFromRoot(context), AutoDiffXd(float(k1))
        )
        set_diagram_state(context, InitializeAutoDiff(self.operating_point))
        return ExtractGradient(periodic_update(self._ad, context))

    def parts(self, k_env: float, c_env: float = 0.0):
        """(A_0, E) with A(k1) = A_0 + k1 E."""
        A0 = self.jacobian(k_env, 0.0, c_env)
        return A0, self.jacobian(k_env, 1.0, c_env) - A0

    def reduced_params(self, k_env: float, c_env: float = 0.0) -> PhaseLoopParams:
        """The reduced loop with this arm's k_robot and mass, L = 3."""
        m = self.robot_stiffness / self.omega_n**2
        return PhaseLoopParams(
            k_env=float(k_env),
            c_env=float(c_env),
            k_robot=self.robot_stiffness,
            c_robot=2.0 * m * self.omega_n,
            mass=m,
            path_speed=self.path_speed,
            update_period=self.time_step,
            loop_delay_ticks=3,
        )

    def critical_gain(self, k_env: float, c_env: float = 0.0, *, rtol=1e-6) -> float:
        """k1* [1/N] of the linearised multibody loop, by bisection."""
        A0, E = self.parts(k_env, c_env)

        def radius(k1):
            values = np.linalg.eigvals(A0 + k1 * E)
            # The plant's positions not driven by the loop leave modes at 1
            # only if a joint is uncontrolled: none here (all six have PD).
            return float(np.max(np.abs(values)))

        lo = 0.5 * critical_gain_delayed(self.reduced_params(k_env, c_env))
        while radius(lo) >= 1.0:
            lo *= 0.5
        hi = 2.0 * lo
        while radius(hi) < 1.0:
            lo, hi = hi, 2.0 * hi
        while hi > lo * (1.0 + rtol):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if radius(mid) < 1.0 else (lo, mid)
        return lo


def compare_with_reduced(loop: PhaseMultibodyLoop, k_env_values) -> list[dict]:
    """k1* of the multibody linearisation and of the reduced model per k_env."""
    rows = []
    for k_env in k_env_values:
        multibody = loop.critical_gain(float(k_env))
        reduced = critical_gain(loop.reduced_params(float(k_env)))
        rows.append(
            {
                "k_env": float(k_env),
                "multibody": multibody,
                "reduced": reduced,
                "ratio": multibody / reduced,
            }
        )
    return rows


__all__ = [
    "PhaseIntegrator",
    "PhaseIntegrator_",
    "PhaseMultibodyLoop",
    "compare_with_reduced",
]
