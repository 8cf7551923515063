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


__all__ = [
    "ProgressReporter",
    "format_duration",
    "format_progress",
    "progress_wanted",
]
