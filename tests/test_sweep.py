"""Sweeps on a LocalCluster: outcomes recorded, timeouts, a killed worker,
resume after an interrupt, a bad spec refused, the shipped study specs.

The runs are stand-in sessions (:mod:`sweep_cases`) on real, validated
point scenarios: every part of a sweep but the simulation, each run a few
seconds (most of it the child process's import of Drake).  One slow test
runs real point sessions through ``kinrefine sweep``.
"""

import dataclasses
import inspect
import io
import json
import os
from pathlib import Path

import dask
import numpy as np
import pandas as pd
import pytest
import sweep_cases
from distributed import Client, LocalCluster

from kinrefine.analysis import sweep as sweep_module
from kinrefine.analysis.sweep import SweepProgress, run_sweep
from kinrefine.analysis.sweep_child import resolve_runner
from kinrefine.analysis.sweep_spec import load_spec, select_runs, spec_from_document
from kinrefine.analysis.sweep_summary import wilson_interval
from kinrefine.cli import main
from kinrefine.diagrams.scenario_files import SCENARIO_KINDS
from kinrefine.diagrams.scenario_registry import scenario_entry

STAND_IN = "sweep_cases:stand_in_session"
TESTS = Path(__file__).resolve().parent
STUDIES = TESTS.parent / "models" / "studies"


@pytest.fixture(scope="module")
def cluster_environment():
    """PYTHONPATH with this folder, for the workers' children to import
    :mod:`sweep_cases`; restored after the module."""
    saved = {key: os.environ.get(key) for key in ("PYTHONPATH",)}
    paths = [str(TESTS), *filter(None, [saved["PYTHONPATH"]])]
    os.environ["PYTHONPATH"] = os.pathsep.join(paths)
    yield
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


ONE_TASK_A_WORKER = {"distributed.scheduler.worker-saturation": 1.0}
"""A worker holds only the task it runs: a killed worker takes no queued
run with it (the default, 1.1, sends a second to a one-thread worker)."""


@pytest.fixture(scope="module")
def client(cluster_environment):
    with (
        dask.config.set(ONE_TASK_A_WORKER),
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as dask_client,
    ):
        dask_client.wait_for_workers(2)
        yield dask_client


def stand_in_spec(tmp_path, cases, **keys):
    """A point spec whose levels factor ``case`` picks stand-in behaviours."""
    document = {
        "scenario": "point",
        "factors": {"case": {"levels": cases}},
        "metrics": ["passes.-1.position_rms_m"],
        "success": "replay.success",
        "timeout_s": 120,
        **keys,
    }
    return spec_from_document(document, tmp_path / "spec.yaml")


def leftover_children():
    """Processes still running a stand-in child (none once a sweep ends)."""
    found = []
    for entry in Path("/proc").iterdir():
        try:
            command = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if (
            b"kinrefine.analysis.sweep_child" in command
            and STAND_IN.encode() in command
        ):
            found.append(int(entry.name))
    return found


def test_tiny_sweep_records_each_run(tmp_path, client):
    """Two runs, one a worker: a completed run and one that raises."""
    spec = stand_in_spec(
        tmp_path,
        {
            "small": {"offset_end_m": 0.005},
            "raises": {"offset_middle_deg": sweep_cases.RAISES_DEG},
        },
    )
    # By address, as ``--scheduler``: a client of its own on the cluster.
    address = client.scheduler.address
    outcome = run_sweep(spec, tmp_path / "out", scheduler=address, runner=STAND_IN)
    assert (outcome.executed, outcome.skipped) == (2, 0)
    table = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert table["run_id"].tolist() == [run.run_id for run in spec.runs]
    table = table.set_index("case")
    assert table["status"].to_dict() == {"small": "ok", "raises": "error"}
    assert "stand-in session failed on purpose" in table.loc["raises", "reason"]
    assert table["success"].to_dict() == {"small": True, "raises": False}
    # Metrics flattened by dotted path, the spec's under its own name, and
    # the echoed scenario left out; exact: JSON carries the doubles as is.
    assert table.loc["small", "metrics.passes.-1.position_rms_m"] == 0.005
    assert table.loc["small", "metrics.passes.0.position_rms_m"] == 0.01
    assert table.loc["small", "metrics.passes.1.direction_changes"] == 2
    assert not any(column.startswith("metrics.scenario") for column in table)
    assert set(table["worker"]) <= set(client.scheduler_info()["workers"])
    assert (table["wall_time_s"] > 0.0).all()
    for case, row in table.iterrows():
        folder = tmp_path / "out" / "runs" / row["run_id"]
        assert (folder / "scenario.yaml").is_file()
        assert (folder / "metrics.json").is_file() == (case == "small")
        assert (folder / "error.txt").is_file() == (case == "raises")
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["success"]["successes"] == 1 and summary["success"]["runs"] == 2
    assert summary["success"]["interval"] == pytest.approx(wilson_interval(1, 2))
    # Over the completed run only.
    mean = summary["metrics"]["passes.-1.position_rms_m"]
    assert (mean["runs"], mean["mean"]) == (1, 0.005)
    assert "| small | 1 | 1 | 1.000 |" in (tmp_path / "out" / "summary.md").read_text()
    figures = {path.name for path in (tmp_path / "out" / "figures").iterdir()}
    assert {"success_case.png", "success_case.pdf"} <= figures
    assert "distribution_passes_-1_position_rms_m.png" in figures
    assert leftover_children() == []


@pytest.mark.slow
def test_timed_out_and_diverged_runs_are_recorded(tmp_path, client):
    spec = stand_in_spec(
        tmp_path,
        {
            "hangs": {"offset_middle_deg": sweep_cases.HANGS_DEG},
            "diverges": {"offset_middle_deg": sweep_cases.DIVERGES_DEG},
        },
        timeout_s=20,
    )
    outcome = run_sweep(spec, tmp_path / "out", client=client, runner=STAND_IN)
    table = outcome.table.set_index("case")
    assert table["status"].to_dict() == {"hangs": "timeout", "diverges": "diverged"}
    assert "passed its timeout of 20 s" in table.loc["hangs", "reason"]
    # The task returned at its timeout, not after the hour the run sleeps.
    assert 20.0 <= table.loc["hangs", "wall_time_s"] < 60.0
    # The NaN came through metrics.json; the spec's metric is named first.
    assert table.loc["diverges", "reason"] == (
        "metrics.passes.-1.position_rms_m is nan"
    )
    assert leftover_children() == []
    # A timeout is the machine's outcome, not the scenario's: run again.
    again = run_sweep(
        dataclasses.replace(spec, timeout_s=3.0),
        tmp_path / "out",
        client=client,
        runner=STAND_IN,
    )
    assert (again.executed, again.skipped) == (1, 1)
    assert "passed its timeout of 3 s" in again.table["reason"].iloc[0]


@pytest.mark.slow
def test_interrupt_then_resume_runs_only_the_rest(tmp_path, client):
    cases = {f"end{i}": {"offset_end_m": 0.002 * (i + 1)} for i in range(4)}
    spec = stand_in_spec(tmp_path, cases)
    out = tmp_path / "out"

    def interrupt(row):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, client=client, runner=STAND_IN, on_row=interrupt)
    first = pd.read_parquet(out / "results.parquet")
    assert len(first) == 1 and first["status"].tolist() == ["ok"]
    resumed = run_sweep(spec, out, client=client, runner=STAND_IN)
    assert (resumed.executed, resumed.skipped) == (3, 1)
    table = pd.read_parquet(out / "results.parquet")
    assert table["run_index"].tolist() == [0, 1, 2, 3]
    assert table["run_id"].tolist() == [run.run_id for run in spec.runs]
    assert (table["status"] == "ok").all()
    kept = table.set_index("run_id").loc[first["run_id"][0]]
    assert kept["wall_time_s"] == first["wall_time_s"][0]  # not run again
    again = run_sweep(spec, out, client=client, runner=STAND_IN)
    assert (again.executed, again.skipped) == (0, 4)


def instant_run(payload):
    """execute_run's stand-in in the client's own process: the run's
    offset_end_m as its metric, at once (no child, no Drake)."""
    offset = float(payload["scenario_text"].split("offset_end_m:")[1].split()[0])
    return {
        "status": "completed",
        "metrics": {"passes": [{"position_rms_m": offset}]},
        "wall_time_s": 0.0,
        "worker": "in-process",
    }


def test_ctrl_c_leaves_a_table_and_summary_that_agree_and_resumes(
    tmp_path, monkeypatch
):
    # Threads, not processes: the patched execute_run runs in this process,
    # so the whole interrupt-and-resume path takes a second.
    monkeypatch.setattr(sweep_module, "execute_run", instant_run)
    offsets = [0.001, 0.002, 0.003, 0.004]
    spec = spec_from_document(
        {
            "scenario": "point",
            "factors": {"offset_end_m": offsets},
            "metrics": ["passes.-1.position_rms_m"],
            "success": {"metric": "passes.-1.position_rms_m", "max": 0.0025},
        },
        tmp_path / "spec.yaml",
    )
    out = tmp_path / "out"

    seen = []

    def interrupt_after_two(row):
        seen.append(row["run_id"])
        if len(seen) == 2:
            raise KeyboardInterrupt

    with (
        LocalCluster(
            n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        Client(cluster) as dask_client,
    ):
        # A whole slice first: its summary (one run) is on disk.
        first = select_runs(spec, ["offset_end_m=0.004"])
        run_sweep(first, out, client=dask_client, quiet=True, figures=False)
        with pytest.raises(KeyboardInterrupt):
            run_sweep(
                spec,
                out,
                client=dask_client,
                quiet=True,
                figures=False,
                on_row=interrupt_after_two,
            )
        table = pd.read_parquet(out / "results.parquet")
        summary = json.loads((out / "summary.json").read_text())
        # The slice's run and the two that ended before Ctrl-C, no other.
        assert len(table) == 3 and (table["status"] == "ok").all()
        assert summary["success"]["runs"] == 3
        assert not list(out.glob("**/.*"))  # no temporary file left behind
        resumed = run_sweep(spec, out, client=dask_client, quiet=True, figures=False)
    assert (resumed.executed, resumed.skipped) == (1, 3)
    table = pd.read_parquet(out / "results.parquet")
    assert table["offset_end_m"].tolist() == offsets
    assert table["success"].tolist() == [True, True, False, False]
    assert json.loads((out / "summary.json").read_text())["success"]["runs"] == 4


@pytest.mark.slow
def test_a_killed_worker_is_replaced_and_its_run_retried(tmp_path, client):
    marker = tmp_path / "killed"
    os.environ["KINREFINE_TEST_KILL_MARKER"] = str(marker)
    try:
        spec = stand_in_spec(
            tmp_path,
            {
                "kills": {"offset_middle_deg": sweep_cases.KILLS_WORKER_DEG},
                "a": {"offset_end_m": 0.001},
                "b": {"offset_end_m": 0.002},
            },
        )
        # The workers' environment is fixed at their start; the killed one's
        # replacement reads the marker through its own.
        client.run(
            sweep_cases.set_environment, "KINREFINE_TEST_KILL_MARKER", str(marker)
        )
        outcome = run_sweep(spec, tmp_path / "out", client=client, runner=STAND_IN)
    finally:
        os.environ.pop("KINREFINE_TEST_KILL_MARKER")
        client.run(sweep_cases.set_environment, "KINREFINE_TEST_KILL_MARKER", None)
    assert marker.exists()  # a worker was killed mid-sweep
    assert outcome.table["status"].tolist() == ["ok", "ok", "ok"]
    assert leftover_children() == []


@pytest.mark.slow
def test_a_run_that_keeps_killing_its_worker_is_recorded_lost(
    tmp_path, cluster_environment
):
    spec = stand_in_spec(
        tmp_path,
        {
            "kills": {"offset_middle_deg": sweep_cases.KILLS_WORKER_DEG},
            "a": {"offset_end_m": 0.001},
        },
    )
    # No retry after a worker's death: the first loss is final.
    with (
        dask.config.set(
            {**ONE_TASK_A_WORKER, "distributed.scheduler.allowed-failures": 0}
        ),
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as dask_client,
    ):
        outcome = run_sweep(spec, tmp_path / "out", client=dask_client, runner=STAND_IN)
    statuses = outcome.table.set_index("case")["status"].to_dict()
    assert statuses == {"kills": "worker-lost", "a": "ok"}
    reason = outcome.table.set_index("case").loc["kills", "reason"]
    assert "its worker died" in reason
    assert leftover_children() == []


def test_a_bad_spec_is_refused_before_any_run(tmp_path, capsys):
    spec = tmp_path / "bad.yaml"
    spec.write_text(
        "scenario: point_a\nfactors:\n  operator.noise_sed: [0, 1]\n  gamma: [1, 2]\n"
    )
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert "kinrefine sweep: error:" in error
    assert "unknown key point.operator.noise_sed" in error
    assert not (tmp_path / "out").exists()


def test_ctrl_c_ends_the_command_with_130_and_says_how_to_resume(
    tmp_path, capsys, monkeypatch
):
    def interrupted(*args, **keys):
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep_module, "run_sweep", interrupted)
    spec = tmp_path / "spec.yaml"
    spec.write_text("scenario: point\nseeds: 2\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 130
    assert "the same command resumes" in capsys.readouterr().err


def test_progress_line_counts_failures_and_gives_an_eta(monkeypatch):
    clock = iter([0.0, 30.0])
    dut = SweepProgress(10, 2, stream=io.StringIO(), clock=lambda: next(clock))
    assert not dut.enabled  # not a terminal
    dut.update(failed=False)
    dut.update(failed=True)
    assert dut.stream.getvalue() == ""
    # 2 runs in 30 s, 6 to go: 90 s.
    assert dut.line() == "sweep: 4/10 runs, 2 from before, 1 failed, ETA 1 min 30 s"
    # On a terminal (and not in CI): one line, redrawn in place.
    monkeypatch.delenv("CI", raising=False)
    clock = iter([0.0, 10.0, 10.0])
    terminal = io.StringIO()
    terminal.isatty = lambda: True
    dut = SweepProgress(3, 0, stream=terminal, clock=lambda: next(clock))
    dut.draw()
    dut.update(failed=False)
    dut.close()
    assert terminal.getvalue() == (
        "\rsweep: 0/3 runs, 0 failed\rsweep: 1/3 runs, 0 failed, ETA 20 s\n"
    )


def test_every_scenario_kind_runs_its_registered_session():
    for kind in SCENARIO_KINDS:
        dut = resolve_runner(None, kind)
        # The registry is the one place that names a scenario's runner.
        assert dut is scenario_entry(kind).runner(), kind
        # run(scenario) with everything else defaulted, as the child calls it.
        parameters = list(inspect.signature(dut).parameters.values())
        assert parameters[0].kind is inspect.Parameter.POSITIONAL_OR_KEYWORD, kind
        assert all(p.default is not inspect.Parameter.empty for p in parameters[1:])
    assert resolve_runner(STAND_IN, "point") is sweep_cases.stand_in_session


SHIPPED_RUNS = {
    "a_panda_pih_robustness.yaml": 4 * 5 * 5,
    "b_paper_method_vs_defaults.yaml": 3 * 2 * 5 * 3,
    "c_stability_point_b.yaml": 6 * 4 * 2,
    "c_stability_ur10_contact.yaml": 5 * 5 * 2,
    "d_operator_noise.yaml": 4 * 5,
    "d_operator_perception.yaml": 4 * 3,
    "e_ur10_gain_schedule.yaml": 2 * 2,
    "bench_point_a.yaml": 4,
}
"""Runs of each shipped spec: the product of its factors' levels and its
seeds."""


def shipped_specs():
    return sorted(STUDIES.glob("*.yaml"))


def test_every_shipped_spec_is_counted():
    assert sorted(path.name for path in shipped_specs()) == sorted(SHIPPED_RUNS)


@pytest.mark.parametrize("path", shipped_specs(), ids=lambda path: path.name)
def test_shipped_study_specs_expand(path):
    # load_spec builds every run's scenario through the scenario files'
    # loader: a key no scenario dataclass has, a wrong type or a value out
    # of range fails here, without running anything.
    dut = load_spec(path)
    print(f"{path.name}: {len(dut.runs)} runs")
    assert len(dut.runs) == SHIPPED_RUNS[path.name]
    assert len({run.run_id for run in dut.runs}) == len(dut.runs)
    for run in dut.runs:
        for name, value in run.factors.items():
            factor = next(f for f in dut.factors if f.name == name)
            # The factor's keys reach the run's scenario with their values.
            settings = {name: value} if factor.levels is None else factor.levels[value]
            for key, setting in settings.items():
                assert _scenario_value(run.scenario, key) == setting, key


def _scenario_value(scenario, dotted: str):
    for part in dotted.split("."):
        scenario = getattr(scenario, part)
    return scenario


@pytest.mark.slow
def test_real_point_sessions_through_the_command(tmp_path, capsys):
    spec = tmp_path / "point.yaml"
    spec.write_text(
        "scenario: point_a\n"
        "base:\n"
        "  passes: [[[1.0, 0.5]]]\n"
        "  velocity_profile: []\n"
        "  end_dwell_s: 0.0\n"
        "seeds: 2\n"
        "timeout_s: 170\n"
        "metrics: [passes.0.position_rms_m, passes.-1.position_rms_m]\n"
        "success: {metric: passes.-1.position_rms_m, max: 0.006}\n"
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2"]) == 0
    table = pd.read_parquet(out / "results.parquet")
    assert table["status"].tolist() == ["ok", "ok"]
    assert table["seed"].tolist() == [0, 1]
    before = table["metrics.passes.0.position_rms_m"].to_numpy()
    after = table["metrics.passes.-1.position_rms_m"].to_numpy()
    # One pass of variant a at kappa = 1 halves the 9.3 mm RMS (4.2 mm for
    # seed 0, measured); the tremor's seed moves it by a fraction of that.
    np.testing.assert_allclose(before, 9.26e-3, rtol=1e-3)  # the same policy
    assert np.all(after < 0.6 * before)
    assert after[0] != after[1]  # the seed reaches the operator's noise
    assert "success 2/2" in capsys.readouterr().out
