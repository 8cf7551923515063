"""The Panda peg-in-hole session (``panda-pih``) on its defaults.

One full session: the failing attempt, the two correction passes, the
velocity pass and the final replay of the refined policy with the learned
speed profile (74 s simulated).  The module takes about 65-100 s of wall
time on the shared 2-core machine (realtime factor 0.8-1.2, depending on
the load).  The velocity pass stays in: the final insertion is asserted
with the speed profile it teaches, as the scenario runs it.
"""

import itertools
import math

import numpy as np
import pytest
from default_metrics import as_written, differences, expected

from kinrefine.diagrams.panda_pih_scenario import (
    PandaPihScenario,
    grasp_displacement,
)
from kinrefine.diagrams.panda_refinement import (
    run_panda_pih,
)
from kinrefine.systems.autonomous_drive import virtual_push
from kinrefine.systems.phase_controller import (
    PhaseControllerParams,
    speed_scaling_from_wrench,
)


@pytest.fixture(scope="module")
def session():
    return run_panda_pih(PandaPihScenario())


def test_the_virtual_push_runs_the_policy_at_nu_cmd():
    params = PhaseControllerParams(k2=0.2)
    t_p = np.array((0.0, 0.6, -0.8))
    for nu_cmd in (0.25, 1.0, -1.5):
        F_W = np.concatenate((np.zeros(3), virtual_push(nu_cmd, t_p, params)))
        # Eq (18) is linear beyond the deadband: exact to round-off.
        assert speed_scaling_from_wrench(F_W, t_p, np.zeros(3), params) == (
            pytest.approx(nu_cmd, abs=1e-12)
        )


def test_the_displaced_grasp_moves_the_tip_by_17_mm():
    X_FS = grasp_displacement(PandaPihScenario())
    tip = X_FS @ np.array((0.0, 0.0, 0.08))
    # 10 mm slip plus 80 mm sin 5 deg along flange x (to 0.1 mm).
    assert tip[0] == pytest.approx(0.010 + 0.08 * math.sin(math.radians(5.0)), 1e-4)


@pytest.mark.slow
def test_before_refinement_the_insertion_fails(session):
    attempt = session.metrics["initial_attempt"]
    assert attempt["tripped"]
    # The tip lands on the plate beside the hole: it stays at the entry,
    # 30 mm short of the insertion depth; what depth there is is the
    # contact's penetration under the stopping impact (0.97 mm measured,
    # 42 N / 5e4 N/m = 0.84 mm at the peak), so 1.5 mm bounds it.
    assert abs(attempt["depth_m"]) < 1.5e-3
    assert attempt["max_force_N"] >= 15.0
    # Measured 0.881: where the descent meets the plate.
    assert 0.85 < attempt["stop_progress"] < 0.92


@pytest.mark.slow
def test_the_path_error_falls(session):
    passes = session.metrics["passes"]
    assert len(passes) == 3
    # Measured RMS 12.5 -> 6.0 -> 2.6 mm: monotone, and the last at least
    # 70 % below the first (79 % measured).
    rms = [p["position_rms_m"] for p in passes]
    assert rms[0] == pytest.approx(12.5e-3, rel=0.02)
    assert all(b < a for a, b in itertools.pairwise(rms))
    assert rms[-1] < 0.3 * rms[0]
    # Orientation 3.7 -> 1.9 -> 0.3 deg RMS, end pose 17.0 -> 12.5 -> 5.2 mm
    # (measured; the walls hold the rest of the end pose in the replay).
    assert passes[-1]["orientation_rms_rad"] < 0.25 * passes[0]["orientation_rms_rad"]
    assert passes[-1]["end_position_error_m"] < 0.4 * passes[0]["end_position_error_m"]


@pytest.mark.slow
def test_the_refined_insertion_succeeds(session):
    replay = session.metrics["final_replay"]
    scenario = PandaPihScenario()
    assert replay["success"]
    assert not replay["tripped"]
    # Depth reached: 32.3 mm measured against the 30 mm the policy inserts
    # the designed grasp's tip, within the 2 mm tolerance and above the
    # hole's bottom (40 mm).
    assert replay["required_depth_m"] == pytest.approx(0.028)
    assert 0.028 <= replay["depth_m"] < scenario.hole_depth_m
    # The tip is on the hole's axis to within the 0.5 mm per-side clearance
    # (plus the contact's penetration): it is in the hole, not beside it.
    assert replay["lateral_offset_m"] < 0.5e-3 + 0.3e-3
    # The force stayed below the 15 N limit throughout: 2.4 N measured (the
    # residual path error pressing the peg against a wall at 500 N/m); half
    # the limit is the margin asserted.
    assert replay["max_force_N"] < 0.5 * scenario.force_limit_N


@pytest.mark.slow
def test_the_replay_runs_the_learned_speed_profile(session):
    final, refined = session.final_policy, session.refined_policy
    # The refined policy carries no profile (w_nu = 1); the final one the
    # velocity pass's: the operator's 0.04 progress/s in the insertion is
    # nu = 0.04 tau = 0.2 (0.21 measured).
    assert np.allclose(refined.speed_profile(np.array((0.5, 0.95))), 1.0)
    assert final.speed_profile(np.array([0.95]))[0] == pytest.approx(0.2, rel=0.15)
    velocity = session.metrics["velocity_pass"]
    assert velocity["speed_profile_rms_relative_error"] < 0.1  # 0.044 measured
    # The slow insertion stretches the replay beyond the policy's tau (5 s)
    # to 9.9 s (9.4 s to 99.9 % of the path plus the 0.5 s settling).
    replay = session.metrics["final_replay"]
    assert replay["duration_s"] == pytest.approx(
        velocity["replay_duration_s"] + 0.5, abs=0.1
    )
    assert replay["duration_s"] > 1.5 * final.tau


@pytest.mark.slow
def test_forces_per_pass_are_reported(session):
    passes = session.metrics["passes"][1:]
    # The guided passes press the peg into the chamfer and walls while the
    # policy is still off; the guard is off while the operator holds the
    # tool.  Measured 30.6 N in the first pass (its first tick, the tail of
    # the attempt's impact) and 9.2 N in the second.  The velocity pass
    # stiffens only in free space (13.0 N measured; 43 N when it stiffened
    # with the peg in the hole).
    assert all(0.0 < p["max_force_N"] < 60.0 for p in passes)
    assert session.metrics["velocity_pass"]["max_force_N"] < 20.0
    for entry in [*passes, session.metrics["final_replay"]]:
        assert entry["duration_s"] > 0.0 and entry["realtime_factor"] > 0.0


@pytest.mark.slow
def test_nothing_is_nan(session):
    def numbers(value):
        if isinstance(value, dict):
            for item in value.values():
                yield from numbers(item)
        elif isinstance(value, list):
            for item in value:
                yield from numbers(item)
        elif isinstance(value, float):
            yield value

    values = list(
        numbers({k: v for k, v in session.metrics.items() if k != "scenario"})
    )
    assert values and all(math.isfinite(v) for v in values)
    for logs in (session.logs, session.replay_logs):
        for log in logs.values():
            assert np.all(np.isfinite(log.data()))
    for force in session.forces.values():
        assert np.all(np.isfinite(force))


@pytest.mark.slow
def test_the_replay_of_the_whole_session_stays_small(session):
    """The Meshcat replay of the default session (74 s simulated): the
    frame rate sets the animation's share of the page."""
    from kinrefine.analysis.replay import panda_pih_replay_html

    sizes, frames = {}, {}
    for fps in (5.0, 15.0):
        html, statistics = panda_pih_replay_html(session, fps=fps)
        sizes[fps], frames[fps] = len(html.encode()), statistics["frames"]
        print(f"panda-pih replay at {fps:g} fps: {sizes[fps] / 1e6:.2f} MB")
    # Three times the frames, to the rounding of each part's length (a part
    # of d seconds has round(d fps) + 1 frames: up to 4 fewer than three
    # times its 5 fps count); the 1 s hold between the parts scales exactly.
    assert 0 <= 3 * frames[5.0] - frames[15.0] <= 4 * 2
    # The viewer and the scene (2.5 MB) are fixed; the animation grows
    # with the frame rate, about 2.3 kB a frame (measured on the quick
    # session).  Measured (this session): see the report.
    per_frame = (sizes[15.0] - sizes[5.0]) / (frames[15.0] - frames[5.0])
    assert 1e3 < per_frame < 4e3
    assert sizes[5.0] < 4e6 and sizes[15.0] < 7e6


@pytest.mark.slow
def test_the_default_metrics_are_the_fixture(session):
    # tests/default_metrics.py: the CLI's metrics.json is the session's metrics.
    rows = differences(as_written(session.metrics), expected("panda_pih"))
    assert not rows, "the default metrics changed:\n" + "\n".join(rows)
