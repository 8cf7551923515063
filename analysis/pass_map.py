"""The pass-to-pass map of the learner: the method as iterative learning.

One pass (the operator guides the robot from the start of the path to its
end at a constant nu and presses there a while, P reset to gamma I at its
start, text after eq 26)
maps the position weights W_j (N x 3) of the forward CDMP to W_{j+1}.  With
the operator a linear spring K_h to the intended path T and a fixed phase
profile, every tick is affine in W, so the pass is

    W_{j+1} = M W_j + b,

and the method converges from pass to pass iff the spectral radius of M is
below 1 (a lifted, iterative-learning view of eqs 25-26).

The reduced model, per tick k at the phase s_k of the constant-nu profile:

* the desired position is p_d = p_0 + (psi - psi_0) / (alpha_z beta_z):
  p_0 the initial policy's path (the CDMP's RK4 rollout), psi = H[x(s)^T W]
  the forcing's share through the transformation system (eqs 1-2), stepped
  by :func:`~kinrefine.systems.rls_learner.lag_step`, the learner's own
  discretisation of that lag, and psi_0 the same for the initial weights;
* the displacement is linear in the error e = T - p_d: quasi-statically the
  tool settles where the operator's spring and the robot's impedance
  balance, so d (eq 21) = (K_r + K_h)^-1 K_h e, d'' (eq 24) its part normal
  to t_p, and with the stiff robot of variant (b) d' (eq 22) = the spring
  force normal to t_p (K_l of :func:`~kinrefine.systems.rls_learner.
  wrench_gain` against K_h); the projections are those of
  :mod:`kinrefine.systems.displacements`, t_p the initial policy's tangent;
* the regressor is x(s) (eq 25 as written), phi = H[x] ("filtered") or phi
  with the augmented error ("augmented"), as in :class:`~kinrefine.systems.
  rls_learner.RlsCore`; the gain P r / (lambda + r^T P r) comes from
  :func:`~kinrefine.systems.rls_learner.rls_step`.

P, the regressor and the gains do not depend on W, so the sensitivity of
the pass to W_j is propagated as 3 N + 1 columns (the last one affine) in
one sweep of the ticks, for several kappa at once.  The orientation weights
are left out (their loop has the same lag, the factor 2 of
:func:`~kinrefine.systems.rls_learner.displacement_gain` cancelling eq 3's);
the operator's push along the path, which sets nu, enters b, not M.  The
results and the check against the point diagram: docs/experiments/
stability_passes.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kinrefine.diagrams.point_scenario import (
    FS_MIN_SPEED,
)
from kinrefine.systems.cdmp import IDX, CartesianDmp, StepWeights
from kinrefine.systems.displacements import normal_plane_displacement
from kinrefine.systems.rls_learner import (
    REGRESSORS,
    RlsCore,
    RlsParams,
    displacement_gain,
    lag_step,
    rls_step,
    wrench_gain,
)

PASS_DISPLACEMENTS = ("d", "d_prime", "d_double_prime")
"""The displacements of eqs (21), (22) and (24)."""


@dataclass(frozen=True)
class PassModel:
    """The reduced pass (module docstring).

    Attributes:
        regressor: one of :data:`~kinrefine.systems.rls_learner.REGRESSORS`.
        displacement: one of :data:`PASS_DISPLACEMENTS`.
        nu: the constant speed scaling of the pass, > 0 (0.75: the point
            diagram's operator at 0.15 of the path per second, tau = 5 s).
        gamma: P = gamma I at the start of the pass, > 0.
        forgetting: lambda in (0, 1].
        operator_stiffness: K_h of the spring to the intended path [N/m].
        robot_stiffness: (tangent, normal) stiffness of the compliant robot
            that d and d'' displace [N/m] (variant a's Panda: 3000, 500);
            d' has the stiff robot of variant (b).
        end_dwell: seconds the pass goes on at the end of the path, the phase
            stopped there and the learner on (learn_while_stopped), while
            the operator presses (the point scenario's ``end_dwell_s``).
        time_step: the learner's tick [s].
    """

    regressor: str = "kernel"
    displacement: str = "d"
    nu: float = 0.75
    gamma: float = 1.0
    forgetting: float = 1.0
    operator_stiffness: float = 800.0
    robot_stiffness: tuple = (3000.0, 500.0)
    end_dwell: float = 3.0
    time_step: float = 1e-3

    def __post_init__(self):
        if self.regressor not in REGRESSORS:
            raise ValueError(
                f"regressor must be one of {', '.join(REGRESSORS)}, "
                f"got {self.regressor!r}"
            )
        if self.displacement not in PASS_DISPLACEMENTS:
            raise ValueError(
                f"displacement must be one of {', '.join(PASS_DISPLACEMENTS)}, "
                f"got {self.displacement!r}"
            )
        for name in ("nu", "gamma", "operator_stiffness", "time_step"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)) or (
                value <= 0.0
            ):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if not (math.isfinite(self.end_dwell) and self.end_dwell >= 0.0):
            raise ValueError(f"end_dwell must be >= 0 [s], got {self.end_dwell!r}")
        if not 0.0 < self.forgetting <= 1.0:
            raise ValueError(f"forgetting must be in (0, 1], got {self.forgetting!r}")
        if len(self.robot_stiffness) != 2 or min(self.robot_stiffness) <= 0.0:
            raise ValueError(
                "robot_stiffness must be (tangent, normal) positive stiffnesses "
                f"[N/m], got {self.robot_stiffness!r}"
            )

    def gain_per_kappa(self, dmp: CartesianDmp) -> float:
        """The position K_l at kappa = 1 (K_l is isotropic in position)."""
        if self.displacement == "d_prime":
            k_h = self.operator_stiffness
            return float(wrench_gain(dmp.gains, 1.0, k_h, k_h)[0])
        return float(displacement_gain(dmp.gains, 1.0)[0])


_UNIT_ERRORS = [np.concatenate((e, np.zeros(3))) for e in np.eye(3)]


def displacement_matrix(model: PassModel, t_p) -> np.ndarray:
    """D with d = D e for the error e = T - p_d (3 x 3, module docstring)."""
    k_h = model.operator_stiffness
    zero = np.zeros(3)
    # The part normal to t_p of each unit error, by eq (24)'s projection.
    normal = np.column_stack(
        [normal_plane_displacement(e, t_p, zero)[:3] for e in _UNIT_ERRORS]
    )
    if model.displacement == "d_prime":
        return k_h * normal
    k_t, k_n = model.robot_stiffness
    c_t, c_n = k_h / (k_t + k_h), k_h / (k_n + k_h)
    # (K_r + K_h)^-1 K_h in the world: c_n on the normal plane, c_t along t_p.
    tangential = np.eye(3) - normal
    compliance = c_n * normal + c_t * tangential
    if model.displacement == "d":
        return compliance
    return normal @ compliance


@dataclass
class PassProfile:
    """What a pass sees that does not depend on W or kappa.

    Attributes (K ticks): ``phase`` (K,), ``progress`` (K,), ``x`` (K, N)
    kernel vectors of eq (10), ``regressor`` (K, N) the learner's
    regressor, ``response`` (K, N) H[x] at t_k (the path moves by response
    W / (alpha_z beta_z) for a W held over the pass), ``gain`` (K, N) the
    RLS gain of eq (25), ``D`` (K, 3, 3), ``intended`` (K, 3) T,
    ``error_free`` (K, 3) T - p_free, ``dsigma`` the scaled time of a tick.
    """

    phase: np.ndarray
    progress: np.ndarray
    x: np.ndarray
    regressor: np.ndarray
    response: np.ndarray
    gain: np.ndarray
    D: np.ndarray
    intended: np.ndarray
    error_free: np.ndarray
    dsigma: float


def position_weights(dmp: CartesianDmp) -> np.ndarray:
    """The forward CDMP's position forcing weights (N, 3)."""
    n = dmp.num_kernels
    return dmp.weights_vector()[: 6 * n].reshape(n, 6)[:, :3].copy()


def with_position_weights(dmp: CartesianDmp, W) -> CartesianDmp:
    """``dmp`` with the forward CDMP's position forcing weights ``W`` (N, 3)."""
    vector = dmp.weights_vector().copy()
    n = dmp.num_kernels
    vector[: 6 * n].reshape(n, 6)[:, :3] = W
    return dmp.with_weights(vector)


def pass_profile(dmp: CartesianDmp, target, model: PassModel) -> PassProfile:
    """The W-free part of one pass (``target``: a TargetPath, pose(progress))."""
    dt = model.time_step
    duration = dmp.tau / model.nu + model.end_dwell
    nominal = dmp.rollout(dt, model.nu, duration=duration)
    # The ticks of the pass: the states before each step (the last sample is
    # the end of the pass).
    phase = nominal.s[:-1]
    progress = np.minimum(nominal.progress[:-1], 1.0)
    x = dmp.kernels.forcing_matrix(phase)
    ticks, n = x.shape
    speed = np.linalg.norm(nominal.v[:-1], axis=1) / model.nu
    tangent = np.zeros((ticks, 3))
    held = None
    for k in range(ticks):
        if speed[k] > FS_MIN_SPEED:  # the point diagram's frame holds below it
            held = nominal.v[k] / np.linalg.norm(nominal.v[k])
        tangent[k] = held if held is not None else np.nan
    first = np.flatnonzero(~np.isnan(tangent[:, 0]))[0]
    tangent[:first] = tangent[first]
    D = np.empty((ticks, 3, 3))
    for k in range(ticks):
        # The tangent is held at the end of the path: one matrix for the press.
        same = k > 0 and np.array_equal(tangent[k], tangent[k - 1])
        D[k] = D[k - 1] if same else displacement_matrix(model, tangent[k])
    intended = np.array([target.pose(float(sigma))[0] for sigma in progress])
    dsigma = model.nu * dt / dmp.tau
    alpha_z, alpha_beta = dmp.gains.alpha_z, dmp.gains.alpha_z * dmp.gains.beta_z
    # p_free = p_nominal - H[x^T W_0] / (alpha_z beta_z): the nominal path
    # from the CDMP itself (RK4), so the model's only approximation is the
    # lag's discretisation acting on W - W_0, the corrections.
    forcing = x @ position_weights(dmp)
    psi, psi_rate = np.zeros(3), np.zeros(3)
    error_free = intended - nominal.p[:-1]
    for k in range(ticks):
        error_free[k] += psi / alpha_beta
        lag_step(psi, psi_rate, forcing[k], dsigma, alpha_z, alpha_beta)
    # H[x], alpha_z beta_z times the path's sensitivity to W held constant:
    # the filtered regressor, and the path error's map.
    response = np.empty_like(x)
    phi, phi_rate = np.zeros(n), np.zeros(n)
    for k in range(ticks):
        response[k] = phi
        lag_step(phi, phi_rate, x[k], dsigma, alpha_z, alpha_beta)
    regressor = x if model.regressor == "kernel" else np.vstack((response[1:], phi))
    P = model.gamma * np.eye(n)
    gain = np.empty((ticks, n))
    unit = np.zeros(6)
    unit[0] = 1.0
    for k in range(ticks):
        probe = np.zeros((n, 6))
        # rls_step adds gain (x) (d K_l): with d K_l = e_1 its first column
        # is this tick's gain, and P steps as eq (26) does.
        rls_step(probe, P, regressor[k], unit, unit, model.forgetting, n * model.gamma)
        gain[k] = probe[:, 0]
    return PassProfile(
        phase, progress, x, regressor, response, gain, D, intended, error_free, dsigma
    )


def lifted_pass(dmp: CartesianDmp, profile: PassProfile, model: PassModel, kappas):
    """M (K, 3N, 3N) and b (K, 3N) of the pass for each of K kappas.

    The weights are flattened row-major from (N, 3): W_{j+1} = M W_j + b.
    """
    kappas = np.atleast_1d(np.asarray(kappas, dtype=float))
    n = dmp.num_kernels
    columns = 3 * n + 1
    alpha_z = dmp.gains.alpha_z
    alpha_beta = alpha_z * dmp.gains.beta_z
    K_l = kappas * model.gain_per_kappa(dmp)
    W = np.zeros((kappas.size, n, 3, columns))
    W[:, :, :, :-1] = np.eye(3 * n).reshape(n, 3, 3 * n)
    psi = np.zeros((kappas.size, 3, columns))
    psi_rate = np.zeros_like(psi)
    error = np.zeros((kappas.size, 3, columns))
    augmented = model.regressor == "augmented"
    for k in range(profile.x.shape[0]):
        # e = T - p_free - psi / (alpha_z beta_z) at t_k, before this tick's
        # step of the CDMP; the constant in the last column.
        np.multiply(psi, -1.0 / alpha_beta, out=error)
        error[:, :, -1] += profile.error_free[k]
        d = np.einsum("ab,jbc->jac", profile.D[k], error)
        # The step with W_k, the weights before this tick's update; the
        # augmented error sees psi after it (RlsCore advances it first).
        forcing = np.einsum("n,jnac->jac", profile.x[k], W)
        lag_step(psi, psi_rate, forcing, profile.dsigma, alpha_z, alpha_beta)
        if augmented:
            # Monopoli's eps = d + (psi - phi^T W) / (alpha_z beta_z).
            d += (psi - np.einsum("n,jnac->jac", profile.regressor[k], W)) / alpha_beta
        W += profile.gain[k][None, :, None, None] * (K_l[:, None, None] * d)[:, None]
    flat = W.reshape(kappas.size, 3 * n, columns)
    return flat[:, :, :-1], flat[:, :, -1]


def reference_pass(
    dmp: CartesianDmp, profile: PassProfile, model: PassModel, kappa, policy=None
):
    """The same pass on the CDMP and learner that run (the check of M, b).

    :meth:`CartesianDmp.step` (RK4 of eqs 1-5) and :meth:`RlsCore.update`
    (eqs 25-26, the regressor of ``model``) tick by tick, the displacement
    D_k (T_k - p_d) of the profile from the CDMP's own p_d.  ``policy``:
    the weights to start from (default ``dmp``; the profile stays
    ``dmp``'s).  Returns the forward CDMP's position weights after the pass
    (N, 3).
    """
    dmp = dmp if policy is None else policy
    n = dmp.num_kernels
    core = RlsCore(dmp, _learner_params(dmp, model, kappa), model.time_step)
    K_l = np.array(core.params.K_l)
    state = core.initial_state()
    x = dmp.initial_state()
    half = 7 * n + 7
    for k in range(profile.x.shape[0]):
        weights = StepWeights(state[:half], n)
        d = np.zeros(6)
        d[:3] = profile.D[k] @ (profile.intended[k] - x[IDX.p])
        kernel_vector = dmp.kernels.forcing_vector(x[IDX.s])
        core.update(
            state,
            model.nu,
            1.0,
            lambda kernel_vector=kernel_vector: kernel_vector,
            lambda d=d: d,
            K_l,
        )
        x = dmp.step(x, model.nu, model.time_step, (weights, weights))
    return state[: 6 * n].reshape(n, 6)[:, :3].copy()


def rollout_error(policy: CartesianDmp, profile: PassProfile, model: PassModel):
    """RMS |T - p| [m] over the pass up to the end of the path, p from the
    policy's own forward rollout (RK4), independent of the map's lag."""
    ticks = profile.progress.size
    rollout = policy.rollout(
        model.time_step, model.nu, duration=ticks * model.time_step
    )
    on_path = profile.progress < 1.0
    error = profile.intended[on_path] - rollout.p[:-1][on_path]
    return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))


def alternating_passes(
    dmp: CartesianDmp, profile: PassProfile, model: PassModel, kappa, passes: int
):
    """Passes forward and back on the CDMP and learner that run, robot-free.

    As :func:`reference_pass`, but the passes alternate as in the point
    diagram: nu = +-model.nu, and at each sign change :meth:`RlsCore.update`
    resynchronises the CDMP about to run and resets P (text after eq 26).
    The displacement is D (T - p_d) with D and T of the forward profile at
    the CDMP's progress.  Returns the :func:`rollout_error` of the policy
    before and after each pass (passes + 1,).
    """
    n = dmp.num_kernels
    core = RlsCore(dmp, _learner_params(dmp, model, kappa), model.time_step)
    K_l = np.array(core.params.K_l)
    state = core.initial_state()
    x = dmp.initial_state()
    half = 7 * n + 7
    ticks = profile.progress.size
    errors = [rollout_error(dmp, profile, model)]
    for j in range(passes):
        nu = model.nu if j % 2 == 0 else -model.nu
        offset = 0 if nu > 0.0 else half
        for _ in range(ticks):
            # The step uses the coming CDMP's weights before this tick's
            # update, as the RefinementStack does.
            weights = StepWeights(state[offset : offset + half].copy(), n)
            progress = dmp.progress(x[IDX.s], x[IDX.direction])
            i = min(int(np.searchsorted(profile.progress, progress)), ticks - 1)
            d = np.zeros(6)
            d[:3] = profile.D[i] @ (profile.intended[i] - x[IDX.p])
            kernel_vector = dmp.kernels.forcing_vector(x[IDX.s])
            core.update(
                state,
                nu,
                x[IDX.direction],
                lambda kernel_vector=kernel_vector: kernel_vector,
                lambda d=d: d,
                K_l,
            )
            x = dmp.step(x, nu, model.time_step, (weights, weights))
        errors.append(rollout_error(core.refined_policy(state), profile, model))
    return errors


def _learner_params(dmp: CartesianDmp, model: PassModel, kappa) -> RlsParams:
    """Eqs (25)-(26) as the model runs them: position gain only."""
    K_l = np.zeros(6)
    K_l[:3] = kappa * model.gain_per_kappa(dmp)
    return RlsParams(
        K_l=tuple(K_l),
        forgetting=model.forgetting,
        gamma=model.gamma,
        regressor=model.regressor,
    )


def path_errors(dmp: CartesianDmp, profile: PassProfile, M, b, passes: int):
    """RMS path error [m] of the policies W_0 .. W_passes that the lifted map
    M, b (one kappa) predicts: |T - p| over the pass up to the end of the
    path, p = p_0 + H[x] (W - W_0) / (alpha_z beta_z)."""
    W = position_weights(dmp).ravel()
    on_path = profile.progress < 1.0
    alpha_beta = dmp.gains.alpha_z * dmp.gains.beta_z
    errors = []
    for j in range(passes + 1):
        if j > 0:
            W = M @ W + b
        # T - p_free - H[x^T W] / (alpha_z beta_z), H linear.
        error = profile.error_free[on_path] - profile.response[on_path] @ (
            W.reshape(-1, 3) / alpha_beta
        )
        errors.append(float(np.sqrt(np.mean(np.sum(error**2, axis=1)))))
    return errors


def spectral_radius(M) -> np.ndarray:
    """max |eig| of each M (K, m, m)."""
    return np.array([np.max(np.abs(np.linalg.eigvals(m))) for m in np.atleast_3d(M)])


__all__ = [
    "PASS_DISPLACEMENTS",
    "PassModel",
    "PassProfile",
    "alternating_passes",
    "displacement_matrix",
    "lifted_pass",
    "pass_profile",
    "path_errors",
    "position_weights",
    "reference_pass",
    "rollout_error",
    "spectral_radius",
    "with_position_weights",
]
