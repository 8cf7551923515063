"""Progress of long simulations and sweeps on a terminal.

One line, rewritten in place with a carriage return: the simulated time, the
realtime factor (simulated over wall-clock seconds) and the estimated time
to completion.  Nothing is printed unless the stream is a terminal, and
nothing in CI (the ``CI`` environment variable that GitHub Actions, GitLab
and most other services set) or when the caller asks for quiet: logs then
hold results, not hundreds of rewritten lines.
"""

from __future__ import annotations

import os
import sys
import time
from typing import TextIO


def progress_wanted(stream: TextIO, quiet: bool = False) -> bool:
    """Whether to show progress on ``stream``: a terminal, not CI, not quiet."""
    if quiet or os.environ.get("CI", "").lower() not in ("", "0", "false"):
        return False
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())


def format_duration(seconds: float) -> str:
    """``seconds`` as ``42 s``, ``3 min 05 s`` or ``1 h 02 min``."""
    seconds = max(0.0, seconds)
    if seconds < 60.0:
        return f"{seconds:.0f} s"
    minutes, seconds = divmod(round(seconds), 60)
    if minutes < 60:
        return f"{minutes} min {seconds:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


def format_progress(
    label: str, sim_time: float, wall_time: float, fraction: float | None
) -> str:
    """The progress line (without the carriage return).

    Args:
        label: what runs, e.g. ``"point a"``.
        sim_time: simulated time so far [s].
        wall_time: wall-clock time so far [s].
        fraction: estimated fraction done in [0, 1], or None if unknown (no
            percentage, no ETA).
    """
    parts = [f"{label}: t = {sim_time:.1f} s"]
    if wall_time > 0.0:
        parts.append(f"{sim_time / wall_time:.2f}x realtime")
    if fraction is not None:
        fraction = min(max(fraction, 0.0), 1.0)
        parts.append(f"{100.0 * fraction:3.0f} %")
        if 0.0 < fraction < 1.0 and wall_time > 0.0:
            eta = wall_time * (1.0 - fraction) / fraction
            parts.append(f"ETA {format_duration(eta)}")
    return ", ".join(parts)


class ProgressReporter:
    """A callback ``reporter(sim_time, fraction)`` that draws the progress line.

    Redraws at most every ``min_interval_s`` of wall-clock time; call
    :meth:`close` (or use it as a context manager) to end the line.  When
    disabled (see :func:`progress_wanted`) every call returns at once.

    Args:
        label: what runs, printed first.
        stream: where to draw (default ``sys.stderr``, so stdout keeps only
            results).
        quiet: never draw.
        enabled: force drawing on (True) or off (False); None decides with
            :func:`progress_wanted`.
        min_interval_s: least wall-clock time between two redraws [s].
        clock: the wall clock (for tests).
    """

    def __init__(
        self,
        label: str,
        *,
        stream: TextIO | None = None,
        quiet: bool = False,
        enabled: bool | None = None,
        min_interval_s: float = 0.25,
        clock=time.perf_counter,
    ):
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.enabled = (
            progress_wanted(self.stream, quiet) if enabled is None else enabled
        )
        self.min_interval_s = min_interval_s
        self._clock = clock
        self._start = clock()
        self._last_draw = None
        self._width = 0

    def __call__(self, sim_time: float, fraction: float | None = None) -> None:
        if not self.enabled:
            return
        now = self._clock()
        if self._last_draw is not None and now - self._last_draw < self.min_interval_s:
            return
        self._last_draw = now
        line = format_progress(self.label, sim_time, now - self._start, fraction)
        # Pad over the tail of a longer previous line.
        self.stream.write("\r" + line.ljust(self._width))
        self.stream.flush()
        self._width = len(line)

    def close(self) -> None:
        """End the progress line (a newline if anything was drawn)."""
        if self.enabled and self._last_draw is not None:
            self.stream.write("\n")
            self.stream.flush()
        self._last_draw = None
        self._width = 0

    def __enter__(self) -> ProgressReporter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def expected_plan_durations(plan, turn_pause: float, start: float = 0.0):
    """The hand's own time for each leg of an operator's plan [s] (an estimate).

    As :func:`~kinrefine.diagrams.point_refinement.expected_leg_durations`
    for any list of :class:`~kinrefine.systems.human_operator.Leg`: the
    distance over the hand's pace (or its speed profile) from where the
    previous leg ended (``start`` for the first), the leg's dwell, and the
    turn pause before every leg after the first.  The robot lags the hand,
    so a session takes somewhat longer; for a progress line's ETA only.
    """
    import numpy as np

    durations, at = [], float(start)
    for index, leg in enumerate(plan):
        if leg.speed_profile:
            knots = np.asarray(leg.speed_profile, dtype=float)
            grid = np.linspace(min(at, leg.to), max(at, leg.to), 201)
            slowness = 1.0 / np.interp(grid, knots[:, 0], knots[:, 1])
            travel = float(np.sum(np.diff(grid) * (slowness[1:] + slowness[:-1])) / 2)
        else:
            travel = abs(leg.to - at) / leg.speed
        pause = turn_pause if index > 0 else 0.0
        durations.append(travel + float(leg.dwell) + pause)
        at = leg.to
    return np.asarray(durations, dtype=float)


class LegProgress:
    """Reports a guided session from the operator's current leg.

    ``watch(sim_time, leg)`` calls ``progress(sim_time, fraction)`` and
    returns ``leg``, so it wraps the ``current_leg`` callable of
    :func:`~kinrefine.diagrams.pass_plan.run_pass_plan`: the fraction is
    the legs done plus the time spent in the current one (capped at 95 % of
    its estimate) over the whole plan's estimate
    (:func:`expected_plan_durations`), as the point runner computes it.
    With ``progress`` None it only returns the leg.

    Args:
        progress: the callback, e.g. a :class:`ProgressReporter`, or None.
        plan: the operator's legs (``HumanOperator.plan``).
        turn_pause: the hand's pause at a turn [s] (``OperatorParams``).
        start: the progress where the hand takes hold.
        start_time: the simulated time when the session starts [s].
    """

    def __init__(self, progress, plan, turn_pause, *, start=0.0, start_time=0.0):
        self._progress = progress
        self._expected = expected_plan_durations(plan, turn_pause, start)
        self._done = [0.0]
        for duration in self._expected:
            self._done.append(self._done[-1] + float(duration))
        self._leg, self._leg_started = 0, float(start_time)

    def __call__(self, sim_time: float, leg: int) -> int:
        if leg != self._leg:
            self._leg, self._leg_started = leg, sim_time
        total = self._done[-1]
        if self._progress is not None:
            current = len(self._expected) if leg < 0 else leg
            within = 0.0
            if current < len(self._expected):
                # A leg that overruns its estimate stays just short of done.
                within = min(
                    sim_time - self._leg_started, 0.95 * self._expected[current]
                )
            fraction = (self._done[current] + within) / total if total > 0 else None
            self._progress(sim_time, fraction)
        return leg


__all__ = [
    "LegProgress",
    "ProgressReporter",
    "expected_plan_durations",
    "format_duration",
    "format_progress",
    "progress_wanted",
]
