"""The variant (b) admittance loop: analytic model, Drake diagram, time domain."""

import math
from dataclasses import replace

import numpy as np
import pytest

from kinrefine.analysis.admittance_loop import (
    DEFAULT_RLS_GAIN,
    AdmittanceLoopParams,
    discrete_update_jacobian,
    loop_state,
    make_admittance_loop,
    periodic_update,
    rls_gain,
    set_loop_state,
)
from kinrefine.analysis.stability import (
    CRITICAL_GAIN_METHODS,
    cdmp_natural_frequency,
    characteristic_polynomial,
    confirm_in_time_domain,
    critical_gain,
    critical_gain_closed_form,
    critical_gain_curve,
    critical_gain_drake,
    critical_gain_jury,
    critical_gain_jury_test,
    critical_gain_rigid_environment,
    critical_gain_routh,
    discrete_model,
    dominant_model,
    eigenvalue_locus,
    envelope_ratio,
    jury_stable,
    loop_delay,
    spectral_radius,
    stability_map,
    state_names,
)
from kinrefine.systems.rls_learner import rls_step

K_ENV_DECADES = (1e2, 1e3, 1e4, 1e5, 1e6)


@pytest.fixture(scope="module")
def params():
    return AdmittanceLoopParams()


def _radius(A):
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def _bisect_radius(model, guess):
    """Largest K with radius(model(K)) < 1, to 1e-9 relative."""
    lo, hi = 0.5 * guess, 2.0 * guess
    assert _radius(model(lo)) < 1.0 < _radius(model(hi))
    while hi > lo * (1.0 + 1e-9):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if _radius(model(mid)) < 1.0 else (lo, mid)
    return lo


# ----------------------------------------------------------- the learner
def test_rls_gain_is_the_forcing_change_of_one_rls_step():
    rng = np.random.default_rng(5)
    n = 12
    root = rng.normal(size=(n, n))
    P = root @ root.T / n
    x = np.abs(rng.normal(size=n))
    d = rng.normal(size=6)
    K_l = np.abs(rng.normal(size=6))
    W = np.zeros((n, 6))
    rls_step(W, P.copy(), x, d, K_l, 0.99, 1e9)
    # The change of x(s) W at the running phase, eq (25) after eq (26).
    expected = rls_gain(x, P, 0.99) * K_l * d
    np.testing.assert_allclose(x @ W, expected, rtol=1e-12)


def test_default_rls_gain_is_a_reset_at_the_start_of_the_path():
    # N = 30, gamma = 1: |x(1)|^2 = 0.6274, rho = 0.6274 / 1.6274.
    assert DEFAULT_RLS_GAIN == pytest.approx(0.62738 / 1.62738, rel=1e-4)


# ---------------------------------------------------- the Drake diagram
@pytest.mark.parametrize("delay", [0, 1, 2])
def test_drake_jacobian_matches_central_differences(delay):
    dut = replace(AdmittanceLoopParams(), c_env=30.0, sensor_delay_steps=delay)
    K_l = 1e-3
    diagram, handles = make_admittance_loop(dut)
    context = diagram.CreateDefaultContext()
    handles.learner.SetGain(handles.learner.GetMyMutableContextFromRoot(context), K_l)
    scale = np.array([1e-3, 1e-2, 1e-3, 1e-3, 0.5, *([10.0] * delay)])
    state = np.random.default_rng(delay).normal(size=scale.size) * scale
    jacobian = discrete_update_jacobian(dut, K_l, state)
    assert jacobian.shape == (5 + delay, 5 + delay)
    finite = np.empty_like(jacobian)
    for j, h in enumerate(1e-2 * scale):
        for sign in (1.0, -1.0):
            shifted = state.copy()
            shifted[j] += sign * h
            set_loop_state(diagram, handles, context, shifted)
            np.testing.assert_array_equal(
                loop_state(diagram, handles, context), shifted
            )
            column = periodic_update(diagram, handles, context)
            finite[:, j] = column if sign > 0 else (finite[:, j] - column) / (2 * h)
    # The map is affine: central differences have no truncation error, only
    # the round-off of the update (~1e-16 of the state over a 1e-2 step).
    np.testing.assert_allclose(finite, jacobian, rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize("k_env, delay", [(1e2, 0), (1e4, 1), (1e6, 2)])
def test_drake_jacobian_matches_the_analytic_model(params, k_env, delay):
    dut = replace(params, k_env=k_env, sensor_delay_steps=delay)
    K_l = critical_gain_closed_form(dut)
    jacobian = discrete_update_jacobian(dut, K_l)
    A = discrete_model(dut, K_l)
    # RK4 (10 sub-steps, omega dt <= 0.06 each) against the exact ZOH:
    # local error ~ (omega dt)^5 / 120 per sub-step, 1e-7 of each entry.
    np.testing.assert_allclose(jacobian, A, rtol=1e-6, atol=1e-12)
    holds = tuple(f"F_hold_{i}" for i in range(delay))
    assert state_names(dut) == ("x", "x_dot", "p", "z", "f", *holds)


def test_critical_gain_of_drake_and_analytic_model_agree(params):
    for k_env in K_ENV_DECADES:
        dut = replace(params, k_env=k_env)
        analytic = critical_gain(dut)
        drake = critical_gain_drake(dut)
        # The two differ only by RK4 against the exact ZOH and bisect to
        # 1e-6, so 1e-4 holds (the issue asked for 10 %).
        assert drake / analytic == pytest.approx(1.0, abs=1e-4)


# --------------------------------------------------- analytic model
def test_jury_stable_on_known_polynomials():
    assert jury_stable(np.poly([0.5, -0.9]))
    assert jury_stable(np.poly([0.3 + 0.9j, 0.3 - 0.9j, 0.99]).real)
    assert not jury_stable(np.poly([1.1, 0.2]))
    assert not jury_stable(np.poly([0.5, -1.01]))
    assert not jury_stable([1.0, 0.0, 1.0])  # +-j, on the circle
    with pytest.raises(ValueError, match="zero"):
        jury_stable([0.0, 0.0])


def test_characteristic_polynomial_is_that_of_the_state_space_model(params):
    for k_env in (1e2, 1e5):
        dut = replace(params, k_env=k_env, c_env=50.0)
        K_l = critical_gain_closed_form(dut)
        eigenvalues = np.sort_complex(np.linalg.eigvals(discrete_model(dut, K_l)))
        roots = np.sort_complex(np.roots(characteristic_polynomial(dut, K_l)))
        # The roots of a degree-6 polynomial with a cluster near 1 are
        # conditioned like eps^(1/3) ~ 1e-5.
        np.testing.assert_allclose(roots, eigenvalues, atol=1e-5)


def test_jury_test_and_spectral_radius_give_one_critical_gain(params):
    for k_env in K_ENV_DECADES:
        dut = replace(params, k_env=k_env)
        K_star = critical_gain(dut)
        # Both bisect to 1e-6; the polynomial's roots near the circle move
        # by its conditioning (see the test above), well under 1e-4.
        assert critical_gain_jury_test(dut) == pytest.approx(K_star, rel=1e-4)
        assert (
            spectral_radius(dut, 0.99 * K_star)
            < 1.0
            < spectral_radius(dut, 1.01 * K_star)
        )


def test_closed_forms_against_the_full_model(params):
    K_star = critical_gain_curve(K_ENV_DECADES, params)
    closed = critical_gain_curve(K_ENV_DECADES, params, method="closed_form")
    jury = critical_gain_curve(K_ENV_DECADES, params, method="jury_cubic")
    routh = critical_gain_curve(K_ENV_DECADES, params, method="routh")
    quasi = critical_gain_curve(K_ENV_DECADES, params, method="quasi_static")
    # (d): the error is O(eps^3), eps = w_c D <= 0.06.
    np.testing.assert_allclose(closed / K_star, 1.0, atol=5e-3)
    # (b) and (c) leave out the inner loop's 10 ms lag: optimistic by up to
    # 2 eps = 12 %; sampling (in c, not b) brings them closer.
    assert np.all(K_star < jury) and np.all(jury < routh)
    assert np.all(routh / K_star < 1.13)
    # (a) is the wrong regime by 1 / (w_c T) ~ 200.
    assert np.all(quasi / K_star > 150.0)


def test_jury_closed_form_is_exact_for_the_sampled_cubic(params):
    for k_env in (1e2, 1e6):
        dut = replace(params, k_env=k_env)
        closed = critical_gain_jury(dut)
        numeric = _bisect_radius(lambda K, p=dut: dominant_model(p, K), closed)
        assert numeric == pytest.approx(closed, rel=1e-7)


def test_routh_bound_puts_roots_on_the_imaginary_axis(params):
    # The continuous cubic s^3 + a w s^2 + ab w^2 s + (mu / T) ab w^2 at the
    # bound has roots +-j w_c and -a w (= -2 w_c).
    w = params.cdmp_rate
    alpha_z = params.gains.alpha_z
    ab = alpha_z * params.gains.beta_z
    K = critical_gain_routh(params)
    mu = params.rls_gain * K * params.effective_stiffness / ab
    roots = np.sort_complex(
        np.roots([1.0, alpha_z * w, ab * w * w, mu / 1e-3 * ab * w * w])
    )
    w_c = cdmp_natural_frequency(params)
    np.testing.assert_allclose(roots, [-2.0 * w_c, -1j * w_c, 1j * w_c], atol=1e-9)


def test_eigenvalue_locus_crosses_at_the_predicted_frequency(params):
    for k_env in (1e2, 1e6):
        dut = replace(params, k_env=k_env)
        K_star = critical_gain(dut)
        locus = eigenvalue_locus(dut, [0.5 * K_star, K_star, 2.0 * K_star])
        assert abs(locus[0, 0]) < 1.0 < abs(locus[2, 0])
        assert abs(locus[1, 0]) == pytest.approx(1.0, abs=1e-8)
        # Closed form (d): w = w_c (1 - eps + 1.5 eps^2), error O(eps^3).
        eps = cdmp_natural_frequency(dut) * loop_delay(dut)
        w_cross = abs(np.angle(locus[1, 0])) / dut.time_step
        expected = cdmp_natural_frequency(dut) * (1.0 - eps + 1.5 * eps**2)
        assert w_cross == pytest.approx(expected, rel=5e-3)


def test_critical_gain_scalings(params):
    K_star = critical_gain(params)
    # Only the product rho K_l enters the loop: exact.
    half_rho = replace(params, rls_gain=0.5 * params.rls_gain)
    assert critical_gain(half_rho) == pytest.approx(2.0 * K_star, rel=1e-5)
    # Proportional to |nu| up to the delay correction: eps = w_c D halves
    # with nu, so the ratio is 0.5 (1 + eps + ...) = 0.527 here.
    slow = replace(params, nu=-0.5)
    ratio = critical_gain(slow) / K_star
    closed_ratio = critical_gain_closed_form(slow) / critical_gain_closed_form(params)
    assert ratio == pytest.approx(closed_ratio, rel=5e-3)
    assert 0.5 < ratio < 0.55
    assert critical_gain(replace(params, k_env=0.0)) == math.inf
    assert critical_gain(replace(params, nu=0.0)) == math.inf


def test_critical_gain_levels_off_at_the_robot_stiffness(params):
    grid = np.logspace(2, 6, 9)
    curve = critical_gain_curve(grid, params)
    rigid = critical_gain_rigid_environment(params)
    assert np.all(np.diff(curve) < 0.0)
    assert np.all(curve > rigid)
    # Below k_robot the curve falls like 1 / k_eff; above it levels off.
    k_eff = grid * params.k_robot / (grid + params.k_robot)
    assert np.ptp(np.log(curve * k_eff)) < 0.15
    # The limit of closed form (d); the sampled model stays within 3 % of it
    # up to 1e11 N/m, where its undamped contact mode aliases.
    very_stiff = critical_gain_curve(np.logspace(7, 11, 5), params)
    np.testing.assert_allclose(very_stiff / rigid, 1.0, atol=0.03)
    assert very_stiff[0] == pytest.approx(rigid, rel=0.02)


def test_critical_gain_curve_rejects_an_unknown_method(params):
    assert "drake" in CRITICAL_GAIN_METHODS
    with pytest.raises(ValueError, match="method"):
        critical_gain_curve([1e3], params, method="nyquist")


def test_stability_map_matches_the_critical_gain_curve(params):
    k_env = np.logspace(2, 6, 30)
    K_l = np.logspace(-6, 0, 30)
    radii = stability_map(k_env, K_l, params)
    assert radii.shape == (30, 30)
    K_star = critical_gain_curve(k_env, params)
    margin = np.abs(np.log(K_l[None, :] / K_star[:, None])) > 1e-4
    stable = K_l[None, :] < K_star[:, None]
    np.testing.assert_array_equal((radii < 1.0)[margin], stable[margin])
    np.testing.assert_allclose(
        radii[3], [spectral_radius(replace(params, k_env=k_env[3]), K) for K in K_l]
    )


def test_params_are_validated():
    with pytest.raises(ValueError, match="k_env"):
        AdmittanceLoopParams(k_env=-1.0)
    with pytest.raises(ValueError, match="rls_gain"):
        AdmittanceLoopParams(rls_gain=1.5)
    with pytest.raises(ValueError, match="sensor_delay_steps"):
        AdmittanceLoopParams(sensor_delay_steps=True)
    with pytest.raises(ValueError, match="three windows"):
        envelope_ratio([0.0, 1.0], [1.0, 1.0], window=1.0)


# ------------------------------------------------------------ time domain
# One stiffness in the fast lane, the ends of the range in the slow one.
@pytest.mark.parametrize(
    "k_env",
    [
        pytest.param(1e2, marks=pytest.mark.slow),
        1e4,
        pytest.param(1e6, marks=pytest.mark.slow),
    ],
)
def test_time_domain_confirms_the_critical_gain(params, k_env):
    dut = replace(params, k_env=k_env)
    bounded, divergent = confirm_in_time_domain(dut, (0.8, 1.2))
    # One decade of predicted envelope change between the windows.
    assert not bounded.divergent and bounded.envelope_ratio < 0.2
    assert divergent.divergent and divergent.envelope_ratio > 5.0
    for check in (bounded, divergent):
        # Window maxima sample the dominant mode's envelope (the others have
        # decayed); logged every 10 ms on a 1.3 s period.
        assert check.observed_rate == pytest.approx(check.predicted_rate, rel=0.1)
    # The run starts pressing with k_eff times the 1 mm commanded penetration.
    assert bounded.peak_force == pytest.approx(1e-3 * dut.effective_stiffness)
