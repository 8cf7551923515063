"""Bidirectional, speed-scaled Cartesian dynamic movement primitive (Section II).

A :class:`CartesianDmp` holds two CDMPs of one path: the *forward* one, fitted
to the demonstration pi_d(t), and the *reverse* one, fitted to the
time-reversed demonstration pi_r(t) = pi_d(tau - t).  The sign of the commanded
speed scaling nu selects which one is integrated; at every sign change the
state is mapped from one to the other by eqs (12)-(15).

Equations implemented (numbers are the paper's):

* transformation systems, eqs (1)-(4): position p and unit quaternion q with
  the auxiliary variables z = tau p' / nu and eta = tau omega / nu;
* phase, eq (5): tau s' = -nu alpha_s s;
* forcing terms, eqs (8)-(10): f = x(s) W with x(s) from
  :mod:`kinrefine.systems.kernels`, W = [W_p W_o] in R^(N x 6);
* speed profile, eq (11), on the normalised kernels (docs/method.md, slip 2): the
  applied scaling is nu = nu_cmd * nu_profile(s), and w_nu = 1 gives
  nu_profile = 1 exactly;
* direction switch, eqs (12)-(15), with the *phase* constant (docs/method.md,
  slip 1): s_bar = exp(-alpha_s) / s, z_bar = -z, eta_bar = -eta and
  nu_bar = |nu|.

Decisions where the paper is silent (see also the package README):

* **State layout.** One flat float vector (see :class:`StateIndex`) holds the
  active CDMP's state, the direction and the kinematics of the last step, so
  a discrete Drake system can expose every output as a slice of its state
  (no algebraic loop through the phase controller, which reads the velocity
  and writes nu).
* **Integration.** The applied scaling nu = |nu_cmd| nu_profile(s_k) is held
  over each step (zero-order hold), so the phase is integrated exactly and
  the transformation systems by classical Runge-Kutta 4, q renormalised
  after the step.  The error at dt = 1 ms is far below the 1e-4 m
  path-deviation budget at nu = 2, which an Euler step (error about
  dt omega_n |p|, about 1 mm) would not meet.
* **Ends of the path.** The phase stops at the end of the path,
  s = exp(-alpha_s) (t = tau).  There the forcing term keeps the value the
  fit gave it at the demonstrated end, so the CDMP converges to the
  demonstrated end pose and holds it, however long nu stays positive (a
  phase left to decay to 0 lets the forcing term fade and the pose drift by
  the fit residual, 0.4 mm on the bundled demonstration).  A switch at the
  end maps s = exp(-alpha_s) to s_bar = 1, the start of the other CDMP: the
  same pose.  The same holds at the start, through the reverse CDMP.
* **nu = 0** holds the state exactly: no integration is done.
* **Quaternion input.** Demonstration quaternions whose norm differs from 1
  by more than ``UNIT_QUATERNION_TOLERANCE`` are rejected (that is not a
  rounding error but a wrong column or a different representation); smaller
  deviations are normalised silently, and sign flips (double cover) are made
  continuous before fitting.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import lsq_linear

from kinrefine.models.quaternions import (
    make_sign_continuous,
    quat_conjugate_array,
    quat_exp,
    quat_exp_array,
    quat_log,
    quat_log_array,
    quat_log_relative,
    quat_multiply,
    quat_multiply_array,
    rotation_angle_between,
)
from kinrefine.models.validation import (
    as_array,
    check_strictly_increasing,
    finite,
    positive_finite,
)
from kinrefine.systems.kernels import PhaseKernels

UNIT_QUATERNION_TOLERANCE = 1e-2
"""Largest | |q| - 1 | accepted in a demonstration before it is rejected."""

MIN_SAMPLES_PER_KERNEL = 2
"""A fit needs at least this many demonstration samples per kernel."""

SETTLING_HORIZON = 2.0
"""How long, in tau, :meth:`CartesianDmp.resynchronised` samples a path to
find its rest pose (the transformation system's time constant is
tau / sqrt(alpha_z beta_z) = tau / 24 at the default gains: 2 tau is 24
time constants past the end of the phase)."""

SETTLED_POSITION_M = 1e-4
SETTLED_ANGLE_RAD = 1e-3
"""A path whose pose at tau is within these of its rest pose has settled
for :meth:`CartesianDmp.resynchronised` (a tenth of the issue's 1 mm and
0.5 deg consistency budget; a fitted, unrefined policy is within 70 um at
N = 30)."""

SETTLING_BLEND = 0.1
"""The fraction of tau over which an unsettled path is blended into its
rest pose before a resynchronisation."""

STEP_LIMIT = 1.0
"""Largest |lambda| h a step of :meth:`CartesianDmp.step` may take, with h =
nu dt nu_profile / tau the step in scaled time and |lambda| the fastest
rate of the transformation system (:func:`transformation_rate`).  RK4 is
stable on the negative real axis up to 2.785, but at 2.4 (the bundled
policy at dt = 0.5 s) a rollout ends 3 m from its goal; at 1 its
amplification 0.375 is within 2 % of exp(-1)."""

CONTROL_TIME_STEP = 1e-3
"""The 1 kHz step at which a policy must integrate stably at nu = 1."""

MAX_ROLLOUT_STEPS = 1_000_000
"""Most steps a rollout takes (the states alone are 272 MB)."""

TAU_RANGE_S = (1e-3, 1e5)
"""A policy's duration tau [s] must lie in this range."""

ALPHA_S_MAX = 50.0
"""Largest phase decay alpha_s: the end phase exp(-alpha_s) stays far
from underflow (exp(-50) = 2e-22)."""

ENVELOPE_M = 100.0
"""A policy's positions, and its forcing terms as static displacements
(|f| / (alpha_z beta_z)), must lie within this of the origin [m]."""

POLICY_QUATERNION_TOLERANCE = 1e-6
"""Largest | |q| - 1 | of a policy's goal and start orientations."""

END_ZONE = SETTLING_BLEND
"""Fraction of the running CDMP's path, at its start and before its end,
where :meth:`CartesianDmp.nominal_rates` is zero (see that method).  It must
cover :data:`SETTLING_BLEND`: the settling onto a refined end pose lies
there, and it is not the path's direction.  A rest-to-rest segment covers
little of its length in that time (a minimum-jerk one 0.86 % in its last
tenth), so a frame held there misses little of the path's turning."""


@dataclass(frozen=True)
class DmpGains:
    """Transformation-system and phase gains (Ude et al., ICRA 2014 defaults).

    Attributes:
        alpha_z: damping gain of eqs (1) and (3) [-].
        beta_z: stiffness gain of eqs (1) and (3) [-]; alpha_z / 4 makes the
            second-order system critically damped.
        alpha_s: phase decay of eq (5) [-]; the phase falls from 1 to
            exp(-alpha_s) over the duration tau.
    """

    alpha_z: float = 48.0
    beta_z: float = 12.0
    alpha_s: float = 2.0

    def __post_init__(self):
        for name in ("alpha_z", "beta_z", "alpha_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
            if value <= 0.0:
                raise ValueError(f"{name} must be positive, got {value!r}")
            object.__setattr__(self, name, float(value))

    @property
    def phase_at_end(self) -> float:
        """exp(-alpha_s): the phase at t = tau, and s * s_bar at a switch."""
        return math.exp(-self.alpha_s)


@dataclass(frozen=True)
class DirectionalDmp:
    """The learned quantities of one CDMP (forward or reverse).

    Attributes:
        W: (N, 6) forcing weights, columns 0-2 position (W_p), 3-5
            orientation (W_o), eqs (8)-(9).
        w_nu: (N,) speed-profile weights on the normalised kernels, eq (11).
        g_p: (3,) goal position [m].
        g_o: (4,) goal orientation, unit quaternion (w, x, y, z).
        p0: (3,) start position [m].
        q0: (4,) start orientation, unit quaternion.
        z0: (3,) start value of z = tau p' [m].
        eta0: (3,) start value of eta = tau omega [rad].
    """

    W: np.ndarray
    w_nu: np.ndarray
    g_p: np.ndarray
    g_o: np.ndarray
    p0: np.ndarray
    q0: np.ndarray
    z0: np.ndarray
    eta0: np.ndarray

    def __post_init__(self):
        for name in ("W", "w_nu", "g_p", "g_o", "p0", "q0", "z0", "eta0"):
            value = np.array(getattr(self, name), dtype=float)
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        self._derive()

    def _derive(self):
        """Quantities derived once here, not in the 1 kHz step: the kernels'
        weights with the profile and the normaliser as extra columns (one
        matmul yields forcing, profile and sum), and the goal as floats."""
        stacked = np.hstack(
            (self.W, self.w_nu[:, None], np.ones((self.w_nu.shape[0], 1)))
        )
        object.__setattr__(self, "_stacked_weights", stacked)
        object.__setattr__(self, "_goal", (*self.g_p.tolist(), *self.g_o.tolist()))
        constant = bool(np.all(self.w_nu == self.w_nu[0]))
        object.__setattr__(self, "_profile_constant", constant)


class StateIndex:
    """Slices of the flat CDMP state vector (size :data:`STATE_SIZE`).

    ``p`` position, ``z`` scaled linear velocity, ``q`` orientation, ``eta``
    scaled angular velocity, ``s`` phase (all of the *active* CDMP);
    ``direction`` +1 forward, -1 reverse; ``speed`` |nu_cmd| of the last step;
    ``w``, ``v`` angular and linear velocity [rad/s, m/s]; ``alpha``, ``a``
    angular and linear acceleration [rad/s^2, m/s^2], all in the world frame,
    as produced by the last step.  ``V`` = [w; v] and ``A`` = [alpha; a] follow
    Drake's spatial-vector order.  ``z_sigma`` and ``eta_sigma`` are dz/dsigma
    and deta/dsigma for the scaled time sigma = nu t / tau: with ``z`` and
    ``eta`` they describe the path's geometry at the current phase
    independently of nu, so they stay defined while nu = 0 (see
    :meth:`CartesianDmp.nominal_rates`).
    """

    p: slice = slice(0, 3)
    z: slice = slice(3, 6)
    q: slice = slice(6, 10)
    eta: slice = slice(10, 13)
    s: int = 13
    direction: int = 14
    speed: int = 15
    w: slice = slice(16, 19)
    v: slice = slice(19, 22)
    alpha: slice = slice(22, 25)
    a: slice = slice(25, 28)
    V: slice = slice(16, 22)
    A: slice = slice(22, 28)
    z_sigma: slice = slice(28, 31)
    eta_sigma: slice = slice(31, 34)


IDX = StateIndex()
STATE_SIZE = 34


@dataclass(frozen=True)
class CdmpRollout:
    """A sampled trajectory of a :class:`CartesianDmp`.

    All arrays have K rows, one per sample at times ``t``.  ``s`` is the phase
    of the active CDMP, ``progress`` the position along the path as the
    fraction of the demonstration's duration (0 start, 1 end; beyond 1 while
    converging after the end), ``direction`` +1 forward / -1 reverse, ``nu``
    the commanded scaling used for the step that *ends* at each sample (0 at
    the first).  ``w``/``v`` and ``alpha``/``a`` are angular/linear velocity
    and acceleration in the world frame.
    """

    t: np.ndarray
    s: np.ndarray
    progress: np.ndarray
    direction: np.ndarray
    nu: np.ndarray
    p: np.ndarray
    q: np.ndarray
    v: np.ndarray
    w: np.ndarray
    a: np.ndarray
    alpha: np.ndarray


@dataclass(frozen=True)
class CartesianDmp:
    """A bidirectional, speed-scaled CDMP: a forward and a reverse CDMP of one path.

    Build one with :meth:`fit`; run it with :meth:`rollout`, or step it with
    :meth:`initial_state` and :meth:`step` (what the Drake system does).

    Attributes:
        tau: duration of the demonstration [s].
        gains: the transformation and phase gains.
        kernels: the N phase kernels shared by both CDMPs.
        forward: the CDMP of the demonstration.
        reverse: the CDMP of the time-reversed demonstration.
    """

    tau: float
    gains: DmpGains
    kernels: PhaseKernels
    forward: DirectionalDmp
    reverse: DirectionalDmp

    def __post_init__(self):
        if not (math.isfinite(self.tau) and self.tau > 0.0):
            raise ValueError(f"tau must be a positive duration, got {self.tau!r}")
        object.__setattr__(self, "_neg_h", -self.kernels.h)
        # The phase at END_ZONE after the start and END_ZONE before the end.
        object.__setattr__(
            self, "_end_zone_phase", math.exp(-self.gains.alpha_s * END_ZONE)
        )
        object.__setattr__(
            self,
            "_end_zone_end_phase",
            math.exp(-self.gains.alpha_s * (1.0 - END_ZONE)),
        )

    # ------------------------------------------------------------------ fit
    @classmethod
    def fit(
        cls,
        t,
        p,
        q,
        num_kernels: int = 30,
        *,
        alpha_z: float = 48.0,
        beta_z: float | None = None,
        alpha_s: float = 2.0,
    ) -> CartesianDmp:
        """Learn both CDMPs from one demonstration, eqs (1)-(10).

        Args:
            t: (K,) sample times [s], strictly increasing.
            p: (K, 3) positions [m].
            q: (K, 4) unit quaternions (w, x, y, z); sign flips are allowed.
            num_kernels: N, the number of kernels per degree of freedom.
            alpha_z, beta_z, alpha_s: gains; beta_z defaults to alpha_z / 4.

        Returns:
            The fitted policy, with nu_profile = 1.
        """
        gains = DmpGains(
            alpha_z=alpha_z,
            beta_z=alpha_z / 4.0 if beta_z is None else beta_z,
            alpha_s=alpha_s,
        )
        t, p, q = validate_demonstration(t, p, q, num_kernels)
        kernels = PhaseKernels.evenly_in_time(num_kernels, gains.alpha_s)
        t0 = t - t[0]
        tau = float(t0[-1])
        forward = _fit_direction(t0, p, q, tau, gains, kernels)
        # pi_r(t) = pi_d(tau - t): reverse the samples, mirror the time axis.
        reverse = _fit_direction(
            (tau - t0)[::-1], p[::-1], q[::-1], tau, gains, kernels
        )
        return cls(
            tau=tau, gains=gains, kernels=kernels, forward=forward, reverse=reverse
        )

    @property
    def num_kernels(self) -> int:
        return self.kernels.num_kernels

    def directional(self, direction: float) -> DirectionalDmp:
        """The forward CDMP for direction > 0, else the reverse one."""
        return self.forward if direction > 0 else self.reverse

    # ------------------------------------------------------- state and step
    def initial_state(self, direction: int = 1) -> np.ndarray:
        """State at the start of the forward (or the reverse) CDMP, at rest.

        The pose is where the path starts: where the other CDMP comes to
        rest (:meth:`end_pose`), as in :meth:`path_samples` and
        :meth:`resynchronised`.  For a fitted policy that is its ``p0``,
        ``q0`` (the fit's end constraint puts the other CDMP's rest on the
        demonstration's start); a learner refines the start pose through
        the other CDMP's end (rls_learner, "End pose") and never touches
        ``p0``, so a refined policy starts where the refinement put its
        start, not where the demonstration did.
        """
        dmp = self.directional(direction)
        x = np.zeros(STATE_SIZE)
        x[IDX.p], x[IDX.q] = self.end_pose(-direction)
        x[IDX.z] = dmp.z0
        x[IDX.eta] = dmp.eta0
        x[IDX.s] = 1.0
        x[IDX.direction] = 1.0 if direction > 0 else -1.0
        forcing = (self.kernels.forcing_vector(1.0) @ dmp.W).tolist()
        az = self.gains.alpha_z
        rates = _transformation_accelerations(
            x[0:13].tolist(), forcing, dmp._goal, az, az * self.gains.beta_z
        )
        x[IDX.z_sigma] = rates[0:3]
        x[IDX.eta_sigma] = rates[3:6]
        return x

    def nominal_rates(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The spatial velocity and acceleration the path has at nu = 1.

        Returns (V, A) = ([w; v], [alpha; a]) in the world frame, in the
        direction of motion of the active CDMP, as if the commanded scaling
        were 1 and the profile 1: v = z / tau, a = z_sigma / tau^2, and the
        same for the rotation.  They describe the path's geometry at the
        current phase and stay defined while nu = 0, when the actual
        velocity vanishes: what a Frenet-Serret frame of the path needs.
        Zero within :data:`END_ZONE` of either end of the running CDMP's
        path: in its first END_ZONE and in its last, up to and at the end.
        """
        s = x[IDX.s]
        if s <= self._end_zone_end_phase or s >= self._end_zone_phase:
            # Before the end of the path, what moves is the settling onto the
            # end pose (resynchronised() blends it into the last
            # SETTLING_BLEND of the path; while a learner refines the end
            # pose, its creep too); in the first END_ZONE of a CDMP that has
            # just taken over at an end, it is the same settling reversed, or
            # the transient from the other CDMP's unsettled state.  Neither
            # is the path's direction: a refined end pose 15 mm to the side
            # turns the settling's velocity by 104 deg, sideways and back
            # (tests/test_frenet_serret.py), and a tangent held from it turns
            # the operator's pull back into a push forward, at the end of the
            # path where the phase has stopped for good.  Zero rates let a
            # Frenet-Serret frame hold the arrival tangent.  A rest-to-rest
            # path hardly moves there anyway (END_ZONE).
            return np.zeros(6), np.zeros(6)
        tau = self.tau
        V = np.concatenate((x[IDX.eta], x[IDX.z])) / tau
        A = np.concatenate((x[IDX.eta_sigma], x[IDX.z_sigma])) / (tau * tau)
        return V, A

    def progress(self, s: float, direction: float) -> float:
        """Position along the path, t / tau of the forward CDMP, from a phase."""
        t_over_tau = -math.log(s) / self.gains.alpha_s
        return t_over_tau if direction > 0 else 1.0 - t_over_tau

    def switch_direction(self, x: np.ndarray) -> np.ndarray:
        """Eqs (12)-(14): map the state onto the other CDMP (nu changed sign)."""
        y = x.copy()
        y[IDX.s] = min(1.0, self.gains.phase_at_end / x[IDX.s])
        y[IDX.z] = -x[IDX.z]
        y[IDX.eta] = -x[IDX.eta]
        y[IDX.direction] = -x[IDX.direction]
        return y

    def step(self, x: np.ndarray, nu: float, dt: float, dmps=None) -> np.ndarray:
        """Advance the state by dt with the commanded scaling nu held constant.

        The applied scaling nu = |nu_cmd| nu_profile(s_k) is held over the
        step (a zero-order hold, as for the command itself).  The phase then
        has the exact solution s(t) = s_k exp(-nu alpha_s (t - t_k) / tau), so
        the forcing terms at the Runge-Kutta stage times are known before the
        step and all kernels are evaluated in two vectorised calls; the
        transformation systems, eqs (1)-(4), are integrated by classical RK4.

        Args:
            x: state vector (see :class:`StateIndex`).
            nu: commanded speed scaling; its sign selects the CDMP, eq (15).
            dt: step [s].
            dmps: optional (forward, reverse) :class:`DirectionalDmp` pair to
                use instead of this policy's own (weights changed at run time
                by a learner).

        Returns:
            The new state vector.
        """
        if dmps is None:
            dmps = (self.forward, self.reverse)
        if nu == 0.0:
            # Eq (5) with nu = 0: nothing evolves.  Skipping the integration
            # keeps the pose bit-exact (no renormalisation round-off).
            y = x.copy()
            y[IDX.speed] = 0.0
            y[IDX.V] = 0.0
            y[IDX.A] = 0.0
            return y
        if (nu > 0.0) != (x[IDX.direction] > 0.0):
            x = self.switch_direction(x)
        dmp = dmps[0] if x[IDX.direction] > 0.0 else dmps[1]
        speed = abs(nu)
        c = self.kernels.c
        neg_h = self._neg_h
        alpha_s = self.gains.alpha_s
        tau = self.tau
        s0 = float(x[IDX.s])
        stacked = dmp._stacked_weights

        if dmp._profile_constant:
            rate = speed * float(dmp.w_nu[0]) / tau
            phases = self._phases(s0, rate, dt)
            psi = np.exp(neg_h * (phases[:, None] - c) ** 2)
            sums = psi @ stacked
            rate1, rate1_dot = rate, 0.0
        else:
            psi0 = np.exp(neg_h * (s0 - c) ** 2)
            sums0 = psi0 @ stacked
            rate = speed * float(sums0[6] / sums0[7]) / tau
            phases = self._phases(s0, rate, dt)
            psi = np.exp(neg_h * (phases[1:, None] - c) ** 2)
            sums = np.vstack((sums0, psi @ stacked))
            # Profile and its slope (eq 11) at the new phase: the rate of the
            # next step and d(rate)/dt = rate' for the acceleration output.
            s1 = phases[2]
            profile1 = float(sums[2, 6] / sums[2, 7])
            rate1 = speed * profile1 / tau
            dpsi1 = (2.0 * (s1 - c) * neg_h) * psi[1]
            slope = (float(dpsi1 @ dmp.w_nu) - profile1 * float(dpsi1.sum())) / float(
                sums[2, 7]
            )
            rate1_dot = speed / tau * slope * (-rate1 * alpha_s * s1)
        # Eqs (8)-(10): f = s [Psi W] / sum Psi at start, middle and end.
        forcing = (sums[:, :6] * (phases / sums[:, 7])[:, None]).tolist()

        goal = dmp._goal
        az = self.gains.alpha_z
        ab = az * self.gains.beta_z
        y0 = x[0:13].tolist()
        h = dt * rate
        half = 0.5 * h
        k1 = _transformation_rates(y0, forcing[0], goal, az, ab)
        k2 = _transformation_rates(
            [a + half * b for a, b in zip(y0, k1)], forcing[1], goal, az, ab
        )
        k3 = _transformation_rates(
            [a + half * b for a, b in zip(y0, k2)], forcing[1], goal, az, ab
        )
        k4 = _transformation_rates(
            [a + h * b for a, b in zip(y0, k3)], forcing[2], goal, az, ab
        )
        sixth = h / 6.0
        y1 = [
            a + sixth * (b1 + 2.0 * (b2 + b3) + b4)
            for a, b1, b2, b3, b4 in zip(y0, k1, k2, k3, k4)
        ]
        qw, qx, qy, qz = y1[6:10]
        norm_squared = qw * qw + qx * qx + qy * qy + qz * qz
        # A quaternion that collapsed to 0 gives NaN (which the systems hold
        # and flag) instead of a ZeroDivisionError.
        inv_norm = 1.0 / math.sqrt(norm_squared) if norm_squared > 0.0 else math.nan
        y1[6:10] = (qw * inv_norm, qx * inv_norm, qy * inv_norm, qz * inv_norm)

        y = np.empty(STATE_SIZE)
        y[0:13] = y1
        y[IDX.s] = phases[2]
        y[IDX.direction] = x[IDX.direction]
        y[IDX.speed] = speed
        # Velocities p' = rate z, omega = rate eta; accelerations
        # p'' = rate^2 z_sigma + rate' z (z_sigma: z' per unit of rate).
        z = y[IDX.z]
        eta = y[IDX.eta]
        y[IDX.v] = rate1 * z
        y[IDX.w] = rate1 * eta
        accel = _transformation_accelerations(y1, forcing[2], goal, az, ab)
        rate1_sq = rate1 * rate1
        y[IDX.a] = [rate1_sq * accel[i] for i in range(3)]
        y[IDX.alpha] = [rate1_sq * accel[i] for i in range(3, 6)]
        y[IDX.z_sigma] = accel[0:3]
        y[IDX.eta_sigma] = accel[3:6]
        if rate1_dot != 0.0:
            y[IDX.a] += rate1_dot * z
            y[IDX.alpha] += rate1_dot * eta
        return y

    def max_step_nu(self, dt: float) -> float:
        """The largest |nu| a step of ``dt`` integrates within
        :data:`STEP_LIMIT` (the fastest speed profile of both CDMPs)."""
        profile = max(
            float(np.max(self.forward.w_nu)), float(np.max(self.reverse.w_nu))
        )
        return max_step_nu(self.gains, self.tau, dt, profile)

    def check_step(self, dt: float, nu: float, name: str = "dt") -> None:
        """ValueError naming ``name`` unless a step of ``dt`` at ``nu`` is
        within :data:`STEP_LIMIT`: nu dt nu_profile |lambda| / tau <= 1."""
        limit = self.max_step_nu(dt)
        if not abs(nu) <= limit:
            largest_dt = dt * limit / abs(nu)
            raise ValueError(
                f"{name} = {dt:g} s at |nu| = {abs(nu):g} is an unstable CDMP step "
                f"(nu dt nu_profile |lambda| / tau = {STEP_LIMIT * abs(nu) / limit:.3g}"
                f" > {STEP_LIMIT:g} for tau = {self.tau:g} s); take dt <= "
                f"{largest_dt:.3g} s or |nu| <= {limit:.3g}"
            )

    def check_rollout(self, dt: float, nu: float, duration: float) -> int:
        """The number of steps of a rollout of ``duration`` at ``dt``, after
        checking that it is at most :data:`MAX_ROLLOUT_STEPS` and that a step
        at ``nu`` (the largest |nu| of the schedule) is stable; ValueError
        naming dt, duration or nu otherwise.  Nothing is allocated before."""
        dt = positive_finite("dt", dt)
        duration = positive_finite("duration", duration)
        num_steps = round(duration / dt)
        if num_steps < 1:
            raise ValueError(
                f"duration ({duration} s) must be at least one step dt ({dt} s)"
            )
        if num_steps > MAX_ROLLOUT_STEPS:
            raise ValueError(
                f"duration {duration:g} s at dt {dt:g} s is {num_steps} steps; a "
                f"rollout takes at most {MAX_ROLLOUT_STEPS} (shorten it or raise dt)"
            )
        self.check_step(dt, finite("nu", nu))
        return num_steps

    def _phases(self, s0, rate, dt):
        """Exact phase of eq (5) at the start, middle and end of a step.

        The phase stops at the end of the path, exp(-alpha_s): there the
        CDMP converges to the demonstrated end pose and holds it.
        """
        decay = math.exp(-0.5 * rate * self.gains.alpha_s * dt)
        end = self.gains.phase_at_end
        return np.array((s0, max(s0 * decay, end), max(s0 * decay * decay, end)))

    # -------------------------------------------------------------- rollout
    def rollout(
        self,
        dt: float,
        nu: float | Callable[[float], float] = 1.0,
        duration: float | None = None,
    ) -> CdmpRollout:
        """Integrate from the start of the path with a commanded nu profile.

        Args:
            dt: integration and sampling step [s], positive.
            nu: commanded speed scaling, a number or a callable of time [s];
                the value at t_k is held over the step from t_k to t_k + dt.
            duration: how long to integrate [s].  Defaults to tau / |nu| for a
                constant nonzero nu; required when nu is a callable or zero.

        Returns:
            The sampled trajectory, starting with the initial state at t = 0.
        """
        dt = positive_finite("dt", dt)
        if callable(nu):
            nu_of_t = nu
            if duration is None:
                raise ValueError("duration is required when nu is a callable of time")
        else:
            nu_const = finite("nu", nu)
            nu_of_t = None
            if duration is None:
                if nu_const == 0.0:
                    raise ValueError("duration is required when nu is 0")
                duration = self.tau / abs(nu_const)
        num_steps = self.check_rollout(
            dt, 0.0 if nu_of_t is not None else nu_const, duration
        )
        nu_limit = self.max_step_nu(dt)
        states = np.empty((num_steps + 1, STATE_SIZE))
        nus = np.zeros(num_steps + 1)
        x = self.initial_state()
        states[0] = x
        for k in range(num_steps):
            t_k = k * dt
            nu_k = nu_const if nu_of_t is None else finite(f"nu({t_k})", nu_of_t(t_k))
            if abs(nu_k) > nu_limit:
                self.check_step(dt, nu_k, f"dt (nu({t_k:g}) = {nu_k:g})")
            x = self.step(x, nu_k, dt)
            states[k + 1] = x
            nus[k + 1] = nu_k
        return self._rollout_from_states(np.arange(num_steps + 1) * dt, states, nus)

    def _rollout_from_states(self, t, states, nus) -> CdmpRollout:
        direction = states[:, IDX.direction]
        s = states[:, IDX.s]
        t_over_tau = -np.log(s) / self.gains.alpha_s
        progress = np.where(direction > 0, t_over_tau, 1.0 - t_over_tau)
        return CdmpRollout(
            t=t,
            s=s,
            progress=progress,
            direction=direction.astype(int),
            nu=nus,
            p=states[:, IDX.p],
            q=states[:, IDX.q],
            v=states[:, IDX.v],
            w=states[:, IDX.w],
            a=states[:, IDX.a],
            alpha=states[:, IDX.alpha],
        )

    # ------------------------------------------- keeping both CDMPs one path
    def end_pose(self, direction: int) -> tuple[np.ndarray, np.ndarray]:
        """Where one CDMP comes to rest: the equilibrium at the end of its path.

        The phase stops at s_end = exp(-alpha_s), so eqs (1) and (3) settle
        where alpha_z beta_z (g_p - p) + f_p(s_end) = 0 and
        alpha_z beta_z 2 log(g_o * conj(q)) + f_o(s_end) = 0:
        p = g_p + f_p / (alpha_z beta_z), q = exp(f_o / (2 alpha_z beta_z)) * g_o.
        A fit puts it exactly on the goal (f(s_end) = 0); learning at the end
        of the path moves it, which is how the end pose is refined.
        """
        dmp = self.directional(direction)
        ab = self.gains.alpha_z * self.gains.beta_z
        f_end = self.kernels.forcing_vector(self.gains.phase_at_end) @ dmp.W
        p = dmp.g_p + f_end[:3] / ab
        q = quat_multiply(quat_exp(f_end[3:] / (2.0 * ab)), dmp.g_o)
        return p, q / np.linalg.norm(q)

    def path_samples(
        self, direction: int, num_samples: int = 1001, duration_factor: float = 1.0
    ):
        """The path of one CDMP alone, sampled at nu = 1 from its start.

        It starts at rest where the other CDMP comes to rest
        (:meth:`end_pose`): the pose the robot is in when the operator turns
        round at that end.  The speed profile is left out (w_nu = 1): this is
        the path's geometry in that CDMP's own time, t in [0, tau], where the
        phase reaches the end of the path.  ``duration_factor`` > 1 samples
        on past tau, while the CDMP settles onto its end pose: a refined
        end pose is reached later than tau (the transformation system lags).

        Returns:
            (t, p, q): (K,), (K, 3), (K, 4).
        """
        dmp = replace(self.directional(direction), w_nu=np.ones(self.num_kernels))
        pair = (dmp, dmp)
        dt = duration_factor * self.tau / (num_samples - 1)
        x = self.initial_state(direction)  # at the other CDMP's rest
        x[IDX.z] = 0.0
        x[IDX.eta] = 0.0
        p = np.empty((num_samples, 3))
        q = np.empty((num_samples, 4))
        p[0], q[0] = x[IDX.p], x[IDX.q]
        nu = 1.0 if direction > 0 else -1.0
        for k in range(1, num_samples):
            x = self.step(x, nu, dt, pair)
            p[k], q[k] = x[IDX.p], x[IDX.q]
        return np.arange(num_samples) * dt, p, q

    def resynchronised(self, source: int, num_samples: int = 1001) -> CartesianDmp:
        """Refit the other CDMP to the time-reversed path of CDMP ``source``.

        A learner changes the weights of the CDMP that is running.  The other
        one must then describe the same refined path, or the operator,
        turning round, would follow the old one (docs/method.md, "two CDMPs, one
        path").  Its forcing terms are refitted, exactly as :meth:`fit` fits
        a demonstration (eqs 1-10, end constraint included), to the source's
        own path reversed in time: there are no phase errors in that data, so
        the regression reproduces the path to the fit error (about 10 um at
        N = 30).  Its speed-profile weights are kept.

        **Settling after tau.**  Learning at the end of the path moves the
        source's end pose (the equilibrium at s_end, :meth:`end_pose`), and
        the transformation system reaches it only after tau, when the phase
        has stopped: the source's path goes on for a tail of millimetres that
        no phase covers, and a CDMP fitted to the first tau of it would start
        the other way round millimetres from where the source comes to rest.
        So the source is sampled until it has settled (2 tau), and if its
        pose at tau is further than :data:`SETTLED_POSITION_M` or
        :data:`SETTLED_ANGLE_RAD` from its rest pose, the last
        :data:`SETTLING_BLEND` of the path is blended smoothly into the rest
        pose (:func:`_settling_blend`) and *both* CDMPs are refitted to that
        path, the source forward and the other reversed, each keeping its
        speed profile.  The blend brings forward the end pose the learner
        taught, which the lag would reach only after tau; the timing along
        the path (progress) is unchanged, so an operator's correspondence
        between progress and pose is kept.

        Args:
            source: +1 to refit the reverse CDMP from the forward one, -1 for
                the other way round.
            num_samples: samples of the path over tau (default 1001, 5 ms
                for tau = 5 s; RK4 at that step is exact to about 1e-9).
        """
        tau = self.tau
        factor = SETTLING_HORIZON
        t, p, q = self.path_samples(
            source, int(factor * (num_samples - 1)) + 1, duration_factor=factor
        )
        p_rest, q_rest = p[-1], q[-1]
        keep = np.arange(num_samples)
        t, p, q = t[keep], p[keep], q[keep]
        unsettled = (
            np.linalg.norm(p[-1] - p_rest) > SETTLED_POSITION_M
            or rotation_angle_between(q[-1:], q_rest[None])[0] > SETTLED_ANGLE_RAD
        )
        if unsettled:
            p, q = _settling_blend(t, p, q, p_rest, q_rest, SETTLING_BLEND * tau)
        t_reversed = (tau - t)[::-1]
        fitted = _fit_direction(
            t_reversed, p[::-1], q[::-1], tau, self.gains, self.kernels
        )
        fitted = replace(fitted, w_nu=self.directional(-source).w_nu)
        pair = {-source: fitted}
        if unsettled:
            own = _fit_direction(t, p, q, tau, self.gains, self.kernels)
            pair[source] = replace(own, w_nu=self.directional(source).w_nu)
        return replace(
            self,
            forward=pair.get(1, self.forward),
            reverse=pair.get(-1, self.reverse),
        )

    def with_speed_profile(
        self, progress, nu, min_nu: float = 0.05, ridge: float = 1e-6
    ) -> CartesianDmp:
        """Regress the speed-profile weights w_nu of eq (11) from samples.

        The velocity-profile pass samples, along the path, the scaling nu the
        operator imposed; the replay at nu_cmd = 1 then moves at nu(s).  Both
        CDMPs get the profile on their own phases (forward s = exp(-alpha_s
        progress), reverse s_bar = exp(-alpha_s (1 - progress))), so eq (15),
        nu_bar(s_bar) = |nu(s)|, holds at every point.

        Args:
            progress: (K,) positions along the path in [0, 1].
            nu: (K,) scaling applied there, |nu_cmd| nu_profile_old(s): the
                speed relative to the demonstration.
            min_nu: samples slower than this are dropped (a pause is not a
                speed), and no weight goes below it, so the profile never
                reaches 0 (which would stop a replay for good).
            ridge: pulls the weights of kernels without samples toward 1 (the
                demonstrated speed) instead of leaving them undetermined.
        """
        progress = np.asarray(progress, dtype=float)
        nu = np.abs(np.asarray(nu, dtype=float))
        if progress.shape != nu.shape or progress.ndim != 1:
            raise ValueError(
                f"progress and nu must be 1-D arrays of one length, got "
                f"{progress.shape} and {nu.shape}"
            )
        keep = np.isfinite(progress) & np.isfinite(nu) & (nu >= min_nu)
        if np.count_nonzero(keep) < self.num_kernels:
            raise ValueError(
                f"nu: {np.count_nonzero(keep)} samples at nu >= {min_nu} are too few "
                f"for {self.num_kernels} kernels"
            )
        progress = np.clip(progress[keep], 0.0, 1.0)
        nu = nu[keep]
        alpha_s = self.gains.alpha_s
        fitted = []
        n = self.num_kernels
        weight = math.sqrt(ridge * progress.shape[0])
        for phase in (np.exp(-alpha_s * progress), np.exp(-alpha_s * (1.0 - progress))):
            # Ridge toward 1, and every weight at least min_nu: nu_profile is
            # a convex combination of the weights, so it stays >= min_nu
            # everywhere.  Unbounded, the last kernel (where the operator
            # slows into the end) regressed to -0.37, the profile crossed 0
            # short of the end, and the replay stalled there for good.
            A = np.vstack((self.kernels.profile_matrix(phase), weight * np.eye(n)))
            b = np.concatenate((nu, weight * np.ones(n)))
            fitted.append(lsq_linear(A, b, bounds=(min_nu, np.inf)).x)
        return replace(
            self,
            forward=replace(self.forward, w_nu=fitted[0]),
            reverse=replace(self.reverse, w_nu=fitted[1]),
        )

    def speed_profile(self, progress) -> np.ndarray:
        """nu_profile of the forward CDMP at positions along the path."""
        s = np.exp(-self.gains.alpha_s * np.asarray(progress, dtype=float))
        return self.kernels.profile_matrix(s) @ self.forward.w_nu

    # ------------------------------------------------------ weights vector
    def weights_vector(self) -> np.ndarray:
        """The run-time-changeable parameters of both CDMPs as one vector.

        Layout, for each of (forward, reverse) in turn: W (N x 6, row-major),
        w_nu (N), g_p (3), g_o (4).  Size 2 (7 N + 7).
        """
        return np.concatenate(
            [_pack_directional(self.forward), _pack_directional(self.reverse)]
        )

    def unpack_weights(self, vector) -> tuple[DirectionalDmp, DirectionalDmp]:
        """Inverse of :meth:`weights_vector`: the (forward, reverse) pair.

        Validates the size only: callers that take vectors from outside
        check finiteness (the Drake system keeps its last finite weights).
        """
        vector = np.asarray(vector, dtype=float)
        n = self.num_kernels
        size = 7 * n + 7
        if vector.shape != (2 * size,):
            raise ValueError(
                f"weights vector must have shape ({2 * size},) for N = {n}, "
                f"got {vector.shape}"
            )
        return (
            unpack_directional(vector[:size], n, self.forward),
            unpack_directional(vector[size:], n, self.reverse),
        )

    def with_weights(self, vector) -> CartesianDmp:
        """A copy of this policy with the parameters of :meth:`weights_vector`."""
        forward, reverse = self.unpack_weights(vector)
        if not (np.all(np.isfinite(forward.W)) and np.all(np.isfinite(reverse.W))):
            raise ValueError("weights must be finite")
        return replace(self, forward=forward, reverse=reverse)


def _pack_directional(dmp: DirectionalDmp) -> np.ndarray:
    return np.concatenate([dmp.W.ravel(), dmp.w_nu, dmp.g_p, dmp.g_o])


def unpack_directional(v, n, template: DirectionalDmp) -> DirectionalDmp:
    """A DirectionalDmp with the packed parameters ``v`` (7 N + 7 values).

    Runs every control tick while a learner changes the weights, so it builds
    the object directly from one copy of ``v`` instead of re-validating
    each field through the constructor; the start pose comes from
    ``template`` unchanged.
    """
    values = np.array(v, dtype=float)
    values.setflags(write=False)
    dmp = object.__new__(DirectionalDmp)
    fields_ = {
        "W": values[: 6 * n].reshape(n, 6),
        "w_nu": values[6 * n : 7 * n],
        "g_p": values[7 * n : 7 * n + 3],
        "g_o": values[7 * n + 3 : 7 * n + 7],
        "p0": template.p0,
        "q0": template.q0,
        "z0": template.z0,
        "eta0": template.eta0,
    }
    for name, value in fields_.items():
        object.__setattr__(dmp, name, value)
    dmp._derive()
    return dmp


class StepWeights:
    """What :meth:`CartesianDmp.step` reads of one CDMP, from a packed vector.

    A learner changes W at every tick; building a :class:`DirectionalDmp`
    from its vector each time costs more than the step.  This holds the
    same derived quantities (``_stacked_weights``, ``_goal``,
    ``_profile_constant``, ``w_nu``) built in one pass from the 7 N + 7
    values of one half of :meth:`CartesianDmp.weights_vector`.
    """

    __slots__ = ("_goal", "_profile_constant", "_stacked_weights", "w_nu")

    def __init__(self, v, n: int):
        stacked = np.empty((n, 8))
        stacked[:, :6] = v[: 6 * n].reshape(n, 6)
        stacked[:, 6] = v[6 * n : 7 * n]
        stacked[:, 7] = 1.0
        self._stacked_weights = stacked
        self.w_nu = stacked[:, 6]
        self._goal = tuple(v[7 * n : 7 * n + 7].tolist())
        self._profile_constant = bool(self.w_nu.min() == self.w_nu.max())


def _rotvec_to_goal(q, goal):
    """2 log(g_o * conj(q)) of eq (3), the short way (eq 6), on plain floats."""
    rx, ry, rz = quat_log_relative(goal, q)
    return 2.0 * rx, 2.0 * ry, 2.0 * rz


def _transformation_rates(y, f, goal, alpha_z, alpha_beta):
    """Eqs (1)-(4) per unit of rate nu / tau, on plain floats.

    Returns d(p, z, q, eta)/d(sigma) for the scaled time sigma = nu t / tau,
    with y = (p, z, q, eta) as 13 floats, the forcing f = (f_p, f_o) as 6
    floats and goal = (g_p, g_o) as 7.  Written without numpy: on 3- and
    4-vectors numpy's per-call overhead is larger than the arithmetic.
    """
    px, py, pz, zx, zy, zz, qw, qx, qy, qz, ex, ey, ez = y
    ox, oy, oz = _rotvec_to_goal((qw, qx, qy, qz), goal[3:])
    return [
        zx,
        zy,
        zz,
        alpha_beta * (goal[0] - px) - alpha_z * zx + f[0],
        alpha_beta * (goal[1] - py) - alpha_z * zy + f[1],
        alpha_beta * (goal[2] - pz) - alpha_z * zz + f[2],
        # Eq (4): q' = 1/2 (0, eta) * q, angular velocity in the world frame.
        0.5 * (-ex * qx - ey * qy - ez * qz),
        0.5 * (ex * qw + ey * qz - ez * qy),
        0.5 * (-ex * qz + ey * qw + ez * qx),
        0.5 * (ex * qy - ey * qx + ez * qw),
        alpha_beta * ox - alpha_z * ex + f[3],
        alpha_beta * oy - alpha_z * ey + f[4],
        alpha_beta * oz - alpha_z * ez + f[5],
    ]


def _transformation_accelerations(y, f, goal, alpha_z, alpha_beta):
    """The z and eta rows of :func:`_transformation_rates` alone (6 floats)."""
    px, py, pz, zx, zy, zz = y[0:6]
    ex, ey, ez = y[10:13]
    ox, oy, oz = _rotvec_to_goal(y[6:10], goal[3:])
    return (
        alpha_beta * (goal[0] - px) - alpha_z * zx + f[0],
        alpha_beta * (goal[1] - py) - alpha_z * zy + f[1],
        alpha_beta * (goal[2] - pz) - alpha_z * zz + f[2],
        alpha_beta * ox - alpha_z * ex + f[3],
        alpha_beta * oy - alpha_z * ey + f[4],
        alpha_beta * oz - alpha_z * ez + f[5],
    )


# --------------------------------------------------------------- fitting
def _settling_blend(t, p, q, p_rest, q_rest, length):
    """Blend the last ``length`` seconds of a path into its rest pose.

    p_b = p + b (p_rest - p) and q_b = slerp(q, q_rest, b), with b the C1
    smooth step from 0 at t_end - length to 1 at t_end: the blended path
    arrives at the rest pose at t_end with zero velocity (b' = 0 there, and
    b = 1 cancels the path's own lagging velocity).
    """
    u = np.clip((t - (t[-1] - length)) / length, 0.0, 1.0)
    b = u * u * (3.0 - 2.0 * u)
    p_blend = p + b[:, None] * (p_rest - p)
    q = make_sign_continuous(q)
    # slerp(q, q_rest, b) = exp(b log(q_rest * conj(q))) * q, row by row.
    relative = quat_multiply_array(q_rest, quat_conjugate_array(q))
    relative *= np.where(relative[:, :1] < 0.0, -1.0, 1.0)
    step = quat_exp_array(b[:, None] * quat_log_array(relative))
    q_blend = quat_multiply_array(step, q)
    return p_blend, q_blend / np.linalg.norm(q_blend, axis=1, keepdims=True)


def _fit_direction(t0, p, q, tau, gains: DmpGains, kernels: PhaseKernels):
    """Batch regression of the forcing terms of one CDMP on its kernel matrix.

    Inverting eqs (1)-(4) with nu = 1 along the demonstration gives the
    forcing-term targets

        f_p = tau^2 p'' - alpha_z (beta_z (g_p - p) - tau p'),
        f_o = tau^2 omega' - alpha_z (beta_z 2 log(g_o * q_bar) - tau omega),

    and W solves x(s_k) W = [f_p f_o]_k in the least-squares sense.
    """
    v = np.gradient(p, t0, axis=0, edge_order=2)
    a = np.gradient(v, t0, axis=0, edge_order=2)
    omega = _angular_velocity(t0, q)
    omega_dot = np.gradient(omega, t0, axis=0, edge_order=2)
    g_p = p[-1]
    g_o = q[-1]
    az, bz = gains.alpha_z, gains.beta_z
    f_p = tau**2 * a - az * (bz * (g_p - p) - tau * v)
    rotvec_to_goal = 2.0 * quat_log_array(
        quat_multiply_array(g_o, quat_conjugate_array(q))
    )
    f_o = tau**2 * omega_dot - az * (bz * rotvec_to_goal - tau * omega)
    s = np.exp(-gains.alpha_s * t0 / tau)
    W = _fit_forcing_weights(
        kernels.forcing_matrix(s),
        np.hstack((f_p, f_o)),
        kernels.forcing_matrix(np.array([gains.phase_at_end]))[0],
    )
    return DirectionalDmp(
        W=W,
        w_nu=np.ones(kernels.num_kernels),
        g_p=g_p,
        g_o=g_o,
        p0=p[0],
        q0=q[0],
        z0=tau * v[0],
        eta0=tau * omega[0],
    )


def _fit_forcing_weights(X, F, x_end):
    """Least-squares W of X W = F subject to x_end W = 0.

    The constraint makes the forcing term vanish at the end of the path,
    where the phase stops (see the module docstring), so the CDMP's
    equilibrium there is exactly its goal (g_p, g_o): the policy ends at rest
    on the demonstrated end pose instead of on the fit residual at the last
    sample (1.9 mm on the bundled demonstration without the constraint).
    Solved in the null space of x_end: W = Z V with Z an orthonormal basis of
    {w : x_end w = 0} from a complete QR factorisation.
    """
    Q, _ = np.linalg.qr(x_end[:, None], mode="complete")
    Z = Q[:, 1:]
    V, *_ = np.linalg.lstsq(X @ Z, F, rcond=None)
    return Z @ V


def _angular_velocity(t, q):
    """World-frame angular velocity of a sign-continuous quaternion sequence.

    omega = 2 log(q_next * conj(q_prev)) / (t_next - t_prev): central
    differences inside, one-sided at the ends (q(t + h) = exp(omega h / 2) q).
    """
    omega = np.empty((q.shape[0], 3))
    inner = 2.0 * quat_log_array(
        quat_multiply_array(q[2:], quat_conjugate_array(q[:-2]))
    )
    omega[1:-1] = inner / (t[2:] - t[:-2])[:, None]
    omega[0] = (
        2.0
        * quat_log(quat_multiply_array(q[1], quat_conjugate_array(q[0])))
        / (t[1] - t[0])
    )
    omega[-1] = (
        2.0
        * quat_log(quat_multiply_array(q[-1], quat_conjugate_array(q[-2])))
        / (t[-1] - t[-2])
    )
    return omega


# ------------------------------------------------------------ validation
def transformation_rate(gains: DmpGains) -> float:
    """Largest |lambda| of eqs (1)-(4) per unit of scaled time: the roots of
    lambda^2 + alpha_z lambda + alpha_z beta_z = 0 (24 at the defaults)."""
    az, ab = gains.alpha_z, gains.alpha_z * gains.beta_z
    discriminant = az * az - 4.0 * ab
    if not math.isfinite(discriminant):
        return math.inf
    if discriminant >= 0.0:
        return 0.5 * (az + math.sqrt(discriminant))
    return math.sqrt(ab)


def max_step_nu(gains: DmpGains, tau: float, dt: float, profile: float = 1.0):
    """The largest |nu| at which a step of ``dt`` of a CDMP of duration
    ``tau`` with these gains and speed profile is within :data:`STEP_LIMIT`
    (0 when the rate overflows)."""
    rate = transformation_rate(gains) * profile
    if not math.isfinite(rate):
        return 0.0
    return STEP_LIMIT * tau / (dt * rate)


def check_gains(gains: DmpGains) -> None:
    """ValueError unless alpha_s is at most :data:`ALPHA_S_MAX`."""
    if gains.alpha_s > ALPHA_S_MAX:
        raise ValueError(
            f"gains.alpha_s must be at most {ALPHA_S_MAX:g}, got {gains.alpha_s!r}"
        )


def check_policy(dmp: CartesianDmp, time_step: float = CONTROL_TIME_STEP) -> None:
    """Raise ValueError, naming the field and the range, unless ``dmp`` is a
    policy that can run: tau in :data:`TAU_RANGE_S`, finite values within
    :data:`ENVELOPE_M`, unit goal and start quaternions, speed-profile
    weights all positive (nu_profile is their convex combination, so nu >
    0 everywhere) and a stable step at ``time_step`` and nu = 1."""
    low, high = TAU_RANGE_S
    if not low <= dmp.tau <= high:
        raise ValueError(f"tau must be in [{low:g}, {high:g}] s, got {dmp.tau!r}")
    check_gains(dmp.gains)
    ab = dmp.gains.alpha_z * dmp.gains.beta_z
    for side in ("forward", "reverse"):
        one = getattr(dmp, side)
        for name in ("W", "w_nu", "g_p", "g_o", "p0", "q0", "z0", "eta0"):
            as_array(f"{side}.{name}", getattr(one, name), getattr(one, name).shape)
        reach = {
            "g_p": (np.max(np.abs(one.g_p)), "", "m"),
            "p0": (np.max(np.abs(one.p0)), "", "m"),
            "W": (
                np.max(np.abs(one.W), initial=0.0) / ab,
                " as a static displacement |W| / (alpha_z beta_z)",
                "m",
            ),
            "z0": (np.max(np.abs(one.z0)) / dmp.tau, " / tau (a start speed)", "m/s"),
        }
        for name, (value, what, unit) in reach.items():
            if not value <= ENVELOPE_M:
                raise ValueError(
                    f"{side}.{name}{what} must be within {ENVELOPE_M:g} {unit}, "
                    f"got {value:.3g}"
                )
        for name in ("g_o", "q0"):
            norm = float(np.linalg.norm(getattr(one, name)))
            if not abs(norm - 1.0) <= POLICY_QUATERNION_TOLERANCE:
                raise ValueError(
                    f"{side}.{name} must be a unit quaternion (|q| = 1 within "
                    f"{POLICY_QUATERNION_TOLERANCE:g}), got |q| = {norm!r}"
                )
        if not np.min(one.w_nu) > 0.0:
            raise ValueError(
                f"{side}.w_nu must all be positive (the speed profile nu > 0), "
                f"got min {np.min(one.w_nu)!r}"
            )
    dmp.check_step(time_step, 1.0)


def validate_demonstration(t, p, q, num_kernels: int):
    """Check a demonstration; return (t, p, q) as float arrays, q cleaned.

    Raises:
        ValueError: naming the argument and the expected form.
    """
    if (
        isinstance(num_kernels, bool)
        or int(num_kernels) != num_kernels
        or num_kernels < 2
    ):
        raise ValueError(
            f"num_kernels must be an integer of at least 2, got {num_kernels!r}"
        )
    t = as_array("t", t, (None,))
    k = t.shape[0]
    p = as_array("p", p, (k, 3))
    q = as_array("q", q, (k, 4))
    needed = max(MIN_SAMPLES_PER_KERNEL * int(num_kernels), 5)
    if k < needed:
        raise ValueError(
            f"t, p, q: {k} samples are too few for num_kernels={num_kernels}; "
            f"at least {needed} are needed ({MIN_SAMPLES_PER_KERNEL} per kernel)"
        )
    check_strictly_increasing("t", t)
    return t, p, unit_quaternions("q", q)


def unit_quaternions(name, q) -> np.ndarray:
    """Rows of (K, 4) normalised and made sign-continuous.

    Raises:
        ValueError: naming ``name`` and the worst row, when a norm differs
            from 1 by more than :data:`UNIT_QUATERNION_TOLERANCE` (a wrong
            column or another representation, not rounding).
    """
    norms = np.linalg.norm(q, axis=1)
    worst = int(np.argmax(np.abs(norms - 1.0)))
    if abs(norms[worst] - 1.0) > UNIT_QUATERNION_TOLERANCE:
        raise ValueError(
            f"{name} must hold unit quaternions (w, x, y, z); "
            f"row {worst} has norm {norms[worst]:.6g} "
            f"(accepted: 1 +/- {UNIT_QUATERNION_TOLERANCE})"
        )
    return make_sign_continuous(q / norms[:, None])
