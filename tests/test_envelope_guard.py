"""The envelope guard: an absurd learning gain cannot take the policy away.

Issue 16 measured K_l = 1e6 sending the desired pose 104 m away.  With the
guard (RlsParams.envelope_m, default 0.5 m) every update that takes the
policy's rest position at the current phase farther than that from the
original policy's (and farther than it was) is refused, the last good
weights are kept and the fault flag is raised, in the stack's two backends
(at the same ticks) and in the modular RlsLearner.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from kinrefine.systems import refinement_stack
from kinrefine.systems.cdmp_system import BidirectionalCdmp
from kinrefine.systems.refinement_stack import RefinementStack
from kinrefine.systems.rls_learner import (
    DEFAULT_ENVELOPE_M,
    RlsCore,
    RlsLearner,
    RlsParams,
    envelope_distance_sq,
    leaves_envelope,
)
from kinrefine.systems.station_backend import numba_available

DT = 1e-3
ABSURD_GAIN = (1e6,) * 6
BACKENDS = ["python", "numba"] if numba_available() else ["python"]
# The compiled twin of the guard, where numba is installed.
TWINS = [refinement_stack.stack_kernel] if numba_available() else []


def _distance_to_path(dmp, p):
    """Each row of ``p`` (M, 3): its distance to the original forward path."""
    path = dmp.path_samples(1, num_samples=4001, duration_factor=1.5)[1]
    return np.array([np.min(np.linalg.norm(path - row, axis=1)) for row in p])


def _logs(builder, system, names):
    return {
        name: LogVectorOutput(system.GetOutputPort(name), builder, publish_period=DT)
        for name in names
    }


def _stack_session(dmp, backend, envelope_m=DEFAULT_ENVELOPE_M, duration=0.5):
    """The stack with the tool held 5 mm to the side and pushed along the path
    with 5 N, at an absurd K_l; the logs of p_WD, weights and fault."""
    builder = DiagramBuilder()
    stack = builder.AddSystem(
        RefinementStack(
            dmp,
            phase_mode="wrench",
            displacement="d",
            rls_params=RlsParams(K_l=ABSURD_GAIN, envelope_m=envelope_m),
            backend=backend,
        )
    )
    initial = dmp.initial_state()
    sources = {
        "p_WT": initial[0:3] + np.array((0.0, 0.005, 0.0)),
        "quaternion_WT": initial[6:10],
        "F_T": np.array((0, 0, 0, 5.0, 5.0, 5.0)),
    }
    for name, value in sources.items():
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), stack.GetInputPort(name))
    logs = _logs(builder, stack, ("p_WD", "weights", "fault"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    return {name: log.FindLog(context).data().T for name, log in logs.items()}


def _learner_session(dmp, envelope_m=DEFAULT_ENVELOPE_M, duration=0.5):
    """BidirectionalCdmp and RlsLearner at nu = 1 with a constant 5 mm
    displacement, at an absurd K_l."""
    builder = DiagramBuilder()
    cdmp = builder.AddSystem(BidirectionalCdmp(dmp, time_step=DT))
    learner = builder.AddSystem(
        RlsLearner(dmp, RlsParams(K_l=ABSURD_GAIN, envelope_m=envelope_m), DT)
    )
    nu = builder.AddSystem(ConstantVectorSource(np.array((1.0,))))
    builder.Connect(nu.get_output_port(), cdmp.get_nu_input_port())
    builder.Connect(nu.get_output_port(), learner.GetInputPort("nu"))
    d = builder.AddSystem(ConstantVectorSource(np.array((0, 0.005, 0, 0, 0, 0.0))))
    builder.Connect(d.get_output_port(), learner.GetInputPort("d"))
    builder.Connect(learner.GetOutputPort("weights"), cdmp.get_weights_input_port())
    for name in ("kernel_vector", "direction"):
        builder.Connect(cdmp.GetOutputPort(name), learner.GetInputPort(name))
    logs = _logs(builder, learner, ("weights", "fault"))
    logs["p_WD"] = LogVectorOutput(
        cdmp.GetOutputPort("p_WD"), builder, publish_period=DT
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    return {name: log.FindLog(context).data().T for name, log in logs.items()}


def _check_guarded(dmp, logs):
    fault = logs["fault"][:, 0]
    assert fault.max() == 1.0, "the absurd gain must trip the guard"
    # A refused update keeps the weights of the tick before exactly: the
    # last good policy (fault and weights are slices of the same state).
    weights = logs["weights"]
    refused = np.flatnonzero(fault[1:] == 1.0) + 1
    np.testing.assert_array_equal(weights[refused], weights[refused - 1])
    assert np.all(np.isfinite(weights))
    # The desired pose stays within the envelope of the original path.  The
    # guard bounds the position the policy settles to (eqs 1-2 at rest);
    # the critically damped transformation system does not overshoot it, so
    # no allowance beyond the envelope itself is made.
    distance = _distance_to_path(dmp, logs["p_WD"])
    assert distance.max() <= DEFAULT_ENVELOPE_M
    return fault, distance


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_absurd_gain_trips_the_stacks_guard(dmp, backend):
    _check_guarded(dmp, _stack_session(dmp, backend))
    unguarded = _stack_session(dmp, backend, envelope_m=None)
    # Without the guard the same session leaves the envelope (the check
    # above can fail): issue 16 measured 104 m at K_l = 1e6.
    assert _distance_to_path(dmp, unguarded["p_WD"]).max() > DEFAULT_ENVELOPE_M


@pytest.mark.skipif(not numba_available(), reason="needs numba")
def test_both_backends_trip_at_the_same_ticks(dmp):
    python = _stack_session(dmp, "python")
    numba = _stack_session(dmp, "numba")
    # The guard's distance differs between the backends by OpenBLAS's
    # summation order (ulps of 1 m): they part only where a distance is
    # within ulps of the envelope, so the refused ticks are the same ticks.
    np.testing.assert_array_equal(python["fault"], numba["fault"])
    # And the weights agree to the backends' round-off, as in
    # tests/test_refinement_stack.py (1e-12 of their scale; measured 8e-17).
    scale = max(np.abs(python["weights"]).max(), 1.0)
    assert np.abs(numba["weights"] - python["weights"]).max() <= 1e-12 * scale


def test_an_absurd_gain_trips_the_learners_guard(dmp):
    _check_guarded(dmp, _learner_session(dmp))
    unguarded = _learner_session(dmp, envelope_m=None)
    assert _distance_to_path(dmp, unguarded["p_WD"]).max() > DEFAULT_ENVELOPE_M


def test_envelope_validation():
    assert RlsParams(envelope_m=None).envelope_m is None
    for bad in (0.0, -1.0, float("nan"), "1"):
        with pytest.raises(ValueError, match="envelope_m must be a positive"):
            RlsParams(envelope_m=bad)


def test_one_absurd_update_is_refused(dmp):
    """One update at K_l = 1e6 with d = 50 mm and the kernel regressor (the
    filtered one starts from phi = 0) moves the rest position at s = 0.5 by
    |x|^2 / (1 + |x|^2) d K_l / (alpha_z beta_z) (eqs 25-26 from P = I, the
    defaults gamma = 1, lambda = 1): far beyond the envelope.  The guard
    refuses it and leaves the weights and P as they were; without the guard
    it is applied, by that amount."""
    x = dmp.kernels.forcing_vector(0.5)
    alpha_beta = dmp.gains.alpha_z * dmp.gains.beta_z
    x_sq = float(x @ x)
    expected_shift = x_sq / (1.0 + x_sq) * 0.05 * 1e6 / alpha_beta
    assert expected_shift > 10 * DEFAULT_ENVELOPE_M
    d = np.array((0.0, 0.05, 0.0, 0.0, 0.0, 0.0))
    outcomes = {}
    for envelope_m in (DEFAULT_ENVELOPE_M, None):
        params = RlsParams(K_l=ABSURD_GAIN, regressor="kernel", envelope_m=envelope_m)
        core = RlsCore(dmp, params, DT)
        state = core.initial_state()
        before = state.copy()
        refused = core.update(
            state, 1.0, 1.0, lambda: x, lambda: d, np.asarray(ABSURD_GAIN)
        )
        n = dmp.num_kernels
        W, W0 = state[: 6 * n].reshape(n, 6), before[: 6 * n].reshape(n, 6)
        shift = np.sqrt(
            envelope_distance_sq(x, W, W0, np.zeros(3), np.zeros(3), alpha_beta)
        )
        # The weights and P (the learner also notes the phase it saw).
        learned = slice(0, core.P_slice.stop)
        unchanged = np.array_equal(state[learned], before[learned])
        outcomes[envelope_m] = (refused, unchanged, shift)
    assert outcomes[DEFAULT_ENVELOPE_M] == (True, True, 0.0)
    refused, unchanged, shift = outcomes[None]
    assert (refused, unchanged) == (False, False)
    # The closed form against the update's BLAS sums: round-off of the
    # metre scale (1e-12 relative).
    assert shift == pytest.approx(expected_shift, rel=1e-12)


# leaves_envelope(x, W, W_before, ...): W and W_before are W_origin with the
# rest position at x moved by ``after`` and ``before`` [m] along y, against
# an envelope of RULE_ENVELOPE_M (the rule, not the default, is under test).
RULE_ENVELOPE_M = 0.25


@pytest.mark.parametrize(
    ("before", "after", "leaves"),
    [
        (0.0, 0.0, False),
        (0.0, 0.2, False),
        (0.2, 0.3, True),
        (0.0, np.nan, True),
        (np.nan, np.nan, True),
        # Already outside (a refit at a turn can end there): the way back is
        # open, the way out is not.
        (0.4, 0.3, False),
        (0.3, 0.3, False),
        (0.3, 0.4, True),
    ],
)
def test_both_backends_draw_the_envelope_alike(before, after, leaves):
    x = np.full(5, 0.1)
    alpha_beta = 576.0
    W_origin = np.zeros((5, 6))
    goal = np.array((0.1, 0.2, 0.3))

    def moved(distance):
        # x^T W_p / (alpha_z beta_z) = distance along y: one weight carries it.
        W = W_origin.copy()
        W[2, 1] = distance * alpha_beta / x[2]
        return W

    args = (x, moved(after), moved(before), W_origin, goal, goal.copy(), alpha_beta)
    assert leaves_envelope(*args, RULE_ENVELOPE_M) is leaves
    # Off, nothing is refused.
    assert leaves_envelope(*args, np.inf) is False
    for kernel in TWINS:
        assert bool(kernel.leaves_envelope(*args, RULE_ENVELOPE_M)) is leaves
        assert bool(kernel.leaves_envelope(*args, np.inf)) is False


@pytest.mark.slow
def test_a_default_session_never_meets_the_envelope(monkeypatch):
    """Variant a's learner at its defaults, through two turns (covariance
    resets and refits), with the guard watched in the Python backend: no
    update is refused, and the largest rest-position change stays well
    inside the envelope (the shipped point sessions reach 33-36 mm,
    docs/experiments/envelope_guard.md; half the envelope leaves room)."""
    from kinrefine.diagrams.point_refinement import (
        run_point_refinement,
    )
    from kinrefine.diagrams.point_scenario import (
        PointScenario,
    )
    from kinrefine.systems import rls_learner

    seen = {"updates": 0, "refused": 0, "max_sq": 0.0}
    guard = rls_learner.leaves_envelope

    def watched(x, W, W_before, W_origin, g_p, g_p_origin, alpha_beta, envelope_m):
        seen["updates"] += 1
        distance_sq = envelope_distance_sq(x, W, W_origin, g_p, g_p_origin, alpha_beta)
        seen["max_sq"] = max(seen["max_sq"], distance_sq)
        refused = guard(
            x, W, W_before, W_origin, g_p, g_p_origin, alpha_beta, envelope_m
        )
        seen["refused"] += refused
        return refused

    monkeypatch.setattr(rls_learner, "leaves_envelope", watched)
    scenario = PointScenario(
        variant="a",
        passes=[[(0.6, 0.2), (0.3, 0.2), (0.5, 0.2)]],
        velocity_profile=[],
    )
    result = run_point_refinement(scenario, max_time=20.0, backend="python")
    assert result.metrics["passes"][1]["direction_changes"] >= 2
    assert seen["updates"] > 1000
    assert seen["refused"] == 0
    assert np.sqrt(seen["max_sq"]) < 0.5 * DEFAULT_ENVELOPE_M
