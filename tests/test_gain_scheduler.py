"""The online gain scheduler: estimator, gain, LeafSystem, and the jump."""

import math
from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from kinrefine.analysis.admittance_loop import DEFAULT_RLS_GAIN, AdmittanceLoopParams
from kinrefine.analysis.phase_loop import critical_gain as phase_critical_gain
from kinrefine.analysis.phase_loop import loop_model, ur10_tangent
from kinrefine.analysis.stability import (
    critical_gain,
    critical_gain_closed_form,
    simulate_stiffness_jump,
    spectral_radius,
)
from kinrefine.systems.gain_scheduler import (
    GainScheduler,
    GainSchedulerParams,
    LearningBound,
    LoopModel,
    PhaseSchedule,
    critical_gain_estimate,
    estimator_step,
    initial_estimator_state,
    scheduled_gain,
    stiffness_estimate,
)
from kinrefine.systems.phase_bound import PhaseLoopModel, delayed_crossing_gain


@pytest.fixture(scope="module")
def params():
    return AdmittanceLoopParams()


def _model(params):
    return LoopModel(k_robot=params.k_robot, omega_n=params.omega_n)


def test_gain_estimate_is_the_analysis_closed_form(params):
    assert LoopModel().rls_gain == pytest.approx(DEFAULT_RLS_GAIN, rel=1e-12)
    assert LoopModel().omega_n == pytest.approx(params.omega_n, rel=1e-12)
    model = _model(params)
    for k_env in (1e2, 3e3, 1e5, 1e7):
        for nu in (1.0, -0.4):
            dut = critical_gain_estimate(k_env, nu, model)
            expected = critical_gain_closed_form(replace(params, k_env=k_env, nu=nu))
            # The same formula written twice (systems must not import analysis).
            assert dut == pytest.approx(expected, rel=1e-12)
    assert critical_gain_estimate(1e4, 0.0, model) == 0.0
    assert critical_gain_estimate(0.0, 1.0, model) == math.inf


def test_default_margin_is_where_the_loop_learns_fastest(params):
    # The dominant radius over K / K*: its minimum (fastest decay) lies at
    # 0.085 for soft and stiff contacts alike (the loop is self-similar).
    factors = np.linspace(0.04, 0.3, 27)
    for k_env in (2e3, 1e5):
        dut = replace(params, k_env=k_env)
        K_star = critical_gain(dut)
        radii = [spectral_radius(dut, f * K_star) for f in factors]
        best = factors[int(np.argmin(radii))]
        assert 0.07 <= best <= 0.11
    assert GainSchedulerParams().margin == 0.1


def test_estimator_identifies_stiffness_and_tracks_a_jump():
    dut = GainSchedulerParams()
    state = initial_estimator_state(dut)
    assert stiffness_estimate(state, dut) == pytest.approx(1e5, rel=1e-12)
    x_surface = 2e-3  # unknown to the estimator: differences remove it
    x = np.linspace(2.5e-3, 3.5e-3, 1001)  # 1 um per tick
    for xi in x:
        state = estimator_step(state, xi, -3e3 * (xi - x_surface), dut)
    # Noise-free samples (one per 10 ticks): only the prior is left, its
    # weight 0.1 dz^2 forgotten by 0.9^100 against 100 dz^2 of data: 3e-8.
    assert stiffness_estimate(state, dut) == pytest.approx(3e3, rel=1e-5)
    for xi in x[::-1]:
        state = estimator_step(state, xi, -3e4 * (xi - x_surface), dut)
    # The first sample after the jump mixes the two; 0.9^n forgets it.
    assert stiffness_estimate(state, dut) == pytest.approx(3e4, rel=1e-3)


def test_dead_zone_and_free_space():
    dut = GainSchedulerParams()
    state = estimator_step(initial_estimator_state(dut), 0.0, 0.0, dut)
    # Motions below the dead zone change nothing, however long they last
    # (no wind-up): the reference point stays where it was accepted.
    for xi in np.linspace(0.0, 0.9 * dut.dead_zone, 500):
        state = estimator_step(state, xi, -1e9 * xi, dut)
    np.testing.assert_array_equal(
        state, estimator_step(initial_estimator_state(dut), 0.0, 0.0, dut)
    )
    # Free space: dF = 0, the estimate falls to the floor (the operator's hand).
    for xi in np.linspace(0.0, 1e-3, 200):
        state = estimator_step(state, xi, 0.0, dut)
    assert stiffness_estimate(state, dut) == dut.minimum_stiffness
    with pytest.raises(ValueError, match="margin"):
        GainSchedulerParams(margin=1.0)


def test_leaf_system_matches_the_pure_functions(params):
    dut_params = GainSchedulerParams(model=_model(params))
    builder = DiagramBuilder()
    dut = builder.AddSystem(GainScheduler(dut_params))
    t = np.array([0.0, 0.2, 0.4])
    x = np.array([[0.0, 1e-3, 0.5e-3]])
    x_source = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.FirstOrderHold(t, x))
    )
    F_source = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.FirstOrderHold(t, -5e3 * x))
    )
    nu = builder.AddSystem(ConstantVectorSource([0.7]))
    builder.Connect(x_source.get_output_port(), dut.GetInputPort("x"))
    builder.Connect(F_source.get_output_port(), dut.GetInputPort("F"))
    builder.Connect(nu.get_output_port(), dut.GetInputPort("nu"))
    K_log = LogVectorOutput(dut.GetOutputPort("K_l"), builder, publish_period=1e-3)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.4)
    log = K_log.FindLog(simulator.get_context())
    # The same estimator by hand, one step per tick, the gain from the state
    # before the tick's update (a publish at t sees the state of t).
    state = initial_estimator_state(dut_params)
    expected = []
    for tick in log.sample_times():
        k_hat = stiffness_estimate(state, dut_params)
        expected.append(scheduled_gain(k_hat, 0.7, dut_params))
        xi = np.interp(tick, t, x[0])
        state = estimator_step(state, xi, -5e3 * xi, dut_params)
    np.testing.assert_allclose(log.data()[0], expected, rtol=1e-9)
    context = dut.GetMyContextFromRoot(simulator.get_context())
    assert dut.GetOutputPort("k_env_hat").Eval(context)[0] == pytest.approx(
        5e3, rel=1e-6
    )


def test_scheduled_gain_survives_a_tenfold_stiffening(params):
    k_soft, k_stiff = 2e3, 2e4
    scheduled = simulate_stiffness_jump(
        params, "scheduled", k_before=k_soft, k_after=k_stiff
    )
    free_tuned = 0.1 * critical_gain(replace(params, k_env=800.0))
    soft_half = 0.5 * critical_gain(replace(params, k_env=k_soft))
    safe = 0.1 * critical_gain(replace(params, k_env=k_stiff))
    runs = {
        name: simulate_stiffness_jump(params, K, k_before=k_soft, k_after=k_stiff)
        for name, K in (("free", free_tuned), ("soft_half", soft_half), ("safe", safe))
    }
    # After the jump (t = 6 s) the scheduled loop decays (last second
    # against the first: 3e-3 measured), the gains tuned for free guiding
    # (2.2 K*) and for the soft contact at half its K* (4.4 K*) grow.
    assert scheduled.growth(6.0, 12.0) < 0.05
    assert runs["free"].growth(6.0, 12.0) > 10.0
    assert runs["soft_half"].growth(6.0, 12.0) > 1e3
    # The estimate is the true stiffness, before and after.
    assert scheduled.k_env_hat[5999] == pytest.approx(k_soft, rel=1e-3)
    assert scheduled.k_env_hat[-1] == pytest.approx(k_stiff, rel=1e-3)
    # On the soft contact the scheduled gain learns faster than the fixed
    # gain that is safe for the stiff one (3.3 s to 10 % against > 6 s), and
    # as fast as it on the stiff contact (2.7 s against 2.5 s).
    soft_scheduled = scheduled.settling_time(0.0, 6.0)
    assert soft_scheduled < 4.0
    assert runs["safe"].settling_time(0.0, 6.0) > 1.5 * soft_scheduled
    assert scheduled.settling_time(6.0, 12.0) < 1.2 * runs["safe"].settling_time(
        6.0, 12.0
    )


# ------------------------------------------ the recalibrated schedule
def test_learning_bound_interpolates_in_log_log_and_stays_safe_outside():
    bound = LearningBound(k_env=(1e2, 1e4), K_l=(10.0, 0.01), nu_ref=0.5)
    # At the knots exactly; between them a straight line in log-log (the
    # geometric mean at the geometric middle).
    assert bound(1e2, 0.5) == 10.0
    assert bound(1e4, 0.5) == pytest.approx(0.01, rel=1e-12)
    assert bound(1e3, 0.5) == pytest.approx(math.sqrt(10.0 * 0.01), rel=1e-12)
    # Below the grid the first value (K_l* falls with k_env: safe); above it
    # a 1 / k_env fall.
    assert bound(1.0, 0.5) == 10.0
    assert bound(1e5, 0.5) == pytest.approx(0.001, rel=1e-12)
    # nu: proportional below nu_ref (K_l* grows like nu^0.6: safe), held
    # above it, 0 at rest.
    assert bound(1e2, 0.25) == pytest.approx(5.0, rel=1e-12)
    assert bound(1e2, -2.0) == 10.0
    assert bound(1e2, 0.0) == 0.0
    for bad, match in (
        ({"k_env": (1e2, 1e2), "K_l": (1.0, 1.0)}, "increasing"),
        ({"k_env": (1e2,), "K_l": (1.0, 2.0)}, "equally long"),
        ({"k_env": (1e2,), "K_l": (0.0,)}, "K_l"),
        ({"k_env": (1e2,), "K_l": (1.0,), "nu_ref": float("nan")}, "nu_ref"),
    ):
        with pytest.raises(ValueError, match=match):
            LearningBound(**bad)


def test_phase_bound_is_the_phase_loops_closed_form_and_near_its_eigenvalues():
    # The closed form the scheduler keeps under is the analysis' own (one
    # source); against the sampled model's exact k1* it is within 25 % on
    # 1e3-1e7 N/m (docs/stability_phase.md: 3-23 %).
    for k_env in (1e3, 1e4, 1e5, 1e6, 1e7):
        params = ur10_tangent(k_env)
        closed = delayed_crossing_gain(k_env, loop_model(params))
        assert closed == pytest.approx(phase_critical_gain(params), rel=0.25)
    model = loop_model(ur10_tangent())
    assert delayed_crossing_gain(0.0, model) == math.inf
    with pytest.raises(ValueError, match="k_env"):
        delayed_crossing_gain(-1.0, model)
    with pytest.raises(ValueError, match="loop_delay_ticks"):
        PhaseLoopModel(
            k_robot=1.0, c_robot=1.0, mass=1.0, path_speed=1.0, loop_delay_ticks=0
        )


def test_phase_schedule_keeps_free_space_gains_and_halves_k1_star_in_contact():
    model = loop_model(ur10_tangent())
    schedule = PhaseSchedule(model, margin=0.5, k1_max=0.03, k2_max=0.2)
    # The hand (800 N/m): k1* is far above the operator's k1, nothing changes.
    assert schedule.gains(800.0) == (0.03, 0.2)
    # A rigid contact: half the bound, k2 lowered in the same ratio.
    k1_star = delayed_crossing_gain(1e6, model)
    assert 0.5 * k1_star < 0.03
    k1, k2 = schedule.gains(1e6)
    assert k1 == pytest.approx(0.5 * k1_star, rel=1e-12)
    assert k2 == pytest.approx(0.2 * k1 / 0.03, rel=1e-12)
    with pytest.raises(ValueError, match="margin"):
        PhaseSchedule(model, margin=1.0)


def test_three_dimensional_estimator_finds_the_stiffness_along_the_motion():
    # A spring of 3e4 N/m about an unknown rest point, moved along a
    # direction that is not an axis: dx . dF / |dx|^2 = -k exactly.
    params = GainSchedulerParams(dimension=3, dead_zone=1e-6, forgetting=0.9)
    rest = np.array((0.3, -0.1, 0.2))
    direction = np.array((1.0, 2.0, -2.0)) / 3.0
    state = initial_estimator_state(params)
    for step in range(40):
        x = rest + 1e-4 * step * direction
        state = estimator_step(state, x, -3e4 * (x - rest), params)
    # The prior's weight (0.1 dead_zone^2 at 1e5 N/m) forgotten by 0.9^39.
    assert stiffness_estimate(state, params) == pytest.approx(3e4, rel=1e-6)


def test_leaf_system_outputs_the_phase_gains():
    model = loop_model(ur10_tangent())
    params = GainSchedulerParams(
        dimension=3,
        phase=PhaseSchedule(model, k1_max=0.03, k2_max=0.2),
        learning_bound=LearningBound(k_env=(1e2, 1e6), K_l=(1.0, 1e-3)),
        initial_stiffness=1e6,
    )
    builder = DiagramBuilder()
    scheduler = builder.AddSystem(GainScheduler(params))
    for name, value in (("F", np.zeros(3)), ("x", np.zeros(3)), ("nu", [1.0])):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), scheduler.GetInputPort(name))
    diagram = builder.Build()
    context = scheduler.GetMyContextFromRoot(diagram.CreateDefaultContext())
    # Before any motion the estimate is the (stiff) prior.
    k1, k2 = scheduler.GetOutputPort("phase_gains").Eval(context)
    assert (k1, k2) == pytest.approx(params.phase.gains(1e6), rel=1e-12)
    assert scheduler.GetOutputPort("K_l").Eval(context)[0] == pytest.approx(
        params.margin * 1e-3, rel=1e-12
    )
    with pytest.raises(ValueError, match="dimension"):
        GainSchedulerParams(dimension=2)


def test_pass_fraction_caps_the_gain_where_passes_stop_converging():
    bound = LearningBound(k_env=(1e2, 1e6), K_l=(100.0, 1e-4))
    params = GainSchedulerParams(margin=0.5, learning_bound=bound, pass_fraction=0.5)
    gains = params.model.gains
    # At the hand the within-pass bound allows more than passes converge
    # under: the cap, kappa 0.5 against the estimate, times min(|nu|, 1).
    cap = gains.alpha_z * gains.beta_z * 0.5 / 800.0
    assert scheduled_gain(800.0, 0.5, params) == pytest.approx(0.5 * cap, rel=1e-12)
    assert scheduled_gain(800.0, 3.0, params) == pytest.approx(cap, rel=1e-12)
    # Where the within-pass bound is the smaller, it binds.
    uncapped = replace(params, pass_fraction=None)
    assert scheduled_gain(1e6, 1.0, params) == scheduled_gain(1e6, 1.0, uncapped)
    with pytest.raises(ValueError, match="pass_fraction"):
        replace(params, pass_fraction=0.0)
