"""One sweep run as a Dask task: the scenario in a child process, timed out.

:func:`execute_run` is what a sweep submits to a Dask worker.  It writes
the run's scenario file to a temporary folder, starts
``python -m kinrefine.analysis.sweep_child FOLDER`` (:mod:`.sweep_child`)
and waits for it at most the run's timeout; then it kills the child's
process group and reports a timeout.  Why a child process and not the
worker's own thread: Dask cannot stop a running task, and a simulation can
hang inside one ``Simulator.AdvanceTo`` (an integrator that stalls in C++
calls back no Python), so only a process boundary lets the timeout hold
whatever the run does; a crash of the run (a segfault, memory) then takes
down the child, not the worker.  The price is the child's start, Python
and the imports, paid once a run (the sweep bench reports it).

The worker module imports nothing heavy: the workers of a remote scheduler
need kinrefine installed, but load Drake only in the children.

The result is a plain dict: ``status`` ("completed", "error", "timeout"),
``reason``, ``metrics`` (metrics.json, for a completed run), ``traceback``
(the child's stderr tail, for an error), ``wall_time_s`` and ``worker``.
The client (:mod:`.sweep`) classifies completed runs (diverged, success).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from distributed import get_worker

CHILD_MODULE = "kinrefine.analysis.sweep_child"
TRACEBACK_CHARS = 4000
"""How much of a failed child's stderr a result keeps (its tail)."""

SINGLE_THREAD_ENVIRONMENT = {
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}
"""A run gets one core (one worker a core): its libraries start no threads
of their own to contend for it (a caller's own setting wins)."""


def execute_run(payload: dict) -> dict:
    """Run one scenario in a child process; the task a sweep submits.

    Args:
        payload: ``scenario_text`` (a full scenario file), ``timeout_s``
            (wall-clock limit [s]) and ``runner`` (``module:function``, or
            None for the kind's session; :mod:`.sweep_child`).
    """
    start = time.perf_counter()
    worker = worker_name()
    with tempfile.TemporaryDirectory(prefix="kinrefine-run-") as folder:
        folder = Path(folder)
        (folder / "scenario.yaml").write_text(payload["scenario_text"])
        environment = {**SINGLE_THREAD_ENVIRONMENT, **os.environ}
        command = [sys.executable, "-m", CHILD_MODULE, str(folder)]
        if payload.get("runner"):
            command += ["--runner", payload["runner"]]
        with open(folder / "stderr.txt", "wb") as stderr:
            child = subprocess.Popen(
                command,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=stderr,
                env=environment,
                start_new_session=True,
            )
            try:
                code = child.wait(timeout=payload["timeout_s"])
            except subprocess.TimeoutExpired:
                _kill(child)
                return {
                    "status": "timeout",
                    "reason": f"passed its timeout of {payload['timeout_s']:g} s "
                    "(wall clock); the run's process was killed",
                    "wall_time_s": time.perf_counter() - start,
                    "worker": worker,
                }
            except BaseException:
                _kill(child)
                raise
        wall = time.perf_counter() - start
        if code != 0:
            text = (folder / "stderr.txt").read_text(errors="replace").strip()
            reason = text.splitlines()[-1] if text else ""
            if code < 0:
                reason = f"the run's process ended by signal {-code} {reason}".strip()
            return {
                "status": "error",
                "reason": reason or f"the run's process exited with code {code}",
                "traceback": text[-TRACEBACK_CHARS:],
                "wall_time_s": wall,
                "worker": worker,
            }
        metrics = json.loads((folder / "metrics.json").read_text())
    return {
        "status": "completed",
        "reason": "",
        "metrics": metrics,
        "wall_time_s": wall,
        "worker": worker,
    }


def worker_name() -> str:
    """The Dask worker's address, or host:pid outside a worker."""
    try:
        return get_worker().address
    except ValueError:
        return f"{socket.gethostname()}:{os.getpid()}"


def noop(index: int) -> int:
    """A task that does nothing: the scheduler's own cost per task."""
    return index


def _kill(child: subprocess.Popen) -> None:
    try:
        os.killpg(child.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    child.wait()


__all__ = ["execute_run", "noop", "worker_name"]
