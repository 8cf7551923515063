"""``kinrefine stability``: arguments, stability.json, figures, the benchmark."""

import argparse
import json

import numpy as np
import pytest

from kinrefine.analysis.stability_cli import (
    _plot_time_domain,
    _time_domain_entry,
    add_stability_parser,
    agreement_table,
    command_stability,
    compute_stability_report,
)
from kinrefine.analysis.stability_multibody import confirm_multibody_in_time_domain


def _parse(argv):
    parser = argparse.ArgumentParser()
    add_stability_parser(parser.add_subparsers())
    return parser.parse_args(argv)


# Slow: variant b's quick run covers the command in the fast lane.
@pytest.mark.slow
def test_variant_c_quick_writes_json_and_figures(tmp_path):
    args = _parse(["stability", "--variant", "c", "--out", str(tmp_path), "--quick"])
    assert args.robot is None and args.run is command_stability
    assert command_stability(args) == 0
    report = json.loads((tmp_path / "stability.json").read_text())
    assert report["variant"] == "c" and report["robot"] == "lwr4"
    assert set(report["loops"]) == {"normal_learning", "tangent_phase"}
    loop = report["loops"]["normal_learning"]
    assert len(loop["k_env_grid"]) == len(loop["gain_grid"]) == 12
    radii = np.array(loop["spectral_radius"])
    assert radii.shape == (12, 12)
    star = np.array(loop["critical_gain"]["analytic"])
    # The map and the curve say the same: below the curve stable.
    gains = np.array(loop["gain_grid"])
    margin = np.abs(np.log(gains[None, :] / star[:, None])) > 1e-3
    np.testing.assert_array_equal(
        (radii < 1.0)[margin], (gains[None, :] < star[:, None])[margin]
    )
    loci = loop["eigenvalue_loci"]
    assert np.array(loci["real"]).shape[:2] == (3, 40)
    for name in ("normal_learning", "tangent_phase"):
        for figure in ("stability_map", "critical_gain", "eigenvalue_loci"):
            for suffix in ("pdf", "png"):
                assert (tmp_path / f"{name}_{figure}.{suffix}").stat().st_size > 1000


# Slow: the learning, phase and passes loops' CLI tests cover the command in
# the fast lane.
@pytest.mark.slow
def test_variant_b_quick_has_every_method_and_the_multibody_map(tmp_path):
    report = compute_stability_report("b", quick=True)
    loop = report["loops"]["normal_learning"]
    methods = set(loop["critical_gain"])
    assert methods == {
        "analytic",
        "jury",
        "closed_form",
        "jury_cubic",
        "routh",
        "quasi_static",
        "multibody",
    }
    analytic = np.array(loop["critical_gain"]["analytic"])
    multibody = np.array(loop["critical_gain"]["multibody"])
    # As tests/test_stability_multibody.py: the UR10 within 2 % of the reduction.
    np.testing.assert_allclose(multibody / analytic, 1.0, atol=0.02)
    reduced = np.array(loop["spectral_radius"]) < 1.0
    full = np.array(loop["spectral_radius_multibody"]) < 1.0
    # The two maps may differ only in cells within 2 % of the curve.
    gains = np.array(loop["gain_grid"])
    near = np.abs(np.log(gains[None, :] / analytic[:, None])) < 0.02
    np.testing.assert_array_equal(reduced[~near], full[~near])
    # The agreement section: the decades, no reduced-diagram bisection and
    # no time-domain runs with --quick.
    agreement = loop["agreement"]
    assert agreement["k_env"] == [1e2, 1e3, 1e4, 1e5, 1e6]
    assert set(agreement["critical_gain"]) == {"analytic", "multibody", "closed_form"}
    assert "time_domain_multibody" not in loop
    # UR10 against the reduced model: 0.45 % measured over the grid (the
    # IK's extra tick, tests/test_stability_multibody.py); closed form (d)
    # 0.18 %.  The criterion is 10 %.
    deviation = agreement["max_relative_deviation"]
    assert 0.001 < deviation["multibody"] < 0.02
    assert deviation["closed_form"] < 0.01
    # One time-domain entry added by hand (the full run has three): the
    # table shows its verdicts in its row, and the figure is written.
    entry = _time_domain_entry(confirm_multibody_in_time_domain(1e4))
    loop["time_domain_multibody"] = [json.loads(json.dumps(entry))]
    table = agreement_table(loop).splitlines()
    row = next(line for line in table if line.startswith("| 1e+04 |"))
    assert "0.8x: 0.2" in row and "(bounded)" in row
    assert "1.2x: 3." in row and "(divergent)" in row
    assert sum("(divergent)" in line for line in table) == 1
    # The station arm's runs go in a line below the table.
    loop["time_domain_station"] = loop["time_domain_multibody"]
    station = [line for line in agreement_table(loop).splitlines() if "station" in line]
    assert len(station) == 1 and "at 1e+04 N/m: 0.8x: 0.2" in station[0]
    written = _plot_time_domain("normal_learning", loop, tmp_path)
    assert [path.suffix for path in written] == [".png", ".pdf"]
    assert all(path.stat().st_size > 1000 for path in written)


def test_robot_must_fit_the_variant(tmp_path, capsys):
    args = _parse(
        ["stability", "--variant", "b", "--robot", "panda", "--out", str(tmp_path)]
    )
    assert command_stability(args) == 2
    assert "ur10" in capsys.readouterr().out
    args = _parse(
        ["stability", "--variant", "a", "--scheduler-demo", "--out", str(tmp_path)]
    )
    assert args.scheduler_demo
    assert command_stability(args) == 2
    assert "--scheduler-demo is variant b on the ur10" in capsys.readouterr().out
    assert not any(tmp_path.iterdir())
    with pytest.raises(ValueError, match="variant"):
        compute_stability_report("d")
