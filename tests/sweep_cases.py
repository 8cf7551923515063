"""Stand-in sessions for the sweep tests: a run in milliseconds, not minutes.

:func:`stand_in_session` is a runner of the form the sweep's child process
takes (``--runner sweep_cases:stand_in_session``): it gets the real,
validated point scenario and returns metrics computed from its fields, so
that a sweep's whole path (spec, Dask, the child process, the table) runs
without a simulation.  The scenario's ``offset_middle_deg`` selects what the
run does; ``offset_end_m`` is echoed as its metric.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path
from types import SimpleNamespace

RAISES_DEG = 13.0
"""The run raises a RuntimeError."""
DIVERGES_DEG = 17.0
"""The run's metric is NaN."""
HANGS_DEG = 19.0
"""The run sleeps for an hour (past any test's timeout)."""
KILLS_WORKER_DEG = 23.0
"""The run kills its worker (the child's parent) with SIGKILL; once only if
the environment variable ``KINREFINE_TEST_KILL_MARKER`` names a file,
which the first run creates."""
SLOW_DEG = 29.0
"""The run takes 1.5 s."""
SUCCESS_BELOW_M = 0.01
"""``replay.success`` is ``offset_end_m`` < this."""


def stand_in_session(scenario):
    """Metrics from ``scenario`` (module docstring)."""
    behaviour = scenario.offset_middle_deg
    if behaviour == RAISES_DEG:
        raise RuntimeError("stand-in session failed on purpose")
    if behaviour == HANGS_DEG:
        time.sleep(3600.0)
    if behaviour == SLOW_DEG:
        time.sleep(1.5)
    if behaviour == KILLS_WORKER_DEG:
        marker = os.environ.get("KINREFINE_TEST_KILL_MARKER")
        if marker is None or not Path(marker).exists():
            if marker is not None:
                Path(marker).touch()
            os.kill(os.getppid(), signal.SIGKILL)
            # The child's orphan check ends this process.
            time.sleep(60.0)
    error = scenario.offset_end_m
    if behaviour == DIVERGES_DEG:
        error = float("nan")
    return SimpleNamespace(
        metrics={
            "scenario": {"offset_end_m": scenario.offset_end_m},
            "passes": [
                {"position_rms_m": 2.0 * scenario.offset_end_m},
                {"position_rms_m": error, "direction_changes": 2},
            ],
            "replay": {"success": scenario.offset_end_m < SUCCESS_BELOW_M},
            "simulation": {"wall_time_s": 0.0},
            "seed": scenario.operator.noise_seed,
        }
    )


def set_environment(key: str, value: str | None) -> None:
    """Set (or, for None, remove) an environment variable of this process;
    for ``client.run`` on the workers."""
    if value is None:
        os.environ.pop(key, None)
    else:
        os.environ[key] = value
