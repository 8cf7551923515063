"""The phase loop of eq (18): analytic bound, Drake's Linearize, nonlinear loop."""

from dataclasses import replace

import numpy as np
import pytest

from kinrefine.analysis import phase_loop
from kinrefine.systems.phase_controller import PhaseControllerParams

NO_HYSTERESIS = PhaseControllerParams(reversal_threshold=0.0)


def test_sampling_limit_is_the_root_locus_crossing():
    # z^L - z^(L-1) + a: bisection on np.roots against the closed form.
    for L in range(1, 6):
        lo, hi = 0.0, 2.5
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            poly = np.zeros(L + 1)
            poly[0], poly[1] = 1.0, -1.0
            poly[-1] += mid
            stable = np.max(np.abs(np.roots(poly))) < 1.0
            lo, hi = (mid, hi) if stable else (lo, mid)
        # 60 halvings of 2.5: the bisection's own error is 2e-18.
        assert phase_loop.sampling_limit(L) == pytest.approx(lo, rel=1e-9)


def test_linearize_gives_the_analytic_eigenvalues():
    # Drake's Linearize of the one-group PhaseLoop (RK4 at 0.1 ms of the
    # contact law) against the exact zero-order hold of the linear model,
    # just above k1* where the modes matter.  Tolerance: RK4's error at
    # |lambda h| = 0.02 (the 220 rad/s contact mode), measured 9e-10.
    dut = phase_loop.ur10_tangent(1e5)
    k1 = 1.4 * phase_loop.critical_gain(dut)
    drake = phase_loop.linearized_eigenvalues(dut, k1)
    analytic = phase_loop.eigenvalues(dut, k1)
    assert drake.shape == analytic.shape == (6,)
    np.testing.assert_allclose(drake, analytic, atol=1e-7)
    # The pair that crosses is the contact resonance, outside at 1.4 k1*.
    assert np.abs(drake[0]) > 1.01


def test_critical_gain_is_where_the_radius_crosses_one():
    dut = phase_loop.ur10_tangent(1e5)
    k1 = phase_loop.critical_gain(dut)
    assert phase_loop.spectral_radius(dut, 0.999 * k1) < 1.0
    assert phase_loop.spectral_radius(dut, 1.001 * k1) > 1.0


def test_closed_forms_bound_the_sampled_model():
    # The delay-corrected crossing is the sampled model's bound to 1 % on
    # 1e2-1e6 N/m (measured: 0.01 %).  Routh, without the delay, is above
    # it while the contact resonance is slow (<= 1e4 N/m); beyond, the
    # delay moves the crossing below the resonance, where the loop gain is
    # lower, and the bound can exceed Routh's (Panda, 1e6 N/m: 0.238 against
    # 0.173 1/N).  The rigid limit is what the bound tends to.
    for robot in ("ur10", "panda"):
        params = phase_loop.ROBOTS[robot]()
        k_env = np.logspace(2, 6, 5)
        analytic = phase_loop.critical_gain_curve(k_env, params)
        delayed = phase_loop.critical_gain_curve(k_env, params, "delayed")
        routh = phase_loop.critical_gain_curve(k_env, params, "routh")
        np.testing.assert_allclose(delayed, analytic, rtol=1e-2)
        assert np.all(routh[:3] > analytic[:3])
    # Rigid and critically damped (c_e = 2 sqrt(k_e m)): the tool stands
    # still, and the bound is the closed form's to 1e-3 (measured 1e-6).
    k_e = 1e10
    rigid = phase_loop.ur10_tangent(k_e)
    rigid = replace(rigid, c_env=2.0 * np.sqrt(k_e * rigid.mass))
    assert phase_loop.critical_gain(rigid) == pytest.approx(
        phase_loop.critical_gain_rigid(rigid), rel=1e-3
    )


def test_critical_gain_per_rate_and_against_nu():
    dut = phase_loop.ur10_tangent(1e6)
    per_rate = phase_loop.critical_gain_per_rate(dut)
    # Against a stiff environment the delay of L ticks sets the bound, so
    # a slower interface lowers k1*: by more than twice at 125 Hz.
    assert per_rate[125.0] < 0.5 * per_rate[1000.0]
    # The CDMP's mode moves k1* by under 1 % up to nu = 2, and the limit
    # at nu -> 0 is the bound at rest (finite: eq 18's gain is k1 at any nu).
    values = phase_loop.critical_gain_against_nu(dut, [0.0, 1e-3, 1.0, 2.0])
    assert np.all(np.isfinite(values))
    np.testing.assert_allclose(values, values[0], rtol=1e-2)
    assert values[1] == pytest.approx(values[0], rel=1e-4)


def test_empirical_bisection_on_the_nonlinear_loop_brackets_near_k1_star():
    # The unilateral loop with the 1 N deadband, from an approach and
    # impact, starts to chatter between 1.0 and 1.25 k1* (measured
    # 1.08-1.13 at 1e5 N/m): the deadband stops the integration near rest,
    # so the sustained oscillation needs a little more gain than the
    # linear bound; never less (k1* is on the safe side).
    dut = phase_loop.ur10_tangent(1e5)
    k1_star = phase_loop.critical_gain(dut)
    lo, hi = phase_loop.empirical_critical_gain(
        dut, NO_HYSTERESIS, lo=0.7 * k1_star, hi=1.4 * k1_star, steps=3
    )
    assert lo >= 0.95 * k1_star
    assert hi <= 1.25 * k1_star


def test_reversal_rate_on_either_side_of_k1_star():
    # 0.7 k1*: the impact settles, no reversal in the last 0.5 s and the
    # force still within 1 N; 1.4 k1*: chatter, nu reversing tens of times
    # a second (measured 44 /s) and contact lost part of the time.
    dut = phase_loop.ur10_tangent(1e5)
    k1_star = phase_loop.critical_gain(dut)
    below = phase_loop.simulate_phase_loop(
        dut, replace(NO_HYSTERESIS, k1=0.7 * k1_star)
    )
    above = phase_loop.simulate_phase_loop(
        dut, replace(NO_HYSTERESIS, k1=1.4 * k1_star)
    )
    settled = phase_loop.oscillation_metrics(below.t, below.F_contact, below.nu)
    chatter = phase_loop.oscillation_metrics(above.t, above.F_contact, above.nu)
    assert settled["reversal_rate"] == 0.0
    assert settled["force_peak_to_peak"] < 1.0
    assert not settled["oscillating"]
    assert chatter["reversal_rate"] > 10.0
    assert chatter["contact_fraction"] < 0.9
    assert chatter["oscillating"]


def test_the_hysteresis_does_not_cure_the_chatter_above_k1_star():
    # The ur10-assembly's reversal threshold (0.5) against 1.4 k1*: the
    # contact force's swings (tens of newtons) drive nu past -0.5, so nu
    # still reverses (measured 44 /s) and the force still oscillates; the
    # hysteresis only filters reversals smaller than its band.
    dut = phase_loop.ur10_tangent(1e5)
    k1 = 1.4 * phase_loop.critical_gain(dut)
    run = phase_loop.simulate_phase_loop(
        dut, PhaseControllerParams(k1=k1, reversal_threshold=0.5)
    )
    metrics = phase_loop.oscillation_metrics(run.t, run.F_contact, run.nu)
    assert metrics["reversal_rate"] > 10.0
    assert metrics["force_peak_to_peak"] > 10.0


def test_bad_parameters_are_refused_by_name():
    with pytest.raises(ValueError, match="loop_delay_ticks"):
        phase_loop.PhaseLoopParams(loop_delay_ticks=0)
    with pytest.raises(ValueError, match="k_env"):
        phase_loop.PhaseLoopParams(k_env=-1.0)
    with pytest.raises(ValueError, match="free space"):
        phase_loop.critical_gain(phase_loop.ur10_tangent(0.0))
