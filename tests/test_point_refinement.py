"""The compliant-tool refinement diagram: one pass of each variant.

A full session (three passes and the velocity pass) takes about a minute of
wall time per variant; these tests run one forward pass each, which is where
most of the correction happens, and check that the loop is sound: the pass
completes, the policy moves toward the target path, and nothing is NaN.
"""

import functools

import numpy as np
import pytest
from exact_operator import with_exact_operator

from kinrefine.diagrams.point_refinement import (
    batch_baseline,
    run_point_refinement,
)
from kinrefine.diagrams.point_scenario import (
    PointScenario,
)
from kinrefine.diagrams.session import policy_error


def _one_pass(variant):
    # The bounds below are the method's, measured with the operator who
    # pulls toward the intended path (tests/exact_operator.py says why).
    scenario = with_exact_operator(
        PointScenario(variant=variant, passes=[[(1.0, 0.15)]], velocity_profile=[])
    )
    return run_point_refinement(scenario, max_time=30.0)


@pytest.fixture(scope="module", params=["a", "b", "c"])
def session(request):
    return request.param, _one_pass(request.param)


# Measured after one forward pass (deterministic, with the 3 s press at the
# end; the operator pushes along the felt tangent in a and c): RMS position
# error to the target 9.26 -> 2.64 (a), 4.64 (b), 2.88 (c) mm.  The
# operator's hand (800 N/m) against the tool's normal stiffness shows the
# learner only part of the offset, which bounds what one pass can do (and
# kappa = 0.5 of b and c absorbs half of that); the bounds sit about 10 %
# above the measurements (0.285, 0.50, 0.31).
REMAINING_AFTER_ONE_PASS = {"a": 0.32, "b": 0.55, "c": 0.34}


@pytest.mark.slow
def test_the_pass_completes(session):
    _, result = session
    passes = result.metrics["passes"]
    assert len(passes) == 2
    assert passes[1]["direction_changes"] == 0
    assert 4.0 < passes[1]["duration_s"] < 20.0


@pytest.mark.slow
def test_a_pass_moves_the_policy_toward_the_target(session):
    variant, result = session
    before, after = result.metrics["passes"]
    assert before["position_rms_m"] == pytest.approx(9.26e-3, rel=0.01)
    assert (
        after["position_rms_m"]
        < REMAINING_AFTER_ONE_PASS[variant] * before["position_rms_m"]
    )
    assert after["orientation_rms_rad"] < before["orientation_rms_rad"]
    assert after["end_position_error_m"] < before["end_position_error_m"]


@pytest.mark.slow
def test_nothing_is_nan(session):
    _, result = session
    for log in result.logs.values():
        assert np.all(np.isfinite(log.data()))
    assert np.all(np.isfinite(result.refined_policy.weights_vector()))


@pytest.mark.slow
def test_operator_effort_is_human(session):
    _, result = session
    effort = result.metrics["passes"][1]["operator_effort_mean_N"]
    # A person guides a robot with a few to some tens of newtons.
    assert 1.0 < effort < 30.0


@pytest.fixture(scope="module", params=["a", "b", "c"])
def velocity_pass(request):
    # The velocity pass comes last, once the path is right (Section III):
    # here the target path is the policy's own, so the hand only sets the
    # pace.  (On an unrefined path the hand's torque toward a 10 deg offset
    # drives nu through k2 M . t_r as well, and the taught profile is off by
    # 38 % RMS.)
    scenario = PointScenario(
        variant=request.param,
        passes=[],
        offset_middle_m=0.0,
        offset_middle_deg=0.0,
        offset_end_m=0.0,
    )
    return scenario, run_point_refinement(scenario, max_time=40.0)


@pytest.mark.slow
def test_velocity_pass_teaches_the_speed_profile(velocity_pass):
    _, result = velocity_pass
    metrics = result.metrics["velocity_pass"]
    # Issue requirement: the replay (nu_cmd = 1, no operator) follows the
    # operator's target speed profile within 10 % RMS over progress
    # [0.1, 0.9] (measured 2.1 % (a), 4.4 % (b), 4.8 % (c)).
    assert metrics["speed_profile_rms_relative_error"] < 0.10
    # The profile is learned, not the demonstrated one (nu = 1): the
    # operator's target (0.1 -> 0.25 -> 0.1 progress/s) is nu = 0.8, 1.25,
    # 0.8 at progress 0.2, 0.5, 0.8 (measured at most 0.81, at least 1.17,
    # at most 0.91).
    profile = result.final_policy.speed_profile(np.array([0.2, 0.5, 0.8]))
    assert profile[1] > 1.1
    assert profile[0] < 0.95 and profile[2] < 0.95
    # The replay without the operator reaches the end of the path.
    assert metrics["replay_duration_s"] is not None


@pytest.mark.slow
def test_velocity_pass_leaves_the_path_alone(velocity_pass):
    _, result = velocity_pass
    # K_l = 0 during the velocity pass: the weights are bit-identical.
    np.testing.assert_array_equal(
        result.final_policy.forward.W, result.initial_policy.forward.W
    )


def test_scenario_validation():
    with pytest.raises(ValueError, match="variant must be one of a, b, c"):
        PointScenario(variant="d")
    with pytest.raises(ValueError, match="displacement must be one of"):
        PointScenario(displacement="e")


@functools.cache
def _three_passes(variant):
    """The default session of ``variant`` without the velocity pass: three
    passes (the first turning at 0.6 and 0.3), a 3 s press at each end,
    with the operator who knows the path (the bounds are the method's:
    tests/exact_operator.py)."""
    scenario = with_exact_operator(PointScenario(variant=variant, velocity_profile=[]))
    return run_point_refinement(scenario, max_time=120.0)


@pytest.fixture(scope="module", params=["a", "b", "c"])
def three_passes(request):
    return request.param, _three_passes(request.param)


# Issue 3: three passes of variant (a) reduce the RMS position and
# orientation errors and the end pose's error by at least 90 %.  Measured
# (deterministic; remaining fraction of the initial 9.26 mm, 3.61 deg, 10 mm):
#   a: 0.048, 0.049, 0.030
#   b: 0.107, 0.362, 0.120   (stiff tool, d' of eq 22, filtered kappa = 0.5)
#   c: 0.157, 0.270, 0.033   (compliant, d'' of eq 24 drops the rotation
#                             along t_r, nu from eq 23)
# For a the bound is the issue's; for b and c (which must "converge too")
# the bounds sit about 15 % above the measurements.
REMAINING_AFTER_THREE_PASSES = {
    "a": (0.10, 0.10, 0.10),
    "b": (0.125, 0.42, 0.14),
    "c": (0.18, 0.31, 0.04),
}


@pytest.mark.slow
def test_three_passes_converge(three_passes):
    variant, result = three_passes
    passes = result.metrics["passes"]
    assert len(passes) == 4
    before, after = passes[0], passes[-1]
    bounds = REMAINING_AFTER_THREE_PASSES[variant]
    keys = ("position_rms_m", "orientation_rms_rad", "end_position_error_m")
    for key, bound in zip(keys, bounds, strict=True):
        assert after[key] < bound * before[key], key
    # The two CDMPs stay one path (issue 3: below 1 mm and 0.5 deg).
    consistency = result.metrics["forward_reverse_consistency"]
    assert consistency["position_max_m"] < 1e-3
    assert consistency["orientation_max_rad"] < np.radians(0.5)


@pytest.mark.slow
def test_batch_regression_corrupts_the_path_with_phase_errors():
    """The earlier method (ref [16]) on the same guidance: refit at each
    direction change from the poses stored at their phases.

    Measured on the default variant a session (RMS / max distance to the
    target): recursive 0.45 / 1.74 mm; batch with the CDMP's own phase
    0.77 / 2.33 mm, with +/-100 ms of timing error between pose and phase
    8.07 / 41.1 mm, with the phase recovered from the pose (nearest point of
    the current path) 16.2 / 109 mm.  The bounds sit far below the ratios
    (18x / 24x and 36x / 62x): the claim is the ordering, robust to the
    run's details.
    """
    three_passes = _three_passes("a")
    recursive = policy_error(three_passes.refined_policy, three_passes.target)
    exact = policy_error(batch_baseline(three_passes), three_passes.target)
    jittered = policy_error(batch_baseline(three_passes, 0.1), three_passes.target)
    projected = policy_error(
        batch_baseline(three_passes, phase_source="projection"), three_passes.target
    )
    # With the exact phase the batch refit comes close to recursion (1.71x;
    # the data are the same, but the refit at each turn weighs every stored
    # pose alike, the recursion the latest most).
    assert exact["position_rms_m"] < 2.0 * recursive["position_rms_m"]
    for corrupted in (jittered, projected):
        assert corrupted["position_rms_m"] > 2.0 * recursive["position_rms_m"]
        assert corrupted["position_max_m"] > 2.2 * recursive["position_max_m"]
