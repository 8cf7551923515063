"""The kinrefine command line, run as a user runs it."""

import importlib
import json
import subprocess
import sys

import numpy as np
import pytest

from kinrefine.cli import main
from kinrefine.models.demonstrations import write_demonstration_csv


def test_demo_writes_its_files(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path)]) == 0
    names = {p.name for p in tmp_path.iterdir()}
    assert {
        "demonstration.csv",
        "policy.json",
        "rollout.csv",
        "rollout.png",
        "rollout.pdf",
        "summary.json",
    } <= names
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["direction_changes"] == 2
    # The rollout goes forward, stops, backs up and finishes on the path.
    assert summary["max_deviation_from_demonstrated_path"]["position_max"] < 1e-3
    assert summary["final_progress"] == pytest.approx(1.0, abs=1e-12)
    assert summary["final_position_error_m"] < 1e-5
    assert "reproduction: position RMS" in capsys.readouterr().out


def test_fit_then_rollout(demo, tmp_path, capsys):
    csv_path = write_demonstration_csv(tmp_path / "demo.csv", demo)
    policy = tmp_path / "policy.json"
    assert main(["fit", str(csv_path), "-o", str(policy), "--kernels", "25"]) == 0
    out_dir = tmp_path / "rollout"
    assert (
        main(
            [
                "rollout",
                str(policy),
                "--nu",
                "0:1,2:-1",
                "--duration",
                "3",
                "--out",
                str(out_dir),
            ]
        )
        == 0
    )
    table = np.loadtxt(out_dir / "rollout.csv", delimiter=",", skiprows=1)
    assert table.shape == (3001, 17)
    # Forward for 2 s (progress 0.4), then back for 1 s (progress 0.2).
    assert table[-1, 1] == pytest.approx(0.2, abs=1e-3)
    assert (out_dir / "rollout.png").stat().st_size > 10_000


def test_errors_are_reported_not_raised(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,x\n")
    assert main(["fit", str(bad), "-o", str(tmp_path / "p.json")]) == 2
    assert "header must be t,x,y,z,qw,qx,qy,qz" in capsys.readouterr().err
    assert main(["rollout", str(tmp_path / "missing.json")]) == 2
    policy = tmp_path / "policy.json"
    assert main(["demo", "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    assert main(["rollout", str(policy), "--nu", "fast"]) == 2
    assert (
        "nu schedule 'fast' must be a number or time:nu pairs"
        in capsys.readouterr().err
    )
    assert main(["rollout", str(policy), "--nu", "0:1,2:0"]) == 2
    assert "--duration is required" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_quick_reports_the_ratio_to_the_peer(tmp_path):
    # The test environment installs the bench extra (README): the peer runs.
    report_path = tmp_path / "bench.json"
    assert (
        main(["bench", "--quick", "--kernels", "20", "--json", str(report_path)]) == 0
    )
    report = json.loads(report_path.read_text())
    assert report["setup"]["num_kernels"] == 20
    for key in ("cdmp_step_us", "leafsystem_step_us"):
        assert 0.0 < report["ours"][key] < 1e5
    assert report["ours"]["reproduction"]["position_rms"] < 1e-3
    assert report["peer"]["available"] is True
    ratio = report["ratios"]["cdmp_step_over_peer_step"]
    assert ratio == pytest.approx(
        report["ours"]["cdmp_step_us"] / report["peer"]["step_us"]
    )
    # The peer's reproduction error is measured on the same demonstration.
    assert 0.0 < report["peer"]["reproduction"]["position_rms"] < 1e-2
    # (c) the whole learning stack, and its split by stage (no timing
    # thresholds: the machine is shared).
    stack_us = report["ours"]["learning_stack_step_us"]
    assert np.isfinite(stack_us) and stack_us > 0.0
    assert report["ratios"]["learning_stack_over_peer_step"] == pytest.approx(
        stack_us / report["peer"]["step_us"]
    )
    modular_us = report["ours"]["modular_learning_stack_step_us"]
    assert np.isfinite(modular_us) and modular_us > 0.0
    breakdown = report["ours"]["learning_stack_breakdown_us"]
    assert set(breakdown) == {
        "cdmp",
        "cdmp_frame_phase",
        "stack_learner_idle",
        "stack",
    }
    for value in breakdown.values():
        assert np.isfinite(value) and value > 0.0
    # The operator's push moved the policy along the path during the ticks.
    assert 0.0 < report["setup"]["learning_stack"]["progress_reached"] <= 1.0
    # The Panda station and its floor ran the same simulated time (no timing
    # thresholds: the machine is shared); the ratio is of their wall times.
    panda = report["ours"]["panda_realtime"]
    station, floor = panda["station"], panda["floor_inverse_dynamics_controller"]
    assert station["simulated_s"] == floor["simulated_s"] == 3.0
    assert panda["station_over_floor_wall"] == pytest.approx(
        station["wall_s"] / floor["wall_s"]
    )
    # Every robot scenario has its row: the station's window and its floor
    # over the same simulated time at the station's tick, finite positive
    # figures, and the floor cheaper per tick than the station in CPU time
    # (this process's, not disturbed by the machine's other jobs).  The
    # floor runs no Python per tick, the stations run 6-17x its cost, so a
    # floor at or above its station means the floor is not what it claims
    # (another scene, or the station's systems in it); no threshold on the
    # realtime factors themselves, the machine being shared.
    table = report["ours"]["scenario_realtime"]
    rows = table["scenarios"]
    assert list(rows) == [
        "panda-pih",
        "panda-grinding",
        "ur10-assembly",
        "dual-lwr-poles",
    ]
    for name, row in rows.items():
        station, floor = row["station"], row["floor_inverse_dynamics_controller"]
        assert station["simulated_s"] == floor["simulated_s"] == table["duration_s"]
        assert (
            station["time_step_s"]
            == floor["time_step_s"]
            == (5e-4 if name == "dual-lwr-poles" else 1e-3)
        )
        for figures in (station, floor):
            for key in ("realtime_factor", "cpu_us_per_tick", "us_per_tick"):
                assert np.isfinite(figures[key]) and figures[key] > 0.0, (name, key)
        assert floor["cpu_us_per_tick"] < station["cpu_us_per_tick"], name
        assert row["station_over_floor_wall"] == pytest.approx(
            station["wall_s"] / floor["wall_s"]
        )
        # The floor held the station's start: a C++ joint PD of 400 /s^2 on
        # an exact model, so within 1 mrad over the window (its contacts,
        # the grinder touching the shoe, push it by less).  The UR10's arm
        # model lacks the 0.2 kg part hanging on the compliant wrist (as the
        # station's own servo does): a static droop of about 1.1 mrad at
        # that stiffness, so 2 mrad there.
        limit = 2e-3 if name == "ur10-assembly" else 1e-3
        assert row["floor_drift_rad"] < limit, name
        # The 5x target is the Panda scenarios' and its verdict is the
        # measured realtime factor's.
        if name.startswith("panda-"):
            assert row["target_realtime_factor"] == 5.0
            assert row["meets_target"] == (station["realtime_factor"] >= 5.0)
        else:
            assert row["target_realtime_factor"] is None
            assert row["meets_target"] is None
    # Where the Panda scenarios' ticks go: every station system is timed
    # (the call counts are the diagram's, not timing), and the split adds up.
    breakdowns = report["ours"]["tick_breakdown"]
    assert list(breakdowns) == ["panda-pih", "panda-grinding"]
    for name, row in breakdowns.items():
        assert row["window"] == rows[name]["window"]
        calls = {label: c["calls_per_tick"] for label, c in row["callbacks"].items()}
        assert calls["FsImpedanceController _calc_kinematics"] == 1.0, name
        assert calls["RefinementStack update"] == 1.0, name
        assert sum(row["systems"].values()) == pytest.approx(
            row["callbacks_us_per_tick"]
        )
        assert 0.0 < row["callbacks_us_per_tick"] < row["timed_mean_us_per_tick"]
    assert "ContactForceOnBody" in breakdowns["panda-grinding"]["systems"]
    assert "WristForceTorqueSensor" in breakdowns["panda-pih"]["systems"]


@pytest.mark.slow
def test_bench_without_the_peer_says_so(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "movement_primitives", None)
    assert main(["bench", "--quick", "--kernels", "20"]) == 0
    out = capsys.readouterr().out
    assert "movement-primitives is not installed" in out
    assert "(a) CartesianDmp.step" in out
    assert "(c) learning stack" in out
    assert "+ Displacement, RlsLearner at K_l = 0" in out
    # The scenario table prints a row per robot scenario, the Panda ones
    # with the target's verdict.
    for name in ("panda-pih", "panda-grinding", "ur10-assembly", "dual-lwr-poles"):
        assert f"    {name} " in out
    assert out.count("5x: ") == 2
    assert "where the tick goes" in out
    assert "    panda-grinding: tick " in out


@pytest.mark.parametrize(
    "option, value, expected",
    [
        ("--repeats", "0", "must be at least 1, got 0"),
        ("--scenario-repeats", "-2", "must be at least 1, got -2"),
        ("--kernels", "many", "must be a whole number, got 'many'"),
    ],
)
def test_bench_refuses_counts_below_one(option, value, expected, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", option, value])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert option in err and expected in err


def test_bench_api_names_a_bad_count():
    from kinrefine.analysis.bench import run_benchmark

    with pytest.raises(ValueError, match="scenario_repeats must be an int >= 1"):
        run_benchmark(scenario_repeats=0)


def test_console_entry_point_runs():
    result = subprocess.run(
        [sys.executable, "-m", "kinrefine", "--help"], capture_output=True, text=True
    )
    assert result.returncode == 0
    for command in ("demo", "fit", "rollout", "bench"):
        assert command in result.stdout


def test_simulate_names_every_robot_scenario(capsys):
    assert main(["simulate", "bogus"]) == 2
    error = capsys.readouterr().err
    for name in ("point", "panda-pih", "panda-grinding", "ur10-assembly"):
        assert name in error
    assert "dual-lwr-poles" in error


def test_every_robot_scenario_has_a_runner_with_progress_and_a_replay():
    """Each robot scenario runs through one path (cli._simulate_robot): its
    runner takes the progress callback, and write_robot_replay knows its
    result."""
    import inspect

    from kinrefine.cli import ROBOT_SCENARIOS, _robot_module
    from kinrefine.diagrams.scenario_files import SCENARIO_KINDS

    assert set(ROBOT_SCENARIOS) == set(SCENARIO_KINDS) - {"point"}
    source = inspect.getsource(importlib.import_module("kinrefine.analysis.replay"))
    for kind in ROBOT_SCENARIOS:
        *_, runner = _robot_module(kind)
        assert "progress" in inspect.signature(runner).parameters, kind
        result_class = runner.__annotations__["return"].rsplit(".", 1)[-1]
        assert result_class in source, (kind, result_class)


def test_figures_takes_its_options(capsys):
    from kinrefine.cli import build_parser

    args = build_parser().parse_args(
        ["figures", "--out", "figs", "--quick", "--only", "convergence", "stability"]
    )
    assert args.quick and args.only == ["convergence", "stability"]
    assert args.run.__name__ == "command_figures"
    # A figure name that does not exist is a usage error, with the choices.
    with pytest.raises(SystemExit) as exit_info:
        main(["figures", "--out", "figs", "--only", "bogus"])
    assert exit_info.value.code == 2
    assert "pih_paths" in capsys.readouterr().err


@pytest.mark.parametrize(
    "flag",
    [["--no-velocity-pass"], ["--displacement", "d_normal"], ["--variant", "b"]],
    ids=str,
)
def test_a_flag_the_scenario_cannot_use_is_an_error(flag, tmp_path, capsys):
    # dual-lwr-poles has no velocity pass, and its variant (c) and with it
    # its displacement are fixed: the flag is refused by name before
    # anything runs.
    argv = ["simulate", "dual-lwr-poles", "--out", str(tmp_path), *flag]
    assert main(argv) != 0
    assert flag[0] in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
