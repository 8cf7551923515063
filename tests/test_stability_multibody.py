"""The variant (b) loop around a UR10 plant against the reduced model."""

import math
from dataclasses import replace

import numpy as np
import pytest

from kinrefine.analysis.admittance_loop import (
    DEFAULT_RLS_GAIN,
    UR10_NORMAL_STIFFNESS,
    AdmittanceLoopParams,
)
from kinrefine.analysis.stability import critical_gain
from kinrefine.analysis.stability_multibody import (
    DEFAULT_FORCING_OFFSET,
    TIME_DOMAIN_K_ENV,
    MultibodyLoop,
    MultibodyLoopOptions,
    compare_with_reduced,
    confirm_multibody_in_time_domain,
    diagram_state,
    simulate_multibody_loop,
    stability_map_multibody,
)

K_ENV_DECADES = (1e2, 1e3, 1e4, 1e5, 1e6)


@pytest.fixture(scope="module")
def loop():
    return MultibodyLoop(AdmittanceLoopParams())


def test_operating_point_is_an_equilibrium(loop):
    x0 = loop.operating_point
    # 12 plant states, CDMP [p, z], f, the IK's hold, one sensor hold.
    assert loop.size == 12 + 2 + 1 + 1 + 1
    for k_env in (1e3, 1e6):
        update = loop.float_update(k_env, 1e-3, x0)
        # Gravity is compensated with the plant's own model: only round-off
        # of the inverse dynamics (torques ~1e2 N m, 1e-16 relative) remains.
        np.testing.assert_allclose(update, x0, atol=1e-12)


@pytest.mark.parametrize("k_env", [1e3, 1e5])
def test_jacobian_matches_central_differences(loop, k_env):
    rng = np.random.default_rng(int(k_env))
    x0 = loop.operating_point
    # Perturb around the operating point: q by 1e-4 rad, v by 1e-3 rad/s,
    # the loop's scalars by amounts that move F by ~1 N.
    scale = np.concatenate(([1e-4] * 6, [1e-3] * 6, [1e-4, 1e-3, 1e-3, 1e-4, 1.0]))
    state = x0 + rng.normal(size=x0.size) * scale
    K_l = 1e-3
    jacobian = loop.jacobian(k_env, K_l, state=state)
    finite = np.empty_like(jacobian)
    for j, h in enumerate(1e-3 * scale):
        up, down = state.copy(), state.copy()
        up[j] += h
        down[j] -= h
        finite[:, j] = (
            loop.float_update(k_env, K_l, up) - loop.float_update(k_env, K_l, down)
        ) / (2.0 * h)
    # Central differences on the nonlinear map: the truncation h^2 |x'''|
    # (h = 1e-7 rad) is ~1e-14 relative; the round-off of the update,
    # ~1e-16 of the state over h, leaves ~1e-9 of the largest entry (the
    # force row, k_env per metre): measured 1e-9, asserted 1e-8 of it.
    np.testing.assert_allclose(
        finite, jacobian, rtol=1e-6, atol=1e-8 * np.abs(jacobian).max()
    )
    # The gain enters one entry: the learner's row, the last hold's column.
    A0, E = loop.parts(k_env)
    (row, col), *rest = np.argwhere(np.abs(E) > 1e-12)
    assert not rest
    assert E[row, col] == pytest.approx(DEFAULT_RLS_GAIN, rel=1e-12)
    # The learner alone is a pure integrator at K_l = 0.
    assert np.max(np.abs(np.linalg.eigvals(A0))) == pytest.approx(1.0, abs=1e-9)


def test_robot_stiffness_is_that_of_the_stiff_arm(loop):
    # stiff_arm's docstring rounds the z value of tcp_compliance to 1.5e5.
    assert loop.robot_stiffness == pytest.approx(UR10_NORMAL_STIFFNESS, rel=0.03)
    assert loop.reduced_params().k_robot == loop.robot_stiffness


def test_critical_gain_of_the_ur10_matches_the_reduced_model(loop):
    table = compare_with_reduced(K_ENV_DECADES, loop=loop)
    # The criterion is 10 %.  What remains is timing: the IK's
    # extra tick (-1 % by closed form d) against the plant's semi-implicit
    # Euler (which lags less than the reduced model's exact ZOH): -0.4 to
    # -0.5 % measured; 2 % leaves room for a change of Drake's integrator.
    np.testing.assert_allclose(table.ratio, 1.0, atol=0.10)
    np.testing.assert_allclose(table.ratio, 1.0, atol=0.02)
    # The series-spring shape survives on the full arm: it falls like
    # 1 / k_env and levels off at k_robot.
    assert np.all(np.diff(table.multibody) < 0.0)
    k_eff = table.k_env * loop.robot_stiffness / (table.k_env + loop.robot_stiffness)
    assert np.ptp(np.log(table.multibody * k_eff)) < 0.15


def test_spectral_radius_map_crosses_one_at_the_critical_gain(loop):
    k_env = np.array([3e3, 3e5])
    K_star = np.array([loop.critical_gain(k) for k in k_env])
    factors = np.array([0.9, 0.99, 1.01, 1.1])
    radii = np.array(
        [
            stability_map_multibody([k], factors * K, loop=loop)[0]
            for k, K in zip(k_env, K_star)
        ]
    )
    np.testing.assert_array_equal(radii < 1.0, [[True, True, False, False]] * 2)


def test_free_space_and_a_stiffer_joint_loop():
    options = MultibodyLoopOptions(bandwidth_hz=10.0)
    dut = MultibodyLoop(AdmittanceLoopParams(), options)
    # k_robot scales with wn^2: a 10 Hz loop is four times softer.
    assert dut.robot_stiffness == pytest.approx(UR10_NORMAL_STIFFNESS / 4, rel=0.03)
    assert dut.critical_gain(0.0) == math.inf
    reduced = dut.reduced_params(replace(dut.params, k_env=1e5))
    assert dut.critical_gain(1e5) / critical_gain(reduced) == pytest.approx(
        1.0, abs=0.02
    )
    assert diagram_state(dut.diagram.CreateDefaultContext()).size == 17


@pytest.mark.slow
@pytest.mark.parametrize("k_env", TIME_DOMAIN_K_ENV)
def test_nonlinear_ur10_loop_is_bounded_below_and_diverges_above_critical(loop, k_env):
    dut = confirm_multibody_in_time_domain(k_env, (0.8, 1.2), loop=loop)
    bounded, divergent = dut.checks
    # The default half decade of predicted envelope change between the
    # windows: ratios exp(-0.21 s^-1 x 6.3 s) = 0.27 and 10^0.5 = 3.2
    # predicted, 0.24-0.26 and 3.1-3.3 measured; the verdict needs only
    # the side of 1, the bounds leave a factor 2 for the measurement.
    assert not bounded.divergent and bounded.envelope_ratio < 0.5
    assert divergent.divergent and divergent.envelope_ratio > 2.0
    for check in dut.checks:
        # The envelope's rate is the linearisation's dominant eigenvalue's:
        # measured within 1-8 % (the window maxima carry the faster modes'
        # remainder and the 10 ms log); 10 % as for the reduced loop.
        assert check.observed_rate == pytest.approx(check.predicted_rate, rel=0.1)
    # The simulated gains are those of the diagram's own K_l*, which is the
    # reduced model's to 0.5 % (test above).
    assert bounded.K_l == pytest.approx(0.8 * dut.critical_gain, rel=1e-12)
    # One dominant period (CDMP, 4.8-5.1 rad/s at 1.2 K_l*) per window.
    assert 1.2 < dut.window < 1.35


def test_perturbation_presses_with_k_eff_times_the_offset(loop):
    # Without learning the forcing offset is a path step of 0.1 mm: the arm
    # settles where the robot and environment springs balance, with the
    # force k_eff x offset (the series springs of the reduced model, k_robot
    # from tcp_compliance).
    k_env = 1e4
    run = simulate_multibody_loop(k_env, 0.0, 3.0, params=loop.params)
    k_eff = k_env * loop.robot_stiffness / (k_env + loop.robot_stiffness)
    # F is the force on the tool: negative, pushing it out.  After 3 s the
    # critically damped CDMP (4.8 rad/s) has (1 + w_c t) exp(-w_c t) = 8e-6
    # of its step left; measured 1.1e-5 off k_eff x offset.
    assert run.F[-1] == pytest.approx(-k_eff * DEFAULT_FORCING_OFFSET, rel=1e-4)


@pytest.mark.slow
def test_station_arm_confirms_the_analysis_diagram(loop):
    # The stiff arm of ur10-assembly in place of the analysed chain: Drake's
    # DifferentialInverseKinematicsIntegrator instead of the IK's
    # linearisation, torque saturation, and the learner reading the wrist
    # F/T sensor (tool load compensated, the peg's inertia in it).  A
    # quarter decade only (two runs at ~1.2 ms per tick): predicted ratios
    # 0.52 and 1.78, measured 0.47 and 1.82 (the analysis diagram's 0.466
    # and 1.813: the two chains agree to 0.5 %).
    dut = confirm_multibody_in_time_domain(
        1e4, (0.8, 1.2), loop=loop, growth_decades=0.25, arm="station"
    )
    bounded, divergent = dut.checks
    assert not bounded.divergent and bounded.envelope_ratio < 0.7
    assert divergent.divergent and divergent.envelope_ratio > 1.4
    # The growing envelope's rate is the linearisation's (3.8 % measured);
    # the decaying one's second window still carries the faster modes'
    # remainder over so short a run (16 % measured, 8 % over half a decade).
    assert divergent.observed_rate == pytest.approx(divergent.predicted_rate, rel=0.1)
    assert bounded.observed_rate == pytest.approx(bounded.predicted_rate, rel=0.25)
    with pytest.raises(ValueError, match="arm must be one of"):
        simulate_multibody_loop(1e4, 0.0, 0.1, arm="panda")
