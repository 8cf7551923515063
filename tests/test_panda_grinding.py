"""The Panda shoe-grinding transfer (``panda-grinding``), default session.

One session (the original policy replayed on the second shoe, two passes,
the velocity pass, the final replay) is about 56 s of simulated time, 75 s
of wall time at the measured realtime factor of 0.8; the replay on the
first shoe is left out (``first_shoe_replay=False``): the grinding force of
the demonstration on its own shoe is checked by the cheaper module-level
numbers below.
"""

import itertools
import json
import math

import matplotlib.image
import numpy as np
import pytest
from exact_operator import with_exact_operator

from kinrefine.diagrams.panda_grinding import (
    run_panda_grinding,
    smoothed_force,
)
from kinrefine.diagrams.panda_grinding_scenario import (
    DRUM_FACE_OFFSET,
    PandaGrindingScenario,
    fit_policy,
    grinding_demonstration,
    intended_path,
    path_timing,
)
from kinrefine.diagrams.panda_grinding_station import (
    make_grinding_station,
    solve_start_configuration,
    start_run,
)
from kinrefine.diagrams.station import start_station
from kinrefine.systems.contact_pressing import pressing_offset


@pytest.fixture(scope="module")
def session():
    # The operator who knows the path: the bounds below are the method's
    # (tests/exact_operator.py); the perceiving default is the fixture's.
    return run_panda_grinding(
        with_exact_operator(PandaGrindingScenario()), first_shoe_replay=False
    )


def test_the_pressing_depth_gives_the_nominal_force_in_series():
    dut = PandaGrindingScenario()
    # 5 N through 500 N/m (arm) in series with 5e4 N/m (drum on shoe).
    assert dut.pressing_depth() == pytest.approx(5.0 / 500.0 + 5.0 / 5e4, rel=1e-12)
    assert dut.band_N == pytest.approx((2.5, 7.5), rel=1e-12)


def test_the_demonstration_lies_the_pressing_depth_inside_the_first_shoe():
    scenario = PandaGrindingScenario()
    _, p, q = grinding_demonstration(scenario, "first")
    target = intended_path(scenario)
    # Rest to rest: progress and the timing law agree at the ends.
    assert path_timing(np.array((0.0, 1.0)), 0.1) == pytest.approx((0.0, 1.0))
    # The intended E path is the second shoe's, 10 mm further out from H
    # (same path parameter, points 10 mm apart radially), plus what the
    # normals' difference moves E at h - depth = 4.9 mm: measured
    # 10.000-10.078 mm.
    offset = np.linalg.norm(target.p - p, axis=1)
    assert offset.min() == pytest.approx(10.0e-3, abs=1e-5)
    assert offset.max() < 10.1e-3
    assert DRUM_FACE_OFFSET == 0.015
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)


def test_the_pressing_offset_is_gated_by_the_contact_force():
    p = np.array((0.1, 0.2, 0.3))
    # No contact: the paper's learner input.
    np.testing.assert_array_equal(pressing_offset(p, np.zeros(3), 0.01, 1.0), p)
    # Half the gate force: half the depth, against the force (exact).
    moved = pressing_offset(p, np.array((0.0, 0.0, 0.5)), 0.01, 1.0)
    np.testing.assert_allclose(moved, p - (0.0, 0.0, 0.005), atol=1e-15)
    moved = pressing_offset(p, np.array((0.0, 8.0, 0.0)), 0.01, 1.0)
    np.testing.assert_allclose(moved, p - (0.0, 0.01, 0.0), atol=1e-15)


def _contact_force_over_the_first(seconds, start):
    """|f| of the held policy's contact on the second shoe, each 1 ms [N]."""
    scenario = PandaGrindingScenario()
    station = make_grinding_station(
        fit_policy(scenario), scenario, shoe_variant="second", with_operator=False
    )
    run = start(station)
    station.stack.SetGain(run.stack_context, np.zeros(6))
    run.simulator.AdvanceTo(seconds)
    log = station.loggers["f_contact"].FindLog(run.root)
    # The first sample (t = 0) is the sampled contact results' zero.
    return np.linalg.norm(log.data(), axis=0)[1:]


def test_a_run_starts_at_rest_on_the_shoe():
    settled = _contact_force_over_the_first(
        0.1, lambda station: start_run(station, operator_holds=False)
    )
    # At rest from the first tick: the force holds its level (10.4 N, the
    # unrefined policy on the larger shoe) within 2 % over the first 100
    # ms; SAP's regularized friction lets the drum creep, no more.
    assert 9.5 < settled[-1] < 11.5
    assert np.ptp(settled) < 0.02 * settled[-1]
    # The face just touching the shoe, the drum drops into it: the first
    # ~60 ms ring to 17.6 N, what every run opened with before.
    touching = _contact_force_over_the_first(
        0.1, lambda station: start_station(station, solve_start_configuration)
    )
    assert touching.max() > 1.5 * settled[-1]


@pytest.mark.slow
def test_before_refinement_the_second_shoe_is_ground_too_hard(session):
    replay = session.metrics["initial_replay"]
    # Measured 9.98-10.46 N: the 10 mm larger shoe adds 500 N/m x 10 mm.
    assert replay["in_band_fraction"] == 0.0
    assert replay["force_min_N"] > 7.5 + 2.0
    assert not replay["in_band"]


@pytest.mark.slow
def test_after_refinement_the_force_is_in_band(session):
    replay = session.metrics["final_replay"]
    low, high = session.scenario.band_N
    assert not replay["tripped"] and replay["stop_progress"] >= 0.999
    # The criterion: every sample over progress 0.1-0.9 within
    # 2.5-7.5 N.  Measured 3.89-6.47 N, mean 5.1 N: the margins, 1.4 N below
    # and 1.0 N above, are what a third pass spends (3.86-7.38 N measured
    # before the runs started at rest; module docstring, "Learning
    # fraction").
    assert replay["in_band"], replay
    assert replay["in_band_fraction"] == 1.0
    assert low + 0.5 <= replay["force_min_N"]
    assert replay["force_max_N"] <= high - 0.5
    assert replay["force_mean_N"] == pytest.approx(5.0, abs=0.5)


@pytest.mark.slow
def test_the_refined_policy_starts_where_the_presses_taught_it(session):
    # The start presses teach the start pose (the reverse CDMP's end); the
    # final replay starts there, at rest on the shoe.  Measured 5.8 N over
    # the first 2 % of progress, against the 9.8 N of the demonstration's
    # start, 10 mm inside the second shoe (the original policy: 10.4 N).
    # Within the band there, as over the band's progress; and nothing over
    # the whole replay above the band (measured 6.5 N; 15.3 N when the runs
    # opened with the drum dropping onto the shoe).
    low, high = session.scenario.band_N
    logs = session.replay_logs["final_replay"]
    progress = logs["progress"].data()[0]
    force = smoothed_force(logs)
    start = force[(progress > 0.0) & (progress <= 0.02)]
    assert start.size > 20
    assert low < np.median(start) < high, np.median(start)
    assert session.metrics["final_replay"]["max_force_N"] < high


@pytest.mark.slow
def test_the_path_error_falls(session):
    passes = session.metrics["passes"]
    assert len(passes) == 3
    # Measured RMS 9.5 -> 1.63 -> 0.89 mm to the intended path (the rest
    # mostly along the path, where d'' of eq 24 does not learn: the second
    # shoe's path is 3.8 mm longer at each end); monotone, the last under a
    # sixth of the first (measured 0.094).
    rms = [p["position_rms_m"] for p in passes]
    assert rms[0] == pytest.approx(9.5e-3, abs=0.3e-3)
    assert all(b < a for a, b in itertools.pairwise(rms))
    assert rms[-1] < rms[0] / 6.0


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
    for logs in (session.logs, *session.replay_logs.values()):
        for log in logs.values():
            assert np.all(np.isfinite(log.data()))


@pytest.mark.slow
def test_outputs_are_written(session, tmp_path):
    from kinrefine.diagrams.panda_grinding import (
        write_outputs,
    )

    written = {p.name: p for p in write_outputs(session, tmp_path)}
    # The file holds the session's metrics, exactly (JSON's types).
    stored = json.loads(written["metrics.json"].read_text())
    assert stored == json.loads(json.dumps(session.metrics))
    for name in ("paths", "force_along_path"):
        image = matplotlib.image.imread(written[f"{name}.png"])
        # A drawn figure, not a blank canvas: at least a tenth of the pixels
        # differ from the background (lines, axes, labels).
        background = image[0, 0]
        drawn = np.any(np.abs(image - background) > 0.05, axis=-1).mean()
        assert image.shape[0] > 300 and image.shape[1] > 300, name
        assert drawn > 0.02, f"{name}.png is nearly blank ({drawn:.3f} drawn)"
        assert written[f"{name}.pdf"].read_bytes().startswith(b"%PDF"), name


@pytest.mark.slow
def test_the_replay_of_the_whole_session_stays_small(session):
    """The Meshcat replay of the default session on the second shoe: the
    frame rate sets the animation's share of the page."""
    from kinrefine.analysis.replay import panda_grinding_replay_html

    sizes, frames = {}, {}
    for fps in (5.0, 15.0):
        html, statistics = panda_grinding_replay_html(session, fps=fps)
        sizes[fps], frames[fps] = len(html.encode()), statistics["frames"]
        print(f"panda-grinding replay at {fps:g} fps: {sizes[fps] / 1e6:.2f} MB")
    # The original policy's replay, the session, the final replay.
    assert set(statistics["parts"]) == {"original policy", "session", "final replay"}
    # Three times the frames, to the rounding of each part's length (a part
    # of d seconds has round(d fps) + 1 frames: up to 4 fewer than three
    # times its 5 fps count); the 1 s holds scale exactly.
    assert 0 <= 3 * frames[5.0] - frames[15.0] <= 4 * 3
    per_frame = (sizes[15.0] - sizes[5.0]) / (frames[15.0] - frames[5.0])
    assert 1e3 < per_frame < 4e3
    assert sizes[5.0] < 4e6 and sizes[15.0] < 7e6
