"""``kinrefine figures --quick``: every figure, as PDF and PNG, from simulations.

One quick run of the command (the shortened sessions of
:mod:`kinrefine.analysis.figures`) makes the whole set; nearly all of its
time goes to the nine simulations (the robot scenarios in both methods)
and the stability command (times: ``docs/experiments/bench.md``).  The
figures' content is the scenario modules' business (their own tests); here
the set must be complete and every file a real, non-blank figure.
"""

import io
import json
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.image import imread

from kinrefine.analysis.figures import (
    FIGURE_NAMES,
    STABILITY_VARIANTS,
    _Steps,
    plan,
)

STABILITY_KINDS = ("stability_map", "critical_gain", "eigenvalue_loci")

MIN_INK_FRACTION = 0.01
"""Least fraction of a PNG's pixels that are not background: a figure with
labelled axes and one line covers several per cent of its canvas (the
sparsest here, a critical-gain plot, about 5 %), a blank one none."""


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    # As a user runs it: the command line, in a process of its own.  The
    # timeout only guards against a hang: the nine quick sessions took
    # 6.5 min at a load of 4-5 on 2 cores.
    out = tmp_path_factory.mktemp("figures")
    command = [sys.executable, "-m", "kinrefine", "figures", "--quick", "--quiet"]
    result = subprocess.run(
        [*command, "--out", str(out)], capture_output=True, text=True, timeout=1200
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return out, json.loads((out / "figures.json").read_text()), result.stdout


@pytest.mark.slow
def test_the_command_reports_what_it_wrote(figures):
    _, report, stdout = figures
    assert report["format"] == "kinrefine-figures"
    assert report["quick"] is True
    last = stdout.strip().splitlines()[-1]
    assert last.startswith(f"wrote {len(report['figures'])} figures and ")
    for figure in report["figures"]:
        assert f"{figure['name']}: {', '.join(figure['files'])}" in stdout


@pytest.mark.slow
def test_every_figure_of_the_issue_is_listed(figures):
    _, report, _ = figures
    names = {figure["name"] for figure in report["figures"]}
    assert set(FIGURE_NAMES) - {"stability"} <= names
    # Each variant's loops (a and c have two, b one), each with its three
    # figures.
    for variant in STABILITY_VARIANTS:
        prefix = f"stability_{variant}_"
        loops = {
            name[len(prefix) :].split("_")[0]
            for name in names
            if name.startswith(prefix)
        }
        assert loops, f"no stability figure for variant {variant}"
        for kind in STABILITY_KINDS:
            assert any(
                name.startswith(prefix) and name.endswith(kind) for name in names
            ), (variant, kind)


@pytest.mark.slow
def test_each_figure_is_a_non_empty_pdf_and_a_non_blank_png(figures):
    out, report, _ = figures
    for figure in report["figures"]:
        files = {name.rsplit(".", 1)[1]: out / name for name in figure["files"]}
        assert set(files) == {"pdf", "png"}, figure["name"]
        pdf = files["pdf"].read_bytes()
        assert pdf.startswith(b"%PDF") and len(pdf) > 5_000, figure["name"]
        image = imread(files["png"])
        assert image.shape[0] > 300 and image.shape[1] > 300, figure["name"]
        rgb = image[..., :3]
        # Background: the colour of the corner pixel (white in this style).
        ink = np.any(np.abs(rgb - rgb[0, 0]) > 0.05, axis=-1)
        assert ink.mean() > MIN_INK_FRACTION, (figure["name"], ink.mean())
        # More than a flat fill and its antialiasing: lines, text, colours.
        packed = (rgb * 255).astype(np.uint32) @ np.array([1 << 16, 1 << 8, 1])
        assert len(np.unique(packed)) > 20, figure["name"]


@pytest.mark.slow
def test_each_figure_names_its_source_command_and_time(figures):
    _, report, _ = figures
    sources = {source["name"]: source for source in report["sources"]}
    for figure in report["figures"]:
        assert figure["sources"] and set(figure["sources"]) <= set(sources)
        assert figure["command"].startswith("kinrefine "), figure
        assert figure["seconds"] > 0.0
        own = sum(sources[name]["seconds"] for name in figure["sources"])
        assert figure["seconds"] >= own
    assert report["total_seconds"] >= max(s["seconds"] for s in sources.values())
    # Quick mode says what it shortened.
    assert sources["panda-pih"]["changes"]["velocity_profile"] == []


@pytest.mark.slow
def test_the_3d_figures_draw_both_methods_as_run(figures):
    out, report, _ = figures
    by_name = {figure["name"]: figure for figure in report["figures"]}
    for figure, scenario in (
        ("pih_paths_3d", "panda-pih"),
        ("grinding_paths_3d", "panda-grinding"),
        ("bimanual_paths_3d", "dual-lwr-poles"),
    ):
        assert by_name[figure]["sources"] == [scenario, f"{scenario}-paper"]
        for name, method in ((scenario, "kinrefine"), (f"{scenario}-paper", "paper")):
            metrics = json.loads((out / "data" / name / "metrics.json").read_text())
            assert metrics["scenario"]["method"] == method, name
            # The paper's method runs eq (25) as written: x(s), the kernels.
            regressor = metrics["scenario"]["regressor"]
            assert (regressor == "kernel") == (method == "paper"), (name, regressor)


@pytest.mark.slow
def test_the_quick_point_scenario_file_reruns_as_its_command_says(figures):
    from kinrefine.diagrams.scenario_files import load_scenario

    out, report, _ = figures
    (source,) = [s for s in report["sources"] if s["name"] == "point_a"]
    assert source["command"] == (
        "kinrefine simulate --scenario data/point_a/scenario.yaml --out data/point_a"
    )
    scenario = load_scenario(out / "data" / "point_a" / "scenario.yaml")
    assert [[list(leg) for leg in p] for p in scenario.passes] == (
        source["changes"]["passes"]
    )


def test_only_runs_the_sources_a_figure_needs():
    names = [source.name for source in plan(only=["stability"])]
    assert names == [f"stability_{v}" for v in STABILITY_VARIANTS]
    assert [s.name for s in plan(only=["speed_profile"])] == ["point_a"]
    assert [s.name for s in plan(only=["convergence"])] == [
        "point_a",
        "point_b",
        "point_c",
        "convergence",
    ]
    # A figure of both methods runs the scenario's session in each.
    assert [s.name for s in plan(only=["bimanual_paths_3d"])] == [
        "dual-lwr-poles",
        "dual-lwr-poles-paper",
        "bimanual_paths_3d",
    ]
    assert [s.name for s in plan(only=["pih_paths"])] == ["panda-pih"]
    with pytest.raises(ValueError, match="unknown figure bogus"):
        plan(only=["bogus"])


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_shows_on_a_terminal_only(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    sources = plan(quick=True, only=["stability"])
    terminal = _Terminal()
    steps = _Steps(sources, quick=True, quiet=False, stream=terminal)
    steps.begin(0, sources[0])
    steps.end(0, sources[0])
    lines = terminal.getvalue().splitlines()
    assert lines[0] == (
        "figures [1/3] kinrefine stability --variant a --out data/stability_a --quick"
    )
    assert lines[1].startswith("figures [1/3] stability_a: 0 s (elapsed")
    assert "ETA" in lines[1]
    quiet = _Terminal()
    steps = _Steps(sources, quick=True, quiet=True, stream=quiet)
    steps.begin(0, sources[0])
    steps.end(0, sources[0])
    assert quiet.getvalue() == ""
