r"""Stability of the variant (b) admittance loop against environment stiffness.

Section III: with a stiff robot and a wrist F/T sensor the learner is driven
by the wrench displacement d' of eq (22), so in contact eq (25) "forms a
feedback loop between the robot controller and the environment" whose gain
the environment's stiffness sets; on the UR10 the paper had to lower K_l.
This module says where that loop goes unstable, why, and which gain to use,
on the reduced loop along the contact normal whose modelling decisions
(axis, inner loop, frozen phase, RLS gain, sensor, tick ordering) are in
:mod:`kinrefine.analysis.admittance_loop`.

The model
---------
Per tick k of T = 1 ms, along the normal (x > 0 into the environment):

* learner, eqs (25)-(26) seen from the running phase s, P at its operating
  value: f_{k+1} = f_k + rho K_l F_{k-d}, rho = x^T P x / (lambda + x^T P x)
  (:func:`~kinrefine.analysis.admittance_loop.rls_gain`);
* CDMP, eqs (1)-(2) along the normal with f held over the tick:
  p'' = w^2 (alpha_z beta_z (g - p) + f) - alpha_z w p', w = |nu| / tau, so
  p / f = (1 / alpha_z beta_z) w_c^2 / (s + w_c)^2 with
  w_c = sqrt(alpha_z beta_z) |nu| / tau (critically damped, alpha_z = 4
  beta_z; 4.8 rad/s at nu = 1, tau = 5 s);
* inner loop and environment: m x'' = k_r (p_k - x) - c_r x' - k_e x - c_e x',
  m = k_r / w_n^2, c_r = 2 m w_n, F = -k_e x - c_e x': statically
  F = -k_eff p with k_eff = k_e k_r / (k_e + k_r) (the two springs in series);
* sensor: d one-tick holds.

The state s = [x, x', p, z, f, h_1..h_d] evolves by s_{k+1} = A(K_l) s_k
(plus the goal), the arm's and the CDMP's blocks discretised exactly (zero-
order hold, expm of the augmented matrix).  K_l enters one entry:
A = A_0 + K_l E with E = rho e_f e_h^T (:func:`discrete_model_parts`).  At
K_l = 0 the learner is a pure integrator (eigenvalue 1); small K_l > 0
draws it inside the unit circle, and the loop is stable on 0 < K_l < K_l*.
:func:`critical_gain` finds K_l* by bisection on the spectral radius; the
Drake diagram of the same loop gives it from the AutoDiffXd Jacobian of its
periodic update (:func:`critical_gain_drake`).

The closed forms, the answer and its scope: ``docs/experiments/stability.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from kinrefine.analysis.admittance_loop import (
    AdmittanceLoopParams,
    jacobian_function,
    simulate_admittance_loop,
)
from kinrefine.models.validation import as_array, positive_finite
from kinrefine.systems.gain_scheduler import (
    GainSchedulerParams,
    LoopModel,
    estimator_step,
    initial_estimator_state,
    scheduled_gain,
    stiffness_estimate,
)

CRITICAL_GAIN_METHODS = (
    "analytic",
    "jury",
    "drake",
    "closed_form",
    "jury_cubic",
    "routh",
    "quasi_static",
)
"""The ``method`` names of :func:`critical_gain_curve`: bisection on the
analytic model's spectral radius, bisection on Jury's (Schur-Cohn) test of
its characteristic polynomial, bisection on the Drake diagram's Jacobian,
and the closed forms (d), (c), (b), (a) of the module docstring."""

# ------------------------------------------------------------ the model
_TAYLOR_ORDER = 12
"""Terms of the Taylor series of :func:`_expm` after scaling to norm 1/4:
truncation error (1/4)^13 / 13! = 2e-18, below double precision."""


def _expm(M):
    """exp(M) of a small matrix by scaling, Taylor series and squaring.

    scipy.linalg.expm gives the same to round-off, but its Pade kernel took
    ~20 ms per 3 x 3 call on the shared two-core machine under load (BLAS
    threads contending) against 80 us for numpy's small products here.
    """
    norm = float(np.max(np.sum(np.abs(M), axis=1)))
    squarings = max(0, math.ceil(math.log2(4.0 * norm))) if norm > 0.0 else 0
    scaled = M / 2.0**squarings
    term = np.eye(M.shape[0])
    result = term.copy()
    for order in range(1, _TAYLOR_ORDER + 1):
        term = term @ scaled / order
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def zoh(A, B, T):
    """Exact zero-order-hold discretisation (Phi, Gamma) of x' = A x + B u."""
    n = A.shape[0]
    m = B.shape[1]
    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n] = A
    augmented[:n, n:] = B
    exponential = _expm(augmented * T)
    return exponential[:n, :n], exponential[:n, n:]


def settling_time(t, F, start: float, end: float, fraction: float) -> float:
    """Time after ``start`` until |F| stays below ``fraction`` of its peak on
    [start, end) [s] (samples ``t``, ``F``); inf if it does not within the
    window."""
    window = (t >= start) & (t < end)
    magnitude = np.abs(F[window])
    above = np.flatnonzero(magnitude >= fraction * magnitude.max())
    last = above[-1] + 1
    if last >= magnitude.size:
        return math.inf
    return float(t[window][last] - start)


def arm_on_environment(mass, k_robot, c_robot, k_env, c_env):
    """(A, B) of the arm's mode on the environment, state [x, x'], input the
    reference r: m x'' = k_r (r - x) - c_r x' - k_e x - c_e x' (the robot's
    impedance and the environment in parallel).  The one model of it every
    loop analysis samples (:func:`zoh`)."""
    A = np.array(
        [
            [0.0, 1.0],
            [-(k_robot + k_env) / mass, -(c_robot + c_env) / mass],
        ]
    )
    B = np.array([[0.0], [k_robot / mass]])
    return A, B


def _arm_blocks(params: AdmittanceLoopParams):
    """ZOH (Phi_m, Gamma_m) of the arm against the environment and C_F."""
    A, B = arm_on_environment(
        params.mass, params.k_robot, params.robot_damping, params.k_env, params.c_env
    )
    Phi, Gamma = zoh(A, B, params.time_step)
    return Phi, Gamma[:, 0], np.array([-params.k_env, -params.c_env])


def cdmp_blocks(params: AdmittanceLoopParams):
    """ZOH (Phi_c, Gamma_c) of eqs (1)-(2) on [p, z], input f, and C_p."""
    w = params.cdmp_rate
    alpha_z = params.gains.alpha_z
    alpha_beta = alpha_z * params.gains.beta_z
    A = w * np.array([[0.0, 1.0], [-alpha_beta, -alpha_z]])
    B = w * np.array([[0.0], [1.0]])
    Phi, Gamma = zoh(A, B, params.time_step)
    return Phi, Gamma[:, 0], np.array([1.0, 0.0])


def state_names(params: AdmittanceLoopParams) -> tuple:
    """Names of the model's states: x, x_dot, p, z, f, then the sensor holds."""
    holds = tuple(f"F_hold_{i}" for i in range(params.sensor_delay_steps))
    return ("x", "x_dot", "p", "z", "f", *holds)


def discrete_model_parts(params: AdmittanceLoopParams):
    """(A_0, E) with A(K_l) = A_0 + K_l E, the loop's sampled map.

    States as :func:`state_names`; the same order as the Drake diagram's
    (:data:`kinrefine.analysis.admittance_loop.STATE_NAMES`).
    """
    d = params.sensor_delay_steps
    n = 5 + d
    Phi_m, Gamma_m, C_F = _arm_blocks(params)
    Phi_c, Gamma_c, _ = cdmp_blocks(params)
    A0 = np.zeros((n, n))
    A0[0:2, 0:2] = Phi_m
    A0[0:2, 2] = Gamma_m
    A0[2:4, 2:4] = Phi_c
    A0[2:4, 4] = Gamma_c
    A0[4, 4] = 1.0
    E = np.zeros((n, n))
    if d == 0:
        E[4, 0:2] = params.rls_gain * C_F
    else:
        A0[5, 0:2] = C_F
        for i in range(1, d):
            A0[5 + i, 5 + i - 1] = 1.0
        E[4, 5 + d - 1] = params.rls_gain
    return A0, E


def discrete_model(params: AdmittanceLoopParams, K_l: float) -> np.ndarray:
    """A(K_l): s_{k+1} = A s_k for the states of :func:`state_names`."""
    A0, E = discrete_model_parts(params)
    return A0 + float(K_l) * E


def dominant_model(params: AdmittanceLoopParams, K_l: float) -> np.ndarray:
    """The three-state loop [p, z, f] of closed forms (b) and (c).

    The CDMP (exact ZOH) and the learner, with the arm static and the
    sensor undelayed: F_k = -k_eff p_k.  The full model is
    :func:`discrete_model`.
    """
    Phi_c, Gamma_c, C_p = cdmp_blocks(params)
    A = np.zeros((3, 3))
    A[0:2, 0:2] = Phi_c
    A[0:2, 2] = Gamma_c
    A[2, 2] = 1.0
    A[2, 0:2] = -params.rls_gain * float(K_l) * params.effective_stiffness * C_p
    return A


def spectral_radius(params: AdmittanceLoopParams, K_l: float) -> float:
    """max |eig A(K_l)|; the loop is stable iff it is < 1."""
    return float(np.max(np.abs(np.linalg.eigvals(discrete_model(params, K_l)))))


def eigenvalue_locus(params: AdmittanceLoopParams, K_l_values) -> np.ndarray:
    """Eigenvalues of A(K_l) for each gain (len(K_l_values), n), complex.

    Each row is sorted by decreasing modulus (the dominant pair first).
    """
    K = as_array("K_l_values", K_l_values, (None,))
    A0, E = discrete_model_parts(params)
    eigenvalues = np.linalg.eigvals(A0[None] + K[:, None, None] * E[None])
    order = np.argsort(-np.abs(eigenvalues), axis=1, kind="stable")
    return np.take_along_axis(eigenvalues, order, axis=1)


# ------------------------------------------------------- Jury's test
def _polynomial_times(*factors) -> np.ndarray:
    result = np.array([1.0])
    for factor in factors:
        result = np.polymul(result, factor)
    return result


def _numerator(Phi, Gamma, C) -> np.ndarray:
    """C adj(zI - Phi) Gamma for a 2 x 2 block, coefficients (z^1, z^0)."""
    return np.array(
        [
            C[0] * Gamma[0] + C[1] * Gamma[1],
            C[0] * (Phi[0, 1] * Gamma[1] - Phi[1, 1] * Gamma[0])
            + C[1] * (Phi[1, 0] * Gamma[0] - Phi[0, 0] * Gamma[1]),
        ]
    )


def _denominator(Phi) -> np.ndarray:
    return np.array([1.0, -np.trace(Phi), np.linalg.det(Phi)])


def characteristic_polynomial(params: AdmittanceLoopParams, K_l: float) -> np.ndarray:
    """det(zI - A(K_l)), highest power first, from the blocks' transfer functions.

    P(z) = (z - 1) z^d D_c(z) D_m(z) - rho K_l N_c(z) N_m(z), D and N the
    denominators and numerators of the CDMP (f -> p) and the arm (p -> F):
    built without eigenvalues, for :func:`jury_stable`.
    """
    Phi_m, Gamma_m, C_F = _arm_blocks(params)
    Phi_c, Gamma_c, C_p = cdmp_blocks(params)
    delay = np.zeros(params.sensor_delay_steps + 1)
    delay[0] = 1.0
    loop_open = _polynomial_times(
        [1.0, -1.0], delay, _denominator(Phi_c), _denominator(Phi_m)
    )
    loop_gain = params.rls_gain * float(K_l)
    forcing = loop_gain * _polynomial_times(
        _numerator(Phi_c, Gamma_c, C_p), _numerator(Phi_m, Gamma_m, C_F)
    )
    return np.polysub(loop_open, forcing)


def jury_stable(coefficients) -> bool:
    """All roots strictly inside the unit circle (Jury / Schur-Cohn).

    The Jury table row by row: with k = c_n / c_0, p is stable iff |k| < 1
    and (p(z) - k z^n p(1/z)) / z is; coefficients highest power first.
    """
    c = as_array("coefficients", coefficients, (None,))
    c = np.trim_zeros(c, "f")
    if c.size == 0:
        raise ValueError("coefficients must not all be zero")
    while c.size > 1:
        k = c[-1] / c[0]
        if not abs(k) < 1.0:
            return False
        c = (c - k * c[::-1])[:-1]
    return True


# --------------------------------------------------------- critical gain
def bisect_stable_gain(is_stable, guess: float, rtol: float) -> float:
    """Largest stable gain, stable set (0, K*), starting near ``guess``."""
    lo, hi = 0.5 * guess, 2.0 * guess
    while not is_stable(lo):
        lo, hi = 0.25 * lo, lo
    while is_stable(hi):
        lo, hi = hi, 4.0 * hi
    while hi > lo * (1.0 + rtol):
        mid = math.sqrt(lo * hi)
        if is_stable(mid):
            lo = mid
        else:
            hi = mid
    return lo


def _open_loop(params: AdmittanceLoopParams) -> bool:
    """No loop: free space (no force) or nu = 0 (the CDMP stands still)."""
    return params.k_env == 0.0 or params.nu == 0.0


def critical_gain(params: AdmittanceLoopParams, *, rtol: float = 1e-6) -> float:
    """K_l* [m/N]: the largest stable gain of the analytic model.

    Bisection on the spectral radius of :func:`discrete_model`; inf when
    there is no loop (k_env = 0 or nu = 0).
    """
    if _open_loop(params):
        return math.inf
    A0, E = discrete_model_parts(params)

    def is_stable(K):
        return np.max(np.abs(np.linalg.eigvals(A0 + K * E))) < 1.0

    return bisect_stable_gain(is_stable, critical_gain_closed_form(params), rtol)


def critical_gain_jury_test(
    params: AdmittanceLoopParams, *, rtol: float = 1e-6
) -> float:
    """K_l* by bisection on :func:`jury_stable` of the characteristic polynomial."""
    if _open_loop(params):
        return math.inf
    return bisect_stable_gain(
        lambda K: jury_stable(characteristic_polynomial(params, K)),
        critical_gain_closed_form(params),
        rtol,
    )


def critical_gain_drake(params: AdmittanceLoopParams, *, rtol: float = 1e-6) -> float:
    """K_l* from the Drake diagram: the spectral radius of the AutoDiffXd
    Jacobian of its ``EvalUniquePeriodicDiscreteUpdate`` (the sampled 1 kHz
    loop linearised by Drake), by bisection."""
    if _open_loop(params):
        return math.inf
    jacobian = jacobian_function(params)
    return bisect_stable_gain(
        lambda K: np.max(np.abs(np.linalg.eigvals(jacobian(K)))) < 1.0,
        critical_gain_closed_form(params),
        rtol,
    )


def cdmp_natural_frequency(params: AdmittanceLoopParams) -> float:
    """w_c = sqrt(alpha_z beta_z) |nu| / tau [rad/s], eqs (1)-(2)."""
    gains = params.gains
    return math.sqrt(gains.alpha_z * gains.beta_z) * params.cdmp_rate


def loop_delay(params: AdmittanceLoopParams) -> float:
    """D [s] of closed form (d): (1.5 + d) T plus the arm's group delay."""
    k_e, c_e = params.k_env, params.c_env
    arm = (params.robot_damping + c_e) / (params.k_robot + k_e)
    if k_e > 0.0:
        arm -= c_e / k_e
    return (1.5 + params.sensor_delay_steps) * params.time_step + arm


def _gain_per_mu(params: AdmittanceLoopParams) -> float:
    """K_l per unit of mu = rho K_l k_eff / (alpha_z beta_z)."""
    gains = params.gains
    return gains.alpha_z * gains.beta_z / (params.rls_gain * params.effective_stiffness)


def critical_gain_quasi_static(params: AdmittanceLoopParams) -> float:
    """Closed form (a): 2 alpha_z beta_z / (rho k_eff) (first-order Jury)."""
    if _open_loop(params):
        return math.inf
    return 2.0 * _gain_per_mu(params)


def critical_gain_routh(params: AdmittanceLoopParams) -> float:
    """Closed form (b): alpha_z^2 beta_z |nu| T / (tau rho k_eff) (Routh)."""
    if _open_loop(params):
        return math.inf
    mu = params.gains.alpha_z * params.cdmp_rate * params.time_step
    return mu * _gain_per_mu(params)


def critical_gain_jury(params: AdmittanceLoopParams) -> float:
    """Closed form (c): Jury's binding condition on the sampled cubic."""
    if _open_loop(params):
        return math.inf
    Phi, Gamma, C = cdmp_blocks(params)
    gains = params.gains
    # Normalised so that b1 + b2 = 1 + e1 + e0 (unit static gain f / (ab) -> p).
    b1, b2 = gains.alpha_z * gains.beta_z * _numerator(Phi, Gamma, C)
    _, e1, e0 = _denominator(Phi)
    B = b1 + (1.0 - e1 - 2.0 * e0) * b2
    C0 = (1.0 - e0) * (1.0 + e1 + e0)
    # The positive root of b2^2 mu^2 + B mu - C0 = 0, without cancellation.
    mu = 2.0 * C0 / (B + math.sqrt(B * B + 4.0 * b2 * b2 * C0))
    return mu * _gain_per_mu(params)


def critical_gain_closed_form(params: AdmittanceLoopParams) -> float:
    """Closed form (d): K_RH (1 - 2 eps + 4.5 eps^2), eps = w_c D."""
    if _open_loop(params):
        return math.inf
    eps = cdmp_natural_frequency(params) * loop_delay(params)
    return critical_gain_routh(params) * (1.0 - 2.0 * eps + 4.5 * eps * eps)


def critical_gain_rigid_environment(params: AdmittanceLoopParams) -> float:
    """K_l* against a rigid environment: a gain below it is stable against all.

    The limit k_env -> inf of closed form (d): k_eff = k_robot and the arm's
    group delay gone, D = (1.5 + d) T.  The sampled model itself has no clean
    limit: above ~1e8 N/m the undamped contact mode (sqrt(k_env / m) rad/s)
    aliases at 1 kHz and moves K_l* by up to 3 % either side of this value
    (1e8-1e11 N/m); real contacts add the compliance of tool and sensor.
    """
    gains = params.gains
    mu = gains.alpha_z * params.cdmp_rate * params.time_step
    if mu == 0.0:
        return math.inf
    eps = cdmp_natural_frequency(params) * (
        (1.5 + params.sensor_delay_steps) * params.time_step
    )
    routh = mu * gains.alpha_z * gains.beta_z / (params.rls_gain * params.k_robot)
    return routh * (1.0 - 2.0 * eps + 4.5 * eps * eps)


def critical_fraction(
    params: AdmittanceLoopParams, K_l: float, reference_stiffness: float
) -> float:
    """The fraction kappa of :func:`~kinrefine.systems.rls_learner.wrench_gain`
    that gives K_l with ``reference_stiffness`` [N/m]: K_l k_ref / (alpha_z beta_z)."""
    gains = params.gains
    k_ref = positive_finite("reference_stiffness", reference_stiffness)
    return float(K_l) * k_ref / (gains.alpha_z * gains.beta_z)


_CLOSED_FORMS = {
    "closed_form": critical_gain_closed_form,
    "jury_cubic": critical_gain_jury,
    "routh": critical_gain_routh,
    "quasi_static": critical_gain_quasi_static,
}


def critical_gain_curve(
    k_env_grid,
    params: AdmittanceLoopParams | None = None,
    *,
    method: str = "analytic",
    rtol: float = 1e-6,
) -> np.ndarray:
    """K_l* [m/N] for each environment stiffness of ``k_env_grid`` [N/m].

    Args:
        k_env_grid: environment stiffnesses (K,) [N/m], >= 0.
        params: everything else (k_env is replaced); defaults if None.
        method: one of :data:`CRITICAL_GAIN_METHODS`.
        rtol: relative tolerance of the bisections.
    """
    params = AdmittanceLoopParams() if params is None else params
    grid = as_array("k_env_grid", k_env_grid, (None,))
    if method in _CLOSED_FORMS:

        def solve(p):
            return _CLOSED_FORMS[method](p)
    elif method == "analytic":

        def solve(p):
            return critical_gain(p, rtol=rtol)
    elif method == "jury":

        def solve(p):
            return critical_gain_jury_test(p, rtol=rtol)
    elif method == "drake":

        def solve(p):
            return critical_gain_drake(p, rtol=rtol)
    else:
        choices = ", ".join(CRITICAL_GAIN_METHODS)
        raise ValueError(f"method must be one of {choices}, got {method!r}")
    return np.array([solve(replace(params, k_env=float(k))) for k in grid])


def stability_map(
    k_env_grid, K_l_grid, params: AdmittanceLoopParams | None = None
) -> np.ndarray:
    """Spectral radii over (k_env, K_l): (len(k_env_grid), len(K_l_grid)).

    < 1 is stable.  Vectorised over the gains (one batched eigenvalue call
    per stiffness, A = A_0 + K_l E); a 30 x 30 map takes milliseconds, so
    no process pool.
    """
    params = AdmittanceLoopParams() if params is None else params
    k_env = as_array("k_env_grid", k_env_grid, (None,))
    K = as_array("K_l_grid", K_l_grid, (None,))
    radii = np.empty((k_env.size, K.size))
    for i, k in enumerate(k_env):
        A0, E = discrete_model_parts(replace(params, k_env=float(k)))
        eigenvalues = np.linalg.eigvals(A0[None] + K[:, None, None] * E[None])
        radii[i] = np.max(np.abs(eigenvalues), axis=1)
    return radii


# ------------------------------------------------------- time domain
@dataclass(frozen=True)
class TimeDomainCheck:
    """One simulated run against the eigenvalues' prediction.

    Attributes:
        K_l: the gain simulated [m/N].
        factor: K_l / K_l*.
        predicted_radius: spectral radius of A(K_l).
        predicted_rate: growth rate of the dominant mode, ln(radius) / T
            [1/s] (> 0 grows).
        observed_rate: ln(E_late / E_early) / (window separation) [1/s].
        envelope_ratio: E_late / E_early, the criterion's number.
        divergent: the verdict, envelope_ratio > 1.
        peak_force: max |F| over the run [N].
    """

    K_l: float
    factor: float
    predicted_radius: float
    predicted_rate: float
    observed_rate: float
    envelope_ratio: float
    divergent: bool
    peak_force: float


def envelope_ratio(t, F, window: float) -> tuple[float, float]:
    """The divergence criterion: (E_late / E_early, their separation [s]).

    E_early is max |F| over [window, 2 window] (the first window is left
    out: the start excites the fast modes too), E_late max |F| over the
    last window.  With ``window`` one period of the dominant mode, each
    maximum samples that mode's envelope, so the ratio is its growth over
    the separation: > 1 is divergent, < 1 bounded (the loop's equilibrium
    is F = 0, where eq (25) stops).
    """
    t = np.asarray(t, dtype=float)
    magnitude = np.abs(np.asarray(F, dtype=float))
    early = (t >= window) & (t < 2.0 * window)
    late = t > t[-1] - window
    if not (np.any(early) and np.any(late)) or t[-1] < 3.0 * window:
        raise ValueError("the run must last at least three windows")
    ratio = float(magnitude[late].max() / magnitude[early].max())
    return ratio, float(t[-1] - window - window)


def time_domain_plan(
    dominant_eigenvalues, time_step: float, growth_decades: float
) -> tuple[float, float]:
    """(window, duration) [s] of a time-domain check of :func:`envelope_ratio`.

    ``window`` is one period of the fastest dominant mode (so each window's
    maximum samples the envelope of every run), ``duration`` lets the
    slowest predicted envelope change by ``growth_decades`` decades between
    the windows: separation + 2 windows.

    Args:
        dominant_eigenvalues: the dominant eigenvalue (complex) of each run's
            sampled map A(K_l).
        time_step: the map's period T [s].
        growth_decades: decades of envelope change to wait for [-].
    """
    z = np.asarray(dominant_eigenvalues, dtype=complex)
    rates = np.log(np.abs(z)) / time_step
    omega = float(np.max(np.abs(np.angle(z)))) / time_step
    if not omega > 0.0:
        raise ValueError("the dominant modes must oscillate (complex eigenvalues)")
    window = 2.0 * math.pi / omega
    slowest = float(np.min(np.abs(rates)))
    separation = positive_finite("growth_decades", growth_decades) * math.log(10.0)
    return window, separation / slowest + 2.0 * window


def judge_run(
    t, F, window: float, *, K_l: float, factor: float, dominant, time_step: float
) -> TimeDomainCheck:
    """A :class:`TimeDomainCheck` of one run (t, F) against its prediction.

    Args:
        t, F: the run's sample times [s] and force [N].
        window: the window of :func:`envelope_ratio` [s].
        K_l, factor: the gain simulated [m/N] and K_l / K_l*.
        dominant: the dominant eigenvalue of A(K_l) (complex).
        time_step: the map's period T [s].
    """
    ratio, span = envelope_ratio(t, F, window)
    radius = float(abs(dominant))
    return TimeDomainCheck(
        K_l=float(K_l),
        factor=float(factor),
        predicted_radius=radius,
        predicted_rate=math.log(radius) / time_step,
        observed_rate=math.log(ratio) / span,
        envelope_ratio=ratio,
        divergent=ratio > 1.0,
        peak_force=float(np.max(np.abs(F))),
    )


def confirm_in_time_domain(
    params: AdmittanceLoopParams,
    factors=(0.8, 1.2),
    *,
    growth_decades: float = 1.0,
    K_l_star: float | None = None,
) -> list[TimeDomainCheck]:
    """Simulate the Drake diagram at factors of K_l* and judge each run.

    The duration is chosen so that the slowest predicted envelope changes
    by ``growth_decades`` decades between the windows of
    :func:`envelope_ratio` (one period of the dominant mode each,
    :func:`time_domain_plan`).
    """
    if _open_loop(params):
        raise ValueError("no loop to confirm: k_env = 0 or nu = 0")
    K_star = critical_gain(params) if K_l_star is None else K_l_star
    T = params.time_step
    gains = [factor * K_star for factor in factors]
    dominant = eigenvalue_locus(params, gains)[:, 0]
    window, duration = time_domain_plan(dominant, T, growth_decades)
    checks = []
    for factor, K_l, z in zip(factors, gains, dominant):
        run = simulate_admittance_loop(params, K_l, duration)
        checks.append(
            judge_run(
                run.t, run.F, window, K_l=K_l, factor=factor, dominant=z, time_step=T
            )
        )
    return checks


# ------------------------------------------------- scheduled learning gain
@dataclass(frozen=True)
class StiffnessJumpRun:
    """A run of the loop through a jump of k_env (:func:`simulate_stiffness_jump`).

    Attributes:
        t: tick times (K,) [s].
        F: force of the environment on the tool (K,) [N].
        K_l: the learning gain used at each tick (K,) [m/N].
        k_env: the true environment stiffness (K,) [N/m].
        k_env_hat: the scheduler's estimate (K,) [N/m] (NaN for a fixed gain).
    """

    t: np.ndarray
    F: np.ndarray
    K_l: np.ndarray
    k_env: np.ndarray
    k_env_hat: np.ndarray

    def settling_time(self, start: float, end: float, fraction: float = 0.1) -> float:
        """Time after ``start`` until |F| stays below ``fraction`` of its peak
        on [start, end) [s]; inf if it does not within the window."""
        return settling_time(self.t, self.F, start, end, fraction)

    def growth(self, start: float, end: float) -> float:
        """max |F| over the last second of [start, end) over its first
        second after the first peak: > 1 diverges."""
        window = (self.t >= start) & (self.t < end)
        t, magnitude = self.t[window], np.abs(self.F[window])
        early = magnitude[t < start + 1.0].max()
        return float(magnitude[t >= end - 1.0].max() / early)


def simulate_stiffness_jump(
    params: AdmittanceLoopParams,
    gain,
    *,
    k_before: float = 2e3,
    k_after: float = 2e4,
    t_jump: float = 6.0,
    duration: float = 12.0,
    penetration: float = 1e-3,
    scheduler=None,
) -> StiffnessJumpRun:
    """The reduced loop (:func:`discrete_model`) through a tenfold stiffening.

    The path presses ``penetration`` [m] into an environment of k_before
    [N/m]; eq (25) moves it out until F = 0.  At ``t_jump`` the environment
    becomes k_after and the path runs ``penetration`` deeper (the CDMP's
    goal steps): the learner must undo a new press against a stiffer
    contact.

    Args:
        params: the loop (k_env is replaced).
        gain: a fixed K_l [m/N], or ``"scheduled"``: the gain of
            :func:`~kinrefine.systems.gain_scheduler.scheduled_gain` from the
            estimator of :func:`~kinrefine.systems.gain_scheduler.estimator_step`
            fed with x and F of each tick (the math of the
            :class:`~kinrefine.systems.gain_scheduler.GainScheduler` system).
        scheduler: :class:`GainSchedulerParams` (defaults with this loop's
            k_robot, omega_n, tau, rho, delay if None).
    """
    scheduled = isinstance(gain, str)
    if scheduled and gain != "scheduled":
        raise ValueError(f"gain must be a number or 'scheduled', got {gain!r}")
    if scheduler is None:
        scheduler = GainSchedulerParams(
            model=LoopModel(
                k_robot=params.k_robot,
                omega_n=params.omega_n,
                gains=params.gains,
                tau=params.tau,
                rls_gain=params.rls_gain,
                time_step=params.time_step,
                sensor_delay_steps=params.sensor_delay_steps,
            )
        )
    T = params.time_step
    phases = []
    for k_env in (k_before, k_after):
        p = replace(params, k_env=float(k_env))
        A0, E = discrete_model_parts(p)
        phases.append((A0, E, float(k_env)))
    _, Gamma_c, _ = cdmp_blocks(params)
    goal_input = np.zeros(A0.shape[0])
    goal_input[2:4] = Gamma_c * params.gains.alpha_z * params.gains.beta_z
    x_rest = params.k_robot * penetration / (params.k_robot + k_before)
    state = np.zeros(A0.shape[0])
    state[0], state[2] = x_rest, penetration
    state[5:] = -k_before * x_rest
    estimator = initial_estimator_state(scheduler)
    steps = round(duration / T)
    jump_step = round(t_jump / T)
    log = np.empty((steps, 4))
    for k in range(steps):
        A0, E, k_env = phases[k >= jump_step]
        goal = penetration * (2.0 if k >= jump_step else 1.0)
        F = -k_env * state[0] - params.c_env * state[1]
        if scheduled:
            k_hat = stiffness_estimate(estimator, scheduler)
            K_l = scheduled_gain(k_hat, params.nu, scheduler)
            estimator = estimator_step(estimator, state[0], F, scheduler)
        else:
            k_hat, K_l = math.nan, float(gain)
        log[k] = (F, K_l, k_env, k_hat)
        state = (A0 + K_l * E) @ state + goal_input * goal
    return StiffnessJumpRun(
        t=np.arange(steps) * T,
        F=log[:, 0],
        K_l=log[:, 1],
        k_env=log[:, 2],
        k_env_hat=log[:, 3],
    )
