"""``kinrefine stability --loop phase``."""

import argparse
import json

import pytest

from kinrefine.analysis.phase_cli import quick_omissions
from kinrefine.analysis.stability_cli import add_stability_parser, command_stability


def _parse(argv):
    parser = argparse.ArgumentParser()
    add_stability_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(argv)


def test_the_frozen_learner_analysis_stays_the_default(tmp_path):
    args = _parse(["stability", "--out", str(tmp_path)])
    assert args.loop == "frozen"
    assert args.variant == "b"


def test_phase_loop_refuses_a_robot_it_does_not_model(tmp_path, capsys):
    args = _parse(
        ["stability", "--loop", "phase", "--robot", "lwr4", "--out", str(tmp_path)]
    )
    assert command_stability(args) == 2
    assert "--loop phase takes --robot ur10 or panda, got 'lwr4'" in (
        capsys.readouterr().out
    )
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_phase_quick_writes_json_and_the_figure(tmp_path, capsys):
    argv = ["stability", "--loop", "phase", "--robot", "panda", "--quick"]
    args = _parse([*argv, "--out", str(tmp_path)])
    assert command_stability(args) == 0
    out = capsys.readouterr().out
    for line in quick_omissions("panda"):
        assert f"--quick leaves out: {line}" in out
    report = json.loads((tmp_path / "stability.json").read_text())
    assert report["loop"] == "phase" and report["quick"]
    assert set(report["critical_gain"]) == {"analytic", "delayed", "routh", "rigid"}
    assert set(report["per_rate"]) == {"125", "500", "1000"}
    assert report["methods"]["linearize"]["model"] == "PhaseLoop system"
    # Linearize against the sampled model: RK4's error (module tests).
    assert report["linearize"]["max_difference"] < 1e-7
    # No "inf" anywhere: the phase loop's k1* is finite at nu -> 0.
    assert all(v is not None for v in report["critical_gain"]["analytic"])
    (runs,) = [entry["runs"] for entry in report["reduced_empirical"]]
    assert [run["oscillating"] for run in runs] == [False, True]
    assert "station" not in report
    for suffix in (".pdf", ".png"):
        assert (tmp_path / f"phase_critical_gain{suffix}").stat().st_size > 1000
