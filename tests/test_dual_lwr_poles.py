"""The ``dual-lwr-poles`` scenario: refining the absolute path of the pole pair.

The session is the shortened one (``quick=True``: over the obstacle and
back, two passes turning at progress 0.85 and 0.15, about 11 s simulated),
then the insertion (2.5 s): 60-70 s of wall time on the shared 2-core
machine; the misaligned insertion adds 1.2 s simulated (about 7 s).
"""

import json

import numpy as np
import pytest
from exact_operator import with_exact_operator

from kinrefine.diagrams.dual_lwr import (
    DualLwrPolesScenario,
    held_tool_path,
    insert_poles,
    intended_absolute_path,
    poles_batch_baselines,
    poles_guidance,
    run_dual_lwr_poles,
)
from kinrefine.diagrams.dual_lwr_scenario import (
    fit_policies,
    relative_pose,
)
from kinrefine.systems.dual_arm import absolute_relative_poses


@pytest.fixture(scope="module")
def progress_calls():
    return []


@pytest.fixture(scope="module")
def session(tmp_path_factory, progress_calls):
    out = tmp_path_factory.mktemp("dual_lwr_poles")
    # The operator who knows the path: the bounds below are the method's
    # (tests/exact_operator.py); the perceiving default is the fixture's.
    result = run_dual_lwr_poles(
        with_exact_operator(DualLwrPolesScenario()),
        out_dir=out,
        quick=True,
        progress=lambda t, fraction: progress_calls.append((t, fraction)),
    )
    return result, out


@pytest.mark.slow
def test_the_runner_reports_its_progress(session, progress_calls):
    """The progress callback (a ProgressReporter in the CLI) is called from
    the session loop every 50 ms of simulated time, with the time rising
    and the estimated fraction of the plan rising from 0 to 1."""
    result, _ = session
    times, fractions = np.array(progress_calls).T
    assert len(times) > 100
    np.testing.assert_allclose(np.diff(times), 0.05, atol=1e-6)
    session_end = sum(
        entry.get("duration_s", 0.0) for entry in result.metrics["passes"]
    )
    assert times[-1] == pytest.approx(session_end, abs=1e-6)
    assert np.all(np.diff(fractions) >= 0.0)
    assert 0.0 <= fractions[0] < 0.05 and fractions[-1] == 1.0


def test_intended_path_clears_the_obstacle_and_keeps_the_ends():
    scenario = DualLwrPolesScenario()
    policy, _ = fit_policies(scenario.station)
    target = intended_absolute_path(policy, scenario)
    base = policy.rollout(1e-3, 1.0)
    offset = np.linalg.norm(target.p - base.p[: target.progress.size], axis=1)
    # The bump peaks at its centre with the full offset (to the knot spacing
    # of the 1 ms rollout, far below a micrometre there) and is zero
    # outside centre +- width / 2 = [0.2, 0.8].
    assert offset.max() == pytest.approx(scenario.obstacle_offset_m, abs=1e-6)
    outside = (target.progress < 0.2) | (target.progress > 0.8)
    assert offset[outside].max() < 1e-12
    # The held tool's path is the same absolute path under the held
    # relative pose: the forward map returns it to round-off.
    tool = held_tool_path(target, scenario.station, 1)
    other = held_tool_path(target, scenario.station, 2)
    p_r, _ = relative_pose(scenario.station)
    for k in range(0, target.progress.size, 97):
        p_a, q_a, p_12, _ = absolute_relative_poses(
            tool.p[k], tool.q[k], other.p[k], other.q[k]
        )
        np.testing.assert_allclose(p_a, target.p[k], atol=1e-12)
        np.testing.assert_allclose(p_12, p_r, atol=1e-12)
        assert 1.0 - abs(float(np.dot(q_a, target.q[k]))) < 1e-12


@pytest.mark.slow
def test_absolute_path_error_falls(session):
    result, _ = session
    passes = result.metrics["passes"]
    print([(p["position_rms_m"], p["position_max_m"]) for p in passes])
    assert result.metrics["session"]["passes_completed"] == 2
    first, last = passes[0], passes[-1]
    # Measured 11.2 -> 4.3 -> 1.5 mm RMS (87 %), 30 -> 3.6 mm max.  The
    # session is deterministic (seeded hand noise); the margins cover the
    # round-off differences between the stack's backends and BLAS builds,
    # not a different behaviour.
    assert first["position_rms_m"] == pytest.approx(0.0112, abs=2e-4)
    assert last["position_rms_m"] < 0.25 * first["position_rms_m"]
    assert last["position_max_m"] < 0.2 * first["position_max_m"]
    # The orientation, which the operator wants unchanged, stays within a
    # quarter of a degree of the intended one at the nearest position
    # (3.9 mrad RMS measured; 6.1 before, where the nearest position of
    # the displaced path belongs to another progress).
    assert last["orientation_rms_rad"] < 4.4e-3


@pytest.mark.slow
def test_the_batch_baseline_is_less_accurate_on_the_same_guidance(session):
    result, _ = session
    guidance = poles_guidance(result)
    # The session's own record: one sample a millisecond to the end of the
    # last pass, forward then back (one change of direction, one refit a
    # leg), the absolute pose the stack refines.
    assert guidance.times[-1] == pytest.approx(result.snapshots[-1]["time"], abs=1e-3)
    assert np.median(np.diff(guidance.times)) == pytest.approx(1e-3, rel=1e-9)
    assert np.count_nonzero(np.diff(guidance.direction)) == 1
    batch = poles_batch_baselines(result)
    errors = result.metrics["batch_baseline"]
    assert set(batch) == set(errors)
    recursive = result.metrics["passes"][-1]["position_rms_m"]
    print({label: error["position_rms_m"] for label, error in errors.items()})
    # The paper's claim for this experiment (Section IV): the recursive
    # method is more accurate than ref [16]'s batch regression.  Measured
    # on this guidance: 1.48 mm RMS against 10.9 mm (the CDMP's own phase),
    # 7.9 mm (+/-100 ms of jitter) and 22.1 mm (the phase projected from
    # the pose).  Each refit of a leg that turns inside the path puts a
    # step at its turn, which the refit differentiates twice.  A factor of
    # 2 is far inside the measured gap (5x at the least) and far outside
    # the round-off between backends.
    for label, error in errors.items():
        assert recursive < 0.5 * error["position_rms_m"], label


@pytest.mark.slow
def test_relative_pose_stays_within_tolerance(session):
    result, _ = session
    metrics = result.metrics
    tolerances = metrics["tolerances"]
    # The socket's radial clearance (0.5 mm) and clearance / depth
    # (12.5 mrad), module docstring of kinrefine.diagrams.dual_lwr.
    assert tolerances["relative_lateral_m"] == pytest.approx(0.5e-3)
    assert tolerances["relative_tilt_rad"] == pytest.approx(0.0125)
    for entry in metrics["passes"][1:]:
        print(entry)
        assert entry["relative_within_tolerance"]
        assert entry["relative_lateral_error_max_m"] < tolerances["relative_lateral_m"]
        assert entry["relative_tilt_error_max_rad"] < tolerances["relative_tilt_rad"]
        # Stricter than the tolerance argument needs: the whole position
        # error (axial too) and the whole angle (about the pole axis too).
        assert entry["relative_position_error_max_m"] < tolerances["relative_lateral_m"]
        assert entry["relative_angle_error_max_rad"] < tolerances["relative_tilt_rad"]
        # The hand really guided the pair (a firm push, 16-19 N measured),
        # and the pole tip, 30 mm before the socket, never touched it.
        assert entry["max_hand_force_N"] > 10.0
        assert entry["max_contact_force_N"] == 0.0
        assert entry["realtime_factor"] > 0.0


@pytest.mark.slow
def test_nothing_is_nan_and_outputs_are_written(session):
    result, out = session
    session_metrics = result.metrics["session"]
    assert session_metrics["finite"]
    assert session_metrics["saturated_steps"] == 0
    for log in result.logs.values():
        assert np.isfinite(log.data()).all()
    written = json.loads((out / "metrics.json").read_text())
    assert len(written["passes"]) == 3
    for key in (
        "position_rms_m",
        "position_max_m",
        "relative_lateral_error_max_m",
        "relative_tilt_error_max_rad",
        "max_contact_force_N",
        "duration_s",
        "realtime_factor",
    ):
        assert all(np.isfinite(p[key]) for p in written["passes"][1:]), key
    assert all(
        np.isfinite(v) for v in written["simulation"].values() if isinstance(v, float)
    )
    for suffix in ("png", "pdf"):
        assert (out / f"paths.{suffix}").stat().st_size > 1000


@pytest.mark.slow
def test_the_refined_pair_inserts_the_pole(session):
    result, _ = session
    insertion = result.metrics["insertion"]
    print(insertion)
    assert insertion["finite"]
    assert insertion["success"]
    # 20 mm commanded; the relative coordinates are stiff (3e4 N/m) and
    # nothing pushes, so the measured depth is the commanded one to well
    # below a millimetre, and the tip stays on the socket's axis, far inside
    # the 0.5 mm clearance: no contact at all.
    assert insertion["depth_m"] == pytest.approx(0.02, abs=2e-4)
    assert insertion["lateral_offset_m"] < 0.05e-3
    assert insertion["max_contact_force_N"] == 0.0


@pytest.mark.slow
def test_a_misaligned_pair_meets_the_rim():
    # The check that the socket's contact is real: 1 mm off the axis (twice
    # the clearance) the tip lands on the rim at about 1.1 s (79 N measured)
    # and does not reach the required depth.
    scenario = DualLwrPolesScenario()
    policy, _ = fit_policies(scenario.station)
    metrics, _ = insert_poles(scenario, policy, lateral_offset_m=1e-3, duration=1.2)
    print(metrics)
    assert metrics["finite"]
    assert metrics["max_contact_force_N"] > scenario.insertion_force_limit_N
    assert not metrics["success"]
