"""The admittance loop of variant (b) along the contact normal, as a Drake diagram.

Section III: with a stiff robot and a wrist F/T sensor, the learner is
driven by the wrench displacement d' of eq (22).  In contact, the normal
force is the environment's reaction to the commanded path, so the update
of eq (25) closes a loop through the environment:

    learner (eq 25) -> forcing f -> CDMP (eqs 1-2) -> p_d -> inner
    position loop -> tool -> environment -> F -> sensor -> learner.

This module builds that loop, reduced to the one axis of the contact
normal, as three LeafSystems and ``sensor_delay_steps`` ZeroOrderHolds,
all discrete at the control period (1 ms) and convertible to AutoDiffXd,
so its sampled map can be differentiated (:func:`discrete_update_jacobian`)
and simulated.  The analytic model of the
same loop and the stability analysis are in
:mod:`kinrefine.analysis.stability`.

Each system keeps its own discrete state group, so Drake's ``Linearize``
refuses the diagram (docs/method.md, "Drake facts the code relies on");
:func:`discrete_update_jacobian`
differentiates ``EvalUniquePeriodicDiscreteUpdate`` of the AutoDiffXd
diagram instead.

Modelling decisions: ``docs/experiments/stability.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    BasicVector_,
    Diagram,
    DiagramBuilder,
    LeafSystem_,
)
from pydrake.systems.primitives import LogVectorOutput, ZeroOrderHold
from pydrake.systems.scalar_conversion import TemplateSystem

from kinrefine.models.validation import finite, positive_finite
from kinrefine.systems.cdmp import DmpGains
from kinrefine.systems.kernels import PhaseKernels
from kinrefine.systems.stiff_arm import natural_frequency

UR10_NORMAL_STIFFNESS = 1.5e5
"""Apparent stiffness of the UR10's inner loop at the tool [N/m]: the
z value of :func:`kinrefine.systems.stiff_arm.tcp_compliance` with the peg
at q_home and a 20 Hz joint loop (1.9e5, 1.4e5, 1.5e5 N/m along world x, y,
z; stiff_arm's module docstring)."""


def rls_gain(x, P, forgetting: float = 1.0) -> float:
    """rho = x^T P x / (lambda + x^T P x): the RLS gain at one phase.

    One update of eqs (25)-(26) changes the forcing term at the running
    phase, x(s) W, by rho K_l d.

    Args:
        x: kernel (or filtered) regressor (N,).
        P: covariance before the update (N, N), symmetric positive
            semi-definite.
        forgetting: lambda in (0, 1].
    """
    x = np.asarray(x, dtype=float)
    quadratic = float(x @ np.asarray(P, dtype=float) @ x)
    return quadratic / (forgetting + quadratic)


def rls_gain_at_reset(
    num_kernels: int = 30,
    phase: float = 1.0,
    gamma: float = 1.0,
    forgetting: float = 1.0,
    alpha_s: float = 2.0,
) -> float:
    """rho right after a covariance reset P = gamma I at ``phase``.

    The largest RLS gain a pass sees: every later update shrinks P along
    the excited kernels (with lambda = 1 rho falls like 1 / (updates + 1)
    while the phase stays on one kernel; with lambda < 1 it settles at
    1 - lambda).  It is largest at the start of the path, s = 1, where
    |x(s)|^2 is largest (eq 10 carries the factor s).
    """
    x = PhaseKernels.evenly_in_time(num_kernels, alpha_s).forcing_vector(phase)
    return rls_gain(x, gamma * np.eye(num_kernels), forgetting)


DEFAULT_RLS_GAIN = rls_gain_at_reset()
"""rho at a reset at the start of the path with the repository's defaults
(N = 30, gamma = 1, lambda = 1): 0.386, the worst case of a pass."""


@dataclass(frozen=True)
class AdmittanceLoopParams:
    """The variant (b) loop along the contact normal (module docstring).

    Attributes:
        k_env: environment stiffness [N/m]; 0 for free space (no loop).
        c_env: environment damping [N s/m].
        k_robot: apparent stiffness of the robot's inner position loop at
            the tool [N/m] (default: the UR10's, :data:`UR10_NORMAL_STIFFNESS`).
        omega_n: natural frequency of the critically damped inner loop
            [rad/s] (default: the stiff arm's 20 Hz bandwidth, 195 rad/s).
        gains: the CDMP's transformation gains (alpha_z, beta_z), eqs (1)-(4).
        tau: the CDMP's duration [s] (the bundled demonstration's 5 s).
        nu: speed scaling at the operating point [-], eq (18); |nu| sets
            the CDMP's speed and nu = 0 stops it (and the learning).
        rls_gain: rho at the operating point [-], :func:`rls_gain`
            (default: :data:`DEFAULT_RLS_GAIN`, the worst case of a pass).
        time_step: control period [s].
        sensor_delay_steps: ticks between the force at the tool and the
            learner's reading [-].
        substeps: RK4 sub-steps per tick of the arm's dynamics in the Drake
            diagram [-] (the analytic model is exact).
    """

    k_env: float = 1e4
    c_env: float = 0.0
    k_robot: float = UR10_NORMAL_STIFFNESS
    omega_n: float = field(default_factory=lambda: natural_frequency(20.0))
    gains: DmpGains = field(default_factory=DmpGains)
    tau: float = 5.0
    nu: float = 1.0
    rls_gain: float = DEFAULT_RLS_GAIN
    time_step: float = 1e-3
    sensor_delay_steps: int = 1
    substeps: int = 10

    def __post_init__(self):
        for name in ("k_env", "c_env"):
            value = finite(name, getattr(self, name))
            if value < 0.0:
                raise ValueError(f"{name} must be >= 0, got {value!r}")
            object.__setattr__(self, name, value)
        for name in ("k_robot", "omega_n", "tau", "time_step"):
            object.__setattr__(self, name, positive_finite(name, getattr(self, name)))
        object.__setattr__(self, "nu", finite("nu", self.nu))
        rho = finite("rls_gain", self.rls_gain)
        if not 0.0 < rho <= 1.0:
            raise ValueError(f"rls_gain must be in (0, 1], got {rho!r}")
        object.__setattr__(self, "rls_gain", rho)
        if not isinstance(self.gains, DmpGains):
            raise ValueError(f"gains must be DmpGains, got {type(self.gains).__name__}")
        for name, least in (("sensor_delay_steps", 0), ("substeps", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ValueError(f"{name} must be an int >= {least}, got {value!r}")

    @property
    def mass(self) -> float:
        """Operational-space inertia along the normal, k_robot / omega_n^2 [kg]."""
        return self.k_robot / self.omega_n**2

    @property
    def robot_damping(self) -> float:
        """2 m omega_n [N s/m]: the inner loop's damping."""
        return 2.0 * self.mass * self.omega_n

    @property
    def effective_stiffness(self) -> float:
        """k_env k_robot / (k_env + k_robot) [N/m]: the loop's static stiffness."""
        return self.k_env * self.k_robot / (self.k_env + self.k_robot)

    @property
    def cdmp_rate(self) -> float:
        """|nu| / tau [1/s]: scaled time per second."""
        return abs(self.nu) / self.tau


def _rk4(rates, y, h):
    k1 = rates(y)
    k2 = rates([a + 0.5 * h * b for a, b in zip(y, k1)])
    k3 = rates([a + 0.5 * h * b for a, b in zip(y, k2)])
    k4 = rates([a + h * b for a, b in zip(y, k3)])
    return [
        a + h / 6.0 * (b1 + 2.0 * (b2 + b3) + b4)
        for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)
    ]


@TemplateSystem.define("ContactAxis_", T_list=[float, AutoDiffXd])
def ContactAxis_(T):
    class Impl(LeafSystem_[T]):
        """The stiff arm's inner loop against the environment, along the normal.

        m x'' = k_robot (p_d - x) - c_robot x' - k_env x - c_env x' with
        p_d held over the tick (module docstring).

        .. pydrake_system::

            name: ContactAxis
            input_ports:
            - p_d
            output_ports:
            - x
            - F

        Ports:
            p_d: commanded position along the normal (1,) [m].
            x: state [x, x'] (2,) [m, m/s], x > 0 into the environment.
            F: force of the environment on the tool along x (1,) [N],
                from the state (no direct feedthrough).
        """

        def _construct(self, params: AdmittanceLoopParams, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self._params = params
            self._p_d = self.DeclareVectorInputPort("p_d", 1)
            state = self.DeclareDiscreteState(2)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=params.time_step, offset_sec=0.0, update=self._update
            )
            self.DeclareStateOutputPort("x", state)
            self.DeclareVectorOutputPort(
                "F", 1, self._calc_F, prerequisites_of_calc={self.xd_ticket()}
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._params, converter=converter)

        def _update(self, context, discrete_state):
            params = self._params
            p_d = self._p_d.Eval(context)[0]
            inverse_mass = 1.0 / params.mass
            stiffness = params.k_robot + params.k_env
            damping = params.robot_damping + params.c_env

            def rates(y):
                x, v = y
                force = params.k_robot * p_d - stiffness * x - damping * v
                return [v, force * inverse_mass]

            y = list(context.get_discrete_state_vector().CopyToVector())
            h = params.time_step / params.substeps
            for _ in range(params.substeps):
                y = _rk4(rates, y, h)
            discrete_state.get_mutable_vector().SetFromVector(y)

        def _calc_F(self, context, output):
            x, v = context.get_discrete_state_vector().CopyToVector()
            output.SetFromVector([-self._params.k_env * x - self._params.c_env * v])

    return Impl


ContactAxis = ContactAxis_[None]


@TemplateSystem.define("CdmpAxis_", T_list=[float, AutoDiffXd])
def CdmpAxis_(T):
    class Impl(LeafSystem_[T]):
        """Eqs (1)-(2) along the normal, the phase frozen at the operating point.

        .. pydrake_system::

            name: CdmpAxis
            input_ports:
            - f
            output_ports:
            - p_d

        Ports:
            f: forcing term at the running phase (1,) [m], eq (8).
            p_d: commanded position (1,) [m], the first state [p, z].

        The goal g [m] is a numeric parameter (:meth:`SetGoal`), 0 by default.
        """

        def _construct(self, params: AdmittanceLoopParams, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self._params = params
            self._f = self.DeclareVectorInputPort("f", 1)
            # Explicit zeros: a sized BasicVector starts as NaN.
            self._goal = self.DeclareNumericParameter(BasicVector_[T]([0.0]))
            self.DeclareDiscreteState(2)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=params.time_step, offset_sec=0.0, update=self._update
            )
            self.DeclareVectorOutputPort(
                "p_d",
                1,
                lambda context, output: output.SetFromVector(
                    context.get_discrete_state_vector().CopyToVector()[:1]
                ),
                prerequisites_of_calc={self.xd_ticket()},
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._params, converter=converter)

        def SetGoal(self, context, goal: float) -> None:
            """Set g of eq (1) [m]."""
            context.get_mutable_numeric_parameter(self._goal).SetFromVector([goal])

        def _update(self, context, discrete_state):
            gains = self._params.gains
            alpha_z = gains.alpha_z
            alpha_beta = gains.alpha_z * gains.beta_z
            f = self._f.Eval(context)[0]
            goal = context.get_numeric_parameter(self._goal).GetAtIndex(0)

            def rates(y):
                p, z = y
                return [z, alpha_beta * (goal - p) - alpha_z * z + f]

            y = list(context.get_discrete_state_vector().CopyToVector())
            h = self._params.cdmp_rate * self._params.time_step
            discrete_state.get_mutable_vector().SetFromVector(_rk4(rates, y, h))

    return Impl


CdmpAxis = CdmpAxis_[None]


@TemplateSystem.define("ForcingLearner_", T_list=[float, AutoDiffXd])
def ForcingLearner_(T):
    class Impl(LeafSystem_[T]):
        """Eq (25) at the running phase: f_{k+1} = f_k + rho K_l d'_k.

        .. pydrake_system::

            name: ForcingLearner
            input_ports:
            - d
            output_ports:
            - f

        Ports:
            d: normal part of the wrench displacement d' of eq (22) (1,) [N].
            f: forcing term at the running phase, x(s) W (1,) [m].

        K_l [m/N] is a numeric parameter (:meth:`SetGain`, 0 by default:
        no learning); rho is the
        operating point's ``rls_gain``.
        """

        def _construct(self, params: AdmittanceLoopParams, converter=None):
            LeafSystem_[T].__init__(self, converter=converter)
            self._params = params
            self._d = self.DeclareVectorInputPort("d", 1)
            self._K_l = self.DeclareNumericParameter(BasicVector_[T]([0.0]))
            state = self.DeclareDiscreteState(1)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=params.time_step, offset_sec=0.0, update=self._update
            )
            self.DeclareStateOutputPort("f", state)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._params, converter=converter)

        def SetGain(self, context, K_l: float) -> None:
            """Set K_l [m/N] (a scalar of :func:`wrench_gain`'s diagonal)."""
            context.get_mutable_numeric_parameter(self._K_l).SetFromVector([K_l])

        def _update(self, context, discrete_state):
            f = context.get_discrete_state_vector().GetAtIndex(0)
            K_l = context.get_numeric_parameter(self._K_l).GetAtIndex(0)
            d = self._d.Eval(context)[0]
            discrete_state.get_mutable_vector().SetFromVector(
                [f + self._params.rls_gain * K_l * d]
            )

    return Impl


ForcingLearner = ForcingLearner_[None]


@dataclass(frozen=True, eq=False)
class AdmittanceLoopHandles:
    """The systems of :func:`make_admittance_loop`.

    Attributes:
        params: the parameters used.
        arm: :class:`ContactAxis` (inner loop and environment).
        sensor_holds: the ZeroOrderHolds of the sampled sensor, first to
            last (``sensor_delay_steps`` of them).
        learner: :class:`ForcingLearner`.
        cdmp: :class:`CdmpAxis`.
        force_logger: VectorLogSink of F, or None.
    """

    params: AdmittanceLoopParams
    arm: object
    sensor_holds: tuple
    learner: object
    cdmp: object
    force_logger: object


def make_admittance_loop(
    params: AdmittanceLoopParams, *, log_period: float | None = None
) -> tuple[Diagram, AdmittanceLoopHandles]:
    """The variant (b) loop of the module docstring as a Diagram.

    Args:
        params: :class:`AdmittanceLoopParams`.
        log_period: if given, log F at this period [s] (simulation only; a
            logger adds a publish event, not state).

    Returns:
        The diagram and its handles.  Set K_l with
        ``handles.learner.SetGain(learner_context, K_l)``.
    """
    if not isinstance(params, AdmittanceLoopParams):
        raise ValueError(
            f"params must be AdmittanceLoopParams, got {type(params).__name__}"
        )
    builder = DiagramBuilder()
    arm = builder.AddNamedSystem("arm", ContactAxis(params))
    cdmp = builder.AddNamedSystem("cdmp", CdmpAxis(params))
    learner = builder.AddNamedSystem("learner", ForcingLearner(params))
    source = arm.GetOutputPort("F")
    holds = []
    for index in range(params.sensor_delay_steps):
        hold = builder.AddNamedSystem(
            f"sensor_hold_{index}", ZeroOrderHold(params.time_step, 1)
        )
        builder.Connect(source, hold.get_input_port())
        source = hold.get_output_port()
        holds.append(hold)
    builder.Connect(source, learner.GetInputPort("d"))
    builder.Connect(learner.GetOutputPort("f"), cdmp.GetInputPort("f"))
    builder.Connect(cdmp.GetOutputPort("p_d"), arm.GetInputPort("p_d"))
    logger = None
    if log_period is not None:
        logger = LogVectorOutput(
            arm.GetOutputPort("F"),
            builder,
            publish_period=positive_finite("log_period", log_period),
        )
    diagram = builder.Build()
    return diagram, AdmittanceLoopHandles(
        params=params,
        arm=arm,
        sensor_holds=tuple(holds),
        learner=learner,
        cdmp=cdmp,
        force_logger=logger,
    )


STATE_NAMES = ("x", "x_dot", "p", "z", "f")
"""The loop's state in the order of :func:`loop_state` (then the sensor
holds, oldest last): tool position and velocity, the CDMP's p and z, the
forcing term."""


def _groups(diagram, handles):
    """(discrete state group index, STATE_NAMES slice) of each subsystem."""
    systems = [handles.arm, handles.cdmp, handles.learner, *handles.sensor_holds]
    # A diagram numbers its subsystems' groups in the order they were added.
    added = [s for s in diagram.GetSystems() if s.num_discrete_state_groups() > 0]
    order = {id(system): i for i, system in enumerate(added)}
    slices = [slice(0, 2), slice(2, 4), slice(4, 5)]
    slices += [slice(5 + i, 6 + i) for i in range(len(handles.sensor_holds))]
    return [(order[id(system)], cut) for system, cut in zip(systems, slices)]


def _gather(diagram, handles, values) -> np.ndarray:
    """DiscreteValues of the diagram as one vector in STATE_NAMES order."""
    parts = {
        cut.start: values.get_vector(group).CopyToVector()
        for group, cut in _groups(diagram, handles)
    }
    return np.concatenate([parts[start] for start in sorted(parts)])


def loop_state(diagram, handles, context) -> np.ndarray:
    """The diagram's discrete state as [x, x', p, z, f, holds...] (float or object)."""
    return _gather(diagram, handles, context.get_discrete_state())


def set_loop_state(diagram, handles, context, state) -> None:
    """Write [x, x', p, z, f, holds...] into ``context`` (float or object)."""
    state = np.asarray(state)
    for group, cut in _groups(diagram, handles):
        context.get_mutable_discrete_state(group).SetFromVector(state[cut])


def periodic_update(diagram, handles, context) -> np.ndarray:
    """x_{k+1} of the loop's state by ``EvalUniquePeriodicDiscreteUpdate``."""
    update = diagram.EvalUniquePeriodicDiscreteUpdate(context)
    return _gather(diagram, handles, update)


def discrete_update_jacobian(
    params: AdmittanceLoopParams, K_l: float, state=None
) -> np.ndarray:
    """d x_{k+1} / d x_k of the diagram's sampled map, by AutoDiffXd.

    The diagram is built in float, converted with ``ToAutoDiffXd`` and its
    ``EvalUniquePeriodicDiscreteUpdate`` differentiated at ``state`` (zeros
    by default; the loop is linear, so any state gives the same Jacobian),
    the goal at zero.  Rows and columns follow :data:`STATE_NAMES`, then the
    sensor holds.
    """
    diagram, handles = make_admittance_loop(params)
    return _AutoDiffLoop(diagram, handles).jacobian(K_l, state)


class _AutoDiffLoop:
    """The AutoDiffXd copy of one loop diagram and a context, reused."""

    def __init__(self, diagram, handles):
        self._handles = handles
        self._diagram = diagram.ToAutoDiffXd()
        self._context = self._diagram.CreateDefaultContext()
        # The converted diagram's subsystems, found by name.
        by_name = {s.get_name(): s for s in self._diagram.GetSystems()}
        self._ad_handles = AdmittanceLoopHandles(
            params=handles.params,
            arm=by_name["arm"],
            sensor_holds=tuple(by_name[h.get_name()] for h in handles.sensor_holds),
            learner=by_name["learner"],
            cdmp=by_name["cdmp"],
            force_logger=None,
        )
        self.size = 5 + len(handles.sensor_holds)

    def jacobian(self, K_l, state=None) -> np.ndarray:
        handles = self._ad_handles
        learner_context = handles.learner.GetMyMutableContextFromRoot(self._context)
        handles.learner.SetGain(learner_context, AutoDiffXd(float(K_l)))
        x0 = np.zeros(self.size) if state is None else np.asarray(state, float)
        set_loop_state(self._diagram, handles, self._context, InitializeAutoDiff(x0))
        update = periodic_update(self._diagram, handles, self._context)
        return ExtractGradient(update)


def jacobian_function(params: AdmittanceLoopParams):
    """A callable K_l -> the diagram's discrete-update Jacobian (one build)."""
    diagram, handles = make_admittance_loop(params)
    loop = _AutoDiffLoop(diagram, handles)
    return loop.jacobian


@dataclass(frozen=True)
class LoopRun:
    """A simulated run of the loop.

    Attributes:
        t: sample times (K,) [s].
        F: force of the environment on the tool (K,) [N].
    """

    t: np.ndarray
    F: np.ndarray


def simulate_admittance_loop(
    params: AdmittanceLoopParams,
    K_l: float,
    duration: float,
    *,
    commanded_penetration: float = 1e-3,
    log_period: float = 1e-2,
) -> LoopRun:
    """Simulate the loop from rest, the path pressing into the environment.

    The CDMP's goal lies ``commanded_penetration`` [m] inside the surface and
    the learner has learned nothing yet (f = 0): the arm rests where the
    robot and environment springs balance, pressing with k_eff times the
    penetration.  Eq (25) then moves the path out until F = 0.

    Args:
        params: :class:`AdmittanceLoopParams`.
        K_l: learning gain [m/N].
        duration: simulated time [s].
        commanded_penetration: goal g of the CDMP [m].
        log_period: logging period of F [s].
    """
    diagram, handles = make_admittance_loop(params, log_period=log_period)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    g = finite("commanded_penetration", commanded_penetration)
    handles.learner.SetGain(
        handles.learner.GetMyMutableContextFromRoot(context), finite("K_l", K_l)
    )
    handles.cdmp.SetGoal(handles.cdmp.GetMyMutableContextFromRoot(context), g)
    x_rest = params.k_robot * g / (params.k_robot + params.k_env)
    F_rest = -params.k_env * x_rest
    state = np.concatenate(
        ([x_rest, 0.0, g, 0.0, 0.0], np.full(params.sensor_delay_steps, F_rest))
    )
    set_loop_state(diagram, handles, context, state)
    simulator.AdvanceTo(positive_finite("duration", duration))
    log = handles.force_logger.FindLog(context)
    return LoopRun(t=log.sample_times().copy(), F=log.data()[0].copy())
