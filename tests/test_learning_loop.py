"""The learning loop with the learner that runs: rho(t), the pass map, and
(slow) the prediction against the full point diagram."""

import math
from dataclasses import replace

import numpy as np
import pytest

from kinrefine.analysis import learning_empirical, learning_loop, phase_pass_map
from kinrefine.analysis.admittance_loop import (
    DEFAULT_RLS_GAIN,
    AdmittanceLoopParams,
    rls_gain,
)
from kinrefine.analysis.stability import critical_gain, discrete_model
from kinrefine.systems.rls_learner import RlsParams


@pytest.fixture(scope="module")
def dmp():
    return learning_empirical._policy(30)


def test_rho_right_after_the_start_is_the_frozen_bounds_rho(dmp):
    # With the kernel regressor the first update sees P = gamma I at s = 1:
    # the frozen analysis' rho, read here off rls_step.  Round-off only.
    trajectory = learning_loop.rho_trajectory(
        dmp, RlsParams(regressor="kernel"), np.full(3, 0.75)
    )
    assert trajectory.rho[0] == pytest.approx(DEFAULT_RLS_GAIN, rel=1e-12)


def test_rho_falls_like_one_over_the_updates_on_a_standing_phase(dmp):
    # Eq (26) with lambda = 1 on a constant regressor x: x^T P_n x = q /
    # (1 + n q), q = gamma |x|^2, so rho_n = q / (1 + (n + 1) q).  nu =
    # 1e-6 moves the phase by 4e-7 over the run (x changes by < 1e-5
    # relative): tolerance 1e-4.
    trajectory = learning_loop.rho_trajectory(
        dmp, RlsParams(regressor="kernel"), np.full(1000, 1e-6)
    )
    q = DEFAULT_RLS_GAIN / (1.0 - DEFAULT_RLS_GAIN)
    for n in (1, 10, 999):
        assert trajectory.rho[n] == pytest.approx(q / (1.0 + (n + 1) * q), rel=1e-4)


def test_a_reset_restores_the_covariance(dmp):
    # Forward, then reverse: the sign change resets P = gamma I (text after
    # eq 26); the tick of the switch does not update, the next one sees
    # gamma I at the reverse CDMP's phase.  Round-off only.
    nu = np.concatenate((np.full(1000, 0.75), np.full(200, -0.75)))
    trajectory = learning_loop.rho_trajectory(dmp, RlsParams(regressor="kernel"), nu)
    assert trajectory.resets == (1000,)
    assert trajectory.rho[1000] == 0.0
    fresh = rls_gain(trajectory.kernel[1001], np.eye(30))
    assert trajectory.rho[1001] == pytest.approx(fresh, rel=1e-12)


def test_the_pass_is_far_below_the_frozen_rho(dmp):
    # The point pass (filtered regressor, gamma 1): the mean rho over 0.5-
    # 4.5 s is near the independent model's 0.012 (UR10 numbers) and at
    # least 20 x below 0.386: the frozen bound's whole error is here.
    _, trajectory, _ = learning_empirical.point_model(1e4)
    mean = trajectory.mean_rho(0.5)
    assert 0.008 < mean < DEFAULT_RLS_GAIN / 20.0
    assert np.max(trajectory.rho) < 0.1


def test_frozen_time_bound_scales_with_one_over_rho(dmp):
    # A = A_0 + K_l rho E_1: K_l*(rho) = K_l*(1) / rho exactly; the binding
    # tick of the point pass (nu constant after the ramp, so no
    # interpolation) reproduces the frozen bound at its rho.  Tolerance:
    # the bisections' rtol 1e-6, twice.
    params, trajectory, _ = learning_empirical.point_model(1e4)
    bound = learning_loop.predicted_boundary(params, trajectory, settle=0.6)
    frozen = critical_gain(replace(params, nu=bound["nu"], rls_gain=bound["rho"]))
    assert bound["K_l"] == pytest.approx(frozen, rel=3e-6)


def _frozen_trajectory(rho, steps, nu=0.75, n=30):
    # One kernel active with weight 1 and gain rho: the frozen phase.
    kernel = np.zeros((steps, n))
    kernel[:, 0] = 1.0
    gain = np.zeros((steps, n))
    gain[:, 0] = rho
    return learning_loop.RhoTrajectory(
        t=np.arange(steps) * 1e-3,
        nu=np.full(steps, nu),
        phase=np.ones(steps),
        rho=np.full(steps, rho),
        resets=(),
        kernel=kernel,
        gain=gain,
    )


@pytest.mark.parametrize("factor", [0.8, 1.5])
def test_the_pass_map_on_a_frozen_phase_is_the_frozen_loop(factor):
    # With one kernel held and a constant gain rho the pass map is the
    # sampled loop of analysis.stability: its deviation from the
    # equilibrium (x = p = offset, f = alpha_z beta_z offset, F = 0) follows
    # A(K_l) exactly, below and above K_l*.  Tolerance: round-off over
    # 3000 products (the two compute the ZOH blocks the same way).
    params = AdmittanceLoopParams(k_env=1e4, nu=0.75, rls_gain=0.02)
    K_l = factor * critical_gain(params)
    steps, offset = 3000, -1e-3
    run = learning_loop.simulate_normal_loop(
        params, _frozen_trajectory(0.02, steps), K_l, np.full(steps, offset)
    )
    A = discrete_model(params, K_l)
    alpha_beta = params.gains.alpha_z * params.gains.beta_z
    state = np.array([-offset, 0.0, -offset, 0.0, -alpha_beta * offset, 0.0])
    F = np.empty(steps)
    for k in range(steps):
        F[k] = -params.k_env * state[0] - params.c_env * state[1]
        state = A @ state
    np.testing.assert_allclose(run.F, F, rtol=1e-7, atol=1e-9 * abs(F[0]))


def test_unilateral_contact_opens_the_loop():
    # A wall 1 mm into the path: far above K_l* the learner pulls the tool
    # off and the force is never a pull (F <= 0 into the wall's normal).
    params = AdmittanceLoopParams(k_env=1e4, nu=0.75, rls_gain=0.02)
    steps = 3000
    run = learning_loop.simulate_normal_loop(
        params,
        _frozen_trajectory(0.02, steps),
        5.0 * critical_gain(params),
        np.full(steps, -1e-3),
        unilateral=True,
    )
    assert np.max(run.F) <= 0.0
    assert np.any(run.F == 0.0)


def test_leg_nu_ramps_to_the_leg_and_back():
    nu = learning_loop.leg_nu([0.15, 0.0], [4.0, 1.0], tau=5.0)
    assert nu.size == 5000
    assert nu[0] == pytest.approx(0.75 / 500)
    assert nu[3999] == pytest.approx(0.75)
    assert nu[-1] == 0.0


def test_bad_inputs_name_themselves():
    with pytest.raises(ValueError, match="durations"):
        learning_loop.leg_nu([0.15], [-1.0], tau=5.0)
    with pytest.raises(ValueError, match="K_l"):
        learning_empirical.run_contact_segment(1e4, -1.0)
    with pytest.raises(ValueError, match="k_env"):
        learning_empirical.point_scenario(math.inf)


@pytest.mark.slow
def test_a_soft_hand_lets_the_tool_run_away_with_the_force_bounded():
    # At 1e2 N/m the force criterion alone counted bounded the runs that
    # carried the tool off the path: the hand does not resist a learned
    # motion along its chord.  At the plan-nu pass map's prediction (about
    # 2240 m/N) the tool is past the runaway distance (100 mm, 5 x the
    # 20 mm offset) from the path within 1.1 s, at 10 N against the 100 N
    # limit (measured: 342 mm off, stopped at 1.1 s); at K_l 30 it stays
    # within 3.6 mm (measured) of the path.  The bound 0.2 x the runaway
    # distance (20 mm, the offset itself) is far above the measured 3.6 mm
    # and far below any run that drifts (29 mm at K_l 100).  Two runs of
    # 5-10 s each.
    k_env = 1e2
    params, trajectory, offset = learning_empirical.point_model(k_env)
    predicted = learning_loop.pass_boundary(
        params, trajectory, offset, feedforward=learning_empirical.FEEDFORWARD
    )
    away = learning_empirical.run_contact_segment(k_env, predicted)
    assert away.ran_away and away.failed and not away.diverged, away
    assert away.peak_force < away.limit, away
    runaway = learning_loop.runaway_distance(0.02)
    assert away.max_distance_m > runaway, away
    bounded = learning_empirical.run_contact_segment(k_env, 30.0)
    assert not bounded.failed, bounded
    assert bounded.max_distance_m < 0.2 * runaway, bounded


def _full_phase_loop_prediction(k_env: float) -> tuple[float, float]:
    """(phase_loop_full's boundary, the plan-nu pass map's it starts from)
    at ``k_env``, as ``kinrefine stability --loop learning`` computes them."""
    params, trajectory, offset = learning_empirical.point_model(k_env)
    guess = learning_loop.pass_boundary(
        params, trajectory, offset, feedforward=learning_empirical.FEEDFORWARD
    )
    loop = learning_empirical.point_phase_loop(k_env, tremor=True, two_axes=True)
    return phase_pass_map.phase_loop_boundary(params, loop, guess), guess


@pytest.mark.slow
def test_the_full_phase_loop_predicts_the_soft_boundary():
    # The phase loop on both normal axes with the hand's tremor against the
    # full stack's bisection at 1e2 N/m with the runaway criterion: bounded
    # at 198, ran away at 235 (the full command's stability.json).  The
    # prediction, measured 235 (on the unsafe side of the bracket by
    # 9 % of its geometric mean), must lie within the goal's 1.5 x of the
    # bracket; the plan-nu pass map (about 2240) is 10 x above it.  About
    # 35 s.
    predicted, guess = _full_phase_loop_prediction(1e2)
    assert 197.6 / 1.5 <= predicted <= 1.5 * 235.0, predicted
    assert guess > 5.0 * 235.0, guess


@pytest.mark.slow
def test_a_stiff_hand_stalls_the_pass_before_the_pass_map_diverges():
    # The gap of issue 14 item 2 at 1e4 and 1e6 N/m: runs above ~1 m/N
    # were counted bounded because their force stayed below the limit, but
    # the stiff hand had stopped the tool before the offset (progress 0.25
    # to 0.75), so the loop the pass map models never ran.  At 1e6 N/m and
    # twice the pass map's boundary (2.27) the force stays at 70 N (limit
    # 1960 N) and the tool stops at progress 0.16 (measured); 0.25, where
    # the offset begins, is the bound, not a fitted number.  At 1e4 N/m
    # the pass completes at 0.6 m/N (reached 0.59) and stalls at 1.0 (0.29),
    # both below the pass map's 2.05: with stalls counted as failures the
    # pass map is above the empirical boundary there (2.8 x, measured), the
    # stall being the phase loop (eq 18) that its planned nu leaves out.
    # Three runs of 4-20 s each.
    stiff = learning_empirical.run_contact_segment(1e6, 2.27)
    assert not stiff.diverged and stiff.stalled, stiff
    assert stiff.progress_reached < 0.25, stiff
    completes = learning_empirical.run_contact_segment(1e4, 0.6)
    stalls = learning_empirical.run_contact_segment(1e4, 1.0)
    assert not completes.failed, completes
    assert stalls.stalled and not stalls.diverged, stalls
    params, trajectory, offset = learning_empirical.point_model(1e4)
    predicted = learning_loop.pass_boundary(
        params, trajectory, offset, feedforward=learning_empirical.FEEDFORWARD
    )
    assert predicted > 2.0 * stalls.K_l, predicted


def test_the_phase_loop_stalls_the_stiff_pass_where_the_stack_does():
    # At 1e6 N/m and K_l ~ 0 nothing is learned: the unlearned offset's
    # pull, through the hand's chord (c_n 0.12 at progress 0.37), cancels
    # the 20 N push along t_p and eq (18) stops the phase.  The stack
    # stopped at progress 0.374 (run_contact_segment(1e6, 1e-6),
    # docs/experiments/stability_learning.md); the model's geometry is
    # computed from the target path, not fitted.  Tolerance 0.005: the
    # stall sits where F . t_p falls to the 1 N deadband, and the pull grows
    # ~300 N per unit progress there, so the run's 0.3 N tremor (not in
    # this noiseless model) moves it by ~0.001, the operator's chord table
    # (steps of 0.0025) by as much.  At K_l 0.2 the stack completes (0.59):
    # the learned offset no longer cancels the push.
    params, _, _ = learning_empirical.point_model(1e6)
    loop = learning_empirical.point_phase_loop(1e6)
    stall = phase_pass_map.simulate_phase_loop(params, loop, 1e-6)
    assert stall.reached == pytest.approx(0.374, abs=0.005)
    assert phase_pass_map.phase_loop_fails(params, loop, 1e-6)
    assert not phase_pass_map.phase_loop_fails(params, loop, 0.2)


@pytest.mark.slow
def test_the_phase_loop_predicts_the_stiff_boundary():
    # The pass map with the phase loop (eq 18 on the modelled hand's force,
    # the learner fed eq 22's d') against the full stack's bisection at
    # 1e6 N/m: completes at 0.401, fails (stalls) at 0.476 (stability.json
    # of the full command, docs/experiments/stability_learning.md).  The
    # prediction must fall in that bracket; the lower end has the
    # bisection's rtol (5 %) as slack, as phase_loop_boundary returns the
    # largest gain it found completing.  The plan-nu pass map predicts 1.13
    # there, outside.  About 10 s.
    params, trajectory, offset = learning_empirical.point_model(1e6)
    guess = learning_loop.pass_boundary(
        params, trajectory, offset, feedforward=learning_empirical.FEEDFORWARD
    )
    predicted = phase_pass_map.phase_loop_boundary(
        params, learning_empirical.point_phase_loop(1e6), guess
    )
    assert 0.401 / 1.05 <= predicted <= 0.476, predicted
    assert guess > 0.476, guess


@pytest.mark.slow
def test_the_full_phase_loop_predicts_the_10_4_boundary():
    # The phase loop on both normal axes with the hand's tremor (the run's
    # own seeded realization) against the full stack's bisection at
    # 1e4 N/m: completes at 0.724, fails (stalls) at 0.861 (the full
    # command's stability.json).  The prediction must fall in that bracket,
    # the lower end with the bisection's rtol (5 %) as slack.  It rests on
    # the noise: other seeds give 0.66-0.76, the noiseless model 1.07
    # (docs/experiments/stability_learning.md); the plan-nu pass map 2.05.
    # About 15 s.
    predicted, _ = _full_phase_loop_prediction(1e4)
    assert 0.724 / 1.05 <= predicted <= 0.861, predicted


def test_the_learning_loop_cli_refuses_another_variant(tmp_path, capsys):
    import argparse

    from kinrefine.analysis.stability_cli import add_stability_parser, command_stability

    parser = argparse.ArgumentParser()
    add_stability_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(
        ["stability", "--loop", "learning", "--variant", "a", "--out", str(tmp_path)]
    )
    assert command_stability(args) == 2
    assert "--loop learning is variant b" in capsys.readouterr().out
    assert not any(tmp_path.iterdir())
