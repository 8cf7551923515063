"""The process of one sweep run: ``python -m kinrefine.analysis.sweep_child DIR``.

Reads ``DIR/scenario.yaml`` through the scenario files' loader (validated
again), runs the scenario with the runner its kind's entry in
:mod:`kinrefine.diagrams.scenario_registry` names (the session ``kinrefine
simulate`` runs, without figures, replays or the point scenario's batch
baselines) and writes ``DIR/metrics.json``.  An error leaves its traceback
on stderr and exit code 1.  ``--runner
module:function`` runs the scenario with another function of the same
form, ``run(scenario)`` returning a result with ``metrics`` (the sweep
tests' stand-in sessions).
:mod:`kinrefine.analysis.sweep_task` starts it and enforces the timeout.

The child ends itself when its parent, the Dask worker, is gone (a worker
killed by its nanny or by hand): its parent's pid changes when it is
orphaned, which a daemon thread checks twice a second.  A run then never
outlives the sweep that asked for it.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import threading
import time
from pathlib import Path

from kinrefine.diagrams.scenario_files import load_scenario, scenario_kind
from kinrefine.diagrams.scenario_registry import scenario_entry
from kinrefine.models.files import atomic_write_text

ORPHAN_CHECK_S = 0.5


def resolve_runner(name: str | None, kind: str):
    """The function ``module:function`` names, or (``name`` None) the
    registered session runner of scenario ``kind``."""
    if name is None:
        return scenario_entry(kind).runner()
    module, _, function = name.partition(":")
    return getattr(importlib.import_module(module), function)


def run_folder(folder, runner: str | None = None) -> Path:
    """Run ``folder/scenario.yaml`` (with ``runner``, ``module:function``, or
    its kind's); write and return ``folder/metrics.json``."""
    folder = Path(folder)
    scenario = load_scenario(folder / "scenario.yaml")
    result = resolve_runner(runner, scenario_kind(scenario))(scenario)
    return atomic_write_text(
        folder / "metrics.json", json.dumps(result.metrics, indent=2) + "\n"
    )


def _exit_when_orphaned(parent: int) -> None:
    while True:
        time.sleep(ORPHAN_CHECK_S)
        if os.getppid() != parent:
            os._exit(3)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m kinrefine.analysis.sweep_child")
    parser.add_argument("folder", help="holds scenario.yaml; gets metrics.json")
    parser.add_argument("--runner", default=None, help="module:function")
    args = parser.parse_args(argv)
    threading.Thread(
        target=_exit_when_orphaned, args=(os.getppid(),), daemon=True
    ).start()
    run_folder(args.folder, args.runner)
    return 0


if __name__ == "__main__":
    sys.exit(main())
