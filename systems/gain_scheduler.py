r"""Online scheduling of the learning gain K_l and eq (18)'s k1, k2 from the
stiffness the tool moves against.

Variant (b)'s learning loop (eq 25 driven by the wrench displacement d' of
eq 22) and the phase loop (eq 18) both close through the contact, and both
critical gains fall as the contact stiffens: a gain fixed for a soft
contact diverges on a stiff one, and a gain safe for a rigid one learns
(or lets the operator move) far slower than it could on a soft one.  The
paper lowers them by hand with a wrist button; this module estimates
k_env online and sets K_l = margin K_l*(k_env_hat, nu) and k1 = min(k1 of
the operator, margin k1*(k_env_hat)).

* **Estimator.**  F = -k_env x (+ the unknown rest position, which
  differences remove), along a known normal (``dimension`` 1) or along the
  motion (3: dx . dF).  Recursive least squares of dF on -dx with
  exponential forgetting, as its sufficient statistics: S_xx <- lambda
  S_xx + |dx|^2, S_xF <- lambda S_xF - dx . dF, k_env_hat = S_xF / S_xx.
  A pair is taken only once the tool has moved ``dead_zone`` from the last
  accepted point (sensor noise over a tiny dx never enters; without motion
  nothing changes, and lambda acts per accepted sample, so no wind-up).
  The prior is a stiff ``initial_stiffness`` of small weight; the estimate
  is floored at ``minimum_stiffness``, the operator's hand: in free guiding
  the hand *is* the loop's environment.
* **K_l*.**  :class:`LearningBound`, a table of the bound against k_env
  computed offline for the learner that runs (the pass map of
  :mod:`kinrefine.analysis.learning_loop`: the actual P of eq 26, the
  phase moving across the kernels); or, without one, closed form (d) of
  the frozen learner (:func:`critical_gain_estimate`, which duplicates
  :func:`kinrefine.analysis.stability.critical_gain_closed_form` because
  systems must not depend on analysis; a test pins the two together).  The
  frozen bound holds rho at its value after a reset and is 3-4 orders of
  magnitude below the pass map's (docs/experiments/stability_learning.md).
* **k1*.**  :class:`PhaseSchedule`: the phase loop's crossing bound
  (:func:`~kinrefine.systems.phase_bound.delayed_crossing_gain`), nearly
  flat in nu; k2 follows k1 in ratio.
* **nu.**  K_l follows |nu| (0 at nu = 0, where the CDMP stands still and
  a learned forcing would only wind up).

Margins: 0.1 of the frozen bound (where that model's loop learns fastest);
0.5 of the pass map and of k1* (the station checks: docs/experiments/
stability_schedule.md, with the numbers of a tenfold stiffening).
"""

from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from kinrefine.models.validation import finite, positive_finite
from kinrefine.systems.cdmp import DmpGains
from kinrefine.systems.kernels import PhaseKernels
from kinrefine.systems.phase_bound import PhaseLoopModel, delayed_crossing_gain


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
class LearningBound:
    """K_l*(k_env) of a loop as a table, for a schedule on a sharper bound
    than closed form (d).

    The table is computed offline, for example by the pass map of
    :mod:`kinrefine.analysis.learning_loop` over the pass the scenario
    runs (:func:`~kinrefine.analysis.scheduler_demo.pass_map_bound`), at
    the scaling ``nu_ref``.  Between the knots it is interpolated in
    log-log; below the first knot it keeps the first value and above the
    last it falls like 1 / k_env (K_l* falls with k_env: both are on the
    safe side).  With |nu| below ``nu_ref`` it scales by |nu| / nu_ref
    (the bound grows with |nu|, and is 0 at nu = 0, where nothing moves);
    above ``nu_ref`` it stays at the table's value.

    Attributes:
        k_env: the knots [N/m], strictly increasing, > 0.
        K_l: K_l* at each knot [m/N], > 0.
        nu_ref: the scaling the table was computed at [-], > 0.
        source: what computed the table (for the report).
    """

    k_env: tuple
    K_l: tuple
    nu_ref: float = 1.0
    source: str = ""

    def __post_init__(self):
        k_env = tuple(float(k) for k in self.k_env)
        K_l = tuple(float(k) for k in self.K_l)
        if len(k_env) < 1 or len(k_env) != len(K_l):
            raise ValueError(
                "k_env and K_l must be equally long and not empty, got "
                f"{len(k_env)} and {len(K_l)}"
            )
        for name, values in (("k_env", k_env), ("K_l", K_l)):
            for value in values:
                positive_finite(name, value)
        if any(b <= a for a, b in itertools.pairwise(k_env)):
            raise ValueError(f"k_env must be strictly increasing, got {k_env!r}")
        positive_finite("nu_ref", self.nu_ref)
        object.__setattr__(self, "k_env", k_env)
        object.__setattr__(self, "K_l", K_l)

    def __call__(self, k_env: float, nu: float) -> float:
        """K_l* [m/N] at ``k_env`` [N/m] and ``nu``."""
        scale = min(abs(nu) / self.nu_ref, 1.0)
        if scale == 0.0:
            return 0.0
        knots, values = self.k_env, self.K_l
        if k_env <= knots[0]:
            return scale * values[0]
        if k_env >= knots[-1]:
            return scale * values[-1] * knots[-1] / k_env
        i = bisect.bisect_right(knots, k_env) - 1
        w = math.log(k_env / knots[i]) / math.log(knots[i + 1] / knots[i])
        log_K = (1.0 - w) * math.log(values[i]) + w * math.log(values[i + 1])
        return scale * math.exp(log_K)


@dataclass(frozen=True)
class PhaseSchedule:
    """k1 and k2 of eq (18) from the estimated stiffness ahead.

    k1 = min(k1_max, margin k1*(k_env_hat)), k1* the bound of
    :func:`~kinrefine.systems.phase_bound.delayed_crossing_gain` on
    ``model``; k2 = k2_max k1 / k1_max (the torque loop closes through the
    same contact, whose rotational stiffness is not estimated: it is
    lowered in the same ratio).  k1* is nearly flat in nu
    (docs/stability_phase.md), so the schedule does not follow nu.  In
    free space (k_env_hat at the estimator's floor) k1* is far above any
    operator's k1, and k1 = k1_max: the operator's feel is unchanged.

    Attributes:
        model: the loop along t_p (arm, path speed, delay, filter).
        margin: k1 / k1* [-], in (0, 1); 0.5 by default, the rule of thumb
            the station check supports (its boundary lay at 0.86-2.56 k1*).
        k1_max: the operator's k1 [1/N] in free space.
        k2_max: the operator's k2 [1/(N m)] in free space.
    """

    model: PhaseLoopModel
    margin: float = 0.5
    k1_max: float = 0.1
    k2_max: float = 1.0

    def __post_init__(self):
        if not isinstance(self.model, PhaseLoopModel):
            raise ValueError(
                f"model must be a PhaseLoopModel, got {type(self.model).__name__}"
            )
        if not 0.0 < finite("margin", self.margin) < 1.0:
            raise ValueError(f"margin must be in (0, 1), got {self.margin!r}")
        positive_finite("k1_max", self.k1_max)
        if finite("k2_max", self.k2_max) < 0.0:
            raise ValueError(f"k2_max must be >= 0, got {self.k2_max!r}")

    def gains(self, k_env_hat: float) -> tuple[float, float]:
        """(k1 [1/N], k2 [1/(N m)]) at ``k_env_hat`` [N/m]."""
        bound = delayed_crossing_gain(k_env_hat, self.model)
        k1 = min(self.k1_max, self.margin * bound)
        return k1, self.k2_max * k1 / self.k1_max


@dataclass(frozen=True)
class GainSchedulerParams:
    """The estimator and the schedule (module docstring).

    Attributes:
        margin: K_l = margin K_l*(k_env_hat) [-], in (0, 1).
        forgetting: lambda per accepted sample [-], in (0, 1].
        dead_zone: displacement that triggers a sample [m].
        initial_stiffness: the prior estimate [N/m] (stiff: safe).
        prior_weight: the prior's weight, in units of dead_zone^2 [-].
        minimum_stiffness: floor of the estimate [N/m].
        model: the loop, for :func:`critical_gain_estimate`.
        learning_bound: K_l*(k_env) as a table (:class:`LearningBound`);
            None: closed form (d) on ``model``, the frozen learner's bound.
        phase: the schedule of eq (18)'s k1 and k2 (:class:`PhaseSchedule`);
            None: the scheduler sets K_l only.
        dimension: size of x and F (1: along a known normal; 3: the
            estimate along the motion, dx . dF / |dx|^2).
        pass_fraction: kappa_p, a cap from pass-to-pass convergence: K_l
            at most alpha_z beta_z kappa_p min(|nu|, 1) / k_env_hat (the
            kappa of :func:`~kinrefine.systems.rls_learner.wrench_gain`
            against the estimate), None: no cap.  Within a pass the loop
            may allow far more than passes converge under (the pass map of
            :mod:`kinrefine.analysis.pass_map`: eq 25's filtered regressor
            with d' is neutral up to kappa 0.5 and diverges from 0.7).
    """

    margin: float = 0.1
    forgetting: float = 0.9
    dead_zone: float = 1e-5
    initial_stiffness: float = 1e5
    prior_weight: float = 0.1
    minimum_stiffness: float = 800.0
    model: LoopModel = field(default_factory=LoopModel)
    learning_bound: LearningBound | None = None
    phase: PhaseSchedule | None = None
    dimension: int = 1
    pass_fraction: float | None = None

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
        if self.learning_bound is not None and not isinstance(
            self.learning_bound, LearningBound
        ):
            raise ValueError(
                "learning_bound must be a LearningBound or None, got "
                f"{type(self.learning_bound).__name__}"
            )
        if self.phase is not None and not isinstance(self.phase, PhaseSchedule):
            raise ValueError(
                "phase must be a PhaseSchedule or None, got "
                f"{type(self.phase).__name__}"
            )
        if self.pass_fraction is not None:
            positive_finite("pass_fraction", self.pass_fraction)
        if self.dimension not in (1, 3) or isinstance(self.dimension, bool):
            raise ValueError(f"dimension must be 1 or 3, got {self.dimension!r}")


ESTIMATOR_STATE = ("S_xx", "S_xF", "x_ref", "F_ref", "started")
"""The estimator's state, in order (x_ref and F_ref ``dimension`` long)."""


def initial_estimator_state(params: GainSchedulerParams) -> np.ndarray:
    """The prior: weight prior_weight dead_zone^2 at initial_stiffness."""
    weight = params.prior_weight * params.dead_zone**2
    n = params.dimension
    return np.concatenate(
        ([weight, weight * params.initial_stiffness], np.zeros(2 * n), [0.0])
    )


def estimator_step(state, x, F, params: GainSchedulerParams):
    """One tick of the estimator: the new state (a copy).

    Args:
        state: as :data:`ESTIMATOR_STATE`.
        x: tool position into the environment (``dimension``,) or a float [m].
        F: force of the environment on the tool along x, same shape [N]
            (sampled at the same instant as x).
    """
    n = params.dimension
    x = np.atleast_1d(np.asarray(x, dtype=float))
    F = np.atleast_1d(np.asarray(F, dtype=float))
    S_xx, S_xF = state[0], state[1]
    x_ref, F_ref, started = state[2 : 2 + n], state[2 + n : 2 + 2 * n], state[-1]
    if not started:
        return np.concatenate(([S_xx, S_xF], x, F, [1.0]))
    dx = x - x_ref
    if float(dx @ dx) < params.dead_zone**2:
        return np.array(state, dtype=float)
    lam = params.forgetting
    return np.concatenate(
        (
            [lam * S_xx + float(dx @ dx), lam * S_xF - float(dx @ (F - F_ref))],
            x,
            F,
            [1.0],
        )
    )


def stiffness_estimate(state, params: GainSchedulerParams) -> float:
    """k_env_hat [N/m], floored at minimum_stiffness."""
    return max(state[1] / state[0], params.minimum_stiffness)


def critical_gain(k_env_hat: float, nu: float, params: GainSchedulerParams) -> float:
    """K_l* [m/N] the schedule keeps under: ``learning_bound``'s table, or
    closed form (d) on ``model``."""
    if params.learning_bound is not None:
        return params.learning_bound(k_env_hat, nu)
    return critical_gain_estimate(k_env_hat, nu, params.model)


def scheduled_gain(k_env_hat: float, nu: float, params: GainSchedulerParams) -> float:
    """K_l = margin K_l*(k_env_hat, nu) [m/N] (:func:`critical_gain`), at
    most the ``pass_fraction`` cap."""
    gain = params.margin * critical_gain(k_env_hat, nu, params)
    if params.pass_fraction is None:
        return gain
    dmp = params.model.gains
    cap = dmp.alpha_z * dmp.beta_z * params.pass_fraction / k_env_hat
    return min(gain, cap * min(abs(nu), 1.0))


class GainScheduler(LeafSystem):
    """Estimates k_env from F and x and outputs the scheduled gains.

    .. pydrake_system::

        name: GainScheduler
        input_ports:
        - F
        - x
        - nu
        output_ports:
        - K_l
        - k_env_hat
        - phase_gains (with a PhaseSchedule)

    Ports:
        F: force of the environment on the tool (dimension,) [N] (along
            the normal: the normal part of d' of eq 22, sampled with x).
        x: tool position (dimension,) [m].
        nu: speed scaling of eq (18) (1,) [-].
        K_l: the scheduled gain (1,) [m/N], from the state and nu.
        k_env_hat: the estimate (1,) [N/m].
        phase_gains: (k1 [1/N], k2 [1/(N m)]) of eq (18) (2,), from the
            state (:class:`PhaseSchedule`).

    The state (:data:`ESTIMATOR_STATE`) is updated every ``time_step`` by
    :func:`estimator_step`; the outputs depend on it (and K_l on nu), so
    the gain of tick k uses the samples up to tick k - 1.
    """

    def __init__(self, params: GainSchedulerParams, time_step: float = 1e-3):
        super().__init__()
        self._params = params
        n = params.dimension
        self._F = self.DeclareVectorInputPort("F", n)
        self._x = self.DeclareVectorInputPort("x", n)
        self._nu = self.DeclareVectorInputPort("nu", 1)
        self.DeclareDiscreteState(BasicVector(initial_estimator_state(params)))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=positive_finite("time_step", time_step),
            offset_sec=0.0,
            update=self._update,
        )
        state_only = {self.xd_ticket()}
        self.DeclareVectorOutputPort("K_l", 1, self._calc_K_l)
        self.DeclareVectorOutputPort(
            "k_env_hat", 1, self._calc_k_env_hat, prerequisites_of_calc=state_only
        )
        if params.phase is not None:
            self.DeclareVectorOutputPort(
                "phase_gains",
                2,
                self._calc_phase_gains,
                prerequisites_of_calc=state_only,
            )

    @property
    def params(self) -> GainSchedulerParams:
        return self._params

    def _update(self, context, discrete_state):
        state = context.get_discrete_state_vector().CopyToVector()
        new = estimator_step(
            state, self._x.Eval(context), self._F.Eval(context), self._params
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

    def _calc_phase_gains(self, context, output):
        output.SetFromVector(self._params.phase.gains(self._k_env_hat(context)))
