"""``kinrefine sweep``: a spec's runs as Dask tasks, one results table.

:func:`run_sweep` expands a spec (:mod:`.sweep_spec`, validated before any
run starts), skips the runs the output folder already holds, submits the
rest to Dask distributed (:func:`~.sweep_task.execute_run`, each run a
child process of a worker with its timeout) and records every run as it
ends.  The scheduler is a LocalCluster of processes, one worker a core and
one thread a worker (the runs are CPU-bound Python and numba), or any
running scheduler by address (``dask-jobqueue``, Kubernetes: its workers
need kinrefine installed; the results come back to this process, so no
shared file system is needed).

The output folder::

    results.parquet      one row a run (pandas.read_parquet)
    summary.json, .md    success rates (Wilson), metric means (t), by factor
    runs/RUN_ID/         scenario.yaml (run it again with ``kinrefine
                         simulate --scenario``), metrics.json, error.txt
    figures/             success against each factor, a heat map of two,
                         each metric's distribution (PNG and PDF)

A row holds ``run_id``, ``run_index``, the factors (their names as
columns; a level's name for a levels factor, JSON for a list value),
``seed``, ``status``, ``success``, ``reason``, ``wall_time_s``, ``worker``
and every number and flag of metrics.json as ``metrics.<dotted path>``
(list entries by index; the spec's metrics also under the names it gives
them, e.g. ``metrics.passes.-1.position_rms_m``).

Status: ``ok``; ``error`` (the run raised, or lacks a spec metric);
``diverged`` (a non-finite number in its metrics); ``timeout``;
``worker-lost`` (its worker died more often than the scheduler's
``allowed-failures``: a death below that is retried by Dask on another
worker).  Resume: the same command again skips every run whose
``run_id`` (:func:`~.sweep_spec.run_id`) the table holds as ok, error or
diverged, outcomes of the scenario, and runs again the timed-out and lost
ones, outcomes of the machine.  The table is rewritten atomically (a temp
file, then ``os.replace``) after every run, so Ctrl-C or a crash leaves the
table of the runs that ended; on Ctrl-C the summary is rewritten for it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import TextIO

import pandas as pd
from distributed import Client, KilledWorker, LocalCluster, as_completed

from kinrefine.analysis.progress import format_duration, progress_wanted
from kinrefine.analysis.sweep_plots import plot_sweep
from kinrefine.analysis.sweep_spec import is_success, metric_value
from kinrefine.analysis.sweep_summary import format_markdown, summarize
from kinrefine.analysis.sweep_task import execute_run
from kinrefine.models.files import atomic_write_bytes, atomic_write_text

TABLE_NAME = "results.parquet"
KEPT_ON_RESUME = ("ok", "error", "diverged")
FIRST_COLUMNS = ("run_id", "run_index")
RUN_COLUMNS = ("seed", "status", "success", "reason", "wall_time_s", "worker")


@dataclasses.dataclass
class SweepOutcome:
    """What :func:`run_sweep` did: the table, the summary, counts, files."""

    table: pd.DataFrame
    summary: dict
    executed: int
    skipped: int
    files: list


def run_sweep(
    spec,
    out,
    *,
    client: Client | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    quiet: bool = False,
    runner: str | None = None,
    on_row=None,
    stream: TextIO | None = None,
    figures: bool = True,
) -> SweepOutcome:
    """Run (or resume) the sweep of ``spec`` into the folder ``out``.

    Args:
        spec: a :class:`~.sweep_spec.SweepSpec` (:func:`~.sweep_spec.load_spec`).
        out: the output folder (module docstring); an earlier sweep's table
            there is resumed.
        client: a Dask client to use (not closed); else one is made:
        workers: workers of the LocalCluster (default one a core).
        scheduler: address of a running Dask scheduler instead.
        quiet: no progress line (it is drawn only on a terminal anyway).
        runner: ``module:function`` running each scenario instead of its
            kind's session (:mod:`.sweep_child`; for tests).
        on_row: called with each recorded row, after the table is written.
        stream: where progress goes (default stderr).
        figures: also draw the figures.

    Raises:
        KeyboardInterrupt: after the table of the runs that ended and its
            summary are written and the pending runs are cancelled.
    """
    out = Path(out)
    rows = load_rows(out / TABLE_NAME)
    done = {run_id for run_id, row in rows.items() if row["status"] in KEPT_ON_RESUME}
    pending = [run for run in spec.runs if run.run_id not in done]
    progress = SweepProgress(
        len(spec.runs), len(spec.runs) - len(pending), stream=stream, quiet=quiet
    )
    executed = 0
    if pending:
        with _dask_client(client, workers, scheduler) as dask_client:
            futures = {
                dask_client.submit(
                    execute_run,
                    {
                        "scenario_text": run.scenario_text(),
                        "timeout_s": spec.timeout_s,
                        "runner": runner,
                    },
                    pure=False,
                ): run
                for run in pending
            }
            progress.draw()
            try:
                for future in as_completed(futures):
                    run = futures.pop(future)
                    row = record_run(out, spec, run, _result_of(future))
                    rows[run.run_id] = row
                    write_table(out / TABLE_NAME, rows)
                    executed += 1
                    progress.update(row["status"] != "ok")
                    if on_row is not None:
                        on_row(row)
            except KeyboardInterrupt:
                # An earlier command's summary would describe another table.
                if rows:
                    write_summary(out, spec, rows_table(rows))
                raise
            finally:
                # Ctrl-C or an error: the rest is cancelled, the table holds
                # every run that ended.
                dask_client.cancel(list(futures))
                progress.close()
    table = rows_table(rows)
    summary, files = write_summary(out, spec, table)
    if figures and len(table):
        files += plot_sweep(spec, table, summary, out / "figures")
    return SweepOutcome(table, summary, executed, len(spec.runs) - len(pending), files)


def write_summary(out: Path, spec, table: pd.DataFrame) -> tuple[dict, list]:
    """Summarize ``table``; write summary.json and summary.md atomically."""
    summary = summarize(spec, table)
    files = [
        atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n"),
        atomic_write_text(out / "summary.md", format_markdown(summary)),
    ]
    return summary, files


def _result_of(future) -> dict:
    """The task's result, or a worker-lost record for what Dask raised."""
    try:
        return future.result()
    except KilledWorker as error:
        reason = f"its worker died ({error})"
    except Exception as error:
        reason = f"{type(error).__name__}: {error}"
    return {"status": "worker-lost", "reason": reason, "wall_time_s": math.nan}


def record_run(out: Path, spec, run, result: dict) -> dict:
    """Classify a task's ``result``, write the run's folder, return its row."""
    folder = out / "runs" / run.run_id
    atomic_write_text(folder / "scenario.yaml", run.scenario_text())
    status, reason = result["status"], result.get("reason", "")
    metrics = result.get("metrics")
    flat, success = {}, False
    if status == "completed":
        atomic_write_text(folder / "metrics.json", json.dumps(metrics, indent=2) + "\n")
        status, reason, flat, success = classify_metrics(spec, metrics)
    if result.get("traceback"):
        atomic_write_text(folder / "error.txt", result["traceback"] + "\n")
    row = {"run_id": run.run_id, "run_index": run.index}
    row.update({name: _cell(value) for name, value in run.factors.items()})
    row.update(
        {
            "seed": run.seed,
            "status": status,
            "success": bool(success),
            "reason": reason,
            "wall_time_s": float(result.get("wall_time_s", math.nan)),
            "worker": result.get("worker", ""),
        }
    )
    row.update(flat)
    return row


def classify_metrics(spec, metrics: dict):
    """(status, reason, flat metrics, success) of a completed run."""
    flat = flatten_metrics(metrics)
    for name in spec.metrics:
        try:
            value = metric_value(metrics, name)
        except KeyError as error:
            return "error", str(error.args[0]), flat, False
        if isinstance(value, bool | int | float):
            flat[f"metrics.{name}"] = value
    # The spec's metrics first: the reason names the one the study is about.
    named = [f"metrics.{name}" for name in spec.metrics if f"metrics.{name}" in flat]
    for name in dict.fromkeys([*named, *flat]):
        value = flat[name]
        if isinstance(value, float) and not math.isfinite(value):
            return "diverged", f"{name} is {value}", flat, False
    try:
        success = is_success(spec.success, metrics)
    except (KeyError, ValueError) as error:
        return "error", str(error.args[0]), flat, False
    return "ok", "", flat, success


def flatten_metrics(metrics: dict, prefix: str = "metrics.") -> dict:
    """Every number and flag of a metrics.json document by dotted path; the
    ``scenario`` some sessions echo is left out (the factors say it)."""
    flat = {}

    def walk(value, path):
        if isinstance(value, dict):
            for key, item in value.items():
                if not (path == prefix and key == "scenario"):
                    walk(item, f"{path}{key}.")
        elif isinstance(value, list):
            for index, item in enumerate(value):
                walk(item, f"{path}{index}.")
        elif isinstance(value, bool | int | float):
            flat[path[:-1]] = value

    walk(metrics, prefix)
    return flat


def _cell(value):
    """A factor's value as a table cell: a number, a string, or JSON."""
    if isinstance(value, bool | int | float | str):
        return value
    return json.dumps(value)


def load_rows(path: Path) -> dict:
    """run_id -> row of an earlier sweep's table (empty if there is none)."""
    if not path.exists():
        return {}
    table = pd.read_parquet(path)
    return {
        row["run_id"]: {k: v for k, v in row.items() if not _missing(v)}
        for row in table.to_dict("records")
    }


def _missing(value) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def rows_table(rows: dict) -> pd.DataFrame:
    """The rows as a table, by run index, run columns first."""
    ordered = sorted(rows.values(), key=lambda row: row["run_index"])
    table = pd.DataFrame(ordered)
    if table.empty:
        return pd.DataFrame(columns=[*FIRST_COLUMNS, *RUN_COLUMNS])
    metrics = sorted(c for c in table.columns if c.startswith("metrics."))
    fixed = [*FIRST_COLUMNS, *RUN_COLUMNS]
    for column in fixed:
        if column not in table:
            # A column no row has a value in (seed, without seeds).
            table[column] = None
    factors = [c for c in table.columns if c not in fixed and c not in metrics]
    return table[[*FIRST_COLUMNS, *factors, *RUN_COLUMNS, *metrics]]


def write_table(path: Path, rows: dict) -> Path:
    """Write the rows as Parquet, atomically (temp file, ``os.replace``)."""
    buffer = io.BytesIO()
    rows_table(rows).to_parquet(buffer, index=False)
    return atomic_write_bytes(path, buffer.getvalue())


@contextlib.contextmanager
def _dask_client(client, workers, scheduler):
    """The caller's client (left open), or one of our own (closed after)."""
    if client is not None:
        yield client
        return
    if scheduler is not None:
        with Client(scheduler) as own:
            yield own
        return
    with (
        LocalCluster(
            n_workers=workers or os.cpu_count() or 1,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
        ) as cluster,
        Client(cluster) as own,
    ):
        yield own


class SweepProgress:
    """The progress line: runs done of the total, failures, ETA.

    Drawn on ``stream`` (default stderr) only where
    :func:`~kinrefine.analysis.progress.progress_wanted` says so.
    """

    def __init__(self, total, skipped, *, stream=None, quiet=False, clock=time.time):
        self.stream = sys.stderr if stream is None else stream
        self.enabled = progress_wanted(self.stream, quiet)
        self.total, self.skipped, self.clock = total, skipped, clock
        self.done = self.failed = 0
        self.start = clock()
        self.width = 0

    def line(self) -> str:
        finished = self.skipped + self.done
        parts = [f"sweep: {finished}/{self.total} runs"]
        if self.skipped:
            parts.append(f"{self.skipped} from before")
        parts.append(f"{self.failed} failed")
        remaining = self.total - finished
        if self.done and remaining:
            per_run = (self.clock() - self.start) / self.done
            parts.append(f"ETA {format_duration(per_run * remaining)}")
        return ", ".join(parts)

    def update(self, failed: bool) -> None:
        """Count a run that ended, and redraw."""
        self.done += 1
        self.failed += int(failed)
        self.draw()

    def draw(self) -> None:
        if self.enabled:
            line = self.line()
            self.stream.write("\r" + line.ljust(self.width))
            self.stream.flush()
            self.width = len(line)

    def close(self) -> None:
        if self.enabled and self.width:
            self.stream.write("\n")
            self.stream.flush()


__all__ = [
    "KEPT_ON_RESUME",
    "TABLE_NAME",
    "SweepOutcome",
    "SweepProgress",
    "classify_metrics",
    "flatten_metrics",
    "load_rows",
    "record_run",
    "rows_table",
    "run_sweep",
    "write_summary",
    "write_table",
]
