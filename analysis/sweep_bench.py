"""``kinrefine sweep SPEC --bench``: sweep throughput at 1 and 2 workers.

The spec's runs are swept from scratch on a LocalCluster of one worker,
then of two (``OUT/workers_1/``, ``OUT/workers_2/``, each rewritten), timed
from the first submission to the last result (cluster start excluded):

* ``runs_per_hour`` at each worker count;
* ``scaling_efficiency``: runs per hour at 2 workers over twice those at 1
  (1.0 is perfect; the target is 0.85);
* ``run_overhead_s``: per run, its wall time in the task less the
  simulation's own (``metrics.simulation.wall_time_s``): the child
  process's start, imports, the policy fit and the diagram's construction
  (:mod:`.sweep_task`), the median over the runs;
* ``scheduler_overhead_ms``: the scheduler's cost per task, from
  :data:`NOOP_TASKS` no-op tasks on the one-worker cluster, mapped at
  once (throughput) and one after another (round trip).

Give it a spec of equal, short runs, and at least four of them per worker,
so that the last run does not leave a worker idle for long; a busy machine
shows in ``load_average`` (1, 5, 15 min) at the start.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import time
from pathlib import Path

from distributed import Client, LocalCluster

from kinrefine.analysis.sweep import run_sweep
from kinrefine.analysis.sweep_task import noop
from kinrefine.models.files import atomic_write_text

WORKER_COUNTS = (1, 2)
NOOP_TASKS = 500
ROUND_TRIPS = 50


def scheduler_overhead_ms(client: Client) -> dict:
    """Milliseconds per no-op task: mapped at once, and one at a time."""
    client.gather(client.map(noop, range(20), pure=False))
    start = time.perf_counter()
    client.gather(client.map(noop, range(NOOP_TASKS), pure=False))
    mapped = (time.perf_counter() - start) / NOOP_TASKS
    start = time.perf_counter()
    for index in range(ROUND_TRIPS):
        client.submit(noop, index, pure=False).result()
    round_trip = (time.perf_counter() - start) / ROUND_TRIPS
    return {"mapped": 1e3 * mapped, "round_trip": 1e3 * round_trip}


def run_sweep_bench(spec, out, *, quiet: bool = False) -> dict:
    """Run the bench (module docstring); write and return ``OUT/bench.json``."""
    out = Path(out)
    report = {
        "spec": str(spec.path),
        "runs": len(spec.runs),
        "cpu_count": os.cpu_count(),
        "load_average": list(os.getloadavg()),
        "workers": {},
    }
    for count in WORKER_COUNTS:
        folder = out / f"workers_{count}"
        shutil.rmtree(folder, ignore_errors=True)
        with (
            LocalCluster(
                n_workers=count,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            ) as cluster,
            Client(cluster) as client,
        ):
            client.wait_for_workers(count)
            start = time.perf_counter()
            outcome = run_sweep(spec, folder, client=client, quiet=quiet, figures=False)
            wall = time.perf_counter() - start
            entry = {
                "wall_s": wall,
                "runs_per_hour": 3600.0 * len(spec.runs) / wall,
                "statuses": outcome.summary["statuses"],
            }
            table = outcome.table
            column = "metrics.simulation.wall_time_s"
            if column in table:
                ok = table[table["status"] == "ok"]
                entry["run_overhead_s"] = statistics.median(
                    (ok["wall_time_s"] - ok[column]).tolist()
                )
            if count == 1:
                report["scheduler_overhead_ms"] = scheduler_overhead_ms(client)
        report["workers"][str(count)] = entry
    one, two = (report["workers"][str(n)]["runs_per_hour"] for n in WORKER_COUNTS)
    report["scaling_efficiency"] = two / (2.0 * one)
    atomic_write_text(out / "bench.json", json.dumps(report, indent=2) + "\n")
    return report


def format_bench(report: dict) -> str:
    """The bench as a few lines of text."""
    lines = [
        f"sweep bench: {report['runs']} runs of {report['spec']} "
        f"({report['cpu_count']} cores, load "
        + " ".join(f"{x:.2f}" for x in report["load_average"])
        + ")"
    ]
    for count, entry in report["workers"].items():
        overhead = entry.get("run_overhead_s")
        lines.append(
            f"  {count} worker(s): {entry['runs_per_hour']:.1f} runs/h "
            f"({entry['wall_s']:.1f} s)"
            + (f", run overhead {overhead:.2f} s" if overhead is not None else "")
            + f"; {entry['statuses']}"
        )
    lines.append(
        f"  scaling efficiency at 2 workers: {report['scaling_efficiency']:.3f}"
    )
    scheduler = report["scheduler_overhead_ms"]
    lines.append(
        f"  scheduler per task: {scheduler['mapped']:.2f} ms mapped, "
        f"{scheduler['round_trip']:.2f} ms round trip"
    )
    return "\n".join(lines)


__all__ = ["format_bench", "run_sweep_bench", "scheduler_overhead_ms"]
