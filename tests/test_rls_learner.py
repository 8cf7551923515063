"""The recursive learner of eqs (25)-(26) with the CDMP, robot-free.

The harness replaces robot and operator by an ideal operator who holds the
tool exactly on the target path at the current progress, so the
displacement of eq (21) is d = target(progress) - desired pose.  That
isolates the learner's own loop (docs/method.md: the weights act on the pose
through the transformation system's lag).
"""

import math
from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from kinrefine.diagrams.metrics import forward_reverse_consistency
from kinrefine.models.quaternions import quat_exp, quat_log, quat_multiply
from kinrefine.systems.cdmp_system import BidirectionalCdmp
from kinrefine.systems.rls_learner import (
    RlsCore,
    RlsLearner,
    RlsParams,
    displacement_gain,
    rls_step,
    wrench_gain,
)

DT = 1e-3


def _offset(progress):
    """Target offset: 15 mm in y over the middle, 8 mm in x at the end."""
    bump = max(0.0, 1.0 - ((progress - 0.5) / 0.25) ** 2) ** 3
    ramp = min(1.0, max(0.0, (progress - 0.6) / 0.4))
    ramp = ramp**3 * (10 - 15 * ramp + 6 * ramp**2)
    return np.array((0.008 * ramp, 0.015 * bump, 0.0)), np.array(
        (0.0, 0.0, 0.05 * bump)
    )


class IdealOperator(LeafSystem):
    """d of eq (21) for a tool held exactly on the target path."""

    def __init__(self, dmp):
        super().__init__()
        self._dmp = dmp
        self._p = self.DeclareVectorInputPort("p_WD", 3)
        self._q = self.DeclareVectorInputPort("quaternion_WD", 4)
        self._progress = self.DeclareVectorInputPort("progress", 1)
        self._reference = dmp.rollout(DT, 1.0, duration=dmp.tau)
        self.DeclareVectorOutputPort("d", 6, self._calc)

    def target(self, progress):
        r = self._reference
        k = int(np.clip(np.searchsorted(r.progress, progress), 0, r.t.size - 1))
        offset_p, half_rotvec = _offset(progress)
        return r.p[k] + offset_p, quat_multiply(quat_exp(half_rotvec), r.q[k])

    def _calc(self, context, output):
        p_target, q_target = self.target(float(self._progress.Eval(context)[0]))
        q_d = self._q.Eval(context)
        conj = q_d * np.array((1.0, -1.0, -1.0, -1.0))
        output.SetFromVector(
            np.concatenate(
                (
                    p_target - self._p.Eval(context),
                    quat_log(quat_multiply(q_target, conj)),
                )
            )
        )


def _run(dmp, times, values, duration, params):
    builder = DiagramBuilder()
    cdmp = builder.AddSystem(BidirectionalCdmp(dmp, time_step=DT))
    learner = builder.AddSystem(RlsLearner(dmp, params, time_step=DT))
    operator = builder.AddSystem(IdealOperator(dmp))
    knots = np.array((*times, duration + 1.0))
    nu = builder.AddSystem(
        TrajectorySource(
            PiecewisePolynomial.ZeroOrderHold(knots, np.array([(*values, values[-1])]))
        )
    )
    builder.Connect(nu.get_output_port(), cdmp.get_nu_input_port())
    builder.Connect(nu.get_output_port(), learner.GetInputPort("nu"))
    builder.Connect(learner.GetOutputPort("weights"), cdmp.get_weights_input_port())
    for name in ("kernel_vector", "direction"):
        builder.Connect(cdmp.GetOutputPort(name), learner.GetInputPort(name))
    for name in ("p_WD", "quaternion_WD", "progress"):
        builder.Connect(cdmp.GetOutputPort(name), operator.GetInputPort(name))
    builder.Connect(operator.GetOutputPort("d"), learner.GetInputPort("d"))
    trace = LogVectorOutput(
        learner.GetOutputPort("P_trace"), builder, publish_period=DT
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    context = learner.GetMyContextFromRoot(simulator.get_context())
    return learner, context, operator, trace.FindLog(simulator.get_context()).data()[0]


def _error_to_target(policy, operator):
    rollout = policy.rollout(DT, 1.0, duration=1.2 * policy.tau)
    errors = [
        np.linalg.norm(p - operator.target(min(s, 1.0))[0])
        for p, s in zip(rollout.p, rollout.progress)
    ]
    return float(np.sqrt(np.mean(np.square(errors)))), float(
        np.linalg.norm(rollout.p[-1] - operator.target(1.0)[0])
    )


# Forward 0 -> 1 (6 s, past the end), back to the start, forward again.
PASSES = ((0.0, 6.0, 12.0), (1.0, -1.0, 1.0), 18.0)


@pytest.fixture(scope="module")
def refined(dmp):
    params = RlsParams(K_l=tuple(displacement_gain(dmp.gains, 0.5)))
    learner, context, operator, trace = _run(dmp, *PASSES, params)
    return learner, context, operator, trace


@pytest.mark.slow
def test_learning_converges_to_the_target(dmp, refined):
    learner, context, operator, _ = refined
    before_rms, before_end = _error_to_target(dmp, operator)
    after_rms, after_end = _error_to_target(learner.refined_policy(context), operator)
    # The run is deterministic.  Measured: 7.14 -> 1.51 mm RMS after three
    # passes (forward, back, forward) with the filtered regressor at
    # kappa = 0.5; 30 % leaves room for LAPACK differences between machines
    # and fails if the learner loses half of its effect.
    assert before_rms > 5e-3
    assert after_rms < 0.3 * before_rms
    # The end pose moves with the rest: the phase stops at the end, where
    # x(s_end) is not zero (measured 8.0 -> 0.27 mm).
    assert before_end > 7e-3
    assert after_end < 1e-3


@pytest.mark.slow
def test_the_papers_regressor_diverges_where_the_filtered_one_converges(dmp, refined):
    """Eq (25) with x(s) ignores the transformation system's lag (docs/method.md):
    at kappa = 1 the first pass is good (1.2 mm) and the next ones undo it
    (measured 15.5 mm after the three passes); the filtered regressor
    converges (1.51 mm)."""
    learner, context, operator, _ = refined
    filtered_rms, _ = _error_to_target(learner.refined_policy(context), operator)
    params = RlsParams(K_l=tuple(displacement_gain(dmp.gains, 1.0)), regressor="kernel")
    kernel, kernel_context, _, _ = _run(dmp, *PASSES, params)
    kernel_rms, _ = _error_to_target(kernel.refined_policy(kernel_context), operator)
    assert kernel_rms > 3.0 * filtered_rms


@pytest.mark.slow
@pytest.mark.parametrize(
    ("kappa", "measured"),
    [(0.8, 0.42e-3), (1.0, 0.41e-3)],
)
def test_the_augmented_error_converges_at_high_gain(dmp, refined, kappa, measured):
    """Monopoli's augmented error removes the double counting of updates
    inside the lag (module docstring): kappa = 0.8 and 1 converge, where the
    filtered regressor diverges above ~0.5, and beat it at 0.5.

    Measured after the three passes: 0.42 mm (kappa 0.8; 0.89, 0.58 mm
    after passes 1, 2) and 0.41 mm (kappa 1), end 0.23 and 0.24 mm, against
    1.51 mm for the filtered regressor at kappa 0.5 and 8.0 mm for it at
    kappa 0.8.  The bounds leave 50 % for other machines' round-off.
    """
    learner, context, operator, _ = refined
    filtered_rms, _ = _error_to_target(learner.refined_policy(context), operator)
    params = RlsParams(
        K_l=tuple(displacement_gain(dmp.gains, kappa)), regressor="augmented"
    )
    augmented, augmented_context, _, trace = _run(dmp, *PASSES, params)
    policy = augmented.refined_policy(augmented_context)
    rms, end = _error_to_target(policy, operator)
    assert rms < 1.5 * measured
    assert rms < 0.5 * filtered_rms
    assert end < 0.5e-3
    assert trace.max() <= dmp.num_kernels * params.gamma * (1.0 + 1e-12)
    # The refined CDMPs stay one path.
    deviation = forward_reverse_consistency(policy)
    assert deviation.position_max < 1e-3


@pytest.mark.slow
def test_the_filtered_regressor_diverges_at_high_gain(dmp, refined):
    """The double counting the augmented error removes: the filtered
    regressor at kappa = 0.8 gets worse pass after pass (measured 6.46,
    7.36, 8.00 mm) where it converges at 0.5 (3.46, 2.61, 1.51 mm)."""
    learner, context, operator, _ = refined
    filtered_rms, _ = _error_to_target(learner.refined_policy(context), operator)
    params = RlsParams(K_l=tuple(displacement_gain(dmp.gains, 0.8)))
    high, high_context, _, _ = _run(dmp, *PASSES, params)
    high_rms, _ = _error_to_target(high.refined_policy(high_context), operator)
    assert high_rms > 3.0 * filtered_rms


def test_augmented_error_is_d_while_the_weights_are_constant(dmp):
    """psi, the applied forcing through the lag, is phi^T W for constant W:
    the correction (psi - phi^T W) / (alpha_z beta_z c) vanishes, so eps = d
    and the first update of a leg is the filtered regressor's."""
    params = RlsParams(K_l=(0.0,) * 6, regressor="augmented")
    core = RlsCore(dmp, params, DT)
    state = core.initial_state()
    assert core.size == state.size
    rng = np.random.default_rng(3)
    W = dmp.forward.W + 50.0 * rng.standard_normal(dmp.forward.W.shape)
    state[: W.size] = W.ravel()
    s = 1.0
    for _ in range(2000):
        s *= 0.999
        core.update(
            state,
            0.7,
            1.0,
            lambda s=s: dmp.kernels.forcing_vector(s),
            lambda: np.zeros(6),
            np.zeros(6),
        )
    psi = state[core._psi]
    phi = state[core._phi]
    assert np.abs(psi).max() > 10.0  # the filters did run
    np.testing.assert_allclose(psi, phi @ W, rtol=1e-12, atol=1e-12 * np.abs(psi).max())
    # A turn resets psi with phi.
    core.update(state, -0.7, 1.0, lambda: dmp.kernels.forcing_vector(s), None, None)
    assert not np.any(state[core._psi]) and not np.any(state[core._psi_rate])
    assert not np.any(state[core._phi])


@pytest.mark.slow
def test_resynchronisation_keeps_one_path_end_to_end(refined):
    learner, context, _, _ = refined
    policy = learner.refined_policy(context)
    # Each CDMP from rest where the other comes to rest, over 1.5 tau so the
    # settling onto the refined end pose is included, compared both ways
    # (a Hausdorff distance).  Measured 0.21 mm and 0.008 deg; the issue's
    # bound is 1 mm and 0.5 deg.
    deviation = forward_reverse_consistency(policy)
    assert deviation.position_max < 1e-3
    assert math.degrees(deviation.orientation_max) < 0.5
    # Two sign changes of nu, two refits of the CDMP that takes over.
    assert learner.GetOutputPort("resynchronisations").Eval(context)[0] == 2


def test_resynchronisation_covers_the_settling_after_tau(dmp):
    """A refined end pose is reached after tau; the refit re-times it in."""
    n = dmp.num_kernels
    x_end = dmp.kernels.forcing_vector(dmp.gains.phase_at_end)
    last = np.argsort(-x_end)[:3]
    ab = dmp.gains.alpha_z * dmp.gains.beta_z
    W = dmp.forward.W.copy()
    # Move the forward CDMP's end equilibrium by 8 mm in y and 3 deg about x.
    W[last, 1] += ab * 0.008 / x_end[last].sum()
    W[last, 3] += ab * math.radians(3.0) / x_end[last].sum()
    moved = replace(dmp, forward=replace(dmp.forward, W=W))
    _, p, _ = moved.path_samples(1, 2001, duration_factor=2.0)
    # Measured: the forward path still moves 2.8 mm after tau.
    assert np.linalg.norm(p[-1] - p[1000]) > 2e-3
    dut = moved.resynchronised(1)
    deviation = forward_reverse_consistency(dut)
    # Measured 0.39 mm and 0.07 deg (2.4 mm and 0.87 deg when only [0, tau]
    # of the source was refitted); the bounds are 1 mm, 0.5 deg.
    assert deviation.position_max < 1e-3
    assert math.degrees(deviation.orientation_max) < 0.5
    # The refitted forward CDMP keeps the path before the blended last tenth
    # (measured 0.11 mm up to 0.85 tau: the fit error) and now arrives by
    # tau where the old one came to rest only later (measured 0.16 mm from
    # that rest pose at tau, against 2.8 mm before).
    _, p_old, _ = moved.path_samples(1, 4001, duration_factor=2.0)
    _, p_new, _ = dut.path_samples(1, 4001, duration_factor=2.0)
    early = slice(0, 1700)
    assert np.linalg.norm(p_new[early] - p_old[early], axis=1).max() < 0.3e-3
    assert np.linalg.norm(p_new[2000] - p_old[-1]) < 0.5e-3
    assert dut.forward.w_nu.tolist() == dmp.forward.w_nu.tolist()
    assert n == dut.num_kernels


@pytest.mark.parametrize("regressor", ["filtered", "augmented"])
def test_zero_gain_leaves_the_weights_exactly_unchanged(dmp, regressor):
    params = RlsParams(K_l=(0.0,) * 6, regressor=regressor)
    # Forward, one turn, back: the property is exact at any length, so a
    # third of PASSES keeps it in the fast lane.
    learner, context, _, _ = _run(dmp, (0.0, 3.0), (1.0, -1.0), 6.0, params)
    np.testing.assert_array_equal(
        learner.GetOutputPort("weights").Eval(context), dmp.weights_vector()
    )
    assert learner.GetOutputPort("resynchronisations").Eval(context)[0] == 0


@pytest.mark.slow
@pytest.mark.parametrize("regressor", ["filtered", "augmented"])
def test_no_covariance_wind_up_while_holding_still(dmp, regressor):
    params = RlsParams(
        K_l=tuple(displacement_gain(dmp.gains, 0.5)),
        forgetting=0.99,
        gamma=1.0,
        regressor=regressor,
    )
    # Forward to mid-path, hold 10 s, on to the end ...  (10 000 held ticks
    # at lambda = 0.99 would wind P up by 0.99**-10000 ~ 1e43 unchecked: a
    # longer hold tests nothing more.)
    with_idle = _run(dmp, (0.0, 2.5, 12.5), (1.0, 0.0, 1.0), 16.0, params)
    # ... against the same pass without the pause.
    without = _run(dmp, (0.0,), (1.0,), 6.0, params)
    trace = with_idle[3]
    # trace(P) never exceeds its cap N gamma: no wind-up, even with lambda < 1.
    assert trace.max() <= dmp.num_kernels * params.gamma * (1.0 + 1e-12)
    # The pause changes nothing: the next stretch behaves as without it.
    np.testing.assert_allclose(
        with_idle[0].GetOutputPort("weights").Eval(with_idle[1]),
        without[0].GetOutputPort("weights").Eval(without[1]),
        rtol=0.0,
        atol=1e-9,
    )


def test_rls_step_is_recursive_least_squares():
    rng = np.random.default_rng(1)
    n = 8
    X = rng.normal(size=(200, n))
    W_true = rng.normal(size=(n, 6))
    Y = X @ W_true
    W = np.zeros((n, 6))
    P = 1e6 * np.eye(n)
    for x, y in zip(X, Y):
        # With d = (y - x W) and K_l = 1, eqs (25)-(26) are textbook RLS.
        rls_step(W, P, x, y - x @ W, np.ones(6), 1.0, np.inf)
    np.testing.assert_allclose(W, W_true, atol=1e-6)


def test_gain_helpers(dmp):
    ab = dmp.gains.alpha_z * dmp.gains.beta_z
    np.testing.assert_allclose(
        displacement_gain(dmp.gains, 0.5), 0.5 * ab * np.array([1, 1, 1, 2, 2, 2])
    )
    np.testing.assert_allclose(
        wrench_gain(dmp.gains, 1.0, 800.0, 10.0),
        ab * np.array([1 / 800] * 3 + [1 / 10] * 3),
    )
    with pytest.raises(ValueError, match="fraction"):
        displacement_gain(dmp.gains, -1.0)
    with pytest.raises(ValueError, match="reference_stiffness"):
        wrench_gain(dmp.gains, 1.0, 0.0, 10.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"K_l": (1.0,) * 5}, "K_l must be 6"),
        ({"K_l": (-1.0,) * 6}, "K_l must be 6"),
        ({"forgetting": 0.0}, "forgetting"),
        ({"forgetting": 1.5}, "forgetting"),
        ({"gamma": 0.0}, "gamma"),
        ({"regressor": "lagged"}, "regressor"),
    ],
)
def test_params_validation(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RlsParams(**kwargs)


def test_gain_input_declares_the_K_l_port_last(dmp):
    params = RlsParams(K_l=(1.0,) * 6)
    plain = RlsLearner(dmp, params)
    with_port = RlsLearner(dmp, params, gain_input=True)
    assert with_port.num_input_ports() == plain.num_input_ports() + 1
    port = with_port.get_input_port(with_port.num_input_ports() - 1)
    assert (port.get_name(), port.size()) == ("K_l", 6)
    # Unconnected, the parameter is the gain.
    context = with_port.CreateDefaultContext()
    np.testing.assert_array_equal(with_port.CurrentGain(context), np.ones(6))
    with_port.get_input_port(port.get_index()).FixValue(context, np.full(6, 2.0))
    np.testing.assert_array_equal(with_port.CurrentGain(context), np.full(6, 2.0))
