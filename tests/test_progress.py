"""The progress line: what it says, and when it stays quiet."""

import io

import numpy as np

from kinrefine.analysis.progress import (
    ProgressReporter,
    format_duration,
    format_progress,
    progress_wanted,
)
from kinrefine.diagrams.point_refinement import (
    expected_leg_durations,
)
from kinrefine.diagrams.point_scenario import (
    PointScenario,
)


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_line_has_time_realtime_factor_and_eta():
    # 10 s simulated in 5 s of wall time, a quarter done: 15 s to go.
    dut = format_progress("point a", 10.0, 5.0, 0.25)
    assert dut == "point a: t = 10.0 s, 2.00x realtime,  25 %, ETA 15 s"
    assert (
        format_progress("sweep", 1.0, 2.0, None) == "sweep: t = 1.0 s, 0.50x realtime"
    )


def test_durations():
    assert format_duration(42.4) == "42 s"
    assert format_duration(185.0) == "3 min 05 s"
    assert format_duration(3720.0) == "1 h 02 min"


def test_quiet_in_ci_or_when_asked_or_off_a_terminal(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    assert progress_wanted(Terminal())
    assert not progress_wanted(Terminal(), quiet=True)
    assert not progress_wanted(io.StringIO())
    monkeypatch.setenv("CI", "true")
    assert not progress_wanted(Terminal())


def test_reporter_redraws_in_place_and_ends_the_line():
    stream = Terminal()
    clock = iter([0.0, 1.0, 1.1, 2.0]).__next__
    dut = ProgressReporter(
        "run", stream=stream, enabled=True, min_interval_s=0.5, clock=clock
    )
    dut(1.0, 0.5)
    dut(1.05, 0.52)  # 0.1 s after the last draw: skipped
    dut(2.0, 1.0)
    dut.close()
    lines = stream.getvalue()
    assert lines.count("\r") == 2 and lines.endswith("\n")
    assert "run: t = 1.0 s, 1.00x realtime,  50 %, ETA 1 s" in lines


def test_disabled_reporter_writes_nothing():
    stream = Terminal()
    with ProgressReporter("run", stream=stream, quiet=True) as dut:
        dut(1.0, 0.5)
    assert stream.getvalue() == ""


def test_expected_leg_durations_of_the_default_plan():
    # Legs 0.6, 0.3, 1.0, 0.0, 1.0 at 0.15 /s, then back to 0 at 0.2 /s and
    # the velocity pass; a 0.5 s pause before every leg but the first, and
    # the 3 s press (end_dwell_s) at the legs that end at 0 or 1.
    scenario = PointScenario()
    dut = expected_leg_durations(scenario)
    travel = np.array([0.6, 0.3, 0.7, 1.0, 1.0]) / 0.15
    pauses = np.array([0.0, 0.5, 0.5, 0.5, 0.5])
    dwells = np.array([0.0, 0.0, 1.0, 1.0, 1.0]) * scenario.end_dwell_s
    assert scenario.end_dwell_s == 3.0
    np.testing.assert_allclose(dut[:5], travel + pauses + dwells)
    np.testing.assert_allclose(dut[5], 1.0 / 0.2 + 0.5)
    # 1 / pace integrated over the piecewise-linear profile 0.1 -> 0.25 -> 0.1:
    # 2 x 0.5 ln(2.5) / 0.15; 201 trapezoids agree to 1e-4.
    np.testing.assert_allclose(dut[6], np.log(2.5) / 0.15 + 0.5, rtol=1e-4)


def test_plan_durations_count_the_start_dwell_and_speed_profile():
    from kinrefine.diagrams.pass_plan import expected_plan_durations
    from kinrefine.systems.human_operator import Leg

    plan = [
        Leg(to=1.0, speed=0.2),
        Leg(to=0.3, speed=0.1, dwell=2.0),
        Leg(to=0.8, speed=0.2, speed_profile=[[0.3, 0.1], [0.8, 0.1]]),
    ]
    dut = expected_plan_durations(plan, turn_pause=0.5, start=0.6)
    # From 0.6 (where the hand takes hold) to 1 at 0.2 /s; back to 0.3 at
    # 0.1 /s, the pause and the dwell; the profile's 0.1 /s over 0.5.
    np.testing.assert_allclose(dut, [2.0, 7.0 + 0.5 + 2.0, 5.0 + 0.5])


def test_leg_progress_reports_rising_fractions_and_returns_the_leg():
    from kinrefine.diagrams.pass_plan import LegProgress
    from kinrefine.systems.human_operator import Leg

    calls = []
    plan = [Leg(to=1.0, speed=0.5), Leg(to=0.0, speed=0.5)]  # 2 s, 2.5 s
    dut = LegProgress(lambda t, f: calls.append((t, f)), plan, 0.5)
    legs = [0, 0, 1, 1, -1]
    for t, leg in zip((0.0, 1.0, 2.2, 10.0, 10.5), legs):
        assert dut(t, leg) == leg
    fractions = [f for _, f in calls]
    # 1 s into the 2 s leg of 4.5 s; the next leg's start; an overrun leg
    # stays at 95 % of its estimate; done.
    np.testing.assert_allclose(
        fractions, [0.0, 1.0 / 4.5, 2.0 / 4.5, (2.0 + 0.95 * 2.5) / 4.5, 1.0]
    )
    # Without a callback it only watches the leg.
    assert LegProgress(None, plan, 0.5)(1.0, 1) == 1
