"""The paper's path figures in 3-D, one panel per method
(:mod:`kinrefine.analysis.method_figures`): the titles read the metrics as
run, the panels share true-aspect limits, and the poles are drawn where the
held relative pose puts them.  The figures themselves come from sessions,
in ``tests/test_figures.py`` (``kinrefine figures --quick``)."""

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from kinrefine.analysis.method_figures import (
    MIN_ASPECT,
    _same_box,
    bimanual_outcome,
    grinding_outcome,
    method_label,
    pih_outcome,
    pole_axes,
)
from kinrefine.diagrams.dual_lwr_scenario import DualLwrScenario, fit_policies

FIXTURES = Path(__file__).parent / "fixtures" / "default_metrics"


def _metrics(name: str) -> dict:
    return json.loads((FIXTURES / f"{name}.json").read_text())


def test_titles_name_the_method_and_outcome_as_run():
    pih = _metrics("panda_pih")
    assert method_label(pih) == "kinrefine: augmented regressor, d, \u03ba = 1"
    replay = pih["final_replay"]
    assert pih_outcome(pih) == (
        f"inserts: {1e3 * replay['depth_m']:.1f} mm deep, "
        f"{replay['max_force_N']:.1f} N at most"
    )
    grinding = _metrics("panda_grinding")
    assert method_label(grinding) == "kinrefine: filtered regressor, d'', \u03ba = 0.15"
    assert grinding_outcome(grinding).startswith("in band: 100.0 % of the path, ")
    # The LWRs have no displacement key: d'' (eq 24) on either method.
    dual = _metrics("dual_lwr_poles")
    assert method_label(dual) == "kinrefine: augmented regressor, d'', \u03ba = 1"
    rms = dual["passes"][-1]["position_rms_m"]
    assert bimanual_outcome(dual) == (
        f"RMS {1e3 * rms:.2f} mm after pass 3; joined, "
        f"{1e3 * dual['insertion']['depth_m']:.1f} mm"
    )
    failed = json.loads(json.dumps(pih))
    failed["final_replay"]["success"] = False
    failed["scenario"].update(method="paper", regressor="kernel")
    failed["scenario"]["learning_fraction"] = 0.1
    assert method_label(failed) == "paper: kernel regressor, d, \u03ba = 0.1"
    assert pih_outcome(failed).startswith("fails: ")


def test_panels_share_limits_with_equal_units():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure = plt.figure()
    axes = [figure.add_subplot(1, 2, k, projection="3d") for k in (1, 2)]
    # A path 0.4 m by 0.1 m by 2 mm, and a second that reaches further in x.
    axes[0].plot([0.0, 0.3], [0.0, 0.1], [0.0, 0.002])
    axes[1].plot([0.0, 0.4], [0.0, 0.05], [0.0, 0.001])
    # A mark drawn after the paths does not widen the box.
    axes[1].plot([0.0, 5.0], [0.0, 5.0], [0.0, 5.0])
    longest = _same_box(axes, shown=1)
    assert axes[0].get_xlim() == pytest.approx(axes[1].get_xlim(), abs=0.0)
    assert axes[0].get_zlim() == pytest.approx(axes[1].get_zlim(), abs=0.0)
    spans = np.array(
        [np.ptp(getattr(axes[0], f"get_{a}lim")()) for a in "xyz"], dtype=float
    )
    # 5 % margin about the data, 0.4 m long: x is the longest.
    assert longest == pytest.approx(0.4 * 1.05 + 2e-4, rel=1e-9)
    assert spans[0] == pytest.approx(longest, rel=1e-9)
    # y keeps its own extent in the same units; z (2 mm) is raised to the
    # least legible fraction of the longest.
    assert spans[1] == pytest.approx(0.1 * 1.05 + 2e-4, rel=1e-9)
    assert spans[2] == pytest.approx(MIN_ASPECT * longest, rel=1e-9)
    # The box is drawn in those proportions (matplotlib normalises it).
    aspect = np.asarray(axes[0].get_box_aspect(), dtype=float)
    assert aspect / aspect[0] == pytest.approx(spans / spans[0], rel=1e-6)
    plt.close(figure)


def test_poles_meet_across_the_held_gap_pointing_apart():
    station = DualLwrScenario()
    policy, _ = fit_policies(station)
    result = SimpleNamespace(
        station=SimpleNamespace(scenario=station), refined_policy=policy
    )
    for p1, z1, p2, z2 in pole_axes(result):
        # Unit directions, collinear and opposite: each pole runs away from
        # the joint toward its own gripper.
        assert np.linalg.norm(z1) == pytest.approx(1.0, abs=1e-12)
        assert z2 == pytest.approx(-z1, abs=1e-12)
        # The socket's mouth lies the gap beyond pole 1's tip along its axis
        # (X_12 = ((0, 0, gap), identity) before the insertion).
        assert p2 - p1 == pytest.approx(-station.gap * z1, abs=1e-12)
