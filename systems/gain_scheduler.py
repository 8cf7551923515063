r"""Online scheduling of variant (b)'s learning gain from the contact's stiffness.

:mod:`kinrefine.analysis.stability` shows that the learning loop of variant
(b) (eq 25 driven by the wrench displacement d' of eq 22) is stable for
0 < K_l < K_l*, with

    K_l* ~ alpha_z^2 beta_z |nu| T / (tau rho) (1 / k_env + 1 / k_robot)
           (1 - 2 eps + 4.5 eps^2)                     (closed form (d)),

so a gain fixed for a soft contact diverges on a stiff one, and a gain safe
for a rigid one learns ten to a hundred times slower than it could on a
soft one.  This module estimates k_env online and sets
K_l = margin x K_l*(k_env_hat, nu, rho).

* **Estimator.**  Along the contact normal, F = -k_env x (+ the unknown
  surface position, which differences remove).  Recursive least squares of
  dF on -dx with exponential forgetting, written as its sufficient
  statistics: S_xx <- lambda S_xx + dx^2, S_xF <- lambda S_xF - dx dF,
  k_env_hat = S_xF / S_xx (RLS with P = 1 / S_xx).  The *dead zone* is a
  displacement trigger: a pair (dx, dF) is taken only once the tool has
  moved ``dead_zone`` [m] from the last accepted point, so sensor noise
  divided by a tiny dx never enters, and without motion nothing changes
  (no covariance wind-up: lambda acts per accepted sample, not per tick).
  The prior is a conservative (stiff) ``initial_stiffness`` of small
  weight: until the contact has been seen to move, the gain is the one
  safe against it.  Free space (dF = 0) drives the estimate to 0; it is
  floored at ``minimum_stiffness``, by default the operator's hand (800
  N/m, the point scenario's): in free guiding the operator's arm *is* the
  environment of the loop.
* **Gain.**  :func:`critical_gain_estimate` is closed form (d) with
  c_env = 0 (an unknown damping is left out: it only lowers the loop's
  delay, so leaving it out is on the safe side).  It duplicates
  :func:`kinrefine.analysis.stability.critical_gain_closed_form` because
  systems must not depend on analysis; a test pins the two together (0.2 %
  of the exact K_l* on 1e2-1e6 N/m).
* **Margin.**  0.1 by default, for speed as much as for safety.  The loop
  learns fastest (the dominant eigenvalue's modulus is smallest) at
  K_l ~ 0.085 K_l*, whatever k_env (the loop is self-similar in rho K_l
  k_eff): decay time 0.67 s there against 1.7 s at 0.5 K_l* (whose pair
  rings at the CDMP's 4.8 rad/s) and 1.8 s at 0.05 K_l*.  And 0.1 keeps
  the loop stable while the estimate is low by up to a factor ~10 (K_l* ~
  1 / k_env below k_robot): a tenfold stiffening before the trigger has
  fired.  A margin of 0.5 would be the rule of thumb "half the critical
  gain"; here it is slower *and* less safe.
* **nu.**  K_l* is nearly proportional to |nu|; the gain follows nu (0 at
  nu = 0, where the CDMP stands still and a learned forcing would only
  wind up).

Scope: one axis (the normal, where the loop closes), the worst-case RLS
gain rho (a reset at the start of the path), a linear contact.

On the UR10 (:mod:`kinrefine.analysis.scheduler_demo`, ``kinrefine
stability --scheduler-demo``): through a jump from 5e3 to 5e4 N/m the
scheduled gain stays stable, the gain tuned for free guiding (0.1 K_l* at
800 N/m) diverges into the elbow's effort limit within 2.1 s, and on the
soft part the scheduled gain removes 90 % of the force in 2.7 s where the
gain safe for the stiff part leaves 66 % after 6 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from kinrefine.models.validation import finite, positive_finite
from kinrefine.systems.cdmp import DmpGains
from kinrefine.systems.kernels import PhaseKernels


def _rls_gain_at_reset(num_kernels: int = 30, alpha_s: float = 2.0) -> float:
    x = PhaseKernels.evenly_in_time(num_kernels, alpha_s).forcing_vector(1.0)
    quadratic = float(x @ x)
    return quadratic / (1.0 + quadratic)


@dataclass(frozen=True)
class LoopModel:
    """What closed form (d) needs of the loop (defaults: the UR10 stack).

    Attributes:
        k_robot: the arm's stiffness at the tool along the normal [N/m].
        omega_n: the inner loop's natural frequency [rad/s].
        gains: the CDMP's alpha_z, beta_z.
        tau: the CDMP's duration [s].
        rls_gain: rho, the RLS gain at the running phase [-] (default: a
            reset at the start of the path, N = 30, gamma = 1, the worst case).
        time_step: control period [s].
        sensor_delay_steps: ticks of the F/T reading's delay [-].
    """

    k_robot: float = 1.5e5
    omega_n: float = 2.0 * math.pi * 20.0 / math.sqrt(math.sqrt(2.0) - 1.0)
    gains: DmpGains = field(default_factory=DmpGains)
    tau: float = 5.0
    rls_gain: float = field(default_factory=_rls_gain_at_reset)
    time_step: float = 1e-3
    sensor_delay_steps: int = 1


def critical_gain_estimate(k_env: float, nu: float, model: LoopModel) -> float:
    """K_l* [m/N] by closed form (d) at k_env [N/m] and nu (c_env = 0).

    0 at nu = 0 (no motion, no loop: the schedule stops learning); inf at
    k_env = 0.
    """
    if k_env <= 0.0:
        return math.inf
    gains = model.gains
    rate = abs(nu) / model.tau
    k_eff = k_env * model.k_robot / (k_env + model.k_robot)
    routh = gains.alpha_z**2 * gains.beta_z * rate * model.time_step
    routh /= model.rls_gain * k_eff
    robot_damping = 2.0 * model.k_robot / model.omega_n
    delay = (1.5 + model.sensor_delay_steps) * model.time_step
    delay += robot_damping / (model.k_robot + k_env)
    eps = math.sqrt(gains.alpha_z * gains.beta_z) * rate * delay
    return routh * (1.0 - 2.0 * eps + 4.5 * eps * eps)


@dataclass(frozen=True)
class GainSchedulerParams:
    """The estimator and the schedule (module docstring).

    Attributes:
        margin: K_l = margin K_l*(k_env_hat) [-], in (0, 1).
        forgetting: lambda per accepted sample [-], in (0, 1].
        dead_zone: displacement along the normal that triggers a sample [m].
        initial_stiffness: the prior estimate [N/m] (stiff: safe).
        prior_weight: the prior's weight, in units of dead_zone^2 [-].
        minimum_stiffness: floor of the estimate [N/m].
        model: the loop, for :func:`critical_gain_estimate`.
    """

    margin: float = 0.1
    forgetting: float = 0.9
    dead_zone: float = 1e-5
    initial_stiffness: float = 1e5
    prior_weight: float = 0.1
    minimum_stiffness: float = 800.0
    model: LoopModel = field(default_factory=LoopModel)

    def __post_init__(self):
        if not 0.0 < finite("margin", self.margin) < 1.0:
            raise ValueError(f"margin must be in (0, 1), got {self.margin!r}")
        if not 0.0 < finite("forgetting", self.forgetting) <= 1.0:
            raise ValueError(f"forgetting must be in (0, 1], got {self.forgetting!r}")
        for name in (
            "dead_zone",
            "initial_stiffness",
            "prior_weight",
            "minimum_stiffness",
        ):
            positive_finite(name, getattr(self, name))


ESTIMATOR_STATE = ("S_xx", "S_xF", "x_ref", "F_ref", "started")
"""The estimator's state, in order."""


def initial_estimator_state(params: GainSchedulerParams) -> np.ndarray:
    """The prior: weight prior_weight dead_zone^2 at initial_stiffness."""
    weight = params.prior_weight * params.dead_zone**2
    return np.array([weight, weight * params.initial_stiffness, 0.0, 0.0, 0.0])


def estimator_step(state, x: float, F: float, params: GainSchedulerParams):
    """One tick of the estimator: the new state (a copy).

    Args:
        state: (5,) as :data:`ESTIMATOR_STATE`.
        x: tool position along the normal, into the environment [m].
        F: force of the environment on the tool along x [N] (sampled at
            the same instant as x).
    """
    S_xx, S_xF, x_ref, F_ref, started = state
    if not started:
        return np.array([S_xx, S_xF, x, F, 1.0])
    dx = x - x_ref
    if abs(dx) < params.dead_zone:
        return np.array(state, dtype=float)
    lam = params.forgetting
    return np.array([lam * S_xx + dx * dx, lam * S_xF - dx * (F - F_ref), x, F, 1.0])


def stiffness_estimate(state, params: GainSchedulerParams) -> float:
    """k_env_hat [N/m], floored at minimum_stiffness."""
    return max(state[1] / state[0], params.minimum_stiffness)


def scheduled_gain(k_env_hat: float, nu: float, params: GainSchedulerParams) -> float:
    """K_l = margin K_l*(k_env_hat, nu) [m/N]."""
    return params.margin * critical_gain_estimate(k_env_hat, nu, params.model)


class GainScheduler(LeafSystem):
    """Estimates k_env from F and x and outputs the scheduled K_l.

    .. pydrake_system::

        name: GainScheduler
        input_ports:
        - F
        - x
        - nu
        output_ports:
        - K_l
        - k_env_hat

    Ports:
        F: force of the environment on the tool along the normal (1,) [N]
            (the normal part of d' of eq 22, sampled with x).
        x: tool position along the normal (1,) [m].
        nu: speed scaling of eq (18) (1,) [-].
        K_l: the scheduled gain (1,) [m/N], from the state and nu.
        k_env_hat: the estimate (1,) [N/m].

    The state (:data:`ESTIMATOR_STATE`) is updated every ``time_step`` by
    :func:`estimator_step`; the outputs depend on it (and K_l on nu), so
    the gain of tick k uses the samples up to tick k - 1.
    """

    def __init__(self, params: GainSchedulerParams, time_step: float = 1e-3):
        super().__init__()
        self._params = params
        self._F = self.DeclareVectorInputPort("F", 1)
        self._x = self.DeclareVectorInputPort("x", 1)
        self._nu = self.DeclareVectorInputPort("nu", 1)
        self.DeclareDiscreteState(BasicVector(initial_estimator_state(params)))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=positive_finite("time_step", time_step),
            offset_sec=0.0,
            update=self._update,
        )
        self.DeclareVectorOutputPort("K_l", 1, self._calc_K_l)
        self.DeclareVectorOutputPort(
            "k_env_hat",
            1,
            self._calc_k_env_hat,
            prerequisites_of_calc={self.xd_ticket()},
        )

    @property
    def params(self) -> GainSchedulerParams:
        return self._params

    def _update(self, context, discrete_state):
        state = context.get_discrete_state_vector().CopyToVector()
        new = estimator_step(
            state, self._x.Eval(context)[0], self._F.Eval(context)[0], self._params
        )
        discrete_state.get_mutable_vector().SetFromVector(new)

    def _k_env_hat(self, context) -> float:
        state = context.get_discrete_state_vector().CopyToVector()
        return stiffness_estimate(state, self._params)

    def _calc_K_l(self, context, output):
        nu = self._nu.Eval(context)[0]
        output.SetFromVector(
            [scheduled_gain(self._k_env_hat(context), nu, self._params)]
        )

    def _calc_k_env_hat(self, context, output):
        output.SetFromVector([self._k_env_hat(context)])
