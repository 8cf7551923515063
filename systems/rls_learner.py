"""Recursive least-squares refinement of the CDMP weights, eqs (25)-(26).

While the operator guides the robot along the policy, each control tick
updates the forcing weights W = [W_p W_o] (N x 6) of the CDMP that is running
from the displacement d (eq 21, 22 or 24):

    P(s) = (P(s_-1) - P(s_-1) x^T x P(s_-1) / (lambda + x P(s_-1) x^T)) / lambda,  (26)
    W(s) = W(s_-1) + P(s) x^T d^T K_l,                                            (25)

with the kernel vector x(s) of eq (10), and P = gamma I whenever nu changes
sign.

The decisions where the paper is silent: ``docs/method.md``, section
"Decisions where the paper is silent", the learner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from kinrefine.systems.cdmp import CartesianDmp, DmpGains

REGRESSORS = ("kernel", "filtered", "augmented")
"""``kernel``: x(s) of eq (10), as eq (25) writes it; ``filtered``: x(s)
through the transformation system's dynamics; ``augmented``: the filtered
regressor with Monopoli's augmented error in place of d (module docstring)."""

ROTATION_FACTOR = np.array((1.0, 1.0, 1.0, 2.0, 2.0, 2.0))
"""Forcing per unit of displacement, over alpha_z beta_z: eq (3) acts on
2 log, eq (21) gives the half rotation vector log (:func:`displacement_gain`)."""


def displacement_gain(gains: DmpGains, fraction: float) -> np.ndarray:
    """K_l for a pose displacement (eqs 21, 24): a fraction absorbed per update.

    Returns the diagonal (6,): alpha_z beta_z fraction for position and twice
    that for the half rotation vector of eq (21).
    """
    if not (math.isfinite(fraction) and fraction >= 0.0):
        raise ValueError(f"fraction must be a non-negative number, got {fraction!r}")
    scale = gains.alpha_z * gains.beta_z * fraction
    return scale * ROTATION_FACTOR


def wrench_gain(
    gains: DmpGains,
    fraction: float,
    reference_stiffness: float,
    reference_rotational_stiffness: float,
) -> np.ndarray:
    """K_l for the wrench displacement d' of eq (22) (variant b).

    A force F pressing against an environment of stiffness k corresponds to
    the displacement F / k; with k = ``reference_stiffness`` [N/m] (and the
    rotational one [N m/rad]) the fraction has the meaning of
    :func:`displacement_gain`.  Returns the diagonal (6,) [1/(N s^2) ...].
    """
    for name, value in (
        ("reference_stiffness", reference_stiffness),
        ("reference_rotational_stiffness", reference_rotational_stiffness),
    ):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be positive, got {value!r}")
    gain = displacement_gain(gains, fraction)
    # Torques map onto rotation vectors (not half rotation vectors): the
    # factor 2 of displacement_gain does not apply.
    gain[:3] /= reference_stiffness
    gain[3:] /= 2.0 * reference_rotational_stiffness
    return gain


DEFAULT_ENVELOPE_M = 0.5
"""The envelope guard's default distance [m] (:attr:`RlsParams.envelope_m`)."""


@dataclass(frozen=True)
class RlsParams:
    """Parameters of eqs (25)-(26).

    Attributes:
        K_l: (6,) diagonal of the estimation gain K_l; see
            :func:`displacement_gain` and :func:`wrench_gain`.
        forgetting: lambda in (0, 1], eq (26).  Default 1: the covariance is
            reset at every sign change of nu anyway.
        gamma: P = gamma I at each reset [-].  gamma = 1 with x(s) of eq (10)
            (|x|^2 ~ 0.1 s^2) gives per-step RLS gains of a few percent, in
            the stable range of docs/method.md (gamma = 10 diverged).
        regressor: one of :data:`REGRESSORS` (module docstring).
        learn_while_stopped: learn while the phase is stopped at the end of
            the path (module docstring, "End pose").
        envelope_m: the envelope guard [m] (:func:`leaves_envelope`): an
            update that takes the policy's rest position at the current
            phase farther than this from the original policy's is refused.  None
            or inf switches it off.  The default, 0.5 m, is 3.7 times the
            largest change a shipped session was measured to make (136
            mm, panda-pih), see docs/bad_inputs.md.
    """

    K_l: tuple = (0.0,) * 6
    forgetting: float = 1.0
    gamma: float = 1.0
    regressor: str = "filtered"
    learn_while_stopped: bool = True
    envelope_m: float | None = DEFAULT_ENVELOPE_M

    def __post_init__(self):
        K_l = np.asarray(self.K_l, dtype=float)
        if K_l.shape != (6,) or not np.all(np.isfinite(K_l)) or np.any(K_l < 0.0):
            raise ValueError(f"K_l must be 6 non-negative numbers, got {self.K_l!r}")
        object.__setattr__(self, "K_l", tuple(K_l.tolist()))
        if not (math.isfinite(self.forgetting) and 0.0 < self.forgetting <= 1.0):
            raise ValueError(f"forgetting must be in (0, 1], got {self.forgetting!r}")
        if not (math.isfinite(self.gamma) and self.gamma > 0.0):
            raise ValueError(f"gamma must be positive, got {self.gamma!r}")
        envelope = math.inf if self.envelope_m is None else self.envelope_m
        if isinstance(envelope, bool) or not (
            isinstance(envelope, (int, float)) and envelope > 0.0
        ):
            raise ValueError(
                f"envelope_m must be a positive distance [m] or None, "
                f"got {self.envelope_m!r}"
            )
        if self.regressor not in REGRESSORS:
            choices = ", ".join(REGRESSORS)
            raise ValueError(
                f"regressor must be one of {choices}, got {self.regressor!r}"
            )


def rls_step(W, P, x, d, K_l, forgetting, trace_cap):
    """One update of eqs (26) then (25), in place.

    Args:
        W: (N, 6) weights of the running CDMP, updated in place.
        P: (N, N) covariance, updated in place.
        x: (N,) kernel vector x(s) of eq (10).
        d: (6,) displacement.
        K_l: (6,) diagonal gain.
        forgetting: lambda.
        trace_cap: upper bound of trace(P) (anti wind-up).
    """
    Px = P @ x
    denominator = forgetting + float(x @ Px)
    # P(s) x^T = P(s_-1) x^T / (lambda + x P(s_-1) x^T): the gain of eq (25).
    gain = Px / denominator
    P -= np.outer(gain, Px)
    if forgetting != 1.0:
        P /= forgetting
    trace = float(np.trace(P))
    if trace > trace_cap:
        P *= trace_cap / trace
    W += np.outer(gain, d * K_l)


def lag_step(value, rate, u, dsigma, alpha_z, alpha_beta) -> None:
    """One tick of the transformation system's lag, in place (eqs 1-2).

    value'' = alpha_z beta_z (u - value) - alpha_z value' in scaled time
    sigma (unit DC gain), semi-implicit Euler over dsigma.  The filtered
    regressor phi = H[x] and the applied forcing psi = H[x^T W] of the
    augmented error both take it; arrays of any shape, ``u`` broadcast.
    """
    rate += dsigma * (alpha_beta * (u - value) - alpha_z * rate)
    value += dsigma * rate


def learner_healthy(W, P) -> bool:
    """The divergence guard of one update: the weights finite, and P finite
    with a positive diagonal (necessary for the positive definiteness eq
    (26) keeps in exact arithmetic; a full test would cost N^3 per tick).
    Finite inputs can still overflow here (gamma or K_l near their bounds,
    or P losing definiteness to round-off)."""
    if not np.all(np.isfinite(W)) or not np.all(np.isfinite(P)):
        return False
    return bool(np.all(np.diagonal(P) > 0.0))


def envelope_distance_sq(x, W, W_origin, g_p, g_p_origin, alpha_beta) -> float:
    """Squared distance [m^2] between two policies' rest positions at phase s.

    At rest eq (1) with eq (8) settles to p = g_p + x(s)^T W_p / (alpha_z
    beta_z) (the equilibrium :meth:`CartesianDmp.end_pose` takes at s_end):
    this is the distance between that point of the policy (W, g_p) and of
    (W_origin, g_p_origin), the difference of the weights taken first
    (no cancellation between two large forcings).

    Args:
        x: x(s) (N,) of the running CDMP (the unfiltered kernel vector).
        W, W_origin: (N, 6) forcing weights [W_p W_o]; W_p gives the position.
        g_p, g_p_origin: (3,) position goals.
        alpha_beta: alpha_z beta_z.
    """
    # All six columns: one subtraction and one product of contiguous arrays
    # are cheaper at 1 kHz than slicing W_p out first.
    offset = (x @ (W - W_origin))[:3] / alpha_beta + (g_p - g_p_origin)
    return float(offset @ offset)


def leaves_envelope(
    x, W, W_before, W_origin, g_p, g_p_origin, alpha_beta, envelope_m
) -> bool:
    """The envelope guard of one update (beyond the paper).

    True when the update W_before -> W puts the policy's rest position at
    the current phase farther than ``envelope_m`` from the original
    policy's (:func:`envelope_distance_sq`) *and* farther than it was
    before the update: a policy that is already outside (a refit at a
    direction change can end there) may still learn its way back.  A
    non-finite distance is outside.  ``envelope_m`` = inf switches it off.
    """
    if envelope_m == math.inf:
        return False
    after = envelope_distance_sq(x, W, W_origin, g_p, g_p_origin, alpha_beta)
    if after <= envelope_m * envelope_m:
        return False
    before = envelope_distance_sq(x, W_before, W_origin, g_p, g_p_origin, alpha_beta)
    return not after <= before


class RlsCore:
    """The learner's state and its per-tick update, without Drake.

    Shared by :class:`RlsLearner` and the fused
    :class:`~kinrefine.systems.refinement_stack.RefinementStack`, so both run
    the same arithmetic.  The state is one flat vector: [weights (the layout
    of :meth:`CartesianDmp.weights_vector`) | P (N x N, row-major) | active
    direction | dirty | resynchronisation count | last phase | phi (N) |
    dphi/dsigma (N) | psi (6) | dpsi/dsigma (6)].  psi, the applied forcing
    through the transformation dynamics, is used by ``regressor="augmented"``
    only (it stays 0 otherwise).

    Args:
        dmp: the policy to refine (its weights are the initial state).
        params: :class:`RlsParams`.
        time_step: update period [s].
    """

    def __init__(self, dmp: CartesianDmp, params: RlsParams, time_step: float):
        if not (math.isfinite(time_step) and time_step > 0.0):
            raise ValueError(
                f"time_step must be a positive period [s], got {time_step!r}"
            )
        self.dmp = dmp
        self.params = params
        self.time_step = float(time_step)
        n = dmp.num_kernels
        self.n = n
        self.num_weights = 2 * (7 * n + 7)
        self._trace_cap = n * params.gamma
        self._augmented = params.regressor == "augmented"
        self._filtered = params.regressor in ("filtered", "augmented")
        self._alpha_z = dmp.gains.alpha_z
        self._alpha_beta = dmp.gains.alpha_z * dmp.gains.beta_z
        self.P_slice = slice(self.num_weights, self.num_weights + n * n)
        self.direction_index = self.num_weights + n * n
        self.dirty_index = self.direction_index + 1
        self.count_index = self.direction_index + 2
        self._phase_index = self.count_index + 1
        self._phi = slice(self._phase_index + 1, self._phase_index + 1 + n)
        self._phi_rate = slice(self._phi.stop, self._phi.stop + n)
        self._psi = slice(self._phi_rate.stop, self._phi_rate.stop + 6)
        self._psi_rate = slice(self._psi.stop, self._psi.stop + 6)
        self.size = self._psi_rate.stop
        # The original policy, the centre of the envelope guard: per CDMP
        # (keyed by its offset in the weights vector) its W and g_p.
        self._envelope = (
            math.inf if params.envelope_m is None else float(params.envelope_m)
        )
        origin = dmp.weights_vector()
        self._origin = {
            offset: (
                origin[offset : offset + 6 * n].reshape(n, 6),
                origin[offset + 7 * n : offset + 7 * n + 3],
            )
            for offset in (0, 7 * n + 7)
        }
        # Displacement per unit of forcing: 1 / (alpha_z beta_z (1,1,1,2,2,2)).
        self._displacement_per_forcing = 1.0 / (self._alpha_beta * ROTATION_FACTOR)

    def initial_state(self) -> np.ndarray:
        return np.concatenate(
            (
                self.dmp.weights_vector(),
                (self.params.gamma * np.eye(self.n)).ravel(),
                [1.0, 0.0, 0.0, 1.0],
                np.zeros(2 * self.n + 12),
            )
        )

    def P_trace(self, state) -> float:
        return float(np.trace(state[self.P_slice].reshape(self.n, self.n)))

    def refined_policy(self, state) -> CartesianDmp:
        """The refined policy in ``state``, both CDMPs on one path.

        The CDMP that ran last is authoritative; if it learned since the last
        resynchronisation, the other one is refitted to it here.
        """
        dmp = self.dmp.with_weights(state[: self.num_weights])
        if state[self.dirty_index] != 0.0:
            dmp = dmp.resynchronised(int(state[self.direction_index]))
        return dmp

    def _filter_regressor(self, state, x, speed):
        """Propagate the filtered regressor phi (see the module docstring).

        phi is alpha_z beta_z times the sensitivity dp/dW of the pose to the
        weights: eqs (1)-(2) driven by x(s) instead of f, integrated over the
        tick's scaled time dsigma = |nu| dt / tau (semi-implicit Euler;
        dsigma sqrt(alpha_z beta_z) ~ 1e-2 per tick, far inside its
        stability range).  In steady state phi = x(s).
        """
        dsigma = speed * self.time_step / self.dmp.tau
        phi = state[self._phi]
        lag_step(phi, state[self._phi_rate], x, dsigma, self._alpha_z, self._alpha_beta)
        return phi.copy()

    def _augmented_error(self, state, x, phi, speed, W, d):
        """Monopoli's augmented error eps (module docstring), after phi.

        Propagates psi, the forcing x(s)^T W this tick's CDMP step applies
        (W: the weights before this tick's update), through the same
        dynamics as phi, and returns d + (psi - phi^T W) / (alpha_z beta_z
        (1, 1, 1, 2, 2, 2)): the displacement had W acted since the reset.
        """
        dsigma = speed * self.time_step / self.dmp.tau
        forcing = x @ W
        psi = state[self._psi]
        lag_step(
            psi, state[self._psi_rate], forcing, dsigma, self._alpha_z, self._alpha_beta
        )
        return d + (psi - phi @ W) * self._displacement_per_forcing

    def update(self, state, nu, direction, kernel_vector, displacement, K_l) -> bool:
        """One tick, in place on ``state``.

        Args:
            state: the flat learner state (see the class docstring).
            nu: the commanded scaling the CDMP receives this tick.
            direction: +1 / -1, the CDMP that is running this tick.
            kernel_vector: callable returning x(s) (N,) of the running CDMP;
                called only when the learner needs it.
            displacement: callable returning d (6,); called only when needed.
            K_l: (6,) diagonal gain.

        Returns:
            True when this tick's update was refused by the divergence guard
            (:func:`learner_healthy`) or the envelope guard
            (:func:`leaves_envelope`): the weights and P are left as they
            were before it, the last good policy.
        """
        active = state[self.direction_index]
        if nu != 0.0 and math.isfinite(nu):
            coming = 1.0 if nu > 0.0 else -1.0
        else:
            coming = direction
        n = self.n
        P = state[self.P_slice].reshape(n, n)
        if coming != active:
            # Sign change of nu: the other CDMP takes over.  Refit it to the
            # path that was just refined, then reset P (text after eq 26).
            if state[self.dirty_index] != 0.0:
                resynchronised = self.dmp.with_weights(
                    state[: self.num_weights]
                ).resynchronised(int(active))
                state[: self.num_weights] = resynchronised.weights_vector()
                state[self.count_index] += 1.0
                state[self.dirty_index] = 0.0
            P[:] = self.params.gamma * np.eye(n)
            # The new CDMP's weights have not acted on the pose yet.
            state[self._phi] = 0.0
            state[self._phi_rate] = 0.0
            state[self._psi] = 0.0
            state[self._psi_rate] = 0.0
            state[self.direction_index] = coming
            # This tick's kernel vector belongs to the CDMP that just stopped.
            return False
        if nu == 0.0 or not math.isfinite(nu):
            return False
        d = displacement()
        x = kernel_vector()
        # sum(x) = s (eq 10): the phase, which stops at the ends of the path.
        phase = float(x.sum())
        moved = phase != state[self._phase_index]
        state[self._phase_index] = phase
        if not (moved or self.params.learn_while_stopped):
            return False
        size = 7 * n + 7
        offset = 0 if active > 0.0 else size
        W = state[offset : offset + 6 * n].reshape(n, 6)
        kernel = x
        if self._filtered:
            x = self._filter_regressor(state, kernel, abs(nu))
            if self._augmented:
                d = self._augmented_error(state, kernel, x, abs(nu), W, d)
        if not (np.all(np.isfinite(d)) and np.all(np.isfinite(x))):
            return False
        if not np.any(K_l * d):
            return False
        W_before, P_before = W.copy(), P.copy()
        rls_step(W, P, x, d, K_l, self.params.forgetting, self._trace_cap)
        W_origin, g_p_origin = self._origin[offset]
        if not learner_healthy(W, P) or leaves_envelope(
            kernel,
            W,
            W_before,
            W_origin,
            state[offset + 7 * n : offset + 7 * n + 3],
            g_p_origin,
            self._alpha_beta,
            self._envelope,
        ):
            W[:] = W_before
            P[:] = P_before
            return True
        state[self.dirty_index] = 1.0
        return False


_NO_GAIN = np.zeros(6)


class LearnerGain:
    """K_l of a learning system: a numeric parameter, or an input port.

    By default K_l is a numeric parameter of the system's context: a pass
    plan changes it between passes (the velocity pass sets it to 0) without
    rebuilding anything.  With ``gain_input=True`` the system also declares
    an input port ``K_l`` (6, the diagonal), for a gain set by another
    system while the simulation runs, such as the
    :class:`~kinrefine.systems.gain_scheduler.GainScheduler` (beyond the
    paper): while that port is connected it replaces the parameter; a value
    that is not 6 finite non-negative numbers learns nothing that tick (K_l
    = 0), so a fault upstream cannot reach the weights.
    """

    def _declare_gain(self, K_l, gain_input: bool) -> None:
        self._K_l_parameter = self.DeclareNumericParameter(BasicVector(np.asarray(K_l)))
        self._K_l_port = self.DeclareVectorInputPort("K_l", 6) if gain_input else None

    def SetGain(self, context, K_l) -> None:
        """Set the K_l parameter in ``context`` (the velocity pass sets it to 0).

        While the ``K_l`` input port is connected, the port's value is used
        instead.
        """
        K_l = RlsParams(K_l=tuple(K_l)).K_l  # validates
        context.get_mutable_numeric_parameter(self._K_l_parameter).set_value(K_l)

    def GetGain(self, context) -> np.ndarray:
        """The K_l parameter in ``context``."""
        return context.get_numeric_parameter(self._K_l_parameter).value().copy()

    def CurrentGain(self, context) -> np.ndarray:
        """The K_l this tick uses: the ``K_l`` input if declared and
        connected (0 if it is not 6 finite non-negative numbers), else the
        parameter."""
        port = self._K_l_port
        if port is not None and port.HasValue(context):
            K_l = port.Eval(context)
            if np.all(np.isfinite(K_l)) and not np.any(K_l < 0.0):
                return K_l
            return _NO_GAIN
        return context.get_numeric_parameter(self._K_l_parameter).value()


class RlsLearner(LearnerGain, LeafSystem):
    """Refines a CDMP's weights while the operator guides the robot.

    The learner's state holds the weights of both CDMPs (the layout of
    :meth:`CartesianDmp.weights_vector`) and the covariance P; its ``weights``
    output feeds the ``weights`` input of the
    :class:`~kinrefine.systems.cdmp_system.BidirectionalCdmp`.

    .. pydrake_system::

        name: RlsLearner
        input_ports:
        - kernel_vector
        - direction
        - nu
        - d
        - K_l (gain_input only)
        output_ports:
        - weights
        - P_trace
        - resynchronisations
        - fault

    Ports:
        kernel_vector: x(s) (N,) of the running CDMP (from the CDMP system).
        direction: +1 / -1, the CDMP that is running (from the CDMP system).
        nu: the commanded scaling the CDMP receives this tick (1,); its sign
            change triggers the reset and the resynchronisation.
        d: displacement (6,), eq (21), (22) or (24), [position; rotation].
        weights: both CDMPs' parameters (2 (7 N + 7),).
        P_trace: trace(P) (1,), for monitoring the adaptation gain.
        resynchronisations: how many times a CDMP was refitted (1,).
        fault: 1.0 if the last tick's update was refused by the divergence
            guard (:func:`learner_healthy`) or the envelope guard
            (:func:`leaves_envelope`): the weights are the last good ones;
            else 0.0 (1,).

    Args:
        dmp: the policy to refine (its weights are the initial state).
        params: :class:`RlsParams`.
        time_step: update period [s]; the same as the CDMP's.
        gain_input: also declare the ``K_l`` input port (:class:`LearnerGain`),
            declared last.
    """

    def __init__(
        self,
        dmp: CartesianDmp,
        params: RlsParams,
        time_step: float = 1e-3,
        *,
        gain_input: bool = False,
    ):
        super().__init__()
        self._core = RlsCore(dmp, params, time_step)
        core = self._core
        n = dmp.num_kernels
        # State: the learner's (RlsCore), then the fault flag.
        self.DeclareDiscreteState(np.append(core.initial_state(), 0.0))
        self._x_port = self.DeclareVectorInputPort("kernel_vector", n)
        self._direction_port = self.DeclareVectorInputPort("direction", 1)
        self._nu_port = self.DeclareVectorInputPort("nu", 1)
        self._d_port = self.DeclareVectorInputPort("d", 6)
        # K_l lives in the context so that a pass plan can change it between
        # passes (the velocity pass sets it to 0) without rebuilding anything.
        self._declare_gain(params.K_l, gain_input)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self._update
        )
        state_only = {self.xd_ticket()}
        self.DeclareVectorOutputPort(
            "weights",
            core.num_weights,
            lambda context, output: output.SetFromVector(
                context.get_discrete_state_vector().value()[: core.num_weights]
            ),
            prerequisites_of_calc=state_only,
        )
        self.DeclareVectorOutputPort(
            "P_trace",
            1,
            lambda context, output: output.SetAtIndex(
                0, core.P_trace(context.get_discrete_state_vector().value())
            ),
            prerequisites_of_calc=state_only,
        )
        self.DeclareVectorOutputPort(
            "resynchronisations",
            1,
            lambda context, output: output.SetAtIndex(
                0, context.get_discrete_state_vector().value()[core.count_index]
            ),
            prerequisites_of_calc=state_only,
        )
        self.DeclareVectorOutputPort(
            "fault",
            1,
            lambda context, output: output.SetAtIndex(
                0, context.get_discrete_state_vector().value()[core.size]
            ),
            prerequisites_of_calc=state_only,
        )

    @property
    def params(self) -> RlsParams:
        return self._core.params

    def refined_policy(self, context) -> CartesianDmp:
        """The refined policy in ``context`` (:meth:`RlsCore.refined_policy`)."""
        return self._core.refined_policy(context.get_discrete_state_vector().value())

    def _update(self, context, discrete_state):
        state = discrete_state.get_mutable_vector().get_mutable_value()
        core = self._core
        state[core.size] = core.update(
            state[: core.size],
            float(self._nu_port.Eval(context)[0]),
            float(self._direction_port.Eval(context)[0]),
            lambda: self._x_port.Eval(context),
            lambda: self._d_port.Eval(context),
            self.CurrentGain(context),
        )
