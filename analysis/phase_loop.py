"""The phase (admittance) loop of eq (18) against an environment ahead along t_p.

The operator's push and the environment's reaction both reach eq (18)
through the wrist sensor; nu scales the CDMP's progress, so the reference
moves along t_p at nu v, v = |dp/ds| |ds/dt| at nu = 1, and presses into
whatever is ahead.  This module holds that loop in three forms that share
one set of parameters (:class:`PhaseLoopParams`):

* the sampled linear model, :func:`discrete_model_parts` (A = A_0 + k1 E),
  with :func:`critical_gain` (bisection on its spectral radius) and the
  closed forms :func:`critical_gain_routh`, :func:`critical_gain_delayed`
  and :func:`critical_gain_rigid`;
* :class:`PhaseLoop`, one TemplateSystem holding the whole loop in one
  discrete state group (unilateral contact, deadband, sensor low-pass,
  delay line, optional reversal hysteresis), so that Drake's ``Linearize``
  applies to it directly (:func:`linearized_eigenvalues`) and a Simulator
  runs the nonlinear loop (:func:`simulate_phase_loop`);
* the empirical boundary on that nonlinear loop,
  :func:`empirical_critical_gain`, judged by :func:`oscillation_metrics`.

The derivation of the bound, the modelling decisions and the measured
tables are in docs/stability_phase.md.  Presets: :func:`ur10_tangent`
(variant b, the stiff UR10) and :func:`panda_tangent` (variant a, the
Panda's 3000 N/m tangent).  The full-station check is in
:mod:`kinrefine.analysis.phase_station`; the CLI in
:mod:`kinrefine.analysis.phase_cli`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector_, DiagramBuilder, LeafSystem_
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Linearize,
    LogVectorOutput,
)
from pydrake.systems.scalar_conversion import TemplateSystem

from kinrefine.analysis.admittance_loop import UR10_NORMAL_STIFFNESS
from kinrefine.analysis.stability import arm_on_environment
from kinrefine.analysis.stability_variants import (
    DEMONSTRATION_SPEED,
    PANDA_TASK_INERTIA,
)
from kinrefine.diagrams.ur10_gain_schedule import LOOP_DELAY_TICKS
from kinrefine.models.validation import as_array, finite, positive_finite
from kinrefine.systems.cdmp import DmpGains
from kinrefine.systems.phase_bound import (
    PhaseLoopModel,
    delayed_crossing_gain,
    rigid_sampling_gain,
    sampling_limit,
)
from kinrefine.systems.phase_controller import (
    PhaseControllerParams,
    hold_reversal,
    speed_from_projections,
)
from kinrefine.systems.stiff_arm import natural_frequency

UPDATE_RATES_HZ = (125.0, 500.0, 1000.0)
"""Update rates of the answer [Hz]: a UR CB3 interface (125), an e-Series
(500) and the stations' 1 kHz."""

STATION_LOOP_DELAY_TICKS = LOOP_DELAY_TICKS
"""Ticks from a contact-force sample to the reference the arm follows in
the ur10-assembly station (:data:`~kinrefine.diagrams.ur10_gain_schedule.
LOOP_DELAY_TICKS`)."""


@dataclass(frozen=True)
class PhaseLoopParams:
    """One axis along t_p: arm, environment ahead, sensor and eq (18).

    Attributes:
        k_env: environment stiffness ahead [N/m] (rotational: [N m/rad]).
        c_env: environment damping [N s/m].
        k_robot: the arm's stiffness along t_p at the tool [N/m].
        c_robot: the arm's damping along t_p [N s/m].
        mass: the inertia that moves along t_p [kg].
        path_speed: v = |dp/ds| |ds/dt| at nu = 1 where the contact is [m/s].
        update_period: period of the sensor, eq (18) and the CDMP [s].
        loop_delay_ticks: L >= 1: the reference applied over tick k
            integrates the sensor sample of tick k - L.
        filter_cutoff_hz: the sensor's first-order low-pass [Hz], None: none.
        nu: the operating speed scaling of a frozen-time linearisation [-]
            (0: the loop at rest against the environment).
        tau: the CDMP's duration [s]; gains: its alpha_z, beta_z.
        tangential_acceleration: demonstrated acceleration along t_p at
            nu = 1 [m/s^2] (with nu != 0 it couples the CDMP's velocity).
        substeps: RK4 sub-steps per update of :class:`PhaseLoop` [-] (the
            linear model is exact).
    """

    k_env: float = 1e5
    c_env: float = 0.0
    k_robot: float = UR10_NORMAL_STIFFNESS
    c_robot: float = field(
        default_factory=lambda: 2.0 * UR10_NORMAL_STIFFNESS / natural_frequency(20.0)
    )
    mass: float = field(
        default_factory=lambda: UR10_NORMAL_STIFFNESS / natural_frequency(20.0) ** 2
    )
    path_speed: float = DEMONSTRATION_SPEED
    update_period: float = 1e-3
    loop_delay_ticks: int = STATION_LOOP_DELAY_TICKS
    filter_cutoff_hz: float | None = None
    nu: float = 0.0
    tau: float = 5.0
    gains: DmpGains = field(default_factory=DmpGains)
    tangential_acceleration: float = 0.0
    substeps: int = 0

    def __post_init__(self):
        for name in ("k_env", "c_env"):
            if finite(name, getattr(self, name)) < 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("k_robot", "c_robot", "mass", "path_speed", "update_period"):
            positive_finite(name, getattr(self, name))
        for name in ("nu", "tangential_acceleration"):
            finite(name, getattr(self, name))
        positive_finite("tau", self.tau)
        if self.filter_cutoff_hz is not None:
            positive_finite("filter_cutoff_hz", self.filter_cutoff_hz)
        for name, least in (("loop_delay_ticks", 1), ("substeps", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ValueError(f"{name} must be an int >= {least}, got {value!r}")
        if self.substeps == 0:
            # RK4 at <= 0.1 ms keeps |lambda h| <= 0.2 up to the contact
            # mode of 1e7 N/m on 4 kg (1.6e3 rad/s): error ~1e-7 per step.
            steps = max(10, math.ceil(self.update_period / 1e-4 - 1e-9))
            object.__setattr__(self, "substeps", steps)

    @property
    def smoothing(self) -> float:
        """a of the sampled low-pass y <- y + a (F - y) (1 without one)."""
        if self.filter_cutoff_hz is None:
            return 1.0
        return 1.0 - math.exp(
            -2.0 * math.pi * self.filter_cutoff_hz * self.update_period
        )

    @property
    def has_cdmp_mode(self) -> bool:
        """Whether the CDMP's velocity is a state of the model (nu != 0)."""
        return self.nu != 0.0


def ur10_tangent(k_env: float = 1e5, **overrides) -> PhaseLoopParams:
    """Variant (b): the stiff UR10 (20 Hz joint loop, 1.5e5 N/m at the tool)."""
    return replace(PhaseLoopParams(k_env=k_env), **overrides)


PANDA_TANGENT_STIFFNESS = 3000.0
"""The Panda's stiffness along the path in variant (a) [N/m] (Section IV)."""


def panda_tangent(k_env: float = 1e5, **overrides) -> PhaseLoopParams:
    """Variant (a): the Panda's impedance along t_p, 3000 N/m, critically damped
    on its 4.5 kg task inertia; its torque loop reads p_WD from the stack's
    state, so a sample reaches the reference two ticks later (L = 2)."""
    k = PANDA_TANGENT_STIFFNESS
    m = PANDA_TASK_INERTIA
    base = PhaseLoopParams(
        k_env=k_env,
        k_robot=k,
        c_robot=2.0 * math.sqrt(k * m),
        mass=m,
        loop_delay_ticks=2,
    )
    return replace(base, **overrides)


ROBOTS = {"ur10": ur10_tangent, "panda": panda_tangent}
"""The presets by robot name."""


# ------------------------------------------------------- the linear model
def state_names(params: PhaseLoopParams) -> tuple:
    """Names of the states of :func:`discrete_model_parts`, in order."""
    cdmp = ("zeta",) if params.has_cdmp_mode else ()
    held = tuple(f"y_{i}" for i in range(1, params.loop_delay_ticks + 1))
    return ("x", "x_dot", "r", *cdmp, *held)


def arm_matrices(params: PhaseLoopParams):
    """(A_c, B_c) of m x'' = k_r (r - x) - c_r x' - k_e x - c_e x', input r
    (:func:`~kinrefine.analysis.stability.arm_on_environment`)."""
    A, B = arm_on_environment(
        params.mass, params.k_robot, params.c_robot, params.k_env, params.c_env
    )
    return A, B[:, 0]


def discrete_model_parts(params: PhaseLoopParams):
    """(A_0, E): the sampled loop s_{k+1} = (A_0 + k1 E) s_k at rest in contact.

    State [x, x', r, (zeta), y_1..y_L]: penetration and its rate, the
    reference, the CDMP's velocity deviation (nu != 0 only), the sensor's
    last L filtered samples (y_1 newest).  Per update of period T:

    * arm: [x, x'] by the exact zero-order hold of :func:`arm_matrices`;
    * sensor: y = (1 - a) y_1 + a F, F = -(k_e x + c_e x') (the
      environment's force on the tool along t_p; the operator's constant
      push drops out of the deviation);
    * eq (18) and the CDMP: r_{k+1} = r_k + T (v k1 y_{k+1-L} + nu zeta / tau),
      zeta_{k+1} = zeta_k + T (tau a_t k1 y_{k+1-L} - nu (alpha_z beta_z r
      + alpha_z zeta) / tau) (forward Euler, as slow as the CDMP).
    """
    A_c, B_c = arm_matrices(params)
    T = params.update_period
    augmented = np.zeros((3, 3))
    augmented[0:2, 0:2] = A_c
    augmented[0:2, 2] = B_c
    Phi = scipy.linalg.expm(augmented * T)
    L = params.loop_delay_ticks
    names = state_names(params)
    n = len(names)
    i_r = 2
    i_y = n - L
    A0 = np.zeros((n, n))
    E = np.zeros((n, n))
    A0[0:2, 0:2] = Phi[0:2, 0:2]
    A0[0:2, i_r] = Phi[0:2, 2]
    a = params.smoothing
    # The newest filtered sample, as a row over the state.
    y_new = np.zeros(n)
    y_new[0:2] = (-a * params.k_env, -a * params.c_env)
    y_new[i_y] = 1.0 - a
    A0[i_y] = y_new
    for i in range(1, L):
        A0[i_y + i, i_y + i - 1] = 1.0
    used = y_new if L == 1 else np.eye(n)[i_y + L - 2]
    A0[i_r, i_r] = 1.0
    E[i_r] = T * params.path_speed * used
    if params.has_cdmp_mode:
        i_z = 3
        gains = params.gains
        rate = params.nu / params.tau
        A0[i_r, i_z] = T * rate
        A0[i_z, i_z] = 1.0 - T * rate * gains.alpha_z
        A0[i_z, i_r] = -T * rate * gains.alpha_z * gains.beta_z
        E[i_z] = T * params.tau * params.tangential_acceleration * used
    return A0, E


def spectral_radius(params: PhaseLoopParams, k1: float) -> float:
    """max |eig(A_0 + k1 E)| of :func:`discrete_model_parts`."""
    A0, E = discrete_model_parts(params)
    return float(np.max(np.abs(np.linalg.eigvals(A0 + float(k1) * E))))


def eigenvalues(params: PhaseLoopParams, k1: float) -> np.ndarray:
    """The sampled loop's eigenvalues at ``k1``, by decreasing modulus."""
    A0, E = discrete_model_parts(params)
    values = np.linalg.eigvals(A0 + float(k1) * E)
    return values[np.argsort(-np.abs(values), kind="stable")]


def critical_gain(params: PhaseLoopParams, *, rtol: float = 1e-6) -> float:
    """k1* [1/N]: the smallest k1 > 0 with spectral radius 1, by bisection.

    At k1 = 0 the reference is a pure integrator (eigenvalue 1); any k1 > 0
    against an environment draws it inside, so the loop is stable on
    (0, k1*).  Starts from :func:`critical_gain_delayed`.
    """
    if params.k_env == 0.0:
        raise ValueError("k_env must be > 0: in free space eq (18) closes no loop")
    A0, E = discrete_model_parts(params)

    def stable(k1):
        return np.max(np.abs(np.linalg.eigvals(A0 + k1 * E))) < 1.0

    lo = 0.5 * min(critical_gain_delayed(params), critical_gain_rigid(params))
    while not stable(lo):
        lo *= 0.25
    hi = 2.0 * lo
    while stable(hi):
        lo, hi = hi, 2.0 * hi
    while hi > lo * (1.0 + rtol):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


# --------------------------------------------------------- closed forms
def critical_gain_routh(params: PhaseLoopParams) -> float:
    """Routh on m s^3 + c s^2 + k s + v k1 k_r k_e (no delay, no filter):
    k1* = c k / (v k_r (m k_e - c c_e)), c = c_r + c_e, k = k_r + k_e."""
    c = params.c_robot + params.c_env
    k = params.k_robot + params.k_env
    denominator = params.mass * params.k_env - c * params.c_env
    if denominator <= 0.0:
        return math.inf
    return c * k / (params.path_speed * params.k_robot * denominator)


def loop_model(params: PhaseLoopParams) -> PhaseLoopModel:
    """The closed forms' view of ``params``
    (:class:`~kinrefine.systems.phase_bound.PhaseLoopModel`)."""
    return PhaseLoopModel(
        k_robot=params.k_robot,
        c_robot=params.c_robot,
        mass=params.mass,
        path_speed=params.path_speed,
        update_period=params.update_period,
        loop_delay_ticks=params.loop_delay_ticks,
        filter_cutoff_hz=params.filter_cutoff_hz,
        c_env=params.c_env,
    )


def loop_delay(params: PhaseLoopParams) -> float:
    """D = L T [s] (:attr:`~kinrefine.systems.phase_bound.PhaseLoopModel.delay`)."""
    return loop_model(params).delay


def critical_gain_delayed(params: PhaseLoopParams) -> float:
    """The phase-crossing bound with the delay D and the sensor's low-pass,
    :func:`~kinrefine.systems.phase_bound.delayed_crossing_gain` at
    ``params``' k_env."""
    return delayed_crossing_gain(params.k_env, loop_model(params))


def critical_gain_rigid(params: PhaseLoopParams) -> float:
    """k1* against a rigid, damped environment,
    :func:`~kinrefine.systems.phase_bound.rigid_sampling_gain`.  Undamped
    contact modes alias above ~1e8 N/m and move the sampled model's bound
    off it."""
    return rigid_sampling_gain(loop_model(params))


CLOSED_FORMS = {
    "routh": critical_gain_routh,
    "delayed": critical_gain_delayed,
    "rigid": critical_gain_rigid,
}
"""The closed forms by name."""


def critical_gain_curve(k_env_grid, params: PhaseLoopParams, method="analytic"):
    """k1* for each k_env; ``method`` "analytic" or a name of CLOSED_FORMS."""
    grid = as_array("k_env_grid", k_env_grid, (None,))
    solve = critical_gain if method == "analytic" else CLOSED_FORMS.get(method)
    if solve is None:
        raise ValueError(
            f"method must be one of {['analytic', *CLOSED_FORMS]}, got {method!r}"
        )
    return np.array([solve(replace(params, k_env=float(k))) for k in grid])


# ------------------------------------------------- the Drake system
def contact_force(x, x_dot, k_env, c_env):
    """Unilateral spring-damper ahead: max(k_e x + c_e x', 0) for x > 0, else 0
    [N], the force the environment pushes the tool back with."""
    if x <= 0.0:
        return 0.0 * x
    force = k_env * x + c_env * x_dot
    return force if force > 0.0 else 0.0 * force


@TemplateSystem.define("PhaseLoop_", T_list=[float, AutoDiffXd])
def PhaseLoop_(T):
    class Impl(LeafSystem_[T]):
        """The whole phase loop in one discrete state group (module docstring).

        .. pydrake_system::

            name: PhaseLoop
            input_ports:
            - F_op
            output_ports:
            - state
            - F_contact
            - nu

        Ports:
            F_op: the operator's push along t_p (1,) [N].
            state: [x, x', r, y_1..y_L, direction] (L + 4,) [m, m/s, m, N
                ..., -]; x > 0 is penetration of the environment ahead.
            F_contact: the environment's force on the tool, >= 0 (1,) [N].
            nu: eq (18) of the sample the next update integrates (1,) [-].

        Per update: the arm and the unilateral contact by RK4 with r held;
        the sensor sample y = (1 - a) y_1 + a (F_op - F_contact) into the
        delay line; r += T v nu with nu = eq (18) of the sample L ticks
        old (:func:`~kinrefine.systems.phase_controller.speed_from_projections`,
        then :func:`~kinrefine.systems.phase_controller.hold_reversal`
        against the running direction).  ``params.nu`` is not used (no
        CDMP mode: the loop at rest).
        """

        def _construct(
            self,
            params: PhaseLoopParams,
            phase_params: PhaseControllerParams,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter=converter)
            self._params = params
            self._phase_params = phase_params
            self._F_op = self.DeclareVectorInputPort("F_op", 1)
            size = params.loop_delay_ticks + 4
            initial = np.zeros(size)
            initial[-1] = 1.0
            state = self.DeclareDiscreteState(BasicVector_[T](initial))
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=params.update_period, offset_sec=0.0, update=self._update
            )
            self.DeclareStateOutputPort("state", state)
            self.DeclareVectorOutputPort(
                "F_contact",
                1,
                self._calc_contact,
                prerequisites_of_calc={self.xd_ticket()},
            )
            self.DeclareVectorOutputPort(
                "nu", 1, self._calc_nu, prerequisites_of_calc={self.xd_ticket()}
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self, other._params, other._phase_params, converter=converter
            )

        def _nu(self, state):
            L = self._params.loop_delay_ticks
            used = state[3 + L - 1]
            nu = speed_from_projections(used, 0.0 * used, self._phase_params)
            return hold_reversal(nu, state[-1], self._phase_params)

        def _calc_contact(self, context, output):
            p = self._params
            x = context.get_discrete_state_vector().CopyToVector()
            output.SetFromVector([contact_force(x[0], x[1], p.k_env, p.c_env)])

        def _calc_nu(self, context, output):
            x = context.get_discrete_state_vector().CopyToVector()
            output.SetFromVector([self._nu(x)])

        def _update(self, context, discrete_state):
            p = self._params
            s = context.get_discrete_state_vector().CopyToVector()
            F_op = self._F_op.Eval(context)[0]
            L = p.loop_delay_ticks
            x, v, r = s[0], s[1], s[2]
            # The sample of this tick enters the line before the one L ticks
            # old is used: with L = 1, nu integrates this tick's sample.
            F = F_op - contact_force(x, v, p.k_env, p.c_env)
            held = [s[3] + p.smoothing * (F - s[3]), *s[3 : 3 + L - 1]]
            nu = self._nu(np.array([x, v, r, *held, s[-1]], dtype=s.dtype))
            h = p.update_period / p.substeps
            inverse_mass = 1.0 / p.mass

            def rates(x, v):
                force = (
                    p.k_robot * (r - x)
                    - p.c_robot * v
                    - contact_force(x, v, p.k_env, p.c_env)
                    + F_op
                )
                return v, force * inverse_mass

            for _ in range(p.substeps):
                a1, b1 = rates(x, v)
                a2, b2 = rates(x + 0.5 * h * a1, v + 0.5 * h * b1)
                a3, b3 = rates(x + 0.5 * h * a2, v + 0.5 * h * b2)
                a4, b4 = rates(x + h * a3, v + h * b3)
                x = x + h / 6.0 * (a1 + 2.0 * (a2 + a3) + a4)
                v = v + h / 6.0 * (b1 + 2.0 * (b2 + b3) + b4)
            direction = s[-1]
            if nu > 0.0:
                direction = 1.0 + 0.0 * direction
            elif nu < 0.0:
                direction = -1.0 + 0.0 * direction
            new = [x, v, r + p.update_period * p.path_speed * nu, *held, direction]
            discrete_state.get_mutable_vector().SetFromVector(np.array(new))

    return Impl


PhaseLoop = PhaseLoop_[None]


def equilibrium_state(params: PhaseLoopParams, F_op: float) -> np.ndarray:
    """The state at rest in contact under the push ``F_op`` > 0, no deadband.

    The wall carries the push (F_contact = F_op, x = F_op / k_e), the arm's
    spring nothing (r = x), the held samples F_op - F_contact = 0.
    """
    x = finite("F_op", F_op) / params.k_env
    state = np.zeros(params.loop_delay_ticks + 4)
    state[0] = x
    state[2] = x
    state[-1] = 1.0
    return state


def linearized_eigenvalues(
    params: PhaseLoopParams, k1: float, F_op: float = 10.0
) -> np.ndarray:
    """Eigenvalues of ``Linearize(PhaseLoop)`` at rest in contact, by
    decreasing modulus, direction's mode left out.

    The system is built with no deadband (the bound is the loop's outside
    it) and the reversal hysteresis off; ``F_op`` [N] sets the operating
    point (the loop is linear in contact, so any push > 0 gives the same A).
    """
    system = PhaseLoop(
        params,
        PhaseControllerParams(
            k1=finite("k1", k1), force_deadband=0.0, reversal_threshold=0.0
        ),
    )
    context = system.CreateDefaultContext()
    system.get_input_port(0).FixValue(context, [F_op])
    context.SetDiscreteState(equilibrium_state(params, F_op))
    linear = Linearize(
        system,
        context,
        input_port_index=system.get_input_port(0).get_index(),
        output_port_index=system.GetOutputPort("F_contact").get_index(),
    )
    A = linear.A()[:-1, :-1]
    values = np.linalg.eigvals(A)
    return values[np.argsort(-np.abs(values), kind="stable")]


# ------------------------------------------ the nonlinear loop in time
@dataclass(frozen=True)
class PhaseLoopRun:
    """A simulated run of :class:`PhaseLoop`.

    Attributes:
        t: sample times (K,) [s].
        F_contact: the environment's force (K,) [N].
        nu: eq (18)'s nu (K,) [-].
        x: penetration (K,) [m].
    """

    t: np.ndarray
    F_contact: np.ndarray
    nu: np.ndarray
    x: np.ndarray


def simulate_phase_loop(
    params: PhaseLoopParams,
    phase_params: PhaseControllerParams,
    *,
    F_op: float = 15.0,
    duration: float = 2.0,
    start_gap: float = 2e-3,
) -> PhaseLoopRun:
    """The nonlinear loop from rest ``start_gap`` [m] before the environment,
    the operator pushing ``F_op`` [N] along t_p: an approach, the impact and
    what follows (settling, or chatter)."""
    builder = DiagramBuilder()
    loop = builder.AddSystem(PhaseLoop(params, phase_params))
    push = builder.AddSystem(ConstantVectorSource([finite("F_op", F_op)]))
    builder.Connect(push.get_output_port(), loop.get_input_port(0))
    loggers = {
        name: LogVectorOutput(
            loop.GetOutputPort(name), builder, publish_period=params.update_period
        )
        for name in ("state", "F_contact", "nu")
    }
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    state = np.zeros(params.loop_delay_ticks + 4)
    state[0] = state[2] = -finite("start_gap", start_gap)
    state[3 : 3 + params.loop_delay_ticks] = F_op
    state[-1] = 1.0
    loop.GetMyMutableContextFromRoot(context).SetDiscreteState(state)
    simulator.AdvanceTo(positive_finite("duration", duration))
    logs = {name: log.FindLog(context) for name, log in loggers.items()}
    return PhaseLoopRun(
        t=logs["nu"].sample_times().copy(),
        F_contact=logs["F_contact"].data()[0].copy(),
        nu=logs["nu"].data()[0].copy(),
        x=logs["state"].data()[0].copy(),
    )


NU_TOLERANCE = 1e-3
"""|nu| below which a sample has no direction in :func:`reversal_rate`: a
decaying oscillation without a deadband flips nu's sign forever at
vanishing amplitude (1e-3 is 0.1 mm/s of the reference at 0.1 m/s)."""


def reversal_rate(t, nu, tolerance: float = NU_TOLERANCE) -> float:
    """Sign changes of nu per second over ``t``, samples with |nu| <=
    ``tolerance`` skipped (a hold at 0 between two pushes the same way is
    no reversal)."""
    t = np.asarray(t, float)
    nu = np.asarray(nu, float)
    signs = np.sign(nu[np.abs(nu) > tolerance])
    span = float(t[-1] - t[0]) if t.size > 1 else 0.0
    if span <= 0.0:
        return 0.0
    return float(np.count_nonzero(np.diff(signs))) / span


def oscillation_metrics(
    t, F_contact, nu, *, window_s: float = 0.5, smoothing_s: float = 0.05
) -> dict:
    """The verdict on a run's last ``window_s`` seconds.

    * ``reversal_rate``: :func:`reversal_rate` there [1/s];
    * ``force_peak_to_peak``: max - min of F_contact there [N];
    * ``fast_peak_to_peak``: the same of F_contact minus its centred moving
      average over ``smoothing_s`` [N] (a slow settling drift is not an
      oscillation: a 150 N press creeping by 1.4 N in a second is not);
    * ``contact_fraction``: share of samples in contact there [-];
    * ``oscillating``: any reversal, or the fast part swinging by more than
      1 N (the 1 N deadband: a loop at rest holds its force within it).
    """
    t = np.asarray(t, float)
    force_all = np.asarray(F_contact, float)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1e-3
    width = max(1, round(positive_finite("smoothing_s", smoothing_s) / dt))
    padded = np.pad(force_all, (width // 2, width - 1 - width // 2), mode="edge")
    slow = np.convolve(padded, np.ones(width) / width, mode="valid")
    last = t >= t[-1] - positive_finite("window_s", window_s)
    force = force_all[last]
    fast = (force_all - slow)[last]
    p2p = float(force.max() - force.min())
    fast_p2p = float(fast.max() - fast.min())
    rate = reversal_rate(t[last], np.asarray(nu, float)[last])
    return {
        "reversal_rate": rate,
        "force_peak_to_peak": p2p,
        "fast_peak_to_peak": fast_p2p,
        "contact_fraction": float(np.mean(force > 0.0)),
        "oscillating": bool(fast_p2p > 1.0 or rate > 0.0),
    }


def empirical_critical_gain(
    params: PhaseLoopParams,
    phase_params: PhaseControllerParams,
    *,
    lo: float,
    hi: float,
    steps: int = 4,
    F_op: float = 15.0,
    duration: float = 2.0,
) -> tuple[float, float]:
    """(k1_lo, k1_hi): a bracket of the nonlinear loop's boundary, by
    ``steps`` geometric bisections of [lo, hi] (``lo`` must settle, ``hi``
    oscillate, by :func:`oscillation_metrics` over the last 0.5 s of an
    approach and impact of :func:`simulate_phase_loop`)."""

    def oscillates(k1):
        run = simulate_phase_loop(
            params, replace(phase_params, k1=k1), F_op=F_op, duration=duration
        )
        return oscillation_metrics(run.t, run.F_contact, run.nu)["oscillating"]

    if oscillates(lo) or not oscillates(hi):
        raise ValueError(f"[{lo}, {hi}] does not bracket the boundary")
    for _ in range(steps):
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if oscillates(mid) else (mid, hi)
    return lo, hi


def critical_gain_per_rate(params: PhaseLoopParams, rates=UPDATE_RATES_HZ) -> dict:
    """{rate [Hz]: k1* [1/N]} with the same loop delay in ticks of each rate."""
    return {
        float(rate): critical_gain(replace(params, update_period=1.0 / rate))
        for rate in rates
    }


def critical_gain_against_nu(params: PhaseLoopParams, nu_values) -> np.ndarray:
    """k1* of the frozen-time linearisation at each operating nu (CDMP mode in)."""
    values = as_array("nu_values", nu_values, (None,))
    return np.array([critical_gain(replace(params, nu=float(nu))) for nu in values])


__all__ = [
    "CLOSED_FORMS",
    "NU_TOLERANCE",
    "PANDA_TANGENT_STIFFNESS",
    "ROBOTS",
    "STATION_LOOP_DELAY_TICKS",
    "UPDATE_RATES_HZ",
    "PhaseLoop",
    "PhaseLoopParams",
    "PhaseLoopRun",
    "PhaseLoop_",
    "arm_matrices",
    "contact_force",
    "critical_gain",
    "critical_gain_against_nu",
    "critical_gain_curve",
    "critical_gain_delayed",
    "critical_gain_per_rate",
    "critical_gain_rigid",
    "critical_gain_routh",
    "discrete_model_parts",
    "eigenvalues",
    "empirical_critical_gain",
    "equilibrium_state",
    "linearized_eigenvalues",
    "loop_delay",
    "oscillation_metrics",
    "panda_tangent",
    "reversal_rate",
    "sampling_limit",
    "simulate_phase_loop",
    "spectral_radius",
    "state_names",
    "ur10_tangent",
]
